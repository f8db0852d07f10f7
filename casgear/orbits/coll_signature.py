"""Collocation's building blocks: the tableau, the contact signature of an
orbit (its segment boundaries and the branch of every dead zone on each
segment), its detection on a trajectory, and the node functions the
collocation evaluates (docs/orbits.md, "Collocation in detail").

Every use of the dead zones goes through :class:`casgear.orbits.switching.DeadZones`.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import casadi as ca
import numpy as np

from casgear.errors import ConvergenceError, InputError
from casgear.orbits.nodes import NodeFunctions, node_functions
from casgear.orbits.switching import DeadZones
from casgear.solve.settings import check_int

__all__ = ["Tableau", "tableau", "Boundary", "Signature", "signature_from_trajectory", "fixed_sigmas",
           "collocation_functions", "MODE_TOL", "MERGE_TOL", "SIMULTANEOUS_TOL"]

#: A sampled deflection counts as off its segment's branch only beyond this
#: (units of the deflection): below it the orbit grazes, either signature fits.
MODE_TOL = 1e-9

#: Fixed boundaries closer than this (fraction of the window) are merged.
MERGE_TOL = 1e-12

#: Switchings of different variables closer than this (fraction of the
#: window) in the guess are one event (symmetric meshes switch together).
SIMULTANEOUS_TOL = 1e-9


# ---------------------------------------------------------------------------
# the collocation tableau
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Tableau:
    """Collocation data of one interval, in the local coordinate ``s in [0, 1]``.

    Attributes
    ----------
    degree : int
    scheme : str
    c : ndarray (d,)
        Collocation points.
    C : ndarray (d, d + 1)
        ``C[j, k] = l_k'(c_j)``: derivative at ``c_j`` of the Lagrange basis
        ``l_k`` on the points ``(0, c_1, ..., c_d)``.
    D : ndarray (d + 1,)
        ``D[k] = l_k(1)``: the interval's end value.
    weights : ndarray (d,)
        Quadrature weights of the collocation points on ``[0, 1]``.
    coef : ndarray (d + 1, d + 1)
        ``l_k(s) = sum_q coef[q, k] s^q``.
    """

    degree: int
    scheme: str
    c: np.ndarray
    C: np.ndarray
    D: np.ndarray
    weights: np.ndarray
    coef: np.ndarray

    def basis(self, s: np.ndarray) -> np.ndarray:
        """``l_k(s)`` for every ``s``: shape ``(len(s), d + 1)``."""
        s = np.asarray(s, dtype=float).ravel()
        return np.vander(s, self.degree + 1, increasing=True) @ self.coef


def tableau(degree: int, scheme: str = "legendre") -> Tableau:
    """The :class:`Tableau` of Gauss-Legendre or Radau IIA collocation.

    Gauss-Legendre of degree ``d`` is superconvergent of order ``2d`` at the
    interval ends, Radau IIA of order ``2d - 1`` (Hairer & Wanner, Solving
    ODEs II, IV.5); inside an interval both are of order ``d + 1``.
    """
    d = check_int("degree", degree, 1, "-", hi=12)
    if scheme not in ("legendre", "radau"):
        raise InputError(f"scheme = {scheme!r}: must be 'legendre' or 'radau'")
    return _tableau(d, scheme)


@functools.lru_cache(maxsize=None)
def _tableau(d: int, scheme: str) -> Tableau:
    """:func:`tableau` once per ``(degree, scheme)`` (a new problem per step of a
    continuation asked for it again: ~0.1 ms each); its arrays read-only."""
    c = np.array(ca.collocation_points(d, scheme), dtype=float)
    tp = np.concatenate([[0.0], c])
    coef = np.linalg.inv(np.vander(tp, d + 1, increasing=True))
    q = np.arange(d + 1)
    dcoef = coef[1:] * q[1:, None]
    C = np.vander(c, d, increasing=True) @ dcoef
    D = coef.sum(axis=0)
    coef_c = np.linalg.inv(np.vander(c, d, increasing=True))
    weights = (1.0 / (np.arange(d) + 1.0)) @ coef_c
    for a in (c, C, D, weights, coef):
        a.setflags(write=False)
    return Tableau(d, scheme, c, C, D, weights, coef)


# ---------------------------------------------------------------------------
# signature: boundaries and contact modes
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Boundary:
    """A segment boundary.

    Attributes
    ----------
    kind : {"fixed", "event"}
    sigma : float
        Fixed: position as a fraction of the orbit's window (0 and 1 are the
        orbit's start and end).  Events: NaN.
    var : int
        Events: index of the switching variable; fixed: -1.
    level : int
        Events: +1 for ``d = +b`` (drive flank), -1 for ``d = -b`` (back
        flank); fixed: 0.
    also : tuple of (var, level)
        Events: further switching variables that change at the same instant
        (identical meshes of a symmetric gear set switch together); the time
        is closed by ``var``'s condition, the others must then hold too
        (checked on the solution).
    """

    kind: str
    sigma: float = float("nan")
    var: int = -1
    level: int = 0
    also: tuple[tuple[int, int], ...] = ()

    @property
    def changes(self) -> tuple[tuple[int, int], ...]:
        """Every ``(var, level)`` this boundary toggles."""
        return ((self.var, self.level),) + tuple(self.also) if self.kind == "event" else ()


@dataclass(frozen=True, eq=False)
class Signature:
    """The contact signature of an orbit: its segment boundaries, the branch
    of every dead zone on each segment, and the boundary times (the event
    times as a guess or as solved).

    Attributes
    ----------
    boundaries : tuple of Boundary
        Sorted in time; the first and last are fixed (``sigma`` 0 and 1).
    modes : ndarray (n_segments, n_switch) of int
        ``modes[j, i]``: branch of dead zone ``i`` on segment ``j``
        (+1 drive flank, 0 separated, -1 back flank).
    times : ndarray (n_boundaries,)
        Boundary times ``tau``.
    names : tuple of str
        Switching variables.
    """

    boundaries: tuple[Boundary, ...]
    modes: np.ndarray
    times: np.ndarray
    names: tuple[str, ...] = ()

    @property
    def n_segments(self) -> int:
        return len(self.boundaries) - 1

    @property
    def event_index(self) -> np.ndarray:
        """Boundary indices of the events, in time order."""
        return np.array([j for j, b in enumerate(self.boundaries) if b.kind == "event"], dtype=int)

    def events(self) -> list[dict[str, Any]]:
        """One dict per event: time, variable name, level, modes before/after."""
        out = []
        for j in self.event_index:
            for var, lev in self.boundaries[j].changes:
                out.append({"tau": float(self.times[j]), "var": self.names[var] if self.names else var,
                            "level": int(lev), "before": int(self.modes[j - 1, var]),
                            "after": int(self.modes[j, var])})
        return out

    def same_pattern(self, other: "Signature") -> bool:
        """Same boundaries (kinds, variables, levels) and the same modes."""
        return (len(self.boundaries) == len(other.boundaries)
                and all((a.kind, a.var, a.level, a.also) == (b.kind, b.var, b.level, b.also)
                        for a, b in zip(self.boundaries, other.boundaries))
                and np.array_equal(self.modes, other.modes))

    def as_dict(self) -> dict[str, Any]:
        return {"boundaries": [{"kind": b.kind, "sigma": None if b.kind == "event" else float(b.sigma),
                                "var": int(b.var), "level": int(b.level),
                                "also": [list(map(int, a)) for a in b.also]} for b in self.boundaries],
                "times": [float(t) for t in self.times], "modes": self.modes.tolist(), "names": list(self.names)}


def fixed_sigmas(system, events: bool, periods: int, cycle0: int, autonomous: bool) -> np.ndarray:
    """Fixed boundaries as fractions of the window: base-period boundaries,
    and (events on) the excitation's breakpoints and table knots."""
    k = periods
    sig = [np.arange(k + 1) / k]
    exc = system.excitation
    if events and exc is not None and not autonomous:
        pts = []
        bp = exc.breakpoints()
        if bp is not None:
            pts.append(np.asarray(bp, dtype=float))
        kn = getattr(exc.evaluate, "knots", None)
        if callable(kn):
            pts.append(np.asarray(kn(), dtype=float))
        if pts:
            ph = np.unique(np.concatenate(pts))
            pc = exc.period_cycles
            reps = np.arange(math.floor(cycle0 / pc) - 1, math.ceil((cycle0 + k) / pc) + 1)
            allp = (ph[None, :] + pc * reps[:, None]).ravel()
            allp = allp[(allp > cycle0) & (allp < cycle0 + k)]
            sig.append((allp - cycle0) / k)
    s = np.unique(np.concatenate(sig))
    keep = np.concatenate([[True], np.diff(s) > MERGE_TOL])
    s = s[keep]
    s[0], s[-1] = 0.0, 1.0
    if s.size > 1 and s[-1] - s[-2] <= MERGE_TOL:
        s = np.delete(s, -2)
    return s


def signature_from_trajectory(system, p, trajectory: Callable[[np.ndarray], np.ndarray], *, tau0: float,
                              duration: float, fixed: Sequence[float], samples: np.ndarray | None = None,
                              events: bool = True, compiled: bool = True) -> Signature:
    """Detect the contact signature of a trajectory over one orbit window.

    Parameters
    ----------
    system : System
    p : ndarray
    trajectory : callable
        ``trajectory(tau) -> X`` of shape ``(len(tau), nx)``, continuous
        (a spline of a simulation or the collocation polynomials).
    tau0, duration : float
        The window ``[tau0, tau0 + duration]``.
    fixed : sequence of float
        Fixed boundaries as fractions of the window (0 and 1 included).
    samples : ndarray, optional
        Times at which the branches are sampled (default 400 per fixed
        piece... at least 64 per unit of the window's base period); a change
        of branch between two samples is an event, located by Brent's method
        on the trajectory.  Excursions shorter than the sampling step are
        missed (a re-segmentation of the solved orbit finds them).
    events : bool
        False: fixed boundaries only.
    compiled : bool
        Evaluate through compiled C (as :class:`~casgear.orbits.Collocation`).

    Returns
    -------
    Signature
        With the located event times.  The branches at the window's end are
        made equal to those at its start (an orbit is periodic): an
        unmatched last change (a guess that is not quite periodic, with a
        switching within its error of the end) is dropped.
    """
    fixed = np.asarray(fixed, dtype=float)
    tf = tau0 + duration * fixed
    sw = DeadZones.of(system) if events else None
    if sw is None:
        modes = np.zeros((len(fixed) - 1, 0), dtype=int)
        return Signature(tuple(Boundary("fixed", float(s)) for s in fixed), modes, tf.copy(), ())
    n = sw.n
    b = sw.half_width(p)
    if samples is None:
        samples = np.unique(np.concatenate([np.linspace(tf[j], tf[j + 1], 9) for j in range(len(tf) - 1)]
                                           + [np.linspace(tau0, tau0 + duration, 4096 + 1)]))
    ts = np.asarray(samples, dtype=float)
    dfun = _deflection_along(system, p, trajectory, tf, compiled)
    D = dfun(ts)  # (n, len)
    m0 = sw.contact(D[:, :1], b)[:, 0]
    brackets = []  # (ta, tb, var, level)
    for i in range(n):
        mi = sw.contact(D[i:i + 1], b[i:i + 1])[0]
        ch = np.nonzero(mi[1:] != mi[:-1])[0]
        for c in ch:
            ma, mb = mi[c], mi[c + 1]
            levels = [ma or mb] if abs(ma - mb) == 1 else ([ma, mb])  # +1 -> -1 passes through 0
            for lev in levels:
                brackets.append((ts[c], ts[c + 1], i, int(lev)))
    evs = []
    if brackets:
        ta, tb_, var, lev = (np.array(v) for v in zip(*brackets))
        te = _locate(lambda t: dfun(t)[var, np.arange(var.size)] - lev * b[var], ta, tb_)
        evs = sorted(zip(te.tolist(), var.tolist(), lev.tolist()))
    # periodic consistency: the branch toggles of each variable must return to the start
    for i in range(n):
        cnt = [e for e in evs if e[1] == i]
        m = m0[i]
        for e in cnt:
            m = _toggle(m, e[2])
        if m != m0[i]:
            # drop the change nearest to either end of the window
            far = min(cnt, key=lambda e: min(e[0] - tau0, tau0 + duration - e[0]))
            evs.remove(far)
    # simultaneous changes (identical meshes of a symmetric set) share one boundary:
    # separate boundaries would bound segments of zero length
    groups = []
    for e in evs:
        if groups and e[0] - groups[-1][0][0] <= SIMULTANEOUS_TOL * max(duration, 1.0):
            groups[-1].append(e)
        else:
            groups.append([e])
    # boundaries in time order; an event on a fixed boundary is nudged inside
    bounds, times = [], []
    allb = [(t, 0, Boundary("fixed", float(s))) for t, s in zip(tf, fixed)]
    allb += [(g[0][0], 1, Boundary("event", float("nan"), g[0][1], g[0][2],
                                   tuple((i, lev) for _, i, lev in g[1:]))) for g in groups]
    allb.sort(key=lambda r: (r[0], r[1]))
    # the first boundary must be the start; events at tau0 go just after it
    for t, kind, bd in allb:
        bounds.append(bd)
        times.append(t)
    times = np.array(times)
    # events coinciding with a fixed boundary: keep strictly inside, order preserved
    eps = 1e-12 * max(duration, 1.0)
    for j in range(1, len(times)):
        if times[j] <= times[j - 1]:
            times[j] = times[j - 1] + eps
    if bounds[-1].kind != "fixed":
        raise ConvergenceError("signature: an event after the window's end")
    modes = np.zeros((len(bounds) - 1, n), dtype=int)
    m = m0.copy()
    for j in range(len(bounds) - 1):
        for var, lev in bounds[j].changes:
            m[var] = _toggle(m[var], lev)
        modes[j] = m
    return Signature(tuple(bounds), modes, times, tuple(sw.names))


def _locate(g: Callable[[np.ndarray], np.ndarray], a: np.ndarray, b: np.ndarray, iters: int = 60) -> np.ndarray:
    """Roots of ``g_q(t)`` in brackets ``[a_q, b_q]``, all at once (one
    vectorised call per step): Illinois regula falsi, which keeps a bracket
    and converges superlinearly; a bracket without a sign change is bisected
    (towards one of its ends) and the midpoint of what is left of it is
    returned.  A bracket is done (and left as it is) when it is one
    rounding wide or when ``g`` is exactly 0 at the trial (before, a bracket
    at an exact zero ran all 60 iterations: ~9 ms of a dead-zone step across
    a grazing).  A trial that would not shrink the bracket (within one
    rounding of an end, or of the last trial: the kept end's value is many
    orders below the other's, or ``g`` is at its round-off) is replaced, the
    first time by a trial half the width tolerance from that end (a root
    there closes the bracket), later by the bracket's midpoint: Illinois's
    halvings alone would take ~50 steps
    there, and a stop there could leave a wide bracket (review F6:
    ``expm1(40 (t - 0.1))`` on [0, 1] stopped at 4e-16)."""
    a, b = np.asarray(a, dtype=float).copy(), np.asarray(b, dtype=float).copy()
    fa, fb = g(a), g(b)
    ok = fa * fb <= 0
    side = np.zeros(a.size, dtype=int)
    done = np.zeros(a.size, dtype=bool)
    t_prev = np.full(a.size, np.nan)
    stalls = np.zeros(a.size, dtype=int)
    for _ in range(iters):
        width = b - a
        done |= width <= 4e-16 * np.maximum(1.0, np.abs(a))
        if np.all(done):
            break
        denom = fb - fa
        mid = 0.5 * (a + b)
        t = np.where(ok & (denom != 0), b - fb * width / np.where(denom != 0, denom, 1.0), mid)
        t = np.clip(t, a, b)
        r = 4e-16 * np.maximum(1.0, np.abs(t))
        at_a, at_b = t - a <= r, b - t <= r
        stuck = ok & ~done & (at_a | at_b | (np.abs(t - t_prev) <= r))
        # the first stall: the root within half the width tolerance of that end (then the
        # bracket is done)?  later ones: the midpoint
        tol_a = 2e-16 * np.maximum(1.0, np.abs(a))
        nudge = np.where(at_b & ~at_a, b - tol_a, a + tol_a)
        t = np.where(stuck, np.where(stalls == 0, nudge, mid), t)
        stalls = stalls + stuck
        ft = g(t)
        live = ~done
        left = fa * ft > 0           # root in [t, b]
        # Illinois: halve the value kept twice in a row
        fb = np.where(live & left & (side == 1), 0.5 * fb, fb)
        fa = np.where(live & ~left & (side == -1), 0.5 * fa, fa)
        a, fa = np.where(live & left, t, a), np.where(live & left, ft, fa)
        b, fb = np.where(live & ~left, t, b), np.where(live & ~left, ft, fb)
        side = np.where(live, np.where(left, 1, -1), side)
        done |= ok & (ft == 0)
        t_prev = t
    out = np.where(np.abs(fa) < np.abs(fb), a, b)
    return np.where(ok, out, 0.5 * (a + b))


def _toggle(m: int, level: int) -> int:
    """Branch after crossing the level ``level`` from branch ``m``."""
    return 0 if m == level else level


def _deflection_along(system, p, trajectory, tf, compiled: bool = True):
    """``d(tau)`` of every switching variable along a trajectory: ``(n, len(tau))``,
    the excitation of each time taken from the fixed piece it lies in."""
    sw = DeadZones.of(system)
    fns = collocation_functions(system, True, compiled)
    T = system.base_period(p) if system.n_exc else 1.0

    def dfun(t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        X = np.atleast_2d(trajectory(t))
        if system.n_exc:
            j = np.clip(np.searchsorted(tf, t, side="right") - 1, 0, len(tf) - 2)
            at = 0.5 * (tf[j] + tf[j + 1]) / T
            S = fns.mapped("exc", t.size)(t[None, :] / T, at[None, :])[0]
        else:
            S = np.zeros((0, t.size))
        D = deflections_at(fns, t, X.T, p, S)
        return np.asarray(D).reshape(sw.n, t.size)

    return dfun


# ---------------------------------------------------------------------------
# the discretised problem
# ---------------------------------------------------------------------------


def _field(system, dz, use_modes: bool, tau, x, p, s):
    """``(m, f)``: the mode symbols and the vector field on them -- each dead zone's branch chosen by
    ``m`` (``use_modes``; the event-aware collocation) or the system's own ``rhs`` (``m`` empty)."""
    if use_modes:
        m = ca.SX.sym("m", dz.n)
        return m, dz.rhs_mode_sym(tau, x, p, s, m)
    return ca.SX.sym("m", 0), system.rhs(tau, x, p, s)


#: Columns per call of ``defl_k`` (:func:`deflections_at`).
DEFL_CHUNK = 64


def deflections_at(fns, tau: np.ndarray, X: np.ndarray, p: np.ndarray, S: np.ndarray) -> np.ndarray:
    """The node functions' ``defl`` at the columns of ``tau`` (n,), ``X``
    (nx, n), ``S`` (ns, n): ``(nsw, n)``, through ``defl_k`` (the same
    function over :data:`DEFL_CHUNK` columns per compiled call; the last
    chunk padded with zeros) where ``fns`` has it."""
    tau = np.asarray(tau, dtype=float).ravel()
    n = tau.size
    if "defl_k" not in fns or n < 2:
        return np.asarray(fns.mapped("defl", n)(tau[None, :], X, p, S)[0])
    K = DEFL_CHUNK
    nc = -(-n // K)
    if nc * K != n:
        pad = nc * K - n
        tau = np.concatenate([tau, np.zeros(pad)])
        X = np.concatenate([np.asarray(X, dtype=float), np.zeros((X.shape[0], pad))], axis=1)
        S = np.concatenate([np.asarray(S, dtype=float), np.zeros((S.shape[0], pad))], axis=1)
    D = fns.mapped("defl_k", nc)(tau[None, :], X, p, S)[0]
    return np.asarray(D)[:, :n]


def _make_functions(sysm, use_modes: bool) -> dict[str, ca.Function]:
    """``f``, ``fj`` (f, df/dx, total df/dtau), ``g`` (deflections and their
    derivatives), ``defl``, ``out`` (outputs), ``exc``/``exc_plain``
    (excitation and ds/dphi, on a selected piece or right-continuous)."""
    nx, npar, ns = sysm.nx, sysm.n_params, sysm.n_exc
    tau = ca.SX.sym("tau")
    x = ca.SX.sym("x", nx)
    p = ca.SX.sym("p", npar)
    s = ca.SX.sym("s", ns)
    sd = ca.SX.sym("sd", ns)  # ds/dtau
    dz = DeadZones.of(sysm)
    m, f = _field(sysm, dz, use_modes, tau, x, p, s)
    dn = ca.densify
    fx = ca.jacobian(f, x)
    ft = ca.jacobian(f, tau) + (ca.mtimes(ca.jacobian(f, s), sd) if ns else 0)
    out = {"f": ca.Function("coll_f", [tau, x, p, s, m], [dn(f)]),
           "fj": ca.Function("coll_fj", [tau, x, p, s, sd, m], [dn(f), dn(fx), dn(ft)])}
    if dz is not None:
        dd = dz.deflection_sym(tau, x, p, s)
        out["g"] = ca.Function("coll_g", [tau, x, p, s, sd],
                               [dn(dd), dn(ca.jacobian(dd, x)),
                                dn(ca.jacobian(dd, tau) + (ca.mtimes(ca.jacobian(dd, s), sd) if ns else 0))])
        out["defl"] = ca.Function("coll_defl", [tau, x, p, s], [dn(dd)])
        # the same over DEFL_CHUNK columns in one compiled call (the loop in C: mapping the
        # one-column function costs ~0.3 us per column, 0.2 ms per consistency check)
        out["defl_k"] = out["defl"].map(DEFL_CHUNK)
    if sysm.outputs is not None:
        out["out"] = ca.Function("coll_out", [tau, x, p, s], [dn(sysm.outputs(tau, x, p, s))])
    if ns:
        phi = ca.SX.sym("phi")
        at = ca.SX.sym("at")
        fn = sysm.excitation.function(select=True)
        if fn is None:
            raise InputError(f"system {sysm.name!r}: collocation needs the excitation as CasADi code "
                             "(excitation.function() returned None: its evaluate has no casadi method)")
        sv = fn(phi, at)
        out["exc"] = ca.Function("coll_exc", [phi, at], [dn(sv), dn(ca.jacobian(sv, phi))])
        sv0 = sysm.excitation.function()(phi)
        out["exc_plain"] = ca.Function("coll_exc0", [phi], [dn(sv0), dn(ca.jacobian(sv0, phi))])
    return out




def period_functions(system) -> NodeFunctions:
    """``T(p, e) -> (T, dT/dp e)``: the base period and its derivative along
    ``e``, called through buffers (a DM call of ``system.period`` costs ~50x
    more; the collocation problem asks for ``T`` at every Newton iterate)."""
    def make():
        p = ca.SX.sym("p", system.n_params)
        e = ca.SX.sym("e", system.n_params)
        T = system.period(p)
        return {"T": ca.Function("coll_T", [p, e], [ca.densify(T), ca.densify(ca.jtimes(T, p, e))])}

    return node_functions(system, ("collocation_period",), make, compiled=False)


def collocation_functions(system, use_modes: bool, compiled: bool = True) -> NodeFunctions:
    """The node functions of :func:`_make_functions`, compiled once per system."""
    return node_functions(system, ("collocation", bool(use_modes)), lambda: _make_functions(system, use_modes),
                          compiled=compiled, label=f"{system.name} (collocation)")


def lam_functions(system, use_modes: bool, compiled: bool = True) -> NodeFunctions:
    """Node functions of the explicit parameter derivatives (continuation):
    ``fl(tau, x, p, s, m, e, v) = f_p e + f_s v`` and ``gl(tau, x, p, s, e, v)
    = d_p e + d_s v`` (``e`` the parameter's unit vector, ``v = ds/dlam`` at
    fixed ``tau``)."""
    def make():
        nx, npar, ns = system.nx, system.n_params, system.n_exc
        tau = ca.SX.sym("tau")
        x = ca.SX.sym("x", nx)
        p = ca.SX.sym("p", npar)
        s = ca.SX.sym("s", ns)
        e = ca.SX.sym("e", npar)
        v = ca.SX.sym("v", ns)
        dz = DeadZones.of(system)
        m, f = _field(system, dz, use_modes, tau, x, p, s)
        dn = ca.densify
        fl = ca.jtimes(f, p, e) + (ca.jtimes(f, s, v) if ns else 0)
        out = {"fl": ca.Function("cont_fl", [tau, x, p, s, m, e, v], [dn(fl)])}
        if dz is not None:
            dd = dz.deflection_sym(tau, x, p, s)
            gl = ca.jtimes(dd, p, e) + (ca.jtimes(dd, s, v) if ns else 0)
            out["gl"] = ca.Function("cont_gl", [tau, x, p, s, e, v], [dn(gl)])
        return out

    return node_functions(system, ("collocation_lam", bool(use_modes)), make, compiled=compiled,
                          label=f"{system.name} (collocation, parameter derivatives)")


# ---------------------------------------------------------------------------
# the compiled linearisation (all intervals in one call)
# ---------------------------------------------------------------------------
#: Largest ``d nx`` (an interval block's size) for which the interval
#: condensation is generated as C with a symbolic dense solve
#: (:func:`linearisation_functions`); above it the numpy path (batched LAPACK
#: solves) is used, since the symbolic solve grows as ``(d nx)^3``.
COMPILED_BLOCK_MAX = 32
#: Intervals per call of the compiled fused functions (the problem's intervals
#: are padded to a multiple of it; the mapped call runs over the chunks).
FUSED_CHUNK = 8


def _pivot_order(C: np.ndarray) -> list[int]:
    """Row order of Gaussian elimination with partial pivoting on ``C``."""
    A = np.array(C, dtype=float)
    n = A.shape[0]
    perm = list(range(n))
    for k in range(n):
        q = k + int(np.argmax(np.abs(A[k:, k])))
        A[[k, q]] = A[[q, k]]
        perm[k], perm[q] = perm[q], perm[k]
        A[k + 1:, k:] -= np.outer(A[k + 1:, k] / A[k, k], A[k, k:])
    return perm


def _block_solve(A, B, order: list[int], nx: int):
    """``A \\ B`` (SX) for the collocation block ``A = C (x) I - h diag(f_x)``:
    Gaussian elimination in the block-row order that partial pivoting gives
    ``C`` (the node blocks' constant part; ``h f_x`` is a perturbation of it
    on a mesh that resolves the orbit), rows inside a block in their order.
    The structural zeros of the ``c I`` blocks are skipped (SX simplifies
    ``0 x``), so this costs about half of a general symbolic solve."""
    rows = [k * nx + i for k in order for i in range(nx)]
    A = A[rows, :]
    B = B[rows, :]
    n = A.shape[0]
    U = [[A[i, j] for j in range(n)] for i in range(n)]
    R = [B[i, :] for i in range(n)]
    for k in range(n):
        inv = 1 / U[k][k]
        for i in range(k + 1, n):
            if ca.is_equal(U[i][k], 0):
                continue
            lik = U[i][k] * inv
            for j in range(k + 1, n):
                if not ca.is_equal(U[k][j], 0):
                    U[i][j] = U[i][j] - lik * U[k][j]
            R[i] = R[i] - lik * R[k]
    Xr = [None] * n
    for i in range(n - 1, -1, -1):
        r = R[i]
        for j in range(i + 1, n):
            if not ca.is_equal(U[i][j], 0):
                r = r - U[i][j] * Xr[j]
        Xr[i] = r / U[i][i]
    return ca.vertcat(*Xr)


def _make_linearisation(system, use_modes: bool, tab) -> dict[str, ca.Function]:
    """``blk``: the residuals and the condensed transition of
    :data:`FUSED_CHUNK` intervals, and ``acc``: the running product of their
    transitions (restarted at each segment's first interval).  The algebra of
    :meth:`Problem.interval_blocks` and :meth:`Problem.chain` (module docstring
    of :mod:`~casgear.orbits.coll_problem`), for one interval:

    input ``Z`` (one column per interval): the interval's states ``X`` ((d+1)
    nx, node after node), the next interval's start state (nx), the node times
    (d), ``h``, ``fr``, ``wf`` (the width, its start and width as fractions of
    the segment), the excitation, its rate, the modes and ``v = ds/dlam`` at
    the nodes (ns d, ns d, nsw d, ns d); ``p`` and ``e`` (the continuation
    parameter's unit vector, zero without one).  Output (one column per
    interval): ``rcol`` (d nx), ``rcont`` (nx), the transition's top rows
    ``At`` (nx x (nx+4), column-major; its bottom rows are ``[0 I]``: the
    transition in ``(x, a, b, lam, 1)``), ``Y`` (d nx x (nx+4), the
    eliminated collocation states) and the trace of ``f_x`` at the nodes (d,
    the Liouville integral's).  ``acc(P, At, r)``: the top rows ``P`` carried
    through the chunk (``r = 1``: an interval that starts a segment, ``P``
    restarts at ``[I 0]``), returning the last ``P``, ``P`` after and before
    every interval."""
    nx, npar, ns = system.nx, system.n_params, system.n_exc
    d = tab.degree
    dz = DeadZones.of(system)
    nsw = dz.n if use_modes else 0
    n4 = nx + 4
    tau = ca.SX.sym("tau")
    x = ca.SX.sym("x", nx)
    p = ca.SX.sym("p", npar)
    s = ca.SX.sym("s", ns)
    sd = ca.SX.sym("sd", ns)
    e = ca.SX.sym("e", npar)
    v = ca.SX.sym("v", ns)
    m, f = _field(system, dz, use_modes, tau, x, p, s)
    fx = ca.jacobian(f, x)
    ft = ca.jacobian(f, tau) + (ca.mtimes(ca.jacobian(f, s), sd) if ns else 0)
    fl = ca.jtimes(f, p, e) + (ca.jtimes(f, s, v) if ns else 0)
    node = ca.Function("node", [tau, x, p, s, sd, m, e, v], [f, fx, ft, fl])

    sizes = [("X", (d + 1) * nx), ("xn", nx), ("tn", d), ("h", 1), ("fr", 1), ("wf", 1), ("s", ns * d),
             ("sd", ns * d), ("m", nsw * d), ("v", ns * d)]
    Z = ca.SX.sym("Z", sum(n for _, n in sizes))
    part, o = {}, 0
    for nm, n in sizes:
        part[nm] = Z[o:o + n]
        o += n
    Xv, xn, tn, h, fr, wf = (part[k] for k in ("X", "xn", "tn", "h", "fr", "wf"))
    S, SD, Mo, V = part["s"], part["sd"], part["m"], part["v"]
    Xk = [Xv[k * nx:(k + 1) * nx] for k in range(d + 1)]
    I = ca.SX.eye(nx)
    A = ca.SX.zeros(d * nx, d * nx)
    rhs = ca.SX.zeros(d * nx, n4)
    rcol, trJ = [], []
    for j in range(d):
        fj, fxj, ftj, flj = node(tn[j], Xk[j + 1], p, S[j * ns:(j + 1) * ns], SD[j * ns:(j + 1) * ns],
                                 Mo[j * nsw:(j + 1) * nsw], e, V[j * ns:(j + 1) * ns])
        r = -h * fj
        for k in range(d + 1):
            if tab.C[j, k] != 0.0:
                r = r + float(tab.C[j, k]) * Xk[k]
        rcol.append(r)
        trJ.append(ca.trace(fxj))
        rows = slice(j * nx, (j + 1) * nx)
        for k in range(d):
            A[rows, k * nx:(k + 1) * nx] = float(tab.C[j, k + 1]) * I
        A[rows, j * nx:(j + 1) * nx] = A[rows, j * nx:(j + 1) * nx] - h * fxj
        dr_dt0 = -h * ftj
        dr_dh = -fj - h * float(tab.c[j]) * ftj
        rhs[rows, :nx] = float(tab.C[j, 0]) * I
        rhs[rows, nx] = dr_dt0 * (1 - fr) - dr_dh * wf
        rhs[rows, nx + 1] = dr_dt0 * fr + dr_dh * wf
        rhs[rows, nx + 2] = -h * flj
        rhs[rows, nx + 3] = r
    Y = _block_solve(A, rhs, _pivot_order(tab.C[:, 1:]), nx)
    DcY = ca.SX.zeros(nx, n4)
    xend = ca.SX.zeros(nx)
    for k in range(d + 1):
        xend = xend + float(tab.D[k]) * Xk[k]
        if k:
            DcY = DcY + float(tab.D[k]) * Y[(k - 1) * nx:k * nx, :]
    rcont = xn - xend
    At = -DcY
    At[:, :nx] = At[:, :nx] + float(tab.D[0]) * I
    At[:, nx + 3] = At[:, nx + 3] - rcont
    dn = ca.densify
    out = ca.vertcat(ca.vertcat(*rcol), rcont, ca.vec(At), ca.vec(Y), ca.vertcat(*trJ))
    one = ca.Function("coll_lin_one", [Z, p, e], [dn(out)])
    K = FUSED_CHUNK
    blk = one.map("coll_lin_blk", "serial", K, [1, 2], [])
    blk = ca.Function("coll_lin_blk", blk.mx_in(), blk.call(blk.mx_in()))
    P = ca.SX.sym("P", nx * n4)
    Ats = ca.SX.sym("At", nx * n4, K)
    rs = ca.SX.sym("r", 1, K)
    E0 = ca.vec(ca.horzcat(I, ca.SX.zeros(nx, 4)))
    Pk, nexts, ins = P, [], []
    for k in range(K):
        Pin = rs[k] * E0 + (1 - rs[k]) * Pk
        Ak = ca.reshape(Ats[:, k], nx, n4)
        Pm = ca.mtimes(Ak[:, :nx], ca.reshape(Pin, nx, n4))
        Pm[:, nx:] = Pm[:, nx:] + Ak[:, nx:]
        Pk = ca.vec(Pm)
        ins.append(Pin)
        nexts.append(Pk)
    acc = ca.Function("coll_lin_acc", [P, Ats, rs], [dn(Pk), dn(ca.horzcat(*nexts)), dn(ca.horzcat(*ins))])
    # back-substitution: the interval's start state from its segment's (the top rows P of
    # the running product before it, applied to v = (dx_seg, da, db, dlam, 1 or 0)), then
    # its collocation states from Y
    Pb = ca.SX.sym("P", nx * n4)
    Yb = ca.SX.sym("Y", d * nx * n4)
    vb = ca.SX.sym("v", n4)
    dx0 = ca.mtimes(ca.reshape(Pb, nx, n4), vb)
    dxc = -ca.mtimes(ca.reshape(Yb, d * nx, n4), ca.vertcat(dx0, vb[nx:]))
    bk1 = ca.Function("coll_lin_back1", [Pb, Yb, vb], [dn(ca.vertcat(dx0, dxc))])
    bk = bk1.map("coll_lin_back", "serial", K, [], [])
    bk = ca.Function("coll_lin_back", bk.mx_in(), bk.call(bk.mx_in()))
    return {"blk": blk, "acc": acc, "back": bk}


def linearisation_functions(system, use_modes: bool, tab, compiled: bool = True) -> NodeFunctions | None:
    """The functions of :func:`_make_linearisation`, compiled once per system,
    degree and scheme; None where ``d nx`` exceeds :data:`COMPILED_BLOCK_MAX`."""
    if tab.degree * system.nx > COMPILED_BLOCK_MAX:
        return None
    fp = None
    if compiled:
        fp = system.cached(("collocation_lin_fingerprint", bool(use_modes), tab.degree, tab.scheme),
                           lambda: _linearisation_fingerprint(system, use_modes, tab))
    return node_functions(system, ("collocation_lin", bool(use_modes), tab.degree, tab.scheme, FUSED_CHUNK),
                          lambda: _make_linearisation(system, use_modes, tab), compiled=compiled,
                          label=f"{system.name} (collocation linearisation, degree {tab.degree})",
                          fingerprint=fp, names={"blk": "coll_lin_blk", "acc": "coll_lin_acc",
                                                 "back": "coll_lin_back"})


def _linearisation_fingerprint(system, use_modes: bool, tab) -> str:
    """Everything :func:`_make_linearisation`'s functions depend on: the vector
    field's CasADi function (the system's ``rhs``; with modes the dead zones'
    ``rhs_mode``), the dimensions, the tableau, the chunk, CasADi's version and
    the generator's source (this module, :mod:`casgear.solve.compiled`)."""
    import hashlib

    from casgear.solve import compiled as cmod

    field = DeadZones.of(system)._sw.rhs_mode if use_modes else system.rhs
    ser = field.serialize()
    h = hashlib.sha256()
    h.update(ser.encode() if isinstance(ser, str) else bytes(ser))
    dz = DeadZones.of(system)
    h.update(repr(("collocation_lin", system.nx, system.n_params, system.n_exc, dz.n if use_modes else 0,
                   tab.degree, tab.scheme, FUSED_CHUNK, ca.__version__, cmod.generator_digest(__file__))).encode())
    return h.hexdigest()
