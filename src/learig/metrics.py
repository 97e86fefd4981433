"""Ride and actuator metrics, shared by the paper tools, checks and reports.

I/O-free and dependent on NumPy/SciPy only, so every part may use it.
Includes the ISO 2631-1:1997 frequency weighting ``Wk`` (vertical, seated),
built from the standard's filter definition (Annex A): band limiting
(0.4 Hz high-pass, 100 Hz low-pass, Butterworth), the acceleration-velocity
transition (f3 = f4 = 12.5 Hz, Q4 = 0.63) and the upward step (f5 = 2.37 Hz,
Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

Array = NDArray[np.float64]

# ISO 2631-1:1997 Table A.2, weighting Wk.
_WK = {"f1": 0.4, "f2": 100.0, "f3": 12.5, "f4": 12.5, "Q4": 0.63,
       "f5": 2.37, "Q5": 0.91, "f6": 3.35, "Q6": 0.91}


def rms(x: ArrayLike) -> float:
    """Root mean square of ``x`` (same unit as ``x``)."""
    a = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(a * a))) if a.size else math.nan


def peak(x: ArrayLike) -> float:
    """Largest absolute value of ``x``."""
    a = np.asarray(x, dtype=float)
    return float(np.max(np.abs(a))) if a.size else math.nan


def fraction_above(x: ArrayLike, threshold: float) -> float:
    """Fraction of samples with ``|x| > threshold`` (Figure 5 of the paper)."""
    a = np.asarray(x, dtype=float)
    return float(np.mean(np.abs(a) > threshold)) if a.size else math.nan


def _wk_analog() -> tuple[list[complex], list[complex], float]:
    """Zeros, poles and gain of the analog Wk weighting (rad/s)."""
    w = {k: 2 * math.pi * v for k, v in _WK.items() if k.startswith("f")}
    q1 = 1 / math.sqrt(2)

    def quad(w0: float, q: float) -> list[complex]:
        return list(np.roots([1.0, w0 / q, w0 * w0]))

    # High-pass s^2/(s^2 + w1 s/Q + w1^2): two zeros at 0.
    zeros: list[complex] = [0j, 0j]
    poles = quad(w["f1"], q1)
    gain = 1.0
    # Low-pass w2^2/(s^2 + w2 s/Q + w2^2).
    poles += quad(w["f2"], q1)
    gain *= w["f2"] ** 2
    # Transition (1 + s/w3)/(1 + s/(Q4 w4) + s^2/w4^2) = w4^2/w3 (s + w3)/(s^2 + ...).
    zeros.append(complex(-w["f3"]))
    poles += quad(w["f4"], _WK["Q4"])
    gain *= w["f4"] ** 2 / w["f3"]
    # Upward step (s^2 + w5 s/Q5 + w5^2)/(s^2 + w6 s/Q6 + w6^2): 0.5 below, 1 above.
    zeros += quad(w["f5"], _WK["Q5"])
    poles += quad(w["f6"], _WK["Q6"])
    return zeros, poles, gain


def wk_gain(frequency: ArrayLike) -> Array:
    """Magnitude of the analog ISO 2631-1 ``Wk`` weighting at ``frequency`` (Hz)."""
    z, p, k = _wk_analog()
    _, h = signal.freqs_zpk(z, p, k, worN=2 * np.pi * np.asarray(frequency, dtype=float))
    return np.abs(h)


@lru_cache(maxsize=8)
def wk_sos(fs: float) -> Array:
    """Digital ``Wk`` filter (second-order sections) for sample rate ``fs`` (Hz).

    Plain bilinear transform of the analog filter; at ``fs = 1 kHz`` it is
    within 2 % of the analog weighting up to 50 Hz, past the range that
    matters for ride (0.5 to 80 Hz, falling fast above 20 Hz).
    """
    z, p, k = _wk_analog()
    zd, pd, kd = signal.bilinear_zpk(z, p, k, fs)
    return signal.zpk2sos(zd, pd, kd)


def weighted(accel: ArrayLike, fs: float) -> Array:
    """Vertical acceleration (m/s^2) weighted by ``Wk`` at sample rate ``fs``."""
    return signal.sosfilt(wk_sos(float(fs)), np.asarray(accel, dtype=float))


def wk_rms(accel: ArrayLike, fs: float) -> float:
    """ISO 2631-1 frequency-weighted RMS acceleration ``a_w``, m/s^2."""
    return rms(weighted(accel, fs))


def vdv(accel: ArrayLike, fs: float) -> float:
    """ISO 2631-1 vibration dose value ``(∫ a_w^4 dt)^(1/4)``, m/s^1.75."""
    aw = weighted(accel, fs)
    return float((np.sum(aw**4) / fs) ** 0.25)
