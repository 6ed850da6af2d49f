"""Certification: is a dataset's score out of reach of methods that cannot discover
contingencies?

A dataset is *certified* when, on every seed, the best shortcut (the highest ``@shortcut-*``
row, :mod:`smcbench.shortcuts`, ``@shortcut-static-best`` among them: the best static
candidate on the test truth, whose record also carries the highest bits gained of any
candidate, ``bits_gained.best`` in its summary) stays at least :data:`HEADLINE_MARGIN` below the best method
of the table that uses the sensorimotor structure (a baseline or a submission, never a
reference row) in the dataset's headline metric, and gains at least :data:`BITS_MARGIN` bits
per query less than it in prediction, and never more bits than ``@truth``.  On a ``challenge`` dataset, where that method is meant to
fail, the margins are measured against the dataset's upper-bound rows instead:
``@bound-single-reading`` (else ``@truth``) for the headline, ``@simulator`` (else ``@truth``)
for bits.  A ``paper`` dataset keeps the paper's exact settings and is never certified.

Computed from result records alone (public seeds, the track the headline table shows), like the
leaderboard, which prints :func:`certification_lines` and the marks (:func:`mark`).
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

#: how far below the best method the best shortcut must stay: headline metric, bits per query
HEADLINE_MARGIN = 0.3
BITS_MARGIN = 0.5
SHORTCUT_PREFIX = "@shortcut-"
#: the upper-bound rows of a challenge dataset, in order of preference
HEADLINE_BOUNDS = ("@bound-single-reading", "@truth")
BITS_BOUNDS = ("@simulator", "@truth")

CERTIFIED, UNCERTIFIED, PAPER, INCOMPLETE = "certified", "uncertified", "paper", "incomplete"
#: the marks, in words: ✓ is the leaderboard's mark of a verified (maintainer-signed) row only
MARKS = {CERTIFIED: "certified", UNCERTIFIED: "uncertified",
         PAPER: "paper setting, not certified", INCOMPLETE: "– not checked"}


@dataclass(frozen=True)
class Best:
    """The best row of one kind on one seed: its label and value (None: no such row)."""

    label: str | None
    value: float | None


@dataclass(frozen=True)
class SeedCheck:
    """One seed's comparison: the reference side (best method or bound) against the best
    shortcut, in the headline metric and in bits."""

    seed: int
    method: Best
    shortcut: Best
    method_bits: Best
    shortcut_bits: Best
    #: ``@truth``'s bits on this seed: no shortcut may gain more than the truth's own labels
    truth_bits: Best = Best(None, None)

    @property
    def above_truth(self) -> bool:
        """Whether the best shortcut gains more bits than ``@truth`` (then bits would reward
        something other than the contingencies, whatever the margins say)."""
        return (self.truth_bits.value is not None and self.shortcut_bits.value is not None
                and self.shortcut_bits.value > self.truth_bits.value + 1e-12)

    @property
    def headline_margin(self) -> float | None:
        if self.method.value is None or self.shortcut.value is None:
            return None
        return self.method.value - self.shortcut.value

    @property
    def bits_margin(self) -> float | None:
        if self.method_bits.value is None or self.shortcut_bits.value is None:
            return None
        return self.method_bits.value - self.shortcut_bits.value

    @property
    def complete(self) -> bool:
        return self.headline_margin is not None and self.bits_margin is not None

    @property
    def passed(self) -> bool:
        return (self.complete and self.headline_margin >= HEADLINE_MARGIN - 1e-12
                and self.bits_margin >= BITS_MARGIN - 1e-12 and not self.above_truth)

    @property
    def beaten_by(self) -> list[str]:
        """The shortcuts that come too close on this seed (headline, then bits)."""
        out = []
        if self.headline_margin is not None and self.headline_margin < HEADLINE_MARGIN - 1e-12:
            out.append(self.shortcut.label)
        if (self.bits_margin is not None and self.bits_margin < BITS_MARGIN - 1e-12) \
                or self.above_truth:
            out.append(self.shortcut_bits.label)
        return list(dict.fromkeys(s for s in out if s))


@dataclass(frozen=True)
class Certificate:
    """A dataset's certification: its status, what it was measured against, per seed."""

    dataset: str
    role: str
    track: str
    headline: str
    against: str
    status: str
    seeds: list[SeedCheck] = field(default_factory=list)

    @property
    def beaten_by(self) -> list[str]:
        """Every shortcut that comes too close on some seed, in order of first appearance."""
        out: list[str] = []
        for s in self.seeds:
            for b in s.beaten_by:
                if b not in out:
                    out.append(b)
        return out

    @property
    def mark(self) -> str:
        return mark(self)


def mark(cert: Certificate | None) -> str:
    """The short mark of a certificate (``certified``, ``uncertified (@shortcut-x)``...)."""
    if cert is None:
        return MARKS[INCOMPLETE]
    if cert.status == UNCERTIFIED and cert.beaten_by:
        return f"{MARKS[UNCERTIFIED]} ({', '.join(cert.beaten_by)})"
    return MARKS[cert.status]


def _best(recs: list[Any], key: str) -> Best:
    vals = [(r.metric(key), r.method.label) for r in recs if r.metric(key) is not None]
    if not vals:
        return Best(None, None)
    value, label = max(vals, key=lambda v: (v[0], v[1]))
    return Best(label, float(value))


#: what a shortcut record's summary may add to a metric: the best of its candidates
ENVELOPE = {"bits_gained": "bits_gained.best"}


def shortcut_value(rec: Any, key: str) -> float | None:
    """A shortcut record's value of metric ``key``: the larger of the metric and of the best
    candidate's value its summary reports (``@shortcut-static-best``'s bits envelope)."""
    vals = [rec.metric(key)]
    summary = (getattr(rec, "raw", None) or {}).get("summary") or {}
    if key in ENVELOPE:
        vals.append(summary.get(ENVELOPE[key]))
    vals = [float(v) for v in vals
            if isinstance(v, (int, float)) and not isinstance(v, bool) and v == v]
    return max(vals) if vals else None


def _best_shortcut(recs: list[Any], key: str) -> Best:
    vals = [(v, r.method.label) for r in recs if (v := shortcut_value(r, key)) is not None]
    if not vals:
        return Best(None, None)
    value, label = max(vals, key=lambda v: (v[0], v[1]))
    return Best(label, float(value))


def _bound(recs: list[Any], names: tuple[str, ...], key: str) -> Best:
    for name in names:
        got = [r for r in recs if r.method.name == name]
        if got:
            return _best(got, key)
    return Best(None, None)


def certify(name: str, role: str, headline: str, track: str, records: Iterable[Any]) -> Certificate:
    """The certificate of dataset ``name`` from its records (typed, any dataset and track: those
    of other datasets, other tracks, failed runs and private seeds are ignored)."""
    recs = [r for r in records if r.dataset.name == name and r.track == track and r.ok
            and not r.dataset.private]
    challenge = role == "challenge"
    against = "upper bound" if challenge else "best method"
    if role == "paper":
        return Certificate(name, role, track, headline, against, PAPER)
    by_seed: dict[int, list[Any]] = defaultdict(list)
    for r in recs:
        by_seed[r.seed].append(r)
    checks = []
    for seed in sorted(by_seed):
        rs = by_seed[seed]
        cuts = [r for r in rs if r.method.name.startswith(SHORTCUT_PREFIX)]
        if challenge:
            side, side_bits = _bound(rs, HEADLINE_BOUNDS, headline), _bound(rs, BITS_BOUNDS,
                                                                             "bits_gained")
        else:
            methods = [r for r in rs if not r.method.reference]
            side, side_bits = _best(methods, headline), _best(methods, "bits_gained")
        checks.append(SeedCheck(seed, side, _best_shortcut(cuts, headline), side_bits,
                                _best_shortcut(cuts, "bits_gained"),
                                _bound(rs, ("@truth",), "bits_gained")))
    if not checks or not all(c.complete for c in checks):
        status = INCOMPLETE
    else:
        status = CERTIFIED if all(c.passed for c in checks) else UNCERTIFIED
    return Certificate(name, role, track, headline, against, status, checks)


def certificates(records: Iterable[Any], track_of: Mapping[str, str],
                 names: Iterable[str] | None = None) -> dict[str, Certificate]:
    """Certificates of the datasets ``names`` (default: every dataset with a record), each on
    its headline track (``track_of``, default known-k)."""
    from .records import Record
    from .spec import resolve
    from .worlds import WORLDS
    recs = [r if isinstance(r, Record) else Record.from_dict(r) for r in records]
    if names is None:
        names = sorted({r.dataset.name for r in recs})
    out = {}
    for n in names:
        spec = resolve(n)
        out[n] = certify(n, spec.role, WORLDS[spec.world].headline,
                         track_of.get(n, "known-k"), recs)
    return out


def _fmt(b: Best, signed: bool = False) -> str:
    if b.value is None:
        return "–"
    return f"{b.label} {b.value:+.3f}" if signed else f"{b.label} {b.value:.3f}"


def _margin(v: float | None, signed: bool = False) -> str:
    return "–" if v is None else (f"{v:+.2f}" if signed else f"{v:.3f}")


def certification_lines(certs: Mapping[str, Certificate],
                        escape=lambda s: s) -> list[str]:
    """The certification table: one row per dataset and seed (best method or bound, best
    shortcut and which, both margins, the mark), then the uncertified datasets with the
    shortcut that beats them."""
    lines = ["| dataset | role | seed | measured against | best shortcut | headline margin | "
             "bits: against | bits: best shortcut | bits margin | mark |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, c in certs.items():
        if c.status == PAPER or not c.seeds:
            lines.append(f"| {escape(name)} | {c.role} | – | – | – | – | – | – | – | {mark(c)} |")
            continue
        for s in c.seeds:
            ok = "pass" if s.passed else ("fail" if s.complete else "–")
            lines.append(
                f"| {escape(name)} | {c.role} | {s.seed} | {escape(_fmt(s.method))} | "
                f"{escape(_fmt(s.shortcut))} | {_margin(s.headline_margin)} | "
                f"{escape(_fmt(s.method_bits, True))} | {escape(_fmt(s.shortcut_bits, True))} | "
                f"{_margin(s.bits_margin, True)} | {ok} |")
    failing = [c for c in certs.values() if c.status == UNCERTIFIED]
    if failing:
        lines += ["", "Uncertified: " + "; ".join(
            f"{escape(c.dataset)} (beaten by {escape(', '.join(c.beaten_by))}"
            + (f"; a shortcut gains more bits than `@truth` on seed(s) "
               f"{', '.join(str(x.seed) for x in c.seeds if x.above_truth)}"
               if any(x.above_truth for x in c.seeds) else "") + ")"
            for c in failing) + "."]
    return lines


CERTIFICATION_TEXT = (
    f"A dataset is certified when, on every seed, the best shortcut (`@shortcut-*`: "
    f"methods that by construction cannot discover contingencies, and "
    f"`@shortcut-static-best`, the best of the static candidates on the test truth, "
    f"in either measure) stays at least "
    f"{HEADLINE_MARGIN} below the best method of its table that uses the sensorimotor structure "
    f"(a baseline or a submission) in the headline metric, and gains at least {BITS_MARGIN} "
    f"bits per query less than it; on a challenge dataset the margins are measured against its "
    f"upper-bound rows (`@bound-single-reading`, else `@truth`, for the headline; `@simulator`, "
    f"else `@truth`, for bits); on any dataset no shortcut may gain more bits than `@truth` "
    f"(else bits reward something other than the contingencies). Paper datasets keep the "
    f"paper's exact settings and are not certified. Track: the headline table's.")


def certificates_from_results(results: Path, track_of: Mapping[str, str]) -> dict[str, Certificate]:
    """Certificates from the records under ``results`` that are of the current dataset
    versions (others, and unreadable files, are skipped: this only informs a listing)."""
    from .records import Record, iter_records
    from .spec import SpecError, resolve
    recs, versions = [], {}
    results = Path(results)
    if not results.is_dir():
        return {}
    try:
        items = list(iter_records(results))
    except Exception:                    # a listing never fails on a bad results folder
        return {}
    for _, raw in items:
        try:
            r = Record.from_dict(raw)
            if r.dataset.name not in versions:
                versions[r.dataset.name] = resolve(r.dataset.name).version
        except (SpecError, ValueError, KeyError, TypeError):
            continue
        if str(r.dataset.version) == versions[r.dataset.name] and not r.dataset.overrides:
            recs.append(r)
    return certificates(recs, track_of)
