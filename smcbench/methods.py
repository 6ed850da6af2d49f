"""Find a submitted method from its name and check that it follows the protocol.

A method is named as ``package.module:Class``, ``path/to/file.py:Class``, or an entry point
name in the group ``smcbench.methods``.  Hyper-parameters come as ``key=value`` strings whose
values are parsed as JSON where they can be (``k=15``, ``inflation=1.4``, ``solver="eigsh"``).
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import json
import sys
from dataclasses import dataclass, field
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any, Mapping

ENTRY_POINT_GROUP = "smcbench.methods"


class MethodError(ValueError):
    """A method that cannot be found, built, or that broke the protocol; names the method."""


@dataclass(frozen=True)
class MethodSpec:
    """What to run: the method's name as given, and its hyper-parameters."""

    name: str
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """Short display name: the class name, or the entry point name."""
        return self.name.rsplit(":", 1)[-1] if ":" in self.name else self.name


def parse_params(items: list[str] | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise MethodError(f"--param {item!r}: expected key=value")
        try:
            out[key.strip()] = json.loads(value)
        except ValueError:
            out[key.strip()] = value
    return out


def entry_points() -> dict[str, str]:
    """Installed methods: entry point name -> ``module:Class``."""
    eps = importlib_metadata.entry_points()
    group = eps.select(group=ENTRY_POINT_GROUP) if hasattr(eps, "select") else eps.get(ENTRY_POINT_GROUP, [])
    return {ep.name: ep.value for ep in group}


def _import_file(path: Path, name: str):
    """Import a method's file; inside a package folder (with ``__init__.py``) as a submodule
    of it, so that its relative imports (``from ._pipeline import ...``) work."""
    path = path.resolve()
    if not path.is_file():
        raise MethodError(f"method {name!r}: no such file {path.name}")
    tag = f"smcbench_user_{hashlib.sha256(str(path.parent).encode()).hexdigest()[:12]}"
    init = path.parent / "__init__.py"
    if init.is_file():
        if tag not in sys.modules:
            spec = importlib.util.spec_from_file_location(tag, init,
                                                          submodule_search_locations=[str(path.parent)])
            pkg = importlib.util.module_from_spec(spec)
            sys.modules[tag] = pkg
            spec.loader.exec_module(pkg)
        return importlib.import_module(f"{tag}.{path.stem}")
    mod_name = f"{tag}_{path.stem}"
    spec = importlib.util.spec_from_file_location(mod_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module
    spec.loader.exec_module(module)
    return module


def resolve_class(name: str) -> type:
    """Import the class a method name points to; :class:`MethodError` if it cannot."""
    target = name
    if ":" not in name:
        eps = entry_points()
        if name not in eps:
            known = ", ".join(sorted(eps)) or "none installed"
            raise MethodError(f"method {name!r}: not module:Class, file.py:Class, or an installed "
                              f"entry point ({known})")
        target = eps[name]
    where, _, cls_name = target.rpartition(":")
    try:
        if where.endswith(".py"):
            module = _import_file(Path(where), name)
        else:
            module = importlib.import_module(where)
    except MethodError:
        raise
    except Exception as exc:
        raise MethodError(f"method {name!r}: import failed ({type(exc).__name__}: "
                          f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    cls = getattr(module, cls_name, None)
    if not inspect.isclass(cls):
        raise MethodError(f"method {name!r}: {cls_name!r} is not a class in {where}")
    for required in ("fit", "predict"):
        if not callable(getattr(cls, required, None)):
            raise MethodError(f"method {name!r}: class lacks the required method {required}()")
    return cls


#: smcbench modules whose code shapes a method's scores: the toolkit and the scorer
SCORER_MODULES = ("graph.py", "partition.py", "scoring.py", "metrics.py", "predictor.py",
                  "tasks.py")


def _package_dir() -> Path:
    return Path(__file__).resolve().parent


def scorer_hash() -> str:
    """SHA-256 of smcbench's toolkit and scoring code (part of every record's code hash)."""
    h = hashlib.sha256()
    for name in SCORER_MODULES:
        h.update(name.encode() + b"\0" + (_package_dir() / name).read_bytes())
    return h.hexdigest()


def code_hash(cls: type) -> str:
    """SHA-256 identifying the code behind a method's scores.

    It covers the method's source file, its private sibling modules (``_*.py`` beside it, such
    as the baselines' shared pipeline), and smcbench's toolkit and scorer: a change to any of
    them changes the hash, so results are recomputed rather than reused.
    """
    h = hashlib.sha256()
    try:
        path = Path(inspect.getsourcefile(cls)).resolve()
        files = [path] + sorted(p for p in path.parent.glob("_*.py") if p.name != "__init__.py")
        for f in files:
            h.update(f.name.encode() + b"\0" + f.read_bytes())
    except (OSError, TypeError):
        h.update(repr(cls).encode())
    h.update(scorer_hash().encode())
    return h.hexdigest()


def code_location(cls: type) -> str:
    """Where the method's code lives, as a repository-relative path when it can be.

    Installed baselines (``smcbench/baselines``) are reported as ``baselines/<file>``; other
    files relative to the working folder; anything else by file name only, so that records do
    not depend on where a machine keeps its files.
    """
    try:
        path = Path(inspect.getsourcefile(cls)).resolve()
    except (OSError, TypeError):
        return ""
    pkg = _package_dir()
    for base, prefix in ((pkg / "baselines", "baselines"), (pkg.parent / "baselines", "baselines"),
                         (pkg, "smcbench")):
        try:
            return f"{prefix}/{path.relative_to(base.resolve()).as_posix()}"
        except ValueError:
            continue
    try:
        return path.relative_to(Path.cwd()).as_posix()
    except ValueError:
        return path.name


def build(cls: type, seed: int, n_contingencies: int | None, params: Mapping[str, Any], name: str):
    """Construct the method with the protocol's keyword arguments."""
    try:
        return cls(seed=seed, n_contingencies=n_contingencies, **dict(params))
    except TypeError as exc:
        raise MethodError(f"method {name!r}: constructor rejected its arguments ({exc})") from None
