"""``smcbench reproduce``: rebuild the leaderboard from nothing (or resume where it stands).

It generates every standard dataset instance (checking each against its pinned content hash),
runs every baseline and the reference rows on every instance for every seed in both tracks,
writes the records into ``results/``, and renders ``leaderboard.md``.  A record that already
exists for the same method code hash and dataset content hash is kept, not recomputed; one that
failed is retried.  Instances and runs are independent tasks executed by a
``concurrent.futures`` executor (:mod:`smcbench.executors`): local processes by default, or the
workers of a Dask cluster; each worker generates the instances it uses, and the records come
back here, where each is written once.
"""
from __future__ import annotations

import logging
import time
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from . import executors as ex
from . import progress
from .evaluation import tasks as tk
from .evaluate import REFERENCES, TRACKS, run_line
from .leaderboard import write_leaderboard
from .methods import MethodSpec
from .evaluation import sandbox
from .evaluation.confinement import protect_self, remove_stale_cgroups
from .files import remove_stale_temporaries
from .records import Record, is_current, record_path, write_record
from .spec import DatasetSpec, resolve, standard_names
from .worlds import WORLDS

logger = logging.getLogger(__name__)

BASELINES = ("spectral", "markov", "modularity")
#: OGB's rule: every standard dataset and track is run on ten seeds
SEEDS = tuple(range(10))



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
        # the standard datasets shrunk for --quick (CI): each world's tiny sizes, except where
        # the dataset sets a parameter of its own (a sweep point's p_env stays the sweep's)
        spec = resolve(name)
        world = WORLDS[spec.world]
        defaults = world().params()
        own = {k for k, v in spec.params.items() if v != defaults.get(k)}
        out.append(resolve(name, {k: v for k, v in world.quick_overrides.items() if k not in own}))
    return out



def reproduce(results: Path = Path("results"), leaderboard: Path = Path("leaderboard.md"),
              quick: bool = False, jobs: int = 2, force: bool = False,
              methods: tuple[str, ...] = BASELINES, seeds: tuple[int, ...] | None = None,
              readme: Path | None = None, cards: Path | None = None,
              executor: str | Executor = "process",
              scheduler: str | None = None, datasets: tuple[str, ...] | None = None,
              profile: dict | None = None) -> dict[str, int]:
    """Generate, evaluate what is missing, render; return counts of kept/run/failed records.

    ``datasets`` limits the run to these standard datasets (by name); ``profile``, if given, is
    filled with the seconds of each stage (``prepare_s``, ``runs_s``, ``render_s``) and, per
    instance, its generation and precomputation (``instances``), for
    ``benchmarks/bench_reproduce.py``.

    ``executor``: ``"process"`` (``jobs`` local processes), ``"thread"``, ``"dask"`` (the workers
    of the cluster whose scheduler is at ``scheduler``), or an ``Executor`` given as is.
    Progress goes to the ``smcbench`` loggers (:mod:`smcbench.progress`).
    """
    protect_self()
    remove_stale_cgroups()
    pool = executor if isinstance(executor, Executor) else ex.make_executor(executor, jobs, scheduler)
    sandbox.resume()
    try:
        for warning in getattr(pool, "warnings", []):
            logger.warning(f"[reproduce] warning: {warning}")
        return _reproduce_on(pool, results, leaderboard, quick, force, methods, seeds, readme,
                             cards, datasets, {} if profile is None else profile)
    except KeyboardInterrupt:
        ex.stop(pool)             # the runs in progress end now, their methods' trees killed
        raise
    finally:
        if pool is not executor:
            pool.shutdown(wait=True, cancel_futures=True)


def _reproduce_on(pool: Executor, results: Path, leaderboard: Path, quick: bool, force: bool,
                  methods: tuple[str, ...], seeds: tuple[int, ...] | None,
                  readme: Path | None, cards: Path | None = None,
                  datasets: tuple[str, ...] | None = None,
                  profile: dict | None = None) -> dict[str, int]:
    profile = {} if profile is None else profile
    specs = _quick_specs() if quick else [resolve(n) for n in standard_names()]
    if datasets is not None:
        unknown = sorted(set(datasets) - {s.name for s in specs})
        if unknown:
            raise ValueError(f"not a standard dataset: {', '.join(unknown)}")
        specs = [s for s in specs if s.name in datasets]
    seeds = seeds if seeds is not None else ((0,) if quick else SEEDS)
    all_methods = [MethodSpec(m) for m in (*REFERENCES, *methods)]
    codes = {m.name: tk.method_code_hash(m.name) for m in all_methods}
    where = ex.executor_label(pool)
    # 1. data: generate (or find) and check every instance, where the runs will use it
    content: dict[tuple[str, int], str] = {}
    instances = [(spec, seed) for spec in specs for seed in seeds]
    unprepared = 0
    t0 = time.perf_counter()
    logger.info(f"[reproduce] preparing {len(instances)} dataset instances on {where} "
                f"(generated where missing)")
    with progress.bar(len(instances), "instances") as bar:
        for n, (i, info, exc) in enumerate(ex.completed(
                pool, tk.prepare_instance, [tk.instance_task(s, seed) for s, seed in instances]), 1):
            spec, seed = instances[i]
            bar.update()
            if exc is not None:
                unprepared += 1
                logger.error(f"[reproduce] error: {spec.name} s{seed}: {tk.one_line(exc)}")
                continue
            content[(spec.name, seed)] = info["content_sha256"]
            profile.setdefault("instances", {})[f"{spec.name} s{seed}"] = {
                k: info[k] for k in ("generate_s", "precompute_s") if k in info}
            logger.info(f"[{n}/{len(instances)} {time.perf_counter() - t0:.0f} s] {spec.name} "
                        f"s{seed} ready")
            if info["pinned"] and info["pinned"] != info["content_sha256"]:
                logger.warning(
                    f"[reproduce] warning: {spec.name} s{seed} on {info['host']}: content "
                    f"{info['content_sha256'][:16]} differs from the pinned {info['pinned'][:16]} "
                    f"(other numpy/CPU?); results will not match the leaderboard's instances")
    profile["prepare_s"] = time.perf_counter() - t0
    logger.info(f"[reproduce] {len(content)} dataset instances ready "
                f"({time.perf_counter() - t0:.0f} s)")
    # 2. which runs are missing
    tasks, kept, skipped = [], 0, 0
    for spec in specs:
        for seed in seeds:
            for m in all_methods:             # a method's two tracks one after the other
                for track in TRACKS:
                    if (spec.name, seed) not in content:
                        skipped += 1
                        continue
                    probe = {"method": {"name": m.name, "params": m.params, "label": m.label},
                             "dataset": {"name": spec.name, "private_seed": None},
                             "track": track, "seed": seed}
                    path = record_path(results, probe)
                    if not force and is_current(path, codes[m.name], content[(spec.name, seed)],
                                                spec.overrides, spec.version):
                        kept += 1
                    else:
                        tasks.append(Task(m, spec, seed, track))
    logger.info(f"[reproduce] {kept} records current, {len(tasks)} to run on {where}")
    # 3. run them; the records come back here and are written once each
    cmd = "smcbench reproduce" + (" --quick" if quick else "")
    Path(results).mkdir(parents=True, exist_ok=True)
    for folder in [Path(results), *Path(results).iterdir()]:
        if folder.is_dir():
            remove_stale_temporaries(folder)      # left by a reproduce that was killed
    described = [tk.run_description(t.method, t.spec, t.seed, [t.track],
                                    code_sha256=codes[t.method.name],
                                    content_sha256=content[(t.spec.name, t.seed)], command=cmd)
                 for t in tasks]
    # one task per instance: its runs share the instance's loading and the evaluator's scoring
    # prerequisites in one worker (each method still alone in its own sandbox)
    groups: dict[tuple[str, int], list[int]] = {}
    for i, t in enumerate(tasks):
        groups.setdefault((t.spec.name, t.seed), []).append(i)
    members = list(groups.values())
    failed = skipped
    done = 0
    t0 = time.perf_counter()
    with progress.bar(len(tasks), "runs") as bar:
        for g, recs, exc in ex.completed(pool, tk.run_group,
                                         [{"runs": [described[i] for i in m]} for m in members]):
            if exc is not None:
                recs = [r for i in members[g] for r in tk.failure_records(described[i],
                                                                          tk.one_line(exc))]
            for rec in recs:
                write_record(results, rec)
                done += 1
                bar.update()
                typed = Record.from_dict(rec)
                if not typed.ok:
                    failed += 1
                    note = (f"{typed.dataset.name} s{typed.seed} {typed.track} "
                            f"{typed.method.label}: error: "
                            f"{typed.error.message if typed.error else ''}")
                else:
                    note = run_line(rec)
                logger.info(f"[{done}/{len(tasks)} {time.perf_counter() - t0:.0f} s] {note}")
    profile["runs_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    if skipped:
        logger.error(f"[reproduce] {skipped} runs not attempted: {unprepared} instance(s) could "
                     f"not be prepared")
    write_leaderboard(results, leaderboard, readme=readme, variants=quick)
    if cards is not None:                 # the dataset cards show the same records
        from .records import load
        from .site import write_cards
        write_cards(load(results), cards)
        logger.info(f"[reproduce] wrote the dataset cards in {cards}")
    logger.info(f"[reproduce] wrote {leaderboard}")
    profile["render_s"] = time.perf_counter() - t0
    return {"kept": kept, "run": len(tasks), "failed": failed}
