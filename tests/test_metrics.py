"""Ride metrics and the ISO 2631-1 Wk weighting."""

from __future__ import annotations

import numpy as np
import pytest

from learig import metrics

# ISO 2631-1:1997 Table 3, Wk weighting factors.
ISO_WK = {0.5: 0.418, 1.0: 0.482, 2.0: 0.531, 4.0: 0.967, 6.3: 1.054, 8.0: 1.036,
          12.5: 0.902, 16.0: 0.768, 31.5: 0.405, 63.0: 0.186}


@pytest.mark.parametrize(("f", "w"), sorted(ISO_WK.items()))
def test_wk_matches_iso_table(f, w):
    assert metrics.wk_gain([f])[0] == pytest.approx(w, rel=0.02)


def test_digital_wk_follows_analog_at_1khz():
    fs = 1000.0
    t = np.arange(int(60 * fs)) / fs
    for f in (1.0, 5.0, 20.0):
        a = np.sin(2 * np.pi * f * t)
        aw = metrics.weighted(a, fs)[int(10 * fs):]
        assert np.sqrt(2) * metrics.rms(aw) == pytest.approx(metrics.wk_gain([f])[0], rel=0.02)


def test_vdv_of_a_sine_closed_form():
    fs, f, amp, T = 1000.0, 5.0, 2.0, 40.0
    t = np.arange(int(T * fs)) / fs
    a = amp * np.sin(2 * np.pi * f * t)
    w = metrics.wk_gain([f])[0]
    # integral of sin^4 over T is 3T/8.
    assert metrics.vdv(a, fs) == pytest.approx(w * amp * (3 * T / 8) ** 0.25, rel=0.03)


def test_basic_statistics():
    x = np.array([3.0, -4.0, 0.0, 1.0])
    assert metrics.rms(x) == pytest.approx(np.sqrt(26 / 4))
    assert metrics.peak(x) == 4.0
    assert metrics.fraction_above(x, 2.0) == 0.5
    assert np.isnan(metrics.rms([]))
