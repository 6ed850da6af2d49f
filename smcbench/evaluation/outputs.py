"""The declared output format of a method, and its checks (OGB-style).

A method's reply arrives as bytes in the message format of :mod:`smcbench.evaluation.wire`.
:func:`parse_reply` reads it knowing, before it reads an array, which arrays it admits and their
exact shapes, so the evaluator never holds more than the declared outputs; every rule broken is
an :class:`OutputError` whose message names the rule.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import logsumexp

from . import wire

#: tolerance on sum(exp(log_proba)) - 1 per query
NORMALISATION_TOL = 1e-4
#: bytes of a reply's JSON header at most (errors, timings, summary_)
MAX_HEADER = 1 << 20
#: stages a method's process may report an error at
STAGES = ("receive", "import", "fit", "predict", "visual_field_map", "pixel_map",
          "predict_log_proba", "reply")

#: the declared output format, checked by :func:`parse_reply` and :func:`check_outputs`
EXPECTED_OUTPUT_FORMAT = {
    "predict(obs)": "numpy.ndarray of integer dtype, shape (len(obs),): one contingency id per "
                    "step; ids are shared between calls (train and test)",
    "predict_log_proba(queries)": "optional; numpy.ndarray of float dtype, shape (len(queries), "
                                  "queries.n_outcomes), finite, each row's logsumexp = 0",
    "summary_": "optional attribute after fit: dict of JSON scalars (k, inflation, ...), recorded",
    "visual_field_map()": "required where the world scores a visual-field map (retina), else "
                          "not called; numpy.ndarray of integer dtype, shape (n_saccades, "
                          "n_fields), entries in [-1, n_fields)",
    "pixel_map()": "required where the world scores a pixel map (retina with a hidden body), "
                   "else not called; numpy.ndarray of integer dtype, shape (n_saccades, "
                   "n_pixels): entry [q, p] the sensor whose reading before saccade q pixel p "
                   "reads after it, or -1; entries in [-1, n_pixels)",
}


def printable(text: str, keep_newlines: bool = False) -> str:
    """A method's text without control characters (terminal escapes, bidi overrides...), so
    that printing an error record cannot rewrite the user's terminal."""
    import unicodedata
    return "".join(c if (c == "\n" and keep_newlines) or unicodedata.category(c)[0] != "C"
                   else " " for c in text)


class OutputError(ValueError):
    """A method output that breaks the declared format; the message names the rule."""


@dataclass(frozen=True)
class Expected:
    """What one instance admits: the shapes of every output."""

    n_train: int
    n_test: int
    n_queries: int
    n_outcomes: int
    map_shape: tuple[int, int] | None = None
    pixel_map_shape: tuple[int, int] | None = None

    def arrays(self) -> dict[str, tuple[str, str, tuple]]:
        """Output name -> (what it is called in messages, dtype kinds, shape)."""
        out = {"labels_train": ("predict(train)", "iu", (self.n_train,)),
               "labels_test": ("predict(test)", "iu", (self.n_test,)),
               "log_proba": ("predict_log_proba(queries)", "f", (self.n_queries, self.n_outcomes))}
        if self.map_shape is not None:
            out["visual_field_map"] = ("visual_field_map()", "iu", self.map_shape)
        if self.pixel_map_shape is not None:
            out["pixel_map"] = ("pixel_map()", "iu", self.pixel_map_shape)
        return out

    def max_reply_bytes(self) -> int:
        """The largest well-formed reply: every array at 8 bytes an entry, headers, JSON."""
        total = MAX_HEADER + 64
        for _, _, shape in self.arrays().values():
            total += 8 * int(np.prod(shape, dtype=np.int64)) + 256
        return total


@dataclass(frozen=True)
class Foreign:
    """An output that is not a plain numeric ndarray, as the method's process described it."""

    type: str
    dtype: str | None = None
    shape: tuple | None = None


def _check_declared(what: str, kinds: str, shape: tuple, dtype, got_shape) -> None:
    if dtype is not None and np.dtype(dtype).kind not in kinds:
        rule = "integer labels" if kinds == "iu" else "floats"
        if what in ("visual_field_map()", "pixel_map()"):
            raise OutputError(f"{what} must return an integer numpy.ndarray")
        raise OutputError(f"{what} must return {rule}, got dtype {dtype}")
    if tuple(got_shape) != tuple(shape):
        extra = " (queries x outcomes)" if what.startswith("predict_log_proba") else ""
        raise OutputError(f"{what} must return shape {tuple(shape)}{extra}, got {tuple(got_shape)}")


def parse_reply(data: bytes, expected: Expected) -> dict[str, Any]:
    """Parse and check a reply: ``{"ok": True, outputs..., timings, summary}`` or the method's
    own error ``{"ok": False, "stage", "error", "traceback"}``.  Raises :class:`OutputError`
    (a rule of the format) or :class:`~smcbench.evaluation.wire.WireError` (malformed bytes)."""
    admitted = expected.arrays()

    def admit(name: str, dtype: np.dtype, shape: tuple) -> None:
        if name not in admitted:
            raise wire.WireError(f"unexpected array {name!r}")
        what, kinds, want = admitted[name]
        _check_declared(what, kinds, want, str(dtype), shape)

    meta, arrays = wire.read_bytes(data, max_header=MAX_HEADER, admit=admit)
    ok = meta.get("ok")
    if ok is False:
        stage = meta.get("stage")
        error, tb = meta.get("error"), meta.get("traceback", "")
        if stage not in STAGES or not isinstance(error, str) or not isinstance(tb, str):
            raise wire.WireError("error reply with malformed fields")
        return {"ok": False, "stage": stage, "error": printable(" ".join(error.split()))[:300],
                "traceback": printable(tb[-4000:], keep_newlines=True)}
    if ok is not True:
        raise wire.WireError("reply without a boolean 'ok'")
    described = meta.get("outputs")
    if not isinstance(described, dict):
        raise wire.WireError("reply without an 'outputs' object")
    out: dict[str, Any] = {"ok": True}
    for name, desc in described.items():
        if name not in admitted:
            raise wire.WireError(f"unexpected output {name!r}")
        if name in arrays:
            out[name] = arrays[name]
            continue
        if not isinstance(desc, dict) or not isinstance(desc.get("type"), str):
            raise wire.WireError(f"output {name!r} is neither an array nor described")
        shape = desc.get("shape")
        out[name] = Foreign(printable(desc["type"][:60]),
                            printable(str(desc.get("dtype"))[:40]) if desc.get("dtype") else None,
                            tuple(shape) if isinstance(shape, list) else None)
    for name in arrays:
        if name not in described:
            raise wire.WireError(f"array {name!r} is not among the outputs")
    timings = meta.get("timings")
    out["timings"] = {k: float(v) for k, v in (timings or {}).items()
                      if k in ("fit_s", "fit_cpu_s", "predict_s") and isinstance(v, (int, float))
                      and not isinstance(v, bool) and math.isfinite(v) and v >= 0} \
        if isinstance(timings, dict) else {}
    if meta.get("summary_error"):
        raise OutputError(printable(str(meta["summary_error"]))[:200])
    if meta.get("summary") is not None:
        out["summary"] = check_summary(meta["summary"])
    return out


def check_labels(labels: Any, n: int, what: str) -> np.ndarray:
    if isinstance(labels, Foreign):
        if labels.type != "ndarray":
            raise OutputError(f"{what} must return a numpy.ndarray, got {labels.type}")
        _check_declared(what, "iu", (n,), labels.dtype, labels.shape or ())
        raise OutputError(f"{what} must return a numpy.ndarray of plain integers")
    if not isinstance(labels, np.ndarray):
        raise OutputError(f"{what} must return a numpy.ndarray, got {type(labels).__name__}")
    _check_declared(what, "iu", (n,), labels.dtype, labels.shape)
    return labels.astype(np.int64, copy=False)


def check_log_proba(lp: Any, n: int, k: int) -> np.ndarray:
    what = "predict_log_proba(queries)"
    if isinstance(lp, Foreign):
        if lp.type != "ndarray":
            raise OutputError(f"{what} must return a numpy.ndarray, got {lp.type}")
        _check_declared(what, "f", (n, k), lp.dtype, lp.shape or ())
        raise OutputError(f"{what} must return a numpy.ndarray of plain floats")
    if not isinstance(lp, np.ndarray):
        raise OutputError(f"{what} must return a numpy.ndarray, got {type(lp).__name__}")
    _check_declared(what, "f", (n, k), lp.dtype, lp.shape)
    if not np.isfinite(lp).all():
        bad = "NaN" if np.isnan(lp).any() else "infinite values"
        raise OutputError(f"{what} returned {bad}; log-probabilities must be finite")
    err = np.abs(np.expm1(logsumexp(lp.astype(np.float64), axis=1)))
    if (err > NORMALISATION_TOL).any():
        row = int(err.argmax())
        raise OutputError(f"{what}: row {row} sums to {np.exp(logsumexp(lp[row])):.6g}, "
                          f"probabilities must sum to 1")
    return lp.astype(np.float64, copy=False)


def check_map(m: Any, shape: tuple[int, int], what: str = "visual_field_map()") -> np.ndarray:
    """A map output (``what``: its name in messages): integer array of ``shape``, entries in
    [-1, shape[1])."""
    if isinstance(m, Foreign) or not isinstance(m, np.ndarray) or m.dtype.kind not in "iu":
        raise OutputError(f"{what} must return an integer numpy.ndarray")
    if m.shape != shape:
        raise OutputError(f"{what} must return shape {shape}, got {m.shape}")
    if m.min() < -1 or m.max() >= shape[1]:
        raise OutputError(f"{what} entries must lie in [-1, {shape[1]})")
    return m.astype(np.int64)


def check_summary(summary: Any) -> dict[str, Any]:
    """A method's ``summary_``: a small dict of JSON scalars (what it chose: k, inflation...)."""
    if not isinstance(summary, dict):
        raise OutputError("summary_ must be a dict of JSON scalars")
    out = {}
    for key, value in list(summary.items())[:20]:
        if isinstance(value, (np.integer, np.floating, np.bool_)):
            value = value.item()
        if not isinstance(key, str) or not isinstance(value, (int, float, str, bool, type(None))):
            raise OutputError("summary_ must map names to JSON scalars (int, float, str, bool)")
        if isinstance(value, float) and not np.isfinite(value):
            raise OutputError(f"summary_[{key!r}] is not finite")
        out[printable(key[:60])] = printable(value[:200]) if isinstance(value, str) else value
    return out


def check_outputs(outputs: dict[str, Any], expected: Expected) -> dict[str, Any]:
    """Validate everything a method returned; raise :class:`OutputError` naming the rule."""
    out = {"labels_train": check_labels(outputs.get("labels_train"), expected.n_train, "predict(train)"),
           "labels_test": check_labels(outputs.get("labels_test"), expected.n_test, "predict(test)")}
    if "log_proba" in outputs:
        out["log_proba"] = check_log_proba(outputs["log_proba"], expected.n_queries,
                                           expected.n_outcomes)
    if expected.map_shape is not None:
        if "visual_field_map" not in outputs:   # its headline would be missing, silently
            raise OutputError(f"this world is scored by the method's visual-field map: define "
                              f"visual_field_map() returning an integer array of shape "
                              f"{tuple(expected.map_shape)} (see EXPECTED_OUTPUT_FORMAT)")
        out["visual_field_map"] = check_map(outputs["visual_field_map"], expected.map_shape)
    if expected.pixel_map_shape is not None:
        if "pixel_map" not in outputs:          # its headline would be missing, silently
            raise OutputError(f"this world is scored by the method's pixel map: define "
                              f"pixel_map() returning an integer array of shape "
                              f"{tuple(expected.pixel_map_shape)} (see EXPECTED_OUTPUT_FORMAT)")
        out["pixel_map"] = check_map(outputs["pixel_map"], expected.pixel_map_shape, "pixel_map()")
    if "summary" in outputs:
        out["summary"] = check_summary(outputs["summary"])
    return out
