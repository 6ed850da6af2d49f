"""The worlds, by name: the paper's three simulated ones, ``recorded`` (a robot's imported log),
and any registered by another package.

A world is one module (a frozen dataclass subclassing :class:`~smcbench.worlds.base.World`) plus
one spec file.  Another package registers its worlds through the entry point group
``smcbench.worlds`` (``name = "package.module:Class"``); they are loaded the first time
:data:`WORLDS` is read.  A registered world cannot replace one of the paper's.
"""
from __future__ import annotations

from importlib import import_module
from importlib import metadata as importlib_metadata
from typing import Iterator, Mapping

from .base import OBS_COLUMNS, QuerySet, Rollout, ScoredSteps, World
from .objects import Objects
from .recorded import Recorded
from .retina import Retina
from .wall import Wall

ENTRY_POINT_GROUP = "smcbench.worlds"
BUILT_IN: dict[str, type[World]] = {w.name: w for w in (Wall, Objects, Retina, Recorded)}


class WorldError(ValueError):
    """A registered world that cannot be loaded; the message names the entry point."""


class _Registry(Mapping[str, type[World]]):
    """The worlds by name: the built-in ones, then the entry points' (their names read once;
    a registered world's module is imported the first time that world is asked for, so a
    broken plugin fails only where it is used, with a :class:`WorldError` naming it)."""

    def __init__(self) -> None:
        self._entries: dict | None = None
        self._loaded: dict[str, type[World]] = {}

    def _names(self) -> dict:
        if self._entries is None:
            self._entries = {ep.name: ep for ep in sorted(_entry_points(), key=lambda e: e.name)
                             if ep.name not in BUILT_IN}      # the paper's are not replaceable
        return self._entries

    def refresh(self) -> None:
        """Read the entry points again (after installing a package that registers worlds)."""
        self._entries, self._loaded = None, {}

    def __getitem__(self, name: str) -> type[World]:
        if name in BUILT_IN:
            return BUILT_IN[name]
        if name not in self._loaded:
            self._loaded[name] = _load_entry(self._names()[name])
        return self._loaded[name]

    def __iter__(self) -> Iterator[str]:
        return iter([*BUILT_IN, *self._names()])

    def __len__(self) -> int:
        return len(BUILT_IN) + len(self._names())

    def __contains__(self, name: object) -> bool:
        return name in BUILT_IN or name in self._names()


def _entry_points():
    eps = importlib_metadata.entry_points()
    return list(eps.select(group=ENTRY_POINT_GROUP))


def _load_entry(ep) -> type[World]:
    module, _, attr = ep.value.partition(":")
    try:
        cls = getattr(import_module(module), attr)
    except Exception as exc:
        raise WorldError(f"world entry point {ep.name!r} ({ep.value}): cannot load it "
                         f"({type(exc).__name__}: {exc})") from None
    if not (isinstance(cls, type) and issubclass(cls, World)):
        raise WorldError(f"world entry point {ep.name!r} ({ep.value}): not a World subclass")
    if cls.name != ep.name:
        raise WorldError(f"world entry point {ep.name!r} ({ep.value}): the class is named "
                         f"{cls.name!r}; the entry point must use the world's name")
    return cls


#: every world by name (built-in first, then the ``smcbench.worlds`` entry points)
WORLDS: Mapping[str, type[World]] = _Registry()

__all__ = ["OBS_COLUMNS", "QuerySet", "Rollout", "ScoredSteps", "World", "WORLDS", "WorldError",
           "ENTRY_POINT_GROUP", "Wall", "Objects", "Retina", "Recorded"]
