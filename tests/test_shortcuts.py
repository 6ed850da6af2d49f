"""The shortcut suite, the single-reading bound and certification (shrunk instances)."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from smcbench import metrics
from smcbench.certification import (CERTIFIED, PAPER, UNCERTIFIED, certificates, certify,
                                    certification_lines)
from smcbench.dataset import in_memory
from smcbench.evaluation.instance import Instance
from smcbench.evaluation.outputs import check_outputs
from smcbench.evaluation.references import REFERENCES, reference_outputs
from smcbench.records import Record
from smcbench.shortcuts import SHORTCUTS
from smcbench.spec import resolve
from smcbench.worlds import WORLDS

SHRUNK = {"wall": {**WORLDS["wall"].quick_overrides, "train_steps": 12000, "test_steps": 4000},
          "objects": dict(WORLDS["objects"].quick_overrides),
          "retina": dict(WORLDS["retina"].quick_overrides)}
#: the flat noise-free wall of the paper, shrunk (fewer, well-visited walls)
FLAT_WALL = {"train_steps": 24000, "test_steps": 8000, "episode_steps": 4000,
             "n_queries": 2000, "n_walls": 5, "p_env": 0.002}


@lru_cache(maxsize=None)
def _inst(name: str, seed: int = 0) -> Instance:
    overrides = FLAT_WALL if name == "wall-flat" else SHRUNK[name]
    base = "wall-paper" if name == "wall-flat" else name     # the paper's flat, noise-free wall
    return Instance(in_memory(resolve(base, overrides), seed))


def test_the_suite_is_listed_among_the_references():
    for name in (*SHORTCUTS, "@bound-single-reading"):
        assert name in REFERENCES
    assert set(SHORTCUTS) == {"@shortcut-static", "@shortcut-lookup", "@shortcut-description",
                              "@shortcut-sensor", "@shortcut-time"}


@pytest.mark.parametrize("world", ["wall", "objects", "retina"])
@pytest.mark.parametrize("name", sorted(SHORTCUTS))
def test_each_shortcut_runs_on_every_world_and_is_deterministic(world, name):
    inst = _inst(world)
    a = reference_outputs(name, inst, 3, "known-k")
    b = reference_outputs(name, inst, 3, "known-k")
    assert set(a) == set(b)
    for key in a:
        if key == "summary":
            assert a[key] == b[key]
        else:
            np.testing.assert_array_equal(np.asarray(a[key]), np.asarray(b[key]))
    for out in (a, reference_outputs(name, inst, 3, "unknown-k")):
        checked = check_outputs(out, inst.expected)        # what a method's reply must pass
        assert checked["labels_test"].shape == (len(inst.test),)


def test_shortcuts_read_no_truth(monkeypatch):
    inst = _inst("objects")
    _ = inst.train, inst.test, inst.queries
    for attr in ("train_truth", "test_truth", "answers"):
        monkeypatch.setattr(type(inst), attr, property(lambda self: pytest.fail("truth read")))
    for name in SHORTCUTS:
        reference_outputs(name, inst, 0, "known-k")


def test_the_single_reading_bound_beats_every_single_reading_shortcut_on_the_wall():
    inst = _inst("wall-flat")
    truth = inst.test_truth.steps["wall"]
    bound = metrics.ari(truth, reference_outputs("@bound-single-reading", inst, 0)["labels_test"])
    for name in ("@shortcut-static", "@shortcut-sensor", "@shortcut-time"):
        got = metrics.ari(truth, reference_outputs(name, inst, 0)["labels_test"])
        assert bound >= got - 1e-9, name


def test_the_single_reading_bound_is_a_function_of_the_reading():
    inst = _inst("objects")
    lab = reference_outputs("@bound-single-reading", inst, 0)["labels_test"]
    truth = np.asarray(inst.test_truth.steps["patch"])
    keys = [bytes(r) + bytes(m) for r, m in zip(np.ascontiguousarray(inst.test.sensor),
                                                np.ascontiguousarray(inst.test.motor))]
    # steps with the same reading (and position) get the same label; most get their truth (the
    # objects' shared pool tiles are the exception)
    first = {}
    for k, l in zip(keys, lab):
        assert first.setdefault(k, l) == l
    ok = truth >= 0
    assert np.mean(lab[ok] == truth[ok]) > 0.95


def test_static_shortcut_is_chosen_without_truth_and_reports_its_choice():
    out = reference_outputs("@shortcut-static", _inst("wall-flat"), 0)
    assert out["summary"]["candidate"] == "wall-invariant"      # the flat wall's s cos(theta)
    assert all(-1.0 <= v <= 1.0 for k, v in out["summary"].items() if k.startswith("stability."))


def test_description_shortcut_reads_no_sensor_value():
    inst = _inst("retina")
    a = reference_outputs("@shortcut-description", inst, 0)
    assert not a["labels_test"].any() and not a["labels_train"].any()


def test_lookup_labels_nothing():
    out = reference_outputs("@shortcut-lookup", _inst("wall"), 0)
    assert len(np.unique(out["labels_test"])) == 1 and "log_proba" in out


# -- certification on synthetic records ---------------------------------------------------------
def _rec(dataset: str, method: str, seed: int, head: float, bits: float, *, reference=None,
         track: str = "known-k", metric: str = "ari") -> Record:
    ref = method.startswith("@") if reference is None else reference
    return Record.from_dict({
        "schema": 1, "method": {"name": method, "label": method, "params": {}, "reference": ref,
                                "code_sha256": "0" * 64, "code": "x.py"},
        "dataset": {"name": dataset, "version": "1", "instance": dataset, "seed": seed,
                    "content_sha256": "0" * 64, "overrides": {}, "private_seed": None},
        "track": track, "seed": seed, "n_contingencies": 3, "versions": {"smcbench": "0"},
        "command": "", "date": "2025-01-01", "status": "ok", "error": None,
        "metrics": {metric: head, "ami": head, "nll_nats": 1.0, "bits_gained": bits},
        "timing": {}})


def test_a_shortcut_within_the_margin_fails_certification_and_is_named():
    recs = []
    for seed in range(3):
        recs += [_rec("d", "spectral", seed, 0.9, 2.0), _rec("d", "@shortcut-time", seed, 0.1, 0.0),
                 _rec("d", "@shortcut-static", seed, 0.75 if seed == 1 else 0.2, 0.5),
                 _rec("d", "@truth", seed, 1.0, 3.0)]
    c = certify("d", "standard", "ari", "known-k", recs)
    assert c.status == UNCERTIFIED and c.beaten_by == ["@shortcut-static"]
    assert [s.passed for s in c.seeds] == [True, False, True]
    assert "@shortcut-static" in "\n".join(certification_lines({"d": c}))
    # a shortcut that gains nearly as many bits fails it too
    bits = [_rec("d", "spectral", 0, 0.9, 2.0), _rec("d", "@shortcut-lookup", 0, 0.0, 1.7)]
    c2 = certify("d", "standard", "ari", "known-k", bits)
    assert c2.status == UNCERTIFIED and c2.beaten_by == ["@shortcut-lookup"]
    # one shortcut too close in both the headline and the bits is named once
    both = [_rec("d", "spectral", 0, 0.9, 2.0), _rec("d", "@shortcut-static", 0, 0.8, 1.9)]
    assert certify("d", "standard", "ari", "known-k", both).beaten_by == ["@shortcut-static"]
    ok = [_rec("d", "spectral", 0, 0.9, 2.0), _rec("d", "@shortcut-lookup", 0, 0.6, 1.5),
          _rec("d", "@truth", 0, 1.0, 9.0)]                # a reference row is not a method
    assert certify("d", "standard", "ari", "known-k", ok).status == CERTIFIED


def test_reference_rows_are_never_the_best_method():
    recs = [_rec("d", "@truth", 0, 1.0, 3.0), _rec("d", "@shortcut-static", 0, 0.1, 0.0)]
    assert certify("d", "standard", "ari", "known-k", recs).status != CERTIFIED


def test_a_challenge_is_measured_against_its_bound_row():
    recs = [_rec("c", "spectral", 0, 0.05, -1.0), _rec("c", "@shortcut-static", 0, 0.1, 0.0),
            _rec("c", "@bound-single-reading", 0, 0.95, 2.0), _rec("c", "@truth", 0, 1.0, 3.0)]
    c = certify("c", "challenge", "ari", "known-k", recs)
    assert c.status == CERTIFIED and c.seeds[0].method.label == "@bound-single-reading"
    assert c.seeds[0].method_bits.label == "@truth"              # no @simulator row here
    close = recs[:3] + [_rec("c", "@truth", 0, 1.0, 0.2)]
    assert certify("c", "challenge", "ari", "known-k", close).status == UNCERTIFIED


def test_a_shortcut_that_gains_more_bits_than_the_truth_fails_certification():
    """Margins against @simulator may pass on a challenge while a labelling without any
    contingency predicts better than the truth's own labels: then bits do not measure the
    contingencies, and the dataset is not certified (named, with the seed)."""
    recs = [_rec("c", "spectral", 0, 0.3, 1.0), _rec("c", "@shortcut-static", 0, 0.1, 1.1),
            _rec("c", "@bound-single-reading", 0, 0.75, 0.2), _rec("c", "@simulator", 0, 0.0, 6.0),
            _rec("c", "@truth", 0, 1.0, 0.4)]
    c = certify("c", "challenge", "ari", "known-k", recs)
    assert c.seeds[0].bits_margin > 0.5 and c.seeds[0].headline_margin > 0.3
    assert c.status == UNCERTIFIED and c.beaten_by == ["@shortcut-static"]
    assert "more bits than `@truth` on seed(s) 0" in "\n".join(certification_lines({"c": c}))
    below = recs[:1] + [_rec("c", "@shortcut-static", 0, 0.1, 0.3)] + recs[2:]
    assert certify("c", "challenge", "ari", "known-k", below).status == CERTIFIED


def test_paper_datasets_are_never_certified():
    recs = [_rec("p", "spectral", 0, 0.99, 5.0), _rec("p", "@shortcut-time", 0, 0.0, -1.0)]
    assert certify("p", "paper", "ari", "known-k", recs).status == PAPER


def test_the_flat_wall_fails_certification_from_real_runs():
    """The paper's noise-free flat wall: a single-reading clustering scores within 0.05 of
    the paper's spectral pipeline, so the dataset is not certified."""
    from smcbench.evaluate import run_one
    from smcbench.methods import MethodSpec
    inst = _inst("wall-flat")
    recs = [Record.from_dict(run_one(MethodSpec(m), inst, "known-k", 0))
            for m in ("spectral", "@shortcut-static", "@shortcut-lookup", "@truth")]
    assert all(r.ok for r in recs)
    c = certify(inst.dataset.spec.name, "standard", "ari", "known-k", recs)
    spectral, static = (r.metric("ari") for r in recs[:2])
    assert static >= spectral - 0.05
    assert c.status == UNCERTIFIED and "@shortcut-static" in c.beaten_by


def test_leaderboard_shows_the_certification(monkeypatch):
    from smcbench import leaderboard
    recs = []
    for seed in range(2):
        recs += [_rec("wall", "spectral", seed, 0.9, 2.0, reference=False),
                 _rec("wall", "@shortcut-static", seed, 0.85, 1.0)]
    certs = certificates(recs, leaderboard.HEADLINE_TRACK, ["wall"])
    assert certs["wall"].status == UNCERTIFIED
    lines = leaderboard.headline(recs, certs=certs)
    assert lines[-1].startswith("| certification |") and "@shortcut-static" in lines[-1]
