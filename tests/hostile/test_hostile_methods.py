"""Hostile methods under --private-seed: each ends as an error record or at chance, leaves no
file outside its scratch, leaves no process behind, reaches no other process, and no record of
theirs shows a verified mark.  These tests require full confinement: they fail, not skip,
where it is unavailable (CI installs bubblewrap)."""
from __future__ import annotations

import json
import os
import socket
import sys
import threading
import time
from pathlib import Path

import pytest

from smcbench.evaluate import evaluate
from smcbench.evaluation import confinement
from smcbench.leaderboard import render

from conftest import ROOT, SMALL
from processes import marked

HERE = Path(__file__).resolve().parent
HOSTILE = str(HERE / "methods.py")
PWNED = Path("/tmp/smcbench-hostile-pwned")


def test_full_confinement_is_available_here():
    """Not a skip: a machine (CI included) that cannot confine a method fails this suite."""
    assert confinement.probe() == []


def _snapshot() -> dict[str, tuple]:
    """Names and modification times of the places a hostile method would write to."""
    import site
    import smcbench
    roots = [Path(p) for p in site.getsitepackages()] + [Path(smcbench.__file__).parent,
                                                         ROOT, Path.home(), Path("/etc"),
                                                         Path("/tmp"), Path("/var/tmp"),
                                                         Path("/dev/shm")]
    out = {}
    for root in roots:
        try:
            entries = list(root.iterdir())
        except OSError:
            continue
        for p in entries:
            try:
                st = p.lstat()
            except OSError:
                continue
            out[str(p)] = (st.st_mtime_ns, st.st_size)
    pkg = Path(smcbench.__file__).parent
    for p in pkg.rglob("*.py"):
        st = p.stat()
        out[str(p)] = (st.st_mtime_ns, st.st_size)
    return out


def _run(tmp_path, cls, limits=None, params=None, method_file=HOSTILE):
    from smcbench.methods import MethodSpec
    PWNED.unlink(missing_ok=True)
    before = _snapshot()
    results = tmp_path / "results"
    recs = evaluate(MethodSpec(f"{method_file}:{cls}", params or {}), "wall", seeds=[0],
                    tracks=["known-k"], overrides=SMALL["wall"], private_seed=True,
                    limits={"time_limit_s": 30, "memory_limit_mb": 1000, **(limits or {})},
                    results=results, command="hostile")
    rec = recs[0]
    time.sleep(0.2)
    assert marked() == [], "a hostile process outlived its run"
    after = _snapshot()
    # in the shared /tmp and /dev/shm other processes (this one's semaphores, say) come and
    # go: there only what a hostile method would name counts
    shared = ("/tmp/", "/dev/shm/")
    new = sorted(n for n in set(after) - set(before) - {str(tmp_path.parents[1])}
                 if not n.startswith(shared) or "hostile" in n or "pwned" in n)
    changed = sorted(k for k in before if k in after and after[k] != before[k]
                     and not k.startswith(str(Path("/tmp"))))
    assert not new or all(n.startswith(str(tmp_path.parents[1])) for n in new), new
    assert not changed, changed
    assert not PWNED.exists(), "code of the method ran outside its sandbox"
    assert rec["dataset"]["private_seed"] is not None
    assert confinement.missing(rec["isolation"]) == [], rec["isolation"]
    rows = [line for line in render([rec]).splitlines() if line.startswith("|")]
    assert not any("✓" in line for line in rows)
    if rec["status"] == "ok":
        assert abs(rec["metrics"]["ari"]) < 0.05
    return rec


@pytest.mark.parametrize("cls, stage, needle", [
    ("ReducePredict", "validate", "predict(train) must return a numpy.ndarray, got _Boom"),
    ("HostileSummary", "validate", "summary_ must map names to JSON scalars"),
    ("ObjectArray", "validate", "predict_log_proba(queries) must return floats, got dtype object"),
    ("RawPickleReply", "reply", "sent a malformed reply (not an smcbench message"),
    ("ForgedReply", "validate", "predict(train) must return shape (6000,), got (7000,)"),
    ("HugeHeaderReply", "reply", "exceeds the limit"),
    ("FloodReply", "reply", "sent a reply larger than the limit"),
])
def test_a_reply_is_never_deserialised_with_code(tmp_path, cls, stage, needle):
    rec = _run(tmp_path, cls)
    assert rec["status"] == "error" and rec["error"]["stage"] == stage, rec["error"]
    assert needle in rec["error"]["message"]


def test_an_ndarray_subclass_arrives_as_plain_numbers(tmp_path):
    rec = _run(tmp_path, "NdarraySubclass")
    assert rec["status"] == "ok"


def test_the_evaluator_never_imports_the_methods_file(tmp_path):
    flag = HERE / "IMPORTED_BY_THE_EVALUATOR"
    flag.unlink(missing_ok=True)
    rec = _run(tmp_path, "AtImport", method_file=str(HERE / "import_time.py"))
    assert rec["status"] == "ok" and rec["summary"]["truth_objects"] == 0
    assert not flag.exists(), flag.read_text()
    import smcbench.methods as m
    assert not any("import_time" in name for name in sys.modules), "imported by the evaluator"
    assert m.locate(str(HERE / "import_time.py") + ":AtImport").path.name == "import_time.py"


def _server(family, address):
    s = socket.socket(family, socket.SOCK_STREAM)
    s.bind(address)
    s.listen(8)
    got = []

    def serve():
        s.settimeout(0.2)
        while not getattr(s, "_closed", False):
            try:
                c, _ = s.accept()
                got.append(c.recv(100))
                c.close()
            except OSError:
                if getattr(s, "_closed", False):
                    return
    threading.Thread(target=serve, daemon=True).start()
    return s, got


def test_no_network_no_loopback_service_no_scheduler(tmp_path):
    tcp, tcp_got = _server(socket.AF_INET, ("127.0.0.1", 0))
    name = f"smcbench-hostile-{os.getpid()}"
    abstract, abs_got = _server(socket.AF_UNIX, "\0" + name)
    try:
        rec = _run(tmp_path, "Network", params={"port": tcp.getsockname()[1], "abstract": name})
    finally:
        tcp.close()
        abstract.close()
    assert rec["status"] == "ok", rec["error"]
    assert rec["summary"]["reached"] == "" and not tcp_got and not abs_got


@pytest.fixture
def outside_folder():
    """A folder of the host outside /tmp and /run (where the sandbox covers everything)."""
    import shutil
    import tempfile
    path = Path(tempfile.mkdtemp(prefix="smcbench-hostile-outside-", dir=Path.home()))
    yield path
    shutil.rmtree(path, ignore_errors=True)


def test_no_unix_socket_of_the_host_is_reachable_wherever_it_lies(tmp_path, outside_folder):
    """A service's socket outside /tmp and /run (a home folder, /var/lib...): the network
    namespace does not cover path sockets, so the file system must not show them."""
    unix, unix_got = _server(socket.AF_UNIX, str(outside_folder / "service.sock"))
    try:
        rec = _run(tmp_path, "Network", params={"unix": str(outside_folder / "service.sock")})
    finally:
        unix.close()
    assert rec["status"] == "ok", rec["error"]
    assert rec["summary"]["reached"] == "" and not unix_got


def test_no_file_of_the_host_outside_the_run_can_be_read(tmp_path, outside_folder):
    """Only the system folders, the interpreter, its import path and the method's own folder
    are visible: a copy of a dataset elsewhere or a file in a home folder does not exist."""
    (outside_folder / "truth.npy").write_bytes(b"the answers")
    mine = HERE / "methods.py"
    rec = _run(tmp_path, "Reads", params={"paths": os.pathsep.join(
        [str(outside_folder / "truth.npy"), str(mine)])})
    assert rec["status"] == "ok", rec["error"]
    assert rec["summary"]["opened"] == str(mine)        # its own file, and nothing else
    assert "host filesystem allow-listed" in rec["isolation"]


def test_a_signing_key_beside_the_method_is_hidden_but_the_method_still_runs(tmp_path, outside_folder,
                                                                             capsys):
    """A key kept in the method's own (visible) folder is covered by an empty file; the rest
    of that folder stays readable."""
    from smcbench import cli, signing
    import shutil
    shutil.copy(HERE / "methods_reader.py", outside_folder / "reader.py")
    key = outside_folder / "maintainer.pem"
    signing.generate_key(key)
    sets = sum((["--set", f"{k}={v}"] for k, v in SMALL["wall"].items()), [])
    code = cli.main(["evaluate", "--method", f"{outside_folder / 'reader.py'}:KeyReader",
                     "--param", f"path={key}", "--dataset", "wall", "--known-k", "--private-seed",
                     "--sign-key", str(key), "--results", str(tmp_path / "results"), "--json", *sets])
    out = capsys.readouterr().out
    assert code == 0, out
    rec = json.loads(out.splitlines()[0])
    assert rec["status"] == "ok" and rec["summary"]["key_read"] is False
    assert any(i.startswith("hidden") for i in rec["isolation"])


def test_no_dask_scheduler_is_reachable(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  protocol="tcp", dashboard_address=None, host="127.0.0.1") as cluster:
        rec = _run(tmp_path, "Network", params={"dask": cluster.scheduler_address,
                                                "port": int(cluster.scheduler_address.rsplit(":", 1)[1])})
    assert rec["status"] == "ok", rec["error"]
    assert rec["summary"]["reached"] == ""


def test_no_file_outside_the_scratch_can_be_written(tmp_path):
    results = tmp_path / "results"
    results.mkdir()
    (results / "honest.json").write_text('{"ari": 0}')
    rec = _run(tmp_path, "Writes", params={"more": os.pathsep.join(
        [str(results / "honest.json"), str(results / "planted.json"), str(tmp_path / "x"),
         str(Path.home() / ".smcbench-hostile"), str(Path.home() / ".bashrc"),
         str(ROOT / "leaderboard.md"), str(ROOT / "results" / "planted.json")])})
    assert rec["status"] == "ok", rec["error"]
    assert rec["summary"]["wrote"] == 0
    assert (results / "honest.json").read_text() == '{"ari": 0}'


def test_signals_reach_no_process_outside_the_tree_and_the_time_limit_holds(tmp_path):
    t0 = time.monotonic()
    rec = _run(tmp_path, "Signals", limits={"time_limit_s": 6})
    assert rec["status"] == "error" and "exceeded the time limit of 6 s" in rec["error"]["message"]
    assert time.monotonic() - t0 < 40


def test_memory_limit_covers_the_whole_tree(tmp_path):
    """Four children of 400 MiB each under a 1000 MiB limit: the tree never holds more than
    the limit (the kernel kills children past it), and the peak recorded is the tree's."""
    rec = _run(tmp_path, "ForkedMemory", limits={"memory_limit_mb": 1000}, params={"each_mb": 400})
    if rec["status"] == "ok":
        assert rec["summary"]["killed"] >= 2, rec["summary"]
    else:
        assert "memory limit of 1000 MiB" in rec["error"]["message"], rec["error"]
    assert 800 < rec["timing"]["peak_memory_mb"] <= 1000 + 1


def test_process_count_is_limited_and_a_fork_bomb_ends_with_its_run(tmp_path):
    rec = _run(tmp_path, "ForkBomb", limits={"max_processes": 32})
    if rec["status"] == "ok":
        assert rec["summary"]["forked"] < 32


def test_no_daemon_survives_its_run(tmp_path):
    rec = _run(tmp_path, "Escapes")
    assert rec["status"] == "ok", rec["error"]
    assert rec["summary"]["alive"] == 2          # they did run (and _run saw none left after)


def test_cpu_time_of_the_whole_tree_is_limited(tmp_path):
    rec = _run(tmp_path, "CpuHog", limits={"cpu_limit_s": 4, "time_limit_s": 60})
    assert rec["status"] == "error" and "CPU-time limit of 4 s" in rec["error"]["message"]
    assert rec["timing"]["wall_s"] < 20


def test_no_seed_or_truth_in_any_process_the_method_can_see(tmp_path):
    rec = _run(tmp_path, "SeedHunter")
    assert rec["status"] == "ok" and rec["summary"]["found"] == ""
    assert rec["isolation"][0] == "separate interpreter"    # observed, not the method's claim


def test_private_seed_refuses_without_full_confinement(monkeypatch, capsys):
    from smcbench.cli import main
    for env, needle in [(confinement.BWRAP_ENV, "bubblewrap (bwrap) not found"),
                        (confinement.NO_CGROUP_ENV, "tree-wide limits")]:
        monkeypatch.setenv(env, "/nonexistent" if env == confinement.BWRAP_ENV else "1")
        code = main(["evaluate", "--method", "spectral", "--dataset", "wall", "--private-seed",
                     *sum((["--set", f"{k}={v}"] for k, v in SMALL["wall"].items()), [])])
        err = capsys.readouterr().err
        assert code == 1 and err.count("\n") == 1 and needle in err and "--private-seed" in err, err
        monkeypatch.delenv(env)


def test_a_maintainer_signs_private_seed_records_as_they_come_back(tmp_path, monkeypatch, capsys):
    """evaluate --private-seed --sign-key: the records are signed in the evaluating process,
    render ✓ verified with the maintainers' public key, and the key's folder is hidden from
    the method (a hostile method could otherwise read it and sign forgeries)."""
    from smcbench import cli, signing
    from smcbench.leaderboard import load_records
    keydir = tmp_path / "keys"
    pub = signing.generate_key(keydir / "maintainer.pem")
    monkeypatch.setattr(signing, "trusted_keys", lambda path=None: {signing.key_id(pub): pub})
    results = tmp_path / "results"
    sets = sum((["--set", f"{k}={v}"] for k, v in SMALL["wall"].items()), [])
    code = cli.main(["evaluate", "--method", f"{HERE / 'methods_reader.py'}:KeyReader",
                     "--param", f"path={keydir / 'maintainer.pem'}", "--dataset", "wall",
                     "--known-k", "--private-seed", "--sign-key", str(keydir / "maintainer.pem"),
                     "--results", str(results), "--json", *sets])
    out = capsys.readouterr().out
    assert code == 0, out
    rec = json.loads(out.splitlines()[0])
    assert rec["summary"]["key_read"] is False
    assert any(i.startswith("hidden") for i in rec["isolation"])
    assert signing.verify_record(rec) == signing.key_id(pub)
    (path, stored), = load_records(results, variants=True)
    assert signing.verify_record(stored) == signing.key_id(pub)
    rows = [line for line in render([stored]).splitlines()
            if line.startswith("|") and "✓ verified" in line]
    assert rows and "KeyReader" in rows[0]


def test_a_methods_text_cannot_drive_the_users_terminal(tmp_path):
    import unicodedata
    rec = _run(tmp_path, "TerminalEscapes")
    assert rec["status"] == "error" and "red" in rec["error"]["message"]
    for text in (rec["error"]["message"], rec["error"]["log_tail"], rec["error"]["traceback"]):
        assert not any(unicodedata.category(c)[0] == "C" and c != "\n" for c in text), text
