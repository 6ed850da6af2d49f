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
    of it, so that its relative imports (``from ._pipeline import ...``) work.  Only ever
    called in the method's own (confined) process."""
    path = path.resolve()
    if not path.is_file():
        raise MethodError(f"method {name!r}: no such file {path}")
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


def target_of(name: str) -> str:
    """``module:Class`` or ``/abs/file.py:Class`` for a method name (an entry point is looked up
    in the installed metadata, without importing anything)."""
    target = name
    if ":" not in name:
        eps = entry_points()
        if name not in eps:
            known = ", ".join(sorted(eps)) or "none installed"
            raise MethodError(f"method {name!r}: not module:Class, file.py:Class, or an installed "
                              f"entry point ({known})")
        target = eps[name]
    where, _, cls_name = target.rpartition(":")
    if not where or not cls_name.isidentifier():
        raise MethodError(f"method {name!r}: expected module:Class or path/to/file.py:Class")
    if where.endswith(".py"):
        return f"{Path(where).resolve()}:{cls_name}"
    return target


def resolve_class(name: str, display: str | None = None) -> type:
    """Import the class a method name points to; :class:`MethodError` if it cannot.

    This executes the method's code: only the method's own confined process calls it; the
    evaluator uses :func:`locate`, which reads files without running them.
    """
    display = display or name
    where, _, cls_name = target_of(name).rpartition(":")
    try:
        if where.endswith(".py"):
            module = _import_file(Path(where), display)
        else:
            module = importlib.import_module(where)
    except MethodError:
        raise
    except Exception as exc:
        raise MethodError(f"method {display!r}: import failed ({type(exc).__name__}: "
                          f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    cls = getattr(module, cls_name, None)
    if not inspect.isclass(cls):
        raise MethodError(f"method {display!r}: {cls_name!r} is not a class in {where}")
    for required in ("fit", "predict"):
        if not callable(getattr(cls, required, None)):
            raise MethodError(f"method {display!r}: class lacks the required method {required}()")
    return cls


@dataclass(frozen=True)
class MethodSource:
    """A method's code as files, found without importing it: what is hashed and recorded."""

    name: str
    target: str
    path: Path
    files: tuple[Path, ...]

    @property
    def code_sha256(self) -> str:
        return code_hash_of_files(self.files)

    @property
    def location(self) -> str:
        return code_location(self.path)


def _find_spec(fullname: str, path):
    """What ``import`` would find for ``fullname`` (the meta-path finders, editable installs
    included), without executing the module or its packages."""
    loaded = sys.modules.get(fullname)
    if loaded is not None and getattr(loaded, "__spec__", None) is not None:
        return loaded.__spec__
    for finder in sys.meta_path:
        find = getattr(finder, "find_spec", None)
        if find is None:
            continue
        try:
            spec = find(fullname, path, None)
        except (ImportError, ValueError, TypeError):
            continue
        if spec is not None:
            return spec
    return None


def _module_file(module: str, display: str) -> Path:
    """The file of ``a.b.c`` on this interpreter's path, found without executing any package."""
    search = None
    spec = None
    parts = module.split(".")
    for i in range(len(parts)):
        spec = _find_spec(".".join(parts[:i + 1]), search)
        if spec is None:
            raise MethodError(f"method {display!r}: no module named {'.'.join(parts[:i + 1])!r} "
                              f"on the import path")
        search = spec.submodule_search_locations
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        raise MethodError(f"method {display!r}: module {module!r} is not a Python source file")
    return Path(spec.origin).resolve()


#: largest method source file read (hashed, parsed) by the evaluator
MAX_SOURCE_BYTES = 16 << 20


def _defines(path: Path, cls_name: str) -> bool:
    """Whether a file binds ``cls_name`` at its top level (read with ``ast``, not run)."""
    import ast
    try:
        tree = ast.parse(path.read_bytes(), filename=str(path))
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        return False
    for node in tree.body:
        if isinstance(node, ast.ClassDef) and node.name == cls_name:
            return True
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            if any((a.asname or a.name.split(".")[0]) == cls_name for a in node.names):
                return True
        if isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == cls_name for t in targets):
                return True
    return False


def locate(name: str) -> MethodSource:
    """Find a method's files without importing them; :class:`MethodError` if it cannot.

    Reference rows (``@truth`` ...) are the evaluator's own and have no files here.
    """
    target = target_of(name)
    where, _, cls_name = target.rpartition(":")
    if where.endswith(".py"):
        path = Path(where)
        if not path.is_file():
            raise MethodError(f"method {name!r}: no such file {path}")
    else:
        path = _module_file(where, name)
    siblings = sorted(p for p in path.parent.glob("_*.py") if p != path)
    for f in (path, *siblings):
        if f.stat().st_size > MAX_SOURCE_BYTES:
            raise MethodError(f"method {name!r}: {f} is larger than {MAX_SOURCE_BYTES >> 20} MiB")
    if not _defines(path, cls_name):
        raise MethodError(f"method {name!r}: {path.name} defines no top-level {cls_name!r}")
    return MethodSource(name, target, path, (path, *siblings))


#: smcbench modules and subpackages that do not shape a score: the front ends and renderers,
#: the progress lines, and where runs execute (local or Dask executors: the records are the
#: same, a test shows it)
PRESENTATION_MODULES = ("cli.py", "describe.py", "plot", "analysis.py", "leaderboard.py",
                        "export.py", "signing.py", "reproduce.py", "statistics.py", "site.py",
                        "progress.py", "executors.py", "cluster.py", "certification.py")


def _package_dir() -> Path:
    return Path(__file__).resolve().parent


#: subpackages that are not smcbench's scoring code: the methods (hashed as methods), the spec
#: files and keys (data), and the importer of recorded logs (``ros``: what it makes is a
#: dataset, whose content hash every record carries, so a change to it that changes the data
#: makes the records stale by content, and one that does not leaves their scores standing); a
#: plain install copies baselines/ and datasets/ into the package, an editable one does not,
#: and the scorer hash must be the same for both
NOT_SCORER_PACKAGES = ("baselines", "specs", "keys", "ros")


def scorer_files() -> list[Path]:
    """Every module of smcbench that can change a score: all but the front ends (the
    evaluator, the sandbox, the worlds, the toolkit, the logs reader included)."""
    pkg = _package_dir()
    return sorted(p for p in pkg.rglob("*.py")
                  if p.relative_to(pkg).parts[0] not in PRESENTATION_MODULES + NOT_SCORER_PACKAGES
                  and "__pycache__" not in p.parts)


def scorer_hash() -> str:
    """SHA-256 of smcbench's scoring code (part of every record's code hash)."""
    h = hashlib.sha256()
    pkg = _package_dir()
    for path in scorer_files():
        h.update(path.relative_to(pkg).as_posix().encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def code_hash_of_files(files: tuple[Path, ...]) -> str:
    """SHA-256 identifying the code behind a method's scores: the bytes of its files (its
    source file and its private sibling modules ``_*.py``, such as the baselines' shared
    pipeline) and smcbench's scoring code; a change to any of them changes the hash."""
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    h.update(scorer_hash().encode())
    return h.hexdigest()


def code_location(path: Path) -> str:
    """Where the method's code lives, as a repository-relative path when it can be.

    Installed baselines (``smcbench/baselines``) are reported as ``baselines/<file>``; other
    files relative to the working folder; anything else by file name only, so that records do
    not depend on where a machine keeps its files.
    """
    path = Path(path).resolve()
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
