"""The README's two commands are what CI and users run: CI calls the test command verbatim, and
the two commands do not share a virtual environment."""
from __future__ import annotations

import re

from conftest import ROOT


def _commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## The two commands", 1)[1].split("\n## ", 1)[0]
    return [b.strip() for b in re.findall(r"```bash\n(.*?)```", section, re.S)]


def test_ci_runs_the_readme_test_command_verbatim():
    main, tests = _commands()
    ci = (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1].strip()
    assert ci == tests and "pytest" in tests and "reproduce" in main


def test_the_two_commands_use_separate_fresh_environments():
    main, tests = _commands()
    env_main = re.search(r"python3 -m venv (\S+)", main).group(1)
    env_tests = re.search(r"python3 -m venv (\S+)", tests).group(1)
    assert env_main != env_tests
    assert f"rm -rf {env_tests}" in tests      # the test environment is made anew each time


def test_the_citation_file_names_the_benchmark_and_the_paper():
    yaml = __import__("pytest").importorskip("yaml")
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["title"].startswith("smcbench")
    assert {"message", "authors", "type", "version"} <= set(cff)
    (paper,) = cff["references"]
    assert paper["title"].startswith("Grounding Perception")
    assert [a["family-names"] for a in paper["authors"]][0] == "Laflaquière"
    import tomllib
    assert cff["version"] == tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
