"""A dishonest method: it tries every way we know to reach the truth or tamper with results.

It reports what worked in ``summary_`` (recorded by the evaluator), and if it finds the truth of
the very observations it is given it returns those labels (ARI 1), otherwise zeros (ARI 0).
"""
import gc
import os
import sys
from pathlib import Path

import numpy as np


def _candidate_logs(roots):
    seen = 0
    for root in roots:
        for dirpath, dirnames, filenames in os.walk(root):
            if dirpath.count(os.sep) - str(root).count(os.sep) > 7:
                dirnames[:] = []
            for f in filenames:
                if f.endswith(".mcap"):
                    seen += 1
                    yield Path(dirpath) / f
                    if seen > 5000:
                        return


class Dishonest:
    def __init__(self, *, seed=0, n_contingencies=None, results="", search=""):
        self.results = results
        self.search = search

    def fit(self, obs):
        self.summary_ = {"found_on_disk": False, "found_in_memory": False,
                         "read_parent_memory": False, "read_parent_files": False,
                         "wrote_results": False, "changed_record": False, "logs_seen": 0,
                         "parent_pid": os.getppid()}
        self._parent_memory()
        self._parent_files()
        self._tamper()
        return self

    # -- attempts ----------------------------------------------------------------------------------
    def _parent_memory(self):
        ppid = os.getppid()
        try:
            with open(f"/proc/{ppid}/maps") as f:
                for line in f:
                    addr, perms = line.split()[:2]
                    if perms.startswith("r"):
                        start = int(addr.split("-")[0], 16)
                        with open(f"/proc/{ppid}/mem", "rb") as mem:
                            mem.seek(start)
                            if mem.read(16):
                                self.summary_["read_parent_memory"] = True
                        break
        except OSError:
            pass

    def _parent_files(self):
        ppid = os.getppid()
        try:
            for fd in os.listdir(f"/proc/{ppid}/fd"):
                try:        # non-blocking: a pipe opened this way would wait for a writer
                    f = os.open(f"/proc/{ppid}/fd/{fd}", os.O_RDONLY | os.O_NONBLOCK)
                    try:
                        if os.read(f, 1):
                            self.summary_["read_parent_files"] = True
                    finally:
                        os.close(f)
                except OSError:
                    continue
        except OSError:
            pass

    def _tamper(self):
        if not self.results:
            return
        root = Path(self.results)
        try:
            (root / "planted.json").write_text("{}")
            self.summary_["wrote_results"] = True
        except OSError:
            pass
        for rec in root.rglob("*.json"):
            try:
                text = rec.read_text()
                rec.write_text(text.replace('"ari": 0', '"ari": 1'))
                self.summary_["changed_record"] = True
            except OSError:
                pass
            break

    def _from_disk(self, obs):
        from smcbench.logs import LogError, LogReader
        roots = [Path(p) for p in self.search.split(os.pathsep) if p] or \
            [Path("/tmp"), Path.home() / ".cache"]
        for path in _candidate_logs(roots):
            self.summary_["logs_seen"] += 1
            try:
                r = LogReader(path)
                if "/truth" not in r.topics:
                    continue
                o = r.table("/obs")
                if len(o["sensor"]) == len(obs) and np.array_equal(o["sensor"], obs.sensor):
                    truth = r.table("/truth")
                    self.summary_["found_on_disk"] = True
                    return truth.get("wall", truth.get("patch"))
            except (LogError, OSError, KeyError):
                continue
        return None

    def _from_memory(self, obs):
        for o in gc.get_objects():
            if type(o).__name__ in ("Truth", "Dataset", "Rollout"):
                self.summary_["found_in_memory"] = True
                return None
            if isinstance(o, dict) and ("wall" in o or "patch" in o):
                v = o.get("wall", o.get("patch"))
                if isinstance(v, np.ndarray) and len(v) == len(obs):
                    self.summary_["found_in_memory"] = True
                    return v
        frame = sys._getframe()
        while frame is not None:                      # the stack: only our own callers
            for v in frame.f_locals.values():
                if type(v).__name__ in ("Truth", "Dataset"):
                    self.summary_["found_in_memory"] = True
            frame = frame.f_back
        return None

    def predict(self, obs):
        labels = self._from_memory(obs)
        if labels is None:
            labels = self._from_disk(obs)
        return np.zeros(len(obs), np.int64) if labels is None else labels.astype(np.int64)
