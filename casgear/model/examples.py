"""Classic nonlinear ODEs as :class:`~casgear.model.system.System` objects.

They run through the same solvers and analyses as the gearbox (built with
:meth:`System.from_ode`, no gear layer), and serve as oracles: known
fixed points, Lyapunov exponents, stability charts.

* :func:`duffing`  ``x'' + delta x' + alpha x + beta x^3 = gamma cos(omega tau)``
* :func:`ueda`     ``x'' + k x' + x^3 = B cos(tau)`` (Ueda's chaotic attractor at k = 0.05, B = 7.5)
* :func:`mathieu`  ``x'' + 2 zeta x' + (delta + epsilon cos(tau)) x = 0``
* :func:`lorenz`   ``x' = sigma (y - x), y' = x (rho - z) - y, z' = x y - beta z``
* :func:`deadzone_oscillator`  ``x'' + 2 zeta x' + f_b(x) = F_m + F_a cos(Omega tau)``, ``f_b`` the
  backlash dead zone: piecewise linear, solvable exactly between switchings
* :func:`van_der_pol`  ``x'' - mu (1 - x^2) x' + x = 0`` (autonomous)
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from casgear.model.system import System

__all__ = ["duffing", "ueda", "mathieu", "lorenz", "deadzone_oscillator", "van_der_pol"]


def duffing(*, delta: float = 0.2, alpha: float = -1.0, beta: float = 1.0, gamma: float = 0.3,
            omega: float = 1.2) -> System:
    """Forced Duffing oscillator; states ``x, v``; base period ``2 pi / omega``."""
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 5)
    t = ca.SX.sym("tau")
    d, a, b, g, w = (p[i] for i in range(5))
    rhs = ca.vertcat(x[1], -d * x[1] - a * x[0] - b * x[0] ** 3 + g * ca.cos(w * t))
    return System.from_ode("duffing", x, rhs, p=p, tau=t, states=("x", "v"),
                           params=("delta", "alpha", "beta", "gamma", "omega"),
                           defaults=[delta, alpha, beta, gamma, omega], period=2 * ca.pi / w,
                           meta={"equation": "x'' + delta x' + alpha x + beta x^3 = gamma cos(omega tau)"})


def ueda(*, k: float = 0.05, B: float = 7.5) -> System:
    """Ueda's oscillator; states ``x, v``; base period ``2 pi``.  The largest
    Lyapunov exponent at (0.05, 7.5) is about 0.0999 per unit time."""
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 2)
    t = ca.SX.sym("tau")
    rhs = ca.vertcat(x[1], -p[0] * x[1] - x[0] ** 3 + p[1] * ca.cos(t))
    return System.from_ode("ueda", x, rhs, p=p, tau=t, states=("x", "v"), params=("k", "B"),
                           defaults=[k, B], period=2 * ca.pi,
                           meta={"equation": "x'' + k x' + x^3 = B cos(tau)"})


def mathieu(*, delta: float = 0.25, epsilon: float = 0.1, zeta: float = 0.0) -> System:
    """Damped Mathieu equation; states ``x, v``; base period ``2 pi``.  The
    first instability tongue is ``|delta - 1/4| < epsilon / 2`` for small
    ``epsilon`` and ``zeta = 0``."""
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 3)
    t = ca.SX.sym("tau")
    rhs = ca.vertcat(x[1], -2 * p[2] * x[1] - (p[0] + p[1] * ca.cos(t)) * x[0])
    return System.from_ode("mathieu", x, rhs, p=p, tau=t, states=("x", "v"),
                           params=("delta", "epsilon", "zeta"), defaults=[delta, epsilon, zeta],
                           period=2 * ca.pi,
                           meta={"equation": "x'' + 2 zeta x' + (delta + epsilon cos tau) x = 0"})


def lorenz(*, sigma: float = 10.0, rho: float = 28.0, beta: float = 8.0 / 3.0, sample: float = 1.0) -> System:
    """The Lorenz system (autonomous); the base period is the sampling
    interval ``sample``.  Largest Lyapunov exponent about 0.906 at the
    classic parameters."""
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p", 3)
    s, r, b = p[0], p[1], p[2]
    rhs = ca.vertcat(s * (x[1] - x[0]), x[0] * (r - x[2]) - x[1], x[0] * x[1] - b * x[2])
    return System.from_ode("lorenz", x, rhs, p=p, states=("x", "y", "z"), params=("sigma", "rho", "beta"),
                           defaults=[sigma, rho, beta], period=float(sample),
                           meta={"equation": "x' = sigma (y - x), y' = x (rho - z) - y, z' = x y - beta z"})


def deadzone_oscillator(*, zeta: float = 0.05, F_m: float = 0.1, F_a: float = 0.3, omega: float = 1.0,
                        b: float = 1.0) -> System:
    """The piecewise-linear backlash oscillator
    ``x'' + 2 zeta x' + f_b(x) = F_m + F_a cos(omega tau)``.

    ``f_b(x) = x - b`` for ``x > b`` (drive flank), ``0`` for ``|x| <= b``
    (separated), ``x + b`` for ``x < -b`` (back flank): the gear mesh of
    DESIGN.md reduced to one degree of freedom with unit stiffness and unit
    natural frequency.  Linear with constant coefficients between
    switchings, so it has an exact solution (the test oracle).  States
    ``x, v``; params ``zeta, F_m, F_a, omega, b``; base period
    ``2 pi / omega``; output ``x`` (the deflection).
    """
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 5)
    t = ca.SX.sym("tau")
    ze, Fm, Fa, w, bb = (p[i] for i in range(5))
    f = ca.fmax(x[0] - bb, 0) + ca.fmin(x[0] + bb, 0)
    rhs = ca.vertcat(x[1], -2 * ze * x[1] - f + Fm + Fa * ca.cos(w * t))
    sysm = System.from_ode("deadzone_oscillator", x, rhs, p=p, tau=t, states=("x", "v"),
                           params=("zeta", "F_m", "F_a", "omega", "b"), defaults=[zeta, F_m, F_a, omega, b],
                           period=2 * ca.pi / w, outputs={"x": x[0]},
                           meta={"equation": "x'' + 2 zeta x' + f_b(x) = F_m + F_a cos(omega tau)"})
    # nothing declared: the dead zone is found in the graph (sysm.switching)
    import dataclasses

    return dataclasses.replace(sysm, param_bounds={"zeta": (0.0, np.inf), "omega": (1e-9, np.inf),
                                                   "b": (0.0, np.inf)})


def van_der_pol(*, mu: float = 1.0, sample: float = 1.0) -> System:
    """Van der Pol's oscillator ``x'' - mu (1 - x^2) x' + x = 0`` (autonomous;
    the base period is the sampling interval ``sample``).  Its limit cycle
    at ``mu = 1`` has period 6.663286859323130."""
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 1)
    rhs = ca.vertcat(x[1], p[0] * (1 - x[0] ** 2) * x[1] - x[0])
    return System.from_ode("van_der_pol", x, rhs, p=p, states=("x", "v"), params=("mu",), defaults=[mu],
                           period=float(sample), meta={"equation": "x'' - mu (1 - x^2) x' + x = 0"})
