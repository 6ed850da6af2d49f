"""The paper's three simulated worlds, by name."""
from .base import OBS_COLUMNS, QuerySet, Rollout, World
from .objects import Objects
from .retina import Retina
from .wall import Wall

WORLDS: dict[str, type[World]] = {w.name: w for w in (Wall, Objects, Retina)}

__all__ = ["OBS_COLUMNS", "QuerySet", "Rollout", "World", "WORLDS", "Wall", "Objects", "Retina"]
