"""Two-parameter continuation of folds and period doublings of periodic orbits.

::

    from casgear.orbits import continuation, continuation_2p
    branch = continuation(orbit, "omega", (0.3, 0.7))
    pd = branch.special("period-doubling")[0]
    curve = continuation_2p(pd, ("omega", "backlash"), ((0.3, 0.8), (0.1, 3.0)))
    curve.frame()            # omega, backlash, x0, the critical multiplier along the curve

Formulation (a minimally extended system, Govaerts 2000)
--------------------------------------------------------
Unknowns ``u = (x, p1, p2)``, ``x`` the start state of a ``k``-period orbit of
the RK4 map (shooting), equations

* the orbit: ``F(x, p) = P^k(x; p) - x = 0`` (``nx`` equations);
* the bifurcation: ``g(x, p) = 0``, the bordered test function of
  ``A = M -+ I`` (``M`` the monodromy; ``+ I`` for a period doubling,
  ``- I`` for a fold)::

      [ A    b ] [ v ]   [ 0 ]
      [ c^T  0 ] [ g ] = [ 1 ]

  ``b``, ``c`` approximate the left and right null vectors of ``A`` (taken
  at the start, refreshed along the curve); ``g`` vanishes exactly where
  ``A`` is singular, and is regular there when the null space is simple
  (a Jordan block, e.g. the conservative Mathieu boundary, is fine).

``nx + 1`` equations in ``nx + 2`` unknowns: a curve, followed by
pseudo-arclength in ``(x, p1, p2)`` with the metric ``theta/nx |dx|^2 +
(1 - theta)(dp1^2 + dp2^2)``.  The Jacobian: ``[M - I, dP/dp1, dP/dp2]``
from the compiled state-and-parameter tangent (``advance_tangent_p``,
exact for the discrete map), and ``g_z = -w^T (dA/dz) v`` (``w`` the
bordered system's left solution) by central differences of ``w^T M(z) v``
(second derivatives of the map; only the Newton matrix, not the residual,
uses them, so they cost convergence speed, not accuracy).

The method is shooting on the RK4 map of the orbit (its integrator and
``periods``), which is what the brute-force 2-D motion maps iterate: the
curves are drawn over them in the same coordinates.  Collocation orbits are
not supported here (their curves would need the second derivatives of the
collocation equations); a collocated special point is continued with
shooting on ``RK4(steps_per_period=...)`` given as ``integrator``.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from casgear.errors import ConvergenceError, InputError, Status
from casgear.orbits.orbit import PeriodicOrbit, Shooting, sort_multipliers
from casgear.solve.buffered import Buffered
from casgear.solve.settings import check_float, check_int

__all__ = ["continuation_2p", "Curve2p", "CODIM2_KINDS"]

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
            "integrator": o.integrator.as_dict() if o is not None and hasattr(o.integrator, "as_dict") else None,
            "p": [float(v) for v in o.p] if o is not None else None})

    def save(self, path) -> Any:
        """Write :meth:`frame` to parquet (atomic, with :meth:`metadata`)."""
        from casgear.io import write_table

        return write_table(self.frame(), path, self.metadata())


class _FastMap:
    """One base period of a PeriodMap (state and parameter tangents) through
    buffered calls of its compiled functions; the PeriodMap's public methods
    when its internals are not what this expects."""

    def __init__(self, pm):
        self.pm = pm
        self.nx, self.npar = pm.system.nx, pm.system.n_params
        self.pc = pm.period_cycles
        self._st: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        try:
            self.base = Buffered(pm._f["base"])
            self.tang = Buffered(pm._param_tangent())
            self.ok = True
        except Exception:  # noqa: BLE001 - fall back to the public methods
            self.ok = False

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
        return self.base(x, s0, E, p, float(c))[0].ravel()

    def tangent_p(self, x, p, c):
        if not self.ok:
            return self.pm.advance_tangent_p(x, p, cycle0=c)
        nx, npar = self.nx, self.npar
        z0 = np.concatenate([x, np.eye(nx).ravel(order="F"), np.zeros(nx * npar)])
        s0, E = self._static(c)
        z = self.tang(z0, s0, E, p, float(c))[0].ravel()
        AB = z[nx:].reshape(nx, nx + npar, order="F")
        return z[:nx], AB[:, :nx], AB[:, nx:]


class _Shoot2:
    """The k-period RK4 map and its derivatives in ``(x, p1, p2)``."""

    def __init__(self, orbit: PeriodicOrbit, i1: int, i2: int):
        from casgear.solve.simulation import solver_for

        self.system = orbit.system
        self.pm = solver_for(orbit.system, orbit.integrator)
        self.fast = _FastMap(self.pm)
        self.k, self.c0 = int(orbit.periods), int(orbit.cycle0)
        self.p0 = np.asarray(orbit.p, dtype=float).copy()
        self.i1, self.i2 = i1, i2
        self.nx = orbit.system.nx

    def p_at(self, q):
        p = self.p0.copy()
        p[self.i1], p[self.i2] = q
        return p

    def check(self, q):
        sysm = self.system
        for i, v in zip((self.i1, self.i2), q):
            name = sysm.params[i]
            lo, hi = sysm.param_bounds.get(name, (-np.inf, np.inf))
            if not (np.isfinite(v) and lo <= v <= hi):
                raise ConvergenceError(f"{name} = {v!r} left its allowed range [{lo}, {hi}]")

    def lin(self, x, q):
        """``F``, the period Jacobians, ``M`` and ``[dP/dp1, dP/dp2]``."""
        self.check(q)
        p = self.p_at(q)
        xj = np.asarray(x, dtype=float)
        Js = []
        Bt = np.zeros((self.nx, 2))
        for j in range(self.k):
            xj, A, B = self.fast.tangent_p(xj, p, self.c0 + j)
            if not (np.all(np.isfinite(xj)) and np.all(np.isfinite(A))):
                raise ConvergenceError("the RK4 map diverged")
            Bt = A @ Bt + B[:, [self.i1, self.i2]]
            Js.append(A)
        from casgear.orbits import floquet

        return xj - x, Js, floquet.product(Js), Bt

    def Mv(self, x, q, v):
        """``M(x, q) v``: the k-period tangent map applied to ``v``."""
        self.check(q)
        p = self.p_at(q)
        xj = np.asarray(x, dtype=float)
        for j in range(self.k):
            xj, A, _ = self.fast.tangent_p(xj, p, self.c0 + j)
            v = A @ v
        return v


def _bordered_g(A, b, c):
    n = A.shape[0]
    K = np.zeros((n + 1, n + 1))
    K[:n, :n] = A
    K[:n, n] = b
    K[n, :n] = c
    sol = np.linalg.solve(K, np.append(np.zeros(n), 1.0))
    solT = np.linalg.solve(K.T, np.append(np.zeros(n), 1.0))
    return float(sol[n]), sol[:n], solT[:n]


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
        metric of the module docstring; ``max_steps`` per direction).
    tol : float
        Newton: ``max|F| <= tol (1 + max|x|)``, ``|g| <= tol``.
    integrator : RK4, optional
        The map (default: the orbit's; required for a collocated point).

    Returns
    -------
    Curve2p
        ``status`` ``not-converged`` when a direction stopped on a failing
        corrector (``stops`` says where).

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
    m = _Shoot2(orbit, i1, i2)
    nx = m.nx
    sign = 1.0 if kind == "period-doubling" else -1.0
    Wx, Wp = theta / nx, 1.0 - theta
    q0 = np.array([orbit.p[i1], orbit.p[i2]], dtype=float)
    if not (lo1 <= q0[0] <= hi1 and lo2 <= q0[1] <= hi2):
        raise InputError(f"bounds: the point ({params[0]} = {q0[0]:g}, {params[1]} = {q0[1]:g}) lies outside")

    state = {"b": None, "c": None}

    def borders(M):
        A = M + sign * np.eye(nx)
        U, S, Vt = np.linalg.svd(A)
        state["b"], state["c"] = U[:, -1].copy(), Vt[-1].copy()

    def evaluate(u, jac=True):
        x, q = u[:nx], u[nx:]
        F, Js, M, Bq = m.lin(x, q)
        A = M + sign * np.eye(nx)
        g, v, w = _bordered_g(A, state["b"], state["c"])
        out = {"F": F, "g": g, "M": M, "Bq": Bq, "Js": Js, "v": v, "w": w}
        if jac:
            # g_z = -w^T (dA/dz) v = -d/dz (w^T M(z) v), central differences
            gz = np.zeros(nx + 2)
            for j in range(nx + 2):
                h = 1e-6 * (1.0 + abs(u[j]))
                up, um = u.copy(), u.copy()
                up[j] += h
                um[j] -= h
                fp = w @ m.Mv(up[:nx], up[nx:], v)
                fm = w @ m.Mv(um[:nx], um[nx:], v)
                gz[j] = -(fp - fm) / (2 * h)
            out["gz"] = gz
            J = np.zeros((nx + 1, nx + 2))
            J[:nx, :nx] = M - np.eye(nx)
            J[:nx, nx:] = Bq
            J[nx] = gz
            out["J"] = J
        return out

    def converged(u, ev):
        return (float(np.max(np.abs(ev["F"]))) <= tol * (1 + float(np.max(np.abs(u[:nx])))) and
                abs(ev["g"]) <= tol)

    def correct(u, row, target, max_it=None):
        """Newton on ``F = 0, g = 0, row . u = target``."""
        res0 = None
        max_it = max_iter if max_it is None else max_it
        for it in range(max_it + 1):
            ev = evaluate(u)
            N = float(row @ u - target)
            r = max(float(np.max(np.abs(ev["F"]))), abs(ev["g"]))
            if not np.isfinite(r):
                raise ConvergenceError("non-finite residual")
            if converged(u, ev) and abs(N) <= tol * (1 + abs(target)):
                return u, ev, it
            if it == max_it or (res0 is not None and r > 1e3 * max(res0, tol)):
                break
            res0 = r if res0 is None else min(res0, r)
            K = np.vstack([ev["J"], row[None, :]])
            du = np.linalg.solve(K, -np.concatenate([ev["F"], [ev["g"], N]]))
            if not np.all(np.isfinite(du)):
                raise ConvergenceError("singular Newton matrix")
            u = u + du
        raise ConvergenceError(f"no convergence in {max_it} iterations")

    def tangent(ev, ref):
        K = np.vstack([ev["J"], (np.concatenate([Wx * ref[:nx], Wp * ref[nx:]]))[None, :]])
        t = np.linalg.solve(K, np.append(np.zeros(nx + 1), 1.0))
        nrm = math.sqrt(Wx * t[:nx] @ t[:nx] + Wp * t[nx:] @ t[nx:])
        return t / nrm

    def dot(a, b):
        return float(Wx * a[:nx] @ b[:nx] + Wp * a[nx:] @ b[nx:])

    # --- onto the curve: the first parameter free, the second held ---------
    u0 = np.concatenate([orbit.x0, q0])
    _, _, M0, _ = m.lin(orbit.x0, q0)
    borders(M0)
    row = np.zeros(nx + 2)
    row[nx + 1] = 1.0
    try:
        u0, ev0, _ = correct(u0, row, q0[1])
    except (ConvergenceError, np.linalg.LinAlgError) as exc:
        raise InputError(f"point: no {kind} curve found near it ({exc}); start from a localised special point") \
            from None
    borders(ev0["M"])
    ev0 = evaluate(u0)
    ref0 = np.zeros(nx + 2)
    ref0[nx] = 1.0
    try:
        t0 = tangent(ev0, ref0)
    except np.linalg.LinAlgError:
        ref0 = np.zeros(nx + 2)
        ref0[nx + 1] = 1.0
        t0 = tangent(ev0, ref0)

    def record(u, ev, step, s):
        x, q = u[:nx], u[nx:]
        from casgear.orbits import floquet

        mu = floquet.multipliers(ev["Js"])
        i_c = int(np.argmin(np.abs(mu + sign)))
        crit = mu[i_c]
        others = np.delete(mu, i_c)
        r = {"step": int(step), "s": float(s), params[0]: float(q[0]), params[1]: float(q[1]),
             "mu_re": float(crit.real), "mu_im": float(crit.imag),
             "n_unstable_other": int(np.sum(np.abs(others) > 1 + 1e-9)), "g": float(ev["g"])}
        for i, st_ in enumerate(sysm.states):
            r[f"x0_{st_}"] = float(x[i])
        p = m.p_at(q)
        T = sysm.base_period(p)
        orb = PeriodicOrbit(system=sysm, p=p, x0=x.copy(), periods=m.k, cycle0=m.c0, period=m.k * T,
                            autonomous=False, method="shooting", settings=Shooting(), integrator=m.pm.settings,
                            status=Status(), residual=float(np.max(np.abs(ev["F"]))), iterations=0,
                            monodromy=ev["M"], multipliers=sort_multipliers(mu), points=x[None, :].copy(),
                            extra={"codim2": kind})
        return r, orb

    halves = {}
    stops = {}
    leaps: list[tuple[float, float]] = []
    status = Status()
    dirs = {"both": (1, -1), "forward": (1,), "backward": (-1,)}[direction]
    bar = None
    if show_progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=max_steps * len(dirs), desc=f"{kind} curve", unit="step", leave=False)
    box = ((lo1, hi1), (lo2, hi2))
    try:
        for d in dirs:
            name = "forward" if d > 0 else "backward"
            u, ev, t = u0.copy(), ev0, d * t0
            state_b, state_c = state["b"].copy(), state["c"].copy()
            pts = []
            h = ds
            s_acc = 0.0
            reason = "max-steps"
            n = 0
            while n < max_steps:
                try:
                    pred = u + h * t
                    row = np.concatenate([Wx * t[:nx], Wp * t[nx:]])
                    un, evn, it = correct(pred, row, row @ u + h)
                    tn = tangent(evn, t)
                    if dot(tn, t) < math.cos(0.5) and h > 4 * ds_min:
                        raise ConvergenceError("tangent turned too much")
                except (ConvergenceError, np.linalg.LinAlgError) as exc:
                    if h <= ds_min * 1.0001:
                        # the RK4 map is only piecewise smooth: where the orbit crosses a
                        # kink (a contact change passing an RK4 stage) the test function
                        # jumps and the curve has a gap; leap over it
                        leap = None
                        for hl in ds_min * np.array([30.0, 300.0, 3000.0, 30000.0]):
                            if hl > ds_max:
                                break
                            try:
                                row = np.concatenate([Wx * t[:nx], Wp * t[nx:]])
                                un, evn, it = correct(u + hl * t, row, row @ u + hl, max_it=25)
                                tn = tangent(evn, t)
                                leap = hl
                                break
                            except (ConvergenceError, np.linalg.LinAlgError):
                                continue
                        if leap is None:
                            reason = (f"corrector failed at {params[0]} = {u[nx]:.8g}, {params[1]} = "
                                      f"{u[nx + 1]:.8g} ({exc})")
                            status = Status("not-converged", f"{name}: {reason}")
                            break
                        leaps.append((float(u[nx]), float(u[nx + 1])))
                        h = leap
                    else:
                        h = max(0.5 * h, ds_min)
                        continue
                out = [j for j in range(2) if not (box[j][0] <= un[nx + j] <= box[j][1])]
                if out:
                    j = out[0]
                    edge = box[j][1] if un[nx + j] > box[j][1] else box[j][0]
                    frac = (edge - u[nx + j]) / (un[nx + j] - u[nx + j])
                    row_e = np.zeros(nx + 2)
                    row_e[nx + j] = 1.0
                    try:
                        ue, eve, _ = correct(u + frac * (un - u), row_e, edge)
                        s_acc += frac * h
                        pts.append((ue, eve, s_acc))
                    except (ConvergenceError, np.linalg.LinAlgError):
                        pass  # the last point inside stays the end
                    reason = "bound"
                    break
                s_acc += h
                pts.append((un, evn, s_acc))
                n += 1
                if bar is not None:
                    bar.update(1)
                if n >= 3 and math.sqrt(dot(un - u0, un - u0)) < 0.75 * h:
                    reason = "closed-loop"
                    break
                u, ev, t = un, evn, tn
                # refresh the borders to the current null vectors (keeps the bordered matrix well conditioned)
                state["b"], state["c"] = evn["w"] / np.linalg.norm(evn["w"]), evn["v"] / np.linalg.norm(evn["v"])
                ev = evaluate(u)
                if it <= 3:
                    h = min(1.5 * h, ds_max)
                elif it >= 6:
                    h = max(0.7 * h, ds_min)
            state["b"], state["c"] = state_b, state_c
            halves[d] = pts
            stops[name] = reason
            if reason == "closed-loop":
                break
    finally:
        if bar is not None:
            bar.close()
    ordered = []
    for un, evn, s in reversed(halves.get(-1, [])):
        ordered.append((un, evn, -s))
    ordered.append((u0, ev0, 0.0))
    for un, evn, s in halves.get(1, []):
        ordered.append((un, evn, s))
    rows, orbits = [], []
    for i, (un, evn, s) in enumerate(ordered):
        r, o = record(un, evn, i, s)
        rows.append(r)
        orbits.append(o)
    return Curve2p(system=sysm, kind=kind, params=params, bounds=box, periods=m.k, points=orbits,
                   s=np.array([r["s"] for r in rows]), status=status, stops=stops,
                   seconds=time.perf_counter() - t_start,
                   settings={"ds": ds, "ds_min": ds_min, "ds_max": ds_max, "max_steps": max_steps, "theta": theta,
                             "tol": tol, "max_iter": max_iter}, leaps=leaps, _rows=rows)
