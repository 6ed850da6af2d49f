"""Finding the processes a hostile method left behind (their command lines carry a marker)."""
import os
from pathlib import Path

#: a word in every hostile process's command line (see methods.MARKER)
MARKER = "smcbench-hostile-marker"


def marked() -> list[int]:
    """Live processes whose command line holds the marker."""
    out = []
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                if MARKER.encode() in Path(f"/proc/{pid}/cmdline").read_bytes():
                    out.append(int(pid))
            except OSError:
                pass
    return out
