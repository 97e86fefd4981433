"""A small synthetic run written through the public evidence API.

It is the reference for how the plant loop and the sequence runner call the
writer (and what the tests and the README screenshot use): two steps, passive
then active, with plant cycles, raw CAN frames, decoded signals, drive status,
sequence events, rig timing, judged measurements and the run result. The
numbers are made up (sinusoids and seeded noise), not physics.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from learig.logs.results import (
    Measurement,
    RigHealth,
    RunResult,
    at_most,
    in_range,
    record_only,
    step_from,
    within_pct,
)
from learig.logs.writer import EvidenceWriter

#: Plant-cycle fields of the example (units in the names).
PLANT_FIELDS = ("t_s", "body_accel_mps2", "x1_m", "x2_m", "force_N", "roll_deg")


def write_example(path: str | Path, *, step_s: float = 2.0, rate_hz: float = 1000.0,
                  seed: int = 1, peak_limit_N: float = 5000.0, overruns: int = 0,
                  flush_interval_s: float = 0.5) -> RunResult:
    """Write a two-step (passive, active) example evidence file and return its result.

    Parameters
    ----------
    path : str or Path
        Evidence file to create.
    step_s : float
        Duration of each step, s.
    rate_hz : float
        Plant cycle rate, Hz.
    seed : int
        Noise seed.
    peak_limit_N : float
        Limit of the peak-force check (a low one makes the run FAIL).
    overruns : int
        Overruns reported in the rig health (any makes the run an ERROR).
    flush_interval_s : float
        The writer's flush interval, s.

    Returns
    -------
    RunResult
        The result that was written.
    """
    rng = np.random.default_rng(seed)
    n = int(step_s * rate_hz)
    dt_ns = int(1e9 / rate_hz)
    meta = {"seed": seed, "clock": "virtual", "sequence": "example", "dut": "synthetic"}
    steps = []
    with EvidenceWriter(path, metadata=meta, flush_interval_s=flush_interval_s) as ev:
        ev.add_attachment("sequence.yaml", "name: example\nsteps: [passive, active]\n")
        ev.add_attachment("vehicle.yaml", "sprung_mass_kg: 1850\n")
        plant = ev.add_record_channel("/plant/cycle", PLANT_FIELDS,
                                      plot=["body_accel_mps2", "force_N"])
        sig = ev.add_record_channel("/can/signals/LEA_Status_FL",
                                    {"force_N": "number", "alive": "integer", "e2e_ok": "boolean"})
        rms_passive = 1.0
        for j, (name, gain, force_gain) in enumerate((("passive", 1.0, 0.0),
                                                      ("active", 0.62, 1.0))):
            t0 = j * n
            ev.write_event(t0 * dt_ns, "step_start", name, f"{name} ride", mode=name)
            acc = np.empty(n)
            force = np.empty(n)
            for k in range(n):
                t_ns = (t0 + k) * dt_ns
                t = t_ns * 1e-9
                a = gain * (math.sin(2 * math.pi * 1.3 * t) + 0.4 * rng.standard_normal())
                f = force_gain * (400.0 * math.sin(2 * math.pi * 1.3 * t)
                                  + 150.0 * rng.standard_normal())
                acc[k], force[k] = a, f
                roll = 0.5 * (1 - math.exp(-(t - t0 / rate_hz) / 0.3)) * (1.0 - 0.8 * j)
                ev.write_record(plant, t_ns, (t, a, 1e-3 * a, 2e-3 * a, f, roll))
                ev.write_can(t_ns, 0x110, int(f).to_bytes(4, "little", signed=True) + bytes(4),
                             direction="tx", bus="virtual")
                ev.write_can(t_ns, 0x120, bytes([k & 15, 0, 0, 0, 0, 0, 0, 0]),
                             direction="rx", bus="virtual")
                if k % 10 == 0:
                    ev.write_record(sig, t_ns, (f, k & 15, True))
                    ev.write_drive_status(t_ns, "FL", "ENABLED" if force_gain else "PASSIVE",
                                          force_N=f, current_A=f / 80.0, temperature_C=40.0)
            t_end = (t0 + n) * dt_ns
            rms = float(np.sqrt(np.mean(acc**2)))
            if name == "passive":
                rms_passive = rms
                ms = [Measurement("body_accel_rms", "m/s^2", record_only(), rms,
                                  "passive reference")]
            else:
                ms = [
                    Measurement("body_accel_rms_ratio", "1", within_pct(0.62, 10.0,
                                                                        marginal_pct=5.0),
                                rms / rms_passive, "active / passive RMS body acceleration"),
                    Measurement("force_rms", "N", in_range(100.0, 2000.0),
                                float(np.sqrt(np.mean(force**2))), "RMS actuator force"),
                    Measurement("force_peak", "N",
                                at_most(peak_limit_N, marginal=0.9 * peak_limit_N),
                                float(np.max(np.abs(force))), "peak actuator force"),
                ]
            window = (t0 / rate_hz, (t0 + n) / rate_hz)
            ms = [Measurement(m.name, m.unit, m.validator, m.value, m.description,
                              window_s=window) for m in ms]
            step = step_from(name, ms, kind="ride", start_s=window[0], end_s=window[1])
            ev.write_event(t_end, "step_end", name, f"{name} done")
            ev.write_step(t_end, step)
            steps.append(step)
        edges = [0.0, 50.0, 100.0, 150.0, 200.0, 250.0, 300.0]
        ev.write_timing(2 * n * dt_ns, "compute", "us", edges, [1200, 2400, 300, 80, 15, 5],
                        count=4000, max=280.0, p99=160.0, budget=250.0, overruns=overruns)
        result = RunResult("example", tuple(steps),
                           RigHealth(cycles=2 * n, overruns=overruns, max_compute_us=280.0),
                           run_id=f"example-{seed}", started_utc="2026-01-01T00:00:00Z",
                           duration_s=2 * step_s, info={"seed": seed, "clock": "virtual"})
        ev.write_result(result)
    return result
