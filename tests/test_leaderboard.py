"""The leaderboard: rendered from records alone, deterministic, and refusing what it cannot trust."""
from __future__ import annotations

import hashlib
import json
import shutil

import pytest

from smcbench.evaluate import TRACKS
from smcbench.leaderboard import LeaderboardError, load_records, render, write_leaderboard
from smcbench.records import SCHEMA, RecordError, iter_records, seal, validate, write_record
from smcbench.reproduce import reproduce
from smcbench.evaluation.references import REFERENCES
from smcbench.shortcuts import SHORTCUTS
from smcbench.spec import resolve

from conftest import ROOT, run_main


#: the datasets of ``reproduce --quick``: the three worlds, the noise control, two sweep points
QUICK_DATASETS = ("wall", "objects", "retina", "retina-noise", "wall-sweep-0.1", "wall-sweep-1")
#: every metric any world's table reads (each record carries them all)
METRICS = ("ari", "ami", "nll_nats", "bits_gained", "n_excluded", "visual_field_accuracy",
           "pixel_map_score", "balanced_recovery", "ari_objects", "balanced_accuracy",
           "env_predictability_bits")


def synthetic_record(dataset: str, label: str, track: str, seed: int, score: float) -> dict:
    """A sealed record as ``reproduce --quick`` writes one (a variant: the dataset has
    overrides), with made-up scores; no dataset is generated and no method is run."""
    spec = resolve(dataset)
    world_hash = hashlib.sha256(f"{dataset}-s{seed}".encode()).hexdigest()
    return seal({
        "schema": SCHEMA, "command": "smcbench reproduce --quick", "date": "2026-01-01",
        "method": {"name": label, "label": label, "params": {}, "reference": True,
                   "code": "smcbench/evaluate.py", "code_sha256": "c" * 64},
        "dataset": {"name": dataset, "version": spec.version, "instance": spec.instance_name,
                    "seed": seed, "private_seed": None, "overrides": {"n_queries": 100},
                    "content_sha256": world_hash},
        "track": track, "seed": seed, "status": "ok", "error": None,
        "n_contingencies": 3 if track == "known-k" else None,
        "metrics": {m: score for m in METRICS},
        "timing": {"fit_s": 0.0, "predict_s": 0.0, "peak_memory_mb": None},
        "versions": {"smcbench": "0.1.0", "python": "3.11"},
    })


@pytest.fixture(scope="module")
def quick_results(tmp_path_factory):
    """The references' records on the quick datasets, one seed, both tracks: synthetic."""
    root = tmp_path_factory.mktemp("lb")
    scores = {"@truth": 1.0, "@state-majority": 0.875, "@chance": 0.01, "@marginal": 0.0,
              "@simulator": 1.0, "@bound-single-reading": 0.95}
    scores.update({name: 0.02 * (i + 1) for i, name in enumerate(SHORTCUTS)})
    scores["@shortcut-static-best"] = 0.12                 # the envelope: above every shortcut
    for label in REFERENCES:
        for dataset in QUICK_DATASETS:
            for track in TRACKS:
                write_record(root / "results", synthetic_record(dataset, label, track, 0,
                                                                score=scores[label]))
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
    # and so is the README's "What solves what" block (the sweep's table included)
    from smcbench.analysis import (WHAT_SOLVES_END, WHAT_SOLVES_START, sweep_gaps,
                                   what_solves_markdown, what_solves_what)
    recs = [rec for _, rec in load_records(results)]
    block = "\n".join(what_solves_markdown(what_solves_what(recs), sweep_gaps(recs))) + "\n"
    assert f"{WHAT_SOLVES_START}\n{block}{WHAT_SOLVES_END}" in readme


def test_synthetic_records_are_valid(quick_results):
    recs = list(iter_records(quick_results / "results"))
    assert len(recs) == len(REFERENCES) * len(QUICK_DATASETS) * len(TRACKS)
    for path, rec in recs:
        validate(rec, path)
    assert len(load_records(quick_results / "results", variants=True)) == len(recs)


def test_same_records_give_the_same_bytes(quick_results, tmp_path):
    a = write_leaderboard(quick_results / "results", tmp_path / "a.md", variants=True)
    b = write_leaderboard(quick_results / "results", tmp_path / "b.md", variants=True)
    assert a == b and "## wall — known-k" in a and "*@truth* (reference)" in a
    assert "## Difficulty sweep" in a and "| @truth |" in a
    assert "| *@state-majority* | 0.875 | 0.875 | 0.875 | 0.875 |" in a          # the records' scores
    shuffled = [rec for _, rec in reversed(load_records(quick_results / "results", variants=True))]
    assert render(shuffled) + "\n" == a                   # the order of the files plays no part


@pytest.mark.slow   # the one end-to-end run of `reproduce --quick`: 6 instances, 48 scored runs
def test_reproduce_quick_resumes_and_recomputes_only_what_is_missing(tmp_path):
    results, board = tmp_path / "results", tmp_path / "leaderboard.md"
    counts = reproduce(results, board, quick=True, jobs=2, methods=())
    assert counts["failed"] == 0 and counts["run"] == len(REFERENCES) * 6 * len(TRACKS)
    text = board.read_text()
    assert "## wall — known-k" in text and "## Difficulty sweep" in text
    recs = sorted(p for p, _ in iter_records(results))
    victim = recs[len(recs) // 2]
    victim.unlink()
    counts = reproduce(results, board, quick=True, methods=())
    assert counts["run"] == 1 and counts["kept"] == len(recs) - 1
    assert victim.exists() and board.read_text() == text


@pytest.mark.parametrize("damage, needle", [
    ("malformed", "malformed JSON"),
    ("edited", "digest does not match"),
    ("wrong-hash", "dataset content hash"),
    ("missing-metric", "lacks metric 'bits_gained'"),
    ("wrong-version", "version '0'"),
])
def test_leaderboard_refuses_untrustworthy_records_naming_the_file(quick_results, tmp_path, damage,
                                                                   needle, capsys):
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
    code, _, err = run_main(capsys, "leaderboard", "--variants", "--results", str(results),
                            "--out", str(tmp_path / "lb.md"))
    assert code == 1 and str(path) in err and err.count("\n") == 1
    assert not (tmp_path / "lb.md").exists()


def test_a_record_of_an_older_dataset_version_is_refused_and_not_kept(tmp_path, capsys):
    """A new version of a dataset may keep the old data but score it otherwise: a record of the
    previous version, even on identical content, is stale. The leaderboard refuses it naming
    the dataset and both versions; ``evaluate`` and
    ``reproduce`` do not keep it (:func:`is_current` with the spec's version)."""
    from smcbench.records import is_current
    spec = resolve("objects")
    now, before = spec.version, str(int(spec.version) - 1)
    results = tmp_path / "results"
    old = synthetic_record("objects", "@truth", "known-k", 0, score=1.0)
    old["dataset"]["version"] = before
    path = write_record(results, seal(old))
    with pytest.raises(LeaderboardError, match=rf"dataset 'objects' version '{before}' differs from "
                                               rf"the spec's version '{now}'") as exc:
        load_records(results, variants=True)
    assert str(path) in str(exc.value)
    code, _, err = run_main(capsys, "leaderboard", "--variants", "--results", str(results),
                            "--out", str(tmp_path / "lb.md"))
    assert code == 1 and f"version '{before}' differs from the spec's version '{now}'" in err
    assert err.count("\n") == 1 and not (tmp_path / "lb.md").exists()
    code_hash, content = old["method"]["code_sha256"], old["dataset"]["content_sha256"]
    overrides = old["dataset"]["overrides"]
    assert is_current(path, code_hash, content, overrides)           # by code and data alone
    assert not is_current(path, code_hash, content, overrides, spec.version)
    assert is_current(path, code_hash, content, overrides, before)


def test_a_record_of_a_renamed_reference_row_is_refused(tmp_path):
    results = tmp_path / "results"
    path = write_record(results, synthetic_record("wall", "@oracle", "known-k", 0, score=0.9))
    with pytest.raises(LeaderboardError, match="record of reference '@oracle', now "
                                               "'@state-majority' \\(rerun it\\)") as exc:
        load_records(results, variants=True)
    assert str(path) in str(exc.value)


def test_standard_leaderboard_refuses_quick_variants(quick_results):
    with pytest.raises(LeaderboardError, match="non-standard variant"):
        load_records(quick_results / "results")


def test_records_are_typed_objects_that_round_trip(tmp_path, quick_results):
    """``Record.from_disk`` validates and types a record; ``to_disk`` writes the same JSON back
    (its digest, and so a signature, still hold); the leaderboard renders typed records as it
    renders their JSON objects."""
    from smcbench.records import Record, load, read_record
    recs = load(quick_results / "results")
    r = recs[0]
    assert isinstance(r, Record) and r.ok and r.method.reference and not r.dataset.private
    assert r.metric("nll_nats") == r.metrics["nll_nats"] and r.metric("no such metric") is None
    path = r.to_disk(tmp_path)
    assert read_record(path) == r.to_dict() and Record.from_disk(path) == r
    assert render(recs) == render([x.to_dict() for x in recs])
    bad = r.to_dict()
    bad["seed"] = "zero"
    with pytest.raises(RecordError, match="field 'seed'"):
        Record.from_dict(bad, "x.json")


def test_the_per_run_csv_never_hands_a_spreadsheet_a_formula():
    """A submitted record's label is anyone's text: a cell a spreadsheet would run as a formula
    is quoted, reference rows' names and numbers are left as they are."""
    import csv
    import io
    from smcbench.leaderboard import csv_cell, runs_csv
    for text in ('=HYPERLINK("http://evil.example")', "+1+1", "-2+3", "@SUM(A1:A9)", "\t=1", "\r=1"):
        assert csv_cell(text) == "'" + text
    for value in ("@truth", "@shortcut-static", "spectral", 1.5, -0.25):
        assert csv_cell(value) == value
    assert (csv_cell(None), csv_cell(True), csv_cell(False)) == ("", "true", "false")
    rec = synthetic_record("wall", '=cmd|" /C calc"!A0', "known-k", 0, score=0.5)
    rows = list(csv.DictReader(io.StringIO(runs_csv([rec]))))
    assert rows[0]["method"].startswith("'=") and rows[0]["ari"] == "0.5"


def test_a_cell_where_the_method_fell_back_to_another_pipeline_is_marked():
    """A method that says (``summary_["model"]`` ending in "(fallback)") that it ran another
    pipeline on every seed of a table gets ‡ there, in the headline and in the table, and
    nowhere else; one seed of its own model is enough to lose the mark."""
    from smcbench.leaderboard import FALLBACK_MARK, headline

    def rec(dataset, label, seed, score, model):
        r = synthetic_record(dataset, label, "known-k", seed, score)
        r["method"].update(reference=False, code="submissions/x/x.py")
        r["summary"] = {"model": model} if model else {}
        return seal({k: v for k, v in r.items() if k != "digest"})

    records = ([rec("wall", "Mine", s, 0.9, "sticky HMM") for s in range(10)]
               + [rec("objects", "Mine", s, 0.7, "paper pipeline (fallback)") for s in range(10)]
               + [rec("retina", "Mine", s, 1.0, "paper pipeline (fallback)") for s in range(9)]
               + [rec("retina", "Mine", 9, 1.0, "its own")])
    lines = headline(records)
    row = next(line for line in lines if line.startswith("| Mine"))
    wall, objects, retina = [c.strip() for c in row.split("|")[2:5]]
    assert FALLBACK_MARK.strip() not in wall and FALLBACK_MARK.strip() not in retina
    assert objects.endswith(FALLBACK_MARK.strip())
    text = render(records)
    objects_section = text[text.index("## objects"):text.index("## retina")]
    assert "Mine" in objects_section and "‡" in objects_section.split("Mine", 1)[1].split("|")[0]
    assert "‡:" in text                                            # the legend says what it is


def _summary(text: str) -> dict[str, list[str]]:
    """Entry -> its cells in the summary table (markdown links and marks kept)."""
    lines = text.split("\n")
    i = lines.index("## Summary: mean rank over datasets and tracks")
    rows = [[c.strip() for c in line.strip("|").split(" | ")]
            for line in lines[i + 4:] if line.startswith("|")]
    out = {}
    for r in rows:
        if r[0] == "method":                   # the next table (incomplete entries)
            break
        out[r[0]] = r
    return out


def _ran(dataset, label, seed, score, model=None):
    r = synthetic_record(dataset, label, "known-k", seed, score)
    r["method"].update(reference=False, code=f"submissions/{label}/{label}.py")
    r["summary"] = {"model": model} if model else {}
    return seal({k: v for k, v in r.items() if k != "digest"})


def test_a_method_that_falls_back_on_one_body_is_one_summary_entry_its_fallbacks_counted():
    """Falling back (‡) on one body does not split a method in two entries, both incomplete:
    it is ranked on every table, and the summary says on how many it ran the paper's pipeline."""
    fb = "paper pipeline (fallback)"
    records = ([_ran("wall", "Mine", s, 0.9, "own") for s in range(10)]
               + [_ran("objects", "Mine", s, 0.5, fb) for s in range(10)]
               + [_ran(d, "Other", s, 0.6) for d in ("wall", "objects") for s in range(10)])
    text = render(records)
    summary = _summary(text)
    assert set(summary) == {"[Mine](submissions/Mine/Mine.py)",
                            "[Other](submissions/Other/Other.py)"}
    mine = summary["[Mine](submissions/Mine/Mine.py)"]
    assert mine[1:] == ["1.50", "1", "2", "1"]                     # rank 1 and 2; ‡ on 1 table
    assert summary["[Other](submissions/Other/Other.py)"][1:] == ["1.50", "1", "2", "0"]
    assert "## Incomplete entries" not in text


def test_the_paper_settings_are_not_ranked_in_the_summary():
    """The summary ranks over the benchmark's datasets: a method not run on a paper setting
    (role ``paper``, never certified) is complete; one run only there is not ranked above it."""
    assert resolve("wall-paper").role == "paper"
    records = ([_ran("wall", "Bench", s, 0.9) for s in range(10)]
               + [_ran("wall", "Paper", s, 0.5) for s in range(10)]
               + [_ran("wall-paper", "Paper", s, 0.99) for s in range(10)])
    text = render(records)
    summary = _summary(text)
    assert summary["[Bench](submissions/Bench/Bench.py)"][1:] == ["1.00", "1", "1", "0"]
    assert summary["[Paper](submissions/Paper/Paper.py)"][1:] == ["2.00", "0", "1", "0"]
    assert "## wall-paper — known-k" in text                   # its table is still shown
    assert "## Incomplete entries" not in text
    # with nothing but paper settings, the summary ranks those
    only = render([_ran("wall-paper", "Paper", s, 0.5) for s in range(10)])
    assert _summary(only)["[Paper](submissions/Paper/Paper.py)"][1:] == ["1.00", "1", "1", "0"]


def test_the_summary_gives_the_mean_rank_apart_on_the_sweep_and_off_it():
    """With sweep and other tables, the summary also gives each entry's mean rank over each
    group: a method best off the sweep and last on it is not hidden by the overall mean."""
    records = ([_ran(d, "Walls", s, 0.9 if d == "wall" else 0.1)
                for d in ("wall", "wall-sweep-0.1", "wall-sweep-1") for s in range(10)]
               + [_ran(d, "Sweeps", s, 0.5) for d in ("wall", "wall-sweep-0.1", "wall-sweep-1")
                  for s in range(10)])
    text = render(records)
    lines = text.split("\n")
    head = lines[lines.index("## Summary: mean rank over datasets and tracks") + 2]
    assert "mean rank without the sweep | mean rank on the sweep" in head
    summary = _summary(text)
    walls = summary["[Walls](submissions/Walls/Walls.py)"]
    sweeps = summary["[Sweeps](submissions/Sweeps/Sweeps.py)"]
    assert walls[1:4] == ["1.67", "1.00", "2.00"]         # mean over 3; wall; the two sweep tables
    assert sweeps[1:4] == ["1.33", "2.00", "1.00"]
    # without the sweep there is one group and no split columns
    plain = render([r for r in records if r["dataset"]["name"] == "wall"])
    lines = plain.split("\n")
    assert "without the sweep" not in lines[lines.index(
        "## Summary: mean rank over datasets and tracks") + 2]


def test_a_dataset_of_ones_own_named_like_the_sweep_is_not_the_benchmarks_sweep(tmp_path,
                                                                                monkeypatch):
    """Only the sweep's specs shipped with smcbench make the sweep's table and its place in the
    order; a spec of one's own on the search path named ``wall-sweep-0.2`` is an ordinary
    table, even with role challenge."""
    from smcbench.leaderboard import standard_sweep_ratio, sweep_table
    from smcbench.spec import SPEC_PATH_ENV, spec_dir
    raw = json.loads((spec_dir() / "wall-sweep-0.1.json").read_text())
    raw.update(name="wall-sweep-0.2", content_sha256={})
    (tmp_path / "wall-sweep-0.2.json").write_text(json.dumps(raw))
    monkeypatch.setenv(SPEC_PATH_ENV, str(tmp_path))
    assert resolve("wall-sweep-0.2").role == "challenge"
    assert standard_sweep_ratio("wall-sweep-0.2") is None
    assert standard_sweep_ratio("wall-sweep-0.1") == 0.1
    records = [_ran(d, "Mine", s, 0.4) for d in ("wall-sweep-0.1", "wall-sweep-0.2")
               for s in range(3)]
    head = sweep_table(records)[0]
    assert "0.1" in head and "0.2" not in head
    text = render(records)
    assert "## wall-sweep-0.2 — known-k" in text                # an ordinary table
    assert "### wall-sweep-0.1 — known-k" in text               # under the sweep's heading
    assert text.index("## wall-sweep-0.2") < text.index("## Difficulty sweep")


def test_the_sweep_table_marks_a_row_that_fell_back_on_every_run():
    """The difficulty sweep's rows carry ‡ as the other tables do: a method whose every sweep
    run says it ran the paper's pipeline is marked, one with a run of its own model is not."""
    from smcbench.leaderboard import FALLBACK_MARK, sweep_table

    def rec(dataset, label, seed, model):
        r = synthetic_record(dataset, label, "known-k", seed, 0.2)
        r["method"].update(reference=False, code=f"submissions/{label}/{label}.py")
        r["summary"] = {"model": model}
        return seal({k: v for k, v in r.items() if k != "digest"})

    records = ([rec(f"wall-sweep-{x}", "Borrowed", s, "paper pipeline (fallback)")
                for x in ("0.1", "1") for s in range(3)]
               + [rec(f"wall-sweep-{x}", "Own", s, "paper pipeline (fallback)" if x == "1" else "mine")
                  for x in ("0.1", "1") for s in range(3)])
    rows = {line.split("|")[1].strip(): line for line in sweep_table(records)[2:]}
    assert set(rows) == {"Borrowed" + FALLBACK_MARK, "Own"}
