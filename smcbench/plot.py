"""Figures of the paper, from fitted methods, datasets and result records (optional ``plot`` extra).

Every function draws one PNG with a fixed size, ``dpi=150`` and matplotlib's default style (the
user's ``matplotlibrc`` does not leak in), writes it under a temporary name in the target folder
and renames it, so a half-written file never appears, and returns its :class:`~pathlib.Path`.
The bytes are stable for the same inputs (no timestamp, no software tag).

* :func:`transition_matrix` — a fitted method's ``T`` with states ordered by subgraph (Fig. 1d/2d).
* :func:`wall_manifold` — the wall's (theta, distance) manifold coloured by subgraph (Fig. 1b/1d).
* :func:`objects_scene` — a scene's elements with the subgraph under each sensor position, beside
  the true object map.
* :func:`retina_slices` — ``P(X^b_l | dM_q, X^a_k)`` per saccade, squares and noise (Fig. 3b/3d).
* :func:`difficulty_sweep` — ARI against ``p_env / p_motor`` over the ``wall-sweep-R`` records.
* :func:`plot_all` — all of them with the Spectral baseline.

matplotlib is imported inside the functions: the rest of smcbench works without it.
"""
from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np
import scipy.sparse as sp

DPI = 150
MISSING = "smcbench plot needs matplotlib: pip install 'smcbench[plot]'"
SWEEP_PREFIX = "wall-sweep-"

#: tab20 with its dark shades first, so that up to 10 labels get 10 different hues
_TAB20_ORDER = list(range(0, 20, 2)) + list(range(1, 20, 2))
#: categorical colours of the objects figure: background, objects 1-3, then spare ones
_OBJECT_COLOURS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
                   "tab:pink", "tab:olive", "tab:cyan", "tab:gray"]
_STYLE = {"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 8,
          "xtick.labelsize": 8, "ytick.labelsize": 8, "figure.titlesize": 11,
          "savefig.dpi": DPI, "figure.dpi": DPI}


# -- infrastructure ----------------------------------------------------------------------------
def _matplotlib():
    try:
        import matplotlib
        import matplotlib.style  # noqa: F401
        from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401
    except ImportError:
        raise RuntimeError(MISSING) from None
    return matplotlib


@contextmanager
def _figure(figsize: tuple[float, float], layout: str | None = None) -> Iterator[Any]:
    """A pyplot-free Agg figure drawn under matplotlib's default style plus ours."""
    mpl = _matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    with mpl.style.context("default"), mpl.rc_context(_STYLE):
        fig = Figure(figsize=figsize, dpi=DPI, layout=layout)
        FigureCanvasAgg(fig)
        yield fig


def _save(fig, path: str | Path) -> Path:
    """Write ``fig`` as PNG atomically (temporary name in the same folder, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        fig.savefig(tmp, format="png", dpi=DPI, metadata={"Software": None})
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _rank_labels(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distinct labels, each label's rank 0..n-1)."""
    uniq, rank = np.unique(np.asarray(labels), return_inverse=True)
    return uniq, rank.ravel()


def _tab20(n: int) -> list:
    import matplotlib
    cmap = matplotlib.colormaps["tab20"]
    return [cmap(_TAB20_ORDER[i % 20]) for i in range(n)]


def _method_name(method) -> str:
    return type(method).__name__


# -- 1. the transition matrix ------------------------------------------------------------------
def _subgraph_order(T: sp.csr_matrix, part: np.ndarray, dense: np.ndarray | None) -> np.ndarray:
    """States sorted by subgraph; inside a subgraph, by reverse Cuthill-McKee of its links (so
    chains such as the wall's show as bands; deterministic), or in index order if the block is
    (nearly) complete and no order would show anything."""
    from scipy.sparse.csgraph import reverse_cuthill_mckee
    order = []
    for g in np.unique(part):
        members = np.flatnonzero(part == g)
        sub = dense[np.ix_(members, members)] if dense is not None else \
            T[members][:, members].toarray() if len(members) <= 4000 else None
        if sub is not None and 0 < np.count_nonzero(sub) < 0.9 * sub.size:
            link = sp.csr_matrix(np.abs(sub) + np.abs(sub).T)
            link.sort_indices()
            members = members[reverse_cuthill_mckee(link, symmetric_mode=True)]
        order.append(members)
    return np.concatenate(order) if order else np.zeros(0, np.int64)


def _pool(M: np.ndarray, size: int) -> tuple[np.ndarray, int]:
    """Mean over f x f tiles so that the image has at most ``size`` pixels a side (resampling a
    matrix of millions of entries in matplotlib is slow); zeros stay zeros. Returns (M, f)."""
    n = M.shape[0]
    f = int(np.ceil(n / size))
    if f <= 1:
        return M, 1
    m = int(np.ceil(n / f)) * f
    padded = np.full((m, m), np.nan)
    padded[:n, :n] = M
    tiles = padded.reshape(m // f, f, m // f, f)
    with np.errstate(invalid="ignore"):
        return np.nanmean(tiles, axis=(1, 3)), f


def _matrix_label(method) -> str:
    world = getattr(method, "world_", None)
    if world == "wall":
        return r"$P(X_q \mid X_p)$, transition probability (log scale)"
    if world == "objects":
        return "recurrence frequency of transition $p \\to q$ over scenes (log scale)"
    return "$T_{pq}$ (log scale)"


def transition_matrix(method, path: str | Path, max_states: int | None = None, *,
                      title: str | None = None) -> Path:
    """Draw a fitted method's ``transition_matrix_`` with states grouped by ``partition_``.

    Rows and columns are sorted by subgraph (inside one, by reverse Cuthill-McKee), thin lines
    separate the subgraph blocks, the colour scale is logarithmic and empty entries are white.
    ``max_states`` keeps that many states, evenly spread over the ordering (a thumbnail).
    """
    _matplotlib()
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
    order = _subgraph_order(T, part, dense)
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
    with _figure((7.2, 6.2)) as fig:
        ax = fig.add_subplot(1, 1, 1)
        pooled, f = _pool(masked.filled(0.0), 900)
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
        cb.set_label(_matrix_label(method))
        world = getattr(method, "world_", None)
        shown = f"{len(p)} of {n} states" if len(p) < n else f"{n} states"
        ax.set_title(title or f"{_method_name(method)}"
                     f"{' on ' + world if world else ''}: transition matrix ordered by subgraph\n"
                     f"{shown}, {len(np.unique(part))} subgraphs", loc="center")
        fig.tight_layout()
        return _save(fig, path)


# -- 2. the wall's manifold --------------------------------------------------------------------
def _subsample(n: int, size: int, seed: int = 0) -> np.ndarray:
    if n <= size:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, size, replace=False))


def wall_manifold(method, obs, path: str | Path, max_points: int = 20_000) -> Path:
    """Scatter (motor theta, sensor reading) of the steps, coloured by ``method.predict(obs)``.

    Subgraphs are coloured in the order of their mean reading (nearest wall first), so
    neighbouring walls get neighbouring entries of the legend (listed as the curves stack,
    farthest on top) but different hues.
    """
    _matplotlib()
    from matplotlib.lines import Line2D
    labels = np.asarray(method.predict(obs)).ravel()
    theta = np.asarray(obs.motor, dtype=np.float64).reshape(len(obs), -1)[:, 0]
    reading = np.asarray(obs.sensor, dtype=np.float64).reshape(len(obs), -1)[:, 0]
    if len(labels) != len(theta):
        raise ValueError(f"predict gave {len(labels)} labels for {len(theta)} steps")
    uniq, rank = _rank_labels(labels)
    # colour order: subgraphs by the mean reading of their unsaturated steps
    smax = reading.max() if len(reading) else 0.0
    w = (reading < smax).astype(np.float64)
    num = np.bincount(rank, weights=reading * w, minlength=len(uniq))
    den = np.bincount(rank, weights=w, minlength=len(uniq))
    mean = np.where(den > 0, num / np.maximum(den, 1e-12), np.inf)
    colour_of = np.empty(len(uniq), np.int64)
    colour_of[np.lexsort((uniq, mean))] = np.arange(len(uniq))
    colours = np.array(_tab20(len(uniq)))
    idx = _subsample(len(theta), max_points)
    with _figure((7.6, 5.0)) as fig:
        ax = fig.add_subplot(1, 1, 1)
        ax.scatter(theta[idx], reading[idx], c=colours[colour_of[rank[idx]]], s=3, lw=0,
                   rasterized=True)
        ax.set_xlabel(r"motor state: sensor angle $\theta$ (rad)")
        ax.set_ylabel("sensor reading: distance along the ray")
        ax.set_title(f"Wall sensorimotor manifold, coloured by {_method_name(method)} subgraph\n"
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
        return _save(fig, path)


# -- 3. an objects scene -----------------------------------------------------------------------
def _match_colours(pred: np.ndarray, true: np.ndarray, n_true: int) -> dict[int, int]:
    """Colour index of each predicted label: the true class it overlaps most (one-to-one,
    Hungarian), spare colours for the others."""
    from scipy.optimize import linear_sum_assignment
    uniq, rank = _rank_labels(pred)
    table = np.zeros((len(uniq), n_true))
    np.add.at(table, (rank, true), 1)
    rows, cols = linear_sum_assignment(-table)
    out = {int(uniq[r]): int(c) for r, c in zip(rows, cols)}
    spare = n_true
    for lab in uniq:
        if int(lab) not in out:
            out[int(lab)] = spare
            spare += 1
    return out


def _rgba(colour_index: np.ndarray, alpha: float) -> np.ndarray:
    import matplotlib.colors as mcolors
    palette = np.array([mcolors.to_rgba(c) for c in _OBJECT_COLOURS])
    out = np.zeros(colour_index.shape + (4,))
    ok = colour_index >= 0
    out[ok] = palette[colour_index[ok] % len(palette)]
    out[ok, 3] = alpha
    return out


def objects_scene(method, dataset, path: str | Path, scene: int = 0, *, alpha: float = 0.55) -> Path:
    """Scene ``scene`` of the train split: elements in grey with the method's subgraph at each
    sensor position (the centre of its 3x3 patch), beside the true object map.

    Subgraph colours are matched one-to-one to the true classes they overlap most, so a perfect
    recovery shows the same colours in both panels.
    """
    _matplotlib()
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
    colour = _match_colours(lab, owner[cy, cx], max(n_true, 4))
    pred_img = np.full((g, g), -1, np.int64)
    pred_img[cy, cx] = [colour[int(v)] for v in lab]
    with _figure((11.0, 5.4)) as fig:
        axes = fig.subplots(1, 2)
        for ax in axes:
            ax.imshow(values, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
            ax.set_xlabel("x (element)")
            ax.set_ylabel("y (element)")
        axes[0].imshow(_rgba(pred_img, alpha), interpolation="nearest")
        axes[1].imshow(_rgba(owner, alpha), interpolation="nearest")
        axes[0].set_title(f"{_method_name(method)} subgraph at each sensor position\n"
                          f"(centre of the 3x3 patch; {len(np.unique(lab))} subgraphs in this scene)")
        axes[1].set_title("true object map\n(owner of each element)")
        inv = {c: lab_ for lab_, c in colour.items() if lab_ in set(lab.tolist())}
        pred_handles = [Patch(color=_OBJECT_COLOURS[c % len(_OBJECT_COLOURS)], alpha=alpha,
                              label=f"subgraph {inv[c]}") for c in sorted(inv)]
        names = ["background"] + [f"object {k}" for k in range(1, max(n_true, 4))]
        true_handles = [Patch(color=_OBJECT_COLOURS[k], alpha=alpha, label=names[k])
                        for k in range(max(n_true, 4)) if (owner == k).any()]
        for ax, handles in ((axes[0], pred_handles), (axes[1], true_handles)):
            ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.12),
                      ncol=min(len(handles), 5), frameon=False)
        fig.suptitle(f"Objects world, train scene {scene}: discovered subgraphs vs. objects "
                     "(colours matched to the truth)")
        fig.tight_layout()
        return _save(fig, path)


# -- 4. retina slices --------------------------------------------------------------------------
def _retina_conditionals(obs, n_codes: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, int]:
    """(n_saccades, F*K, F*K) ``P(X^b_l | dM_q, X^a_k)`` (NaN where (a, k) never occurred),
    the transitions per saccade, and the number of fields.  Codes are sorted by brightness."""
    from . import graph
    commands = np.asarray(obs.description["commands"])
    codebook = graph.field_codebook(obs, n_codes, seed=seed)
    codebook = codebook[np.lexsort((np.arange(len(codebook)), codebook.mean(axis=1)))]
    codes = graph.encode_fields(obs, codebook)                       # (n, F)
    i, j = obs.transitions()
    match = np.all(obs.command[j][:, None, :] == commands[None], axis=2)
    ok = match.any(axis=1)
    i, j, sacc = i[ok], j[ok], match[ok].argmax(axis=1)
    n_f, k = codes.shape[1], len(codebook)
    before = codes[i] + np.arange(n_f) * k                           # row index (a, k)
    after = codes[j] + np.arange(n_f) * k                            # column index (b, l)
    r = np.repeat(before, n_f, axis=1).ravel()                       # every (a, b) pair
    c = np.tile(after, (1, n_f)).ravel()
    q = np.repeat(sacc, n_f * n_f)
    size = n_f * k
    counts = np.bincount((q * size + r) * size + c, minlength=len(commands) * size * size)
    counts = counts.reshape(len(commands), size, size).astype(np.float64)
    blocks = counts.reshape(len(commands), n_f * k, n_f, k)
    total = blocks.sum(axis=3, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        cond = np.where(total > 0, blocks / total, np.nan).reshape(counts.shape)
    return cond, np.bincount(sacc, minlength=len(commands)), n_f


def retina_slices(dataset_squares, dataset_noise, path: str | Path, n_codes: int = 10) -> Path:
    """For each saccade q, ``P(X^b_l | dM_q, X^a_k)`` over fields x codes (rows: field a and
    code k before, columns: field b and code l after), squares on top, noise below.

    The codebook (``smcbench.graph.field_codebook``, codes sorted by mean brightness) is fitted
    on each dataset's train split; the field pairs that the saccade shifts show as diagonals.
    """
    _matplotlib()
    rows = []
    for ds in (dataset_squares, dataset_noise):
        obs = ds.observations("train")
        kind = getattr(ds.world, "kind", "")
        label = {"squares": "white squares", "noise": "white noise"}.get(kind, kind)
        rows.append((f"{ds.name} ({label})" if label else ds.name, obs.description,
                     *_retina_conditionals(obs, n_codes)))
    n_sacc = max(len(r[2]) for r in rows)
    with _figure((1.75 * n_sacc + 1.0, 4.3), layout="constrained") as fig:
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
        return _save(fig, path)


# -- 5. the difficulty sweep -------------------------------------------------------------------
def _sweep_ratio(name: str) -> float | None:
    if not name.startswith(SWEEP_PREFIX):
        return None
    try:
        r = float(name[len(SWEEP_PREFIX):])
    except ValueError:
        return None
    return r if np.isfinite(r) and r > 0 else None


def sweep_table(records_dir: str | Path) -> dict[str, dict[float, list[float]]]:
    """method label -> R -> ARIs of the ok known-k ``wall-sweep-R`` records under a folder.

    Labels shared by records with different hyper-parameters get the parameters appended.
    """
    from .records import iter_records
    rows = []
    for _, rec in iter_records(Path(records_dir)):
        if rec.get("status") != "ok" or rec.get("track") != "known-k":
            continue
        r = _sweep_ratio(str(rec["dataset"].get("name", "")))
        ari = (rec.get("metrics") or {}).get("ari")
        if r is None or ari is None:
            continue
        m = rec["method"]
        rows.append((str(m.get("label") or m.get("name")), m.get("params") or {}, r, float(ari)))
    params_of: dict[str, set] = {}
    for label, params, _, _ in rows:
        params_of.setdefault(label, set()).add(repr(sorted(params.items())))
    table: dict[str, dict[float, list[float]]] = {}
    for label, params, r, ari in rows:
        if len(params_of[label]) > 1 and params:
            label = f"{label} ({', '.join(f'{k}={v}' for k, v in sorted(params.items()))})"
        table.setdefault(label, {}).setdefault(r, []).append(ari)
    return table


def difficulty_sweep(records_dir: str | Path, path: str | Path) -> Path:
    """Mean test ARI (known k) against R = p_env / p_motor, one line per method, ± 1 s.d. over
    seeds; ``@chance`` dashed grey; the predicted collapse at R = 1 dotted."""
    _matplotlib()
    table = sweep_table(records_dir)
    methods = sorted(label for label in table if not label.startswith("@"))
    if not methods and "@chance" not in table:
        raise ValueError(f"no wall-sweep records in {records_dir}")
    colours = _tab20(len(methods))
    with _figure((9.0, 4.6)) as fig:
        ax = fig.add_subplot(1, 1, 1)

        def line(label, **kw):
            rs = np.array(sorted(table[label]))
            vals = [np.asarray(table[label][r]) for r in rs]
            mean = np.array([v.mean() for v in vals])
            sd = np.array([v.std() for v in vals])
            n_seeds = max(len(v) for v in vals)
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
        return _save(fig, path)


# -- 6. everything -----------------------------------------------------------------------------
def plot_all(out_dir: str | Path, results_dir: str | Path | None = None, seed: int = 0, *,
             overrides: Mapping[str, Mapping[str, Any]] | None = None,
             params: Mapping[str, Any] | None = None, method: str = "spectral") -> list[Path]:
    """All figures with the Spectral baseline (known k) on the standard datasets of ``seed``.

    ``overrides`` maps a dataset name to spec overrides and ``params`` are extra hyper-parameters
    of the method (both for small, fast figures); the difficulty sweep is drawn when
    ``results_dir`` holds ``wall-sweep-R`` records.
    """
    _matplotlib()
    from . import load
    from .methods import resolve_class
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
    squares = load("retina", seed=seed, overrides=overrides.get("retina"))
    noise = load("retina-noise", seed=seed, overrides=overrides.get("retina-noise"))
    paths.append(retina_slices(squares, noise, out / "retina-slices.png"))
    if results_dir is not None and Path(results_dir).is_dir() and sweep_table(results_dir):
        paths.append(difficulty_sweep(results_dir, out / "difficulty-sweep.png"))
    return paths


__all__ = ["transition_matrix", "wall_manifold", "objects_scene", "retina_slices",
           "difficulty_sweep", "sweep_table", "plot_all"]
