"""A pytest plugin that collects test sequences as tests.

Each sequence file becomes one test file node; each check a run of it judges
one test item: the ``measure`` steps' checks, the fault steps' reaction checks
(``<fault>.reaction_ms``, ``...``, see :mod:`learig.test_sequences.faults`),
then the rig-health checks, and last one ``run`` item for the run itself; so
JUnit gets an entry per check. The sequence runs once, against the emulated
drive in virtual time, when its first item runs; each item then reports its
own check's outcome: PASS and MARGINAL pass, FAIL fails, ERROR (not measured,
or the measurement erred) is a pytest error, and the ``run`` item is an error
when the run erred or did not finish (a step's error, a rig fault, a DUT
missing).

Use it with ``pytest -p learig.test_sequences.pytest_plugin --learig-sequences``
(the library) or by naming sequence files: ``pytest -p learig.test_sequences.pytest_plugin
path/to/seq.yaml``. Evidence and reports go to ``--learig-out`` (default
a new temporary folder).
"""

from __future__ import annotations

import tempfile
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

from learig.logs.results import Measurement, Outcome, RigHealth, Verdict

if TYPE_CHECKING:
    from learig.test_sequences.runner import RunOutcome
    from learig.test_sequences.sequence import Sequence


def pytest_addoption(parser: pytest.Parser) -> None:
    """``--learig-sequences`` collects the library; ``--learig-out DIR`` for the outputs."""
    group = parser.getgroup("learig")
    group.addoption("--learig-sequences", action="store_true",
                    help="collect the learig sequence library as tests")
    group.addoption("--learig-out", default=None,
                    help="folder for the sequences' evidence and reports "
                    "(default: a new temporary folder)")


def pytest_collect_file(parent: pytest.Collector, file_path: Path) -> pytest.Collector | None:
    """Sequence files (``*.yaml`` with ``steps``) named on the command line."""
    if file_path.suffix in (".yaml", ".yml") and "steps:" in file_path.read_text(
            encoding="utf-8", errors="replace"):
        return SequenceFile.from_parent(parent, path=file_path)
    return None


def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config,
                                  items: list[pytest.Item]) -> None:
    """With ``--learig-sequences``, add the library's sequences."""
    if not config.getoption("--learig-sequences"):
        return
    from learig.test_sequences.library import library_files

    for f in library_files():
        node = SequenceFile.from_parent(session, path=f)
        items.extend(node.collect())


def declared_checks(seq: Sequence) -> list[tuple[str, str]]:
    """Every check a run of ``seq`` judges, before it runs, in its result's order.

    Parameters
    ----------
    seq : Sequence
        The (validated) sequence.

    Returns
    -------
    list of (str, str)
        ``(step, check)`` names: each ``measure`` step's checks, each fault step's
        reaction checks, then the rig-health checks (step ``rig_health``).
    """
    from learig.test_sequences.faults import FaultStep
    from learig.test_sequences.steps import MeasureStep

    out: list[tuple[str, str]] = []
    for step in seq.steps:
        if isinstance(step, MeasureStep):
            out += [(step.name, c.name) for c in step.checks]
        elif isinstance(step, FaultStep):
            out += [(step.spec.name, name) for name in step.check_names()]
    out += [(m.step, m.name) for m in RigHealth().checks()]
    return out


class SequenceFile(pytest.File):
    """A sequence file: one item per check, then one for the run."""

    outcome: Any = None
    failure: BaseException | None = None

    def collect(self) -> Iterator[pytest.Item]:
        """An item per judged check (see :func:`declared_checks`), then the ``run`` item."""
        from learig.test_sequences.sequence import load_sequence

        seq = load_sequence(self.path)
        self.sequence = seq
        seen: Counter[tuple[str, str]] = Counter()
        for step, check in declared_checks(seq):
            k = seen[step, check]
            seen[step, check] += 1
            name = f"{seq.name}::{step}::{check}" + (f"[{k + 1}]" if k else "")
            yield CheckItem.from_parent(self, name=name, step=step, check=check, occurrence=k)
        yield RunItem.from_parent(self, name=f"{seq.name}::run")

    def run_once(self) -> RunOutcome:
        """Run the sequence (the first time only) and keep its outcome.

        Raises
        ------
        SequenceNotRunError
            When the run raised (the same error for each item, the run not retried).
        """
        if self.outcome is None and self.failure is None:
            from learig.rig.api import RigConfig
            from learig.test_sequences.runner import run_sequence

            base = self.config.getoption("--learig-out")
            if base is None:
                base = tempfile.mkdtemp(prefix="learig-sequences-")
            out = Path(base) / self.sequence.name
            rig_id = f"pytest-{self.sequence.name}"
            try:
                self.outcome = run_sequence(self.sequence, out, RigConfig(rig_id=rig_id),
                                            progress=False)
            except Exception as err:
                self.failure = err
        if self.failure is not None:
            raise SequenceNotRunError(
                f"the sequence did not run: {type(self.failure).__name__}: {self.failure}"
            ) from self.failure
        return self.outcome


class CheckFailedError(Exception):
    """A check of a sequence did not pass."""


class SequenceNotRunError(Exception):
    """The sequence's run raised instead of giving a result."""


def _error(message: str) -> None:
    """Report the item as a pytest *error* (this is called in its setup), without a
    traceback."""
    pytest.fail(f"ERROR: {message}", pytrace=False)


class _SequenceItem(pytest.Item):
    """An item of a sequence file: runs the sequence in its setup."""

    def _outcome(self) -> RunOutcome:
        parent: SequenceFile = self.parent  # type: ignore[assignment]
        try:
            outcome = parent.run_once()
        except SequenceNotRunError as err:
            _error(str(err))
        self.user_properties.append(("verdict", str(outcome.report.verdict)))
        self.user_properties.append(("evidence", str(outcome.evidence)))
        return outcome

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException],
                     style: Any = None) -> str:
        """The check's own message, not a traceback."""
        if isinstance(excinfo.value, CheckFailedError):
            return str(excinfo.value)
        return super().repr_failure(excinfo)  # type: ignore[return-value]

    def reportinfo(self) -> tuple[Path, int | None, str]:
        """Where the check is declared."""
        return self.path, None, self.name


class CheckItem(_SequenceItem):
    """One judged check of a sequence run."""

    def __init__(self, *, step: str, check: str, occurrence: int = 0, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.step = step
        self.check = check
        self.occurrence = occurrence
        self.measurement: Measurement | None = None

    def setup(self) -> None:
        """Run the sequence if needed; a check not measured or in ERROR errs here."""
        outcome = self._outcome()
        result = outcome.result
        found = [c for c in result.checks() if (c.step, c.name) == (self.step, self.check)]
        if self.occurrence >= len(found):
            why = result.error or "no value"
            _error(f"check {self.check} was not measured ({why})")
        c = self.measurement = found[self.occurrence]
        self.user_properties.append(("value", str(c.value)))
        self.user_properties.append(("limits", c.limits))
        self.user_properties.append(("outcome", str(c.outcome)))
        if c.outcome is Outcome.ERROR:
            _error(f"{c.name}: {c.error or 'not measured'} (limits: {c.limits})")

    def runtest(self) -> None:
        """Judge this check: FAIL fails; PASS and MARGINAL pass."""
        c = self.measurement
        assert c is not None
        if c.outcome not in (Outcome.PASS, Outcome.MARGINAL):
            raise CheckFailedError(
                f"{c.name} = {c.value} {c.unit}: {c.outcome} (limits: {c.limits})"
                + (f"; {c.error}" if c.error else ""))


class RunItem(_SequenceItem):
    """The run itself: an error when it erred (a step, the rig, the DUT) or did not finish,
    as JUnit's ``run`` entry."""

    def setup(self) -> None:
        """Run the sequence if needed; a run-level error or an unfinished run errs here."""
        outcome = self._outcome()
        r = outcome.result
        if r.error is not None:
            _error(f"the run erred: {r.error}")
        if not r.finished or outcome.report.verdict is Verdict.INCOMPLETE:
            _error("the run did not finish")

    def runtest(self) -> None:
        """Nothing more: the run finished without a run-level error."""
