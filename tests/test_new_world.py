"""A fourth world is one module plus one spec file: registered through the ``smcbench.worlds``
entry point, it goes through generate -> evaluate -> leaderboard with no other file touched.

The world (``tests/newworld/dial.py``) and its spec (``tests/newworld/dial.json``) are installed
here as an outside package would be: a distribution's metadata with the entry point on the
import path, and the spec's folder on ``SMCBENCH_SPEC_PATH``.
"""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent / "newworld"


@pytest.fixture
def dial_installed(tmp_path, monkeypatch):
    from smcbench.worlds import WORLDS
    site = tmp_path / "site"
    (site / "smcbench_dial").mkdir(parents=True)
    shutil.copy(HERE / "dial.py", site / "smcbench_dial" / "__init__.py")
    info = site / "smcbench_dial-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: smcbench-dial\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[smcbench.worlds]\ndial = smcbench_dial:Dial\n")
    specs = tmp_path / "specs"
    specs.mkdir()
    shutil.copy(HERE / "dial.json", specs / "dial.json")
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setenv("PYTHONPATH", str(site))
    monkeypatch.setenv("SMCBENCH_SPEC_PATH", str(specs))
    WORLDS.refresh()
    yield
    WORLDS.refresh()
    sys.modules.pop("smcbench_dial", None)


def test_a_registered_world_runs_end_to_end(dial_installed, tmp_path):
    from smcbench.cli import main
    from smcbench.evaluate import evaluate
    from smcbench.leaderboard import write_leaderboard
    from smcbench.records import iter_records
    from smcbench.spec import resolve
    from smcbench.worlds import WORLDS

    assert "dial" in WORLDS and WORLDS["dial"].__module__ == "smcbench_dial"
    spec = resolve("dial")
    assert spec.world == "dial" and spec.params["n_scales"] == 3
    assert main(["generate", "dial", "--seed", "0"]) == 0
    results = tmp_path / "results"
    for method in ("@truth", "@state-majority", "@chance", "@marginal", "spectral"):
        recs = evaluate(method, "dial", seeds=[0], tracks=["known-k"], results=results)
        assert [r["status"] for r in recs] == ["ok"], recs[0].get("error")
    got = {r["method"]["name"]: r["metrics"] for r in
           (rec for _, rec in iter_records(results))}
    assert got["@truth"]["ari"] == 1.0 and abs(got["@chance"]["ari"]) < 0.05
    assert got["@marginal"]["bits_gained"] == 0.0
    assert got["@truth"]["bits_gained"] > got["@chance"]["bits_gained"] + 0.3
    # the paper's pipeline runs on a world it has never heard of, by its body's form
    assert got["spectral"]["ari"] > 0.3, got["spectral"]
    board = tmp_path / "leaderboard.md"
    write_leaderboard(results, board)
    text = board.read_text()
    assert "## dial" in text and "spectral" in text and "@truth" in text
    assert np.isfinite(got["spectral"]["nll_nats"])


def _plugin(site: Path, dist: str, entries: str, module: str | None = None, code: str = "") -> None:
    info = site / f"{dist}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[smcbench.worlds]\n{entries}\n")
    if module:
        (site / f"{module}.py").write_text(code)


def test_a_broken_or_misnamed_world_plugin_fails_only_where_it_is_used(tmp_path, monkeypatch):
    from smcbench.spec import SpecError, resolve
    from smcbench.worlds import WORLDS, WorldError
    site = tmp_path / "site"
    _plugin(site, "broken_world", "broken = broken_world_mod:Nothing", "broken_world_mod",
            "raise ImportError('this plugin is broken')\n")
    _plugin(site, "misnamed_world", "other = smcbench.worlds.wall:Wall")
    _plugin(site, "shadow_world", "wall = smcbench.worlds.objects:Objects")
    monkeypatch.syspath_prepend(str(site))
    WORLDS.refresh()
    try:
        assert resolve("wall").world == "wall" and WORLDS["wall"].__name__ == "Wall"   # not replaced
        assert {"broken", "other"} <= set(WORLDS)       # listed without being imported
        with pytest.raises(WorldError, match="'broken'.*cannot load it.*this plugin is broken"):
            WORLDS["broken"]
        with pytest.raises(WorldError, match="must use the world's name"):
            WORLDS["other"]
        spec = tmp_path / "uses_broken.json"
        spec.write_text('{"name": "b", "version": "1", "world": "nope", "params": {}}')
        with pytest.raises(SpecError, match="unknown world 'nope'"):
            resolve(spec)
    finally:
        WORLDS.refresh()
        sys.modules.pop("broken_world_mod", None)
