"""Dataset cards: one per standard dataset, rendered from the spec and the records, current
with the committed records, the same bytes for the same records."""
from __future__ import annotations

from smcbench.records import load
from smcbench.site import dataset_card, write_cards
from smcbench.spec import resolve, standard_names

from conftest import ROOT, run_main


def test_committed_cards_are_current():
    recs = load(ROOT / "results")
    for name in standard_names():
        path = ROOT / "datasets" / f"{name}.md"
        assert path.exists(), f"{path} missing: run smcbench cards"
        assert path.read_text() == dataset_card(name, recs), f"{path} is stale: run smcbench cards"


def test_a_card_says_what_the_dataset_is_and_ignores_other_records():
    recs = load(ROOT / "results" / "wall")
    card = dataset_card("wall", recs)
    spec = resolve("wall")
    assert card.startswith(f"# wall (v{spec.version})") and spec.description in card
    assert all(h in card for h in spec.content_sha256.values())
    assert "| spectral |" in card and "headline metric `ari`" in card
    assert dataset_card("wall", recs) == card                       # deterministic
    assert "| spectral |" not in dataset_card("objects", recs)      # only its own records
    private = [r for r in recs if r.method.label == "spectral"][:1]
    raw = private[0].to_dict()
    raw["dataset"] = dict(raw["dataset"], private_seed=7)
    assert "| spectral |" not in dataset_card("wall", [raw])        # public runs only


def test_cards_command_writes_one_card_per_standard_dataset(tmp_path, capsys):
    code, out, _ = run_main(capsys, "cards", "--results", str(ROOT / "results" / "wall"),
                            "--out", str(tmp_path))
    assert code == 0
    assert sorted(p.stem for p in tmp_path.glob("*.md")) == standard_names()
    assert len(out.splitlines()) == len(standard_names())
    assert "| method |" not in write_cards([], tmp_path)[0].read_text()   # no records: no table


# -- the static site ---------------------------------------------------------------------------
import html.parser
import json
import re

import pytest

from smcbench.certification import mark
from smcbench.leaderboard import board, headline, load_records, section_table, summary_tables
from smcbench.records import seal
from smcbench.site import GENERATOR, build_site, method_page, site_files


def _records(*names):
    return [rec for _, rec in load_records(ROOT / "results") if not names
            or rec["dataset"]["name"] in names]


@pytest.fixture(scope="module")
def committed():
    """The committed records (every dataset) and the site rendered from them."""
    recs = _records()
    return recs, site_files(recs, ROOT / "docs")


class _Tags(html.parser.HTMLParser):
    """Every start tag with its attributes, the text of each table cell, the scripts."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tags, self.cells, self.table, self.text = [], [], None, None
        self.rows = {}

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        d = dict(attrs)
        if tag == "table":
            self.table = d.get("id")
            self.rows.setdefault(self.table, [])
        elif tag == "tr" and self.table is not None:
            self.rows[self.table].append([])
        elif tag in ("td", "th") and self.table is not None:
            self.text = []

    def handle_data(self, data):
        if self.text is not None:
            self.text.append(data)

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self.text is not None and self.rows.get(self.table):
            self.rows[self.table][-1].append(" ".join("".join(self.text).split()))
            self.text = None
        elif tag == "table":
            self.table = None


def _parse(data: bytes) -> _Tags:
    p = _Tags()
    p.feed(data.decode())
    return p


def test_the_site_headline_prints_the_leaderboards_cells_and_certification(committed):
    recs, files = committed
    verified, sections, certs = board(recs)
    md = [[c.strip() for c in line.strip("|").split(" | ")]
          for line in headline(recs, verified, sections, certs)[2:]]
    rows = _parse(files["index.html"]).rows["headline-table"]
    assert len(rows) == len(md) + 1                         # + the header row
    for got, want in zip(rows[1:], md):
        assert got[1:] == want[1:]                          # every interval, ◆, †, the marks
        # the site spells the verified mark out ("✓ verified"), the markdown prints "✓"
        assert want[0].strip("*").replace("\\", "") == got[0].replace("✓ verified", "✓")
    assert rows[-1][0] == "certification" and mark(certs["objects"]) in rows[-1]


def test_every_table_of_the_site_prints_the_leaderboards_ranks_p_values_and_intervals(committed):
    recs, files = committed
    verified, sections, _ = board(recs)
    tables = _parse(files["index.html"]).rows
    assert len(sections) > 40
    for i, sec in enumerate(sections, 1):
        md = [[c.strip() for c in line.strip("|").split(" | ")]
              for line in section_table(sec.name, sec.track, [], verified, sec)[0][2:]]
        got = tables[f"table-{i}"][1:]
        assert len(got) == len(md), sec.heading
        for g, w in zip(got, md):
            assert g[:1] + g[2:] == w[:1] + w[2:], sec.heading     # all but the method's cell
    ranks = {row[0] for k, t in tables.items() if k and k.startswith("table-") for row in t[1:]}
    assert {"1=", "ref"} <= ranks                                  # shared ranks, references


@pytest.fixture(scope="module")
def one_table_short():
    """The committed wall and objects records without the CSCG's on wall unknown-k: the CSCG is
    an incomplete entry (the committed records have none)."""
    recs = [r for r in _records("wall", "objects")
            if not (r["dataset"]["name"] == "wall" and r["track"] == "unknown-k"
                    and r["method"]["label"] == "CSCG")]
    return recs, site_files(recs)


@pytest.mark.parametrize("which", ["committed", "one_table_short"])
def test_the_site_summary_prints_the_leaderboards_mean_ranks_and_incomplete_entries(which,
                                                                                   request):
    recs, files = request.getfixturevalue(which)
    _, sections, _ = board(recs)
    summary, incomplete, _ = summary_tables(sections)
    tables = _parse(files["index.html"]).rows
    got = tables["summary-table"][1:]
    want = [[c.strip() for c in line.strip("|").split(" | ")] for line in summary[2:]]
    assert want and len(got) == len(want)
    for g, w in zip(got, want):
        assert g[1:] == w[1:]                                      # same order, ranks, counts
        assert re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", w[0]) == g[0]  # the method, its marks
    if which == "one_table_short":
        assert incomplete and all("CSCG" in line for line in incomplete[2:])
    if not incomplete:                         # every entry is ranked in every table
        assert "incomplete-table" not in tables
        return
    got = tables["incomplete-table"][1:]
    assert len(got) == len(incomplete) - 2
    assert [g[1] for g in got] == [line.strip("|").split(" | ")[1] for line in incomplete[2:]]


def test_every_headline_cell_links_to_its_per_seed_values(committed):
    _, files = committed
    index = _parse(files["index.html"])
    links = [a["href"] for t, a in index.tags if t == "a" and "#seeds-" in a.get("href", "")]
    assert len(links) > 100
    for href in links:
        page, anchor = href.split("#")
        ids = {a.get("id") for t, a in _parse(files[page]).tags if t == "tr"}
        assert anchor in ids, href


def test_the_site_is_deterministic_whatever_the_order_of_the_records(committed):
    recs, files = committed
    assert site_files(list(reversed(recs)), ROOT / "docs") == files
    assert {"index.html", "static/site.js", "static/site.css", "datasets/wall.html",
            "figures/wall-manifold.png", method_page("spectral")} <= set(files)
    for path, data in files.items():
        if path.endswith(".html"):
            text = data.decode()
            assert str(ROOT) not in text and "/tmp/" not in text, path   # no machine paths


def test_a_dataset_page_shows_its_card_certification_figures_and_seeds(committed):
    recs, files = committed
    page = files["datasets/objects.html"].decode()
    spec = resolve("objects")
    assert all(h in page for h in spec.content_sha256.values())
    assert html.escape(mark(board(recs)[2]["objects"])) in page and 'class="shortcut"' in page
    assert "figures/objects-scene.png" in page and "balanced recovery per seed" in page
    assert spec.description in page and f"v{spec.version}" in page


HOSTILE = ['<script>alert("x")</script>', '"><img src=x onerror=alert(1)>',
           "javascript:alert(1)", "</td></tr></table><iframe src=//evil>", "\u202eevil\u202c"]


def _hostile_records():
    recs = _records("wall")
    out = []
    for i, text in enumerate(HOSTILE):
        for rec in (r for r in recs if r["method"]["name"] == "spectral"
                    and r["track"] == "known-k"):
            r = json.loads(json.dumps(rec))
            r["method"].update(name=f"{text}{i}", label=text, code=text,
                               params={text: text})
            r["versions"]["smcbench"] = text
            if rec["seed"] == 0:
                r.update(status="error", metrics={},
                         error={"stage": "fit", "message": text, "log_tail": text,
                                "traceback": text})
            out.append(seal(r))
    return recs + out


def test_a_hostile_record_cannot_inject_html_or_script_into_any_page(tmp_path):
    files = site_files(_hostile_records())
    allowed = {"html", "head", "meta", "title", "link", "script", "body", "header", "nav",
               "details", "summary", "ul", "li", "a", "main", "h1", "h2", "h3", "p", "span",
               "code", "form", "label", "select", "option", "input", "section", "div", "table",
               "caption", "thead", "tbody", "tfoot", "tr", "th", "td", "button", "dl", "dt",
               "dd", "br", "figure", "img", "figcaption", "footer"}
    seen_hostile = 0
    for path, data in files.items():
        if not path.endswith(".html"):
            continue
        text = data.decode()
        seen_hostile += text.count("&lt;script&gt;")
        assert "\u202e" not in text, path                          # no bidi override survives
        tags = _parse(data).tags
        assert {t for t, _ in tags} <= allowed, path
        scripts = [a for t, a in tags if t == "script"]
        assert len(scripts) == 1 and scripts[0]["src"].endswith("static/site.js"), path
        for tag, attrs in tags:
            assert not any(k.startswith("on") for k in attrs), (path, tag, attrs)
            for key in ("href", "src"):
                v = attrs.get(key)
                assert v is None or (":" not in v and not v.startswith("/")), (path, v)
            if tag == "img":
                assert attrs["src"].startswith("../figures/"), path
    assert seen_hostile > 0                                        # shown, as text
    page = files[method_page(f"{HOSTILE[0]}0")].decode()
    assert "fit: &lt;script&gt;alert(&#34;x&#34;)&lt;/script&gt;" in page   # the error, as text


def test_build_site_replaces_only_an_earlier_site(tmp_path):
    recs = _records("wall")
    out = tmp_path / "site"
    written = build_site(recs, out)
    assert (out / "index.html").read_bytes() == site_files(recs)["index.html"]
    assert f'<meta name="generator" content="{GENERATOR}">' in (out / "index.html").read_text()
    (out / "stale.html").write_text("old")
    build_site(recs, out)                                          # an earlier site: replaced
    assert not (out / "stale.html").exists() and len(written) == len(list(
        p for p in out.rglob("*") if p.is_file()))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["site"]  # no temporary left behind
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep")
    with pytest.raises(ValueError, match="not empty and holds no site written by"):
        build_site(recs, other)
    assert (other / "notes.txt").read_text() == "keep"


def test_site_command_writes_the_entry_page_and_names_a_bad_folder(tmp_path, capsys):
    out = tmp_path / "s"
    code, stdout, _ = run_main(capsys, "site", "--results", str(ROOT / "results" / "wall"),
                               "--figures", str(ROOT / "docs"), "--out", str(out))
    assert code == 0 and stdout.strip() == str(out / "index.html")
    assert (out / "figures" / "wall-manifold.png").read_bytes() == (
        ROOT / "docs" / "wall-manifold.png").read_bytes()
    code, _, err = run_main(capsys, "site", "--figures", str(tmp_path / "nope"), "--out",
                            str(out))
    assert code == 1 and err.strip() == (f"smcbench: error: {tmp_path / 'nope'}: no such "
                                         f"figures folder (--figures)")
    code, _, err = run_main(capsys, "site", "--results", str(tmp_path / "nope"), "--out",
                            str(out))
    assert code == 1 and "no such results folder" in err


def test_the_index_shows_what_solves_what_as_the_readme_does(committed):
    """The index's "What solves what" prints the README section's cells: each challenge
    column's table and the difficulty sweep's, and the figure when docs/ holds it."""
    from smcbench.analysis import (gap_table, sweep_gaps, sweep_markdown, what_solves_what)
    recs, files = committed
    tables = _parse(files["index.html"]).rows
    gaps = what_solves_what(recs)
    assert gaps
    for g in gaps:
        got = tables[f"solves-{g.dataset}"][1:]
        assert got == [[" ".join(c.split()) for c in row] for row in gap_table(g)], g.dataset
    sweep = sweep_gaps(recs)
    assert len(sweep) == 8
    md = [[c.strip().strip("*").replace("\\", "") for c in line.strip("|").split(" | ")]
          for line in sweep_markdown(sweep)[6:]]
    assert tables["sweep-solves-table"][1:] == md
    assert "figures/what-solves.png" in files
    assert 'src="figures/what-solves.png"' in files["index.html"].decode()
    assert "what-solves.png" not in site_files(recs)["index.html"].decode()   # no figures


def test_a_row_that_fell_back_carries_the_mark_on_every_page(committed):
    """‡ (the method ran the paper's pipeline there) on the site as in leaderboard.md."""
    recs, files = committed
    verified, sections, _ = board(recs)
    tables = _parse(files["index.html"]).rows
    marked = 0
    for i, sec in enumerate(sections, 1):
        md = [line.strip("|").split(" | ")[1] for line in
              section_table(sec.name, sec.track, [], verified, sec)[0][2:]]
        got = [row[1] for row in tables[f"table-{i}"][1:]]
        assert [("‡" in m) for m in md] == [("‡" in g) for g in got], sec.heading
        marked += sum("‡" in g for g in got)
    assert marked > 10
    objects = _parse(files["datasets/objects.html"]).rows
    assert any("StickyHMM" in row[1] and "‡" in row[1] for t in objects.values() for row in t
               if len(row) > 1)
