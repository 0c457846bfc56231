"""Elementary functions that give the same bits on every machine.

World generation may not depend on the CPU it runs on (issue 20). numpy picks its
``sin``, ``cos``, ``exp`` and ``arctan`` kernels by the CPU's SIMD level (an AVX-512
machine runs other code than an AVX2 one), glibc's ``libm`` picks FMA variants of
the same functions, and ``a.dot(b)`` goes to whatever BLAS kernel OpenBLAS chose
for the CPU. Each of them is accurate to about one unit in the last place, but not
the *same* last place everywhere, and a world fingerprinted bit for bit changes
with it.

The functions here are written with the operations IEEE 754 rounds exactly (``+``,
``-``, ``*``, ``/``, ``sqrt``), plus ``rint`` and ``ldexp``, which are exact. Each
operation is one numpy ufunc or one Python float operation, so no compiler can fuse
a multiply and an add behind our back. The same inputs therefore give the same bits
on any machine whose numpy follows IEEE 754, whatever its SIMD level or BLAS.

Accuracy is a few units in the last place over the ranges world generation uses
(checked against numpy in ``tests/test_portable_math.py``); they are not correctly
rounded and need not be. Every function takes a Python float (and returns one) or a
numpy array (and returns a float64 array).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["exp", "sin", "cos", "tan", "arctan", "hypot", "square", "sum_of_squares", "MAX_TRIG_ARGUMENT"]

_INV_LN2 = 1.44269504088896338700e00
# ln 2 split so that k * _LN2_HI is exact for |k| < 2**20 (its low 32 bits are zero).
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
# Taylor coefficients 1/n!, each one correctly rounded division (the same everywhere).
_EXP_COEFFS = tuple(1.0 / math.factorial(n) for n in range(14, -1, -1))
_EXP_MIN = -745.2  # below this exp underflows to 0
_EXP_MAX = 709.7  # above this exp overflows

_TWO_OVER_PI = 6.36619772367581382433e-01
# pi / 2 in three parts (fdlibm's pio2_1, pio2_2, pio2_3): k * part is exact for the
# first two parts while |k| < 2**20, so the reduced argument keeps its accuracy.
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
MAX_TRIG_ARGUMENT = 1.0e5
"""|x| above this raises: the three-part reduction is exact only for moderate k."""
_SIN_COEFFS = tuple((-1) ** n / math.factorial(2 * n + 1) for n in range(9, 0, -1))
_COS_COEFFS = tuple((-1) ** n / math.factorial(2 * n) for n in range(9, 0, -1))

_PI_OVER_2 = 1.57079632679489655800e00
_ATAN_COEFFS = tuple((-1) ** n / (2 * n + 1) for n in range(13, 0, -1))


def _is_array(x) -> bool:
    return isinstance(x, np.ndarray)


def _rint(x):
    # Round half to even: np.rint for arrays, round() for floats (the same rule).
    return np.rint(x) if _is_array(x) else float(round(x))


def _horner(coeffs, x):
    acc = coeffs[0]
    for c in coeffs[1:]:
        acc = acc * x + c
    return acc


def _as_input(x):
    if _is_array(x):
        return np.asarray(x, dtype=np.float64)
    if isinstance(x, (list, tuple)):
        return np.asarray(x, dtype=np.float64)
    return float(x)


def exp(x):
    """e**x."""
    x = _as_input(x)
    if _is_array(x):
        clipped = np.clip(np.where(np.isnan(x), 0.0, x), _EXP_MIN, _EXP_MAX)
        k = np.rint(clipped * _INV_LN2)
        r = (clipped - k * _LN2_HI) - k * _LN2_LO
        out = np.ldexp(_horner(_EXP_COEFFS, r), k.astype(np.int64))
        out[x < _EXP_MIN] = 0.0
        out[x > _EXP_MAX] = np.inf
        out[np.isnan(x)] = np.nan
        return out
    if x != x:
        return x
    if x < _EXP_MIN:
        return 0.0
    if x > _EXP_MAX:
        return math.inf
    k = _rint(x * _INV_LN2)
    r = (x - k * _LN2_HI) - k * _LN2_LO
    return math.ldexp(_horner(_EXP_COEFFS, r), int(k))


def _reduce_half_pi(x):
    # x = k * pi/2 + r with |r| <= pi/4 (a little more at rounding); returns (k mod 4, r).
    big = np.abs(x) > MAX_TRIG_ARGUMENT if _is_array(x) else abs(x) > MAX_TRIG_ARGUMENT
    if np.any(big):
        raise ValueError(f"portable sin/cos take |x| <= {MAX_TRIG_ARGUMENT:g}")
    k = _rint(x * _TWO_OVER_PI)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    quadrant = (k.astype(np.int64) % 4) if _is_array(x) else int(k) % 4
    return quadrant, r


def _sin_cos_reduced(r):
    r2 = r * r
    # sin r = r + r^3 * P(r^2), cos r = 1 + r^2 * Q(r^2), P and Q in Horner form.
    s = r + (r * r2) * _horner(_SIN_COEFFS, r2)
    c = 1.0 + r2 * _horner(_COS_COEFFS, r2)
    return s, c


def _trig(x, want_sin: bool):
    x = _as_input(x)
    quadrant, r = _reduce_half_pi(x)
    s, c = _sin_cos_reduced(r)
    # sin: quadrant 0..3 -> s, c, -s, -c; cos: c, -s, -c, s.
    if want_sin:
        first, second = s, c
    else:
        first, second = c, -s
    if _is_array(x):
        out = np.where(quadrant % 2 == 0, first, second)
        return np.where(quadrant >= 2, -out, out)
    out = first if quadrant % 2 == 0 else second
    return -out if quadrant >= 2 else out


def sin(x):
    """sin(x) for |x| <= MAX_TRIG_ARGUMENT."""
    return _trig(x, True)


def cos(x):
    """cos(x) for |x| <= MAX_TRIG_ARGUMENT."""
    return _trig(x, False)


def tan(x):
    """tan(x) = sin(x) / cos(x)."""
    return sin(x) / cos(x)


def arctan(x):
    """arctan(x), in (-pi/2, pi/2)."""
    x = _as_input(x)
    if _is_array(x):
        a = np.abs(x)
        big = a > 1.0
        with np.errstate(divide="ignore"):
            t = np.where(big, 1.0 / np.where(big, a, 1.0), a)
    else:
        a = abs(x)
        big = a > 1.0
        t = 1.0 / a if big else a
    # Two halvings, atan(t) = 2 atan(t / (1 + sqrt(1 + t^2))), bring t below tan(pi/16).
    sqrt = np.sqrt if _is_array(x) else math.sqrt
    for _ in range(2):
        t = t / (1.0 + sqrt(1.0 + t * t))
    t2 = t * t
    small = t + (t * t2) * _horner(_ATAN_COEFFS, t2)
    angle = 4.0 * small
    if _is_array(x):
        angle = np.where(big, _PI_OVER_2 - angle, angle)
        angle = np.where(np.isinf(x), _PI_OVER_2, angle)
        return np.where(x < 0, -angle, angle)
    if big:
        angle = _PI_OVER_2 - angle
    return -angle if x < 0 else angle


def square(x):
    """x * x (``x ** 2`` on a Python float goes through libm's pow)."""
    return x * x


def hypot(x, y):
    """sqrt(x*x + y*y): squares, one add, one correctly rounded sqrt (no libm)."""
    x, y = _as_input(x), _as_input(y)
    total = x * x + y * y
    return np.sqrt(total) if _is_array(total) else math.sqrt(total)


def sum_of_squares(v) -> float:
    """Sum of squares of a short vector, left to right (no BLAS dot product)."""
    total = 0.0
    for value in np.asarray(v, dtype=np.float64).tolist():
        total = total + value * value
    return total
