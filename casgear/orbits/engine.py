"""The pseudo-arclength engine: one, written against the method protocol.

The engine steps along a branch of periodic orbits of any method of
:mod:`casgear.orbits.protocol` (shooting, multiple shooting, collocation) and
never asks which one it holds: the predictor, the consistency check of a
converged point, the contact-structure key, the grazing tests and the doubled
problem of branch switching are the method's (:class:`OrbitMethod`); the
corrector is the one Newton (:func:`casgear.orbits.newton.newton`, bordered
by the arclength row, with its Broyden option where the method supports it).

* metric: ``<(x1, l1), (x2, l2)> = theta/nx x1.x2 + (1 - theta) l1 l2`` on the
  start state and the parameter only (docs/continuation.md);
* :class:`Engine` -- corrector, tangent, predictor, one step, detection and
  localisation of special points (Illinois on the test functions; grazings
  from the method's :class:`~casgear.orbits.protocol.GrazingTest`);
* :func:`run_direction` -- one direction of a branch: step control, bounds,
  closed loops, merging of a doubled branch, checkpoints.
"""
from __future__ import annotations

import math

import numpy as np

from casgear.errors import ConvergenceError, InputError
from casgear.orbits.kinds import Kind, Stop
from casgear.orbits.newton import newton
from casgear.orbits.points import ContinuationSettings, SpecialPoint

__all__ = ["Engine", "Point", "run_direction", "flipped", "step_cap"]

#: Multipliers closer than this (relative) to each other are one crossing.
_SAME_MU = 1e-6
#: The smallest step cap next to the unit circle (:func:`step_cap`).
NEAR_CAP_MIN = 0.005
#: The next step's share of the angle and multiplier-move limits, extrapolated
#: linearly from the accepted step's (:func:`run_direction`).
MOVE_TARGET = 0.8


class Point:
    """An accepted (or trial) point: the method's context and unknowns, the
    linearisation there, the unit tangent in ``(x0, lam)`` and ``w``."""

    __slots__ = ("ctx", "w", "lam", "lin", "x0", "tx", "tl", "tw", "_mu", "_mut", "det", "iters", "s", "_profile",
                 "_orbit", "meth", "key", "curv")

    def __init__(self, meth, ctx, w, lam, lin, iters=0):
        self.meth, self.ctx, self.w, self.lam, self.lin, self.iters = meth, ctx, w, float(lam), lin, iters
        self.x0 = np.asarray(lin.x0, dtype=float).copy()
        self.tx = self.tl = self.tw = None
        self._mu = self._mut = None
        self.det = 0.0
        self.s = 0.0
        self._profile = None
        self._orbit = None
        self.key = None
        self.curv = None

    @property
    def mu(self):
        return self._mu

    @mu.setter
    def mu(self, value):
        self._mu = value
        self._mut = None

    @property
    def mut(self) -> np.ndarray:
        """The multipliers the tests see (:meth:`OrbitMethod.tested`): all of a
        forced orbit's; an autonomous orbit's without its trivial one."""
        mu = self._mu
        if mu is None:
            return mu
        if self._mut is None:        # once per point (the tests ask many times)
            self._mut = self.meth.tested(mu)
        return self._mut

    @property
    def profile(self):
        if self._profile is None:
            self._profile = self.meth.profile(self.ctx, self.w, self.lam, self.lin)
        return self._profile

    @property
    def orbit(self):
        if self._orbit is None:
            self._orbit = self.meth.orbit(self.ctx, self.w, self.lam, self.lin, mu=self.mu, iterations=self.iters)
        return self._orbit

    def slim(self):
        """Drop the linearisation's bulk (keep what the orbit and the table need)."""
        if isinstance(self.lin, _Slim):
            return
        _ = self.orbit
        _ = self.profile
        self.lin = _Slim(self.lin)


class _Slim:
    """What remains of a linearisation on a stored point."""

    def __init__(self, lin):
        self.x0 = lin.x0
        self.res = lin.res
        self.Px = lin.Px
        self.Pl = lin.Pl
        self.ctx = lin.ctx


class _Turned(ConvergenceError):
    """A step rejected for the angle between its tangents."""


class Engine:
    """Pseudo-arclength continuation of one method's orbits in one parameter.

    Parameters
    ----------
    meth : OrbitMethod
        Bound to the problem (its ``index`` the continuation parameter).
    settings : ContinuationSettings
    bounds : (lo, hi)
    param : str
    show_progress : bool
    limits : sequence of (cx, lo, hi, name)
        Further bounds of the continuation, on linear functionals ``cx . x0``
        of the start vector (the two-parameter curves' second parameter): a
        step beyond one ends the direction on it, as the parameter's bound.
    """

    #: The second-order predictor where the method can compare tangents (:meth:`predict`,
    #: :meth:`OrbitMethod.transported`: collocation of systems without switching surfaces).
    second_order = True

    def __init__(self, meth, settings: ContinuationSettings, bounds, param: str, show_progress=False, limits=()):
        self.m = meth
        self.limits = [(np.asarray(cx, dtype=float), float(a), float(b), str(nm)) for cx, a, b, nm in limits]
        self.st = settings
        self.lo, self.hi = bounds
        self.param = param
        # bounds on the parameter's allowed limits (System.param_bounds): a step beyond
        # them fails in the corrector instead of crossing them
        plo, phi = meth.system.param_bounds.get(param, (-math.inf, math.inf))
        self.at_limit = (self.lo <= plo, self.hi >= phi)
        self._sb = 1.0
        self._jump = False
        self._best_s = 0.0
        self._trials: list = []          # (anchor, sigma, point) of recent localisation trials
        self.near_step = settings.near_step if settings.near_step is not None else float(meth.near_step_default)
        # the metric's weights (the method's: theta / nx, or one per entry of x0)
        self.A, self.B = meth.metric(settings.theta)
        self._wx = np.ndim(self.A) > 0
        self.show_progress = show_progress

    # --- metric ---------------------------------------------------------------
    def dot(self, x1, l1, x2, l2) -> float:
        if self._wx:
            return float(np.dot(self.A * x1, x2) + self.B * l1 * l2)
        return float(self.A * np.dot(x1, x2) + self.B * l1 * l2)

    def norm(self, x, l) -> float:
        return math.sqrt(max(self.dot(x, l, x, l), 0.0))

    # --- corrector -------------------------------------------------------------
    def correct(self, ctx, w, lam, row, target, max_iter=None, chord=None):
        """Newton on ``F = 0, cx.x0 + cl lam = target``; ``(ctx, w, lam, lin, iterations)``.

        ``chord``: a linearisation near the solution (the step's start) for the
        quasi-Newton variant (methods with ``supports_chord``); raises
        ConvergenceError when the corrector fails."""
        st = self.st
        max_iter = st.max_iter if max_iter is None else max_iter
        out = newton(self.m, ctx, w, lam, tol=st.tol, max_iter=max_iter, row=row, target=target,
                     line_search=False, broyden=chord)
        if not out.ok:
            raise ConvergenceError(f"corrector: {out.message or out.code}")
        return out.lin.ctx, out.w, out.lam, out.lin, out.iterations

    def row(self, pt: Point):
        return self.A * pt.tx, self.B * pt.tl

    def arc_target(self, pt: Point, sigma: float) -> float:
        cx, cl = self.row(pt)
        return float(cx @ pt.x0 + cl * pt.lam + sigma)

    # --- tangent, multipliers --------------------------------------------------
    def finish(self, pt: Point, ref):
        """Tangent oriented along ``ref`` (``(tx, tl)``; None: increasing
        parameter), multipliers, bordered determinant sign, contact key."""
        lin = pt.lin
        nx = self.m.nx
        if ref is None:
            rx, rl = np.zeros(nx), 1.0
        else:
            rx, rl = ref
        try:
            dw, dz, dl = lin.null(self.A * rx, self.B * rl)
        except (ConvergenceError, np.linalg.LinAlgError):
            # the reference is orthogonal to the tangent (a start at a fold): the kernel
            dw, dz, dl = lin.kernel()
            if self.dot(dz, dl, rx, rl) < 0:
                dw, dz, dl = -dw, -dz, -dl
        nrm = self.norm(dz, dl)
        if not (np.isfinite(nrm) and nrm > 0):
            raise ConvergenceError("tangent: zero or non-finite")
        pt.tx, pt.tl, pt.tw = dz / nrm, dl / nrm, dw / nrm
        pt.mu = lin.multipliers()
        pt.det = lin.bordered_sign(self.A * pt.tx, self.B * pt.tl)
        pt.key = self.m.key(pt.ctx)
        return pt

    # --- one step --------------------------------------------------------------
    def predict(self, pt: Point, sigma: float, force: bool = False):
        """``(ctx, w, lam)`` of the method's predictor (None: no fallback).

        Second order where ``pt`` knows its predecessor on the branch in the
        same layout of unknowns (``pt.curv``, :meth:`curvature`): the tangent
        moved half-way along the step, ``t + (sigma / 2) dt/ds``."""
        tw, tl = pt.tw, pt.tl
        if pt.curv is not None and not force and self.second_order:
            kw, kl = pt.curv
            tw, tl = tw + 0.5 * sigma * kw, tl + 0.5 * sigma * kl
        return self.m.predict(pt.ctx, pt.w, pt.lam, tw, tl, sigma, force=force)

    def curvature(self, prev: Point, pt: Point, sigma: float) -> None:
        """``pt.curv``: the tangent's rate ``(t(pt) - t(prev)) / sigma`` along
        the step ``sigma`` from ``prev`` to ``pt`` (None where the two points'
        tangents cannot be compared: :meth:`OrbitMethod.transported`)."""
        pt.curv = None
        if prev is None or prev.tw is None or not sigma:
            return
        tw0 = self.m.transported(prev.ctx, prev.tw, pt.ctx)
        if tw0 is None or tw0.shape != pt.tw.shape:
            return
        pt.curv = ((pt.tw - tw0) / sigma, (pt.tl - prev.tl) / sigma)

    def step_from(self, pt: Point, sigma: float, anchor: Point | None = None, max_iter=None) -> Point:
        """Predictor from ``pt``, corrector on the hyperplane of ``anchor``
        (default ``pt``) at ``sigma`` from it (``max_iter``: the settings'
        by default).  Raises ConvergenceError."""
        anchor = pt if anchor is None else anchor
        if anchor is pt:
            dsig = sigma
        else:
            c = self.dot(anchor.tx, anchor.tl, pt.tx, pt.tl)
            s_pt = self.dot(anchor.tx, anchor.tl, pt.x0 - anchor.x0, pt.lam - anchor.lam)
            dsig = (sigma - s_pt) / c if abs(c) > 1e-3 else sigma - s_pt
        row, target = self.row(anchor), self.arc_target(anchor, sigma)
        ctx, w, lam = self.predict(pt, dsig)
        try:
            ctx, w, lam, lin, it = self.correct(ctx, w, lam, row, target, max_iter=max_iter, chord=pt.lin)
        except ConvergenceError:
            # the method's fallback predictor (collocation: an event may cross a
            # boundary inside the corrector: the signature of the predicted orbit)
            again = self.predict(pt, dsig, force=True)
            if again is None:
                raise
            ctx, w, lam = again
            ctx, w, lam, lin, it = self.correct(ctx, w, lam, row, target)
        for _ in range(3):
            ok, ctx2, w2 = self.m.accept(ctx, w, lam, lin)
            if ok:
                break
            ctx, w, lam, lin, it2 = self.correct(ctx2, w2, lam, row, target)
            it += it2
        else:
            raise ConvergenceError(f"{self.m.name}: the point does not fit its context after three corrections")
        new = Point(self.m, ctx, w, lam, lin, it)
        return self.finish(new, (anchor.tx, anchor.tl))

    def natural(self, pt: Point, lam_target: float, cx=None) -> Point:
        """The point at ``lam = lam_target`` near ``pt`` (a bound); with
        ``cx``, the point where ``cx . x0 = lam_target`` instead (a limit)."""
        if cx is None:
            sig = (lam_target - pt.lam) / pt.tl if abs(pt.tl) > 1e-12 else 0.0
            row = (np.zeros(self.m.nx), 1.0)
        else:
            rate = float(cx @ pt.tx)
            sig = (lam_target - float(cx @ pt.x0)) / rate if abs(rate) > 1e-12 else 0.0
            row = (np.asarray(cx, dtype=float), 0.0)
        ctx, w, lam = self.predict(pt, sig)
        ctx, w, lam, lin, it = self.correct(ctx, w, lam_target if cx is None else lam, row, lam_target)
        ok, ctx2, w2 = self.m.accept(ctx, w, lam, lin)
        if not ok:
            ctx, w, lam, lin, it = self.correct(ctx2, w2, lam, row, lam_target)
        new = Point(self.m, ctx, w, lam, lin, it)
        return self.finish(new, (pt.tx, pt.tl))

    def start(self, ctx, w, lam0, ref=None) -> Point:
        """Correct an orbit at fixed ``lam`` (to the continuation's tolerance) and take its tangent."""
        ctx, w, lam, lin, it = self.correct(ctx, w, lam0, (np.zeros(self.m.nx), 1.0), lam0,
                                            max_iter=self.st.max_iter + 6)
        return self.finish(Point(self.m, ctx, w, lam, lin, it), ref)

    def detect(self, a: Point, b: Point, sigma_b: float, switched: bool = False) -> list[SpecialPoint]:
        """Special points between consecutive points ``a`` and ``b``.

        Near the unit circle (a multiplier within 0.15 of it at either end)
        the step is first sampled at ``scan`` interior points (shooting:
        the RK4 map's multipliers jump where a contact change crosses a
        stage time, so a crossing and its return may both lie inside one
        step), and every sub-interval is searched."""
        n = self.st.scan if self.st.scan is not None else 0
        near = min(float(np.min(np.abs(np.abs(p.mut) - 1.0))) if p.mut.size and np.isfinite(p.mut).all() else 1.0
                   for p in (a, b))
        if n <= 0 or near > 0.1 or not self.st.detect or abs(sigma_b) < 4 * self.st.ds_min or \
                abs(b.lam - a.lam) < 1e-4 * max(1.0, abs(a.lam)):
            return self._detect_pair(a, b, sigma_b, switched)
        self._sb = sigma_b
        pts = [(0.0, a)]
        for i in range(1, n + 1):
            s_i = sigma_b * i / (n + 1)
            pt = self.trial(a, b, s_i)
            if pt is not None:
                pts.append((s_i, pt))
        pts.append((sigma_b, b))
        out: list[SpecialPoint] = []
        for (s0, p0), (s1, p1) in zip(pts[:-1], pts[1:]):
            sub = self.dot(p0.tx, p0.tl, p1.x0 - p0.x0, p1.lam - p0.lam)
            for sp in self._detect_pair(p0, p1, sub, switched and s0 == 0.0):
                sp.s += s0
                out.append(sp)
        return out

    def _detect_pair(self, a: Point, b: Point, sigma_b: float, switched: bool = False) -> list[SpecialPoint]:
        kinds = self.st.detect
        if switched:
            kinds = tuple(k for k in kinds if k in ("period-doubling", "neimark-sacker", "grazing"))
        if not kinds:
            return []
        if a.key != b.key and any(k != "grazing" for k in kinds):
            split = self._split_at_signature(a, b, sigma_b, switched)
            if split is not None:
                return split
        return self._detect_pair_plain(a, b, sigma_b, switched)

    def _detect_pair_plain(self, a: Point, b: Point, sigma_b: float, switched: bool = False,
                           grazing: bool = True) -> list[SpecialPoint]:
        kinds = self.st.detect if grazing else tuple(k for k in self.st.detect if k != "grazing")
        if switched:
            kinds = tuple(k for k in kinds if k in ("period-doubling", "neimark-sacker", "grazing"))
        if not kinds:
            return []
        found: list[SpecialPoint] = []
        fold = np.sign(a.tl) != np.sign(b.tl) and a.tl != 0 and b.tl != 0 and not switched
        crossings = _crossings(a.mut, b.mut)
        _rank_crossings(crossings, a.mut)
        plus = [c for c in crossings if c["type"] == "+1"] if not switched else []
        if fold:
            if plus:
                plus.sort(key=lambda c: abs(c["mu_x"] - 1))
                plus = plus[1:]
            if "fold" in kinds:
                found.append(self.localise(a, b, sigma_b, "fold", None))
        for c in plus:
            if "branch-point" in kinds:
                found.append(self.localise(a, b, sigma_b, "branch-point", c))
        if not fold and not plus and a.det != b.det and a.det != 0 and b.det != 0 and "branch-point" in kinds \
                and not switched:
            found.append(self.localise(a, b, sigma_b, "branch-point", {"type": "det", "mu_x": 1.0 + 0j, "n": 1}))
        for c in crossings:
            if c["type"] == "-1" and "period-doubling" in kinds:
                found.append(self.localise(a, b, sigma_b, "period-doubling", c))
            elif c["type"] == "complex" and "neimark-sacker" in kinds:
                found.append(self.localise(a, b, sigma_b, "neimark-sacker", c))
        if "grazing" in kinds:
            found += self.grazings(a, b, sigma_b)
        return [sp for sp in found if sp is not None]

    def _split_at_signature(self, a: Point, b: Point, sigma_b: float, switched: bool) -> list[SpecialPoint] | None:
        """A step across a change of the contact signature (a grazing): the
        orbit's multipliers are continuous there but not smooth (a square
        root), so a crossing test bracketed across it misplaces its zero
        (issue 17.4: a period doubling 6.4e-5 below a back-flank grazing was
        put on the grazing's other side).  The step is cut at the grazing into
        two pieces of one signature each: the grazing's localisation ends on
        a point of its excursion's side next to it; on the other side a trial
        a little beyond it (``1e-8`` of the step, then ten times more until
        the signature is the other one); when the grazing's localisation did
        not converge to 1e-9, bisection on ``sigma`` instead.  The crossings and folds of each
        piece are detected and localised on their own (a piece whose
        multipliers move by more than ``max_dmu`` is halved again), those of
        the gap between them (<= ~1e-8 of the step) across it.  None: no clean
        cut (a failed trial, a third signature)."""
        gr = self.grazings(a, b, sigma_b)
        scale = max(1.0, abs(a.lam))
        near = [g for g in gr if getattr(g, "_pt", None) is not None and g._pt.key in (a.key, b.key)
                and g.converged and g.info.get("bracket", g.error) <= 1e-9 * scale]   # the localisation's own
        cut = self._cut_beside(a, b, sigma_b, min(near, key=lambda g_: g_.s)) if near else None
        if cut is None:
            cut = self._bisect_signature(a, b, sigma_b)
        if cut is None:
            return None
        pa, sa, pb, sb = cut
        out: list[SpecialPoint] = list(gr) if "grazing" in self.st.detect else []
        pieces = ((a, 0.0, pa, switched), (pa, sa, pb, False), (pb, sb, b, False))
        for p0, s0, p1, first in pieces:
            if p0 is p1:
                continue
            sub = self.dot(p0.tx, p0.tl, p1.x0 - p0.x0, p1.lam - p0.lam)
            if p0 is pa and p1 is pb:
                # the gap across the grazing: only crossings (its ends' keys differ)
                if not _crossings(pa.mut, pb.mut) and np.sign(pa.tl) == np.sign(pb.tl):
                    continue
                found = self._detect_pair_plain(p0, p1, sub, first, grazing=False)
            else:
                found = self._detect_smooth(p0, p1, sub, first, 0)
            for sp in found:
                sp.s += self.dot(a.tx, a.tl, p0.x0 - a.x0, p0.lam - a.lam)
                out.append(sp)
        return out

    def _cut_beside(self, a: Point, b: Point, sigma_b: float, g: SpecialPoint):
        """``(pa, sa, pb, sb)``: the localised grazing's point and a trial on
        its other side (1e-8 of the step beyond it, then ten times more), or
        None."""
        pg, sg = g._pt, float(g.s)
        on_a = pg.key == a.key
        other = b.key if on_a else a.key
        for k in range(7):
            off = abs(sigma_b) * 1e-8 * 10.0 ** k * (1.0 if sigma_b > 0 else -1.0)
            s_try = sg + off if on_a else sg - off
            if not (min(0.0, sigma_b) < s_try < max(0.0, sigma_b)):
                return None
            self._sb = sigma_b
            pt = self.trial(a, b, s_try)
            if pt is not None and pt.key == other:
                return (pg, sg, pt, s_try) if on_a else (pt, s_try, pg, sg)
        return None

    def _bisect_signature(self, a: Point, b: Point, sigma_b: float):
        """``(pa, sa, pb, sb)``: the last points of either signature by
        bisection on ``sigma`` (to ``loc_tol`` in the parameter), or None (a
        failed trial, a third signature)."""
        pa, sa, pb, sb = a, 0.0, b, float(sigma_b)
        scale = max(1.0, abs(a.lam))
        for _ in range(60):
            if abs(pb.lam - pa.lam) <= self.st.loc_tol * scale or abs(sb - sa) <= 1e-14 * abs(sigma_b):
                break
            sm = 0.5 * (sa + sb)
            self._sb = sigma_b
            pt = self.trial(a, b, sm)
            if pt is None:
                return None
            if pt.key == a.key:
                pa, sa = pt, sm
            elif pt.key == b.key:
                pb, sb = pt, sm
            else:
                return None
        return pa, sa, pb, sb

    def _detect_smooth(self, p0: Point, p1: Point, sub: float, switched: bool, depth: int) -> list[SpecialPoint]:
        """Crossings between two points of one signature; halved while the
        multipliers move by more than ``max_dmu`` (at most 5 times)."""
        if depth < 5 and abs(sub) > 4 * self.st.ds_min and _wide_move(p0.mut, p1.mut, self.st.max_dmu * self.m.periods):
            self._sb = sub
            mid = self.trial(p0, p1, 0.5 * sub)
            if mid is not None and mid.key == p0.key:
                s_mid = self.dot(p0.tx, p0.tl, mid.x0 - p0.x0, mid.lam - p0.lam)
                left = self._detect_smooth(p0, mid, s_mid, switched, depth + 1)
                right = self._detect_smooth(mid, p1, self.dot(mid.tx, mid.tl, p1.x0 - mid.x0, p1.lam - mid.lam),
                                            False, depth + 1)
                for sp in right:
                    sp.s += s_mid
                return left + right
        self._sb = sub
        return self._detect_pair(p0, p1, sub, switched)

    def trial(self, a: Point, b: Point, sigma: float) -> Point | None:
        """Corrected point on ``a``'s hyperplane at ``sigma``: from the nearest
        earlier trial on it when that is nearer than ``a`` and ``b`` (a
        localisation's trials close in: its predictor lands closer, the
        corrector needs fewer iterations), then from the nearer of ``a``'s and
        ``b``'s contexts, then the other."""
        starts = [a, b] if sigma <= 0.5 * self._sb else [b, a]
        near = [(abs(s_ - sigma), pt) for anc, s_, pt in self._trials if anc is a]
        if near:
            dist, pt = min(near, key=lambda q: q[0])
            if dist < min(abs(sigma), abs(self._sb - sigma)) and pt.key in (a.key, b.key):
                starts.insert(0, pt)
        for start in starts:
            try:
                new = self.step_from(start, sigma, anchor=a)
            except (ConvergenceError, np.linalg.LinAlgError, ValueError):
                continue
            self._trials.append((a, sigma, new))
            del self._trials[:-8]
            return new
        return None

    def localise(self, a: Point, b: Point, sigma_b: float, kind: str, cross: dict | None) -> SpecialPoint | None:
        self._sb = sigma_b
        use_det = cross is not None and cross.get("type") == "det"
        # the crossing multiplier at every evaluated sigma: a trial takes the
        # multiplier nearest to the interpolation between its bracket's ends
        known: dict[float, complex] = {}
        if cross is not None and not use_det:
            known = {0.0: complex(cross["mu_a"]), float(sigma_b): complex(cross["mu_b"])}

        def psi(pt: Point, s: float | None = None) -> float:
            if kind == "fold":
                return float(pt.tl)
            if use_det:
                return float(pt.det)
            mu = pt.mut
            if cross is not None and "rank" in cross and mu.size > cross["rank"]:
                # one of several real multipliers crossing in this step: the rank-th largest modulus
                # (an order statistic: continuous, and its root is this crossing, not a neighbour's)
                c = complex(mu[np.argsort(-np.abs(mu), kind="stable")[cross["rank"]]])
                known[s] = c
                return float(abs(c) - 1.0)
            cand = mu
            if s in known:
                est = known[s]
            else:
                ks = np.array(sorted(known))
                lo_ = ks[ks <= s].max() if np.any(ks <= s) else ks.min()
                hi_ = ks[ks >= s].min() if np.any(ks >= s) else ks.max()
                th = 0.0 if hi_ == lo_ else (s - lo_) / (hi_ - lo_)
                est = known[lo_] + th * (known[hi_] - known[lo_])
            c = complex(cand[np.argmin(np.abs(cand - est))])
            known[s] = c
            return float(abs(c) - 1.0)

        fa = psi(a, 0.0)
        fb = psi(b, float(sigma_b))
        best, info = self._illinois(a, b, 0.0, fa, sigma_b, fb, psi, kind)
        if best is None:
            return None
        pt, err, conv, trials = best
        if kind != "fold" and not use_det:
            c = known[self._best_s]
        else:
            c = pt.mut[np.argmin(np.abs(pt.mut - 1.0))] if pt.mut.size else complex(1.0)
        if kind in ("period-doubling", "neimark-sacker", "branch-point") and not use_det:
            # the localised multiplier decides the kind (a crossing near -1 that is complex is NS)
            real = abs(c.imag) <= 1e-6 * max(abs(c), 1e-300)
            if real and c.real < 0:
                kind = "period-doubling"
            elif real:
                kind = "branch-point" if kind != "fold" else kind
            else:
                kind = "neimark-sacker"
        slope = (fb - fa) / (b.lam - a.lam) if b.lam != a.lam else float("nan")
        disc = self._discretisation(pt, kind if not use_det else "det", c, slope)
        sp = SpecialPoint(kind=kind, value=pt.lam, orbit=pt.orbit, multiplier=complex(c), angle=float(abs(np.angle(c))),
                          multiplicity=int(cross["n"]) if cross else 1,
                          error=self._reported(err, disc, pt.lam),
                          converged=conv,
                          info={"test": "t_param" if kind == "fold" else ("bordered determinant" if use_det else
                                                                          "|mu| - 1"),
                                "trials": trials, "bordered_det_changes": bool(a.det != b.det),
                                "test_jumps": bool(self._jump), "bracket": float(err),
                                "discretisation": float(disc)})
        sp._pt = pt
        sp.s = float(self.dot(a.tx, a.tl, pt.x0 - a.x0, pt.lam - a.lam))
        return sp

    def _discretisation(self, pt: Point, kind: str, c: complex, slope: float) -> float:
        """The located point's error from the discretisation: its orbit solved
        again by the method at twice the resolution (``refined``), at the same
        parameter.

        * fold: on the hyperplane of the fold's tangent (which is normal to
          the parameter axis there, so the refined orbit on it sits at the
          refined branch's fold to second order): ``2 |lam' - lam|``;
        * multiplier crossings: ``2 |psi' - psi| / |dpsi/dlam|``, ``psi = |mu|
          - 1`` of the crossing multiplier, the slope the secant over the step.

        The error reported adds to it the corrector's tolerance (``tol``
        relative to the parameter: the located orbit is a solution to that).
        The difference to the refined solution is the coarse error less the
        refined one (2^-8 of it for collocation, 2^-4 for RK4 in their
        asymptotic ranges); the factor 2 covers that, the secant's slope and
        the second-order terms.

        NaN when the refined solve fails or the test has no such estimate
        (the bordered determinant)."""
        if kind == "det":
            return float("nan")
        try:
            if kind == "fold":
                row = self.row(pt)
                _, out = self._refined_solve(pt, row, float(row[0] @ pt.x0 + row[1] * pt.lam))
                return 2.0 * abs(float(out.lam) - pt.lam) if out.ok else float("nan")
            _, out = self._refined_solve(pt)
            if not out.ok:
                return float("nan")
            mu2 = np.asarray(out.lin.multipliers(), dtype=complex)
            if self.m.autonomous and mu2.size > 1:
                mu2 = np.delete(mu2, int(np.argmin(np.abs(mu2 - 1.0))))
            c2 = complex(mu2[np.argmin(np.abs(mu2 - c))])
            return _test_share(abs(c) - 1.0, abs(c2) - 1.0, slope)
        except (ConvergenceError, np.linalg.LinAlgError, ValueError, InputError):
            return float("nan")

    def _refined_solve(self, pt: Point, row=None, target=None):
        """``(refined method, Newton result)``: ``pt``'s orbit solved again by
        the method's ``refined()`` at the same parameter (``row``: on that
        hyperplane instead, the parameter free), the discretisation errors'
        reference."""
        m2 = self.m.refined()
        ctx2, w2 = m2.transfer(pt.orbit)
        return m2, newton(m2, ctx2, w2, pt.lam, tol=self.st.tol, max_iter=self.st.max_iter, row=row, target=target,
                          line_search=False)

    def _graze_discretisation(self, pt: Point, psi, f: float, slope: float) -> float:
        """A grazing's error from the discretisation, as :meth:`_discretisation`
        for a multiplier crossing: the located (or last valid) orbit ``pt``
        solved again by ``refined()`` at the same parameter, its grazing test
        ``psi`` there against ``f`` here, ``2 |psi' - psi| / |dpsi/dlam|``.
        NaN when the refined solve fails, the test is not defined on the
        refined orbit or the slope is unknown."""
        if not (np.isfinite(slope) and slope != 0 and f is not None and np.isfinite(f)):
            return float("nan")
        try:
            m2, out = self._refined_solve(pt)
            if not out.ok:
                return float("nan")
            f2 = psi(Point(m2, out.ctx, out.w, pt.lam, out.lin, 0))
        except (ConvergenceError, np.linalg.LinAlgError, ValueError, InputError, KeyError, IndexError):
            return float("nan")
        if f2 is None or not np.isfinite(f2):
            return float("nan")
        return _test_share(f, f2, slope)

    def _reported(self, err: float, disc: float, lam: float) -> float:
        """A special point's error: the localisation's (bracket, secant
        distance) plus, where the discretisation's is known, that and the
        corrector's tolerance relative to the parameter (the located orbit
        is a solution to it)."""
        return err + (disc + self.st.tol * max(1.0, abs(lam)) if np.isfinite(disc) else 0.0)

    def _illinois(self, a, b, s0, f0, s1, f1, psi, kind):
        """Illinois (modified regula falsi) on ``psi(trial(sigma))``."""
        st = self.st
        best = None   # (|f|, pt)
        pts = {}
        hist: list[float] = []
        self._jump = False
        side = 0
        trials = 0
        lam0, lam1 = a.lam, b.lam
        conv = False
        for it in range(st.loc_max_iter):
            if f1 == f0:
                s = 0.5 * (s0 + s1)
            else:
                s = (s0 * f1 - s1 * f0) / (f1 - f0)
            lo, hi = min(s0, s1), max(s0, s1)
            if not (lo < s < hi):
                s = 0.5 * (s0 + s1)
            pt = self.trial(a, b, s)
            trials += 1
            if pt is None:
                # no orbit there on either signature: bisect towards the nearer end
                s_alt = 0.5 * (s0 + s)
                pt = self.trial(a, b, s_alt)
                trials += 1
                if pt is None:
                    break
                s = s_alt
            f = psi(pt, s)
            pts[s] = pt
            if best is None or abs(f) < best[0]:
                best = (abs(f), pt, s)
            if f == 0.0:
                s0 = s1 = s
                lam0 = lam1 = pt.lam
                conv = True
                break
            if np.sign(f) == np.sign(f1):
                s1, f1, lam1 = s, f, pt.lam
                if side == -1:
                    f0 *= 0.5
                side = -1
            else:
                s0, f0, lam0 = s, f, pt.lam
                if side == 1:
                    f1 *= 0.5
                side = 1
            dl = abs(lam1 - lam0)
            ds_ = abs(s1 - s0)
            scale = max(1.0, abs(pt.lam))
            hist.append(abs(f))
            if len(hist) >= 5 and min(hist[-2:]) > 0.1 * min(hist[-5:-2]) and \
                    dl <= (1e-9 if kind == "fold" else 1e-7) * scale and min(hist[-2:]) > 1e-8:
                # (a test function stalled at its round-off, 1e-14, is converged, not jumping;
                # the RK4 map's jumps are 1e-3..1e-1)
                # |psi| stops decreasing while the bracket shrinks: the test function
                # jumps there (a non-smooth map); the bracket is the answer
                conv = True
                self._jump = True
                break
            if kind == "fold":
                if ds_ <= 1e-7 * abs(self._sb) or abs(f) <= 1e-13:
                    conv = True
                    break
            elif dl <= st.loc_tol * scale or ds_ <= 1e-14 * abs(self._sb) or abs(f) <= 1e-15:
                conv = True
                break
        if best is None:
            return None, {}
        err = abs(lam1 - lam0)
        self._best_s = best[2]
        return (best[1], err, conv, trials), {}

    # --- grazing ------------------------------------------------------------
    def grazings(self, a: Point, b: Point, sigma_b: float) -> list[SpecialPoint]:
        """The method's grazing tests between ``a`` and ``b``, localised:
        two-sided ones by Illinois, one-sided ones from their side."""
        out = []
        for test in self.m.grazing_tests(a, b):
            sp = self._two_sided(a, b, sigma_b, test) if test.two_sided else self._one_sided(a, b, sigma_b, test)
            if sp is not None:
                out.append(sp)
        return out

    def _two_sided(self, a, b, sigma_b, test):
        def psi(pt, s=None):
            return test.psi(pt)

        self._sb = sigma_b
        fa, fb = psi(a), psi(b)
        best, _ = self._illinois(a, b, 0.0, fa, sigma_b, fb, psi, "grazing")
        if best is None:
            return None
        pt, err, conv, trials = best
        exc, other = (b, a) if test.exists_at is b else (a, b)
        slope = (fb - fa) / (b.lam - a.lam) if b.lam != a.lam else float("nan")
        disc = self._graze_discretisation(pt, test.psi, psi(pt), slope)
        sp = SpecialPoint(kind=Kind.GRAZING, value=pt.lam, orbit=pt.orbit, error=self._reported(err, disc, pt.lam),
                          converged=conv, mesh=test.mesh, meshes=test.meshes, flank=test.flank, event=test.event,
                          appears="increasing" if exc.lam > other.lam else "decreasing",
                          info={"test": test.test, "trials": trials, "bracket": float(err),
                                "discretisation": float(disc)})
        sp._pt = pt
        sp.s = float(self.dot(a.tx, a.tl, pt.x0 - a.x0, pt.lam - a.lam))
        return sp

    def _one_sided(self, a, b, sigma_b, test):
        """Localise a grazing from the side where the excursion exists: its
        depth (``test.psi``) is linear in the parameter near the grazing, its
        duration goes like a square root.  The first step is Newton on the
        squared duration (its rate from the tangent), then secant steps on
        the depth, each damped to 0.9 so the trials stay on the valid side;
        the value is the secant's zero.

        A trial beyond the grazing (the excursion gone, or the events per
        mesh changed) bounds the search there (``s_out``).  A corrector that
        fails says nothing of the side (a trial too far from the last valid
        one, e.g. the first, on the squared duration's Newton step): the next
        trial goes half as far from the last valid one, and the far end stays
        (with the failure taken as a bound, the trials once closed in on a
        failed point 7.4e-5 short of a gearbox grazing and reported it as
        converged, error 0).  Where the last valid trial and the far end
        close in to ``loc_tol``, the signature changes there: that is the
        grazing, whatever the depth says (the depth may follow another
        excursion of the same mesh, one that does not vanish: a period-2
        orbit has several per mesh).  Not converged: the error is the whole
        interval left between the last valid trial and the far end."""
        self._sb = sigma_b
        side = test.side
        other = a if side is b else b
        sig_side = sigma_b if side is b else 0.0
        accepted = test.extra.get("accepted")

        def dlds(pt):
            return pt.tl / self.dot(a.tx, a.tl, pt.tx, pt.tl)

        def rate(pt):
            return test.duration_rate(pt) / self.dot(a.tx, a.tl, pt.tx, pt.tl)

        cur, s_in = side, sig_side
        s_out = 0.0 if sig_side != 0.0 else sigma_b
        D0 = test.psi(cur)
        if D0 is None:
            return None
        hist = [(s_in, D0, test.duration(cur), cur.lam)]      # (sigma, depth, duration, lam) of valid trials
        trials, conv = 0, False
        s_g = s_in
        reach = None    # after a failed corrector: the longest trial from cur
        floor = 100.0 * self.st.tol * (1.0 + float(np.abs(cur.x0).max()))
        noise = err_b = 0.0
        bracketed = False
        for _ in range(self.st.loc_max_iter):
            s_c, D_c, d_c, _ = hist[-1]
            if abs((s_out - s_in) * dlds(cur)) <= self.st.loc_tol * max(1.0, abs(cur.lam)):
                # the excursions per mesh change between the last valid trial and the far end
                # (both seen): the grazing is bracketed there, whatever the depth says (it may
                # follow another excursion of the same mesh, whose depth does not vanish)
                s_g, conv, bracketed = s_in, True, True
                err_b = abs((s_out - s_in) * dlds(cur))
                break
            if len(hist) >= 3 and D_c > 0.5 * hist[-2][1] and D_c <= floor:
                # the depth no longer falls: at the corrector's round-off (tol); the
                # last trial is the answer, its depth over the depth's rate the error
                s_g, conv, noise = s_c, True, D_c
                break
            if len(hist) >= 2 and hist[-2][1] != D_c and hist[-2][0] != s_c:
                s_p, D_p = hist[-2][:2]
                s_g = s_c - D_c * (s_c - s_p) / (D_c - D_p)
            else:
                r = rate(cur)
                s_g = s_c - 0.5 * d_c / r if r else float("nan")
            if not np.isfinite(s_g):
                # no secant, no duration rate (a depth that does not change): bisect on the signature
                s_g = 0.5 * (s_in + s_out)
            step = s_g - s_c
            if abs(step) <= 1e-13 * abs(sigma_b) or \
                    abs(step * dlds(cur)) <= self.st.loc_tol * max(1.0, abs(cur.lam)):
                conv = True
                break
            target = s_in + 0.9 * step
            if reach is not None and abs(target - s_in) > reach:
                target = s_in + math.copysign(reach, step)
            if not (min(s_in, s_out) < target < max(s_in, s_out)):
                target = 0.5 * (s_in + s_out)
            if target == s_in:
                break
            trials += 1
            try:
                pt = self.step_from(cur, target, anchor=a)
            except (ConvergenceError, np.linalg.LinAlgError, ValueError):
                # no word on the side: a shorter trial from cur next
                reach = 0.5 * abs(target - s_in)
                continue
            Dn = test.psi(pt) if pt.key == side.key else None
            if Dn is None or not Dn > 0:
                # beyond the grazing: the excursion gone, or the events per mesh changed
                s_out = target
                continue
            dn = test.duration(pt)
            if accepted is not None:
                accepted(pt)
            cur, s_in, reach = pt, target, None
            hist.append((target, Dn, dn, pt.lam))
        # the parameter at the zero of the depth (first order from the last valid trial); an
        # unconverged secant may point far outside: the grazing lies between a and b
        lam_g = cur.lam + (s_g - s_in) * dlds(cur)
        err = max(abs(lam_g - cur.lam), err_b)
        if noise and hist[1][3] != hist[0][3] and hist[1][1] != hist[0][1]:
            err = max(err, noise * abs((hist[1][3] - hist[0][3]) / (hist[1][1] - hist[0][1])))
        if not conv:
            lam_g = min(max(lam_g, min(a.lam, b.lam)), max(a.lam, b.lam))
            err = max(abs(lam_g - cur.lam), abs((s_out - s_in) * dlds(cur)))
        # the discretisation's share: the last valid trial's depth on the refined method, over
        # the depth's slope (the secant of the last two valid trials)
        disc = float("nan")
        if len(hist) >= 2 and hist[-1][3] != hist[-2][3] and hist[-1][1] != hist[-2][1]:
            disc = self._graze_discretisation(cur, test.psi, hist[-1][1],
                                              (hist[-1][1] - hist[-2][1]) / (hist[-1][3] - hist[-2][3]))
        loc_err = err
        err = self._reported(err, disc, lam_g)
        sp = SpecialPoint(kind=Kind.GRAZING, value=float(lam_g), orbit=cur.orbit, error=err,
                          converged=conv, mesh=test.mesh, meshes=test.meshes, flank=test.flank, event=test.event,
                          appears="increasing" if side.lam > other.lam else "decreasing",
                          info={"test": test.test, "trials": trials, "depth": float(hist[-1][1]),
                                "duration": float(hist[-1][2]), "distance": float(abs(lam_g - cur.lam)),
                                "round_off": bool(noise), "bracketed": bracketed, "bracket": float(loc_err),
                                "discretisation": float(disc)})
        sp._pt = cur
        sp.s = float(self.dot(a.tx, a.tl, cur.x0 - a.x0, cur.lam - a.lam))
        return sp


def _match(mu_a: np.ndarray, mu_b: np.ndarray) -> list[tuple[int, int]]:
    """Greedy nearest pairs of two multiplier sets."""
    n = mu_a.size
    D = np.abs(mu_a[:, None] - mu_b[None, :])
    pairs, used_a, used_b = [], set(), set()
    for flat in np.argsort(D, axis=None):
        i, j = divmod(int(flat), n)
        if i in used_a or j in used_b:
            continue
        pairs.append((i, j))
        used_a.add(i)
        used_b.add(j)
        if len(pairs) == n:
            break
    return pairs


def _test_share(f: float, f2: float, slope: float) -> float:
    """The discretisation's share in a special point's error from its test
    function: ``2 |f' - f| / |df/dlam|`` (``f'`` on the refined orbit;
    :meth:`Engine._discretisation`); NaN where the slope is unknown or 0."""
    if not (np.isfinite(slope) and slope != 0):
        return float("nan")
    return 2.0 * abs(float(f2) - float(f)) / abs(slope)


def _mu_move(mu_a, mu_b) -> float:
    """Largest distance between matched multipliers of two points, among
    those near the unit circle (``|mu|`` in [1/2, 2] at either point: only
    these can cross it)."""
    mu_a, mu_b = np.asarray(mu_a, complex), np.asarray(mu_b, complex)
    if mu_a.size != mu_b.size or not (np.isfinite(mu_a).all() and np.isfinite(mu_b).all()):
        return 0.0
    out = 0.0
    for i, j in _match(mu_a, mu_b):
        r = (abs(mu_a[i]), abs(mu_b[j]))
        if any(0.5 <= v <= 2.0 for v in r):
            out = max(out, float(abs(mu_a[i] - mu_b[j])))
    return out


def _wide_move(mu_a, mu_b, tol: float) -> bool:
    """Whether a matched multiplier moves by more than ``tol`` where it may
    have crossed the unit circle on the way: near it at either end (``|mu|``
    in [1/2, 2]) or from one side of the imaginary axis to the other (+4 to
    -2 passes the circle twice, or goes round it)."""
    mu_a, mu_b = np.asarray(mu_a, complex), np.asarray(mu_b, complex)
    if mu_a.size != mu_b.size or not (np.isfinite(mu_a).all() and np.isfinite(mu_b).all()):
        return False
    for i, j in _match(mu_a, mu_b):
        a, b = mu_a[i], mu_b[j]
        if abs(a - b) > tol and (min(abs(a), abs(b)) <= 2.0 or a.real * b.real < 0):
            return True
    return False


def _rank_crossings(crossings: list[dict], mu_a: np.ndarray) -> None:
    """Several simple real crossings in one step, all in one direction
    (nearly equal multipliers of a split symmetry leaving or entering the
    unit circle a little apart): each gets ``rank``, the position in the
    moduli sorted in decreasing order whose crossing of 1 is that crossing.
    Outward, with ``m`` moduli above 1 at the step's start, the ``j``-th
    crossing is where the ``(m + j)``-th largest modulus reaches 1; inward,
    the ``(m - 1 - j)``-th.  Tracking "the multiplier nearest the
    interpolated one" instead lands every localisation on the same root.
    Left alone when complex crossings share the step (a pair takes two
    ranks) or the multiplicities are not 1."""
    if len(crossings) < 2 or any(c["type"] == "complex" or c.get("n", 1) != 1 for c in crossings):
        return
    out = [abs(c["mu_b"]) > 1.0 for c in crossings]
    if len(set(out)) != 1:
        return
    m = int(np.sum(np.abs(np.asarray(mu_a)) > 1.0))
    for j, c in enumerate(crossings):
        c["rank"] = m + j if out[0] else m - 1 - j


def _crossings(mu_a: np.ndarray, mu_b: np.ndarray) -> list[dict]:
    """Multipliers crossing the unit circle between two points (matched by
    proximity): ``type`` "+1", "-1" or "complex", ``mu_x`` the interpolated
    crossing, ``n`` how many equal ones cross together."""
    mu_a = np.asarray(mu_a, dtype=complex)
    mu_b = np.asarray(mu_b, dtype=complex)
    if mu_a.size != mu_b.size or not (np.isfinite(mu_a).all() and np.isfinite(mu_b).all()):
        return []
    pairs = _match(mu_a, mu_b)
    raw = []
    for i, j in pairs:
        ra, rb = abs(mu_a[i]) - 1.0, abs(mu_b[j]) - 1.0
        if ra * rb < 0:
            th = ra / (ra - rb)
            mx = mu_a[i] + th * (mu_b[j] - mu_a[i])
            real_a = abs(mu_a[i].imag) <= 1e-9 * abs(mu_a[i])
            real_b = abs(mu_b[j].imag) <= 1e-9 * abs(mu_b[j])
            ang = abs(np.angle(mx))
            if real_a and real_b:
                typ = "-1" if mx.real < 0 else "+1"
            elif real_a or real_b:
                # a complex pair that met on the real axis within the step (or split
                # from it): the real end decides; the localisation checks
                rr = mu_a[i] if real_a else mu_b[j]
                typ = "-1" if rr.real < 0 else "+1"
            elif ang < 1e-3:
                typ = "+1"
            elif ang > math.pi - 1e-3:
                typ = "-1"
            else:
                typ = "complex"
            raw.append({"type": typ, "mu_x": complex(mx), "mu_a": mu_a[i], "mu_b": mu_b[j]})
    # one of each conjugate pair crossing together
    keep = []
    for c in raw:
        if c["type"] == "complex" and c["mu_x"].imag < 0 and any(
                o["type"] == "complex" and abs(o["mu_x"] - np.conj(c["mu_x"])) <= 1e-6 * (1 + abs(c["mu_x"]))
                for o in raw):
            continue
        keep.append(c)
    raw = keep
    # equal multipliers crossing together (symmetric systems): one crossing
    out: list[dict] = []
    for c in raw:
        for o in out:
            if o["type"] == c["type"] and abs(o["mu_a"] - c["mu_a"]) <= _SAME_MU * (1 + abs(c["mu_a"])) \
                    and abs(o["mu_b"] - c["mu_b"]) <= _SAME_MU * (1 + abs(c["mu_b"])):
                o["n"] += 1
                break
        else:
            out.append({**c, "n": 1})
    return out


# ---------------------------------------------------------------------------
# one direction
# ---------------------------------------------------------------------------
#: A step whose chord (in the engine's metric) exceeds this many times its
#: arclength landed on another branch: it is halved (as a failed corrector).  A
#: step along a smooth branch has chord ``ds (1 + O(ds^2 kappa^2))``; a corner of
#: a non-smooth branch with turn angle ``a`` about ``ds / cos a``.
JUMP_CHORD = 2.0


def run_direction(eng: Engine, start: Point, d: int, h: dict, bounds, st, store, halves, restored_first=True,
                  parent_periods=None):
    """One direction ``d`` (+1 / -1) of a branch from ``start``, into ``h``
    (``pts``, ``special``, ``done``, ``reason`` (a :class:`Stop` value),
    ``message``, ``ds``: a checkpoint's half)."""
    lo, hi = bounds
    bar = None
    if eng.show_progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=st.max_steps, desc=f"continuation {'forward' if d > 0 else 'backward'}", unit="step",
                   leave=False)
    try:
        cur = h["pts"][-1] if h["pts"] else start
        if not h["pts"]:
            # the start's tangent points forward; backward flips it
            cur = flipped(start, d)
        ds_ = h.get("ds", st.ds)
        if not h["pts"]:
            # the first step too: a start next to a crossing must not step over it
            ds_ = max(min(ds_, step_cap(eng, cur)), st.ds_min)
        s_acc = abs(cur.s)
        n_done = len(h["pts"])
        detect_first = restored_first or n_done > 0
        # consecutive rejections for the angle or the multipliers' move: a change that
        # does not shrink with the step (a corner, a jump of a non-smooth map's
        # multipliers) is accepted
        turned, last_bad = 0, None
        while n_done < st.max_steps:
            edge, bad = None, None
            try:
                new = eng.step_from(cur, ds_)
                if detect_first and ds_ > st.ds_min * 1.0001 and \
                        eng.norm(new.x0 - cur.x0, new.lam - cur.lam) > JUMP_CHORD * ds_:
                    # the corrector moved far off the predictor's hyperplane point: another
                    # branch (a jump over a fold pair: the dead zone's S at max_dmu 1.6 lost both
                    # folds this way, chord 3.7 ds; a step along the branch has chord ~ ds).  Not
                    # the first step from a switching point: its own test is the half step below,
                    # and a fall-back onto the parent orbit (chord ~ sqrt(2 ds / curvature)) is
                    # the switch's to handle (the pitchfork's other side), not a shorter step's
                    ds_ = max(0.5 * ds_, st.ds_min)
                    continue
                cosang = eng.dot(cur.tx, cur.tl, new.tx, new.tl)
                ang = math.acos(max(-1.0, min(1.0, cosang)))
                dmu = _mu_move(cur.mut, new.mut)
                # a k-period map's multipliers are products of k factors: their moves
                # (and a non-smooth map's jumps) scale with k
                bad = max(ang / st.max_angle, dmu / (st.max_dmu * eng.m.periods))
                if bad > 1 and ds_ > st.ds_min * 1.0001 and turned < 3 and \
                        (last_bad is None or bad < 0.9 * last_bad):
                    turned += 1
                    last_bad = bad
                    raise _Turned(f"tangent turned by {math.degrees(ang):.1f} deg, a multiplier moved by {dmu:.3g}")
                if ds_ > st.ds_min * 1.0001 and eng.m.contact_changes(cur.key, new.key) > 1:
                    # two excursions of one variable and level born (or gone) in one step: the
                    # grazing tests localise one of them; shorter steps until one at a time
                    raise _Turned("two contact excursions of one variable changed in one step")
                if not detect_first and ds_ > st.ds_min * 1.0001:
                    # leaving a pitchfork (a switched branch): lam - lam* ~ c sigma^2, so the
                    # half step must lie on the same side, closer; otherwise the branch turns
                    # (a fold, a grazing) inside this first step: take a shorter one
                    half = eng.step_from(cur, 0.5 * ds_)
                    d1, dh = new.lam - cur.lam, half.lam - cur.lam
                    if not (d1 * dh > 0 and abs(dh) < abs(d1)) or half.key != new.key:
                        ds_ = max(0.25 * ds_, st.ds_min)
                        continue
            except (ConvergenceError, np.linalg.LinAlgError, ValueError) as exc:
                edge = None
                if not isinstance(exc, _Turned):
                    turned, last_bad = 0, None
                    # a step beyond the bound may fail where the parameter leaves its
                    # allowed range (the bound is its limit): the point on the bound instead
                    pred = cur.lam + ds_ * cur.tl
                    if (pred < lo and eng.at_limit[0]) or (pred > hi and eng.at_limit[1]):
                        try:
                            edge = eng.natural(cur, hi if pred > hi else lo)
                        except (ConvergenceError, np.linalg.LinAlgError, ValueError):
                            edge = None
                if edge is None:
                    if ds_ > st.ds_min * 1.0001:
                        ds_ = max(0.5 * ds_, st.ds_min)
                        continue
                    leapt = _leap(eng, cur, st) if eng.m.leap_kinks else None
                    if leapt is None:
                        h["reason"] = Stop.CORRECTOR_FAILED.value
                        h["message"] = (f"corrector failed at {eng.param} = {cur.lam:.10g} with the step shrunk to "
                                       f"ds_min = {st.ds_min:g} ({exc})")
                        break
                    new, ds_ = leapt
                    h.setdefault("leaps", []).append(cur)
                else:
                    new = edge
            turned, last_bad = 0, None
            sigma = ds_
            # the accepted step's share of the angle and multiplier-move limits (None: a point
            # on a bound, or a step accepted over them: a move that does not scale with the step)
            moved = bad if edge is None and bad is not None and bad <= 1.0 else None
            out_of = new.lam < lo or new.lam > hi
            lim = None if (out_of or edge is not None) else _beyond(eng, new)
            if lim is not None:
                # another bounded functional (limits): the point on its bound ends the direction
                cx, level, nm = lim
                try:
                    new = eng.natural(cur, level, cx=cx)
                except (ConvergenceError, np.linalg.LinAlgError, ValueError):
                    # the last point inside ends the direction, incomplete
                    h["reason"] = Stop.CORRECTOR_FAILED.value
                    h["message"] = (f"corrector failed at {eng.param} = {cur.lam:.10g} (no point on the bound "
                                    f"{nm} = {level:.10g})")
                    break
                edge, out_of = new, True
                sigma = eng.norm(new.x0 - cur.x0, new.lam - cur.lam)
            elif edge is not None:
                out_of = True
                # the chord's length: the point on the bound need not lie ahead along cur's
                # tangent (a corrector at fixed parameter may land off the predictor's line)
                sigma = eng.norm(new.x0 - cur.x0, new.lam - cur.lam)
            elif out_of:
                bound = hi if new.lam > hi else lo
                try:
                    edge = eng.natural(cur, bound)
                    sigma = eng.norm(edge.x0 - cur.x0, edge.lam - cur.lam)
                    if sigma > 2 * ds_ and ds_ > st.ds_min * 1.0001:
                        # the solve at the bound landed far from the step's chord (another
                        # orbit, or the branch turns fast in between): a shorter step first
                        ds_ = max(0.5 * ds_, st.ds_min)
                        continue
                    new = edge
                except (ConvergenceError, np.linalg.LinAlgError):
                    edge = None
                if edge is None:
                    # from the point beyond the bound (a kink of a non-smooth map, leapt over,
                    # may lie between the last point and the bound)
                    try:
                        edge = eng.natural(new, bound)
                        sigma = eng.norm(edge.x0 - cur.x0, edge.lam - cur.lam)
                        new = edge
                    except (ConvergenceError, np.linalg.LinAlgError, ValueError):
                        # no point on the bound: the last point inside ends the direction
                        # (never a point outside the bounds), incomplete
                        h["reason"] = Stop.CORRECTOR_FAILED.value
                        h["message"] = (f"corrector failed at {eng.param} = {cur.lam:.10g} (no point on the bound "
                                        f"{eng.param} = {bound:.10g}, from either side)")
                        break
            # the first step from a switching point starts on a multiplier +1 (the
            # doubled map's pitchfork): only grazings and -1/complex crossings there
            sps = eng.detect(cur, new, sigma, switched=not detect_first)
            detect_first = True
            for sp in sps:
                sp.s = s_acc + sp.s
            s_acc += sigma
            new.s = s_acc * (1 if d > 0 else -1)
            h["pts"].append(new)
            for sp in sps:
                h["special"].append(sp)
            n_done += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix({eng.param: f"{new.lam:.5g}", "ds": f"{ds_:.2g}"})
            if parent_periods and any(sp.kind == "fold" and _merged(sp, parent_periods) for sp in sps):
                h["reason"] = Stop.MERGED.value
                h["message"] = "the doubled branch returned to its parent at a period doubling"
                break
            if out_of:
                h["reason"] = Stop.BOUND.value
                h["message"] = f"{lim[2]} = {lim[1]:.10g}" if lim is not None else f"{eng.param} = {new.lam:.10g}"
                break
            if st.closed_loop and n_done >= 3:
                dist = eng.norm(new.x0 - start.x0, new.lam - start.lam)
                if dist < 0.75 * sigma and eng.dot(new.tx, new.tl, *(flipped(start, d).tx, flipped(start, d).tl)) > 0:
                    h["reason"] = Stop.CLOSED_LOOP.value
                    h["message"] = "the branch returned to its start"
                    break
            cap = step_cap(eng, new)
            if new.iters <= st.fast_iter:
                ds_ = min(ds_ * st.grow, cap)
            elif new.iters >= st.slow_iter:
                ds_ = max(ds_ * st.shrink, st.ds_min)
            else:
                ds_ = min(ds_ * (1 + 0.2 * (st.grow - 1)), cap)
            if moved:
                # the tangent's turn and the multipliers' moves grow with the step: the next one
                # at most MOVE_TARGET of the limits (a step grown by 1.5 past them is rejected
                # and halved: the dead zone's branch had 43 such rejections in 126 steps)
                ds_ = min(ds_, sigma * MOVE_TARGET / moved)
            ds_ = max(ds_, st.ds_min)
            h["ds"] = ds_
            if edge is None:
                eng.curvature(cur, new, sigma)
            cur = new
            if store is not None and n_done % store.every == 0:
                store.save(eng, start, halves | {d: h})
        else:
            h["reason"] = Stop.MAX_STEPS.value
            h["message"] = (f"the step budget max_steps = {st.max_steps} ran out at {eng.param} = {cur.lam:.10g}, "
                            f"before a bound; raise max_steps or ds_max")
        h["done"] = True
        if store is not None:
            store.save(eng, start, halves | {d: h})
    finally:
        if bar is not None:
            bar.close()


def _leap(eng: Engine, cur: Point, st):
    """``(point, step)`` of the first longer step that converges from ``cur``
    (:attr:`OrbitMethod.leap_kinks`), or None."""
    for hl in st.ds_min * np.array([30.0, 300.0, 3000.0, 30000.0]):
        if hl > st.ds_max:
            break
        try:
            return eng.step_from(cur, float(hl), max_iter=25), float(hl)
        except (ConvergenceError, np.linalg.LinAlgError, ValueError):
            continue
    return None


def _beyond(eng: Engine, pt: Point):
    """``(cx, level, name)`` of the first limit (:class:`Engine` ``limits``) ``pt`` lies beyond, or None."""
    for cx, a, b, nm in eng.limits:
        v = float(cx @ pt.x0)
        if v < a or v > b:
            return cx, (b if v > b else a), nm
    return None


def step_cap(eng: Engine, pt: Point) -> float:
    """Largest next step from ``pt``: near the unit circle a multiplier may
    cross and cross back within one step unseen (a period-doubling bubble),
    so shorter steps there; for shooting, parameter steps below
    ``near_step`` (the RK4 map's multipliers jump where contact changes cross
    stage times)."""
    st = eng.st
    mu = pt.mut
    near = float(np.min(np.abs(np.abs(mu) - 1.0))) if mu is not None and mu.size and np.isfinite(mu).all() else 1.0
    # the step's arclength at most the distance of the nearest multiplier to the unit
    # circle (and 0.005 at the least): independent of ds_max, so a larger ds_max only
    # lengthens steps where no multiplier is near a crossing
    cap = min(st.ds_max, max(near, NEAR_CAP_MIN))
    if near < 0.15 and eng.near_step and pt.tl is not None and abs(pt.tl) > 0:
        cap = min(cap, eng.near_step * max(1.0, abs(pt.lam)) / abs(pt.tl))
    return cap


def _merged(sp: SpecialPoint, parent_periods: int) -> bool:
    """The doubled orbit equals its parent twice over (its halves agree)."""
    o = sp.orbit
    return o is not None and o.periods == 2 * parent_periods and o.halves_agree(1e-5)


def flipped(pt: Point, d: int) -> Point:
    if d > 0:
        return pt
    q = Point.__new__(Point)
    for k in Point.__slots__:
        setattr(q, k, getattr(pt, k))
    q.tx, q.tl, q.tw = -pt.tx, -pt.tl, -pt.tw
    q.det = -pt.det  # the bordered matrix has the tangent as its last row
    return q
