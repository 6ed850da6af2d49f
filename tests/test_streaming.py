"""Streaming: logs written and read batch by batch, worlds simulated block by block.

A long split must never sit in memory whole, and streaming must not change a single byte of
the decoded content: the same spec and seed give the same content hash in memory and on disk.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from smcbench.generate import generate
from smcbench.simulate import simulate
from smcbench.storage import verify
from smcbench.logs import LogReader, table_hash, write_log
from smcbench.logs.writer import BATCH_ROWS, LogWriter
from smcbench.spec import resolve
from smcbench.worlds.base import Rollout
from smcbench.worlds.wall import Wall

NAMES = {"/obs": "smcbench.test.Obs", "/truth": "smcbench.test.Truth"}


def _tables(n: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return {"/obs": {"t": np.arange(n, dtype=np.int64), "sensor": rng.random((n, 3))},
            "/truth": {"label": rng.integers(0, 5, n).astype(np.int64),
                       "on": rng.random(n) < 0.5}}


def test_appending_in_uneven_blocks_equals_writing_at_once(tmp_path):
    n = 3 * BATCH_ROWS + 123
    tables = _tables(n)
    write_log(tmp_path / "whole.mcap", tables, {"spec": "{}"}, NAMES)
    with LogWriter(tmp_path / "parts.mcap", NAMES) as log:
        cuts = [0, 1, 777, BATCH_ROWS + 5, 2 * BATCH_ROWS, n]
        for a, b in zip(cuts[:-1], cuts[1:]):
            for topic, cols in tables.items():
                log.append(topic, {c: v[a:b] for c, v in cols.items()})
        assert log.rows == {"/obs": n, "/truth": n}
        log.close({"spec": "{}"})
    for name in ("whole.mcap", "parts.mcap"):
        r = LogReader(tmp_path / name)
        assert r.rows("/obs") == n and r.rows("/truth") == n
        assert r.content_hash() == table_hash(tables)
        back = {t: r.table(t) for t in r.topics}
        assert table_hash(back) == table_hash(tables)
        offsets = [off for off, _ in r.batches("/obs")]
        assert offsets == list(range(0, n, BATCH_ROWS))          # full batches, then the rest


def test_appended_columns_must_not_change(tmp_path):
    with LogWriter(tmp_path / "x.mcap", NAMES) as log:
        log.append("/obs", {"t": np.arange(3)})
        with pytest.raises(ValueError, match="/obs"):
            log.append("/obs", {"t": np.arange(3.0)})
    assert not list(tmp_path.iterdir())                           # nothing left behind


def test_unfinished_writer_leaves_nothing(tmp_path):
    (tmp_path / "x.mcap").write_bytes(b"keep me")
    with pytest.raises(RuntimeError):
        with LogWriter(tmp_path / "x.mcap", NAMES) as log:
            log.append("/obs", {"t": np.arange(10)})
            raise RuntimeError("interrupted")
    assert (tmp_path / "x.mcap").read_bytes() == b"keep me"
    assert [p.name for p in tmp_path.iterdir()] == ["x.mcap"]


def test_empty_table_round_trips(tmp_path):
    tables = {"/obs": {"t": np.zeros(0, np.int64), "sensor": np.zeros((0, 2))}}
    write_log(tmp_path / "e.mcap", tables, {}, NAMES)
    r = LogReader(tmp_path / "e.mcap")
    assert r.rows("/obs") == 0
    assert r.table("/obs")["sensor"].shape == (0, 2)
    assert r.content_hash() == table_hash(tables)


def test_wall_blocks_concatenate_to_the_split(monkeypatch):
    world = Wall(train_steps=12_000, test_steps=2_000, episode_steps=2_000)
    whole = world.rollout({}, "train", np.random.default_rng(np.random.SeedSequence(5)))
    assert whole.n_steps == 12_000                      # one block: the split's own generator
    monkeypatch.setattr(Wall, "BLOCK_STEPS", 4_000)      # two episodes per block, three blocks
    blocks = list(world.rollout_batches({}, "train", np.random.default_rng(np.random.SeedSequence(5))))
    assert [b.n_steps for b in blocks] == [4_000, 4_000, 4_000]
    assert [int(b.obs["episode"][0]) for b in blocks] == [0, 2, 4]
    again = list(world.rollout_batches({}, "train", np.random.default_rng(np.random.SeedSequence(5))))
    for a, b in zip(blocks, again):                       # deterministic, block by block
        np.testing.assert_array_equal(a.obs["sensor"], b.obs["sensor"])
    joined = Rollout.concat(blocks)
    assert joined.n_steps == 12_000
    np.testing.assert_array_equal(joined.obs["episode"], np.repeat(np.arange(6), 2_000))
    assert not np.array_equal(blocks[1].obs["sensor"], blocks[2].obs["sensor"])  # own streams


def test_streamed_generation_matches_memory_and_verifies(tmp_path, monkeypatch):
    monkeypatch.setattr(Wall, "BLOCK_STEPS", 3_000)
    spec = resolve("wall", {"train_steps": 15_000, "test_steps": 6_000, "episode_steps": 1_500,
                            "n_queries": 500})
    folder = generate(spec, 3, out=tmp_path / "w")
    manifest = verify(folder)
    tables = simulate(spec, 3)
    for split in ("train", "test"):
        assert manifest["splits"][split]["content_sha256"] == table_hash(tables[split])
    assert manifest["splits"]["train"] == {"steps": 15_000, "episodes": 10,
                                           "content_sha256": table_hash(tables["train"])}
    assert manifest["splits"]["test"]["queries"] == 500
    again = generate(spec, 3, out=tmp_path / "w2")
    assert json.loads((again / "manifest.json").read_text())["files"] == manifest["files"]
