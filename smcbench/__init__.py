"""smcbench: a benchmark for discovering sensorimotor contingencies.

A naive agent babbles with its motors; from its own motor commands and sensory readings alone,
a method must find the hidden structure of its world (Laflaquiere et al., "Grounding
Perception: A Developmental Approach to Sensorimotor Contingencies").

The names below are imported when first used (PEP 562), so that importing one submodule (a
method's sandboxed process imports :mod:`smcbench.observations` and the toolkit it uses) does
not import the worlds, the metrics and their libraries (scikit-learn, scipy.optimize/stats).
"""
from __future__ import annotations

import importlib
from typing import Any

#: public name -> the submodule that defines it
_LAZY = {"Dataset": "dataset", "load": "dataset", "resolve": "spec", "Observations": "observations",
         "Queries": "observations", "Truth": "observations", "__version__": "versions",
         "import_log": "ros"}

__all__ = ["Dataset", "Observations", "Queries", "Truth", "import_log", "load", "resolve",
           "__version__"]


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'smcbench' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
