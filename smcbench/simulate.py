"""Simulate dataset instances: a spec and a seed give every table of both splits, in blocks.

Nothing here touches a file: :func:`stream` hands each block to a sink (the storage writer, or
memory for :func:`simulate`), so a split of 1e7 steps never sits in memory whole.

Seeding: ``SeedSequence(seed)`` spawns three streams, for the world's shared setup, the train
split and the test split (whose child stream draws the queries).  A private evaluation seed
replaces only the test stream, so a private test split shares the world (objects, backgrounds)
with the public train split.
"""
from __future__ import annotations

import hashlib
import logging
from typing import Callable, Iterator

import numpy as np

from .spec import DatasetSpec
from .worlds import OBS_COLUMNS
from .worlds.base import Rollout, concat_columns

logger = logging.getLogger(__name__)

#: receives each block: ``sink(split, topic, columns)``
Sink = Callable[[str, str, dict[str, np.ndarray]], None]

SPLITS = ("train", "test")
#: topic -> protobuf message name (suffix); ``/obs`` and ``/queries*`` are what methods may see
TOPICS = {
    "/obs": "Observations",
    "/truth": "Truth",
    "/truth/episodes": "EpisodeTruth",
    "/truth/static": "StaticTruth",
    "/truth/setup": "SetupTruth",
    "/queries": "Queries",
    "/queries/alphabet": "QueryAlphabet",
    "/truth/answers": "Answers",
}
QUERY_COLUMNS = ("step", "target")


def _streams(seed: int, test_seed: int | None) -> tuple[np.random.SeedSequence, ...]:
    world_ss, train_ss, test_ss = np.random.SeedSequence(seed).spawn(3)
    if test_seed is not None:
        test_ss = np.random.SeedSequence([test_seed, 0x5EC12E7])  # private stream
    test_roll_ss, query_ss = test_ss.spawn(2)
    return world_ss, train_ss, test_roll_ss, query_ss


def _split_blocks(world, setup, split: str, rng: np.random.Generator,
                  kept: list[Rollout] | None) -> Iterator[dict[str, dict[str, np.ndarray]]]:
    """Topic -> columns per block of one split; keeps in ``kept`` what the queries will read."""
    needs = None if world.query_needs is None else world.query_needs.get(split, ())
    for roll in world.rollout_batches(setup, split, rng):
        tables = {"/obs": {c: roll.obs[c] for c in OBS_COLUMNS}, "/truth": roll.truth}
        if roll.episode_truth:
            tables["/truth/episodes"] = roll.episode_truth
        yield tables
        if kept is None:
            continue
        if needs is None:
            kept.append(roll)
        else:
            part = {"obs": {}, "truth": {}, "episode_truth": {}}
            for item in needs:
                where, col = item.split(".", 1)
                part[where][col] = getattr(roll, where)[col]
            kept.append(Rollout(obs=part["obs"], truth=part["truth"], episode_truth=part["episode_truth"]))


def _query_tables(qs) -> dict[str, dict[str, np.ndarray]]:
    out = {"/queries": {c: qs.inputs[c] for c in QUERY_COLUMNS}}
    alphabet = {k: v for k, v in qs.inputs.items() if k not in QUERY_COLUMNS}
    if alphabet:
        out["/queries/alphabet"] = alphabet
    out["/truth/answers"] = qs.answers
    return out


def stream(spec: DatasetSpec, seed: int, sink: Sink, test_seed: int | None = None) -> None:
    """Run the world for both splits, passing each block to ``sink(split, topic, columns)``.

    The test split's child streams draw the test rollout and the queries (with the probe
    episodes they are asked on, written after the test episodes).  A split is simulated
    block by block (:meth:`World.rollout_batches`) and only the columns its queries read are
    kept, so a long split never sits in memory whole.
    """
    world = spec.make_world(seed)
    world_ss, train_ss, test_roll_ss, query_ss = _streams(seed, test_seed)
    setup = world.setup(np.random.default_rng(world_ss))
    static = world.static_truth()
    hidden_setup = world.setup_truth(setup)
    kept: dict[str, list[Rollout]] = {}
    for split, ss in (("train", train_ss), ("test", test_roll_ss)):
        logger.info("simulating %s split", split)
        needs = world.query_needs
        kept[split] = [] if needs is None or split in needs else None
        for tables in _split_blocks(world, setup, split, np.random.default_rng(ss), kept[split]):
            for topic, cols in tables.items():
                sink(split, topic, cols)
        if static:
            sink(split, "/truth/static", static)
        if hidden_setup:
            sink(split, "/truth/setup", hidden_setup)
    logger.info("drawing prediction queries")
    train = Rollout.concat(kept["train"]) if kept["train"] else None
    test = Rollout.concat(kept["test"])
    del kept
    qs = world.queries(setup, train, test, np.random.default_rng(query_ss))
    if qs.probe is not None:            # the probe episodes close the test split
        probe = {"/obs": {c: qs.probe.obs[c] for c in OBS_COLUMNS}, "/truth": qs.probe.truth}
        if qs.probe.episode_truth:
            probe["/truth/episodes"] = qs.probe.episode_truth
        for topic, cols in probe.items():
            sink("test", topic, cols)
    for topic, cols in _query_tables(qs).items():
        sink("test", topic, cols)


def simulate(spec: DatasetSpec, seed: int,
             test_seed: int | None = None) -> dict[str, dict[str, dict[str, np.ndarray]]]:
    """Run the world for both splits; return split -> topic -> columns (all in memory)."""
    parts: dict[str, dict[str, list[dict[str, np.ndarray]]]] = {s: {} for s in SPLITS}
    stream(spec, seed, lambda split, topic, cols: parts[split].setdefault(topic, []).append(cols),
           test_seed=test_seed)
    return {split: {t: concat_columns(blocks) for t, blocks in topics.items()}
            for split, topics in parts.items()}


def content_sha256(split_hashes: dict[str, str]) -> str:
    """The instance's content hash: the hash of its splits' decoded-content hashes (by split name)."""
    h = hashlib.sha256()
    for split in sorted(split_hashes):
        h.update(f"{split}:{split_hashes[split]}\n".encode())
    return h.hexdigest()
