"""The ``learig`` command line.

Each sub-command is one module under :mod:`learig.rig.commands` with a
``configure(parser)`` and a ``run(args) -> int``; :data:`COMMANDS` maps the
name to the module, so adding a command touches one line here.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from learig import __version__, jitcache
from learig.errors import LearigError

#: Sub-command name -> (module, one-line help).
COMMANDS: dict[str, tuple[str, str]] = {
    "paper": ("learig.rig.commands.paper", "the paper's results, ours beside the paper's"),
    "road": ("learig.rig.commands.road", "export an ISO 8608 road profile as CSV"),
    "run": ("learig.rig.commands.run", "run a test sequence; write evidence and reports"),
    "sequences": ("learig.rig.commands.sequences", "list the sequence library"),
    "plant": ("learig.rig.commands.plant", "run the plant process against a DUT on the bus"),
    "bench": ("learig.rig.commands.bench", "run the benchmark suite (figures, medians, ratios)"),
    "report": ("learig.rig.commands.report", "rebuild the reports from an MCAP evidence file"),
    "can": ("learig.rig.commands.can", "CAN tools: bus-load budget, log decode, live dump"),
    "drive": ("learig.rig.commands.drive", "run the emulated LEA drive/controller on a CAN bus"),
    "calibrate": ("learig.rig.commands.calibrate", "calibration routines: records and reports"),
    "monitor": ("learig.rig.commands.monitor", "live terminal dashboard of a rig's telemetry"),
    "view": ("learig.rig.commands.view", "Rerun view: live from Zenoh or offline from evidence"),
}

#: Commands that run the compiled loop: a first run says that it compiles first.
COMPILING = frozenset({"paper", "run", "plant", "bench", "drive", "calibrate"})


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser with every registered sub-command.

    Parameters
    ----------
    only : str, optional
        Import and configure just this sub-command (the others are listed with their
        one-line help, unconfigured); ``""`` configures none (``learig --help``). Default:
        all of them. Importing a command module can take seconds (rerun, the compiled
        loop), so :func:`main` imports only the one it runs.
    """
    parser = argparse.ArgumentParser(
        prog="learig",
        description="HIL test rig for the LEA active-suspension strut.",
    )
    parser.add_argument("--version", action="version", version=f"learig {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, (module, help_text) in COMMANDS.items():
        if only is not None and name != only:
            sub.add_parser(name, help=help_text, description=help_text)
            continue
        mod = importlib.import_module(module)
        p = sub.add_parser(name, help=help_text, description=(mod.__doc__ or help_text).strip())
        mod.configure(p)
        p.set_defaults(_run=mod.run)
    return parser


def _command_of(argv: Sequence[str]) -> str:
    """The sub-command named in ``argv`` ("" if none): the first word that is not an
    option (the top-level parser has no option that takes a value)."""
    for a in argv:
        if not a.startswith("-"):
            return a if a in COMMANDS else ""
    return ""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``learig`` console script; returns the exit status.

    Exit status 2 and a one-line message on stderr for a learig error (bad
    input); other exceptions propagate with their traceback.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(_command_of(argv)).parse_args(argv)
    compiling = args.command in COMPILING
    if compiling:
        jitcache.notice_if_cold()
    try:
        rc = int(args._run(args) or 0)
    except LearigError as err:
        print(f"learig {args.command}: error: {err}", file=sys.stderr)
        return 2
    if compiling and rc in (0, 1):  # the loop ran (PASS or FAIL): its code is compiled
        jitcache.mark_warm()
    return rc


if __name__ == "__main__":
    sys.exit(main())
