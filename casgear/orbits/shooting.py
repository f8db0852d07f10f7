"""The shooting family on the RK4 period map: single and multiple shooting,
forced and autonomous orbits (one method of the protocol, :class:`ShootingMethod`).

Both find a fixed point of the *discrete* map that the brute-force sweeps
iterate (:func:`casgear.solve.solver_for`: the same steps per period, grid and
compiled library), so an orbit found here is the point a converged bifurcation
diagram shows, to the Newton tolerance, not an approximation of it.  The
difference from the ODE's own orbit is the RK4 discretisation error;
``orbit.accuracy`` estimates it (the orbit of the map with twice the steps).
The map is used through its public interface only (``advance``,
``advance_tangent``, ``advance_tangent_p``, ``dense``, ``settings``).

Segments
--------
The orbit's window (``k`` base periods from base cycle ``cycle0``) is cut into
``m = k * segments_per_period`` segments, each a run of consecutive steps of
the same map (``segments_per_period > 1``: the same ODE with base period ``T /
n``, :func:`subdivided_system`).  Each segment's end ``e_j`` and its Jacobians
``J_j = de_j/dx_j``, ``B_j = de_j/dlam`` come from one compiled tangent call.

* **shooting** (``Shooting``): the unknown is the start ``x0``; the segments
  are chained, ``F(x0) = P^k(x0) - x0``, and the Newton matrix is condensed,
  ``M - I`` with ``M = J_m ... J_1``.
* **multiple shooting** (``MultipleShooting``): every segment start is an
  unknown, ``F_j = e_j(x_j) - x_{j+1 mod m}``, and the block-cyclic matrix
  (``J_j`` on the diagonal, ``-I`` beside it) is solved sparse (SuperLU).
  Unstable orbits with large multipliers stay well conditioned because no
  segment is long.

Autonomous orbits (unknown period)
----------------------------------
The time is scaled, ``x' = T f(x)`` over unit time, and ``T`` becomes an extra
parameter of an augmented System (built and compiled once per System,
:func:`autonomous_system`): the RK4 map of one unit "base period" with ``S``
steps is the flow over ``T`` with ``h = T / S``, and the parameter tangent
gives ``dPhi/dT`` exactly.  ``T`` is an unknown, closed by the **phase
condition** ``g . (x0 - x_ref) = 0``, ``g = f(x_ref) / |f(x_ref)|``: the
hyperplane through a reference point orthogonal to the flow there (the guess
for :func:`~casgear.orbits.find_orbit`; along a branch the previous point's
start, so the section moves with the orbit).  ``steps_per_period`` counts
steps per orbit period.  The discrete map has no exact trivial multiplier:
it is 1 to the RK4 error.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Mapping

import casadi as ca
import numpy as np

from casgear.errors import ConvergenceError, InputError, Status
from casgear.model.system import Excitation, System
from casgear.orbits import floquet
from casgear.orbits.orbit import MultipleShooting, PeriodicOrbit, Shooting, sort_multipliers
from casgear.orbits.profile import deflection_extrema, poincare_outputs
from casgear.orbits.protocol import (CondensedLinearisation, GrazingTest, Linearisation, OrbitMethod,
                                     bordered_sign)
from casgear.orbits.switching import DeadZones
from casgear.solve.simulation import solver_for
from casgear.solve.settings import RK4, as_integrator

__all__ = ["ShootingMethod", "autonomous_system", "subdivided_system", "orbit_extrema", "contact_statistics",
           "hermite_eval", "LazyMapping", "rhs_along", "dense_slopes"]


class LazyMapping(Mapping):
    """A read-only mapping computed on first access (``make()``).

    The extrema and contact statistics of an orbit cost more than finding
    it (outputs are evaluated on a refined grid): a corrector or a
    continuation step never pays for them unless it looks.
    """

    def __init__(self, make: Callable[[], Mapping]):
        self._make = make
        self._data: Mapping | None = None

    def _get(self) -> Mapping:
        if self._data is None:
            self._data = dict(self._make())
            self._make = None
        return self._data

    def __getitem__(self, key):
        return self._get()[key]

    def __iter__(self):
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())

    def __repr__(self) -> str:
        return repr(self._get()) if self._data is not None else "LazyMapping(<not computed yet>)"


# --------------------------------------------------------------------------
# helper systems
# --------------------------------------------------------------------------
class _ScaledPhase:
    """Picklable excitation of a subdivided system: ``s(phi' / n)``."""

    def __init__(self, evaluate, n: int, breakpoints):
        self.evaluate = evaluate
        self.n = int(n)
        self._bp = breakpoints

    def __call__(self, phi):
        return self.evaluate(np.asarray(phi, dtype=float) / self.n)

    def breakpoints(self):
        return None if self._bp is None else np.asarray(self._bp, dtype=float) * self.n


def subdivided_system(system: System, n: int) -> System:
    """The same ODE with base period ``T(p) / n`` (cached on ``system``).

    Its map over one (sub-)base period with ``S / n`` steps is ``S / n``
    consecutive steps of ``system``'s map with ``S`` steps (same step size,
    stage phases and excitation samples, to rounding): the segments of
    multiple shooting with ``segments_per_period = n``.
    """
    n = int(n)
    if n == 1:
        return system

    def make():
        p = ca.MX.sym("p", system.n_params)
        per = ca.Function(f"{system.name}_period_div{n}", [p], [system.period(p) / n], ["p"], ["T"])
        exc = system.excitation
        if exc is not None:
            bp = exc.breakpoints()
            exc = Excitation(exc.names, exc.period_cycles * n, _ScaledPhase(exc.evaluate, n, bp),
                             table_points_per_cycle=max(1, exc.table_points_per_cycle // n))
        return dataclasses.replace(system, name=f"{system.name}_div{n}", period=per, excitation=exc,
                                   static_guess=None, energy=None)

    return system.cached(("orbits_subdivided", n), make)


def autonomous_system(system: System) -> System:
    """``x' = T f(x)`` over unit time, ``T`` an extra last parameter
    ``orbit_period`` (cached on ``system``): module docstring."""

    def make():
        nx, npar, ns = system.nx, system.n_params, system.n_exc
        tau, x, p, s = ca.MX.sym("tau"), ca.MX.sym("x", nx), ca.MX.sym("p", npar), ca.MX.sym("s", ns)
        Tp = ca.MX.sym("T")
        rhs = ca.Function(f"{system.name}_aut_rhs", [tau, x, ca.vertcat(p, Tp), s],
                          [Tp * system.rhs(Tp * tau, x, p, s)], ["tau", "x", "p", "s"], ["xdot"])
        pa = ca.MX.sym("p", npar + 1)
        per = ca.Function(f"{system.name}_aut_period", [pa], [ca.DM(1.0)], ["p"], ["T"])
        bounds = dict(system.param_bounds)
        bounds["orbit_period"] = (1e-12, np.inf)
        return System(name=f"{system.name}_autonomous", states=system.states,
                      params=tuple(system.params) + ("orbit_period",),
                      defaults=np.append(system.defaults, 1.0), rhs=rhs, period=per, excitation=None,
                      meta={"autonomous_of": system.name}, param_bounds=bounds)

    return system.cached("orbits_autonomous", make)


def _trace_fn(system: System) -> ca.Function:
    def make():
        tau, x = ca.MX.sym("tau"), ca.MX.sym("x", system.nx)
        p, s = ca.MX.sym("p", system.n_params), ca.MX.sym("s", system.n_exc)
        tr = ca.trace(ca.jacobian(system.rhs(tau, x, p, s), x))
        return _expanded(ca.Function("trace_J", [tau, x, p, s], [tr]))

    return system.cached("orbits_trace", make)


def _expanded(fn: ca.Function) -> ca.Function:
    """The SX form of ``fn`` when it has one (an order of magnitude faster
    to evaluate, mapped over many points, than the MX graph)."""
    try:
        return fn if fn.is_a("SXFunction") else fn.expand()
    except RuntimeError:
        return fn


def _mapped(system: System, key: str, fn: ca.Function, n: int):
    return system.cached((key, n), lambda: fn.map(n))


def rhs_along(system: System, tau: np.ndarray, X: np.ndarray, p: np.ndarray, S=None) -> np.ndarray:
    """``f(tau_i, X_i)`` at every row (exact excitation at ``tau_i``, or ``S``)."""
    n = tau.size
    S = system.excitation_at(tau, p) if S is None else S
    F = _mapped(system, "orbits_rhs_map", system.cached("orbits_rhs_sx", lambda: _expanded(system.rhs)), n)
    return np.asarray(F(tau[None, :], X.T, np.repeat(p[:, None], n, 1), S)).T


def simpson(y: np.ndarray, x: np.ndarray) -> float:
    """Composite Simpson's rule on irregularly spaced points (numpy only).

    Pairs of intervals ``(h0, h1)`` give ``(h0 + h1)/6 [(2 - h1/h0) y0 +
    (h0 + h1)^2/(h0 h1) y1 + (2 - h0/h1) y2]``, exact for quadratics; an odd
    last interval adds the quadratic through the last three points
    integrated over it (Cartwright's correction, as scipy >= 1.11 does), so
    the rule is exact for quadratics for every number of points >= 3."""
    y = np.asarray(y, dtype=float)
    x = np.asarray(x, dtype=float)
    n = y.size
    if n < 2:
        return 0.0
    h = np.diff(x)
    if n == 2:
        return float(0.5 * h[0] * (y[0] + y[1]))
    m = (n - 1) // 2 * 2          # intervals handled in pairs
    h0, h1 = h[0:m:2], h[1:m:2]
    y0, y1, y2 = y[0:m:2], y[1:m + 1:2], y[2:m + 1:2]
    hs = h0 + h1
    total = float(np.sum(hs / 6.0 * ((2.0 - h1 / h0) * y0 + hs * hs / (h0 * h1) * y1 + (2.0 - h0 / h1) * y2)))
    if m < n - 1:
        a, b = h[-2], h[-1]
        alpha = (2 * b * b + 3 * a * b) / (6 * (a + b))
        beta = (b * b + 3 * a * b) / (6 * a)
        eta = b ** 3 / (6 * a * (a + b))
        total += float(alpha * y[-1] + beta * y[-2] - eta * y[-3])
    return total


def trace_integral(system, p, tau, X, Sx=None) -> float:
    """``int tr J dtau`` along a dense orbit: composite Simpson on the step
    points (:func:`simpson`; irregular spacing allowed; exact for a constant
    trace such as the gearbox's)."""
    n = tau.size
    Sx = system.excitation_at(tau, p) if Sx is None else Sx
    fn = _mapped(system, "orbits_trace_map", _trace_fn(system), n)
    tr = np.asarray(fn(tau[None, :], X.T, np.repeat(p[:, None], n, 1), Sx)).ravel()
    if np.ptp(tr) == 0.0:
        return float(tr[0] * (tau[-1] - tau[0]))
    return float(simpson(tr, x=tau))


# --------------------------------------------------------------------------
# dense orbit, Hermite refinement, extrema, contact
# --------------------------------------------------------------------------
def dense_slopes(system: System, tau: np.ndarray, X: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The slopes of a dense output for its Hermite interpolant: ``(F_right,
    F_left)``, ``f`` at every node with the excitation's right and left
    limits (:func:`casgear.solve.simulation.one_sided_slopes`).  On the
    jump-aligned RK4 grid (the default) a TVMS jump is a node: the interval
    after it starts with ``F_right``, the one before ends with ``F_left``;
    one slope for both sides would cost ``O(h)`` beside every jump (3.8e-3 in
    the gearbox's dense orbit at 256 steps, against 1.6e-6)."""
    if system.excitation is None:  # no excitation, no time jumps (autonomous systems among them)
        F = rhs_along(system, np.asarray(tau, dtype=float), X, np.asarray(p, dtype=float))
        return F, F
    from casgear.solve.simulation import one_sided_slopes

    return one_sided_slopes(system, np.asarray(p, dtype=float), np.asarray(tau, dtype=float), X)


def _ends(F) -> tuple[np.ndarray, np.ndarray]:
    """``(start, end)`` slopes: an interval ``i`` starts with ``start[i]`` and ends with ``end[i + 1]``
    (``F`` one array, or the pair of :func:`dense_slopes`)."""
    return F if isinstance(F, tuple) else (F, F)


def hermite_eval(tau: np.ndarray, X: np.ndarray, F, t: np.ndarray) -> np.ndarray:
    """Cubic Hermite interpolation of a dense output (values ``X`` and
    derivatives ``F`` at increasing ``tau``: one array, or the one-sided pair
    of :func:`dense_slopes`) at times ``t`` (clipped to the range):
    ``O(h^4)``, the order of RK4."""
    Fs, Fe = _ends(F)
    t = np.clip(np.asarray(t, dtype=float), tau[0], tau[-1])
    i = np.clip(np.searchsorted(tau, t, side="right") - 1, 0, tau.size - 2)
    h = (tau[i + 1] - tau[i])[:, None]
    s = ((t - tau[i])[:, None]) / h
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * X[i] + (s3 - 2 * s2 + s) * h * Fs[i] + (-2 * s3 + 3 * s2) * X[i + 1]
            + (s3 - s2) * h * Fe[i + 1])


def _state_extrema(tau, X, F) -> tuple[np.ndarray, np.ndarray]:
    """Exact extrema of the piecewise cubic Hermite interpolant, per state."""
    h = np.diff(tau)[:, None]
    Fs, Fe = _ends(F)
    y0, y1, m0, m1 = X[:-1], X[1:], h * Fs[:-1], h * Fe[1:]
    a = 6 * y0 + 3 * m0 - 6 * y1 + 3 * m1
    b = -6 * y0 - 4 * m0 + 6 * y1 - 2 * m1
    c = m0
    lo, hi = X.min(axis=0), X.max(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = np.sqrt(np.maximum(b * b - 4 * a * c, 0.0))
        cands = [(-b + disc) / (2 * a), (-b - disc) / (2 * a), np.where(b != 0, -c / b, np.nan)]
    for sr in cands:
        ok = np.isfinite(sr) & (sr > 0) & (sr < 1)
        sr = np.where(ok, sr, 0.0)
        s2, s3 = sr * sr, sr * sr * sr
        y = (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + sr) * m0 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * m1
        lo = np.minimum(lo, np.where(ok, y, np.inf).min(axis=0))
        hi = np.maximum(hi, np.where(ok, y, -np.inf).max(axis=0))
    return lo, hi


_SUB = 4      # sub-samples per RK4 step for outputs and switching variables
_FINE = 32    # points of the local refinement around each extremum


def _refined(tau, X, F, sub: int = _SUB):
    """Times and Hermite states on a grid ``sub`` times finer than the steps."""
    s = np.arange(sub) / sub
    t = (tau[:-1, None] + np.diff(tau)[:, None] * s[None, :]).ravel()
    t = np.append(t, tau[-1])
    return t, hermite_eval(tau, X, F, t)


def _signal_extrema(values: dict[str, np.ndarray], t: np.ndarray, evaluate: Callable, tau, X, F):
    """Min and max of signals sampled at ``t``, each refined on ``_FINE``
    Hermite points around the coarse extremum (one batched evaluation)."""
    names = list(values)
    chunks = []
    for k in names:
        v = values[k]
        for idx in (int(np.nanargmin(v)), int(np.nanargmax(v))):
            a, b = t[max(idx - 1, 0)], t[min(idx + 1, t.size - 1)]
            chunks.append(np.linspace(a, b, _FINE + 1))
    if not chunks:
        return {}
    tq = np.concatenate(chunks)
    vals = evaluate(tq, hermite_eval(tau, X, F, tq))
    out = {}
    for j, k in enumerate(names):
        sl_min = slice((2 * j) * (_FINE + 1), (2 * j + 1) * (_FINE + 1))
        sl_max = slice((2 * j + 1) * (_FINE + 1), (2 * j + 2) * (_FINE + 1))
        lo = min(float(np.nanmin(values[k])), float(np.nanmin(vals[k][sl_min])))
        hi = max(float(np.nanmax(values[k])), float(np.nanmax(vals[k][sl_max])))
        out[k] = (lo, hi)
    return out


def orbit_extrema(system: System, p: np.ndarray, tau: np.ndarray, X: np.ndarray,
                  F: np.ndarray | None = None) -> dict[str, tuple[float, float]]:
    """Min and max of every state and output over a dense orbit.

    States: the exact extrema of the cubic Hermite interpolant of the RK4
    steps (values and ``f`` at the step points; ``O(h^4)``).  Outputs: their
    values on the Hermite states at 4 points per step, then a refinement on
    33 points around the coarse minimum and maximum (outputs may jump with
    the TVMS, so no derivative of theirs is used).
    """
    F = dense_slopes(system, tau, X, p) if F is None else F
    lo, hi = _state_extrema(tau, X, F)
    ext = {n: (float(lo[i]), float(hi[i])) for i, n in enumerate(system.states)}
    if system.outputs is not None and system.output_names:
        t, Xr = _refined(tau, X, F)
        vals = system.output(t, Xr, p)
        ext.update(_signal_extrema(vals, t, lambda tq, Xq: system.output(tq, Xq, p), tau, X, F))
    return ext


def contact_statistics(system: System, p: np.ndarray, tau: np.ndarray, X: np.ndarray, F: np.ndarray | None = None,
                       *, periods: int = 1) -> dict[str, Any]:
    """Dead-zone contact along a dense orbit (:class:`~casgear.orbits.switching.DeadZones`).

    Regions: ``drive`` ``d > b``, ``separated`` ``|d| <= b``, ``back`` ``d < -b``.

    Returns
    -------
    dict
        Empty without dead zones.  Else ``meshes``: per name ``min``, ``max``
        (refined as in :func:`orbit_extrema`), ``b``,
        ``fraction_drive``/``fraction_separated``/``fraction_back`` (of the
        orbit period, from 4 Hermite points per step), ``loses_contact``
        (the range of ``d`` meets the dead zone ``[-b, b]``), ``back_flank``
        (``min d < -b``), ``changes`` (region changes per orbit period,
        counted cyclically); and ``changes_per_period`` (all meshes, per
        orbit period), ``changes_per_base_period``, ``any_loses_contact``,
        ``any_back_flank``.
    """
    dz = DeadZones.of(system)
    if dz is None:
        return {}
    F = dense_slopes(system, tau, X, p) if F is None else F
    names = list(dz.names)
    bvec = dz.half_width(p)

    def deflections(tq, Xq):
        D = dz.deflections(tq, Xq, p, system.excitation_at(tq, p), compiled=False)
        return {k: D[i] for i, k in enumerate(names)}

    t, Xr = _refined(tau, X, F)
    D = deflections(t, Xr)
    ext = _signal_extrema(D, t, deflections, tau, X, F)
    w = np.diff(t)
    meshes, total = {}, 0
    for i, k in enumerate(names):
        d, b = D[k], float(bvec[i])
        region = np.where(d > b, 1, np.where(d < -b, -1, 0))
        mid = region[:-1]  # the last point repeats the first (periodic orbit)
        frac = {r: float(np.sum(w[mid == v]) / np.sum(w)) for r, v in (("drive", 1), ("separated", 0), ("back", -1))}
        changes = int(np.count_nonzero(np.diff(np.append(mid, mid[0]))))
        lo, hi = ext[k]
        meshes[k] = {"min": lo, "max": hi, "b": b, "fraction_drive": frac["drive"],
                     "fraction_separated": frac["separated"], "fraction_back": frac["back"],
                     "loses_contact": bool(lo <= b and hi >= -b), "back_flank": bool(lo < -b), "changes": changes}
        total += changes
    return {"meshes": meshes, "changes_per_period": int(total),
            "changes_per_base_period": float(total) / max(int(periods), 1),
            "any_loses_contact": any(m["loses_contact"] for m in meshes.values()),
            "any_back_flank": any(m["back_flank"] for m in meshes.values())}


def _dense_segments(pm, p, starts: np.ndarray, cycles) -> tuple[np.ndarray, np.ndarray]:
    """Dense output of consecutive base periods, each from its own start (an
    unstable orbit is not integrated across the whole period): the RK4 map's
    :meth:`~casgear.solve.rk4.PeriodMap.dense_from` (one call per excitation
    period, the same numbers as a call per period), else (CVODES) its
    ``dense`` period by period."""
    cycles = np.asarray(cycles, dtype=int)
    starts = np.asarray(starts, dtype=float).reshape(cycles.size, -1)
    from casgear.solve.rk4 import PeriodMap

    if isinstance(pm, PeriodMap) and (cycles.size < 2 or np.all(np.diff(cycles) == 1)):
        return pm.dense_from(starts, p, cycle0=int(cycles[0]))
    taus, Xs = [], []
    for j, (x, c) in enumerate(zip(starts, cycles)):
        t, X = pm.dense(x, p, 1, cycle0=int(c))
        if j:
            t, X = t[1:], X[1:]
        taus.append(t)
        Xs.append(X)
    return np.concatenate(taus), np.concatenate(Xs)


def _resample(tau, X, F, t0, T, k, points_per_period):
    npts = int(points_per_period)
    if npts < 1:
        raise InputError(f"points_per_period = {points_per_period!r}: must be an integer >= 1")
    t = t0 + T * np.arange(k * npts + 1) / npts
    return t, hermite_eval(tau, X, F, t)


# --------------------------------------------------------------------------
# linearisations
# --------------------------------------------------------------------------
class _Phase:
    """The phase condition of an autonomous orbit: ``normal . (x0 - x_ref) = 0``."""

    __slots__ = ("x_ref", "normal")

    def __init__(self, x_ref, normal):
        self.x_ref = np.asarray(x_ref, dtype=float).copy()
        self.normal = np.asarray(normal, dtype=float).copy()

    @classmethod
    def through(cls, system, p, x_ref) -> "_Phase":
        g = system.f(0.0, np.asarray(x_ref, dtype=float), p)
        gn = float(np.linalg.norm(g))
        if not (np.isfinite(gn) and gn > 0):
            raise InputError("x0: the vector field vanishes there (an equilibrium); an autonomous orbit's guess must "
                             "be a point of the orbit")
        return cls(x_ref, g / gn)

    def residual(self, x0) -> float:
        return float(self.normal @ (np.asarray(x0) - self.x_ref))

    def as_dict(self) -> dict:
        return {"kind": "orthogonal hyperplane through a reference point: f(x_ref) . (x - x_ref) = 0",
                "x_ref": self.x_ref.tolist(), "normal": self.normal.tolist()}


class _Sweep:
    """The segments evaluated at one point: ends, Jacobians, parameter columns."""

    def __init__(self, starts, ends, Js, Bs, Cs, Es=()):
        self.starts, self.ends, self.Js, self.Bs, self.Cs = starts, ends, Js, Bs, Cs
        self.Es = list(Es)        # further parameter columns per segment (sweep_at's cols)


class _SingleLin(CondensedLinearisation):
    """Single shooting: ``w = z = (x0[, T])``."""

    def __init__(self, meth: "ShootingMethod", w, sweep: _Sweep, phase: _Phase | None):
        nx = meth.nx
        self.nx = nx
        self.x0 = np.asarray(w[:nx], dtype=float).copy()
        self.sweep = sweep
        Js = sweep.Js
        M = floquet.product(Js)
        Bt = np.zeros(nx)
        Ct = np.zeros(nx)
        for J, B, C in zip(Js, sweep.Bs, sweep.Cs):
            Bt = J @ Bt + B
            Ct = J @ Ct + C
        self.Px, self.Pl, self.PT = M, Bt, Ct
        Fx = sweep.ends[-1] - self.x0
        if phase is None:
            self.A = M - np.eye(nx)
            self.b = Bt
            self.F = Fx
        else:
            A = np.zeros((nx + 1, nx + 1))
            A[:nx, :nx] = M - np.eye(nx)
            A[:nx, nx] = Ct
            A[nx, :nx] = phase.normal
            self.A = A
            self.b = np.append(Bt, 0.0)
            self.F = np.append(Fx, phase.residual(self.x0))
        self.q = self.F
        self.res = float(np.max(np.abs(self.F)))
        self.xscale = 1.0 + float(np.max(np.abs(self.x0)))
        self.points = np.asarray(sweep.starts)
        self.ctx = phase

    def back(self, z, dl, residual):
        return z

    def condensed_rhs(self, F):
        return self.q if F is None else F

    def factors(self):
        return list(self.sweep.Js)

    def matrix(self, cx, cl):
        n = self.A.shape[0]
        K = np.empty((n + 1, n + 1))
        K[:n, :n] = self.A
        K[:n, n] = self.b
        K[n, :n] = self._cz(cx)
        K[n, n] = cl
        return K


class _MultiLin(Linearisation):
    """Multiple shooting: ``w = (x_0, ..., x_{m-1}[, T])``, solved sparse."""

    def __init__(self, meth: "ShootingMethod", w, sweep: _Sweep, phase: _Phase | None):
        nx, m = meth.nx, meth.m
        self.nx, self.m = nx, m
        X = np.asarray(w[:m * nx], dtype=float).reshape(m, nx)
        self.X = X
        self.x0 = X[0].copy()
        self.sweep = sweep
        self.phase = phase
        self.ctx = phase
        self.aut = phase is not None
        Js = sweep.Js
        self.Px = floquet.product(Js)
        Bt = np.zeros(nx)
        Ct = np.zeros(nx)
        for J, B, C in zip(Js, sweep.Bs, sweep.Cs):
            Bt = J @ Bt + B
            Ct = J @ Ct + C
        self.Pl, self.PT = Bt, Ct
        Fx = (np.asarray(sweep.ends) - np.roll(X, -1, axis=0)).ravel()
        self.F = np.append(Fx, phase.residual(self.x0)) if self.aut else Fx
        self.res = float(np.max(np.abs(self.F)))
        self.xscale = 1.0 + float(np.max(np.abs(X)))
        self.points = X
        self._lu: dict = {}

    # the sparse matrix [F_w | F_lam] with an optional bordering row
    def _sparse(self, row=None):
        import scipy.sparse as sps

        nx, m = self.nx, self.m
        nw = m * nx + int(self.aut)
        rows, cols, vals = [], [], []
        ii, jj = np.meshgrid(np.arange(nx), np.arange(nx), indexing="ij")
        for j, J in enumerate(self.sweep.Js):
            r0 = j * nx
            rows.append((r0 + ii).ravel())
            cols.append((j * nx + jj).ravel())
            vals.append(np.asarray(J).ravel())
            jn = ((j + 1) % m) * nx
            rows.append(r0 + np.arange(nx))
            cols.append(jn + np.arange(nx))
            vals.append(-np.ones(nx))
            if self.aut:
                rows.append(r0 + np.arange(nx))
                cols.append(np.full(nx, m * nx))
                vals.append(self.sweep.Cs[j])
        if self.aut:
            rows.append(np.full(nx, m * nx))
            cols.append(np.arange(nx))
            vals.append(self.phase.normal)
        n = nw
        if row is not None:
            cx, cl = row
            for j in range(m):
                rows.append(j * nx + np.arange(nx))
                cols.append(np.full(nx, nw))
                vals.append(self.sweep.Bs[j])
            rows.append(np.full(nx, nw))
            cols.append(np.arange(nx))
            vals.append(np.asarray(cx, dtype=float))
            rows.append(np.array([nw]))
            cols.append(np.array([nw]))
            vals.append(np.array([cl], dtype=float))
            n = nw + 1
        return sps.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))

    def _factor(self, row):
        import scipy.sparse.linalg as spl

        key = None if row is None else (id(row[0]), float(row[1]))
        hit = self._lu.get(key)
        if hit is None or (row is not None and hit[0] is not row[0]):
            try:
                lu = spl.splu(self._sparse(row))
            except RuntimeError as exc:
                raise ConvergenceError(f"multiple shooting: singular Newton matrix ({exc})") from None
            hit = (None if row is None else row[0], lu)
            self._lu[key] = hit
        return hit[1]

    def _check(self, sol):
        if not np.all(np.isfinite(sol)):
            raise ConvergenceError("multiple shooting: non-finite step")
        return sol

    def step(self):
        return self._check(self._factor(None).solve(-self.F))

    def solve(self, cx, cl, N, F=None):
        F = self.F if F is None else F
        sol = self._check(self._factor((cx, cl)).solve(np.concatenate([-F, [-N]])))
        return sol[:-1], float(sol[-1])

    def null(self, cx, cl):
        rhs = np.zeros(self.F.size + 1)
        rhs[-1] = 1.0
        sol = self._check(self._factor((cx, cl)).solve(rhs))
        return sol[:-1], sol[:self.nx], float(sol[-1])

    def _condensed(self):
        nx = self.nx
        if not self.aut:
            return self.Px - np.eye(nx), self.Pl
        A = np.zeros((nx + 1, nx + 1))
        A[:nx, :nx] = self.Px - np.eye(nx)
        A[:nx, nx] = self.PT
        A[nx, :nx] = self.phase.normal
        return A, np.append(self.Pl, 0.0)

    def kernel(self):
        A, b = self._condensed()
        v = np.linalg.svd(np.hstack([A, b[:, None]]))[2][-1]
        z, dl = v[:-1], float(v[-1])
        return self._chain(z, dl), z[:self.nx], dl

    def _chain(self, z, dl):
        nx = self.nx
        dT = float(z[nx]) if self.aut else 0.0
        out = [np.asarray(z[:nx], dtype=float)]
        v = out[0]
        for J, B, C in zip(self.sweep.Js[:-1], self.sweep.Bs[:-1], self.sweep.Cs[:-1]):
            v = J @ v + B * dl + C * dT
            out.append(v)
        w = np.concatenate(out)
        return np.append(w, dT) if self.aut else w

    def direction(self, dx0, dl):
        A, b = self._condensed()
        z = np.zeros(A.shape[0])
        z[:self.nx] = dx0
        if self.aut:
            rhs = -(A[:, :self.nx] @ dx0 + b * dl)
            z[self.nx:] = np.linalg.lstsq(A[:, self.nx:], rhs, rcond=None)[0]
        return self._chain(z, dl)

    def factors(self):
        return list(self.sweep.Js)

    def bordered_sign(self, cx, cl):
        A, b = self._condensed()
        cz = np.zeros(A.shape[0])
        cz[:self.nx] = cx
        return bordered_sign(A, b, cz, cl)

    def matrix(self, cx, cl):
        return self._sparse((cx, cl)).toarray()


# --------------------------------------------------------------------------
# the method
# --------------------------------------------------------------------------
def _segment_map(system: System, pm, sp: int):
    """The map of one segment (``pm`` itself for ``sp = 1``)."""
    if sp == 1:
        return pm, system
    st = pm.settings
    if st.steps_per_period % sp:
        raise InputError(f"segments_per_period = {sp} (segments): must divide steps_per_period = "
                         f"{st.steps_per_period} (RK4 steps per base period)")
    sub = subdivided_system(system, sp)
    return solver_for(sub, dataclasses.replace(st, steps_per_period=st.steps_per_period // sp)), sub


def rk4_settings(integrator) -> RK4:
    """The RK4 settings of an ``integrator`` keyword (settings or a built map);
    InputError for anything that is not the RK4 map."""
    integ = as_integrator(integrator)
    if isinstance(integ, RK4):
        return integ
    st = getattr(integ, "settings", None)
    if isinstance(st, RK4):
        return st
    raise InputError(f"integrator = {integ!r}: shooting iterates the RK4 period map; give RK4(...), "
                     f"'compiled', 'rk4' or a PeriodMap (CVODES is for accuracy checks with simulate)")


class ShootingMethod(OrbitMethod):
    """Shooting and multiple shooting on the RK4 map (module docstring)."""

    supports_chord = True
    integrator_attr = "rk"  # the RK4 settings (like() passes them on)

    @property
    def near_step_default(self) -> float:
        """The RK4 map's multipliers jump where a contact change crosses a stage
        time: on a system with switching surfaces (dead zones) parameter steps
        near the unit circle are capped (ContinuationSettings.near_step); a
        smooth system's map has no jumps, and a cap would stall a lightly damped
        oscillator, whose multipliers stay near the circle all along."""
        return 5e-4 if self.system.switching is not None else 0.0

    def __init__(self, system, p, *, index=None, periods=1, cycle0=0, settings=None, autonomous=False,
                 integrator=None):
        settings = Shooting() if settings is None else settings
        if not isinstance(settings, (Shooting, MultipleShooting)):
            raise InputError(f"settings: {type(settings).__name__}, not Shooting or MultipleShooting")
        super().__init__(system, p, index=index, periods=1 if autonomous else periods,
                         cycle0=0 if autonomous else cycle0, settings=settings, autonomous=autonomous)
        self.name = settings.name
        self.multiple = isinstance(settings, MultipleShooting)
        self.sp = settings.segments_per_period if self.multiple else 1
        integ = as_integrator(integrator)
        rk = rk4_settings(integ)
        if autonomous:
            self.base = autonomous_system(system)
            self.pm_base = solver_for(self.base, rk)
        else:
            self.base = system
            self.pm_base = solver_for(system, integ)
        self.rk = self.pm_base.settings
        self.seg_pm, self.seg_sys = _segment_map(self.base, self.pm_base, self.sp)
        self.m = self.periods * self.sp
        self.c0 = self.cycle0 * self.sp
        # parameter columns taken from the map's parameter tangent
        self._cols = ([] if index is None else [int(index)]) + ([system.n_params] if autonomous else [])

    # --- parameters ------------------------------------------------------------
    def _pa(self, lam, T=None) -> np.ndarray:
        p = self.p_at(lam)
        return np.append(p, T) if self.autonomous else p

    def _split(self, w):
        nx = self.nx
        n = self.m * nx if self.multiple else nx
        X = np.asarray(w[:n], dtype=float)
        T = float(w[n]) if self.autonomous else None
        return X, T

    # --- unknowns ----------------------------------------------------------------
    def _starts(self, x0, pa):
        m, c0 = self.m, self.c0
        X = self.seg_pm.advance(x0, pa, m - 1, cycle0=c0) if m > 1 else np.zeros((0, self.nx))
        return np.vstack([np.asarray(x0, float)[None, :], X])

    def initial(self, x0, *, period_guess=None, lam=None, phase=None):
        x0 = np.asarray(x0, dtype=float).ravel()
        ctx = None
        if self.autonomous:
            if period_guess is None or not period_guess > 0:
                raise InputError(f"period_guess = {period_guess!r} (tau): an autonomous orbit needs a period > 0")
            ctx = phase if phase is not None else _Phase.through(self.system, self.p_at(lam), x0)
        pa = self._pa(lam, period_guess)
        w = self._starts(x0, pa).ravel() if self.multiple else x0.copy()
        if self.autonomous:
            w = np.append(w, float(period_guess))
        return ctx, w

    def start(self, orbit):
        lam = None if self.index is None else float(orbit.p[self.index])
        phase = None
        if self.autonomous:
            pc = orbit.extra.get("phase_condition")
            phase = _Phase(pc["x_ref"], pc["normal"]) if pc else None
        return self.initial(orbit.x0, period_guess=orbit.period if self.autonomous else None, lam=lam, phase=phase)

    transfer = start

    def x0(self, ctx, w):
        return np.asarray(w[:self.nx], dtype=float)

    # --- evaluation -------------------------------------------------------------
    def _sweep(self, X, pa, tangent: bool, cols=()) -> _Sweep:
        nx, m = self.nx, self.m
        I = np.eye(nx)
        multiple = self.multiple
        starts = [X[0] if multiple else X]
        ends, Js, Bs, Cs, Es = [], [], [], [], []
        cols = list(cols)
        need_p = bool(self._cols) or bool(cols)
        xj = starts[0]
        zero = np.zeros(nx)
        for j in range(m):
            c = self.c0 + j
            if multiple and j:
                xj = X[j]
                starts.append(xj)
            if not tangent:
                e = self.seg_pm.advance(xj, pa, 1, cycle0=c)[0]
                A = None
            elif need_p:
                e, A, B = self.seg_pm.advance_tangent_p(xj, pa, cycle0=c)
                Bs.append(B[:, self._cols[0]] if self.index is not None else zero)
                Cs.append(B[:, -1] if self.autonomous else zero)
                if cols:
                    Es.append(B[:, cols])
            else:
                e, A = self.seg_pm.advance_tangent(xj, I, pa, cycle0=c)
                Bs.append(zero)
                Cs.append(zero)
            if not (np.all(np.isfinite(e)) and (A is None or np.all(np.isfinite(A)))):
                raise ConvergenceError(f"shooting: the RK4 map diverged (segment {j})")
            ends.append(e)
            if A is not None:
                Js.append(A)
            if not multiple:
                xj = e
                if j < m - 1:
                    starts.append(e)
        return _Sweep(np.asarray(starts), np.asarray(ends), Js, Bs, Cs, Es)

    def linearize(self, ctx, w, lam) -> Linearisation:
        self.check_lam(lam)
        X, T = self._split(w)
        if self.autonomous and not (T is not None and T > 0):
            raise ConvergenceError(f"shooting: the period left its range (T = {T!r})")
        if not np.all(np.isfinite(X)):
            raise ConvergenceError("shooting: non-finite state")
        pa = self._pa(lam, T)
        if self.multiple:
            sw = self._sweep(X.reshape(self.m, self.nx), pa, True)
            return _MultiLin(self, w, sw, ctx)
        sw = self._sweep(X, pa, True)
        return _SingleLin(self, w, sw, ctx)

    def residual(self, ctx, w, lam):
        self.check_lam(lam)
        X, T = self._split(w)
        if self.autonomous and not (T is not None and T > 0):
            raise ConvergenceError(f"shooting: the period left its range (T = {T!r})")
        pa = self._pa(lam, T)
        if self.multiple:
            Xs = X.reshape(self.m, self.nx)
            ends = np.array([self.seg_pm.advance(Xs[j], pa, 1, cycle0=self.c0 + j)[0] for j in range(self.m)])
            F = (ends - np.roll(Xs, -1, axis=0)).ravel()
            xs = 1.0 + float(np.max(np.abs(Xs)))
            x0 = Xs[0]
        else:
            F = self.seg_pm.advance(X, pa, self.m, cycle0=self.c0)[-1] - X
            xs = 1.0 + float(np.max(np.abs(X)))
            x0 = X
        if self.autonomous:
            F = np.append(F, ctx.residual(x0))
        return F, xs

    # --- the map at a full parameter vector (two-parameter curves) ------------------
    def _forced_single(self, what: str) -> None:
        if self.multiple or self.autonomous:
            raise InputError(f"{what}: single shooting of a forced orbit only (settings {self.settings.name}, "
                             f"autonomous {self.autonomous})")

    def sweep_at(self, x0, p, cols=()) -> tuple[Linearisation, np.ndarray]:
        """The single-shooting linearisation at ``x0`` and a *full* parameter
        vector ``p`` (not ``p_at(lam)``: every parameter may differ from
        ``p_base``), and ``d x_end / d p[cols]`` ``(nx, len(cols))`` chained
        over the ``k`` periods from the same compiled state-and-parameter
        tangent calls.  The map and tangents the two-parameter curves use
        (:mod:`casgear.orbits.codim2`); ``lin.Pl`` is the column of ``index``.
        Raises ConvergenceError where the map diverges."""
        self._forced_single("sweep_at")
        x = np.asarray(x0, dtype=float)
        if not np.all(np.isfinite(x)):
            raise ConvergenceError("shooting: non-finite state")
        sw = self._sweep(x, np.asarray(p, dtype=float), True, cols=cols)
        lin = _SingleLin(self, x, sw, None)
        Pc = np.zeros((self.nx, len(cols)))
        for J, E in zip(sw.Js, sw.Es):
            Pc = J @ Pc + E
        return lin, Pc

    def tangent_apply(self, x0, p, v) -> np.ndarray:
        """``M(x0; p) v``: the ``k``-period tangent map at a full parameter
        vector applied to one vector (one tangent direction through the
        compiled loop, :meth:`PeriodMap.advance_tangent`)."""
        self._forced_single("tangent_apply")
        x = np.asarray(x0, dtype=float)
        v = np.asarray(v, dtype=float)
        p = np.asarray(p, dtype=float)
        for j in range(self.m):
            x, v = self.seg_pm.advance_tangent(x, v, p, cycle0=self.c0 + j)
            if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
                raise ConvergenceError(f"shooting: the RK4 map diverged (segment {j})")
        return v

    def predict(self, ctx, w, lam, tw, tl, sigma, *, force=False):
        if force:
            return None
        wn, ln = w + sigma * tw, lam + sigma * tl
        if self.autonomous:
            # the section moves with the orbit: through the predicted start, orthogonal to the flow there
            try:
                ctx = _Phase.through(self.system, self.p_at(ln), wn[:self.nx])
            except InputError:
                pass
        return ctx, wn, ln

    # --- results ------------------------------------------------------------------
    def _points(self, lin) -> np.ndarray:
        pts = np.asarray(lin.points)
        return pts[::self.sp] if self.multiple else pts

    def _dense(self, pa, points, T):
        """``(tau, X, p)`` over the whole orbit from the Poincaré points (``p`` without the period)."""
        if self.autonomous:
            ts, X = self.pm_base.dense(points[0], pa, 1)
            return ts * T, X, pa[:-1]
        tau, X = _dense_segments(self.pm_base, pa, points, self.cycle0 + np.arange(self.periods))
        return tau, X, pa

    def orbit(self, ctx, w, lam, lin, *, mu=None, iterations=0, status=None, history=(), full=False):
        sysm, k = self.system, self.periods
        X, T_aut = self._split(w)
        p = self.p_at(lam)
        pa = self._pa(lam, T_aut)
        points = self._points(lin)
        mu = lin.multipliers() if mu is None else mu
        finite = bool(np.all(np.isfinite(mu)))
        if self.autonomous:
            T, period, t0 = T_aut, T_aut, 0.0
        else:
            T = sysm.base_period(p)
            period, t0 = k * T, self.cycle0 * T
        cache: dict = {}

        def dense_steps():
            if "x" not in cache:
                cache["x"] = self._dense(pa, points, T_aut)
            return cache["x"]

        def dense_data():
            # the slopes (one-sided at the TVMS jumps) only when asked for: the steps alone need none
            if "d" not in cache:
                tau, Xd, pp = dense_steps()
                cache["d"] = (tau, Xd, dense_slopes(self.system, tau, Xd, pp))
            return cache["d"]

        def dense_fn(points_per_period=None):
            if points_per_period is None:
                tau, Xd, _ = dense_steps()
                return tau.copy(), Xd.copy()
            tau, Xd, F = dense_data()
            return _resample(tau, Xd, F, t0, T, k, points_per_period)

        st = status or Status()
        good = st.ok and finite and bool(np.all(np.isfinite(points)))
        extrema = LazyMapping(lambda: orbit_extrema(sysm, p, *dense_data())) if good else {}
        contact = LazyMapping(lambda: contact_statistics(sysm, p, *dense_data(), periods=k)) if good else {}
        extra: dict[str, Any] = {"segments": self.m}
        if self.multiple:
            extra["segment_residuals"] = np.max(np.abs(lin.F[:self.m * self.nx].reshape(self.m, self.nx)),
                                                axis=1).tolist()
        if self.autonomous:
            extra["phase_condition"] = ctx.as_dict()
        liou = float("nan")
        if full and good:
            tau, Xd, F = dense_data()
            trI = trace_integral(sysm, p, tau, Xd)
            facs = lin.factors()
            liou = floquet.liouville_defect(mu, trI)
            sgn, ld = floquet.log_det(facs)
            extra.update(trace_integral=trI, log_det_factors=ld, det_defect=float(abs(sgn * np.exp(ld - trI) - 1.0)))
            if self.autonomous:
                extra["trivial_multiplier_defect"] = float(np.min(np.abs(np.asarray(mu) - 1.0)))
        return PeriodicOrbit(system=sysm, p=p.copy(), x0=self.x0(ctx, w).copy(), periods=k, cycle0=self.cycle0,
                             period=float(period), autonomous=self.autonomous, method=self.name,
                             settings=self.settings, integrator=self.rk, status=st, residual=float(lin.res),
                             iterations=int(iterations), monodromy=np.asarray(lin.Px),
                             multipliers=sort_multipliers(mu), points=np.asarray(points, dtype=float).copy(),
                             extrema=extrema, contact=contact, liouville_defect=liou,
                             iterations_history=tuple(history), extra=extra,
                             _dense=dense_fn if good else None)

    def profile(self, ctx, w, lam, lin):
        sysm = self.system
        X, T_aut = self._split(w)
        p = self.p_at(lam)
        points = self._points(lin)
        if self.autonomous:
            ts, Xd = self.pm_base.dense(points[0], self._pa(lam, T_aut), 1)
            tau, T = ts * T_aut, T_aut
        else:
            tau, Xd = _dense_segments(self.pm_base, p, points, self.cycle0 + np.arange(self.periods))
            T = sysm.base_period(p)
        out = deflection_extrema(sysm, p, tau[:-1], Xd[:-1], period=None if not self.autonomous else 1.0)
        out["poincare"] = poincare_outputs(sysm, p, points, self.cycle0, T)
        return out

    def grazing_tests(self, a, b):
        """The orbit's global extrema of each dead-zone deflection crossing ``+-b``
        (from the RK4 steps, parabola-refined): two-sided tests."""
        dz = DeadZones.of(self.system)
        if dz is None:
            return []
        ba, bb = dz.half_width(self.p_at(a.lam)), dz.half_width(self.p_at(b.lam))
        ea, eb = a.profile["extrema"], b.profile["extrema"]
        names = list(dz.names)
        groups: dict = {}
        for i, nm in enumerate(names):
            for test, (ext, lev) in _GRAZE_TESTS.items():
                ga = ea[nm][ext] - lev * ba[i]
                gb = eb[nm][ext] - lev * bb[i]
                if np.sign(ga) != np.sign(gb) and ga != 0 and gb != 0:
                    # symmetric meshes graze together: one special point
                    groups.setdefault((test, round(ga, 9), round(gb, 9)), []).append(i)
        out = []
        for (test, _, _), idx in groups.items():
            i0 = idx[0]
            ext, lev = _GRAZE_TESTS[test]

            def psi(pt, *, i0=i0, ext=ext, lev=lev):
                bi = float(dz.half_width(self.p_at(pt.lam))[i0])
                return float(pt.profile["extrema"][names[i0]][ext] - lev * bi)

            gb = eb[names[i0]][ext] - lev * bb[i0]
            exists_b = (gb < 0) if ext == 0 else (gb > 0)
            out.append(GrazingTest(psi=psi, two_sided=True, mesh=names[i0], meshes=tuple(names[i] for i in sorted(idx)),
                                   flank="drive" if lev > 0 else "back", event=_GRAZE_EVENT[test],
                                   exists_at=b if exists_b else a,
                                   test=f"{'min' if ext == 0 else 'max'} d {'-' if lev > 0 else '+'} b "
                                        "(RK4 steps, parabola-refined)"))
        return out

    # --- more problems ------------------------------------------------------------
    def doubled(self, ctx, w, lam):
        if self.autonomous:
            raise InputError("period-doubling switching of autonomous orbits is not implemented")
        m2 = self.like(p=self.p_at(lam), periods=2 * self.periods, integrator=self.pm_base)
        w2 = np.concatenate([w, w]) if self.multiple else np.asarray(w, dtype=float).copy()
        return m2, None, w2

    def refined(self):
        return self.like(integrator=dataclasses.replace(self.rk, steps_per_period=2 * self.rk.steps_per_period))

    accuracy_method = "orbit of the map at 2S steps (max-norm difference of x0)"

    # --- checkpoints ----------------------------------------------------------------
    def ctx_state(self, ctx):
        return None if ctx is None else {"x_ref": ctx.x_ref.tolist(), "normal": ctx.normal.tolist()}

    def ctx_from_state(self, state, lam):
        return None if state is None else _Phase(state["x_ref"], state["normal"])

    def describe(self):
        d = super().describe()
        d["integrator"] = self.rk.as_dict()
        return d


#: Shooting's global grazing tests: name -> (0 min / 1 max, level sign).
_GRAZE_TESTS = {"min+": (0, 1), "min-": (0, -1), "max+": (1, 1), "max-": (1, -1)}
_GRAZE_EVENT = {"min+": "contact-loss", "min-": "back-contact", "max+": "impact", "max-": "back-release"}
