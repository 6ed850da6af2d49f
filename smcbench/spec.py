"""Dataset specs: the standard datasets' files in ``datasets/`` and overrides of their parameters.

A spec names a world, its parameters (overrides of the world's defaults), a version, the seeds
of the standard instances, evaluation settings and, once known, the expected content hash of
each standard instance.  ``resolve`` turns a spec plus overrides into a :class:`DatasetSpec`.
"""
from __future__ import annotations

import copy
import hashlib
import json
import os
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .files import read_json_object
from .worlds import WORLDS, World

#: mixed into the seed that draws per-seed parameters (independent of the simulation's streams)
PER_SEED_TAG = 0x9E75EED

EVALUATION_DEFAULTS = {"alpha": "heldout", "time_limit_s": 1800, "memory_limit_mb": 8192,
                       "threads": 1, "seeds": list(range(10))}


#: the roles a dataset can have (see :attr:`DatasetSpec.role`)
ROLES = ("standard", "challenge", "paper")


class SpecError(ValueError):
    """An unknown dataset, a malformed spec file, or a bad override; names what is wrong."""


@dataclass(frozen=True)
class DatasetSpec:
    """A resolved dataset: name, version, world, the full parameter set and evaluation settings."""

    name: str
    version: str
    world: str
    params: dict[str, Any]
    description: str = ""
    evaluation: dict[str, Any] = field(default_factory=lambda: dict(EVALUATION_DEFAULTS))
    overrides: dict[str, Any] = field(default_factory=dict)
    content_sha256: dict[str, str] = field(default_factory=dict)
    #: parameters that vary with the instance's seed: name -> choices (see :meth:`params_for`)
    per_seed: dict[str, list[Any]] = field(default_factory=dict)
    #: what the dataset is for (:data:`ROLES`): a standard dataset must be certified against the
    #: shortcut suite; a challenge is meant to defeat some methods; a paper dataset keeps the
    #: paper's exact settings (uncertified, for reproducing its figures)
    role: str = "standard"

    def params_for(self, seed: int | None) -> dict[str, Any]:
        """The parameters of instance ``seed``: ``params`` with each per-seed one drawn.

        A per-seed parameter takes one of its choices, drawn from ``SeedSequence([seed,
        PER_SEED_TAG])``, so every seed, public or private, has its own value (for example a
        number of walls that a method cannot know in advance) and the same seed always the same.
        """
        if not self.per_seed or seed is None:
            return dict(self.params)
        out = dict(self.params)
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), PER_SEED_TAG]))
        for key in sorted(self.per_seed):
            choices = self.per_seed[key]
            out[key] = choices[int(rng.integers(0, len(choices)))]
        return out

    def make_world(self, seed: int | None = None) -> World:
        """The world of instance ``seed`` (``None``: the spec's base parameters)."""
        return WORLDS[self.world].from_params(self.params_for(seed))

    def to_json(self) -> dict[str, Any]:
        """The spec as recorded in logs and manifests (expected hashes excluded)."""
        out = {"name": self.name, "version": self.version, "world": self.world,
               "params": self.params, "evaluation": self.evaluation,
               "overrides": self.overrides, "description": self.description,
               "role": self.role}
        if self.per_seed:
            out["per_seed"] = self.per_seed
        return out

    @classmethod
    def from_json(cls, raw: Any, content_sha256: Mapping[str, str] | None = None) -> "DatasetSpec":
        """The spec whose :meth:`to_json` is ``raw`` (as a manifest, a log or a task carries it);
        ``content_sha256``: the expected hashes, which :meth:`to_json` leaves out.

        Each field is checked for its type, the world must be known and no field may be one this
        version does not know (it would silently simulate something else); anything else is a
        one-line :class:`SpecError` naming the field as ``spec.FIELD``, since manifests, logs
        and tasks all hold the spec in a field ``spec``.
        """
        if not isinstance(raw, Mapping):
            raise SpecError("field 'spec' must be an object")
        unknown = sorted(str(k) for k in set(raw) - _JSON_FIELDS)
        if unknown:
            raise SpecError(f"field 'spec' has field(s) {', '.join(unknown)[:120]} this smcbench "
                            f"does not know (upgrade it?)")
        for key in ("name", "version", "world"):
            if not isinstance(raw.get(key), str):
                raise SpecError(f"field 'spec' lacks a string {key!r}")
        if "params" not in raw:
            raise SpecError("field 'spec' lacks field 'params'")
        for key in ("params", "evaluation", "overrides", "per_seed"):
            if not isinstance(raw.get(key, {}), dict):
                raise SpecError(f"field 'spec.{key}' must be an object")
        if not isinstance(raw.get("description", ""), str):
            raise SpecError("field 'spec.description' must be a string")
        if raw.get("role", "standard") not in ROLES:
            raise SpecError(f"field 'spec.role' must be one of {', '.join(ROLES)}")
        if raw["world"] not in WORLDS:
            raise SpecError(f"unknown world {raw['world']!r:.40} (known: {', '.join(sorted(WORLDS))})")
        return cls(**copy.deepcopy(dict(raw)), content_sha256=dict(content_sha256 or {}))

    @property
    def instance_name(self) -> str:
        """Folder-safe name of the variant: the name, plus a hash of any overrides."""
        if not self.overrides:
            return f"{self.name}-v{self.version}"
        digest = hashlib.sha256(json.dumps(self.overrides, sort_keys=True).encode()).hexdigest()
        return f"{self.name}-v{self.version}-{digest[:10]}"


#: the fields of :meth:`DatasetSpec.to_json` (the expected hashes are not part of it)
_JSON_FIELDS = frozenset(f.name for f in fields(DatasetSpec)) - {"content_sha256"}


def spec_dir() -> Path:
    """Folder of the standard spec files (``datasets/`` of the repository, installed with us)."""
    return Path(str(resources.files("smcbench.specs")))


#: more folders of spec files, searched after the standard ones (``os.pathsep``-separated), for
#: datasets of one's own (for example of a world registered by another package)
SPEC_PATH_ENV = "SMCBENCH_SPEC_PATH"


def standard_names() -> list[str]:
    """The standard datasets: the spec files shipped with smcbench."""
    return sorted(p.stem for p in spec_dir().glob("*.json"))


def dataset_names() -> list[str]:
    """Every dataset a name resolves to: the standard ones and those on :data:`SPEC_PATH_ENV`."""
    return sorted({p.stem for f in spec_folders() for p in f.glob("*.json")})


def spec_folders() -> list[Path]:
    """Where a dataset name is looked up: the standard specs, then :data:`SPEC_PATH_ENV`'s."""
    extra = [Path(p) for p in os.environ.get(SPEC_PATH_ENV, "").split(os.pathsep) if p.strip()]
    return [spec_dir(), *extra]


def read_spec_file(path: Path) -> dict[str, Any]:
    """A spec file's mapping, checked for the fields :func:`resolve` reads first."""
    raw = read_json_object(path, "spec", SpecError)
    for key in ("name", "version", "world", "params"):
        if key not in raw:
            raise SpecError(f"{path}: spec lacks field {key!r}")
    if raw["world"] not in WORLDS:
        raise SpecError(f"{path}: unknown world {raw['world']!r} (known: {', '.join(sorted(WORLDS))})")
    if not isinstance(raw["params"], dict):
        raise SpecError(f"{path}: field 'params' must be an object")
    if raw.get("role", "standard") not in ROLES:
        raise SpecError(f"{path}: field 'role' must be one of {', '.join(ROLES)}, "
                        f"got {raw.get('role')!r:.40}")
    return raw


def parse_overrides(items: list[str] | None) -> dict[str, str]:
    """``["key=value", ...]`` from the command line into a mapping (values still strings)."""
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise SpecError(f"--set {item!r}: expected key=value")
        out[key.strip()] = value.strip()
    return out


def resolve(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> DatasetSpec:
    """Load a standard spec by name (or a spec file by path) and apply parameter overrides.

    Every parameter of the world is filled in, so a spec records exactly what was simulated.
    Unknown keys and values of the wrong type raise :class:`SpecError` naming the key.
    """
    path = Path(name_or_path)
    if path.suffix == ".json" and path.exists():
        raw = read_spec_file(path)
    else:
        found = [f / f"{name_or_path}.json" for f in spec_folders()
                 if "/" not in str(name_or_path) and (f / f"{name_or_path}.json").is_file()]
        if not found:
            raise SpecError(f"unknown dataset {str(name_or_path)!r} "
                            f"(standard: {', '.join(standard_names())})")
        raw = read_spec_file(found[0])
    overrides = dict(overrides or {})
    params = copy.deepcopy(raw["params"])
    evaluation = dict(EVALUATION_DEFAULTS, **raw.get("evaluation", {}))
    for key in list(overrides):
        if key.startswith("evaluation."):
            sub = key.split(".", 1)[1]
            if sub not in EVALUATION_DEFAULTS:
                raise SpecError(f"unknown evaluation setting {sub!r} "
                                f"(known: {', '.join(EVALUATION_DEFAULTS)})")
            evaluation[sub] = _coerce_eval(sub, overrides[key])
        else:
            params[key] = overrides[key]
    world_cls = WORLDS[raw["world"]]
    try:
        world = world_cls.from_params(params)
    except (KeyError, TypeError, ValueError) as exc:
        msg = exc.args[0] if exc.args else str(exc)
        raise SpecError(f"dataset {raw['name']!r}: {msg}") from None
    per_seed = raw.get("per_seed", {})
    if not isinstance(per_seed, dict) or not all(isinstance(v, list) and v for v in per_seed.values()):
        raise SpecError(f"dataset {raw['name']!r}: field 'per_seed' must map parameters to "
                        f"non-empty lists of choices")
    per_seed = {k: v for k, v in per_seed.items() if k not in overrides}  # an override fixes it
    for key, choices in per_seed.items():
        for choice in choices:
            try:
                world_cls.from_params({**params, key: choice})
            except (KeyError, TypeError, ValueError) as exc:
                msg = exc.args[0] if exc.args else str(exc)
                raise SpecError(f"dataset {raw['name']!r}: per_seed {key!r}: {msg}") from None
    normalised = {k: _normal(v) for k, v in sorted(overrides.items())}
    return DatasetSpec(name=raw["name"], version=str(raw["version"]), world=raw["world"],
                       params=world.params(), description=raw.get("description", ""),
                       evaluation=evaluation,
                       overrides={k: normalised[k] for k in normalised},
                       content_sha256=dict(raw.get("content_sha256", {})) if not overrides else {},
                       per_seed=per_seed, role=str(raw.get("role", "standard")))


def _coerce_eval(key: str, value: Any) -> Any:
    default = EVALUATION_DEFAULTS[key]
    if key == "alpha":   # a fixed smoothing strength, or "heldout" (chosen per model)
        if value == "heldout":
            return value
        try:
            alpha = float(value)
        except (TypeError, ValueError):
            alpha = -1.0
        if not alpha > 0:
            raise SpecError(f"evaluation setting 'alpha' expects a positive number or 'heldout', "
                            f"got {value!r}")
        return alpha
    try:
        if isinstance(default, list):
            return [int(v) for v in str(value).split(",")] if isinstance(value, str) else list(value)
        return type(default)(value)
    except (TypeError, ValueError):
        raise SpecError(f"evaluation setting {key!r} expects {type(default).__name__}, "
                        f"got {value!r}") from None


def _normal(value: Any) -> Any:
    """Overrides as typed JSON values, so that '0.1' and 0.1 name the same variant."""
    if isinstance(value, str):
        try:
            return json.loads(value)
        except ValueError:
            return value
    return value
