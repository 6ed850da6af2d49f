"""Figures of the redesigned wall's reading curves (seed 0): curves_default.png, curves_scale0.3.png.

Usage: python plot_curves.py   (left: every wall's noise-free curve; right: train readings
coloured by the true wall).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import reliefwall  # noqa: E402

reliefwall.install()
from smcbench.dataset import in_memory  # noqa: E402
from smcbench.spec import resolve  # noqa: E402

HERE = Path(__file__).resolve().parent
#: (overrides, tag) of each figure curves_<tag>.png
FIGURES = [({}, "default"), ({"relief_scale": 0.3}, "scale0.3")]


def plot(extra: Mapping[str, Any], tag: str, out_dir: Path = HERE) -> Path:
    """Draw one figure of the relief wall with overrides ``extra``; return its path."""
    ds = in_memory(resolve("wall", dict(extra)), 0)
    setup = ds.truth("train").setup
    th = np.linspace(-np.pi / 4, np.pi / 4, 400)
    c = ds.world.curves(setup, th)
    tr = ds.observations("train")
    w = ds.truth("train").steps["wall"]
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    ax[0].plot(th, c)
    ax[0].set_title(f"reading curves ({tag})")
    ax[0].set_xlabel("theta")
    sel = np.arange(0, len(tr), 10)
    ax[1].scatter(tr.motor[sel, 0], tr.sensor[sel, 0], c=w[sel], s=0.3, cmap="tab20")
    ax[1].set_title("train readings, coloured by wall")
    path = Path(out_dir) / f"curves_{tag}.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


if __name__ == "__main__":
    for extra, tag in FIGURES:
        plot(extra, tag)
