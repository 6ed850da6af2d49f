"""The benchmark's published pages, rendered from the spec files and the result records.

:func:`dataset_card` writes one dataset's card in markdown: what the dataset is (world,
description, every parameter), its sizes and known number of contingencies, what its hidden
truth is and how it is scored, the content hash of each seed's instance, and, from the records,
every method's headline score per seed with its mean and 95 % interval.  :func:`write_cards`
writes the cards of every standard dataset into one folder (``smcbench cards``).

:func:`build_site` writes the static site (``smcbench site``): a leaderboard page (the headline
table, sortable, with the leaderboard's intervals, marks and shared ranks; the certification;
every table of a dataset and track), a page per dataset (its card, certification, figures and
per-seed values) and a page per method (its rows, hyper-parameters, code hashes, fit time and
memory, every record).  Every number comes from :mod:`smcbench.leaderboard` and
:mod:`smcbench.certification`, computed as for ``leaderboard.md``; the HTML is Jinja2's with
autoescaping, so a record's text (a method's name, an error) is always inert text.  The folder
opens from disk: relative links, no server, no network; the only script (sorting and filters)
ships with the package.  The same records and figures give the same bytes.
"""
from __future__ import annotations

import hashlib
import re
import shutil
import tempfile
import unicodedata
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import jinja2
from markupsafe import Markup, escape

from .certification import (BITS_MARGIN, CERTIFICATION_TEXT, HEADLINE_MARGIN, SHORTCUT_PREFIX,
                            Certificate)
from .describe import known_k
from .files import atomic_write
from .evaluation.references import REFERENCES
from .leaderboard import (BASELINE_ORDER, BEST_MARK, DIGITS, FALLBACK_MARK, HEADLINE,
                          HEADLINE_TRACK, PREDICTION_ONLY, STATS_TEXT, SUMMARY_PARTS, SUMMARY_TEXT,
                          UNSIGNED_PRIVATE_MARK, VERIFIED_MARK, LeaderboardError, Row, Section,
                          board, headline_grid, md_cell, section_cells, section_head,
                          summary_entries)
from .records import Record, slug
from .spec import DatasetSpec, resolve, standard_names
from .statistics import t_interval
from .worlds import WORLDS

#: the order of a card's method rows: the baselines, then the references (as the leaderboard)
_ORDER = (*BASELINE_ORDER, *REFERENCES)
#: the package's templates, stylesheet and script (package data, not Python: never hashed)
ASSETS = Path(__file__).resolve().parent / "site_assets"
#: the figures of ``docs/`` and the datasets they show (the challenge figures: plot.challenges)
FIGURES: Mapping[str, tuple[str, ...]] = {
    "wall-transition-matrix.png": ("wall", "wall-paper"),
    "wall-manifold.png": ("wall", "wall-paper"),
    "objects-transition-matrix.png": ("objects",),
    "objects-scene.png": ("objects",),
    "retina-slices.png": ("retina-paper", "retina-noise-paper"),
    "difficulty-sweep.png": tuple(f"wall-sweep-{r}" for r in
                                  ("0.001", "0.01", "0.1", "0.3", "0.45", "0.6", "0.75", "1")),
    "challenge-wall-lowdata.png": ("wall-lowdata", "wall"),
    "challenge-wall-unknown-k.png": ("wall-unknown-k",),
    "challenge-objects-local.png": ("objects", "objects-local"),
    "challenge-objects-noisy.png": ("objects-noisy",),
    "challenge-retina-naive.png": ("retina-paper", "retina-naive-paper", "retina-noise-paper",
                                   "retina-naive-noise-paper"),
}
TRACKS = ("known-k", "unknown-k")
#: the file a folder must hold to be replaced by a new site (so no other folder is ever deleted)
GENERATOR = "smcbench site"


# -- the dataset's facts, shared by the markdown card and the site -----------------------------
@dataclass(frozen=True)
class DatasetFacts:
    """What a dataset is, from its spec and world: the card's list."""

    spec: DatasetSpec
    world: str
    known_k: str
    train: int
    test: int
    size_unit: str
    truth_label: str
    headline: str
    headline_title: str
    in_headline: bool

    @property
    def truth(self) -> str:
        return (f"per-step label `{self.truth_label}`" if self.truth_label else
                "no per-step label (the contingencies are scored as a map)")

    @property
    def evaluation(self) -> str:
        e = self.spec.evaluation
        return (f"smoothing `{e['alpha']}`, time limit {e['time_limit_s']} s, memory limit "
                f"{e['memory_limit_mb']} MiB, seeds {', '.join(str(s) for s in e['seeds'])}")

    @property
    def instances(self) -> list[tuple[str, str]]:
        """(seed, content SHA-256) of each pinned instance, by seed."""
        return sorted(self.spec.content_sha256.items(), key=lambda kv: int(kv[0]))


def dataset_facts(name: str) -> DatasetFacts:
    """The facts of standard dataset ``name``."""
    spec = resolve(name)
    cls = WORLDS[spec.world]
    world = spec.make_world()
    return DatasetFacts(spec, spec.world, known_k(spec, world), world.split_size("train"),
                        world.split_size("test"), cls.size_unit, cls.truth_label, cls.headline,
                        cls.headline_title, name in HEADLINE)


def _cell(v: float | None, digits: int = 3) -> str:
    return "–" if v is None else f"{v:.{digits}f}"


def _interval(values: list[float]) -> str:
    iv = t_interval(values)
    if iv is None:
        return "–"
    return _cell(iv.mean) + ("" if iv.half_width is None else f" ± {iv.half_width:.3f}")


def dataset_card(name: str, records: Iterable[Record | dict] = ()) -> str:
    """The markdown card of standard dataset ``name`` (records of other datasets are ignored;
    only public, standard-instance records count)."""
    f = dataset_facts(name)
    spec = f.spec
    lines = [f"# {name} (v{spec.version})", "",
             "Generated by `smcbench cards` from the spec file and the result records; do not "
             "edit by hand.", "", md_cell(spec.description), "",
             f"- world: `{f.world}`; known number of contingencies (known-k track): {f.known_k}",
             f"- sizes: {f.train} train / {f.test} test {f.size_unit}",
             f"- hidden truth scored: {f.truth}; headline metric `{f.headline}` "
             f"({f.headline_title})",
             f"- evaluation: {f.evaluation}",
             f"- in the leaderboard's headline table: {'yes' if f.in_headline else 'no'}", "",
             "## Parameters", "", "| parameter | value |", "|---|---|"]
    lines += [f"| `{k}` | {md_cell(v)} |" for k, v in sorted(spec.params.items())]
    if spec.per_seed:
        lines += [f"| `{k}` (per seed) | one of {md_cell(v)} |" for k, v in sorted(spec.per_seed.items())]
    lines += ["", "## Instances (content SHA-256 per seed)", "", "| seed | content |", "|---|---|"]
    lines += [f"| {s} | `{h}` |" for s, h in f.instances]
    rows: dict[tuple[str, str], dict[int, float]] = defaultdict(dict)
    for rec in records:
        r = Record.from_dict(rec)
        if r.dataset.name != name or r.dataset.private or r.dataset.overrides or not r.ok:
            continue
        value = r.metric(f.headline)
        if isinstance(value, (int, float)):
            rows[(r.track, r.method.label)][r.seed] = float(value)
    seeds = sorted({s for v in rows.values() for s in v})
    for track in TRACKS:
        labels = sorted((lab for t, lab in rows if t == track),
                        key=lambda lab: (_ORDER.index(lab) if lab in _ORDER else -1, lab))
        if not labels:
            continue
        lines += ["", f"## {f.headline_title} per seed, {track} track", "",
                  "| method | " + " | ".join(f"seed {s}" for s in seeds) + " | mean ± 95 % t |",
                  "|" + "---|" * (len(seeds) + 2)]
        for lab in labels:
            vals = rows[(track, lab)]
            lines.append(f"| {md_cell(lab)} | " + " | ".join(_cell(vals.get(s)) for s in seeds)
                         + f" | {_interval(list(vals.values()))} |")
    return "\n".join(lines) + "\n"


def write_cards(records: Iterable[Record | dict], out: Path) -> list[Path]:
    """Write ``NAME.md`` for every standard dataset into ``out``; return the paths."""
    recs = [Record.from_dict(r) for r in records]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in standard_names():
        path = out / f"{name}.md"
        atomic_write(path, dataset_card(name, recs))
        paths.append(path)
    return paths


# -- the static site: what each page shows -----------------------------------------------------
def _tag(*parts: Any) -> str:
    """A short, stable identifier of anything (an HTML id or file name never holds its text)."""
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:12]


def method_page(name: str) -> str:
    """The file of method ``name``'s page, relative to the site's root."""
    return f"methods/{slug(name)[:40]}-{_tag('method', name)[:8]}.html"


def row_anchor(track: str, row: Row) -> str:
    """The id of a row's per-seed values on its dataset page."""
    return f"seeds-{track}-{_tag(row.key)}"


def _params(row: Row) -> str:
    return ", ".join(f"{k}={v}" for k, v in sorted(row.params.items()))


@dataclass(frozen=True)
class MethodCell:
    """A row's method as the site shows it: label, hyper-parameters, what its records are."""

    label: str
    params: str
    reference: bool
    mark: str
    href: str

    @classmethod
    def of(cls, row: Row, root: str, params: str | None = None,
           private_mark: bool | None = None, fallback_mark: bool = True) -> "MethodCell":
        """The cell of ``row``; ``fallback_mark=False`` where the ‡ goes on the value cells
        instead (the headline: one row over many datasets)."""
        mark = VERIFIED_MARK if row.verified else (
            UNSIGNED_PRIVATE_MARK if (row.private if private_mark is None else private_mark)
            else "")
        # ‡: the row ran the paper's pipeline, not its method's own model (as leaderboard.md)
        mark += FALLBACK_MARK if fallback_mark and row.fallback else ""
        return cls(row.label, _params(row) if params is None else params, row.reference,
                   mark.strip(), root + method_page(row.name))

    @property
    def sort_key(self) -> str:
        """What the method column sorts by: the label, then its hyper-parameters and mark, so
        that a verified row and its public one keep one order (the public one first)."""
        return " ".join(p for p in (self.label, self.params, self.mark) if p)


@dataclass(frozen=True)
class Cell:
    """A table cell: its text, the value it sorts by (empty: by text) and an optional link."""

    text: str
    sort: str = ""
    href: str = ""
    best: bool = False


def _num(v: Any) -> str:
    """A sort key in a data attribute: a number as repr, anything else empty."""
    return repr(float(v)) if isinstance(v, (int, float)) and not isinstance(v, bool) else ""


def _lead(text: str) -> str:
    """The leading number of a cell's text (``0.230 ± 0.055 ◆`` -> 0.23) as a sort key."""
    m = re.match(r"[+-]?[0-9]+(\.[0-9]+)?", text)
    return repr(float(m.group(0))) if m else ""


@dataclass(frozen=True)
class Table:
    """One table of a page: its title, columns, rows (method cell, cells, classes), track."""

    title: str
    track: str
    head: list[str]
    rows: list[dict[str, Any]]
    href: str = ""
    foot: list[str] | None = None
    tracks: tuple[str, ...] = ()
    metrics: tuple[str, ...] = ()


#: a section's rows and plain cells (:func:`section_cells`), computed once per site
Cells = Mapping[tuple[str, str], list[tuple[Row, list[str]]]]


def _section_table(sec: Section, cells_of: Cells, root: str, link_dataset: bool) -> Table:
    rows = []
    for row, cells in cells_of[(sec.name, sec.track)]:
        rows.append({"method": MethodCell.of(row, root), "reference": row.reference,
                     "shortcut": row.name.startswith(SHORTCUT_PREFIX),
                     "id": "" if link_dataset else f"row-{sec.track}-{_tag(row.key)}",
                     "cells": [Cell(c, _lead(c), best=(i == 2 and sec.best_group(row)))
                               for i, c in enumerate(cells) if i != 1]})
    head = section_head(sec.world)
    return Table(f"{sec.name} — {sec.track}", sec.track, head, rows,
                 href=f"{root}datasets/{sec.name}.html" if link_dataset else "")


def _headline_table(records: list[Record], verified, sections: list[Section],
                    certs: dict[str, Certificate]) -> Table:
    grid = headline_grid(records, verified, sections, certs)
    head = ["method"] + list(grid.names)
    metrics = [WORLDS[resolve(n).world].headline_title for n in grid.names]
    tracks = [HEADLINE_TRACK.get(n, "known-k") for n in grid.names]
    rows = []
    for e in grid.entries:
        cells = []
        for n, t, c in zip(grid.names, tracks, e.cells):
            if c is None:
                cells.append(Cell("–"))
                continue
            cells.append(Cell(c.text + c.mark, _num(c.interval.mean) if c.interval else "",
                              f"datasets/{n}.html#{row_anchor(t, c.row)}",
                              best=c.mark.startswith(BEST_MARK)))
        rows.append({"method": MethodCell.of(e.row, "", e.params, e.unsigned_private, False),
                     "reference": e.row.reference, "shortcut": False, "id": "",
                     "cells": cells})
    return Table("Headline", "", head, rows, foot=list(grid.certification) or None,
                 tracks=tuple(tracks), metrics=tuple(metrics))


def _per_seed_table(sec: Section, cells: Cells, root: str) -> Table:
    rows_ = sec.methods + sec.unranked + sec.refs
    seeds = sorted({r.seed for row in rows_ for r in row.recs})
    cells_of = dict(cells[(sec.name, sec.track)])
    rows = []
    for row in rows_:
        scores = ({} if row.reference and row.label in PREDICTION_ONLY
                  else row.scores(sec.metric))
        failed = {r.seed for r in row.recs if not r.ok}
        cells = [Cell(cells_of[row][0], _lead(cells_of[row][0]))]
        cells += [Cell("failed" if s in failed else _cell(scores.get(s), DIGITS),
                       _num(scores.get(s))) for s in seeds]
        cells.append(Cell(cells_of[row][2], _lead(cells_of[row][2]), best=sec.best_group(row)))
        rows.append({"method": MethodCell.of(row, root), "reference": row.reference,
                     "shortcut": row.name.startswith(SHORTCUT_PREFIX),
                     "id": row_anchor(sec.track, row), "cells": cells})
    world = WORLDS[sec.world]
    return Table(f"{world.headline_title} per seed, {sec.track} track", sec.track,
                 ["rank", "method"] + [f"seed {s}" for s in seeds] + ["mean ± 95 % t"], rows)


def _figures(name: str, figures: Path | None) -> list[str]:
    if figures is None:
        return []
    return [f for f, names in FIGURES.items() if name in names and (figures / f).is_file()]


#: the figure of the index's "What solves what" section (``smcbench plot --what-solves``)
SOLVES_FIGURE = "what-solves.png"


def _solves(records: list[Record], figures: Path | None) -> dict[str, Any] | None:
    """The index's "What solves what": the README's section (:mod:`smcbench.analysis`), as
    text cells for the template to escape, and its figure if ``figures`` holds it."""
    from .analysis import (GAP_COLUMNS, SWEEP_SOLVES_TEXT, SWEEP_TITLE, WHAT_SOLVES_MEASURE,
                           gap_bounds, gap_table, sweep_gaps, sweep_grid, what_solves_what)
    gaps, sweep = what_solves_what(records), sweep_gaps(records)
    if not gaps and not sweep:
        return None
    columns = [{"title": f"{g.dataset} — {g.track} ({g.metric})", "dataset": g.dataset,
                "href": f"datasets/{g.dataset}.html", "bounds": gap_bounds(g),
                "rows": gap_table(g)} for g in gaps]
    figure = SOLVES_FIGURE if figures is not None and (figures / SOLVES_FIGURE).is_file() \
        else None
    return {"text": WHAT_SOLVES_MEASURE, "head": GAP_COLUMNS, "columns": columns,
            "sweep": sweep_grid(sweep) if sweep else None, "sweep_title": SWEEP_TITLE,
            "sweep_text": SWEEP_SOLVES_TEXT, "figure": figure}


def _method_pages(records: list[Record], sections: list[Section],
                  cells_of: Cells) -> list[dict[str, Any]]:
    """Each method's page: its rows in every table, then every record of it."""
    by_name: dict[str, list[Record]] = defaultdict(list)
    for r in records:
        by_name[r.method.name].append(r)
    headline_of = {sec.name: sec.metric for sec in sections}
    rows_of: dict[str, list[tuple[Section, Row, list[str]]]] = defaultdict(list)
    for sec in sections:
        for row, cells in cells_of[(sec.name, sec.track)]:
            rows_of[row.name].append((sec, row, cells))
    pages = []
    for name in sorted(by_name):
        recs = by_name[name]
        first = recs[0].method
        table = []
        for sec, row, cells in rows_of[name]:
            world = WORLDS[sec.world]
            table.append({"dataset": sec.name, "track": sec.track, "params": _params(row),
                          "metric": world.headline_title, "rank": cells[0],
                          "score": cells[2], "fit": cells[-5], "memory": cells[-4],
                          "seeds": cells[-3], "mark": MethodCell.of(row, "../").mark,
                          "reference": row.reference,
                          "href": f"../datasets/{sec.name}.html#{row_anchor(sec.track, row)}"})
        runs = []
        for r in sorted(recs, key=lambda r: (r.dataset.name, r.track, r.seed, r.digest)):
            metric = headline_of[r.dataset.name]
            value = r.metric(metric)
            err = f"{r.error.stage}: {r.error.message}" if r.error else ""
            runs.append({"dataset": r.dataset.name, "track": r.track, "seed": r.seed,
                         "private": r.dataset.private, "status": r.status,
                         "params": ", ".join(f"{k}={v}" for k, v in
                                             sorted(r.method.params.items())),
                         "score": _cell(value if isinstance(value, (int, float)) else None),
                         "metric": metric, "fit": _cell(r.timing.get("fit_s"), 1),
                         "memory": _cell(r.timing.get("peak_memory_mb"), 0),
                         "code": r.method.code_sha256, "error": err})
        pages.append({"name": name, "path": method_page(name),
                      "labels": sorted({r.method.label for r in recs}),
                      "reference": first.reference, "code": sorted({r.method.code for r in recs}),
                      "hashes": sorted({r.method.code_sha256 for r in recs}),
                      "verified": any(row.verified for _, row, _ in rows_of[name]),
                      "rows": table, "runs": runs})
    return pages


# -- rendering ---------------------------------------------------------------------------------
_INVISIBLE = ("Cc", "Cf", "Zl", "Zp")


def _plain(value: Any) -> Any:
    """Every value a template prints: control and format characters (bidi overrides,
    zero-width) become spaces, so that no record can reorder or hide what a page says."""
    if isinstance(value, str) and not isinstance(value, Markup) and not value.isprintable():
        return "".join(" " if unicodedata.category(c) in _INVISIBLE else c for c in value)
    return value


def _code_spans(text: str) -> Any:
    """Our own prose (never a record's) with its `code` spans as <code>: escaped first."""
    parts = str(escape(text)).split("`")
    return Markup("".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts)))


def _environment() -> jinja2.Environment:
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(ASSETS)),
                             autoescape=True, finalize=_plain, undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)
    env.filters["prose"] = _code_spans
    return env


def _dataset_page(name: str, sections: list[Section], cells: Cells,
                  certs: dict[str, Certificate], figures: Path | None) -> dict[str, Any]:
    own = [s for s in sections if s.name == name]
    own.sort(key=lambda s: TRACKS.index(s.track) if s.track in TRACKS else len(TRACKS))
    return {"facts": dataset_facts(name), "cert": certs.get(name),
            "cert_track": HEADLINE_TRACK.get(name, "known-k"),
            "tables": [(_section_table(s, cells, "../", False), _per_seed_table(s, cells, "../"))
                       for s in own],
            "figures": _figures(name, figures), "margins": (HEADLINE_MARGIN, BITS_MARGIN)}


def site_files(records: Iterable[Record | dict], figures: Path | None = None,
               keys=None) -> dict[str, bytes]:
    """Every file of the site (path relative to its root -> bytes), deterministic: the same
    records, figures and keys give the same bytes."""
    recs = [Record.from_dict(r) for r in records]
    verified, sections, certs = board(recs, keys)
    figures = Path(figures) if figures is not None else None
    env = _environment()
    names = standard_names()
    cells = {(s.name, s.track): section_cells(s) for s in sections}
    methods = _method_pages(recs, sections, cells)
    nav = {"datasets": names, "methods": [(m["name"], m["path"]) for m in methods]}
    files: dict[str, bytes] = {}

    def page(path: str, template: str, **context: Any) -> None:
        root = "../" * path.count("/")
        text = env.get_template(template).render(root=root, nav=nav, generator=GENERATOR,
                                                 **context)
        files[path] = text.encode()

    ranked = [s for s in sections if not WORLDS[s.world].recorded]
    summary, lacking, n_tables = summary_entries(ranked)
    solves = _solves(recs, figures)
    page("index.html", "index.html", title="smcbench leaderboard", solves=solves,
         headline=_headline_table(recs, verified, sections, certs) if recs else None,
         summary=[(MethodCell.of(e.row, "", fallback_mark=False), e) for e in summary],
         incomplete=[(MethodCell.of(next(iter(where.values())), "", fallback_mark=False),
                      len(where), what) for _, where, what in lacking],
         summary_text=SUMMARY_TEXT, summary_parts=SUMMARY_PARTS,
         n_tables=n_tables,
         certs=certs, certification_text=CERTIFICATION_TEXT, stats=STATS_TEXT,
         tables=[_section_table(s, cells, "", True) for s in sections], tracks=TRACKS)
    for name in names:
        page(f"datasets/{name}.html", "dataset.html", title=f"{name} — smcbench",
             name=name, **_dataset_page(name, sections, cells, certs, figures))
    for m in methods:
        page(m["path"], "method.html", title=f"{m['name']} — smcbench", method=m)
    for asset in ("site.css", "site.js"):
        files[f"static/{asset}"] = (ASSETS / asset).read_bytes()
    shown = {f for n in names for f in _figures(n, figures)}
    if solves and solves["figure"]:
        shown.add(solves["figure"])
    for f in sorted(shown):
        files[f"figures/{f}"] = (figures / f).read_bytes()
    return dict(sorted(files.items()))


def _is_site(folder: Path) -> bool:
    index = folder / "index.html"
    return index.is_file() and f'<meta name="generator" content="{GENERATOR}">' in \
        index.read_text(errors="replace")[:2000]


def build_site(records: Iterable[Record | dict], out: Path, figures: Path | None = None,
               keys=None) -> list[Path]:
    """Write the site into ``out`` (made whole in a temporary sibling, then renamed into place,
    so that a reader never sees half a site); return its files.

    ``out`` may be missing, empty, or an earlier site (it is replaced); any other folder is
    refused, so that no one's files are deleted."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise LeaderboardError(f"{out}: not a folder (--out names the site's folder)")
    if out.is_dir() and any(out.iterdir()) and not _is_site(out):
        raise LeaderboardError(f"{out}: a folder that is not empty and holds no site written "
                               f"by `{GENERATOR}`; choose another --out")
    files = site_files(records, figures, keys)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}-", dir=out.parent))
    try:
        for rel, data in files.items():
            path = tmp / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        for d in [tmp, *(p for p in tmp.rglob("*") if p.is_dir())]:
            d.chmod(0o755)
        old = None
        if out.exists():
            old = out.with_name(tmp.name + ".old")
            out.rename(old)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return [out / rel for rel in files]
