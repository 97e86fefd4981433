"""Evidence: the MCAP writer and reader, the result record and the reports.

One MCAP file per run holds everything needed to re-judge it offline (see
:mod:`learig.logs.schemas` for the channels). The plant loop and the sequence
runner write through :class:`EvidenceWriter`; ``learig report`` rebuilds the
reports with :func:`write_reports` from the file alone. Depends on no other
part of learig except :mod:`learig.errors`.

Modules
-------
``results``   the result record: validators, measurements, steps, run verdict
``schemas``   JSON schemas and standard topics of the channels
``writer``    :class:`EvidenceWriter` (chunked, flushed by time and size)
``mcapfile``  MCAP record assembly with a fast message path
``reader``    :class:`EvidenceReader` (complete or truncated files)
``report``    report.html, summary.json, junit.xml
``plots``     inline SVG charts for the report
``signals``   finalize the file on SIGINT/SIGTERM
``identity``  software identity for the metadata
``example``   a synthetic run written through the API
"""

from learig.logs.reader import EvidenceReader
from learig.logs.report import write_reports
from learig.logs.results import (
    Measurement,
    Outcome,
    RigHealth,
    RunResult,
    StepResult,
    Validator,
    Verdict,
    at_least,
    at_most,
    in_range,
    judge,
    record_only,
    step_from,
    within_pct,
)
from learig.logs.signals import finalize_on_signals, finalizing
from learig.logs.writer import EvidenceWriter, RecordChannel

__all__ = [
    "EvidenceReader", "EvidenceWriter", "Measurement", "Outcome", "RecordChannel", "RigHealth",
    "RunResult", "StepResult", "Validator", "Verdict", "at_least", "at_most", "finalize_on_signals",
    "finalizing", "in_range", "judge", "record_only", "step_from", "within_pct", "write_reports",
]
