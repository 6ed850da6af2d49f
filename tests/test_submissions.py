"""The sequence-model submissions (submissions/): run through the real evaluator on shrunk
worlds, clearly above chance, and built on the documented public API alone."""
from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from smcbench.evaluate import evaluate

from conftest import ROOT

SUBMISSIONS = ROOT / "submissions"
CSCG = f"{SUBMISSIONS / 'cscg' / 'cscg.py'}:CSCG"
STICKY = f"{SUBMISSIONS / 'sticky_hmm' / 'sticky_hmm.py'}:StickyHMM"
# 5 walls that persist for ~500 steps: the temporal structure the sequence models use
WALL = {"n_walls": 5, "p_env": 0.002, "train_steps": 24000, "test_steps": 8000,
        "episode_steps": 4000, "n_queries": 2000}
OBJECTS = {"grid": 36, "object_size": 9, "min_gap": 2, "train_scenes": 25, "test_scenes": 6,
           "p_background": 0.3, "n_queries": 1000}
LIMITS = {"time_limit_s": 600, "memory_limit_mb": 4096}

#: the documented public API a submission may import from smcbench
PUBLIC = {"smcbench", "smcbench.states", "smcbench.graph", "smcbench.partition"}
PUBLIC_NAMES = {"Observations", "Queries", "states", "graph", "partition"}


def run(method: str, dataset: str, overrides: dict, params: dict | None = None) -> list[dict]:
    from smcbench.methods import MethodSpec
    return evaluate(MethodSpec(method, params or {}), dataset, seeds=[0], tracks=["known-k"],
                    overrides=overrides, limits=LIMITS, command="test")


def chance(dataset: str, overrides: dict) -> dict:
    rec = evaluate("@chance", dataset, seeds=[0], tracks=["known-k"], overrides=overrides,
                   limits=LIMITS, command="test")[0]
    assert rec["status"] == "ok", rec["error"]
    return rec["metrics"]


def test_cscg_recovers_the_walls_and_predicts_from_forward_messages():
    params = {"n_symbols": 120, "n_iter": 10}
    rec = run(CSCG, "wall", WALL, params)[0]
    assert rec["status"] == "ok", rec["error"]
    base = chance("wall", WALL)
    # on this small world: 0.33 with the relief of wall v2 (the flat wall gives more)
    assert rec["metrics"]["ari"] > base["ari"] + 0.25, (rec["metrics"], base)
    assert rec["summary"]["n_clones"] == 3 and rec["summary"]["em_iterations"] >= 2
    # its own predict_log_proba answers the queries, better than the predictor its labels
    # imply (-0.22 against -1.32 bits here)
    assert rec["metrics"]["predictor"] == "method"
    implied = run(CSCG, "wall", WALL, {**params, "own_predictor": False})[0]
    assert implied["metrics"]["predictor"].startswith("implied")
    assert rec["metrics"]["bits_gained"] > implied["metrics"]["bits_gained"] + 0.5, \
        (rec["metrics"], implied["metrics"])


def test_cscg_runs_on_objects_and_leaves_the_queries_to_the_implied_predictor():
    """On objects the CSCG is at chance (its README says why); it must still run through the
    evaluator, and its labels are scored by the predictor they imply."""
    rec = run(CSCG, "objects", OBJECTS, {"n_symbols": 80, "n_iter": 5})[0]
    assert rec["status"] == "ok", rec["error"]
    assert rec["metrics"]["predictor"].startswith("implied"), rec["metrics"]
    assert rec["summary"]["n_actions"] == 50        # 7 x 7 local moves and the jump


def test_sticky_hmm_recovers_the_walls():
    rec = run(STICKY, "wall", WALL)[0]
    assert rec["status"] == "ok", rec["error"]
    base = chance("wall", WALL)
    # on this small world: 0.66 with the relief of wall v2 (the flat wall gives more)
    assert rec["metrics"]["ari"] > base["ari"] + 0.5, (rec["metrics"], base)
    assert rec["summary"]["n_states"] == 120 and rec["summary"]["lag"] > 1


def test_sticky_hmm_finds_the_number_of_walls_by_the_map_equation():
    """Unknown-k track: k is the number of modules of the map equation on the lag graph."""
    pytest.importorskip("infomap", reason="pip install '.[methods]'")
    from smcbench.methods import MethodSpec
    rec = evaluate(MethodSpec(STICKY, {}), "wall", seeds=[0], tracks=["unknown-k"],
                   overrides=WALL, limits=LIMITS, command="test")[0]
    assert rec["status"] == "ok", rec["error"]
    # on this small world (24,000 train steps) the map equation finds k = 4 for 5 walls
    assert abs(rec["summary"]["k"] - WALL["n_walls"]) <= 1, rec["summary"]
    assert rec["metrics"]["ari"] > chance("wall", WALL)["ari"] + 0.4, rec["metrics"]
    bad = run(STICKY, "wall", WALL, {"k_rule": "bic"})[0]
    assert bad["status"] == "error"
    assert "k_rule must be 'infomap' or 'eigengap', got 'bic'" in bad["error"]["message"]


RETINA = {"train_scenes": 12, "test_scenes": 5, "saccades_per_scene": 30, "n_queries": 300}


@pytest.mark.parametrize("method,dataset,overrides", [
    (STICKY, "objects", OBJECTS), (STICKY, "retina", RETINA), (CSCG, "retina", RETINA)])
def test_a_body_the_model_does_not_describe_runs_the_paper_pipeline_and_says_so(
        method, dataset, overrides):
    """StickyHMM models the wall's continuous body, CSCG no receptive fields: elsewhere each runs
    the paper's pipeline (the graph submissions' ``_pipeline.py`` with the NJW step) and its
    summary says so.  On the retina that pipeline is the spectral baseline's exactly."""
    rec = run(method, dataset, overrides)[0]
    assert rec["status"] == "ok", rec["error"]
    assert rec["summary"]["model"] == "paper pipeline (fallback)", rec["summary"]
    if dataset == "retina":
        spectral = evaluate("spectral", dataset, seeds=[0], tracks=["known-k"],
                            overrides=overrides, limits=LIMITS, command="test")[0]
        assert rec["metrics"]["pixel_map_score"] == spectral["metrics"]["pixel_map_score"]


def test_cscg_refuses_bad_hyper_parameters_naming_them():
    rec = run(CSCG, "wall", WALL, {"n_clones": 0})[0]
    assert rec["status"] == "error"
    assert "n_clones must be an integer >= 1, got 0" in rec["error"]["message"]


def test_cloned_hmm_separates_aliased_corridors():
    """Two corridors whose middles look alike, told apart only by their ends: clones must carry
    the corridor through the aliased middle (a symbol-level graph cannot)."""
    import importlib.util
    import sys

    spec = importlib.util.spec_from_file_location("clone_hmm_test", SUBMISSIONS / "cscg" / "_clone_hmm.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["clone_hmm_test"] = mod
    spec.loader.exec_module(mod)
    rng = np.random.default_rng(0)
    # corridor c: its own start symbol (0 or 9), the shared middle 1..8, its own end symbol
    # (10 or 11); after an end the walk enters either corridor at random
    n, length = 20000, 10
    corridor, pos = np.zeros(n, np.int64), np.zeros(n, np.int64)
    c, p = 0, 0
    for t in range(n):
        corridor[t], pos[t] = c, p
        p += 1
        if p == length:
            p, c = 0, int(rng.integers(2))
    x = np.where(pos == 0, np.where(corridor == 0, 0, 9), pos)
    x = np.where(pos == length - 1, np.where(corridor == 0, 10, 11), x)
    a = np.zeros(n, np.int64)
    episode = np.repeat(np.arange(4), n // 4)
    hmm = mod.ClonedHMM(12, 1, n_clones=5, n_iter=100, seed=0).fit(x, a, episode)
    clone = hmm.posterior(x, a, episode).argmax(axis=1)
    middle = (pos > 1) & (pos < length - 2)
    # within each middle symbol, each used clone belongs to one corridor
    key = x[middle] * 5 + clone[middle]
    both = np.stack([np.bincount(key, corridor[middle] == c, minlength=60) for c in (0, 1)])
    assert both.max(axis=0).sum() / middle.sum() > 0.99
    # the likelihood of the two-corridor model: only the corridor choice is uncertain
    assert hmm.loglik_[-1] > 1.01 * np.log(0.5) / length > hmm.loglik_[0]


def internal_imports(path: Path) -> list[str]:
    """Every import of smcbench in a file beyond the documented public API, as text."""
    bad = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            bad += [f"import {a.name}" for a in node.names
                    if a.name.split(".")[0] == "smcbench" and a.name not in PUBLIC]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                and node.module.split(".")[0] == "smcbench":
            names = [a.name for a in node.names]
            allowed = PUBLIC_NAMES if node.module == "smcbench" else None
            if node.module not in PUBLIC or (allowed is not None and not set(names) <= allowed) \
                    or any(n.startswith("_") for n in names):
                bad.append(f"from {node.module} import {', '.join(names)}")
    return bad


def test_no_submission_imports_smcbench_internals():
    files = sorted(SUBMISSIONS.rglob("*.py"))
    assert len(files) >= 4
    bad = [f"{f.relative_to(ROOT)}: {b}" for f in files for b in internal_imports(f)]
    assert not bad, bad


def test_the_import_check_catches_internal_imports(tmp_path):
    good = tmp_path / "good.py"
    good.write_text("import smcbench\nfrom smcbench import graph, partition, Observations\n"
                    "from smcbench.states import KMeansStates\nfrom ._clone_hmm import ClonedHMM\n")
    assert internal_imports(good) == []
    bad = tmp_path / "bad.py"
    bad.write_text("from smcbench.evaluation.scoring import score\nimport smcbench.worlds\n"
                   "from smcbench.graph import _helper\nfrom smcbench import load\n")
    assert internal_imports(bad) == ["from smcbench.evaluation.scoring import score",
                                     "import smcbench.worlds",
                                     "from smcbench.graph import _helper",
                                     "from smcbench import load"]


@pytest.mark.parametrize("folder", ["cscg", "sticky_hmm"])
def test_each_submission_has_a_readme_naming_its_reference(folder):
    text = (SUBMISSIONS / folder / "README.md").read_text()
    assert "Hyper-parameters" in text and "train" in text
