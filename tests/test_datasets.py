"""Dataset specs, generation, verification, loading and the command line around them."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import smcbench
from smcbench.generate import generate
from smcbench.spec import DatasetSpec, SpecError, resolve, standard_names
from smcbench.storage import VerifyError, verify

from conftest import ROOT, SMALL, run_main


def test_every_standard_spec_resolves_to_a_valid_world():
    names = standard_names()
    for required in ["wall", "objects", "retina", "retina-noise"]:
        assert required in names
    sweep = sorted(float(n.split("-")[-1]) for n in names if n.startswith("wall-sweep-"))
    assert sweep == [0.001, 0.01, 0.1, 0.3, 0.45, 0.6, 0.75, 1.0]
    for n in names:
        spec = resolve(n)
        world = spec.make_world()
        assert spec.version and world.n_contingencies >= 1
        if n.startswith("wall-sweep-"):
            assert world.p_env / world.p_motor == pytest.approx(float(n.split("-")[-1]))
    wall = resolve("wall").make_world()
    assert (wall.train_steps, wall.test_steps, wall.episode_steps) == (200_000, 100_000, 20_000)


def test_overrides_are_typed_and_named():
    spec = resolve("wall", {"p_env": "0.01"})
    assert spec.params["p_env"] == 0.01 and spec.instance_name != resolve("wall").instance_name
    assert resolve("wall", {"p_env": 0.01}).instance_name == spec.instance_name
    with pytest.raises(SpecError, match="unknown parameter 'colour'"):
        resolve("wall", {"colour": "red"})
    with pytest.raises(SpecError, match="'n_walls'.*expects int"):
        resolve("wall", {"n_walls": "1.5"})
    with pytest.raises(SpecError, match="unknown dataset 'walls'"):
        resolve("walls")


def test_a_spec_survives_its_json_for_every_standard_dataset_and_a_variant():
    specs = [resolve(n) for n in standard_names()] + [resolve("wall", {"p_env": 0.01})]
    for spec in specs:
        raw = json.loads(json.dumps(spec.to_json()))        # as a manifest, log or task holds it
        assert DatasetSpec.from_json(raw, spec.content_sha256) == spec, spec.name
        assert DatasetSpec.from_json(raw) == dataclasses.replace(spec, content_sha256={})
        assert DatasetSpec.from_json(raw).to_json() == spec.to_json()


def test_a_spec_mapping_is_decoded_without_sharing_the_callers_objects():
    raw = resolve("wall").to_json()
    spec = DatasetSpec.from_json(raw)
    raw["params"]["p_env"] = -1.0
    assert spec.params["p_env"] == resolve("wall").params["p_env"]


def _without(key):
    def edit(raw):
        del raw[key]
    return edit


def _setting(key, value):
    def edit(raw):
        raw[key] = value
    return edit


SPEC_CASES = {
    "no-name": (_without("name"), "field 'spec' lacks a string 'name'"),
    "version-a-number": (_setting("version", 1), "field 'spec' lacks a string 'version'"),
    "no-params": (_without("params"), "field 'spec' lacks field 'params'"),
    "params-a-list": (_setting("params", []), "field 'spec.params' must be an object"),
    "evaluation-a-string": (_setting("evaluation", "fast"), "field 'spec.evaluation' must be an object"),
    "per-seed-a-list": (_setting("per_seed", [1]), "field 'spec.per_seed' must be an object"),
    "description-a-number": (_setting("description", 3), "field 'spec.description' must be a string"),
    "unknown-world": (_setting("world", "moon"), "unknown world 'moon'"),
    "unknown-field": (_setting("gravity", 9.8), "field 'spec' has field(s) gravity this smcbench does not know"),
    "pinned-hashes-inside": (_setting("content_sha256", {}), "field(s) content_sha256"),
}


@pytest.mark.parametrize("case", sorted(SPEC_CASES))
def test_a_bad_spec_mapping_is_a_one_line_error_naming_the_field(case):
    edit, needle = SPEC_CASES[case]
    raw = resolve("wall").to_json()
    edit(raw)
    with pytest.raises(SpecError) as exc:
        DatasetSpec.from_json(raw)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_a_spec_that_is_no_mapping_is_refused():
    with pytest.raises(SpecError, match="^field 'spec' must be an object$"):
        DatasetSpec.from_json(["wall"])


def test_generation_is_deterministic_and_verified(tmp_path):
    spec = resolve("wall", SMALL["wall"])
    a = generate(spec, 3, out=tmp_path / "a")
    b = generate(spec, 3, out=tmp_path / "b")
    for name in ("train.mcap", "test.mcap", "manifest.json"):
        ta, tb = (a / name).read_bytes(), (b / name).read_bytes()
        if name == "manifest.json":
            ta, tb = (json.loads(x) for x in (ta, tb))
            ta.pop("instance"), tb.pop("instance")
        assert ta == tb, name
    assert verify(a)["seed"] == 3
    c = generate(spec, 4, out=tmp_path / "c")
    assert json.loads((c / "manifest.json").read_text())["content_sha256"] != \
        json.loads((a / "manifest.json").read_text())["content_sha256"]


def test_a_flipped_byte_fails_verify_naming_the_file(small_instances, tmp_path, capsys):
    import shutil
    folder = tmp_path / "copy"
    shutil.copytree(small_instances["wall"], folder)
    data = bytearray((folder / "test.mcap").read_bytes())
    data[len(data) // 2] ^= 1
    (folder / "test.mcap").write_bytes(bytes(data))
    with pytest.raises(VerifyError, match="test.mcap: SHA-256 does not match"):
        verify(folder)
    code, _, err = run_main(capsys, "verify", str(folder))
    assert code == 1
    assert err.count("\n") == 1 and "test.mcap" in err and "Traceback" not in err
    assert run_main(capsys, "verify", str(small_instances["wall"]))[0] == 0


def test_generation_resumes_and_ignores_incomplete_folders(tmp_path):
    spec = resolve("wall", SMALL["wall"])
    folder = generate(spec, 0, out=tmp_path / "w")
    before = (folder / "train.mcap").stat().st_mtime_ns
    generate(spec, 0, out=folder)                        # complete: kept as is
    assert (folder / "train.mcap").stat().st_mtime_ns == before
    (folder / "manifest.json").unlink()                  # as if killed before the manifest
    (folder / ".train.mcap.999.tmp").write_bytes(b"partial")
    with pytest.raises(VerifyError, match="no manifest"):
        verify(folder)
    generate(spec, 0, out=folder)
    assert verify(folder)["seed"] == 0


def test_stale_temporaries_of_this_host_only_are_removed(tmp_path):
    import socket
    import subprocess
    from smcbench.files import remove_stale_temporaries
    dead = subprocess.Popen(["true"])
    dead.wait()                                          # a process id that no longer runs
    here = socket.gethostname()
    mine = tmp_path / f".train.mcap.{dead.pid}@{here}.tmp"
    old_style = tmp_path / f".test.mcap.{dead.pid}.tmp"
    theirs = tmp_path / f".train.mcap.{dead.pid}@another-{here}.tmp"   # maybe alive over there
    for f in (mine, old_style, theirs):
        f.write_bytes(b"partial")
    assert sorted(remove_stale_temporaries(tmp_path)) == sorted([mine, old_style])
    assert theirs.exists()


def test_load_separates_observations_from_truth(small_instances):
    ds = smcbench.load(small_instances["objects"])
    obs = ds.observations("train")
    assert isinstance(obs, smcbench.Observations)
    assert not obs.sensor.flags.writeable
    with pytest.raises(ValueError):
        obs.sensor[0, 0] = 1.0
    names = set(vars(obs))
    assert names == {"t", "episode", "motor", "command", "sensor", "description"}
    truth = ds.truth("train")
    assert truth.steps["patch"].shape == (len(obs),)
    assert set(truth.to_pandas().columns) >= {"scene", "background", "patch", "elements_0"}
    df = obs.to_pandas()
    # columns named as the description names the body (objects: motors x, y; sensors e0..e8)
    assert list(df.columns[:6]) == ["t", "episode", "x", "y", "d_x", "d_y"] and len(df) == len(obs)
    assert list(df.columns[6:]) == obs.description["sensor_names"] == [f"e{i}" for i in range(9)]
    q = ds.queries()
    assert q.n_outcomes == len(q.alphabet["outcomes"]) + 1
    assert ds.answers().max() < q.n_outcomes


def test_load_by_name_generates_into_the_data_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("SMCBENCH_DATA", str(tmp_path))
    ds = smcbench.load("retina-noise", seed=1, overrides=SMALL["retina-noise"])
    assert ds.path.parent == tmp_path and ds.seed == 1
    assert ds.truth("test").static["pixel_map"].shape == (8, 100)


def test_cli_reports_bad_input_in_one_line(tmp_path, capsys, monkeypatch):
    cases = [
        (["generate", "nope"], "unknown dataset 'nope'"),
        (["generate", "wall", "--set", "nope=1"], "unknown parameter 'nope'"),
        (["generate", "wall", "--set", "p_env=high"], "'p_env' of world 'wall' expects float"),
        (["generate", "wall", "--set", "p_env"], "expected key=value"),
        (["info", str(tmp_path / "none.mcap")], "none.mcap: no such file"),
        (["verify", str(tmp_path)], "no manifest"),
    ]
    (tmp_path / "junk.mcap").write_text("junk")
    cases.append((["info", str(tmp_path / "junk.mcap")], "junk.mcap: not an MCAP file"))
    monkeypatch.setenv("SMCBENCH_DATA", str(tmp_path / "data"))
    for args, needle in cases:
        code, _, err = run_main(capsys, *args)
        assert code == 1, args
        assert needle in err and err.count("\n") == 1, (args, err)
    assert not (tmp_path / "data").exists() or not any((tmp_path / "data").iterdir())


def test_cli_generate_info_and_export(tmp_path, capsys):
    out = tmp_path / "w"
    code, stdout, err = run_main(capsys, "generate", "wall", "--out", str(out), "--quiet",
                                 *sum((["--set", f"{k}={v}"] for k, v in SMALL["wall"].items()), []))
    assert code == 0, err
    assert stdout.strip() == str(out)
    _, info, _ = run_main(capsys, "info", str(out / "test.mcap"))
    assert "/truth/answers" in info and "sensor:float64" in info
    code, stdout, _ = run_main(capsys, "export", "--foxglove", str(out / "train.mcap"),
                               str(tmp_path / "fox.mcap"), "--max-steps", "50")
    assert code == 0 and "100 per-step messages" in stdout
    from mcap.reader import make_reader
    with open(tmp_path / "fox.mcap", "rb") as f:
        msgs = list(make_reader(f).iter_messages(topics=["/obs"]))
    first = json.loads(msgs[0][2].data)
    assert len(msgs) == 50 and set(first) == {"t", "episode", "motor", "command", "sensor"}
    # the export's DataEnd CRC is 0, "not computed" as MCAP defines it: info reads the file as a
    # foreign MCAP (not as a corrupt smcbench log), by the mcap library's own CRC rules
    code, info, err = run_main(capsys, "info", str(tmp_path / "fox.mcap"))
    assert code == 0 and "CRC" not in err and "not an smcbench dataset log" in info, (info, err)
    assert "/obs" in info and " 50 messages" in info
    assert run_main(capsys, "datasets")[1].count("wall-sweep-") == 8


def test_observations_batches_cover_all_rows(small_instances):
    obs = smcbench.load(small_instances["wall"]).observations("test")
    parts = list(obs.batches(1000))
    np.testing.assert_array_equal(np.concatenate([p.sensor for p in parts]), obs.sensor)
    i, j = obs.transitions()
    assert (obs.episode[i] == obs.episode[j]).all() and len(i) == len(obs) - len(np.unique(obs.episode))


def test_every_subpackage_is_installed_by_a_plain_pip_install():
    """``pip install .`` installs only the packages pyproject lists (an editable install would
    hide a missing one): every folder of smcbench with an __init__.py must be listed."""
    import tomllib
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "smcbench").rglob("__init__.py")}
    assert found <= listed, sorted(found - listed)
