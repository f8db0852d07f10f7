r"""Damped Mathieu equation: monodromy, multipliers and the first (2:1) tongue.

Equation
--------
``x'' + 2 zeta x' + (delta + epsilon cos tau) x = 0``, period ``2 pi``,
states ``(x, v)``, parameters by name ``delta, epsilon, zeta``.

Monodromy (method)
------------------
:func:`monodromy` integrates the fundamental matrix over ``[0, 2 pi]`` with a
fixed-step Taylor-series method of high order (default 32 steps of order 24):
around each step centre ``tau_c`` the Taylor coefficients of ``x`` follow
exactly from

``(n+2)(n+1) a_{n+2} = -2 zeta (n+1) a_{n+1} - delta a_n - epsilon sum_j c_j a_{n-j}``,
``c_j = cos(tau_c + j pi/2) / j!``,

so the only errors are the truncation of the series (far below 1e-16 here)
and round-off.  The same code runs in ``mpmath`` arithmetic
(:func:`monodromy_mp`) as an arbitrary-precision reference.  Measured
accuracy of the double-precision monodromy: ~1e-15 relative to the
30-digit result for ``|delta|, |epsilon| <~ 2``; Liouville ``det M = exp(-4
pi zeta)`` holds to ~1e-15 (checked in tests/test_oracles.py, also against
DOP853 at rtol 1e-13).

First tongue
------------
For ``zeta = 0`` the 2:1 tongue is bounded by the curves where a multiplier
equals -1 (4 pi-periodic solutions).  Its boundary as a power series in
``epsilon`` is derived exactly (rational coefficients) by
:func:`tongue_series_coefficients` from the continued-fraction (Hill
recurrence) of the 4 pi-periodic solutions
``x = sum_{m odd} A_m cos(m tau/2)`` (branch -1, lower) or
``B_m sin(m tau/2)`` (branch +1, upper):

``delta = 1/4 +- eps/2 - eps^2/8 -+ eps^3/32 - eps^4/384 +- 11 eps^5/4608
+ 49 eps^6/36864 +- 55 eps^7/294912 - 83 eps^8/552960 -+ ...``

(verified against the numerical boundary: the 12th-order truncation error
is below 3e-3 eps^13 for eps <= 0.2, e.g. 3e-13 at eps = 0.3).

:func:`tongue_boundary` solves ``det(M + I) = 0`` (``1 + tr M + det M``)
for ``delta`` by Brent's method to ~1e-15 (for any zeta).  See the README
for the truncation error of the series.
"""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from scipy.optimize import brentq

from ._common import sort_multipliers

__all__ = ["rhs", "monodromy", "monodromy_mp", "multipliers", "tongue_boundary",
           "tongue_series_coefficients", "tongue_series", "sort_multipliers", "TONGUE_SERIES"]


def _get(p, kw):
    d = dict(p or {})
    d.update(kw)
    d.setdefault("zeta", 0.0)
    for n in ("delta", "epsilon"):
        if n not in d:
            raise KeyError(f"missing parameter {n!r}; need delta, epsilon (zeta) by name")
    return float(d["delta"]), float(d["epsilon"]), float(d["zeta"])




def rhs(tau, y, p=None, **kw):
    """``(v, -2 zeta v - (delta + epsilon cos tau) x)``."""
    d, e, z = _get(p, kw)
    return np.array([y[1], -2 * z * y[1] - (d + e * math.cos(tau)) * y[0]])


def monodromy(p=None, n_steps=32, order=24, **kw):
    """Monodromy matrix over ``[0, 2 pi]`` (Taylor series, double precision).

    Returns the 2x2 ``M`` whose columns are the solutions at ``2 pi`` from
    ``(x, v) = (1, 0)`` and ``(0, 1)``.  The step matrices of all ``n_steps``
    steps are built at once (the recurrence is vectorised over the steps)
    and multiplied in order; the truncation term ``h^order / order!`` is
    below 1e-30 for the defaults (h = 2 pi / 32)."""
    d, e, z = _get(p, kw)
    h = 2 * math.pi / n_steps
    tc = h * np.arange(n_steps)
    base = np.array([np.cos(tc), -np.sin(tc), -np.cos(tc), np.sin(tc)])
    fact = np.cumprod(np.r_[1.0, np.arange(1, order + 1)])
    c = base[np.arange(order + 1) % 4] / fact[:, None]           # (order+1, n_steps)
    a = np.zeros((order + 1, n_steps, 2))
    a[0, :, 0] = 1.0
    a[1, :, 1] = 1.0
    for n in range(order - 1):
        conv = np.einsum("js,jsk->sk", c[:n + 1], a[n::-1])
        a[n + 2] = (-2 * z * (n + 1) * a[n + 1] - d * a[n] - e * conv) / ((n + 2) * (n + 1))
    hp = h ** np.arange(order + 1)
    dhp = np.arange(order + 1) * np.r_[0.0, h ** np.arange(order)]
    steps = np.stack([np.einsum("n,nsk->sk", hp, a), np.einsum("n,nsk->sk", dhp, a)], axis=1)  # (s, 2, 2)
    M = np.eye(2)
    for S in steps:
        M = S @ M
    return M


def monodromy_mp(p=None, dps=30, n_steps=32, order=36, **kw):
    """Monodromy in mpmath arithmetic at ``dps`` digits (reference; slow: ~0.5 s)."""
    import mpmath as mp

    d, e, z = _get(p, kw)
    with mp.workdps(dps + 5):
        d, e, z = mp.mpf(d), mp.mpf(e), mp.mpf(z)
        h = 2 * mp.pi / n_steps
        cols = [[mp.mpf(1), mp.mpf(0)], [mp.mpf(0), mp.mpf(1)]]
        for i in range(n_steps):
            tc = i * h
            ct, st = mp.cos(tc), mp.sin(tc)
            base = [ct, -st, -ct, st]
            c = [base[j % 4] / mp.factorial(j) for j in range(order + 1)]
            new = []
            for (x0, v0) in cols:
                a = [x0, v0]
                for n in range(order - 1):
                    conv = mp.fsum(c[j] * a[n - j] for j in range(n + 1))
                    a.append((-2 * z * (n + 1) * a[n + 1] - d * a[n] - e * conv) / ((n + 2) * (n + 1)))
                x1 = mp.fsum(a[n] * h ** n for n in range(order + 1))
                v1 = mp.fsum(n * a[n] * h ** (n - 1) for n in range(1, order + 1))
                new.append([x1, v1])
            cols = new
        M = mp.matrix([[cols[0][0], cols[1][0]], [cols[0][1], cols[1][1]]])
    return M


def multipliers(p=None, **kw):
    """Floquet multipliers (eigenvalues of :func:`monodromy`), sorted."""
    return sort_multipliers(np.linalg.eigvals(monodromy(p, **kw)))


def _g(delta, epsilon, zeta):
    M = monodromy({"delta": delta, "epsilon": epsilon, "zeta": zeta})
    return 1.0 + M[0, 0] + M[1, 1] + (M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0])


def tongue_boundary(epsilon, branch=+1, zeta=0.0, xtol=1e-15, bracket=None):
    r"""``delta`` on the boundary of the first (2:1) tongue: a multiplier equals -1.

    Solves ``det(M + I) = 1 + tr M + det M = 0`` for ``delta`` by Brent's
    method (branch +1: upper boundary ``1/4 + eps/2 + ...``, branch -1:
    lower ``1/4 - eps/2 + ...``).  The default bracket runs from the tongue's
    centre line (even part of the series, inside the tongue) to the
    series value of the boundary plus a margin; it is valid for
    ``0 < epsilon <= 1.5``.  Outside that range pass ``bracket=(lo, hi)``.
    For ``zeta > 0`` the tongue exists only above a threshold ``epsilon``
    (about ``4 zeta`` for small zeta); a ValueError is raised when the
    bracket holds no root.  Accuracy ~1e-15 in delta (limited by round-off
    of ``tr M``; checked against the 30-digit reference).
    """
    eps = float(epsilon)
    if bracket is None:
        if not 0 < eps <= 1.5:
            raise ValueError("default bracket only for 0 < epsilon <= 1.5; pass bracket=(lo, hi)")
        guess = tongue_series(eps, branch, order=8)
        w = max(0.02, 0.05 * eps ** 2)
        inside = tongue_series(eps, 0, order=8)
        lo, hi = (inside, guess + w) if branch > 0 else (guess - w, inside)
    else:
        lo, hi = map(float, bracket)
    glo, ghi = _g(lo, eps, zeta), _g(hi, eps, zeta)
    if glo * ghi > 0:
        raise ValueError(f"no tongue boundary bracketed for epsilon={eps}, zeta={zeta}")
    return brentq(lambda dd: _g(dd, eps, zeta), lo, hi, xtol=xtol, rtol=4 * np.finfo(float).eps, maxiter=200)


# ---------------------------------------------------------------------------------------
# exact series of the tongue boundary
# ---------------------------------------------------------------------------------------
def _ps_mul(a, b, N):
    out = [Fraction(0)] * (N + 1)
    for i, ai in enumerate(a):
        if ai == 0:
            continue
        for j in range(N + 1 - i):
            if j < len(b):
                out[i + j] += ai * b[j]
    return out


def _ps_inv(a, N):
    if a[0] == 0:
        raise ZeroDivisionError
    inv = [Fraction(0)] * (N + 1)
    inv[0] = 1 / a[0]
    for n in range(1, N + 1):
        s = sum(a[j] * inv[n - j] for j in range(1, min(n, len(a) - 1) + 1))
        inv[n] = -s / a[0]
    return inv


def tongue_series_coefficients(order=12, branch=+1):
    r"""Exact rational coefficients ``d_n`` of ``delta(eps) = sum d_n eps^n`` on
    the boundary of the first tongue (``zeta = 0``).

    Derivation: a 4 pi-periodic solution ``sum_{m odd} A_m cos(m tau/2)``
    (branch -1) or ``B_m sin(m tau/2)`` (branch +1) of
    ``x'' + (delta + eps cos tau) x = 0`` satisfies the three-term recurrence
    ``(delta - m^2/4) A_m + eps/2 (A_{m-2} + A_{m+2}) = 0`` (m >= 3) and, for
    m = 1, ``(delta - 1/4 -+ eps/2) A_1 + eps/2 A_3 = 0`` (the sign from
    ``cos(-tau/2) = cos``, ``sin(-tau/2) = -sin``).  With
    ``R_m = A_m/A_{m-2} = -(eps/2) / (delta - m^2/4 + (eps/2) R_{m+2})``,
    ``delta = 1/4 +- eps/2 - (eps/2) R_3``, iterated as truncated power
    series in Fractions (truncating the continued fraction at m = 2 order + 3,
    which is exact to the requested order since ``R_m = O(eps)``).
    """
    N = order
    half = [Fraction(0), Fraction(1, 2)]     # eps/2
    delta = [Fraction(1, 4)] + [Fraction(0)] * N
    m_max = 2 * N + 3
    for _ in range(N + 2):
        R = [Fraction(0)] * (N + 1)          # R_{m_max + 2} = 0
        for m in range(m_max, 1, -2):
            den = list(delta)
            den[0] -= Fraction(m * m, 4)
            tail = _ps_mul(half, R, N)
            den = [den[i] + tail[i] for i in range(N + 1)]
            R = [-x for x in _ps_mul(half, _ps_inv(den, N), N)]
        new = [Fraction(0)] * (N + 1)
        new[0] = Fraction(1, 4)
        new[1] += Fraction(branch, 2)
        t = _ps_mul(half, R, N)
        new = [new[i] - t[i] for i in range(N + 1)]
        if new == delta:
            break
        delta = new
    return delta


#: Exact coefficients (branch +1, upper boundary) up to eps^12; the lower
#: branch is obtained by eps -> -eps (odd coefficients change sign).
TONGUE_SERIES = tuple(tongue_series_coefficients(12, +1))


def tongue_series(epsilon, branch=+1, order=3):
    """Truncated series of the tongue boundary up to ``eps^order``.

    ``branch = +1`` (upper), ``-1`` (lower), ``0``: the mean of the two
    (even terms only, used as a bracket inside the tongue)."""
    eps = float(epsilon)
    s = 0.0
    for n in range(order + 1):
        cn = float(TONGUE_SERIES[n])
        if n % 2:
            cn *= branch
        s += cn * eps ** n
    return s
