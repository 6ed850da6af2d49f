"""Generate a dataset instance: simulate it (:mod:`smcbench.simulate`) into its folder
(:mod:`smcbench.storage`), unless the folder already holds it complete and valid."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable

from .simulate import stream
from .spec import DatasetSpec
from .storage import instance_dir, instance_lock, is_complete, write_instance


def generate(spec: DatasetSpec, seed: int = 0, out: Path | None = None, force: bool = False,
             progress: Callable[[str], None] | None = None) -> Path:
    """Generate one instance into its folder (resuming: a complete, valid instance is kept).

    ``out`` defaults to :func:`smcbench.storage.instance_dir`; ``force`` regenerates even a
    complete instance.  Returns the folder.
    """
    say = progress or (lambda msg: None)
    folder = Path(out) if out is not None else instance_dir(spec, seed)
    if not force and is_complete(folder, spec, seed):
        say(f"already complete: {folder}")
        return folder
    manifest = write_instance(folder, spec, seed, lambda sink: stream(spec, seed, sink, progress=say),
                              progress=say)
    if manifest["matches_pinned_hash"] is False:
        # not an error: another CPU or numpy build may round a last bit differently; the
        # leaderboard only accepts records whose content matches the pinned hash
        expected, total = spec.content_sha256[str(seed)], manifest["content_sha256"]
        print(f"smcbench: warning: dataset {spec.name!r} seed {seed}: content {total[:16]} "
              f"differs from the pinned {expected[:16]} (other numpy/CPU?); results will not "
              f"match the leaderboard's instances", file=sys.stderr)
    return folder


def generate_here(spec: DatasetSpec, seed: int) -> Path:
    """Generate (or find) an instance in this machine's data folder, one worker at a time.

    Generation is already safe to race (temporary files, renamed, the manifest last, and the
    bytes are deterministic); the lock only keeps two local workers from doing the work twice.
    """
    folder = instance_dir(spec, seed)
    with instance_lock(folder):
        return generate(spec, seed, out=folder)


def stderr_progress(prefix: str) -> Callable[[str], None]:
    """A progress callback printing ``[prefix] message`` lines to stderr."""
    def say(msg: str) -> None:
        print(f"[{prefix}] {msg}", file=sys.stderr, flush=True)
    return say
