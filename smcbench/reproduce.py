"""``smcbench reproduce``: rebuild the leaderboard from nothing (or resume where it stands).

It generates every standard dataset instance (checking each against its pinned content hash),
runs every baseline and the reference rows on every instance for every seed in both tracks,
writes the records into ``results/``, and renders ``leaderboard.md``.  A record that already
exists for the same method code hash and dataset content hash is kept, not recomputed; one that
failed is retried.  Runs are independent tasks executed by a ``concurrent.futures`` executor
(threads locally: the work happens in each method's own child process).
"""
from __future__ import annotations

import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .evaluate import REFERENCES, TRACKS, load_spec, run_one
from .generate import generate, instance_dir, read_manifest
from .leaderboard import write_leaderboard
from .methods import MethodSpec, code_hash, resolve_class, scorer_hash
from .records import RecordError, read_record, record_path, write_record
from .spec import DatasetSpec, resolve, standard_names

BASELINES = ("spectral", "markov", "modularity")
SEEDS = (0, 1, 2, 3, 4)

#: the standard datasets shrunk for ``--quick`` (CI): same worlds, tiny sizes
QUICK = {
    "wall": {"train_steps": 24000, "test_steps": 8000, "episode_steps": 4000, "n_queries": 2000,
             "n_walls": 5, "p_env": 0.002},
    "objects": {"grid": 36, "object_size": 10, "min_gap": 2, "train_scenes": 25, "test_scenes": 6,
                "p_background": 0.3, "n_queries": 1000},
    "retina": {"train_scenes": 60, "test_scenes": 40, "n_queries": 500},
}


@dataclass(frozen=True)
class Task:
    method: MethodSpec
    spec: DatasetSpec
    seed: int
    track: str

    def describe(self) -> str:
        return f"{self.spec.name} s{self.seed} {self.track} {self.method.label}"


def _quick_specs() -> list[DatasetSpec]:
    out = []
    for name in ("wall", "objects", "retina", "retina-noise", "wall-sweep-0.1", "wall-sweep-1"):
        world = resolve(name).world
        over = dict(QUICK[world])
        if name.startswith("wall-sweep-"):
            over["p_env"] = resolve(name).params["p_env"]
        out.append(resolve(name, over))
    return out


def _expected_code_hash(method: MethodSpec) -> str:
    return scorer_hash() if method.name in REFERENCES else code_hash(resolve_class(method.name))


def _is_current(path: Path, code: str, content: str) -> bool:
    """A record exists, is intact, succeeded, and was made by this code on this data."""
    if not path.exists():
        return False
    try:
        rec = read_record(path)
    except RecordError:
        return False
    return (rec["status"] == "ok" and rec["method"]["code_sha256"] == code
            and rec["dataset"]["content_sha256"] == content)


def reproduce(results: Path = Path("results"), leaderboard: Path = Path("leaderboard.md"),
              quick: bool = False, jobs: int = 2, force: bool = False,
              methods: tuple[str, ...] = BASELINES, seeds: tuple[int, ...] | None = None,
              readme: Path | None = None,
              progress: Callable[[str], None] | None = None) -> dict[str, int]:
    """Generate, evaluate what is missing, render; return counts of kept/run/failed records."""
    say = progress or (lambda msg: print(msg, file=sys.stderr, flush=True))
    specs = _quick_specs() if quick else [resolve(n) for n in standard_names()]
    seeds = seeds if seeds is not None else ((0,) if quick else SEEDS)
    all_methods = [MethodSpec(m) for m in (*REFERENCES, *methods)]
    codes = {m.name: _expected_code_hash(m) for m in all_methods}
    # 1. data: generate (or find) and check every instance
    content: dict[tuple[str, int], str] = {}
    t0 = time.perf_counter()
    for spec in specs:
        for seed in seeds:
            folder = generate(spec, seed, out=instance_dir(spec, seed))
            content[(spec.name, seed)] = read_manifest(folder)["content_sha256"]
    say(f"[reproduce] {len(content)} dataset instances ready ({time.perf_counter() - t0:.0f} s)")
    # 2. which runs are missing
    tasks, kept = [], 0
    for spec in specs:
        for seed in seeds:
            for track in TRACKS:
                for m in all_methods:
                    probe = {"method": {"name": m.name, "params": m.params, "label": m.label},
                             "dataset": {"name": spec.name, "private_seed": None},
                             "track": track, "seed": seed}
                    path = record_path(results, probe)
                    if not force and _is_current(path, codes[m.name], content[(spec.name, seed)]):
                        kept += 1
                    else:
                        tasks.append(Task(m, spec, seed, track))
    say(f"[reproduce] {kept} records current, {len(tasks)} to run with {jobs} job(s)")
    # 3. run them
    failed = 0
    done = 0
    t0 = time.perf_counter()

    def work(task: Task) -> dict:
        ds = load_spec(task.spec, task.seed)
        cmd = "smcbench reproduce" + (" --quick" if quick else "")
        return run_one(task.method, ds, task.track, task.seed, command=cmd, protect=[results])

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures = {pool.submit(work, t): t for t in tasks}
        for fut in as_completed(futures):
            task = futures[fut]
            rec = fut.result()
            write_record(results, rec)
            done += 1
            if rec["status"] != "ok":
                failed += 1
                note = f"error: {rec['error']['message']}"
            else:
                m = rec["metrics"]
                note = (f"ARI {m['ari']:.3f}" if m.get("ari") is not None else
                        f"VF {m.get('visual_field_accuracy') or 0:.3f}") + f", {m['bits_gained']:+.2f} bits"
            say(f"[{done}/{len(tasks)} {time.perf_counter() - t0:.0f} s] {task.describe()}: {note}")
    write_leaderboard(results, leaderboard, readme=readme, variants=quick)
    say(f"[reproduce] wrote {leaderboard}")
    return {"kept": kept, "run": len(tasks), "failed": failed}
