"""A newcomer's small surprises, each fixed and checked: the messages say what is wrong, once,
and point at the user's own line; nothing is left behind or written where it should not be."""
from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from smcbench.evaluate import evaluate, parse_seeds

from conftest import ROOT, SMALL, run_main

METHODS = '''
import numpy as np
from sklearn.cluster import KMeans

class NoSeed:
    def __init__(self, n_contingencies=None):
        pass
    def fit(self, obs):
        return self
    def predict(self, obs):
        return np.zeros(len(obs), np.int64)

class Crash:
    def __init__(self, seed=0, n_contingencies=None):
        pass
    def fit(self, obs):
        KMeans(n_clusters=-1).fit(obs.sensor)
        return self
    def predict(self, obs):
        return np.zeros(len(obs), np.int64)

class NoMap:
    def __init__(self, seed=0, n_contingencies=None):
        pass
    def fit(self, obs):
        return self
    def predict(self, obs):
        return np.zeros(len(obs), np.int64)
'''


@pytest.fixture
def methods_file(tmp_path):
    path = tmp_path / "mine" / "newcomer.py"
    path.parent.mkdir()
    path.write_text(METHODS)
    return path


def _error(method: str, dataset: str = "wall") -> str:
    (rec,) = evaluate(method, dataset, seeds=[0], tracks=["known-k"],
                      overrides=SMALL[dataset.removesuffix("-paper")])
    assert rec["status"] == "error"
    return rec["error"]["message"]


def test_a_backwards_seed_range_says_so():
    with pytest.raises(ValueError, match=r"a range N-M must have N <= M"):
        parse_seeds("4-2")


def test_a_constructor_without_seed_is_told_once_without_internal_locations(methods_file):
    msg = _error(f"{methods_file}:NoSeed")
    assert msg.count(f"method '{methods_file}:NoSeed'") == 1, msg
    assert "unexpected keyword argument 'seed'" in msg
    assert "methods.py" not in msg and "MethodError" not in msg, msg


def test_a_failing_fit_names_the_users_own_line_by_its_path(methods_file):
    msg = _error(f"{methods_file}:Crash")
    line = METHODS.splitlines().index("        KMeans(n_clusters=-1).fit(obs.sensor)") + 1
    assert f"at {methods_file}:{line}" in msg, msg       # KMeans(...).fit in Crash.fit


def test_a_retina_method_without_a_map_is_told_what_to_define(methods_file):
    msg = _error(f"{methods_file}:NoMap", "retina")
    assert "pixel_map()" in msg and "(8, 100)" in msg, msg
    msg = _error(f"{methods_file}:NoMap", "retina-paper")
    assert "visual_field_map()" in msg and "(8, 4)" in msg, msg


def test_every_option_of_every_command_has_help():
    from smcbench.cli import build_parser
    missing = []
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, parser in sub.choices.items():
        missing += [f"{name} {a.option_strings or a.dest}" for a in parser._actions
                    if not a.help and not isinstance(a, argparse._HelpAction)]
    assert not missing, missing


def test_figures_and_environments_are_ignored_by_git():
    ignored = (ROOT / ".gitignore").read_text().split()
    assert {"/plots/", ".venv/", ".venv-test/", "*.mcap"} <= set(ignored)


def test_the_tests_never_write_to_the_users_data_folder(tmp_path_factory):
    from smcbench.storage import data_dir
    assert Path(data_dir()).is_relative_to(tmp_path_factory.getbasetemp())


def test_one_episode_is_singular(tmp_path, capsys):
    over = dict(SMALL["wall"], train_steps=1500, test_steps=1500)
    sets = sum((["--set", f"{k}={v}"] for k, v in over.items()), [])
    code, _, err = run_main(capsys, "generate", "wall", "--out", str(tmp_path / "w"), "--summary",
                            "--quiet", *sets)
    assert code == 0 and "in 1 episode," in err and "1 episodes" not in err, err


def test_a_failing_method_is_reported_once(methods_file, capsys):
    sets = sum((["--set", f"{k}={v}"] for k, v in SMALL["wall"].items()), [])
    code, _, err = run_main(capsys, "evaluate", "--method", f"{methods_file}:Crash", "--dataset",
                            "wall", "--known-k", *sets)
    assert code == 1 and err.count("InvalidParameterError") == 1, err
    assert "failed at fit (see the error below)" in err
