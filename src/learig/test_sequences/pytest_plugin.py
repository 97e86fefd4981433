"""A pytest plugin that collects test sequences as tests.

Each sequence file becomes one test file node; each of its checks (and the
rig-health checks) one test item, so JUnit gets an entry per check. The
sequence runs once, against the emulated drive in virtual time, when its
first item runs; the items then report their own check's outcome.

Use it with ``pytest -p learig.test_sequences.pytest_plugin --learig-sequences``
(the library) or by naming sequence files: ``pytest -p learig.test_sequences.pytest_plugin
path/to/seq.yaml``. Evidence and reports go to ``--learig-out`` (default
a new temporary folder).
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from learig.logs.results import Outcome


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


class SequenceFile(pytest.File):
    """A sequence file: one item per check."""

    outcome: Any = None

    def collect(self) -> Iterator[pytest.Item]:
        """An item per declared check, then one per rig-health check."""
        from learig.test_sequences.sequence import load_sequence
        from learig.test_sequences.steps import MeasureStep

        seq = load_sequence(self.path)
        self.sequence = seq
        for step in seq.steps:
            if isinstance(step, MeasureStep):
                for c in step.checks:
                    yield CheckItem.from_parent(self, name=f"{seq.name}::{step.name}::{c.name}",
                                                check=c.name)
        for name in ("rig.overruns", "rig.dropped_samples", "rig.unexpected_can_timeouts"):
            yield CheckItem.from_parent(self, name=f"{seq.name}::rig_health::{name}", check=name)

    def run_once(self) -> Any:
        """Run the sequence (the first time only) and keep its outcome."""
        if self.outcome is None:
            from learig.rig.api import RigConfig
            from learig.test_sequences.runner import run_sequence

            base = self.config.getoption("--learig-out")
            if base is None:
                base = tempfile.mkdtemp(prefix="learig-sequences-")
            out = Path(base) / self.sequence.name
            rig_id = f"pytest-{self.sequence.name}"
            self.outcome = run_sequence(self.sequence, out, RigConfig(rig_id=rig_id),
                                        progress=False)
        return self.outcome


class CheckFailedError(Exception):
    """A check of a sequence did not pass."""


class CheckItem(pytest.Item):
    """One check of a sequence run."""

    def __init__(self, *, check: str, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.check = check

    def runtest(self) -> None:
        """Run the sequence if needed and judge this check."""
        parent: SequenceFile = self.parent  # type: ignore[assignment]
        outcome = parent.run_once()
        result = outcome.result
        checks = {c.name: c for c in result.checks()}
        self.user_properties.append(("verdict", str(outcome.report.verdict)))
        self.user_properties.append(("evidence", str(outcome.evidence)))
        if result.error and self.check not in checks:
            raise CheckFailedError(f"sequence error before this check was measured: {result.error}")
        c = checks.get(self.check)
        if c is None:
            why = result.error or "no value"
            raise CheckFailedError(f"check {self.check} was not measured ({why})")
        self.user_properties.append(("value", str(c.value)))
        self.user_properties.append(("limits", c.limits))
        if c.outcome not in (Outcome.PASS, Outcome.MARGINAL):
            raise CheckFailedError(
                f"{c.name} = {c.value} {c.unit}: {c.outcome} (limits: {c.limits})"
                + (f"; {c.error}" if c.error else ""))

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException],
                     style: Any = None) -> str:
        """The check's own message, not a traceback."""
        if isinstance(excinfo.value, CheckFailedError):
            return str(excinfo.value)
        return super().repr_failure(excinfo)  # type: ignore[return-value]

    def reportinfo(self) -> tuple[Path, int | None, str]:
        """Where the check is declared."""
        return self.path, None, self.name
