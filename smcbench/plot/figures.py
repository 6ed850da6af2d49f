"""What every figure shares: the matplotlib import guard, a styled Agg figure, the atomic PNG
write, and the colours.

Figures are drawn on a pyplot-free ``Figure`` under matplotlib's default style plus
:data:`STYLE` (the user's ``matplotlibrc`` does not leak in), with a fixed size and ``dpi``;
:func:`save` writes the PNG without a timestamp or software tag under a temporary name in the
target folder and renames it, so the bytes are stable and a half-written file never appears.
matplotlib is imported only when a figure is drawn: the rest of smcbench works without it.
"""
from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Literal

import numpy as np

from ..files import atomic_file

DPI = 150
MISSING = "smcbench plot needs matplotlib: pip install 'smcbench[plot]'"

#: tab20 with its dark shades first, so that up to 10 labels get 10 different hues
TAB20_ORDER = list(range(0, 20, 2)) + list(range(1, 20, 2))
#: categorical colours of the objects figures: background, objects 1-3, then spare ones
OBJECT_COLOURS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
                  "tab:pink", "tab:olive", "tab:cyan", "tab:gray"]
STYLE = {"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 8,
         "xtick.labelsize": 8, "ytick.labelsize": 8, "figure.titlesize": 11,
         "savefig.dpi": DPI, "figure.dpi": DPI}


def require_matplotlib() -> Any:
    """The matplotlib module, or a RuntimeError saying how to install it (:data:`MISSING`)."""
    try:
        import matplotlib
        import matplotlib.style  # noqa: F401
        from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401
    except ImportError:
        raise RuntimeError(MISSING) from None
    return matplotlib


@contextmanager
def figure(figsize: tuple[float, float],
           layout: Literal["constrained", "tight"] | None = None) -> Iterator[Any]:
    """A pyplot-free Agg figure drawn under matplotlib's default style plus :data:`STYLE`."""
    mpl = require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    with mpl.style.context("default"), mpl.rc_context(STYLE):
        fig = Figure(figsize=figsize, dpi=DPI, layout=layout)
        FigureCanvasAgg(fig)
        yield fig


def save(fig: Any, path: str | Path) -> Path:
    """Write ``fig`` as PNG atomically (temporary name in the same folder, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path) as f:
        fig.savefig(f, format="png", dpi=DPI, metadata={"Software": None})
    return path


def tab20(n: int) -> list:
    """``n`` RGBA colours of tab20, dark shades first (:data:`TAB20_ORDER`), cycling past 20."""
    import matplotlib
    cmap = matplotlib.colormaps["tab20"]
    return [cmap(TAB20_ORDER[i % 20]) for i in range(n)]


def object_rgba(colour_index: np.ndarray, alpha: float) -> np.ndarray:
    """An RGBA image of :data:`OBJECT_COLOURS` indices (cycling) with opacity ``alpha``; pixels
    with a negative index are transparent."""
    import matplotlib.colors as mcolors
    palette = np.array([mcolors.to_rgba(c) for c in OBJECT_COLOURS])
    out = np.zeros(colour_index.shape + (4,))
    ok = colour_index >= 0
    out[ok] = palette[colour_index[ok] % len(palette)]
    out[ok, 3] = alpha
    return out


def object_colour(index: int) -> str:
    """The :data:`OBJECT_COLOURS` entry of a class or colour index (cycling)."""
    return OBJECT_COLOURS[index % len(OBJECT_COLOURS)]


def class_names(n: int) -> list[str]:
    """Names of the objects world's classes 0..n-1: background, then object 1, 2, ..."""
    return ["background"] + [f"object {k}" for k in range(1, n)]


def method_name(method: Any) -> str:
    """A fitted method's name in titles: its class name."""
    return type(method).__name__
