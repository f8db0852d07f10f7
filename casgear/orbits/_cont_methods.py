"""The discretisations continuation works on: shooting, multiple shooting,
collocation (private; the public verb is :func:`casgear.orbits.continuation`).

Each adapter turns one orbit method into the same few operations on an
unknown vector ``w`` (shooting: ``x0``; multiple shooting: the segment
starts; collocation: interval states and event times) and the continuation
parameter ``lam``:

* ``linearize(ctx, w, lam)`` -> a linearisation object with the residual
  ``F(w, lam)`` (an orbit when it vanishes) and a solver of the *bordered*
  system ``F_w dw + F_lam dlam = -F, c_x . dx0 + c_lam dlam = -N``;
* the *condensed* pieces ``Px = dx_end/dx0`` (the monodromy), ``Pl =
  dx_end/dlam`` and ``q`` (the residual carried to the end state), from
  which the tangent, the fold test ``t_lam``, the branch-point test (sign
  of the bordered determinant) and the multipliers come;
* ``orbit(...)``: the :class:`~casgear.orbits.PeriodicOrbit` of a point;
  ``profile(...)``: what a branch table records (deflection extrema per
  mesh, outputs at the Poincaré points).

The arclength metric only sees ``(x0, lam)``, the orbit's start state and
the parameter: any discretisation is a function of them, so a change of the
collocation layout (a new contact signature) does not change the metric.
``ctx`` is the discretisation's context: the period map (shooting) or the
collocation problem of one contact signature and mesh.
"""
from __future__ import annotations

import copy
import dataclasses
import math
from typing import Any

import casadi as ca
import numpy as np

from casgear.errors import ConvergenceError, InputError
from casgear.orbits import floquet
from casgear.orbits.orbit import PeriodicOrbit, sort_multipliers
from casgear.errors import Status

__all__: list[str] = []


# ---------------------------------------------------------------------------
# helpers shared by the adapters
# ---------------------------------------------------------------------------
def _bordered(A: np.ndarray, col: np.ndarray, row: np.ndarray, corner: float, rhs_top: np.ndarray,
              rhs_bot: float) -> tuple[np.ndarray, float]:
    """Solve ``[[A, col], [row, corner]] [z; l] = [rhs_top; rhs_bot]``."""
    n = A.shape[0]
    K = np.empty((n + 1, n + 1))
    K[:n, :n] = A
    K[:n, n] = col
    K[n, :n] = row
    K[n, n] = corner
    sol = np.linalg.solve(K, np.concatenate([rhs_top, [rhs_bot]]))
    if not np.all(np.isfinite(sol)):
        raise ConvergenceError("bordered Newton matrix singular (non-finite step)")
    return sol[:n], float(sol[n])


def _bordered_det_sign(A, col, row, corner) -> float:
    n = A.shape[0]
    K = np.empty((n + 1, n + 1))
    K[:n, :n] = A
    K[:n, n] = col
    K[n, :n] = row
    K[n, n] = corner
    s, _ = np.linalg.slogdet(K)
    return float(s)


def _parabola_extremum(t: np.ndarray, v: np.ndarray, i: int, sign: float) -> float:
    """Vertex value of the parabola through samples ``i-1, i, i+1`` (cyclic)
    of ``sign * v`` (a minimum of ``sign*v``), never beyond the sample."""
    n = v.size
    a, b, c = v[(i - 1) % n], v[i], v[(i + 1) % n]
    den = a - 2 * b + c
    if sign * den <= 0:
        return float(b)
    return float(b - 0.125 * (c - a) ** 2 / den)


def metric(theta: float, nx: int):
    """Weights of the arclength inner product ``<u, v> = theta/nx x.y + (1 - theta) l m``."""
    return theta / nx, 1.0 - theta


# ---------------------------------------------------------------------------
# base class
# ---------------------------------------------------------------------------
class _Lin:
    """A linearisation at ``(w, lam)``: residual, condensed pieces, solvers."""

    F: np.ndarray            # residual vector
    res: float               # max|F| (relative test uses xscale)
    xscale: float
    Px: np.ndarray           # (nx, nx) monodromy of the discretisation
    Pl: np.ndarray           # (nx,) end-state sensitivity to lam
    x0: np.ndarray

    def solve(self, cx: np.ndarray, cl: float, N: float) -> tuple[np.ndarray, float]:  # pragma: no cover
        raise NotImplementedError

    def null(self, cx: np.ndarray, cl: float) -> tuple[np.ndarray, np.ndarray, float]:  # pragma: no cover
        """Solution of ``F_w dw + F_l dl = 0, cx.dx0 + cl dl = 1``: ``(dw, dx0, dl)``."""
        raise NotImplementedError

    def bordered_sign(self, cx, cl) -> float:
        return _bordered_det_sign(self.Px - np.eye(self.Px.shape[0]), self.Pl, cx, cl)

    def multipliers(self) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError


class _Method:
    """Common state: the system, the parameter and the fixed parameter vector."""

    name = "?"

    def __init__(self, system, p: np.ndarray, index: int, periods: int, cycle0: int, settings):
        self.system = system
        self.p_base = np.asarray(p, dtype=float).copy()
        self.index = int(index)
        self.periods = int(periods)
        self.cycle0 = int(cycle0)
        self.settings = settings
        self.nx = system.nx
        self._Tfun = None

    def p_at(self, lam: float) -> np.ndarray:
        p = self.p_base.copy()
        p[self.index] = lam
        return p

    def check_lam(self, lam: float) -> None:
        """ConvergenceError when ``lam`` leaves the parameter's allowed range
        (e.g. a negative damping during a corrector iteration)."""
        name = self.system.params[self.index]
        lo, hi = self.system.param_bounds.get(name, (-np.inf, np.inf))
        if not (np.isfinite(lam) and lo <= lam <= hi):
            raise ConvergenceError(f"{name} = {lam!r} left its allowed range [{lo}, {hi}]")

    def dT(self, p: np.ndarray) -> float:
        """``dT/dlam`` of the base period."""
        if self._Tfun is None:
            P = ca.MX.sym("p", self.system.n_params)
            e = np.zeros(self.system.n_params)
            e[self.index] = 1.0
            self._Tfun = ca.Function("dT", [P], [ca.jtimes(self.system.period(P), P, ca.DM(e))])
        return float(self._Tfun(p))

    # serialisation of a point (checkpoints): the context's description
    def ctx_state(self, ctx) -> Any:
        return None

    def ctx_from_state(self, state, lam):
        return self.make_ctx(lam)

    def make_ctx(self, lam):
        return None

    def post_check(self, ctx, w, lam, lin):
        """``(ok, new_ctx, new_w)``: ok True when the converged point is consistent."""
        return True, ctx, w

    def signature_key(self, ctx):
        return None


# ---------------------------------------------------------------------------
# shooting
# ---------------------------------------------------------------------------
class _ShootLin(_Lin):
    def __init__(self, x0, F, Js, Pl, points):
        self.x0 = x0
        self.F = F
        self.Js = Js
        self.Px = floquet.product(Js)
        self.Pl = Pl
        self.points = points
        self.res = float(np.max(np.abs(F)))
        self.xscale = 1.0 + float(np.max(np.abs(x0)))

    def solve(self, cx, cl, N, F=None):
        F = self.F if F is None else F
        dz, dl = _bordered(self.Px - np.eye(self.x0.size), self.Pl, cx, cl, -F, -N)
        return dz, dl

    def null(self, cx, cl):
        dz, dl = _bordered(self.Px - np.eye(self.x0.size), self.Pl, cx, cl, np.zeros(self.x0.size), 1.0)
        return dz, dz, dl

    def multipliers(self):
        return floquet.multipliers(self.Js)


class _Buffered:
    """A CasADi function called through ``Function.buffer`` on numpy arrays
    (no DM conversions; the per-call cost of the PeriodMap wrappers is
    several times the compiled loop's own for one base period)."""

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self.buf, self.run = fn.buffer()
        self.outs = [np.empty(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, o in enumerate(self.outs):
            self.buf.set_res(i, memoryview(o))
        self.keep = [None] * fn.n_in()

    def __call__(self, *args):
        for i, a in enumerate(args):
            a = np.ascontiguousarray(a, dtype=float).ravel()
            self.keep[i] = a
            self.buf.set_arg(i, memoryview(a))
        self.run()
        return [o.copy() for o in self.outs]


class _FastMap:
    """One base period of a PeriodMap (state; state and parameter tangents)
    through buffered calls of its compiled functions; the PeriodMap's
    public methods when its internals are not what this expects."""

    def __init__(self, pm):
        self.pm = pm
        self.nx, self.npar = pm.system.nx, pm.system.n_params
        self.pc = pm.period_cycles
        self._st: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        try:
            self.base = _Buffered(pm._f["base"])
            self.tang = _Buffered(pm._param_tangent())
            self.dns = _Buffered(pm._f["dense"]) if pm.grid == "uniform" else None
            self.ok = True
        except Exception:  # noqa: BLE001 - fall back to the public methods
            self.ok = False
            self.dns = None

    def _static(self, c: int):
        r = c % self.pc
        if r not in self._st:
            s0 = np.asarray(self.pm._s_start[r].full(), dtype=float).ravel(order="F")
            E = np.asarray(self.pm._table_cycle(r).full(), dtype=float).ravel(order="F")
            self._st[r] = (s0, E)
        return self._st[r]

    def advance(self, x, p, c):
        if not self.ok:
            return self.pm.advance(x, p, 1, cycle0=c)[0]
        s0, E = self._static(c)
        return self.base(x, s0, E, p, float(c))[0]

    def dense(self, starts, p, cycle0):
        """``(tau, X)`` of consecutive base periods, each from its own start
        (the uniform grid's step ends; the start once)."""
        pm = self.pm
        if not self.ok or self.dns is None:
            return _dense_rk4(pm, p, starts, cycle0)
        S, nx = pm.steps_per_period, self.nx
        T = float(pm.system.base_period(p))
        k = len(starts)
        X = np.empty((k * S + 1, nx))
        X[0] = starts[0]
        for j, x in enumerate(starts):
            s0, E = self._static(cycle0 + j)
            X[1 + j * S:1 + (j + 1) * S] = self.dns(x, s0, E, p, float(cycle0 + j))[0].reshape(S, nx)
        g = np.arange(k * S + 1)
        tau = (cycle0 + g // S + (g % S) / S) * T
        return tau, X

    def tangent_p(self, x, p, c):
        if not self.ok:
            return self.pm.advance_tangent_p(x, p, cycle0=c)
        nx, npar = self.nx, self.npar
        z0 = np.concatenate([x, np.eye(nx).ravel(order="F"), np.zeros(nx * npar)])
        s0, E = self._static(c)
        z = self.tang(z0, s0, E, p, float(c))[0]
        AB = z[nx:].reshape(nx, nx + npar, order="F")
        return z[:nx], AB[:, :nx], AB[:, nx:]


class ShootingMethod(_Method):
    """Single shooting on the RK4 map: ``F(x, lam) = P^k(x; lam) - x``."""

    name = "shooting"

    def __init__(self, system, p, index, periods, cycle0, settings, pm):
        super().__init__(system, p, index, periods, cycle0, settings)
        self.pm = pm
        self.fast = _FastMap(pm)

    def w_from_orbit(self, orbit):
        return np.asarray(orbit.x0, dtype=float).copy(), None

    def x0_of(self, ctx, w):
        return w

    def linearize(self, ctx, w, lam) -> _ShootLin:
        self.check_lam(lam)
        p = self.p_at(lam)
        x = np.asarray(w, dtype=float)
        if not np.all(np.isfinite(x)):
            raise ConvergenceError("shooting: non-finite state")
        pts, Js = [x], []
        Bt = np.zeros(self.nx)
        xj = x
        for j in range(self.periods):
            xj, A, B = self.fast.tangent_p(xj, p, self.cycle0 + j)
            if not (np.all(np.isfinite(xj)) and np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
                raise ConvergenceError(f"shooting: the RK4 map diverged (base period {j})")
            Bt = A @ Bt + B[:, self.index]
            Js.append(A)
            pts.append(xj)
        return _ShootLin(x, pts[-1] - x, Js, Bt, np.asarray(pts[:-1]))

    def step(self, ctx, w, dw):
        return w + dw

    def residual(self, ctx, w, lam) -> tuple[np.ndarray, float]:
        """``(F, xscale)`` without the tangent (one compiled call over the k
        periods): the chord corrector's cheap evaluation."""
        self.check_lam(lam)
        x = np.asarray(w, dtype=float)
        p = self.p_at(lam)
        if self.periods == 1:
            xe = self.fast.advance(x, p, self.cycle0)
        else:
            xe = self.pm.advance(x, p, self.periods, cycle0=self.cycle0)[-1]
        return xe - x, 1.0 + float(np.max(np.abs(x)))

    def orbit(self, ctx, w, lam, lin: _ShootLin, mu=None, iterations=0, status=None) -> PeriodicOrbit:
        from casgear.orbits.shooting import (LazyMapping, _dense_segments, contact_statistics, orbit_extrema,
                                             rhs_along)

        sysm, pm, k = self.system, self.pm, self.periods
        p = self.p_at(lam)
        mu = lin.multipliers() if mu is None else mu
        T = sysm.base_period(p)
        points = lin.points
        cyc = self.cycle0 + np.arange(k)

        def dense_data(_c={}):
            if "d" not in _c:
                tau, X = _dense_segments(pm, p, points, cyc)
                _c["d"] = (tau, X, rhs_along(sysm, tau, X, p))
            return _c["d"]

        def dense_fn(points_per_period=None):
            from casgear.orbits.shooting import _resample

            tau, X, F = dense_data()
            if points_per_period is None:
                return tau.copy(), X.copy()
            return _resample(tau, X, F, self.cycle0 * T, T, k, points_per_period)

        extrema = LazyMapping(lambda: orbit_extrema(sysm, p, *dense_data()))
        contact = LazyMapping(lambda: contact_statistics(sysm, p, *dense_data(), periods=k))
        st = self.orbit_settings
        return PeriodicOrbit(system=sysm, p=p, x0=np.asarray(w, float).copy(), periods=k, cycle0=self.cycle0,
                             period=k * T, autonomous=False, method=st.name, settings=st, integrator=pm.settings,
                             status=status or Status(), residual=lin.res, iterations=int(iterations),
                             monodromy=lin.Px, multipliers=sort_multipliers(mu), points=np.asarray(points, float),
                             extrema=extrema, contact=contact, extra={"segments": k, "continuation": True},
                             _dense=dense_fn)

    def profile(self, ctx, w, lam, lin) -> dict[str, Any]:
        """Deflection extrema per switching variable from the RK4 steps (a
        parabola through the three samples at the discrete extremum) and the
        outputs at the Poincaré points."""
        sysm = self.system
        p = self.p_at(lam)
        out: dict[str, Any] = {}
        tau, X = self.fast.dense(lin.points, p, self.cycle0)
        out.update(_deflection_extrema(sysm, p, tau[:-1], X[:-1]))
        out["poincare"] = _poincare_outputs(sysm, p, lin.points, self.cycle0, sysm.base_period(p))
        return out


def _dense_rk4(pm, p, starts, cycle0):
    taus, Xs = [], []
    for j, x in enumerate(starts):
        t, X = pm.dense(x, p, 1, cycle0=int(cycle0 + j))
        if j:
            t, X = t[1:], X[1:]
        taus.append(t)
        Xs.append(X)
    return np.concatenate(taus), np.concatenate(Xs)


def _node_fns(system):
    """Compiled (tau, x, p, s) -> deflections / outputs, called through buffers."""
    def make():
        from casgear.orbits.collocation import _NodeFunctions, _compile

        tau = ca.SX.sym("tau")
        x = ca.SX.sym("x", system.nx)
        p = ca.SX.sym("p", system.n_params)
        s = ca.SX.sym("s", system.n_exc)
        fns = {}
        if system.switching is not None:
            fns["cdefl"] = ca.Function("cont_defl", [tau, x, p, s], [ca.densify(system.switching.deflection(tau, x, p, s))])
        if system.outputs is not None:
            fns["cout"] = ca.Function("cont_out", [tau, x, p, s], [ca.densify(system.outputs(tau, x, p, s))])
        if not fns:
            fns["cstate"] = ca.Function("cont_state", [tau, x, p, s], [x])
        try:
            return _NodeFunctions(_compile(system, fns))
        except Exception:  # noqa: BLE001 - the interpreted functions always work
            return _NodeFunctions(fns)

    return system.cached("continuation_node_fns", make)


def _phase_samples(sysm, phases: np.ndarray) -> np.ndarray:
    """Excitation at phases (cycles), cached: the RK4 grid's phases do not
    depend on the parameters (the excitation depends on the phase only)."""
    key = ("continuation_phase_samples", phases.size, float(phases[0]), float(phases[-1]),
           float(np.sum(phases)))
    return sysm.cached(key, lambda: sysm.excitation.sample(phases))


def _deflection_extrema(sysm, p, tau, X) -> dict[str, Any]:
    """``{name: (min, max)}`` of every switching deflection over samples of a
    periodic orbit (``tau`` not repeating the start), parabola-refined."""
    if sysm.switching is None:
        names = list(sysm.states)
        D = X.T
    else:
        fns = _node_fns(sysm)
        if sysm.excitation is None:
            S = np.zeros((0, tau.size))
        else:
            T = float(sysm.base_period(p))
            S = _phase_samples(sysm, np.round(tau / T, 12))
        n = tau.size
        D = fns.mapped("cdefl", n)(tau[None, :], X.T, p, S)[0].reshape(sysm.switching.n, n)
        names = list(sysm.switching.names)
    out = {}
    for i, nm in enumerate(names):
        d = D[i]
        imin, imax = int(np.argmin(d)), int(np.argmax(d))
        out[nm] = (_parabola_extremum(tau, d, imin, 1.0), _parabola_extremum(tau, d, imax, -1.0))
    return {"extrema": out}


def _poincare_outputs(sysm, p, points, cycle0, T) -> dict[str, np.ndarray]:
    """Outputs (or states) at the orbit's Poincaré points (one per base
    period; the excitation there is cached: its phases are whole cycles)."""
    pts = np.asarray(points, dtype=float)
    cyc = cycle0 + np.arange(len(pts))
    vals = {"cycle": cyc}
    for i, s in enumerate(sysm.states):
        vals[s] = pts[:, i]
    if sysm.outputs is not None and len(pts):
        tau = cyc * T
        n = len(pts)
        S = (np.zeros((0, n)) if sysm.excitation is None else
             _phase_samples(sysm, np.asarray(cyc % sysm.period_cycles, dtype=float)))
        Y = _node_fns(sysm).mapped("cout", n)(tau[None, :], pts.T, p, S)[0].reshape(-1, n)
        for i, k in enumerate(sysm.output_names):
            vals[k] = Y[i].copy()
    return vals


# ---------------------------------------------------------------------------
# multiple shooting
# ---------------------------------------------------------------------------
class _MultiLin(_Lin):
    def __init__(self, X, F, Js, Bs, m, nx):
        self.Xseg = X
        self.x0 = X[0]
        self.F = F
        self.Js = Js
        self.Bs = Bs
        self.m, self.n = m, nx
        self.Px = floquet.product(Js)
        Bt = np.zeros(nx)
        for J, B in zip(Js, Bs):
            Bt = J @ Bt + B
        self.Pl = Bt
        self.res = float(np.max(np.abs(F)))
        self.xscale = 1.0 + float(np.max(np.abs(X)))
        self._K = None

    def _matrix(self, cx, cl):
        import scipy.sparse as sps

        m, n = self.m, self.n
        rows, cols, vals = [], [], []
        for j, J in enumerate(self.Js):
            r0 = j * n
            ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
            rows.append((r0 + ii).ravel())
            cols.append((j * n + jj).ravel())
            vals.append(J.ravel())
            jn = ((j + 1) % m) * n
            rows.append(r0 + np.arange(n))
            cols.append(jn + np.arange(n))
            vals.append(-np.ones(n))
            rows.append(r0 + np.arange(n))
            cols.append(np.full(n, m * n))
            vals.append(self.Bs[j])
        rows.append(np.full(n, m * n))
        cols.append(np.arange(n))
        vals.append(np.asarray(cx, dtype=float))
        rows.append(np.array([m * n]))
        cols.append(np.array([m * n]))
        vals.append(np.array([cl]))
        N = m * n + 1
        return sps.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(N, N))

    def _solve(self, cx, cl, rhs):
        import scipy.sparse.linalg as spl

        try:
            sol = spl.splu(self._matrix(cx, cl)).solve(rhs)
        except RuntimeError as exc:
            raise ConvergenceError(f"multiple shooting: singular bordered matrix ({exc})") from None
        if not np.all(np.isfinite(sol)):
            raise ConvergenceError("multiple shooting: non-finite step")
        return sol

    def solve(self, cx, cl, N, F=None):
        F = self.F if F is None else F
        if self._K is None or self._K[0] is not cx or self._K[1] != cl:
            import scipy.sparse.linalg as spl

            try:
                self._K = (cx, cl, spl.splu(self._matrix(cx, cl)))
            except RuntimeError as exc:
                raise ConvergenceError(f"multiple shooting: singular bordered matrix ({exc})") from None
        sol = self._K[2].solve(np.concatenate([-F, [-N]]))
        if not np.all(np.isfinite(sol)):
            raise ConvergenceError("multiple shooting: non-finite step")
        return sol[:-1], float(sol[-1])

    def null(self, cx, cl):
        rhs = np.zeros(self.m * self.n + 1)
        rhs[-1] = 1.0
        sol = self._solve(cx, cl, rhs)
        return sol[:-1], sol[:self.n], float(sol[-1])

    def multipliers(self):
        return floquet.multipliers(self.Js)


class MultipleShootingMethod(ShootingMethod):
    """Multiple shooting: unknowns the segment starts, residuals
    ``Phi_j(x_j; lam) - x_{j+1}``, the bordered system solved sparse."""

    name = "multiple-shooting"

    def __init__(self, system, p, index, periods, cycle0, settings, pm):
        super().__init__(system, p, index, periods, cycle0, settings, pm)
        from casgear.orbits.shooting import _segment_map

        self.sp = settings.segments_per_period
        self.spm, self.ssys = _segment_map(system, pm, self.sp)
        self.sfast = _FastMap(self.spm)
        self.m = self.periods * self.sp

    def w_from_orbit(self, orbit):
        X = self._starts(orbit.x0, orbit.p)
        return X.ravel(), None

    def _starts(self, x0, p):
        m, c0 = self.m, self.cycle0 * self.sp
        X = self.spm.advance(x0, p, m - 1, cycle0=c0) if m > 1 else np.zeros((0, self.nx))
        return np.vstack([np.asarray(x0, float)[None, :], X])

    def x0_of(self, ctx, w):
        return w[:self.nx]

    def residual(self, ctx, w, lam) -> tuple[np.ndarray, float]:
        self.check_lam(lam)
        p = self.p_at(lam)
        m, n = self.m, self.nx
        X = np.asarray(w, dtype=float).reshape(m, n)
        c0 = self.cycle0 * self.sp
        ends = np.array([self.sfast.advance(X[j], p, c0 + j) for j in range(m)])
        return (ends - np.roll(X, -1, axis=0)).ravel(), 1.0 + float(np.max(np.abs(X)))

    def linearize(self, ctx, w, lam) -> _MultiLin:
        self.check_lam(lam)
        p = self.p_at(lam)
        m, n = self.m, self.nx
        X = np.asarray(w, dtype=float).reshape(m, n)
        if not np.all(np.isfinite(X)):
            raise ConvergenceError("multiple shooting: non-finite state")
        c0 = self.cycle0 * self.sp
        ends, Js, Bs = np.empty((m, n)), [], []
        for j in range(m):
            e, A, B = self.sfast.tangent_p(X[j], p, c0 + j)
            if not (np.all(np.isfinite(e)) and np.all(np.isfinite(A))):
                raise ConvergenceError(f"multiple shooting: the RK4 map diverged (segment {j})")
            ends[j] = e
            Js.append(A)
            Bs.append(B[:, self.index])
        F = (ends - np.roll(X, -1, axis=0)).ravel()
        lin = _MultiLin(X, F, Js, Bs, m, n)
        lin.points = X[::self.sp]
        return lin


# ---------------------------------------------------------------------------
# collocation
# ---------------------------------------------------------------------------
class _CollLin(_Lin):
    """Condensation of the collocation Newton system with the parameter as an
    extra unknown (the chain of :meth:`casgear.orbits.collocation._Problem.newton_step`,
    one more column: ``dlam``)."""

    def __init__(self, meth: "CollocationMethod", prob, w, ev, fl, gl):
        self.meth, self.prob, self.w, self.ev = meth, prob, w, ev
        nx = prob.nx
        self.n = nx
        X = ev["X"]
        self.x0 = X[0, 0].copy()
        self.F = prob.residual_vector(ev)
        self.res = float(np.max(np.abs(self.F))) if self.F.size else 0.0
        self.xscale = 1.0 + float(np.max(np.abs(X)))
        self._chain(fl, gl)

    def _intervals(self, fl):
        prob, ev = self.prob, self.ev
        tab, nx, M, d = prob.tab, prob.nx, prob.M, prob.tab.degree
        h = ev["h"]
        I = np.eye(nx)
        A, Bm, ga, gb = prob.interval_blocks(ev)
        glam = -(h[:, None, None] * fl)                   # d rcol / d lam at fixed node times
        rhs = np.concatenate([np.broadcast_to(Bm, (M, d * nx, nx)), ga.reshape(M, d * nx, 1),
                              gb.reshape(M, d * nx, 1), glam.reshape(M, d * nx, 1),
                              ev["rcol"].reshape(M, d * nx, 1)], axis=2)
        Y = np.linalg.solve(A, rhs)                       # (M, d nx, nx + 4)
        if not np.all(np.isfinite(Y)):
            raise ConvergenceError("collocation: singular interval block")
        Yr = Y.reshape(M, d, nx, nx + 4)
        DcY = np.einsum("k,ikna->ina", tab.D[1:], Yr)
        T = tab.D[0] * I[None] - DcY[:, :, :nx]
        Aint = np.zeros((M, nx + 4, nx + 4))
        Aint[:, :nx, :nx] = T
        Aint[:, :nx, nx] = -DcY[:, :, nx]
        Aint[:, :nx, nx + 1] = -DcY[:, :, nx + 1]
        Aint[:, :nx, nx + 2] = -DcY[:, :, nx + 2]
        Aint[:, :nx, nx + 3] = -DcY[:, :, nx + 3] - ev["rcont"]
        Aint[:, nx:, nx:] = np.eye(4)
        return Aint, Y

    def _chain(self, fl, gl):
        prob, ev = self.prob, self.ev
        nx = prob.nx
        Aint, Y = self._intervals(fl)
        self.Y = Y
        nb, nseg = prob.nb, prob.nb - 1
        prefix = np.empty_like(Aint)
        segp = np.empty((nseg, nx + 4, nx + 4))
        I4 = np.eye(nx + 4)
        for j in range(nseg):
            P = I4
            for i in range(prob.first[j], prob.first[j] + prob.N[j]):
                prefix[i] = P
                P = Aint[i] @ P
            segp[j] = P
        self.prefix, self.segp = prefix, segp
        nz = nx + 1
        tP = np.zeros((nb, nz))
        tq = np.zeros(nb)
        fixed = ~prob.kind
        dT = self.meth.dT(prob.p)
        # fixed boundaries tau0 + sigma k T move with T(lam)
        tP[fixed, nx] = (prob.cycle0 + prob.sigma[fixed] * prob.periods) * dT
        P = np.zeros((nx, nz))
        P[:, :nx] = np.eye(nx)
        q = np.zeros(nx)
        Pseg = np.zeros((nseg, nx, nz))
        qseg = np.zeros((nseg, nx))
        ev_pos = {int(bi): e for e, bi in enumerate(prob.ev_b)}
        el = np.zeros(nz)
        el[nx] = 1.0
        for j in range(nseg):
            Pseg[j], qseg[j] = P, q
            S = segp[j]
            Phi, ab, bb, lb, cb = S[:nx, :nx], S[:nx, nx], S[:nx, nx + 1], S[:nx, nx + 2], S[:nx, nx + 3]
            P = Phi @ P + np.outer(ab, tP[j]) + np.outer(lb, el)
            q = Phi @ q + ab * tq[j] + cb
            if prob.kind[j + 1]:
                e = ev_pos[j + 1]
                gx, gt = ev["gx"][e], ev["gt"][e]
                den = gx @ bb + gt
                if not np.isfinite(den) or abs(den) < 1e-300:
                    raise ConvergenceError("collocation: a switching condition is tangent to the orbit (grazing)")
                tP[j + 1] = -(gx @ P + gl[e] * el) / den
                tq[j + 1] = -(ev["rev"][e] + gx @ q) / den
            P = P + np.outer(bb, tP[j + 1])
            q = q + bb * tq[j + 1]
        self.Pseg, self.qseg, self.tP, self.tq = Pseg, qseg, tP, tq
        self.Px = P[:, :nx].copy()
        self.Pl = P[:, nx].copy()
        self.q = q

    def _backsub(self, z, residual: bool) -> np.ndarray:
        prob = self.prob
        nx, M, d = prob.nx, prob.M, prob.tab.degree
        dl = z[nx]
        dXs = np.einsum("jna,a->jn", self.Pseg, z) + (self.qseg if residual else 0.0)
        tb_d = self.tP @ z + (self.tq if residual else 0.0)
        seg = prob.seg_of
        one = np.ones((M, 1)) if residual else np.zeros((M, 1))
        v = np.concatenate([dXs[seg], tb_d[seg][:, None], tb_d[seg + 1][:, None], np.full((M, 1), dl), one],
                           axis=1)
        dX0 = np.einsum("imk,ik->im", self.prefix[:, :nx, :], v)
        da, db = tb_d[seg], tb_d[seg + 1]
        Y = self.Y
        dXc = -(np.einsum("ika,ia->ik", Y[:, :, :nx], dX0) + Y[:, :, nx] * da[:, None]
                + Y[:, :, nx + 1] * db[:, None] + Y[:, :, nx + 2] * dl)
        if residual:
            dXc = dXc - Y[:, :, nx + 3]
        dX = np.concatenate([dX0[:, None, :], dXc.reshape(M, d, nx)], axis=1)
        return np.concatenate([dX.ravel(), tb_d[prob.ev_b]])

    def solve(self, cx, cl, N):
        dz, dl = _bordered(self.Px - np.eye(self.n), self.Pl, cx, cl, -self.q, -N)
        return self._backsub(np.append(dz, dl), True), dl

    def null(self, cx, cl):
        dz, dl = _bordered(self.Px - np.eye(self.n), self.Pl, cx, cl, np.zeros(self.n), 1.0)
        return self._backsub(np.append(dz, dl), False), dz, dl

    def factors(self) -> list[np.ndarray]:
        """Transition matrices between fixed boundaries (their product is the monodromy)."""
        return self.prob.segment_factors(self.segp, self.ev)

    def multipliers(self):
        return floquet.multipliers(self.factors())


def _lam_functions(system, use_modes: bool, index: int, compiled: bool):
    """CasADi node functions of the explicit parameter derivatives:
    ``fl(tau, x, p, s, m, e, v) = f_p e + f_s v`` and ``gl(tau, x, p, s, e, v)
    = d_p e + d_s v`` (``v = ds/dlam`` at fixed ``tau``), compiled once per
    system (content hash)."""
    def make():
        from casgear.orbits.collocation import _NodeFunctions, _compile

        nx, npar, ns = system.nx, system.n_params, system.n_exc
        tau = ca.SX.sym("tau")
        x = ca.SX.sym("x", nx)
        p = ca.SX.sym("p", npar)
        s = ca.SX.sym("s", ns)
        e = ca.SX.sym("e", npar)
        v = ca.SX.sym("v", ns)
        if use_modes:
            m = ca.SX.sym("m", system.switching.n)
            f = system.switching.rhs_mode(tau, x, p, s, m)
        else:
            m = ca.SX.sym("m", 0)
            f = system.rhs(tau, x, p, s)
        dn = ca.densify
        fl = ca.jtimes(f, p, e) + (ca.jtimes(f, s, v) if ns else 0)
        fns = {"fl": ca.Function("cont_fl", [tau, x, p, s, m, e, v], [dn(fl)])}
        if system.switching is not None:
            dd = system.switching.deflection(tau, x, p, s)
            gl = ca.jtimes(dd, p, e) + (ca.jtimes(dd, s, v) if ns else 0)
            fns["gl"] = ca.Function("cont_gl", [tau, x, p, s, e, v], [dn(gl)])
        if compiled:
            return _NodeFunctions(_compile(system, fns))
        return _NodeFunctions(fns)

    return system.cached(("continuation_lam_fns", use_modes, compiled), make)


class CollocationMethod(_Method):
    """Event-aware collocation (:mod:`casgear.orbits.collocation`): the
    unknowns of one contact signature, re-segmented when the signature
    changes along the branch (a grazing, an event passing a TVMS
    breakpoint or the window's end)."""

    name = "collocation"

    def __init__(self, system, p, index, periods, cycle0, settings):
        super().__init__(system, p, index, periods, cycle0, settings)
        self.settings = dataclasses.replace(settings, estimate_accuracy=False)
        self._e = np.zeros(system.n_params)
        self._e[self.index] = 1.0
        self._bfun = None

    # --- contexts (problems) ---------------------------------------------
    def problem_at(self, prob, lam):
        """The problem of the same signature and mesh at another parameter value."""
        p = self.p_at(lam)
        q = copy.copy(prob)
        q.p = p
        T = float(self.system.base_period(p))
        q.T = T
        q.Ttot = prob.periods * T
        q.tau0 = prob.cycle0 * T
        if prob.use_modes:
            q.b = np.asarray(self.system.switching.half_width(p), dtype=float).ravel()
        q._exc_cache = None
        return q

    def w_from_orbit(self, orbit):
        ex = orbit.extra
        prob, X, tb = ex["_problem"], ex["_X"], ex["_tb"]
        if prob.settings.estimate_accuracy:
            prob = copy.copy(prob)
            prob.settings = self.settings
        return np.concatenate([X.ravel(), tb[prob.ev_b]]), prob

    def x0_of(self, ctx, w):
        return np.asarray(w[:self.nx])

    def step(self, ctx, w, dw):
        return w + dw

    def durations(self, prob, w):
        X, te, Ttot = prob.unpack(w)
        return np.diff(prob.boundary_times(te, Ttot))

    def linearize(self, ctx, w, lam) -> _CollLin:
        self.check_lam(lam)
        prob = self.problem_at(ctx, lam)
        w = np.asarray(w, dtype=float)
        if not np.all(np.isfinite(w)):
            raise ConvergenceError("collocation: non-finite unknowns")
        dur = self.durations(prob, w)
        if np.min(dur) <= 0:
            raise ConvergenceError("collocation: a segment collapsed (an event passed its neighbour boundary)")
        ev = prob.evaluate(w)
        fl, gl = self._lam_terms(prob, ev)
        return _CollLin(self, prob, w, ev, fl, gl)

    def _lam_terms(self, prob, ev):
        """Explicit ``d f / d lam`` at the nodes and ``d (g - level b) / d lam``
        at the events, at fixed times (the excitation phase ``tau / T(lam)``
        moves when ``T`` does)."""
        fns = _lam_functions(self.system, prob.use_modes, self.index, bool(self.settings.compiled))
        nx, M, d = prob.nx, prob.M, prob.tab.degree
        tn = ev["tn"]
        tflat = tn.ravel()
        seg_n = np.repeat(prob.seg_of, d)
        S, dS = prob.excitation(tflat, seg_n)
        dTl = self.dT(prob.p)
        V = -dS * tflat[None, :] * (dTl / prob.T) if S.shape[0] else np.zeros((0, tflat.size))
        Xn = ev["X"][:, 1:, :].reshape(M * d, nx).T
        mn = prob.modes[seg_n].T if prob.nsw else np.zeros((0, M * d))
        N = M * d
        fl = fns.mapped("fl", N)(tflat[None, :], Xn, prob.p, S, mn, self._e, V)[0]
        fl = np.asarray(fl).reshape(nx, N).T.reshape(M, d, nx)
        gl = np.zeros(prob.E)
        if prob.E:
            te = ev["te"]
            Xe = ev["X"][prob.first[prob.ev_b], 0, :]
            Se, dSe = prob.excitation_points(te, prob.ev_b)
            Ve = -dSe * te[None, :] * (dTl / prob.T) if Se.shape[0] else np.zeros((0, te.size))
            g = fns.mapped("gl", prob.E)(te[None, :], Xe.T, prob.p, Se, self._e, Ve)[0]
            g = np.asarray(g).reshape(self.system.switching.n, prob.E)
            e = np.arange(prob.E)
            gl = g[prob.ev_var, e] - prob.ev_level * self._db(prob.p)[prob.ev_var]
        return fl, gl

    def _db(self, p):
        if self._bfun is None:
            P = ca.MX.sym("p", self.system.n_params)
            self._bfun = ca.Function("db", [P], [ca.jtimes(self.system.switching.half_width(P), P, ca.DM(self._e))])
        return np.asarray(self._bfun(p), dtype=float).ravel()

    # --- consistency and re-segmentation ---------------------------------
    def post_check(self, ctx, w, lam, lin: _CollLin):
        """Mode violation (a deflection left its segment's branch: the orbit
        crossed a grazing) -> the re-segmented problem and its initial values."""
        from casgear.orbits.collocation import MODE_TOL, _initial_values, _mode_violation, resegment

        from casgear.orbits.collocation import Signature

        prob = lin.prob
        X, te, Ttot = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot)
        viol = _mode_violation(prob, X, tb)
        if viol > MODE_TOL * (1 + np.max(np.abs(prob.b), initial=0.0)):
            sig = resegment((prob, X, tb))
            newp = self._new_problem(prob, sig, lam)
            return False, newp, _initial_values(newp, prob.trajectory(X, tb))
        # re-mesh when segments grew or shrank away from their share of the
        # intervals (an excursion born at a grazing starts with one interval)
        want = np.maximum(1, np.round(self.settings.intervals_per_period * prob.periods * np.diff(tb) / Ttot))
        if np.any(np.abs(want - prob.N) > np.maximum(1.0, 0.3 * want)):
            sig = Signature(prob.sig.boundaries, prob.sig.modes, tb.copy(), prob.sig.names)
            newp = self._new_problem(prob, sig, lam)
            return False, newp, _initial_values(newp, prob.trajectory(X, tb))
        return True, ctx, w

    def _new_problem(self, like, sig, lam):
        from casgear.orbits.collocation import _Problem

        p = self.p_at(lam)
        T = float(self.system.base_period(p))
        k = like.periods
        return _Problem(self.system, p, sig, self.settings, periods=k, cycle0=like.cycle0, autonomous=False,
                        intervals=self.settings.intervals_per_period * k, Ttot=k * T, tau0=like.cycle0 * T)

    def predicted_trajectory(self, prob, w, lam, tw, tl, sigma):
        """``x(tau)`` of the predicted orbit at ``lam + sigma tl`` (a function
        of ``tau`` in the new window), built in the window's fraction
        ``theta`` so that a changing period does not distort it: at every
        node ``y(theta) + sigma * dy/dsigma|theta``."""
        nx, M, d = prob.nx, prob.M, prob.tab.degree
        tab = prob.tab
        X, te, Ttot = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot)
        dX, dte, _ = prob.unpack(tw)
        dT = self.dT(prob.p) * tl
        dTtot = prob.periods * dT
        dtau0 = prob.cycle0 * dT
        dtb = np.zeros(prob.nb)
        fixed = ~prob.kind
        dtb[fixed] = dtau0 + prob.sigma[fixed] * dTtot
        dtb[prob.ev_b] = dte
        t0, h = prob.interval_times(tb)
        seg = prob.seg_of
        Nn = prob.N[seg].astype(float)
        s_nodes = np.concatenate([[0.0], tab.c])                       # (d+1,)
        frac_nodes = prob.frac[:, None] + s_nodes[None, :] / Nn[:, None]  # fraction within the segment
        da, db = dtb[seg][:, None], dtb[seg + 1][:, None]
        dt_nodes = da * (1 - frac_nodes) + db * frac_nodes             # (M, d+1)
        t_nodes = t0[:, None] + s_nodes[None, :] * h[:, None]
        theta = (t_nodes - prob.tau0) / Ttot
        dtheta_t = dt_nodes - dtau0 - theta * dTtot                    # (M, d+1) times Ttot
        # x' at the nodes from the polynomials
        q = np.arange(d + 1)
        dcoef = tab.coef[1:] * q[1:, None]                             # (d, d+1)
        V = np.vander(s_nodes, d, increasing=True)                     # (d+1, d)
        Dm = V @ dcoef                                                 # l_k'(s_j)
        Xp = np.einsum("jk,ikx->ijx", Dm, X) / h[:, None, None]
        Xi = dX - Xp * dtheta_t[:, :, None]
        Xpred = X + sigma * Xi
        traj = prob.trajectory(Xpred, tb)
        T_new = float(self.system.base_period(self.p_at(lam + sigma * tl)))
        Ttot_new, tau0_new = prob.periods * T_new, prob.cycle0 * T_new

        def xf(tau):
            tau = np.atleast_1d(np.asarray(tau, dtype=float))
            return traj(prob.tau0 + (tau - tau0_new) / Ttot_new * Ttot)

        return xf

    def resignature(self, prob, xf, lam):
        """The problem of the signature detected on ``xf`` at ``lam`` and its
        initial values."""
        from casgear.orbits.collocation import _fixed_sigmas, _initial_values, signature_from_trajectory

        p = self.p_at(lam)
        T = float(self.system.base_period(p))
        k = prob.periods
        fixed = _fixed_sigmas(self.system, self.settings, k, prob.cycle0, False)
        sig = signature_from_trajectory(self.system, p, xf, tau0=prob.cycle0 * T, duration=k * T, fixed=fixed,
                                        events=self.settings.events, compiled=self.settings.compiled)
        newp = self._new_problem(prob, sig, lam)
        return newp, _initial_values(newp, xf)

    def signature_key(self, prob):
        """Events per (variable, level): changes between neighbours mean a grazing."""
        from collections import Counter

        c = Counter()
        for j in prob.ev_b:
            for v, lev in prob.sig.boundaries[j].changes:
                c[(int(v), int(lev))] += 1
        return c

    def excursions(self, prob, w=None) -> list[dict]:
        """Phases of a switching variable entered and left through the same
        level (cyclically over the window, across fixed boundaries and other
        variables' events): ``{"vars", "level", "b0", "b1", "wrap", "inside",
        "outside"}``, ``b0``/``b1`` the bounding boundaries' indices."""
        bd = prob.sig.boundaries
        per_var: dict[int, list] = {}
        for jb, b in enumerate(bd):
            if b.kind == "event":
                for v, lev in b.changes:
                    per_var.setdefault(int(v), []).append((jb, int(lev)))
        groups: dict = {}
        nseg = prob.nb - 1
        for v, lst in per_var.items():
            n = len(lst)
            if n < 2:
                continue
            for q in range(n):
                (j1, l1), (j2, l2) = lst[q], lst[(q + 1) % n]
                if l1 != l2:
                    continue
                key = (j1, j2, l1)
                g = groups.setdefault(key, {"vars": [], "level": l1, "b0": j1, "b1": j2, "wrap": j2 <= j1,
                                            "inside": int(prob.sig.modes[j1 % nseg, v]),
                                            "outside": int(prob.sig.modes[(j1 - 1) % nseg, v])})
                g["vars"].append(v)
        return list(groups.values())

    def excursion_times(self, prob, w, exc) -> tuple[float, float]:
        X, te, Ttot = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot)
        t0, t1 = tb[exc["b0"]], tb[exc["b1"]]
        if exc["wrap"]:
            t1 = t1 + Ttot
        return float(t0), float(t1)

    # --- results ------------------------------------------------------------
    def orbit(self, ctx, w, lam, lin: _CollLin, mu=None, iterations=0, status=None) -> PeriodicOrbit:
        from casgear.orbits import collocation as C
        from casgear.orbits.collocation import Signature
        from casgear.orbits.shooting import LazyMapping

        prob = lin.prob
        X, te, Ttot = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot)
        facs = lin.factors()
        mu = floquet.multipliers(facs) if mu is None else mu
        xf = prob.trajectory(X, tb)
        k = prob.periods
        points = xf(prob.tau0 + np.arange(k) * Ttot / k)
        points[0] = X[0, 0]
        sig_solved = Signature(prob.sig.boundaries, prob.sig.modes, tb.copy(), prob.sig.names)
        ev = lin.ev
        trJ = np.trace(ev["fx"], axis1=2, axis2=3)
        integral = float(np.sum(ev["h"][:, None] * prob.tab.weights[None, :] * trJ))
        logdet = sum(np.linalg.slogdet(f)[1] for f in facs)
        sgn = np.prod([np.linalg.slogdet(f)[0] for f in facs])
        liou = float(abs(sgn * math.exp(logdet - integral) - 1.0)) if sgn != 0 else float("inf")
        extra = {"_problem": prob, "_X": X, "_tb": tb, "_ev": ev, "signature": prob.sig.as_dict() | {"times": tb.tolist()},
                 "signature_object": sig_solved, "events": sig_solved.events(), "intervals": prob.M,
                 "degree": prob.tab.degree, "scheme": prob.tab.scheme, "resegmentations": 0, "boundary_times": tb,
                 "factors": np.array(facs), "liouville_integral": integral, "continuation": True}
        return PeriodicOrbit(system=self.system, p=prob.p.copy(), x0=X[0, 0].copy(), periods=k, cycle0=prob.cycle0,
                             period=float(Ttot), autonomous=False, method="collocation", settings=self.settings,
                             integrator=None, status=status or Status(), residual=lin.res,
                             iterations=int(iterations), monodromy=lin.Px, multipliers=sort_multipliers(mu),
                             points=points, extrema=LazyMapping(lambda: C._extrema(prob, X, tb)),
                             contact=LazyMapping(lambda: C._contact(prob, tb)), liouville_defect=liou,
                             extra=extra, _dense=C._dense_fn(prob, X, tb))

    def profile(self, ctx, w, lam, lin: _CollLin) -> dict[str, Any]:
        prob = lin.prob
        X, te, Ttot = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot)
        sysm = self.system
        tab = prob.tab
        t0, h = prob.interval_times(tb)
        ns_ = 2 * tab.degree + 2
        s = np.arange(ns_) / ns_
        tt = (t0[:, None] + s[None, :] * h[:, None]).ravel()
        Bv = tab.basis(s)
        Xs = np.einsum("sk,ikx->isx", Bv, X).reshape(-1, prob.nx)
        out: dict[str, Any] = {}
        if sysm.switching is not None:
            seg = np.repeat(prob.seg_of, ns_)
            S, _ = prob.excitation_points(tt, seg)
            n = tt.size
            D = prob.fns.mapped("defl", n)(tt[None, :], Xs.T, prob.p, S)[0].reshape(prob.system.switching.n, n)
            names = list(sysm.switching.names)
            ext = {}
            for i, nm in enumerate(names):
                d_ = D[i]
                ext[nm] = (_parabola_extremum(tt, d_, int(np.argmin(d_)), 1.0),
                           _parabola_extremum(tt, d_, int(np.argmax(d_)), -1.0))
            out["extrema"] = ext
        else:
            out["extrema"] = {nm: (float(Xs[:, i].min()), float(Xs[:, i].max())) for i, nm in enumerate(sysm.states)}
        k = prob.periods
        xf = prob.trajectory(X, tb)
        pts = xf(prob.tau0 + np.arange(k) * Ttot / k)
        pts[0] = X[0, 0]
        out["poincare"] = _poincare_outputs(sysm, prob.p, pts, prob.cycle0, prob.T)
        return out

    # --- checkpoints ----------------------------------------------------------
    def ctx_state(self, prob):
        return {"signature": prob.sig.as_dict(), "N": prob.N.tolist()}

    def ctx_from_state(self, state, lam):
        from casgear.orbits.collocation import Boundary, Signature

        sd = state["signature"]
        bds = tuple(Boundary(b["kind"], float("nan") if b["sigma"] is None else float(b["sigma"]), int(b["var"]),
                             int(b["level"]), tuple(tuple(int(v) for v in a) for a in b["also"]))
                    for b in sd["boundaries"])
        sig = Signature(bds, np.asarray(sd["modes"], dtype=int).reshape(len(bds) - 1, -1),
                        np.asarray(sd["times"], dtype=float), tuple(sd["names"]))
        prob = self._new_problem(_Like(self.periods, self.cycle0), sig, lam)
        if list(prob.N) != list(state["N"]):
            raise InputError("checkpoint: the collocation mesh differs from the stored one (other settings?)")
        return prob


class _Like:
    def __init__(self, periods, cycle0):
        self.periods, self.cycle0 = periods, cycle0


def make_method(orbit, index: int):
    """The adapter of an orbit's method."""
    from casgear.orbits.orbit import Collocation, MultipleShooting, Shooting
    from casgear.solve.poincare import solver_for

    st = orbit.settings
    sysm = orbit.system
    if isinstance(st, Collocation):
        if sysm.excitation is not None and sysm.excitation.function() is None:
            raise InputError("orbit: collocation continuation needs the excitation as CasADi code")
        m = CollocationMethod(sysm, orbit.p, index, orbit.periods, orbit.cycle0, st)
    elif isinstance(st, (Shooting, MultipleShooting)):
        pm = solver_for(sysm, orbit.integrator)
        cls = MultipleShootingMethod if isinstance(st, MultipleShooting) else ShootingMethod
        m = cls(sysm, orbit.p, index, orbit.periods, orbit.cycle0, st, pm)
    else:
        raise InputError(f"orbit.settings: {type(st).__name__} is not a method continuation knows")
    m.orbit_settings = st
    return m
