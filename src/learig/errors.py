"""The learig exception tree.

Every error raised on purpose by learig derives from :class:`LearigError`.
Subclasses also derive from a builtin where that fits, so callers may catch
either (``except ValueError`` still works for a bad parameter file).
Messages name the file, the field and the reason.
"""

from __future__ import annotations

from pathlib import Path


class LearigError(Exception):
    """Base class of all learig errors."""


class SourcedError(LearigError):
    """An error about one field of one file: the message reads ``file[:line]: field: reason``.

    Parameters
    ----------
    source : str or Path
        The file (or other source) that holds the bad value.
    field : str
        Dotted name of the offending field (or record, channel), ``""`` when the
        whole file is bad.
    reason : str
        What is wrong with it.
    line : int or None
        1-based line in the file, where known (shown as ``file:line``).
    """

    def __init__(self, source: str | Path, field: str, reason: str,
                 line: int | None = None) -> None:
        self.source = str(source)
        self.field = field
        self.reason = reason
        self.line = line
        where = f"{self.source}:{line}" if line else self.source
        where = f"{where}: {field}" if field else where
        super().__init__(f"{where}: {reason}")


class ConfigError(SourcedError, ValueError):
    """A configuration or parameter file is malformed (parameters: :class:`SourcedError`)."""


class ParameterError(ConfigError):
    """A vehicle, actuator or road parameter is missing or out of range."""


class DesignError(LearigError, RuntimeError):
    """A controller or calibration design did not converge or is infeasible."""


class DbcError(ConfigError):
    """The CAN database (DBC) is unreadable or breaks a learig convention."""


class BusError(LearigError, OSError):
    """A CAN bus could not be opened, configured or used."""


class E2EError(LearigError, ValueError):
    """An E2E-protected frame cannot be protected or checked (bad layout or length)."""


class EvidenceError(SourcedError, ValueError):
    """An MCAP evidence file cannot be written or read (not MCAP, corrupt, disk full).

    Parameters as :class:`SourcedError`: the evidence file, the record, channel or
    field concerned, the reason.
    """


class TelemetryError(LearigError, RuntimeError):
    """Telemetry cannot be set up or used (bad rig id or stream, sample not encodable)."""


class BenchmarkError(LearigError, RuntimeError):
    """A benchmark cannot run here (a tool it needs is missing, or its run failed)."""


class CalibrationError(ConfigError):
    """A calibration record is unusable (unreadable, ill-typed, hand-edited, expired, other rig).

    The message names the record file, the field and the reason.
    """


class SequenceError(ConfigError):
    """A test sequence is malformed: the message names the file, line, field and reason.

    Same parameters as :class:`ConfigError`; ``field`` is the dotted path of
    the bad field (``steps[3].measure.checks[0].stat``).
    """
