"""Shared fixtures: small versions of the standard specs and an isolated data folder."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: the standard specs shrunk with overrides, so that tests stay fast
SMALL = {
    "wall": {"train_steps": 6000, "test_steps": 3000, "episode_steps": 1500, "n_queries": 800},
    "objects": {"grid": 30, "object_size": 9, "min_gap": 2, "train_scenes": 25, "test_scenes": 6,
                "n_queries": 400},
    "retina": {"train_scenes": 12, "test_scenes": 5, "saccades_per_scene": 30, "n_queries": 300},
    "retina-noise": {"train_scenes": 12, "test_scenes": 5, "saccades_per_scene": 30,
                     "n_queries": 300},
}


@pytest.fixture(autouse=True)
def _isolated_data(tmp_path_factory, monkeypatch):
    """Never touch the user's ~/.cache/smcbench from tests."""
    monkeypatch.setenv("SMCBENCH_DATA", str(tmp_path_factory.getbasetemp() / "data"))


@pytest.fixture(scope="session")
def small_instances(tmp_path_factory):
    """One generated small instance per world (seed 0), shared by the session's tests."""
    from smcbench.generate import generate
    from smcbench.spec import resolve

    root = tmp_path_factory.mktemp("instances")
    out = {}
    for name, params in SMALL.items():
        spec = resolve(name, params)
        out[name] = generate(spec, 0, out=root / name)
    return out


def run_main(capsys, *args: str) -> tuple[int, str, str]:
    """Run ``smcbench.cli.main`` in this process; return (exit code, stdout, stderr)."""
    from smcbench.cli import main
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def run_cli(*args: str, env: dict | None = None):
    """Run ``python -m smcbench.cli`` in a subprocess; return the CompletedProcess."""
    import subprocess
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "smcbench.cli", *args], capture_output=True,
                          text=True, env=e, timeout=600)
