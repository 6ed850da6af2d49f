"""Load dataset instances: observations for methods, truth for the evaluator, kept apart.

``load(name_or_path, seed)`` returns a :class:`Dataset`.  ``observations(split)`` and
``queries()`` read only the observable channels of the logs; ``truth(split)`` and ``answers()``
read the hidden ones.  The evaluator hands methods the former and never the dataset itself.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from .generate import generate
from .logs import LogReader, table_hash
from .observations import Observations, Queries, Truth
from .simulate import content_sha256, simulate
from .spec import DatasetSpec, SpecError, resolve
from .storage import VerifyError, instance_dir, read_manifest

TableSource = Callable[[str, str], dict[str, np.ndarray] | None]


class Dataset:
    """One dataset instance (a spec and a seed), backed by log files or by memory."""

    def __init__(self, spec: DatasetSpec, seed: int, source: TableSource,
                 path: Path | None = None, manifest: Mapping[str, Any] | None = None,
                 test_seed: int | None = None, content: Callable[[], str] | None = None):
        self.spec = spec
        self.seed = seed
        self.path = path
        self.manifest = dict(manifest or {})
        self.test_seed = test_seed
        self.world = spec.make_world(seed)
        self._source = source
        self._content = content

    def __repr__(self) -> str:
        where = self.path or "memory"
        return f"Dataset({self.spec.name!r}, seed={self.seed}, at={str(where)!r})"

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def content_sha256(self) -> str:
        if "content_sha256" not in self.manifest and self._content is not None:
            self.manifest["content_sha256"] = self._content()
        return self.manifest.get("content_sha256", "")

    def _table(self, split: str, topic: str) -> dict[str, np.ndarray]:
        if split not in ("train", "test"):
            raise ValueError(f"unknown split {split!r} (expected 'train' or 'test')")
        table = self._source(split, topic)
        return table if table is not None else {}

    def observations(self, split: str) -> Observations:
        obs = self._table(split, "/obs")
        return Observations.adopt(obs, self.world.description())

    def truth(self, split: str) -> Truth:
        return Truth(steps=self._table(split, "/truth"),
                     episodes=self._table(split, "/truth/episodes"),
                     static=self._table(split, "/truth/static"),
                     setup=self._table(split, "/truth/setup"))

    def queries(self) -> Queries:
        q = self._table("test", "/queries")
        alphabet = self._table("test", "/queries/alphabet")
        desc = self.world.description()
        n_out = _n_outcomes(alphabet, desc)
        return Queries(step=q["step"], target=q["target"], n_outcomes=n_out, alphabet=alphabet,
                       description=desc)

    def answers(self) -> np.ndarray:
        return self._table("test", "/truth/answers")["outcome"]


def _n_outcomes(alphabet: Mapping[str, np.ndarray], desc: Mapping[str, Any]) -> int:
    if "outcomes" in alphabet:            # known patches + "novel"
        return int(len(alphabet["outcomes"]) + 1)
    return int(desc["n_outcomes"])


def _file_source(folder: Path) -> TableSource:
    readers: dict[str, LogReader] = {}

    def source(split: str, topic: str):
        if split not in readers:
            readers[split] = LogReader(folder / f"{split}.mcap")
        r = readers[split]
        return r.table(topic) if topic in r.topics else None
    return source


def open_folder(folder: str | Path) -> Dataset:
    """Open a generated instance folder (as written by ``smcbench generate``)."""
    folder = Path(folder)
    manifest = read_manifest(folder)      # its spec is checked by DatasetSpec.from_json
    spec = DatasetSpec.from_json(manifest["spec"])
    try:
        spec.make_world(manifest["seed"])
    except (KeyError, TypeError, ValueError) as exc:
        msg = exc.args[0] if exc.args and isinstance(exc.args[0], str) else str(exc)
        raise VerifyError(f"{folder / 'manifest.json'}: spec does not describe a valid world "
                          f"({msg.splitlines()[0][:160] if msg else type(exc).__name__})") from None
    return Dataset(spec, int(manifest["seed"]), _file_source(folder), path=folder, manifest=manifest)


def load(name_or_path: str | Path, seed: int = 0, overrides: Mapping[str, Any] | None = None,
         root: Path | None = None, generate_missing: bool = True) -> Dataset:
    """Load a standard dataset by name (generating it if needed) or an instance folder by path."""
    p = Path(name_or_path)
    if p.is_dir():
        return open_folder(p)
    spec = resolve(name_or_path, overrides)
    folder = instance_dir(spec, seed, root)
    if generate_missing:
        generate(spec, seed, out=folder)
    elif not (folder / "manifest.json").exists():
        raise SpecError(f"dataset {spec.name!r} seed {seed} is not generated at {folder}")
    return open_folder(folder)


#: the tables a method's inputs are read from; every other table is truth
OBSERVABLE = ("/obs", "/queries", "/queries/alphabet")


def in_memory(spec: DatasetSpec, seed: int, test_seed: int | None = None,
              observable_only: bool = False) -> Dataset:
    """Simulate an instance without writing anything (private-seed evaluation).

    ``observable_only`` keeps only what a method may see; the truth (and the content hash,
    which covers it) is simulated again, from the same seeds, the first time it is asked for:
    while the method runs, no truth exists in this process.
    """
    tables = simulate(spec, seed, test_seed=test_seed)
    if observable_only:
        tables = {split: {t: v for t, v in topics.items() if t in OBSERVABLE}
                  for split, topics in tables.items()}
    full: dict[str, dict] = {} if observable_only else tables

    def complete() -> dict:
        if not full:
            full.update(simulate(spec, seed, test_seed=test_seed))
        return full

    def source(split: str, topic: str):
        if topic in OBSERVABLE:
            return tables[split].get(topic)
        return complete()[split].get(topic)

    def content() -> str:
        return content_sha256({s: table_hash(t) for s, t in complete().items()})
    manifest = {"seed": seed, "spec": spec.to_json()}
    return Dataset(spec, seed, source, manifest=manifest, test_seed=test_seed, content=content)


__all__ = ["Dataset", "load", "open_folder", "in_memory"]
