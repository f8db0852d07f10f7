"""Piecewise cubics and Chebyshev series: how the pair curves are stored and
evaluated (numpy only at evaluation; scipy fits them once).

* :class:`PiecewiseCubic` -- a cubic spline in scipy's piecewise-polynomial
  form, evaluated and integrated with numpy alone, bit for bit as scipy does;
* :func:`chebyshev_coefficients`, :func:`chebyshev_fit`,
  :func:`chebyshev_eval` -- the smooth pieces of a pair curve as Chebyshev
  series, for symbolic and compiled evaluation (docs/stiffness.md,
  "Chebyshev form").
"""
from __future__ import annotations

import numpy as np

__all__ = ["PiecewiseCubic", "brentq", "chebyshev_coefficients", "chebyshev_truncate", "chebyshev_fit",
           "chebyshev_eval", "CHEBYSHEV_TOL"]


# scipy.interpolate, scipy.optimize and pandas cost about two seconds of start-up
# together: imported on first use (a cached TVMS needs no root and no table).
def brentq(f, a, b, **kw):
    """:func:`scipy.optimize.brentq`, imported on first use."""
    from scipy.optimize import brentq as _brentq

    return _brentq(f, a, b, **kw)


def _cubic_spline():
    from scipy.interpolate import CubicSpline

    return CubicSpline


class PiecewiseCubic:
    """A cubic spline in scipy's piecewise-polynomial form, evaluated and
    integrated with numpy alone, bit for bit as :class:`scipy.interpolate.PPoly`
    does it (same interval search, same Horner order, same antiderivative
    sum; tested against scipy).

    Why: the pair curves are fitted once with :class:`scipy.interpolate.CubicSpline`
    and then only evaluated; loading them from the TVMS cache must not import
    scipy.interpolate (with scipy.optimize and scipy.special it costs about
    as much as the whole rest of a command's start-up).

    Parameters
    ----------
    c : ndarray (4, n, ...)
        Coefficients of ``(u - x_j)^3 .. (u - x_j)^0`` on piece ``j``.
    x : ndarray (n + 1,)
        Knots, increasing.
    axis : int
        Where the interpolation axis goes in the result (scipy's ``axis``).
    """

    __slots__ = ("c", "x", "axis")
    #: as scipy's ``extrapolate=True``: the end pieces continue beyond the knots
    extrapolate = True

    def __init__(self, c, x, axis: int = 0):
        self.c = np.asarray(c, dtype=float)
        self.x = np.asarray(x, dtype=float)
        self.axis = int(axis)

    @classmethod
    def from_spline(cls, sp) -> "PiecewiseCubic":
        """The same polynomial as a fitted scipy ``CubicSpline``/``PPoly``."""
        return cls(sp.c, sp.x, sp.axis)

    def __getstate__(self):
        return (self.c, self.x, self.axis)

    def __setstate__(self, state):
        self.c, self.x, self.axis = state

    def _interval(self, u: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self.x, u, side="right") - 1, 0, self.x.size - 2)

    def __call__(self, u) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        shape = u.shape
        uf = u.ravel()
        i = self._interval(uf)
        s = uf - self.x[i]
        c = self.c[:, i]
        if c.ndim > 2:
            s = s.reshape(s.shape + (1,) * (c.ndim - 2))
        # scipy's evaluate_poly1: res = c3 + c2 s + c1 s^2 + c0 s^3, left to right, z = s, s s, (s s) s
        z = s
        res = c[3] + c[2] * z
        z = z * s
        res = res + c[1] * z
        z = z * s
        res = res + c[0] * z
        res = res.reshape(shape + self.c.shape[2:])
        if self.axis and self.c.ndim > 2 and len(shape):
            res = np.moveaxis(res, list(range(len(shape))), list(range(self.axis, self.axis + len(shape))))
        return res

    def _antiderivative(self, s: float, ip: int):
        res = 0.0
        z = s
        for kp in range(4):
            res = res + self.c[3 - kp, ip] * z * (1.0 / (kp + 1))
            if kp < 3:
                z = z * s
        return res

    def integrate(self, a: float, b: float):
        """``int_a^b`` of the spline (extrapolated beyond the knots), as
        ``PPoly.integrate``: the sum over the pieces of the local
        antiderivative's differences."""
        sign = 1.0
        if b < a:
            a, b, sign = b, a, -1.0
        x = self.x
        i0, i1 = (int(v) for v in self._interval(np.array([a, b], dtype=float)))
        tot = 0.0
        for ip in range(i0, i1 + 1):
            va = self._antiderivative(b - x[ip] if ip == i1 else x[ip + 1] - x[ip], ip)
            vb = self._antiderivative(a - x[ip] if ip == i0 else 0.0, ip)
            tot = tot + (va - vb)
        return sign * tot


def chebyshev_coefficients(values: np.ndarray) -> np.ndarray:
    """Chebyshev coefficients of the polynomial interpolating ``values`` at the
    Chebyshev-Lobatto points ``t_j = -cos(pi j / n)``, ``j = 0..n`` (increasing
    in ``[-1, 1]``): ``p(t) = sum_k c_k T_k(t)``, exact for degree ``<= n``.

    A discrete cosine transform of type I (O(n^2) here; ``n`` is a few hundred
    at most).
    """
    v = np.asarray(values, dtype=float)
    n = v.size - 1
    if n < 1:
        return v.copy()
    # t_j = -cos(pi j/n) = cos(pi (n - j)/n): reverse to the usual DCT-I order
    f = v[::-1]
    j = np.arange(n + 1)
    w = np.ones(n + 1)
    w[0] = w[-1] = 0.5
    c = (2.0 / n) * (np.cos(np.pi * np.outer(j, j) / n) @ (w * f))
    c[0] *= 0.5
    c[-1] *= 0.5
    return c


def chebyshev_truncate(c: np.ndarray, scale: float, tol: float) -> np.ndarray:
    """``c`` without its trailing coefficients below ``tol * scale`` (at least one kept)."""
    c = np.asarray(c, dtype=float)
    big = np.nonzero(np.abs(c) > tol * scale)[0]
    return c[:(int(big[-1]) + 1 if big.size else 1)].copy()


def chebyshev_fit(f, a: float, b: float, *, scale: float, tol: float = 1e-14, n0: int = 32,
                  n_max: int = 1024) -> np.ndarray:
    """Chebyshev series of ``f`` on ``[a, b]`` (in ``t = (2u - a - b)/(b - a)``),
    by interpolation at ``n + 1`` Chebyshev-Lobatto points, ``n`` doubled from
    ``n0`` until the last eighth of the coefficients is below ``tol * scale``;
    truncated at ``tol * scale``."""
    n = int(n0)
    while True:
        u = a + 0.5 * (b - a) * (1.0 - np.cos(np.pi * np.arange(n + 1) / n))
        c = chebyshev_coefficients(np.asarray(f(u), dtype=float))
        if np.max(np.abs(c[-(n // 8 + 1):])) <= tol * scale or 2 * n > n_max:
            return chebyshev_truncate(c, scale, tol)
        n *= 2


def chebyshev_eval(c: np.ndarray, a: float, b: float, u) -> np.ndarray:
    """Evaluate the Chebyshev series ``c`` on ``[a, b]`` at ``u`` (numpy)."""
    t = (2.0 * np.asarray(u, dtype=float) - (a + b)) / (b - a)
    return np.polynomial.chebyshev.chebval(t, c)


#: Truncation tolerance of the Chebyshev series of the pair curves, relative to
#: the curve's maximum: the series then agree with the PEM values they
#: interpolate to ~1e-14 of the maximum (docs/stiffness.md).
CHEBYSHEV_TOL = 1e-14
