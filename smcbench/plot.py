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
* :func:`wall_lowdata_challenge`, :func:`wall_unknown_k_challenge`,
  :func:`objects_local_challenge`, :func:`objects_noisy_challenge`,
  :func:`retina_naive_challenge` — why the baselines fail on each challenge dataset;
  :func:`plot_challenges` draws them all (``challenge-*.png``).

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


# -- 6. the challenge datasets: why the baselines fail -------------------------------------------
def _wall_states(obs, n_states: int, seed: int):
    """The baselines' wall discretisation: k-means states of (sensor, motor) and their counts."""
    from . import graph
    model = graph.KMeansStates(n_states, seed=seed).fit(graph.sensorimotor_features(obs))
    return model, graph.transition_counts(model.states_, obs.episode, n_states)


def _truth_order(states: np.ndarray, label: np.ndarray, key: np.ndarray, n_states: int):
    """States sorted by the majority truth label of their steps, then by the mean of ``key``;
    returns (order, the label of each ordered state; -1 for a state with no step)."""
    uniq, lab = np.unique(label, return_inverse=True)
    table = np.zeros((n_states, len(uniq)))
    np.add.at(table, (states, lab.ravel()), 1)
    seen = table.sum(axis=1) > 0
    major = np.where(seen, uniq[table.argmax(axis=1)], -1)
    n = np.maximum(np.bincount(states, minlength=n_states), 1)
    mean_key = np.bincount(states, weights=key, minlength=n_states) / n
    order = np.lexsort((np.arange(n_states), mean_key, np.where(seen, major, np.iinfo(np.int64).max)))
    return order, major[order]


def _block_matrix(ax, M: np.ndarray, block: np.ndarray, vmax: float, label: str):
    """A count matrix on a log scale (zeros white) with lines and tick labels per block."""
    from matplotlib.colors import LogNorm
    import matplotlib
    viridis = matplotlib.colormaps["viridis"]
    im = ax.imshow(np.ma.masked_less_equal(M, 0), cmap=viridis.with_extremes(bad="white"),
                   norm=LogNorm(vmin=1, vmax=max(vmax, 2)), interpolation="nearest")
    bounds = np.flatnonzero(np.diff(block)) + 1
    starts, ends = np.concatenate([[0], bounds]), np.concatenate([bounds, [len(block)]])
    for b in bounds:
        ax.axhline(b - 0.5, color="0.6", lw=0.4)
        ax.axvline(b - 0.5, color="0.6", lw=0.4)
    centres = (starts + ends - 1) / 2
    names = [str(v) if v >= 0 else "-" for v in block[starts]]
    ax.set_xticks(centres, names, fontsize=6)
    ax.set_yticks(centres, names, fontsize=6)
    ax.tick_params(length=0)
    ax.set_xlabel(f"state after, grouped by {label}")
    ax.set_ylabel(f"state before, grouped by {label}")
    return im


def wall_lowdata_challenge(lowdata, full, path: str | Path, *, n_states: int = 430,
                           seed: int = 0) -> Path:
    """wall-lowdata against the standard wall: which wall positions the training split visits
    (and how much of the test split lies on walls never seen), and the transition counts of the
    baselines' k-means states sorted by the true wall of each state, for both amounts of data."""
    _matplotlib()
    rows = []
    for ds in (lowdata, full):
        obs = ds.observations("train")
        wall = np.asarray(ds.truth("train").steps["wall"], np.int64)
        model, C = _wall_states(obs, n_states, seed)
        theta = np.asarray(obs.motor, np.float64).reshape(len(obs), -1)[:, 0]
        order, block = _truth_order(model.states_, wall, theta, n_states)
        rows.append((ds, wall, C.toarray()[np.ix_(order, order)], block, C.nnz))
    n_walls = int(lowdata.world.n_walls)
    low_counts = np.bincount(rows[0][1], minlength=n_walls)
    full_counts = np.bincount(rows[1][1], minlength=n_walls)
    test_wall = np.asarray(lowdata.truth("test").steps["wall"], np.int64)
    test_counts = np.bincount(test_wall, minlength=n_walls)
    unseen = low_counts == 0
    unseen_test = float(test_counts[unseen].sum() / max(test_counts.sum(), 1))
    n_low, n_full = len(rows[0][1]), len(rows[1][1])
    with _figure((15.0, 5.4), layout="constrained") as fig:
        axes = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.15, 1, 1]})
        ax = axes[0]
        x = np.arange(n_walls)
        ax.bar(x - 0.2, low_counts / n_low, 0.4, color="tab:red",
               label=f"{lowdata.name} train ({n_low:,} steps)")
        ax.bar(x + 0.2, full_counts / n_full, 0.4, color="tab:blue",
               label=f"{full.name} train ({n_full:,} steps)")
        ax.plot(x, test_counts / max(test_counts.sum(), 1), "k_", ms=12, mew=1.5,
                label=f"{lowdata.name} test ({test_counts.sum():,} steps)")
        top = max((low_counts / n_low).max(), (full_counts / n_full).max())
        ax.plot(x[unseen], np.full(unseen.sum(), 0.03 * top), "x", color="tab:red", ms=7, mew=1.5,
                label=f"wall never seen in the {n_low:,} training steps")
        ax.set_xticks(x)
        ax.set_xlabel("true wall position (index, nearest first)")
        ax.set_ylabel("fraction of the split's steps")
        rare = [f"wall {w}: {c} steps" for w, c in enumerate(low_counts) if 0 < c < 0.002 * n_low]
        ax.set_title(f"coverage: {n_walls - unseen.sum()} of {n_walls} walls seen in training"
                     f"{' (' + ', '.join(rare) + ')' if rare else ''};\n{unseen_test:.0%} of "
                     "test steps are on a wall the method never saw")
        ax.legend(loc="upper left", frameon=False)
        ax.set_ylim(0, 1.25 * top)
        vmax = max(float(r[2].max()) for r in rows)
        im = None
        for ax, (ds, wall, M, block, nnz) in zip(axes[1:], rows):
            im = _block_matrix(ax, M, block, vmax, "true wall of the state")
            n_blocks = len(np.unique(block[block >= 0]))
            ax.set_title(f"{ds.name}: {len(wall):,} steps, {len(wall) / n_states:.0f} visits and "
                         f"{nnz / n_states:.1f} successors\nper state; {n_states} states on "
                         f"{n_blocks} walls, {nnz:,} non-zero counts")
        cb = fig.colorbar(im, ax=axes[2], fraction=0.046, pad=0.02)
        cb.set_label("transition count (log scale; white: never)")
        fig.suptitle(f"wall-lowdata: with {n_low:,} training steps the wall jumps only "
                     f"{np.count_nonzero(np.diff(rows[0][1]))} times, so {unseen.sum()} walls are "
                     f"never visited and each of the {n_states} states is seen ~"
                     f"{n_low / n_states:.0f} times (a sparse, incomplete graph)")
        return _save(fig, path)


def _laplacian_spectrum(A, n: int, seed: int) -> np.ndarray:
    """The ``n`` smallest eigenvalues of ``I - D^-1/2 W D^-1/2``, ``W = symmetrize(A)``, over
    the nodes of positive degree: one minus the top eigenvalues ``partition.eigengap_k`` reads,
    computed by the same helpers with the same seed and tolerance."""
    from .partition import normalized_affinity, symmetrize, top_eigen
    S, active = normalized_affinity(symmetrize(A))
    vals, _ = top_eigen(S, min(n, active.size), np.random.default_rng(seed), 1e-6)
    return 1.0 - vals


def wall_unknown_k_challenge(dataset, path: str | Path, *, n_states: int = 430, k_max: int = 60,
                             seed: int = 0) -> Path:
    """wall-unknown-k: the normalised-Laplacian spectrum of the baselines' graph with the true
    number of walls and the Spectral baseline's eigengap choice marked, the gaps themselves, and
    the number of groups and train ARI of eigengap-Spectral, Spectral told the true k and
    modularity (resolution 1, the Modularity baseline's unknown-k rule) on the same graph."""
    _matplotlib()
    from . import partition
    from .methods import resolve_class
    from .metrics import ari
    obs = dataset.observations("train")
    wall = np.asarray(dataset.truth("train").steps["wall"], np.int64)
    true_k = int(dataset.world.n_contingencies)
    m = resolve_class("spectral")(seed=seed, n_contingencies=None, n_states=n_states,
                                  k_max=k_max).fit(obs)
    A, states, chosen = m.affinity_, m.states_model_.states_, int(m.k_)
    k_used = min(k_max, A.shape[0] - 2)
    lap = _laplacian_spectrum(A, k_used + 1, seed)
    gaps = np.diff(lap)                                      # gaps[i - 1] = l_{i+1} - l_i
    mod = partition.modularity_partition(A, seed)
    told = partition.spectral_partition(A, true_k, seed)
    results = [("Spectral, eigengap k", m.partition_), (f"Spectral, told k = {true_k}", told),
               ("Modularity (resolution 1)", mod)]
    with _figure((15.0, 4.9)) as fig:
        axes = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.2, 1.2, 1]})
        idx = np.arange(1, len(lap) + 1)
        for ax in axes[:2]:
            ax.axvline(true_k + 0.5, color="tab:green", lw=1.5,
                       label=f"true number of walls k = {true_k}")
            ax.axvline(chosen + 0.5, color="tab:red", lw=1.5, ls="--",
                       label=f"eigengap choice k = {chosen}")
            ax.grid(True, color="0.92", lw=0.6)
        axes[0].plot(idx, lap, "o-", color="0.25", ms=3, lw=0.8)
        axes[0].set_xlabel("index i of the eigenvalue (ascending)")
        axes[0].set_ylabel(r"eigenvalue $\lambda_i$ of $I - D^{-1/2} W D^{-1/2}$")
        axes[0].set_title(f"the {len(lap)} smallest Laplacian eigenvalues of the baselines' "
                          f"graph\n({A.shape[0]} k-means states): no clear break at k = {true_k}")
        axes[0].legend(loc="upper left", frameon=False)
        colours = np.where(idx[:-1] == chosen, "tab:red",
                           np.where(idx[:-1] == true_k, "tab:green", "0.55"))
        axes[1].bar(idx[:-1] + 0.5, gaps, 0.8, color=list(colours))
        axes[1].set_xlabel(r"i (gap between $\lambda_i$ and $\lambda_{i+1}$)")
        axes[1].set_ylabel(r"eigengap $\lambda_{i+1} - \lambda_i$")
        axes[1].set_title(f"eigengaps: the largest is after i = {chosen} "
                          f"({gaps[chosen - 1]:.3f});\nafter i = {true_k} it is only "
                          f"{gaps[true_k - 1]:.4f}" if true_k <= len(gaps) else
                          f"eigengaps: the largest is after i = {chosen}")
        axes[1].legend(loc="upper left", frameon=False)
        ax = axes[2]
        y = np.arange(len(results))[::-1]
        scores = [ari(wall, lab[states]) for _, lab in results]
        counts = [int(lab.max()) + 1 for _, lab in results]
        ax.barh(y, scores, 0.6, color=["tab:red", "tab:green", "tab:purple"])
        for yy, s, c in zip(y, scores, counts):
            ax.text(s + 0.01, yy, f"ARI {s:.2f}\n{c} groups", va="center", fontsize=8)
        ax.set_yticks(y, [name for name, _ in results])
        ax.set_xlim(0, 1.25)
        ax.set_xlabel("ARI of the train steps vs. the true wall")
        ax.set_title(f"same graph, three ways to cut it\n(true k = {true_k})")
        fig.suptitle(f"{dataset.name} (seed {dataset.seed}: {true_k} walls): each wall's chain of "
                     f"states is long and weakly linked, so the spectrum has many small gaps and "
                     f"the eigengap picks k = {chosen}, not {true_k}")
        fig.tight_layout(rect=(0, 0, 1, 0.93))
        return _save(fig, path)


def _first_scene_coverage(dataset):
    """(visits per sensor position of the first train scene, the scene's owner map, per-class
    coverage: the fraction of the positions whose whole patch lies on that class)."""
    from numpy.lib.stride_tricks import sliding_window_view
    world = dataset.world
    g, size = int(world.grid), int(getattr(world, "sensor_size", 3))
    obs = dataset.observations("train")
    first = obs.episode == obs.episode[0]
    xy = np.rint(np.asarray(obs.motor)[first]).astype(np.int64)
    n_pos = g - size + 1
    visits = np.zeros((n_pos, n_pos), np.int64)
    np.add.at(visits, (xy[:, 1], xy[:, 0]), 1)
    owner = np.asarray(dataset.truth("train").episodes["owner"][0], np.int64).reshape(g, g)
    win = sliding_window_view(owner, (size, size)).reshape(n_pos, n_pos, -1)
    cls = np.where((win == win[..., :1]).all(axis=-1), win[..., 0], -1)
    cover = {int(c): float((visits[cls == c] > 0).mean()) for c in np.unique(cls) if c >= 0}
    return visits, owner, cover, int(first.sum())


def _known_fraction(dataset, split: str = "test", clean: bool = False) -> dict[int, float]:
    """Per true patch class, the fraction of the split's steps whose reading is a state of the
    first train scene (exact patch identity, graph.PatchStates, as the baselines)."""
    from . import graph
    obs = dataset.observations("train")
    first = obs.episode == obs.episode[0]
    ref = dataset.truth("train").steps["clean_sensor"] if clean else obs.sensor
    model = graph.PatchStates().fit(np.asarray(ref)[first])
    truth = dataset.truth(split).steps
    sensor = truth["clean_sensor"] if clean else dataset.observations(split).sensor
    states = model.transform(np.asarray(sensor))
    patch = np.asarray(truth["patch"], np.int64)
    return {int(c): float((states[patch == c] >= 0).mean()) for c in np.unique(patch) if c >= 0}


def _class_names(n: int) -> list[str]:
    return ["background"] + [f"object {k}" for k in range(1, n)]


def _recognised_bars(ax, classes: list[int], series: list[tuple[str, dict, str]],
                     ylabel: str, title: str) -> None:
    """Two bars per class (one per series: label, {class: fraction}, colour), values on top."""
    x = np.arange(len(classes))
    for off, (label, values, colour) in zip((-0.2, 0.2), series):
        vals = [values.get(c, 0.0) for c in classes]
        ax.bar(x + off, vals, 0.4, color=colour, label=label)
        for xx, v in zip(x + off, vals):
            ax.text(xx, v + 0.01, f"{v:.2f}", ha="center", fontsize=7)
    ax.set_xticks(x, _class_names(max(classes) + 1))
    ax.set_ylim(0, 1.12)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="upper left", frameon=False)


def objects_local_challenge(objects, local, path: str | Path) -> Path:
    """objects vs objects-local: the sensor positions the first scene visits (the baselines'
    differential method keeps only that scene's patches as states), with the objects outlined,
    and per true class the fraction of test steps whose patch is such a state (the others fall
    back to the background's subgraph)."""
    _matplotlib()
    import matplotlib
    panels = [(ds, *_first_scene_coverage(ds)) for ds in (objects, local)]
    known = [_known_fraction(ds) for ds in (objects, local)]
    size = int(getattr(objects.world, "sensor_size", 3))
    half = size // 2
    with _figure((15.0, 5.6), layout="constrained") as fig:
        axes = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1, 1, 1.05]})
        vmax = max(int(p[1].max()) for p in panels)
        blues = matplotlib.colormaps["Blues"]
        cmap = matplotlib.colors.ListedColormap(blues(np.linspace(0.3, 1.0, 256)))
        cmap = cmap.with_extremes(bad="white")
        for i, (ax, (ds, visits, owner, cover, n_steps)) in enumerate(zip(axes[:2], panels)):
            g = owner.shape[0]
            canvas = np.zeros((g, g))
            canvas[half:half + visits.shape[0], half:half + visits.shape[1]] = visits
            im = ax.imshow(np.ma.masked_equal(canvas, 0), cmap=cmap, vmin=1, vmax=max(vmax, 2),
                           interpolation="nearest")
            padded = np.pad(owner, 1, constant_values=-1)
            grid = np.arange(-1, g + 1)
            for k in range(1, int(owner.max()) + 1):
                colour = _OBJECT_COLOURS[k % len(_OBJECT_COLOURS)]
                ax.contour(grid, grid, (padded == k).astype(float), levels=[0.5], colors=[colour],
                           linewidths=1.8)
                yy, xx = np.nonzero(owner == k)
                ax.text(xx.mean(), yy.mean(), f"object {k}\n{100 * cover.get(k, 0):.0f}% seen",
                        ha="center", va="center", fontsize=8, color=colour, weight="bold",
                        bbox={"facecolor": "white", "alpha": 0.8, "lw": 0, "pad": 1.5})
            ax.set_xlim(-1.5, g + 0.5)
            ax.set_ylim(g + 0.5, -1.5)
            frac = float((visits > 0).mean())
            ax.set_title(f"{ds.name}, train scene 0: {n_steps:,} steps visit\n{frac:.0%} of the "
                         f"{visits.size:,} sensor positions (white: never)")
            ax.set_xlabel("x (element; patch centre)")
            ax.set_ylabel("y (element; patch centre)")
            if i == 1:
                cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02)
                cb.set_label("visits of the position in scene 0")
        ax = axes[2]
        classes = sorted(set(known[0]) | set(known[1]))
        _recognised_bars(ax, classes, [(objects.name, known[0], "tab:blue"),
                                       (local.name, known[1], "tab:red")],
                         "fraction of test steps whose patch is a state",
                         "test steps recognised (patch seen in scene 0); the rest\n"
                         "fall back to the background's subgraph")
        obj_local = [known[1][c] for c in classes if c > 0]
        fig.suptitle(f"objects-local: a local walk (<= {local.world.max_step} elements per "
                     f"command) covers {(panels[1][1] > 0).mean():.0%} of the first scene, whose "
                     "patches are the differential method's only states,\nso only "
                     f"{min(obj_local):.0%}-{max(obj_local):.0%} of each object's test patches "
                     "are known states; the rest are labelled background")
        return _save(fig, path)


def objects_noisy_challenge(noisy, path: str | Path) -> Path:
    """objects-noisy: distinct exact readings (graph.PatchStates' states) against steps for the
    noisy sensor and for the clean readings of the same run (hidden ``clean_sensor``); in how
    many train scenes each first-scene state recurs; and per class the fraction of test steps
    whose reading is a first-scene state."""
    _matplotlib()
    from . import graph
    obs = noisy.observations("train")
    truth = noisy.truth("train").steps
    if "clean_sensor" not in truth:
        raise ValueError(f"{noisy.name} has no clean_sensor truth: not a noisy objects dataset")
    first = obs.episode == obs.episode[0]
    n_scenes = int(np.unique(obs.episode).size)
    curves, presence = {}, {}
    for kind, sensor in (("noisy sensor", obs.sensor), ("clean readings, same run",
                                                         truth["clean_sensor"])):
        sensor = np.ascontiguousarray(sensor)
        _, first_idx = np.unique(graph._rows_as_void(sensor), return_index=True)
        curves[kind] = np.sort(first_idx)
        model = graph.PatchStates().fit(sensor[first])
        states = model.transform(sensor)
        ok = states >= 0
        pairs = np.unique(np.column_stack([states[ok], obs.episode[ok]]), axis=0)
        presence[kind] = np.bincount(pairs[:, 0], minlength=model.n_states)
    known = {"noisy sensor": _known_fraction(noisy),
             "clean readings, same run": _known_fraction(noisy, clean=True)}
    colours = {"noisy sensor": "tab:red", "clean readings, same run": "tab:blue"}
    n = len(obs)
    with _figure((15.0, 4.9)) as fig:
        axes = fig.subplots(1, 3)
        ax = axes[0]
        for kind, idx in curves.items():
            ax.plot(idx + 1, np.arange(1, len(idx) + 1), color=colours[kind], lw=1.6,
                    label=f"{kind}: {len(idx):,} states")
        ax.plot([1, n], [1, n], color="k", ls=":", lw=1.2, zorder=3,
                label="every reading new (y = x)")
        ax.axvline(int(first.sum()), color="0.3", ls="--", lw=0.8, label="end of train scene 0")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("train steps read")
        ax.set_ylabel("distinct readings (exact patch identity)")
        ax.set_title(f"states vs. steps: {len(curves['noisy sensor']) / n:.0%} of the {n:,} noisy "
                     f"readings\nare distinct, {len(curves['clean readings, same run']) / n:.0%} "
                     "of the clean ones")
        ax.legend(loc="upper left", frameon=False)
        ax = axes[1]
        at_least = np.arange(1, n_scenes + 1)
        for kind, pres in presence.items():
            surv = (pres[None, :] >= at_least[:, None]).mean(axis=1)
            ax.step(at_least, surv, where="post", color=colours[kind], lw=1.8,
                    label=f"{kind} ({len(pres):,} scene-0 states)")
        ax.set_xlabel(f"n: number of train scenes (of {n_scenes})")
        ax.set_ylabel("fraction of scene-0 states seen in >= n scenes")
        ax.set_ylim(-0.03, 1.05)
        ax.set_xlim(0, n_scenes + 1)
        ax.grid(True, color="0.92", lw=0.6)
        ax.set_title(f"recurrence: {np.mean(presence['noisy sensor'] > 1):.0%} of the noisy "
                     f"scene-0 states recur in another\nscene "
                     f"({np.mean(presence['clean readings, same run'] > 1):.0%} of the clean ones;"
                     f" median {np.median(presence['clean readings, same run']):.0f} scenes)")
        ax.legend(loc="upper right", frameon=False)
        ax = axes[2]
        classes = sorted(set(known["noisy sensor"]) | set(known["clean readings, same run"]))
        _recognised_bars(ax, classes, [(kind, known[kind], colours[kind])
                                       for kind in ("clean readings, same run", "noisy sensor")],
                         "fraction of test steps whose reading is a state",
                         "test steps recognised (reading seen in scene 0):\n"
                         "with noise none, so every step gets one label (ARI 0)")
        sd = getattr(noisy.world, "noise_sd", None)
        fig.suptitle(f"objects-noisy: with sensor noise (sd {sd}) exact patch identity sees every "
                     "reading as a new state, so no first-scene transition ever recurs and the "
                     "graph carries no structure")
        fig.tight_layout(rect=(0, 0, 1, 0.93))
        return _save(fig, path)


def _retina_statistics(dataset, seed: int = 0):
    """The Spectral baseline's field-pair information on a retina dataset, divided by the target
    code's entropy (graph.visual_field_map accepts a source at 0.5), a pixel-level statistic of
    the same pairs (mean over the target's pixels of the largest |correlation| with a source
    pixel, before vs. after the saccade), the true-pair mask and the map accuracy."""
    from . import graph
    from .methods import resolve_class
    from .metrics import map_accuracy
    obs = dataset.observations("train")
    m = resolve_class("spectral")(seed=seed).fit(obs)
    info = np.asarray(m.field_information_)                       # (Q, A, B) bits
    commands = np.asarray(obs.description["commands"])
    codes = graph.encode_fields(obs, m.codebook_)
    i, j = obs.transitions()
    sacc = np.all(obs.command[j][:, None, :] == commands[None], axis=2).argmax(axis=1)
    n_q, n_f, k = info.shape[0], info.shape[1], len(m.codebook_)
    ent = np.zeros((n_q, n_f))
    pixel = np.zeros((n_q, n_f, n_f))
    fields = graph.field_contents(obs).astype(np.float64)          # (n, F, P)
    for q in range(n_q):                                          # 8 x 4: a fixed, tiny loop
        sel = sacc == q
        before, after = fields[i[sel]], fields[j[sel]]
        for b in range(n_f):
            p = np.bincount(codes[j[sel], b], minlength=k) / max(sel.sum(), 1)
            ent[q, b] = -np.sum(p[p > 0] * np.log2(p[p > 0]))
            y = after[:, b] - after[:, b].mean(axis=0)
            for a in range(n_f):
                x = before[:, a] - before[:, a].mean(axis=0)
                norm = np.outer(np.linalg.norm(x, axis=0), np.linalg.norm(y, axis=0))
                with np.errstate(invalid="ignore", divide="ignore"):
                    corr = np.where(norm > 0, np.abs(x.T @ y) / norm, 0.0)
                pixel[q, a, b] = corr.max(axis=0).mean()
    vf = np.asarray(dataset.world.visual_field_map())
    true = np.zeros(info.shape, bool)
    qq, bb = np.nonzero(vf >= 0)
    true[qq, vf[qq, bb], bb] = True
    ratio = info / np.maximum(ent, 1e-12)[:, None, :]
    return {"ratio": ratio, "pixel": pixel, "true": true, "sacc": sacc, "fields": fields,
            "i": i, "j": j, "vf": vf,
            "accuracy": float(map_accuracy(m.visual_field_map_, vf))}


def retina_naive_challenge(datasets, path: str | Path, *, seed: int = 0) -> Path:
    """retina, retina-naive, retina-noise, retina-naive-noise: the Spectral baseline's field-pair
    information over the target code's entropy for the true source pairs and all other pairs,
    against the acceptance threshold 0.5; the same pairs by a pixel-level statistic that ignores
    the pixel order; and the pixel correlations of one true pair of the last dataset."""
    _matplotlib()
    stats = [(ds, _retina_statistics(ds, seed)) for ds in datasets]
    rng = np.random.default_rng(0)
    with _figure((15.0, 5.2)) as fig:
        axes = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.25, 1.25, 0.9]})
        names = [f"{ds.name}\n{getattr(ds.world, 'kind', '')}\nVF acc {s['accuracy']:.3f}"
                 for ds, s in stats]
        for ax, key, floor in ((axes[0], "ratio", 1e-4), (axes[1], "pixel", None)):
            for x, (ds, s) in enumerate(stats):
                v, t = s[key], s["true"]
                for mask, colour, lab in ((~t, "0.55", "other (source, target) pairs"),
                                          (t, "tab:orange", "true source pairs")):
                    vals = v[mask]
                    if floor is not None:
                        vals = np.maximum(vals, floor)
                    jitter = (rng.random(len(vals)) - 0.5) * 0.36 + (0.2 if mask is t else -0.2)
                    ax.scatter(x + jitter, vals, s=9, color=colour, lw=0,
                               label=lab if x == 0 else None, zorder=3)
            ax.set_xticks(np.arange(len(stats)), names, fontsize=7)
            ax.set_xlim(-0.6, len(stats) - 0.4)
            ax.grid(True, axis="y", color="0.92", lw=0.6)
        ax = axes[0]
        ax.set_yscale("log")
        ax.axhline(0.5, color="tab:red", ls="--", lw=1.2,
                   label="acceptance threshold (0.5 x entropy)")
        ax.set_ylabel("field-pair information / entropy of the target code\n"
                      "(values below 1e-4 drawn at 1e-4)")
        name, r, t = stats[-1][0].name, stats[-1][1]["ratio"], stats[-1][1]["true"]
        ax.set_title("Spectral baseline: code information per (saccade, source, target);\n"
                     f"{name}: true pairs {r[t].min():.3f}-{r[t].max():.3f}, others <= "
                     f"{r[~t].max():.3f}", fontsize=9)
        ax.legend(loc="lower left", frameon=True, fontsize=7)
        ax = axes[1]
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("mean over target pixels of max |corr| with a source pixel")
        last = stats[-1][1]
        ax.set_title("order-free pixel statistic of the same pairs: the map\nis still there "
                     f"({stats[-1][0].name}: true min {last['pixel'][last['true']].min():.2f}, "
                     f"other max {last['pixel'][~last['true']].max():.2f})", fontsize=9)
        ax.legend(loc="upper left", bbox_to_anchor=(0.0, 0.95), frameon=False, fontsize=7)
        ax = axes[2]
        ds, s = stats[-1]
        q, a, b = (int(v) for v in np.argwhere(s["true"])[0])
        sel = s["sacc"] == q
        x = s["fields"][s["i"][sel], a]
        y = s["fields"][s["j"][sel], b]
        x, y = x - x.mean(axis=0), y - y.mean(axis=0)
        norm = np.outer(np.linalg.norm(x, axis=0), np.linalg.norm(y, axis=0))
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = np.where(norm > 0, np.abs(x.T @ y) / norm, 0.0)
        im = ax.imshow(corr, cmap="magma", vmin=0, vmax=1, interpolation="nearest")
        ax.set_xlabel(f"pixel of field {b} after (agent's order)\n"
                      "(fields 0 TL, 1 TR, 2 BL, 3 BR)")
        ax.set_ylabel(f"pixel of field {a} before (agent's order)")
        cmd_names = ds.observations("train").description.get("command_names")
        qname = cmd_names[q] if cmd_names else f"saccade {q}"
        ax.set_title(f"{ds.name}, {qname}: field {a} -> {b}\n|corr| of pixels: a hidden "
                     "permutation", fontsize=9)
        cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03)
        cb.set_label("|correlation| before/after")
        fig.suptitle("retina-naive: a fixed pixel permutation per field keeps the codes of "
                     "uniform black/white squares alike (VF acc stays 1), but scrambles\n"
                     "white-noise codes, so no field pair reaches the threshold (VF acc = the "
                     "all -1 map); the map is still learnable from pixel correlations")
        fig.tight_layout(rect=(0, 0, 1, 0.93))
        return _save(fig, path)


#: the challenge figures: file name -> the datasets each needs
CHALLENGE_FIGURES = {
    "challenge-wall-lowdata.png": ("wall-lowdata", "wall"),
    "challenge-wall-unknown-k.png": ("wall-unknown-k",),
    "challenge-objects-local.png": ("objects", "objects-local"),
    "challenge-objects-noisy.png": ("objects-noisy",),
    "challenge-retina-naive.png": ("retina", "retina-naive", "retina-noise", "retina-naive-noise"),
}


def plot_challenges(out_dir: str | Path, seed: int = 0, *,
                    overrides: Mapping[str, Mapping[str, Any]] | None = None,
                    n_states: int = 430) -> list[Path]:
    """The challenge figures (``challenge-*.png``) on the instances of ``seed``.

    ``overrides`` maps a dataset name to spec overrides and ``n_states`` is the wall's number of
    k-means states (both for small, fast figures).
    """
    _matplotlib()
    from . import load
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    overrides = dict(overrides or {})

    def get(name):
        return load(name, seed=seed, overrides=overrides.get(name))

    draw = {
        "challenge-wall-lowdata.png": lambda p, d: wall_lowdata_challenge(
            *d, p, n_states=n_states, seed=seed),
        "challenge-wall-unknown-k.png": lambda p, d: wall_unknown_k_challenge(
            *d, p, n_states=n_states, seed=seed),
        "challenge-objects-local.png": lambda p, d: objects_local_challenge(*d, p),
        "challenge-objects-noisy.png": lambda p, d: objects_noisy_challenge(*d, p),
        "challenge-retina-naive.png": lambda p, d: retina_naive_challenge(d, p, seed=seed),
    }
    return [draw[name](out / name, [get(n) for n in names])
            for name, names in CHALLENGE_FIGURES.items()]


# -- 7. everything -----------------------------------------------------------------------------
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
           "difficulty_sweep", "sweep_table", "plot_all", "wall_lowdata_challenge",
           "wall_unknown_k_challenge", "objects_local_challenge", "objects_noisy_challenge",
           "retina_naive_challenge", "plot_challenges"]
