"""The graph and feature submissions (Infomap, PCCA+, successor representation, slow features):
their partition rules on planted graphs, each one end to end on a small wall through the real
evaluator against @chance, and their imports limited to smcbench's public API."""
from __future__ import annotations

import ast
import sys

import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score

from smcbench.evaluate import evaluate
from smcbench.graph import row_normalize
from smcbench.methods import resolve_class
from smcbench.partition import planted_partition

from conftest import ROOT

SUBMISSIONS = ROOT / "submissions"
METHODS = {
    "Infomap": SUBMISSIONS / "infomap" / "infomap_method.py",
    "PCCA": SUBMISSIONS / "pcca" / "pcca.py",
    "SuccessorRepresentation": SUBMISSIONS / "sr" / "sr.py",
    "SlowFeatures": SUBMISSIONS / "sfa" / "sfa.py",
}
GRAPH_METHODS = ("Infomap", "PCCA", "SuccessorRepresentation")
#: ARI each partition rule reaches on the planted graph below (PCCA+ with the inner simplex
#: vertices and no crispness optimisation measured 0.82 there, spectral 1.0)
PLANTED_ARI = {"Infomap": 0.9, "PCCA": 0.75, "SuccessorRepresentation": 0.9}
WALL = {"n_walls": 5, "p_env": 0.002, "train_steps": 24000, "test_steps": 8000,
        "episode_steps": 4000, "n_queries": 1000}
LIMITS = {"time_limit_s": 600, "memory_limit_mb": 4096}
#: smcbench modules a submission may import (README: "The toolkit and the baselines")
PUBLIC = {"smcbench", "smcbench.states", "smcbench.graph", "smcbench.partition"}


def needs(name: str) -> None:
    if name == "Infomap":
        pytest.importorskip("infomap", reason="pip install '.[methods]'")


def method_class(name: str) -> type:
    needs(name)
    return resolve_class(f"{METHODS[name]}:{name}")


@pytest.mark.parametrize("name", GRAPH_METHODS)
@pytest.mark.parametrize("k", [6, None])
def test_partition_rule_recovers_a_planted_partition(name, k):
    counts, truth = planted_partition(300, 6, 12, 0.01, seed=3)
    labels = method_class(name)(seed=0, n_contingencies=k).partition(row_normalize(counts))
    assert adjusted_rand_score(truth, labels) > PLANTED_ARI[name]
    if k is not None:
        assert labels.max() + 1 == k


#: where each submission is run end to end: the graph methods on the relief wall; slow features
#: on the paper's flat wall (on the relief wall it does not beat chance: see its README)
DATASET = {"Infomap": "wall", "PCCA": "wall", "SuccessorRepresentation": "wall",
           "SlowFeatures": "wall-paper"}


@pytest.mark.parametrize("name", sorted(METHODS))
def test_submission_beats_chance_on_a_small_wall(name):
    needs(name)
    spec, dataset = f"{METHODS[name]}:{name}", DATASET[name]
    rec = evaluate(spec, dataset, seeds=[0], tracks=["known-k"], overrides=WALL, limits=LIMITS,
                   command="test")[0]
    chance = evaluate("@chance", dataset, seeds=[0], tracks=["known-k"], overrides=WALL,
                      limits=LIMITS, command="test")[0]
    assert rec["status"] == "ok", rec["error"]
    assert rec["metrics"]["ari"] > chance["metrics"]["ari"] + 0.25, (rec["metrics"], chance["metrics"])
    assert rec["summary"]["n_subgraphs" if name != "SlowFeatures" else "k"] == WALL["n_walls"]


def test_the_shared_pipeline_copies_are_identical():
    copies = sorted(SUBMISSIONS.glob("*/_pipeline.py"))
    assert len(copies) >= 4
    assert len({c.read_bytes() for c in copies}) == 1, copies


def smcbench_imports(path) -> list[tuple[str, str]]:
    """(module, name) of every smcbench import of a file; name '' for ``import smcbench.x``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, "") for a in node.names if a.name.split(".")[0] == "smcbench"]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                and node.module.split(".")[0] == "smcbench":
            out += [(node.module, a.name) for a in node.names]
    return out


def test_submissions_import_only_the_public_api():
    files = sorted(SUBMISSIONS.rglob("*.py"))
    assert len(files) >= 8
    seen = set()
    for f in files:
        for module, name in smcbench_imports(f):
            seen.add(module)
            assert module in PUBLIC or f"{module}.{name}" in PUBLIC, (f, module, name)
            assert not name.startswith("_") and not any(p.startswith("_") for p in module.split(".")), (f, module, name)
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level > 0:
                # a sibling module only, and a private one: the evaluator hashes a method's file
                # and its ``_*.py`` siblings, so any other import would escape its code hash
                assert node.level == 1 and (node.module or "").startswith("_"), (f, node.module)
    assert {"smcbench.graph", "smcbench.states"} <= seen


def test_the_import_check_catches_a_private_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("from smcbench.evaluation.scoring import score\nfrom smcbench.graph import _x\n")
    found = smcbench_imports(bad)
    assert ("smcbench.evaluation.scoring", "score") in found and ("smcbench.graph", "_x") in found
    assert any(m not in PUBLIC for m, _ in found)
