"""Hostile data: logs and manifests are trusted for what they must contain, never for what they
say they contain, and every declared size is bounded before anything is allocated."""
from __future__ import annotations

import io
import json
import os
import shutil
import struct
import subprocess
import sys
import textwrap
import zlib
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

import smcbench.spec
from smcbench.cli import main
from smcbench.generate import generate
from smcbench.storage import VerifyError, is_complete, verify
from smcbench.logs import LogError, LogReader, file_sha256, write_log
from smcbench.logs.writer import PROFILE
from smcbench.spec import resolve

from conftest import SMALL


# -- helpers -----------------------------------------------------------------------------------
def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _manifest(folder: Path) -> dict:
    return json.loads((folder / "manifest.json").read_text())


def _write_manifest(folder: Path, m) -> None:
    (folder / "manifest.json").write_text(json.dumps(m) if not isinstance(m, str) else m)


def _refresh_files(folder: Path, m: dict) -> dict:
    """Make the manifest's file entries those of the logs now in the folder."""
    for name in ("train.mcap", "test.mcap"):
        m["files"][name] = {"sha256": file_sha256(folder / name), "bytes": (folder / name).stat().st_size}
    return m


def clone_log(src: Path, dst: Path, meta=lambda m: m, columns=lambda topic, text: text,
              zstd_content_size: bool = True) -> Path:
    """Re-write a log record by record with valid CRCs, editing its metadata or channels
    (optionally with zstd frames that do not declare their content size)."""
    import mcap.writer
    import zstandard
    with open(src, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        messages = list(reader.iter_messages(log_time_order=False))
    buf = io.BytesIO()
    real = mcap.writer.zstandard.compress
    if not zstd_content_size:
        mcap.writer.zstandard.compress = zstandard.ZstdCompressor(write_content_size=False).compress
    try:
        w = Writer(buf, compression=CompressionType.ZSTD, enable_crcs=True, enable_data_crcs=True)
        w.start(profile=PROFILE, library="clone")
        schema_ids, channel_ids = {}, {}
        for ch in sorted(summary.channels.values(), key=lambda c: c.id):
            sc = summary.schemas[ch.schema_id]
            if sc.id not in schema_ids:
                schema_ids[sc.id] = w.register_schema(sc.name, sc.encoding, sc.data)
            md = dict(ch.metadata)
            md["columns"] = columns(ch.topic, md["columns"])
            channel_ids[ch.id] = w.register_channel(ch.topic, ch.message_encoding, schema_ids[sc.id],
                                                    metadata=md)
        for _, ch, msg in messages:
            w.add_message(channel_ids[ch.id], log_time=msg.log_time, publish_time=msg.publish_time,
                          data=msg.data, sequence=msg.sequence)
            w.flush()
        w.add_metadata("smcbench", meta(dict(metadata["smcbench"])))
        w.finish()
    finally:
        mcap.writer.zstandard.compress = real
    dst.write_bytes(buf.getvalue())
    return dst


def _one_line_naming(exc_or_text, path: Path) -> str:
    msg = str(exc_or_text)
    assert "\n" not in msg.rstrip("\n"), msg
    assert str(path) in msg, msg
    return msg


def _cli_error(capsys, args: list[str], path: Path) -> str:
    capsys.readouterr()
    assert main(args) == 1
    err = capsys.readouterr().err
    assert err.startswith("smcbench: error: ") and err.count("\n") == 1, err
    assert str(path) in err, err
    return err


@pytest.fixture
def wall(small_instances, tmp_path) -> Path:
    """A private copy of the small wall instance (seed 0)."""
    return _copy(small_instances["wall"], tmp_path / "wall")


@pytest.fixture
def tiny_standard(tmp_path, monkeypatch):
    """A standard dataset 'tiny' (a small wall, no overrides) whose seed 0 hash is pinned."""
    specs = tmp_path / "specs"
    shutil.copytree(smcbench.spec.spec_dir(), specs)
    raw = {"name": "tiny", "version": "1", "world": "wall", "params": SMALL["wall"],
           "description": "a small wall for tests"}
    (specs / "tiny.json").write_text(json.dumps(raw))
    monkeypatch.setattr(smcbench.spec, "spec_dir", lambda: specs)
    seed0 = generate(resolve("tiny"), 0, out=tmp_path / "tiny-s0")
    raw["content_sha256"] = {"0": _manifest(seed0)["content_sha256"]}
    (specs / "tiny.json").write_text(json.dumps(raw))
    seed1 = generate(resolve("tiny"), 1, out=tmp_path / "tiny-s1")
    return seed0, seed1


# -- 1. verify checks what the dataset must contain ---------------------------------------------
def test_a_manifest_listing_no_files_does_not_pass_a_corrupted_log(wall):
    data = bytearray((wall / "train.mcap").read_bytes())
    data[len(data) // 2] ^= 1
    (wall / "train.mcap").write_bytes(bytes(data))
    m = _manifest(wall)
    m["files"] = {}
    _write_manifest(wall, m)
    for deep in (True, False):
        with pytest.raises(VerifyError, match="manifest lists files \\[\\], expected exactly "
                                              "train.mcap and test.mcap") as exc:
            verify(wall, deep=deep)
        _one_line_naming(exc.value, wall / "manifest.json")


@pytest.mark.parametrize("name", ["../../etc/hostname", "/etc/hostname", "sub/train.mcap", ".."])
def test_a_manifest_naming_a_file_outside_the_folder_is_refused_without_reading_it(wall, name):
    m = _manifest(wall)
    m["files"][name] = {"sha256": "0" * 64, "bytes": 1}
    _write_manifest(wall, m)
    with pytest.raises(VerifyError, match="manifest names a file outside the folder") as exc:
        verify(wall, deep=False)
    _one_line_naming(exc.value, wall / "manifest.json")


def test_another_seeds_logs_under_seed_0s_manifest_are_refused_by_their_own_metadata(
        small_instances, wall, tmp_path):
    other = generate(resolve("wall", SMALL["wall"]), 1, out=tmp_path / "s1")
    m = _manifest(wall)
    m1 = _manifest(other)
    for name in ("train.mcap", "test.mcap"):
        shutil.copy(other / name, wall / name)
    m.update(files=m1["files"], splits=m1["splits"], content_sha256=m1["content_sha256"])
    _write_manifest(wall, m)
    for deep in (True, False):
        with pytest.raises(VerifyError, match="the log is of seed '1', the manifest says 0") as exc:
            verify(wall, deep=deep)
        _one_line_naming(exc.value, wall / "train.mcap")


def test_another_seeds_content_relabelled_as_seed_0_differs_from_the_pinned_hash(tiny_standard):
    seed0, seed1 = tiny_standard
    for split in ("train", "test"):
        log = seed1 / f"{split}.mcap"
        clone_log(log, log, meta=lambda md: dict(md, seed="0"))
    m = _refresh_files(seed1, _manifest(seed1))
    m["seed"] = 0
    _write_manifest(seed1, m)
    for deep in (True, False):
        with pytest.raises(VerifyError, match="differs from the pinned hash of dataset 'tiny' seed 0") as exc:
            verify(seed1, deep=deep)
        _one_line_naming(exc.value, seed1 / "manifest.json")
    assert verify(seed0)["seed"] == 0
    # resuming does not keep it: the instance is regenerated to the pinned content
    assert not is_complete(seed1, resolve("tiny"), 0)
    generate(resolve("tiny"), 0, out=seed1)
    assert verify(seed1)["content_sha256"] == _manifest(seed0)["content_sha256"]


def test_a_manifest_claiming_a_standard_dataset_with_other_parameters_is_refused(wall):
    m = _manifest(wall)
    m["spec"]["params"]["p_env"] = 0.5
    for name in ("train", "test"):                 # the logs agree with the manifest's lie
        log = wall / f"{name}.mcap"
        clone_log(log, log, meta=lambda md: dict(md, spec=json.dumps(m["spec"], sort_keys=True)))
    _write_manifest(wall, _refresh_files(wall, m))
    with pytest.raises(VerifyError, match="spec differs from dataset 'wall' with its overrides") as exc:
        verify(wall, deep=False)
    _one_line_naming(exc.value, wall / "manifest.json")


def test_a_log_whose_own_split_disagrees_is_refused(wall):
    shutil.copy(wall / "train.mcap", wall / "test.mcap")
    m = _manifest(wall)
    m["files"]["test.mcap"] = m["files"]["train.mcap"]
    m["splits"]["test"]["content_sha256"] = m["splits"]["train"]["content_sha256"]
    from smcbench.simulate import content_sha256
    m["content_sha256"] = content_sha256({s: m["splits"][s]["content_sha256"] for s in ("train", "test")})
    _write_manifest(wall, m)
    with pytest.raises(VerifyError, match="the log holds split 'train', expected 'test'") as exc:
        verify(wall, deep=False)
    _one_line_naming(exc.value, wall / "test.mcap")


def test_quick_verification_says_it_does_not_prove_content():
    doc = " ".join(verify.__doc__.split())
    assert "only deep verification proves the content" in doc and "--quick" in doc


# -- 2. resuming compares content, not sizes -----------------------------------------------------
def test_resume_regenerates_a_same_sized_log_whose_content_differs(wall):
    spec = resolve("wall", SMALL["wall"])
    good = (wall / "train.mcap").read_bytes()
    assert is_complete(wall, spec, 0)
    data = bytearray(good)
    data[len(data) // 2] ^= 1                          # same size, other bytes
    (wall / "train.mcap").write_bytes(bytes(data))
    assert not is_complete(wall, spec, 0)
    generate(spec, 0, out=wall)
    assert (wall / "train.mcap").read_bytes() == good


def test_resume_regenerates_a_log_rewritten_with_other_content_and_a_matching_manifest(wall, tmp_path):
    """Same tables, same size, the manifest updated: only the decoded content can tell."""
    spec = resolve("wall", SMALL["wall"])
    good = (wall / "test.mcap").read_bytes()
    reader = LogReader(wall / "test.mcap")
    tables = {t: reader.table(t) for t in reader.topics}
    tables["/truth/answers"]["outcome"] = tables["/truth/answers"]["outcome"][::-1].copy()
    meta = {k: v for k, v in reader.metadata.items() if k not in ("rows", "tables", "format_version",
                                                                  "end_time_ns")}
    from smcbench.simulate import TOPICS
    names = {topic: f"smcbench.wall.{message}" for topic, message in TOPICS.items()}
    write_log(wall / "test.mcap", tables, meta, names)
    _write_manifest(wall, _refresh_files(wall, _manifest(wall)))
    assert not is_complete(wall, spec, 0)
    generate(spec, 0, out=wall)
    assert (wall / "test.mcap").read_bytes() == good


# -- 3. declared sizes are bounded before anything is allocated --------------------------------
def _records(data: bytes, start: int, stop: int):
    """(offset, opcode, length) of the MCAP records in ``data[start:stop]``."""
    pos = start
    while pos < stop:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        yield pos, opcode, length
        pos += 9 + length


def _recrc(data: bytearray) -> None:
    """Recompute the data-section (DataEnd) and summary (Footer) CRCs."""
    n = len(data)
    summary_start = struct.unpack_from("<Q", data, n - 8 - 29 + 9)[0]
    data_end = summary_start - 13
    struct.pack_into("<I", data, data_end + 9, zlib.crc32(bytes(data[:data_end])))
    struct.pack_into("<I", data, n - 8 - 4, zlib.crc32(bytes(data[summary_start:n - 8 - 4])))


def inflate_chunk(path: Path, size: int) -> None:
    """Make the first /obs chunk (record and index) declare ``size`` uncompressed bytes, with
    every CRC the reader checks recomputed, so that only a size check can catch it."""
    data = bytearray(path.read_bytes())
    n = len(data)
    summary_start = struct.unpack_from("<Q", data, n - 8 - 29 + 9)[0]
    chunks = [pos for pos, op, _ in _records(data, 8, summary_start - 13) if op == 0x06]
    target = chunks[0]
    struct.pack_into("<Q", data, target + 9 + 16, size)
    for pos, op, length in _records(data, summary_start, n - 8 - 29):
        if op == 0x08 and struct.unpack_from("<Q", data, pos + 9 + 16)[0] == target:
            struct.pack_into("<Q", data, pos + 9 + length - 8, size)
    _recrc(data)
    path.write_bytes(bytes(data))


@pytest.fixture(scope="module")
def tiny_log(tmp_path_factory):
    rng = np.random.default_rng(0)
    tables = {"/obs": {"t": np.arange(3000, dtype=np.int64), "sensor": rng.random((3000, 2))},
              "/truth": {"label": rng.integers(0, 3, 3000).astype(np.int64)}}
    path = tmp_path_factory.mktemp("tiny") / "small.mcap"
    write_log(path, tables, {"spec": "{}", "n_steps": "3000"},
              {"/obs": "smcbench.t.Obs", "/truth": "smcbench.t.Truth"})
    return path


_READ_UNDER_1GB = textwrap.dedent("""
    import resource, sys, tracemalloc
    resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))
    from smcbench.logs import LogError, LogReader
    tracemalloc.start()
    try:
        r = LogReader(sys.argv[1])
        for t in r.topics:
            r.table(t)
    except LogError as exc:
        print("LogError", tracemalloc.get_traced_memory()[1], exc, sep="\\t")
    else:
        print("read", tracemalloc.get_traced_memory()[1], "", sep="\\t")
""")


@pytest.mark.parametrize("content_size", [False, True], ids=["frame-without-size", "frame-with-size"])
def test_a_chunk_declaring_2_gib_fails_naming_the_file_before_allocating(tiny_log, tmp_path, content_size):
    path = clone_log(tiny_log, tmp_path / "inflated.mcap", zstd_content_size=content_size)
    assert path.stat().st_size < 100_000
    inflate_chunk(path, 2 << 30)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-c", _READ_UNDER_1GB, str(path)], capture_output=True,
                       text=True, env=env, timeout=120)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    kind, peak, msg = r.stdout.rstrip("\n").split("\t")
    assert kind == "LogError", r.stdout
    assert int(peak) < 50 << 20, f"{int(peak) >> 20} MiB traced before the error"
    assert "declares 2147483648 uncompressed bytes" in msg and str(path) in msg and "\n" not in msg


def test_metadata_rows_beyond_what_the_chunks_hold_fail_before_allocating(tiny_log, tmp_path):
    bad = clone_log(tiny_log, tmp_path / "rows.mcap",
                    meta=lambda md: dict(md, rows=json.dumps({"/obs": 10 ** 12, "/truth": 3000})))
    with pytest.raises(LogError, match="metadata says table '/obs' holds 1000000000000 rows, its "
                                       "chunks hold at most") as exc:
        LogReader(bad).table("/obs")
    _one_line_naming(exc.value, bad)


def test_a_batch_declaring_more_rows_than_a_batch_holds_is_refused():
    from smcbench.logs.wire import Column, WireError, decode, encode
    msg = bytearray(encode(0, [np.zeros((4, 0))]))
    struct.pack_into("<Q", msg, 10, 1 << 40)           # count of a table of empty rows
    with pytest.raises(WireError, match="batch declares 1099511627776 rows, at most 16384"):
        decode(bytes(msg), [Column("x", "float64", (0,))], max_rows=16384)


def test_a_column_shape_too_large_for_a_row_is_refused(tiny_log, tmp_path):
    huge = json.dumps([{"name": "t", "dtype": "int64", "shape": [1 << 32, 1 << 32]},
                       {"name": "sensor", "dtype": "float64", "shape": [2]}])
    bad = clone_log(tiny_log, tmp_path / "shape.mcap",
                    columns=lambda topic, text: huge if topic == "/obs" else text)
    with pytest.raises(LogError, match="channel '/obs': column 't': a row of 18446744073709551616 x "
                                       "int64 exceeds") as exc:
        LogReader(bad)
    _one_line_naming(exc.value, bad)


# -- 4. malformed but checksum-valid manifests and logs are one-line errors --------------------
def _set(path, value):
    def edit(m):
        *head, last = path
        for k in head:
            m = m[k]
        m[last] = value
    return edit


def _drop(path):
    def edit(m):
        *head, last = path
        for k in head:
            m = m[k]
        del m[last]
    return edit


MANIFEST_CASES = {
    "not-json": (lambda m: "{\"files\": ", "unreadable manifest"),
    "a-list": (lambda m: [m], "a manifest must be a JSON object"),
    "splits-a-list": (_set(["splits"], ["train", "test"]), "field 'splits' must be an object"),
    "seed-a-string": (_set(["seed"], "0"), "field 'seed' must be a non-negative integer"),
    "seed-a-bool": (_set(["seed"], False), "field 'seed' must be a non-negative integer"),
    "seed-negative": (_set(["seed"], -1), "field 'seed' must be a non-negative integer"),
    "seed-huge": (_set(["seed"], 10 ** 40), "the log is of seed '0'"),
    "no-seed": (_drop(["seed"]), "manifest lacks field 'seed'"),
    "files-without-sha256": (_drop(["files", "train.mcap", "sha256"]), "entry 'train.mcap' of field 'files'"),
    "files-sha256-not-hex": (_set(["files", "test.mcap", "sha256"], "zz"), "entry 'test.mcap' of field 'files'"),
    "files-bytes-a-string": (_set(["files", "test.mcap", "bytes"], "12"), "entry 'test.mcap' of field 'files'"),
    "files-a-list": (_set(["files"], ["train.mcap"]), "field 'files' must be an object"),
    "files-entry-a-string": (_set(["files", "train.mcap"], "abc"), "entry 'train.mcap' of field 'files'"),
    "files-extra": (_set(["files", "notes.txt"], {"sha256": "0" * 64, "bytes": 0}), "expected exactly"),
    "files-missing-test": (_drop(["files", "test.mcap"]), "expected exactly train.mcap and test.mcap"),
    "spec-a-string": (_set(["spec"], "wall"), "field 'spec' must be an object"),
    "spec-without-name": (_drop(["spec", "name"]), "field 'spec' lacks a string 'name'"),
    "spec-params-a-list": (_set(["spec", "params"], []), "field 'spec.params' must be an object"),
    "spec-unknown-world": (_set(["spec", "world"], "moon"), "unknown world 'moon'"),
    "spec-bad-override": (_set(["spec", "overrides", "colour"], "red"), "spec is no valid variant of dataset 'wall'"),
    "spec-other-version": (_set(["spec", "version"], "0"), "spec differs from dataset 'wall'"),
    "splits-missing-test": (_drop(["splits", "test"]), "expected exactly train and test"),
    "split-a-number": (_set(["splits", "train"], 3), "split 'train' needs a hex 'content_sha256'"),
    "split-without-queries": (_drop(["splits", "test", "queries"]), "split 'test' needs an integer 'queries'"),
    "split-steps-a-float": (_set(["splits", "train", "steps"], 1.5), "split 'train' needs an integer 'steps'"),
    "content-an-int": (_set(["content_sha256"], 5), "field 'content_sha256' must be a SHA-256"),
    "content-not-of-splits": (_set(["content_sha256"], "a" * 64), "is not the hash of its splits'"),
    "split-content-other": (_set(["splits", "train", "content_sha256"], "b" * 64), "is not the hash of"),
}


@pytest.mark.parametrize("case", sorted(MANIFEST_CASES))
def test_a_malformed_manifest_is_a_one_line_error_naming_it(wall, case, capsys):
    edit, needle = MANIFEST_CASES[case]
    m = _manifest(wall)
    out = edit(m)
    _write_manifest(wall, m if out is None else out)
    named = wall / ("train.mcap" if case == "seed-huge" else "manifest.json")
    for deep in (True, False):
        with pytest.raises(VerifyError) as exc:
            verify(wall, deep=deep)
        assert needle in _one_line_naming(exc.value, named)
    assert needle in _cli_error(capsys, ["verify", str(wall)], named)
    assert needle in _cli_error(capsys, ["verify", "--quick", str(wall)], named)
    assert not is_complete(wall, resolve("wall", SMALL["wall"]), 0)


def _meta(**changes):
    return lambda md: dict(md, **changes)


def _columns_of(topic_wanted, text):
    return lambda topic, old: text if topic == topic_wanted else old


LOG_CASES = {
    "rows-negative": (_meta(rows=json.dumps({"/obs": -1})), None, "metadata says table '/obs' holds -1 rows"),
    "rows-huge": (_meta(rows=json.dumps({"/obs": 10 ** 30})), None, "holds over 10**18 rows"),
    "rows-a-bool": (_meta(rows=json.dumps({"/obs": True})), None, "metadata field 'rows' lacks table '/obs'"),
    "rows-a-list": (_meta(rows="[1, 2]"), None, "metadata field 'rows' lacks table"),
    "rows-not-json": (_meta(rows="{"), None, "metadata field 'rows' is not valid JSON"),
    "rows-giant-int": (_meta(rows='{"/obs": ' + "9" * 5000 + "}"), None, "metadata field 'rows' is not valid JSON"),
    "spec-not-json": (_meta(spec="{wall"), None, "metadata holds no valid dataset spec"),
    "spec-a-list": (_meta(spec="[]"), None, "metadata holds no valid dataset spec"),
    "n-steps-garbage": (_meta(n_steps="many"), None, "metadata field 'n_steps' is not a step count"),
    "columns-malformed": (None, "[{\"name\": ", "channel '/obs': malformed column description"),
    "columns-not-a-list": (None, "{\"name\": 1}", "channel '/obs': malformed column description"),
    "columns-shape-negative": (None, json.dumps([{"name": "t", "dtype": "int64", "shape": [-2]}]),
                               "unsupported dtype or shape"),
    "columns-shape-deep": (None, json.dumps([{"name": "t", "dtype": "int64", "shape": [1] * 40}]),
                           "unsupported dtype or shape"),
    "columns-dtype-odd": (None, json.dumps([{"name": "t", "dtype": "object", "shape": []}]),
                          "unsupported dtype or shape"),
}


@pytest.mark.parametrize("case", sorted(LOG_CASES))
def test_a_malformed_log_with_valid_crcs_is_a_one_line_error_naming_it(wall, case, capsys):
    meta, columns, needle = LOG_CASES[case]
    log = wall / "train.mcap"
    clone_log(log, log, meta=meta or (lambda md: md), columns=_columns_of("/obs", columns) if columns
              else (lambda topic, text: text))
    with pytest.raises(LogError) as exc:
        r = LogReader(log)
        from smcbench.describe import log_info
        log_info(log)
        for t in r.topics:
            r.table(t)
        r.content_hash()
    assert needle in _one_line_naming(exc.value, log)
    _write_manifest(wall, _refresh_files(wall, _manifest(wall)))
    for deep in (True, False):
        with pytest.raises(VerifyError) as vexc:
            verify(wall, deep=deep)
        assert needle in _one_line_naming(vexc.value, log)
    assert needle in _cli_error(capsys, ["info", str(log)], log)
    assert needle in _cli_error(capsys, ["verify", str(wall)], log)
    assert not is_complete(wall, resolve("wall", SMALL["wall"]), 0)


def test_open_folder_refuses_a_manifest_whose_spec_is_no_world(wall):
    import smcbench
    m = _manifest(wall)
    m["spec"]["name"] = "custom"              # not a standard name: nothing to resolve against
    m["spec"]["params"] = {"train_steps": "lots"}
    _write_manifest(wall, m)
    with pytest.raises(VerifyError, match="spec does not describe a valid world") as exc:
        smcbench.load(wall)
    _one_line_naming(exc.value, wall / "manifest.json")


def test_content_hash_is_the_same_held_or_decoded_per_column(small_instances):
    r = LogReader(small_instances["objects"] / "train.mcap")
    assert r.content_hash(memory=0) == r.content_hash() == _manifest(small_instances["objects"])["splits"]["train"]["content_sha256"]


def test_a_log_without_chunk_indexes_is_refused_rather_than_read_unchecked(tmp_path):
    """mcap reads such a file linearly, decompressing chunks whose sizes nobody checked."""
    from smcbench.logs.wire import columns_of, columns_to_json, encode, schema
    cols = columns_of({"v": np.zeros(3)})
    buf = io.BytesIO()
    w = Writer(buf, use_chunking=False, enable_crcs=True, enable_data_crcs=True)
    w.start(profile=PROFILE, library="test")
    sid = w.register_schema("smcbench.t.T", "protobuf", schema("smcbench.t", "T", cols))
    cid = w.register_channel("/obs", "protobuf", sid, metadata={"columns": columns_to_json(cols)})
    w.add_message(cid, log_time=0, publish_time=0, data=encode(0, [np.zeros(3)]))
    w.add_metadata("smcbench", {"spec": "{}"})
    w.finish()
    path = tmp_path / "unchunked.mcap"
    path.write_bytes(buf.getvalue())
    with pytest.raises(LogError, match="MCAP summary has no chunk index") as exc:
        LogReader(path).table("/obs")
    _one_line_naming(exc.value, path)
