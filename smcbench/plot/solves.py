"""What solves what: on each challenge column, the share of the gap between the best paper
baseline and the ceiling that each method closes (the numbers: :func:`smcbench.analysis.
what_solves_what`).

* :func:`what_solves` — one panel per challenge column, one bar per method (mean gap closed),
  its 95 % t interval and each seed's value as a dot; 0 is the best paper baseline, 1 the
  ceiling.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import analysis
from .figures import figure, require_matplotlib, save, tab20

#: the gap-closed axis is clipped here (a method far below the baseline would flatten the rest)
XLIM = (-1.0, 1.25)


def what_solves(gaps: list[analysis.ChallengeGap], path: str | Path) -> Path:
    """Draw :func:`smcbench.analysis.what_solves_what`'s columns into one PNG at ``path``."""
    require_matplotlib()
    if not gaps:
        raise ValueError("what solves what: no challenge column has records")
    methods = sorted({r.method for g in gaps for r in g.rows if r.gap is not None})
    colour = dict(zip(methods, tab20(len(methods))))
    place = {m: len(methods) - 1 - i for i, m in enumerate(methods)}   # first method on top
    with figure((2.9 * len(gaps) + 1.6, 1.6 + 0.3 * max(1, len(methods)))) as fig:
        axes = fig.subplots(1, len(gaps), squeeze=False, sharey=True)[0]
        for ax, g in zip(axes, gaps):
            rows = [r for r in g.rows if r.gap is not None]
            for r in rows:
                yi = place[r.method]
                mean = float(np.clip(r.gap.mean, *XLIM))
                ax.barh(yi, mean, color=colour[r.method], height=0.6)
                if r.gap.half_width is not None:
                    ax.errorbar(mean, yi, xerr=r.gap.half_width, color="0.15", lw=1,
                                capsize=2)
                dots = np.clip(np.array(list(r.per_seed.values())), *XLIM)
                ax.plot(dots, np.full(len(dots), yi), "o", ms=2.5, color="0.15", alpha=0.7)
            ax.axvline(0.0, color="0.3", lw=1)
            ax.axvline(1.0, color="0.3", lw=1, ls="--")
            ax.set_xlim(*XLIM)
            ax.set_xlabel("gap closed (0 baseline, 1 ceiling)")
            base = (f"{g.baseline} {g.baseline_score.mean:.3f}" if g.baseline_score else "–")
            top = (f"{g.ceiling} {g.ceiling_score.mean:.3f}" if g.ceiling_score else "–")
            ax.set_title(f"{g.dataset} ({g.track}, {g.metric})\nbaseline: {base}\n"
                         f"ceiling: {top}", fontsize=8)
            if not rows:
                ax.text(0.5, 0.5, "no method beyond\nthe paper's", transform=ax.transAxes,
                        ha="center", va="center", color="0.4")
            ax.grid(True, axis="x", color="0.9", lw=0.6)
        axes[0].set_yticks([place[m] for m in methods], methods)
        axes[0].set_ylim(-0.7, max(len(methods), 1) - 0.3)
        fig.suptitle("What solves what: share of the gap between the best paper baseline and "
                     "the ceiling closed on each challenge (mean, 95 % t interval, seeds)")
        fig.tight_layout()
        return save(fig, path)


__all__ = ["what_solves", "XLIM"]
