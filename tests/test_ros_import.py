"""Importing recorded ROS 2 logs: real MCAP files written by mcap-ros2-support's CDR writer."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap_ros2", reason="the ros extra: pip install -e .[ros] (CI installs it)")
sys.path.insert(0, str(Path(__file__).parent))

from ros_logs import PERIOD_NS, RATE_HZ, robot_map, write_robot_log  # noqa: E402

from smcbench.dataset import open_folder  # noqa: E402
from smcbench.ros import MapError, import_log  # noqa: E402
from smcbench.ros.source import SourceError  # noqa: E402
from smcbench.ros.timeline import TimelineError  # noqa: E402
from smcbench.storage import verify  # noqa: E402


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    root = tmp_path_factory.mktemp("ros")
    log = root / "robot.mcap"
    info = write_robot_log(log)
    return log, info, root


def _import(root: Path, log: Path, folder: str, **changes) -> Path:
    mp = root / f"{folder}.json"
    mp.write_text(json.dumps(robot_map(**changes)))
    return import_log(log, mp, root / folder)


@pytest.fixture(scope="module")
def imported(recording):
    log, info, root = recording
    return _import(root, log, "imported"), info


def test_the_vectorised_decoder_reads_what_the_ros2_decoder_reads(recording):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from smcbench.ros.importer import decode_series
    from smcbench.ros.paths import parse_path
    from smcbench.ros.source import read_topics
    log, _, _ = recording
    paths = [parse_path(p) for p in ("/scan.ranges[0:2]", "/scan.header.stamp.nanosec",
                                     "/scan.range_max", "/joint_states.position[1]",
                                     "/cmd.data[0]", "/cmd.layout.dim[0].size", "/wall.data")]
    data = read_topics(log, {p.topic for p in paths})
    got = {p.text: s.values for p, s in zip(paths, decode_series(data, paths))}
    want: dict[str, list] = {p.text: [] for p in paths}
    with open(log, "rb") as f:
        for _, ch, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                log_time_order=False):
            if ch.topic == "/scan":
                want["/scan.ranges[0:2]"].append(msg.ranges[0:2])
                want["/scan.header.stamp.nanosec"].append([msg.header.stamp.nanosec])
                want["/scan.range_max"].append([msg.range_max])
            elif ch.topic == "/joint_states":
                want["/joint_states.position[1]"].append([msg.position[1]])
            elif ch.topic == "/cmd":
                want["/cmd.data[0]"].append([msg.data[0]])
                want["/cmd.layout.dim[0].size"].append([msg.layout.dim[0].size])
            else:
                want["/wall.data"].append([msg.data])
    for key, rows in want.items():
        np.testing.assert_array_equal(got[key], np.asarray(rows, np.float64), err_msg=key)


def test_import_holds_each_field_on_the_step_clock_and_splits_at_the_dropped_stretch(imported):
    folder, info = imported
    ds = open_folder(folder)
    roll = info["roll"]
    train = ds.observations("train")
    # episode 0 of the recording is train episode 0, step for step (50 Hz: one step per message)
    n0 = int((roll.obs["episode"] == 0).sum())
    ep0 = train.episode == 0
    assert ep0.sum() == n0
    np.testing.assert_array_equal(train.motor[ep0, 0], roll.obs["motor"][:n0, 0])
    # /scan is at 25 Hz: zero-order hold repeats each reading once (float32 on the wire)
    held = roll.obs["sensor"][:n0:2, 0].astype(np.float32).astype(np.float64).repeat(2)[:n0]
    np.testing.assert_array_equal(train.sensor[ep0, 0], held)
    assert (train.command[train.t == 0] == 0).all()
    # the recording's episode 1 lost /scan for 61 steps: it makes two episodes
    lengths = np.bincount(train.episode)
    assert lengths[1] + lengths[2] < 1500 and lengths[1] > 600
    np.testing.assert_array_equal(ds.truth("train").steps["wall"][ep0],
                                  roll.truth["wall"][:n0:5].repeat(5)[:n0])


def test_the_test_split_comes_after_the_train_split_and_hides_the_queried_steps(imported):
    folder, _ = imported
    ds = open_folder(folder)
    world = ds.world
    test, queries = ds.observations("test"), ds.queries()
    assert world.truth_label == "wall" and world.n_contingencies == 3
    # queries sit at the last visible step of a window; the steps they ask about are hidden
    assert len(queries) > 0 and set(queries.target[:, 0]) == {1.0, 5.0}
    last = np.r_[test.episode[1:] != test.episode[:-1], True]
    assert last[queries.step].all()
    lengths = np.bincount(test.episode)
    assert (lengths[test.episode[queries.step]] == world.window).all()
    # every test step is later than every train step: the recording's episodes in time order
    # /scan is silent from step 699 to 761 of recording episode 1 (last message at 698): the
    # steps older than gap_s = 0.3 s (15 steps) are dropped, 714 to 761
    assert ds.manifest["splits"]["train"]["steps"] == 4 * 1500 - 48
    assert ds.manifest["splits"]["train"]["episodes"] == 5
    span = world.window + max(world.horizons)
    # the clock ends at the first topic's last message: /wall's, at step 1495 of the last episode
    assert len(test) == sum((n // span) * world.window + n % span for n in (1500, 1496))
    # a method's observations carry no truth column
    assert set(ds.observations("test").__dataclass_fields__) == {
        "t", "episode", "motor", "command", "sensor", "description"}


def test_import_is_deterministic_and_verifiable(recording, imported):
    log, _, root = recording
    folder, _ = imported
    again = _import(root, log, "again")
    for name in ("train.mcap", "test.mcap"):
        assert (folder / name).read_bytes() == (again / name).read_bytes()
    assert verify(folder)["content_sha256"] == verify(again)["content_sha256"]
    spec = json.loads((folder / "spec" / "test-robot.json").read_text())
    assert spec["world"] == "recorded" and spec["content_sha256"]["0"] == verify(folder)["content_sha256"]


def test_the_baselines_run_on_an_imported_recording(imported):
    from smcbench.evaluation.instance import Instance
    from smcbench.evaluation.run import run_one
    from smcbench.methods import MethodSpec
    folder, _ = imported
    inst = Instance(open_folder(folder))
    got = {}
    for name in ("spectral", "modularity", "@marginal", "@truth"):
        rec = run_one(MethodSpec(name), inst, "known-k", 0)
        assert rec["status"] == "ok", rec.get("error")
        got[name] = rec["metrics"]
    assert got["spectral"]["ari"] > 0.9 and got["modularity"]["ari"] > 0.8
    assert got["spectral"]["bits_gained"] > 1.0
    assert got["@marginal"]["bits_gained"] == 0.0


def test_a_recording_without_truth_has_no_ari(recording):
    from smcbench.evaluation.instance import Instance
    from smcbench.evaluation.run import run_one
    from smcbench.methods import MethodSpec
    log, _, root = recording
    folder = _import(root, log, "notruth", truth=None, n_contingencies=3, name="no-truth")
    inst = Instance(open_folder(folder))
    rec = run_one(MethodSpec("spectral"), inst, "known-k", 0)
    assert rec["status"] == "ok" and rec["metrics"]["ari"] is None
    assert rec["metrics"]["bits_gained"] > 0.5
    assert open_folder(folder).truth("train").steps == {}


@pytest.mark.parametrize("changes, message", [
    ({"sensor": ["/odom.pose.x"]}, "the map names topic /odom, which the log does not have"),
    ({"sensor": ["/scan.rangez[0]"]}, "topic /scan (sensor_msgs/LaserScan): no field 'rangez'"),
    ({"sensor": ["/scan.header.frame_id"]}, "field 'header.frame_id' is of type string, not numeric"),
    ({"sensor": ["/scan.header"]}, "field 'header' is a message (std_msgs/Header), not numeric"),
    ({"sensor": ["/scan.ranges"]}, "field 'ranges' is an array of float32: select elements"),
    ({"sensor": ["/scan.ranges[0:5]"]}, "field ranges has 3 elements in message 0, the map asks for element 4"),
    ({"sensor": ["/scan.ranges[5]"]}, "field ranges has 3 elements in message 0, the map asks for element 5"),
    ({"sensor": ["/scan.ranges[0:2:0]"]}, "message path '/scan.ranges[0:2:0]': slice step 0"),
    ({"sensor": ["/scan.ranges[2:1]"]}, "message path '/scan.ranges[2:1]': slice [2:1] selects no element"),
    ({"sensor": ["/scan.ranges[2]"]}, "topic /scan: field ranges[2] is inf in message 0"),
    ({"sensor": ["scan.ranges[0]"]}, "map field 'sensor[0]': message path 'scan.ranges[0]'"),
    ({"clock": {"rate_hz": 0}}, "map field 'clock.rate_hz': must be > 0"),
    ({"split": {"test_fraction": 1.5}}, "map field 'split.test_fraction': must be below 1"),
    ({"colour": 1}, "map field 'map': unknown key 'colour'"),
    ({"time": "stamp"}, "map field 'time': expected one of 'header', 'log', got 'stamp'"),
    ({"truth": None}, "map field 'n_contingencies': required when no truth is mapped"),
])
def test_a_bad_map_is_one_line_naming_the_topic_and_field(recording, changes, message):
    log, _, root = recording
    with pytest.raises((MapError, SourceError)) as err:
        _import(root, log, "bad", **changes)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_clipped_field_replaces_its_infinite_values(recording):
    log, _, root = recording
    folder = _import(root, log, "clipped", sensor=["/scan.ranges[0]",
                                                   {"path": "/scan.ranges[2]", "clip": [0, 5]}])
    sensor = open_folder(folder).observations("train").sensor
    assert sensor.shape[1] == 2 and (sensor[:, 1] == 5).all()


def test_a_clock_going_backwards_is_refused(tmp_path):
    log = tmp_path / "back.mcap"
    write_robot_log(log, n_episodes=2, steps=300, backwards=True)
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps(robot_map()))
    with pytest.raises(TimelineError, match=r"^topic /wall: the clock goes backwards at message 10 "):
        import_log(log, mp, tmp_path / "out")


def test_a_clock_topic_ticks_at_its_messages(recording):
    log, info, root = recording
    folder = _import(root, log, "clocked", clock={"topic": "/scan"})
    train = open_folder(folder).observations("train")
    n0 = int((info["roll"].obs["episode"] == 0).sum())
    assert (train.episode == 0).sum() == (n0 + 1) // 2          # one step per /scan message
    assert RATE_HZ * PERIOD_NS == 1_000_000_000


def test_the_command_line_imports_and_evaluates_a_folder(recording, tmp_path, capsys):
    from smcbench.cli import main
    log, _, root = recording
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps(robot_map()))
    assert main(["import", str(log), "--map", str(mp), "--out", str(tmp_path / "ds"),
                 "--quiet"]) == 0
    assert main(["evaluate", "--method", "@marginal", "--dataset", str(tmp_path / "ds"),
                 "--known-k", "--quiet", "--results", str(tmp_path / "results")]) == 0
    assert "test-robot" in capsys.readouterr().out
    assert main(["import", str(tmp_path / "none.mcap"), "--map", str(mp), "--out",
                 str(tmp_path / "x")]) == 1
    assert "none.mcap: no such log" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["ros1", "rosbag2"])
def test_ros1_bags_and_ros2_sqlite_bags_import_like_mcap(tmp_path, kind):
    pytest.importorskip("rosbags")
    from ros_logs import write_robot_bag
    path = tmp_path / ("robot.bag" if kind == "ros1" else "robot")
    info = write_robot_bag(path, kind)
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps(robot_map(sensor=["/scan.ranges[0:2]"])))
    ds = open_folder(import_log(path, mp, tmp_path / "out"))
    roll = info["roll"]
    train = ds.observations("train")
    n = int((roll.obs["episode"] < 3).sum())
    assert len(train) == n and ds.manifest["splits"]["train"]["episodes"] == 3
    np.testing.assert_array_equal(train.motor[:, 0], roll.obs["motor"][:n, 0])
    np.testing.assert_array_equal(train.sensor[:, 0],
                                  roll.obs["sensor"][:n, 0].astype(np.float32))
    assert (train.sensor[:, 1] == 1.0).all()
    np.testing.assert_array_equal(ds.truth("train").steps["wall"],
                                  roll.truth["wall"][:n:5].repeat(5)[:n])


def _rewrite(src: Path, dst: Path, **writer_options) -> None:
    """The same messages, schemas and channels in a file written with other writer options."""
    from mcap.reader import make_reader
    from mcap.writer import Writer
    with open(src, "rb") as f, open(dst, "wb") as g:
        reader = make_reader(f)
        w = Writer(g, **writer_options)
        w.start(profile="ros2", library="test")
        ids: dict = {}
        for schema, channel, msg in reader.iter_messages(log_time_order=False):
            if channel.id not in ids:
                sid = w.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.id] = w.register_channel(channel.topic, channel.message_encoding, sid)
            w.add_message(ids[channel.id], log_time=msg.log_time, publish_time=msg.publish_time,
                          data=msg.data)
        w.finish()


def test_a_log_without_message_indexes_is_read_record_by_record_with_the_same_result(
        recording, imported, tmp_path):
    from mcap.writer import IndexType
    log, _, root = recording
    folder, _ = imported
    plain = tmp_path / "plain.mcap"
    _rewrite(log, plain, index_types=IndexType.CHUNK)          # chunk indexes, no message indexes
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps(robot_map()))
    a, b = open_folder(folder), open_folder(import_log(plain, mp, tmp_path / "out"))
    for split in ("train", "test"):
        for col in ("t", "episode", "motor", "command", "sensor"):
            np.testing.assert_array_equal(getattr(a.observations(split), col),
                                          getattr(b.observations(split), col))
    np.testing.assert_array_equal(a.answers(), b.answers())


def test_a_corrupted_chunk_is_a_one_line_error_naming_the_log(recording, tmp_path):
    from mcap.reader import make_reader
    log, _, _ = recording
    with open(log, "rb") as f:
        index = sorted(make_reader(f).get_summary().chunk_indexes,
                       key=lambda c: c.chunk_start_offset)[1]
    data = bytearray(log.read_bytes())
    data[index.chunk_start_offset + index.chunk_length - 100] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps(robot_map()))
    with pytest.raises(SourceError) as err:
        import_log(bad, mp, tmp_path / "out")
    assert str(err.value).startswith(f"{bad}: cannot read the messages (") and "\n" not in str(err.value)


@pytest.mark.parametrize("target", ["folder", "recording"])
def test_a_method_cannot_read_the_imported_folder_nor_the_recording(recording, imported, target):
    """Neither the dataset folder (its truth channels) nor the recording (its truth topic)
    exists in the method's process."""
    from smcbench.evaluation.confinement import probe
    from smcbench.evaluation.instance import Instance
    from smcbench.evaluation.run import run_one
    from smcbench.methods import MethodSpec
    if probe():
        pytest.skip(f"full confinement unavailable here: {probe()[0]}")
    folder, _ = imported
    path = folder / "train.mcap" if target == "folder" else recording[0]
    reader = Path(__file__).parent / "hostile" / "methods_reader.py"
    rec = run_one(MethodSpec(f"{reader}:KeyReader", {"path": str(path)}),
                  Instance(open_folder(folder)), "known-k", 0, require_full=True)
    assert rec["status"] == "ok", rec.get("error")
    assert rec["summary"]["key_read"] is False


def test_the_leaderboard_lists_a_recording_in_its_own_section(imported, tmp_path, monkeypatch):
    from smcbench.evaluation.instance import Instance
    from smcbench.evaluation.run import run_one
    from smcbench.leaderboard import RECORDED_TITLE, load_records, render
    from smcbench.methods import MethodSpec
    from smcbench.records import write_record
    from smcbench.spec import SPEC_PATH_ENV
    folder, _ = imported
    monkeypatch.setenv(SPEC_PATH_ENV, str(folder / "spec"))
    inst = Instance(open_folder(folder))
    for name in ("@marginal", "@truth"):
        for seed in (0, 1):
            write_record(tmp_path, run_one(MethodSpec(name), inst, "known-k", seed))
    text = render([rec for _, rec in load_records(tmp_path)])
    section = text.split(RECORDED_TITLE, 1)[1]
    assert "### test-robot — known-k" in section and "@truth" in section
    assert "| ref | *@truth* (reference) | " in section          # headline: bits gained, ARI beside
    head = text.split(RECORDED_TITLE, 1)[0]
    assert "test-robot" not in head                                # not in the headline table


def test_an_episode_topic_cuts_episodes_where_its_field_changes(recording):
    log, _, root = recording
    folder = _import(root, log, "by-wall", episodes={"topic": "/wall.data", "gap_s": 0.3,
                                                     "min_steps": 20})
    ds = open_folder(folder)
    for split in ("train", "test"):
        ep, wall = ds.observations(split).episode, ds.truth(split).steps["wall"]
        first = np.r_[True, ep[1:] != ep[:-1]]
        # one wall per episode (test windows are cut further, never across a wall change)
        assert (wall[~first] == wall[np.nonzero(~first)[0] - 1]).all()
    assert ds.manifest["splits"]["train"]["episodes"] > 5


def test_truth_bins_merge_values_into_cells(recording):
    log, _, root = recording
    folder = _import(root, log, "binned", truth={"name": "far", "paths": ["/wall.data"],
                                                  "bins": [[1.5]]})
    ds = open_folder(folder)
    assert ds.world.n_contingencies == 2 and ds.world.truth_label == "far"
    plain = open_folder(_import(root, log, "plain"))
    np.testing.assert_array_equal(ds.truth("train").steps["far"],
                                  (plain.truth("train").steps["wall"] >= 2).astype(np.int64))


def test_a_window_longer_than_every_test_episode_is_refused(recording):
    log, _, root = recording
    with pytest.raises(MapError, match=r"^map field 'prediction.window': no test episode is as "
                                       r"long as window \+ max\(horizons\) = 2010 steps"):
        _import(root, log, "long", prediction={"window": 2000, "horizons": [1, 10]})


def test_held_out_transitions_hide_every_asked_step_and_keep_the_rest():
    """Episodes of 130 and 45 steps, windows of 50 visible + 10 hidden: two whole windows in
    the first episode (queries at steps 49 and 109), its last 10 steps and all of the second
    kept without queries; each answer is the codeword of the hidden step h later."""
    from smcbench.worlds.base import Rollout
    from smcbench.worlds.recorded import Recorded, sensor_outcome
    world = Recorded(window=50, horizons=(1, 10), outcome_bins=4)
    n = 175
    sensor = np.arange(n, dtype=np.float64)[:, None]
    roll = Rollout(obs={"t": np.r_[np.arange(130), np.arange(45)],
                        "episode": np.r_[np.zeros(130, np.int64), np.ones(45, np.int64)],
                        "motor": sensor / 10, "command": np.ones((n, 1)), "sensor": sensor},
                   truth={"label": np.arange(n) % 3})
    codebook = np.array([[0.0], [50.0], [100.0], [150.0]])
    qs = world.held_out(roll, codebook)
    kept = np.r_[0:50, 60:110, 120:130, 130:175]
    np.testing.assert_array_equal(qs.probe.obs["sensor"][:, 0], kept)
    np.testing.assert_array_equal(qs.probe.truth["label"], kept % 3)
    np.testing.assert_array_equal(np.bincount(qs.probe.obs["episode"]), [50, 50, 10, 45])
    src = np.repeat([49, 109], 2)
    dst = src + np.tile([1, 10], 2)
    np.testing.assert_array_equal(kept[qs.inputs["step"]], src)
    np.testing.assert_array_equal(qs.inputs["target"][:, 0], np.tile([1, 10], 2))
    np.testing.assert_array_equal(qs.inputs["target"][:, 1], dst / 10)       # motor there
    np.testing.assert_array_equal(qs.inputs["target"][:, 2], dst - src)      # summed command
    np.testing.assert_array_equal(qs.answers["outcome"], sensor_outcome(sensor[dst], codebook))
    assert not set(dst) & set(kept)                       # no answer is in the observations
    assert (qs.probe.obs["command"][qs.probe.obs["t"] == 0] == 0).all()


@pytest.fixture(scope="module")
def late_scans(tmp_path_factory):
    """A log whose /scan messages are logged 3 steps after their header stamps (latency)."""
    root = tmp_path_factory.mktemp("late")
    log = root / "late.mcap"
    info = write_robot_log(log, n_episodes=3, steps=600, drop=None, scan_every=1,
                           scan_latency=3)
    return log, info, root


@pytest.mark.parametrize("time", ["header", "log", None])
def test_message_times_are_header_stamps_by_default_or_log_times(late_scans, time):
    """With header stamps the readings line up with the motor states they were measured at;
    with log times every reading arrives 3 steps late (zero-order hold of the older one)."""
    log, info, root = late_scans
    changes = {"episodes": {"gap_s": 0.3, "min_steps": 100}}
    if time is not None:
        changes["time"] = time
    folder = _import(root, log, f"time-{time}", **changes)
    train = open_folder(folder).observations("train")
    roll = info["roll"]
    n0 = int((train.episode == 0).sum())
    native = roll.obs["sensor"][:, 0].astype(np.float32).astype(np.float64)
    if time == "log":
        # the first step is when every topic has spoken: /scan's first message, 3 steps late
        # (the last 3 steps of the episode hold the last motor state while late scans arrive)
        np.testing.assert_array_equal(train.motor[:n0 - 3, 0], roll.obs["motor"][3:n0, 0])
        np.testing.assert_array_equal(train.sensor[:n0, 0], native[:n0])
    else:
        np.testing.assert_array_equal(train.motor[:n0, 0], roll.obs["motor"][:n0, 0])
        np.testing.assert_array_equal(train.sensor[:n0, 0], native[:n0])
        assert n0 == 600


@pytest.mark.parametrize("offset, message", [
    (-1_700_000_000 * 1_000_000_000, "topic /scan: field header.stamp is 0 (unset) in message 0; "
                                     "map \"time\": \"log\" to use the log times"),
    (3600 * 1_000_000_000, "topic /scan: field header.stamp is +3600.000 s from its log times "
                           "(another clock, e.g. simulation time) while topic /cmd has no header"),
])
def test_header_stamps_unset_or_on_another_clock_are_one_line_errors(tmp_path, offset, message):
    log = tmp_path / "stamps.mcap"
    write_robot_log(log, n_episodes=2, steps=300, drop=None, stamp_offset_ns=offset)
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps(robot_map()))
    with pytest.raises(TimelineError) as err:
        import_log(log, mp, tmp_path / "out")
    assert str(err.value).startswith(message) and "\n" not in str(err.value)
    mp.write_text(json.dumps(robot_map(time="log")))
    assert open_folder(import_log(log, mp, tmp_path / "out")).observations("train").sensor.size


def test_header_stamps_going_backwards_name_the_field(tmp_path):
    """The /scan stamps of a driver whose latency shrinks: stamps fall behind in log order."""
    log = tmp_path / "late.mcap"
    write_robot_log(log, n_episodes=2, steps=300, drop=None, stamp_offset_ns=0)
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from mcap_ros2.writer import Writer

    from smcbench.ros.standard import DEFINITIONS
    bad = tmp_path / "bad.mcap"
    with open(log, "rb") as f, open(bad, "wb") as g:
        w = Writer(g)
        schemas: dict = {}
        n_scan = 0
        for schema, ch, msg, dec in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(log_time_order=False):
            if schema.name not in schemas:
                schemas[schema.name] = w.register_msgdef(schema.name, DEFINITIONS[schema.name])
            if ch.topic == "/scan":
                n_scan += 1
                if n_scan == 8:
                    dec.header.stamp.sec -= 1
            w.write_message(ch.topic, schemas[schema.name], dec, log_time=msg.log_time,
                            publish_time=msg.publish_time)
        w.finish()
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps(robot_map()))
    with pytest.raises(TimelineError, match=r"^topic /scan: the clock goes backwards at message 7 "
                                            r"\(.* s after .* s, field header.stamp\)$"):
        import_log(bad, mp, tmp_path / "out")


@pytest.mark.parametrize("changes, message", [
    ({"sensor": ["/odom.pose.x"]}, "the map names topic /odom, which the log does not have"),
    ({"sensor": ["/scan.rangez[0]"]}, "topic /scan (sensor_msgs/LaserScan): no field 'rangez'"),
    ({"sensor": ["/scan.header.frame_id"]}, "topic /scan: field 'header.frame_id' is of type "
                                            "string, not numeric"),
    ({"sensor": ["/scan.ranges[0:9]"]}, "topic /scan: field ranges has 3 elements in message 0, "
                                        "the map asks for element 8"),
    ({"clock": {"topic": "/nope"}}, "the map names topic /nope, which the log does not have"),
    ({"truth": {"name": "w", "paths": ["/wall.dat"]}}, "topic /wall (std_msgs/Int32): no field 'dat'"),
])
def test_import_on_the_command_line_fails_in_one_line_and_writes_nothing(
        recording, tmp_path, capsys, changes, message):
    from smcbench.cli import main
    log, _, _ = recording
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps(robot_map(**changes)))
    out = tmp_path / "ds"
    assert main(["import", str(log), "--map", str(mp), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("smcbench: error: ") and message in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.json"]


def test_a_clock_going_backwards_on_the_command_line_is_one_line(tmp_path, capsys):
    from smcbench.cli import main
    log = tmp_path / "back.mcap"
    write_robot_log(log, n_episodes=2, steps=300, backwards=True)
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps(robot_map()))
    assert main(["import", str(log), "--map", str(mp), "--out", str(tmp_path / "ds"),
                 "--quiet"]) == 1
    err = capsys.readouterr().err
    # one nanosecond back, said exactly (not two equal-looking floats)
    assert err == ("smcbench: error: topic /wall: the clock goes backwards at message 10 "
                   "(1700000000.899999999 s after 1700000000.900000000 s, log time)\n")
    assert not (tmp_path / "ds").exists()


def test_an_import_that_fails_while_writing_leaves_the_previous_folder_as_it_was(
        recording, imported, tmp_path, monkeypatch):
    import shutil

    import smcbench.ros.importer as importer
    log, _, _ = recording
    folder, _ = imported
    out = tmp_path / "ds"
    shutil.copytree(folder, out)
    before = {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps(robot_map(prediction={"outcome_bins": 6, "context_bins": 4,
                                                   "horizons": [1, 5], "window": 40})))

    def broken(*args, **kwargs):
        raise OSError("disk full")
    monkeypatch.setattr(importer, "atomic_write", broken)     # after both logs are written
    with pytest.raises(OSError, match="disk full"):
        import_log(log, mp, out)
    assert {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "map.json"]   # no staging left
    monkeypatch.undo()
    import_log(log, mp, out)                                   # a dataset folder is replaced
    assert open_folder(out).world.outcome_bins == 6 and verify(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "map.json"]


def test_an_import_never_writes_into_a_folder_of_other_files(recording, tmp_path):
    from smcbench.ros.outfolder import OutputError
    log, _, _ = recording
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps(robot_map()))
    with pytest.raises(OutputError, match=r"--out is a folder holding other files"):
        import_log(log, mp, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.json"]


def test_an_import_never_replaces_a_generated_dataset(recording, tmp_path):
    from smcbench.generate import generate
    from smcbench.ros.outfolder import OutputError
    from smcbench.spec import resolve
    log, _, _ = recording
    out = tmp_path / "wall-s0"
    generate(resolve("wall", {"train_steps": 2000, "test_steps": 1000, "episode_steps": 1000,
                              "n_queries": 100}), 0, out=out)
    before = (out / "manifest.json").read_bytes()
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps(robot_map()))
    with pytest.raises(OutputError, match=r"--out is a dataset folder of world 'wall', not an "
                                          r"earlier import"):
        import_log(log, mp, out)
    assert (out / "manifest.json").read_bytes() == before
