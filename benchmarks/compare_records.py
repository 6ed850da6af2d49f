"""Compare the scores of two sets of result records, record by record.

    python benchmarks/compare_records.py results/ /tmp/new-results/

Records are matched by their path below each folder (method, parameters, track, seed, dataset);
for every pair present in both, each metric and each entry of the summary (a reference row's
chosen candidate and per-candidate values) is compared exactly (floats within 1e-12).  Prints
the pairs compared, the records that differ with the metrics that moved, and the records found
on one side only; exits 1 if any pair differs.  Used to show that a change of the evaluator
(confinement, the reply format, a refactor) leaves every score as it was.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from smcbench.records import read_record

#: metrics that depend on the machine or the run, not on the method's outputs
VOLATILE = ()


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-12
    return a == b


def compare(old: Path, new: Path) -> tuple[int, list[str], list[str]]:
    olds = {p.relative_to(old): p for p in old.rglob("*.json") if not p.name.startswith(".")}
    news = {p.relative_to(new): p for p in new.rglob("*.json") if not p.name.startswith(".")}
    differ, alone = [], []
    both = sorted(set(olds) & set(news))
    for rel in both:
        a, b = read_record(olds[rel]), read_record(news[rel])
        if a["status"] != b["status"]:
            differ.append(f"{rel}: status {a['status']} -> {b['status']}")
            continue
        moved = [f"{k} {a['metrics'].get(k)!r} -> {b['metrics'].get(k)!r}"
                 for k in sorted(set(a["metrics"]) | set(b["metrics"]))
                 if k not in VOLATILE and not _same(a["metrics"].get(k), b["metrics"].get(k))]
        # a reference row's summary (the chosen candidate, each candidate's value) counts too
        sa, sb = a.get("summary") or {}, b.get("summary") or {}
        moved += [f"summary.{k} {sa.get(k)!r} -> {sb.get(k)!r}" for k in sorted(set(sa) | set(sb))
                  if not _same(sa.get(k), sb.get(k))]
        if moved:
            differ.append(f"{rel}: " + "; ".join(moved))
    alone = [f"only in {old}: {r}" for r in sorted(set(olds) - set(news))][:20]
    alone += [f"only in {new}: {r}" for r in sorted(set(news) - set(olds))][:20]
    return len(both), differ, alone


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("old", type=Path)
    p.add_argument("new", type=Path)
    p.add_argument("--quiet", action="store_true", help="do not list records found on one side only")
    args = p.parse_args()
    n, differ, alone = compare(args.old, args.new)
    print(f"{n} record pairs compared, {len(differ)} differ")
    for line in differ:
        print("  " + line)
    if not args.quiet:
        for line in alone:
            print("  " + line)
    return 1 if differ or n == 0 else 0


if __name__ == "__main__":
    sys.exit(main())
