"""The paper's figures, from fitted methods, datasets and result records.

* :func:`transition_matrix` — a fitted method's ``T`` with states ordered by subgraph (Fig. 1d/2d).
* :func:`wall_manifold` — the wall's (theta, distance) manifold coloured by subgraph (Fig. 1b/1d).
* :func:`objects_scene` — a scene's elements with the subgraph under each sensor position, beside
  the true object map.
* :func:`retina_slices` — ``P(X^b_l | dM_q, X^a_k)`` per saccade, squares and noise (Fig. 3b/3d).
* :func:`difficulty_sweep` — ARI against ``p_env / p_motor`` over the ``wall-sweep-R`` records.
* :func:`plot_all` — all of them with the Spectral baseline.

The numbers come from :mod:`smcbench.analysis`; this module only draws them.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
import scipy.sparse as sp

from .. import analysis
from ..dataset import load
from ..methods import resolve_class
from ..worlds import WORLDS, World
from .figures import (class_names, figure, method_name, object_colour, object_rgba,
                      require_matplotlib, save, tab20)

if TYPE_CHECKING:
    from .. import Dataset, Observations


def _colour_bar_label(world: str | None) -> str:
    """The colour-bar label of a transition matrix fitted on the world named ``world``."""
    return WORLDS[world].transition_label if world in WORLDS else World.transition_label


# -- 1. the transition matrix ------------------------------------------------------------------
def transition_matrix(method: Any, path: str | Path, max_states: int | None = None, *,
                      title: str | None = None) -> Path:
    """Draw a fitted method's ``transition_matrix_`` with states grouped by ``partition_``.

    Rows and columns are sorted by subgraph (inside one, by reverse Cuthill-McKee), thin lines
    separate the subgraph blocks, the colour scale is logarithmic and empty entries are white.
    ``max_states`` keeps that many states, evenly spread over the ordering (a thumbnail).
    """
    require_matplotlib()
    from matplotlib.colors import LogNorm
    import matplotlib
    if not hasattr(method, "transition_matrix_") or not hasattr(method, "partition_"):
        raise ValueError("transition_matrix needs a fitted method with transition_matrix_ "
                         "and partition_")
    T = sp.csr_matrix(method.transition_matrix_, dtype=np.float64)
    part = np.asarray(method.partition_, dtype=np.int64).ravel()
    n = T.shape[0]
    if T.shape != (n, n) or len(part) != n:
        raise ValueError(f"transition_matrix_ {T.shape} and partition_ ({len(part)},) disagree")
    dense = T.toarray() if n <= 6000 else None          # 6000^2 float64 = 288 MB at most
    order = analysis.subgraph_order(T, part, dense)
    if max_states is not None and n > max_states:
        keep = np.unique(np.linspace(0, n - 1, int(max_states)).round().astype(np.int64))
        order = order[keep]
    M = dense[np.ix_(order, order)] if dense is not None else T[order][:, order].toarray()
    del dense
    p = part[order]
    positive = M[M > 0]
    vmax = float(positive.max()) if positive.size else 1.0
    vmin = float(max(positive.min(), vmax * 1e-4)) if positive.size else vmax * 1e-4
    if vmin >= vmax:
        vmin = vmax / 10
    masked = np.ma.masked_less_equal(M, 0)
    viridis = matplotlib.colormaps["viridis"]
    cmap = viridis.with_extremes(bad="white", under=viridis(0.0))
    bounds = np.flatnonzero(np.diff(p)) + 1                      # first index of each new block
    starts = np.concatenate([[0], bounds])
    ends = np.concatenate([bounds, [len(p)]])
    with figure((7.2, 6.2)) as fig:
        ax = fig.add_subplot(1, 1, 1)
        pooled, f = analysis.pool_matrix(masked.filled(0.0), 900)
        if f > 1:
            masked = np.ma.masked_less_equal(pooled, 0)
        m_side = len(p) if f == 1 else masked.shape[0] * f
        im = ax.imshow(masked, cmap=cmap, norm=LogNorm(vmin=vmin, vmax=vmax),
                       interpolation="nearest", aspect="equal", origin="upper",
                       extent=(-0.5, m_side - 0.5, m_side - 0.5, -0.5))
        ax.set_xlim(-0.5, len(p) - 0.5)
        ax.set_ylim(len(p) - 0.5, -0.5)
        for b in bounds:
            ax.axhline(b - 0.5, color="0.55", lw=0.5)
            ax.axvline(b - 0.5, color="0.55", lw=0.5)
        n_blocks = len(starts)
        if n_blocks <= 30:
            centres = (starts + ends - 1) / 2
            step = 1 if n_blocks <= 16 else 2
            ax.set_xticks(centres[::step], [str(g) for g in p[starts][::step]])
            ax.set_yticks(centres[::step], [str(g) for g in p[starts][::step]])
            ax.tick_params(length=0)
            ax.set_xlabel("state $q$ after, grouped by subgraph (subgraph id)")
            ax.set_ylabel("state $p$ before, grouped by subgraph (subgraph id)")
        else:
            ax.set_xlabel("state $q$ after, grouped by subgraph")
            ax.set_ylabel("state $p$ before, grouped by subgraph")
        cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03)
        world = getattr(method, "world_", None)
        cb.set_label(_colour_bar_label(world))
        shown = f"{len(p)} of {n} states" if len(p) < n else f"{n} states"
        ax.set_title(title or f"{method_name(method)}"
                     f"{' on ' + world if world else ''}: transition matrix ordered by subgraph\n"
                     f"{shown}, {len(np.unique(part))} subgraphs", loc="center")
        fig.tight_layout()
        return save(fig, path)


# -- 2. the wall's manifold --------------------------------------------------------------------
def wall_manifold(method: Any, obs: Observations, path: str | Path,
                  max_points: int = 20_000) -> Path:
    """Scatter (motor theta, sensor reading) of the steps, coloured by ``method.predict(obs)``.

    Subgraphs are coloured in the order of their mean reading (nearest wall first), so
    neighbouring walls get neighbouring entries of the legend (listed as the curves stack,
    farthest on top) but different hues.
    """
    require_matplotlib()
    from matplotlib.lines import Line2D
    labels = np.asarray(method.predict(obs)).ravel()
    theta = np.asarray(obs.motor, dtype=np.float64).reshape(len(obs), -1)[:, 0]
    reading = np.asarray(obs.sensor, dtype=np.float64).reshape(len(obs), -1)[:, 0]
    if len(labels) != len(theta):
        raise ValueError(f"predict gave {len(labels)} labels for {len(theta)} steps")
    uniq, rank, colour_of = analysis.order_by_reading(labels, reading)
    colours = np.array(tab20(len(uniq)))
    idx = analysis.subsample(len(theta), max_points)
    with figure((7.6, 5.0)) as fig:
        ax = fig.add_subplot(1, 1, 1)
        ax.scatter(theta[idx], reading[idx], c=colours[colour_of[rank[idx]]], s=3, lw=0,
                   rasterized=True)
        ax.set_xlabel(r"motor state: sensor angle $\theta$ (rad)")
        ax.set_ylabel("sensor reading: distance along the ray")
        ax.set_title(f"Wall sensorimotor manifold, coloured by {method_name(method)} subgraph\n"
                     f"{len(idx):,} of {len(theta):,} steps, {len(uniq)} subgraphs")
        handles = [Line2D([], [], ls="", marker="o", ms=5, color=colours[colour_of[r]],
                          label=str(uniq[r]))
                   for r in np.argsort(colour_of)[::-1]]            # farthest wall on top
        ncol = 1 if len(uniq) <= 20 else 2
        ax.legend(handles=handles, title="subgraph", loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  ncol=ncol, frameon=False, handletextpad=0.2, labelspacing=0.25,
                  fontsize=7 if len(uniq) > 15 else 8)
        ax.margins(x=0.02, y=0.03)
        fig.tight_layout()
        return save(fig, path)


# -- 3. an objects scene -----------------------------------------------------------------------
def objects_scene(method: Any, dataset: Dataset, path: str | Path, scene: int = 0, *,
                  alpha: float = 0.55) -> Path:
    """Scene ``scene`` of the train split: elements in grey with the method's subgraph at each
    sensor position (the centre of its 3x3 patch), beside the true object map.

    Subgraph colours are matched one-to-one to the true classes they overlap most, so a perfect
    recovery shows the same colours in both panels.
    """
    require_matplotlib()
    from matplotlib.patches import Patch
    world = dataset.world
    g = int(world.grid)
    half = int(getattr(world, "sensor_size", 3)) // 2
    episodes = dataset.truth("train").episodes
    n_scenes = len(episodes["grid"])
    if not 0 <= scene < n_scenes:
        raise ValueError(f"scene {scene} out of range: the train split has {n_scenes} scenes")
    values = np.asarray(episodes["grid"][scene], dtype=np.float64).reshape(g, g)
    owner = np.asarray(episodes["owner"][scene], dtype=np.int64).reshape(g, g)
    obs = dataset.observations("train")
    labels = np.asarray(method.predict(obs)).ravel()
    sel = np.flatnonzero(obs.episode == np.unique(obs.episode)[scene])
    xy = np.rint(np.asarray(obs.motor)[sel]).astype(np.int64)
    cy, cx = xy[:, 1] + half, xy[:, 0] + half
    lab = labels[sel]
    n_true = int(owner.max()) + 1
    colour = analysis.match_labels(lab, owner[cy, cx], max(n_true, 4))
    pred_img = np.full((g, g), -1, np.int64)
    pred_img[cy, cx] = [colour[int(v)] for v in lab]
    with figure((11.0, 5.4)) as fig:
        axes = fig.subplots(1, 2)
        for ax in axes:
            ax.imshow(values, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
            ax.set_xlabel("x (element)")
            ax.set_ylabel("y (element)")
        axes[0].imshow(object_rgba(pred_img, alpha), interpolation="nearest")
        axes[1].imshow(object_rgba(owner, alpha), interpolation="nearest")
        axes[0].set_title(f"{method_name(method)} subgraph at each sensor position\n"
                          f"(centre of the 3x3 patch; {len(np.unique(lab))} subgraphs in this scene)")
        axes[1].set_title("true object map\n(owner of each element)")
        inv = {c: lab_ for lab_, c in colour.items() if lab_ in set(lab.tolist())}
        pred_handles = [Patch(color=object_colour(c), alpha=alpha, label=f"subgraph {inv[c]}")
                        for c in sorted(inv)]
        names = class_names(max(n_true, 4))
        true_handles = [Patch(color=object_colour(k), alpha=alpha, label=names[k])
                        for k in range(max(n_true, 4)) if (owner == k).any()]
        for ax, handles in ((axes[0], pred_handles), (axes[1], true_handles)):
            ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.12),
                      ncol=min(len(handles), 5), frameon=False)
        fig.suptitle(f"Objects world, train scene {scene}: discovered subgraphs vs. objects "
                     "(colours matched to the truth)")
        fig.tight_layout()
        return save(fig, path)


# -- 4. retina slices --------------------------------------------------------------------------
def retina_slices(dataset_squares: Dataset, dataset_noise: Dataset, path: str | Path,
                  n_codes: int = 10) -> Path:
    """For each saccade q, ``P(X^b_l | dM_q, X^a_k)`` over fields x codes (rows: field a and
    code k before, columns: field b and code l after), squares on top, noise below.

    The codebook (``smcbench.states.field_codebook``, codes sorted by mean brightness) is fitted
    on each dataset's train split; the field pairs that the saccade shifts show as diagonals.
    """
    require_matplotlib()
    rows = []
    for ds in (dataset_squares, dataset_noise):
        obs = ds.observations("train")
        kind = getattr(ds.world, "kind", "")
        label = {"squares": "white squares", "noise": "white noise"}.get(kind, kind)
        rows.append((f"{ds.name} ({label})" if label else ds.name, obs.description,
                     *analysis.retina_conditionals(obs, n_codes)))
    n_sacc = max(len(r[2]) for r in rows)
    with figure((1.75 * n_sacc + 1.0, 4.3), layout="constrained") as fig:
        axes = fig.subplots(2, n_sacc, squeeze=False)
        im = None
        for row, (name, desc, cond, n_per, n_f) in enumerate(rows):
            commands = np.asarray(desc["commands"])
            names = desc.get("command_names") or [str(tuple(c)) for c in commands]
            k = cond.shape[1] // n_f
            for q in range(n_sacc):
                ax = axes[row, q]
                if q >= len(cond):
                    ax.axis("off")
                    continue
                im = ax.imshow(np.ma.masked_invalid(cond[q]), cmap="magma", vmin=0, vmax=1,
                               interpolation="nearest")
                for b in range(1, n_f):
                    ax.axhline(b * k - 0.5, color="white", lw=0.5)
                    ax.axvline(b * k - 0.5, color="white", lw=0.5)
                ticks = np.arange(n_f) * k + (k - 1) / 2
                ax.set_xticks(ticks, [str(f) for f in range(n_f)])
                ax.set_yticks(ticks, [str(f) for f in range(n_f)] if q == 0 else [])
                ax.tick_params(length=0, labelsize=7)
                dx, dy = commands[q]
                if row == 0:
                    ax.set_title(f"{names[q]} ({dx:+d}, {dy:+d})", fontsize=9)
                if row == 1:
                    ax.set_xlabel("field b (code l) after", fontsize=8)
                if q == 0:
                    ax.set_ylabel(f"{name}\nfield a (code k) before", fontsize=8)
        cb = fig.colorbar(im, ax=axes, fraction=0.02, pad=0.01, aspect=30)
        cb.set_label(r"$P(X^b_l \mid \Delta M_q, X^a_k)$")
        fig.suptitle(f"Retina: code after a saccade given the code before, per saccade "
                     f"({rows[0][4]} fields x {n_codes} codes; fields 0 TL, 1 TR, 2 BL, 3 BR; "
                     "codes by brightness)")
        return save(fig, path)


# -- 5. the difficulty sweep -------------------------------------------------------------------
def difficulty_sweep(records_dir: str | Path, path: str | Path) -> Path:
    """Mean test ARI (known k) against R = p_env / p_motor, one line per method (public seeds,
    the method's own runs: :func:`smcbench.analysis.sweep_table`), ± 1 s.d. over seeds;
    ``@chance`` dashed grey, the ceiling ``@bound-single-reading`` dash-dotted; the predicted
    collapse at R = 1 dotted."""
    require_matplotlib()
    table = analysis.sweep_table(records_dir)
    methods = sorted(label for label in table if not label.startswith("@"))
    if not methods and "@chance" not in table:
        raise ValueError(f"no wall-sweep records in {records_dir}")
    colours = tab20(len(methods))
    with figure((9.0, 4.6)) as fig:
        ax = fig.add_subplot(1, 1, 1)

        def line(label, **kw):
            rs, mean, sd, n_seeds = analysis.sweep_curve(table[label])
            band_colour = kw.get("color")
            (h,) = ax.plot(rs, mean, label=f"{label} ({n_seeds} seed{'s' * (n_seeds > 1)})", **kw)
            if n_seeds > 1:
                ax.fill_between(rs, mean - sd, mean + sd, color=band_colour or h.get_color(),
                                alpha=0.18, lw=0)
            return rs

        all_r = []
        for label, colour in zip(methods, colours):
            all_r.extend(line(label, color=colour, marker="o", ms=4, lw=1.5))
        if "@chance" in table:
            all_r.extend(line("@chance", color="0.5", ls="--", lw=1.2))
        if "@bound-single-reading" in table:     # the ceiling: the best labelling of readings
            all_r.extend(line("@bound-single-reading", color="0.2", ls="-.", lw=1.2))
        ax.axvline(1.0, color="0.2", ls=":", lw=1.2, label="p_env = p_motor (predicted collapse)")
        ax.set_xscale("log")
        lo = min(min(all_r), 1.0)
        ax.set_xlim(lo / 1.6, 1.6)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(r"difficulty $R = p_\mathrm{env} / p_\mathrm{motor}$ (log scale)")
        ax.set_ylabel("test ARI vs. wall position (known k)")
        ax.set_title("Wall difficulty sweep: contingency recovery as the environment\n"
                     "changes as often as the motors move (mean ± 1 s.d. over seeds)")
        ax.grid(True, which="major", color="0.9", lw=0.6)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        fig.tight_layout()
        return save(fig, path)


# -- 6. everything -----------------------------------------------------------------------------
def plot_all(out_dir: str | Path, results_dir: str | Path | None = None, seed: int = 0, *,
             overrides: Mapping[str, Mapping[str, Any]] | None = None,
             params: Mapping[str, Any] | None = None, method: str = "spectral") -> list[Path]:
    """All figures with the Spectral baseline (known k) on the standard datasets of ``seed``.

    ``overrides`` maps a dataset name to spec overrides and ``params`` are extra hyper-parameters
    of the method (both for small, fast figures); the difficulty sweep is drawn when
    ``results_dir`` holds ``wall-sweep-R`` records.
    """
    require_matplotlib()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    overrides = dict(overrides or {})
    cls = resolve_class(method)

    def fitted(ds):
        obs = ds.observations("train")
        m = cls(seed=seed, n_contingencies=ds.world.n_contingencies, **dict(params or {}))
        return m.fit(obs), obs

    paths = []
    wall = load("wall", seed=seed, overrides=overrides.get("wall"))
    m, obs = fitted(wall)
    paths.append(transition_matrix(m, out / "wall-transition-matrix.png"))
    paths.append(wall_manifold(m, obs, out / "wall-manifold.png"))
    del m, obs
    objects = load("objects", seed=seed, overrides=overrides.get("objects"))
    m, _ = fitted(objects)
    paths.append(transition_matrix(m, out / "objects-transition-matrix.png"))
    paths.append(objects_scene(m, objects, out / "objects-scene.png"))
    del m
    # the paper's figure: the paper's setting (fields and saccade vectors in the description)
    squares = load("retina-paper", seed=seed,
                   overrides=overrides.get("retina-paper", overrides.get("retina")))
    noise = load("retina-noise-paper", seed=seed,
                 overrides=overrides.get("retina-noise-paper", overrides.get("retina-noise")))
    paths.append(retina_slices(squares, noise, out / "retina-slices.png"))
    if results_dir is not None and Path(results_dir).is_dir() and analysis.sweep_table(results_dir):
        paths.append(difficulty_sweep(results_dir, out / "difficulty-sweep.png"))
    return paths
