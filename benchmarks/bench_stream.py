#!/usr/bin/env python
"""Scale benchmark of dataset generation and loading: time and memory against steps.

Run on demand (it is not a test):

    python benchmarks/bench_stream.py                       # wall, 1e5 .. 1e7 train steps
    python benchmarks/bench_stream.py --steps 1e5 1e6 --out table.md

Each size runs in fresh subprocesses (one per stage), on the wall world with ``train_steps=N``
and a fixed test split of 1e6 steps (its queries need the test split's truth):

  generate  ``smcbench.generate.generate`` (simulate in blocks, stream to MCAP, re-read to hash);
  verify    ``smcbench.storage.verify`` (file hashes and the decoded-content hash);
  load      ``Dataset.observations("train")`` (every /obs column, filled batch by batch);
  batches   ``LogReader.batches("/obs")`` over the whole table (what an online method reads).

Peak memory is the child's own VmHWM at the end (Linux carries ru_maxrss over fork and exec, so
the parent's figure would be meaningless), minus nothing: the interpreter and imports count.
"arrays" is the bytes of the /obs columns of the train split (5 columns x 8 bytes x N), the
floor for ``load``.  Targets: generate < 1 GiB at 1e7 steps; load <= arrays + one chunk + the
interpreter.  Exponents are least-squares slopes of log(time) and log(peak) on log(N).
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHILD = r"""
import json, sys, time
from pathlib import Path
stage, n, folder = sys.argv[1], int(float(sys.argv[2])), Path(sys.argv[3])
from smcbench.spec import resolve
from smcbench.generate import generate
from smcbench.storage import verify
from smcbench.dataset import open_folder
from smcbench.logs import LogReader
spec = resolve("wall", {"train_steps": n, "test_steps": 1_000_000})
t0 = time.perf_counter()
if stage == "generate":
    generate(spec, 0, out=folder, force=True)
elif stage == "verify":
    verify(folder)
elif stage == "load":
    obs = open_folder(folder).observations("train")
    assert len(obs) == n
elif stage == "batches":
    rows = sum(len(a[0]) for _, a in LogReader(folder / "train.mcap").batches("/obs"))
    assert rows == n
wall = time.perf_counter() - t0
hwm = next(int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM"))
print(json.dumps({"s": wall, "peak_mb": hwm / 1024}))
"""

STAGES = ("generate", "verify", "load", "batches")


def run(stage: str, n: int, folder: Path) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, stage, str(n), str(folder)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def slope(x: list[float], y: list[float]) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--steps", nargs="+", type=float, default=[1e5, 1e6, 3e6, 1e7])
    ap.add_argument("--out", type=Path, help="also write the markdown table here")
    args = ap.parse_args()
    sizes = [int(s) for s in args.steps]
    rows = []
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="smcbench-bench-") as tmp:
        for n in sizes:
            folder = Path(tmp) / f"w{n}"
            r = {"steps": n, "arrays_mb": 5 * 8 * n / 2**20}
            for stage in STAGES:
                r[stage] = run(stage, n, folder)
            r["bytes_mb"] = sum(f.stat().st_size for f in folder.glob("*.mcap")) / 2**20
            rows.append(r)
            print(f"{n:>10,}  " + "  ".join(f"{s} {r[s]['s']:.2f} s {r[s]['peak_mb']:.0f} MB"
                                          for s in STAGES), file=sys.stderr, flush=True)
            shutil.rmtree(folder)
    lines = [f"Measured {datetime.date.today()} ({os.cpu_count()} cores, load average "
             f"{load0:.2f} at the start, {os.getloadavg()[0]:.2f} at the end); wall world, "
             f"test split 1e6 steps.", "",
             "| train steps | /obs arrays MB | logs MB | " + " | ".join(
                 f"{s} s | {s} peak MB" for s in STAGES) + " |",
             "|---|---|---|" + "---|---|" * len(STAGES)]
    for r in rows:
        lines.append(f"| {r['steps']:.0e} | {r['arrays_mb']:.0f} | {r['bytes_mb']:.0f} | " + " | ".join(
            f"{r[s]['s']:.2f} | {r[s]['peak_mb']:.0f}" for s in STAGES) + " |")
    if len(rows) >= 3:
        x = [r["steps"] for r in rows]
        lines += ["", "| exponent (log-log slope on steps) | " + " | ".join(STAGES) + " |",
                  "|---|" + "---|" * len(STAGES),
                  "| time | " + " | ".join(f"{slope(x, [r[s]['s'] for r in rows]):.2f}" for s in STAGES) + " |",
                  "| peak memory | " + " | ".join(f"{slope(x, [r[s]['peak_mb'] for r in rows]):.2f}"
                                                  for s in STAGES) + " |"]
        big = rows[-1]
        lines += ["", f"At {big['steps']:.0e} steps: generate peak {big['generate']['peak_mb']:.0f} MB "
                  f"(target < 1024), load peak {big['load']['peak_mb']:.0f} MB for "
                  f"{big['arrays_mb']:.0f} MB of arrays."]
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
