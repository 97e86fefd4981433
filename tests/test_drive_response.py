"""The emulated drive's force response over the bus: delay, bandwidth, limits, controller."""

from __future__ import annotations

import math
import random
from collections import deque

import numpy as np
import pytest

from learig.drivers.emulated import CORNERS, DriveConfig, DriveState, EmulatedDrive, RigMode
from learig.drivers.harness import LockstepHarness
from learig.drivers.rigside import corner_map, rig_control_values
from learig.drivers.thermal import ThermalParams

from . import reference


@pytest.fixture(scope="module")
def drive_gains(params):
    from learig.drivers.emulated import default_gains

    return default_gains(params)


def force_test(setpoint=0.0):
    return rig_control_values(RigMode.FORCE_TEST, True, setpoints=corner_map(setpoint))


def activate(h, rig_values):
    h.rig_values = rig_values
    for _ in range(200):
        if h.step().state == DriveState.ACTIVE:
            return
    raise AssertionError(f"drive did not activate: {h.drive.state.name} {h.drive.faults!r}")


@pytest.mark.parametrize("step_force", [1000.0, -3000.0])
def test_step_response_shows_the_configured_delay_and_bandwidth(params, drive_gains,
                                                                 step_force):
    act = params.actuator
    drive = EmulatedDrive(params, drive_gains)
    dt = drive.config.dt
    every = drive.db["RigControl"].every(dt)
    with LockstepHarness(drive) as h:
        activate(h, force_test(0.0))
        for _ in range(20):
            h.step()
        h.rig_values = force_test(step_force)
        k0 = h.k
        k_s = -(-k0 // every) * every  # the step of the next RigControl frame
        samples = h.run(80)
    t_s = k_s * dt  # the setpoint enters the LEA at the start of this step
    assert samples[k_s - k0].command["FL"] == step_force
    assert all(s.command["FL"] == 0.0 for s in samples[:k_s - k0])
    # the force as the plant sees it: decoded from ForceDemand frames on the bus
    t = np.array([s.t + dt for s in samples])  # each frame carries the force after its step
    f = np.array([s.bus_force["ForceActual_FL"] for s in samples])
    assert all(s.bus_force is not None for s in samples)

    # measured: fit ln(1 - F/F0) = -(t - t_s - Td) / tau over the 5..95 % part
    y = f / step_force
    sel = (y > 0.05) & (y < 0.95)
    slope, icpt = np.polyfit(t[sel], np.log(1.0 - y[sel]), 1)
    tau = -1.0 / slope
    delay = icpt * tau - t_s
    assert delay == pytest.approx(act.delay, abs=0.2e-3)
    assert 1.0 / (2 * math.pi * tau) == pytest.approx(act.bandwidth, rel=0.02)
    # and the closed form, sample by sample: a pure delay of n whole samples, then the
    # first-order lag's step response 1 - exp(-t / tau), tau = 1 / (2 pi f_bw)
    n = round(act.delay / dt)
    tau_bw = 1.0 / (2.0 * math.pi * act.bandwidth)
    after = np.maximum(t - t_s - n * dt, 0.0)
    closed = step_force * (1.0 - np.exp(-after / tau_bw))
    assert np.max(np.abs(f - closed)) <= 0.5  # the signal's resolution
    assert np.all(f[t - t_s <= n * dt + 1e-9] == 0.0)  # nothing before the delay


def test_force_never_exceeds_the_peak_limit(params, drive_gains):
    drive = EmulatedDrive(params, drive_gains)
    with LockstepHarness(drive) as h:
        activate(h, force_test(0.0))
        h.rig_values = force_test(9000.0)
        samples = h.run(60)
        h.rig_values = force_test(-9000.0)
        samples += h.run(60)
    peak = params.actuator.peak_force
    assert max(abs(s.command[c]) for s in samples for c in CORNERS) == peak
    assert max(abs(s.force[c]) for s in samples for c in CORNERS) <= peak
    assert max(abs(s.bus_force[f"ForceActual_{c}"]) for s in samples for c in CORNERS) <= peak
    assert samples[59].force["FL"] == pytest.approx(peak, rel=1e-3)


class _RideReference:
    """The ride law of one corner from its documented equations (RideGain's ``K`` layout,
    :func:`learig.calibration.lqr.delayed_plant`'s state): ``u = -K z`` on ``z = [x1..x4,
    actual force, the commands in flight newest first, q]``, clamped to the peak force;
    the clamped command joins the history; ``q[k+1] = a q[k] + (1 - a) x2[k]``,
    ``a = exp(-2 pi f_level dt)``."""

    def __init__(self, gain, peak_force: float) -> None:
        self.k = [float(v) for v in gain.K]
        self.peak = peak_force
        self.history = deque([0.0] * gain.n_delay)  # newest first
        self.levelled = gain.level_hz > 0
        self.a = math.exp(-2.0 * math.pi * gain.level_hz * gain.dt)
        self.q = 0.0

    def update(self, x, actual_force: float) -> float:
        z = [*x, actual_force, *self.history, *([self.q] if self.levelled else [])]
        u = reference.clamp(-sum(k * v for k, v in zip(self.k, z, strict=True)), self.peak)
        self.history.appendleft(u)
        self.history.pop()
        if self.levelled:
            self.q = self.a * self.q + (1.0 - self.a) * x[1]
        return u


def test_ride_mode_runs_the_lqr_controller_per_corner(params, drive_gains):
    """Command and force equal plain-Python references of the ride law and the LEA
    (clamp, delay, lag) fed the same states, clamp included."""
    act = params.actuator
    drive = EmulatedDrive(params, drive_gains)
    dt = drive.config.dt
    rng = random.Random(4)
    # states exactly representable in the DBC's resolution (5 um, 0.25 mm/s)
    def state():
        return {c: (rng.randint(-2000, 2000) * 5e-6, rng.randint(-10000, 10000) * 5e-6,
                    rng.randint(-8000, 8000) * 2.5e-4, rng.randint(-4000, 4000) * 2.5e-4)
                for c in CORNERS}

    with LockstepHarness(drive) as h:
        activate(h, rig_control_values(RigMode.RIDE, True))
        ref = {c: _RideReference(drive_gains["front" if c[0] == "F" else "rear"],
                                 act.peak_force) for c in CORNERS}
        lea = {c: reference.Lea(act.delay, act.bandwidth, act.peak_force, dt)
               for c in CORNERS}
        # the drive ran its first active step with zero states, do the same
        f_ref = {}
        for c in CORNERS:
            u = ref[c].update((0.0, 0.0, 0.0, 0.0), 0.0)
            f_ref[c] = lea[c].step(u)
        assert drive.force == pytest.approx(f_ref)
        saturated = 0
        for _ in range(300):
            x = state()
            s = h.step(x)
            for c in CORNERS:
                u = ref[c].update(x[c], f_ref[c])
                f_ref[c] = lea[c].step(u)
                assert s.command[c] == pytest.approx(u, abs=1e-6)
                assert s.force[c] == pytest.approx(f_ref[c], abs=1e-6)
                assert abs(s.force[c]) <= act.peak_force
                saturated += abs(u) == act.peak_force
        assert saturated > 0  # the clamp was exercised


def test_thermal_derating_bounds_temperature_and_force(params, drive_gains):
    thermal = ThermalParams(time_constant=0.2)  # fast, so a second shows the equilibrium
    drive = EmulatedDrive(params, drive_gains, DriveConfig(thermal=thermal))
    act = params.actuator
    with LockstepHarness(drive) as h:
        activate(h, force_test(0.0))
        h.rig_values = force_test(5000.0)
        samples = h.run(1500)
        status = h.rig.status
    temps = [t.temperature for t in drive.thermal.values()]
    assert max(temps) <= thermal.derate_end
    assert max(temps) > thermal.derate_start  # it did derate
    lim = drive.limit["FL"]
    # The equilibrium in closed form (learig.drivers.thermal's docstring): the steady rise
    # is (derate_start - ambient) (F / F_rms)^2, the limit is linear in the temperature
    # between derate_start and derate_end, and the force sits at the limit.
    rms, peak = act.rms_force_rating, act.peak_force
    rise = thermal.derate_start - thermal.ambient
    c = rise * (peak - rms) / (thermal.derate_end - thermal.derate_start)
    a2 = c / rms**2  # a2 F^2 + F - (peak + c) = 0
    f_eq = (math.sqrt(1.0 + 4.0 * a2 * (peak + c)) - 1.0) / (2.0 * a2)
    t_eq = thermal.ambient + rise * (f_eq / rms) ** 2
    assert lim == pytest.approx(f_eq, rel=1e-3)
    assert temps[0] == pytest.approx(t_eq, abs=0.05)
    assert rms < lim < 0.5 * peak
    assert samples[-1].force["FL"] == pytest.approx(f_eq, rel=1e-3)
    assert all(abs(s.force[c]) <= peak for s in samples for c in CORNERS)
    assert status["Derate_FL"] == 1
    assert status["ForceLimit_FL"] == pytest.approx(f_eq, abs=1.0)
    assert status["WindingTemp_FL"] == pytest.approx(t_eq, abs=0.5)
    assert status["PhaseCurrent_FL"] == pytest.approx(lim / act.force_constant, rel=0.02)


def test_passive_mode_regenerates(params, drive_gains):
    """Damping force against the stroke: the DC-link power is negative (regeneration)."""
    drive = EmulatedDrive(params, drive_gains)
    act = params.actuator
    x = dict.fromkeys(CORNERS, (0.0, 0.0, -0.25, 0.25))  # strut extending at 0.5 m/s
    with LockstepHarness(drive) as h:
        h.rig_values = rig_control_values(RigMode.PASSIVE, True)
        for _ in range(200):
            h.step(x)
        status = h.rig.status
    f = -drive.config.passive_damping * 0.5  # the damper's force on a 0.5 m/s stroke
    assert drive.force["FL"] == pytest.approx(f, rel=1e-3)
    p = reference.electrical_power(f, 0.5, act.force_constant, act.winding_resistance)
    assert p < 0
    assert drive.power["FL"] == pytest.approx(p, rel=1e-3)
    assert status["DcLinkPower_FL"] == pytest.approx(p, abs=1.0)


def test_ride_mode_adds_open_loop_roll_control(params, drive_gains):
    """Lateral acceleration and RollCancellation from the bus give eq 11's forces."""
    drive = EmulatedDrive(params, drive_gains)
    g = drive.roll_gain
    ay = 4.0  # m/s^2, a left turn
    with LockstepHarness(drive) as h:
        h.body_values = {"LatAccel": ay}
        activate(h, rig_control_values(RigMode.RIDE, True, roll_cancellation=50.0))
        samples = h.run(100)
        u = samples[-1].command
        assert u["FL"] == pytest.approx(-0.5 * g.front * ay, abs=1.0)
        assert u["FR"] == pytest.approx(0.5 * g.front * ay, abs=1.0)
        assert u["RL"] == pytest.approx(-0.5 * g.rear * ay, abs=1.0)
        assert u["RR"] == pytest.approx(0.5 * g.rear * ay, abs=1.0)
        # the roll input goes stale: no roll force from old data
        h.body_values = None
        samples = h.run(100)
        assert all(abs(v) < 1.0 for v in samples[-1].command.values())
