"""Figures of the paper and of the challenge datasets, as PNG files (optional ``plot`` extra).

Every function draws one PNG with a fixed size, ``dpi=150`` and matplotlib's default style,
writes it atomically and returns its :class:`~pathlib.Path`; the bytes are stable for the same
inputs (:mod:`.figures`).  The numbers the figures show are computed by :mod:`smcbench.analysis`.

* :mod:`.paper` — :func:`transition_matrix`, :func:`wall_manifold`, :func:`objects_scene`,
  :func:`retina_slices`, :func:`difficulty_sweep`; :func:`plot_all` draws them all with the
  Spectral baseline.
* :mod:`.challenges` — why the baselines fail on each challenge dataset:
  :func:`wall_lowdata_challenge`, :func:`wall_unknown_k_challenge`,
  :func:`objects_local_challenge`, :func:`objects_noisy_challenge`,
  :func:`retina_naive_challenge`; :func:`plot_challenges` draws them all (``challenge-*.png``).
* :mod:`.solves` — :func:`what_solves`: the share of each challenge's gap between the best
  paper baseline and the ceiling that each method closes (``what-solves.png``).

matplotlib is imported only when a figure is drawn: importing this package does not need it.
"""
from ..analysis import SWEEP_PREFIX, sweep_table
from .challenges import (CHALLENGE_FIGURES, objects_local_challenge, objects_noisy_challenge,
                         plot_challenges, retina_naive_challenge, wall_lowdata_challenge,
                         wall_unknown_k_challenge)
from .figures import DPI, MISSING
from .solves import what_solves
from .paper import (difficulty_sweep, objects_scene, plot_all, retina_slices, transition_matrix,
                    wall_manifold)

__all__ = ["transition_matrix", "wall_manifold", "objects_scene", "retina_slices",
           "difficulty_sweep", "sweep_table", "plot_all", "wall_lowdata_challenge",
           "wall_unknown_k_challenge", "objects_local_challenge", "objects_noisy_challenge",
           "retina_naive_challenge", "plot_challenges", "CHALLENGE_FIGURES", "DPI", "MISSING",
           "SWEEP_PREFIX", "what_solves"]
