"""Elementary functions and small linear algebra with the same bits on every CPU.

The closed loop is bit-for-bit reproducible from a seed. Across machines that only
holds if no result depends on which code path the CPU selects at run time, and
three libraries select one:

* numpy's ufuncs (``np.exp``, ``np.sin``, ``np.power``, ...) dispatch to SIMD
  kernels by CPU feature (AVX-512 machines run Intel's SVML, others glibc); the
  kernels differ in the last bits.
* glibc's libm (what ``math.exp`` and numba's ``math.sin`` call) picks an FMA or an
  SSE2 build of ``exp``, ``sin``, ``atan`` ... by CPU feature.
* OpenBLAS picks its matrix kernels (summation order, FMA) by CPU model, and
  ``scipy.linalg.expm`` / ``np.linalg.solve`` run on them.

A last-bit difference is not harmless in a closed loop with quantised CAN signals:
once a value lands on the other side of a signal's rounding step, that one-LSB
difference is fed back and grows into a difference of several LSB in the force
demand, as large as a 0.1 % change of a damper rate (measured on the golden
scenario, see ``tests/test_perf_golden.py``). So the plant, the drive and the road
use the functions here instead: ports of fdlibm (the library Java's ``StrictMath``
uses for the same reason) built only from IEEE-754 ``+ - * /``, exact scaling
(``ldexp``, ``frexp``) and comparisons, which every x86-64 CPU rounds the same way;
numba compiles them without fast-math, so nothing is contracted into an FMA or
reordered. Accuracy is that of fdlibm (below 1 ulp), except where a function says
otherwise.

Matrix functions (:func:`expm`, :func:`solve`) use plain loops in a fixed order;
they are for the small matrices of the models (up to a few tens of rows).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

__all__ = ["atan", "atan2", "cos", "cos_array", "exp", "exp_array", "expm", "log",
           "log_array", "pow_array", "sin", "sin_array", "solve", "tan"]

# --- exp (fdlibm e_exp.c) -------------------------------------------------------------
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e+00
_P1 = 1.66666666666666019037e-01
_P2 = -2.77777777770155933842e-03
_P3 = 6.61375632143793436117e-05
_P4 = -1.65339022054652515390e-06
_P5 = 4.13813679705723846039e-08
_O_THRESHOLD = 7.09782712893383973096e+02
_U_THRESHOLD = -7.45133219101941108420e+02


@njit(cache=True)
def exp(x: float) -> float:
    """``e**x``, the same bits on every CPU (fdlibm's ``exp``)."""
    if x != x:
        return x
    if x > _O_THRESHOLD:
        return math.inf
    if x < _U_THRESHOLD:
        return 0.0
    ax = abs(x)
    if ax < 3.725290298461914e-09:  # 2**-28: 1 + x is exact to the last bit
        return 1.0 + x
    k = 0
    hi = x
    lo = 0.0
    if ax > 0.5 * 0.6931471805599453:
        if ax < 1.5 * 0.6931471805599453:
            k = 1 if x > 0 else -1
            hi = x - k * _LN2_HI
            lo = k * _LN2_LO
        else:
            k = int(_INV_LN2 * x + (0.5 if x > 0 else -0.5))  # int() truncates
            hi = x - k * _LN2_HI
            lo = k * _LN2_LO
    r = hi - lo
    t = r * r
    c = r - t * (_P1 + t * (_P2 + t * (_P3 + t * (_P4 + t * _P5))))
    if k == 0:
        return 1.0 - ((r * c) / (c - 2.0) - r)
    y = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi)
    return math.ldexp(y, k)


# --- log (fdlibm e_log.c) -------------------------------------------------------------
_LG1 = 6.666666666666735130e-01
_LG2 = 3.999999999940941908e-01
_LG3 = 2.857142874366239149e-01
_LG4 = 2.222219843214978396e-01
_LG5 = 1.818357216161805012e-01
_LG6 = 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01
_SQRT2 = 1.4142135623730951


@njit(cache=True)
def log(x: float) -> float:
    """Natural logarithm, the same bits on every CPU (fdlibm's ``log`` kernel);
    ``log(0) = -inf``, NaN for ``x < 0``."""
    if x != x or x == math.inf:
        return x
    if x <= 0.0:
        return -math.inf if x == 0.0 else math.nan
    m, e = math.frexp(x)  # x = m 2**e, 0.5 <= m < 1 (exact)
    m = 2.0 * m
    k = e - 1
    if m > _SQRT2:  # keep 1 + f in [sqrt(2)/2, sqrt(2)]
        m = 0.5 * m
        k += 1
    f = m - 1.0  # exact (Sterbenz)
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    r = t2 + t1
    hfsq = 0.5 * f * f
    dk = float(k)
    if k == 0:
        return f - (hfsq - s * (hfsq + r))
    return dk * _LN2_HI - ((hfsq - (s * (hfsq + r) + dk * _LN2_LO)) - f)


# --- sin, cos (fdlibm k_sin.c, k_cos.c; a three-part Cody-Waite reduction) -------------
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e+00
_PIO2_1T = 6.07710050650619224932e-11
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_2T = 2.02226624879595063154e-21
_PIO2_3 = 2.02226624871116645580e-21
_PIO2_3T = 8.47842766036889956997e-32


@njit(cache=True)
def _k_sin(x: float, y: float) -> float:
    """sin(x + y) for |x + y| <= pi/4, y the tail of x."""
    z = x * x
    v = z * x
    r = _S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))
    if y == 0.0:
        return x + v * (_S1 + z * r)
    return x - ((z * (0.5 * y - v * r) - y) - v * _S1)


@njit(cache=True)
def _k_cos(x: float, y: float) -> float:
    """cos(x + y) for |x + y| <= pi/4, y the tail of x."""
    z = x * x
    r = z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    if abs(x) < 0.3:
        return 1.0 - (0.5 * z - (z * r - x * y))
    # fdlibm's split of 1 - z/2: qx is |x|/4 cut to its high 21 bits, so 1 - qx is exact
    if abs(x) > 0.78125:
        qx = 0.28125
    else:
        m, e = math.frexp(0.25 * abs(x))
        qx = math.ldexp(float(math.floor(math.ldexp(m, 21))), e - 21)
    hz = 0.5 * z - qx
    a = 1.0 - qx
    return a - (hz - (z * r - x * y))


@njit(cache=True)
def _rem_pio2(x: float) -> tuple[int, float, float]:
    """``x = n pi/2 + (y0 + y1)``, |y0 + y1| <= pi/4; n, y0, y1.

    Three Cody-Waite steps with pi/2 split into 33-bit parts (fdlibm's medium
    case): good to the last bit for |x| < 2**19 pi/2 (about 8.2e5); larger
    arguments still give the same bits everywhere, with a growing error.
    """
    ax = abs(x)
    n = int(ax * _INV_PIO2 + 0.5)
    fn = float(n)
    r = ax - fn * _PIO2_1
    w = fn * _PIO2_1T
    t = r
    w = fn * _PIO2_2
    r = t - w
    w = fn * _PIO2_2T - ((t - r) - w)
    t = r
    w = fn * _PIO2_3
    r = t - w
    w = fn * _PIO2_3T - ((t - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    if x < 0:
        return -n, -y0, -y1
    return n, y0, y1


@njit(cache=True)
def sin(x: float) -> float:
    """Sine (rad), the same bits on every CPU (fdlibm's kernels; see :func:`_rem_pio2`
    for the argument range kept to the last bit)."""
    if x != x or abs(x) == math.inf:
        return math.nan
    if abs(x) < 7.450580596923828e-09:  # 2**-27: sin x = x to the last bit (and -0 stays)
        return x
    if abs(x) <= 0.7853981633974483:
        return _k_sin(x, 0.0)
    n, y0, y1 = _rem_pio2(x)
    q = n & 3
    if q == 0:
        return _k_sin(y0, y1)
    if q == 1:
        return _k_cos(y0, y1)
    if q == 2:
        return -_k_sin(y0, y1)
    return -_k_cos(y0, y1)


@njit(cache=True)
def cos(x: float) -> float:
    """Cosine (rad), the same bits on every CPU (as :func:`sin`)."""
    if x != x or abs(x) == math.inf:
        return math.nan
    if abs(x) <= 0.7853981633974483:
        return _k_cos(x, 0.0)
    n, y0, y1 = _rem_pio2(x)
    q = n & 3
    if q == 0:
        return _k_cos(y0, y1)
    if q == 1:
        return -_k_sin(y0, y1)
    if q == 2:
        return -_k_cos(y0, y1)
    return _k_sin(y0, y1)


@njit(cache=True)
def tan(x: float) -> float:
    """Tangent (rad) as ``sin(x) / cos(x)``: the same bits on every CPU, within 2 ulp."""
    return sin(x) / cos(x)


# --- atan, atan2 (fdlibm s_atan.c, e_atan2.c) ------------------------------------------
_ATANHI = (4.63647609000806093515e-01, 7.85398163397448278999e-01,
           9.82793723247329054082e-01, 1.57079632679489655800e+00)
_ATANLO = (2.26987774529616870924e-17, 3.06161699786838301793e-17,
           1.39033110312309984516e-17, 6.12323399573676603587e-17)
_AT0 = 3.33333333333329318027e-01
_AT1 = -1.99999999998764832476e-01
_AT2 = 1.42857142725034663711e-01
_AT3 = -1.11111104054623557880e-01
_AT4 = 9.09088713343650656196e-02
_AT5 = -7.69187620504482999495e-02
_AT6 = 6.66107313738753120669e-02
_AT7 = -5.83357013379057348645e-02
_AT8 = 4.97687799461593236017e-02
_AT9 = -3.65315727442169155270e-02
_AT10 = 1.62858201153657823623e-02
_PI = 3.1415926535897931160e+00
_PI_LO = 1.2246467991473531772e-16
_PI_O_2 = 1.5707963267948965580e+00
_PI_O_4 = 7.8539816339744827900e-01


@njit(cache=True)
def atan(x: float) -> float:
    """Arc tangent (rad), the same bits on every CPU (fdlibm's ``atan``)."""
    if x != x:
        return x
    ax = abs(x)
    if ax >= 7.378697629483821e19:  # 2**66
        return _ATANHI[3] + _ATANLO[3] if x > 0 else -_ATANHI[3] - _ATANLO[3]
    if ax < 0.4375:
        if ax < 1.862645149230957e-09:  # 2**-29
            return x
        i = -1
        y = x
    elif ax < 1.1875:
        if ax < 0.6875:
            i = 0
            y = (2.0 * ax - 1.0) / (2.0 + ax)
        else:
            i = 1
            y = (ax - 1.0) / (ax + 1.0)
    elif ax < 2.4375:
        i = 2
        y = (ax - 1.5) / (1.0 + 1.5 * ax)
    else:
        i = 3
        y = -1.0 / ax
    z = y * y
    w = z * z
    s1 = z * (_AT0 + w * (_AT2 + w * (_AT4 + w * (_AT6 + w * (_AT8 + w * _AT10)))))
    s2 = w * (_AT1 + w * (_AT3 + w * (_AT5 + w * (_AT7 + w * _AT9))))
    if i < 0:
        return y - y * (s1 + s2)
    r = _ATANHI[i] - ((y * (s1 + s2) - _ATANLO[i]) - y)
    return -r if x < 0 else r


@njit(cache=True)
def atan2(y: float, x: float) -> float:
    """Angle of the point ``(x, y)`` (rad, in [-pi, pi]), the same bits on every CPU
    (fdlibm's ``atan2``, signed zeros and infinities included)."""
    if x != x or y != y:
        return x + y
    if x == 1.0:
        return atan(y)
    neg_y = y < 0.0 or (y == 0.0 and math.copysign(1.0, y) < 0.0)
    neg_x = x < 0.0 or (x == 0.0 and math.copysign(1.0, x) < 0.0)
    if y == 0.0:
        if not neg_x:
            return y
        return -_PI if neg_y else _PI
    if x == 0.0:
        return -_PI_O_2 if neg_y else _PI_O_2
    if abs(x) == math.inf:
        if abs(y) == math.inf:
            return (-1.0 if neg_y else 1.0) * (3.0 * _PI_O_4 if neg_x else _PI_O_4)
        return (-1.0 if neg_y else 1.0) * (_PI if neg_x else 0.0)
    if abs(y) == math.inf:
        return -_PI_O_2 if neg_y else _PI_O_2
    k = math.frexp(y)[1] - math.frexp(x)[1]
    if k > 60:
        z = _PI_O_2 + 0.5 * _PI_LO
    elif neg_x and k < -60:
        z = 0.0
    else:
        z = atan(abs(y / x))
    if not neg_x:
        return -z if neg_y else z
    if not neg_y:
        return _PI - (z - _PI_LO)
    return (z - _PI_LO) - _PI


# --- arrays -------------------------------------------------------------------------
@njit(cache=True)
def _exp_a(x: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    for i in range(x.size):
        out[i] = exp(x[i])


@njit(cache=True)
def _log_a(x: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    for i in range(x.size):
        out[i] = log(x[i])


@njit(cache=True)
def _sin_a(x: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    for i in range(x.size):
        out[i] = sin(x[i])


@njit(cache=True)
def _cos_a(x: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    for i in range(x.size):
        out[i] = cos(x[i])


def _apply(kernel: object, x: ArrayLike) -> NDArray[np.float64]:
    a = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(a)
    kernel(a.reshape(-1), out.reshape(-1))  # type: ignore[operator]
    return out


def exp_array(x: ArrayLike) -> NDArray[np.float64]:
    """:func:`exp` of every element (any shape), in place of ``np.exp``."""
    return _apply(_exp_a, x)


def log_array(x: ArrayLike) -> NDArray[np.float64]:
    """:func:`log` of every element (any shape), in place of ``np.log``."""
    return _apply(_log_a, x)


def sin_array(x: ArrayLike) -> NDArray[np.float64]:
    """:func:`sin` of every element (any shape), in place of ``np.sin``."""
    return _apply(_sin_a, x)


def cos_array(x: ArrayLike) -> NDArray[np.float64]:
    """:func:`cos` of every element (any shape), in place of ``np.cos``."""
    return _apply(_cos_a, x)


def pow_array(x: ArrayLike, y: float) -> NDArray[np.float64]:
    """``x**y`` for positive ``x`` (any shape) as ``exp(y log x)``, in place of
    ``np.power``: the same bits on every CPU, relative error below about
    ``|y log x| * 1e-16``."""
    a = np.asarray(x, dtype=np.float64)
    if np.any(a <= 0):
        raise ValueError("pow_array takes positive bases only")
    return exp_array(y * log_array(a))


# --- matrices -------------------------------------------------------------------------
@njit(cache=True)
def _matmul(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a @ b`` summed in index order (no BLAS)."""
    n, m, p = a.shape[0], a.shape[1], b.shape[1]
    out = np.zeros((n, p))
    for i in range(n):
        for j in range(p):
            s = 0.0
            for k in range(m):
                s = s + a[i, k] * b[k, j]
            out[i, j] = s
    return out


@njit(cache=True)
def _solve(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a^-1 b`` by Gaussian elimination with partial pivoting (no LAPACK)."""
    n, m = a.shape[0], b.shape[1]
    lu = a.copy()
    x = b.copy()
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(lu[r, c]) > abs(lu[p, c]):
                p = r
        if lu[p, c] == 0.0:
            raise ValueError("singular matrix")
        if p != c:
            for j in range(n):
                lu[c, j], lu[p, j] = lu[p, j], lu[c, j]
            for j in range(m):
                x[c, j], x[p, j] = x[p, j], x[c, j]
        for r in range(c + 1, n):
            f = lu[r, c] / lu[c, c]
            if f != 0.0:
                for j in range(c, n):
                    lu[r, j] = lu[r, j] - f * lu[c, j]
                for j in range(m):
                    x[r, j] = x[r, j] - f * x[c, j]
    for c in range(n - 1, -1, -1):
        for j in range(m):
            s = x[c, j]
            for k in range(c + 1, n):
                s = s - lu[c, k] * x[k, j]
            x[c, j] = s / lu[c, c]
    return x


def solve(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Solve ``a x = b`` for a small square ``a``, in place of ``np.linalg.solve``.

    Parameters
    ----------
    a : array_like, (n, n)
    b : array_like, (n,) or (n, m)

    Raises
    ------
    ValueError
        ``a`` is not square or is singular.
    """
    A = np.ascontiguousarray(a, dtype=np.float64)
    B = np.asarray(b, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or B.shape[0] != A.shape[0]:
        raise ValueError(f"solve needs a square a and a matching b, got {A.shape}, {B.shape}")
    x = _solve(A, np.ascontiguousarray(B.reshape(A.shape[0], -1)))
    return x.reshape(B.shape)


# Padé(13) coefficients and the 1-norm bound of Higham (2005), "The scaling and
# squaring method for the matrix exponential revisited", the method of scipy's expm.
_PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
           1187353796428800.0, 129060195264000.0, 10559470521600.0, 670442572800.0,
           33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0)
_THETA13 = 5.371920351148152


@njit(cache=True)
def _expm(a: NDArray[np.float64]) -> NDArray[np.float64]:
    n = a.shape[0]
    norm = 0.0
    for j in range(n):
        s = 0.0
        for i in range(n):
            s = s + abs(a[i, j])
        norm = max(norm, s)
    sq = 0  # halvings until the norm is within Pade(13)'s bound (exact comparisons)
    while math.ldexp(norm, -sq) > _THETA13:
        sq += 1
    x = a.copy()
    if sq > 0:
        scale = math.ldexp(1.0, -sq)
        for i in range(n):
            for j in range(n):
                x[i, j] = x[i, j] * scale
    eye = np.eye(n)
    a2 = _matmul(x, x)
    a4 = _matmul(a2, a2)
    a6 = _matmul(a2, a4)
    b = _PADE13
    u_in = np.empty((n, n))
    v = np.empty((n, n))
    w = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            u_in[i, j] = b[13] * a6[i, j] + b[11] * a4[i, j] + b[9] * a2[i, j]
            w[i, j] = b[12] * a6[i, j] + b[10] * a4[i, j] + b[8] * a2[i, j]
    u1 = _matmul(a6, u_in)
    v1 = _matmul(a6, w)
    for i in range(n):
        for j in range(n):
            u1[i, j] = (u1[i, j] + b[7] * a6[i, j] + b[5] * a4[i, j] + b[3] * a2[i, j]
                        + b[1] * eye[i, j])
            v[i, j] = (v1[i, j] + b[6] * a6[i, j] + b[4] * a4[i, j] + b[2] * a2[i, j]
                       + b[0] * eye[i, j])
    u = _matmul(x, u1)
    p = v + u
    q = v - u
    r = _solve(q, p)
    for _ in range(sq):
        r = _matmul(r, r)
    return r


def expm(a: ArrayLike) -> NDArray[np.float64]:
    """Matrix exponential of a small square matrix, in place of ``scipy.linalg.expm``.

    Padé(13) with scaling and squaring (Higham 2005, the method scipy uses), its
    products and the solve summed in a fixed order: within a few ulp of scipy's,
    and the same bits on every CPU.

    Raises
    ------
    ValueError
        ``a`` is not square, or not finite.
    """
    A = np.ascontiguousarray(a, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"expm needs a square matrix, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError("expm needs a finite matrix")
    return _expm(A)
