"""Two-parameter continuation of folds and period doublings of periodic orbits.

::

    from casgear.orbits import continuation, continuation_2p
    branch = continuation(orbit, "omega", (0.3, 0.7))
    pd = branch.special("period-doubling")[0]
    curve = continuation_2p(pd, ("omega", "backlash"), ((0.3, 0.8), (0.1, 3.0)))
    curve.frame()            # omega, backlash, x0, the critical multiplier along the curve

Formulation (a minimally extended system, Govaerts 2000)
--------------------------------------------------------
Unknowns ``(x, p1, p2)``, ``x`` the start state of a ``k``-period orbit of
the RK4 map (shooting), equations

* the orbit: ``F(x, p) = P^k(x; p) - x = 0`` (``nx`` equations);
* the bifurcation: ``g(x, p) = 0``, the bordered test function of
  ``A = M -+ I`` (``M`` the monodromy; ``+ I`` for a period doubling,
  ``- I`` for a fold)::

      [ A    b ] [ v ]   [ 0 ]
      [ c^T  0 ] [ g ] = [ 1 ]

  ``b``, ``c`` approximate the left and right null vectors of ``A`` (taken
  at the start by SVD, refreshed at every converged point); ``g`` vanishes
  exactly where ``A`` is singular, and is regular there when the null space
  is simple (a Jordan block, e.g. the conservative Mathieu boundary, is fine).

``nx + 1`` equations in ``nx + 2`` unknowns: a curve.

On the method protocol
----------------------
The extended system is a method of :mod:`casgear.orbits.protocol`
(:class:`CurveMethod`), so the curve is followed by the one Newton
(:func:`casgear.orbits.newton.newton`) and the one pseudo-arclength engine
(:func:`casgear.orbits.engine.run_direction`), as a branch is; this module
has no corrector, tangent or step loop of its own.

* unknowns ``w = (x, p2)``, the continuation parameter ``lam = p1``, the
  start vector the metric sees ``x0 = (x, p2)`` (``nx + 1`` entries), with
  the weights ``theta / nx`` on ``x`` and ``1 - theta`` on ``p2`` (as on
  ``p1``): the metric ``theta/nx |dx|^2 + (1 - theta)(dp1^2 + dp2^2)``
  (:meth:`CurveMethod.metric`);
* the context ``ctx`` of a point: the borders ``(b, c)``; a linearisation
  keeps the ones refreshed at its point (``w / |w|``, ``v / |v|``), so every
  step starts from its start point's null vectors;
* the linearisation is condensed (:class:`~casgear.orbits.protocol.CondensedLinearisation`):
  ``A = [[M - I, dP/dp2], [g_x, g_p2]]``, ``b = [dP/dp1; g_p1]``.  The map,
  ``M`` and ``dP/dp1``, ``dP/dp2`` are the shooting method's
  (:meth:`ShootingMethod.sweep_at`: the compiled state-and-parameter
  tangent, exact for the discrete map); ``g_z = -w^T (dA/dz) v`` (``w`` the
  bordered system's left solution) by central differences of ``w^T M(z) v``
  (:meth:`ShootingMethod.tangent_apply`; second derivatives of the map: only
  the Newton matrix, not the residual, uses them, so they cost convergence
  speed, not accuracy);
* the convergence test ``max|F| <= tol (1 + max|x|)`` and ``|g| <= tol``
  (``lin.res = max(max|F|, |g| (1 + max|x|))``);
* the second parameter's box is an engine limit (``Engine(limits=...)``:
  the last point is corrected onto its edge); the engine's multiplier tests
  see no multiplier (:meth:`CurveMethod.tested`: the critical one is on the
  circle everywhere), so no caps near the unit circle; kinks of the RK4 map
  are leapt over (:attr:`CurveMethod.leap_kinks`).

The method is shooting on the RK4 map of the orbit (its integrator and
``periods``), which is what the brute-force 2-D motion maps iterate: the
curves are drawn over them in the same coordinates.  Collocation orbits are
not supported here (their curves would need the second derivatives of the
collocation equations); a collocated special point is continued with
shooting on ``RK4(steps_per_period=...)`` given as ``integrator``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from casgear.errors import ConvergenceError, InputError, Status
from casgear.orbits import protocol
from casgear.orbits.engine import Engine, Point, run_direction
from casgear.orbits.kinds import Stop
from casgear.orbits.orbit import PeriodicOrbit, Shooting
from casgear.orbits.points import ContinuationSettings
from casgear.orbits.protocol import CondensedLinearisation, OrbitMethod
from casgear.solve.settings import check_float, check_int

__all__ = ["continuation_2p", "Curve2p", "CODIM2_KINDS", "CurveMethod"]

#: Bifurcations that :func:`continuation_2p` follows.
CODIM2_KINDS = ("period-doubling", "fold")


@dataclass(eq=False)
class Curve2p:
    """A curve of folds or period doublings in two parameters.

    Attributes
    ----------
    system : System
    kind : {"period-doubling", "fold"}
    params : (str, str)
    bounds : ((lo1, hi1), (lo2, hi2))
    periods : int
        Base periods of the orbit that bifurcates.
    points : list of PeriodicOrbit
        The critical orbit at every curve point, in order along the curve.
    s : ndarray
        Arclength (0 at the start, negative backward).
    status : Status
    stops : dict
        Per direction: ``bound``, ``max-steps``, ``closed-loop`` or the failure.
    seconds : float
    leaps : list of (p1, p2)
        Where the corrector could not follow the curve through a kink of
        the RK4 map (the test function jumps there: a contact change passing
        an RK4 stage) and leapt over it; the curve has a gap after each.
    """

    system: Any = field(repr=False)
    kind: str
    params: tuple[str, str]
    bounds: tuple[tuple[float, float], tuple[float, float]]
    periods: int
    points: list[PeriodicOrbit]
    s: np.ndarray
    status: Status
    stops: dict[str, str]
    seconds: float = 0.0
    settings: dict = field(default_factory=dict)
    leaps: list = field(default_factory=list)
    _rows: list[dict] = field(default_factory=list, repr=False)

    @property
    def ok(self) -> bool:
        return self.status.ok

    @property
    def values(self) -> np.ndarray:
        """``(n, 2)``: the two parameters along the curve."""
        return np.array([[r[self.params[0]], r[self.params[1]]] for r in self._rows])

    def frame(self):
        """One row per curve point: ``kind``, ``step``, ``s``, the two
        parameters, ``mu_re``/``mu_im`` (the critical multiplier, -1 or +1 to
        the tolerance), ``n_unstable_other`` (multipliers outside the unit
        circle besides the critical one: where it changes, another
        multiplier crosses too, a codimension-two point), ``g`` (the test
        function's residual), ``x0_<state>``."""
        import pandas as pd

        df = pd.DataFrame(self._rows)
        if len(df):
            df.insert(0, "kind", self.kind)
        df.attrs.update(p1=self.params[0], p2=self.params[1])
        return df

    def metadata(self) -> dict[str, Any]:
        from casgear.io import provenance

        o = self.points[0] if self.points else None
        return provenance(self.system, codim2={
            "kind": self.kind, "params": list(self.params), "bounds": [list(b) for b in self.bounds],
            "periods": int(self.periods), "status": self.status.code, "message": self.status.message,
            "stops": dict(self.stops), "seconds": float(self.seconds), "settings": dict(self.settings),
            "integrator": o.integrator.as_dict() if o is not None else None,
            "p": [float(v) for v in o.p] if o is not None else None})

    def save(self, path) -> Any:
        """Write :meth:`frame` to parquet (atomic, with :meth:`metadata`)."""
        from casgear.io import write_table

        return write_table(self.frame(), path, self.metadata())


class _Borders:
    """The context of a curve point: the borders ``b``, ``c`` of the bordered test function."""

    __slots__ = ("b", "c")

    def __init__(self, b, c):
        self.b, self.c = np.asarray(b, dtype=float).copy(), np.asarray(c, dtype=float).copy()

    @classmethod
    def of(cls, A) -> "_Borders":
        """From the singular vectors of ``A``'s smallest singular value."""
        U, _, Vt = np.linalg.svd(A)
        return cls(U[:, -1], Vt[-1])


class _CurveLin(CondensedLinearisation):
    """The extended system's linearisation at one point (module docstring)."""

    def __init__(self, inner, F, g, A, b, ctx, x0, xscale, res):
        self.inner = inner                      # the shooting method's linearisation of the orbit
        self.nx = x0.size                       # x and p2: what cx of a bordering row acts on
        self.x0 = x0
        self.F = F
        self.q = F
        self.g = g
        self.A, self.b = A, b
        self.ctx = ctx
        self.xscale = xscale
        self.res = res
        self.Px = inner.Px
        self.Pl = inner.Pl

    def back(self, z, dl, residual):
        return z

    def condensed_rhs(self, F):
        return self.q if F is None else F

    def factors(self):
        return self.inner.factors()


class CurveMethod(OrbitMethod):
    """The curve of folds or period doublings of one orbit's map in two
    parameters as a method of the protocol (module docstring).

    Parameters
    ----------
    shoot : ShootingMethod
        Single shooting of the forced orbit, its ``index`` the first
        parameter; its map and tangents are the curve's.
    i2 : int
        Index of the second parameter.
    kind : {"period-doubling", "fold"}
    """

    supports_chord = False     # a residual costs the linearisation's sweep (g needs M)
    leap_kinks = True
    near_step_default = 0.0

    def __init__(self, shoot, i2: int, kind: str):
        super().__init__(shoot.system, shoot.p_base, index=shoot.index, periods=shoot.periods,
                         cycle0=shoot.cycle0, settings=shoot.settings)
        self.shoot = shoot
        self.i2 = int(i2)
        self.kind = kind
        self.sign = 1.0 if kind == "period-doubling" else -1.0
        self.n = shoot.nx                      # states
        self.nx = self.n + 1                   # the start vector the metric sees: (x, p2)
        self.name = f"{kind} curve ({shoot.name})"

    # --- the problem ------------------------------------------------------------------
    def metric(self, theta):
        A = np.full(self.nx, theta / self.n)
        A[-1] = 1.0 - theta
        return A, 1.0 - theta

    def tested(self, mu):
        return np.zeros(0, dtype=complex)

    def p_full(self, lam, p2) -> np.ndarray:
        """The full parameter vector at ``(p1, p2) = (lam, p2)``; ConvergenceError outside their ranges."""
        self.check_lam(lam)
        name = self.system.params[self.i2]
        lo, hi = self.system.param_bounds.get(name, (-np.inf, np.inf))
        if not (np.isfinite(p2) and lo <= p2 <= hi):
            raise ConvergenceError(f"{name} = {p2!r} left its allowed range [{lo}, {hi}]")
        p = self.p_at(lam)
        p[self.i2] = p2
        return p

    def initial(self, x0, *, period_guess=None, lam=None):
        x = np.asarray(x0, dtype=float).ravel()
        p2 = float(self.p_base[self.i2])
        lin, _ = self.shoot.sweep_at(x, self.p_full(lam, p2))
        return _Borders.of(lin.Px + self.sign * np.eye(self.n)), np.append(x, p2)

    def start(self, orbit):
        return self.initial(orbit.x0, lam=float(orbit.p[self.index]))

    def x0(self, ctx, w):
        return np.asarray(w[:self.nx], dtype=float)

    def _split(self, w):
        w = np.asarray(w, dtype=float)
        return w[:self.n], float(w[self.n])

    # --- residual and linearisation -------------------------------------------------
    def _g(self, M, ctx):
        A = M + self.sign * np.eye(self.n)
        v, g = protocol.bordered_solve(A, ctx.b, ctx.c, 0.0, np.zeros(self.n), 1.0)
        wl, _ = protocol.bordered_solve(A.T, ctx.c, ctx.b, 0.0, np.zeros(self.n), 1.0)
        return g, v, wl

    def residual(self, ctx, w, lam):
        x, p2 = self._split(w)
        lin, _ = self.shoot.sweep_at(x, self.p_full(lam, p2))
        g, _, _ = self._g(lin.Px, ctx)
        return np.append(lin.F, g), lin.xscale

    def linearize(self, ctx, w, lam):
        n = self.n
        x, p2 = self._split(w)
        p = self.p_full(lam, p2)
        lin, Pc = self.shoot.sweep_at(x, p, cols=(self.i2,))
        g, v, wl = self._g(lin.Px, ctx)
        if not (np.isfinite(g) and np.all(np.isfinite(v)) and np.all(np.isfinite(wl))):
            raise ConvergenceError("the bordered test function is not finite")
        # g_z = -w^T (dA/dz) v = -d/dz (w^T M(z) v), central differences in z = (x, p1, p2)
        u = np.concatenate([x, [lam, p2]])
        gz = np.empty(n + 2)
        for j in range(n + 2):
            h = 1e-6 * (1.0 + abs(u[j]))
            vals = []
            for hj in (h, -h):
                xs, ps = x.copy(), p.copy()
                if j < n:
                    xs[j] += hj
                else:
                    ps[self.index if j == n else self.i2] += hj
                vals.append(float(wl @ self.shoot.tangent_apply(xs, ps, v)))
            gz[j] = -(vals[0] - vals[1]) / (2 * h)
        A = np.empty((n + 1, n + 1))
        A[:n, :n] = lin.Px - np.eye(n)
        A[:n, n] = Pc[:, 0]
        A[n, :n] = gz[:n]
        A[n, n] = gz[n + 1]
        b = np.append(lin.Pl, gz[n])
        xs = lin.xscale
        res = max(lin.res, abs(g) * xs)
        # the borders refreshed to this point's null vectors: the context a converged point keeps
        fresh = _Borders(wl / np.linalg.norm(wl), v / np.linalg.norm(v))
        return _CurveLin(lin, np.append(lin.F, g), float(g), A, b, fresh, np.append(x, p2), xs, res)

    # --- results ------------------------------------------------------------------------
    def _shoot_at(self, lam, p2):
        return self.shoot.like(p=self.p_full(lam, p2))

    def orbit(self, ctx, w, lam, lin, *, mu=None, iterations=0, status=None, history=(), full=False):
        x, p2 = self._split(w)
        o = self._shoot_at(lam, p2).orbit(None, x, lam, lin.inner, mu=mu, iterations=iterations, status=status,
                                          history=history, full=full)
        o.extra["codim2"] = self.kind
        return o

    def profile(self, ctx, w, lam, lin):
        x, p2 = self._split(w)
        return self._shoot_at(lam, p2).profile(None, x, lam, lin.inner)

    def doubled(self, ctx, w, lam):
        raise InputError("a curve of bifurcations has no period-doubling switching")

    def refined(self):
        raise InputError("a curve of bifurcations has no refined method")


def continuation_2p(point, params: Sequence[str], bounds, *, kind: str | None = None, ds: float = 0.01,
                    ds_min: float = 1e-6, ds_max: float = 0.05, max_steps: int = 400, direction: str = "both",
                    theta: float = 0.5, tol: float = 1e-10, max_iter: int = 10, integrator=None,
                    show_progress: bool = False) -> Curve2p:
    """Follow a fold or a period doubling of a periodic orbit in two parameters.

    Parameters
    ----------
    point : SpecialPoint or PeriodicOrbit
        A localised ``period-doubling`` or ``fold`` of a branch
        (:func:`continuation`), or an orbit close to one (then ``kind`` is
        required and the first parameter is adjusted, the second held, until
        the orbit is on the curve).
    params : (str, str)
        The two parameters, e.g. ``("omega", "backlash")``; the first is
        usually the branch's.
    bounds : ((lo1, hi1), (lo2, hi2))
        The box the curve stays in (the last point is corrected onto its edge).
    kind : {"period-doubling", "fold"}, optional
        Default: the special point's.
    ds, ds_min, ds_max, max_steps, direction, theta :
        As :class:`~casgear.orbits.ContinuationSettings` (steps in the
        metric of the module docstring; ``max_steps`` per direction; ``ds``
        above ``ds_max`` is taken as ``ds_max``).  The step control is the
        engine's (:func:`casgear.orbits.engine.run_direction`: grown 1.5x
        after at most 3 corrector iterations, shrunk 0.7x after 6 or more, a
        step whose tangent turns by more than 0.5 rad retried shorter).
    tol : float
        Newton: ``max|F| <= tol (1 + max|x|)``, ``|g| <= tol``.
    max_iter : int
        Newton iterations per step (25 for a leap over a kink).
    integrator : RK4, optional
        The map (default: the orbit's; required for a collocated point).

    Returns
    -------
    Curve2p
        ``status`` ``not-converged`` when a direction stopped on a failing
        corrector or ran out of ``max_steps`` before a bound (``stops`` says
        where), as :class:`~casgear.orbits.Branch`.

    Raises
    ------
    InputError
        Bad parameters, bounds, kind or point.
    """
    from casgear.orbits.points import SpecialPoint

    t_start = time.perf_counter()
    if isinstance(point, SpecialPoint):
        orbit = point.orbit
        kind = kind or point.kind
    elif isinstance(point, PeriodicOrbit):
        orbit = point
    else:
        raise InputError(f"point: got {type(point).__name__}, must be a SpecialPoint or a PeriodicOrbit")
    if kind not in CODIM2_KINDS:
        raise InputError(f"kind = {kind!r}: two-parameter continuation follows {' or '.join(CODIM2_KINDS)}")
    if orbit is None or not orbit.ok:
        raise InputError("point: its orbit did not converge")
    sysm = orbit.system
    params = tuple(params)
    if len(params) != 2 or params[0] == params[1] or any(p not in sysm.params for p in params):
        raise InputError(f"params = {params!r}: two different parameters of {sysm.name!r} ({', '.join(sysm.params)})")
    try:
        (lo1, hi1), (lo2, hi2) = ((float(a), float(b)) for a, b in bounds)
    except (TypeError, ValueError):
        raise InputError(f"bounds = {bounds!r}: must be ((lo1, hi1), (lo2, hi2))") from None
    if not (lo1 < hi1 and lo2 < hi2):
        raise InputError(f"bounds = {bounds!r}: each must have lo < hi")
    if direction not in ("both", "forward", "backward"):
        raise InputError(f"direction = {direction!r}: must be 'both', 'forward' or 'backward'")
    ds = check_float("ds", ds, "-", lo=0, lo_open=True)
    ds_min = check_float("ds_min", ds_min, "-", lo=0, lo_open=True)
    ds_max = check_float("ds_max", ds_max, "-", lo=ds_min)
    max_steps = check_int("max_steps", max_steps, 1, "steps")
    theta = check_float("theta", theta, "-", lo=0, hi=1, lo_open=True, hi_open=True)
    if orbit.autonomous:
        raise InputError("point: autonomous orbits are not supported")
    if not isinstance(orbit.settings, Shooting) or orbit.method != "shooting":
        if integrator is None and orbit.integrator is None:
            raise InputError("point: a collocated orbit; give integrator=RK4(...) (the map the curve is "
                             "continued on) or start from a shooting orbit")
    if integrator is not None:
        orbit = orbit.replace(integrator=integrator)
    elif orbit.integrator is None:
        raise InputError("point: the orbit has no RK4 map; give integrator=")
    i1, i2 = sysm.param_index(params[0]), sysm.param_index(params[1])
    q0 = np.array([orbit.p[i1], orbit.p[i2]], dtype=float)
    if not (lo1 <= q0[0] <= hi1 and lo2 <= q0[1] <= hi2):
        raise InputError(f"bounds: the point ({params[0]} = {q0[0]:g}, {params[1]} = {q0[1]:g}) lies outside")
    st = ContinuationSettings(ds=min(ds, ds_max), ds_min=min(ds_min, ds), ds_max=ds_max, max_steps=max_steps,
                              theta=theta, tol=tol, max_iter=max_iter, grow=1.5, shrink=0.7, fast_iter=3,
                              slow_iter=6, max_angle=0.5, scan=0, near_step=0.0, detect=(), closed_loop=True)
    shoot = protocol.method_for(Shooting(), sysm, orbit.p, index=i1, periods=orbit.periods, cycle0=orbit.cycle0,
                                integrator=orbit.integrator)
    meth = CurveMethod(shoot, i2, kind)
    nx = meth.nx
    e2 = np.zeros(nx)
    e2[-1] = 1.0
    eng = Engine(meth, st, (lo1, hi1), params[0], show_progress=show_progress, limits=[(e2, lo2, hi2, params[1])])
    # --- onto the curve: the first parameter free, the second held -------------------------
    try:
        ctx, w = meth.start(orbit)
        ctx, w, lam, lin, it = eng.correct(ctx, w, float(q0[0]), (e2, 0.0), float(q0[1]))
        start = eng.finish(Point(meth, ctx, w, lam, lin, it), None)
    except (ConvergenceError, np.linalg.LinAlgError) as exc:
        raise InputError(f"point: no {kind} curve found near it ({exc}); start from a localised special point") \
            from None
    # --- both directions by the engine ------------------------------------------------
    halves: dict[int, dict] = {}
    stops: dict[str, str] = {}
    status = Status()
    for d in {"both": (1, -1), "forward": (1,), "backward": (-1,)}[direction]:
        name = "forward" if d > 0 else "backward"
        h = {"pts": [], "special": [], "done": False, "reason": "", "message": "", "ds": st.ds}
        run_direction(eng, start, d, h, (lo1, hi1), st, None, halves)
        halves[d] = h
        stop = Stop(h["reason"])
        if stop == Stop.CORRECTOR_FAILED:
            last = h["pts"][-1] if h["pts"] else start
            why = h["message"].split(" (", 1)[1][:-1] if " (" in h["message"] else h["message"]
            stops[name] = (f"corrector failed at {params[0]} = {last.lam:.8g}, {params[1]} = {last.x0[-1]:.8g} "
                           f"({why})")
            status = Status("not-converged", f"{name}: {stops[name]}")
        else:
            stops[name] = stop.value
            if not stop.complete and status.ok:
                # the step budget ran out before a bound: the curve is incomplete (as a Branch)
                status = Status("not-converged", f"{name}: {h['message'] or stop.value}")
        if stop == Stop.CLOSED_LOOP:
            break
    pts = list(reversed(halves.get(-1, {"pts": []})["pts"])) + [start] + halves.get(1, {"pts": []})["pts"]
    leaps = [(float(p_.lam), float(p_.x0[-1])) for d in (1, -1) for p_ in halves.get(d, {}).get("leaps", [])]
    rows, orbits = [], []
    for i, p_ in enumerate(pts):
        r, o = _record(meth, p_, i, params)
        rows.append(r)
        orbits.append(o)
    return Curve2p(system=sysm, kind=kind, params=params, bounds=((lo1, hi1), (lo2, hi2)), periods=meth.periods,
                   points=orbits, s=np.array([r["s"] for r in rows]), status=status, stops=stops,
                   seconds=time.perf_counter() - t_start,
                   settings={"ds": ds, "ds_min": ds_min, "ds_max": ds_max, "max_steps": max_steps, "theta": theta,
                             "tol": tol, "max_iter": max_iter}, leaps=leaps, _rows=rows)


def _record(meth: CurveMethod, pt: Point, step: int, params) -> tuple[dict, PeriodicOrbit]:
    """A row of :meth:`Curve2p.frame` and the critical orbit of a curve point."""
    mu = np.asarray(pt.mu, dtype=complex)
    i_c = int(np.argmin(np.abs(mu + meth.sign)))
    crit = mu[i_c]
    others = np.delete(mu, i_c)
    x, p2 = pt.x0[:meth.n], float(pt.x0[-1])
    r = {"step": int(step), "s": float(pt.s), params[0]: float(pt.lam), params[1]: p2,
         "mu_re": float(crit.real), "mu_im": float(crit.imag),
         "n_unstable_other": int(np.sum(np.abs(others) > 1 + 1e-9)), "g": float(pt.lin.g)}
    for i, st_ in enumerate(meth.system.states):
        r[f"x0_{st_}"] = float(x[i])
    return r, meth.orbit(pt.ctx, pt.w, pt.lam, pt.lin, mu=pt.mu, iterations=pt.iters)
