"""What solves what: on each challenge column, the share of the gap between the best paper
baseline and the ceiling that each method closes (the numbers: :func:`smcbench.analysis.
what_solves_what`).

* :func:`what_solves` — one panel per challenge column, one bar per method (mean gap closed),
  its 95 % t interval and each seed's value as a dot; 0 is the best paper baseline, 1 the
  ceiling; with the difficulty sweep (:func:`smcbench.analysis.sweep_gaps`), a last panel
  draws each method's gap closed against p_env / p_motor.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import analysis
from .figures import figure, require_matplotlib, save, tab20

#: the gap-closed axis is clipped here (a method far below the baseline would flatten the rest)
XLIM = (-1.0, 1.25)


def what_solves(gaps: list[analysis.ChallengeGap], path: str | Path,
                sweep: list[analysis.ChallengeGap] | None = None) -> Path:
    """Draw :func:`smcbench.analysis.what_solves_what`'s columns (and, if given, the
    difficulty sweep's :func:`smcbench.analysis.sweep_gaps`) into one PNG at ``path``."""
    require_matplotlib()
    if not gaps:
        raise ValueError("what solves what: no challenge column has records")
    sweep = [g for g in (sweep or []) if g.rows]
    methods = sorted({r.method for g in gaps + sweep for r in g.rows if r.gap is not None})
    colour = dict(zip(methods, tab20(len(methods))))
    place = {m: len(methods) - 1 - i for i, m in enumerate(methods)}   # first method on top
    widths = [2.9] * len(gaps) + ([4.2] if sweep else [])
    with figure((sum(widths) + 1.6, max(3.2, 1.6 + 0.3 * max(1, len(methods))))) as fig:
        grid = fig.add_gridspec(1, len(widths), width_ratios=widths)
        axes = [fig.add_subplot(grid[0, 0])]
        axes += [fig.add_subplot(grid[0, i], sharey=axes[0]) for i in range(1, len(gaps))]
        for ax in axes[1:]:
            ax.tick_params(labelleft=False)
        if sweep:
            _sweep_panel(fig.add_subplot(grid[0, len(gaps)]), sweep, colour)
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


def _sweep_panel(ax, sweep: list[analysis.ChallengeGap], colour: dict) -> None:
    """Gap closed against R = p_env / p_motor: a line per method (mean, 95 % t interval),
    each point where the method has a run of its own (a method that fell back has none)."""
    ratios = {g.dataset: analysis.sweep_ratio(g.dataset) for g in sweep}
    for m in sorted({r.method for g in sweep for r in g.rows if r.gap is not None}):
        pts = [(ratios[g.dataset], r.gap) for g in sweep for r in g.rows
               if r.method == m and r.gap is not None]
        x = np.array([p[0] for p in pts])
        y = np.clip([p[1].mean for p in pts], *XLIM)
        err = [p[1].half_width or 0.0 for p in pts]
        ax.errorbar(x, y, yerr=err, color=colour[m], marker="o", ms=3.5, lw=1.3, capsize=2,
                    label=m)
    ax.axhline(0.0, color="0.3", lw=1)
    ax.axhline(1.0, color="0.3", lw=1, ls="--")
    ax.axvline(1.0, color="0.2", ls=":", lw=1)
    ax.set_xscale("log")
    ax.set_ylim(*XLIM)
    ax.set_xlabel(r"difficulty sweep: $p_\mathrm{env} / p_\mathrm{motor}$ (log scale)")
    ax.set_ylabel("gap closed (0 baseline, 1 ceiling)")
    ceilings = ", ".join(sorted({g.ceiling or "–" for g in sweep}))
    ax.set_title("difficulty sweep wall-sweep-R (known-k, ARI)\n"
                 f"baseline: the best paper baseline at each R\nceiling: {ceilings}", fontsize=8)
    ax.grid(True, color="0.9", lw=0.6)
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(0.01, 0.86), frameon=False)


__all__ = ["what_solves", "XLIM"]
