"""The numbers the figures show, computed apart from drawing them (:mod:`smcbench.plot` draws).

Each function takes fitted methods, observations, datasets or result records and returns plain
arrays, dicts or small named tuples, so the statistics a figure prints can be tested and reused
without matplotlib.  Nothing here shapes a score: it is presentation, like the figures.

* ordering and matching: :func:`subgraph_order`, :func:`pool_matrix`, :func:`rank_labels`,
  :func:`order_by_reading`, :func:`match_labels`, :func:`subsample`, :func:`truth_order`;
* retina: :func:`retina_conditionals`, :func:`abs_correlation`, :func:`retina_statistics`;
* the difficulty sweep: :func:`sweep_ratio`, :func:`sweep_table`, :func:`sweep_curve`;
* wall challenges: :func:`wall_states`, :func:`wall_state_blocks`, :func:`truth_coverage`,
  :func:`laplacian_spectrum`, :func:`unknown_k_cuts`;
* objects challenges: :func:`first_scene_coverage`, :func:`known_fraction`,
  :func:`first_occurrences`, :func:`scene_presence`, :func:`recurrence_curve`;
* what solves what (from records): :func:`what_solves_what`, :func:`what_solves_markdown`.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, NamedTuple

import numpy as np
import scipy.sparse as sp
from numpy.lib.stride_tricks import sliding_window_view
from scipy.optimize import linear_sum_assignment
from scipy.sparse.csgraph import reverse_cuthill_mckee

from . import graph, partition
from .states import KMeansStates, PatchStates, encode_fields, field_codebook, field_contents, sensorimotor_features
from .methods import resolve_class
from .metrics import ari, map_accuracy
from .leaderboard import SWEEP_PREFIX, standard_sweep_ratio, sweep_ratio
from .records import Record, iter_records
from .statistics import Interval, sign_flip_pvalue, t_interval

if TYPE_CHECKING:
    from . import Dataset, Observations


# -- ordering and matching -----------------------------------------------------------------------
def subgraph_order(T: sp.csr_matrix, part: np.ndarray, dense: np.ndarray | None) -> np.ndarray:
    """States sorted by subgraph; inside a subgraph, by reverse Cuthill-McKee of its links (so
    chains such as the wall's show as bands; deterministic), or in index order if the block is
    (nearly) complete and no order would show anything.  ``dense`` is ``T.toarray()`` or None
    (then each block is densified on its own, up to 4000 states)."""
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


def pool_matrix(M: np.ndarray, size: int) -> tuple[np.ndarray, int]:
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


def rank_labels(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distinct labels, each label's rank 0..n-1)."""
    uniq, rank = np.unique(np.asarray(labels), return_inverse=True)
    return uniq, rank.ravel()


def order_by_reading(labels: np.ndarray,
                     reading: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(distinct labels, each step's label rank, each label's place when the labels are sorted
    by the mean reading of their unsaturated steps, ties by label): on the wall, neighbouring
    walls get neighbouring places, nearest first."""
    uniq, rank = rank_labels(labels)
    smax = reading.max() if len(reading) else 0.0
    w = (reading < smax).astype(np.float64)
    num = np.bincount(rank, weights=reading * w, minlength=len(uniq))
    den = np.bincount(rank, weights=w, minlength=len(uniq))
    mean = np.where(den > 0, num / np.maximum(den, 1e-12), np.inf)
    place = np.empty(len(uniq), np.int64)
    place[np.lexsort((uniq, mean))] = np.arange(len(uniq))
    return uniq, rank, place


def match_labels(pred: np.ndarray, true: np.ndarray, n_true: int) -> dict[int, int]:
    """Each predicted label's true class: the one it overlaps most (one-to-one, Hungarian); the
    labels left over get the indices ``n_true, n_true + 1, ...``."""
    uniq, rank = rank_labels(pred)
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


def subsample(n: int, size: int, seed: int = 0) -> np.ndarray:
    """Sorted indices of ``size`` of ``n`` items drawn without replacement (all if n <= size)."""
    if n <= size:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, size, replace=False))


def truth_order(states: np.ndarray, label: np.ndarray, key: np.ndarray,
                n_states: int) -> tuple[np.ndarray, np.ndarray]:
    """States sorted by the majority truth label of their steps, then by the mean of ``key``;
    returns (order, the label of each ordered state; -1 for a state with no step)."""
    uniq, lab = np.unique(label, return_inverse=True)
    table = np.zeros((n_states, len(uniq)))
    np.add.at(table, (states, lab.ravel()), 1)
    seen = table.sum(axis=1) > 0
    major = np.where(seen, uniq[table.argmax(axis=1)], -1)
    n = np.maximum(np.bincount(states, minlength=n_states), 1)
    mean_key = np.bincount(states, weights=key, minlength=n_states) / n
    order = np.lexsort((np.arange(n_states), mean_key,
                        np.where(seen, major, np.iinfo(np.int64).max)))
    return order, major[order]


# -- retina ---------------------------------------------------------------------------------------
class RetinaConditionals(NamedTuple):
    """``P(X^b_l | dM_q, X^a_k)`` of a retina split (see :func:`retina_conditionals`)."""

    conditionals: np.ndarray       #: (n_saccades, F*K, F*K); NaN where (a, k) never occurred
    per_saccade: np.ndarray        #: transitions per saccade
    n_fields: int


def retina_conditionals(obs: Observations, n_codes: int, seed: int = 0) -> RetinaConditionals:
    """``P(X^b_l | dM_q, X^a_k)`` for every saccade q: rows are (field a, code k) before, columns
    (field b, code l) after, over a k-means codebook of field contents (codes sorted by
    brightness) fitted on ``obs``; the field pairs a saccade shifts show as diagonals."""
    commands = np.asarray(obs.description["commands"])
    codebook = field_codebook(obs, n_codes, seed=seed)
    codebook = codebook[np.lexsort((np.arange(len(codebook)), codebook.mean(axis=1)))]
    codes = encode_fields(obs, codebook)                       # (n, F)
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
    return RetinaConditionals(cond, np.bincount(sacc, minlength=len(commands)), n_f)


def abs_correlation(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """|Pearson correlation| of every pixel of ``before`` (n, P) with every pixel of ``after``
    (n, P'), as a (P, P') matrix; 0 where a pixel is constant."""
    x = before - before.mean(axis=0)
    y = after - after.mean(axis=0)
    norm = np.outer(np.linalg.norm(x, axis=0), np.linalg.norm(y, axis=0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(norm > 0, np.abs(x.T @ y) / norm, 0.0)


@dataclass(frozen=True)
class RetinaStatistics:
    """What the Spectral baseline sees of a retina dataset's field pairs (train split)."""

    ratio: np.ndarray      #: (Q, F, F) field-pair information / entropy of the target code
    pixel: np.ndarray      #: (Q, F, F) mean over target pixels of the max |corr| with a source
    true: np.ndarray       #: (Q, F, F) bool: the true (saccade, source, target) pairs
    saccade: np.ndarray    #: saccade index of each transition
    fields: np.ndarray     #: (n, F, P) field contents of every step
    before: np.ndarray     #: step before each transition
    after: np.ndarray      #: step after each transition
    visual_field_map: np.ndarray  #: the world's true map
    accuracy: float        #: the baseline's visual-field map accuracy


def retina_statistics(dataset: Dataset, seed: int = 0) -> RetinaStatistics:
    """The Spectral baseline's field-pair information on a retina dataset divided by the target
    code's entropy (graph.visual_field_map accepts a source at 0.5), a pixel-level statistic of
    the same pairs that ignores the pixel order (mean over the target's pixels of the largest
    |correlation| with a source pixel, before vs. after the saccade), the true pairs and the
    baseline's map accuracy."""
    obs = dataset.observations("train")
    m = resolve_class("spectral")(seed=seed).fit(obs)
    info = np.asarray(m.field_information_)                       # (Q, A, B) bits
    commands = np.asarray(obs.description["commands"])
    codes = encode_fields(obs, m.codebook_)
    i, j = obs.transitions()
    sacc = np.all(obs.command[j][:, None, :] == commands[None], axis=2).argmax(axis=1)
    n_q, n_f, k = info.shape[0], info.shape[1], len(m.codebook_)
    ent = np.zeros((n_q, n_f))
    pixel = np.zeros((n_q, n_f, n_f))
    fields = field_contents(obs).astype(np.float64)          # (n, F, P)
    for q in range(n_q):                                          # 8 x 4: a fixed, tiny loop
        sel = sacc == q
        before, after = fields[i[sel]], fields[j[sel]]
        for b in range(n_f):
            p = np.bincount(codes[j[sel], b], minlength=k) / max(sel.sum(), 1)
            ent[q, b] = -np.sum(p[p > 0] * np.log2(p[p > 0]))
            for a in range(n_f):
                pixel[q, a, b] = abs_correlation(before[:, a], after[:, b]).max(axis=0).mean()
    vf = np.asarray(dataset.world.visual_field_map())
    true = np.zeros(info.shape, bool)
    qq, bb = np.nonzero(vf >= 0)
    true[qq, vf[qq, bb], bb] = True
    ratio = info / np.maximum(ent, 1e-12)[:, None, :]
    return RetinaStatistics(ratio=ratio, pixel=pixel, true=true, saccade=sacc, fields=fields,
                            before=i, after=j, visual_field_map=vf,
                            accuracy=float(map_accuracy(m.visual_field_map_, vf)))


# -- the difficulty sweep -------------------------------------------------------------------------
def sweep_table(records_dir: str | Path) -> dict[str, dict[float, list[float]]]:
    """method label -> R -> ARIs of the ok known-k ``wall-sweep-R`` records under a folder.

    Public seeds only (a private-seed run is another instance, drawn afresh), and no run of a
    method that fell back on another pipeline (its ARI is that pipeline's: the leaderboard
    marks it ‡).  Labels shared by records with different hyper-parameters get the parameters
    appended.
    """
    from .leaderboard import fell_back
    rows = []
    for _, rec in iter_records(Path(records_dir)):
        if rec.get("status") != "ok" or rec.get("track") != "known-k":
            continue
        if rec["dataset"].get("private_seed") is not None:
            continue
        if not rec["method"].get("reference") and fell_back(Record.from_dict(rec)):
            continue
        r = standard_sweep_ratio(str(rec["dataset"].get("name", "")))
        ari_ = (rec.get("metrics") or {}).get("ari")
        if r is None or ari_ is None:
            continue
        m = rec["method"]
        rows.append((str(m.get("label") or m.get("name")), m.get("params") or {}, r, float(ari_)))
    params_of: dict[str, set] = {}
    for label, params, _, _ in rows:
        params_of.setdefault(label, set()).add(repr(sorted(params.items())))
    table: dict[str, dict[float, list[float]]] = {}
    for label, params, r, ari_ in rows:
        if len(params_of[label]) > 1 and params:
            label = f"{label} ({', '.join(f'{k}={v}' for k, v in sorted(params.items()))})"
        table.setdefault(label, {}).setdefault(r, []).append(ari_)
    return table


class SweepCurve(NamedTuple):
    """One method's line of the difficulty sweep."""

    ratios: np.ndarray     #: R, ascending
    mean: np.ndarray       #: mean ARI over seeds at each R
    sd: np.ndarray         #: standard deviation over seeds at each R
    n_seeds: int           #: the most seeds at any R


def sweep_curve(aris: dict[float, list[float]]) -> SweepCurve:
    """Mean and s.d. over seeds of one method's ARIs per R (one entry of :func:`sweep_table`)."""
    rs = np.array(sorted(aris))
    vals = [np.asarray(aris[r]) for r in rs]
    return SweepCurve(rs, np.array([v.mean() for v in vals]), np.array([v.std() for v in vals]),
                      max(len(v) for v in vals))


# -- the wall challenges --------------------------------------------------------------------------
def wall_states(obs: Observations, n_states: int,
                seed: int) -> tuple[KMeansStates, sp.csr_matrix]:
    """The baselines' wall discretisation: k-means states of (sensor, motor) and their counts."""
    model = KMeansStates(n_states, seed=seed).fit(sensorimotor_features(obs))
    return model, graph.transition_counts(model.states_, obs.episode, n_states)


class StateBlocks(NamedTuple):
    """The baselines' transition counts on a dataset, states grouped by their true label."""

    truth: np.ndarray      #: the true label of every train step
    counts: np.ndarray     #: dense (n_states, n_states) counts, rows and columns in truth order
    block: np.ndarray      #: the majority true label of each ordered state (-1: never visited)
    nnz: int               #: non-zero counts


def wall_state_blocks(dataset: Dataset, n_states: int, seed: int) -> StateBlocks:
    """k-means states of a wall dataset's train split (:func:`wall_states`) ordered by their
    majority true label, then by the mean sensor angle of their steps."""
    obs = dataset.observations("train")
    truth = np.asarray(dataset.truth("train").steps[dataset.world.truth_label], np.int64)
    model, C = wall_states(obs, n_states, seed)
    theta = np.asarray(obs.motor, np.float64).reshape(len(obs), -1)[:, 0]
    order, block = truth_order(model.states_, truth, theta, n_states)
    return StateBlocks(truth, C.toarray()[np.ix_(order, order)], block, C.nnz)


class TruthCoverage(NamedTuple):
    """Which true labels a training split visits, and how much of a test split lies elsewhere."""

    train_counts: np.ndarray   #: train steps per label
    test_counts: np.ndarray    #: test steps per label
    unseen: np.ndarray         #: bool per label: no train step
    unseen_test: float         #: fraction of the test steps on an unseen label


def truth_coverage(train: np.ndarray, test: np.ndarray, n_labels: int) -> TruthCoverage:
    """Steps per true label (0..n_labels-1) of a train and a test split, and the fraction of
    test steps whose label the train split never visits."""
    train_counts = np.bincount(train, minlength=n_labels)
    test_counts = np.bincount(test, minlength=n_labels)
    unseen = train_counts == 0
    return TruthCoverage(train_counts, test_counts, unseen,
                         float(test_counts[unseen].sum() / max(test_counts.sum(), 1)))


def laplacian_spectrum(A: sp.sparray | sp.spmatrix | np.ndarray, n: int,
                       seed: int) -> np.ndarray:
    """The ``n`` smallest eigenvalues of ``I - D^-1/2 W D^-1/2``, ``W = symmetrize(A)``, over
    the nodes of positive degree: one minus the top eigenvalues ``partition.eigengap_k`` reads,
    computed by the same helpers with the same seed and tolerance."""
    S, active = partition.normalized_affinity(partition.symmetrize(A))
    vals, _ = partition.top_eigen(S, min(n, active.size), np.random.default_rng(seed), 1e-6)
    return 1.0 - vals


@dataclass(frozen=True)
class UnknownKCuts:
    """The baselines' graph of a wall dataset cut three ways (see :func:`unknown_k_cuts`)."""

    n_nodes: int           #: states of the graph
    true_k: int            #: the world's number of contingencies
    chosen: int            #: the Spectral baseline's eigengap choice of k
    spectrum: np.ndarray   #: the smallest normalised-Laplacian eigenvalues, ascending
    gaps: np.ndarray       #: ``gaps[i - 1] = spectrum[i] - spectrum[i - 1]``
    names: tuple[str, ...]  #: the three cuts
    scores: tuple[float, ...]  #: train ARI of each cut vs. the true label
    groups: tuple[int, ...]    #: groups of each cut


def unknown_k_cuts(dataset: Dataset, n_states: int, k_max: int, seed: int) -> UnknownKCuts:
    """The Spectral baseline with eigengap k on a wall dataset's train split, the spectrum it
    reads, and its graph cut by eigengap-Spectral, Spectral told the true k and modularity
    (resolution 1, the Modularity baseline's unknown-k rule): train ARI and groups of each."""
    obs = dataset.observations("train")
    truth = np.asarray(dataset.truth("train").steps[dataset.world.truth_label], np.int64)
    true_k = int(dataset.world.n_contingencies)
    m = resolve_class("spectral")(seed=seed, n_contingencies=None, n_states=n_states,
                                  k_max=k_max).fit(obs)
    A, states, chosen = m.affinity_, m.states_model_.states_, int(m.k_)
    k_used = min(k_max, A.shape[0] - 2)
    lap = laplacian_spectrum(A, k_used + 1, seed)
    mod = partition.modularity_partition(A, seed)
    told = partition.spectral_partition(A, true_k, seed)
    cuts = [("Spectral, eigengap k", m.partition_), (f"Spectral, told k = {true_k}", told),
            ("Modularity (resolution 1)", mod)]
    return UnknownKCuts(n_nodes=A.shape[0], true_k=true_k, chosen=chosen, spectrum=lap,
                        gaps=np.diff(lap), names=tuple(name for name, _ in cuts),
                        scores=tuple(ari(truth, lab[states]) for _, lab in cuts),
                        groups=tuple(int(lab.max()) + 1 for _, lab in cuts))


# -- the objects challenges -----------------------------------------------------------------------
class SceneCoverage(NamedTuple):
    """Where the first train scene of an objects dataset puts the sensor."""

    visits: np.ndarray             #: (n_pos, n_pos) visits per sensor position (row y, column x)
    owner: np.ndarray              #: (grid, grid) the scene's owner map (0 background)
    cover: dict[int, float]        #: per class, the visited fraction of its whole-patch positions
    n_steps: int                   #: steps of the scene


def first_scene_coverage(dataset: Dataset) -> SceneCoverage:
    """Visits per sensor position of the first train scene, the scene's owner map, and per class
    the fraction of the positions whose whole patch lies on that class that the scene visits
    (the baselines' differential method keeps only that scene's patches as states)."""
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
    # only the positions the sensor can take (a lattice of ``stride`` elements) count
    reach = np.zeros(cls.shape, bool)
    st = int(getattr(world, "stride", 1))
    reach[::st, ::st] = True
    cover = {int(c): float((visits[(cls == c) & reach] > 0).mean())
             for c in np.unique(cls[reach]) if c >= 0}
    return SceneCoverage(visits, owner, cover, int(first.sum()))


def known_fraction(dataset: Dataset, split: str = "test", clean: bool = False) -> dict[int, float]:
    """Per true patch class, the fraction of the split's steps whose reading is a state of the
    first train scene (exact patch identity, PatchStates, as the baselines); ``clean``
    reads the hidden noise-free readings of a noisy dataset instead of the sensor."""
    obs = dataset.observations("train")
    first = obs.episode == obs.episode[0]
    ref = dataset.truth("train").steps["clean_sensor"] if clean else obs.sensor
    model = PatchStates().fit(np.asarray(ref)[first])
    truth = dataset.truth(split).steps
    sensor = truth["clean_sensor"] if clean else dataset.observations(split).sensor
    states = model.transform(np.asarray(sensor))
    patch = np.asarray(truth["patch"], np.int64)
    return {int(c): float((states[patch == c] >= 0).mean()) for c in np.unique(patch) if c >= 0}


def first_occurrences(sensor: np.ndarray) -> np.ndarray:
    """The step of the first occurrence of each distinct reading (exact identity), ascending:
    its i-th entry is when the i-th state appears."""
    states = PatchStates().fit(np.ascontiguousarray(sensor)).states_
    return np.sort(np.unique(states, return_index=True)[1])


def scene_presence(sensor: np.ndarray, episode: np.ndarray) -> np.ndarray:
    """For each state of the first scene (exact readings, PatchStates), in how many
    scenes (episodes) it occurs."""
    sensor = np.ascontiguousarray(sensor)
    model = PatchStates().fit(sensor[episode == episode[0]])
    states = model.transform(sensor)
    ok = states >= 0
    pairs = np.unique(np.column_stack([states[ok], episode[ok]]), axis=0)
    return np.bincount(pairs[:, 0], minlength=model.n_states)


def recurrence_curve(presence: np.ndarray, n_scenes: int) -> tuple[np.ndarray, np.ndarray]:
    """(n = 1..n_scenes, the fraction of states seen in at least n scenes)."""
    at_least = np.arange(1, n_scenes + 1)
    return at_least, (presence[None, :] >= at_least[:, None]).mean(axis=1)


# -- what solves what ---------------------------------------------------------------------------
#: the paper's baselines: the best of them (by mean) on a column is where the gap starts
PAPER_BASELINES = ("spectral", "markov", "modularity")
#: reference rows that bound a column, in order of preference: the first one present is the
#: ceiling (the single-reading bound where the world has one, else the truth itself)
CEILINGS = ("@bound-single-reading", "@truth")
#: the margin over the best paper baseline by which a method counts as solving a challenge
WIN_MARGIN = 0.1
#: the p-value (of margin > WIN_MARGIN) at or below which the sweep's table marks a cell
SWEEP_P = 0.05
#: the sweep table's mark of a win (not the leaderboard's ◆, which marks a column's best group)
WIN_MARK = " ▲"
#: a ceiling less than this above the best baseline leaves no gap to close
MIN_GAP = 1e-9


@dataclass(frozen=True)
class GapRow:
    """One method on one challenge column: its score, the gap it closes and its margin.

    ``gap[s] = (score[s] - baseline[s]) / (ceiling[s] - baseline[s])`` on each seed ``s`` the
    three share (0: the best paper baseline, 1: the ceiling); ``margin[s] = score[s] -
    baseline[s]``; ``p_win`` is the one-sided paired sign-flip p-value that the margin exceeds
    :data:`WIN_MARGIN`.
    """

    method: str
    score: Interval | None
    gap: Interval | None
    margin: Interval | None
    p_win: float
    per_seed: dict[int, float]


@dataclass(frozen=True)
class ChallengeGap:
    """One challenge column (dataset and headline track): its best paper baseline, its
    ceiling and the rows of every other method, best gap first."""

    dataset: str
    track: str
    metric: str                     # the headline metric's title
    baseline: str | None
    baseline_score: Interval | None
    ceiling: str | None
    ceiling_score: Interval | None
    rows: list[GapRow]


def _column_scores(records: list[Record], name: str, track: str,
                   metric: str) -> dict[tuple[str, str], dict[int, float]]:
    """(kind, label) -> seed -> score of the public-seed ok records of one column; kind is
    "ref" (a reference row), "base" (a paper baseline run as published: its entry-point name,
    no hyper-parameters) or "method" (label with hyper-parameters), so that no submission
    can pass for a baseline or a ceiling by its label.  A run that fell back to another
    pipeline (:func:`smcbench.leaderboard.fell_back`) is left out: its number is not its
    method's."""
    from .leaderboard import fell_back
    out: dict[tuple[str, str], dict[int, float]] = {}
    for r in records:
        if (r.dataset.name, r.track) != (name, track) or not r.ok or r.dataset.private:
            continue
        if fell_back(r) and not r.method.reference:
            continue
        value = r.metric(metric)
        if not isinstance(value, (int, float)):
            continue
        m = r.method
        params = ", ".join(f"{k}={v}" for k, v in sorted(m.params.items()))
        if m.reference:
            key = ("ref", m.label + (f" ({params})" if params else ""))
        elif m.name in PAPER_BASELINES and not params:
            key = ("base", m.name)
        else:
            key = ("method", m.label + (f" ({params})" if params else ""))
        out.setdefault(key, {})[r.seed] = float(value)
    return out


def challenge_gap(records: Iterable[Any], name: str, track: str) -> ChallengeGap:
    """The gap closed on one column (:class:`ChallengeGap`) from result records (dicts or
    :class:`~smcbench.records.Record`).

    Seeds are paired: a method's seed counts only where the best baseline and the ceiling
    have that seed too.  Private-seed records are left out: each of their runs is a fresh
    instance, so no seed of theirs pairs with another method's.
    """
    from .spec import resolve
    from .worlds import WORLDS
    recs = [r if isinstance(r, Record) else Record.from_dict(r) for r in records]
    world = WORLDS[resolve(name).world]
    metric = world.headline
    scores = _column_scores(recs, name, track, metric)

    def mean(key: tuple[str, str]) -> float:
        return float(np.mean(list(scores[key].values())))

    base = [("base", b) for b in PAPER_BASELINES if ("base", b) in scores]
    best = max(base, key=lambda b: (mean(b), -base.index(b))) if base else None
    top = next((("ref", c) for c in CEILINGS if ("ref", c) in scores), None)
    rows = []
    for key in (k for k in scores if k[0] == "method"):
        seeds = sorted(set(scores[key]) & set(scores.get(best, {})) & set(scores.get(top, {})))
        v = np.array([scores[key][s] for s in seeds], dtype=float)
        b = np.array([scores[best][s] for s in seeds], dtype=float)
        c = np.array([scores[top][s] for s in seeds], dtype=float)
        ok = (c - b) > MIN_GAP
        gap = {int(s): float(g) for s, g in
               zip(np.asarray(seeds)[ok], (v - b)[ok] / (c - b)[ok])}
        margin = v - b
        rows.append(GapRow(key[1], t_interval(list(scores[key].values())),
                           t_interval(list(gap.values())), t_interval(list(margin)),
                           sign_flip_pvalue(margin - WIN_MARGIN) if seeds else 1.0, gap))
    rows.sort(key=lambda r: (-(r.gap.mean if r.gap else -np.inf), r.method))
    return ChallengeGap(name, track, world.headline_title, best[1] if best else None,
                        t_interval(list(scores[best].values())) if best else None,
                        top[1] if top else None,
                        t_interval(list(scores[top].values())) if top else None, rows)


def challenge_columns() -> list[tuple[str, str]]:
    """The headline's challenge columns: (dataset, track), in the headline's order."""
    from .leaderboard import HEADLINE, HEADLINE_TRACK
    from .spec import resolve
    return [(n, HEADLINE_TRACK.get(n, "known-k")) for n in HEADLINE
            if resolve(n).role == "challenge"]


def what_solves_what(records: Iterable[Any]) -> list[ChallengeGap]:
    """:func:`challenge_gap` of every challenge column that has records."""
    recs = [r if isinstance(r, Record) else Record.from_dict(r) for r in records]
    present = {(r.dataset.name, r.track) for r in recs}
    return [challenge_gap(recs, n, t) for n, t in challenge_columns() if (n, t) in present]


def sweep_gaps(records: Iterable[Any]) -> list[ChallengeGap]:
    """:func:`challenge_gap` of each standard difficulty-sweep dataset (``wall-sweep-R``, a
    challenge) that has records, in its track (known-k), by ascending R."""
    recs = [r if isinstance(r, Record) else Record.from_dict(r) for r in records]
    names = {n for n in {r.dataset.name for r in recs if r.track == "known-k"}
             if standard_sweep_ratio(n) is not None}
    return [challenge_gap(recs, n, "known-k") for n in sorted(names, key=sweep_ratio)]


WHAT_SOLVES_TITLE = "## What solves what"
#: what the section measures (the site prints it as it is; the README adds where it came from)
WHAT_SOLVES_MEASURE = (
    "For each challenge column of the headline, how much of the gap between the best paper "
    "baseline (the best of spectral, markov and modularity by mean) and the ceiling "
    "(`@bound-single-reading`, else `@truth`) each method closes: gap closed = (method − "
    "baseline) / (ceiling − baseline) on each seed, then the mean ± the half-width of its "
    "95 % t interval over seeds (0: no better than the baseline, 1: at the ceiling, "
    "negative: worse than the baseline). Margin: method − baseline, paired by seed. "
    f"p (margin > {WIN_MARGIN:g}): the one-sided exact paired sign-flip p-value that the "
    f"method beats the baseline by more than {WIN_MARGIN:g}. Runs in which a method fell "
    "back to the paper's pipeline (‡ in the headline) are left out: their numbers are not the "
    "method's.")
WHAT_SOLVES_TEXT = (WHAT_SOLVES_MEASURE + " Computed from the records by `smcbench "
                    "leaderboard`; do not edit by hand.")
#: the columns of a challenge column's table (:func:`gap_table`)
GAP_COLUMNS = ("method", "score", "gap closed", "margin", f"p (margin > {WIN_MARGIN:g})",
               "seeds")
SWEEP_TITLE = "The difficulty sweep — known-k (ARI): gap closed per p_env / p_motor"
SWEEP_SOLVES_TEXT = (
    "The same measure on each dataset of the difficulty sweep (the relief wall as p_env / "
    "p_motor grows; the paper predicts that subgraphs can be found only below 1): the gap "
    "closed, mean ± the half-width of its 95 % t interval over seeds; ▲ where the margin over "
    f"the best paper baseline exceeds {WIN_MARGIN:g} at p ≤ {SWEEP_P:g} (the one-sided paired "
    "sign-flip test above); – where the method has no run of its own (fell back, or no "
    "records).")


def interval_text(iv: Interval | None, digits: int = 3, signed: bool = False) -> str:
    """``mean ± half-width`` (or the mean alone, or – for none) as the tables print it."""
    if iv is None:
        return "–"
    fmt = f"{{:{'+' if signed else ''}.{digits}f}}"
    text = fmt.format(iv.mean)
    return text if iv.half_width is None else f"{text} ± {iv.half_width:.{digits}f}"


def gap_bounds(g: ChallengeGap) -> tuple[str, str]:
    """The best paper baseline and the ceiling of a column, as ``name mean ± hw`` texts."""
    return (f"{g.baseline or '–'} {interval_text(g.baseline_score)}",
            f"{g.ceiling or '–'} {interval_text(g.ceiling_score)}")


def gap_table(g: ChallengeGap) -> list[list[str]]:
    """The rows of a challenge column's table (:data:`GAP_COLUMNS`), as unescaped text."""
    return [[r.method, interval_text(r.score), interval_text(r.gap, 2),
             interval_text(r.margin, 3, True), f"{r.p_win:.3f}", str(len(r.per_seed))]
            for r in g.rows]


@dataclass(frozen=True)
class SweepGrid:
    """The difficulty sweep's gap-closed table as unescaped text: a column per R; the best
    paper baseline and the ceiling of each R; a row per method, best mean gap first."""

    ratios: list[str]
    baseline: list[str]
    ceiling: list[str]
    rows: list[tuple[str, list[str]]]


def sweep_grid(gaps: list[ChallengeGap]) -> SweepGrid:
    """:class:`SweepGrid` of :func:`sweep_gaps`' columns (:data:`WIN_MARK`: a win at p ≤
    :data:`SWEEP_P`)."""
    methods = {r.method for g in gaps for r in g.rows}
    # methods in order of their mean gap closed over the sweep's columns, best first
    mean = {m: float(np.mean([r.gap.mean for g in gaps for r in g.rows
                              if r.method == m and r.gap] or [-np.inf])) for m in methods}
    rows = []
    for m in sorted(methods, key=lambda m: (-mean[m], m)):
        cells = []
        for g in gaps:
            row = next((r for r in g.rows if r.method == m and r.gap is not None), None)
            mark = WIN_MARK if row is not None and row.p_win <= SWEEP_P else ""
            cells.append("–" if row is None else interval_text(row.gap, 2) + mark)
        rows.append((m, cells))

    def bound(name: str | None, score: Interval | None) -> str:
        return f"{name or '–'} " + (f"{score.mean:.3f}" if score else "–")
    return SweepGrid([f"{sweep_ratio(g.dataset):g}" for g in gaps],
                     [bound(g.baseline, g.baseline_score) for g in gaps],
                     [bound(g.ceiling, g.ceiling_score) for g in gaps], rows)


def sweep_markdown(gaps: list[ChallengeGap]) -> list[str]:
    """The difficulty sweep's gap closed as one markdown table (:func:`sweep_grid`; labels
    escaped)."""
    from .leaderboard import md_cell
    if not gaps:
        return []
    grid = sweep_grid(gaps)

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(cells) + " |"
    return [f"### {SWEEP_TITLE}", "", SWEEP_SOLVES_TEXT, "",
            line(["method"] + grid.ratios), "|---|" + "---|" * len(gaps),
            line(["*best paper baseline*"] + [md_cell(c) for c in grid.baseline]),
            line(["*ceiling*"] + [md_cell(c) for c in grid.ceiling])] + [
            line([md_cell(m)] + cells) for m, cells in grid.rows]


def what_solves_markdown(gaps: list[ChallengeGap],
                         sweep: list[ChallengeGap] | None = None) -> list[str]:
    """The "What solves what" section as markdown lines: one table per challenge column, then
    the difficulty sweep's (:func:`sweep_markdown`) if given (labels escaped, so a record
    cannot add markdown)."""
    from .leaderboard import md_cell
    if not gaps and not sweep:
        return []
    out = [WHAT_SOLVES_TITLE, "", WHAT_SOLVES_TEXT, ""]
    for g in gaps:
        base, top = gap_bounds(g)
        out += [f"### {md_cell(g.dataset)} — {md_cell(g.track)} ({md_cell(g.metric)})", "",
                f"Best paper baseline: {md_cell(base)}; ceiling: {md_cell(top)}.", ""]
        if not g.rows:
            out += ["No method beyond the paper's has records here.", ""]
            continue
        out += ["| " + " | ".join(GAP_COLUMNS) + " |", "|---" * len(GAP_COLUMNS) + "|"]
        out += ["| " + " | ".join([md_cell(row[0])] + row[1:]) + " |" for row in gap_table(g)]
        out.append("")
    if sweep:
        out += sweep_markdown(sweep) + [""]
    return out[:-1]


WHAT_SOLVES_START, WHAT_SOLVES_END = "<!-- whatsolves:start -->", "<!-- whatsolves:end -->"


def write_what_solves(results: str | Path, out: str | Path | None = None,
                      readme: str | Path | None = None, keys: Any = None) -> str:
    """Render "What solves what" from the records under ``results`` (checked as the
    leaderboard checks them); write it to ``out`` and/or between the README's
    :data:`WHAT_SOLVES_START` and :data:`WHAT_SOLVES_END` markers (atomically).  Returns the
    markdown."""
    from .files import atomic_write
    from .leaderboard import LeaderboardError, load_records
    records = [rec for _, rec in load_records(Path(results), keys=keys)]
    text = "\n".join(what_solves_markdown(what_solves_what(records),
                                           sweep_gaps(records))) + "\n"
    if readme is not None:
        page = Path(readme).read_text()
        if WHAT_SOLVES_START not in page or WHAT_SOLVES_END not in page:
            raise LeaderboardError(f"{readme}: no {WHAT_SOLVES_START} ... {WHAT_SOLVES_END} "
                                   "block to fill")
        head, rest = page.split(WHAT_SOLVES_START, 1)
        tail = rest.split(WHAT_SOLVES_END, 1)[1]
        atomic_write(Path(readme), f"{head}{WHAT_SOLVES_START}\n{text}{WHAT_SOLVES_END}{tail}")
    if out is not None:
        atomic_write(Path(out), text)
    return text


__all__ = ["SWEEP_PREFIX", "subgraph_order", "pool_matrix", "rank_labels", "order_by_reading",
           "match_labels", "subsample", "truth_order", "RetinaConditionals",
           "retina_conditionals", "abs_correlation", "RetinaStatistics", "retina_statistics",
           "sweep_ratio", "standard_sweep_ratio", "sweep_table", "SweepCurve", "sweep_curve", "wall_states",
           "StateBlocks", "wall_state_blocks", "TruthCoverage", "truth_coverage",
           "laplacian_spectrum", "UnknownKCuts", "unknown_k_cuts", "SceneCoverage",
           "first_scene_coverage", "known_fraction", "first_occurrences", "scene_presence",
           "recurrence_curve", "PAPER_BASELINES", "CEILINGS", "WIN_MARGIN", "GapRow",
           "ChallengeGap", "challenge_gap", "challenge_columns", "what_solves_what", "sweep_gaps",
           "SWEEP_P", "WIN_MARK", "SWEEP_SOLVES_TEXT", "sweep_markdown", "WHAT_SOLVES_MEASURE",
           "WHAT_SOLVES_TEXT", "GAP_COLUMNS", "SWEEP_TITLE", "interval_text", "gap_bounds",
           "gap_table", "SweepGrid", "sweep_grid",
           "WHAT_SOLVES_TITLE", "what_solves_markdown", "WHAT_SOLVES_START",
           "WHAT_SOLVES_END", "write_what_solves"]
