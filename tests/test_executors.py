"""Runs as tasks: local processes and a Dask cluster give the same records; options fail in one line."""
from __future__ import annotations

import json
import os
import logging
import shutil
import socket
import sys
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import pytest

from smcbench.evaluation import confinement

from smcbench import cluster as dask_cluster
from smcbench import executors as ex
from smcbench.evaluation import tasks as tk
from smcbench.evaluate import TRACKS, evaluate
from smcbench.storage import verify
from smcbench.methods import MethodSpec
from smcbench.records import iter_records, read_record, write_record
from smcbench.reproduce import reproduce
from smcbench.spec import resolve

from conftest import SMALL, run_main

BAD = str(Path(__file__).with_name("methods_bad.py"))
FAST = {"time_limit_s": 60, "memory_limit_mb": 2048}
#: what legitimately differs from one run to the next (the digest covers them)
PER_RUN = ("timing", "date", "digest")
GRID_METHODS = ("@truth", "@chance", "spectral")


def _grid():
    return [resolve(name, SMALL[name]) for name in ("wall", "objects", "retina")]


def _records(root: Path) -> dict[str, dict]:
    out = {}
    for path, rec in iter_records(root):
        out[str(path.relative_to(root))] = {k: v for k, v in rec.items() if k not in PER_RUN}
    return out


def _assert_same(a: dict[str, dict], b: dict[str, dict]) -> None:
    assert sorted(a) == sorted(b)
    for key in a:
        assert a[key] == b[key], key


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """Two Dask worker processes on loopback, with a data folder of their own."""
    distributed = pytest.importorskip("distributed")
    data = tmp_path_factory.mktemp("worker-data")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  # dashboard off; its HTTP server on a free loopback port
                                  scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                  silence_logs=logging.ERROR,
                                  env={"SMCBENCH_DATA": str(data)}) as c:
        yield c.scheduler_address, data


def _evaluate_grid(pool, results: Path) -> None:
    """Every method of the grid at once, through one executor (whose workers then generate
    each instance for three submitters at the same time)."""
    def one(method):
        return evaluate(method, _grid(), seeds=[0], tracks=TRACKS, results=results, limits=FAST,
                        command="test", executor=pool)
    with ThreadPoolExecutor(len(GRID_METHODS)) as submitters:
        for recs in submitters.map(one, GRID_METHODS):
            assert [r["status"] for r in recs] == ["ok"] * 6, [r.get("error") for r in recs]


@pytest.mark.slow  # 12 sandboxed runs of a real baseline, each an interpreter importing sklearn
def test_a_dask_cluster_gives_the_records_of_local_processes(cluster, tmp_path, monkeypatch):
    address, worker_data = cluster
    here = tmp_path / "submitter-data"
    monkeypatch.setenv("SMCBENCH_DATA", str(here))
    local = ex.make_executor("process", jobs=2)
    try:
        _evaluate_grid(local, tmp_path / "local")
    finally:
        local.shutdown()
    assert len(list(here.iterdir())) == 3              # the local run generated here ...
    remote = ex.make_executor("dask", scheduler=address)
    try:
        assert "2 worker(s)" in ex.executor_label(remote) and not remote.warnings
        shutil.rmtree(here)
        _evaluate_grid(remote, tmp_path / "dask")
    finally:
        remote.shutdown()
    assert not here.exists()                            # ... the cluster's run on its workers
    assert sorted(p.name for p in worker_data.iterdir()) == sorted(
        f"{s.instance_name}-s0" for s in _grid())
    a, b = _records(tmp_path / "local"), _records(tmp_path / "dask")
    assert len(a) == len(GRID_METHODS) * 3 * len(TRACKS)
    _assert_same(a, b)     # scores, output-derived metrics, content and code hashes, isolation


def test_reproduce_on_a_dask_cluster_writes_the_same_records_and_leaderboard(cluster, tmp_path,
                                                                            monkeypatch):
    address, _ = cluster
    from smcbench.worlds import WORLDS
    for world in ("wall", "objects", "retina"):    # the quick datasets, at the tests' small sizes
        cls = WORLDS[world]
        monkeypatch.setattr(cls, "quick_overrides", {**cls.quick_overrides, **SMALL[world]})
    local = reproduce(tmp_path / "local" / "results", tmp_path / "local" / "lb.md", quick=True,
                      methods=(), jobs=2)
    remote = reproduce(tmp_path / "dask" / "results", tmp_path / "dask" / "lb.md", quick=True,
                       methods=(), executor="dask", scheduler=address)
    assert local == remote and local["failed"] == 0 and local["run"] > 0
    _assert_same(_records(tmp_path / "local" / "results"), _records(tmp_path / "dask" / "results"))
    assert (tmp_path / "local" / "lb.md").read_bytes() == (tmp_path / "dask" / "lb.md").read_bytes()
    again = reproduce(tmp_path / "dask" / "results", tmp_path / "dask" / "lb.md", quick=True,
                      methods=(), executor="dask", scheduler=address)
    assert again["kept"] == local["run"] and again["run"] == 0      # resumes by code + content


def test_two_workers_generating_one_instance_at_once_agree(tmp_path, monkeypatch):
    monkeypatch.setenv("SMCBENCH_DATA", str(tmp_path))
    task = tk.instance_task(resolve("wall", SMALL["wall"]), 3)
    with ProcessPoolExecutor(2, mp_context=get_context("spawn")) as pool:
        infos = list(pool.map(tk.prepare_instance, [task, task]))
    assert infos[0]["content_sha256"] == infos[1]["content_sha256"]
    (folder,) = list(tmp_path.iterdir())
    assert verify(folder)["content_sha256"] == infos[0]["content_sha256"]
    assert not list(folder.glob(".*.tmp"))
    # the lock is the folder itself: nothing is left in it but the logs and the manifest
    assert sorted(p.name for p in folder.iterdir()) == ["manifest.json", "test.mcap", "train.mcap"]


def _task(method="@truth", **kw):
    spec = resolve("wall", SMALL["wall"])
    info = tk.prepare_instance(tk.instance_task(spec, 0))
    args = dict(content_sha256=info["content_sha256"], command="test", limits=FAST)
    args.update(kw)
    if "code_sha256" not in args:
        args["code_sha256"] = tk.method_code_hash(method)
    return tk.run_description(MethodSpec(method), spec, 0, ["known-k"], **args)


def test_a_worker_refuses_other_data_or_other_code():
    with pytest.raises(ex.TaskError, match=r"on .*: dataset 'wall' seed 0 has content .* "
                                           r"the submitter expects 0000000000000000"):
        tk.run_task(_task(content_sha256="0" * 64))
    with pytest.raises(ex.TaskError, match=r"method '@truth' has code hash .* submitter's is 1111"):
        tk.run_task(_task(code_sha256="1" * 64))
    with pytest.raises(ex.TaskError, match="importable on every worker"):
        tk.run_task(_task(method="nope.py:Nothing", code_sha256=None))


def test_a_task_that_did_not_come_back_has_an_error_record(tmp_path):
    task = _task(content_sha256="0" * 64)
    try:
        tk.run_task(task)
    except ex.TaskError as exc:
        (rec,) = tk.failure_records(task, tk.one_line(exc))
    rec = read_record(write_record(tmp_path, rec))
    assert rec["status"] == "error" and rec["error"]["stage"] == "worker"
    assert "has content" in rec["error"]["message"] and "\n" not in rec["error"]["message"]
    assert rec["dataset"]["instance"] == resolve("wall", SMALL["wall"]).instance_name


def test_a_private_task_draws_its_own_seeds_and_runs_every_track_confined():
    task = _task(f"{BAD}:Good", private=True, content_sha256=None)
    task["tracks"] = ["known-k", "unknown-k"]
    recs = tk.run_task(task)
    assert [r["track"] for r in recs] == ["known-k", "unknown-k"]
    seeds = {(r["dataset"]["private_seed"], r["dataset"]["private_instance_seed"]) for r in recs}
    assert len(seeds) == 1 and None not in next(iter(seeds))      # one private instance
    assert "private_seed" not in json.dumps(task)                 # never in the description
    for r in recs:
        assert r["status"] == "ok", r["error"]
        assert not confinement.missing(r["isolation"])
    again = tk.run_task(task)
    assert again[0]["dataset"]["private_seed"] != recs[0]["dataset"]["private_seed"]


@pytest.mark.parametrize("kind, jobs, scheduler, needle", [
    ("dusk", 1, None, "--executor 'dusk': expected one of process, thread, dask"),
    ("process", 0, None, "--jobs 0: must be a whole number, at least 1"),
    ("process", 2, "tcp://127.0.0.1:8786", "--scheduler needs --executor dask"),
    ("dask", 1, None, "--executor dask needs --scheduler ADDRESS"),
    ("dask", 1, "nonsense:::", "--scheduler nonsense:::: invalid address"),
    ("dask", 1, "missing-file.json", "not a readable Dask scheduler file"),
])
def test_bad_executor_options_name_the_option(kind, jobs, scheduler, needle):
    if kind == "dask" and scheduler:
        pytest.importorskip("distributed")
    with pytest.raises(ex.ExecutorError) as exc:
        ex.make_executor(kind, jobs, scheduler)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_dask_executor_without_dask_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)     # import distributed -> ImportError
    with pytest.raises(ex.ExecutorError) as exc:
        ex.make_executor("dask", 1, "tcp://127.0.0.1:8786")
    assert str(exc.value) == ("--executor dask needs the 'dask' extra: "
                              "pip install 'smcbench[dask]'")


def test_unreachable_scheduler_times_out_in_one_line(monkeypatch):
    pytest.importorskip("distributed")
    with socket.socket() as s:                                 # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(dask_cluster, "CONNECT_TIMEOUT_S", 1.0)
    t0 = time.perf_counter()
    with pytest.raises(ex.ExecutorError, match=rf"--scheduler tcp://127.0.0.1:{port}: no Dask "
                                               r"scheduler answered within 1 s$"):
        ex.make_executor("dask", 1, f"tcp://127.0.0.1:{port}")
    assert time.perf_counter() - t0 < 10


def test_cli_executor_errors_are_one_line_and_help_documents_the_options(capsys, tmp_path,
                                                                        monkeypatch):
    monkeypatch.chdir(tmp_path)                 # reproduce --quick makes .smcbench-quick/ here
    for args, needle in [
        (["reproduce", "--quick", "--scheduler", "tcp://h:8786"], "--scheduler needs --executor dask"),
        (["evaluate", "--method", "@truth", "--dataset", "wall", "--executor", "dask", "--jobs", "2",
          "--scheduler", "tcp://h:8786"], "--jobs does not apply to --executor dask"),
    ]:
        code, _, err = run_main(capsys, *args)
        assert code == 1 and needle in err and err.count("\n") == 1, err
    for command in ("reproduce", "evaluate"):
        with pytest.raises(SystemExit) as exc:
            run_main(capsys, command, "--help")
        text = capsys.readouterr().out
        assert exc.value.code == 0
        for option in ("--jobs N", "--executor KIND", "--scheduler ADDRESS", "dask worker"):
            assert option in text, (command, option)


def test_task_descriptions_are_plain_json():
    task = _task()
    assert json.loads(json.dumps(task)) == task
    assert tk.spec_from_task(task).to_json() == task["spec"]


def test_a_private_instance_has_no_truth_until_every_track_has_run(monkeypatch):
    """The instance is simulated once for the method's inputs (truth dropped) and again for
    the truth only after the method's runs of every track are in."""
    import smcbench.dataset as dataset
    import smcbench.evaluation.run as run
    events = []
    real_sim, real_run = dataset.simulate, run.run_method
    monkeypatch.setattr(dataset, "simulate", lambda *a, **k: events.append("simulate") or real_sim(*a, **k))
    monkeypatch.setattr(run, "run_method", lambda *a, **k: events.append("run") or real_run(*a, **k))
    task = _task(f"{BAD}:Good", private=True, content_sha256=None)
    task["tracks"] = ["known-k", "unknown-k"]
    recs = tk.run_task(task)
    assert all(r["status"] == "ok" for r in recs)
    assert events == ["simulate", "run", "run", "simulate"]


def test_a_group_runs_each_of_its_runs_and_a_refused_one_is_its_own_error_record():
    """reproduce's task: the runs of one instance in one worker; one refused run does not take
    the others with it, and each record is the one its run alone would give."""
    good = [_task("@truth"), _task("@chance"), _task(f"{BAD}:Good", code_sha256=None)]
    bad = _task("@marginal", code_sha256="1" * 64)
    recs = tk.run_group({"runs": [good[0], bad, good[1], good[2]]})
    assert [r["method"]["label"] for r in recs][:3] == ["@truth", "@marginal", "@chance"]
    assert recs[1]["status"] == "error" and recs[1]["error"]["stage"] == "worker"
    assert "has code hash" in recs[1]["error"]["message"]
    alone = [r for t in good for r in tk.run_task(t)]
    for a, b in zip(alone, [recs[0], recs[2], recs[3]]):
        assert b["status"] == "ok", b["error"]
        assert {k: v for k, v in a.items() if k not in PER_RUN} == \
            {k: v for k, v in b.items() if k not in PER_RUN}


def test_identical_outputs_are_scored_once_and_share_their_metrics(small_instances):
    """The evaluator's score memo: keyed by the outputs' bytes, so that a reference row's
    second track reuses its first's metrics and any other labelling is scored afresh."""
    from smcbench.dataset import open_folder
    from smcbench.evaluation.instance import Instance, outputs_digest
    from smcbench.evaluation.references import reference_outputs
    from smcbench.evaluation.scoring import score
    inst = Instance(open_folder(small_instances["wall"]))
    out = reference_outputs("@truth", inst, 0)
    calls = []

    def compute(o):
        calls.append(1)
        return score(inst, o, "heldout")
    first = inst.scored_once(out, "heldout", lambda: compute(out))
    again = inst.scored_once(dict(out), "heldout", lambda: compute(out))
    assert len(calls) == 1 and first == again and first is not again
    moved = dict(out, labels_test=out["labels_test"].copy())
    moved["labels_test"][0] = (moved["labels_test"][0] + 1) % 3
    assert outputs_digest(moved) != outputs_digest(out)
    other = inst.scored_once(moved, "heldout", lambda: compute(moved))
    assert len(calls) == 2 and other == score(inst, moved, "heldout")
    # same bytes, another dtype or shape: another key
    assert outputs_digest(dict(out, labels_test=out["labels_test"].astype(np.int32))) != \
        outputs_digest(out)
    inst.scored_once(out, 0.5, lambda: compute(out))                  # another alpha
    assert len(calls) == 3


def test_a_group_checks_its_instance_once_and_again_when_it_was_regenerated(monkeypatch):
    runs = [_task("@truth"), _task("@chance"), _task("@marginal")]
    calls = []
    real = tk.generate_here

    def counting(spec, seed):
        calls.append((spec.name, seed))
        return real(spec, seed)
    monkeypatch.setattr(tk, "generate_here", counting)
    tk.release_datasets()
    assert all(r["status"] == "ok" for r in tk.run_group({"runs": runs}))
    assert len(calls) == 1                       # found and deeply checked once, not per run
    folder = real(resolve("wall", SMALL["wall"]), 0)
    manifest = folder / "manifest.json"
    manifest.write_bytes(manifest.read_bytes())  # a rewritten manifest: another file on disk
    os.utime(manifest, ns=(1, 1))
    tk.run_group({"runs": runs[:1]})
    assert len(calls) == 2
