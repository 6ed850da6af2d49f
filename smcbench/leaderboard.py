"""The leaderboard: computed from result records alone, deterministically, never by hand.

``render(records)`` returns markdown: a headline table, one section per dataset and track
(methods ranked by ARI, or by visual-field accuracy on retina; reference rows marked), the
difficulty sweep, and a summary of mean ranks.  The same records give the same bytes.  Records
that cannot be trusted (malformed, edited, of another dataset version or content hash, missing a
metric, or whose signature does not verify) stop the rendering with a one-line
:class:`LeaderboardError` naming the file.  A row is ✓ verified only if its records come from
``--private-seed`` runs *and* carry a valid signature by a maintainer key published in
``smcbench/keys/maintainers.json`` (:mod:`smcbench.signing`).  Every string a record carries is
escaped (:func:`md_cell`): a record cannot add rows, links or HTML to the markdown.
"""
from __future__ import annotations

import re
import unicodedata
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from .records import RecordError, iter_records, validate
from .spec import SpecError, resolve, standard_names

#: metrics an ok record must carry, per world
REQUIRED_METRICS = {
    "wall": ("ari", "ami", "nll_nats", "bits_gained"),
    "objects": ("ari", "ami", "nll_nats", "bits_gained", "n_excluded"),
    "retina": ("visual_field_accuracy", "env_predictability_bits", "nll_nats", "bits_gained"),
}
BASELINE_ORDER = ("spectral", "markov", "modularity")
#: datasets of the headline table: the paper's three worlds, the noise control, the challenges
HEADLINE = ("wall", "objects", "retina", "retina-noise", "wall-lowdata", "wall-unknown-k",
            "objects-local", "objects-noisy", "retina-naive", "retina-naive-noise")
#: the track a headline column shows (default: known-k)
HEADLINE_TRACK = {"wall-unknown-k": "unknown-k"}
HEADLINE_TITLE = "## Headline (known-k track; wall-unknown-k: unknown-k track)"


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
    standard = set(standard_names())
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
                                   f"differs from the current version {spec.version!r}")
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
            world = spec.world
            missing = [m for m in REQUIRED_METRICS[world] if m not in rec["metrics"]]
            if missing:
                raise LeaderboardError(f"{path}: record lacks metric {missing[0]!r}")
            if world != "retina" and rec["metrics"]["ari"] is None:
                raise LeaderboardError(f"{path}: record lacks metric 'ari'")
        out.append((path, rec))
    return out


# -- aggregation -------------------------------------------------------------------------------
def _mean(vals):
    vals = [v for v in vals if v is not None]
    return float(np.mean(vals)) if vals else None


def _std(vals):
    vals = [v for v in vals if v is not None]
    return float(np.std(vals)) if vals else None


def _f(v, digits=3, signed=False):
    if v is None:
        return "–"
    return f"{v:+.{digits}f}" if signed else f"{v:.{digits}f}"


def _pm(vals, digits=3):
    m, s = _mean(vals), _std(vals)
    if m is None:
        return "–"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


#: what a row says about where its records come from
VERIFIED_MARK = " ✓ verified"
UNSIGNED_PRIVATE_MARK = " (private seed, unsigned)"


def _never(rec: dict) -> bool:
    return False


def verifier(records: Iterable[dict], keys=None) -> Callable[[dict], bool]:
    """Which records are verified: private-seed runs signed by a trusted key (``keys``, default
    the maintainers').  A signature that does not verify raises :class:`LeaderboardError`."""
    from .signing import keyring, verify_record
    ring, ok = None, set()
    for r in records:
        if "signature" not in r:
            continue
        ring = keyring(keys) if ring is None else ring
        where = (f"record {r['dataset'].get('name')} s{r.get('seed')} {r.get('track')} "
                 f"{r['method'].get('label')}")
        try:
            signer = verify_record(r, ring, where=where)
        except RecordError as exc:
            raise LeaderboardError(str(exc)) from None
        if signer is not None and r["dataset"].get("private_seed") is not None:
            ok.add(id(r))
    return (lambda r: id(r) in ok) if ok else _never


class Row:
    """One method (name + hyper-parameters; public, private-seed, or verified) on one dataset
    and track."""

    def __init__(self, recs: list[dict], verified: bool = False):
        self.recs = sorted(recs, key=lambda r: r["seed"])
        self.ok = [r for r in self.recs if r["status"] == "ok"]
        m = self.recs[0]["method"]
        self.name, self.label, self.params = m["name"], m["label"], m["params"]
        self.reference = bool(m.get("reference"))
        self.code = m.get("code", "")
        self.private = self.recs[0]["dataset"].get("private_seed") is not None
        self.verified = verified

    def metric(self, key):
        return [r["metrics"].get(key) for r in self.ok]

    def display(self) -> str:
        """The method as escaped markdown (a link to its code when that is a plain path)."""
        params = ", ".join(f"{k}={v}" for k, v in sorted(self.params.items()))
        base = md_cell(f"{self.label}" + (f" ({params})" if params else ""))
        if self.reference:
            return f"*{base}* (reference)"
        return f"[{base}]({self.code})" if plain_code_path(self.code) else base

    def title(self) -> str:
        """:meth:`display` with what the row's records are: ✓ verified, or unsigned private."""
        if self.verified:
            return self.display() + VERIFIED_MARK
        return self.display() + (UNSIGNED_PRIVATE_MARK if self.private else "")

    def sort_key(self, world: str):
        if world == "retina":
            return (-(_mean(self.metric("visual_field_accuracy")) or -1.0),
                    -(_mean(self.metric("bits_gained")) or -1e9), self.display())
        return (-(_mean(self.metric("ari")) if self.ok else -2.0), self.display())


def _rows(recs: Iterable[dict], verified: Callable[[dict], bool] = _never) -> list[Row]:
    """Rows of one section: a verified and an unverified record never share one."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in recs:
        key = (r["method"]["name"], repr(sorted(r["method"]["params"].items())),
               r["dataset"].get("private_seed") is not None, verified(r))
        groups[key].append(r)
    return [Row(v, verified=k[3]) for k, v in sorted(groups.items())]


def _sections(records: list[dict]) -> dict[tuple[str, str], list[dict]]:
    out: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in records:
        out[(r["dataset"]["name"], r["track"])].append(r)
    return dict(sorted(out.items(), key=lambda kv: (_dataset_order(kv[0][0]), kv[0][1])))


def _dataset_order(name: str):
    m = re.fullmatch(r"wall-sweep-([0-9.]+)", name)
    if m:
        return (2, float(m.group(1)), name)
    order = {n: i for i, n in enumerate(HEADLINE)}
    return (0 if name in order else 1, order.get(name, 99), name)


def _world(name: str) -> str:
    return resolve(name).world


def section_table(name: str, track: str, recs: list[dict],
                  verified: Callable[[dict], bool] = _never) -> tuple[list[str], list[Row]]:
    world = _world(name)
    rows = _rows(recs, verified)
    methods = sorted([r for r in rows if not r.reference], key=lambda r: r.sort_key(world))
    refs = sorted([r for r in rows if r.reference], key=lambda r: r.sort_key(world))
    if world == "retina":
        head = ["rank", "method", "VF accuracy", "leftover predictability (bits)", "NLL (nats)",
                "bits gained", "fit (s)", "peak MiB", "seeds", "smcbench", "date"]
    else:
        head = ["rank", "method", "ARI mean ± std", "ARI min", "AMI", "NLL (nats)",
                "bits gained", "fit (s)", "peak MiB", "seeds", "smcbench", "date"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i, row in enumerate(methods + refs):
        rank = "ref" if row.reference else str(i + 1)
        label = row.title()
        seeds = f"{len(row.ok)}" + (f" ({len(row.recs) - len(row.ok)} failed)"
                                    if len(row.ok) < len(row.recs) else "")
        fit = _mean([r["timing"].get("fit_s") for r in row.ok])
        mem = _mean([r["timing"].get("peak_memory_mb") for r in row.ok])
        versions = md_cell(", ".join(sorted({r["versions"]["smcbench"] for r in row.recs})))
        date = md_cell(max(r.get("date", "") for r in row.recs))
        common = [_f(_mean(row.metric("nll_nats"))), _f(_mean(row.metric("bits_gained")), signed=True),
                  _f(fit, 1), _f(mem, 0), seeds, versions, date]
        if world == "retina":
            cells = [rank, label, _pm(row.metric("visual_field_accuracy")),
                     _f(_mean(row.metric("env_predictability_bits")))] + common
        else:
            aris = [v for v in row.metric("ari") if v is not None]
            cells = [rank, label, _pm(aris), _f(min(aris) if aris else None),
                     _f(_mean(row.metric("ami")))] + common
        lines.append("| " + " | ".join(cells) + " |")
    return lines, methods


def render(records: list[dict], keys=None) -> str:
    """The whole leaderboard as markdown (deterministic for the same records and keys).

    ``keys``: the public keys whose signatures count (default: the maintainers' published keys).
    """
    sections = _sections(records)
    verified = verifier(records, keys)
    out = ["# smcbench leaderboard", "",
           "Generated by `smcbench leaderboard` from the result records in `results/`; do not edit "
           "by hand. `smcbench reproduce` regenerates the data, reruns what changed, and rewrites "
           "this file. Mean ± std over seeds; ARI on the test split against the hidden truth "
           "(objects: pure patches only); NLL of counterfactual queries in nats per query and bits "
           "per query gained over the marginal predictor; retina: visual-field map accuracy. "
           "Reference rows are computed by the evaluator: `@truth`, `@chance` (random labels), "
           "`@marginal` (one contingency). ✓ verified: records from `--private-seed` runs, each "
           "signed by a maintainer key listed in `smcbench/keys/maintainers.json`; private-seed "
           "records without such a signature are shown as (private seed, unsigned).", ""]
    out += [HEADLINE_TITLE, ""] + headline(records, verified) + [""]
    ranks: dict[str, list[int]] = defaultdict(list)
    for (name, track), recs in sections.items():
        lines, methods = section_table(name, track, recs, verified)
        if name.startswith("wall-sweep-"):
            continue
        out += [f"## {md_cell(name)} — {md_cell(track)}", ""] + lines + [""]
        for i, row in enumerate(methods):
            ranks[row.title()].append(i + 1)
    sweep = sweep_table(records, verified)
    if sweep:
        out += ["## Difficulty sweep (wall, known-k): ARI against p_env / p_motor", "",
                "The paper predicts that subgraphs can be found only while the environment changes "
                "less often than the motors (p_env / p_motor < 1).", ""] + sweep + [""]
        for (name, track), recs in sections.items():
            if name.startswith("wall-sweep-"):
                lines, methods = section_table(name, track, recs, verified)
                out += [f"### {md_cell(name)} — {md_cell(track)}", ""] + lines + [""]
                for i, row in enumerate(methods):
                    ranks[row.title()].append(i + 1)
    if ranks:
        out += ["## Summary: mean rank over datasets and tracks", "",
                "| method | mean rank | sections |", "|---|---|---|"]
        for label, rs in sorted(ranks.items(), key=lambda kv: (np.mean(kv[1]), kv[0])):
            out.append(f"| {label} | {np.mean(rs):.2f} | {len(rs)} |")
        out.append("")
    return "\n".join(out)


def headline(records: list[dict], verified: Callable[[dict], bool] = _never) -> list[str]:
    """Known-k ARI (retina: visual-field accuracy) per dataset and method: the README table.

    A dataset listed in ``HEADLINE_TRACK`` shows that track instead (wall-unknown-k: unknown-k).
    Verified records (``verified(rec)``) make their own rows, marked ✓.
    """
    names = [n for n in HEADLINE if any(r["dataset"]["name"] == n for r in records)]
    by = defaultdict(list)
    for r in records:
        name = r["dataset"]["name"]
        if (name in names and r["status"] == "ok"
                and r["track"] == HEADLINE_TRACK.get(name, "known-k")):
            by[(r["method"]["label"], r["method"].get("reference", False), verified(r))].append(r)
    methods = sorted(by, key=lambda m: (m[1], BASELINE_ORDER.index(m[0]) if m[0] in BASELINE_ORDER
                                        else 99, m[0], m[2]))
    head = ["method"] + [f"{n} {'VF acc' if n.startswith('retina') else 'ARI'}" for n in names]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in methods:
        cells = [(f"*{md_cell(m[0])}*" if m[1] else md_cell(m[0])) + (" ✓" if m[2] else "")]
        for n in names:
            key = "visual_field_accuracy" if n.startswith("retina") else "ari"
            vals = [r["metrics"].get(key) for r in by[m] if r["dataset"]["name"] == n]
            cells.append(_pm(vals))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def sweep_table(records: list[dict], verified: Callable[[dict], bool] = _never) -> list[str]:
    pts = defaultdict(lambda: defaultdict(list))
    ratios = set()
    for r in records:
        m = re.fullmatch(r"wall-sweep-([0-9.]+)", r["dataset"]["name"])
        if m and r["track"] == "known-k" and r["status"] == "ok":
            ratio = float(m.group(1))
            ratios.add(ratio)
            pts[(r["method"]["label"], verified(r))][ratio].append(r["metrics"]["ari"])
    if not ratios:
        return []
    cols = sorted(ratios)
    lines = ["| method | " + " | ".join(f"{c:g}" for c in cols) + " |", "|" + "---|" * (len(cols) + 1)]
    for key in sorted(pts, key=lambda m: (m[0].startswith("@"), m)):
        label = md_cell(key[0]) + (" ✓" if key[1] else "")
        lines.append(f"| {label} | " + " | ".join(_f(_mean(pts[key].get(c, []))) for c in cols) + " |")
    return lines


def write_leaderboard(results: Path, out: Path, readme: Path | None = None,
                      variants: bool = False, keys=None) -> str:
    """Render from ``results`` into ``out`` (atomically); optionally refresh README's table.

    Nothing is written when a record is refused."""
    import os
    text = render([rec for _, rec in load_records(results, variants, keys)], keys) + "\n"
    out = Path(out)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, out)
    if readme is not None:
        update_readme(Path(readme), text)
    return text


START, END = "<!-- leaderboard:start -->", "<!-- leaderboard:end -->"


def readme_block(leaderboard_text: str) -> str:
    lines = leaderboard_text.split("\n")
    i = lines.index(HEADLINE_TITLE)
    j = next(k for k in range(i + 2, len(lines)) if not lines[k].startswith("|"))
    return "\n".join(lines[i + 2:j])


def update_readme(readme: Path, leaderboard_text: str) -> None:
    import os
    text = readme.read_text()
    if START not in text or END not in text:
        raise LeaderboardError(f"{readme}: no {START} ... {END} block to fill")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    new = f"{head}{START}\n{readme_block(leaderboard_text)}\n{END}{tail}"
    tmp = readme.with_name(f".{readme.name}.{os.getpid()}.tmp")
    tmp.write_text(new)
    os.replace(tmp, readme)
