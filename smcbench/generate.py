"""Generate, write and verify dataset instances: a folder of one MCAP log per split + manifest.

Seeding: ``SeedSequence(seed)`` spawns three streams, for the world's shared setup, the train
split and the test split (whose child stream draws the queries).  A private evaluation seed
replaces only the test stream, so a private test split shares the world (objects, backgrounds)
with the public train split.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import socket
import sys
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from .version import __version__
from .logs import LogError, LogReader, file_sha256
from .logs.writer import FORMAT_VERSION, LogWriter, temporary_path
from .spec import DatasetSpec
from .worlds import OBS_COLUMNS
from .worlds.base import Rollout, concat_columns

SPLITS = ("train", "test")
#: topic -> protobuf message name (suffix); ``/obs`` and ``/queries*`` are what methods may see
TOPICS = {
    "/obs": "Observations",
    "/truth": "Truth",
    "/truth/episodes": "EpisodeTruth",
    "/truth/static": "StaticTruth",
    "/truth/setup": "SetupTruth",
    "/queries": "Queries",
    "/queries/alphabet": "QueryAlphabet",
    "/truth/answers": "Answers",
}
QUERY_COLUMNS = ("step", "target")


def data_dir() -> Path:
    """Where dataset instances live: ``$SMCBENCH_DATA`` or ``~/.cache/smcbench``."""
    return Path(os.environ.get("SMCBENCH_DATA", "~/.cache/smcbench")).expanduser()


def instance_dir(spec: DatasetSpec, seed: int, root: Path | None = None) -> Path:
    return (root or data_dir()) / f"{spec.instance_name}-s{seed}"


def _streams(seed: int, test_seed: int | None):
    world_ss, train_ss, test_ss = np.random.SeedSequence(seed).spawn(3)
    if test_seed is not None:
        test_ss = np.random.SeedSequence([test_seed, 0x5EC12E7])  # private stream
    test_roll_ss, query_ss = test_ss.spawn(2)
    return world_ss, train_ss, test_roll_ss, query_ss


def _split_blocks(world, setup, split: str, rng: np.random.Generator,
                  kept: list[Rollout] | None) -> Iterator[dict[str, dict[str, np.ndarray]]]:
    """Topic -> columns per block of one split; keeps in ``kept`` what the queries will read."""
    needs = None if world.query_needs is None else world.query_needs.get(split, ())
    for roll in world.rollout_batches(setup, split, rng):
        tables = {"/obs": {c: roll.obs[c] for c in OBS_COLUMNS}, "/truth": roll.truth}
        if roll.episode_truth:
            tables["/truth/episodes"] = roll.episode_truth
        yield tables
        if kept is None:
            continue
        if needs is None:
            kept.append(roll)
        else:
            part = {"obs": {}, "truth": {}, "episode_truth": {}}
            for item in needs:
                where, col = item.split(".", 1)
                part[where][col] = getattr(roll, where)[col]
            kept.append(Rollout(obs=part["obs"], truth=part["truth"], episode_truth=part["episode_truth"]))


def _query_tables(qs) -> dict[str, dict[str, np.ndarray]]:
    out = {"/queries": {c: qs.inputs[c] for c in QUERY_COLUMNS}}
    alphabet = {k: v for k, v in qs.inputs.items() if k not in QUERY_COLUMNS}
    if alphabet:
        out["/queries/alphabet"] = alphabet
    out["/truth/answers"] = qs.answers
    return out


def stream(spec: DatasetSpec, seed: int, sink: Callable[[str, str, dict[str, np.ndarray]], None],
           test_seed: int | None = None, progress: Callable[[str], None] | None = None) -> None:
    """Run the world for both splits, passing each block to ``sink(split, topic, columns)``.

    Seeding: ``SeedSequence(seed)`` spawns the world's shared setup, the train split and the
    test split (whose child streams draw the test rollout and the queries).  A split is
    simulated block by block (:meth:`World.rollout_batches`) and only the columns its queries
    read are kept, so a long split never sits in memory whole.
    """
    say = progress or (lambda msg: None)
    world = spec.make_world(seed)
    world_ss, train_ss, test_roll_ss, query_ss = _streams(seed, test_seed)
    setup = world.setup(np.random.default_rng(world_ss))
    static = world.static_truth()
    hidden_setup = world.setup_truth(setup)
    kept: dict[str, list[Rollout]] = {}
    for split, ss in (("train", train_ss), ("test", test_roll_ss)):
        say(f"simulating {split} split")
        needs = world.query_needs
        kept[split] = [] if needs is None or split in needs else None
        for tables in _split_blocks(world, setup, split, np.random.default_rng(ss), kept[split]):
            for topic, cols in tables.items():
                sink(split, topic, cols)
        if static:
            sink(split, "/truth/static", static)
        if hidden_setup:
            sink(split, "/truth/setup", hidden_setup)
    say("drawing prediction queries")
    train = Rollout.concat(kept["train"]) if kept["train"] else None
    test = Rollout.concat(kept["test"])
    del kept
    qs = world.queries(setup, train, test, np.random.default_rng(query_ss))
    for topic, cols in _query_tables(qs).items():
        sink("test", topic, cols)


def simulate(spec: DatasetSpec, seed: int, test_seed: int | None = None,
             progress: Callable[[str], None] | None = None) -> dict[str, dict[str, dict[str, np.ndarray]]]:
    """Run the world for both splits; return split -> topic -> columns (all in memory)."""
    parts: dict[str, dict[str, list[dict[str, np.ndarray]]]] = {s: {} for s in SPLITS}
    stream(spec, seed, lambda split, topic, cols: parts[split].setdefault(topic, []).append(cols),
           test_seed=test_seed, progress=progress)
    return {split: {t: concat_columns(blocks) for t, blocks in topics.items()}
            for split, topics in parts.items()}


def package_versions(packages: tuple[str, ...], absent: str | None = None) -> dict[str, str]:
    """smcbench's version and those of ``packages`` (missing ones as ``absent``, or left out)."""
    out = {"smcbench": __version__}
    for pkg in packages:
        try:
            out[pkg] = importlib_metadata.version(pkg)
        except importlib_metadata.PackageNotFoundError:
            if absent is not None:
                out[pkg] = absent
    return out


def content_sha256(split_hashes: dict[str, str]) -> str:
    h = hashlib.sha256()
    for split in sorted(split_hashes):
        h.update(f"{split}:{split_hashes[split]}\n".encode())
    return h.hexdigest()


def generate(spec: DatasetSpec, seed: int = 0, out: Path | None = None, force: bool = False,
             progress: Callable[[str], None] | None = None) -> Path:
    """Generate one instance into its folder (resuming: a complete, valid instance is kept).

    Logs are written under temporary names and renamed; the manifest is written last, so a
    folder without a manifest (or with one whose files do not match) is never taken as complete.
    """
    say = progress or (lambda msg: None)
    folder = Path(out) if out is not None else instance_dir(spec, seed)
    if not force and _complete(folder, spec, seed):
        say(f"already complete: {folder}")
        return folder
    folder.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(folder)
    world = spec.make_world(seed)
    description = json.dumps(world.description(), sort_keys=True)
    names = {topic: f"smcbench.{spec.world}.{message}" for topic, message in TOPICS.items()}
    logs = {split: LogWriter(folder / f"{split}.mcap", names) for split in SPLITS}
    episodes = {split: _EpisodeCounter() for split in SPLITS}

    def sink(split: str, topic: str, cols: dict[str, np.ndarray]) -> None:
        logs[split].append(topic, cols)
        if topic == "/obs":
            episodes[split].add(cols["episode"])
    try:
        stream(spec, seed, sink, progress=say)
        files, splits = {}, {}
        for split in SPLITS:
            say(f"writing {split}.mcap")
            log = logs[split]
            n_steps = log.rows["/obs"]
            meta = {"spec": json.dumps(spec.to_json(), sort_keys=True), "seed": str(seed),
                    "split": split, "n_steps": str(n_steps), "description": description}
            digest = log.close(meta)
            path = folder / f"{split}.mcap"
            files[f"{split}.mcap"] = {"sha256": digest, "bytes": path.stat().st_size}
            splits[split] = {"steps": int(n_steps), "episodes": episodes[split].count,
                             "content_sha256": LogReader(path).content_hash()}
            if split == "test":
                splits[split]["queries"] = int(log.rows["/queries"])
    finally:
        for log in logs.values():
            if log.digest is None:
                log.abort()
    total = content_sha256({s: splits[s]["content_sha256"] for s in SPLITS})
    expected = spec.content_sha256.get(str(seed))
    matches = None if not expected else expected == total
    if matches is False:
        # not an error: another CPU or numpy build may round a last bit differently; the
        # leaderboard only accepts records whose content matches the pinned hash
        print(f"smcbench: warning: dataset {spec.name!r} seed {seed}: content {total[:16]} "
              f"differs from the pinned {expected[:16]} (other numpy/CPU?); results will not "
              f"match the leaderboard's instances", file=sys.stderr)
    manifest = {
        "dataset": spec.name, "version": spec.version, "seed": seed,
        "format_version": FORMAT_VERSION,
        "instance": folder.name, "spec": spec.to_json(),
        "versions": package_versions(("mcap", "zstandard", "numpy", "protobuf", "scikit-learn"),
                                     absent="absent"), "files": files, "splits": splits,
        "content_sha256": total, "matches_pinned_hash": matches,
    }
    _write_json_atomic(folder / "manifest.json", manifest)
    return folder


class _EpisodeCounter:
    """Distinct episode ids of a split seen block by block (ids may repeat across blocks)."""

    def __init__(self) -> None:
        self.seen: set[int] = set()

    def add(self, episode: np.ndarray) -> None:
        self.seen.update(np.unique(episode).tolist())

    @property
    def count(self) -> int:
        return len(self.seen)


_TEMPORARY = re.compile(r"\.(\d+)(?:@(.*))?\.tmp$")


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """Delete temporary files (``.NAME.PID@HOST.tmp``) left by writers of this machine that no
    longer run; another host's are left alone (its writer may be alive)."""
    removed = []
    here = socket.gethostname()
    for tmp in Path(folder).glob(".*.tmp"):
        m = _TEMPORARY.search(tmp.name)
        if not m or (m.group(2) is not None and m.group(2) != here):
            continue
        pid = int(m.group(1))
        if pid != os.getpid() and not _alive(pid):
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _write_json_atomic(path: Path, obj: dict) -> None:
    tmp = temporary_path(path)
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


#: the files an instance folder holds besides its manifest: exactly one log per split
EXPECTED_FILES = tuple(f"{split}.mcap" for split in SPLITS)
_HEX64 = re.compile(r"[0-9a-f]{64}")


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True)


def read_manifest(folder: Path) -> dict:
    """The manifest of an instance folder, checked for structure (not yet against the logs).

    Every field the package reads is checked for its type, the file list must name exactly
    the expected split logs (no other names, nothing outside the folder), and the total
    content hash must be the one of the splits' hashes; anything else is a one-line
    :class:`VerifyError` naming the manifest.
    """
    path = Path(folder) / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise VerifyError(f"{path}: no manifest (generation incomplete?)") from None
    except (OSError, ValueError) as exc:
        raise VerifyError(f"{path}: unreadable manifest ({_one_line(exc)})") from None
    _check_manifest(path, manifest)
    return manifest


def _one_line(exc: BaseException) -> str:
    return (str(exc).splitlines() or [type(exc).__name__])[0][:200]


def _check_manifest(path: Path, m) -> None:
    def fail(msg: str):
        raise VerifyError(f"{path}: {msg}")

    def is_int(x) -> bool:
        return isinstance(x, int) and not isinstance(x, bool) and x >= 0

    def is_hex(x) -> bool:
        return isinstance(x, str) and _HEX64.fullmatch(x) is not None

    if not isinstance(m, dict):
        fail("a manifest must be a JSON object")
    for key in ("files", "splits", "spec", "seed", "content_sha256"):
        if key not in m:
            fail(f"manifest lacks field {key!r}")
    if not is_int(m["seed"]):
        fail(f"field 'seed' must be a non-negative integer, not {m['seed']!r:.40}")
    if not is_hex(m["content_sha256"]):
        fail("field 'content_sha256' must be a SHA-256 in hex")
    spec = m["spec"]
    if not isinstance(spec, dict):
        fail("field 'spec' must be an object")
    for key in ("name", "version", "world"):
        if not isinstance(spec.get(key), str):
            fail(f"field 'spec' lacks a string {key!r}")
    for key in ("params", "evaluation", "overrides", "per_seed"):
        if not isinstance(spec.get(key, {}), dict):
            fail(f"field 'spec.{key}' must be an object")
    from .worlds import WORLDS
    if spec["world"] not in WORLDS:
        fail(f"unknown world {spec['world']!r:.40}")
    files = m["files"]
    if not isinstance(files, dict):
        fail("field 'files' must be an object")
    for name in files:
        if "/" in name or "\\" in name or name in ("", ".", "..") or name.startswith("."):
            fail(f"manifest names a file outside the folder or hidden: {name!r:.80}")
    if sorted(files) != sorted(EXPECTED_FILES):
        fail(f"manifest lists files {sorted(files)!r:.120}, expected exactly "
             f"{' and '.join(EXPECTED_FILES)}")
    for name, info in files.items():
        if not isinstance(info, dict) or not is_hex(info.get("sha256")) or not is_int(info.get("bytes")):
            fail(f"entry {name!r} of field 'files' needs a hex 'sha256' and an integer 'bytes'")
    splits = m["splits"]
    if not isinstance(splits, dict):
        fail("field 'splits' must be an object")
    if sorted(splits) != sorted(SPLITS):
        fail(f"manifest lists splits {sorted(splits)!r:.120}, expected exactly {' and '.join(SPLITS)}")
    for split, info in splits.items():
        if not isinstance(info, dict) or not is_hex(info.get("content_sha256")):
            fail(f"split {split!r} needs a hex 'content_sha256'")
        for key in ("steps", "episodes") + (("queries",) if split == "test" else ()):
            if not is_int(info.get(key)):
                fail(f"split {split!r} needs an integer {key!r}")
    if content_sha256({s: splits[s]["content_sha256"] for s in SPLITS}) != m["content_sha256"]:
        fail("field 'content_sha256' is not the hash of its splits' content hashes")


def _standard_spec(path: Path, manifest: dict) -> DatasetSpec | None:
    """The standard dataset (with the manifest's overrides) the manifest claims, or None for a
    spec of another name; refuses a manifest whose spec is not exactly that dataset's."""
    from .spec import SpecError, resolve, standard_names
    raw = manifest["spec"]
    name = raw["name"]
    if name not in standard_names():
        return None
    try:
        spec = resolve(name, raw.get("overrides") or None)
    except SpecError as exc:
        raise VerifyError(f"{path}: spec is no valid variant of dataset {name!r} ({_one_line(exc)})") from None
    if _canonical(spec.to_json()) != _canonical(raw):
        raise VerifyError(f"{path}: spec differs from dataset {name!r} "
                          f"{'with its overrides' if spec.overrides else 'v' + spec.version}")
    return spec


def _check_logs(folder: Path, manifest: dict, deep: bool) -> None:
    """Each expected log against the manifest: size, SHA-256, its own metadata (spec, seed,
    split and steps) and, if ``deep``, its decoded content hash."""
    spec_json = _canonical(manifest["spec"])
    for split in SPLITS:
        name = f"{split}.mcap"
        path = folder / name
        info = manifest["files"][name]
        if not path.is_file():
            raise VerifyError(f"{path}: missing")
        size = path.stat().st_size
        if size != info["bytes"]:
            raise VerifyError(f"{path}: {size} bytes, the manifest says {info['bytes']}")
        if file_sha256(path) != info["sha256"]:
            raise VerifyError(f"{path}: SHA-256 does not match the manifest")
        try:
            log = LogReader(path)
            meta = log.metadata
            if _canonical(log.spec()) != spec_json:
                raise VerifyError(f"{path}: the log's spec differs from the manifest's")
            if meta.get("seed") != str(manifest["seed"]):
                raise VerifyError(f"{path}: the log is of seed {meta.get('seed')!r:.40}, the manifest "
                                  f"says {manifest['seed']}")
            if meta.get("split") != split:
                raise VerifyError(f"{path}: the log holds split {meta.get('split')!r:.40}, "
                                  f"expected {split!r}")
            steps = manifest["splits"][split]["steps"]
            if log.n_steps() != steps:
                raise VerifyError(f"{path}: the log holds {log.n_steps()} steps, the manifest says {steps}")
            digest = log.content_hash() if deep else None
        except LogError as exc:
            raise VerifyError(str(exc)) from None
        if deep and digest != manifest["splits"][split]["content_sha256"]:
            raise VerifyError(f"{path}: decoded content does not match the manifest's hash")


def _check_pinned(path: Path, manifest: dict, spec: DatasetSpec | None) -> None:
    pinned = spec.content_sha256.get(str(manifest["seed"])) if spec is not None else None
    if pinned and manifest["content_sha256"] != pinned:
        raise VerifyError(f"{path}: content {manifest['content_sha256'][:16]} differs from the "
                          f"pinned hash of dataset {spec.name!r} seed {manifest['seed']}")


def _complete(folder: Path, spec: DatasetSpec, seed: int) -> bool:
    """Whether a folder already holds this instance: the manifest is this spec's and seed's,
    and the logs' files, metadata and decoded content match it (and the pinned hash, for a
    standard dataset); anything else regenerates."""
    folder = Path(folder)
    try:
        m = read_manifest(folder)
        if (_canonical(m["spec"]) != _canonical(spec.to_json()) or m["seed"] != seed
                or m.get("format_version") != FORMAT_VERSION):
            return False
        _check_pinned(folder / "manifest.json", m, spec)
        _check_logs(folder, m, deep=True)
    except VerifyError:
        return False
    return True


class VerifyError(ValueError):
    """A dataset folder whose files do not match its manifest; names the file."""


def verify(folder: str | os.PathLike, deep: bool = True) -> dict:
    """Check a dataset folder against what it must contain, not what its manifest says.

    The manifest must be well formed and list exactly the split logs; for a standard dataset
    its spec must be that dataset's (with its overrides) and its content hash the pinned one
    of its seed.  Each log must have the manifest's size and SHA-256 and carry the manifest's
    spec, seed and split in its own metadata.  With ``deep`` (the default) each log's tables
    are decoded and hashed and must match the manifest's content hashes: only deep
    verification proves the content.  ``deep=False`` (``smcbench verify --quick``) checks the
    structure, each file's SHA-256 against the manifest and the logs' metadata, so it detects
    damage to the files but takes the manifest's content hashes on trust.

    Returns the manifest; raises :class:`VerifyError` naming the first file at fault.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise VerifyError(f"{folder}: not a dataset folder")
    manifest = read_manifest(folder)
    path = folder / "manifest.json"
    spec = _standard_spec(path, manifest)
    _check_logs(folder, manifest, deep)
    _check_pinned(path, manifest, spec)
    return manifest


def stderr_progress(prefix: str) -> Callable[[str], None]:
    def say(msg: str) -> None:
        print(f"[{prefix}] {msg}", file=sys.stderr, flush=True)
    return say
