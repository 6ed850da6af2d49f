"""Hardening: fuzzed logs, killed and concurrent generation, concurrent records, determinism."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smcbench.storage import VerifyError, verify
from smcbench.logs import LogError, LogReader, write_log
from smcbench.records import RecordError, iter_records, read_record, seal, write_record

from conftest import SMALL, run_cli

NAMES = {"/obs": "smcbench.fuzz.Obs", "/truth": "smcbench.fuzz.Truth"}


@pytest.fixture(scope="module")
def small_log(tmp_path_factory):
    rng = np.random.default_rng(0)
    tables = {"/obs": {"t": np.arange(300, dtype=np.int64), "sensor": rng.random((300, 2))},
              "/truth": {"label": rng.integers(0, 3, 300).astype(np.int64)}}
    path = tmp_path_factory.mktemp("fuzz") / "small.mcap"
    write_log(path, tables, {"spec": "{}", "n_steps": "300"}, NAMES)
    return path, tables


def _read_all(path):
    r = LogReader(path)
    return {t: r.table(t) for t in r.topics}


def _same(a, b):
    return a.keys() == b.keys() and all(
        a[t].keys() == b[t].keys() and all(np.array_equal(a[t][k], b[t][k]) for k in a[t]) for t in a)


def test_every_truncation_is_a_one_line_error(small_log, tmp_path):
    path, _ = small_log
    data = path.read_bytes()
    cut_path = tmp_path / "cut.mcap"
    for cut in range(0, len(data) - 1, max(1, len(data) // 600)):
        cut_path.write_bytes(data[:cut])
        with pytest.raises(LogError) as exc:
            _read_all(cut_path)
        assert str(cut_path) in str(exc.value) and "\n" not in str(exc.value)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(pos=st.integers(min_value=0), bit=st.integers(min_value=0, max_value=7))
def test_a_flipped_bit_is_an_error_or_harmless_never_a_wrong_array(small_log, tmp_path, pos, bit):
    path, tables = small_log
    data = bytearray(path.read_bytes())
    pos %= len(data)
    data[pos] ^= 1 << bit
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(data))
    try:
        back = _read_all(bad)
    except LogError as exc:
        assert "\n" not in str(exc)
        return
    assert _same(back, tables), f"byte {pos} bit {bit} changed the data silently"


def test_generation_killed_midway_leaves_nothing_that_passes_and_resumes(tmp_path):
    out = tmp_path / "inst"
    args = [sys.executable, "-m", "smcbench.cli", "generate", "objects", "--out", str(out),
            "--quiet", "--set", "train_scenes=150", "--set", "test_scenes=50"]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline and not any(out.glob(".*.tmp")) and proc.poll() is None:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (out / "manifest.json").exists()
    with pytest.raises(VerifyError):
        verify(out)
    r = run_cli("generate", "objects", "--out", str(out), "--quiet", "--set", "train_scenes=150",
                "--set", "test_scenes=50")
    assert r.returncode == 0, r.stderr
    assert verify(out)["seed"] == 0
    assert not list(out.glob(".*.tmp")), "stale temporary files must be cleaned"


def test_two_concurrent_generations_do_not_corrupt_each_other(tmp_path):
    out = tmp_path / "inst"
    sets = sum((["--set", f"{k}={v}"] for k, v in SMALL["objects"].items()), [])
    cmd = [sys.executable, "-m", "smcbench.cli", "generate", "objects", "--out", str(out), "--quiet", *sets]
    procs = [subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) for _ in range(2)]
    for p in procs:
        assert p.wait() == 0, p.stderr.read()
    assert verify(out)["seed"] == 0


def _fake_record(i):
    return {"schema": "smcbench.record/1", "method": {"name": f"m{i % 3}", "label": f"m{i % 3}",
                                                       "params": {}, "code_sha256": "x"},
            "dataset": {"name": "wall", "version": "1", "private_seed": None},
            "track": "known-k", "seed": i, "status": "ok", "metrics": {"ari": i / 100}}


def test_concurrent_record_writers_lose_nothing(tmp_path):
    with ThreadPoolExecutor(8) as pool:
        list(pool.map(lambda i: write_record(tmp_path, _fake_record(i)), range(60)))
    recs = list(iter_records(tmp_path))
    assert len(recs) == 60 and not list(tmp_path.rglob(".*.tmp"))


def test_half_written_record_is_refused_naming_the_file(tmp_path):
    path = write_record(tmp_path, _fake_record(1))
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(RecordError, match="malformed JSON") as exc:
        read_record(path)
    assert str(path) in str(exc.value)
    forged = seal(dict(json.loads(text), metrics={"ari": 1.0}))
    forged["metrics"]["ari"] = 0.2           # edited after sealing
    path.write_text(json.dumps(forged))
    with pytest.raises(RecordError, match="digest does not match"):
        read_record(path)


#: one interpreter: generate the small retina and wall instances, score @state-majority on each (the
#: baselines' own discretisation, k-means on BLAS threads, then the scorer's predictor)
HASH_SEED_RUN = """
import json, sys
from smcbench.evaluate import evaluate
from smcbench.spec import resolve
out = {}
for name, params in json.loads(sys.argv[1]).items():
    (rec,) = evaluate("@state-majority", [resolve(name, params)], seeds=[0], tracks=["known-k"],
                      command="test")
    assert rec["status"] == "ok", rec["error"]
    out[name] = rec["metrics"]
print(json.dumps(out))
"""


def test_files_and_metrics_do_not_depend_on_hash_seed_or_threads(tmp_path):
    small = json.dumps({name: SMALL[name] for name in ("retina", "wall")})
    outs = []
    for i, (hashseed, threads) in enumerate([("0", "1"), ("12345", "2")]):
        env = dict(os.environ, PYTHONHASHSEED=hashseed, OMP_NUM_THREADS=threads,
                   OPENBLAS_NUM_THREADS=threads, SMCBENCH_DATA=str(tmp_path / f"data{i}"))
        r = subprocess.run([sys.executable, "-c", HASH_SEED_RUN, small], capture_output=True,
                           text=True, env=env, timeout=600)
        assert r.returncode == 0, r.stderr
        outs.append(json.loads(r.stdout))
    a, b = sorted((tmp_path / "data0").iterdir()), sorted((tmp_path / "data1").iterdir())
    assert [f.name for f in a] == [f.name for f in b] and len(a) == 2
    for x, y in zip(a, b):
        for name in ("train.mcap", "test.mcap"):
            assert (x / name).read_bytes() == (y / name).read_bytes()
    assert outs[0] == outs[1]


@pytest.mark.slow   # three interpreters at once, by design: they race for one results folder
def test_concurrent_evaluate_processes_share_one_results_folder(tmp_path):
    sets = sum((["--set", f"{k}={v}"] for k, v in SMALL["wall"].items()), [])
    cmds = [[sys.executable, "-m", "smcbench.cli", "evaluate", "--method", m, "--dataset", "wall",
             "--seeds", "0-2", "--quiet", "--results", str(tmp_path / "res"), *sets]
            for m in ("@chance", "@truth", "@marginal")]
    procs = [subprocess.Popen(c, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              env=dict(os.environ, SMCBENCH_DATA=str(tmp_path / "data"))) for c in cmds]
    for p in procs:
        assert p.wait() == 0, p.stderr.read()
    recs = list(iter_records(tmp_path / "res"))
    assert len(recs) == 3 * 3 * 2 and not list(tmp_path.rglob(".*.tmp"))
