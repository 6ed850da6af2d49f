"""Tables of REPORT.md from results/: per seed and mean ± 95 % t half-width over seeds.

Usage: python summarize.py   (writes results/tables.md, and README.md from REPORT.template.md)
"""
from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy import stats

ROOT = Path(__file__).resolve().parent / "results"


def ci(values: list[float]) -> str:
    v = np.asarray([x for x in values if x is not None], float)
    if len(v) == 0:
        return "—"
    if len(v) == 1:
        return f"{v[0]:.3f}"
    h = stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v))
    return f"{v.mean():.3f} ± {h:.3f}"


def fmt(x) -> str:
    return "—" if x is None else f"{x:.3f}"


def table(files: list[Path], keys: list[str], title: str) -> str:
    per: dict[str, dict[int, dict]] = defaultdict(dict)
    for f in files:
        r = json.loads(f.read_text())
        for row, m in r["rows"].items():
            per[row][r["seed"]] = m
    seeds = sorted({s for d in per.values() for s in d})
    lines = [f"### {title}", ""]
    for key in keys:
        lines += [f"{key}:", "", "| method | " + " | ".join(f"seed {s}" for s in seeds) + " | mean ± 95 % |",
                  "|---|" + "---|" * (len(seeds) + 1)]
        for row, d in per.items():
            vals = [d.get(s, {}).get(key) for s in seeds]
            if all(v is None for v in vals):
                continue
            lines.append(f"| {row} | " + " | ".join(fmt(v) for v in vals) + f" | {ci(vals)} |")
        lines.append("")
    return "\n".join(lines)


TRANSITION = ("spectral", "markov", "modularity", "lag20-spectral-K1000", "sticky-hmm-K1000")


def certification(files: list[Path], key: str, bits: str, title: str) -> str:
    """Per seed: the best shortcut, the best transition method, the bound, and the margins."""
    lines = [f"certification check, {title} ({key}; bits: {bits}):", "",
             "| seed | best shortcut | best transition method | bound | ARI margin | bits margin |",
             "|---|---|---|---|---|---|"]
    for f in files:
        r = json.loads(f.read_text())
        rows = r["rows"]
        sc = {k: v for k, v in rows.items() if k.startswith("@shortcut")}
        tr = {k: v for k, v in rows.items() if k in TRANSITION}
        if not sc or not tr:
            continue
        bs = max(sc, key=lambda k: sc[k][key] if sc[k][key] is not None else -9)
        bt = max(tr, key=lambda k: tr[k][key])
        bsb = max(sc, key=lambda k: sc[k][bits])
        btb = max(tr, key=lambda k: tr[k][bits])
        bound = rows.get("@bound-single-reading", {}).get(key)
        lines.append(f"| {r['seed']} | {bs} {sc[bs][key]:.3f} (bits: {bsb} {sc[bsb][bits]:.2f}) | "
                     f"{bt} {tr[bt][key]:.3f} (bits: {btb} {tr[btb][bits]:.2f}) | {fmt(bound)} | "
                     f"{tr[bt][key] - sc[bs][key]:.3f} | {tr[btb][bits] - sc[bsb][bits]:.2f} |")
    return "\n".join(lines) + "\n"


def leak_table() -> str:
    """The share of queries whose answer is in the test observations, per dataset and seed."""
    lines = ["| dataset | seed | lookup hit rate | lookup argmax right | lookup bits | @truth bits | "
             "wall: a same-segment reading within 0.01 rad | … in the answer's bin |",
             "|---|---|---|---|---|---|---|---|"]
    for f in sorted((ROOT / "std").glob("*_s*.json")):
        r = json.loads(f.read_text())
        lk, tr, lp = r.get("leak", {}), r["rows"].get("@truth", {}), r["rows"].get("@shortcut-lookup", {})
        lines.append(f"| {r['dataset']} | {r['seed']} | {fmt(lp.get('lookup_hit'))} | "
                     f"{fmt(lp.get('lookup_argmax_right'))} | {fmt(lp.get('bits_gained'))} | "
                     f"{fmt(tr.get('bits_gained'))} | {fmt(lk.get('leak_near_reading'))} | "
                     f"{fmt(lk.get('leak_same_bin'))} |")
    return "\n".join(lines) + "\n"


def bound_sweep() -> str:
    g = ROOT / "bound_sweep.json"
    if not g.exists():
        return ""
    rows = json.loads(g.read_text())
    by: dict = defaultdict(list)
    for r in rows:
        by[(r["relief_sd"], r["noise_sd"])].append(r["bound_ari"])
    lines = ["| relief_sd | noise_sd | single-reading bound ARI (seeds 0–2) |", "|---|---|---|"]
    for (a, b), v in sorted(by.items()):
        lines.append(f"| {a} | {b} | {ci(v)} ({', '.join(f'{x:.3f}' for x in v)}) |")
    return "\n".join(lines) + "\n"


def sections() -> dict[str, str]:
    """The report's tables by placeholder name."""
    wall, std = [], []
    for setting in ("flat", "relief", "relief-noise0.003", "relief-noise", "relief-noise0.02", "sweep0-1"):
        files = sorted((ROOT / "wall").glob(f"{setting}_s*.json"))
        if files:
            wall.append(table(files, ["ari", "bits"], f"wall setting `{setting}` (`wall_measure.py {setting} 0 1 2`)"))
            wall.append(certification(files, "ari", "bits", f"wall setting `{setting}`"))
    bs = bound_sweep()
    if bs:
        wall.append("### single-reading bound vs sensor noise (`bound_sweep.py`, relief_scale 0.15)\n\n" + bs)
    for ds in ("wall", "objects", "retina", "retina-noise"):
        files = sorted((ROOT / "std").glob(f"{ds}_s*.json"))
        if not files:
            continue
        keys = {"wall": ["ari", "bits_gained"],
                "objects": ["ari", "balanced_headline", "bits_gained"],
                "retina": ["visual_field_accuracy", "bits_gained"],
                "retina-noise": ["visual_field_accuracy", "bits_gained"]}[ds]
        std.append(table(files, keys, f"today's `{ds}`, today's scorer (`std_measure.py {ds} 0 1 2`)"))
    obj = sorted((ROOT / "std").glob("objects_s*.json"))
    objects = table(obj, ["balanced_accuracy", "ari_object_steps", "balanced_headline"],
                    "objects, proposed class-balanced scores (`std_measure.py objects 0 1 2`)") if obj else ""
    retina = ""
    g = ROOT / "retina_graded.json"
    if g.exists():
        rows = json.loads(g.read_text())
        keys = [k for k in rows[0] if k not in ("kind", "seed")]
        lines = ["(`retina_graded.py 0 1 2`)", "", "| scenes | " + " | ".join(keys) + " |",
                 "|---|" + "---|" * len(keys)]
        for kind in ("squares", "noise"):
            sel = [r for r in rows if r["kind"] == kind]
            lines.append(f"| {kind} (seeds {','.join(str(r['seed']) for r in sel)}) | "
                         + " | ".join(ci([r[k] for r in sel]) for k in keys) + " |")
        retina = "\n".join(lines) + "\n"
    return {"TABLES_WALL": "\n".join(wall), "TABLES_STD": "\n".join(std), "TABLE_OBJECTS": objects,
            "TABLE_RETINA": retina, "LEAK_TABLE": "(`std_measure.py`, lookup = `shortcuts.lookup`)\n\n" + leak_table()}


def main() -> None:
    """Write results/tables.md and fill REPORT.template.md's placeholders into README.md."""
    sec = sections()
    (ROOT / "tables.md").write_text("\n\n".join(sec.values()))
    tpl = (ROOT.parent / "REPORT.template.md").read_text()
    for key, text in sec.items():
        tpl = tpl.replace(key, text)
    (ROOT.parent / "README.md").write_text(tpl)


if __name__ == "__main__":
    main()
