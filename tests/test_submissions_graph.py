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


@pytest.mark.parametrize("name,at_least", [("_pipeline.py", 7), ("_fallback.py", 2)])
def test_the_shared_copies_are_identical(name, at_least):
    """A submission folder holds all its code, so shared files are copies: byte for byte."""
    copies = sorted(SUBMISSIONS.glob(f"*/{name}"))
    assert len(copies) >= at_least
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


def noisy_scenes(noise_sd: float, n_patches: int = 300, n_scenes: int = 6, seed: int = 0):
    """Patch readings of ``n_scenes`` scenes: the first shows ``n_patches`` patches; each later
    one shows half of them again (each reading moved by N(0, noise_sd)) and as many new ones."""
    rng = np.random.default_rng(seed)
    patches = rng.random((n_patches, 9)).astype(np.float32)
    sensor, episode, truth = [patches], [np.zeros(n_patches, np.int64)], [np.arange(n_patches)]
    for e in range(1, n_scenes):
        again = rng.choice(n_patches, n_patches // 2, replace=False)
        seen = patches[again] + rng.normal(0, noise_sd, (len(again), 9)).astype(np.float32)
        new = rng.random((n_patches - len(again), 9)).astype(np.float32)
        sensor += [seen, new]
        episode += [np.full(n_patches, e)]
        truth += [again, np.full(len(new), -1)]
    return np.concatenate(sensor), np.concatenate(episode), np.concatenate(truth)


def pipeline_module():
    """The shared ``_pipeline.py`` (a copy in a submission folder), imported by path."""
    import importlib.util
    where = importlib.util.spec_from_file_location("pipeline_copy", SUBMISSIONS / "sr" / "_pipeline.py")
    module = importlib.util.module_from_spec(where)
    where.loader.exec_module(module)
    return module


def test_reference_scenes_follow_the_share_of_a_scene_the_walk_visits():
    refs = pipeline_module().reference_scenes
    grid = np.array([(x, y) for x in range(10) for y in range(10)])
    rng = np.random.default_rng(0)
    half = np.concatenate([grid[rng.choice(100, 50, replace=False)] for _ in range(8)])
    episode = np.repeat(np.arange(7, -1, -1), 50)             # scene ids in any order
    # half of the positions per scene: 1 - 0.5^n >= 0.95 needs n = 5 scenes, the first ones
    assert refs(half, episode, [0, 0], [9, 9], 0.95, 20) == [7, 6, 5, 4, 3]
    assert refs(half, episode, [0, 0], [9, 9], 0.95, 2) == [7, 6]
    full = np.concatenate([grid] * 3)
    assert refs(full, np.repeat([2, 0, 1], 100), [0, 0], [9, 9], 0.95, 20) == [2]


def test_tolerant_patch_states_find_the_noise_radius_and_the_patches_under_it():
    cls = pipeline_module().TolerantPatchStates
    sensor, episode, truth = noisy_scenes(0.01)
    model = cls(seed=0).fit(sensor, episode)
    # same patch: ~0.01 * sqrt(2 * 9) = 0.04 apart; different patches ~1.2 apart
    assert 0.06 < model.radius_ < 0.6, model.radius_
    assert model.n_states == 300
    states = model.transform(sensor)
    first = model.transform(sensor[episode == 0])
    seen = truth >= 0
    assert np.array_equal(states[seen], first[truth[seen]])    # each re-read: its patch's state
    assert np.all(states[~seen] == -1)                         # a new patch: no state
    # noise-free readings recur exactly: radius 0, the caller keeps the exact patch states
    assert cls(seed=0).fit(*noisy_scenes(0.0)[:2]).radius_ == 0.0


def test_graph_submission_keeps_exact_states_where_noisy_readings_still_recur():
    """objects-noisy v3 (lattice objects on 8 grey levels: most noisy readings are exact
    copies of a clean patch), shrunk: the graph submissions' radius rule, read from train's
    nearest-patch distances, finds recurring readings and keeps exact states (radius 0; the
    tolerant states for continuous noise are tested on synthetic scenes above), takes its
    reference scenes from the visited share, and runs to a scored record."""
    needs("Infomap")
    small = {"grid": 36, "object_size": 9, "min_gap": 3, "train_scenes": 60, "test_scenes": 6,
             "p_background": 0.3, "n_queries": 1000}
    rec = evaluate(f"{METHODS['SuccessorRepresentation']}:SuccessorRepresentation",
                   "objects-noisy", seeds=[0], tracks=["known-k"], overrides=small,
                   limits=LIMITS, command="test")[0]
    assert rec["status"] == "ok", rec["error"]
    assert rec["summary"]["patch_radius"] == 0 and rec["summary"]["n_reference_scenes"] >= 1
    assert 0 <= rec["metrics"]["balanced_recovery"] <= 1 and rec["metrics"]["ari"] > 0.2, \
        rec["metrics"]
