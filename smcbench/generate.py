"""Generate a dataset instance: simulate it (:mod:`smcbench.simulate`) into its folder
(:mod:`smcbench.storage`), unless the folder already holds it complete and valid."""
from __future__ import annotations

import logging
from pathlib import Path

from . import progress
from .simulate import stream
from .spec import DatasetSpec
from .storage import instance_dir, instance_lock, is_complete, write_instance


logger = logging.getLogger(__name__)


def generate(spec: DatasetSpec, seed: int = 0, out: Path | None = None,
             force: bool = False) -> Path:
    """Generate one instance into its folder (resuming: a complete, valid instance is kept).

    ``out`` defaults to :func:`smcbench.storage.instance_dir`; ``force`` regenerates even a
    complete instance.  Returns the folder.  Progress goes to the ``smcbench`` loggers, each
    line labelled ``[NAME sSEED]`` (:mod:`smcbench.progress`).
    """
    folder = Path(out) if out is not None else instance_dir(spec, seed)
    with progress.context(f"{spec.name} s{seed}"):
        if not force and is_complete(folder, spec, seed):
            logger.debug("already complete: %s", folder)
            return folder
        logger.info("generating %s", folder)
        manifest = write_instance(folder, spec, seed, lambda sink: stream(spec, seed, sink))
        logger.info("done: content %s", manifest["content_sha256"][:16])
    if manifest["matches_pinned_hash"] is False:
        # not an error: another CPU or numpy build may round a last bit differently; the
        # leaderboard only accepts records whose content matches the pinned hash
        expected, total = spec.content_sha256[str(seed)], manifest["content_sha256"]
        logger.warning(f"smcbench: warning: dataset {spec.name!r} seed {seed}: content "
                       f"{total[:16]} differs from the pinned {expected[:16]} (other numpy/CPU?); "
                       f"results will not match the leaderboard's instances")
    return folder


def generate_here(spec: DatasetSpec, seed: int) -> Path:
    """Generate (or find) an instance in this machine's data folder, one worker at a time.

    Generation is already safe to race (temporary files, renamed, the manifest last, and the
    bytes are deterministic); the lock only keeps two local workers from doing the work twice.
    """
    folder = instance_dir(spec, seed)
    with instance_lock(folder):
        return generate(spec, seed, out=folder)
