"""The errors a user's log or map can cause on import, for the command line's one-line report."""
from __future__ import annotations

from .cdr import DecodeError
from .mapfile import MapError
from .msgdef import MsgDefError
from .outfolder import OutputError
from .paths import PathError
from .source import SourceError
from .timeline import TimelineError

IMPORT_ERRORS: tuple[type[Exception], ...] = (MapError, SourceError, TimelineError, DecodeError,
                                              PathError, MsgDefError, OutputError)
