"""The command line: every command registered, every usage error one line, the entry point runs."""
from __future__ import annotations

import subprocess
import sys

import pytest

from smcbench.cli import build_parser

from conftest import run_main

COMMANDS = ["datasets", "cards", "generate", "verify", "info", "import", "export", "leaderboard",
            "site", "reproduce", "keygen", "plot", "evaluate"]


def _commands() -> dict:
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return sub.choices


def test_every_command_is_registered():
    assert list(_commands()) == COMMANDS


def test_python_dash_m_smcbench_is_the_command_line():
    r = subprocess.run([sys.executable, "-m", "smcbench", "--help"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and r.stderr == ""
    assert all(name in r.stdout for name in COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_each_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        run_main(capsys, command, "--help")
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: smcbench {command}")


@pytest.mark.parametrize("args, needle", [
    ([], "the following arguments are required: COMMAND (see smcbench --help)"),
    (["nope"], "argument COMMAND: invalid choice: 'nope'"),
    (["generate"], "the following arguments are required: name (see smcbench generate --help)"),
    (["generate", "wall", "--seed", "-1"], "argument --seed: invalid value '-1': expected a "
                                           "whole number >= 0 (see smcbench generate --help)"),
    (["plot", "--seed", "x"], "argument --seed: invalid value 'x'"),
    (["evaluate", "--dataset", "wall"], "the following arguments are required: --method"),
    (["evaluate", "--method", "@truth", "--dataset", "wall", "--time-limit", "0"],
     "argument --time-limit: invalid value '0': expected a number of seconds > 0"),
    (["evaluate", "--method", "@truth", "--dataset", "wall", "--memory-limit", "-5"],
     "argument --memory-limit: invalid value '-5': expected a whole number >= 1"),
    (["evaluate", "--method", "@truth", "--dataset", "wall", "--cpu-limit", "nan"],
     "argument --cpu-limit: invalid value 'nan'"),
    (["evaluate", "--method", "@truth", "--dataset", "wall", "--known-k", "--unknown-k"],
     "argument --unknown-k: not allowed with argument --known-k"),
    (["export", "--foxglove", "in.mcap"], "argument --foxglove: expected 2 arguments"),
    (["export", "--foxglove", "in.mcap", "out.mcap", "--max-steps", "0"],
     "argument --max-steps: invalid value '0'"),
    (["keygen"], "the following arguments are required: --out"),
    (["site", "--out"], "argument --out: expected one argument (see smcbench site --help)"),
    (["verify", "--frobnicate", "x"], "unrecognized arguments: --frobnicate"),
])
def test_usage_errors_are_one_line_with_exit_code_2(args, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_main(capsys, *args)
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert err.startswith("smcbench: error: ") and needle in err, err
    assert not any(tmp_path.iterdir())


def test_an_unknown_dataset_is_one_line_with_exit_code_1(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("SMCBENCH_DATA", str(tmp_path))
    for args in (["generate", "mars"], ["evaluate", "--method", "@truth", "--dataset", "mars"]):
        code, _, err = run_main(capsys, *args)
        assert code == 1 and err.startswith("smcbench: error: unknown dataset 'mars'")
        assert err.count("\n") == 1, err


def test_plot_without_matplotlib_names_the_extra_in_one_line(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)      # import matplotlib -> ImportError
    code, _, err = run_main(capsys, "plot", "--out", str(tmp_path / "figs"))
    assert code == 1
    assert err == "smcbench: error: smcbench plot needs matplotlib: pip install 'smcbench[plot]'\n"
    assert not (tmp_path / "figs").exists()


def test_evaluate_help_names_every_reference_row():
    """The --method help lists every row the evaluator computes itself (written out so that
    building the parser imports no evaluator; this keeps the list in step)."""
    from smcbench.evaluation.references import REFERENCES
    evaluate = _commands()["evaluate"]
    text = next(a.help for a in evaluate._actions if a.dest == "method")
    missing = [name for name in REFERENCES if name not in text]
    assert not missing, missing
