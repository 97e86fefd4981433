"""ISO 8608 road profiles: synthesis, filtering, spectra and wheel inputs.

ISO 8608 gives the one-sided displacement PSD of a road as

.. math:: G_d(n) = G_d(n_0) (n / n_0)^{-w}, \\quad n_0 = 0.1 \\text{ cycles/m}

with the class fixing :math:`G_d(n_0)` (geometric mean of the class band) and
:math:`w = 2`. With ``w = 2`` the road's vertical *velocity* seen by a wheel at
speed ``V`` is white, with one-sided PSD :math:`4 \\pi^2 n_0^2 G_d(n_0) V`
(see :func:`white_velocity_intensity`), which is why the quarter car's
covariances come from a Lyapunov equation.

Profiles are synthesized by the spectral method: each spatial frequency bin
gets the amplitude its PSD asks for and a random phase from a seeded
generator, so a seed reproduces a road bit for bit. The profile is then made
zero-mean and high-pass filtered below body bounce like the paper's measured
road (section 3). Left and right tracks share their long waves: their
coherence falls with frequency as :math:`\\gamma(n) = \\exp(-n B / L_c)`, with
``B`` the track width and ``L_c`` the coherence length (an assumed model,
configurable; ``L_c = inf`` makes both tracks the same).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from scipy import signal

from learig import numerics as nm
from learig.errors import ParameterError

#: Reference spatial frequency of ISO 8608, cycles/m.
N0 = 0.1

#: Geometric-mean :math:`G_d(n_0)` of each ISO 8608 class, m^3 (m^2 per cycle/m).
ISO8608_GD_N0: dict[str, float] = {
    c: 16e-6 * 4**i for i, c in enumerate("ABCDEFGH")
}

#: Default sample spacing, m: the paper's measured road was sampled every 0.2 m.
DEFAULT_DX = 0.2

#: Default high-pass cut-off, cycles/m: a 100 m wavelength, 0.22 Hz at 22 m/s,
#: well below the ~1 Hz body bounce, so the filtering does not improve ride.
DEFAULT_HIGHPASS = 0.01

#: Default left/right coherence length, m (see module docstring).
DEFAULT_COHERENCE_LENGTH = 0.5


def iso8608_gd_n0(road_class: str) -> float:
    """:math:`G_d(n_0)` of an ISO 8608 class, m^3.

    Raises
    ------
    ParameterError
        For a class outside A to H.
    """
    key = str(road_class).strip().upper()
    if key not in ISO8608_GD_N0:
        raise ParameterError("road", "class", f"{road_class!r} is not an ISO 8608 class A to H")
    return ISO8608_GD_N0[key]


def iso8608_psd(n: ArrayLike, road_class: str, waviness: float = 2.0) -> NDArray[np.float64]:
    """One-sided displacement PSD :math:`G_d(n)`, m^3, at spatial frequency ``n`` (cycles/m)."""
    n = np.asarray(n, dtype=float)
    gd0 = iso8608_gd_n0(road_class)
    out = np.full(n.shape, math.inf)  # n = 0: the PSD's pole
    on = n > 0
    out[on] = gd0 * nm.pow_array(n[on] / N0, -waviness)  # np.power differs by CPU
    return out


def white_velocity_intensity(road_class: str, speed: float) -> float:
    """Intensity ``W`` of the white road velocity for ``w = 2``, m^2/s^3.

    ``W`` is the two-sided spectral density: ``E[v(t) v(t+tau)] = W delta(tau)``,
    the noise intensity for the Lyapunov equation ``A P + P A' + B W B' = 0``.
    It is half the one-sided PSD :math:`4 \\pi^2 n_0^2 G_d(n_0) V`.

    Parameters
    ----------
    road_class : str
        ISO 8608 class, A to H.
    speed : float
        Vehicle speed, m/s.
    """
    return 2.0 * math.pi**2 * N0**2 * iso8608_gd_n0(road_class) * speed


@dataclass(frozen=True)
class RoadProfile:
    """Elevation of the left and right wheel tracks on a uniform distance grid.

    Attributes
    ----------
    dx : float
        Sample spacing, m.
    left, right : ndarray
        Elevation, m, at ``distance``.
    description : str
        Where the profile came from (class and seed, or a file).
    """

    dx: float
    left: NDArray[np.float64]
    right: NDArray[np.float64]
    description: str = ""
    meta: dict[str, float | str] = field(default_factory=dict)

    @property
    def distance(self) -> NDArray[np.float64]:
        """Distance along the road of each sample, m."""
        return np.arange(self.left.size) * self.dx

    @property
    def length(self) -> float:
        """Length of the profile, m."""
        return (self.left.size - 1) * self.dx

    def track(self, side: str) -> NDArray[np.float64]:
        """The ``"left"`` or ``"right"`` track's elevation, m."""
        if side not in ("left", "right"):
            raise ValueError(f"side must be 'left' or 'right', not {side!r}")
        return self.left if side == "left" else self.right


def highpass(elevation: NDArray[np.float64], dx: float, cutoff: float) -> NDArray[np.float64]:
    """Remove the mean and the waves longer than ``1/cutoff``.

    A second-order Butterworth high-pass run forward and backward (zero phase),
    so bumps keep their place on the road.

    Parameters
    ----------
    elevation : ndarray
        Elevation samples, m, spaced ``dx`` m.
    dx : float
        Spacing, m.
    cutoff : float
        Cut-off spatial frequency, cycles/m; 0 only removes the mean.
    """
    z = np.asarray(elevation, dtype=float) - float(np.mean(elevation))
    if cutoff <= 0:
        return z
    nyquist = 0.5 / dx
    if cutoff >= nyquist:
        raise ParameterError("road", "highpass", f"cut-off {cutoff} cycles/m is above Nyquist")
    padlen = min(z.size - 1, int(3.0 / (cutoff * dx)))
    z = _filtfilt(_butter2_highpass(cutoff / nyquist), z, padlen)
    return z - float(np.mean(z))


def _butter2_highpass(wn: float) -> NDArray[np.float64]:
    """``[b0, b1, b2, a1, a2]`` of the second-order Butterworth high-pass at ``wn``
    (a fraction of Nyquist), by the pre-warped bilinear transform: scipy's
    ``butter(2, wn, "highpass")`` in closed form, with :mod:`learig.numerics`'s tan
    so it has the same bits on every CPU."""
    k = nm.tan(0.5 * math.pi * wn)
    r2 = math.sqrt(2.0)
    d = 1.0 + r2 * k + k * k
    return np.array([1.0 / d, -2.0 / d, 1.0 / d, 2.0 * (k * k - 1.0) / d,
                     (1.0 - r2 * k + k * k) / d])


@njit(cache=True)
def _biquad(c: NDArray[np.float64], x: NDArray[np.float64], z1: float,
            z2: float) -> NDArray[np.float64]:
    """One biquad section (transposed direct form II) over ``x`` from state ``z1, z2``."""
    b0, b1, b2, a1, a2 = c[0], c[1], c[2], c[3], c[4]
    y = np.empty_like(x)
    for i in range(x.size):
        xi = x[i]
        yi = b0 * xi + z1
        z1 = b1 * xi - a1 * yi + z2
        z2 = b2 * xi - a2 * yi
        y[i] = yi
    return y


def _filtfilt(c: NDArray[np.float64], x: NDArray[np.float64], padlen: int) -> NDArray[np.float64]:
    """Zero-phase filtering as ``scipy.signal.sosfiltfilt`` does it (odd extension by
    ``padlen`` samples, the section started in its steady state for the edge value,
    forward then backward), without its LAPACK solve for that state."""
    if padlen > 0:
        ext = np.concatenate((2.0 * x[0] - x[padlen:0:-1], x,
                              2.0 * x[-1] - x[-2:-padlen - 2:-1]))
    else:
        ext = x.copy()
    b0, b1, b2, a1, a2 = c
    y_ss = (b0 + b1 + b2) / (1.0 + a1 + a2)  # the step response's final value
    zi1, zi2 = y_ss - b0, b2 - a2 * y_ss
    y = _biquad(c, ext, zi1 * ext[0], zi2 * ext[0])
    y = _biquad(c, np.ascontiguousarray(y[::-1]), zi1 * y[-1], zi2 * y[-1])[::-1]
    return np.ascontiguousarray(y[padlen:padlen + x.size] if padlen > 0 else y)


def synthesize(
    road_class: str = "B",
    length: float = 2000.0,
    seed: int = 1,
    *,
    dx: float = DEFAULT_DX,
    waviness: float = 2.0,
    highpass_cutoff: float = DEFAULT_HIGHPASS,
    track_width: float = 1.56,
    coherence_length: float = DEFAULT_COHERENCE_LENGTH,
) -> RoadProfile:
    """Synthesize a seeded ISO 8608 road, left and right tracks.

    Parameters
    ----------
    road_class : str
        ISO 8608 class, A to H.
    length : float
        Length, m.
    seed : int
        Seed of the random phases; the same seed gives the same road.
    dx : float
        Sample spacing, m (paper: 0.2 m).
    waviness : float
        ISO 8608 ``w`` (2 for the standard classes).
    highpass_cutoff : float
        Cut-off of the zero-phase high-pass, cycles/m (see :func:`highpass`).
    track_width : float
        Distance between the two wheel tracks, m.
    coherence_length : float
        Left/right coherence length ``L_c``, m; ``inf`` gives identical tracks.

    Returns
    -------
    RoadProfile
    """
    if length <= 0 or not math.isfinite(length):
        raise ParameterError("road", "length", f"must be a positive distance in m, got {length}")
    if dx <= 0:
        raise ParameterError("road", "dx", f"must be positive, got {dx}")
    n_samples = round(length / dx) + 1
    n_fft = n_samples  # one period covers the whole road
    rng = np.random.default_rng(seed)
    n = np.fft.rfftfreq(n_fft, d=dx)
    dn = 1.0 / (n_fft * dx)
    gd = np.zeros_like(n)
    gd[1:] = iso8608_psd(n[1:], road_class, waviness)
    # One-sided PSD G over a bin dn carries variance G dn: a cosine of amplitude
    # sqrt(2 G dn). rfft scaling: amplitude a at bin k is (n_fft a / 2).
    amplitude = np.sqrt(2.0 * gd * dn) * n_fft / 2.0
    phase_common = rng.uniform(0.0, 2.0 * np.pi, n.size)
    phase_own = rng.uniform(0.0, 2.0 * np.pi, (2, n.size))
    if math.isinf(coherence_length):
        gamma = np.ones_like(n)
    else:
        gamma = nm.exp_array(-n * track_width / max(coherence_length, 1e-12))
    # Each track is a coherent part (shared phases) plus an own part, with power
    # split gamma^2 : 1 - gamma^2, so each track keeps exactly the ISO PSD.
    a_common = amplitude * gamma
    a_own = amplitude * np.sqrt(np.clip(1.0 - gamma**2, 0.0, 1.0))
    tracks = []
    for side in range(2):
        # e^(j phase) from learig.numerics' cos and sin: numpy's differ by CPU
        po = phase_own[side]
        spec = np.empty(n.size, dtype=complex)
        spec.real = a_common * nm.cos_array(phase_common) + a_own * nm.cos_array(po)
        spec.imag = a_common * nm.sin_array(phase_common) + a_own * nm.sin_array(po)
        spec[0] = 0.0
        if n_fft % 2 == 0:
            spec[-1] = spec[-1].real  # the Nyquist bin of a real signal is real
        z = np.fft.irfft(spec, n=n_fft)
        tracks.append(highpass(z, dx, highpass_cutoff))
    cls = str(road_class).strip().upper()
    return RoadProfile(
        dx=dx,
        left=tracks[0],
        right=tracks[1],
        description=f"ISO 8608 class {cls}, seed {seed}, {length:g} m",
        meta={
            "road_class": cls,
            "seed": seed,
            "length_m": length,
            "dx_m": dx,
            "highpass_cycles_per_m": highpass_cutoff,
            "coherence_length_m": coherence_length,
        },
    )


def from_samples(
    distance: ArrayLike,
    left: ArrayLike,
    right: ArrayLike | None = None,
    *,
    dx: float = DEFAULT_DX,
    highpass_cutoff: float = DEFAULT_HIGHPASS,
    description: str = "measured profile",
    source: str = "<samples>",
) -> RoadProfile:
    """A profile from measured samples, resampled to ``dx`` and filtered like synthesis.

    Parameters
    ----------
    distance : array_like
        Strictly increasing distance of each sample, m.
    left, right : array_like
        Elevation of each track, m; ``right`` defaults to ``left``.
    source : str
        Name of the data's origin, for error messages.

    Raises
    ------
    ParameterError
        When the distances do not increase, or values are not finite, or fewer
        than 16 samples are given.
    """
    s = np.asarray(distance, dtype=float)
    zl = np.asarray(left, dtype=float)
    zr = zl if right is None else np.asarray(right, dtype=float)
    if s.ndim != 1 or s.size < 16:
        raise ParameterError(source, "distance_m", "need at least 16 samples")
    if zl.shape != s.shape or zr.shape != s.shape:
        raise ParameterError(source, "elevation", "columns differ in length")
    for name, arr in (("distance_m", s), ("left_m", zl), ("right_m", zr)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise ParameterError(source, name, f"value at row {bad[0] + 1} is not finite")
    steps = np.diff(s)
    if np.any(steps <= 0):
        row = int(np.flatnonzero(steps <= 0)[0]) + 2
        raise ParameterError(source, "distance_m", f"not strictly increasing at row {row}")
    grid = s[0] + np.arange(int(np.floor((s[-1] - s[0]) / dx)) + 1) * dx
    tracks = [highpass(np.interp(grid, s, z), dx, highpass_cutoff) for z in (zl, zr)]
    return RoadProfile(
        dx=dx,
        left=tracks[0],
        right=tracks[1],
        description=description,
        meta={"highpass_cycles_per_m": highpass_cutoff, "dx_m": dx},
    )


def spatial_psd(
    elevation: NDArray[np.float64], dx: float, segment_length: float = 204.8
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Welch estimate of the one-sided displacement PSD.

    Returns
    -------
    n : ndarray
        Spatial frequency, cycles/m.
    psd : ndarray
        PSD, m^3.
    """
    nperseg = min(len(elevation), round(segment_length / dx))
    return signal.welch(elevation, fs=1.0 / dx, nperseg=nperseg, detrend=False)


def octave_bands(n_low: float, n_high: float) -> list[tuple[float, float, float]]:
    """Octave bands (lower edge, centre, upper edge) covering ``[n_low, n_high]``."""
    bands = []
    centre = n_low * math.sqrt(2.0)
    while centre / math.sqrt(2.0) < n_high * (1 - 1e-9):
        bands.append((centre / math.sqrt(2.0), centre, centre * math.sqrt(2.0)))
        centre *= 2.0
    return bands


def wheel_velocity_input(
    elevation: NDArray[np.float64],
    dx: float,
    speed: float,
    dt: float,
    n_steps: int,
    start: float = 0.0,
) -> NDArray[np.float64]:
    """Vertical road velocity under a wheel, m/s, held over each time step.

    The value for step ``k`` is the mean velocity over ``[k dt, (k+1) dt]``,
    the elevation change over the step divided by ``dt``, so integrating it
    with a zero-order hold reproduces the linearly interpolated profile
    exactly.

    Parameters
    ----------
    elevation : ndarray
        Track elevation, m, spaced ``dx`` m.
    speed : float
        Forward speed, m/s.
    dt : float
        Time step, s.
    n_steps : int
        Number of steps.
    start : float
        Distance of the wheel at ``t = 0``, m (negative: not yet on the profile,
        where the road is flat at the first sample's height).
    """
    pos = start + speed * dt * np.arange(n_steps + 1)
    grid = np.arange(elevation.size) * dx
    z = np.interp(pos, grid, elevation)
    return np.diff(z) / dt
