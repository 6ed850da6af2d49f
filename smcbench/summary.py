"""Human-readable summaries: the table of standard datasets, an instance, one log file."""
from __future__ import annotations

import itertools
import json
from pathlib import Path

from .logs import LogReader
from .spec import resolve, standard_names
from .storage import read_manifest


def _k(spec, world) -> str:
    """Known-k of a dataset, or the range it is drawn from when it changes with the seed."""
    if spec.per_seed:
        keys = sorted(spec.per_seed)
        combos = itertools.product(*(spec.per_seed[k] for k in keys))
        ks = sorted({type(world).from_params({**spec.params, **dict(zip(keys, c))}).n_contingencies
                     for c in combos})
        return f"{ks[0]}-{ks[-1]} (per seed)"
    return str(world.n_contingencies)


def datasets_table() -> str:
    """One row per standard dataset: world, version, sizes, known-k, description."""
    rows = [("name", "world", "version", "train", "test", "k", "description")]
    for name in standard_names():
        spec = resolve(name)
        world = spec.make_world()
        unit = "steps" if spec.world == "wall" else "scenes"
        rows.append((name, spec.world, spec.version, f"{world.split_size('train')} {unit}",
                     f"{world.split_size('test')} {unit}", _k(spec, world),
                     spec.description))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r[:-1], widths)) + "  " + r[-1] for r in rows]
    return "\n".join(lines)


def instance_summary(folder: Path) -> str:
    m = read_manifest(folder)
    parts = [f"{m['dataset']} v{m['version']} seed {m['seed']}  content {m['content_sha256'][:16]}"]
    for split, info in sorted(m["splits"].items()):
        size = m["files"][f"{split}.mcap"]["bytes"]
        extra = f", {info['queries']} queries" if "queries" in info else ""
        episodes = f"{info['episodes']} episode" + ("" if info["episodes"] == 1 else "s")
        parts.append(f"  {split}: {info['steps']} steps in {episodes}{extra}, "
                     f"{size / 1e6:.1f} MB")
    return "\n".join(parts)


def log_info(path: Path, as_json: bool = False) -> str:
    r = LogReader(path)
    info = {"file": str(path), "library": r.library, "split": r.metadata.get("split"),
            "steps": r.n_steps(), "spec": r.spec(),
            "channels": {t: {"messages": r.message_counts.get(t, 0),
                             "columns": [c.to_json() for c in r.columns(t)]} for t in r.topics}}
    if as_json:
        return json.dumps(info, indent=2, sort_keys=True)
    lines = [f"{path}: smcbench log ({r.library}), split {info['split']}, {info['steps']} steps",
             f"  dataset {info['spec'].get('name')} v{info['spec'].get('version')} "
             f"world {info['spec'].get('world')}"]
    for t in r.topics:
        cols = ", ".join(f"{c.name}:{c.dtype}{list(c.shape) if c.shape else ''}" for c in r.columns(t))
        lines.append(f"  {t:<20} {r.message_counts.get(t, 0):>5} batches  {cols}")
    return "\n".join(lines)
