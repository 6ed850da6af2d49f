"""What solves what (smcbench.analysis, smcbench.plot.solves) on synthetic records.

Records are made from committed challenge records (their structure and dataset hashes) with the
method, seed and headline score changed and the record re-sealed; the evaluator is never run.
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from smcbench import analysis, cli
from smcbench.records import read_record, seal, write_record

from conftest import ROOT

BASE = {"wall-lowdata": ("spectral-58985d77", "known-k"),
        "wall-unknown-k": ("spectral-58985d77", "unknown-k"),
        "wall-sweep-0.1": ("spectral-58985d77", "known-k"),
        "wall-sweep-1": ("spectral-58985d77", "known-k")}


def record(dataset: str, name: str, seed: int, score: float, *, label: str | None = None,
           reference: bool = False, params: dict | None = None, private: bool = False) -> dict:
    """A sealed record of ``name`` on ``dataset`` (headline track) at ``seed`` with ARI
    ``score``, built on the committed spectral record of that seed."""
    stem, track = BASE[dataset]
    rec = copy.deepcopy(read_record(ROOT / "results" / dataset / f"{stem}__{track}__s{seed}.json"))
    rec["method"].update(name=name, label=label or name, params=params or {},
                         reference=reference, code="", code_sha256="0" * 64)
    rec["metrics"].update(ari=score, ami=score)
    if private:
        rec["dataset"]["private_seed"] = 12345 + seed
    return seal({k: v for k, v in rec.items() if k != "digest"})


def column(dataset: str, scores: dict[str, list[float]], **kw) -> list[dict]:
    """Records of one column: name -> per-seed scores (names starting with @ are references)."""
    return [record(dataset, n, s, v, reference=n.startswith("@"), **kw)
            for n, vals in scores.items() for s, v in enumerate(vals)]


def gap_of(gaps: list[analysis.ChallengeGap], dataset: str) -> analysis.ChallengeGap:
    return next(g for g in gaps if g.dataset == dataset)


def test_gap_closed_is_paired_per_seed_against_the_best_baseline_and_the_bound():
    b = [0.20, 0.30, 0.25, 0.10, 0.15]
    c = [0.90, 0.95, 0.92, 0.88, 0.93]
    m = [0.60, 0.40, 0.90, 0.10, 0.50]
    recs = column("wall-lowdata", {"spectral": b, "markov": [0.1] * 5, "modularity": [0.0] * 5,
                                   "@bound-single-reading": c, "@truth": [1.0] * 5,
                                   "good.py:Good": m})
    g = gap_of(analysis.what_solves_what(recs), "wall-lowdata")
    assert (g.baseline, g.ceiling, g.track) == ("spectral", "@bound-single-reading", "known-k")
    assert [r.method for r in g.rows] == ["good.py:Good"]
    want = (np.array(m) - b) / (np.array(c) - b)
    row = g.rows[0]
    assert row.per_seed == pytest.approx(dict(enumerate(want)))
    assert row.gap.mean == pytest.approx(want.mean())
    assert row.gap.half_width > 0
    assert row.margin.mean == pytest.approx(np.mean(np.array(m) - b))
    assert row.score.mean == pytest.approx(np.mean(m))


def test_the_best_baseline_is_chosen_by_mean_and_the_ceiling_falls_back_to_truth():
    recs = column("wall-lowdata", {"spectral": [0.1] * 3, "markov": [0.4, 0.3, 0.5],
                                   "@truth": [1.0] * 3, "x.py:X": [0.7] * 3})
    g = gap_of(analysis.what_solves_what(recs), "wall-lowdata")
    assert (g.baseline, g.ceiling) == ("markov", "@truth")
    assert g.rows[0].per_seed == pytest.approx({0: 0.5, 1: 4 / 7, 2: 0.4})


def test_a_submission_cannot_pass_for_a_baseline_or_the_ceiling_by_its_label():
    recs = column("wall-lowdata", {"spectral": [0.2] * 3, "@bound-single-reading": [0.9] * 3})
    recs += [record("wall-lowdata", "fake.py:Spectral", s, 0.95, label="spectral")
             for s in range(3)]
    recs += [record("wall-lowdata", "fake.py:Bound", s, 0.21, label="@bound-single-reading")
             for s in range(3)]
    recs += [record("wall-lowdata", "spectral", s, 0.99, params={"n_states": 50})
             for s in range(3)]
    g = gap_of(analysis.what_solves_what(recs), "wall-lowdata")
    assert g.baseline_score.mean == pytest.approx(0.2)
    assert g.ceiling_score.mean == pytest.approx(0.9)
    gaps = {r.method: r.gap.mean for r in g.rows}
    assert gaps == pytest.approx({"spectral": 0.75 / 0.7, "@bound-single-reading": 0.01 / 0.7,
                                  "spectral (n_states=50)": 0.79 / 0.7})


def test_a_method_that_fell_back_to_the_paper_pipeline_is_left_out():
    recs = column("wall-lowdata", {"spectral": [0.2] * 3, "@bound-single-reading": [0.9] * 3,
                                   "own.py:Own": [0.5] * 3})
    for s in range(3):
        fb = record("wall-lowdata", "fb.py:Fb", s, 0.2)
        fb["summary"] = {"model": "paper pipeline (fallback)"}
        recs.append(seal({k: v for k, v in fb.items() if k != "digest"}))
    g = gap_of(analysis.what_solves_what(recs), "wall-lowdata")
    assert [r.method for r in g.rows] == ["own.py:Own"]


def test_win_test_private_seeds_unpaired_seeds_and_no_room():
    recs = column("wall-unknown-k", {"modularity": [0.2] * 5,
                                     "@bound-single-reading": [0.9, 0.9, 0.9, 0.9, 0.2],
                                     "win.py:Win": [0.5, 0.45, 0.6, 0.5, 0.4],
                                     "near.py:Near": [0.28, 0.29, 0.3, 0.27, 0.3]})
    recs += column("wall-unknown-k", {"win.py:Win": [0.0] * 5}, private=True)
    recs += [record("wall-unknown-k", "few.py:Few", s, 0.9) for s in (1, 3)]
    g = gap_of(analysis.what_solves_what(recs), "wall-unknown-k")
    assert g.track == "unknown-k"
    rows = {r.method: r for r in g.rows}
    assert set(rows) == {"win.py:Win", "near.py:Near", "few.py:Few"}
    # seed 4 has no room between the baseline and the ceiling: no gap there, but a margin
    assert sorted(rows["win.py:Win"].per_seed) == [0, 1, 2, 3]
    assert rows["win.py:Win"].margin.n == 5
    assert rows["win.py:Win"].score.mean == pytest.approx(0.49)   # the private runs left out
    assert rows["win.py:Win"].p_win == pytest.approx(1 / 32)
    assert rows["near.py:Near"].p_win == 1.0
    assert sorted(rows["few.py:Few"].per_seed) == [1, 3]


def test_markdown_escapes_labels_and_lists_every_challenge_with_records():
    recs = column("wall-lowdata", {"spectral": [0.2] * 3, "@truth": [1.0] * 3})
    recs += [record("wall-lowdata", "evil.py:E", s, 0.6, label="e|vil](x) <b>") for s in range(3)]
    recs += column("wall-unknown-k", {"spectral": [0.1] * 3, "@truth": [1.0] * 3})
    lines = analysis.what_solves_markdown(analysis.what_solves_what(recs))
    assert lines[0] == analysis.WHAT_SOLVES_TITLE
    text = "\n".join(lines)
    assert "### wall-lowdata — known-k (ARI)" in text
    assert "### wall-unknown-k — unknown-k (ARI)" in text
    assert "No method beyond the paper's has records here." in text
    row = next(line for line in lines if "vil" in line)
    assert row.startswith("| e\\|vil\\](x) \\<b\\> | ") and row.count(" | ") == 5
    assert "| 0.50 |" in row or "| 0.50 ± 0.00 |" in row
    assert analysis.what_solves_markdown([]) == []


def test_cli_writes_the_section_and_fills_the_readme_markers(tmp_path, capsys):
    results = tmp_path / "results"
    for r in column("wall-lowdata", {"spectral": [0.2] * 3, "@bound-single-reading": [0.9] * 3,
                                     "x.py:X": [0.55] * 3}):
        write_record(results, r)
    readme = tmp_path / "README.md"
    readme.write_text("# t\n<!-- leaderboard:start -->\n<!-- leaderboard:end -->\n"
                      f"{analysis.WHAT_SOLVES_START}\nold\n{analysis.WHAT_SOLVES_END}\ntail\n")
    out = tmp_path / "ws.md"
    assert cli.main(["leaderboard", "--results", str(results), "--out", str(tmp_path / "lb.md"),
                     "--readme", str(readme), "--what-solves", str(out)]) == 0
    section = out.read_text()
    assert section.startswith(analysis.WHAT_SOLVES_TITLE) and "| x.py:X |" in section
    page = readme.read_text()
    assert "old" not in page and section in page and page.endswith("tail\n")
    assert str(out) in capsys.readouterr().out
    # a README without the markers keeps its text; the leaderboard block is still filled
    plain = tmp_path / "PLAIN.md"
    plain.write_text("<!-- leaderboard:start -->\n<!-- leaderboard:end -->\n")
    assert cli.main(["leaderboard", "--results", str(results), "--out", str(tmp_path / "lb.md"),
                     "--readme", str(plain)]) == 0
    assert analysis.WHAT_SOLVES_TITLE not in plain.read_text()


def test_plot_what_solves(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from smcbench import plot
    recs = column("wall-lowdata", {"spectral": [0.2] * 3, "@truth": [1.0] * 3,
                                   "a.py:A": [0.5, 0.6, 0.7], "b.py:B": [-0.5, 0.1, 0.0]})
    recs += column("wall-unknown-k", {"modularity": [0.2] * 3, "@truth": [1.0] * 3})
    gaps = analysis.what_solves_what(recs)
    a = plot.what_solves(gaps, tmp_path / "a" / "what-solves.png")
    b = plot.what_solves(gaps, tmp_path / "b" / "what-solves.png")
    data = a.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data == b.read_bytes()
    with pytest.raises(ValueError, match="no challenge column"):
        plot.what_solves([], tmp_path / "none.png")
    results = tmp_path / "results"
    for r in recs:
        write_record(results, r)
    assert cli.main(["plot", "--what-solves", "--results", str(results),
                     "--out", str(tmp_path / "docs")]) == 0
    assert (tmp_path / "docs" / "what-solves.png").is_file()
    (tmp_path / "empty").mkdir()
    assert cli.main(["plot", "--what-solves", "--results", str(tmp_path / "empty"),
                     "--out", str(tmp_path / "docs2")]) == 1
    assert "no records of a challenge column" in capsys.readouterr().err


def _fallback(rec: dict) -> dict:
    rec = copy.deepcopy(rec)
    rec["summary"] = {"model": "paper pipeline (fallback)"}
    return seal({k: v for k, v in rec.items() if k != "digest"})


def _renamed(rec: dict, dataset: str) -> dict:
    rec = copy.deepcopy(rec)
    rec["dataset"]["name"] = dataset
    return seal({k: v for k, v in rec.items() if k != "digest"})


def sweep_records() -> list[dict]:
    """Two sweep columns (R = 1 listed first, so order must come from R) and 5 seeds each: a
    winner on 0.1, a method with one column only, a fallback, private seeds, a user's own
    sweep-like dataset and an unknown-k record that must all stay out."""
    recs = column("wall-sweep-1", {"spectral": [0.0] * 5, "modularity": [0.01] * 5,
                                   "@bound-single-reading": [0.9] * 5, "win.py:Win": [0.05] * 5})
    recs += column("wall-sweep-0.1", {"spectral": [0.2] * 5, "markov": [0.25] * 5,
                                      "@bound-single-reading": [0.95] * 5,
                                      "win.py:Win": [0.9, 0.8, 0.85, 0.95, 0.6],
                                      "one.py:One": [0.3] * 5})
    recs += column("wall-sweep-0.1", {"win.py:Win": [0.0] * 5}, private=True)
    recs += [_fallback(r) for r in column("wall-sweep-0.1", {"fb.py:Fb": [0.99] * 5})]
    recs += [_renamed(r, "wall-sweep-5") for r in column("wall-sweep-1", {"win.py:Win": [0.9] * 5})]
    for r in column("wall-sweep-1", {"other.py:Other": [0.9] * 5}):
        r = copy.deepcopy(r)
        r["track"] = "unknown-k"
        recs.append(seal({k: v for k, v in r.items() if k != "digest"}))
    return recs


def test_the_sweep_is_measured_per_ratio_like_a_challenge_column():
    gaps = analysis.sweep_gaps(sweep_records())
    assert [g.dataset for g in gaps] == ["wall-sweep-0.1", "wall-sweep-1"]   # by R, not name
    assert {g.track for g in gaps} == {"known-k"}
    low, high = gaps
    assert (low.baseline, low.ceiling) == ("markov", "@bound-single-reading")
    assert high.baseline == "modularity"
    rows = {r.method: r for r in low.rows}
    assert set(rows) == {"win.py:Win", "one.py:One"}              # no fallback, no private run
    want = (np.array([0.9, 0.8, 0.85, 0.95, 0.6]) - 0.25) / (0.95 - 0.25)
    assert rows["win.py:Win"].gap.mean == pytest.approx(want.mean())
    assert rows["win.py:Win"].p_win == pytest.approx(1 / 32)
    assert [r.method for r in high.rows] == ["win.py:Win"]        # "other" ran unknown-k only
    assert analysis.sweep_gaps([]) == []


def test_the_sweep_table_marks_wins_and_missing_runs():
    recs = sweep_records()
    recs += [record("wall-sweep-0.1", "e.py:E", s, 0.3, label="e|v <b>") for s in range(5)]
    lines = analysis.sweep_markdown(analysis.sweep_gaps(recs))
    assert lines[0].startswith("### The difficulty sweep — known-k (ARI)")
    head = next(line for line in lines if line.startswith("| method |"))
    assert head == "| method | 0.1 | 1 |"
    rows = {line.split(" | ")[0][2:]: line for line in lines if line.startswith("| ")}
    assert rows["*best paper baseline*"] == "| *best paper baseline* | markov 0.250 | modularity 0.010 |"
    assert rows["*ceiling*"].count("@bound-single-reading") == 2
    win = rows["win.py:Win"].split(" | ")
    assert win[1].endswith(analysis.WIN_MARK) and "▲" not in win[2]   # a win at 0.1 only
    assert rows["one.py:One"].endswith(" | – |")                    # no run at R = 1
    assert "▲" not in rows["one.py:One"] and "◆" not in "\n".join(lines)
    assert "e\\|v \\<b\\>" in rows                                 # escaped
    assert list(rows).index("win.py:Win") < list(rows).index("one.py:One")   # by mean gap
    assert "fb.py:Fb" not in rows and "other.py:Other" not in rows
    assert analysis.sweep_markdown([]) == []
    # the section: the headline's challenge tables, then the sweep's
    full = analysis.what_solves_markdown(analysis.what_solves_what(recs), analysis.sweep_gaps(recs))
    assert full[0] == analysis.WHAT_SOLVES_TITLE and full[-1] == lines[-1]
    assert analysis.what_solves_markdown([], analysis.sweep_gaps(recs))[0] == \
        analysis.WHAT_SOLVES_TITLE


def test_the_sweep_figure_shows_public_runs_of_the_method_itself(tmp_path):
    results = tmp_path / "results"
    for r in sweep_records():
        write_record(results, r)
    table = analysis.sweep_table(results)
    assert table["win.py:Win"] == {0.1: pytest.approx([0.9, 0.8, 0.85, 0.95, 0.6]),
                                   1.0: pytest.approx([0.05] * 5)}   # no private seed
    assert "fb.py:Fb" not in table and "other.py:Other" not in table
    assert table["@bound-single-reading"][0.1] == pytest.approx([0.95] * 5)


def test_plot_what_solves_with_the_sweep(tmp_path):
    pytest.importorskip("matplotlib")
    from smcbench import plot
    recs = sweep_records() + column("wall-lowdata", {"spectral": [0.2] * 3, "@truth": [1.0] * 3,
                                                     "a.py:A": [0.5, 0.6, 0.7]})
    gaps, sweep = analysis.what_solves_what(recs), analysis.sweep_gaps(recs)
    a = plot.what_solves(gaps, tmp_path / "a.png", sweep)
    b = plot.what_solves(gaps, tmp_path / "b.png", sweep)
    plain = plot.what_solves(gaps, tmp_path / "plain.png")
    assert a.read_bytes() == b.read_bytes() != plain.read_bytes()
    results = tmp_path / "results"
    for r in recs:                       # the leaderboard refuses a dataset it does not know
        if r["dataset"]["name"] != "wall-sweep-5":
            write_record(results, r)
    assert cli.main(["plot", "--what-solves", "--results", str(results),
                     "--out", str(tmp_path / "docs")]) == 0
    assert (tmp_path / "docs" / "what-solves.png").read_bytes() == a.read_bytes()
