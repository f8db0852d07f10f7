"""Orthogonal collocation of periodic orbits, event-aware: the package's reference method.

:class:`CollocationMethod` (the method of the protocol for
:class:`~casgear.orbits.Collocation` settings) solves the periodic
boundary-value problem of a :class:`~casgear.model.system.System` itself (not
of a discrete map), to a stated accuracy, also where the system is
non-smooth.  docs/orbits.md, "Collocation", describes the formulation; in short:

Multi-segment formulation
-------------------------
The orbit's time window ``[tau0, tau0 + k T]`` is cut at two kinds of
boundaries (:mod:`casgear.orbits.coll_signature`):

* **fixed** boundaries at known times: the base-period boundaries
  ``tau0 + j T`` and the excitation's breakpoints
  (:meth:`~casgear.model.system.Excitation.breakpoints`, e.g. the TVMS
  jumps; plus the knots of a tabulated excitation).  Across a fixed
  boundary the vector field may jump; no condition is needed but
  continuity of the state.
* **events**, the dead-zone switchings ``d_i = +-b_i``
  (:class:`~casgear.orbits.switching.DeadZones`), at *unknown* times: each
  event time is an unknown of the problem, closed by its switching
  condition ``d_i(t_e, x(t_e)) = +-b_i``.

Between two consecutive boundaries (a *segment*) every dead zone stays on
one smooth branch (the segment's contact *signature* ``m``, taken from a
simulated guess) and the vector field is ``rhs_mode(tau, x, p, s, m)``, C^inf.
Each segment is divided into intervals whose nodes move with the segment's
(possibly unknown) end times; on every interval the state is a polynomial of
degree ``d`` collocated at Gauss-Legendre (default) or Radau points.

Newton, condensation, continuation
----------------------------------
:mod:`casgear.orbits.coll_problem`: one condensation chain (the collocation
states eliminated interval by interval, the transitions chained along the
window, each event time eliminated by its switching condition) gives the
Newton step at a fixed parameter, the bordered corrector step and the
tangent of the continuation (the parameter as one more column), and the
transition matrices whose product is the monodromy.  Along a branch the
method re-segments when an event passes a boundary or a contact excursion
appears or vanishes (a grazing), and re-meshes when segments grew or shrank
away from their share of the intervals.

Why no saltation matrix
-----------------------
At a dead-zone switching the two branches of the vector field agree on the
switching surface (``f`` is continuous), so the saltation matrix
``S = I + (f+ - f-) n^T / (n^T f-)`` is the identity.  The condensation
does not assume it: it keeps the event times' sensitivities; that they
contribute nothing is checked numerically (:func:`saltation_defects`).

Public names: :func:`solve_collocation`, :class:`CollocationMethod`,
:class:`Signature`, :class:`Boundary`, :class:`Tableau`, :func:`tableau`,
:func:`signature_from_trajectory`, :func:`resegment`,
:func:`product_eigenvalues`, :func:`saltation_defects`.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import time
from typing import Any, Callable, Sequence

import numpy as np

from casgear.errors import ConvergenceError, InputError, Status
from casgear.orbits import floquet
from casgear.orbits.coll_problem import MAX_REMESH, _eye, base_period, sample_basis, sample_polynomials, REMESH_RATIO, REMESH_SETTLE, Chain, Problem, equidistributed_mesh, uniform_mesh
from casgear.orbits.coll_signature import (MERGE_TOL, MODE_TOL, SIMULTANEOUS_TOL, Boundary, Signature, Tableau,
                                           fixed_sigmas, lam_functions, signature_from_trajectory, tableau)
from casgear.orbits.orbit import Collocation, PeriodicOrbit, sort_multipliers
from casgear.orbits.profile import parabola_extremum, poincare_outputs
from casgear.orbits.protocol import CondensedLinearisation, GrazingTest, OrbitMethod
from casgear.orbits.switching import DeadZones
from casgear.solve.settings import check_int

__all__ = [
    "solve_collocation",
    "CollocationMethod",
    "Signature",
    "Boundary",
    "Tableau",
    "tableau",
    "signature_from_trajectory",
    "resegment",
    "product_eigenvalues",
    "saltation_defects",
    "MODE_TOL",
    "MERGE_TOL",
    "SIMULTANEOUS_TOL",
]


#: Most intervals per base period an accuracy target may ask for (``Collocation(accuracy=)``).
ACCURACY_MAX_INTERVALS = 4096


# ---------------------------------------------------------------------------
# the linearisation
# ---------------------------------------------------------------------------
class _CollLin(CondensedLinearisation):
    """The condensed collocation system (:meth:`Problem.chain`)."""

    def __init__(self, prob: Problem, w, ev, ch: Chain):
        nx = prob.nx
        self.prob, self.w, self.ev, self.ch = prob, w, ev, ch
        self.ctx = prob
        self.nx = nx
        X = ev["X"]
        self.x0 = X[0, 0].copy()
        self.F = prob.residual_vector(ev)
        self.res = float(np.abs(self.F).max()) if self.F.size else 0.0
        self.xscale = 1.0 + float(np.abs(X).max())
        P, q = ch.P, ch.q
        nzc = nx + int(prob.autonomous)
        A = P[:, :nzc] - _eye(nx, nzc)                    # minus the identity (x - 0 = x off the diagonal)
        b = P[:, ch.i_l].copy()
        if prob.autonomous:
            A = np.vstack([A, np.concatenate([prob.f_ref, [0.0]])])
            b = np.append(b, 0.0)
            q = np.append(q, ev["rphase"])
        self.A, self.b, self.q = A, b, q
        self.Px = P[:, :nx].copy()
        self.Pl = P[:, ch.i_l].copy()
        self._factors = None

    def back(self, z, dl, residual):
        return self.prob.back(self.ch, np.append(z, dl), residual)

    def factors(self):
        if self._factors is None:        # the orbit's and the multipliers' (one linearisation, one product)
            self._factors = self.prob.factors(self.ev, ch=self.ch)
        return self._factors


# ---------------------------------------------------------------------------
# the method
# ---------------------------------------------------------------------------
class CollocationMethod(OrbitMethod):
    """Event-aware collocation (module docstring): the unknowns of one contact
    signature and mesh, re-segmented and re-meshed as the orbit changes."""

    name = "collocation"
    short_step = 0.25

    def __init__(self, system, p, *, index=None, periods=1, cycle0=0, settings=None, autonomous=False,
                 integrator=None):
        settings = Collocation() if settings is None else settings
        if not isinstance(settings, Collocation):
            raise InputError(f"settings: got {type(settings).__name__}, must be a Collocation(...) object")
        if system.excitation is not None and system.excitation.function() is None:
            raise InputError(f"system {system.name!r}: collocation needs the excitation as CasADi code "
                             "(excitation.function() returned None: its evaluate has no casadi method)")
        super().__init__(system, p, index=index, periods=periods, cycle0=cycle0 if not autonomous else 0,
                         settings=settings, autonomous=autonomous)
        self.integrator = integrator
        self._e = np.zeros(system.n_params)
        if self.index is not None:
            self._e[self.index] = 1.0
        self._dT_last = (None, 0.0, float("nan"))   # (p's bytes, dT/dlam, T) of the last p

    def short_step_for(self, ctx) -> float:
        # repeatedly short steps mean a signature that does not fit (a switching the
        # guess has and the orbit has not): only where there are events
        return self.short_step if getattr(ctx, "E", 0) else 0.0

    # --- helpers -------------------------------------------------------------------
    @property
    def intervals(self) -> int:
        return self.settings.intervals_per_period * self.periods

    def dT(self, p) -> float:
        """``dT/dlam`` of the base period (0 for autonomous orbits or without a parameter)."""
        if self.autonomous or self.index is None:
            return 0.0
        key = np.asarray(p, dtype=float).tobytes()
        if self._dT_last[0] != key:        # one call per parameter vector, not per use
            T, dT = base_period(self.system, p, self._e)
            self._dT_last = (key, dT, T)
        return self._dT_last[1]

    def _window(self, p, period_guess=None):
        if self.autonomous:
            return 0.0, float(period_guess)
        T = base_period(self.system, p)
        return self.cycle0 * T, self.periods * T

    def _fixed(self):
        return fixed_sigmas(self.system, self.settings.events, self.periods, self.cycle0, self.autonomous)

    def new_problem(self, sig: Signature, p, *, Ttot=None, mesh=None, like: Problem | None = None) -> Problem:
        tau0, Tw = self._window(p, Ttot)
        prob = Problem(self.system, p, sig, self.settings, periods=self.periods, cycle0=self.cycle0,
                       autonomous=self.autonomous, intervals=self.intervals, Ttot=Tw, tau0=tau0, mesh=mesh)
        if self.autonomous:
            src = like if like is not None else None
            if src is not None and src.x_ref is not None:
                prob.x_ref, prob.f_ref = src.x_ref, src.f_ref
        return prob

    def _set_phase(self, prob: Problem, x_ref) -> None:
        x_ref = np.asarray(x_ref, dtype=float)
        if self.system.n_exc == 0 and not prob.use_modes:
            # the node function (buffered; System.f is a DM call)
            g = prob.fns.mapped("f", 1)(0.0, x_ref, prob.p, np.zeros(0), np.zeros(0))[0].ravel()
        else:
            g = self.system.f(0.0, x_ref, prob.p)
        gn = float(np.linalg.norm(g))
        if not (np.isfinite(gn) and gn > 0):
            raise InputError("x0: the vector field vanishes there (an equilibrium); an autonomous orbit's guess must "
                             "be a point of the orbit")
        prob.x_ref = np.asarray(x_ref, dtype=float).copy()
        prob.f_ref = g / gn

    def problem_at(self, prob: Problem, lam) -> Problem:
        p = self.p_at(lam)
        q = prob.p
        if p is q or (p.shape == q.shape and bool((p == q).all())):
            return prob
        if not self.autonomous and self.index is not None:
            # T(p) with its rate in one call (the linearisation asks for the rate next): the
            # problem's memo of T gets it
            self.dT(p)
            memo = prob._T_memo
            if len(memo) > 64:
                memo.clear()
            memo[self._dT_last[0]] = self._dT_last[2]
            if prob.use_modes:
                prob.dz.half_widths(p, self.index)       # b and its rate in one call (at() and _lam_events)
        return prob.at(p)

    # --- unknowns -----------------------------------------------------------------
    def initial(self, x0, *, period_guess=None, lam=None):
        from casgear.solve.simulation import solver_for
        from casgear.solve.settings import RK4

        p = self.p_at(lam)
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.size != self.nx or not np.isfinite(x0).all():
            raise InputError(f"x0: must be {self.nx} finite values ({', '.join(self.system.states)})")
        integ = self.integrator
        kind = getattr(integ, "kind", None) or getattr(getattr(integ, "settings", None), "kind", None)
        pm = solver_for(self.system, integ if kind == "rk4" else RK4(steps_per_period=256))
        if self.autonomous:
            if period_guess is None or not (math.isfinite(period_guess) and period_guess > 0):
                raise InputError(f"period_guess = {period_guess!r} (tau): an autonomous orbit needs a period > 0")
            Tb = self.system.base_period(p)
            nb = int(math.ceil(period_guess / Tb)) + 1
            tau_d, X_d = pm.dense(x0, p, nb, cycle0=0)
            x_ref = x0
        else:
            x_seed = _rk4_refine(pm, x0, p, self.periods, self.cycle0) if self.settings.refine_guess else x0
            tau_d, X_d = pm.dense(x_seed, p, self.periods, cycle0=self.cycle0)
            x_ref = x_seed
        if not np.isfinite(X_d).all():
            raise ConvergenceError("the seeding simulation diverged")
        xf = _hermite(self.system, p, tau_d, X_d)
        tau0, Tw = self._window(p, period_guess)
        sig = signature_from_trajectory(self.system, p, xf, tau0=tau0, duration=Tw, fixed=self._fixed(),
                                        events=self.settings.events, compiled=self.settings.compiled)
        prob = self.new_problem(sig, p, Ttot=Tw)
        if self.autonomous:
            self._set_phase(prob, x_ref)
        return prob, prob.initial_values(xf)

    def from_guess(self, guess: PeriodicOrbit, p, *, period_guess=None, signature: Signature | None = None,
                   mesh_like: bool = False):
        """``(ctx, w)`` from a collocated orbit at (maybe) other parameters or
        settings: its polynomials mapped onto the new window, its signature
        (or ``signature``) with the solved times."""
        gx = guess.extra
        gprob, gX, gtb = gx["_problem"], gx["_X"], gx["_tb"]
        xf_old = gprob.trajectory(gX, gtb)
        Tw_old = float(gtb[-1] - gtb[0])
        if self.autonomous:
            Tw = Tw_old if period_guess is None else float(period_guess)
            tau0 = 0.0
        else:
            tau0, Tw = self._window(p)
        scale = Tw / Tw_old
        old0 = gtb[0]

        def xf(t):
            return xf_old(old0 + (np.atleast_1d(t) - tau0) / scale)

        sig = signature if signature is not None else signature_from_trajectory(
            self.system, p, xf, tau0=tau0, duration=Tw, fixed=self._fixed(), events=self.settings.events,
            compiled=self.settings.compiled)
        if signature is not None:
            sig = Signature(sig.boundaries, sig.modes, tau0 + (np.asarray(sig.times) - old0) * scale, sig.names)
        prob = self.new_problem(sig, p, Ttot=Tw)
        if self.autonomous:
            if gprob.x_ref is not None:
                prob.x_ref, prob.f_ref = gprob.x_ref, gprob.f_ref
            else:
                self._set_phase(prob, guess.x0)
        return prob, prob.initial_values(xf)

    def start(self, orbit):
        ex = orbit.extra
        prob, X, tb = ex["_problem"], ex["_X"], ex["_tb"]
        prob = copy.copy(prob)
        prob.settings = self.settings
        prob._exc_cache = None
        parts = [X.ravel(), tb[prob.ev_b]]
        if prob.autonomous:
            parts.append([float(tb[-1] - tb[0])])
        return prob, np.concatenate(parts)

    def transfer(self, orbit):
        return self.from_guess(orbit, orbit.p, period_guess=orbit.period if self.autonomous else None,
                               signature=orbit.extra["signature_object"])

    def x0(self, ctx, w):
        return np.asarray(w[:self.nx], dtype=float)

    # --- evaluation -------------------------------------------------------------
    def linearize(self, ctx, w, lam):
        self.check_lam(lam)
        prob = self.problem_at(ctx, lam)
        w = np.asarray(w, dtype=float)
        if not np.isfinite(w).all():
            raise ConvergenceError("collocation: non-finite unknowns")
        if not prob.rigid and np.min(prob.durations(w)) <= 0:
            raise ConvergenceError("collocation: a segment collapsed (an event passed its neighbour boundary)")
        if prob.linearisation_functions() is not None:
            # fused: the parameter column comes with the interval condensation
            lam_rate = None if self.index is None else (self._e, self.dT(prob.p))
            ev = prob.evaluate(w, lam=lam_rate)
            if self.index is not None:
                ch = prob.chain(ev, None, self._lam_events(prob, ev), self.dT(prob.p))
            else:
                ch = prob.chain(ev)
            return _CollLin(prob, w, ev, ch)
        ev = prob.evaluate(w)
        if self.index is not None:
            fl, gl = self._lam_terms(prob, ev)
            ch = prob.chain(ev, fl, gl, self.dT(prob.p))
        else:
            ch = prob.chain(ev)
        return _CollLin(prob, w, ev, ch)

    def residual(self, ctx, w, lam):
        self.check_lam(lam)
        prob = self.problem_at(ctx, lam)
        w = np.asarray(w, dtype=float)
        if not np.isfinite(w).all() or np.min(prob.durations(w)) <= 0:
            raise ConvergenceError("collocation: inadmissible unknowns")
        ev = prob.evaluate(w, jac=False)
        return prob.residual_vector(ev), 1.0 + float(np.abs(ev["X"]).max())

    def _lam_terms(self, prob: Problem, ev):
        """Explicit ``d f / d lam`` at the nodes and ``d (g - level b) / d lam``
        at the events, at fixed times (the excitation phase ``tau / T(lam)``
        moves when ``T`` does)."""
        fns = lam_functions(self.system, prob.use_modes, bool(self.settings.compiled))
        nx, M, d = prob.nx, prob.M, prob.tab.degree
        tn = ev["tn"]
        tflat = tn.ravel()
        seg_n = np.repeat(prob.seg_of, d)
        S, dS = prob.excitation(tflat, seg_n)
        dTl = self.dT(prob.p)
        V = -dS * tflat[None, :] * (dTl / prob.T) if S.shape[0] else np.zeros((0, tflat.size))
        Xn = ev["X"][:, 1:, :].reshape(M * d, nx).T
        mn = prob.sig.modes[seg_n].T.astype(float) if prob.nsw else np.zeros((0, M * d))
        N = M * d
        fl = fns.mapped("fl", N)(tflat[None, :], Xn, prob.p, S, mn, self._e, V)[0]
        fl = np.asarray(fl).reshape(nx, N).T.reshape(M, d, nx)
        return fl, self._lam_events(prob, ev)

    def _lam_events(self, prob: Problem, ev) -> np.ndarray:
        """``d (g - level b) / d lam`` at the events, at fixed times (:meth:`_lam_terms`)."""
        gl = np.zeros(prob.E)
        if prob.E:
            fns = lam_functions(self.system, prob.use_modes, bool(self.settings.compiled))
            dTl = self.dT(prob.p)
            te = ev["te"]
            Xe, Se, dSe = ev["ev_at"]      # the events' states and excitation (Problem._events)
            Ve = -dSe * te[None, :] * (dTl / prob.T) if Se.shape[0] else np.zeros((0, te.size))
            g = fns.mapped("gl", prob.E)(te[None, :], Xe.T, prob.p, Se, self._e, Ve)[0]
            g = np.asarray(g).reshape(prob.dz.n, prob.E)
            e = np.arange(prob.E)
            gl = g[prob.ev_var, e] - prob.ev_level * prob.dz.half_width_rate(prob.p, self.index)[prob.ev_var]
        return gl

    def max_step(self, ctx, w, dw):
        prob = ctx
        if prob.rigid:
            return 1.0
        X, te, Ttot = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot)
        dX, dte, dT = prob.unpack(dw)
        dtb = np.zeros(prob.nb)
        dtb[prob.ev_b] = dte
        if prob.autonomous:
            dtb[~prob.kind] = prob.sigma[~prob.kind] * dT
        dur, ddur = np.diff(tb), np.diff(dtb)
        if np.min(dur) < 1e-12 * prob.Ttot:
            return 0.0
        shrink = ddur < 0
        amax = np.min(-dur[shrink] / ddur[shrink]) if shrink.any() else np.inf
        return 1.0 if amax > 1.0 else 0.5 * amax

    # --- consistency, re-segmentation, re-meshing ---------------------------------------
    def accept(self, ctx, w, lam, lin):
        """A deflection off its segment's branch -> the re-segmented problem;
        a mesh far from equidistributing the error indicator
        (:func:`~casgear.orbits.coll_problem.equidistributed_mesh`, ratio above
        :data:`~casgear.orbits.coll_problem.REMESH_RATIO`; ``adaptive_mesh``
        off: segments far from their share of the intervals, e.g. an excursion
        born at a grazing) -> the re-meshed one, with the same number of
        intervals."""
        prob = lin.prob
        viol = prob.mode_violation(w)
        X, te, Ttot = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot)
        if viol > MODE_TOL * (1 + np.max(np.abs(prob.b), initial=0.0)):
            sig = resegment((prob, X, tb))
            newp = self.new_problem(sig, prob.p, Ttot=Ttot, like=prob)
            return False, newp, newp.initial_values(prob.trajectory(X, tb))
        mesh = None
        adapted = False
        if self.settings.adaptive_mesh:
            # along a branch the predictor re-meshes (from the accepted point, as AUTO-07p
            # does: no extra correction); here only find_orbit's solve (lam None)
            if lam is None and prob.remeshed < MAX_REMESH:
                # a mesh this step's re-mesh made is taken closer to equidistribution
                mesh, ratio = equidistributed_mesh(prob, X, tb, self.intervals,
                                                   above=REMESH_SETTLE if prob.remeshed else REMESH_RATIO)
                adapted = mesh is not None
        else:
            want = np.maximum(1, np.round(self.intervals * np.diff(tb) / Ttot))
            if np.any(np.abs(want - prob.N) > np.maximum(1.0, 0.3 * want)):
                mesh = uniform_mesh(self.intervals, np.diff(tb), Ttot)
        if mesh is not None:
            sig = Signature(prob.sig.boundaries, prob.sig.modes, tb.copy(), prob.sig.names)
            newp = self.new_problem(sig, prob.p, Ttot=Ttot, mesh=mesh, like=prob)
            newp.remeshed = prob.remeshed + 1 if adapted else 0
            return False, newp, newp.initial_values(prob.trajectory(X, tb))
        return True, ctx, w

    def repair(self, ctx, w, lam, lin):
        prob = self.problem_at(ctx, lam)
        X, te, Ttot = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot)
        try:
            sig = resegment((prob, X, tb))
        except Exception:  # noqa: BLE001 - no better signature: the caller reports the failure
            return None
        if sig.same_pattern(prob.sig):
            return None
        newp = self.new_problem(sig, prob.p, Ttot=Ttot, like=prob)
        return newp, newp.initial_values(prob.trajectory(X, tb))

    def key(self, ctx):
        return ctx.signature_key()

    def contact_changes(self, key_a, key_b):
        # an excursion beyond a level enters and leaves through it: two events of one (var, level)
        if key_a is None or key_b is None or key_a == key_b:
            return 0
        return max(abs(key_a.get(k, 0) - key_b.get(k, 0)) for k in set(key_a) | set(key_b)) // 2

    def transported(self, ctx_from, dw, ctx_to):
        """``dw`` on ``ctx_to``'s mesh: the node values are rates at a fixed
        fraction of their segment (the nodes move with the boundaries), smooth
        in that fraction within a segment, so the interval polynomials of
        ``dw`` are evaluated at the new nodes' fractions; the event times' and
        the period's rates carry over.  Only within one signature, and only
        for a system without switching surfaces (None: first order): where
        contacts change, the branch is only piecewise smooth and the tangents'
        difference is no Taylor term (with it, the full report's gearbox
        cascade went wrong past the period-4 doubling at Omega 0.648081:
        docs/continuation.md)."""
        if DeadZones.of(self.system) is not None:
            return None
        if ctx_from is ctx_to:
            return dw
        if ctx_from.autonomous != ctx_to.autonomous or ctx_from.E != ctx_to.E or \
                ctx_from.tab.degree != ctx_to.tab.degree or not ctx_from.sig.same_pattern(ctx_to.sig):
            return None
        if ctx_from.M == ctx_to.M and np.array_equal(ctx_from.frac, ctx_to.frac) and \
                np.array_equal(ctx_from.wfrac, ctx_to.wfrac):
            return dw
        dX, dte, dT = ctx_from.unpack(dw)
        u = np.arange(ctx_from.nb, dtype=float)          # a boundary at every integer: u = segment + fraction
        f = ctx_from.trajectory(dX, u)
        t0, h = ctx_to.interval_times(u)
        pts = np.concatenate([t0[:, None], ctx_to.node_times(t0, h)], axis=1)
        X = f(pts.ravel()).reshape(ctx_to.M, ctx_to.tab.degree + 1, ctx_to.nx)
        return ctx_to.pack(X, dte, dT)

    # --- continuation: predictor ----------------------------------------------------
    def predict(self, ctx, w, lam, tw, tl, sigma, *, force=False):
        wn = w + sigma * tw
        ln = lam + sigma * tl
        prob = self.problem_at(ctx, ln)
        if prob.remeshed:
            # a new step: its solution may re-mesh again
            prob = copy.copy(prob)
            prob.remeshed = 0
        if self.autonomous:
            prob = copy.copy(prob)
            try:
                self._set_phase(prob, wn[:self.nx])
            except InputError:
                pass
        dmin = float(np.min(prob.durations(wn)))         # (once: both tests below)
        if not force and self.settings.adaptive_mesh and dmin > 1e-9 * prob.Ttot:
            X, te, Ttot = ctx.unpack(w)
            # REMESH_RATIO (not REMESH_SETTLE: a re-mesh at every step of a changing orbit, each
            # costing a new problem and a first residual of the interpolation's size)
            mesh, ratio = equidistributed_mesh(ctx, X, ctx.boundary_times(te, Ttot), self.intervals,
                                               above=REMESH_RATIO)
            if mesh is not None:
                # the accepted orbit's mesh is far from equidistributing its error: the
                # predicted orbit on the equidistributed mesh, the predicted boundary times
                xf = self._predicted_trajectory(ctx, w, lam, tw, tl, sigma)
                _, te_n, T_n = prob.unpack(wn)
                p = self.p_at(ln)
                tau0, Tw = self._window(p, T_n)
                sig = Signature(prob.sig.boundaries, prob.sig.modes, prob.boundary_times(te_n, T_n), prob.sig.names)
                newp = self.new_problem(sig, p, Ttot=Tw, mesh=mesh, like=prob)
                return newp, newp.initial_values(xf), ln
        if force or dmin <= 1e-9 * prob.Ttot:
            xf = self._predicted_trajectory(ctx, w, lam, tw, tl, sigma)
            p = self.p_at(ln)
            Tn = float(prob.unpack(wn)[2])
            tau0, Tw = self._window(p, Tn)
            sig = signature_from_trajectory(self.system, p, xf, tau0=tau0, duration=Tw, fixed=self._fixed(),
                                            events=self.settings.events, compiled=self.settings.compiled)
            newp = self.new_problem(sig, p, Ttot=Tw, like=prob)
            return newp, newp.initial_values(xf), ln
        return prob, wn, ln

    def _predicted_trajectory(self, prob: Problem, w, lam, tw, tl, sigma):
        """``x(tau)`` of the predicted orbit at ``lam + sigma tl`` in the new
        window, built in the window's fraction ``theta`` so that a changing
        period does not distort it: at every node ``y(theta) + sigma *
        dy/dsigma|theta``."""
        prob = self.problem_at(prob, lam)
        d = prob.tab.degree
        tab = prob.tab
        X, te, Ttot = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot)
        dX, dte, dTa = prob.unpack(tw)
        if self.autonomous:
            dTtot, dtau0 = float(tw[-1]), 0.0
        else:
            dT = self.dT(prob.p) * tl
            dTtot, dtau0 = prob.periods * dT, prob.cycle0 * dT
        dtb = np.zeros(prob.nb)
        fixed = ~prob.kind
        dtb[fixed] = dtau0 + prob.sigma[fixed] * dTtot
        dtb[prob.ev_b] = dte
        t0, h = prob.interval_times(tb)
        seg = prob.seg_of
        s_nodes = np.concatenate([[0.0], tab.c])                       # (d+1,)
        frac_nodes = prob.frac[:, None] + s_nodes[None, :] * prob.wfrac[:, None]
        da, db = dtb[seg][:, None], dtb[seg + 1][:, None]
        dt_nodes = da * (1 - frac_nodes) + db * frac_nodes             # (M, d+1)
        t_nodes = t0[:, None] + s_nodes[None, :] * h[:, None]
        theta = (t_nodes - prob.tau0) / Ttot
        dtheta_t = dt_nodes - dtau0 - theta * dTtot                    # (M, d+1) times Ttot
        q = np.arange(d + 1)
        dcoef = tab.coef[1:] * q[1:, None]                             # (d, d+1)
        V = np.vander(s_nodes, d, increasing=True)                     # (d+1, d)
        Dm = V @ dcoef                                                 # l_k'(s_j)
        Xp = np.einsum("jk,ikx->ijx", Dm, X) / h[:, None, None]
        Xpred = X + sigma * (dX - Xp * dtheta_t[:, :, None])
        traj = prob.trajectory(Xpred, tb)
        p_new = self.p_at(lam + sigma * tl)
        if self.autonomous:
            Ttot_new, tau0_new = Ttot + sigma * dTtot, 0.0
        else:
            T_new = base_period(self.system, p_new)
            Ttot_new, tau0_new = prob.periods * T_new, prob.cycle0 * T_new

        def xf(tau):
            tau = np.atleast_1d(np.asarray(tau, dtype=float))
            return traj(prob.tau0 + (tau - tau0_new) / Ttot_new * Ttot)

        return xf

    # --- continuation: grazings --------------------------------------------------
    def _excursions(self, prob: Problem) -> list[dict]:
        """Phases of a dead zone entered and left through the same level
        (cyclically over the window, across fixed boundaries and other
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
                g = groups.setdefault((j1, j2, l1), {"vars": [], "level": l1, "b0": j1, "b1": j2, "wrap": j2 <= j1,
                                                     "inside": int(prob.sig.modes[j1 % nseg, v]),
                                                     "outside": int(prob.sig.modes[(j1 - 1) % nseg, v])})
                g["vars"].append(v)
        return list(groups.values())

    @staticmethod
    def _exc_times(prob: Problem, w, exc) -> tuple[float, float]:
        X, te, Ttot = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot)
        t0, t1 = tb[exc["b0"]], tb[exc["b1"]]
        if exc["wrap"]:
            t1 = t1 + Ttot
        return float(t0), float(t1)

    def grazing_tests(self, a, b):
        """Where the events per (dead zone, level) differ between ``a`` and
        ``b`` a contact excursion appeared or vanished in between: a one-sided
        test on its depth from the side where it exists."""
        if a.key == b.key:
            return []
        ka, kb = a.key, b.key
        diff_vars = {k for k in set(ka) | set(kb) if ka.get(k, 0) != kb.get(k, 0)}
        done, out = set(), []
        for side, other in ((b, a), (a, b)):
            ks, ko = side.key, other.key
            more = {k for k in diff_vars if ks.get(k, 0) > ko.get(k, 0)}
            if not more:
                continue
            prob = side.ctx
            exc = [e for e in self._excursions(prob) if any((v, e["level"]) in more for v in e["vars"])]
            if not exc:
                continue
            e = min(exc, key=lambda e_: np.diff(self._exc_times(prob, side.w, e_))[0])
            key = (tuple(e["vars"]), e["level"])
            if key in done:
                continue
            done.add(key)
            out.append(self._excursion_test(side, e))
        return out

    def _excursion_test(self, side, exc) -> GrazingTest:
        var0, lev = exc["vars"][0], exc["level"]
        inside, outside = exc["inside"], exc["outside"]
        above = (lev > 0 and inside == 1) or (lev < 0 and inside == 0)
        # the excursion found per point, keyed by id and holding the point itself: a freed trial
        # point's id may be reused by the next one (another mesh, other boundary indices)
        ref = {"t0": self._exc_times(side.ctx, side.w, exc)[0], "exc": {id(side): (side, exc)}}

        def find(pt):
            """The excursion in ``pt``'s signature (events may have moved past
            fixed boundaries or the window's end): same variables and level,
            start nearest to the last one's."""
            hit = ref["exc"].get(id(pt))
            if hit is not None and hit[0] is pt:
                return hit[1]
            prob = pt.ctx
            Tw = prob.Ttot if not prob.autonomous else float(prob.unpack(pt.w)[2])
            cands = [e for e in self._excursions(prob) if e["level"] == lev and set(e["vars"]) == set(exc["vars"])
                     and e["inside"] == inside]
            if not cands:
                return None

            def gap(e):
                d_ = abs(self._exc_times(prob, pt.w, e)[0] - ref["t0"]) % Tw
                return min(d_, Tw - d_)

            e = min(cands, key=gap)
            ref["exc"][id(pt)] = (pt, e)
            return e

        def depth(pt):
            e = find(pt)
            if e is None:
                return None
            prob = pt.ctx
            X, te, Ttot = prob.unpack(pt.w)
            tb = prob.boundary_times(te, Ttot)
            t0, t1 = self._exc_times(prob, pt.w, e)
            t = np.linspace(t0, t1, 65)
            tt = prob.tau0 + np.mod(t - prob.tau0, Ttot)
            tt[-1] = t1 if t1 <= tb[-1] else t1 - Ttot
            seg = np.clip(np.searchsorted(tb, tt, side="right") - 1, 0, prob.nb - 2)
            xs = prob.trajectory(X, tb)(tt)
            D = prob.deflections(tt, xs, seg)[var0]
            g = (1.0 if above else -1.0) * (D - lev * prob.b[var0])
            i = int(np.argmax(g))
            if 0 < i < t.size - 1:
                gm = -_vertex(-g[i - 1], -g[i], -g[i + 1])
            else:
                gm = float(g[i])
            return gm if gm > 0 else None

        def duration(pt):
            e = find(pt)
            t0, t1 = self._exc_times(pt.ctx, pt.w, e)
            return t1 - t0

        def duration_rate(pt):
            e = find(pt)
            prob = pt.ctx
            dX, dte, dTa = prob.unpack(pt.tw)
            dtb = np.zeros(prob.nb)
            fixed = ~prob.kind
            if prob.autonomous:
                dTw, dtau0 = float(pt.tw[-1]), 0.0
            else:
                dT = self.dT(prob.p) * pt.tl
                dTw, dtau0 = prob.periods * dT, prob.cycle0 * dT
            dtb[fixed] = dtau0 + prob.sigma[fixed] * dTw
            dtb[prob.ev_b] = dte
            return float(dtb[e["b1"]] - dtb[e["b0"]] + (dTw if e["wrap"] else 0.0))

        def accepted(pt):
            e = find(pt)
            if e is not None:
                ref["t0"] = self._exc_times(pt.ctx, pt.w, e)[0]

        names = DeadZones.of(self.system).names
        return GrazingTest(psi=depth, two_sided=False, mesh=names[var0], meshes=tuple(names[v] for v in sorted(exc["vars"])),
                           flank="drive" if lev > 0 else "back",
                           event=_EXCURSION_EVENT.get((lev, outside, inside), f"{outside}->{inside}"), side=side,
                           duration=duration, duration_rate=duration_rate, key=(tuple(exc["vars"]), lev),
                           test="depth of the excursion beyond the level (one-sided secant, collocation)",
                           extra={"accepted": accepted})

    # --- results ------------------------------------------------------------------
    def orbit(self, ctx, w, lam, lin, *, mu=None, iterations=0, status=None, history=(), full=False):
        from casgear.orbits.shooting import LazyMapping

        prob = lin.prob
        X, te, Ttot = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot)
        st = status or Status()
        nx = prob.nx
        facs, mono, mu_, liou = None, np.full((nx, nx), np.nan), np.full(nx, np.nan + 0j), float("nan")
        extra: dict[str, Any] = {"_problem": prob, "_X": X, "_tb": tb, "_ev": lin.ev,
                                 "signature": prob.sig.as_dict() | {"times": tb.tolist()},
                                 "intervals": prob.M, "degree": prob.tab.degree, "scheme": prob.tab.scheme,
                                 "resegmentations": 0, "boundary_times": tb}
        sig_solved = Signature(prob.sig.boundaries, prob.sig.modes, tb.copy(), prob.sig.names)
        extra["signature_object"] = sig_solved
        extra["events"] = sig_solved.events()
        if np.isfinite(w).all():
            try:
                facs = lin.factors()
                mono = _prod(facs)
                mu_ = floquet.multipliers(facs) if mu is None else mu
                extra["factors"] = np.array(facs)
                ev = lin.ev
                trJ = ev["trJ"] if "trJ" in ev else np.trace(ev["fx"], axis1=2, axis2=3)   # (M, d)
                integral = float((ev["h"][:, None] * prob.tab.weights[None, :] * trJ).sum())
                sld = [np.linalg.slogdet(f) for f in facs]       # once per factor
                logdet = sum(v[1] for v in sld)
                sgn = np.prod([v[0] for v in sld])
                liou = float(abs(sgn * math.exp(logdet - integral) - 1.0)) if sgn != 0 else float("inf")
                extra["liouville_integral"] = integral
            except (np.linalg.LinAlgError, ConvergenceError, ValueError, OverflowError) as exc:
                extra["monodromy_error"] = str(exc)
        if prob.autonomous and prob.x_ref is not None:
            extra["phase_condition"] = {"kind": "orthogonal hyperplane through a reference point: "
                                                "f(x_ref) . (x - x_ref) = 0",
                                        "x_ref": prob.x_ref.tolist(), "normal": prob.f_ref.tolist()}
            if np.isfinite(mu_).all():
                extra["trivial_multiplier_defect"] = float(np.min(np.abs(np.asarray(mu_) - 1.0)))
        k = prob.periods
        points = _section_points(prob, X, tb, Ttot)
        good = st.ok and np.isfinite(w).all()
        return PeriodicOrbit(
            system=self.system, p=prob.p.copy(), x0=X[0, 0].copy(), periods=k, cycle0=prob.cycle0,
            period=float(Ttot), autonomous=prob.autonomous, method="collocation", settings=self.settings,
            integrator=getattr(self.integrator, "settings", self.integrator), status=st,
            residual=float(lin.res), iterations=int(iterations), monodromy=mono, multipliers=sort_multipliers(mu_),
            points=points, extrema=LazyMapping(lambda: _extrema(prob, X, tb)) if good else {},
            contact=LazyMapping(lambda: _contact(prob, tb)) if good else {}, liouville_defect=liou,
            iterations_history=tuple(history), extra=extra, _dense=_dense_fn(prob, X, tb) if good else None)

    def profile(self, ctx, w, lam, lin):
        prob = lin.prob
        X, te, Ttot = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot)
        sysm = self.system
        tab = prob.tab
        t0, h = prob.interval_times(tb)
        ns_ = 2 * tab.degree + 2
        s, Bv = sample_basis(tab, ns_)
        tt = (t0[:, None] + s[None, :] * h[:, None]).ravel()
        Xs = sample_polynomials(Bv, X)
        out: dict[str, Any] = {}
        if prob.dz is not None:
            seg = np.repeat(prob.seg_of, ns_)
            D = prob.deflections(tt, Xs, seg)
            ext = {}
            for i, nm in enumerate(prob.dz.names):
                d_ = D[i]
                ext[nm] = (parabola_extremum(tt, d_, int(np.argmin(d_)), 1.0),
                           parabola_extremum(tt, d_, int(np.argmax(d_)), -1.0))
            out["extrema"] = ext
        else:
            out["extrema"] = {nm: (float(Xs[:, i].min()), float(Xs[:, i].max())) for i, nm in enumerate(sysm.states)}
        pts = _section_points(prob, X, tb, Ttot)
        out["poincare"] = poincare_outputs(sysm, prob.p, pts, prob.cycle0, prob.T if not prob.autonomous else Ttot)
        return out

    # --- more problems ------------------------------------------------------------
    def doubled(self, ctx, w, lam):
        """The parent's boundaries, modes and mesh twice over, the orbit run twice."""
        if self.autonomous:
            raise InputError("period-doubling switching of autonomous orbits is not implemented")
        m2 = self.like(p=self.p_at(lam), periods=2 * self.periods)
        prob = self.problem_at(ctx, lam)
        X, te, Ttot = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot)
        new_b, times = [], []
        for rep in (0, 1):
            for jb, b in enumerate(prob.sig.boundaries):
                if rep == 1 and jb == 0:
                    continue
                new_b.append(Boundary("fixed", 0.5 * rep + 0.5 * float(b.sigma)) if b.kind == "fixed" else b)
                times.append(tb[jb] + rep * Ttot)
        sig = Signature(tuple(new_b), np.vstack([prob.sig.modes, prob.sig.modes]), np.array(times), prob.sig.names)
        prob2 = m2.new_problem(sig, prob.p, mesh=list(prob.mesh) * 2)
        xf = prob.trajectory(X, tb)
        t0 = prob.tau0
        w2 = prob2.initial_values(lambda t: xf(t0 + np.mod(np.atleast_1d(t) - t0, Ttot)))
        return m2, prob2, w2

    def grown(self, accuracy, target):
        """Intervals for the accuracy target: ``x0`` is a mesh point, where the
        error falls as ``M^-q`` (``q = 2d`` Gauss-Legendre, ``2d - 1`` Radau),
        so ``M (accuracy / target)^(1/q)``, times 1.25 (a margin against the
        pre-asymptotic range), at least 1.25x and at most 8x per round, capped
        at :data:`ACCURACY_MAX_INTERVALS` per base period."""
        st = self.settings
        n = st.intervals_per_period
        if n >= ACCURACY_MAX_INTERVALS or not (math.isfinite(accuracy) and accuracy > target):
            return None
        q = 2 * st.degree if st.scheme == "legendre" else 2 * st.degree - 1
        f = min(max(1.25 * (accuracy / target) ** (1.0 / q), 1.25), 8.0)
        n2 = min(ACCURACY_MAX_INTERVALS, max(int(math.ceil(n * f)), n + 1))
        return self.like(settings=dataclasses.replace(st, intervals_per_period=n2))

    def refined(self):
        st = dataclasses.replace(self.settings, intervals_per_period=2 * self.settings.intervals_per_period,
                                 estimate_accuracy=False)
        return self.like(settings=st)

    accuracy_method = "orbit on a mesh refined twice (max-norm difference of x0)"

    # --- checkpoints ----------------------------------------------------------------
    def ctx_state(self, prob: Problem):
        st = {"signature": prob.sig.as_dict(), "mesh": [m.tolist() for m in prob.mesh]}
        if prob.autonomous:
            st["phase"] = {"x_ref": prob.x_ref.tolist(), "normal": prob.f_ref.tolist()}
        return st

    def ctx_from_state(self, state, lam):
        sd = state["signature"]
        bds = tuple(Boundary(b["kind"], float("nan") if b["sigma"] is None else float(b["sigma"]), int(b["var"]),
                             int(b["level"]), tuple(tuple(int(v) for v in a) for a in b["also"]))
                    for b in sd["boundaries"])
        sig = Signature(bds, np.asarray(sd["modes"], dtype=int).reshape(len(bds) - 1, -1),
                        np.asarray(sd["times"], dtype=float), tuple(sd["names"]))
        p = self.p_at(lam)
        Tw = float(sig.times[-1] - sig.times[0]) if self.autonomous else None
        prob = self.new_problem(sig, p, Ttot=Tw, mesh=[np.asarray(m, dtype=float) for m in state["mesh"]])
        if self.autonomous and "phase" in state:
            prob.x_ref = np.asarray(state["phase"]["x_ref"], dtype=float)
            prob.f_ref = np.asarray(state["phase"]["normal"], dtype=float)
        return prob


#: (level, region outside, region inside the excursion) -> event.
_EXCURSION_EVENT = {(1, 1, 0): "contact-loss", (1, 0, 1): "impact", (-1, 0, -1): "back-contact",
                    (-1, -1, 0): "back-release"}


def _vertex(a: float, b: float, c: float) -> float:
    """Minimum of the parabola through three equally spaced values."""
    den = a - 2 * b + c
    if den <= 0:
        return float(min(a, b, c))
    return float(b - 0.125 * (c - a) ** 2 / den)


# ---------------------------------------------------------------------------
# Floquet multipliers of a product
# ---------------------------------------------------------------------------
def product_eigenvalues(factors: Sequence[np.ndarray], max_blocks: int = 8) -> np.ndarray:
    """Eigenvalues of ``F_K ... F_2 F_1`` without forming the product.

    The factors are grouped into at most ``max_blocks`` consecutive blocks
    ``G_1..G_K`` (each multiplied out); the eigenvalues ``lambda`` of the
    block-cyclic matrix ``[[0, .., G_K], [G_1, 0, ..], .., [.., G_{K-1}, 0]]``
    satisfy ``lambda^K = mu``, the eigenvalues of the product.  (The orbit
    methods use :func:`casgear.orbits.floquet.multipliers`, the same lift with
    scaling and grouping; this is the plain version, kept public.)

    Returns
    -------
    ndarray of complex, sorted (:func:`casgear.orbits.orbit.sort_multipliers`)
    """
    F = [np.asarray(f, dtype=float) for f in factors]
    n = F[0].shape[0]
    if len(F) == 1:
        return sort_multipliers(np.linalg.eigvals(F[0]))
    K = min(len(F), max_blocks)
    edges = np.linspace(0, len(F), K + 1).round().astype(int)
    G = []
    for a, b in zip(edges[:-1], edges[1:]):
        g = np.eye(n)
        for f in F[a:b]:
            g = f @ g
        G.append(g)
    K = len(G)
    if K == 1:
        return sort_multipliers(np.linalg.eigvals(G[0]))
    Cm = np.zeros((K * n, K * n))
    for j in range(K):
        r = (j + 1) % K
        Cm[r * n:(r + 1) * n, j * n:(j + 1) * n] = G[j]
    lam = np.linalg.eigvals(Cm)
    ang = np.angle(lam)
    pick = lam[(ang > -np.pi / K) & (ang <= np.pi / K)]
    if pick.size != n:  # roots on the window's edge (real negative mu): cluster all K n powers instead
        mu_all = lam ** K
        direct = np.linalg.eigvals(_prod(G))
        return sort_multipliers(np.array([mu_all[np.argmin(np.abs(mu_all - m))] for m in direct]))
    return sort_multipliers(pick ** K)


def _prod(G):
    g = np.eye(G[0].shape[0])
    for f in G:
        g = f @ g
    return g


# ---------------------------------------------------------------------------
# guesses
# ---------------------------------------------------------------------------
def _hermite(system, p, tau, X):
    """C^1 cubic Hermite spline through simulated states, slopes from the rhs."""
    from scipy.interpolate import CubicHermiteSpline

    ok = np.concatenate([[True], np.diff(tau) > 0])
    tau, X = tau[ok], X[ok]
    S = system.excitation_at(tau, p)
    n = tau.size
    F = np.asarray(system.rhs.map(n)(tau[None, :], X.T, p, S)).reshape(system.nx, n).T
    spl = CubicHermiteSpline(tau, X, F, axis=0)
    return lambda t: spl(np.atleast_1d(np.asarray(t, dtype=float)))


def _rk4_refine(pm, x0, p, periods, cycle0, iters: int = 8):
    """A few Newton steps on the RK4 map ``P^k(x) - x`` (the exact tangent
    of the map): the simulated guess then closes on itself to the RK4
    error, so the signature detected on it is that of a periodic orbit."""
    x = np.asarray(x0, dtype=float).copy()
    nx = x.size

    def res(xx):
        return pm.advance(xx, p, periods, cycle0=cycle0)[-1] - xx

    r = res(x)
    if not np.isfinite(r).all():
        return x0
    for _ in range(iters):
        nr = np.abs(r).max()
        if nr <= 1e-12 * (1 + np.abs(x).max()):
            break
        _, M = pm.monodromy(x, p, n_periods=periods, cycle0=cycle0)
        try:
            dx = np.linalg.solve(M - np.eye(nx), -r)
        except np.linalg.LinAlgError:
            break
        a = 1.0
        while a > 1 / 64:
            xn = x + a * dx
            rn = res(xn)
            if np.isfinite(rn).all() and np.abs(rn).max() < nr:
                break
            a /= 2
        else:
            break
        x, r = xn, rn
    return x


# ---------------------------------------------------------------------------
# public helpers
# ---------------------------------------------------------------------------
def resegment(orbit_or_problem, *, fixed=None) -> Signature:
    """The contact signature of a collocated orbit, detected anew on its polynomials.

    Use after continuation has moved an orbit across a grazing (an extremum
    of a deflection crossing ``+-b``): the old signature no longer fits,
    this one does, and :func:`solve_collocation` (``guess=``) re-solves with it.

    Parameters
    ----------
    orbit_or_problem : PeriodicOrbit (collocated) or ``(problem, X, tb)``
    """
    if isinstance(orbit_or_problem, PeriodicOrbit):
        ex = orbit_or_problem.extra
        prob, X, tb = ex["_problem"], ex["_X"], ex["_tb"]
    else:
        prob, X, tb = orbit_or_problem
    xf = prob.trajectory(X, tb)
    fixed = prob.sigma[~prob.kind] if fixed is None else fixed
    t0, h = prob.interval_times(tb)
    k = 4 * prob.tab.degree
    samples = np.unique(np.concatenate([(t0[:, None] + h[:, None] * np.linspace(0, 1, k + 1)[None, :]).ravel(),
                                        tb]))
    return signature_from_trajectory(prob.system, prob.p, xf, tau0=prob.tau0, duration=float(tb[-1] - tb[0]),
                                     fixed=fixed, samples=samples, events=prob.settings.events,
                                     compiled=prob.settings.compiled)


def _section_points(prob: Problem, X, tb, Ttot) -> np.ndarray:
    """The orbit's states at the window's base-period boundaries (the first is
    the start state ``X[0, 0]`` itself)."""
    k = prob.periods
    if k == 1:
        return X[0, 0][None, :].copy()
    points = prob.trajectory(X, tb)(prob.tau0 + np.arange(k) * Ttot / k)
    points[0] = X[0, 0]
    return points


def saltation_defects(orbit: PeriodicOrbit) -> dict[str, float]:
    """Checks that the dead-zone switchings need no saltation matrix.

    Returns
    -------
    dict
        ``jump``: the largest ``|f+ - f-|`` over the events (the two
        branches of the vector field at the event state; 0 up to the
        switching condition's residual), ``saltation``: the largest
        ``|S - I|`` with ``S = I + (f+ - f-) n^T / (n^T f-)``, ``n = grad d``,
        ``frozen``: ``|M - M_frozen| / |M|``, the monodromy with the event
        times' sensitivities dropped against the full condensation (their
        contributions cancel because the field is continuous).
    """
    ex = orbit.extra
    prob, ev = ex["_problem"], ex["_ev"]
    if prob.E == 0:
        return {"jump": 0.0, "saltation": 0.0, "frozen": 0.0}
    te = ev["te"]
    Xe = ev["X"][prob.first[prob.ev_b], 0, :]
    seg_after = prob.ev_b
    S, _ = prob.excitation_points(te, seg_after)
    jump, salt = 0.0, 0.0
    for e in range(prob.E):
        mb, ma = prob.sig.modes[seg_after[e] - 1], prob.sig.modes[seg_after[e]]
        fm = prob.dz.rhs_mode_at(te[e], Xe[e], prob.p, S[:, e], mb)
        fp = prob.dz.rhs_mode_at(te[e], Xe[e], prob.p, S[:, e], ma)
        n = ev["gx"][e]
        den = n @ fm + ev["gt"][e]
        Sm = np.eye(prob.nx) + np.outer(fp - fm, n) / den
        jump = max(jump, float(np.abs(fp - fm).max()))
        salt = max(salt, float(np.abs(Sm - np.eye(prob.nx)).max()))
    M = _prod(prob.factors(ev))
    Mf = _prod(prob.factors(ev, frozen_events=True))
    return {"jump": jump, "saltation": salt, "frozen": float(np.abs(M - Mf).max() / np.abs(M).max())}


def solve_collocation(system, p=None, *, periods: int = 1, x0=None, cycle0: int = 0,
                      settings: Collocation | None = None, integrator=None, autonomous: bool = False,
                      period_guess: float | None = None, guess: PeriodicOrbit | None = None,
                      signature: Signature | None = None) -> PeriodicOrbit:
    """A periodic orbit by event-aware orthogonal collocation (module docstring).

    Parameters
    ----------
    system : System
    p : parameters (None, mapping or vector; :meth:`System.p_vector`)
    periods : int
        ``k``: the orbit repeats after ``k`` base periods (forced).
    x0 : array (nx,), optional
        A state near the orbit at ``tau0 = cycle0 T`` (forced; default the
        static state run for 200 k base periods onto an attractor) or on it
        (autonomous: the phase condition passes through ``x0``).
    cycle0 : int
        Base cycle of the start (the excitation phase).
    settings : Collocation
        Degree, scheme, mesh, tolerances, ``events`` (multi-segment with
        event times, the default; False: a uniform mesh, for comparison).
    integrator : RK4 settings or a built map, optional
        The simulation that seeds the guess (default ``RK4(steps_per_period=256)``);
        a few Newton steps on its k-period map close it first.
    autonomous : bool
        The period is an unknown (with a phase condition).
    period_guess : float, optional
        Autonomous: the period's guess (required unless ``guess``).
    guess : PeriodicOrbit, optional
        A collocated orbit (e.g. the previous point of a continuation) to
        start from instead of a simulation: its polynomials and signature,
        re-segmented if they do not fit.
    signature : Signature, optional
        Force this signature (with its event-time guesses).

    Returns
    -------
    PeriodicOrbit
        ``method="collocation"``; ``status`` ``ok``, ``not-converged`` (the
        last iterate, with a message saying why, e.g. an inconsistent
        signature after the allowed re-segmentations) or ``diverged``;
        ``monodromy`` by condensation, ``multipliers`` from the product of
        the transition matrices (:func:`casgear.orbits.floquet.multipliers`),
        ``accuracy`` the max-norm change of ``x0`` on a mesh refined twice (if
        ``settings.estimate_accuracy``), ``extrema`` of states and outputs
        from the polynomials, ``contact`` statistics per dead zone,
        ``extra``: ``signature``, ``events`` (times, variables, levels),
        ``intervals``, ``resegmentations``, ``factors`` (the transition
        matrices between fixed boundaries), ``liouville_integral``.

    Raises
    ------
    InputError
        Bad arguments, or an excitation without a CasADi form.
    """
    from casgear.orbits.find import solve

    t_start = time.perf_counter()
    settings = Collocation() if settings is None else settings
    if not isinstance(settings, Collocation):
        raise InputError(f"settings: got {type(settings).__name__}, must be a Collocation(...) object")
    p = system.p_vector(p)
    periods = check_int("periods", periods, 1, "base periods")
    cycle0 = check_int("cycle0", cycle0, 0, "base cycles")
    if autonomous and period_guess is None and guess is None:
        raise InputError("autonomous orbits need period_guess= (the period in tau)")
    if period_guess is not None and not (isinstance(period_guess, (int, float, np.floating))
                                         and math.isfinite(period_guess) and period_guess > 0):
        raise InputError(f"period_guess = {period_guess!r} (tau): must be > 0")
    m = CollocationMethod(system, p, periods=periods, cycle0=cycle0, settings=settings, autonomous=autonomous,
                          integrator=integrator)
    try:
        if guess is not None:
            ctx, w = m.from_guess(guess, p, period_guess=period_guess, signature=signature)
        else:
            if x0 is None:
                from casgear.solve.simulation import solver_for, static_state
                from casgear.solve.settings import RK4

                pm = solver_for(system, RK4(steps_per_period=256) if integrator is None else integrator)
                x0 = pm.advance(static_state(system, p), p, 200 * periods * max(1, system.period_cycles),
                                cycle0=cycle0)[-1]
            x0 = np.asarray(x0, dtype=float).ravel()
            if x0.size != system.nx or not np.isfinite(x0).all():
                raise InputError(f"x0: must be {system.nx} finite values ({', '.join(system.states)})")
            ctx, w = m.initial(x0, period_guess=period_guess)
            if signature is not None:
                ctx = m.new_problem(signature, p, Ttot=period_guess, like=ctx)
                w = ctx.initial_values(_hermite_of(m, ctx, x0, p))
    except ConvergenceError as exc:
        from casgear.orbits.orbit import failed_orbit

        return failed_orbit(system, p, periods=periods, cycle0=cycle0, method="collocation", settings=settings,
                            integrator=None, status=Status("diverged", str(exc)), x0=x0, autonomous=autonomous,
                            period=period_guess if autonomous else None, seconds=time.perf_counter() - t_start)
    return solve(m, ctx, w, estimate_accuracy=settings.estimate_accuracy, t_start=t_start)


def _hermite_of(m: CollocationMethod, prob: Problem, x0, p):
    """The seeding trajectory of :meth:`CollocationMethod.initial` again (a forced signature)."""
    from casgear.solve.simulation import solver_for
    from casgear.solve.settings import RK4

    pm = solver_for(m.system, RK4(steps_per_period=256))
    tau_d, X_d = pm.dense(x0, p, m.periods, cycle0=m.cycle0)
    return _hermite(m.system, p, tau_d, X_d)


# ---------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------
def _dense_fn(prob: Problem, X, tb):
    xf = prob.trajectory(X, tb)

    def dense(points_per_period=None):
        if points_per_period is None:
            t0, h = prob.interval_times(tb)
            tn = prob.node_times(t0, h)
            tau = np.concatenate([np.concatenate([t0[:, None], tn], axis=1).ravel(), [tb[-1]]])
        else:
            n = check_int("points_per_period", points_per_period, 1, "points") * prob.periods
            tau = tb[0] + (tb[-1] - tb[0]) * np.arange(n + 1) / n
        Xd = xf(tau)
        Xd[-1] = X[0, 0]
        return tau, Xd

    return dense


def _extrema(prob: Problem, X, tb) -> dict[str, tuple[float, float]]:
    """Min and max of every state (exact extrema of the piecewise polynomial)
    and output (sampled on every interval, refined on the polynomial) over
    the whole orbit."""
    sysm, tab = prob.system, prob.tab
    d = tab.degree
    t0, h = prob.interval_times(tb)
    out: dict[str, tuple[float, float]] = {}
    coef = np.einsum("qk,ikx->iqx", tab.coef, X)          # (M, d+1, nx) increasing powers
    ns_ = 2 * d + 1
    s = np.linspace(0, 1, ns_)
    V = np.vander(s, d + 1, increasing=True)
    vals = np.einsum("sq,iqx->isx", V, coef)               # (M, ns, nx)
    for j, name in enumerate(sysm.states):
        lo, hi = float(vals[..., j].min()), float(vals[..., j].max())
        for i in {int(np.unravel_index(vals[..., j].argmin(), vals.shape[:2])[0]),
                  int(np.unravel_index(vals[..., j].argmax(), vals.shape[:2])[0])}:
            for ii in (i - 1, i, i + 1):
                ii %= prob.M
                c = coef[ii, :, j]
                dc = (c[1:] * np.arange(1, d + 1))[::-1]
                r = np.roots(dc) if np.any(dc != 0) else np.zeros(0)
                r = r[np.isreal(r)].real
                r = r[(r > 0) & (r < 1)]
                if r.size:
                    v = np.polyval(c[::-1], r)
                    lo, hi = min(lo, float(v.min())), max(hi, float(v.max()))
        out[name] = (lo, hi)
    if sysm.outputs is None:
        return out
    xf = prob.trajectory(X, tb)
    ss = (np.arange(ns_) + 0.5) / ns_
    tt = np.concatenate([(t0[:, None] + ss[None, :] * h[:, None]).ravel(), tb])
    seg = np.concatenate([np.repeat(prob.seg_of, ns_), np.clip(np.arange(tb.size), 0, prob.nb - 2)])
    order = np.argsort(tt, kind="stable")
    tt, seg = tt[order], seg[order]

    def outputs(t, sg):
        S, _ = prob.excitation_points(t, sg)
        n = t.size
        return prob.fns.mapped("out", n)(t[None, :], xf(t).T, prob.p, S)[0].reshape(-1, n)

    Y = outputs(tt, seg)
    ny = Y.shape[0]
    # zoom on every output's min and max at once: brackets of the best sample's
    # neighbours, 17 points each, four rounds; each bracket stays within one segment
    lo_v, hi_v = Y.min(axis=1), Y.max(axis=1)
    cand = [(j, 1.0, int(Y[j].argmin())) for j in range(ny)] + [(j, -1.0, int(Y[j].argmax())) for j in range(ny)]
    A = np.array([tt[max(i - 1, 0)] for _, _, i in cand])
    B = np.array([tt[min(i + 1, tt.size - 1)] for _, _, i in cand])
    SG = np.array([seg[i] for _, _, i in cand])
    J = np.array([j for j, _, _ in cand])
    SGN = np.array([sg for _, sg, _ in cand])
    grid = np.linspace(0, 1, 17)
    for _ in range(4):
        pts = A[:, None] + (B - A)[:, None] * grid[None, :]
        pts = np.clip(pts, tb[SG][:, None], tb[SG + 1][:, None])
        Yp = outputs(pts.ravel(), np.repeat(SG, grid.size)).reshape(ny, len(cand), grid.size)
        vals_ = SGN[:, None] * Yp[J, np.arange(len(cand))]
        best = vals_.argmin(axis=1)
        width = (B - A) / (grid.size - 1)
        c = pts[np.arange(len(cand)), best]
        A, B = c - width, c + width
        for q, (j, sg, _) in enumerate(cand):
            v = sg * vals_[q, best[q]]
            lo_v[j], hi_v[j] = (min(lo_v[j], v), hi_v[j]) if sg > 0 else (lo_v[j], max(hi_v[j], v))
    for j, name in enumerate(sysm.output_names):
        out[name] = (float(lo_v[j]), float(hi_v[j]))
    return out


def _contact(prob: Problem, tb) -> dict[str, Any]:
    """Contact statistics per dead zone from the segments (exact durations
    between the solved event times); empty on a uniform mesh."""
    if prob.dz is None or not prob.use_modes:
        return {}
    dur = np.diff(tb)
    Ttot = float(tb[-1] - tb[0])
    out = {}
    modes = prob.sig.modes
    for i, name in enumerate(prob.dz.names):
        m = modes[:, i]
        fr = {key: float(dur[m == v].sum() / Ttot) for v, key in ((1, "drive"), (0, "separated"), (-1, "back"))}
        n_changes = sum(1 for bd in prob.sig.boundaries for v, _ in bd.changes if v == i)
        out[name] = {**fr, "loses_contact": bool(fr["separated"] + fr["back"] > 0),
                     "touches_back": bool(fr["back"] > 0), "changes": n_changes,
                     "changes_per_base_period": n_changes / prob.periods}
    return out
