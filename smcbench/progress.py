"""Progress of long commands, through :mod:`logging`: what starts, what finishes, what is being
generated.

Library code reports on the ``smcbench`` loggers (``logging.getLogger(__name__)``) and names
what it is working on with :func:`context` (``[wall s0] simulating train split``); nothing is
threaded through signatures.  A library user sees these lines only after configuring logging
(``logging.basicConfig(level=logging.INFO)``); warnings reach stderr either way.  The command
line shows them with :func:`show`: plain lines on stderr, and, for a batch of runs on a
terminal, a progress bar with counts and an ETA (:func:`bar`, tqdm) that the lines print above.
"""
from __future__ import annotations

import logging
import sys
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Any, Iterator, TextIO

LOGGER = "smcbench"
_label: ContextVar[str] = ContextVar("smcbench_progress_label", default="")


@contextmanager
def context(label: str) -> Iterator[None]:
    """Prefix the progress lines logged inside the block with ``[label]`` (per thread)."""
    token = _label.set(label)
    try:
        yield
    finally:
        _label.reset(token)


class _Label(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        label = _label.get()
        record.label = f"[{label}] " if label else ""
        return True


class _Handler(logging.StreamHandler):
    """stderr lines that a progress bar, when one is shown, keeps above itself."""

    def emit(self, record: logging.LogRecord) -> None:
        bar = _active[0]
        if bar is None:
            super().emit(record)
            return
        try:
            bar.write(self.format(record), file=self.stream)
        except Exception:             # pragma: no cover - as logging does
            self.handleError(record)


def show(quiet: bool = False, stream: TextIO | None = None) -> logging.Handler:
    """Print smcbench's progress lines on ``stream`` (stderr): INFO and up, or only warnings
    and errors when ``quiet``.  Replaces a handler an earlier call installed."""
    log = logging.getLogger(LOGGER)
    for h in list(log.handlers):
        if isinstance(h, _Handler):
            log.removeHandler(h)
    handler = _Handler(stream if stream is not None else sys.stderr)
    handler.setFormatter(logging.Formatter("%(label)s%(message)s"))
    handler.addFilter(_Label())
    log.addHandler(handler)
    log.setLevel(logging.WARNING if quiet else logging.INFO)
    log.propagate = False
    return handler


#: the progress bar shown now, if any (one per process: the lines of every thread go above it)
_active: list[Any] = [None]


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


@contextmanager
def bar(total: int, what: str) -> Iterator[Any]:
    """A progress bar over ``total`` tasks (``.update()`` per finished one) where it helps: on a
    terminal, with progress lines shown and tqdm installed; elsewhere an object that does
    nothing, the lines alone saying what finished."""
    log = logging.getLogger(LOGGER)
    handlers = [h for h in log.handlers if isinstance(h, _Handler)]
    stream = handlers[0].stream if handlers else None
    shown = stream is not None and log.isEnabledFor(logging.INFO)
    try:
        tty = shown and stream.isatty()
    except (AttributeError, ValueError):
        tty = False
    if not tty or total < 2:
        yield _NoBar()
        return
    try:
        from tqdm import tqdm
    except ImportError:
        yield _NoBar()
        return
    with tqdm(total=total, desc=what, unit="run", file=stream, dynamic_ncols=True,
              leave=False) as b:
        _active[0] = b
        try:
            yield b
        finally:
            _active[0] = None
