"""smcbench: a benchmark for discovering sensorimotor contingencies.

A naive agent babbles with its motors; from its own motor commands and sensory readings alone,
a method must find the hidden structure of its world (Laflaquiere et al., "Grounding
Perception: A Developmental Approach to Sensorimotor Contingencies").
"""
from .dataset import Dataset, load
from .spec import resolve
from .observations import Observations, Queries, Truth
from .versions import __version__

__all__ = ["Dataset", "Observations", "Queries", "Truth", "load", "resolve", "__version__"]
