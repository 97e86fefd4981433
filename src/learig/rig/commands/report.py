"""Rebuild report.html, summary.json and junit.xml from an MCAP evidence file alone,
with the same verdicts as the run. Exit status 0 PASS, 1 FAIL, 2 ERROR or INCOMPLETE
(a truncated evidence file is INCOMPLETE, never PASS)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from learig.logs.report import write_reports


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``report`` arguments."""
    parser.add_argument("evidence", type=Path, metavar="EVIDENCE.mcap",
                        help="the run's evidence file")
    parser.add_argument("--out", type=Path, metavar="DIR",
                        help="output folder (default: the evidence file's folder)")
    parser.add_argument("--quiet", action="store_true", help="print nothing on success")


def run(args: argparse.Namespace) -> int:
    """Write the reports; the exit status is the verdict's."""
    out = args.out or args.evidence.parent
    rep = write_reports(args.evidence, out)
    if not args.quiet:
        print(f"{rep.verdict}: {args.evidence} -> {rep.html}, {rep.summary.name}, "
              f"{rep.junit.name}", file=sys.stderr)
    return rep.exit_status
