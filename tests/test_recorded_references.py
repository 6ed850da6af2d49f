"""Every reference row, shortcut and bound on an imported recording: it runs, or the recorded
world declares it not applicable (refused with the reason, listed as such on the leaderboard);
prediction is reported for the next step and for the k-step horizons apart."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap_ros2", reason="the ros extra: pip install -e .[ros] (CI installs it)")
sys.path.insert(0, str(Path(__file__).parent))

from ros_logs import robot_map, write_robot_log  # noqa: E402

from smcbench.dataset import open_folder  # noqa: E402
from smcbench.evaluation.instance import Instance  # noqa: E402
from smcbench.evaluation.references import REFERENCES  # noqa: E402
from smcbench.ros import import_log  # noqa: E402


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("recorded-refs")
    log = root / "robot.mcap"
    write_robot_log(log, n_episodes=4, steps=1200)
    out = {}
    for key, changes in (("truth", {}), ("no-truth", {"truth": None, "n_contingencies": 3,
                                                      "name": "no-truth"})):
        mp = root / f"{key}.json"
        mp.write_text(json.dumps(robot_map(**changes)))
        out[key] = import_log(log, mp, root / key)
    return out


@pytest.mark.parametrize("key", ["truth", "no-truth"])
def test_every_reference_row_runs_or_is_declared_not_applicable(folders, key, tmp_path, caplog):
    from smcbench.evaluate import evaluate
    folder = folders[key]
    world = open_folder(folder).world
    skipped = world.not_applicable()
    assert "@simulator" in skipped
    assert ("@truth" in skipped) == (key == "no-truth")
    for name in REFERENCES:
        caplog.clear()
        recs = evaluate(name, str(folder), seeds=[0], results=tmp_path / "results",
                        executor="thread")
        if name in skipped:
            assert recs == [], name
            assert f"{name} is not applicable to {open_folder(folder).spec.name}: " \
                f"{skipped[name]}" in caplog.text
            continue
        assert [r["status"] for r in recs] == ["ok", "ok"], (name, [r.get("error") for r in recs])
        for r in recs:
            m = r["metrics"]
            assert math.isfinite(m["bits_gained"]), name
            assert (m["ari"] is None) == (key == "no-truth"), name


def test_a_not_applicable_row_is_refused_with_its_reason_when_asked_directly(folders):
    from smcbench.evaluation.run import run_one
    from smcbench.methods import MethodError, MethodSpec
    inst = Instance(open_folder(folders["no-truth"]))
    for name in ("@simulator", "@truth"):
        with pytest.raises(MethodError, match=rf"^reference {name} is not applicable to dataset "
                                              r"'no-truth': "):
            run_one(MethodSpec(name), inst, "known-k", 0)


def test_the_lookup_shortcut_reads_answers_off_the_windows_around_each_query(folders):
    """Its bits come from the visible steps next to the hidden ones (no contingency: one
    label); with the test readings shuffled between windows it loses them."""
    from smcbench.evaluation.references import reference_outputs
    from smcbench.evaluation.scoring import score
    inst = Instance(open_folder(folders["truth"]))
    out = reference_outputs("@shortcut-lookup", inst, 0)
    assert (out["labels_test"] == 0).all() and out["summary"]["lookup_hit_rate"] > 0.9
    m = score(inst, out, "heldout")
    assert m["bits_gained"] > 1.5, m["bits_gained"]
    # the same log-probabilities for the shuffled answers: the lookup knew which was which
    rng = np.random.default_rng(0)
    lp = out["log_proba"]
    shuffled = lp[np.arange(len(lp)), rng.permutation(inst.answers)].mean()
    assert lp[np.arange(len(lp)), inst.answers].mean() > shuffled + 1.0


def test_bits_are_reported_for_the_next_step_and_the_k_step_horizons_apart(folders):
    from smcbench.evaluation.run import run_one
    from smcbench.methods import MethodSpec
    inst = Instance(open_folder(folders["truth"]))
    rec = run_one(MethodSpec("@truth"), inst, "known-k", 0)
    m = rec["metrics"]
    h = np.asarray(inst.queries.target)[:, 0]
    assert set(h) == {1.0, 5.0}
    # the pooled value is the query-weighted mean of the two
    share = float(np.mean(h == 1.0))
    assert m["bits_gained"] == pytest.approx(share * m["bits_gained_next"]
                                             + (1 - share) * m["bits_gained_k"], abs=1e-9)
    assert m["bits_gained_next"] != m["bits_gained_k"]
    assert m["bits_gained_next"] > 0.5 and m["bits_gained_k"] > 0.5
    marginal = run_one(MethodSpec("@marginal"), inst, "known-k", 0)["metrics"]
    assert marginal["bits_gained_next"] == 0.0 and marginal["bits_gained_k"] == 0.0


def test_one_horizon_has_no_k_step_bits(folders, tmp_path):
    from smcbench.evaluation.run import run_one
    from smcbench.methods import MethodSpec
    log = next(Path(folders["truth"]).parent.glob("robot.mcap"))
    mp = tmp_path / "one.json"
    mp.write_text(json.dumps(robot_map(name="one-horizon", prediction={
        "outcome_bins": 12, "context_bins": 8, "horizons": [1], "window": 40})))
    inst = Instance(open_folder(import_log(log, mp, tmp_path / "one")))
    m = run_one(MethodSpec("@truth"), inst, "known-k", 0)["metrics"]
    assert m["bits_gained_k"] is None and m["bits_gained_next"] == pytest.approx(m["bits_gained"])


def test_the_recorded_section_shows_both_bits_and_the_rows_not_applicable(folders, tmp_path,
                                                                          monkeypatch):
    from smcbench.evaluation.run import run_one
    from smcbench.leaderboard import RECORDED_TITLE, load_records, render
    from smcbench.methods import MethodSpec
    from smcbench.records import write_record
    from smcbench.spec import SPEC_PATH_ENV
    folder = folders["no-truth"]
    monkeypatch.setenv(SPEC_PATH_ENV, str(folder / "spec"))
    inst = Instance(open_folder(folder))
    for name in ("@marginal", "@shortcut-lookup"):
        write_record(tmp_path, run_one(MethodSpec(name), inst, "known-k", 0))
    section = render([rec for _, rec in load_records(tmp_path)]).split(RECORDED_TITLE, 1)[1]
    assert "| bits next step | bits k steps |" in section
    assert "Not applicable here: `@simulator` (a recorded log has no simulator" in section
    assert "`@truth` (the map names no truth topic)" in section
