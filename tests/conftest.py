"""Shared fixtures."""

from __future__ import annotations

import os

import pytest

from learig.plant_rt.params import ParamSet, load_params


@pytest.fixture(scope="session")
def params() -> ParamSet:
    """The shipped Table 1 parameter set."""
    return load_params()


# --- CI: a skipped test is a failed run ---------------------------------------------
# .ci/run sets LEARIG_NO_SKIPS=1: every test must run there. A test that CI runs in
# another environment (the SocketCAN guest) carries the ``elsewhere_in_ci`` marker and
# may skip on the host.
_SKIPPED: list[pytest.TestReport] = []


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if report.skipped and not hasattr(report, "wasxfail"):
        _SKIPPED.append(report)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if os.environ.get("LEARIG_NO_SKIPS") != "1":
        return
    bad = [r for r in _SKIPPED if "elsewhere_in_ci" not in r.keywords]
    if not bad:
        return
    tr = session.config.pluginmanager.get_plugin("terminalreporter")
    if tr is not None:
        tr.ensure_newline()
    for r in bad:
        reason = r.longrepr[2] if isinstance(r.longrepr, tuple) else str(r.longrepr)
        line = f"LEARIG_NO_SKIPS: {r.nodeid} was skipped ({reason})"
        if tr is not None:
            tr.write_line(line, red=True)
        else:
            print(line)
    session.exitstatus = pytest.ExitCode.TESTS_FAILED
