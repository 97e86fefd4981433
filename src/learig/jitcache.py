"""Where numba keeps learig's compiled code, and telling the user when it compiles.

The loop's physics and the drive are compiled by numba on first use and cached on
disk. The cache goes to a per-user folder, ``$XDG_CACHE_HOME/learig/numba``
(default ``~/.cache/learig/numba``), not beside the sources, so a read-only install
(a system or user site-packages) caches as well as a clone does; ``NUMBA_CACHE_DIR``
set by the user wins. numba keys each entry by the source file's path, size and
time, so several clones and versions share the folder without clashing.

The first run on a machine (or after the sources changed) spends about a minute
compiling; :func:`notice_if_cold` says so in one line, and :func:`mark_warm`
records that the current sources have been compiled.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
from pathlib import Path
from typing import TextIO

#: What the first run costs, measured on the 2-core development machine
#: (``learig run`` from a fresh clone: 34 s of CPU, about a minute of wall time).
COLD_START_HINT = "about a minute"


def cache_dir() -> Path | None:
    """The folder numba caches in (``NUMBA_CACHE_DIR``), None if numba's own default."""
    d = os.environ.get("NUMBA_CACHE_DIR")
    return Path(d) if d else None


def configure() -> None:
    """Point numba's cache at the per-user folder unless ``NUMBA_CACHE_DIR`` is set.

    Call before numba is imported (``learig/__init__`` does). A folder that cannot be
    made leaves numba's default (beside the sources, or its own user folder).
    """
    if os.environ.get("NUMBA_CACHE_DIR") or "numba" in sys.modules:
        return
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    d = os.path.join(base, "learig", "numba")
    try:
        os.makedirs(d, exist_ok=True)
    except OSError:
        return
    if os.access(d, os.W_OK):
        os.environ["NUMBA_CACHE_DIR"] = d


def _stamp() -> Path | None:
    d = cache_dir()
    if d is None:
        return None
    import learig

    root = Path(learig.__file__).parent
    h = hashlib.sha256(f"{learig.__version__} {os.environ.get('NUMBA_CPU_NAME', '')}".encode())
    for f in sorted(root.rglob("*.py")):
        st = f.stat()
        h.update(f"{f.relative_to(root)} {st.st_size} {st.st_mtime_ns}\n".encode())
    h.update(str(root).encode())
    return d / f"learig-compiled-{h.hexdigest()[:16]}"


def notice_if_cold(stream: TextIO | None = None) -> bool:
    """Say in one line (on stderr) that compiling comes first, if these sources have
    not been compiled into the cache yet; True if it said so."""
    stamp = _stamp()
    if stamp is None or stamp.exists():
        return False
    print(f"learig: first run of this version on this machine: compiling the physics and "
          f"the drive (numba, {COLD_START_HINT}); cached in {stamp.parent}",
          file=stream or sys.stderr, flush=True)
    return True


def mark_warm() -> None:
    """Record that the current sources are compiled (after a command that ran them)."""
    stamp = _stamp()
    if stamp is not None and not stamp.exists():
        with contextlib.suppress(OSError):
            stamp.touch()
