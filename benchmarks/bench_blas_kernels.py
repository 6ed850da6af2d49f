"""How much a method's scores move with the BLAS kernel the machine selects.

    python benchmarks/bench_blas_kernels.py --method spectral --dataset wall --seeds 0-9
    python benchmarks/bench_blas_kernels.py --method submissions/rigid_context/rigid_context.py:RigidContext \
        --dataset objects --seeds 8 --kernels auto,Haswell,SkylakeX

OpenBLAS picks its kernels for the CPU it runs on (``OPENBLAS_CORETYPE`` overrides the choice):
an AVX-512 machine (Intel Skylake-SP and later, AMD Zen 4 and 5) takes the SkylakeX kernels, an
AVX2-only one (AMD Zen 2 and 3, Intel Haswell to Coffee Lake) the Haswell ones.  They sum in
different orders, so eigenvectors and k-means starts differ in their last digits, and a
method that amplifies them (the spectral step's k-means, 40 EM iterations) ends elsewhere.
This runs one method on standard datasets once per kernel, each run exactly as
``smcbench evaluate`` runs it (confined child, one BLAS thread) except that the child's
environment carries ``OPENBLAS_CORETYPE``, and prints the headline score and the bits gained
per seed and kernel, beside the published record in ``--results`` where there is one.
A reference row (``--method @bound-single-reading``) is computed by the evaluator in its own
process, so there the whole ``smcbench evaluate`` runs with the kernel.
"auto" leaves the choice to OpenBLAS.  A kernel the CPU cannot run makes OpenBLAS fall back on
another: check the machine (``lscpu``) before reading a column.  Maintainers' tool; not part of
the test suite; the records it makes go to a temporary folder.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from smcbench.evaluate import evaluate, parse_seeds
from smcbench.evaluation import sandbox
from smcbench.spec import resolve
from smcbench.worlds import WORLDS

ROOT = Path(__file__).resolve().parents[1]


#: what a machine may preset for OpenBLAS (some do, where older builds fail on their CPU)
BLAS_VARS = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")


def run_reference(method: str, dataset: str, seeds: list[int], track: str,
                  kernel: str) -> dict[int, dict]:
    """seed -> the record of a reference row (``@...``), which the evaluator computes in its
    own process: a fresh ``smcbench evaluate`` whose environment carries ``kernel`` ("auto":
    without any of :data:`BLAS_VARS`, even where the machine presets them)."""
    env = {k: v for k, v in os.environ.items() if k not in BLAS_VARS}
    if kernel != "auto":
        env["OPENBLAS_CORETYPE"] = kernel
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "smcbench", "evaluate", "--method", method,
                        "--dataset", dataset, "--seeds", ",".join(map(str, seeds)),
                        f"--{track}", "--results", tmp, "--quiet"], env=env, check=True,
                       stdout=subprocess.DEVNULL)
        recs = [json.loads(p.read_text()) for p in Path(tmp).rglob("*.json")]
    return {r["seed"]: r for r in recs}


def run(method: str, dataset: str, seeds: list[int], track: str, kernel: str) -> dict[int, dict]:
    """seed -> the record of one run with the child's OpenBLAS kernel set to ``kernel`` (a
    reference row: the evaluator's own kernel, :func:`run_reference`)."""
    if method.startswith("@"):
        return run_reference(method, dataset, seeds, track, kernel)
    original = sandbox._env

    def env(threads: int) -> dict[str, str]:
        out = original(threads)
        if kernel != "auto":
            out["OPENBLAS_CORETYPE"] = kernel
        return out

    sandbox._env = env
    try:
        with tempfile.TemporaryDirectory() as tmp:
            recs = evaluate(method, dataset, seeds, tracks=(track,), results=Path(tmp), jobs=1)
    finally:
        sandbox._env = original
    return {r["seed"]: r for r in recs}


def published(results: Path, dataset: str, label: str, label_code: str,
              track: str) -> dict[int, dict]:
    """seed -> the public record under ``results`` of the same method (label and code; the
    reference rows share one code)."""
    out = {}
    for path in sorted((results / dataset).glob(f"*__{track}__s*.json")):
        if path.name.endswith("__private.json"):
            continue
        rec = json.loads(path.read_text())
        if (rec.get("status") == "ok" and rec["method"]["code_sha256"] == label_code
                and rec["method"]["label"] == label):
            out[rec["seed"]] = rec
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--method", default="spectral")
    ap.add_argument("--dataset", default="wall")
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--track", default="known-k", choices=("known-k", "unknown-k"))
    ap.add_argument("--kernels", default="auto,Haswell,SkylakeX",
                    help="comma-separated OPENBLAS_CORETYPE values; auto: OpenBLAS chooses")
    ap.add_argument("--results", type=Path, default=ROOT / "results",
                    help="the published records to compare with")
    args = ap.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    kernels = [k.strip() for k in args.kernels.split(",") if k.strip()]
    headline = WORLDS[resolve(args.dataset).world].headline
    runs = {k: run(args.method, args.dataset, seeds, args.track, k) for k in kernels}
    first = next(iter(runs[kernels[0]].values()), None)
    if first is None:
        print("no runs", file=sys.stderr)
        return 1
    pub = published(args.results, args.dataset, first["method"]["label"],
                    first["method"]["code_sha256"], args.track)

    def cell(rec: dict | None) -> str:
        if rec is None or rec.get("status") != "ok":
            return "–"
        return f"{rec['metrics'][headline]:.4f} / {rec['metrics']['bits_gained']:+.3f}"

    print(f"{first['method']['label']} on {args.dataset} ({args.track}): {headline} / bits gained")
    print("| seed | " + " | ".join(kernels) + " | published |")
    print("|---|" + "---|" * (len(kernels) + 1))
    for s in seeds:
        print(f"| {s} | " + " | ".join(cell(runs[k].get(s)) for k in kernels)
              + f" | {cell(pub.get(s))} |")
    compared = [s for s in seeds if s in pub]
    for k in kernels:
        same = sum(1 for s in compared if runs[k].get(s) is not None
                   and runs[k][s]["metrics"] == pub[s]["metrics"])
        print(f"{k}: {same} of {len(compared)} published records reproduced exactly")
    return 0


if __name__ == "__main__":
    sys.exit(main())
