"""Shooting and multiple shooting on the RK4 period map; autonomous orbits.

Both methods find a fixed point of the *discrete* map that the brute-force
sweeps iterate (:func:`casgear.solve.solver_for`, the same steps per period,
grid and compiled library), so an orbit found here is the point a converged
bifurcation diagram shows, to the Newton tolerance, not an approximation of
it.  The difference from the ODE's own orbit is the RK4 discretisation
error; ``orbit.accuracy`` estimates it (:func:`_accuracy`).

Forced orbits (``periods = k`` base periods, start at base cycle ``cycle0``)
---------------------------------------------------------------------------
* **shooting**: Newton on ``r(x) = P^k(x) - x``.  One sweep of
  ``advance_tangent`` over the k base periods gives ``P^k(x)`` and the k
  per-period Jacobians ``J_j`` (the exact derivative of the discrete map);
  ``M = J_k ... J_1``, the step solves ``(M - I) dx = -r``.
* **multiple shooting**: unknowns ``x_0 .. x_{m-1}``, one per segment
  (``m = k * segments_per_period``); residuals ``r_j = Phi_j(x_j) -
  x_{j+1 mod m}``.  Each segment's map and Jacobian is evaluated on its own;
  the block-cyclic Newton system (``J_j`` on the diagonal, ``-I`` beside it)
  is solved as a sparse matrix (SuperLU).  Unstable orbits with large
  multipliers stay well conditioned because no segment is long.

Globalisation (``line_search=True``): backtracking on ``||r||_2`` (Armijo,
``||r(u + l du)|| <= (1 - 1e-4 l) ||r(u)||``, ``l`` halved down to 2^-12).
Convergence: ``max|r| <= tol (1 + max|x|)``.  A failure is a status
(``not-converged``, ``diverged``), never an exception.

Autonomous orbits (unknown period)
----------------------------------
The time is scaled, ``x' = T f(x)`` over unit time, and ``T`` becomes an extra
parameter of an augmented System (built and compiled once per System): the
RK4 map of one unit "base period" with ``S`` steps is the flow over ``T``
with ``h = T / S``, and the parameter tangent (``advance_tangent_p``) gives
``dPhi/dT`` exactly.  Newton on ``(x, T)`` with the **phase condition**

    ``g(x) = f(x_ref) . (x - x_ref) = 0``

(the hyperplane through the initial guess ``x_ref`` orthogonal to the flow
there): the bordered Jacobian ``[[M - I, dPhi/dT], [f(x_ref)^T, 0]]``.  So the
orbit starts where it crosses that hyperplane, and ``steps_per_period``
counts steps per orbit period.  The trivial multiplier is 1 up to the RK4
error (the discrete map has no exact one).
"""
from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable, Mapping

import casadi as ca
import numpy as np

from casgear.errors import InputError, Status
from casgear.model.system import Excitation, System
from casgear.orbits import floquet
from casgear.orbits.orbit import MultipleShooting, PeriodicOrbit, Shooting, sort_multipliers
from casgear.solve.poincare import solver_for
from casgear.solve.settings import RK4

__all__ = ["shoot", "shoot_autonomous", "autonomous_system", "subdivided_system", "orbit_extrema",
           "contact_statistics", "hermite_eval"]


# --------------------------------------------------------------------------
# generic globalised Newton
# --------------------------------------------------------------------------
def _newton(u0: np.ndarray, full: Callable, cheap: Callable, solve: Callable, conv: Callable, settings,
            show_progress: bool = False, label: str = "orbit"):
    """Newton with backtracking.

    ``full(u) -> (r, data)`` (residual and what ``solve`` needs),
    ``cheap(u) -> r``, ``solve(data, r) -> du``, ``conv(u, r) -> bool``.
    Returns ``(u, r, data, iterations, history, status)``.
    """
    u = np.asarray(u0, dtype=float).copy()
    hist: list[float] = []
    bar = None
    if show_progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=settings.max_iter, desc=f"newton {label}", unit="it", leave=False)
    try:
        r, data = full(u)
        it = 0
        while True:
            if not np.all(np.isfinite(r)):
                return u, r, data, it, tuple(hist), Status(
                    "diverged", f"the map of the guess is not finite (Newton iteration {it}); give a better x0")
            nr = float(np.max(np.abs(r)))
            hist.append(nr)
            if bar is not None:
                bar.set_postfix(residual=f"{nr:.2e}")
            if conv(u, r):
                return u, r, data, it, tuple(hist), Status()
            if it >= settings.max_iter:
                return u, r, data, it, tuple(hist), Status(
                    "not-converged", f"Newton stopped after {it} iterations at residual {nr:.3e} "
                                     f"(tol {settings.tol:g}); try a better x0, more max_iter or multiple shooting")
            try:
                du = solve(data, r)
            except (np.linalg.LinAlgError, RuntimeError) as exc:
                return u, r, data, it, tuple(hist), Status(
                    "not-converged", f"singular Newton matrix at iteration {it} ({type(exc).__name__}); "
                                     f"an orbit with a multiplier 1 (fold, branch point) or a bad guess")
            if not np.all(np.isfinite(du)):
                return u, r, data, it, tuple(hist), Status(
                    "not-converged", f"singular Newton matrix at iteration {it} (non-finite step)")
            lam, n2 = 1.0, float(np.linalg.norm(r))
            if settings.line_search:
                while True:
                    rt = cheap(u + lam * du)
                    if np.all(np.isfinite(rt)) and np.linalg.norm(rt) <= (1 - 1e-4 * lam) * n2:
                        break
                    lam *= 0.5
                    if lam < 2.0 ** -12:
                        return u, r, data, it, tuple(hist), Status(
                            "not-converged", f"line search failed at iteration {it} (residual {nr:.3e}): no "
                                             f"descent along the Newton step; try another x0 or multiple shooting")
            u = u + lam * du
            it += 1
            if bar is not None:
                bar.update(1)
            r, data = full(u)
    finally:
        if bar is not None:
            bar.close()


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


# --------------------------------------------------------------------------
# dense orbit, Hermite refinement, extrema, contact
# --------------------------------------------------------------------------
def hermite_eval(tau: np.ndarray, X: np.ndarray, F: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Cubic Hermite interpolation of a dense output (values ``X`` and
    derivatives ``F`` at increasing ``tau``) at times ``t`` (clipped to the
    range): ``O(h^4)``, the order of RK4."""
    t = np.clip(np.asarray(t, dtype=float), tau[0], tau[-1])
    i = np.clip(np.searchsorted(tau, t, side="right") - 1, 0, tau.size - 2)
    h = (tau[i + 1] - tau[i])[:, None]
    s = ((t - tau[i])[:, None]) / h
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * X[i] + (s3 - 2 * s2 + s) * h * F[i] + (-2 * s3 + 3 * s2) * X[i + 1]
            + (s3 - s2) * h * F[i + 1])


def _state_extrema(tau, X, F) -> tuple[np.ndarray, np.ndarray]:
    """Exact extrema of the piecewise cubic Hermite interpolant, per state."""
    h = np.diff(tau)[:, None]
    y0, y1, m0, m1 = X[:-1], X[1:], h * F[:-1], h * F[1:]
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
    pos, chunks = [], []
    for k in names:
        v = values[k]
        for idx in (int(np.nanargmin(v)), int(np.nanargmax(v))):
            a, b = t[max(idx - 1, 0)], t[min(idx + 1, t.size - 1)]
            chunks.append(np.linspace(a, b, _FINE + 1))
            pos.append(k)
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
    F = rhs_along(system, tau, X, p) if F is None else F
    lo, hi = _state_extrema(tau, X, F)
    ext = {n: (float(lo[i]), float(hi[i])) for i, n in enumerate(system.states)}
    if system.outputs is not None and system.output_names:
        t, Xr = _refined(tau, X, F)
        vals = system.output(t, Xr, p)
        ext.update(_signal_extrema(vals, t, lambda tq, Xq: system.output(tq, Xq, p), tau, X, F))
    return ext


def contact_statistics(system: System, p: np.ndarray, tau: np.ndarray, X: np.ndarray, F: np.ndarray | None = None,
                       *, periods: int = 1) -> dict[str, Any]:
    """Dead-zone contact along a dense orbit, for ``system.switching``.

    ``system.switching`` (model layer): ``names``, ``deflection`` (CasADi
    ``(tau, x, p, s) -> d[n]``), ``half_width`` (``(p) -> b[n]``).  Regions:
    ``drive`` ``d > b``, ``separated`` ``|d| <= b``, ``back`` ``d < -b``.

    Returns
    -------
    dict
        Empty without ``system.switching``.  Else ``meshes``: per name
        ``min``, ``max`` (refined as in :func:`orbit_extrema`), ``b``,
        ``fraction_drive``/``fraction_separated``/``fraction_back`` (of the
        orbit period, from 4 Hermite points per step), ``loses_contact``
        (the range of ``d`` meets the dead zone ``[-b, b]``), ``back_flank``
        (``min d < -b``), ``changes`` (region changes per orbit period,
        counted cyclically); and ``changes_per_period`` (all meshes, per
        orbit period), ``changes_per_base_period``, ``any_loses_contact``,
        ``any_back_flank``.
    """
    sw = getattr(system, "switching", None)
    if sw is None:
        return {}
    F = rhs_along(system, tau, X, p) if F is None else F
    names = list(sw.names)
    bvec = np.asarray(sw.half_width(p), dtype=float).ravel()
    dfn = sw.deflection

    def deflections(tq, Xq):
        n = tq.size
        S = system.excitation_at(tq, p)
        D = np.asarray(_mapped(system, "orbits_defl_map", dfn, n)(tq[None, :], Xq.T, np.repeat(p[:, None], n, 1),
                                                                   S)).reshape(len(names), n)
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


def _dense_segments(pm, p, starts: np.ndarray, cycles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dense RK4 output of consecutive segments, each from its own start
    (an unstable orbit is not integrated across the whole period)."""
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


def _trace_integral(system, p, tau, X, Sx=None) -> float:
    """``int tr J dtau`` along the dense orbit: composite Simpson on the step
    points (``scipy.integrate.simpson``, irregular spacing allowed; exact
    for a constant trace such as the gearbox's)."""
    from scipy.integrate import simpson

    n = tau.size
    Sx = system.excitation_at(tau, p) if Sx is None else Sx
    fn = _mapped(system, "orbits_trace_map", _trace_fn(system), n)
    tr = np.asarray(fn(tau[None, :], X.T, np.repeat(p[:, None], n, 1), Sx)).ravel()
    if np.ptp(tr) == 0.0:
        return float(tr[0] * (tau[-1] - tau[0]))
    return float(simpson(tr, x=tau))


# --------------------------------------------------------------------------
# forced orbits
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


def shoot(system: System, p: np.ndarray, pm, *, periods: int, x0: np.ndarray, cycle0: int,
          settings: Shooting | MultipleShooting, estimate_accuracy: bool = True,
          show_progress: bool = False) -> PeriodicOrbit:
    """A forced periodic orbit by shooting or multiple shooting (module
    docstring); called by :func:`casgear.orbits.find_orbit`, which validates
    the arguments.

    Parameters
    ----------
    system : System
    p : ndarray
        Validated parameter vector.
    pm : PeriodMap
        The RK4 map (``solver_for(system, integrator)``).
    periods : int
        ``k``, base periods of the orbit.
    x0 : ndarray
        Guess at ``tau = cycle0 T``.
    cycle0 : int
    settings : Shooting or MultipleShooting
    estimate_accuracy : bool
        Solve again at twice the steps (:func:`_accuracy`).
    """
    t_start = time.perf_counter()
    nx, k = system.nx, int(periods)
    I = np.eye(nx)
    scale = lambda u: 1.0 + float(np.max(np.abs(u)))  # noqa: E731
    if isinstance(settings, MultipleShooting):
        sp = settings.segments_per_period
        spm, ssys = _segment_map(system, pm, sp)
        m = k * sp
        c0 = cycle0 * sp
        starts = _advance_points(spm, p, x0, m, c0)
        u0 = starts.ravel()

        def seg(u, tangent):
            X = u.reshape(m, nx)
            ends, Js = np.empty((m, nx)), []
            for j in range(m):
                if tangent:
                    e, J = spm.advance_tangent(X[j], I, p, cycle0=c0 + j)
                    Js.append(J)
                else:
                    e = spm.advance(X[j], p, 1, cycle0=c0 + j)[0]
                ends[j] = e
            return (ends - np.roll(X, -1, axis=0)).ravel(), Js

        def full(u):
            return seg(u, True)

        def cheap(u):
            return seg(u, False)[0]

        def solve(Js, r):
            import scipy.sparse as sps
            import scipy.sparse.linalg as spl

            # block-cyclic: J_j at (j, j), -I at (j, j + 1 mod m)
            blocks = [[None] * m for _ in range(m)]
            for j, J in enumerate(Js):
                blocks[j][j] = sps.csr_matrix(J)
                jn = (j + 1) % m
                blocks[j][jn] = (blocks[j][jn] if blocks[j][jn] is not None else 0) - sps.identity(nx, format="csr")
            return spl.splu(sps.bmat(blocks, format="csc")).solve(-r)

        def conv(u, r):
            return float(np.max(np.abs(r))) <= settings.tol * scale(u)

        u, r, Js, it, hist, status = _newton(u0, full, cheap, solve, conv, settings, show_progress, system.name)
        X = u.reshape(m, nx)
        xs = X[0]
        points = X[::sp]
        seg_jacobians = Js
        extra = {"segments": m, "segment_residuals": np.max(np.abs(r.reshape(m, nx)), axis=1).tolist()}
    else:
        spm = pm

        def sweep(x, tangent):
            pts, Js = [x], []
            for j in range(k):
                if tangent:
                    x, J = pm.advance_tangent(x, I, p, cycle0=cycle0 + j)
                    Js.append(J)
                else:
                    x = pm.advance(x, p, 1, cycle0=cycle0 + j)[0]
                pts.append(x)
            return np.asarray(pts), Js

        def full(x):
            pts, Js = sweep(x, True)
            return pts[-1] - x, (pts, Js)

        def cheap(x):
            if k > 1:  # one call for all k periods
                return pm.advance(x, p, k, cycle0=cycle0)[-1] - x
            return pm.advance(x, p, 1, cycle0=cycle0)[0] - x

        def solve(data, r):
            M = floquet.product(data[1])
            return np.linalg.solve(M - I, -r)

        def conv(x, r):
            return float(np.max(np.abs(r))) <= settings.tol * scale(x)

        xs, r, data, it, hist, status = _newton(np.asarray(x0, float), full, cheap, solve, conv, settings,
                                                show_progress, system.name)
        points = data[0][:-1]
        seg_jacobians = data[1]
        extra = {"segments": k}
    return _finish(system, p, pm, spm, xs, points, seg_jacobians, r, it, hist, status, periods=k, cycle0=cycle0,
                   settings=settings, t_start=t_start, extra=extra, estimate_accuracy=estimate_accuracy,
                   show_progress=show_progress)


def _advance_points(pm, p, x0, m, c0) -> np.ndarray:
    X = pm.advance(x0, p, m - 1, cycle0=c0) if m > 1 else np.zeros((0, x0.size))
    return np.vstack([x0[None, :], X])


def _finish(system, p, pm, spm, xs, points, seg_jacobians, r, it, hist, status, *, periods, cycle0, settings,
            t_start, extra, estimate_accuracy, show_progress) -> PeriodicOrbit:
    nx, k = system.nx, periods
    T = system.base_period(p)
    resid = float(np.max(np.abs(r))) if np.size(r) else float("nan")
    finite = np.all(np.isfinite(points)) and all(np.all(np.isfinite(J)) for J in seg_jacobians)
    if finite and seg_jacobians:
        M = floquet.product(seg_jacobians)
        mu = floquet.multipliers(seg_jacobians)
    else:
        M, mu = np.full((nx, nx), np.nan), np.full(nx, np.nan, dtype=complex)
    extrema, contact, liou, acc, dense_fn = {}, {}, float("nan"), float("nan"), None
    extra = dict(extra)
    if status.ok and finite:
        tau, X = _dense_segments(pm, p, points, cycle0 + np.arange(k))
        Sx = system.excitation_at(tau, p)
        F = rhs_along(system, tau, X, p, Sx)
        extrema = LazyMapping(lambda: orbit_extrema(system, p, tau, X, F))
        contact = LazyMapping(lambda: contact_statistics(system, p, tau, X, F, periods=k))
        trI = _trace_integral(system, p, tau, X, Sx)
        liou = floquet.liouville_defect(mu, trI)
        sgn, ld = floquet.log_det(seg_jacobians)
        extra.update(trace_integral=trI, log_det_factors=ld,
                     det_defect=float(abs(sgn * np.exp(ld - trI) - 1.0)))
        t0 = cycle0 * T

        def dense_fn(points_per_period=None, _t=tau, _X=X, _F=F):
            if points_per_period is None:
                return _t.copy(), _X.copy()
            return _resample(_t, _X, _F, t0, T, k, points_per_period)

        if estimate_accuracy:
            acc, info = _accuracy(system, p, pm, xs, k, cycle0, settings)
            extra.update(info)
    return PeriodicOrbit(system=system, p=np.asarray(p, float).copy(), x0=np.asarray(xs, float).copy(), periods=k,
                         cycle0=int(cycle0), period=k * T, autonomous=False, method=settings.name, settings=settings,
                         integrator=pm.settings, status=status, residual=resid, iterations=int(it), monodromy=M,
                         multipliers=sort_multipliers(mu), points=np.asarray(points, float), extrema=extrema,
                         contact=contact, liouville_defect=liou, accuracy=acc, iterations_history=tuple(hist),
                         seconds=time.perf_counter() - t_start, extra=extra, _dense=dense_fn)


def _accuracy(system, p, pm, xs, k, cycle0, settings) -> tuple[float, dict]:
    """``max|x0(S) - x0(2S)|``: the orbit of the map with twice the steps,
    by the same method from this orbit's start.

    The difference estimates the S-orbit's distance to the ODE's orbit:
    exactly ``2^q / (2^q - 1)`` times it for a method of order ``q`` in its
    asymptotic range (16/15 at RK4's order 4; 2 where a TVMS jump inside a
    step of the uniform grid drops the order to 1).
    """
    st2 = dataclasses.replace(pm.settings, steps_per_period=2 * pm.settings.steps_per_period)
    pm2 = solver_for(system, st2)
    o2 = shoot(system, p, pm2, periods=k, x0=xs, cycle0=cycle0,
               settings=dataclasses.replace(settings, max_iter=min(settings.max_iter, 20)), estimate_accuracy=False)
    if not o2.ok:
        return float("nan"), {"accuracy_status": o2.status.code}
    return float(np.max(np.abs(o2.x0 - xs))), {"accuracy_method": "orbit at 2S steps (max-norm difference of x0)",
                                               "x0_2S": o2.x0.tolist()}


# --------------------------------------------------------------------------
# autonomous orbits
# --------------------------------------------------------------------------
def shoot_autonomous(system: System, p: np.ndarray, integrator: RK4, *, x0: np.ndarray, period_guess: float,
                     settings: Shooting, estimate_accuracy: bool = True, show_progress: bool = False,
                     x_ref: np.ndarray | None = None) -> PeriodicOrbit:
    """An autonomous periodic orbit: Newton on ``(x, T)`` with the phase
    condition ``f(x_ref) . (x - x_ref) = 0`` (module docstring).

    Parameters
    ----------
    integrator : RK4
        ``steps_per_period`` counts RK4 steps per orbit period.
    x0, period_guess :
        Guess of a point on the orbit and of its period (``tau``).
    x_ref : ndarray, optional
        The phase condition's point (default ``x0``).
    """
    t_start = time.perf_counter()
    if not isinstance(settings, Shooting):
        raise InputError(f"method = {settings.name!r}: autonomous orbits are solved by 'shooting' here "
                         f"(or 'collocation'); multiple shooting of autonomous orbits is not implemented")
    aut = autonomous_system(system)
    pm = solver_for(aut, integrator)
    nx = system.nx
    x_ref = np.asarray(x0 if x_ref is None else x_ref, dtype=float).copy()
    g = system.f(0.0, x_ref, p)
    gn = float(np.linalg.norm(g))
    if not gn > 0:
        raise InputError("x0: the vector field vanishes there (an equilibrium); an autonomous orbit's guess must "
                         "be a point of the orbit")
    g = g / gn
    I = np.eye(nx)

    def pa(u):
        return np.append(p, u[-1])

    def full(u):
        if not u[-1] > 0:
            return np.full(nx + 1, np.nan), None
        x1, A, B = pm.advance_tangent_p(u[:nx], pa(u))
        return np.append(x1 - u[:nx], g @ (u[:nx] - x_ref)), (A, B[:, -1])

    def cheap(u):
        if not u[-1] > 0:
            return np.full(nx + 1, np.nan)
        return np.append(pm.advance(u[:nx], pa(u), 1)[0] - u[:nx], g @ (u[:nx] - x_ref))

    def solve(data, r):
        A, b = data
        K = np.block([[A - I, b[:, None]], [g[None, :], np.zeros((1, 1))]])
        return np.linalg.solve(K, -r)

    def conv(u, r):
        return float(np.max(np.abs(r))) <= settings.tol * (1 + float(np.max(np.abs(u[:nx]))))

    u0 = np.append(np.asarray(x0, float), float(period_guess))
    u, r, data, it, hist, status = _newton(u0, full, cheap, solve, conv, settings, show_progress, system.name)
    xs, Torb = u[:nx], float(u[-1])
    A = data[0] if data is not None else np.full((nx, nx), np.nan)
    finite = np.all(np.isfinite(A)) and np.all(np.isfinite(u))
    mu = floquet.multipliers([A]) if finite else np.full(nx, np.nan, dtype=complex)
    extrema, liou, acc, dense_fn, extra = {}, float("nan"), float("nan"), None, {"phase_condition": {
        "kind": "orthogonal hyperplane through the guess: f(x_ref) . (x - x_ref) = 0",
        "x_ref": x_ref.tolist(), "normal": g.tolist()}}
    if status.ok and finite:
        ts, Xs = pm.dense(xs, pa(u), 1)
        tau = ts * Torb
        F = rhs_along(system, tau, Xs, p)
        extrema = LazyMapping(lambda: orbit_extrema(system, p, tau, Xs, F))
        trI = _trace_integral(system, p, tau, Xs)
        liou = floquet.liouville_defect(mu, trI)
        extra["trace_integral"] = trI
        triv = int(np.argmin(np.abs(mu - 1)))
        extra["trivial_multiplier_defect"] = float(abs(mu[triv] - 1))

        def dense_fn(points_per_period=None, _t=tau, _X=Xs, _F=F):
            if points_per_period is None:
                return _t.copy(), _X.copy()
            return _resample(_t, _X, _F, 0.0, Torb, 1, points_per_period)

        if estimate_accuracy:
            o2 = shoot_autonomous(system, p, dataclasses.replace(integrator, steps_per_period=2 *
                                                                 integrator.steps_per_period),
                                  x0=xs, period_guess=Torb, settings=settings, estimate_accuracy=False, x_ref=x_ref)
            if o2.ok:
                acc = float(np.max(np.abs(o2.x0 - xs)))
                extra.update(accuracy_method="orbit at 2S steps (max-norm difference of x0)",
                             period_2S=o2.period, period_accuracy=abs(o2.period - Torb))
    return PeriodicOrbit(system=system, p=np.asarray(p, float).copy(), x0=xs.copy(), periods=1, cycle0=0,
                         period=Torb, autonomous=True, method=settings.name, settings=settings,
                         integrator=pm.settings, status=status, residual=float(np.max(np.abs(r))),
                         iterations=int(it), monodromy=A, multipliers=sort_multipliers(mu), points=xs[None, :].copy(),
                         extrema=extrema, contact={}, liouville_defect=liou, accuracy=acc,
                         iterations_history=tuple(hist), seconds=time.perf_counter() - t_start, extra=extra,
                         _dense=dense_fn)
