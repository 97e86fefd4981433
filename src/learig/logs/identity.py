"""Software identity for the evidence metadata: versions, git SHA, host.

The git SHA is read from the ``.git`` directory's files (``HEAD``, loose refs,
``packed-refs``); nothing is run, and a tree without git gives ``"unknown"``.
``LEARIG_GIT_SHA`` in the environment overrides it (CI builds from archives).
"""

from __future__ import annotations

import os
import platform
import socket
import sys
from collections.abc import Mapping
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import learig

#: Distributions whose versions go into the metadata.
PACKAGES: tuple[str, ...] = ("learig", "numpy", "scipy", "python-can", "cantools", "mcap",
                             "orjson", "pyyaml", "eclipse-zenoh")


def _git_dir(start: Path) -> Path | None:
    for d in (start, *start.parents):
        g = d / ".git"
        if g.is_dir():
            return g
        if g.is_file():  # worktree or submodule: "gitdir: <path>"
            text = g.read_text(errors="replace").strip()
            if text.startswith("gitdir:"):
                p = Path(text[7:].strip())
                return p if p.is_absolute() else (d / p).resolve()
    return None


def git_sha(start: str | Path | None = None) -> str:
    """The commit SHA of the checkout holding ``start`` (default: the learig package).

    Parameters
    ----------
    start : str or Path, optional
        A path inside the work tree.

    Returns
    -------
    str
        40 hex digits, ``LEARIG_GIT_SHA`` if set, or ``"unknown"``.
    """
    env = os.environ.get("LEARIG_GIT_SHA")
    if env:
        return env
    try:
        g = _git_dir(Path(start or Path(learig.__file__).parent).resolve())
        if g is None:
            return "unknown"
        head = (g / "HEAD").read_text().strip()
        if not head.startswith("ref:"):
            return head
        ref = head[4:].strip()
        common = g
        if (g / "commondir").is_file():  # linked worktree: refs live in the main .git
            common = (g / (g / "commondir").read_text().strip()).resolve()
        for base in (g, common):
            if (base / ref).is_file():
                return (base / ref).read_text().strip()
        packed = common / "packed-refs"
        if packed.is_file():
            for line in packed.read_text().splitlines():
                parts = line.split()
                if len(parts) == 2 and parts[1] == ref:
                    return parts[0]
    except OSError:
        pass
    return "unknown"


def package_versions(names: tuple[str, ...] = PACKAGES) -> dict[str, str]:
    """Installed version of each distribution in ``names`` (missing ones are left out)."""
    out = {}
    for n in names:
        try:
            out[n] = version(n)
        except PackageNotFoundError:
            continue
    return out


def software_identity(extra: Mapping[str, object] | None = None) -> dict[str, str]:
    """The ``learig`` metadata record: versions, git SHA, Python, host, plus ``extra``.

    Parameters
    ----------
    extra : mapping, optional
        Caller's fields (``seed``, ``clock``, ``sequence``, ``dut``...); values
        are turned into strings.

    Returns
    -------
    dict of str to str
        MCAP metadata is a string map; package versions are ``package.<name>``.
    """
    out = {
        "learig_version": learig.__version__,
        "git_sha": git_sha(),
        "python": sys.version.split()[0],
        "python_implementation": platform.python_implementation(),
        "platform": platform.platform(),
        "host": socket.gethostname(),
    }
    out.update({f"package.{k}": v for k, v in package_versions().items()})
    for k, v in (extra or {}).items():
        out[str(k)] = v if isinstance(v, str) else repr(v) if not isinstance(
            v, int | float | bool) else str(v)
    return out
