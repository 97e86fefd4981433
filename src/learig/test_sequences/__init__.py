"""Test sequences: the format, the steps, the checks, the runner and the library.

A sequence (YAML file or :class:`Sequence` built in Python) is a list of
steps run against the rig API; ``measure`` steps judge declared checks
(OpenHTF-style measurements with limits). :func:`run_sequence` writes the
evidence and the reports. Modules: :mod:`sequence` (format and validation),
:mod:`steps` (the step registry), :mod:`checks` (statistics and limits),
:mod:`runner`, :mod:`library`, :mod:`pytest_plugin`.
"""

from learig.test_sequences.library import find, library
from learig.test_sequences.runner import RunOutcome, run_sequence
from learig.test_sequences.sequence import Sequence, load_sequence, parse_sequence

__all__ = ["RunOutcome", "Sequence", "find", "library", "load_sequence", "parse_sequence",
           "run_sequence"]
