"""ISO 8608 road synthesis, filtering, import and export."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from learig.errors import ParameterError
from learig.plant_rt.physics import road
from learig.plant_rt.road_io import read_csv, write_csv


@pytest.fixture(scope="module")
def class_b():
    return road.synthesize("B", 5000.0, seed=3)


def test_class_b_psd_within_20pct_of_iso_in_octave_bands(class_b):
    for track in (class_b.left, class_b.right):
        n, psd = road.spatial_psd(track, class_b.dx)
        for lo, centre, hi in road.octave_bands(0.05, 2.0):
            band = (n >= lo) & (n < hi)
            measured = np.trapezoid(psd[band], n[band]) / (n[band][-1] - n[band][0])
            expected = np.trapezoid(road.iso8608_psd(n[band], "B"), n[band]) / (
                n[band][-1] - n[band][0]
            )
            assert measured == pytest.approx(expected, rel=0.20), f"band {centre:.3f} cycles/m"


def test_classes_scale_by_four():
    assert road.iso8608_gd_n0("A") == pytest.approx(16e-6)
    assert road.iso8608_gd_n0("B") == pytest.approx(64e-6)
    assert road.iso8608_gd_n0("h") == pytest.approx(16e-6 * 4**7)
    with pytest.raises(ParameterError, match="not an ISO 8608 class"):
        road.iso8608_gd_n0("Z")


def test_seeded_reproducible_zero_mean_sampled_at_0p2m():
    a = road.synthesize("C", 500.0, seed=7)
    b = road.synthesize("C", 500.0, seed=7)
    c = road.synthesize("C", 500.0, seed=8)
    assert a.dx == 0.2 and a.left.size == 2501
    assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
    assert not np.allclose(a.left, c.left)
    assert abs(a.left.mean()) < 1e-12 and abs(a.right.mean()) < 1e-12


def test_highpass_removes_long_waves_only():
    x = np.arange(20000) * 0.2
    long_wave = 0.05 * np.sin(2 * np.pi * x / 500.0)  # 0.002 cycles/m
    short_wave = 0.002 * np.sin(2 * np.pi * x / 5.0)  # 0.2 cycles/m
    out = road.highpass(long_wave + short_wave + 0.3, 0.2, road.DEFAULT_HIGHPASS)
    mid = slice(2000, -2000)
    assert np.std(out[mid] - short_wave[mid]) < 0.05 * np.std(short_wave)


def test_tracks_coherent_at_long_waves_not_short(class_b):
    from scipy import signal

    n, coh = signal.coherence(class_b.left, class_b.right, fs=1 / class_b.dx, nperseg=1024)
    assert coh[(n > 0.02) & (n < 0.06)].mean() > 0.6
    assert coh[(n > 1.0) & (n < 2.0)].mean() < 0.2
    same = road.synthesize("B", 200.0, seed=1, coherence_length=math.inf)
    assert np.allclose(same.left, same.right)


def test_road_velocity_is_white_with_iso_intensity():
    prof = road.synthesize("B", 5000.0, seed=2, highpass_cutoff=0.0)
    speed, dt = 20.0, 1e-3
    v = road.wheel_velocity_input(prof.left, prof.dx, speed, dt, int(prof.length / speed / dt))
    # Band-limited by the 0.2 m grid: within 20 Hz the one-sided PSD is 2 W.
    from scipy import signal

    f, p = signal.welch(v, fs=1 / dt, nperseg=4096)
    band = (f > 1.0) & (f < 20.0)
    assert p[band].mean() == pytest.approx(2 * road.white_velocity_intensity("B", speed), rel=0.1)


def test_wheel_input_integrates_back_to_profile():
    prof = road.synthesize("D", 100.0, seed=1)
    dt, speed = 1e-3, 10.0
    n = int(prof.length / speed / dt)
    v = road.wheel_velocity_input(prof.left, prof.dx, speed, dt, n)
    z = prof.left[0] + np.cumsum(v) * dt
    expected = np.interp(speed * dt * np.arange(1, n + 1), prof.distance, prof.left)
    assert np.allclose(z, expected, atol=1e-12)


def test_csv_round_trip_and_import(tmp_path):
    prof = road.synthesize("B", 300.0, seed=5)
    path = tmp_path / "road.csv"
    write_csv(prof, path)
    back = read_csv(path, highpass_cutoff=0.0)
    assert back.dx == prof.dx
    assert np.allclose(back.left, prof.left - prof.left.mean(), atol=1e-6)
    assert np.allclose(back.right, prof.right - prof.right.mean(), atol=1e-6)


def test_csv_measured_single_track_resampled(tmp_path):
    s = np.sort(np.random.default_rng(0).uniform(0, 200, 900))
    z = 0.01 * np.sin(2 * np.pi * s / 7.0) + 0.001 * s  # a slope the filter removes
    path = tmp_path / "measured.csv"
    path.write_text("# measured\ndistance_m,elevation_m\n" +
                    "".join(f"{a},{b}\n" for a, b in zip(s, z, strict=True)))
    prof = read_csv(path)
    assert prof.dx == 0.2
    assert np.array_equal(prof.left, prof.right)
    assert abs(np.polyfit(prof.distance, prof.left, 1)[0]) < 1e-4


@pytest.mark.parametrize(
    ("content", "field", "reason"),
    [
        ("distance_m,elevation_m\n0,0\n1,x\n", "elevation_m", "not a number"),
        ("d,elevation_m\n0,0\n", "distance_m", "missing column"),
        ("distance_m,height\n0,0\n", "elevation_m", "need elevation_m"),
        ("distance_m,elevation_m\n" + "".join(f"{i % 10},0\n" for i in range(30)),
         "distance_m", "not strictly increasing"),
    ],
)
def test_bad_csv_names_file_field_reason(tmp_path, content, field, reason):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(ParameterError) as exc:
        read_csv(path)
    assert "bad.csv" in str(exc.value) and field in str(exc.value) and reason in str(exc.value)


def test_cli_road_export(tmp_path):
    out = tmp_path / "road.csv"
    subprocess.run(
        [sys.executable, "-m", "learig", "road", "--class", "B", "--length", "2000",
         "--seed", "1", "--out", str(out)],
        check=True, capture_output=True,
    )
    lines = out.read_text().splitlines()
    assert lines[1] == "distance_m,left_m,right_m"
    assert len(lines) == 2 + 10001
    back = read_csv(out, highpass_cutoff=0.0)
    ref = road.synthesize("B", 2000, 1)
    assert np.allclose(back.left, ref.left, atol=1e-6)
