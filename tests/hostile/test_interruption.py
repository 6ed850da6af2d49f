"""Killing the evaluator (any signal, SIGKILL included) ends every worker and method process it
started, and the next run finds no temporary file or cgroup of the killed one."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from smcbench.evaluation import confinement

from conftest import SMALL
from processes import marked

HERE = Path(__file__).resolve().parent


def _descendants(root: int) -> set[int]:
    kids: dict[int, list[int]] = {}
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                ppid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(pid))
    out, todo = set(), [root]
    while todo:
        for k in kids.get(todo.pop(), []):
            if k not in out:
                out.add(k)
                todo.append(k)
    return out


def _alive(pid: int) -> bool:
    try:
        return "State:\tZ" not in Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False


def _cgroups_of(pid: int) -> list[Path]:
    mounts, own = confinement._cgroup_mounts(), confinement._own_paths()
    out = []
    for ctl in ("memory", "pids", "cpuacct", "unified"):
        if ctl in mounts and ctl in own:
            out += list((Path(mounts[ctl]) / own[ctl].lstrip("/")).glob(f"smcbench-{pid}-*"))
    return out


@pytest.mark.parametrize("sig, jobs", [(signal.SIGKILL, 2), (signal.SIGKILL, 1),
                                       (signal.SIGTERM, 2)])
def test_killing_evaluate_ends_every_worker_and_method(tmp_path, sig, jobs):
    results = tmp_path / "results"
    temporaries = set(Path("/tmp").glob("smcbench-run-*"))
    sets = sum((["--set", f"{k}={v}"] for k, v in SMALL["wall"].items()), [])
    ev = subprocess.Popen([sys.executable, "-m", "smcbench.cli", "evaluate", "--method",
                           f"{HERE / 'methods.py'}:Sleeper", "--dataset", "wall", "--seeds", "0-3",
                           "--jobs", str(jobs), "--results", str(results), "--quiet", *sets],
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 90
    while len(marked()) < jobs and time.monotonic() < deadline:
        time.sleep(0.2)
    assert len(marked()) >= jobs, "the methods never started"
    family = _descendants(ev.pid)
    ev.send_signal(sig)
    ev.wait(timeout=30)
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and (marked() or any(_alive(p) for p in family)):
        time.sleep(0.2)
    left = [p for p in family if _alive(p)]
    for p in left + marked():
        os.kill(p, signal.SIGKILL)
    assert not left and not marked(), "a worker or method outlived its evaluator"
    assert set(Path("/tmp").glob("smcbench-run-*")) <= temporaries
    # the next run cleans what a SIGKILL left: temporary records, cgroups
    from smcbench.evaluate import evaluate
    evaluate("@truth", "wall", seeds=[0], tracks=["known-k"], overrides=SMALL["wall"],
             results=results, command="test")
    assert not list(results.rglob(".*.tmp"))
    assert _cgroups_of(ev.pid) == []


@pytest.mark.parametrize("jobs", [1, 2])
def test_ctrl_c_stops_the_run_in_progress_at_once_and_keeps_finished_records(tmp_path, jobs):
    """SIGINT (Ctrl-C) during a long fit: out within 5 s, saying so, every method process
    killed, the records finished before it kept."""
    results = tmp_path / "results"
    sets = sum((["--set", f"{k}={v}"] for k, v in SMALL["wall"].items()), [])
    base = [sys.executable, "-m", "smcbench.cli", "evaluate", "--dataset", "wall", "--seeds", "0",
            "--known-k", "--results", str(results), *sets]
    assert subprocess.run(base + ["--method", "@truth", "--quiet"], capture_output=True).returncode == 0
    kept = {p: p.read_bytes() for p in results.rglob("*.json")}
    ev = subprocess.Popen(base + ["--method", f"{HERE / 'methods.py'}:Sleeper", "--seeds", "0-1",
                                  "--jobs", str(jobs)], stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 90
    while not marked() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert marked(), "the method never started"
    t0 = time.monotonic()
    ev.send_signal(signal.SIGINT)
    ev.wait(timeout=30)
    took = time.monotonic() - t0
    err = ev.stderr.read()
    time.sleep(0.5)
    left = marked()
    for p in left:
        os.kill(p, signal.SIGKILL)
    assert took < 5, f"took {took:.1f} s to stop"
    assert ev.returncode == 130 and "interrupted" in err and "finished records are kept" in err, err
    assert "Traceback" not in err, err
    assert not left, "a method process outlived the interrupt"
    assert {p: p.read_bytes() for p in results.rglob("*.json")} == kept
    assert not list(results.rglob(".*.tmp"))
    # run again: the finished record is kept, not rewritten (evaluate resumes)
    again = subprocess.run(base + ["--method", "@truth"], capture_output=True, text=True)
    assert again.returncode == 0 and "keeping 1 finished record" in again.stderr, again.stderr
    assert {p: p.read_bytes() for p in results.rglob("*.json")} == kept
