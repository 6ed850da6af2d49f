"""The leaderboard: rendered from records alone, deterministic, and refusing what it cannot trust."""
from __future__ import annotations

import json
import shutil

import pytest

from smcbench.leaderboard import LeaderboardError, load_records, render, write_leaderboard
from smcbench.records import iter_records, seal
from smcbench.reproduce import reproduce

from conftest import ROOT, run_cli


@pytest.fixture(scope="module")
def quick_results(tmp_path_factory):
    """References on the quick datasets: evaluated in-process, so fast."""
    root = tmp_path_factory.mktemp("lb")
    counts = reproduce(root / "results", root / "leaderboard.md", quick=True, jobs=2, methods=(),
                       progress=lambda msg: None)
    assert counts["failed"] == 0 and counts["run"] > 0
    return root


def test_committed_leaderboard_is_current():
    """leaderboard.md is `smcbench leaderboard` over the committed results/, byte for byte."""
    results = ROOT / "results"
    if not results.is_dir():
        pytest.skip("no committed results yet")
    text = render([rec for _, rec in load_records(results)]) + "\n"
    assert (ROOT / "leaderboard.md").read_text() == text
    readme = (ROOT / "README.md").read_text()
    from smcbench.leaderboard import readme_block
    assert readme_block(text) in readme


def test_same_records_give_the_same_bytes(quick_results, tmp_path):
    a = write_leaderboard(quick_results / "results", tmp_path / "a.md", variants=True)
    b = write_leaderboard(quick_results / "results", tmp_path / "b.md", variants=True)
    assert a == b and "## wall — known-k" in a and "*@truth* (reference)" in a
    assert "## Difficulty sweep" in a and "| @truth |" in a


def test_reproduce_resumes_and_recomputes_only_what_is_missing(quick_results):
    recs = sorted(p for p, _ in iter_records(quick_results / "results"))
    victim = recs[len(recs) // 2]
    victim.unlink()
    counts = reproduce(quick_results / "results", quick_results / "leaderboard.md", quick=True,
                       methods=(), progress=lambda msg: None)
    assert counts["run"] == 1 and counts["kept"] == len(recs) - 1
    assert victim.exists()


@pytest.mark.parametrize("damage, needle", [
    ("malformed", "malformed JSON"),
    ("edited", "digest does not match"),
    ("wrong-hash", "dataset content hash"),
    ("missing-metric", "lacks metric 'bits_gained'"),
    ("wrong-version", "version '0'"),
])
def test_leaderboard_refuses_untrustworthy_records_naming_the_file(quick_results, tmp_path, damage,
                                                                   needle):
    results = tmp_path / "results"
    shutil.copytree(quick_results / "results", results)
    path = sorted(p for p, _ in iter_records(results) if "wall" in p.parts[-2])[0]
    rec = json.loads(path.read_text())
    if damage == "malformed":
        path.write_text(path.read_text()[:-20])
    elif damage == "edited":
        rec["metrics"]["ari"] = 0.5
        path.write_text(json.dumps(rec))
    else:
        if damage == "wrong-hash":
            rec["dataset"]["content_sha256"] = "0" * 64
        elif damage == "missing-metric":
            del rec["metrics"]["bits_gained"]
        else:
            rec["dataset"]["version"] = "0"
        path.write_text(json.dumps(seal(rec)))
    with pytest.raises(LeaderboardError, match=needle) as exc:
        load_records(results, variants=True)
    assert str(path) in str(exc.value)
    r = run_cli("leaderboard", "--variants", "--results", str(results), "--out", str(tmp_path / "lb.md"))
    assert r.returncode == 1 and str(path) in r.stderr and r.stderr.count("\n") == 1
    assert not (tmp_path / "lb.md").exists()


def test_standard_leaderboard_refuses_quick_variants(quick_results):
    with pytest.raises(LeaderboardError, match="non-standard variant"):
        load_records(quick_results / "results")
