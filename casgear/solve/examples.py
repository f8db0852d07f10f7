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
* :func:`square_oscillator` -- a linear oscillator driven by a square wave
  with jumps at published breakpoints, with its exact solution
  :func:`square_oscillator_exact` (piecewise matrix exponentials).

Every excitation here also has its symbolic form ``casadi(phi, at=None)``
(:meth:`casgear.model.system.Excitation.function`).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from casgear.model.system import SNAP, Excitation, System, TableExcitation, wrap_phase
from casgear.model.switching import SwitchingHints

__all__ = [
    "forced_oscillator",
    "forced_oscillator_exact",
    "table_oscillator",
    "square_oscillator",
    "square_oscillator_exact",
    "CosSinPhase",
    "SquareWave",
]


class CosSinPhase:
    """Picklable excitation ``[cos(2 pi phi), sin(2 pi phi)]`` (period 1 cycle)."""

    def __call__(self, phi: np.ndarray) -> np.ndarray:
        a = 2 * np.pi * np.asarray(phi, dtype=float)
        return np.vstack([np.cos(a), np.sin(a)])

    def casadi(self, phi, at=None) -> ca.SX:
        """The same signals as CasADi SX of the phase ``phi`` (smooth; ``at`` unused)."""
        a = 2 * np.pi * phi
        return ca.vertcat(ca.cos(a), ca.sin(a))


class SquareWave:
    """Picklable square wave: ``s = +1`` on ``[e_0, e_1)``, ``-1`` on
    ``[e_1, e_2)``, ``+1`` on ``[e_2, e_3)``, ... over ``[0, period_cycles)``
    (``edges`` sorted, ``e_0 = 0``), periodic; right-continuous (at a jump
    ``sample`` gives the value after it).  Publishes its jumps as
    ``breakpoints()``.
    """

    def __init__(self, edges, period_cycles: int = 1):
        self.edges = np.asarray(edges, dtype=float)
        self.period_cycles = int(period_cycles)
        if not (self.edges.size and self.edges[0] == 0.0 and np.all(np.diff(self.edges) > 0)
                and self.edges[-1] < self.period_cycles):
            raise ValueError(f"SquareWave edges {self.edges.tolist()}: must start at 0, increase and stay "
                             f"below period_cycles = {self.period_cycles}")

    def __call__(self, phi: np.ndarray) -> np.ndarray:
        u = np.mod(np.asarray(phi, dtype=float), self.period_cycles)
        n = np.searchsorted(self.edges, u, side="right")
        return np.where(n % 2 == 1, 1.0, -1.0)[None, :]

    def breakpoints(self) -> np.ndarray:
        return self.edges

    def casadi(self, phi, at=None) -> ca.SX:
        """``s`` as CasADi SX: constant between breakpoints, the piece chosen
        by ``at`` (default ``phi``), right-continuous."""
        u, _ = wrap_phase(phi, at, float(self.period_cycles))
        # number of edges <= u, mod 2 (SNAP: a float breakpoint selects the piece it starts)
        cnt = ca.SX(0)
        for e in self.edges[1:]:
            cnt = cnt + ca.if_else(u >= float(e) - SNAP, 1, 0)
        return ca.if_else(ca.fmod(cnt, 2) == 0, 1.0, -1.0)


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
    # the dead zone is found in the rhs; the hint names it after the mesh
    hints = SwitchingHints(("mesh",), ca.Function(f"{name}_deflection_hint", [tau, x, p, s], [d],
                                                  ["tau", "x", "p", "s"], ["d"]))
    return System(name=name, states=("x", "v"), params=("omega", "zeta", "b", "F", "ste"),
                  defaults=np.array([omega, zeta, backlash, load, ste]), rhs=f, period=T, excitation=exc,
                  outputs=out, output_names=("dte",), switching_hints=hints)


class _SmoothK:
    """Picklable smooth excitation ``[1 + 0.2 cos 2 pi phi, cos 2 pi phi, sin 2 pi phi]``."""

    def __call__(self, phi: np.ndarray) -> np.ndarray:
        a = 2 * np.pi * np.asarray(phi, dtype=float)
        return np.vstack([1 + 0.2 * np.cos(a), np.cos(a), np.sin(a)])

    def casadi(self, phi, at=None) -> ca.SX:
        a = 2 * np.pi * phi
        return ca.vertcat(1 + 0.2 * ca.cos(a), ca.cos(a), ca.sin(a))


def square_oscillator(edges=(0.0, 1 / np.pi), period_cycles: int = 1, *, omega: float = 0.8, zeta: float = 0.05,
                      force: float = 0.3, square: float = 0.5) -> System:
    """``x'' + 2 zeta x' + x = F1 cos(omega tau) + F2 s(phi)``, ``s`` a
    :class:`SquareWave` with jumps at ``edges`` (cycles over
    ``period_cycles``): a linear system whose forcing jumps at known phases.

    States ``(x, v)``; params ``(omega, zeta, F1, F2)``; base period
    ``2 pi / omega``.  Exact solution: :func:`square_oscillator_exact`.
    """
    x, p, t, s = ca.SX.sym("x", 2), ca.SX.sym("p", 4), ca.SX.sym("tau"), ca.SX.sym("s", 1)
    rhs = ca.vertcat(x[1], -2 * p[1] * x[1] - x[0] + p[2] * ca.cos(p[0] * t) + p[3] * s[0])
    exc = Excitation(("square",), int(period_cycles), SquareWave(edges, period_cycles))
    return System(name="square_oscillator", states=("x", "v"), params=("omega", "zeta", "F1", "F2"),
                  defaults=np.array([omega, zeta, force, square]),
                  rhs=ca.Function("square_oscillator_rhs", [t, x, p, s], [rhs], ["tau", "x", "p", "s"], ["xdot"]),
                  period=ca.Function("square_oscillator_period", [p], [2 * ca.pi / p[0]], ["p"], ["T"]),
                  excitation=exc)


def square_oscillator_exact(system: System, x0, p, n_periods: int, cycle0: int = 0) -> np.ndarray:
    """States ``(n_periods, 2)`` of :func:`square_oscillator` at the ends of
    base cycles ``cycle0 + 1 .. cycle0 + n_periods`` from ``x0`` at
    ``tau = cycle0 T``: the augmented system ``[x, v, cos, sin, s]`` is linear
    and autonomous between jumps, so each piece is one matrix exponential."""
    from scipy.linalg import expm

    om, zeta, F1, F2 = (float(v) for v in p)
    T = 2 * np.pi / om
    A = np.zeros((5, 5))
    A[0, 1], A[1, 0], A[1, 1], A[1, 2], A[1, 4] = 1, -1, -2 * zeta, F1, F2
    A[2, 3], A[3, 2] = -om, om  # (cos, sin)(omega tau)
    t0 = cycle0 * T
    z = np.array([x0[0], x0[1], np.cos(om * t0), np.sin(om * t0), 0.0])
    pc = system.period_cycles
    edges = system.excitation.breakpoints()
    jumps = np.concatenate([edges + k * pc for k in range(cycle0 // pc, (cycle0 + n_periods) // pc + 2)])
    out = []
    for c in range(cycle0, cycle0 + n_periods):
        cuts = np.concatenate([[c], jumps[(jumps > c) & (jumps < c + 1)], [c + 1]])
        for a, b in zip(cuts[:-1], cuts[1:]):
            z[4] = system.excitation.sample(np.array([0.5 * (a + b)]))[0, 0]
            z = expm(A * (b - a) * T) @ z
        out.append(z[:2].copy())
    return np.array(out)
