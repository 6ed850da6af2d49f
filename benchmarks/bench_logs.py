"""Benchmark of smcbench's MCAP logs and world generation (run on demand, not a test).

    python benchmarks/bench_logs.py [--json results.json] [--repeats 3] [--steps 1000000]

Everything is measured in one run on the same arrays, with one BLAS/OpenMP thread:

* two workloads of ``--steps`` steps:
  - ``wall``: the ``Wall`` world's train split as generated (tables ``/obs`` and ``/truth``);
  - ``sensor100``: a synthetic ``/obs`` table with a 100-value float32 sensor.  ``t`` and
    ``episode`` as in the worlds (20 000-step episodes), ``motor`` a clipped Gaussian random walk
    in [-1, 1]^2 (float64), ``command`` its per-step difference, and ``sensor`` uniform random
    values quantised to 256 levels (``k / 255`` as float32, k uniform in 0..255): 8 bits of
    entropy per 4-byte value, so zstd has something realistic (neither noise nor zeros) to do;
* per workload: ``write_log`` against zstd (``zstandard.compress``, level 3 as in mcap) of the same
  column bytes in batches of the writer's size (what the writer compresses) and of each whole
  column; ``LogReader.table`` for every topic against decompressing the same batches back into
  arrays (``np.frombuffer`` + ``np.concatenate``); both against ``np.savez`` / ``np.load`` (one
  uncompressed .npz) and ``np.save`` / ``np.load`` (one .npy per column); file sizes against the
  raw bytes and ``np.savez_compressed``;
* generation: ``Wall`` rollout, ``Objects`` setup and train rollout, ``simulate("objects")`` and
  ``generate("wall")`` end to end.

Times are the best wall time (``time.perf_counter``) of ``--repeats`` runs, with the CPU time
(``time.process_time``) of that run.  Files go to a ``tempfile.TemporaryDirectory``; reads run
right after the writes, so they are page-cache (warm) reads for every contender.  ``write_log``
also fsyncs its file and hashes it (SHA-256), which the baselines do not; ``--profile`` (or any
missed target) prints where the writer's and reader's time goes.
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import cProfile  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import pstats  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any, Callable  # noqa: E402

import numpy as np  # noqa: E402
import zstandard  # noqa: E402

from smcbench.generate import generate  # noqa: E402
from smcbench.simulate import simulate  # noqa: E402
from smcbench.logs import LogReader, write_log  # noqa: E402
from smcbench.logs.writer import BATCH_BYTES, BATCH_ROWS  # noqa: E402
from smcbench.spec import resolve  # noqa: E402
from smcbench.worlds import OBS_COLUMNS, Objects, Wall  # noqa: E402

EPISODE_STEPS = 20_000
TARGETS = {  # name -> (limit, what it bounds)
    "write_ratio": (1.5, "write_log / zstd per-batch write"),
    "read_ratio": (2.0, "LogReader / zstd per-batch read"),
    "wall_rollout_s": (1.0, "Wall rollout of 1e6 steps (s)"),
    "objects_rollout_s": (30.0, "Objects setup + train rollout (s)"),
}

Tables = dict[str, dict[str, np.ndarray]]


# -- timing -------------------------------------------------------------------------------------
def timed(fn: Callable[[], Any], repeats: int) -> tuple[float, float, Any]:
    """Best wall time of ``repeats`` calls, the CPU time of that call, and its result."""
    best = (float("inf"), float("inf"), None)
    for _ in range(repeats):
        gc.collect()
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        t1, c1 = time.perf_counter(), time.process_time()
        if t1 - t0 < best[0]:
            best = (t1 - t0, c1 - c0, out)
        del out
    return best


# -- workloads ----------------------------------------------------------------------------------
def wall_world(steps: int) -> Wall:
    return Wall.from_params({"train_steps": steps, "test_steps": EPISODE_STEPS,
                             "episode_steps": EPISODE_STEPS})


def wall_tables(roll) -> Tables:
    return {"/obs": {c: roll.obs[c] for c in OBS_COLUMNS}, "/truth": dict(roll.truth)}


def sensor100_tables(steps: int, seed: int = 1) -> Tables:
    rng = np.random.default_rng(seed)
    n_ep = steps // EPISODE_STEPS
    motor = np.clip(np.cumsum(rng.normal(0.0, 0.02, (n_ep, EPISODE_STEPS, 2)), axis=1), -1, 1)
    command = np.diff(motor, axis=1, prepend=motor[:, :1])
    levels = rng.integers(0, 256, (steps, 100), dtype=np.uint8)
    sensor = levels.astype(np.float32) / np.float32(255)
    return {"/obs": {
        "t": np.tile(np.arange(EPISODE_STEPS, dtype=np.int64), n_ep),
        "episode": np.repeat(np.arange(n_ep, dtype=np.int64), EPISODE_STEPS),
        "motor": motor.reshape(-1, 2),
        "command": command.reshape(-1, 2),
        "sensor": sensor,
    }}


def raw_bytes(tables: Tables) -> int:
    return sum(a.nbytes for t in tables.values() for a in t.values())


def batch_rows(table: dict[str, np.ndarray]) -> int:
    """Rows per batch exactly as the writer chooses them."""
    row = sum(a.dtype.itemsize * int(np.prod(a.shape[1:], dtype=np.int64)) for a in table.values())
    return int(max(1, min(BATCH_ROWS, BATCH_BYTES // max(row, 1))))


def flat_key(topic: str, col: str) -> str:
    return f"{topic.strip('/').replace('/', '.')}.{col}"


# -- baselines ----------------------------------------------------------------------------------
def zstd_batches_write(tables: Tables, path: Path) -> list[tuple[str, int, int]]:
    """zstd level 3 of each batch's column bytes (the writer's batches), written to one file."""
    index = []
    with open(path, "wb") as f:
        for topic, table in tables.items():
            arrays = list(table.values())
            n, step = arrays[0].shape[0], batch_rows(table)
            for start in range(0, max(n, 1), step):
                data = b"".join(np.ascontiguousarray(a[start:start + step]).tobytes()
                                for a in arrays)
                blob = zstandard.compress(data)
                index.append((topic, f.tell(), len(blob)))
                f.write(blob)
    return index


def zstd_batches_read(tables: Tables, path: Path, index) -> Tables:
    """Decompress the batches written above into contiguous arrays."""
    specs = {t: [(c, a.dtype, a.shape[1:]) for c, a in tab.items()] for t, tab in tables.items()}
    parts: dict[str, list[list[np.ndarray]]] = {t: [[] for _ in s] for t, s in specs.items()}
    with open(path, "rb") as f:
        for topic, offset, length in index:
            f.seek(offset)
            buf = zstandard.decompress(f.read(length))
            cols = specs[topic]
            row = sum(np.dtype(d).itemsize * int(np.prod(s, dtype=np.int64)) for _, d, s in cols)
            count, pos = len(buf) // row, 0
            for i, (_, dtype, shape) in enumerate(cols):
                width = int(np.prod(shape, dtype=np.int64))
                arr = np.frombuffer(buf, dtype=dtype, count=count * width, offset=pos)
                parts[topic][i].append(arr.reshape((count,) + shape))
                pos += arr.nbytes
    return {t: {c: np.concatenate(p) for (c, _, _), p in zip(specs[t], parts[t])} for t in specs}


def zstd_whole_write(tables: Tables, path: Path) -> int:
    """zstd level 3 of each whole column, written to one file; returns the file size."""
    with open(path, "wb") as f:
        for table in tables.values():
            for a in table.values():
                f.write(zstandard.compress(np.ascontiguousarray(a).tobytes()))
        return f.tell()


def npz_write(tables: Tables, path: Path, compressed: bool = False) -> None:
    arrays = {flat_key(t, c): a for t, tab in tables.items() for c, a in tab.items()}
    (np.savez_compressed if compressed else np.savez)(path, **arrays)


def npz_read(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def npy_write(tables: Tables, folder: Path) -> None:
    folder.mkdir(exist_ok=True)
    for t, tab in tables.items():
        for c, a in tab.items():
            np.save(folder / f"{flat_key(t, c)}.npy", a)


def npy_read(folder: Path) -> dict[str, np.ndarray]:
    return {p.stem: np.load(p) for p in sorted(folder.glob("*.npy"))}


def mcap_read(path: Path) -> Tables:
    reader = LogReader(path)
    return {topic: reader.table(topic) for topic in reader.topics}


def same(a: Tables, b: Tables) -> bool:
    return a.keys() == b.keys() and all(
        a[t].keys() == b[t].keys() and all(np.array_equal(a[t][c], b[t][c]) for c in a[t])
        for t in a)


def folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


# -- profiling ----------------------------------------------------------------------------------
def profile(fn: Callable[[], Any], top: int = 10) -> list[dict]:
    """Functions by own (tottime) share of the call, with their cumulative share."""
    prof = cProfile.Profile()
    prof.runcall(fn)
    stats = pstats.Stats(prof)
    total = sum(v[2] for v in stats.stats.values()) or 1.0
    rows = []
    for (file, line, name), (_, ncalls, tt, ct, _) in stats.stats.items():
        short = f"{Path(file).parent.name}/{Path(file).name}:{line}({name})" if line else name
        rows.append({"function": short, "calls": ncalls, "tottime_s": tt, "cumtime_s": ct,
                     "own_share": tt / total, "cum_share": ct / total})
    rows.sort(key=lambda r: r["tottime_s"], reverse=True)
    return rows[:top]


# -- the benchmark ------------------------------------------------------------------------------
def bench_workload(name: str, tables: Tables, names: dict[str, str], tmp: Path,
                   repeats: int) -> tuple[list[dict], dict]:
    raw = raw_bytes(tables)
    rows: list[dict] = []

    def add(case: str, wall: float, cpu: float, size: int | None = None, note: str = ""):
        rows.append({"workload": name, "case": case, "wall_s": wall, "cpu_s": cpu,
                     "mb_per_s": raw / 1e6 / wall if wall else None,
                     "bytes": size, "size_vs_raw": size / raw if size else None, "note": note})

    meta = {"benchmark": "bench_logs", "workload": name}
    log = tmp / f"{name}.mcap"
    w, c, _ = timed(lambda: write_log(log, tables, meta, names), repeats)
    add("write: write_log (mcap)", w, c, log.stat().st_size, "incl. fsync + SHA-256")
    zb = tmp / f"{name}.zstd-batches"
    w_zb, c_zb, index = timed(lambda: zstd_batches_write(tables, zb), repeats)
    add("write: zstd-3 per batch", w_zb, c_zb, zb.stat().st_size,
        f"{batch_rows(next(iter(tables.values())))} rows/batch")
    zw = tmp / f"{name}.zstd-whole"
    w2, c2, size = timed(lambda: zstd_whole_write(tables, zw), repeats)
    add("write: zstd-3 whole columns", w2, c2, size)
    npz = tmp / f"{name}.npz"
    w3, c3, _ = timed(lambda: npz_write(tables, npz), repeats)
    add("write: np.savez (.npz)", w3, c3, npz.stat().st_size)
    npy = tmp / f"{name}-npy"
    w4, c4, _ = timed(lambda: npy_write(tables, npy), repeats)
    add("write: np.save per array", w4, c4, folder_bytes(npy))
    npzc = tmp / f"{name}-c.npz"
    w5, c5, _ = timed(lambda: npz_write(tables, npzc, compressed=True), 1)
    npzc_bytes = npzc.stat().st_size
    add("write: np.savez_compressed", w5, c5, npzc_bytes, "1 run")

    r, rc, got = timed(lambda: mcap_read(log), repeats)
    ok_mcap = same(got, tables)
    del got
    add("read: LogReader.table (all)", r, rc, note="" if ok_mcap else "MISMATCH")
    r_zb, rc_zb, got = timed(lambda: zstd_batches_read(tables, zb, index), repeats)
    ok_zb = same(got, tables)
    del got
    add("read: zstd-3 per batch", r_zb, rc_zb, note="" if ok_zb else "MISMATCH")
    r3, rc3, _ = timed(lambda: npz_read(npz), repeats)
    add("read: np.load (.npz)", r3, rc3)
    r4, rc4, _ = timed(lambda: npy_read(npy), repeats)
    add("read: np.load per array", r4, rc4)

    for p in (npz, npzc, zb, zw):
        p.unlink()
    for p in npy.glob("*"):
        p.unlink()
    npy.rmdir()
    checks = {
        "write_ratio": w / w_zb,
        "read_ratio": r / r_zb,
        "mcap_vs_raw": log.stat().st_size / raw,
        "mcap_vs_savez_compressed": log.stat().st_size / npzc_bytes,
        "roundtrip_ok": ok_mcap and ok_zb,
    }
    return rows, checks


def bench_generation(tmp: Path, steps: int, repeats: int, gen_repeats: int):
    rows, checks = [], {}

    def add(case: str, wall: float, cpu: float, note: str = ""):
        rows.append({"workload": "generation", "case": case, "wall_s": wall, "cpu_s": cpu,
                     "mb_per_s": None, "bytes": None, "size_vs_raw": None, "note": note})

    wall = wall_world(steps)
    w, c, roll = timed(lambda: wall.rollout({}, "train", np.random.default_rng(0)), repeats)
    add(f"Wall rollout ({steps:,} steps)", w, c)
    checks["wall_rollout_s"] = w
    obj = Objects()
    w1, c1, setup = timed(lambda: obj.setup(np.random.default_rng(0)), repeats)
    add("Objects setup", w1, c1)
    w2, c2, oroll = timed(lambda: obj.rollout(setup, "train", np.random.default_rng(1)), repeats)
    add(f"Objects rollout train ({obj.train_scenes} scenes)", w2, c2, f"{oroll.n_steps:,} steps")
    checks["objects_rollout_s"] = w1 + w2
    del oroll
    spec_o = resolve("objects")
    w3, c3, _ = timed(lambda: simulate(spec_o, 0), gen_repeats)
    add('simulate(resolve("objects"), 0)', w3, c3, "both splits + queries, in memory")
    spec_w = resolve("wall")
    counter = iter(range(1_000_000))
    w4, c4, _ = timed(lambda: generate(spec_w, 0, out=tmp / f"wall-gen-{next(counter)}"),
                      gen_repeats)
    add('generate(resolve("wall"), 0)', w4, c4, "simulate + hash + 2 logs + manifest")
    return rows, checks, roll


def _s(seconds: float) -> str:
    return f"{seconds:.3f}" if seconds >= 0.01 else f"{seconds:.5f}"


def markdown(rows: list[dict], checks: dict[str, dict]) -> str:
    out = ["| workload | case | wall s | CPU s | MB/s (raw) | size MB | size/raw | note |",
           "|---|---|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        mbs = f"{r['mb_per_s']:.0f}" if r["mb_per_s"] else ""
        size = f"{r['bytes'] / 1e6:.1f}" if r["bytes"] else ""
        ratio = f"{r['size_vs_raw']:.3f}" if r["size_vs_raw"] else ""
        out.append(f"| {r['workload']} | {r['case']} | {_s(r['wall_s'])} | {_s(r['cpu_s'])} | "
                   f"{mbs} | {size} | {ratio} | {r['note']} |")
    out += ["", "| check | workload | value | target | ok |", "|---|---|---:|---:|---|"]
    for wl, ch in checks.items():
        for key, value in ch.items():
            if key in TARGETS:
                limit, what = TARGETS[key]
                out.append(f"| {what} | {wl} | {value:.3f} | <= {limit:g} | "
                           f"{'yes' if value <= limit else '**NO**'} |")
            elif isinstance(value, bool):
                out.append(f"| {key} | {wl} | {value} | True | {'yes' if value else '**NO**'} |")
            else:
                out.append(f"| {key} | {wl} | {value:.3f} | | |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, help="also write the results as JSON here")
    ap.add_argument("--repeats", type=int, default=3, help="runs per timing (best is kept)")
    ap.add_argument("--gen-repeats", type=int, default=None,
                    help="runs of simulate/generate (default: --repeats)")
    ap.add_argument("--steps", type=int, default=1_000_000,
                    help=f"steps per workload (a multiple of {EPISODE_STEPS})")
    ap.add_argument("--profile", action="store_true",
                    help="profile write_log and LogReader even if every target is met")
    args = ap.parse_args(argv)
    if args.steps < EPISODE_STEPS or args.steps % EPISODE_STEPS:
        ap.error(f"--steps must be a positive multiple of {EPISODE_STEPS}")
    gen_repeats = args.gen_repeats or args.repeats

    rows: list[dict] = []
    checks: dict[str, dict] = {}
    profiles: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory(prefix="smcbench-bench-") as tmpdir:
        tmp = Path(tmpdir)
        print("generation ...", file=sys.stderr, flush=True)
        g_rows, g_checks, roll = bench_generation(tmp, args.steps, args.repeats, gen_repeats)
        workloads = {
            "wall": (wall_tables(roll), {"/obs": "smcbench.wall.Observations",
                                         "/truth": "smcbench.wall.Truth"}),
            "sensor100": (sensor100_tables(args.steps),
                          {"/obs": "smcbench.synthetic.Observations"}),
        }
        del roll
        for name, (tables, names) in workloads.items():
            print(f"workload {name} ({raw_bytes(tables) / 1e6:.0f} MB raw) ...", file=sys.stderr,
                  flush=True)
            w_rows, w_checks = bench_workload(name, tables, names, tmp, args.repeats)
            rows += w_rows
            checks[name] = w_checks
            missed = w_checks["write_ratio"] > TARGETS["write_ratio"][0] or \
                w_checks["read_ratio"] > TARGETS["read_ratio"][0]
            if args.profile or missed:
                log = tmp / f"{name}.mcap"
                profiles[f"{name}: write_log"] = profile(
                    lambda: write_log(log, tables, {"workload": name}, names))
                profiles[f"{name}: LogReader"] = profile(lambda: mcap_read(log))
            (tmp / f"{name}.mcap").unlink()
        rows += g_rows
        checks["generation"] = g_checks

    table = markdown(rows, checks)
    print(table)
    for key, prof in profiles.items():
        print(f"\n### profile {key} (own time share, top {len(prof)})\n")
        print("| function | calls | own s | own % | cum % |\n|---|---:|---:|---:|---:|")
        for p in prof:
            print(f"| {p['function']} | {p['calls']} | {p['tottime_s']:.3f} | "
                  f"{100 * p['own_share']:.1f} | {100 * p['cum_share']:.1f} |")
    if args.json:
        result = {
            "steps": args.steps, "repeats": args.repeats, "gen_repeats": gen_repeats,
            "env": {"python": platform.python_version(), "numpy": np.__version__,
                    "zstandard": zstandard.__version__, "machine": platform.machine(),
                    "cpus": os.cpu_count(),
                    "threads": {v: os.environ.get(v) for v in
                                ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}},
            "targets": {k: v[0] for k, v in TARGETS.items()},
            "rows": rows, "checks": checks, "profiles": profiles, "markdown": table,
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
