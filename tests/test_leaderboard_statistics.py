"""The leaderboard's statistics on synthetic records: intervals, paired tests, shared ranks.

Records are made here from a committed wall record (its structure and dataset hash), with the
method, seed and scores changed and the record re-sealed; the evaluator is never run.
"""
from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from scipy import stats

from smcbench import cli
from smcbench.leaderboard import records_frame, render
from smcbench.records import read_record, seal
from smcbench.statistics import holm, rank_column, sign_flip_pvalue, t_interval

from conftest import ROOT

WALL = ROOT / "results" / "wall"


def _base(seed: int) -> dict:
    """The committed spectral record of wall, known-k, at ``seed`` (mod 5: hashes of 5..9 are
    not in the spec, which only :func:`load_records` checks)."""
    return read_record(WALL / f"spectral-58985d77__known-k__s{seed % 5}.json")


def record(label: str, seed: int, ari: float | None = None, status: str = "ok") -> dict:
    rec = copy.deepcopy(_base(seed))
    rec["method"].update(name=f"{label}.py:{label.title()}", label=label, params={},
                         reference=False, code="", code_sha256="0" * 64)
    rec["seed"] = seed
    rec["status"] = status
    if status == "ok":
        rec["metrics"].update(ari=ari, ami=ari)
    else:
        rec["metrics"] = {}
        rec["error"] = {"message": "boom"}
    return seal({k: v for k, v in rec.items() if k != "digest"})


def board(scores: dict[str, list[float]]) -> list[dict]:
    return [record(label, seed, v) for label, vals in scores.items()
            for seed, v in enumerate(vals)]


def section(text: str, title: str = "## wall — known-k") -> dict[str, list[str]]:
    """Method label -> its cells in a table (the table right below ``title``)."""
    lines = text.split("\n")
    i = lines.index(title)
    j = next(k for k in range(i + 2, len(lines)) if not lines[k].startswith("|"))
    rows = [[c.strip() for c in line.strip("|").split(" | ")] for line in lines[i + 4:j]]
    key = 1 if title.startswith("## wall") else 0
    return {r[key]: r for r in rows}


HEADLINE = "## Headline (known-k track; wall-unknown-k: unknown-k track)"
SUMMARY = "## Summary: mean rank over datasets and tracks"
INCOMPLETE = "## Incomplete entries (not ranked in the summary)"
TEN = [0.90, 0.80, 0.85, 0.70, 0.95, 0.75, 0.88, 0.82, 0.78, 0.91]


# -- the functions -----------------------------------------------------------------------------
def test_the_interval_of_identical_values_has_zero_width():
    iv = t_interval([0.625] * 5)
    assert (iv.mean, iv.half_width, iv.n) == (0.625, 0.0, 5)


def test_the_interval_is_scipy_s_t_interval_on_a_known_case():
    vals = [0.1, 0.2, 0.3, 0.4, 0.5]
    iv = t_interval(vals)
    low, high = stats.t.interval(0.95, 4, loc=np.mean(vals), scale=stats.sem(vals))
    assert iv.low == pytest.approx(low, abs=1e-12) and iv.high == pytest.approx(high, abs=1e-12)
    assert iv.half_width == pytest.approx(stats.t.ppf(0.975, 4) * stats.sem(vals), rel=1e-12)
    assert f"{iv.half_width:.3f}" == "0.196"


def test_one_value_has_no_interval_and_none_has_no_mean():
    assert t_interval([0.4]).half_width is None and t_interval([None]) is None


def test_the_sign_flip_test_is_exact_and_agrees_with_scipy():
    d = np.array([0.1, -0.02, 0.05, 0.3, 0.07, -0.01])
    ref = stats.permutation_test((d,), np.sum, permutation_type="samples",
                                 alternative="greater", n_resamples=np.inf).pvalue
    assert sign_flip_pvalue(d) == pytest.approx(ref, abs=1e-12)
    assert sign_flip_pvalue([0.1] * 5) == 1 / 32            # the floor with 5 seeds
    assert sign_flip_pvalue([0.0] * 5) == 1.0 and sign_flip_pvalue([]) == 1.0


def test_holm_multiplies_the_sorted_p_values_step_down_and_stays_monotone():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5]) == [0.5] and holm([]) == []


def test_five_seeds_cannot_make_anything_significant_among_three_methods():
    res = rank_column({"a": dict(enumerate([0.9] * 5)), "b": dict(enumerate([0.5] * 5)),
                       "c": dict(enumerate([0.1] * 5))})
    assert res["b"].p == 1 / 32 and res["b"].p_holm == 1 / 16
    assert all(r.best_group and r.rank == 1 for r in res.values())


# -- the rendered tables -----------------------------------------------------------------------
def test_two_methods_with_identical_per_seed_scores_share_a_rank():
    low = [v - 0.2 for v in TEN]
    text = render(board({"alpha": TEN, "beta": TEN, "gamma": low}))
    rows = section(text)
    assert [rows[m][0] for m in ("alpha", "beta", "gamma")] == ["1=", "1=", "3"]
    assert rows["alpha"][3] == rows["beta"][3] == "best"             # neither named the best
    assert rows["gamma"][3] == "0.002"                      # 1/1024, Holm over 2 comparisons


def test_a_method_better_on_ten_of_ten_seeds_by_a_clear_margin_is_significantly_better():
    text = render(board({"strong": TEN, "weak": [v - 0.1 for v in TEN]}))
    rows = section(text)
    assert (rows["strong"][0], rows["strong"][3]) == ("1", "best")
    assert (rows["weak"][0], rows["weak"][3]) == ("2", "0.001")     # 1/1024
    head = section(text, HEADLINE)
    assert head["strong"][1].endswith(" ◆") and not head["weak"][1].endswith("◆")
    assert head["strong"][1] == "0.834 ± 0.056 ◆"
    summary = section(text, SUMMARY)
    assert summary["strong"][1:] == ["1.00", "1", "1", "0"]
    assert summary["weak"][1:] == ["2.00", "0", "1", "0"]


def test_a_tie_is_never_broken_by_name():
    tied_a = [v - 0.3 for v in TEN]
    tied_b = list(reversed(tied_a))                         # the same mean, other seeds
    names = {"top": TEN, "mid1": tied_a, "mid2": tied_b}
    ranks = {}
    for order in (("a", "b", "c"), ("c", "b", "a")):        # alphabetical order reversed
        labels = dict(zip(names, order))
        rows = section(render(board({labels[k]: v for k, v in names.items()})))
        ranks[order] = {k: rows[labels[k]][0] for k in names}
    assert ranks[("a", "b", "c")] == ranks[("c", "b", "a")] == {
        "top": "1", "mid1": "2.5=", "mid2": "2.5="}


def test_a_method_with_two_seeds_is_listed_as_incomplete_and_not_ranked(tmp_path, capsys):
    recs = board({"alpha": TEN[:5], "beta": TEN[5:], "gamma": [0.99, 0.99]})
    for r in recs:
        path = tmp_path / "results" / "wall" / f"{r['method']['label']}-s{r['seed']}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(r))
    out = tmp_path / "lb.md"
    assert cli.main(["leaderboard", "--results", str(tmp_path / "results"),
                     "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert err == "smcbench: warning: gamma: incomplete, not ranked: wall known-k: 2 of 5 seeds\n"
    text = out.read_text()
    rows = section(text)
    assert rows["gamma"][0] == "–" and rows["gamma"][3] == "–" and rows["gamma"][-3] == "2"
    assert rows["alpha"][0] == rows["beta"][0] == "1="
    assert "gamma" not in section(text, SUMMARY)
    assert section(text, INCOMPLETE)["gamma"] == ["gamma", "1 of 1", "wall known-k: 2 of 5 seeds"]
    assert section(text, HEADLINE)["gamma"][1] == "0.990 ± 0.000 †"


def test_an_error_record_is_counted_in_the_seeds_column_and_not_ranked():
    recs = board({"alpha": TEN[:5], "beta": TEN[5:], "gamma": TEN[:4]})
    recs.append(record("gamma", 4, status="error"))
    recs.append(record("delta", 0, status="error"))
    text = render(recs)
    rows = section(text)
    assert rows["gamma"][-3] == "4 (1 failed)" and rows["gamma"][0] == "–"
    assert rows["delta"][-3] == "0 (1 failed)" and rows["delta"][0] == "–"
    assert rows["alpha"][0] == rows["beta"][0] == "1="
    incomplete = section(text, INCOMPLETE)
    assert incomplete["gamma"][2] == "wall known-k: 4 of 5 seeds (1 failed)"
    assert incomplete["delta"][2] == "wall known-k: 0 of 5 seeds (1 failed)"
    assert set(section(text, SUMMARY)) == {"alpha", "beta"}


def test_one_seed_shows_the_mean_alone_and_a_known_case_its_half_width():
    text = render(board({"one": [0.5], "five": [0.1, 0.2, 0.3, 0.4, 0.5]}))
    rows = section(text)
    assert rows["one"][2] == "0.500" and rows["five"][2] == "0.300 ± 0.196"


def test_the_per_run_table_has_one_row_per_record_and_the_same_bytes_twice(tmp_path):
    recs = board({"alpha": TEN[:5], "beta": TEN[5:]}) + [record("gamma", 3, status="error")]
    results = tmp_path / "results" / "wall"
    results.mkdir(parents=True)
    for i, r in enumerate(recs):
        (results / f"r{i}.json").write_text(json.dumps(r))
    outs = []
    for k in (1, 2):
        csv, js = tmp_path / f"runs{k}.csv", tmp_path / f"runs{k}.json"
        assert cli.main(["leaderboard", "--results", str(tmp_path / "results"), "--out",
                         str(tmp_path / f"lb{k}.md"), "--csv", str(csv), "--json", str(js)]) == 0
        outs.append((csv.read_bytes(), js.read_bytes()))
    assert outs[0] == outs[1]
    lines = outs[0][0].decode().splitlines()
    assert len(lines) == 1 + len(recs)
    assert lines[0].startswith("dataset,track,method,method_name,params,reference,verified,"
                               "private_seed,seed,status,")
    assert lines[0].endswith(",fit_s,peak_memory_mb,code_sha256,content_sha256")
    rows = json.loads(outs[0][1])
    assert len(rows) == len(recs)
    assert [(r["method"], r["seed"], r["status"], r["ari"]) for r in rows][:2] == [
        ("alpha", 0, "ok", TEN[0]), ("alpha", 1, "ok", TEN[1])]
    assert rows[-1]["status"] == "error" and rows[-1]["ari"] is None
    frame = records_frame(recs)
    assert len(frame) == len(recs) and list(frame.columns) == lines[0].split(",")
    assert frame.loc[frame.method == "beta", "ari"].tolist() == TEN[5:]


def test_a_method_missing_a_table_is_listed_as_incomplete_and_not_in_the_summary():
    recs = board({"alpha": TEN[:5], "beta": TEN[5:]})
    for r in board({"alpha": TEN[:5]}):
        recs.append(seal({**{k: v for k, v in r.items() if k != "digest"}, "track": "unknown-k"}))
    text = render(recs)
    assert section(text)["beta"][0] == "1="                  # ranked where it was run
    assert set(section(text, SUMMARY)) == {"alpha"}
    assert section(text, INCOMPLETE)["beta"][1:] == [
        "1 of 2", "no record in 1 of 2 tables: wall unknown-k"]
