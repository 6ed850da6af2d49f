"""What full confinement costs per run: a trivial method evaluated confined and unconfined.

The same tiny wall instance and the same method (all-zero labels) are evaluated N times with
full confinement (bubblewrap namespaces + a cgroup) and N times with neither (a plain child
interpreter, per-process limits), interleaved; the median wall time of ``run_one`` is printed
for each, and their difference is the overhead of confinement.

    python benchmarks/bench_confinement.py [--runs 20]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

TRIVIAL = '''
import numpy as np
class Zeros:
    def __init__(self, *, seed=0, n_contingencies=None):
        pass
    def fit(self, obs):
        return self
    def predict(self, obs):
        return np.zeros(len(obs), np.int64)
'''
SMALL = {"train_steps": 6000, "test_steps": 3000, "episode_steps": 1500, "n_queries": 800}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=20)
    args = p.parse_args()
    from smcbench.dataset import open_folder
    from smcbench.evaluate import run_one
    from smcbench.evaluation import confinement
    from smcbench.generate import generate
    from smcbench.methods import MethodSpec
    from smcbench.spec import resolve
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["SMCBENCH_DATA"] = str(Path(tmp) / "data")
        method_file = Path(tmp) / "trivial.py"
        method_file.write_text(TRIVIAL)
        ds = open_folder(generate(resolve("wall", SMALL), 0, out=Path(tmp) / "wall"))
        method = MethodSpec(f"{method_file}:Zeros")
        times: dict[str, list[float]] = {"confined": [], "unconfined": []}
        for i in range(args.runs * 2):
            mode = "confined" if i % 2 == 0 else "unconfined"
            if mode == "unconfined":
                os.environ[confinement.BWRAP_ENV] = ""
                os.environ[confinement.NO_CGROUP_ENV] = "1"
            t0 = time.perf_counter()
            rec = run_one(method, ds, "known-k", 0, require_full=mode == "confined")
            times[mode].append(time.perf_counter() - t0)
            os.environ.pop(confinement.BWRAP_ENV, None)
            os.environ.pop(confinement.NO_CGROUP_ENV, None)
            assert rec["status"] == "ok", rec["error"]
            if i < 2:
                print(f"{mode}: isolation {rec['isolation']}", file=sys.stderr)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"runs per mode: {args.runs}")
    for k in ("unconfined", "confined"):
        print(f"{k:>10}: median {med[k] * 1000:.0f} ms per run "
              f"(min {min(times[k]) * 1000:.0f}, max {max(times[k]) * 1000:.0f})")
    print(f"overhead of full confinement: {(med['confined'] - med['unconfined']) * 1000:+.0f} ms per run")


if __name__ == "__main__":
    main()
