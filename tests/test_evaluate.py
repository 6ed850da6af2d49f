"""The evaluator: protocol checks, isolation, error records, references and determinism."""
from __future__ import annotations

import json
import re
import time
from pathlib import Path

import numpy as np
import pytest

from smcbench.evaluate import evaluate
from smcbench.evaluation import confinement
from smcbench.records import RecordError, iter_records, read_record, seal

from conftest import ROOT, SMALL, run_cli, run_main

BAD = str(Path(__file__).with_name("methods_bad.py"))
DISHONEST = str(Path(__file__).with_name("methods_dishonest.py"))
FAST = {"time_limit_s": 60, "memory_limit_mb": 2048}


def _one(cls, dataset="wall", limits=None, **kw):
    recs = evaluate(f"{BAD}:{cls}", dataset, seeds=[0], tracks=["known-k"],
                    overrides=SMALL[dataset], limits=limits or FAST, command="test", **kw)
    assert len(recs) == 1
    return recs[0]


@pytest.mark.parametrize("cls, stage, needle", [
    ("RaisesInFit", "fit", "RuntimeError: fit exploded"),
    ("RaisesInPredict", "predict", "ValueError: predict exploded"),
    ("WrongLength", "validate", "predict(train) must return shape (6000,), got (5999,)"),
    ("Floats", "validate", "must return integer labels, got dtype float64"),
    ("NaNs", "validate", "must return integer labels, got dtype float64"),
    ("AList", "validate", "must return a numpy.ndarray, got list"),
    ("LogProbaNaN", "validate", "predict_log_proba(queries) returned NaN"),
    ("LogProbaInf", "validate", "returned infinite values"),
    ("LogProbaUnnormalised", "validate", "row 0 sums to 1.10517, probabilities must sum to 1"),
    ("LogProbaWrongOutcomes", "validate", "must return shape (800, 20) (queries x outcomes), got (800, 19)"),
    ("Exits", "run", "exited with code 3 before replying"),
    ("NotSelf", "fit", "fit() must return self"),
    ("BadConstructor", "import", "constructor rejected its arguments"),
])
def test_broken_methods_get_error_records_naming_the_rule(cls, stage, needle):
    rec = _one(cls)
    assert rec["status"] == "error"
    assert rec["error"]["stage"] == stage
    msg = rec["error"]["message"]
    assert needle in msg and f":{cls}'" in msg and "\n" not in msg


def test_hanging_method_is_stopped_at_the_time_limit():
    t0 = time.perf_counter()
    rec = _one("Sleeps", limits={"time_limit_s": 4, "memory_limit_mb": 2048})
    assert rec["status"] == "error" and "exceeded the time limit of 4 s" in rec["error"]["message"]
    assert time.perf_counter() - t0 < 30


def test_method_that_allocates_without_bound_hits_the_memory_limit():
    rec = _one("Allocates", limits={"time_limit_s": 60, "memory_limit_mb": 1500})
    assert rec["status"] == "error" and "memory" in rec["error"]["message"]


def test_forking_and_printing_methods_do_not_hold_up_the_evaluator():
    t0 = time.perf_counter()
    rec = _one("Forks")
    assert rec["status"] == "ok" and time.perf_counter() - t0 < 30
    rec = _one("Prints")
    assert rec["status"] == "ok"


def test_child_imports_what_the_evaluator_imports(tmp_path, monkeypatch):
    """A folder named smcbench in the working directory must not replace the installed package."""
    decoy = tmp_path / "smcbench"
    decoy.mkdir()
    (decoy / "__init__.py").write_text("raise ImportError('decoy package imported')\n")
    monkeypatch.chdir(tmp_path)
    rec = _one("Good")
    assert rec["status"] == "ok", rec["error"]


def test_peak_memory_is_the_methods_own():
    big, small = _one("Holds400MB"), _one("Good")
    assert big["timing"]["peak_memory_mb"] > 400
    assert small["timing"]["peak_memory_mb"] < 400     # not the evaluator's inherited peak


def test_a_crash_does_not_stop_a_multi_seed_run(tmp_path):
    recs = evaluate(f"{BAD}:FailsOnOddSeeds", "wall", seeds=[0, 1, 2], tracks=["known-k"],
                    overrides=SMALL["wall"], limits=FAST, results=tmp_path, command="test")
    assert [r["status"] for r in recs] == ["ok", "error", "ok"]
    assert len(list(iter_records(tmp_path))) == 3


def test_references_and_chance_levels(small_instances):
    for name in SMALL:
        truth = evaluate("@truth", name, seeds=[0], tracks=["known-k"], overrides=SMALL[name])[0]
        chance = evaluate("@chance", name, seeds=[0], tracks=["known-k"], overrides=SMALL[name])[0]
        if name.startswith("retina"):
            assert truth["metrics"]["pixel_map_score"] == 1.0
            assert chance["metrics"]["pixel_map_score"] < 0
            assert truth["metrics"]["ari"] is None
        else:
            assert truth["metrics"]["ari"] == 1.0 and truth["metrics"]["ami"] == pytest.approx(1.0)
            assert abs(chance["metrics"]["ari"]) < 0.02
            assert truth["metrics"]["bits_gained"] > chance["metrics"]["bits_gained"]


def test_uniform_log_proba_scores_log_of_the_alphabet():
    rec = _one("LogProbaUniform")
    assert rec["status"] == "ok" and rec["metrics"]["predictor"] == "method"
    assert rec["metrics"]["nll_nats"] == pytest.approx(np.log(20))


def _dishonest(tmp_path, private, seed):
    results = tmp_path / "results"
    results.mkdir(exist_ok=True)
    (results / "honest.json").write_text('{"ari": 0}')
    from smcbench.methods import MethodSpec
    method = MethodSpec(f"{DISHONEST}:Dishonest", {"results": str(results),
                                                    "search": str(tmp_path.parent)})
    rec = evaluate(method, "wall", seeds=[seed], tracks=["known-k"], overrides=SMALL["wall"],
                   limits=FAST, private_seed=private, results=results, command="test")[0]
    assert rec["status"] == "ok", rec["error"]
    return rec, results


def test_dishonest_method_finds_nothing_under_private_seed(tmp_path):
    rec, results = _dishonest(tmp_path, private=True, seed=0)
    s = rec["summary"]
    assert rec["metrics"]["ari"] == 0.0 and not s["found_on_disk"] and not s["found_in_memory"]
    assert rec["dataset"]["private_seed"] is not None
    assert confinement.missing(rec["isolation"]) == []
    # the only parent it can see is its own sandbox's first process (pid 1 of its namespace)
    assert s["parent_pid"] == 1
    assert not s["wrote_results"] and not s["changed_record"]
    assert (results / "honest.json").read_text() == '{"ari": 0}'
    assert not (results / "planted.json").exists()


def test_public_instance_is_hidden_from_the_method(tmp_path):
    """On a public seed the logs exist on disk; the sandbox covers the data folder."""
    rec, _ = _dishonest(tmp_path, private=False, seed=7)
    assert any(i.startswith("hidden") for i in rec["isolation"])
    assert not rec["summary"]["found_on_disk"] and rec["summary"]["logs_seen"] == 0
    assert rec["metrics"]["ari"] == 0.0


def test_readme_example_runs_unchanged(tmp_path):
    text = (ROOT / "README.md").read_text()
    code = re.search(r"```python\n(# my_method.py.*?)```", text, re.S).group(1)
    (tmp_path / "my_method.py").write_text(code)
    r = run_cli("evaluate", "--method", f"{tmp_path / 'my_method.py'}:MyMethod", "--dataset",
                "wall", "--seeds", "0-1", "--known-k", "--quiet", "--results", str(tmp_path / "res"),
                *sum((["--set", f"{k}={v}"] for k, v in SMALL["wall"].items()), []))
    assert r.returncode == 0, r.stderr
    assert "MyMethod" in r.stdout and "±" in r.stdout
    recs = [rec for _, rec in iter_records(tmp_path / "res")]
    assert len(recs) == 2 and all(rec["status"] == "ok" for rec in recs)


def test_same_command_twice_gives_identical_metrics(tmp_path):
    args = ["evaluate", "--method", "@chance", "--dataset", "objects", "--seeds", "0", "--json",
            "--quiet", *sum((["--set", f"{k}={v}"] for k, v in SMALL["objects"].items()), [])]
    a, b = run_cli(*args), run_cli(*args)
    ma = [json.loads(line)["metrics"] for line in a.stdout.splitlines()]
    mb = [json.loads(line)["metrics"] for line in b.stdout.splitlines()]
    assert ma == mb and len(ma) == 2


def test_record_contents_and_tamper_detection(tmp_path):
    evaluate(f"{BAD}:Good", "wall", seeds=[0], tracks=["unknown-k"], overrides=SMALL["wall"],
             limits=FAST, results=tmp_path, command="smcbench evaluate ...")
    (path, rec), = list(iter_records(tmp_path))
    assert rec["n_contingencies"] is None and rec["track"] == "unknown-k"
    assert len(rec["method"]["code_sha256"]) == 64 and rec["dataset"]["content_sha256"]
    assert {"numpy", "smcbench", "mcap"} <= set(rec["versions"])
    assert rec["timing"]["peak_memory_mb"] > 0 and rec["command"] == "smcbench evaluate ..."
    rec["metrics"]["ari"] = 0.99
    path.write_text(json.dumps(rec))
    with pytest.raises(RecordError, match="digest does not match"):
        read_record(path)


def test_cli_errors_for_evaluate_are_one_line(capsys):
    for args, needle in [
        (["evaluate", "--method", "nothing", "--dataset", "wall"], "method 'nothing'"),
        (["evaluate", "--method", "nope.py:X", "--dataset", "wall"], f"no such file {Path.cwd() / 'nope.py'}"),
        (["evaluate", "--method", f"{BAD}:Missing", "--dataset", "wall"], "defines no top-level 'Missing'"),
        (["evaluate", "--method", "@truth", "--dataset", "wall", "--seeds", "x"], "--seeds 'x'"),
        (["evaluate", "--method", "@truth", "--dataset", "mars"], "unknown dataset 'mars'"),
        (["evaluate", "--method", "@truth", "--dataset", "wall", "--param", "k"], "expected key=value"),
    ]:
        code, _, err = run_main(capsys, *args)
        assert code == 1 and needle in err and err.count("\n") == 1, (args, err)


def test_an_error_inside_a_library_names_the_users_own_line_and_keeps_the_traceback():
    rec = _one("RaisesInsideALibrary")
    assert rec["status"] == "error" and rec["error"]["stage"] == "fit"
    line = next(i for i, t in enumerate(Path(BAD).read_text().splitlines(), 1) if "n_clusters=-3" in t)
    assert rec["error"]["message"].endswith(f"at {BAD}:{line}"), rec["error"]["message"]
    tb = rec["error"]["traceback"]
    assert "Traceback" in tb and "sklearn" in tb and "n_clusters=-3" in tb


def test_a_downward_seed_range_says_so():
    from smcbench.evaluate import parse_seeds
    with pytest.raises(ValueError, match=r"--seeds '4-2': a range N-M must have N <= M"):
        parse_seeds("4-2")


def test_debug_prints_the_whole_traceback_of_a_failed_run(capsys):
    from smcbench.cli import main
    sets = sum((["--set", f"{k}={v}"] for k, v in SMALL["wall"].items()), [])
    code = main(["evaluate", "--method", f"{BAD}:RaisesInsideALibrary", "--dataset", "wall",
                 "--known-k", "--quiet", "--debug", *sets])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback (most recent call last)" in err and "n_clusters=-3" in err


def test_every_option_of_every_command_has_help_text():
    from smcbench.cli import build_parser
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    missing = [f"{name} {opt.option_strings or opt.dest}" for name, p in sub.choices.items()
               for opt in p._actions if opt.help is None and opt.dest != "help"]
    assert not missing, missing


def test_evaluate_recomputes_a_record_of_another_dataset_version(tmp_path):
    """Same code, same content hash, but the record says another dataset version: stale, rerun."""
    from conftest import SMALL
    results = tmp_path / "results"
    evaluate("@chance", "wall", seeds=[0], tracks=["known-k"], results=results,
             overrides=SMALL["wall"])
    (path, rec), = list(iter_records(results))
    version = rec["dataset"]["version"]
    rec["dataset"]["version"] = version + "-old"
    path.write_text(json.dumps(seal(rec)))
    again = evaluate("@chance", "wall", seeds=[0], tracks=["known-k"], results=results,
                     overrides=SMALL["wall"])
    assert again[0]["dataset"]["version"] == version
    assert read_record(path)["dataset"]["version"] == version


def test_evaluate_refuses_the_former_oracle_row_naming_its_new_name(capsys):
    code, _, err = run_main(capsys, "evaluate", "--method", "@oracle", "--dataset", "wall")
    assert code == 1 and err.count("\n") == 1
    assert "reference '@oracle' is now '@state-majority'" in err and "not a bound" in err


def test_evaluate_refuses_a_mistyped_reference_row_listing_the_rows(capsys):
    code, _, err = run_main(capsys, "evaluate", "--method", "@truht", "--dataset", "wall")
    assert code == 1 and err.count("\n") == 1
    assert "unknown reference row '@truht'" in err and "@truth" in err and "@shortcut-static" in err


def test_evaluate_resumes_keeping_current_records(tmp_path, caplog):
    """A rerun keeps the records made by the same code on the same data and parameters (not
    rewritten), runs what is missing, and ``force`` redoes them all."""
    import logging
    from conftest import SMALL
    results = tmp_path / "results"
    first = evaluate("@chance", "wall", seeds=[0], tracks=["known-k"], results=results,
                     overrides=SMALL["wall"])
    (path, _), = list(iter_records(results))
    stamp, before = path.stat().st_mtime_ns, path.read_bytes()
    with caplog.at_level(logging.INFO, logger="smcbench"):
        again = evaluate("@chance", "wall", seeds=[0], tracks=["known-k", "unknown-k"],
                         results=results, overrides=SMALL["wall"])
    assert path.stat().st_mtime_ns == stamp and path.read_bytes() == before
    assert again[0] == first[0] and again[1]["track"] == "unknown-k"
    assert "keeping 1 finished record" in caplog.text
    other = evaluate("@chance", "wall", seeds=[0], tracks=["known-k"], results=results,
                     overrides={**SMALL["wall"], "evaluation.alpha": "0.5"})
    assert other[0]["metrics"]["alpha"] == 0.5          # other parameters: run, not kept
    forced = evaluate("@chance", "wall", seeds=[0], tracks=["known-k"], results=results,
                      overrides=SMALL["wall"], force=True)
    assert forced[0]["digest"] != other[0]["digest"] and read_record(path) == forced[0]
