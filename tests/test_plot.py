"""Figures: each function writes one non-blank, byte-stable PNG; the sweep reads result records."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("matplotlib")

import smcbench  # noqa: E402
from smcbench import analysis, plot  # noqa: E402
from smcbench.methods import resolve_class  # noqa: E402
from smcbench.records import SCHEMA, write_record  # noqa: E402

from conftest import SMALL  # noqa: E402

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("plot-data")
    # the retina figures are the paper's: its setting (fields and saccade vectors described)
    paper = {"retina": "retina-paper", "retina-noise": "retina-noise-paper"}
    return {name: smcbench.load(paper.get(name, name), seed=0, overrides=SMALL[name], root=root)
            for name in ("wall", "objects", "retina", "retina-noise")}


def _fit(ds, **params):
    cls = resolve_class("spectral")
    return cls(seed=0, n_contingencies=ds.world.n_contingencies, **params).fit(
        ds.observations("train"))


@pytest.fixture(scope="module")
def wall_method(data):
    return _fit(data["wall"], n_states=60)


@pytest.fixture(scope="module")
def objects_method(data):
    return _fit(data["objects"])


def check_png(path):
    from matplotlib.image import imread
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE and len(data) > 1000
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    assert float(img[..., :3].std()) > 0.01, "blank image"
    rgb = np.rint(img[..., :3] * 255).astype(np.uint32)
    packed = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
    assert len(np.unique(packed[::3, ::3])) > 20, "too few colours"
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")], "temporary file left"
    return data


def check_stable(draw, tmp_path, name):
    """``draw(path)`` twice into two folders: a valid PNG, the same bytes both times."""
    a = draw(tmp_path / "a" / name)
    b = draw(tmp_path / "b" / name)
    assert a == tmp_path / "a" / name and b == tmp_path / "b" / name
    assert check_png(a) == check_png(b)


def test_transition_matrix_wall(wall_method, tmp_path):
    assert wall_method.transition_matrix_.shape == (60, 60)
    check_stable(lambda p: plot.transition_matrix(wall_method, p), tmp_path, "wall-T.png")


def test_transition_matrix_objects_and_thumbnail(objects_method, tmp_path):
    check_stable(lambda p: plot.transition_matrix(objects_method, p), tmp_path, "objects-T.png")
    n = objects_method.transition_matrix_.shape[0]
    check_png(plot.transition_matrix(objects_method, tmp_path / "thumb.png", max_states=n // 3))


def test_subgraph_order_groups_states_by_subgraph(objects_method):
    import scipy.sparse as sp
    T = sp.csr_matrix(objects_method.transition_matrix_)
    order = analysis.subgraph_order(T, objects_method.partition_, T.toarray())
    assert sorted(order.tolist()) == list(range(T.shape[0]))
    assert np.all(np.diff(objects_method.partition_[order]) >= 0)


def test_wall_manifold(data, wall_method, tmp_path):
    obs = data["wall"].observations("train")
    check_stable(lambda p: plot.wall_manifold(wall_method, obs, p), tmp_path, "manifold.png")


def test_objects_scene(data, objects_method, tmp_path):
    ds = data["objects"]
    check_stable(lambda p: plot.objects_scene(objects_method, ds, p), tmp_path, "scene.png")
    check_png(plot.objects_scene(objects_method, ds, tmp_path / "scene1.png", scene=1))
    with pytest.raises(ValueError, match="out of range"):
        plot.objects_scene(objects_method, ds, tmp_path / "bad.png", scene=10_000)


def test_retina_slices(data, tmp_path):
    sq, noise = data["retina"], data["retina-noise"]
    check_stable(lambda p: plot.retina_slices(sq, noise, p), tmp_path, "retina.png")


def test_retina_conditionals_show_the_shift(data):
    """On noise, the field pair a saccade shifts is a near-identity block, rows are distributions."""
    obs = data["retina-noise"].observations("train")
    cond, n_per, n_f = analysis.retina_conditionals(obs, 10)
    assert cond.shape == (8, 40, 40) and n_f == 4 and n_per.sum() > 0
    blocks = cond.reshape(8, 4, 10, 4, 10)
    sums = np.nansum(blocks, axis=4)
    assert np.allclose(sums[~np.isnan(blocks[..., 0])], 1.0)
    vf = data["retina-noise"].world.visual_field_map()
    q, b = np.argwhere(vf >= 0)[0]
    diag = np.diagonal(blocks[q, vf[q, b], :, b, :])
    assert np.nanmean(diag) > 0.9


# -- difficulty sweep ----------------------------------------------------------------------------
def fake_record(label, name, dataset, seed, ari, track="known-k", status="ok", reference=False):
    """A record with the fields ``smcbench.evaluate`` writes (``_base_record`` + ``run_one``)."""
    return {
        "schema": SCHEMA,
        "method": {"name": name, "label": label, "params": {}, "reference": reference,
                   "code_sha256": "", "code": "baselines/spectral.py"},
        "dataset": {"name": dataset, "version": "1", "instance": f"{dataset}-v1", "seed": seed,
                    "content_sha256": "0" * 64, "overrides": {}, "private_seed": None},
        "track": track, "seed": seed,
        "n_contingencies": 15 if track == "known-k" else None,
        "versions": {"smcbench": smcbench.__version__}, "command": "test", "date": "2024-01-01",
        "status": status,
        "error": None if status == "ok" else {"stage": "fit", "message": "boom", "log_tail": ""},
        "timing": {"fit_s": 1.0, "predict_s": 0.1, "peak_memory_mb": None},
        "metrics": {"ari": ari, "ami": ari, "n_scored": 100, "n_excluded": 0} if status == "ok" else {},
    }


def write_sweep(root):
    rng = np.random.default_rng(0)
    for r in (0.001, 0.01, 0.1, 0.45, 1):
        ds = f"wall-sweep-{r:g}"
        for seed in range(3):
            write_record(root, fake_record("spectral", "spectral", ds, seed,
                                           float(np.clip(1 - r + 0.05 * rng.standard_normal(), 0, 1))))
            write_record(root, fake_record("markov", "markov", ds, seed, float(0.8 * (1 - r))))
        write_record(root, fake_record("@chance", "@chance", ds, 0, 0.0, reference=True))
        write_record(root, fake_record("@truth", "@truth", ds, 0, 1.0, reference=True))
        # ignored: the other track, errors, the standard wall
        write_record(root, fake_record("spectral", "spectral", ds, 0, 0.1, track="unknown-k"))
        write_record(root, fake_record("broken", "broken.py:B", ds, 0, None, status="error"))
    write_record(root, fake_record("spectral", "spectral", "wall", 0, 0.99))


def test_sweep_table_keeps_ok_known_k_sweep_records(tmp_path):
    write_sweep(tmp_path)
    table = plot.sweep_table(tmp_path)
    assert sorted(table) == ["@chance", "@truth", "markov", "spectral"]
    assert sorted(table["spectral"]) == [0.001, 0.01, 0.1, 0.45, 1.0]
    assert all(len(v) == 3 for v in table["spectral"].values())
    assert table["markov"][1.0] == [0.0, 0.0, 0.0]


def test_difficulty_sweep(tmp_path):
    write_sweep(tmp_path / "results")
    check_stable(lambda p: plot.difficulty_sweep(tmp_path / "results", p), tmp_path, "sweep.png")


def test_difficulty_sweep_without_records(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="no wall-sweep records in"):
        plot.difficulty_sweep(empty, tmp_path / "sweep.png")
    write_record(empty, fake_record("spectral", "spectral", "wall", 0, 0.9))   # not a sweep
    with pytest.raises(ValueError, match="no wall-sweep records in"):
        plot.difficulty_sweep(empty, tmp_path / "sweep.png")
    assert not (tmp_path / "sweep.png").exists()


# -- everything, and the optional dependency -----------------------------------------------------
def test_plot_all_small(data, tmp_path, monkeypatch):
    monkeypatch.setenv("SMCBENCH_DATA", str(data["wall"].path.parent))   # reuse the instances
    write_sweep(tmp_path / "results")
    paths = plot.plot_all(tmp_path / "figs", tmp_path / "results", overrides=SMALL,
                          params={"n_states": 60})
    assert [p.name for p in paths] == ["wall-transition-matrix.png", "wall-manifold.png",
                                       "objects-transition-matrix.png", "objects-scene.png",
                                       "retina-slices.png", "difficulty-sweep.png"]
    for p in paths:
        check_png(p)


def test_missing_matplotlib_is_one_clear_error(wall_method, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)      # import matplotlib -> ImportError
    with pytest.raises(RuntimeError) as exc:
        plot.transition_matrix(wall_method, tmp_path / "x.png")
    assert str(exc.value) == "smcbench plot needs matplotlib: pip install 'smcbench[plot]'"


def test_importing_plot_does_not_import_matplotlib():
    code = "import sys, smcbench.plot; assert 'matplotlib' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


# -- the challenge figures -----------------------------------------------------------------------
CHALLENGE_SMALL = {
    "wall-lowdata": {**SMALL["wall"], "train_steps": 2000, "episode_steps": 1000},
    "wall": SMALL["wall"],
    "wall-unknown-k": SMALL["wall"],
    "objects": SMALL["objects"],
    "objects-local": SMALL["objects"],
    "objects-noisy": SMALL["objects"],
    "retina-paper": SMALL["retina"],
    "retina-naive-paper": SMALL["retina"],
    "retina-noise-paper": SMALL["retina-noise"],
    "retina-naive-noise-paper": SMALL["retina-noise"],
}


def test_challenge_figures_small(tmp_path, monkeypatch):
    """Every challenge figure is drawn (a valid, non-blank PNG) from small instances."""
    monkeypatch.setenv("SMCBENCH_DATA", str(tmp_path / "data"))
    paths = plot.plot_challenges(tmp_path / "figs", overrides=CHALLENGE_SMALL, n_states=60)
    assert [p.name for p in paths] == list(plot.CHALLENGE_FIGURES)
    for p in paths:
        check_png(p)


def test_challenge_statistics(tmp_path):
    """The numbers the challenge figures print: a local walk covers part of the first scene,
    noise makes about half the readings new states, true retina pairs carry the most
    information."""
    root = tmp_path / "data"
    full = smcbench.load("objects", 0, overrides=SMALL["objects"], root=root)
    local = smcbench.load("objects-local", 0, overrides=SMALL["objects"], root=root)
    noisy = smcbench.load("objects-noisy", 0, overrides=SMALL["objects"], root=root)
    st = full.world.stride
    assert (analysis.first_scene_coverage(full).visits[::st, ::st] > 0).all()
    assert 0 < (analysis.first_scene_coverage(local).visits[::st, ::st] > 0).mean() < 1
    assert all(v == 1.0 for c, v in analysis.first_scene_coverage(full).cover.items())
    assert all(v == 1.0 for c, v in analysis.known_fraction(full).items() if c > 0)
    assert 0.0 < max(analysis.known_fraction(noisy).values()) < 0.8
    assert analysis.known_fraction(noisy, clean=True)[1] == 1.0
    obs = noisy.observations("train")
    clean = noisy.truth("train").steps["clean_sensor"]
    assert len(analysis.first_occurrences(clean)) < len(analysis.first_occurrences(obs.sensor)) \
        < len(obs)
    noisy_presence = analysis.scene_presence(obs.sensor, obs.episode)
    assert (noisy_presence > 1).any()
    assert noisy_presence.mean() < analysis.scene_presence(clean, obs.episode).mean()
    retina = smcbench.load("retina-noise-paper", 0, overrides=SMALL["retina-noise"], root=root)
    s = analysis.retina_statistics(retina)
    assert s.accuracy == 1.0
    assert s.ratio[s.true].min() > 0.5 > s.ratio[~s.true].max()


# -- the package's layout ------------------------------------------------------------------------
def test_figures_and_analysis_are_outside_the_scorer_hash():
    """Redrawing a figure or changing what it computes leaves every record's code hash alone."""
    from pathlib import Path

    from smcbench.methods import scorer_files
    pkg = Path(smcbench.__file__).resolve().parent
    files = set(scorer_files())
    inside = sorted((pkg / "plot").glob("*.py"))
    assert pkg / "plot" / "figures.py" in inside
    assert not files & set(inside)
    assert pkg / "analysis.py" not in files
    assert pkg / "partition.py" in files and pkg / "worlds" / "base.py" in files


def test_the_transition_matrix_label_is_the_worlds():
    """The colour-bar label is asked of the world class (tests/test_architecture.py checks that
    no world's name is compared here)."""
    from smcbench.worlds import WORLDS, World
    assert "transition probability" in WORLDS["wall"].transition_label
    assert "over scenes" in WORLDS["objects"].transition_label
    assert WORLDS["retina"].transition_label == World.transition_label


def test_sweep_curve_and_truth_coverage():
    curve = analysis.sweep_curve({0.1: [0.5, 0.7], 0.01: [1.0]})
    assert curve.ratios.tolist() == [0.01, 0.1] and curve.n_seeds == 2
    assert np.allclose(curve.mean, [1.0, 0.6]) and np.allclose(curve.sd, [0.0, 0.1])
    cov = analysis.truth_coverage(np.array([0, 0, 2]), np.array([0, 1, 1, 3]), 4)
    assert cov.train_counts.tolist() == [2, 0, 1, 0] and cov.unseen.tolist() == [0, 1, 0, 1]
    assert cov.unseen_test == 0.75
