"""The leaderboard: computed from result records alone, deterministically, never by hand.

``render(records)`` returns markdown: a headline table, one section per dataset and track
(methods ranked by their world's headline: ARI, balanced recovery on objects, visual-field
accuracy on retina; reference rows marked), the
difficulty sweep, a summary of mean shared ranks, and the incomplete entries.  Every value is a
mean ± the half-width of its 95 % t interval over seeds; in each table the methods are compared
with the best by an exact paired sign-flip test, Holm-corrected, and share rank 1= when not
significantly worse (:mod:`smcbench.statistics`; never a tie broken by name).  Methods lacking
seeds or tables are not ranked (:class:`Section`, :func:`summary_tables`).  :func:`run_table`
(``--csv``, ``--json``, :func:`records_frame`) is the per-run table it is all built from.  The
same records give the same bytes.  Records
that cannot be trusted (malformed, edited, of another dataset version or content hash, missing a
metric, or whose signature does not verify) stop the rendering with a one-line
:class:`LeaderboardError` naming the file.  A row is ✓ verified only if its records come from
``--private-seed`` runs *and* carry a valid signature by a maintainer key published in
``smcbench/keys/maintainers.json`` (:mod:`smcbench.signing`).  Every string a record carries is
escaped (:func:`md_cell`): a record cannot add rows, links or HTML to the markdown.
"""
from __future__ import annotations

import functools
import json
import re
import unicodedata
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from .certification import CERTIFICATION_TEXT, certificates, certification_lines, mark
from .evaluation.references import RENAMED
from .files import atomic_write
from .records import Record, RecordError, iter_records, validate
from .spec import SpecError, dataset_names, resolve, standard_names
from .statistics import Interval, format_rank, rank_column, t_interval
from .worlds import WORLDS

BASELINE_ORDER = ("spectral", "markov", "modularity")
#: reference rows that bound the prediction only (their labels say nothing): no headline cell
PREDICTION_ONLY = ("@simulator",)
#: datasets of the headline table: the paper's three worlds, the noise control, the challenges
HEADLINE = ("wall", "objects", "retina", "retina-noise", "wall-lowdata", "wall-unknown-k",
            "objects-local", "objects-noisy")
#: the track a headline column shows (default: known-k)
HEADLINE_TRACK = {"wall-unknown-k": "unknown-k"}
HEADLINE_TITLE = "## Headline (known-k track; wall-unknown-k: unknown-k track)"
CERTIFICATION_TITLE = "## Certification"


class LeaderboardError(ValueError):
    """A record the leaderboard refuses; the message names the file."""


# -- markdown escaping -------------------------------------------------------------------------
_MD_SPECIAL = re.compile(r"([\\|*_`\[\]<>#&~])")
#: a method's code location is linked only when it is a plain relative path to a .py file
_PLAIN_CODE_PATH = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_./-]*\.py")


def md_cell(text: Any) -> str:
    """``text`` as inert markdown for a table cell (or a heading): one line, no markup.

    Newlines, control and format characters (bidi overrides, zero-width) become spaces;
    ``\\ | * _ ` [ ] < > # & ~`` are backslash-escaped (no cell breaks, emphasis, code, links,
    HTML or entities), and ``://`` and ``www.`` are broken so that no bare URL becomes a link.
    """
    s = "".join(" " if unicodedata.category(c) in ("Cc", "Cf", "Zl", "Zp") else c
                for c in str(text))
    s = _MD_SPECIAL.sub(r"\\\1", s)
    s = s.replace("://", "\\://")
    return re.sub(r"(?i)\b(www)\.", r"\1\\.", s).strip()


def plain_code_path(code: Any) -> bool:
    """A relative path to a .py file with only plain characters and no ``..``: safe to link."""
    return (isinstance(code, str) and _PLAIN_CODE_PATH.fullmatch(code) is not None
            and ".." not in code)


# -- loading -----------------------------------------------------------------------------------
def load_records(results: Path, variants: bool = False,
                 keys=None) -> list[tuple[Path, dict[str, Any]]]:
    """Every record under ``results``, checked (digest, field types, dataset version and hash,
    metrics, signature).

    ``variants=True`` accepts records of datasets with parameter overrides (``reproduce
    --quick``); their hashes are then only checked for consistency, not against the spec.
    ``keys``: the public keys a signature may be by (key id -> key, or keys; default the
    maintainers' keys in ``smcbench/keys/maintainers.json``); a record whose signature is not
    valid by one of them is refused.
    """
    from .signing import keyring, verify_record
    results = Path(results)
    if not results.is_dir():
        raise LeaderboardError(f"{results}: no such results folder")
    out = []
    specs: dict[str, Any] = {}
    seen_hash: dict[tuple, tuple[str, Path]] = {}
    standard = set(dataset_names())
    ring = None
    try:
        items = list(iter_records(results))
        for path, rec in items:
            validate(rec, path)
            if "signature" in rec:
                ring = keyring(keys) if ring is None else ring
                verify_record(rec, ring, where=str(path))
    except RecordError as exc:
        raise LeaderboardError(str(exc)) from None
    for path, rec in items:
        if rec["method"]["reference"] and rec["method"]["name"] in RENAMED:
            raise LeaderboardError(f"{path}: record of reference {rec['method']['name']!r}, "
                                   f"now {RENAMED[rec['method']['name']]!r} (rerun it)")
        d = rec["dataset"]
        name = d.get("name")
        if name not in standard:
            raise LeaderboardError(f"{path}: unknown dataset {name!r}")
        if name not in specs:
            try:
                specs[name] = resolve(name)
            except SpecError:
                raise LeaderboardError(f"{path}: unknown dataset {name!r}") from None
        spec = specs[name]
        if str(d.get("version")) != spec.version:
            raise LeaderboardError(f"{path}: dataset {name!r} version {d.get('version')!r} "
                                   f"differs from the spec's version {spec.version!r} (a stale "
                                   f"record: rerun it)")
        if d.get("overrides") and not variants:
            raise LeaderboardError(f"{path}: record of a non-standard variant of {name!r} "
                                   f"(overrides {d['overrides']})")
        private = d.get("private_seed") is not None
        if not private:
            expected = None if d.get("overrides") else spec.content_sha256.get(str(rec["seed"]))
            key = (name, rec["seed"])
            if expected and d.get("content_sha256") != expected:
                raise LeaderboardError(f"{path}: dataset content hash does not match the "
                                       f"{name!r} seed {rec['seed']} spec")
            first = seen_hash.setdefault(key, (d.get("content_sha256"), path))
            if first[0] != d.get("content_sha256"):
                raise LeaderboardError(f"{path}: dataset content hash differs from {first[1]}")
        if rec["status"] == "ok":
            world = WORLDS[spec.world]
            missing = [m for m in world.required_metrics if m not in rec["metrics"]]
            if missing:
                raise LeaderboardError(f"{path}: record lacks metric {missing[0]!r}")
            if rec["metrics"][world.headline] is None:
                raise LeaderboardError(f"{path}: record lacks metric {world.headline!r}")
        out.append((path, rec))
    return out


# -- aggregation -------------------------------------------------------------------------------
#: seeds with a result a method needs in a table to be ranked there (or, where no method of the
#: table was run on that many, as in ``reproduce --quick``, the most any method was run on)
REQUIRED_SEEDS = 10
#: digits of the scores shown; exact ties on the shown value share a rank
DIGITS = 3
#: the mark of a headline cell in its column's best group, and of one not ranked
BEST_MARK = " ◆"
UNRANKED_MARK = " †"
#: a cell whose every run says its method ran another pipeline there (:func:`fell_back`)
FALLBACK_MARK = " ‡"


def _mean(vals):
    vals = [v for v in vals if v is not None]
    return float(np.mean(vals)) if vals else None


def _f(v, digits=DIGITS, signed=False):
    if v is None:
        return "–"
    return f"{v:+.{digits}f}" if signed else f"{v:.{digits}f}"


def interval_cell(vals: Iterable[float | None], digits: int = DIGITS, signed: bool = False) -> str:
    """Mean ± half-width of the 95 % t interval over seeds, as every table prints it; one
    value: the mean alone; none: –."""
    iv = t_interval(vals)
    if iv is None:
        return "–"
    if iv.half_width is None:
        return _f(iv.mean, digits, signed)
    return f"{_f(iv.mean, digits, signed)} ± {iv.half_width:.{digits}f}"


def _primary(world: str) -> str:
    """The score a table is ranked by (higher is better): its world's headline metric."""
    return WORLDS[world].headline


#: what a row says about where its records come from
VERIFIED_MARK = " ✓ verified"
UNSIGNED_PRIVATE_MARK = " (private seed, unsigned)"


#: what the leaderboard's functions take: typed records, or their JSON objects
RecordLike = Any


def _typed(records: Iterable[RecordLike]) -> list[Record]:
    """Records as :class:`~smcbench.records.Record` (JSON objects are validated on the way)."""
    return [Record.from_dict(r) for r in records]


def _never(rec: RecordLike) -> bool:
    return False


def verifier(records: Iterable[dict], keys=None) -> Callable[[dict], bool]:
    """Which records are verified: private-seed runs signed by a trusted key (``keys``, default
    the maintainers').  A signature that does not verify raises :class:`LeaderboardError`."""
    from .signing import keyring, verify_record
    ring, ok = None, set()
    for r in _typed(records):
        if not r.signed:
            continue
        ring = keyring(keys) if ring is None else ring
        where = f"record {r.dataset.name} s{r.seed} {r.track} {r.method.label}"
        try:
            signer = verify_record(r.to_dict(), ring, where=where)
        except RecordError as exc:
            raise LeaderboardError(str(exc)) from None
        if signer is not None and r.dataset.private:
            ok.add(r.digest)
    return (lambda r: Record.from_dict(r).digest in ok) if ok else _never


def fell_back(rec: Record) -> bool:
    """Whether the method says, in its ``summary_["model"]``, that on this body it ran another
    pipeline than its own (a value ending in ``"(fallback)"``, as a submission written for one
    family of worlds does elsewhere): its number is that pipeline's, not its model's."""
    model = (rec.raw.get("summary") or {}).get("model")
    return isinstance(model, str) and model.endswith("(fallback)")


class Row:
    """One method (name + hyper-parameters; public, private-seed, or verified) on one dataset
    and track."""

    def __init__(self, recs: list[RecordLike], verified: bool = False, key: tuple = ()):
        self.recs = sorted(_typed(recs), key=lambda r: r.seed)
        self.ok = [r for r in self.recs if r.ok]
        m = self.recs[0].method
        self.name, self.label, self.params = m.name, m.label, m.params
        self.reference = m.reference
        self.code = m.code
        self.private = self.recs[0].dataset.private
        self.verified = verified
        self.key = key
        #: every run of the row fell back to another pipeline (:func:`fell_back`)
        self.fallback = bool(self.ok) and all(fell_back(r) for r in self.ok)

    def metric(self, key):
        return [r.metric(key) for r in self.ok]

    def scores(self, key) -> dict[int, float]:
        """seed -> score of the ok records (paired by seed number)."""
        return {r.seed: r.metric(key) for r in self.ok if r.metric(key) is not None}

    def seeds(self) -> str:
        """Seeds with a result, and the failed runs: ``4 (1 failed)``."""
        failed = len(self.recs) - len(self.ok)
        return f"{len(self.ok)}" + (f" ({failed} failed)" if failed else "")

    def display(self) -> str:
        """The method as escaped markdown (a link to its code when that is a plain path)."""
        params = ", ".join(f"{k}={v}" for k, v in sorted(self.params.items()))
        base = md_cell(f"{self.label}" + (f" ({params})" if params else ""))
        if self.reference:
            return f"*{base}* (reference)"
        return f"[{base}]({self.code})" if plain_code_path(self.code) else base

    def entry(self) -> str:
        """:meth:`display` with what the row's records are (✓ verified, or unsigned private):
        the row's entry in the summary, where one method is one entry on every body, those it
        falls back on (‡) included and counted."""
        if self.verified:
            return self.display() + VERIFIED_MARK
        return self.display() + (UNSIGNED_PRIVATE_MARK if self.private else "")

    def title(self) -> str:
        """:meth:`entry`, then ‡ where every run of the row fell back to another pipeline."""
        return self.entry() + (FALLBACK_MARK if self.fallback else "")

    def sort_key(self, world: str):
        """Order of the reference rows (they are never ranked): by score."""
        return (-(_mean(self.metric(_primary(world))) if self.ok else -2.0), self.display())


def _rows(recs: Iterable[dict], verified: Callable[[dict], bool] = _never) -> list[Row]:
    """Rows of one section: a verified and an unverified record never share one."""
    groups: dict[tuple, list[Record]] = defaultdict(list)
    for r in _typed(recs):
        key = (r.method.name, repr(sorted(r.method.params.items())), r.dataset.private,
               verified(r))
        groups[key].append(r)
    return [Row(v, verified=k[3], key=k) for k, v in sorted(groups.items())]


#: the difficulty sweep's datasets are named ``wall-sweep-R``, R = p_env / p_motor
SWEEP_PREFIX = "wall-sweep-"


def sweep_ratio(name: str) -> float | None:
    """R of a ``wall-sweep-R`` dataset name (positive and finite), else None."""
    if not name.startswith(SWEEP_PREFIX):
        return None
    try:
        r = float(name[len(SWEEP_PREFIX):])
    except ValueError:
        return None
    return r if np.isfinite(r) and r > 0 else None


@functools.lru_cache(maxsize=None)
def standard_sweep_ratio(name: str) -> float | None:
    """R of a standard difficulty-sweep dataset (a ``wall-sweep-R`` spec shipped with smcbench,
    role challenge), else None: a dataset merely named like one (a spec of one's own on
    ``SMCBENCH_SPEC_PATH``) is not the benchmark's sweep.  Cached: the answer depends on the
    package's own spec files alone (a standard name resolves to them before the search path)."""
    r = sweep_ratio(name)
    if r is None or name not in standard_names():
        return None
    try:
        return r if resolve(name).role == "challenge" else None
    except SpecError:
        return None


def _sections(records: list[dict]) -> dict[tuple[str, str], list[dict]]:
    out: dict[tuple[str, str], list[Record]] = defaultdict(list)
    for r in _typed(records):
        out[(r.dataset.name, r.track)].append(r)
    return dict(sorted(out.items(), key=lambda kv: (_dataset_order(kv[0][0]), kv[0][1])))


def _dataset_order(name: str):
    ratio = standard_sweep_ratio(name)
    if ratio is not None:
        return (2, ratio, name)
    order = {n: i for i, n in enumerate(HEADLINE)}
    return (0 if name in order else 1, order.get(name, 99), name)


def _world(name: str) -> str:
    return resolve(name).world


class Section:
    """One table (dataset, track): its rows, which are ranked, and how (:func:`rank_column`).

    A method is ranked when it has a result on the required seeds (:data:`REQUIRED_SEEDS`, or
    the most seeds any method of the table was run on when that is fewer); the others are
    ``incomplete`` (``{row: what is missing}``) and, like reference rows, never ranked or tested.
    """

    def __init__(self, name: str, track: str, recs: list[dict],
                 verified: Callable[[dict], bool] = _never):
        self.name, self.track = name, track
        spec = resolve(name)
        #: the dataset's world and role (``paper`` settings are left out of the summary)
        self.world, self.role = spec.world, spec.role
        #: R of the benchmark's difficulty sweep (:func:`standard_sweep_ratio`), else None
        self.sweep = standard_sweep_ratio(name)
        self.metric = _primary(self.world)
        rows = _rows(recs, verified)
        self.refs = sorted([r for r in rows if r.reference], key=lambda r: r.sort_key(self.world))
        methods = [r for r in rows if not r.reference]
        attempted = max((len({x.seed for x in r.recs}) for r in methods), default=0)
        self.required = min(REQUIRED_SEEDS, attempted)
        self.incomplete: dict[Row, str] = {}
        complete = []
        for r in methods:
            n = len(r.scores(self.metric))
            if n >= max(self.required, 1):
                complete.append(r)
            else:
                failed = len(r.recs) - len(r.ok)
                self.incomplete[r] = (f"{n} of {self.required} seeds"
                                      + (f" ({failed} failed)" if failed else ""))
        self.ranked = rank_column({r: r.scores(self.metric) for r in complete}, digits=DIGITS)
        counts = defaultdict(int)
        for res in self.ranked.values():
            counts[res.rank] += 1
        self._shared = counts
        self.methods = sorted(self.ranked, key=lambda r: (self.ranked[r].rank, r.display()))
        self.unranked = sorted(self.incomplete, key=lambda r: r.display())

    @property
    def heading(self) -> str:
        return f"{md_cell(self.name)} — {md_cell(self.track)}"

    def rank_cell(self, row: Row) -> str:
        if row.reference:
            return "ref"
        res = self.ranked.get(row)
        if res is None:
            return "–"
        return format_rank(res.rank, self._shared[res.rank] > 1)

    def p_cell(self, row: Row) -> str:
        res = self.ranked.get(row)
        if res is None:
            return "–"
        top = max(r.mean for r in self.ranked.values())
        if res.p_holm is None or round(res.mean, DIGITS) == round(top, DIGITS):
            return "best"                   # the best, and any equal to it to the digits shown
        return f"{res.p_holm:.3f}"

    def best_group(self, row: Row) -> bool:
        res = self.ranked.get(row)
        return res is not None and res.best_group


def _metric_cell(row: Row, key: str) -> str:
    """A table cell of a world's ``table_metrics``: ``"min:NAME"`` is the lowest seed's value,
    any other name the mean and 95 % interval over seeds."""
    if key.startswith("min:"):
        vals = [v for v in row.metric(key[4:]) if v is not None]
        return _f(min(vals) if vals else None)
    return interval_cell(row.metric(key))


def section_head(world_name: str) -> list[str]:
    """The column titles of a section's table (:func:`section_cells`), the method's included."""
    world = WORLDS[world_name]
    return (["rank", "method", world.headline_title, "p vs best (Holm)"]
            + [title for title, _ in world.table_metrics]
            + ["NLL (nats)", "bits gained", "fit (s)", "peak MiB", "seeds", "smcbench", "date"])


def section_cells(sec: Section) -> list[tuple[Row, list[str]]]:
    """A section's rows in order (ranked, unranked, references) with their cells as plain
    text, the method's cell left empty (each rendering writes it: :meth:`Row.title`)."""
    world = WORLDS[sec.world]
    out = []
    for row in sec.methods + sec.unranked + sec.refs:
        # a reference row's time is the evaluator's own, not a method's cost: in the per-run
        # table only (so that recomputing a reference record leaves this page byte-identical)
        fit = [] if row in sec.refs else [r.timing.get("fit_s") for r in row.ok]
        mem = [r.timing.get("peak_memory_mb") for r in row.ok]
        versions = ", ".join(sorted({r.versions["smcbench"] for r in row.recs}))
        date = max(r.date for r in row.recs)
        common = [interval_cell(row.metric("nll_nats")),
                  interval_cell(row.metric("bits_gained"), signed=True),
                  interval_cell(fit, 1), interval_cell(mem, 0), row.seeds(), versions, date]
        head_vals = ([] if row.reference and row.label in PREDICTION_ONLY
                     else [v for v in row.metric(world.headline) if v is not None])
        out.append((row, [sec.rank_cell(row), "", interval_cell(head_vals), sec.p_cell(row)]
                    + [_metric_cell(row, key) for _, key in world.table_metrics] + common))
    return out


def section_table(name: str, track: str, recs: list[dict],
                  verified: Callable[[dict], bool] = _never,
                  section: Section | None = None) -> tuple[list[str], list[Row]]:
    """The markdown lines of one section and its ranked rows (best first)."""
    sec = section or Section(name, track, recs, verified)
    head = section_head(sec.world)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row, cells in section_cells(sec):
        cells = cells[:1] + [row.title()] + cells[2:-2] + [md_cell(c) for c in cells[-2:]]
        lines.append("| " + " | ".join(cells) + " |")
    return lines, sec.methods


HEADER = (
    "Generated by `smcbench leaderboard` from the result records in `results/`; do not edit "
    "by hand. `smcbench reproduce` regenerates the data, reruns what changed, and rewrites "
    "this file. ARI on the test split against the hidden truth; objects: on pure patches only, "
    "ranked by balanced recovery (the mean of ARI on object steps and the chance-corrected "
    "matched balanced accuracy, so the background weighs as one object); "
    "NLL of counterfactual queries in nats per query and bits per query gained over the "
    "marginal predictor; retina: visual-field map accuracy. Reference rows are computed by the "
    "evaluator: `@truth`, `@state-majority` (the baselines' discretisation labelled by majority "
    "vote with the truth; not a bound), `@chance` (random labels), `@marginal` (one "
    "contingency). ✓ verified: "
    "records from `--private-seed` runs, each signed by a maintainer key listed in "
    "`smcbench/keys/maintainers.json`; private-seed records without such a signature are shown "
    "as (private seed, unsigned). ‡: every run of the row says (its `summary_[\"model\"]` "
    "ends in `(fallback)`) that the method's own model does not describe this body and that it "
    "ran another pipeline there, the paper's: the number is that pipeline's, not the method's. "
    "fit (s) and peak MiB: the method's fit in its sandbox; a public run whose method "
    "discretises with smcbench's k-means states or field codebook reads them from the "
    "evaluator's precomputed store (computed once per public instance, outside the fit), a "
    "verified run's instance is drawn afresh and its method computes them: its fit time is "
    "the whole cost.")

STATS_TEXT = (
    "How to read the numbers: every value is the mean over seeds ± the half-width of its 95 % "
    "Student t interval over the N seeds of the row (t with N − 1 degrees of freedom; one seed: "
    "the mean alone; identical values: ± 0.000). In each table (one dataset and track; a "
    "headline column is the table of its dataset and track) every ranked method is compared "
    "with the best by mean on the seeds both have, by an exact one-sided paired sign-flip "
    "permutation test of the per-seed differences (all 2^N sign patterns), Holm-corrected "
    "over the table's comparisons at α = 0.05 (column p vs best (Holm)). Rank 1= is shared by "
    "the best and every method not significantly worse than it (◆ in the headline); the other "
    "methods follow by mean, equal means (to the digits shown) sharing the average of their "
    f"places: no tie is broken by name. With {REQUIRED_SEEDS} seeds no p-value can be below "
    f"1/{2 ** REQUIRED_SEEDS} = {2.0 ** -REQUIRED_SEEDS:.4f}; methods sharing rank 1 are not "
    f"shown to be equal, only not shown to differ. Only methods with a result on the required "
    f"{REQUIRED_SEEDS} seeds (or, where no method of a table was run on {REQUIRED_SEEDS}, on as "
    "many as any) are ranked and tested; the others "
    "have rank – († in the headline) and are listed under Incomplete entries; reference rows "
    "are never ranked or tested. The per-seed values: `smcbench leaderboard --csv FILE` (or "
    "`--json FILE`).")

RECORDED_TITLE = "## Recorded datasets (imported robot logs)"
RECORDED_TEXT = ("Datasets imported from recorded robot logs (`smcbench import`), ranked by the "
                 "bits per query gained over the marginal on held-out recorded transitions; ARI "
                 "and AMI where the log maps a truth topic. They are not in the headline, the "
                 "certification or the summary.")
SUMMARY_TITLE = "## Summary: mean rank over datasets and tracks"
SUMMARY_TEXT = (
    "Mean of the shared ranks over the tables (dataset and track) of the benchmark's datasets, "
    "standard and challenge, and the number of those tables in which the entry is in the best "
    "group (rank 1=). The paper's settings (role `paper`: reproductions of the paper's setups, "
    "never certified) keep their tables above but are not ranked here. An entry is a method "
    "(with its hyper-parameters; its verified and public rows are two entries) on every body: "
    "the tables where every run of it fell back on the paper's pipeline count in its rank with "
    "that pipeline's number, and column ‡ says how many they are. Where there are both, the "
    "mean is also given apart over the tables outside the difficulty sweep and over the "
    "sweep's, so that neither group hides the other. Only entries ranked in every table are "
    "listed here.")
INCOMPLETE_TITLE = "## Incomplete entries (not ranked in the summary)"


def board(records: Iterable[RecordLike], keys=None
          ) -> tuple[Callable[[RecordLike], bool], list[Section], dict[str, Any]]:
    """What every rendering of the leaderboard is computed from: which records are verified
    (:func:`verifier`), every table (:class:`Section`, one per dataset and track, in the
    leaderboard's order) and the certificates of their datasets."""
    records = _typed(records)
    verified = verifier(records, keys)
    sections = [Section(name, track, recs, verified)
                for (name, track), recs in _sections(records).items()]
    # a robot's recorded dataset is no benchmark of the paper's: not certified
    certs = certificates(records, HEADLINE_TRACK,
                         [n for n in dict.fromkeys(sec.name for sec in sections
                                                   if not WORLDS[sec.world].recorded)])
    return verified, sections, certs


def not_applicable_lines(name: str) -> list[str]:
    """The line saying which reference rows dataset ``name``'s world cannot compute, and why
    (:meth:`smcbench.worlds.base.World.not_applicable`); none when every row applies."""
    rows = resolve(name).make_world().not_applicable()
    if not rows:
        return []
    return ["Not applicable here: " + "; ".join(f"`{row}` ({md_cell(why)})"
                                                for row, why in rows.items()) + ".", ""]


def _board(records: list[dict], keys=None) -> tuple[str, list[str]]:
    """The markdown and one warning line per incomplete entry."""
    records = _typed(records)
    verified, everything, certs = board(records, keys)
    # recorded datasets: their own section, out of the headline and the summary
    recorded = [sec for sec in everything if WORLDS[sec.world].recorded]
    sections = [sec for sec in everything if not WORLDS[sec.world].recorded]
    out = ["# smcbench leaderboard", "", HEADER, "", STATS_TEXT, ""]
    out += [HEADLINE_TITLE, ""] + headline(records, verified, sections, certs) + [""]
    if certs:
        out += [CERTIFICATION_TITLE, "", CERTIFICATION_TEXT, ""] + certification_lines(
            certs, md_cell) + [""]
    for sec in sections:
        if sec.sweep is None:
            out += [f"## {sec.heading}", ""] + section_table(
                sec.name, sec.track, [], verified, sec)[0] + [""]
    sweep = sweep_table(records, verified)
    if sweep:
        out += ["## Difficulty sweep (wall, known-k): ARI against p_env / p_motor", "",
                "The paper predicts that subgraphs can be found only while the environment changes "
                "less often than the motors (p_env / p_motor < 1).", ""] + sweep + [""]
        for sec in sections:
            if sec.sweep is not None:
                out += [f"### {sec.heading}", ""] + section_table(
                    sec.name, sec.track, [], verified, sec)[0] + [""]
    if recorded:
        out += [RECORDED_TITLE, "", RECORDED_TEXT, ""]
        for sec in recorded:
            out += [f"### {sec.heading}", ""] + section_table(
                sec.name, sec.track, [], verified, sec)[0] + [""] + not_applicable_lines(sec.name)
    summary, incomplete, warnings = summary_tables(sections)
    if summary:
        out += [SUMMARY_TITLE, ""] + summary + [
            "", SUMMARY_TEXT, ""]
    if incomplete:
        out += [INCOMPLETE_TITLE, ""] + incomplete + [""]
    return "\n".join(out), warnings


def render(records: list[dict], keys=None) -> str:
    """The whole leaderboard as markdown (deterministic for the same records and keys).

    ``keys``: the public keys whose signatures count (default: the maintainers' published keys).
    """
    return _board(records, keys)[0]


def incomplete_warnings(records: list[dict], keys=None) -> list[str]:
    """One line per entry that is not ranked in the summary, saying what it lacks."""
    return _board(records, keys)[1]


def _list(items: list[str], most: int = 4) -> str:
    if len(items) <= most:
        return ", ".join(items)
    return ", ".join(items[:most]) + f" and {len(items) - most} more"


@dataclass(frozen=True)
class SummaryEntry:
    """One entry of the summary: its row title, the mean of its shared ranks over the tables it
    is ranked in, the number of those tables where it is in the best group, and their number."""

    title: str
    mean_rank: float
    best: int
    tables: int
    #: one of its rows (its label, parameters and marks, for other renderings; one of its own
    #: model where there is one)
    row: Row
    #: the tables (of ``tables``) in which every run of it fell back (‡)
    fallback: int = 0
    #: its mean shared rank on the tables of the difficulty sweep and on the others, when the
    #: summary has both (:data:`SUMMARY_PARTS`), else None
    parts: tuple[float, float] | None = None


#: the summary's two parts, when it has both: the tables outside the difficulty sweep, the sweep's
SUMMARY_PARTS = ("mean rank without the sweep", "mean rank on the sweep")


def summary_entries(sections: list[Section]
                    ) -> tuple[list[SummaryEntry], list[tuple[str, dict[int, Row], str]], int]:
    """The entries ranked in every table (best first), the incomplete ones (title, its rows by
    table, what it lacks) and the number of tables.

    The tables are those of the benchmark's datasets (every role but ``paper``; all tables when
    there are no others).  An entry is a row's :meth:`Row.entry` (method, hyper-parameters,
    verified or not; a row that fell back is the same entry).  It is incomplete when a table
    with other methods has no row of it, or its row there lacks seeds; it is then listed with
    what it lacks instead of being ranked beside the complete entries.
    """
    tables = [s for s in sections if s.methods or s.unranked]
    tables = [s for s in tables if s.role != "paper"] or tables
    rows: dict[str, dict[int, Row]] = defaultdict(dict)
    for i, sec in enumerate(tables):
        for row in sec.methods + sec.unranked:
            rows[row.entry()][i] = row
    in_sweep = [t.sweep is not None for t in tables]
    split = any(in_sweep) and not all(in_sweep)
    complete, lacking = [], []
    for title, where in rows.items():
        short = [f"{tables[i].name} {tables[i].track}: {tables[i].incomplete[r]}"
                 for i, r in sorted(where.items()) if r in tables[i].incomplete]
        missing = [f"{t.name} {t.track}" for i, t in enumerate(tables) if i not in where]
        if not short and not missing:
            ranks = [tables[i].ranked[r].rank for i, r in where.items()]
            best = sum(tables[i].ranked[r].best_group for i, r in where.items())
            own = min(where.values(), key=lambda r: r.fallback)
            parts = None
            if split:
                parts = tuple(float(np.mean([tables[i].ranked[r].rank for i, r in where.items()
                                             if in_sweep[i] == sweep])) for sweep in (False, True))
            complete.append(SummaryEntry(title, float(np.mean(ranks)), best, len(ranks), own,
                                         sum(r.fallback for r in where.values()), parts))
            continue
        what = short + ([f"no record in {len(missing)} of {len(tables)} tables: "
                         f"{_list(missing)}"] if missing else [])
        lacking.append((title, where, "; ".join(what)))
    complete.sort(key=lambda e: (round(e.mean_rank, 2), -e.best, e.title))
    return complete, sorted(lacking, key=lambda x: x[0]), len(tables)


def summary_tables(sections: list[Section]) -> tuple[list[str], list[str], list[str]]:
    """The summary (entries ranked in every table), the incomplete entries, their warnings,
    as markdown lines (:func:`summary_entries`)."""
    complete, lacking, n = summary_entries(sections)
    summary, incomplete, warnings = [], [], []
    if complete:
        split = complete[0].parts is not None
        summary = ["| method | mean shared rank | " + ("".join(f"{p} | " for p in SUMMARY_PARTS)
                                                      if split else "")
                   + f"tables best (of {n}) | tables | ‡ |",
                   "|---|---|" + ("---|---|" if split else "") + "---|---|---|"]
        summary += [f"| {e.title} | {e.mean_rank:.2f} | "
                    + ("".join(f"{v:.2f} | " for v in e.parts) if split else "")
                    + f"{e.best} | {e.tables} | {e.fallback} |" for e in complete]
    if lacking:
        incomplete = ["| method | tables | missing |", "|---|---|---|"]
        for title, where, what in lacking:
            incomplete.append(f"| {title} | {len(where)} of {n} | {md_cell(what)} |")
            some = next(iter(where.values()))
            params = ", ".join(f"{k}={v}" for k, v in sorted(some.params.items()))
            label = md_cell(some.label + (f" ({params})" if params else "")
                            + (" ✓" if some.verified else "")
                            + (" (private seed)" if some.private and not some.verified else ""))
            warnings.append(f"warning: {label}: incomplete, not ranked: {md_cell(what)}")
    return summary, incomplete, warnings


@dataclass(frozen=True)
class HeadlineCell:
    """One cell of the headline table: the row it shows, its mean ± 95 % interval over seeds
    (``interval``; ``text`` as printed) and its mark (:data:`BEST_MARK`, :data:`UNRANKED_MARK`
    or none, then :data:`FALLBACK_MARK` where the row fell back to another pipeline)."""

    row: Row
    interval: Interval | None
    text: str
    mark: str


@dataclass(frozen=True)
class HeadlineEntry:
    """One row of the headline table: its first row (label, reference, verified), the
    hyper-parameters shown to tell it from a row of the same label (``params``, plain text, or
    empty), whether it then also says (private seed, unsigned), and its cells by column (None:
    no result there)."""

    row: Row
    params: str
    unsigned_private: bool
    cells: tuple[HeadlineCell | None, ...]


@dataclass(frozen=True)
class HeadlineGrid:
    """The headline table as data: its datasets, the table (:class:`Section`) each column
    shows, its entries in order, and each column's certification mark (empty without
    certificates).  :func:`headline` prints it as markdown; the static site as HTML."""

    names: tuple[str, ...]
    sections: tuple[Section | None, ...]
    entries: tuple[HeadlineEntry, ...]
    certification: tuple[str, ...]


def headline_grid(records: list[dict], verified: Callable[[dict], bool] = _never,
                  sections: list[Section] | None = None,
                  certs: dict | None = None) -> HeadlineGrid:
    """The headline table's content (:func:`headline`), computed once for every rendering."""
    records = _typed(records)
    names = [n for n in HEADLINE if any(r.dataset.name == n for r in records)]
    if sections is None:
        sections = [Section(n, t, recs, verified) for (n, t), recs in _sections(records).items()]
    cols = []
    for n in names:
        track = HEADLINE_TRACK.get(n, "known-k")
        cols.append(next((s for s in sections if (s.name, s.track) == (n, track)), None))
    entries: dict[tuple, dict[int, Row]] = defaultdict(dict)
    for j, sec in enumerate(cols):
        for row in (sec.methods + sec.unranked + sec.refs) if sec else []:
            if row.ok and not (row.reference and row.label in PREDICTION_ONLY):
                entries[row.key][j] = row
    first = {k: next(iter(v.values())) for k, v in entries.items()}

    def label(row: Row) -> str:
        return (f"*{md_cell(row.label)}*" if row.reference else md_cell(row.label)) + (
            " ✓" if row.verified else "")

    texts = {k: label(r) for k, r in first.items()}
    taken = defaultdict(int)
    for t in texts.values():
        taken[t] += 1
    order = sorted(entries, key=lambda k: (first[k].reference,
                                           BASELINE_ORDER.index(first[k].label)
                                           if first[k].label in BASELINE_ORDER else 99,
                                           first[k].label, first[k].verified, k))
    out = []
    for k in order:
        r = first[k]
        twice = taken[texts[k]] > 1               # the same label twice: say which is which
        params = ", ".join(f"{a}={b}" for a, b in sorted(r.params.items())) if twice else ""
        cells: list[HeadlineCell | None] = []
        for j, sec in enumerate(cols):
            row = entries[k].get(j)
            if row is None:
                cells.append(None)
                continue
            vals = row.metric(sec.metric)
            mark_ = (BEST_MARK if sec.best_group(row) else
                     UNRANKED_MARK if not row.reference and row not in sec.ranked else "")
            mark_ += FALLBACK_MARK if row.fallback else ""
            cells.append(HeadlineCell(row, t_interval(vals), interval_cell(vals), mark_))
        out.append(HeadlineEntry(r, params, twice and r.private and not r.verified, tuple(cells)))
    marks = tuple(mark(certs.get(n)) for n in names) if certs else ()
    return HeadlineGrid(tuple(names), tuple(cols), tuple(out), marks)


def headline(records: list[dict], verified: Callable[[dict], bool] = _never,
             sections: list[Section] | None = None, certs: dict | None = None) -> list[str]:
    """Known-k headline (ARI; objects: balanced recovery; retina: pixel-map score) per
    dataset and method: the README table.

    A dataset listed in ``HEADLINE_TRACK`` shows that track instead (wall-unknown-k: unknown-k).
    Each cell is the mean ± 95 % t half-width over seeds; ◆ marks the column's best group and †
    a method not ranked there (:class:`Section`).  Verified records (``verified(rec)``) make
    their own rows, marked ✓.  With ``certs`` (:func:`smcbench.certification.certificates`)
    a last row gives each dataset's certification mark.
    """
    grid = headline_grid(records, verified, sections, certs)
    head = ["method"] + [f"{n} {WORLDS[_world(n)].headline_title}" for n in grid.names]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in grid.entries:
        r = e.row
        text = (f"*{md_cell(r.label)}*" if r.reference else md_cell(r.label)) + (
            " ✓" if r.verified else "")
        text += (f" ({md_cell(e.params)})" if e.params else "") + (
            UNSIGNED_PRIVATE_MARK if e.unsigned_private else "")
        cells = [text] + ["–" if c is None else c.text + c.mark for c in e.cells]
        lines.append("| " + " | ".join(cells) + " |")
    if grid.certification:
        lines.append("| certification | " + " | ".join(md_cell(m) for m in grid.certification)
                     + " |")
    return lines


def sweep_table(records: list[dict], verified: Callable[[dict], bool] = _never) -> list[str]:
    pts = defaultdict(lambda: defaultdict(list))
    own: dict[tuple[str, bool], bool] = defaultdict(bool)
    ratios = set()
    for r in _typed(records):
        ratio = standard_sweep_ratio(r.dataset.name)
        if ratio is not None and r.track == "known-k" and r.ok:
            ratios.add(ratio)
            pts[(r.method.label, verified(r))][ratio].append(r.metric("ari"))
            own[(r.method.label, verified(r))] |= not fell_back(r)
    if not ratios:
        return []
    cols = sorted(ratios)
    lines = ["| method | " + " | ".join(f"{c:g}" for c in cols) + " |", "|" + "---|" * (len(cols) + 1)]
    for key in sorted(pts, key=lambda m: (m[0].startswith("@"), m)):
        # ‡: every run of the row ran the paper's pipeline instead of the method's own model
        label = (md_cell(key[0]) + (" ✓" if key[1] else "")
                 + ("" if own[key] else FALLBACK_MARK))
        lines.append(f"| {label} | "
                     + " | ".join(interval_cell(pts[key].get(c, [])) for c in cols) + " |")
    return lines


# -- the per-run table -------------------------------------------------------------------------
RUN_COLUMNS = ("dataset", "track", "method", "method_name", "params", "reference", "verified",
               "private_seed", "seed", "status")
RUN_TAIL = ("fit_s", "peak_memory_mb", "code_sha256", "content_sha256")


def run_table(records: list[dict], keys=None) -> tuple[list[str], list[list[Any]]]:
    """The per-run table the markdown is built from: column names and one row per record.

    Columns: :data:`RUN_COLUMNS`, every metric any record carries (sorted by name; a metric
    named like another column gets a ``metric:`` prefix), then :data:`RUN_TAIL`.  Rows are in
    a fixed order (dataset as in the leaderboard, track, method, seed), so the same records
    give the same table.
    """
    records = _typed(records)
    verified = verifier(records, keys)
    fixed = set(RUN_COLUMNS) | set(RUN_TAIL)
    metrics = sorted({k for r in records for k in r.metrics})
    names = [f"metric:{m}" if m in fixed else m for m in metrics]
    rows = []
    for r in records:
        m, d = r.method, r.dataset
        row = [d.name, r.track, m.label, m.name,
               json.dumps(m.params, sort_keys=True, ensure_ascii=False), m.reference,
               bool(verified(r)), d.private, r.seed, r.status]
        row += [r.metric(k) for k in metrics]
        row += [r.timing.get("fit_s"), r.timing.get("peak_memory_mb"), m.code_sha256,
                d.content_sha256]
        rows.append((_dataset_order(d.name), r.track, m.label, m.name, row[4],
                     row[6], row[7], r.seed, r.status, r.digest, row))
    rows.sort(key=lambda x: x[:-1])
    return list(RUN_COLUMNS) + names + list(RUN_TAIL), [x[-1] for x in rows]


def records_frame(records: list[dict], keys=None):
    """The per-run table (:func:`run_table`) as a :class:`pandas.DataFrame`."""
    import pandas as pd
    columns, rows = run_table(records, keys)
    return pd.DataFrame(rows, columns=columns)


#: a text cell a spreadsheet would run as a formula: one starting with = + - or a control
#: character, or with @ unless it is a plain reference row's name (``@truth``, ``@shortcut-time``)
_FORMULA = re.compile(r"[=+\-\t\r]|@(?![A-Za-z0-9-]*$)")


def csv_cell(value: Any) -> Any:
    """A per-run table value as a CSV cell: empty for no value, ``true``/``false``, numbers as
    Python writes them, and text a spreadsheet would run as a formula quoted with a leading
    ``'`` (a submitted record's label or hyper-parameters are anyone's text)."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str) and _FORMULA.match(value):
        return "'" + value
    return value


def runs_csv(records: list[dict], keys=None) -> str:
    """The per-run table as CSV (:func:`csv_cell`)."""
    import csv
    import io
    columns, rows = run_table(records, keys)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for row in rows:
        w.writerow([csv_cell(v) for v in row])
    return buf.getvalue()


def runs_json(records: list[dict], keys=None) -> str:
    """The per-run table as a JSON list of objects (one per record, columns in order)."""
    columns, rows = run_table(records, keys)
    return json.dumps([dict(zip(columns, row)) for row in rows], indent=1,
                      allow_nan=False) + "\n"


def write_leaderboard(results: Path, out: Path, readme: Path | None = None,
                      variants: bool = False, keys=None, csv: Path | None = None,
                      json_out: Path | None = None,
                      warn: Callable[[str], None] | None = None) -> str:
    """Render from ``results`` into ``out`` (atomically); optionally refresh README's table and
    write the per-run table as CSV (``csv``) and JSON (``json_out``).  ``warn`` gets one line
    per incomplete entry.

    Nothing is written when a record is refused."""
    records = [rec for _, rec in load_records(results, variants, keys)]
    text, warnings = _board(records, keys)
    text += "\n"
    atomic_write(Path(out), text)
    if readme is not None:
        update_readme(Path(readme), text)
    if csv is not None:
        atomic_write(Path(csv), runs_csv(records, keys))
    if json_out is not None:
        atomic_write(Path(json_out), runs_json(records, keys))
    for line in warnings if warn else ():
        warn(line)
    return text


START, END = "<!-- leaderboard:start -->", "<!-- leaderboard:end -->"


def readme_block(leaderboard_text: str) -> str:
    """README's block: the headline table, then the certification section when there is one."""
    lines = leaderboard_text.split("\n")
    i = lines.index(HEADLINE_TITLE)
    j = next(k for k in range(i + 2, len(lines)) if not lines[k].startswith("|"))
    block = lines[i + 2:j]
    if CERTIFICATION_TITLE in lines:
        c = lines.index(CERTIFICATION_TITLE)
        end = next((k for k in range(c + 1, len(lines)) if lines[k].startswith("## ")), len(lines))
        block += ["", "### Certification", *lines[c + 1:end]]
        while block and not block[-1]:
            block.pop()
    return "\n".join(block)


def update_readme(readme: Path, leaderboard_text: str) -> None:
    text = readme.read_text()
    if START not in text or END not in text:
        raise LeaderboardError(f"{readme}: no {START} ... {END} block to fill")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    new = f"{head}{START}\n{readme_block(leaderboard_text)}\n{END}{tail}"
    atomic_write(readme, new)
