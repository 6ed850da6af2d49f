"""Command-line commands of the evaluation side: evaluate (and, later, leaderboard, reproduce).

Parsing and printing only; the work is in :mod:`smcbench.evaluate` and friends.
"""
from __future__ import annotations

import argparse
import json
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np


def _fmt(values: list[float | None], digits: int = 3) -> str:
    vals = [v for v in values if v is not None]
    if not vals:
        return "-"
    if len(vals) == 1:
        return f"{vals[0]:.{digits}f}"
    return f"{np.mean(vals):.{digits}f} ± {np.std(vals):.{digits}f}"


def summary_table(records: list[dict]) -> str:
    """Mean ± std over seeds per (dataset, track, method) of the main metrics."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault((r["dataset"]["name"], r["track"], r["method"]["label"]), []).append(r)
    head = ("dataset", "track", "method", "seeds", "ARI", "AMI", "NLL nats", "bits gained",
            "VF acc", "fit s", "errors")
    rows = [head]
    for (ds, track, label), recs in sorted(groups.items()):
        ok = [r for r in recs if r["status"] == "ok"]
        get = lambda key: [r["metrics"].get(key) for r in ok]  # noqa: E731
        rows.append((ds, track, label, str(len(recs)), _fmt(get("ari")), _fmt(get("ami")),
                     _fmt(get("nll_nats")), _fmt(get("bits_gained")),
                     _fmt(get("visual_field_accuracy")),
                     _fmt([r["timing"].get("fit_s") for r in ok], 1),
                     str(len(recs) - len(ok))))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)


def _executor_options(args: argparse.Namespace, default_jobs: int) -> dict:
    """``--executor``, ``--jobs``, ``--scheduler`` as keyword arguments (checked by
    :func:`smcbench.executors.make_executor`, but for an explicit ``--jobs`` with dask)."""
    if args.executor == "dask" and args.jobs is not None:
        from .cli import CLIError
        raise CLIError("--jobs does not apply to --executor dask: the cluster's workers set the "
                       "parallelism (dask worker ... --nworkers N)")
    return {"executor": args.executor, "jobs": default_jobs if args.jobs is None else args.jobs,
            "scheduler": args.scheduler}


@contextmanager
def _executor_errors():
    """Executor errors (no dask, unreachable scheduler) as one-line CLI errors."""
    from .cli import CLIError
    from .executors import ExecutorError, TaskError
    try:
        yield
    except (ExecutorError, TaskError) as exc:
        raise CLIError(str(exc)) from None


def cmd_evaluate(args: argparse.Namespace) -> int:
    from .evaluate import TRACKS, evaluate, parse_seeds
    from .methods import MethodSpec, parse_params
    from .spec import parse_overrides, standard_names
    from .generate import stderr_progress
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        from .cli import CLIError
        raise CLIError(str(exc)) from None
    tracks = ["known-k"] if args.known_k else ["unknown-k"] if args.unknown_k else list(TRACKS)
    names = standard_names() if args.dataset == "all" else [args.dataset]
    overrides = parse_overrides(args.set)
    limits = {}
    if args.time_limit is not None:
        limits["time_limit_s"] = args.time_limit
    if args.memory_limit is not None:
        limits["memory_limit_mb"] = args.memory_limit
    if args.cpu_limit is not None:
        limits["cpu_limit_s"] = args.cpu_limit
    method = MethodSpec(args.method, parse_params(args.param))
    run_on = _executor_options(args, default_jobs=1)
    say = None if args.quiet else stderr_progress("evaluate")
    with _executor_errors():
        records = evaluate(method, names, seeds=seeds, tracks=tracks,
                           results=Path(args.results) if args.results else None,
                           overrides=overrides, private_seed=args.private_seed, limits=limits,
                           progress=say, sign_key=args.sign_key, **run_on)
    if args.json:
        for r in records:
            print(json.dumps(r, sort_keys=True))
    else:
        print(summary_table(records))
        for r in records:
            if r["status"] != "ok":
                print(f"error: {r['dataset']['name']} seed {r['seed']} {r['track']}: "
                      f"{r['error']['message']}", file=sys.stderr)
                if args.debug and r["error"].get("traceback"):
                    print(r["error"]["traceback"].rstrip(), file=sys.stderr)
    return 0 if all(r["status"] == "ok" for r in records) else 1


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from .leaderboard import write_leaderboard
    write_leaderboard(Path(args.results), Path(args.out),
                      readme=Path(args.readme) if args.readme else None, variants=args.variants,
                      csv=Path(args.csv) if args.csv else None,
                      json_out=Path(args.json) if args.json else None,
                      warn=lambda line: print(f"smcbench: {line}", file=sys.stderr))
    for path in (args.out, args.csv, args.json):
        if path:
            print(path)
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .reproduce import reproduce
    if args.quick:
        root = Path(args.results or ".smcbench-quick/results")
        out = Path(args.out or ".smcbench-quick/leaderboard.md")
        root.mkdir(parents=True, exist_ok=True)
        readme = None
    else:
        root, out = Path(args.results or "results"), Path(args.out or "leaderboard.md")
        readme = Path("README.md") if Path("README.md").exists() and args.results is None else None
    run_on = _executor_options(args, default_jobs=2)
    with _executor_errors():
        counts = reproduce(root, out, quick=args.quick, force=args.force, readme=readme, **run_on)
    print(f"{out}: {counts['kept']} records kept, {counts['run']} run, {counts['failed']} failed")
    return 0 if counts["failed"] == 0 else 1


def cmd_keygen(args: argparse.Namespace) -> int:
    from .signing import generate_key, public_key_entry
    out = Path(args.out).expanduser()
    entry = public_key_entry(generate_key(out), name=args.name)
    print(json.dumps(entry, indent=1))
    print(f"wrote the private key {out} (mode 0600; keep it out of any repository); add the entry "
          f"above to smcbench/keys/maintainers.json in a pull request", file=sys.stderr)
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from .plot import plot_all, plot_challenges
    if args.challenges:
        paths = plot_challenges(Path(args.out), seed=args.seed)
    else:
        paths = plot_all(Path(args.out), results_dir=Path(args.results) if args.results else None,
                         seed=args.seed)
    for path in paths:
        print(path)
    return 0


EXECUTOR_HELP = """\
where the runs happen: each (method, dataset instance, seed, track) is an independent task.
--executor process (default) runs them in --jobs local processes (--jobs 1: in this process);
--executor dask runs them on the workers of a Dask cluster (pip install 'smcbench[dask]'):
start `dask scheduler` on one machine and `dask worker tcp://HOST:8786 --nworkers N
--nthreads 1` on each, then pass --scheduler tcp://HOST:8786 (or a --scheduler-file JSON).
Every worker generates the instances it needs into its own $SMCBENCH_DATA and checks them
against the content hash expected here; the records come back and are written here. A
method named by a file must be at the same path on every worker (or installed)."""


def _add_executor_options(s, default_jobs: int) -> None:
    g = s.add_argument_group("parallel runs", EXECUTOR_HELP)
    g.add_argument("--jobs", type=int, metavar="N",
                   help=f"local parallel runs (default {default_jobs}; not with --executor dask)")
    g.add_argument("--executor", default="process", metavar="KIND",
                   help="process (default), thread, or dask")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="the Dask scheduler, tcp://HOST:8786 or a scheduler file "
                        "(with --executor dask)")


def register(sub) -> None:
    s = sub.add_parser("leaderboard", help="render leaderboard.md from result records")
    s.add_argument("--results", default="results", metavar="DIR",
                   help="folder of result records (default results/)")
    s.add_argument("--out", default="leaderboard.md", metavar="FILE",
                   help="markdown file to write (default leaderboard.md)")
    s.add_argument("--readme", metavar="FILE", help="also refresh the headline table in this README")
    s.add_argument("--variants", action="store_true",
                   help="accept records of datasets with overrides (as written by reproduce --quick)")
    s.add_argument("--csv", metavar="FILE",
                   help="also write the per-run table (one row per record: seed, status, every "
                        "metric, timing, hashes) as CSV")
    s.add_argument("--json", metavar="FILE", help="also write the per-run table as JSON")
    s.set_defaults(func=cmd_leaderboard)

    s = sub.add_parser("reproduce", help="generate all standard datasets, run the baselines and "
                       "references on 5 seeds in both tracks, render the leaderboard (resumes)")
    s.add_argument("--quick", action="store_true",
                   help="a small version (tiny datasets, one seed) into .smcbench-quick/")
    s.add_argument("--force", action="store_true", help="recompute every record")
    s.add_argument("--results", metavar="DIR", help="records folder (default results/)")
    s.add_argument("--out", metavar="FILE", help="leaderboard file (default leaderboard.md)")
    _add_executor_options(s, default_jobs=2)
    s.set_defaults(func=cmd_reproduce)

    s = sub.add_parser("keygen", help="make a maintainer Ed25519 key pair for signing records",
                       description="Write a new Ed25519 private key (PEM, mode 0600, never "
                       "overwriting a file) and print the public key's entry for "
                       "smcbench/keys/maintainers.json.")
    s.add_argument("--out", required=True, metavar="PATH",
                   help="private key file, e.g. ~/.config/smcbench/maintainer-ed25519.pem")
    s.add_argument("--name", default="", help="whose key it is (stored in the entry)")
    s.set_defaults(func=cmd_keygen)

    s = sub.add_parser("plot", help="write the paper's figures as PNG files")
    s.add_argument("--out", default="plots", metavar="DIR", help="folder for the PNG files (default plots/)")
    s.add_argument("--results", default="results", metavar="DIR",
                   help="records for the difficulty sweep")
    s.add_argument("--seed", type=int, default=0, help="instance seed of the figures (default 0)")
    s.add_argument("--challenges", action="store_true",
                   help="write the challenge datasets' figures (challenge-*.png: why the "
                        "baselines fail) instead")
    s.set_defaults(func=cmd_plot)

    s = sub.add_parser("evaluate", help="score a method on datasets (ARI, log-likelihood)",
                       description="Fit METHOD on the train split, label and predict the test "
                       "split in an isolated child process, score against the hidden truth and "
                       "write one JSON record per (dataset, seed, track).")
    s.add_argument("--method", required=True, metavar="SPEC",
                   help="module:Class, path/to/file.py:Class, an installed entry point "
                        "(spectral, markov, modularity), or a reference: @truth, @oracle, @chance, "
                        "@marginal")
    s.add_argument("--dataset", required=True, metavar="NAME", help="standard dataset name or 'all'")
    s.add_argument("--seeds", default="0", help="instance seeds, e.g. 0-4 or 0,3 (default 0)")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--known-k", action="store_true", help="only the known-k track")
    g.add_argument("--unknown-k", action="store_true", help="only the unknown-k track")
    s.add_argument("--param", action="append", metavar="KEY=VALUE", help="method hyper-parameter")
    s.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="dataset parameter override (a variant, not the standard dataset)")
    s.add_argument("--results", metavar="DIR", help="write result records here")
    s.add_argument("--private-seed", action="store_true",
                   help="verification: each run draws fresh seeds, simulates the instance in "
                        "memory and runs the method fully confined (refused where bubblewrap "
                        "or cgroups are missing)")
    s.add_argument("--sign-key", metavar="FILE",
                   help="maintainers: sign each record with this Ed25519 private key")
    s.add_argument("--time-limit", type=float, metavar="S", help="per-run time limit (seconds)")
    s.add_argument("--memory-limit", type=int, metavar="MB",
                   help="memory limit of the method's whole process tree (MiB)")
    s.add_argument("--cpu-limit", type=float, metavar="S",
                   help="CPU-time budget of the method's whole process tree (seconds; default "
                        "twice the time limit)")
    s.add_argument("--json", action="store_true", help="print the records as JSON lines")
    s.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    s.add_argument("--debug", action="store_true",
                   help="print the whole traceback of each failed run (also kept in its record)")
    _add_executor_options(s, default_jobs=1)
    s.set_defaults(func=cmd_evaluate)
