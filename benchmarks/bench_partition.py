#!/usr/bin/env python
"""Speed benchmark of smcbench/partition.py against reference implementations.

Run on demand (it is not a test):

    python benchmarks/bench_partition.py                 # 430, 5,000, 50,000 states
    python benchmarks/bench_partition.py --sizes 430 5000 --out table.md

Each measured run is a fresh subprocess (so peak memory is per run) with
BLAS/OpenMP pinned to one thread; the graph is loaded before the clock
starts.  Reported: wall time (best of ``--repeat``), CPU time
(``time.process_time`` of that run; for the C ``mcl`` the child's user+sys
time), peak RSS of the process and its increase over the loaded baseline.

Comparisons, on planted-partition graphs (``planted_partition(n, k, 12, 0.05)``):
  * spectral_partition vs sklearn SpectralClustering(affinity="precomputed")
    on W = symmetrize(T): time, ARI vs truth (sklearn is stopped after
    ``--sklearn-timeout`` seconds);
  * markov_partition vs the C ``mcl`` program (``mcl g.abc --abc -I 2.0``),
    both on W (C mcl treats the graph as undirected anyway): time, ARI
    between the two partitions; mcl's time includes parsing its text input;
  * modularity_partition(igraph) vs igraph community_multilevel called
    directly (graph built from the COO arrays of triu(W)) and networkx
    louvain_communities (up to ``--nx-max`` states): time, modularity Q.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
           "BLIS_NUM_THREADS", "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402

HERE = Path(__file__).resolve().parent
MODULE = HERE.parent / "smcbench" / "partition.py"
K_FOR = {430: 15, 5000: 50, 50000: 100}
SEED = 0


def load_partition():
    """Import smcbench/partition.py by path (independent of the package __init__)."""
    spec = importlib.util.spec_from_file_location("smcbench_partition_bench", MODULE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


# ----------------------------------------------------------------- worker side
def _worker(job: dict) -> dict:
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    P = load_partition()
    W = sp.load_npz(job["graph"]).tocsr()
    k, method, extra = job["k"], job["method"], {}
    # import what the method needs before the clock starts
    if method == "sklearn_spectral":
        from sklearn.cluster import SpectralClustering
    elif method in ("spectral", "markov"):
        import sklearn.cluster  # noqa: F401  (KMeans)
    elif method == "igraph_direct":
        import random

        import igraph as ig
    elif method == "networkx":
        import networkx as nx
    elif method == "modularity":
        import igraph  # noqa: F401
    base = rss_mb()
    t0, c0 = time.perf_counter(), time.process_time()
    if method == "spectral":
        labels = P.spectral_partition(W, k, seed=SEED)
    elif method == "sklearn_spectral":
        labels = SpectralClustering(n_clusters=k, affinity="precomputed",
                                    random_state=0).fit_predict(W)
    elif method == "markov":
        labels = P.markov_partition(W, inflation=2.0)
    elif method == "modularity":
        labels = P.modularity_partition(W, seed=SEED)
    elif method == "igraph_direct":
        U = sp.triu(W, k=1, format="coo")
        g = ig.Graph(n=W.shape[0], edges=list(zip(U.row.tolist(), U.col.tolist())))
        t_build = time.perf_counter() - t0
        random.seed(SEED)
        labels = g.community_multilevel(weights=U.data).membership
        extra["build_s"] = t_build
    elif method == "networkx":
        G = nx.from_scipy_sparse_array(W)
        comms = nx.community.louvain_communities(G, weight="weight", seed=SEED)
        labels = np.empty(W.shape[0], dtype=np.int64)
        for c, members in enumerate(comms):
            labels[list(members)] = c
    else:
        raise ValueError(method)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    np.save(job["labels"], np.asarray(labels, dtype=np.int64))
    return {"wall": wall, "cpu": cpu, "peak_mb": rss_mb(), "delta_mb": rss_mb() - base, **extra}


# ----------------------------------------------------------------- parent side
def run_python(method: str, graph: Path, k: int, tmp: Path, timeout: float | None):
    """One measured run in a fresh interpreter; None on timeout."""
    job = {"method": method, "graph": str(graph), "k": k,
           "labels": str(tmp / f"{method}.npy")}
    try:
        out = subprocess.run([sys.executable, __file__, "--worker", json.dumps(job)],
                             capture_output=True, text=True, timeout=timeout, check=True)
    except subprocess.TimeoutExpired:
        return None, None
    except subprocess.CalledProcessError as e:
        raise SystemExit(f"worker {method} failed:\n{e.stderr}") from None
    return json.loads(out.stdout.strip().splitlines()[-1]), np.load(job["labels"])


def write_abc(W: sp.csr_array, path: Path) -> None:
    C = sp.triu(W, k=1, format="coo")  # undirected: one line per edge
    np.savetxt(path, np.column_stack((C.row, C.col, C.data)), fmt=["%d", "%d", "%.17g"],
               delimiter="\t")


def run_mcl(abc: Path, n: int, tmp: Path, inflation: float = 2.0):
    """The C mcl program.  CPU time and peak RSS come from GNU time when it is
    installed (a child forked from this big interpreter would inherit its RSS
    high-water mark), else from wait4."""
    out, tfile = tmp / "mcl.out", tmp / "mcl.time"
    cmd = [shutil.which("mcl"), str(abc), "--abc", "-I", str(inflation), "-o", str(out),
           "-V", "all"]
    gnu_time = shutil.which("time") or ("/usr/bin/time" if Path("/usr/bin/time").exists() else None)
    if gnu_time:
        cmd = [gnu_time, "-f", "%U %S %M", "-o", str(tfile)] + cmd
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    code = os.waitstatus_to_exitcode(status)
    proc.returncode = code
    if code:
        raise SystemExit(f"mcl failed with exit code {code}")
    if gnu_time:
        user, system, kib = tfile.read_text().split()[-3:]
        cpu, peak = float(user) + float(system), float(kib) / 1024.0
    else:
        cpu, peak = ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024.0
    labels = np.full(n, -1, dtype=np.int64)
    with open(out) as fh:
        for c, line in enumerate(fh):
            labels[np.array(line.split(), dtype=np.int64)] = c
    assert (labels >= 0).all(), "mcl left nodes unlabelled"
    return {"wall": wall, "cpu": cpu, "peak_mb": peak, "delta_mb": float("nan")}, labels


def best_of(fn, repeat: int):
    best = None
    for _ in range(repeat):
        stats, labels = fn()
        if stats is None:
            return None, None
        if best is None or stats["wall"] < best[0]["wall"]:
            best = (stats, labels)
    return best


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--sizes", type=int, nargs="+", default=[430, 5000, 50000])
    ap.add_argument("--repeat", type=int, default=3, help="runs per cell below 20,000 states")
    ap.add_argument("--sklearn-timeout", type=float, default=120.0)
    ap.add_argument("--nx-max", type=int, default=5000)
    ap.add_argument("--out", type=Path, help="also write the markdown table here")
    a = ap.parse_args(argv)
    if a.worker:
        print(json.dumps(_worker(json.loads(a.worker))))
        return

    from sklearn.metrics import adjusted_rand_score as ari

    P = load_partition()
    rows, summary = [], []
    have_mcl = shutil.which("mcl") is not None
    with tempfile.TemporaryDirectory(prefix="bench_partition_") as d:
        tmp = Path(d)
        for n in a.sizes:
            k = K_FOR.get(n, max(2, n // 100))
            T, truth = P.planted_partition(n, k, 12.0, 0.05, seed=SEED)
            W = P.symmetrize(T)
            graph = tmp / f"W{n}.npz"
            sp.save_npz(graph, sp.csr_matrix(W))
            rep = a.repeat if n < 20000 else 1
            res = {}

            def py(method, timeout=None):
                return best_of(lambda: run_python(method, graph, k, tmp, timeout), rep)

            def add(method, label, stats, labels, note="", cmp=""):
                if stats is None:
                    rows.append([n, k, label, "-", "-", "-", "-", "-", cmp, note])
                    return
                rows.append([n, k, label, f"{stats['wall']:.3f}", f"{stats['cpu']:.3f}",
                             f"{stats['peak_mb']:.0f} ({stats['delta_mb']:+.0f})"
                             if stats["delta_mb"] == stats["delta_mb"] else f"{stats['peak_mb']:.0f}",
                             str(int(labels.max()) + 1), f"{ari(truth, labels):.4f}", cmp, note])
                res[method] = (stats, labels)

            print(f"[bench] n={n} k={k} nnz(W)={W.nnz}", file=sys.stderr, flush=True)
            # spectral
            s_ours = py("spectral")
            add("spectral", "spectral_partition", *s_ours)
            to = a.sklearn_timeout if a.sklearn_timeout > 0 else None
            s_sk = py("sklearn_spectral", to) if a.sklearn_timeout > 0 else (None, None)
            add("sklearn", "sklearn SpectralClustering", *s_sk,
                note="" if s_sk[0] else (f"stopped after {a.sklearn_timeout:.0f} s"
                                         if a.sklearn_timeout > 0 else "skipped"))
            if s_sk[0]:
                sp_ratio = s_sk[0]["wall"] / s_ours[0]["wall"]
                rows[-1][9] = f"ours {sp_ratio:.1f}x faster"
                summary.append(f"n={n}: spectral {sp_ratio:.1f}x faster than sklearn; ARI "
                               f"{ari(truth, s_ours[1]):.4f} vs {ari(truth, s_sk[1]):.4f}")
            # Markov
            m_ours = py("markov")
            if have_mcl:
                abc = tmp / f"W{n}.abc"
                write_abc(W, abc)
                m_c = best_of(lambda: run_mcl(abc, n, tmp), rep)
                agree = ari(m_c[1], m_ours[1])
                add("markov", "markov_partition (I=2)", *m_ours,
                    cmp=f"ARI vs mcl {agree:.4f}")
                add("mcl", "C mcl 22-282 (I=2)", *m_c, note="incl. text input parse")
                ratio = m_ours[0]["wall"] / m_c[0]["wall"]
                summary.append(f"n={n}: MCL agreement ARI {agree:.4f}; ours/mcl wall {ratio:.2f}")
            else:
                add("markov", "markov_partition (I=2)", *m_ours, note="mcl not installed")
            # modularity
            q = {}
            o = py("modularity")
            q["ours"] = P.modularity(W, o[1])
            add("modularity", "modularity_partition (igraph)", *o, cmp=f"Q {q['ours']:.5f}")
            g = py("igraph_direct")
            q["ig"] = P.modularity(W, g[1])
            add("igraph", "igraph community_multilevel", *g, cmp=f"Q {q['ig']:.5f}",
                note=f"build {g[0]['build_s']:.3f} s of it")
            if n <= a.nx_max:
                x = py("networkx")
                q["nx"] = P.modularity(W, x[1])
                add("networkx", "networkx louvain_communities", *x, cmp=f"Q {q['nx']:.5f}")
            summary.append(
                f"n={n}: modularity ours/igraph wall {o[0]['wall'] / g[0]['wall']:.2f} "
                f"(vs clustering only {o[0]['wall'] / (g[0]['wall'] - g[0]['build_s']):.2f}); "
                f"Q rel. diff {(q['ours'] - q['ig']) / q['ig']:+.2%}")

    head = ["states", "k", "method", "wall s", "CPU s", "peak RSS MB (Δ)", "clusters",
            "ARI vs truth", "comparison", "note"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    text = "\n".join(lines) + "\n\n" + "\n".join(f"- {s}" for s in summary) + "\n"
    print(text)
    if a.out:
        a.out.write_text(text)


if __name__ == "__main__":
    main()
