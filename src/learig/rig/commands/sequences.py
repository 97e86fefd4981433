"""List the sequence library: one per line, the name first, then its duration
(simulated seconds) and a short description."""

from __future__ import annotations

import argparse

from learig.test_sequences.library import library


def configure(parser: argparse.ArgumentParser) -> None:
    """No options."""


def run(args: argparse.Namespace) -> int:
    """Print the library."""
    seqs = library()
    width = max(len(s.name) for s in seqs)
    for s in seqs:
        print(f"{s.name:<{width}}  {s.duration:6.1f} s  {s.description}")
    return 0
