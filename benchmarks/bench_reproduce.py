"""Where the time of ``smcbench reproduce`` goes: run it (whole or a subset) and print the profile.

    python benchmarks/bench_reproduce.py                         # the full run (slow)
    python benchmarks/bench_reproduce.py --quick                 # the --quick datasets
    python benchmarks/bench_reproduce.py --datasets wall objects-noisy retina --seeds 0
    python benchmarks/bench_reproduce.py --datasets wall --no-precompute   # without the store
    python benchmarks/bench_reproduce.py --sample objects-noisy:0 wall:0   # cProfile, in-process
    python benchmarks/bench_reproduce.py --from-records results/     # a finished run's profile

It runs ``reproduce(force=True)`` into a temporary results folder (never ``results/``), with the
instances in the usual data folder, and prints what the run measured itself:

* **prepare**: generating (or finding) each instance, and the evaluator's precomputation of its
  discretisation (:func:`smcbench.states.precompute_states`);
* per run: **load** (opening the instance), **sandbox** (the method's confined run, start and
  teardown included), inside it **fit** — split into the baselines' own stages **states**
  (discretisation), **graph** and **partition** (CPU seconds, ``stage_*_s``) — and **predict**,
  then **score** (checking and scoring the reply; for the reference rows, making and scoring
  their outputs);
* ``cpu`` (the CPU seconds of the method's whole process tree) and ``fit_cpu`` beside the wall
  seconds: on a loaded machine they are the stable numbers;
* the same per method and per dataset, and a projection to ``--project-seeds`` seeds (default 10)
  on ``--jobs`` workers.

``--from-records DIR`` prints the same profile from records already written (the committed
``results/`` of the last full run: its per-method and per-dataset seconds, without running
anything; the reproduce methods only, not the submissions).  ``--sample`` profiles one
instance's baselines in this process with cProfile (no sandbox) and
prints the functions with the most own time.  Not a timed test: numbers depend on the machine and
its load (CPU seconds are given beside wall seconds where the run measured them).
"""
from __future__ import annotations

import argparse
import cProfile
import collections
import os
import pstats
import resource
import sys
import tempfile
import time
from pathlib import Path

STAGES = ("load_s", "sandbox_s", "cpu_s", "fit_s", "fit_cpu_s", "stage_states_s",
          "stage_graph_s", "stage_partition_s", "predict_s", "score_s")


def _records(root: Path) -> list[dict]:
    from smcbench.records import iter_records
    return [rec for _, rec in iter_records(root)]


def _table(title: str, rows: dict[str, dict[str, float]], cols: tuple[str, ...]) -> None:
    print(f"\n{title}")
    print(f"  {'':32s}" + "".join(f"{c.replace('stage_', '').replace('_s', ''):>11s}" for c in cols))
    for name, row in rows.items():
        print(f"  {name:32s}" + "".join(f"{row.get(c, 0.0):11.1f}" for c in cols))


def cpu_seconds() -> float:
    """CPU seconds (user + system) of this process and of every process it has waited for:
    after a run, its workers and, through them, every method's sandboxed tree."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def profile_records(recs: list[dict], prof: dict, jobs: int, project_seeds: int,
                    cpu_s: float | None = None) -> None:
    """Print the stage profile of a finished run from its records and ``prof``; ``cpu_s``, the
    run's measured CPU seconds, gives the projection that does not depend on the machine's
    load (wall seconds of a shared machine count the other users' time too)."""
    inst = prof.get("instances", {})
    gen = sum(v.get("generate_s", 0.0) for v in inst.values())
    pre = sum(v.get("precompute_s", 0.0) for v in inst.values())
    print(f"\nwall clock: prepare {prof.get('prepare_s', 0):.1f} s, runs {prof.get('runs_s', 0):.1f} s, "
          f"render {prof.get('render_s', 0):.1f} s  ({len(inst)} instances, {len(recs)} records, "
          f"{jobs} workers)")
    print(f"prepare, summed over instances: generate {gen:.1f} s, precompute {pre:.1f} s")
    totals: dict[str, float] = collections.defaultdict(float)
    by_method: dict[str, dict[str, float]] = collections.defaultdict(lambda: collections.defaultdict(float))
    by_dataset: dict[str, dict[str, float]] = collections.defaultdict(lambda: collections.defaultdict(float))
    seeds: dict[str, set] = collections.defaultdict(set)
    per_pair: dict[tuple[str, str], float] = collections.defaultdict(float)
    for r in recs:
        t, m, d = r["timing"], r["method"]["name"], r["dataset"]["name"]
        seeds[d].add(r["seed"])
        cost = (t.get("load_s") or 0.0) + (t.get("sandbox_s") or 0.0) + (t.get("score_s") or 0.0)
        per_pair[(d, m)] += cost
        for key in STAGES:
            v = t.get(key) or 0.0
            totals[key] += v
            by_method[m][key] += v
            by_dataset[d][key] += v
        by_method[m]["total"] += cost
        by_dataset[d]["total"] += cost
        by_method[m]["runs"] += 1
        by_dataset[d]["runs"] += 1
    cols = ("runs", "total", *STAGES)
    _table("seconds by stage, all runs (total = load + sandbox + score; fit, states..predict lie "
           "inside sandbox)", {"all": {**totals, "runs": len(recs),
                                       "total": sum(by_method[m]["total"] for m in by_method)}}, cols)
    _table("by method", dict(sorted(by_method.items(), key=lambda kv: -kv[1]["total"])), cols)
    _table("by dataset", dict(sorted(by_dataset.items(), key=lambda kv: -kv[1]["total"])), cols)
    # projection: every (dataset, method) at project_seeds seeds, the instances' preparation too
    per_seed_runs = sum(per_pair[p] / max(len(seeds[p[0]]), 1) for p in per_pair)
    per_seed_prep = (gen + pre) / max(len(inst), 1) * len(seeds)
    projected = (per_seed_runs + per_seed_prep) * project_seeds / jobs
    print(f"\nprojected for {project_seeds} seeds of these datasets on {jobs} workers (perfect "
          f"sharing of the workers, render excluded): {projected:.0f} s = {projected / 60:.1f} min")
    if cpu_s is not None and seeds:
        n_seeds = max(len(v) for v in seeds.values())
        per_seed = cpu_s / n_seeds
        print(f"CPU seconds of the whole run (every worker and sandbox): {cpu_s:.0f} s = "
              f"{cpu_s / max(len(recs), 1):.2f} s per record; projected for {project_seeds} seeds "
              f"on {jobs} cores: {per_seed * project_seeds / jobs:.0f} s = "
              f"{per_seed * project_seeds / jobs / 60:.1f} min")


def sample(targets: list[str], top: int) -> None:
    """cProfile the baselines on ``name:seed`` instances in this process (no sandbox)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from baselines.markov import MarkovClustering
    from baselines.modularity import Modularity
    from baselines.spectral import Spectral
    from smcbench.dataset import open_folder
    from smcbench.generate import generate_here
    from smcbench.spec import resolve
    for target in targets:
        name, _, seed = target.partition(":")
        seed = int(seed or 0)
        ds = open_folder(generate_here(resolve(name), seed))
        train, test = ds.observations("train"), ds.observations("test")
        k = ds.world.n_contingencies
        for cls in (Spectral, MarkovClustering, Modularity):
            for kk in (k, None):
                pr = cProfile.Profile()
                c0 = time.process_time()
                pr.enable()
                est = cls(seed=seed, n_contingencies=kk).fit(train)
                est.predict(train), est.predict(test)
                pr.disable()
                stages = ", ".join(f"{s} {v:.2f}" for s, v in getattr(est, "stage_seconds_", {}).items())
                print(f"\n{name} s{seed} {cls.__name__} k={kk}: {time.process_time() - c0:.2f} CPU s "
                      f"({stages})")
                pstats.Stats(pr).sort_stats("tottime").print_stats(top)


def from_records(root: Path, jobs: int, project_seeds: int,
                 methods: list[str] | None = None) -> int:
    """Print the profile of the records under ``root`` made by ``smcbench reproduce`` (the
    reference rows and ``methods``, default the reproduce baselines); 1 if there are none."""
    if not root.is_dir():
        print(f"--from-records {root}: not a folder", file=sys.stderr)
        return 1
    from smcbench.reproduce import BASELINES
    wanted = set(methods if methods is not None else BASELINES)
    recs = [r for r in _records(root) if r["method"].get("reference") or r["method"]["name"] in wanted]
    if not recs:
        print(f"--from-records {root}: no reproduce records there", file=sys.stderr)
        return 1
    print(f"{len(recs)} records of {root} (the run's own preparation is not in records)")
    profile_records(recs, {}, jobs, project_seeds)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the --quick datasets (tiny sizes)")
    ap.add_argument("--datasets", nargs="*", help="standard datasets to run (default: all)")
    ap.add_argument("--seeds", nargs="*", type=int, help="seeds (default: reproduce's)")
    ap.add_argument("--methods", nargs="*", help="baselines (default: reproduce's)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", help="results folder (default: a temporary one, removed after)")
    ap.add_argument("--no-precompute", action="store_true",
                    help="turn the evaluator's precomputed store off (the 'before' profile)")
    ap.add_argument("--project-seeds", type=int, default=10)
    ap.add_argument("--sample", nargs="*", metavar="NAME:SEED",
                    help="cProfile the baselines on these instances in-process instead")
    ap.add_argument("--top", type=int, default=12)
    ap.add_argument("--from-records", metavar="DIR", type=Path,
                    help="print the profile of the records in DIR (e.g. results/) instead of running")
    args = ap.parse_args(argv)
    if args.from_records is not None:
        return from_records(args.from_records, args.jobs, args.project_seeds, args.methods)
    import logging
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    if args.no_precompute:
        os.environ["SMCBENCH_PRECOMPUTED"] = ""
    if args.sample:
        sample(args.sample, args.top)
        return 0
    from smcbench.reproduce import BASELINES, reproduce
    tmp = tempfile.TemporaryDirectory(prefix="bench-reproduce-") if args.out is None else None
    root = Path(args.out) if args.out else Path(tmp.name)
    prof: dict = {}
    c0 = cpu_seconds()
    t0 = time.perf_counter()
    counts = reproduce(root / "results", root / "leaderboard.md", quick=args.quick, jobs=args.jobs,
                       force=True, methods=tuple(args.methods) if args.methods is not None else BASELINES,
                       seeds=tuple(args.seeds) if args.seeds else None,
                       datasets=tuple(args.datasets) if args.datasets else None, profile=prof)
    total = time.perf_counter() - t0
    cpu = cpu_seconds() - c0
    print(f"reproduce: {counts} in {total:.1f} s ({cpu:.0f} CPU s)")
    profile_records(_records(root / "results"), prof, args.jobs, args.project_seeds, cpu)
    if tmp is not None:
        tmp.cleanup()
    return 0 if counts["failed"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
