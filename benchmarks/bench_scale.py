#!/usr/bin/env python
"""Scale benchmark of the toolkit's discretisation and counting (smcbench/graph.py).

Run on demand (it is not a test):

    python benchmarks/bench_scale.py                          # 1e5..1e7 steps x 500..50,000 states
    python benchmarks/bench_scale.py --steps 1e5 1e6 --states 500 5000 --no-compare
    python benchmarks/bench_scale.py --out table.md

The target: discretise + count + normalise 1e7 steps into 50,000 states within 120 s
and 4 GiB on 2 cores.  Each (steps, states) cell runs in a fresh subprocess on wall-like
features (the wall world's physics: a babbling angle in [-pi/4, pi/4], 15 walls in [1, 3]
jumping with probability 1e-3, reading ``min(d / cos theta, 3.8)``; episodes of 20,000
steps), generated before the clock starts.  Three stages are timed one after the other:

  (a) ``MiniBatchStates(K, workers=W).fit(features)`` (fit + assignment of every row);
  (b) ``transition_counts(states, episode, K)``;
  (c) ``symmetrize(row_normalize(C))``.

Peak memory of a stage is the process's VmHWM at its end, after resetting the high-water mark
to the current RSS at its start (``echo 5 > /proc/self/clear_refs``), so it is this child's
own and not the parent's (Linux carries ru_maxrss over fork and exec); "+MB" is the rise over
the RSS at the stage's start, i.e. the stage's own working memory.  The pipeline's peak is the
largest stage peak (the features, episode ids and states are resident throughout).  BLAS is
pinned to one thread; the KD-tree queries use ``--workers`` threads.

Growth exponents are least-squares slopes of log(time) and log(+MB) against log(steps) at each
fixed K, and against log(K) at each fixed number of steps (``np.polyfit``, degree 1).

``--compare`` (default on) also runs, at ``--compare-steps`` steps, sklearn's
``MiniBatchKMeans(K, random_state=0, n_init=1)`` (fit + predict) beside MiniBatchStates with
each init, and reports time and inertia per row in the same standardised space.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
           "BLIS_NUM_THREADS", "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

EPISODE = 20_000
HEADLINE = (10_000_000, 50_000, 120.0, 4.0 * 1024)          # steps, states, s, MiB


def wall_like(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) (sensor, motor) features and episode ids with the wall world's physics."""
    from smcbench.worlds.policies import Babbling
    rng = np.random.default_rng(seed)
    n_ep = max(1, n // EPISODE)
    per = -(-n // n_ep)
    theta = Babbling(0.5, 0.2).trajectory(n_ep, per, -np.pi / 4, np.pi / 4, rng).ravel()[:n]
    jumps = rng.random(n) < 1e-3
    wall = (rng.integers(0, 15) + np.cumsum(rng.integers(1, 15, n) * jumps)) % 15
    sensor = np.minimum(np.linspace(1.0, 3.0, 15)[wall] / np.cos(theta), 3.8)
    episode = np.arange(n, dtype=np.int64) // per
    return np.column_stack([sensor, theta]), episode


def _status(key: str) -> float:
    """VmHWM / VmRSS of this process in MiB."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024.0
    raise KeyError(key)


def _reset_peak() -> float:
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")
    return _status("VmRSS")


def _stage(fn):
    base = _reset_peak()
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    peak = _status("VmHWM")
    return out, {"wall": wall, "cpu": cpu, "peak_mb": peak, "delta_mb": peak - base}


# ----------------------------------------------------------------- worker side
def _worker(job: dict) -> dict:
    from threadpoolctl import threadpool_limits

    from smcbench import graph
    from smcbench.states import MiniBatchStates

    import sklearn.cluster  # noqa: F401  (k-means++ init) imported before any clock starts

    threadpool_limits(1)
    x, episode = wall_like(job["n"], seed=0)
    n, k = job["n"], job["k"]
    res = {"gen_peak_mb": _status("VmHWM")}
    if job["kind"] == "pipeline":
        ms, res["a"] = _stage(lambda: MiniBatchStates(k, seed=0, workers=job["workers"]).fit(x))
        res["n_iter"], res["inertia"] = ms.n_iter_, ms.inertia_ / n
        C, res["b"] = _stage(lambda: graph.transition_counts(ms.states_, episode, k))
        W, res["c"] = _stage(lambda: graph.symmetrize(graph.row_normalize(C)))
        res["nnz"], res["used"] = int(C.nnz), int(np.count_nonzero(np.bincount(ms.states_,
                                                                               minlength=k)))
    elif job["kind"] == "sklearn":
        from sklearn.cluster import MiniBatchKMeans
        mean, scale = x.mean(axis=0), x.std(axis=0)

        def run():
            z = (x - mean) / scale
            m = MiniBatchKMeans(k, random_state=0, n_init=1).fit(z)
            lab = m.predict(z)
            d = z - m.cluster_centers_[lab]
            return float(np.einsum("ij,ij->", d, d)) / n, m.n_iter_
        (res["inertia"], res["n_iter"]), res["a"] = _stage(run)
    else:                                                   # ours with a given init
        ms, res["a"] = _stage(lambda: MiniBatchStates(
            k, seed=0, workers=job["workers"], init=job["kind"]).fit(x))
        res["n_iter"], res["inertia"] = ms.n_iter_, ms.inertia_ / n
    return res


def run_child(job: dict) -> dict:
    out = subprocess.run([sys.executable, __file__, "--worker", json.dumps(job)],
                         capture_output=True, text=True, check=False)
    if out.returncode:
        raise SystemExit(f"worker {job} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------- parent side
def slope(xs, ys) -> float:
    if len(xs) < 2:
        return float("nan")
    return float(np.polyfit(np.log(xs), np.log(np.maximum(ys, 1e-9)), 1)[0])


def table(head, rows) -> list[str]:
    return (["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            + ["| " + " | ".join(str(c) for c in r) + " |" for r in rows])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--steps", type=float, nargs="+", default=[1e5, 1e6, 3e6, 1e7])
    ap.add_argument("--states", type=int, nargs="+", default=[500, 5000, 50000])
    ap.add_argument("--workers", type=int, default=2, help="KD-tree query threads")
    ap.add_argument("--compare", action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument("--compare-steps", type=float, default=1e6)
    ap.add_argument("--compare-states", type=int, nargs="+", default=[500, 5000])
    ap.add_argument("--out", help="also write the markdown report here")
    a = ap.parse_args(argv)
    if a.worker:
        print(json.dumps(_worker(json.loads(a.worker))))
        return

    steps = sorted(int(s) for s in a.steps)
    states = sorted(a.states)
    load0 = os.getloadavg()
    lines = [f"{datetime.date.today()}, {os.cpu_count()} cores, load average at start "
             f"{load0[0]:.2f} / {load0[1]:.2f} / {load0[2]:.2f}, KD-tree workers={a.workers}", ""]
    rows, res = [], {}
    for n in steps:
        for k in states:
            if k > n:
                continue
            print(f"[bench] steps={n:.0e} states={k}", file=sys.stderr, flush=True)
            r = run_child({"kind": "pipeline", "n": n, "k": k, "workers": a.workers})
            res[n, k] = r
            total = sum(r[s]["wall"] for s in "abc")
            peak = max(r[s]["peak_mb"] for s in "abc")
            rows.append([f"{n:.0e}", k, *(f"{r[s]['wall']:.2f} / {r[s]['cpu']:.2f}" for s in "abc"),
                         *(f"{r[s]['peak_mb']:.0f} (+{r[s]['delta_mb']:.0f})" for s in "abc"),
                         f"{total:.1f}", f"{peak:.0f}", r["n_iter"], f"{r['inertia']:.3g}",
                         r["used"], r["nnz"]])
    head = ["steps", "K", "(a) discretise s wall / CPU", "(b) count s", "(c) normalise s",
            "(a) peak MB (+own)", "(b) peak MB", "(c) peak MB", "total s", "peak MB",
            "Lloyd iters", "inertia / row", "states used", "nnz(C)"]
    lines += table(head, rows)

    # growth exponents
    lines += ["", "Exponents (slope of log time and log own memory):", ""]
    erows = []
    for s, name in (("a", "discretise"), ("b", "count"), ("c", "normalise")):
        for k in states:
            ns = [n for n in steps if (n, k) in res]
            erows.append([name, f"vs steps at K={k}", f"{ns[0]:.0e}..{ns[-1]:.0e} ({len(ns)})",
                          f"{slope(ns, [res[n, k][s]['wall'] for n in ns]):.2f}",
                          f"{slope(ns, [res[n, k][s]['delta_mb'] for n in ns]):.2f}"])
        for n in steps:
            ks = [k for k in states if (n, k) in res]
            erows.append([name, f"vs K at steps={n:.0e}", f"{ks[0]}..{ks[-1]} ({len(ks)})",
                          f"{slope(ks, [res[n, k][s]['wall'] for k in ks]):.2f}",
                          f"{slope(ks, [res[n, k][s]['delta_mb'] for k in ks]):.2f}"])
    lines += table(["stage", "against", "range (sizes)", "time exponent", "memory exponent"], erows)

    hn, hk, hs, hm = HEADLINE
    if (hn, hk) in res:
        r = res[hn, hk]
        total = sum(r[s]["wall"] for s in "abc")
        peak = max(r[s]["peak_mb"] for s in "abc")
        ok = total < hs and peak < hm
        lines += ["", f"Headline: {hn:.0e} steps, K = {hk}: discretise + count + normalise "
                      f"{total:.1f} s wall (target < {hs:.0f} s), peak {peak:.0f} MiB "
                      f"(target < {hm:.0f} MiB) -> {'MET' if ok else 'NOT MET'}"]

    if a.compare:
        n = int(a.compare_steps)
        crow = []
        for k in a.compare_states:
            print(f"[bench] compare steps={n:.0e} states={k}", file=sys.stderr, flush=True)
            for kind, label in (("sklearn", "sklearn MiniBatchKMeans (fit+predict)"),
                                ("k-means++", "MiniBatchStates init=k-means++"),
                                ("random", "MiniBatchStates init=random")):
                r = run_child({"kind": kind, "n": n, "k": k, "workers": a.workers})
                crow.append([f"{n:.0e}", k, label, f"{r['a']['wall']:.2f}", f"{r['a']['cpu']:.2f}",
                             f"{r['a']['peak_mb']:.0f} (+{r['a']['delta_mb']:.0f})", r["n_iter"],
                             f"{r['inertia']:.4g}"])
        lines += ["", "Against sklearn (inertia: mean squared standardised distance to the "
                      "centre, lower is better):", ""]
        lines += table(["steps", "K", "method", "wall s", "CPU s", "peak MB (+own)", "iters",
                        "inertia / row"], crow)
    load1 = os.getloadavg()
    lines += ["", f"load average at end {load1[0]:.2f} / {load1[1]:.2f} / {load1[2]:.2f}"]
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        with open(a.out, "w") as fh:
            fh.write(text)


if __name__ == "__main__":
    main()
