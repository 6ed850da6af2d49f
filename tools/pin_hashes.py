"""Maintainers' tool: generate seeds 0-4 of every standard dataset and pin their content hashes.

    python tools/pin_hashes.py            # writes "content_sha256" into datasets/*.json

Run it when a world, a spec or the log layout changes (and bump the spec's version).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from smcbench.generate import generate
from smcbench.storage import instance_dir
from smcbench.spec import resolve, standard_names

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    for name in standard_names():
        path = ROOT / "datasets" / f"{name}.json"
        raw = json.loads(path.read_text())
        raw["content_sha256"] = {}
        spec = resolve(name)
        for seed in raw.get("evaluation", {}).get("seeds", [0, 1, 2, 3, 4]):
            folder = generate(spec, seed, out=instance_dir(spec, seed))
            raw["content_sha256"][str(seed)] = json.loads((folder / "manifest.json").read_text())["content_sha256"]
        path.write_text(json.dumps(raw, indent=2) + "\n")
        print(f"{name}: pinned {len(raw['content_sha256'])} seeds", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
