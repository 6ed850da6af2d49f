"""The versions of smcbench and of the libraries a dataset or a score depends on."""
from __future__ import annotations

from importlib import metadata as importlib_metadata

#: smcbench's own version (the package, the logs' library string and every record read it here)
__version__ = "0.1.0"


def package_versions(packages: tuple[str, ...], absent: str | None = None) -> dict[str, str]:
    """smcbench's version and those of ``packages`` (missing ones as ``absent``, or left out)."""
    out = {"smcbench": __version__}
    for pkg in packages:
        try:
            out[pkg] = importlib_metadata.version(pkg)
        except importlib_metadata.PackageNotFoundError:
            if absent is not None:
                out[pkg] = absent
    return out
