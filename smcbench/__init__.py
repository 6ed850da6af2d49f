"""smcbench: a benchmark for discovering sensorimotor contingencies.

A naive agent babbles with its motors; from its own motor commands and sensory readings alone,
a method must find the hidden structure of its world (Laflaquiere et al., "Grounding
Perception: A Developmental Approach to Sensorimotor Contingencies").
"""
from .dataset import Dataset, load
from .spec import resolve
from .observations import Observations, Queries, Truth
from .versions import __version__


def import_log(log, map_file, out):
    """Import a recorded ROS log into a dataset folder (:func:`smcbench.ros.import_log`)."""
    from .ros import import_log as run
    return run(log, map_file, out)


__all__ = ["Dataset", "Observations", "Queries", "Truth", "import_log", "load", "resolve",
           "__version__"]
