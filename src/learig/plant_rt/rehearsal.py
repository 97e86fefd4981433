"""The cycle's rehearsal: a shadow plant loop run just before each real-time deadline.

A real-time cycle that follows a sleep finds the caches cold. Its code (the
interpreter's paths, the compiled kernels, the bus and codec objects' types) was
evicted while the CPU idled or, on a shared machine, while another tenant ran on
the core. On the development VM such a cycle ran 1.5 to 3 times slower than back
to back at the median, and 2 to 4.5 times at the 99th percentile. A shadow rig's
cycle run just before the deadline took most of that away: the code a cycle runs
is the same for any state.

So a :class:`Rehearsal` holds a second, complete loop: its own vehicle model,
emulated drive, supervisor, a private in-process bus and its own sample ring.
It runs one cycle of that loop each time the real-time clock calls it, in the
spin before the deadline (:attr:`learig.plant_rt.clock.RealtimeClock.warm_up`).
It shares no state with the real loop; its frames go to its private bus and its
records to its own ring, where they are discarded. A rehearsal that fails is
switched off, with a warning, and the run goes on without it.
"""

from __future__ import annotations

import logging

from learig.plant_rt.clock import RealtimeClock
from learig.plant_rt.loop import PlantLoop
from learig.plant_rt.ring import SampleRing

log = logging.getLogger(__name__)

#: Where the shadow's own events go (its drive's faults): nowhere. They are not the
#: rig's, and a test engineer reading the log must not mistake them for it.
SHADOW_LOG = logging.getLogger(f"{__name__}.shadow")
SHADOW_LOG.disabled = True


class Rehearsal:
    """Run one cycle of a shadow loop per call (the real-time clock's warm-up).

    Parameters
    ----------
    loop : PlantLoop
        The shadow loop, on a virtual clock and a private bus.
    ring : SampleRing
        The shadow loop's ring; its records are discarded.

    Attributes
    ----------
    cycles : int
        Rehearsed cycles.
    error : Exception or None
        Why the rehearsal stopped (``None``: it runs).
    """

    def __init__(self, loop: PlantLoop, ring: SampleRing) -> None:
        self.loop = loop
        self.ring = ring
        self.cycles = 0
        self.error: Exception | None = None
        self._run_cycle = loop.run_cycle
        self._end_cycle = loop.clock.end_cycle
        self._discard_every = max(1, ring.capacity // 2)
        self._clock: RealtimeClock | None = None

    def attach(self, clock: RealtimeClock) -> None:
        """Be ``clock``'s warm-up (until a rehearsal fails)."""
        self._clock = clock
        clock.warm_up = self

    def __call__(self) -> None:
        """Rehearse one cycle (a no-op once it has failed)."""
        if self.error is not None:
            return
        try:
            self._run_cycle()
            self._end_cycle()
        except Exception as err:  # a warm-up must never stop the real loop
            self.error = err
            if self._clock is not None:
                self._clock.warm_up = None
            log.warning("cycle rehearsal stopped after %d cycles: %s: %s; the loop runs on "
                        "without its warm-up", self.cycles, type(err).__name__, err)
            return
        self.cycles += 1
        if self.cycles % self._discard_every == 0:
            self.ring.discard()
