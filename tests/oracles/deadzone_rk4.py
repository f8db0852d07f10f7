r"""Fixed-step RK4 on the dead-zone oscillator with every crossing located EXACTLY on the RK4 sub-step.

What it is for: telling apart the two errors of an event-located RK4 map, the method's own
truncation on the smooth pieces and the location of the switchings.  This map takes the same
steps ``h = T / S`` as any fixed-step RK4 (``T = 2 pi / Omega``, step ``n`` from ``n h``); inside a
step, while the trial step of the current region ends across a boundary ``x = +-b``, the crossing
is the root ``H*`` of ``g(RK4_H(t_a, y_a)) = 0`` over the sub-step length ``H`` (Brent's method to
~1e-16: the crossing of the RK4 sub-step itself, with no interpolant), the state ``RK4_{H*}`` is put
on the boundary, the region switched and the rest of the step taken from there.  So the only error
left is RK4's truncation on the smooth pieces (each one RK4 step of length <= h): a map whose
location is exact.  An event-located RK4 whose location is right must agree with it far below that
truncation (tests/test_event_location_oracle.py).

Same equation, parameters (by name) and regions as :mod:`tests.oracles.deadzone`; numpy and scipy
only, nothing from casgear.  Regions: +1 drive flank ``x > b``, 0 separated, -1 back flank
``x < -b``; the switching functions are ``x - b`` and ``x + b`` with their signs carried.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from tests.oracles.deadzone import _params

__all__ = ["period_map_rk4", "fixed_point_rk4"]

#: Crossings per step at most (the dead zone has two surfaces; more means a step far too long).
_MAX_EVENTS = 8


def _field(q, t, y, r):
    x, v = y
    fx = (x - q["b"]) if r == 1 else ((x + q["b"]) if r == -1 else 0.0)
    return np.array([v, q["F_m"] + q["F_a"] * math.cos(q["Omega"] * t) - 2 * q["zeta"] * v - fx])


def _rk4(q, t, y, H, r):
    k1 = _field(q, t, y, r)
    k2 = _field(q, t + H / 2, y + H / 2 * k1, r)
    k3 = _field(q, t + H / 2, y + H / 2 * k2, r)
    k4 = _field(q, t + H, y + H * k3, r)
    return y + H / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _g(q, y):
    return np.array([y[0] - q["b"], y[0] + q["b"]])


def _region(sig):
    return 1 if sig[0] > 0 else (-1 if sig[1] < 0 else 0)


def _step(q, t, y, h, sig):
    ta, ya, rem = t, y, h
    for _ in range(_MAX_EVENTS + 1):
        r = _region(sig)
        yb = _rk4(q, ta, ya, rem, r)
        mism = np.nonzero(_g(q, yb) * sig < 0)[0]
        if not mism.size:
            return yb, sig
        roots = [(brentq(lambda H, i=i: _g(q, _rk4(q, ta, ya, H, r))[i], 0.0, rem, xtol=1e-16, rtol=1e-15,
                         maxiter=200), i) for i in mism]
        H, i = min(roots)
        ya = _rk4(q, ta, ya, H, r)
        ya[0] = q["b"] if i == 0 else -q["b"]
        ta, rem = ta + H, rem - H
        sig = sig.copy()
        sig[i] = -sig[i]
    raise RuntimeError(f"more than {_MAX_EVENTS} crossings in one step at t = {t}: the step is too long")


def period_map_rk4(x0, p, S: int, k: int = 1) -> np.ndarray:
    """The state after ``k`` forcing periods of ``S`` RK4 steps each from ``x0 = (x, v)`` at ``tau = 0``."""
    q = _params(p)
    h = 2 * math.pi / q["Omega"] / S
    y = np.array(x0, dtype=float).reshape(2)
    sig = np.where(_g(q, y) >= 0, 1, -1)
    for n in range(S * k):
        y, sig = _step(q, n * h, y, h, sig)
    return y


def fixed_point_rk4(x_exact, monodromy, p, S: int, k: int = 1, iterations: int = 2) -> np.ndarray:
    """The fixed point of :func:`period_map_rk4` near the exact orbit's start ``x_exact``.

    Newton's iteration with the exact flow's monodromy ``monodromy`` as its matrix (a chord method:
    the RK4 map's own Jacobian differs from it by O(h^4), so each iteration shrinks the residual by
    that factor; two iterations leave ~1e-12 of an O(1e-6) shift)."""
    x = np.array(x_exact, dtype=float).reshape(2)
    A = np.eye(2) - np.asarray(monodromy, dtype=float)
    for _ in range(iterations):
        x = x + np.linalg.solve(A, period_map_rk4(x, p, S, k) - x)
    return x
