"""Combined-slip Pacejka magic-formula tyre with load dependency and lifting.

The steady-state magic formula of Pacejka (*Tyre and Vehicle Dynamics*, 2nd ed.,
2006, section 4.3.2, eqs 4.E1 to 4.E67), at zero camber and nominal inflation,
with the coefficients of the book's worked-example passenger-car tyre,
205/60R15 91V at 2.2 bar (Appendix 3, Table A3.1, ISO sign convention):
:data:`PACEJKA_2006_205_60R15`.

Forces in the wheel (ISO) frame, SI units:

* ``kappa`` longitudinal slip ``(omega R_e - V_x) / |V_x|`` (-), + driving;
* ``alpha`` slip angle ``atan(V_sy / |V_x|)`` (rad), the contact point's lateral
  slip velocity ``V_sy`` over its forward speed; the lateral force opposes it
  (ISO: ``F_y < 0`` for ``alpha > 0``, from the book's negative ``PDY1``, ``PKY1``);
* ``Fz`` vertical load (N). The tyre lifts: at ``Fz <= 0`` both forces are zero.

Pure slip (normalised load change ``dfz = (Fz - Fz0) / Fz0``)::

    Fx0 = Dx sin(Cx atan(Bx k - Ex (Bx k - atan(Bx k))))
    Dx = (PDX1 + PDX2 dfz) lambda_mu Fz,   Kx = Fz (PKX1 + PKX2 dfz) exp(PKX3 dfz)
    Fy0 = Dy sin(Cy atan(By a - Ey (By a - atan(By a))))
    Dy = (PDY1 + PDY2 dfz) lambda_mu Fz,   Ky = PKY1 Fz0 sin(2 atan(Fz / (PKY2 Fz0))) lambda_Ky
    B = K / (C D),  Ex = PEX1 + PEX2 dfz + PEX3 dfz^2,  Ey = PEY1 + PEY2 dfz  (both <= 1)

Combined slip: cosine weighting functions (eqs 4.E50 to 4.E58)::

    Fx = Fx0 cos(RCX1 atan(Bxa alpha)),  Bxa = RBX1 cos(atan(RBX2 kappa))
    Fy = Fy0 cos(RCY1 atan(Byk kappa)),  Byk = RBY1 cos(atan(RBY2 (alpha - RBY3)))

Left out on purpose, so that the tyre (and a car on four of them) is symmetric,
which the closed-form checks and a straight run need: the horizontal and vertical
shifts (ply-steer and conicity, ``PH*``, ``PV*``, ``RH*``, ``RV*``), the
asymmetric terms ``PEX4``, ``PEY3``, ``RBY3``, camber, and the aligning moment.
``lambda_mu`` (friction, ``LMUX = LMUY``) and ``lambda_Ky`` (cornering stiffness,
``LKY``) are the two scaling factors the fit of
:mod:`learig.calibration.tyre_fit` may change; everything else is the book's.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from learig import numerics as nm

Array = NDArray[np.float64]

#: Pacejka (2006) Table A3.1, 205/60R15 91V, 2.2 bar, ISO signs: the coefficients used.
PACEJKA_2006_205_60R15: dict[str, float] = {
    "FNOMIN": 4000.0,  # N, nominal load
    "UNLOADED_RADIUS": 0.313,  # m
    "PCX1": 1.685,
    "PDX1": 1.210,
    "PDX2": -0.037,
    "PEX1": 0.344,
    "PEX2": 0.095,
    "PEX3": -0.020,
    "PKX1": 21.51,
    "PKX2": -0.163,
    "PKX3": 0.245,
    "RBX1": 12.35,
    "RBX2": -10.77,
    "RCX1": 1.092,
    "PCY1": 1.193,
    "PDY1": -0.990,
    "PDY2": 0.145,
    "PEY1": -1.003,
    "PEY2": -0.537,
    "PKY1": -14.95,
    "PKY2": 2.130,
    "RBY1": 6.461,
    "RBY2": 4.196,
    "RBY3": 0.0,  # book: -0.015, an asymmetric shift, dropped with the others
    "RCY1": 1.081,
}

#: Order of the coefficient array the compiled kernel reads (see :meth:`TyreParams.array`).
COEFFICIENT_ORDER = (
    "FNOMIN", "PCX1", "PDX1", "PDX2", "PEX1", "PEX2", "PEX3", "PKX1", "PKX2", "PKX3",
    "RBX1", "RBX2", "RCX1", "PCY1", "PDY1", "PDY2", "PEY1", "PEY2", "PKY1", "PKY2",
    "RBY1", "RBY2", "RBY3", "RCY1", "LMU", "LKY",
)

#: Length of the coefficient array.
N_COEF = len(COEFFICIENT_ORDER)


@dataclass(frozen=True)
class TyreParams:
    """A magic-formula tyre: book coefficients plus the two fitted scalings.

    Parameters
    ----------
    coefficients : dict
        Magic-formula coefficients (dimensionless except ``FNOMIN``, N, and
        ``UNLOADED_RADIUS``, m); default the Pacejka (2006) 205/60R15 set.
    lambda_mu : float
        Friction scaling (``LMUX = LMUY``), -.
    lambda_ky : float
        Cornering-stiffness scaling (``LKY``), -.
    source : str
        Where the set came from.
    """

    coefficients: dict[str, float] = field(
        default_factory=lambda: dict(PACEJKA_2006_205_60R15)
    )
    lambda_mu: float = 1.0
    lambda_ky: float = 1.0
    source: str = "Pacejka, Tyre and Vehicle Dynamics, 2nd ed. (2006), Table A3.1, 205/60R15"

    def with_scaling(self, lambda_mu: float, lambda_ky: float) -> TyreParams:
        """A copy with other friction and cornering-stiffness scalings."""
        return replace(self, lambda_mu=float(lambda_mu), lambda_ky=float(lambda_ky))

    def array(self) -> Array:
        """The coefficients in :data:`COEFFICIENT_ORDER`, for the compiled kernel."""
        c = dict(self.coefficients, LMU=self.lambda_mu, LKY=self.lambda_ky)
        return np.array([float(c[k]) for k in COEFFICIENT_ORDER])

    def peak_friction(self, fz: float | None = None) -> float:
        """Peak lateral friction coefficient ``|Dy| / Fz`` at load ``fz`` (N; default nominal)."""
        c = self.coefficients
        fz0 = c["FNOMIN"]
        dfz = 0.0 if fz is None else (fz - fz0) / fz0
        return abs(c["PDY1"] + c["PDY2"] * dfz) * self.lambda_mu

    def cornering_stiffness(self, fz: float) -> float:
        """Cornering stiffness ``dFy/dalpha`` at zero slip, N/rad (positive), at load ``fz`` (N)."""
        if fz <= 0:
            return 0.0
        c = self.coefficients
        fz0 = c["FNOMIN"]
        return abs(c["PKY1"] * fz0 * nm.sin(2.0 * nm.atan(fz / (c["PKY2"] * fz0)))
                   * self.lambda_ky)


@njit(cache=True, fastmath=False)
def magic_formula(c: Array, fz: float, kappa: float, alpha: float) -> tuple[float, float]:
    """Combined-slip forces ``(Fx, Fy)`` in the wheel frame, N (compiled).

    Parameters
    ----------
    c : ndarray
        Coefficients in :data:`COEFFICIENT_ORDER` (:meth:`TyreParams.array`).
    fz : float
        Vertical load, N; ``<= 0`` (wheel off the ground) gives zero forces.
    kappa : float
        Longitudinal slip, -.
    alpha : float
        Slip angle, rad (ISO: the lateral force is negative for positive ``alpha``).
    """
    if fz <= 1e-6:
        return 0.0, 0.0
    fz0 = c[0]
    lmu = c[24]
    dfz = (fz - fz0) / fz0
    # Pure longitudinal slip.
    cx = c[1]
    dx = (c[2] + c[3] * dfz) * lmu * fz
    ex = c[4] + c[5] * dfz + c[6] * dfz * dfz
    if ex > 1.0:
        ex = 1.0
    kx = fz * (c[7] + c[8] * dfz) * nm.exp(c[9] * dfz)
    bx = kx / (cx * dx)
    bk = bx * kappa
    fx0 = dx * nm.sin(cx * nm.atan(bk - ex * (bk - nm.atan(bk))))
    # Pure lateral slip.
    cy = c[13]
    dy = (c[14] + c[15] * dfz) * lmu * fz
    ey = c[16] + c[17] * dfz
    if ey > 1.0:
        ey = 1.0
    ky = c[18] * fz0 * nm.sin(2.0 * nm.atan(fz / (c[19] * fz0))) * c[25]
    by = ky / (cy * dy)
    ba = by * alpha
    fy0 = dy * nm.sin(cy * nm.atan(ba - ey * (ba - nm.atan(ba))))
    # Combined slip: each force weighted by the other slip.
    bxa = c[10] * nm.cos(nm.atan(c[11] * kappa))
    gxa = nm.cos(c[12] * nm.atan(bxa * alpha))
    byk = c[20] * nm.cos(nm.atan(c[21] * (alpha - c[22])))
    gyk = nm.cos(c[23] * nm.atan(byk * kappa))
    return fx0 * gxa, fy0 * gyk


@njit(cache=True)
def _forces_vec(c: Array, fz: Array, kappa: Array, alpha: Array) -> tuple[Array, Array]:
    n = fz.size
    fx = np.empty(n)
    fy = np.empty(n)
    for i in range(n):
        fx[i], fy[i] = magic_formula(c, fz[i], kappa[i], alpha[i])
    return fx, fy


def tyre_forces(
    tyre: TyreParams, fz: ArrayLike, kappa: ArrayLike, alpha: ArrayLike
) -> tuple[Array, Array]:
    """Vectorised :func:`magic_formula`: wheel-frame ``(Fx, Fy)``, N.

    Parameters
    ----------
    tyre : TyreParams
        The tyre.
    fz : array_like
        Vertical load, N (``<= 0``: lifted, zero force).
    kappa : array_like
        Longitudinal slip, -.
    alpha : array_like
        Slip angle, rad.
    """
    fz_a, k_a, a_a = np.broadcast_arrays(
        np.asarray(fz, dtype=float), np.asarray(kappa, dtype=float),
        np.asarray(alpha, dtype=float),
    )
    shape = fz_a.shape
    fx, fy = _forces_vec(tyre.array(), fz_a.ravel().copy(), k_a.ravel().copy(),
                         a_a.ravel().copy())
    return fx.reshape(shape), fy.reshape(shape)
