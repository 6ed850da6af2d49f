"""The ``smcbench`` command line: argument parsing and one handler per command.

Every handler calls into a module that does the work (the text it prints is built by
:mod:`smcbench.describe`); those modules are imported inside the handlers, so that
``smcbench --help`` stays fast.  Every user error (a bad argument, an unknown dataset, a
missing file) is one line on stderr and a non-zero exit code.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator, NoReturn

from . import progress
from .describe import datasets_table, instance_summary, log_info, summary_table
from .versions import __version__

#: the one optional extra a command imports: its absence is a user error, not a traceback
PLOT_EXTRA_MISSING = "smcbench plot needs matplotlib: pip install 'smcbench[plot]'"


class CLIError(Exception):
    """A user error reported as one line on stderr with a non-zero exit."""


class UsageError(CLIError):
    """A command line that argparse rejects (exit code 2, as argparse's own)."""


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors as one line that names the command's ``--help``."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see {self.prog} --help)")


def _checked(convert: Callable[[str], Any], ok: Callable[[Any], bool],
             expected: str) -> Callable[[str], Any]:
    """An argparse type: ``convert(text)`` if ``ok`` of it, else a one-line usage error."""
    def parse(text: str) -> Any:
        try:
            value = convert(text)
        except ValueError:
            value = None
        if value is None or not ok(value):
            raise argparse.ArgumentTypeError(f"invalid value {text!r}: expected {expected}")
        return value
    return parse


#: instance seeds (numpy's seeding takes no negative number), and limits (0 would stop every run)
SEED = _checked(int, lambda v: v >= 0, "a whole number >= 0")
POSITIVE_INT = _checked(int, lambda v: v >= 1, "a whole number >= 1")
POSITIVE_S = _checked(float, lambda v: 0 < v < float("inf"), "a number of seconds > 0")


def _user_errors() -> tuple[type[BaseException], ...]:
    from .evaluation.confinement import ConfinementError
    from .storage import VerifyError
    from .leaderboard import LeaderboardError
    from .logs import LogError
    from .methods import MethodError
    from .records import RecordError
    from .spec import SpecError
    from .ros.errors import IMPORT_ERRORS
    return (CLIError, SpecError, MethodError, *IMPORT_ERRORS, ConfinementError, RecordError, LeaderboardError,
            LogError, VerifyError, FileNotFoundError, PermissionError, IsADirectoryError)


# -- the commands ------------------------------------------------------------------------------
def cmd_datasets(args: argparse.Namespace) -> int:
    print(datasets_table())
    return 0


def cmd_cards(args: argparse.Namespace) -> int:
    from .leaderboard import load_records
    from .site import write_cards
    records = [rec for _, rec in load_records(Path(args.results))]
    for path in write_cards(records, Path(args.out)):
        print(path)
    return 0


def cmd_generate(args: argparse.Namespace) -> int:
    from .generate import generate
    from .spec import parse_overrides, resolve, standard_names
    names = standard_names() if args.name == "all" else [args.name]
    overrides = parse_overrides(args.set)
    seeds = args.seed if args.seed else [0]
    several = len(names) * len(seeds) > 1        # --out is then the parent of one folder each
    for name in names:
        spec = resolve(name, overrides)
        for seed in seeds:
            out = Path(args.out) if args.out else None
            if out is not None and several:
                out = out / f"{spec.instance_name}-s{seed}"
            folder = generate(spec, seed, out=out, force=args.force)
            print(folder)
            if args.summary:
                print(instance_summary(folder), file=sys.stderr)
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    from .storage import verify
    for folder in args.dir:
        manifest = verify(folder, deep=not args.quick)
        print(f"ok {folder} content {manifest['content_sha256'][:16]}")
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    print(log_info(Path(args.file), as_json=args.json))
    return 0


def cmd_import(args: argparse.Namespace) -> int:
    from .ros import import_log
    folder = import_log(Path(args.log), Path(args.map), Path(args.out))
    print(folder)
    if args.summary:
        print(instance_summary(folder), file=sys.stderr)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from .export import export_foxglove, export_ros2
    if args.ros2:
        source, target = args.ros2
        if not Path(source, "manifest.json").is_file():
            raise CLIError(f"{source}: not a dataset folder (--ros2 exports a generated or "
                           f"imported instance: the folder holding manifest.json)")
        n = export_ros2(Path(source), Path(target), max_steps=args.max_steps)
        print(f"wrote {n} ROS 2 messages (standard types, CDR) to {target}")
        return 0
    source, target = args.foxglove
    n = export_foxglove(Path(source), Path(target), max_steps=args.max_steps)
    print(f"wrote {n} per-step messages (one per step on each of /obs and /truth) to {target}")
    return 0


def _executor_options(args: argparse.Namespace, default_jobs: int) -> dict[str, Any]:
    """``--executor``, ``--jobs``, ``--scheduler`` as keyword arguments (checked by
    :func:`smcbench.executors.make_executor`, but for an explicit ``--jobs`` with dask)."""
    if args.executor == "dask" and args.jobs is not None:
        raise CLIError("--jobs does not apply to --executor dask: the cluster's workers set the "
                       "parallelism (dask worker ... --nworkers N)")
    return {"executor": args.executor, "jobs": default_jobs if args.jobs is None else args.jobs,
            "scheduler": args.scheduler}


@contextmanager
def _executor_errors() -> Iterator[None]:
    """Executor errors (no dask, unreachable scheduler) as one-line CLI errors."""
    from .executors import ExecutorError, TaskError
    try:
        yield
    except (ExecutorError, TaskError) as exc:
        raise CLIError(str(exc)) from None


def cmd_evaluate(args: argparse.Namespace) -> int:
    from .evaluate import TRACKS, evaluate, parse_seeds
    from .methods import MethodSpec, parse_params
    from .spec import parse_overrides, standard_names
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    tracks = ["known-k"] if args.known_k else ["unknown-k"] if args.unknown_k else list(TRACKS)
    names = standard_names() if args.dataset == "all" else [args.dataset]
    overrides = parse_overrides(args.set)
    limits = {key: value for key, value in (("time_limit_s", args.time_limit),
                                            ("memory_limit_mb", args.memory_limit),
                                            ("cpu_limit_s", args.cpu_limit)) if value is not None}
    method = MethodSpec(args.method, parse_params(args.param))
    run_on = _executor_options(args, default_jobs=1)
    with _executor_errors(), progress.context("evaluate"):
        records = evaluate(method, names, seeds=seeds, tracks=tracks,
                           results=Path(args.results) if args.results else None,
                           overrides=overrides, private_seed=args.private_seed, limits=limits,
                           sign_key=args.sign_key, force=args.force, **run_on)
    if args.json:
        for r in records:
            print(json.dumps(r, sort_keys=True))
    else:
        if records:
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
    if args.what_solves or args.readme:
        from .analysis import WHAT_SOLVES_START, write_what_solves
        readme = args.readme if args.readme and WHAT_SOLVES_START in Path(
            args.readme).read_text() else None
        if args.what_solves or readme:
            write_what_solves(Path(args.results), out=args.what_solves, readme=readme)
    for path in (args.out, args.csv, args.json, args.what_solves):
        if path:
            print(path)
    return 0


def cmd_site(args: argparse.Namespace) -> int:
    from .leaderboard import load_records
    from .site import build_site
    figures = Path(args.figures) if args.figures else Path("docs")
    if args.figures and not figures.is_dir():
        raise CLIError(f"{figures}: no such figures folder (--figures)")
    records = [rec for _, rec in load_records(Path(args.results))]
    build_site(records, Path(args.out), figures if figures.is_dir() else None)
    print(Path(args.out) / "index.html")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .reproduce import reproduce
    if args.quick:
        root = Path(args.results or ".smcbench-quick/results")
        out = Path(args.out or ".smcbench-quick/leaderboard.md")
        root.mkdir(parents=True, exist_ok=True)
        readme = cards = None
    else:
        root, out = Path(args.results or "results"), Path(args.out or "leaderboard.md")
        in_clone = args.results is None
        readme = Path("README.md") if Path("README.md").exists() and in_clone else None
        # in the repository: the dataset cards beside the spec files, from the same records
        cards = Path("datasets") if in_clone and Path("datasets", "wall.json").is_file() else None
    run_on = _executor_options(args, default_jobs=2)
    with _executor_errors():
        counts = reproduce(root, out, quick=args.quick, force=args.force, readme=readme,
                           cards=cards, **run_on)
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
    try:
        import matplotlib  # noqa: F401  (the optional 'plot' extra)
    except ImportError:
        raise CLIError(PLOT_EXTRA_MISSING) from None
    from .plot import plot_all, plot_challenges
    if args.what_solves:
        from .analysis import sweep_gaps, what_solves_what
        from .leaderboard import load_records
        from .plot import what_solves
        recs = [rec for _, rec in load_records(Path(args.results))]
        gaps = what_solves_what(recs)
        if not gaps:
            raise CLIError(f"{args.results}: no records of a challenge column (wall-lowdata, "
                           "wall-unknown-k, objects-local, objects-noisy); nothing to plot")
        paths = [what_solves(gaps, Path(args.out) / "what-solves.png", sweep_gaps(recs))]
    elif args.challenges:
        paths = plot_challenges(Path(args.out), seed=args.seed)
    else:
        paths = plot_all(Path(args.out), results_dir=Path(args.results) if args.results else None,
                         seed=args.seed)
    for path in paths:
        print(path)
    return 0


# -- the parser --------------------------------------------------------------------------------
EXECUTOR_HELP = """\
where the runs happen: each (method, dataset instance, seed, track) is an independent task.
--executor process (default) runs them in --jobs local processes (--jobs 1: in this process);
--executor dask runs them on the workers of a Dask cluster (pip install 'smcbench[dask]'):
start `dask scheduler` on one machine and `dask worker tcp://HOST:8786 --nworkers N
--nthreads 1` on each, then pass --scheduler tcp://HOST:8786 (or a --scheduler-file JSON).
Every worker generates the instances it needs into its own $SMCBENCH_DATA and checks them
against the content hash expected here; the records come back and are written here. A
method named by a file must be at the same path on every worker (or installed)."""


def _add_executor_options(s: argparse.ArgumentParser, default_jobs: int) -> None:
    g = s.add_argument_group("parallel runs", EXECUTOR_HELP)
    g.add_argument("--jobs", type=int, metavar="N",
                   help=f"local parallel runs (default {default_jobs}; not with --executor dask)")
    g.add_argument("--executor", default="process", metavar="KIND",
                   help="process (default), thread, or dask")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="the Dask scheduler, tcp://HOST:8786 or a scheduler file "
                        "(with --executor dask)")


def _add_data_commands(sub: Any) -> None:
    """datasets, generate, verify, info, export: the dataset side."""
    s = sub.add_parser("datasets", help="list the standard datasets (world, version, sizes, k)",
                       description="List the standard datasets: world, version, train and test "
                       "sizes, the number of contingencies of the known-k track, description.")
    s.set_defaults(func=cmd_datasets)

    s = sub.add_parser("cards", help="write a markdown card per standard dataset",
                       description="Write NAME.md for every standard dataset: what it is, its "
                       "parameters, sizes, hidden truth and how it is scored, the content hash "
                       "of each seed, and each method's headline score per seed from the records "
                       "(refused records are refused here too, as by the leaderboard).")
    s.add_argument("--results", default="results", metavar="DIR",
                   help="result records to read (default: results)")
    s.add_argument("--out", default="datasets", metavar="DIR",
                   help="folder to write the cards into (default: datasets, beside the specs)")
    s.set_defaults(func=cmd_cards)

    s = sub.add_parser("generate", help="generate a dataset instance (MCAP logs + manifest)")
    s.add_argument("name", help="standard dataset name, a spec file (.json), or 'all'")
    s.add_argument("--seed", type=SEED, action="append",
                   help="instance seed (repeatable; default 0)")
    s.add_argument("--out", help="output folder (default: $SMCBENCH_DATA or ~/.cache/smcbench)")
    s.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a world parameter, e.g. --set train_steps=20000")
    s.add_argument("--force", action="store_true", help="regenerate even if complete")
    s.add_argument("--summary", action="store_true", help="print the instance's summary")
    s.add_argument("--quiet", action="store_true", help="no progress lines")
    s.set_defaults(func=cmd_generate)

    s = sub.add_parser("verify", help="check a dataset folder against its manifest")
    s.add_argument("dir", nargs="+", help="instance folder(s)")
    s.add_argument("--quick", action="store_true",
                   help="files and structure only, skip decoding (does not prove the content)")
    s.set_defaults(func=cmd_verify)

    s = sub.add_parser("info", help="describe one MCAP log: channels, counts, spec")
    s.add_argument("file", help="an MCAP log (train.mcap or test.mcap of an instance)")
    s.add_argument("--json", action="store_true", help="print the description as JSON")
    s.set_defaults(func=cmd_info)

    s = sub.add_parser("import", help="import a recorded ROS log (MCAP, ROS 1 bag, ROS 2 bag "
                       "folder) as a dataset", description="Read the topics an import map "
                       "names from a recorded robot log, resample them onto one step clock "
                       "(zero-order hold), cut episodes and a time-ordered train/test split, "
                       "and write a dataset folder of the 'recorded' world (train/test MCAP, "
                       "manifest, spec/NAME.json). Evaluate it with `smcbench evaluate "
                       "--dataset DIR`. The map format is in the README, section 'Your own robot'.")
    s.add_argument("log", help="a ROS 2 .mcap file, a ROS 1 .bag, or a ROS 2 bag folder "
                   "(the last two need: pip install 'smcbench[ros]')")
    s.add_argument("--map", required=True, metavar="MAP.json",
                   help="the import map: which message fields are motor, command, sensor, truth")
    s.add_argument("--out", required=True, metavar="DIR", help="the dataset folder to write: "
                   "new, empty, or an earlier import (replaced whole once the new one is "
                   "written; nothing is written if the import fails)")
    s.add_argument("--summary", action="store_true", help="print the instance's summary")
    s.add_argument("--quiet", action="store_true", help="no progress lines")
    s.set_defaults(func=cmd_import)

    s = sub.add_parser("export", help="export a log as per-step messages for Foxglove or ROS 2")
    g = s.add_mutually_exclusive_group(required=True)
    g.add_argument("--foxglove", nargs=2, metavar=("IN.mcap", "OUT.mcap"),
                   help="read the log IN.mcap, write per-step JSON messages to OUT.mcap")
    g.add_argument("--ros2", nargs=2, metavar=("DIR", "OUT.mcap"),
                   help="write the instance folder DIR (train then test episodes) as a ROS 2 "
                        "MCAP of standard message types (JointState, Float64MultiArray, Range "
                        "or Image, Int32 truth), 100 steps/s, 1 s between episodes")
    s.add_argument("--max-steps", type=POSITIVE_INT, default=None,
                   help="export only the first N steps (of each split, with --ros2)")
    s.set_defaults(func=cmd_export)


def _add_evaluation_commands(sub: Any) -> None:
    """leaderboard, reproduce, keygen, plot, evaluate: the evaluation side."""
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
    s.add_argument("--what-solves", metavar="FILE",
                   help="also write the 'What solves what' section (the gap between the best "
                        "paper baseline and the ceiling each method closes on each challenge) "
                        "as markdown; --readme fills it between <!-- whatsolves:start --> and "
                        "<!-- whatsolves:end --> where the README has them")
    s.set_defaults(func=cmd_leaderboard)

    s = sub.add_parser("site", help="render the static site (leaderboard, dataset and method "
                       "pages) from result records into one folder",
                       description="Write a static site from the result records and the "
                       "figures: index.html (the headline table, sortable, the certification, "
                       "every table), one page per dataset and one per method. It opens from "
                       "disk (no server, no network); the same records give the same bytes. "
                       "An existing folder is replaced only if it holds an earlier site.")
    s.add_argument("--results", default="results", metavar="DIR",
                   help="folder of result records (default results/)")
    s.add_argument("--out", default="site", metavar="DIR",
                   help="folder to write the site into (default site/)")
    s.add_argument("--figures", metavar="DIR",
                   help="folder of the figures (smcbench plot's PNGs) to show on the dataset "
                        "pages (default docs/, if there is one)")
    s.set_defaults(func=cmd_site)

    s = sub.add_parser("reproduce", help="generate all standard datasets, run the baselines and "
                       "references on 10 seeds in both tracks, render the leaderboard (resumes)")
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
    s.add_argument("--seed", type=SEED, default=0, help="instance seed of the figures (default 0)")
    s.add_argument("--challenges", action="store_true",
                   help="write the challenge datasets' figures (challenge-*.png: why the "
                        "baselines fail) instead")
    s.add_argument("--what-solves", action="store_true",
                   help="write what-solves.png from the --results records instead (the share "
                        "of the gap between the best paper baseline and the ceiling each "
                        "method closes on each challenge)")
    s.set_defaults(func=cmd_plot)

    s = sub.add_parser("evaluate", help="score a method on datasets (ARI, log-likelihood)",
                       description="Fit METHOD on the train split, label and predict the test "
                       "split in an isolated child process, score against the hidden truth and "
                       "write one JSON record per (dataset, seed, track).")
    s.add_argument("--method", required=True, metavar="SPEC",
                   help="module:Class, path/to/file.py:Class, an installed entry point "
                        "(spectral, markov, modularity), or a reference row: @truth, "
                        "@state-majority (the baselines' states labelled by majority vote with "
                        "the truth; not a bound), @chance, @marginal, @simulator (the world's own "
                        "predictive distribution), the shortcut suite @shortcut-static, "
                        "@shortcut-lookup, @shortcut-description, @shortcut-sensor, "
                        "@shortcut-time, @shortcut-static-best (the best static candidate on the "
                        "test truth: an envelope, not a method), and @bound-single-reading")
    s.add_argument("--dataset", required=True, metavar="NAME",
                   help="standard dataset name, 'all', or a dataset folder (an imported "
                        "recording: every seed is then a method seed on its one instance)")
    s.add_argument("--seeds", default="0", help="instance seeds, e.g. 0-4 or 0,3 (default 0)")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--known-k", action="store_true", help="only the known-k track")
    g.add_argument("--unknown-k", action="store_true", help="only the unknown-k track")
    s.add_argument("--param", action="append", metavar="KEY=VALUE", help="method hyper-parameter")
    s.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="dataset parameter override (a variant, not the standard dataset)")
    s.add_argument("--results", metavar="DIR", help="write result records here (a record "
                   "already there, made by the same method code on the same data and "
                   "parameters, is kept: the command resumes)")
    s.add_argument("--force", action="store_true",
                   help="run again even where --results holds a current record")
    s.add_argument("--private-seed", action="store_true",
                   help="verification: each run draws fresh seeds, simulates the instance in "
                        "memory and runs the method fully confined (refused where bubblewrap "
                        "or cgroups are missing)")
    s.add_argument("--sign-key", metavar="FILE",
                   help="maintainers: sign each record with this Ed25519 private key")
    s.add_argument("--time-limit", type=POSITIVE_S, metavar="S",
                   help="per-run time limit (seconds)")
    s.add_argument("--memory-limit", type=POSITIVE_INT, metavar="MB",
                   help="memory limit of the method's whole process tree (MiB)")
    s.add_argument("--cpu-limit", type=POSITIVE_S, metavar="S",
                   help="CPU-time budget of the method's whole process tree (seconds; default "
                        "twice the time limit)")
    s.add_argument("--json", action="store_true", help="print the records as JSON lines")
    s.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    s.add_argument("--debug", action="store_true",
                   help="print the whole traceback of each failed run (also kept in its record)")
    _add_executor_options(s, default_jobs=1)
    s.set_defaults(func=cmd_evaluate)


def build_parser() -> argparse.ArgumentParser:
    """The whole command line; every subcommand is always registered."""
    p = _Parser(prog="smcbench", description="A benchmark for discovering sensorimotor "
                "contingencies (worlds, logs, evaluator, leaderboard).")
    p.add_argument("--version", action="version", version=f"smcbench {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_data_commands(sub)
    _add_evaluation_commands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run one command; a user error is one line on stderr and exit code 1 (2 for usage)."""
    from .evaluation.confinement import protect_self
    protect_self()          # before anything is read: no process can open our memory
    try:
        args = build_parser().parse_args(argv)
        progress.show(quiet=bool(getattr(args, "quiet", False)))
        return int(args.func(args) or 0)
    except _user_errors() as exc:
        msg = exc.args[0] if exc.args and isinstance(exc.args[0], str) else str(exc)
        if isinstance(exc, OSError) and exc.filename:
            msg = f"{exc.filename}: {exc.strerror}"
        print(f"smcbench: error: {msg}", file=sys.stderr)
        return 2 if isinstance(exc, UsageError) else 1
    except BrokenPipeError:             # `smcbench info X | head`: the reader left, not an error
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except KeyboardInterrupt:
        print("smcbench: interrupted: the runs in progress were stopped and their method "
              "processes killed; finished records are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    # run through the package module, so that its exception classes are the ones caught
    from smcbench.cli import main as _main
    sys.exit(_main())
