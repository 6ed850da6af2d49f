"""Maintainers' tool: generate the seeds of every standard dataset and pin their content hashes.

    python tools/pin_hashes.py [--workers N] [NAME ...]   # writes "content_sha256" into datasets/*.json

Run it when a world, a spec or the log layout changes (and bump the spec's version).  The
instances are generated N at a time (default: the machine's cores) into this machine's data
folder, where ``smcbench reproduce`` finds them afterwards.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from smcbench.generate import generate
from smcbench.storage import instance_dir
from smcbench.spec import resolve, standard_names

ROOT = Path(__file__).resolve().parents[1]


def _content(name: str, seed: int) -> str:
    spec = resolve(name)
    folder = generate(spec, seed, out=instance_dir(spec, seed))
    return json.loads((folder / "manifest.json").read_text())["content_sha256"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="datasets to pin (default: every standard one)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args(argv)
    names = args.names or standard_names()
    jobs = {}
    with ProcessPoolExecutor(max(1, args.workers)) as pool:
        for name in names:
            raw = json.loads((ROOT / "datasets" / f"{name}.json").read_text())
            for seed in raw.get("evaluation", {}).get("seeds", list(range(10))):
                jobs[name, seed] = pool.submit(_content, name, seed)
        for name in names:
            path = ROOT / "datasets" / f"{name}.json"
            raw = json.loads(path.read_text())
            raw["content_sha256"] = {str(s): f.result() for (n, s), f in jobs.items() if n == name}
            path.write_text(json.dumps(raw, indent=2) + "\n")
            print(f"{name}: pinned {len(raw['content_sha256'])} seeds", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
