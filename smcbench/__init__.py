"""smcbench: a benchmark for discovering sensorimotor contingencies.

A naive agent babbles with its motors; from its own motor commands and sensory readings alone,
a method must find the hidden structure of its world (Laflaquiere et al., "Grounding
Perception: A Developmental Approach to Sensorimotor Contingencies").
"""
__version__ = "0.1.0"

from .dataset import Dataset, load  # noqa: E402
from .spec import resolve  # noqa: E402
from .observations import Observations, Queries, Truth  # noqa: E402

__all__ = ["Dataset", "Observations", "Queries", "Truth", "load", "resolve", "__version__"]
