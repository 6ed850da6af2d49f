"""``smcbench export --ros2``: standard ROS 2 messages, and the round trip through ``import``."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap_ros2", reason="the ros extra: pip install -e .[ros] (CI installs it)")

from smcbench.dataset import open_folder  # noqa: E402
from smcbench.export import export_ros2  # noqa: E402
from smcbench.generate import generate  # noqa: E402
from smcbench.metrics import ari  # noqa: E402
from smcbench.ros import import_log  # noqa: E402
from smcbench.spec import resolve  # noqa: E402

README = Path(__file__).resolve().parents[1] / "README.md"
SHRUNK = {"train_steps": 24000, "test_steps": 12000, "episode_steps": 4000, "n_queries": 2000,
          "n_walls": 5, "p_env": 0.002}


def readme_map() -> dict:
    """The wall round trip's map, exactly as the README documents it."""
    text = README.read_text()
    block = re.search(r"<!-- wall-roundtrip-map -->\s*```json\n(.*?)```", text, re.S)
    assert block, "README lacks the wall round-trip map"
    return json.loads(block.group(1))


@pytest.fixture(scope="module")
def roundtrip(tmp_path_factory):
    root = tmp_path_factory.mktemp("rt")
    native = generate(resolve("wall", SHRUNK), 0, out=root / "native")
    export_ros2(native, root / "wall.mcap")
    (root / "map.json").write_text(json.dumps(readme_map()))
    back = import_log(root / "wall.mcap", root / "map.json", root / "back")
    return native, root / "wall.mcap", back


def test_the_export_holds_standard_ros2_messages_the_ros2_decoder_reads(roundtrip):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    native, log, _ = roundtrip
    obs = open_folder(native).observations("train")
    got: dict[str, list] = {}
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        types = {ch.topic: reader.get_summary().schemas[ch.schema_id].name
                 for ch in reader.get_summary().channels.values()}
        for _, ch, _, msg in reader.iter_decoded_messages():
            got.setdefault(ch.topic, []).append(msg)
            if len(got[ch.topic]) >= 5 and len(got) == 4 and all(len(v) >= 5 for v in got.values()):
                break
    assert types == {"/joint_states": "sensor_msgs/msg/JointState",
                     "/motor_command": "std_msgs/msg/Float64MultiArray",
                     "/range": "sensor_msgs/msg/Range", "/truth/wall": "std_msgs/msg/Int32"}
    js = got["/joint_states"]
    assert js[0].name == ["theta"] and js[0].header.frame_id == "body"
    np.testing.assert_array_equal([m.position[0] for m in js[:5]], obs.motor[:5, 0])
    np.testing.assert_allclose([m.range for m in got["/range"][:5]], obs.sensor[:5, 0], rtol=1e-6)
    assert js[1].header.stamp.nanosec - js[0].header.stamp.nanosec == 10_000_000   # 100 Hz


def test_the_export_is_deterministic(roundtrip, tmp_path):
    native, log, _ = roundtrip
    export_ros2(native, tmp_path / "again.mcap")
    assert (tmp_path / "again.mcap").read_bytes() == log.read_bytes()


def test_the_round_trip_keeps_the_data_and_the_spectral_ari(roundtrip):
    """Import with the README's map gives the native train split back (the sensor through
    float32) and the spectral baseline's ARI on the native test steps within 0.02."""
    from smcbench.methods import resolve_class
    native, _, back = roundtrip
    a, b = open_folder(native), open_folder(back)
    ta, tb = a.observations("train"), b.observations("train")
    np.testing.assert_array_equal(ta.motor, tb.motor)
    np.testing.assert_array_equal(ta.episode, tb.episode)
    np.testing.assert_allclose(ta.sensor, tb.sensor, rtol=1e-6)
    np.testing.assert_array_equal(a.truth("train").steps["wall"], b.truth("train").steps["wall"])
    assert b.world.n_contingencies == a.world.n_contingencies
    test = a.observations("test")
    truth = a.truth("test").steps["wall"]
    scores = []
    for ds, train in ((a, ta), (b, tb)):
        model = resolve_class("spectral")(seed=0, n_contingencies=a.world.n_contingencies)
        scores.append(ari(truth, model.fit(train).predict(test)))
    assert scores[0] > 0.5 and abs(scores[0] - scores[1]) <= 0.02, scores


def test_export_ros2_on_the_command_line(roundtrip, tmp_path, capsys):
    from smcbench.cli import main
    native, log, _ = roundtrip
    assert main(["export", "--ros2", str(native), str(tmp_path / "x.mcap"), "--max-steps",
                 "100"]) == 0
    assert "ROS 2 messages" in capsys.readouterr().out
    assert main(["export", "--ros2", str(tmp_path), str(tmp_path / "y.mcap")]) == 1
    assert "not a dataset folder" in capsys.readouterr().err


@pytest.mark.skipif(__import__("shutil").which("node") is None
                    or not (README.parent / "tools" / "mcap-js" / "node_modules").is_dir(),
                    reason="needs node and `npm ci --prefix tools/mcap-js` (done by .ci/run)")
def test_every_world_exports_ros2_that_foxglove_decodes(small_instances, tmp_path):
    """Foxglove's own libraries (@mcap/core, @foxglove/rosmsg2-serialization) open and decode
    every message of each world's export, with the standard types by the body's form."""
    import subprocess
    files = {}
    for world, folder in small_instances.items():
        files[world] = tmp_path / f"{world}.mcap"
        export_ros2(folder, files[world], max_steps=300)
    tool = README.parent / "tools" / "mcap-js" / "check.mjs"
    r = subprocess.run(["node", str(tool), "--decode-all", *map(str, files.values())],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    reports = {Path(rep["file"]).stem: rep for rep in map(json.loads, r.stdout.splitlines())}
    sensor = {"wall": ("/range", "sensor_msgs/msg/Range"),
              "objects": ("/sensor", "std_msgs/msg/Float64MultiArray"),
              "retina": ("/camera/image", "sensor_msgs/msg/Image"),
              "retina-noise": ("/camera/image", "sensor_msgs/msg/Image")}
    for world, rep in reports.items():
        assert rep["profile"] == "ros2"
        types = {c["topic"]: c["schemaName"] for c in rep["channels"]}
        topic, mtype = sensor[world]
        assert types[topic] == mtype and types["/motor_command"] == "std_msgs/msg/Float64MultiArray"
        assert all(c["messageEncoding"] == "cdr" and c["schemaEncoding"] == "ros2msg"
                   for c in rep["channels"])
        ds = open_folder(small_instances[world])
        steps = sum(min(300, ds.manifest["splits"][s]["steps"]) for s in ("train", "test"))
        assert int(rep["messageCounts"][topic]) == steps           # the first 300 of each split
        obs = ds.observations("train")
        if world.startswith("retina"):
            fields = rep["decoded"][topic]["fields"]
            assert fields["encoding"]["value"] == "mono8" and fields["width"]["value"] == 10
            assert fields["data"]["first"] == obs.sensor.reshape(len(obs), -1)[0, :3].tolist()
        else:
            first = rep["decoded"]["/joint_states"]["fields"]["position"]["first"]
            assert first == pytest.approx(obs.motor.reshape(len(obs), -1)[0].tolist())
