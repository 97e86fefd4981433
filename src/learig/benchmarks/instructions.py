"""Instructions per lockstep cycle, counted by valgrind: a figure the machine's noise
cannot move.

``lockstep_cycle_kinstr``
    Thousands of instructions one lockstep cycle executes (full vehicle,
    emulated drive in-process, every cycle and frame recorded: the cycle of
    ``lockstep_realtime_factor``), counted by callgrind over one simulated
    second after a warm-up. ``lockstep_cycle_kinstr_four_corner``: the same
    with the four-corner model.

On a shared VM the lockstep factor swings by ±20 % from one run to the next,
which hides a change of a few per cent; an instruction count repeats to
within 0.1 %. It is not a speed (the cost of an instruction varies), so it
has no target: compare it between two builds on one machine. Opt-in
(``learig bench --suite instructions``): valgrind runs Python some 50 times
slower, so a run takes 1-4 minutes (the two models run in parallel). The
first run after the compiled code changed takes longer (16 minutes on the
development VM): numba's on-disk cache is kept per CPU, and the CPU valgrind
presents is another one, so the kernels compile once more under valgrind.

Needs ``valgrind`` on the PATH and a Python whose ``libpython`` keeps its
symbols (pyenv and python.org builds do): collection is switched on only
inside ``operator.call``, the C function the measured ``rig.advance`` runs
in, so the start-up and warm-up are not counted.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from learig.benchmarks import Figure
from learig.errors import BenchmarkError
from learig.rig.api import RigConfig

#: The child run: a warm-up, then the measured advance inside operator.call.
_CHILD = """
import operator, sys
from learig.rig.api import Rig, RigConfig
rig = Rig(RigConfig(seed=1, rig_id="bench-instructions", model=sys.argv[1]))
rig.start(record_frames=True)
rig.set_mode("active")
rig.advance(0.3)
operator.call(rig.advance, float(sys.argv[2]))
rig.stop()
"""

_COLLECTED = re.compile(r"Collected\s*:\s*(\d+)")


def parse_collected(log: str, where: str = "callgrind log") -> int:
    """The instruction count in a callgrind log (its ``Collected :`` line).

    Raises
    ------
    BenchmarkError
        When the log has no such line, or it counted nothing (the toggle
        function was never entered: a stripped ``libpython``).
    """
    m = _COLLECTED.search(log)
    if m is None:
        raise BenchmarkError(f"{where}: no 'Collected :' line (did valgrind run?)")
    n = int(m.group(1))
    if n == 0:
        raise BenchmarkError(f"{where}: 0 instructions collected; this Python's libpython "
                             "has no symbol _operator_call (stripped?)")
    return n


def start_callgrind(code: str, args: list[str], out: Path) -> tuple[subprocess.Popen[bytes], Path]:
    """Start ``python -c code *args`` under callgrind, counting only inside
    ``operator.call``; returns the process and its log file (``out`` + ``.log``)."""
    log = out.with_suffix(".log")
    cmd = ["valgrind", "--tool=callgrind", "--collect-atstart=no",
           "--toggle-collect=_operator_call", f"--callgrind-out-file={out}",
           f"--log-file={log}", sys.executable, "-c", code, *args]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL), log


def collect(runs: dict[str, tuple[subprocess.Popen[bytes], Path]]) -> dict[str, int]:
    """Wait for each :func:`start_callgrind` run and read its count.

    Raises
    ------
    BenchmarkError
        When a run fails (naming it, with the end of its log) or counted nothing.
    """
    out: dict[str, int] = {}
    for name, (proc, log) in runs.items():
        rc = proc.wait()
        text = log.read_text(errors="replace") if log.exists() else ""
        if rc != 0:
            raise BenchmarkError(f"callgrind run {name!r} exited {rc}: {text[-2000:]}")
        out[name] = parse_collected(text, f"callgrind log of {name!r}")
    return out


def _need_valgrind() -> None:
    if shutil.which("valgrind") is None:
        raise BenchmarkError("the instructions suite needs valgrind on the PATH "
                             "(apt-get install valgrind)")


def count(models: tuple[str, ...] = ("full_vehicle", "four_corner"),
          seconds: float = 1.0) -> dict[str, float]:
    """Instructions per cycle of each model's lockstep run (the rig's default step), all
    runs in parallel.

    Raises
    ------
    BenchmarkError
        Without valgrind, or when a run fails (naming the model and its log).
    """
    _need_valgrind()
    with tempfile.TemporaryDirectory(prefix="learig-callgrind-") as tmp:
        runs = {m: start_callgrind(_CHILD, [m, str(seconds)], Path(tmp) / m) for m in models}
        try:
            counts = collect(runs)
        finally:  # one run failed: stop the others before their directory goes
            for proc, _ in runs.values():
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
    cycles = round(seconds / RigConfig().dt)
    return {m: n / cycles for m, n in counts.items()}


def run(repeat: int = 1) -> list[Figure]:
    """``lockstep_cycle_kinstr`` and ``lockstep_cycle_kinstr_four_corner`` (one run each:
    the count barely varies, so ``repeat`` is not used)."""
    per_cycle = count()
    return [
        Figure("lockstep_cycle_kinstr", per_cycle["full_vehicle"] / 1e3, "kinstr"),
        Figure("lockstep_cycle_kinstr_four_corner", per_cycle["four_corner"] / 1e3, "kinstr"),
    ]
