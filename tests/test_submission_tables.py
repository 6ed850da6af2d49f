"""Each submission's README quotes its published records (tools/submission_tables.py)."""
from __future__ import annotations

import importlib.util
import shutil

from conftest import ROOT


def _tool():
    spec = importlib.util.spec_from_file_location("submission_tables",
                                                  ROOT / "tools" / "submission_tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_every_submission_readme_quotes_the_committed_records():
    tool = _tool()
    readmes = sorted((ROOT / "submissions").glob("*/README.md"))
    assert readmes and all(tool.START in p.read_text() for p in readmes)
    assert tool.main(["--check", "--results", str(ROOT / "results")]) == 0


def test_a_stale_table_is_caught_and_rewritten(tmp_path, capsys, monkeypatch):
    tool = _tool()
    shutil.copytree(ROOT / "submissions", tmp_path / "submissions")
    monkeypatch.setattr(tool, "ROOT", tmp_path)
    readme = tmp_path / "submissions" / "pcca" / "README.md"
    good = readme.read_text()
    readme.write_text(good.replace("| wall | known-k |", "| wall | known-k | 0.999 |", 1))
    assert tool.main(["--check", "--results", str(ROOT / "results")]) == 1
    assert "submissions/pcca/README.md: stale records table" in capsys.readouterr().err
    assert tool.main(["--results", str(ROOT / "results")]) == 0
    assert readme.read_text() == good


def test_every_submission_is_published_on_every_headline_dataset():
    """Every method under submissions/ has records made by its current code on every headline
    dataset: seeds 0-9 in both tracks, and 10 verified private seeds in the dataset's headline
    track, none of them failed."""
    from collections import Counter

    from smcbench.leaderboard import HEADLINE, HEADLINE_TRACK, load_records, verifier
    from smcbench.methods import locate
    from smcbench.records import Record

    raw = [rec for _, rec in load_records(ROOT / "results")]
    verified = verifier(raw)
    public, private, codes = Counter(), Counter(), {}
    for rec in raw:
        r = Record.from_dict(rec)
        if not r.method.code.startswith("submissions/") or not r.ok:
            continue
        codes.setdefault(r.method.name, set()).add(r.method.code_sha256)
        if not r.dataset.private:
            public[(r.method.name, r.dataset.name, r.track)] += 1
        elif verified(rec):
            private[(r.method.name, r.dataset.name, r.track)] += 1
    folders = sorted(p.parent.name for p in (ROOT / "submissions").glob("*/README.md"))
    names = sorted(codes)
    assert sorted({n.split("/")[1] for n in names}) == folders
    missing = []
    for name in names:
        current = locate(f"{ROOT / name.rsplit(':', 1)[0]}:{name.rsplit(':', 1)[1]}")
        assert codes[name] == {current.code_sha256}, f"{name}: records of older code"
        for dataset in HEADLINE:
            head = HEADLINE_TRACK.get(dataset, "known-k")
            for track in ("known-k", "unknown-k"):
                if public[(name, dataset, track)] < 10:
                    missing.append(f"{name} {dataset} {track}: {public[(name, dataset, track)]}")
            if private[(name, dataset, head)] < 10:
                missing.append(f"{name} {dataset} {head} verified: "
                               f"{private[(name, dataset, head)]}")
    assert not missing, missing
