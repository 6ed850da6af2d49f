"""The rigid-context submission: its merge rule on toy links, and end to end on a small objects
world through the real evaluator, where it must beat what any labelling of single readings can
reach (the simulator's single-reading bound) and the paper's spectral pipeline."""
from __future__ import annotations

import ast

import numpy as np
import pytest
import scipy.sparse as sp

from smcbench.evaluate import evaluate
from smcbench.methods import resolve_class

from conftest import ROOT

FOLDER = ROOT / "submissions" / "rigid_context"
SPEC = f"{FOLDER / 'rigid_context.py'}:RigidContext"
#: objects of 3 x 3 tiles, 2 of them shared; the first background fades (p_background 0.3)
OBJECTS = {"grid": 36, "object_size": 9, "min_gap": 2, "train_scenes": 100, "test_scenes": 10,
           "p_background": 0.3, "n_queries": 1000}
LIMITS = {"time_limit_s": 600, "memory_limit_mb": 4096}
PUBLIC = {"smcbench", "smcbench.states", "smcbench.graph", "smcbench.partition"}


def merge_segments():
    module = resolve_class(SPEC).__module__
    import sys
    return sys.modules[module].merge_segments


def links_within(groups: list[list[int]], n: int, seed: int = 0) -> sp.csr_matrix:
    """Random step-to-step links inside each list of steps (one rigid body each)."""
    rng = np.random.default_rng(seed)
    rows, cols = [], []
    for steps in groups:
        steps = np.asarray(steps)
        a, b = rng.choice(steps, 40), rng.choice(steps, 40)
        rows += list(a)
        cols += list(b)
    return sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))


def test_merge_joins_linked_segments_and_gathers_the_ground():
    merge = merge_segments()
    # six segments of 10 steps: 0+1 one body, 2+3 another, 4 and 5 hold no rigid link (ground)
    segments = np.repeat(np.arange(6), 10)
    links = links_within([list(range(0, 20)), list(range(20, 40))], 60)
    unknown = merge(segments, links, None, 0.002, 0.5)
    assert unknown[0] == unknown[1] and unknown[2] == unknown[3] and unknown[4] == unknown[5]
    assert len(set(unknown[[0, 2, 4]])) == 3
    known = merge(segments, links, 3, 0.002, 0.5)
    np.testing.assert_array_equal(known, unknown)
    # known k below the number of bodies: the least rigid groups merge first (the ground and a body)
    two = merge(segments, links, 2, 0.002, 0.5)
    assert two.max() + 1 == 2 and two[0] == two[1] and two[2] == two[3]


def test_merge_keeps_unlinked_bodies_apart_in_the_unknown_k_track():
    merge = merge_segments()
    segments = np.repeat(np.arange(4), 10)
    links = links_within([list(range(0, 10)), list(range(10, 20)), list(range(20, 30)),
                          list(range(30, 40))], 40)
    assert len(set(merge(segments, links, None, 0.002, 0.5))) == 4


def test_rejects_bad_hyper_parameters():
    cls = resolve_class(SPEC)
    for bad in ({"radius": 0}, {"min_recurrence": 0}, {"n_rounds": -1}, {"oversegment": 0},
                {"unknown_segments": 1}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            cls(**bad)


def test_labels_steps_beyond_the_single_reading_bound_on_a_small_objects_world():
    records = {m: evaluate(m, "objects", seeds=[0], tracks=["known-k"], overrides=OBJECTS,
                           limits=LIMITS, command="test")[0]
               for m in (SPEC, "baselines/spectral.py:Spectral", "@bound-single-reading")}
    for rec in records.values():
        assert rec["status"] == "ok", rec["error"]
    ours = records[SPEC]["metrics"]
    bound = records["@bound-single-reading"]["metrics"]
    spectral = records["baselines/spectral.py:Spectral"]["metrics"]
    assert records[SPEC]["summary"]["n_subgraphs"] == 4
    # measured 0.960 against a bound of 0.794 and spectral 0.750
    assert ours["balanced_recovery"] > bound["balanced_recovery"] + 0.1, (ours, bound)
    assert ours["balanced_recovery"] > spectral["balanced_recovery"] + 0.1, (ours, spectral)
    assert ours["bits_gained"] > spectral["bits_gained"]


def test_imports_only_the_public_toolkit():
    for path in FOLDER.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 else []
            for name in names:
                if name and name.split(".")[0] == "smcbench":
                    assert name in PUBLIC, f"{path.name} imports {name}"
