"""The ``smcbench`` command line: argument parsing only; every command calls into a module."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .versions import __version__


class CLIError(Exception):
    """A user error reported as one line on stderr with a non-zero exit."""


def _user_errors() -> tuple[type[BaseException], ...]:
    from .storage import VerifyError
    from .logs import LogError
    from .methods import MethodError
    from .leaderboard import LeaderboardError
    from .records import RecordError
    from .spec import SpecError
    from .evaluation.confinement import ConfinementError
    return (CLIError, SpecError, MethodError, ConfinementError, RecordError, LeaderboardError, LogError, VerifyError, FileNotFoundError,
            PermissionError, IsADirectoryError)


def cmd_datasets(args: argparse.Namespace) -> int:
    from .summary import datasets_table
    print(datasets_table())
    return 0


def cmd_generate(args: argparse.Namespace) -> int:
    from .generate import generate, stderr_progress
    from .spec import parse_overrides, resolve, standard_names
    from .summary import instance_summary
    names = standard_names() if args.name == "all" else [args.name]
    overrides = parse_overrides(args.set)
    for name in names:
        spec = resolve(name, overrides)
        seeds = args.seed if args.seed else [0]
        for seed in seeds:
            out = Path(args.out) / f"{spec.instance_name}-s{seed}" if args.out and len(names) * len(seeds) > 1 \
                else (Path(args.out) if args.out else None)
            folder = generate(spec, seed, out=out, force=args.force,
                              progress=None if args.quiet else stderr_progress(f"{name} s{seed}"))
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
    from .summary import log_info
    print(log_info(Path(args.file), as_json=args.json))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from .export import export_foxglove
    n = export_foxglove(Path(args.input), Path(args.output), max_steps=args.max_steps)
    print(f"wrote {n} per-step messages (one per step on each of /obs and /truth) to {args.output}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="smcbench", description="A benchmark for discovering "
                                "sensorimotor contingencies (worlds, logs, evaluator, leaderboard).")
    p.add_argument("--version", action="version", version=f"smcbench {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    s = sub.add_parser("datasets", help="list the standard datasets (world, version, sizes, k)",
                       description="List the standard datasets: world, version, train and test "
                       "sizes, the number of contingencies of the known-k track, description.")
    s.set_defaults(func=cmd_datasets)

    s = sub.add_parser("generate", help="generate a dataset instance (MCAP logs + manifest)")
    s.add_argument("name", help="standard dataset name, a spec file (.json), or 'all'")
    s.add_argument("--seed", type=int, action="append", help="instance seed (repeatable; default 0)")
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

    s = sub.add_parser("export", help="export a log as per-step JSON messages for Foxglove")
    s.add_argument("--foxglove", nargs=2, metavar=("IN.mcap", "OUT.mcap"), required=True,
                   help="read the log IN.mcap, write per-step JSON messages to OUT.mcap")
    s.add_argument("--max-steps", type=int, default=None, help="export only the first N steps")
    s.set_defaults(func=lambda a: cmd_export(argparse.Namespace(
        input=a.foxglove[0], output=a.foxglove[1], max_steps=a.max_steps)))
    _add_later_commands(sub)
    return p


def _add_later_commands(sub) -> None:
    """Commands defined by later modules register here (evaluate, leaderboard, ...)."""
    try:
        from .commands import register
    except ImportError:
        return
    register(sub)


def main(argv: list[str] | None = None) -> int:
    from .evaluation.confinement import protect_self
    protect_self()          # before anything is read: no process can open our memory
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except _user_errors() as exc:
        msg = exc.args[0] if exc.args and isinstance(exc.args[0], str) else str(exc)
        if isinstance(exc, OSError) and exc.filename:
            msg = f"{exc.filename}: {exc.strerror}"
        print(f"smcbench: error: {msg}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("smcbench: interrupted: the runs in progress were stopped and their method "
              "processes killed; finished records are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    # run through the package module, so that its exception classes are the ones caught
    from smcbench.cli import main as _main
    sys.exit(_main())
