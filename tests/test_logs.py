"""MCAP logs: round trips, determinism, layout, and one-line errors for every bad file."""
from __future__ import annotations

import io
import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from smcbench.logs import LogError, LogReader, table_hash, write_log
from smcbench.logs.wire import WireError, columns_of, decode, encode

NAMES = {"/obs": "smcbench.test.Obs", "/truth": "smcbench.test.Truth"}


def _tables(n=40000, seed=0):
    rng = np.random.default_rng(seed)
    return {
        "/obs": {"t": np.arange(n, dtype=np.int64), "sensor": rng.random((n, 3)).astype(np.float32),
                 "motor": rng.random((n, 2))},
        "/truth": {"label": rng.integers(0, 5, n).astype(np.int64),
                   "elements": rng.integers(0, 4, (n, 9)).astype(np.uint8)},
    }


def _write(path, tables=None, meta=None):
    return write_log(path, tables or _tables(), meta or {"spec": "{}", "n_steps": "40000"}, NAMES)


def test_round_trip_and_hash(tmp_path):
    tables = _tables()
    _write(tmp_path / "a.mcap", tables)
    r = LogReader(tmp_path / "a.mcap")
    assert r.topics == ["/obs", "/truth"]
    back = {t: r.table(t) for t in r.topics}
    for topic in tables:
        for k, v in tables[topic].items():
            assert back[topic][k].dtype == v.dtype
            np.testing.assert_array_equal(back[topic][k], v)
    assert table_hash(back) == table_hash(tables)
    assert r.library.startswith("smcbench ")
    assert r.metadata["end_time_ns"] == str(39999 * 1_000_000)


def test_bytes_are_deterministic(tmp_path):
    d1 = _write(tmp_path / "a.mcap")
    d2 = _write(tmp_path / "b.mcap")
    assert d1 == d2
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()


def test_each_batch_is_its_own_chunk_so_truth_can_be_skipped(tmp_path):
    _write(tmp_path / "a.mcap")
    with open(tmp_path / "a.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    topic_of = {c.id: c.topic for c in summary.channels.values()}
    for ci in summary.chunk_indexes:
        topics = {topic_of[c] for c in ci.message_index_offsets}
        assert len(topics) == 1, "a chunk must hold one table only"
    assert summary.statistics.message_count == len(summary.chunk_indexes)
    # a batch holds 4096..16384 rows: 40000 rows -> 3 batches per table
    assert summary.statistics.channel_message_counts[1] == 3


def test_batches_decode_with_standard_protobuf(tmp_path):
    """The packed layout is real protobuf: google.protobuf parses it from the stored schema."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    _write(tmp_path / "a.mcap", _tables(n=100))
    with open(tmp_path / "a.mcap", "rb") as f:
        reader = make_reader(f)
        schema, channel, message = next(reader.iter_messages(topics=["/obs"]))
    pool = descriptor_pool.DescriptorPool()
    for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(fd)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    msg = cls.FromString(message.data)
    assert msg.count == 100 and msg.offset == 0
    np.testing.assert_array_equal(np.array(msg.t), np.arange(100))
    assert len(msg.sensor) == 300


def test_wire_rejects_inconsistent_lengths():
    cols = columns_of({"a": np.zeros((4, 2)), "b": np.zeros(4, np.int64)})
    good = encode(0, [np.zeros((4, 2)), np.zeros(4, np.int64)])
    assert decode(good, cols)[1] == 4
    bad = encode(0, [np.zeros((4, 2)), np.zeros(3, np.int64)])
    with pytest.raises(WireError, match="column 'b' holds 24 bytes, expected 4 rows"):
        decode(bad, cols)
    with pytest.raises(WireError):
        decode(good[:-5], cols)
    with pytest.raises(WireError, match="has 3 rows, expected 4"):
        columns_of({"a": np.zeros(4), "b": np.zeros(3)})


@pytest.mark.parametrize("case", ["missing", "empty", "text", "truncated", "flipped", "foreign"])
def test_bad_files_give_one_line_errors_naming_the_file(tmp_path, case):
    path = tmp_path / "x.mcap"
    if case != "missing":
        _write(path)
    data = path.read_bytes() if path.exists() else b""
    if case == "empty":
        path.write_bytes(b"")
    elif case == "text":
        path.write_text("hello, I am not a log\n")
    elif case == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif case == "flipped":
        b = bytearray(data)
        b[len(b) // 3] ^= 0xFF          # inside a compressed chunk
        path.write_bytes(bytes(b))
    elif case == "foreign":
        buf = io.BytesIO()
        w = Writer(buf)
        w.start(profile="ros2", library="someone-else")
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/x", "json", sid)
        w.add_message(cid, log_time=0, publish_time=0, data=b"{}")
        w.finish()
        path.write_bytes(buf.getvalue())
    with pytest.raises(LogError) as exc:
        r = LogReader(path)
        for t in r.topics:
            r.table(t)
    msg = str(exc.value)
    assert str(path) in msg and "\n" not in msg


def test_schema_that_disagrees_with_channel_is_rejected(tmp_path):
    """A channel claiming float64 columns over a schema declaring float32 fails by name."""
    from smcbench.logs.wire import Column, columns_to_json, schema
    from smcbench.logs.writer import PROFILE

    cols = columns_of({"v": np.zeros(3, np.float32)})
    buf = io.BytesIO()
    w = Writer(buf, enable_data_crcs=True)
    w.start(profile=PROFILE, library="test")
    sid = w.register_schema("smcbench.t.T", "protobuf", schema("smcbench.t", "T", cols))
    lie = columns_to_json([Column("v", "float64", ())])
    cid = w.register_channel("/obs", "protobuf", sid, metadata={"columns": lie})
    w.add_message(cid, log_time=0, publish_time=0, data=encode(0, [np.zeros(3, np.float32)]))
    w.add_metadata("smcbench", {"spec": json.dumps({})})
    w.finish()
    path = tmp_path / "lie.mcap"
    path.write_bytes(buf.getvalue())
    with pytest.raises(LogError, match="channel '/obs'.*declares"):
        LogReader(path)
    data = path.read_bytes()                              # and without CRCs it is refused too
    no_crc = io.BytesIO()
    w = Writer(no_crc)
    w.start(profile=PROFILE, library="test")
    w.finish()
    (tmp_path / "nocrc.mcap").write_bytes(no_crc.getvalue())
    with pytest.raises(LogError, match="CRC"):
        LogReader(tmp_path / "nocrc.mcap")
    assert data


def test_channel_that_claims_a_wrong_shape_is_rejected(tmp_path):
    """Rows of 2 values declared as rows of 3: the batch lengths disagree, named by table."""
    from smcbench.logs.wire import Column, columns_to_json, schema
    from smcbench.logs.writer import PROFILE

    arr = np.zeros((6, 2))
    buf = io.BytesIO()
    w = Writer(buf, enable_data_crcs=True)
    w.start(profile=PROFILE, library="test")
    sid = w.register_schema("smcbench.t.T", "protobuf", schema("smcbench.t", "T", columns_of({"v": arr})))
    cid = w.register_channel("/obs", "protobuf", sid,
                             metadata={"columns": columns_to_json([Column("v", "float64", (3,))])})
    w.add_message(cid, log_time=0, publish_time=0, data=encode(0, [arr]))
    w.add_metadata("smcbench", {"spec": "{}"})
    w.finish()
    path = tmp_path / "shape.mcap"
    path.write_bytes(buf.getvalue())
    with pytest.raises(LogError, match="table '/obs': column 'v' holds 96 bytes, expected 6 rows x 3"):
        LogReader(path).table("/obs")


def test_interrupted_write_leaves_no_file(tmp_path, monkeypatch):
    import smcbench.logs.writer as wmod

    def boom(*a, **k):
        raise RuntimeError("disk on fire")
    monkeypatch.setattr(wmod, "encode", boom)
    with pytest.raises(RuntimeError):
        _write(tmp_path / "a.mcap")
    assert list(tmp_path.iterdir()) == []
