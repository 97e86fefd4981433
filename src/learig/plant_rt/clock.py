"""The loop's two clocks: virtual (lockstep) and real time, behind one interface.

Both hand out cycle ``k`` with simulated time ``k * period``; the loop code is
the same. The virtual clock never waits. The real-time clock waits for the
absolute deadline ``t0 + k * period``: it sleeps until ``spin_us`` before it,
then spins, and measures the wake-up latency (how late it woke) and whether
the previous cycle overran.

Overrun policy (real time): a cycle that ends after the next deadline is an
*overrun*. The loop then catches up, running the missed cycles back to back so
that simulated time stays locked to the wall clock, up to ``max_catch_up``
cycles (100 by default: shared VMs stall the process for tens of ms); when
further behind it *skips*: the missed deadlines are dropped,
simulated time jumps ahead with them (the plant steps once per cycle, so the
skipped cycles are lost samples) and each is counted in ``skipped_cycles``.
Either way the run's timing contract records it. The cycles run behind (started a
period or more after their deadline) are also kept apart: the timing's
``compute_on_time`` holds the compute time of the others.

Warm-up (real time): a cycle that starts after a sleep runs from cold caches. The CPU
was idle or lent to other work, and on a shared machine another tenant's code may have
taken the core's caches meanwhile. On the development VM such a cycle took 1.5 to 3
times its back-to-back time at the median and 2 to 4.5 times at the 99th percentile (the
bench's ``cycle_compute_*``). So, with a ``warm_up`` callable, the clock calls it once
after waking, in the spin before the deadline, when at least ``warm_min_us`` are left:
the rig runs a *rehearsal* there, the same cycle on a shadow loop with its own state
(:mod:`learig.plant_rt.rehearsal`). Then the real cycle runs the code the rehearsal has
just run. It is counted in ``warm_ups``. A rehearsal that is not done by the deadline
makes the cycle start late, and the wake-up latency shows it.

Background work (real time): the loop's process has work that is not the cycle's but
must be done in its thread, such as a sequence run writing the evidence (the MCAP writer
is not thread-safe, and another thread would take the interpreter lock from the
loop). Done between two ``advance`` calls, it stalls the loop: half a second of a run
took 21 ms to write, so the cycles due meanwhile all ran late. With a ``background``
callable the clock instead hands it the idle time of each period, before the sleep: it
is called with a monotonic time (ns) to return by, ``background_guard_us`` before the
spin, and is counted in ``idle_work``. Work done in small pieces then never meets a
deadline, and the warm-up in the spin makes up for the caches it took.
"""

from __future__ import annotations

import gc
import os
import struct
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager, suppress
from pathlib import Path

from learig.plant_rt.timing import CycleTiming


class VirtualClock:
    """Lockstep simulated time: as fast as the CPU allows, reproducible.

    Parameters
    ----------
    period : float
        Cycle period, s.
    """

    realtime = False
    last_wakeup_us = 0.0
    last_compute_us = 0.0

    def __init__(self, period: float = 1e-3) -> None:
        self.period = period
        self.cycle = 0
        self.timing = CycleTiming()

    @property
    def now(self) -> float:
        """Simulated time of the current cycle, s."""
        return self.cycle * self.period

    def wait(self) -> int:
        """Start the next cycle at once; returns the number of cycles to run (1)."""
        return 1

    def end_cycle(self) -> None:
        """Close the current cycle."""
        self.cycle += 1
        self.timing.counters.cycles += 1

    def start(self) -> None:
        """Nothing to align in virtual time."""


#: The real-time clock's default spin before each deadline, us: room for the warm-up
#: after a late wake-up (300 gave a lower compute p99 than 200 on the development VM).
DEFAULT_SPIN_US = 300.0


class RealtimeClock:
    """Wall-clock pacing with absolute deadlines.

    Parameters
    ----------
    period : float
        Cycle period, s (1 ms for 1 kHz).
    spin_us : float
        How long before the deadline to stop sleeping and spin, us. At the period
        or more the loop never sleeps (busy waiting): for a core of its own, where
        waking from idle would cost the cycle its caches.
    max_catch_up : int
        Most missed cycles run back to back before skipping (see module doc).
    warm_min_us : float
        The least time before the deadline, us, that starts a warm-up.
    background_guard_us : float
        How long before the spin background work must return, us: room for the piece
        of work it is in when its time is up.

    Attributes
    ----------
    warm_up : callable or None
        Called once after each sleep, in the spin before the deadline, when at least
        ``warm_min_us`` are left (see the module doc); ``None``: no warm-up.
    background : callable or None
        ``background(until_ns)``, called before each sleep with the monotonic time
        (ns) to return by, when that leaves it any time (see the module doc);
        ``None``: none.
    """

    realtime = True

    def __init__(self, period: float = 1e-3, spin_us: float = DEFAULT_SPIN_US,
                 max_catch_up: int = 100, warm_min_us: float = 100.0,
                 background_guard_us: float = 100.0) -> None:
        self.period = period
        self._period_ns = round(period * 1e9)
        self._spin_ns = int(spin_us * 1e3)
        self.max_catch_up = max_catch_up
        self.cycle = 0
        self.timing = CycleTiming()
        self._t0 = 0
        self._deadline = 0
        self._started = 0
        self.last_wakeup_us = 0.0
        self.last_compute_us = 0.0
        self.warm_up: Callable[[], object] | None = None
        self._warm_min_ns = round(warm_min_us * 1e3)
        self.background: Callable[[int], object] | None = None
        self._background_ns = self._spin_ns + round(background_guard_us * 1e3)
        self._due_left = 0  # cycles a wait() reported due that have not ended yet
        self._behind = False  # those cycles run behind (started a period late or more)

    @property
    def now(self) -> float:
        """Simulated time of the current cycle, s (locked to the wall clock)."""
        return self.cycle * self.period

    def start(self) -> None:
        """Align cycle 0 one period from now."""
        self._t0 = time.monotonic_ns() + self._period_ns
        self._deadline = self._t0

    def wait(self) -> int:
        """Wait for this cycle's deadline; returns how many cycles are due now (>= 1).

        When the caller ran fewer than the cycles due (a loop that stops at a chunk's
        end in the middle of catching up), the rest are due at once: no wait, and no
        wake-up or catch-up counted twice.
        """
        if self._due_left > 0:
            return self._due_left
        deadline = self._deadline
        now = time.monotonic_ns()
        c = self.timing.counters
        if self.background is not None and deadline - now > self._background_ns:
            self.background(deadline - self._background_ns)
            c.idle_work += 1
            now = time.monotonic_ns()
        if now < deadline:
            sleep_ns = deadline - now - self._spin_ns
            if sleep_ns > 0:
                time.sleep(sleep_ns / 1e9)
                if (self.warm_up is not None
                        and deadline - time.monotonic_ns() >= self._warm_min_ns):
                    self.warm_up()
                    if self.warm_up is not None:  # a warm-up that failed detached itself
                        c.warm_ups += 1
            while (now := time.monotonic_ns()) < deadline:
                pass
        self.last_wakeup_us = (now - deadline) / 1e3
        self.timing.wakeup.record(self.last_wakeup_us)
        self._started = now
        due = 1 + (now - deadline) // self._period_ns
        if due > 1 + self.max_catch_up:
            skipped = due - 1 - self.max_catch_up
            c.skipped_cycles += skipped
            self.cycle += skipped
            self._deadline += skipped * self._period_ns
            due = 1 + self.max_catch_up
        if due > 1:
            c.catch_up_cycles += due - 1
        self._due_left = int(due)
        self._behind = due > 1
        return int(due)

    def end_cycle(self) -> None:
        """Close the current cycle: record compute time and overrun."""
        end = time.monotonic_ns()
        self.last_compute_us = (end - self._started) / 1e3
        self.timing.compute.record(self.last_compute_us)
        if not self._behind:
            self.timing.compute_on_time.record(self.last_compute_us)
        self._deadline += self._period_ns
        self.cycle += 1
        self.timing.counters.cycles += 1
        if self._due_left > 0:
            self._due_left -= 1
            if self._due_left:  # the next one starts now, behind: how late, for its record
                self.last_wakeup_us = (end - self._deadline) / 1e3
        if end > self._deadline:
            self.timing.counters.overruns += 1
        self._started = end


def make_clock(kind: str, period: float = 1e-3,
               spin_us: float = DEFAULT_SPIN_US) -> VirtualClock | RealtimeClock:
    """A clock by name: ``"virtual"`` or ``"realtime"`` (which spins the last
    ``spin_us`` before each deadline)."""
    if kind == "virtual":
        return VirtualClock(period)
    if kind == "realtime":
        return RealtimeClock(period, spin_us=spin_us)
    raise ValueError(f"clock must be 'virtual' or 'realtime', not {kind!r}")


def rt_budget(root: str = "/proc/sys/kernel") -> float | None:
    """The share of each period the kernel lets real-time tasks run
    (``sched_rt_runtime_us / sched_rt_period_us``, 0.95 by default); None when
    unlimited (``sched_rt_runtime_us = -1``) or unreadable."""
    try:
        runtime = int(Path(root, "sched_rt_runtime_us").read_text(encoding="ascii"))
        period = int(Path(root, "sched_rt_period_us").read_text(encoding="ascii"))
    except (OSError, ValueError):
        return None
    return None if runtime < 0 or period <= 0 else runtime / period


def throttle_warning(spin_us: float, period: float, budget: float | None) -> str | None:
    """Why a loop that busy-waits ``spin_us`` of each ``period`` (s) at ``SCHED_FIFO`` will
    be throttled under a real-time ``budget`` (see :func:`rt_budget`), or None.

    The kernel stops a real-time task that used its budget for the rest of the
    budget's period (50 ms every second by default): a spin of 80 % of the budget
    or more leaves the cycle itself too little.
    """
    if budget is None or spin_us < 0.8 * budget * period * 1e6:
        return None
    return (f"the loop busy-waits {spin_us:g} us of every {period * 1e6:g} us at SCHED_FIFO, "
            f"and the kernel runs real-time tasks {100 * budget:g} % of each of its "
            "real-time periods (kernel.sched_rt_runtime_us / sched_rt_period_us), then "
            "stops them for the rest (by default 50 ms every second): set "
            "kernel.sched_rt_runtime_us=-1 (on an isolated core) or a shorter --spin-us")


#: The kernel's PM QoS file for the CPUs' idle exit latency: while a process holds it
#: open with a value written (an int32, us), no CPU idles in a state slower to leave.
CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"


class CpuLatencyRequest:
    """Keep every idle CPU in states it leaves within ``latency_us`` (PM QoS), while open.

    At 0 an idle CPU polls instead of halting (what ``cyclictest`` asks for). On
    a virtual machine a halted virtual CPU hands its physical core to other work,
    which takes the loop's caches: on the development VM the real-time loop's
    compute time had a median of 177 us without this request and 64 us with it
    (four-corner loop, 15 s runs, not pinned). The cost is power: idle CPUs keep
    spinning.

    Parameters
    ----------
    latency_us : int
        The most exit latency allowed, us.
    path : str
        The PM QoS device.

    Raises
    ------
    OSError
        When the device cannot be opened or written (no such device, no privilege).
    """

    def __init__(self, latency_us: int = 0, path: str = CPU_LATENCY_DEVICE) -> None:
        self.path = path
        self.latency_us = latency_us
        fd = os.open(path, os.O_WRONLY)
        try:
            os.write(fd, struct.pack("=i", latency_us))
        except OSError:
            os.close(fd)
            raise
        self._fd: int | None = fd

    @property
    def held(self) -> bool:
        """True until :meth:`close`."""
        return self._fd is not None

    def close(self) -> None:
        """Drop the request (the kernel forgets it when the file closes)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> CpuLatencyRequest:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# The request of realtime_setup() calls given no stack: held for the life of the process,
# like the scheduling policy they set.
_process_requests: list[CpuLatencyRequest] = []


def _hold_cpu_latency(stack: ExitStack | None, path: str) -> str | None:
    """Hold a 0 us CPU latency request in ``stack`` (None: for the process); the refusal."""
    if stack is None and any(r.held and r.path == path for r in _process_requests):
        return None
    try:
        request = CpuLatencyRequest(0, path)
    except OSError as err:
        return (f"CPU idle latency request refused ({path}: {err.strerror or err}); idle "
                "CPUs may halt, and the loop may wake with cold caches")
    if stack is None:
        _process_requests.append(request)
    else:
        stack.enter_context(request)
    return None


def default_loop_cpu() -> int | None:
    """The CPU a real-time loop is pinned to when none is named: the last one this
    process may run on, so that the recorder and Zenoh run on the others; None
    when there is only one."""
    try:
        cpus = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None
    return cpus[-1] if len(cpus) > 1 else None


def realtime_setup(priority: int = 80, cpu: int | None = None, *,
                   warn: bool = True, spin_us: float = 0.0,
                   period: float = 1e-3, stack: ExitStack | None = None,
                   latency_device: str = CPU_LATENCY_DEVICE) -> list[str]:
    """Ask the OS for real-time treatment; returns a message per thing refused.

    Tries ``SCHED_FIFO`` at ``priority``, ``mlockall`` (no page faults in the
    loop), a CPU idle latency of 0 (:class:`CpuLatencyRequest` on
    ``latency_device``, held in ``stack`` until it closes, or for the life of
    the process when ``stack`` is None) and pinning to ``cpu``. Each refusal
    (no privilege, no RT kernel, no such CPU or device) is a warning
    (``warn``: also issued as a ``RuntimeWarning``), not an error: the run
    still measures and reports its timing. So is a busy wait (``spin_us`` of
    each ``period``, s) that the kernel's real-time budget will throttle
    (:func:`throttle_warning`).

    The policy is set with ``SCHED_RESET_ON_FORK``: processes started afterwards
    (the recorder with its Zenoh threads, monitors, tools) run at normal
    priority, so none of them can hold the loop's CPU at the loop's priority.

    With a ``stack``, closing it also gives back the scheduling policy, the CPU
    affinity and the memory locks as they were (a rig in a longer process, a
    test session, leaves it as it found it).
    """
    refused: list[str] = []
    if stack is not None:
        stack.callback(_restore, os.sched_getscheduler(0), os.sched_getparam(0),
                       os.sched_getaffinity(0), _locked_kb() > 0)
    try:
        # Reset on fork: the processes the rig starts (the recorder and its Zenoh threads,
        # monitors) must not share the loop's priority, or they could hold its CPU.
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK,
                              os.sched_param(priority))
    except (AttributeError, ValueError, OSError) as err:
        refused.append(f"SCHED_FIFO {priority} refused ({err}); running SCHED_OTHER")
    else:
        throttled = throttle_warning(spin_us, period, rt_budget())
        if throttled is not None:
            refused.append(throttled)
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        if libc.mlockall(3) != 0:  # MCL_CURRENT | MCL_FUTURE
            refused.append(f"mlockall refused (errno {ctypes.get_errno()}); pages may fault")
    except OSError as err:
        refused.append(f"mlockall unavailable ({err})")
    latency = _hold_cpu_latency(stack, latency_device)
    if latency is not None:
        refused.append(latency)
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
        except (AttributeError, OSError) as err:
            refused.append(f"CPU affinity {cpu} refused ({err})")
    if warn:
        for msg in refused:
            warnings.warn(msg, RuntimeWarning, stacklevel=2)
    return refused


def _locked_kb() -> int:
    """The process's locked memory, kB (``VmLck``; 0 when unreadable)."""
    try:
        for line in Path("/proc/self/status").read_text(encoding="ascii").splitlines():
            if line.startswith("VmLck:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return 0


def _restore(policy: int, param: os.sched_param, cpus: set[int], was_locked: bool) -> None:
    """Give back what :func:`realtime_setup` changed (each part as far as allowed)."""
    import ctypes

    if not was_locked:  # memory locked before (an earlier set-up) stays locked
        with suppress(OSError):
            ctypes.CDLL("libc.so.6").munlockall()
    with suppress(OSError):
        os.sched_setaffinity(0, cpus)
    with suppress(OSError):
        os.sched_setscheduler(0, policy, param)


@contextmanager
def no_gc() -> Iterator[None]:
    """Run the loop without the cyclic garbage collector (no collection pauses).

    Objects made before are frozen out of future collections; reference
    counting still frees short-lived objects at once. The collector is back on
    afterwards.
    """
    gc.collect()
    gc.freeze()
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
        gc.unfreeze()
