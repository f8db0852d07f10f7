"""Small reference systems with known behaviour, for solver tests and docs.

They run through exactly the same code as the gearbox: each is a
:class:`casgear.model.system.System`.

* :func:`forced_oscillator` -- ``x'' + 2 zeta w0 x' + w0^2 x = F cos(Omega tau)``,
  with its exact solution :func:`forced_oscillator_exact`.  ``forcing="tau"``
  uses the time symbol directly, ``forcing="excitation"`` takes
  ``cos``/``sin`` of the forcing phase from an :class:`Excitation` (the path
  the gearbox uses).
* The Duffing oscillator is :func:`casgear.model.examples.duffing` (one
  definition; ``duffing(alpha=1.0, beta=0.1)`` is the stable period-1 case
  these tests use).
* :func:`table_oscillator` -- a parametrically excited oscillator with a
  dead zone whose stiffness is a jumpy periodic table over ``period_cycles``
  base periods (a one-mesh caricature of a faulty TVMS).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from casgear.model.system import Excitation, System, TableExcitation

__all__ = [
    "forced_oscillator",
    "forced_oscillator_exact",
    "table_oscillator",
    "CosSinPhase",
]


class CosSinPhase:
    """Picklable excitation ``[cos(2 pi phi), sin(2 pi phi)]`` (period 1 cycle)."""

    def __call__(self, phi: np.ndarray) -> np.ndarray:
        a = 2 * np.pi * np.asarray(phi, dtype=float)
        return np.vstack([np.cos(a), np.sin(a)])


def forced_oscillator(*, forcing: str = "tau", omega: float = 1.3, zeta: float = 0.05, w0: float = 1.0,
                      force: float = 1.0) -> System:
    """Forced linear oscillator, states ``(x, v)``, params ``(omega, zeta, w0, F)``.

    Parameters
    ----------
    forcing : {"tau", "excitation"}
        ``"tau"``: ``F cos(omega tau)`` from the time symbol; ``"excitation"``:
        ``F s_0`` with ``s = (cos 2 pi phi, sin 2 pi phi)``, ``phi = tau / T``.
    omega, zeta, w0, force : float
        Defaults of the parameters (dimensionless).  Base period ``2 pi / omega``.
    """
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 4)
    om, ze, w, F = p[0], p[1], p[2], p[3]
    tau = ca.SX.sym("tau")
    names = dict(states=("x", "v"), params=("omega", "zeta", "w0", "F"))
    if forcing == "tau":
        rhs = ca.vertcat(x[1], -2 * ze * w * x[1] - w ** 2 * x[0] + F * ca.cos(om * tau))
        return System.from_ode("forced_oscillator", x, rhs, p=p, tau=tau, defaults=[omega, zeta, w0, force],
                               period=2 * ca.pi / om, outputs={"x": x[0]}, **names)
    if forcing != "excitation":
        raise ValueError(f"forcing = {forcing!r}: must be 'tau' or 'excitation'")
    s = ca.SX.sym("s", 2)
    rhs = ca.vertcat(x[1], -2 * ze * w * x[1] - w ** 2 * x[0] + F * s[0])
    f = ca.Function("forced_oscillator_exc_rhs", [tau, x, p, s], [rhs], ["tau", "x", "p", "s"], ["xdot"])
    T = ca.Function("forced_oscillator_exc_period", [p], [2 * ca.pi / om], ["p"], ["T"])
    exc = Excitation(("cos", "sin"), 1, CosSinPhase())
    return System(name="forced_oscillator_exc", states=names["states"], params=names["params"],
                  defaults=np.array([omega, zeta, w0, force]), rhs=f, period=T, excitation=exc)


def forced_oscillator_exact(tau: np.ndarray, x0: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Exact solution ``(len(tau), 2)`` of :func:`forced_oscillator` from ``x0`` at ``tau = 0``.

    Valid for ``0 <= zeta < 1`` (underdamped) and ``omega != w0`` if ``zeta == 0``.
    """
    om, ze, w, F = (float(v) for v in p)
    tau = np.asarray(tau, dtype=float)
    # particular solution A cos + B sin from the complex amplitude
    H = F / (w ** 2 - om ** 2 + 2j * ze * w * om)
    A, B = H.real, -H.imag
    xp = A * np.cos(om * tau) + B * np.sin(om * tau)
    vp = -A * om * np.sin(om * tau) + B * om * np.cos(om * tau)
    # homogeneous part matching the initial state
    wd = w * np.sqrt(1 - ze ** 2)
    a = ze * w
    c1 = x0[0] - A
    c2 = (x0[1] - B * om + a * c1) / wd
    e = np.exp(-a * tau)
    xh = e * (c1 * np.cos(wd * tau) + c2 * np.sin(wd * tau))
    vh = e * ((-a * c1 + wd * c2) * np.cos(wd * tau) + (-a * c2 - wd * c1) * np.sin(wd * tau))
    return np.column_stack([xp + xh, vp + vh])


def _jumpy_table(period_cycles: int, points_per_cycle: int, fault_depth: float) -> np.ndarray:
    """A TVMS-like table: 1.2 in 'double contact', 0.8 in 'single contact',
    with a dip in the first base cycle (the 'chipped tooth')."""
    m = period_cycles * points_per_cycle
    phi = np.arange(m) / points_per_cycle
    frac = phi % 1.0
    k = np.where(frac < 0.6, 1.2, 0.8)
    k = np.where(phi < 1.0, k * (1 - fault_depth), k)
    ste = np.vstack([np.cos(2 * np.pi * phi), np.sin(2 * np.pi * phi)])
    return np.vstack([k, ste])


def table_oscillator(*, period_cycles: int = 3, points_per_cycle: int = 64, omega: float = 0.8,
                     zeta: float = 0.05, backlash: float = 0.5, load: float = 1.0, ste: float = 0.3,
                     fault_depth: float = 0.3, smooth: bool = False) -> System:
    """One-mesh caricature of a geared system: ``x'' + 2 zeta x' + k(phi) f_b(x - e) = F``.

    ``k(phi)`` is a periodic table over ``period_cycles`` base cycles with
    jumps (double/single contact) and a weaker first cycle (the fault);
    ``e = ste * sin(2 pi phi)``; ``f_b`` the dead zone of half-width ``b``.
    ``smooth=True`` replaces the table by ``1 + 0.2 cos(2 pi phi)`` (no
    jumps, one-cycle period): RK4 is then fourth order.

    States ``(x, v)``; params ``(omega, zeta, b, F, ste)``; base period ``2 pi / omega``.
    """
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 5)
    tau = ca.SX.sym("tau")
    s = ca.SX.sym("s", 3)
    om, ze, b, F, ea = (p[i] for i in range(5))
    d = x[0] - ea * s[2]
    fb = ca.if_else(d > b, d - b, ca.if_else(d < -b, d + b, 0))
    rhs = ca.vertcat(x[1], -2 * ze * x[1] - s[0] * fb + F)
    name = "table_oscillator_smooth" if smooth else "table_oscillator"
    f = ca.Function(f"{name}_rhs", [tau, x, p, s], [rhs], ["tau", "x", "p", "s"], ["xdot"])
    T = ca.Function(f"{name}_period", [p], [2 * ca.pi / om], ["p"], ["T"])
    if smooth:
        exc = Excitation(("k", "cos", "sin"), 1, _SmoothK(), table_points_per_cycle=points_per_cycle)
    else:
        vals = _jumpy_table(period_cycles, points_per_cycle, fault_depth)
        exc = Excitation(("k", "cos", "sin"), period_cycles, TableExcitation(vals, period_cycles),
                         table_points_per_cycle=points_per_cycle)
    out = ca.Function(f"{name}_out", [tau, x, p, s], [d], ["tau", "x", "p", "s"], ["y"])
    return System(name=name, states=("x", "v"), params=("omega", "zeta", "b", "F", "ste"),
                  defaults=np.array([omega, zeta, backlash, load, ste]), rhs=f, period=T, excitation=exc,
                  outputs=out, output_names=("dte",))


class _SmoothK:
    """Picklable smooth excitation ``[1 + 0.2 cos 2 pi phi, cos 2 pi phi, sin 2 pi phi]``."""

    def __call__(self, phi: np.ndarray) -> np.ndarray:
        a = 2 * np.pi * np.asarray(phi, dtype=float)
        return np.vstack([1 + 0.2 * np.cos(a), np.cos(a), np.sin(a)])
