"""Why the baselines fail on each challenge dataset: one figure per challenge.

* :func:`wall_lowdata_challenge` — too few training steps: walls never visited, a sparse graph.
* :func:`wall_unknown_k_challenge` — the eigengap does not find the number of walls.
* :func:`objects_local_challenge` — a local walk covers little of the first scene.
* :func:`objects_noisy_challenge` — with sensor noise about half the readings are new states.
* :func:`retina_naive_challenge` — a pixel permutation hides the visual field from the codes.
* :func:`plot_challenges` draws them all (``challenge-*.png``, :data:`CHALLENGE_FIGURES`).

The numbers come from :mod:`smcbench.analysis`; this module only draws them.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

from .. import analysis
from ..dataset import load
from .figures import class_names, figure, object_colour, require_matplotlib, save

if TYPE_CHECKING:
    from .. import Dataset


# -- drawing helpers ---------------------------------------------------------------------------
def _block_matrix(ax: Any, M: np.ndarray, block: np.ndarray, vmax: float, label: str) -> Any:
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


def wall_lowdata_challenge(lowdata: Dataset, full: Dataset, path: str | Path, *,
                           n_states: int = 430, seed: int = 0) -> Path:
    """wall-lowdata against the standard wall: which wall positions the training split visits
    (and how much of the test split lies on walls never seen), and the transition counts of the
    baselines' k-means states sorted by the true wall of each state, for both amounts of data."""
    require_matplotlib()
    rows = [(ds, *analysis.wall_state_blocks(ds, n_states, seed)) for ds in (lowdata, full)]
    n_walls = int(lowdata.world.n_walls)
    test_wall = np.asarray(lowdata.truth("test").steps[lowdata.world.truth_label], np.int64)
    low_counts, test_counts, unseen, unseen_test = analysis.truth_coverage(rows[0][1], test_wall,
                                                                           n_walls)
    full_counts = np.bincount(rows[1][1], minlength=n_walls)
    n_low, n_full = len(rows[0][1]), len(rows[1][1])
    with figure((15.0, 5.4), layout="constrained") as fig:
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
        return save(fig, path)


def wall_unknown_k_challenge(dataset: Dataset, path: str | Path, *, n_states: int = 430,
                             k_max: int = 60, seed: int = 0) -> Path:
    """wall-unknown-k: the normalised-Laplacian spectrum of the baselines' graph with the true
    number of walls and the Spectral baseline's eigengap choice marked, the gaps themselves, and
    the number of groups and train ARI of eigengap-Spectral, Spectral told the true k and
    modularity (resolution 1, the Modularity baseline's unknown-k rule) on the same graph."""
    require_matplotlib()
    cuts = analysis.unknown_k_cuts(dataset, n_states, k_max, seed)
    true_k, chosen, lap, gaps = cuts.true_k, cuts.chosen, cuts.spectrum, cuts.gaps
    with figure((15.0, 4.9)) as fig:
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
                          f"graph\n({cuts.n_nodes} k-means states): no clear break at k = {true_k}")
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
        y = np.arange(len(cuts.names))[::-1]
        ax.barh(y, cuts.scores, 0.6, color=["tab:red", "tab:green", "tab:purple"])
        for yy, s, c in zip(y, cuts.scores, cuts.groups):
            ax.text(s + 0.01, yy, f"ARI {s:.2f}\n{c} groups", va="center", fontsize=8)
        ax.set_yticks(y, list(cuts.names))
        ax.set_xlim(0, 1.25)
        ax.set_xlabel("ARI of the train steps vs. the true wall")
        ax.set_title(f"same graph, three ways to cut it\n(true k = {true_k})")
        fig.suptitle(f"{dataset.name} (seed {dataset.seed}: {true_k} walls): each wall's chain of "
                     f"states is long and weakly linked, so the spectrum has many small gaps and "
                     f"the eigengap picks k = {chosen}, not {true_k}")
        fig.tight_layout(rect=(0, 0, 1, 0.93))
        return save(fig, path)


def _recognised_bars(ax: Any, classes: list[int], series: list[tuple[str, dict, str]],
                     ylabel: str, title: str) -> None:
    """Two bars per class (one per series: label, {class: fraction}, colour), values on top."""
    x = np.arange(len(classes))
    for off, (label, values, colour) in zip((-0.2, 0.2), series):
        vals = [values.get(c, 0.0) for c in classes]
        ax.bar(x + off, vals, 0.4, color=colour, label=label)
        for xx, v in zip(x + off, vals):
            ax.text(xx, v + 0.01, f"{v:.2f}", ha="center", fontsize=7)
    ax.set_xticks(x, class_names(max(classes) + 1))
    ax.set_ylim(0, 1.12)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="upper left", frameon=False)


def objects_local_challenge(objects: Dataset, local: Dataset, path: str | Path) -> Path:
    """objects vs objects-local: the sensor positions the first scene visits (the baselines'
    differential method keeps only that scene's patches as states), with the objects outlined,
    and per true class the fraction of test steps whose patch is such a state (the others fall
    back to the background's subgraph)."""
    require_matplotlib()
    import matplotlib
    panels = [(ds, *analysis.first_scene_coverage(ds)) for ds in (objects, local)]
    known = [analysis.known_fraction(ds) for ds in (objects, local)]
    size = int(getattr(objects.world, "sensor_size", 3))
    half = size // 2
    with figure((15.0, 5.6), layout="constrained") as fig:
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
                colour = object_colour(k)
                ax.contour(grid, grid, (padded == k).astype(float), levels=[0.5], colors=[colour],
                           linewidths=1.8)
                yy, xx = np.nonzero(owner == k)
                ax.text(xx.mean(), yy.mean(), f"object {k}\n{100 * cover.get(k, 0):.0f}% seen",
                        ha="center", va="center", fontsize=8, color=colour, weight="bold",
                        bbox={"facecolor": "white", "alpha": 0.8, "lw": 0, "pad": 1.5})
            ax.set_xlim(-1.5, g + 0.5)
            ax.set_ylim(g + 0.5, -1.5)
            st = int(getattr(ds.world, "stride", 1))
            frac = float((visits[::st, ::st] > 0).mean())
            ax.set_title(f"{ds.name}, train scene 0: {n_steps:,} steps visit\n{frac:.0%} of the "
                         f"{visits[::st, ::st].size:,} sensor positions (white: never)")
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
                     f"command) covers {(panels[1][1][::st, ::st] > 0).mean():.0%} of the first scene, whose "
                     "patches are the differential method's only states,\nso only "
                     f"{min(obj_local):.0%}-{max(obj_local):.0%} of each object's test patches "
                     "are known states; the rest are labelled background")
        return save(fig, path)


def objects_noisy_challenge(noisy: Dataset, path: str | Path) -> Path:
    """objects-noisy: distinct exact readings (PatchStates' states) against steps for the
    noisy sensor and for the clean readings of the same run (hidden ``clean_sensor``); in how
    many train scenes each first-scene state recurs; and per class the fraction of test steps
    whose reading is a first-scene state."""
    require_matplotlib()
    obs = noisy.observations("train")
    truth = noisy.truth("train").steps
    if "clean_sensor" not in truth:
        raise ValueError(f"{noisy.name} has no clean_sensor truth: not a noisy objects dataset")
    first = obs.episode == obs.episode[0]
    n_scenes = int(np.unique(obs.episode).size)
    sensors = {"noisy sensor": obs.sensor, "clean readings, same run": truth["clean_sensor"]}
    curves = {kind: analysis.first_occurrences(s) for kind, s in sensors.items()}
    presence = {kind: analysis.scene_presence(s, obs.episode) for kind, s in sensors.items()}
    known = {"noisy sensor": analysis.known_fraction(noisy),
             "clean readings, same run": analysis.known_fraction(noisy, clean=True)}
    colours = {"noisy sensor": "tab:red", "clean readings, same run": "tab:blue"}
    n = len(obs)
    with figure((15.0, 4.9)) as fig:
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
        for kind, pres in presence.items():
            at_least, surv = analysis.recurrence_curve(pres, n_scenes)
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
                         "test steps recognised (reading seen in scene 0); the rest\n"
                         "fall back to the least recurrent subgraph")
        sd = getattr(noisy.world, "noise_sd", None)
        exact = float(np.mean(np.all(np.asarray(obs.sensor)
                                     == np.asarray(truth["clean_sensor"]), axis=1)))
        fig.suptitle(f"objects-noisy: with sensor noise (sd {sd}) {exact:.0%} of the readings are "
                     "exactly the clean patch; only those recur, so exact patch identity keeps "
                     "part of the graph's structure")
        fig.tight_layout(rect=(0, 0, 1, 0.93))
        return save(fig, path)


def retina_naive_challenge(datasets: Sequence[Dataset], path: str | Path, *,
                           seed: int = 0) -> Path:
    """retina, retina-naive, retina-noise, retina-naive-noise: the Spectral baseline's field-pair
    information over the target code's entropy for the true source pairs and all other pairs,
    against the acceptance threshold 0.5; the same pairs by a pixel-level statistic that ignores
    the pixel order; and the pixel correlations of one true pair of the last dataset."""
    require_matplotlib()
    stats = [(ds, analysis.retina_statistics(ds, seed)) for ds in datasets]
    rng = np.random.default_rng(0)
    with figure((15.0, 5.2)) as fig:
        axes = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.25, 1.25, 0.9]})
        names = [f"{ds.name}\n{getattr(ds.world, 'kind', '')}\nVF acc {s.accuracy:.3f}"
                 for ds, s in stats]
        for ax, key, floor in ((axes[0], "ratio", 1e-4), (axes[1], "pixel", None)):
            for x, (ds, s) in enumerate(stats):
                v, t = getattr(s, key), s.true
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
        name, r, t = stats[-1][0].name, stats[-1][1].ratio, stats[-1][1].true
        ax.set_title("Spectral baseline: code information per (saccade, source, target);\n"
                     f"{name}: true pairs {r[t].min():.3f}-{r[t].max():.3f}, others <= "
                     f"{r[~t].max():.3f}", fontsize=9)
        ax.legend(loc="lower left", frameon=True, fontsize=7)
        ax = axes[1]
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("mean over target pixels of max |corr| with a source pixel")
        last = stats[-1][1]
        ax.set_title("order-free pixel statistic of the same pairs: the map\nis still there "
                     f"({stats[-1][0].name}: true min {last.pixel[last.true].min():.2f}, "
                     f"other max {last.pixel[~last.true].max():.2f})", fontsize=9)
        ax.legend(loc="upper left", bbox_to_anchor=(0.0, 0.95), frameon=False, fontsize=7)
        ax = axes[2]
        ds, s = stats[-1]
        q, a, b = (int(v) for v in np.argwhere(s.true)[0])
        sel = s.saccade == q
        corr = analysis.abs_correlation(s.fields[s.before[sel], a], s.fields[s.after[sel], b])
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
        return save(fig, path)


#: the challenge figures: file name -> the datasets each needs
CHALLENGE_FIGURES = {
    "challenge-wall-lowdata.png": ("wall-lowdata", "wall"),
    "challenge-wall-unknown-k.png": ("wall-unknown-k",),
    "challenge-objects-local.png": ("objects", "objects-local"),
    "challenge-objects-noisy.png": ("objects-noisy",),
    "challenge-retina-naive.png": ("retina-paper", "retina-naive-paper", "retina-noise-paper",
                                   "retina-naive-noise-paper"),
}


def plot_challenges(out_dir: str | Path, seed: int = 0, *,
                    overrides: Mapping[str, Mapping[str, Any]] | None = None,
                    n_states: int = 430) -> list[Path]:
    """The challenge figures (``challenge-*.png``) on the instances of ``seed``.

    ``overrides`` maps a dataset name to spec overrides and ``n_states`` is the wall's number of
    k-means states (both for small, fast figures).
    """
    require_matplotlib()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    overrides = dict(overrides or {})

    def get(name: str) -> Dataset:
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
