"""Plain-text descriptions the command line prints: the standard datasets, one generated
instance, one MCAP log, and the mean ± std of a set of result records.

Pure functions from data to text, apart from the command line so that tests and notebooks can
call them without argparse; the modules they read are imported inside them, so that importing
this module (and ``smcbench --help``) stays fast.
"""
from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any


def known_k(spec: Any, world: Any) -> str:
    """Known-k of a dataset, or the range it is drawn from when it changes with the seed."""
    if spec.per_seed:
        keys = sorted(spec.per_seed)
        combos = itertools.product(*(spec.per_seed[k] for k in keys))
        ks = sorted({type(world).from_params({**spec.params, **dict(zip(keys, c))}).n_contingencies
                     for c in combos})
        return f"{ks[0]}-{ks[-1]} (per seed)"
    return str(world.n_contingencies)


def datasets_table(results: Path | None = Path("results")) -> str:
    """One row per standard dataset: world, version, sizes, known-k, its certification mark
    (from the records of its current version under ``results``, if any), description."""
    from .certification import certificates_from_results, mark
    from .leaderboard import HEADLINE_TRACK
    from .spec import resolve, standard_names
    certs = certificates_from_results(results, HEADLINE_TRACK) if results is not None else {}
    rows = [("name", "world", "version", "train", "test", "k", "certification", "description")]
    for name in standard_names():
        spec = resolve(name)
        world = spec.make_world()
        unit = type(world).size_unit
        cert = certs.get(name)
        shown = mark(cert) if cert is not None or spec.role != "paper" else \
            "paper setting, not certified"
        rows.append((name, spec.world, spec.version, f"{world.split_size('train')} {unit}",
                     f"{world.split_size('test')} {unit}", known_k(spec, world), shown,
                     spec.description))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r[:-1], widths)) + "  " + r[-1]
                     for r in rows)


def instance_summary(folder: Path) -> str:
    """A generated instance in a few lines: name, seed, content hash, each split's size."""
    from .storage import read_manifest
    m = read_manifest(folder)
    parts = [f"{m['dataset']} v{m['version']} seed {m['seed']}  content {m['content_sha256'][:16]}"]
    for split, info in sorted(m["splits"].items()):
        size = m["files"][f"{split}.mcap"]["bytes"]
        extra = f", {info['queries']} queries" if "queries" in info else ""
        episodes = f"{info['episodes']} episode" + ("" if info["episodes"] == 1 else "s")
        parts.append(f"  {split}: {info['steps']} steps in {episodes}{extra}, "
                     f"{size / 1e6:.1f} MB")
    return "\n".join(parts)


def _profile(path: Path) -> str | None:
    """The MCAP header's profile, or None where the file has no readable header."""
    from mcap.reader import make_reader
    try:
        with open(path, "rb") as f:
            return make_reader(f).get_header().profile
    except Exception:   # the mcap library raises many kinds; the strict reader says which
        return None


def foreign_log_info(path: Path, as_json: bool = False) -> str:
    """An MCAP file smcbench did not write (a Foxglove export, a ROS 2 bag): its profile,
    library and channels, read by the mcap library with its CRC checks (a CRC of 0 means, as
    MCAP defines it, "not computed")."""
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        header, summary = reader.get_header(), reader.get_summary()
    if summary is None:
        raise ValueError(f"{path}: MCAP file has no summary section (truncated?)")
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    channels = {ch.topic: {"messages": int(counts.get(ch.id, 0)),
                           "schema": summary.schemas[ch.schema_id].name
                           if ch.schema_id in summary.schemas else "",
                           "encoding": ch.message_encoding}
                for ch in sorted(summary.channels.values(), key=lambda c: c.topic)}
    info = {"file": str(path), "profile": header.profile, "library": header.library,
            "channels": channels}
    if as_json:
        return json.dumps(info, indent=2, sort_keys=True)
    kind = f"profile {header.profile!r}" if header.profile else "no profile"
    lines = [f"{path}: MCAP file ({kind}, written by {header.library or 'an unknown library'}); "
             f"not an smcbench dataset log"]
    for topic, ch in channels.items():
        lines.append(f"  {topic:<20} {ch['messages']:>7} messages  {ch['schema']} "
                     f"({ch['encoding']})")
    return "\n".join(lines)


def log_info(path: Path, as_json: bool = False) -> str:
    """One MCAP log described: split, steps, spec, and each channel's batches and columns
    (an MCAP file of another profile: :func:`foreign_log_info`)."""
    from .logs import LogReader
    from .logs.writer import PROFILE
    profile = _profile(Path(path))
    if profile is not None and profile != PROFILE:
        return foreign_log_info(Path(path), as_json)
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


def _mean_std(values: list[float | None], digits: int = 3) -> str:
    import numpy as np
    vals = [v for v in values if v is not None]
    if not vals:
        return "-"
    if len(vals) == 1:
        return f"{vals[0]:.{digits}f}"
    return f"{np.mean(vals):.{digits}f} ± {np.std(vals):.{digits}f}"


def summary_table(records: list[dict]) -> str:
    """Mean ± std over seeds per (dataset, track, method) of the main metrics."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault((r["dataset"]["name"], r["track"], r["method"]["label"]), []).append(r)
    head = ("dataset", "track", "method", "seeds", "ARI", "AMI", "NLL nats", "bits gained",
            "VF acc", "fit s", "errors")
    rows = [head]
    for (ds, track, label), recs in sorted(groups.items()):
        ok = [r for r in recs if r["status"] == "ok"]
        get = lambda key: [r["metrics"].get(key) for r in ok]  # noqa: E731
        rows.append((ds, track, label, str(len(recs)), _mean_std(get("ari")), _mean_std(get("ami")),
                     _mean_std(get("nll_nats")), _mean_std(get("bits_gained")),
                     _mean_std(get("visual_field_accuracy")),
                     _mean_std([r["timing"].get("fit_s") for r in ok], 1),
                     str(len(recs) - len(ok))))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)
