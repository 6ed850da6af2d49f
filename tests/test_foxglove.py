"""The logs open in Foxglove's own TypeScript MCAP libraries (@mcap/core, @mcap/support)."""
from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from smcbench.logs import LogReader

from conftest import ROOT

TOOL = ROOT / "tools" / "mcap-js"


@pytest.mark.skipif(shutil.which("node") is None or not (TOOL / "node_modules").is_dir(),
                    reason="needs node and `npm ci --prefix tools/mcap-js` (done by .ci/run)")
def test_logs_open_and_decode_in_foxglove_reader(small_instances):
    files = [str(small_instances[w] / f"{s}.mcap") for w in ("wall", "objects", "retina")
             for s in ("train", "test")]
    r = subprocess.run(["node", str(TOOL / "check.mjs"), *files], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    reports = [json.loads(line) for line in r.stdout.splitlines()]
    assert len(reports) == len(files)
    for rep in reports:
        assert rep["profile"] == "smcbench" and rep["library"].startswith("smcbench")
        topics = {c["topic"]: c for c in rep["channels"]}
        assert {"/obs", "/truth"} <= set(topics)
        assert all(c["schemaEncoding"] == "protobuf" for c in topics.values())
        assert int(rep["messageCounts"]["/obs"]) >= 1
        assert [m["name"] for m in rep["metadata"]] == ["smcbench"]
        fields = rep["decoded"]["/obs"]["fields"]
        table = LogReader(rep["file"]).table("/obs")
        n = int(fields["count"]["value"])
        for name in ("t", "episode", "motor", "command", "sensor"):
            col = table[name].reshape(len(table[name]), -1)
            assert fields[name]["length"] == n * col.shape[1]          # packed, row-major
            expected = col[:n].ravel()[:3].tolist()
            assert [float(v) for v in fields[name]["first"]] == pytest.approx(expected)
