"""Maintainers' tool: each submission's README gets the table of its published records.

    python tools/submission_tables.py [--results results] [--check]

For every folder under ``submissions/`` whose README holds the markers
``<!-- records:start -->`` and ``<!-- records:end -->``, the block between them is rewritten
from the records under ``--results`` (checked as ``smcbench leaderboard`` checks them): per
headline dataset and track (then each other challenge dataset's: the difficulty sweep),
the headline score over the public seeds and over the verified
private seeds, the bits gained, the fit time (elapsed and CPU) and the peak memory, each the
mean ± the half-width of its 95 % t interval over seeds; fit time and peak memory also over
the verified runs (their method computes everything, the public runs may read the paper's
discretisation from the evaluator's precomputed store).  ``--check`` writes nothing and fails
when a README's block is not what the records give (the test suite runs it).
"""
from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

from smcbench.evaluate import TRACKS
from smcbench.files import atomic_write
from smcbench.leaderboard import (FALLBACK_MARK, HEADLINE, HEADLINE_TRACK, fell_back,
                                  load_records, verifier)
from smcbench.leaderboard import interval_cell as _cell   # the leaderboard's own cell
from smcbench.records import Record
from smcbench.spec import resolve, standard_names
from smcbench.worlds import WORLDS

ROOT = Path(__file__).resolve().parents[1]
START, END = "<!-- records:start -->", "<!-- records:end -->"


def datasets() -> list[str]:
    """The headline's datasets, then the other challenge datasets (the difficulty sweep) in
    the order of their names' ratio, else their names."""
    from smcbench.leaderboard import sweep_ratio
    rest = [n for n in standard_names() if n not in HEADLINE and resolve(n).role == "challenge"]
    return list(HEADLINE) + sorted(rest, key=lambda n: (sweep_ratio(n) or 0.0, n))


def table(records: list[Record], verified) -> list[str]:
    """Markdown lines: one row per dataset (:func:`datasets`) and track with records of this
    method."""
    by = defaultdict(lambda: {"public": [], "verified": []})
    for r in records:
        if r.ok and not r.dataset.private:
            by[(r.dataset.name, r.track)]["public"].append(r)
        elif r.ok and verified(r.to_dict()):
            by[(r.dataset.name, r.track)]["verified"].append(r)
    lines = ["| dataset | track | headline | public seeds | ✓ verified (private seeds) | "
             "bits gained | fit s | fit CPU s | peak MiB | ✓ fit s | ✓ peak MiB |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in datasets():
        tracks = sorted(TRACKS, key=lambda t: t != HEADLINE_TRACK.get(name, "known-k"))
        for track in tracks:
            runs = by.get((name, track))
            if not runs or not runs["public"]:
                continue
            pub, ver = runs["public"], runs["verified"]
            world = WORLDS[resolve(name).world]
            mark = FALLBACK_MARK if all(fell_back(r) for r in pub) else ""
            lines.append(
                f"| {name}{mark} | {track} | {world.headline_title} | "
                f"{_cell([r.metric(world.headline) for r in pub])} ({len(pub)}) | "
                + (f"{_cell([r.metric(world.headline) for r in ver])} ({len(ver)})" if ver else "–")
                + f" | {_cell([r.metric('bits_gained') for r in pub], signed=True)} | "
                f"{_cell([r.timing.get('fit_s') for r in pub], 1)} | "
                f"{_cell([r.timing.get('fit_cpu_s') for r in pub], 1)} | "
                f"{_cell([r.timing.get('peak_memory_mb') for r in pub], 0)} | "
                + (f"{_cell([r.timing.get('fit_s') for r in ver], 1)} | "
                   f"{_cell([r.timing.get('peak_memory_mb') for r in ver], 0)} |"
                   if ver else "– | – |"))
    return lines


def block(folder: str, records: list[Record], verified) -> str:
    mine = [r for r in records if r.method.code.startswith(f"submissions/{folder}/")]
    lines = table(mine, verified)
    note = ("Rendered by `python tools/submission_tables.py` from the records in `results/`; do "
            "not edit by hand. Mean ± the half-width of the 95 % t interval over seeds; public "
            "seeds 0–9 (the leaderboard's), verified: `--private-seed` runs signed by a "
            "maintainer; fit times and memory on a 2-core machine. A public run that discretises "
            "with smcbench's own k-means states or field codebook (the paper's discretisation) "
            "reads it from the evaluator's precomputed store, computed once per public instance "
            "(its fit time leaves that out); a verified run's instance is drawn afresh and its "
            "method computes everything: ✓ fit s and ✓ peak MiB are the whole cost. ‡: the "
            "model does not describe this body and the paper's pipeline ran instead.")
    if len(lines) == 2:
        return note + "\n\nNo records yet.\n"
    return note + "\n\n" + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", type=Path, default=ROOT / "results")
    ap.add_argument("--check", action="store_true", help="fail if a README's block is stale")
    args = ap.parse_args(argv)
    raw = [rec for _, rec in load_records(args.results)]
    verified = verifier(raw)
    records = [Record.from_dict(r) for r in raw]
    stale = []
    for readme in sorted((ROOT / "submissions").glob("*/README.md")):
        page = readme.read_text()
        if START not in page or END not in page:
            continue
        head, rest = page.split(START, 1)
        tail = rest.split(END, 1)[1]
        new = f"{head}{START}\n{block(readme.parent.name, records, verified)}{END}{tail}"
        if new == page:
            continue
        stale.append(readme.relative_to(ROOT))
        if not args.check:
            atomic_write(readme, new)
    for path in stale:
        print(f"{path}: {'stale records table' if args.check else 'rewritten'}", file=sys.stderr)
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
