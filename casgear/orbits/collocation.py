"""Orthogonal collocation of periodic orbits, event-aware: the package's reference method.

:func:`solve_collocation` solves the periodic boundary-value problem of a
:class:`~casgear.model.system.System` itself (not of a discrete map), to a
stated accuracy, also where the system is non-smooth.  docs/orbits.md,
"Collocation", describes the formulation; in short:

Multi-segment formulation
-------------------------
The orbit's time window ``[tau0, tau0 + k T]`` is cut at two kinds of
boundaries:

* **fixed** boundaries at known times: the base-period boundaries
  ``tau0 + j T`` and the excitation's breakpoints
  (:meth:`~casgear.model.system.Excitation.breakpoints`, e.g. the TVMS
  jumps; plus the knots of a tabulated excitation).  Across a fixed
  boundary the vector field may jump; no condition is needed but
  continuity of the state.
* **events**, the dead-zone switchings ``d_i = +-b_i`` of the system's
  switching variables (:attr:`System.switching`), at *unknown* times: each
  event time is an unknown of the problem, closed by its switching
  condition ``d_i(t_e, x(t_e)) = +-b_i``.

Between two consecutive boundaries (a *segment*) every dead zone stays on
one smooth branch (the segment's contact *signature* ``m``, taken from a
simulated guess) and the vector field is ``rhs_mode(tau, x, p, s, m)``, C^inf.
Each segment is divided into equal intervals whose nodes move with the
segment's (possibly unknown) end times; on every interval the state is a
polynomial of degree ``d`` collocated at Gauss-Legendre (default) or Radau
points.  Unknowns: the interval start states, the collocation states, the
event times (and the period and a phase condition for autonomous orbits).
Equations: collocation, continuity (periodicity for the last interval),
switching conditions.

Newton and condensation
-----------------------
The Jacobian is almost block diagonal (one block per interval, a border of
event times and the periodic closing).  Each Newton step eliminates the
collocation states interval by interval (batched dense solves), which
leaves the interval transition ``dX_{i+1} = T_i dX_i + ...``; these are
chained along the window, each event time eliminated by its linearised
switching condition on the way, and the periodicity closes an ``nx x nx``
system ``(M - I) dx0 = -r``.  This is block elimination of the sparse
Jacobian in O(intervals) work, with no fill-in; the same chain at the
solution, restarted at each fixed boundary, gives the transition matrices
whose product is the monodromy of the discretised orbit (condensation).
Globalised by backtracking on the residual norm and by keeping every
segment's duration positive.

Why no saltation matrix
-----------------------
At a dead-zone switching the two branches of the vector field agree on the
switching surface (``f`` is continuous), so the saltation matrix
``S = I + (f+ - f-) n^T / (n^T f-)`` is the identity.  The condensation
above does not assume it: it keeps the event times' sensitivities; that
they contribute nothing is checked numerically
(:func:`saltation_defects`, tests/test_collocation.py).

Public names: :func:`solve_collocation`, :class:`Signature`,
:func:`signature_from_trajectory`, :func:`resegment`, :func:`tableau`,
:func:`product_eigenvalues`, :func:`saltation_defects`.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import casadi as ca
import numpy as np

from casgear.errors import ConvergenceError, InputError, Status
from casgear.orbits.orbit import Collocation, PeriodicOrbit, sort_multipliers
from casgear.solve.settings import check_int

__all__ = [
    "solve_collocation",
    "Signature",
    "Boundary",
    "Tableau",
    "tableau",
    "signature_from_trajectory",
    "resegment",
    "product_eigenvalues",
    "saltation_defects",
]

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
    c = np.array(ca.collocation_points(d, scheme), dtype=float)
    tp = np.concatenate([[0.0], c])
    coef = np.linalg.inv(np.vander(tp, d + 1, increasing=True))
    q = np.arange(d + 1)
    dcoef = coef[1:] * q[1:, None]
    C = np.vander(c, d, increasing=True) @ dcoef
    D = coef.sum(axis=0)
    coef_c = np.linalg.inv(np.vander(c, d, increasing=True))
    weights = (1.0 / (np.arange(d) + 1.0)) @ coef_c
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


def _fixed_sigmas(system, settings: Collocation, periods: int, cycle0: int, autonomous: bool) -> np.ndarray:
    """Fixed boundaries as fractions of the window: base-period boundaries,
    and (events on) the excitation's breakpoints and table knots."""
    k = periods
    sig = [np.arange(k + 1) / k]
    exc = system.excitation
    if settings.events and exc is not None and not autonomous:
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
    sw = system.switching if events else None
    if sw is None:
        modes = np.zeros((len(fixed) - 1, 0), dtype=int)
        return Signature(tuple(Boundary("fixed", float(s)) for s in fixed), modes, tf.copy(), ())
    n = sw.n
    b = np.asarray(sw.half_width(p), dtype=float).ravel()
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
    and converges superlinearly; where a bracket has no sign change its
    midpoint is returned."""
    a, b = np.asarray(a, dtype=float).copy(), np.asarray(b, dtype=float).copy()
    fa, fb = g(a), g(b)
    ok = fa * fb <= 0
    side = np.zeros(a.size, dtype=int)
    for _ in range(iters):
        width = b - a
        if np.all(width <= 4e-16 * np.maximum(1.0, np.abs(a))):
            break
        denom = fb - fa
        t = np.where(ok & (denom != 0), b - fb * width / np.where(denom != 0, denom, 1.0), 0.5 * (a + b))
        t = np.clip(t, a, b)
        ft = g(t)
        left = fa * ft > 0           # root in [t, b]
        # Illinois: halve the value kept twice in a row
        fb = np.where(left & (side == 1), 0.5 * fb, fb)
        fa = np.where(~left & (side == -1), 0.5 * fa, fa)
        a, fa = np.where(left, t, a), np.where(left, ft, fa)
        b, fb = np.where(left, b, t), np.where(left, fb, ft)
        side = np.where(left, 1, -1)
        if np.all(ft == 0):
            break
    out = np.where(np.abs(fa) < np.abs(fb), a, b)
    return np.where(ok, out, 0.5 * (a + b))


def _toggle(m: int, level: int) -> int:
    """Branch after crossing the level ``level`` from branch ``m``."""
    return 0 if m == level else level


def _deflection_along(system, p, trajectory, tf, compiled: bool = True):
    """``d(tau)`` of every switching variable along a trajectory: ``(n, len(tau))``,
    the excitation of each time taken from the fixed piece it lies in."""
    sw = system.switching
    fns = _NodeFunctions.of(system, True, compiled)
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
        D = fns.mapped("defl", t.size)(t[None, :], X.T, p, S)[0]
        return np.asarray(D).reshape(sw.n, t.size)

    return dfun


# ---------------------------------------------------------------------------
# the discretised problem
# ---------------------------------------------------------------------------

class _Problem:
    """The multi-segment collocation problem of one signature and mesh."""

    def __init__(self, system, p, sig: Signature, settings: Collocation, *, periods: int, cycle0: int,
                 autonomous: bool, intervals: int, Ttot: float, tau0: float):
        self.system, self.p, self.sig, self.settings = system, np.asarray(p, dtype=float), sig, settings
        self.periods, self.cycle0, self.autonomous = periods, cycle0, autonomous
        self.tab = tableau(settings.degree, settings.scheme)
        self.nx = system.nx
        self.tau0 = float(tau0)
        self.Ttot = float(Ttot)
        self.T = float(system.base_period(p)) if not autonomous else float("nan")
        bd = sig.boundaries
        self.nb = len(bd)
        self.kind = np.array([b.kind == "event" for b in bd])
        self.sigma = np.array([b.sigma if b.kind == "fixed" else 0.0 for b in bd])
        self.ev_b = np.nonzero(self.kind)[0]          # boundary index of each event
        self.E = self.ev_b.size
        self.ev_var = np.array([bd[j].var for j in self.ev_b], dtype=int)
        self.ev_level = np.array([bd[j].level for j in self.ev_b], dtype=float)
        self.use_modes = settings.events and system.switching is not None
        self.nsw = system.switching.n if self.use_modes else 0
        self.b = (np.asarray(system.switching.half_width(p), dtype=float).ravel() if self.use_modes
                  else np.zeros(0))
        # fixed piece of every segment: the excitation's smooth piece is selected
        # by the phase of the fixed piece's midpoint (right-continuous jumps do not
        # matter then: every node and event is evaluated on its own piece)
        times = np.asarray(sig.times, dtype=float)
        fixed_idx = np.nonzero(~self.kind)[0]
        nseg = self.nb - 1
        piece = np.searchsorted(fixed_idx, np.arange(nseg), side="right") - 1
        self.seg_piece = piece
        self.fixed_idx = fixed_idx
        self.n_pieces = fixed_idx.size - 1
        # intervals per segment ~ duration, at least one
        dur = np.diff(times)
        N = np.maximum(1, np.round(intervals * dur / self.Ttot).astype(int))
        self.N = N
        self.M = int(N.sum())
        self.seg_of = np.repeat(np.arange(nseg), N)
        self.first = np.concatenate([[0], np.cumsum(N)[:-1]])
        self.l_of = np.arange(self.M) - self.first[self.seg_of]
        self.frac = self.l_of / N[self.seg_of]
        self.modes = np.asarray(sig.modes, dtype=float)
        self._build_functions()
        self._exc_cache = None

    # --- CasADi functions ---------------------------------------------------
    def _build_functions(self):
        self.fns = _NodeFunctions.of(self.system, self.use_modes, bool(getattr(self.settings, "compiled", False)))

    def _map(self, name: str, n: int):
        return self.fns.mapped(name, n)

    # --- layout -------------------------------------------------------------
    @property
    def n_unknowns(self) -> int:
        return self.M * (self.tab.degree + 1) * self.nx + self.E + int(self.autonomous)

    def pack(self, X, te, Ttot=None) -> np.ndarray:
        parts = [np.asarray(X, dtype=float).ravel(), np.asarray(te, dtype=float).ravel()]
        if self.autonomous:
            parts.append([self.Ttot if Ttot is None else Ttot])
        return np.concatenate(parts)

    def unpack(self, w):
        d, nx, M = self.tab.degree, self.nx, self.M
        n = M * (d + 1) * nx
        X = w[:n].reshape(M, d + 1, nx)
        te = w[n:n + self.E]
        Ttot = float(w[n + self.E]) if self.autonomous else self.Ttot
        return X, te, Ttot

    def boundary_times(self, te, Ttot) -> np.ndarray:
        t = self.tau0 + self.sigma * Ttot
        t[self.ev_b] = te
        return t

    def interval_times(self, tb):
        seg = self.seg_of
        a, b = tb[seg], tb[seg + 1]
        h = (b - a) / self.N[seg]
        t0 = a + (b - a) * self.frac
        return t0, h

    def node_times(self, t0, h):
        return t0[:, None] + self.tab.c[None, :] * h[:, None]

    # --- excitation at nodes -------------------------------------------------
    def _selector(self, seg_idx):
        """Phase (cycles) selecting the excitation piece of segments."""
        fi = self.fixed_idx
        ps = self.seg_piece[seg_idx]
        ta = self.tau0 + self.sigma[fi[ps]] * self.Ttot
        tb = self.tau0 + self.sigma[fi[ps + 1]] * self.Ttot
        return 0.5 * (ta + tb) / self.T

    def excitation(self, tn: np.ndarray, seg_idx: np.ndarray):
        """``(s, ds/dtau)`` at times ``tn`` (flat) of segments ``seg_idx``."""
        ns = self.system.n_exc
        n = tn.size
        if ns == 0:
            return np.zeros((0, n)), np.zeros((0, n))
        c = self._exc_cache
        if c is not None and c[0].shape == tn.shape and np.array_equal(c[0], tn) and np.array_equal(c[1], seg_idx):
            return c[2], c[3]
        phi = tn / self.T
        if self.settings.events:
            at = self._selector(seg_idx)
            S, dS = self._map("exc", n)(phi[None, :], at[None, :])
        else:
            S, dS = self._map("exc_plain", n)(phi[None, :])
        S = np.asarray(S).reshape(ns, n)
        dS = np.asarray(dS).reshape(ns, n) / self.T
        self._exc_cache = (tn.copy(), seg_idx.copy(), S, dS)
        return S, dS

    # --- residual and linearisation ----------------------------------------
    def evaluate(self, w, jac: bool = True) -> dict[str, Any]:
        tab, nx, M, d = self.tab, self.nx, self.M, self.tab.degree
        X, te, Ttot = self.unpack(w)
        tb = self.boundary_times(te, Ttot)
        t0, h = self.interval_times(tb)
        tn = self.node_times(t0, h)                      # (M, d)
        seg_n = np.repeat(self.seg_of, d)
        tflat = tn.ravel()
        S, dS = self.excitation(tflat, seg_n)
        Xn = X[:, 1:, :].reshape(M * d, nx).T             # (nx, M d)
        mn = self.modes[seg_n].T if self.nsw else np.zeros((0, M * d))
        N = M * d
        if jac:
            f, fx, ft = self._map("fj", N)(tflat[None, :], Xn, self.p, S, dS, mn)
            fx = np.asarray(fx).reshape(nx, N, nx).transpose(1, 0, 2).reshape(M, d, nx, nx)
            ft = np.asarray(ft).reshape(nx, N).T.reshape(M, d, nx)
        else:
            f = self._map("f", N)(tflat[None, :], Xn, self.p, S, mn)[0]
        f = np.asarray(f).reshape(nx, N).T.reshape(M, d, nx)
        rcol = np.einsum("jk,ikn->ijn", tab.C, X) - h[:, None, None] * f
        Xend = np.einsum("k,ikn->in", tab.D, X)
        Xnext = np.roll(X[:, 0, :], -1, axis=0)
        rcont = Xnext - Xend
        out = {"X": X, "te": te, "Ttot": Ttot, "tb": tb, "t0": t0, "h": h, "tn": tn, "f": f,
               "rcol": rcol, "rcont": rcont}
        # switching conditions at the events: the state at an event is the start of the next segment
        if self.E:
            Xe = X[self.first[self.ev_b], 0, :]          # (E, nx)
            seg_e = self.ev_b  # segment after the event: same fixed piece
            Se, dSe = self.excitation_points(te, seg_e)
            g, gx, gt = self._map("g", self.E)(te[None, :], Xe.T, self.p, Se, dSe)
            nsw = self.system.switching.n
            g = np.asarray(g).reshape(nsw, self.E)
            gx = np.asarray(gx).reshape(nsw, self.E, nx)
            gt = np.asarray(gt).reshape(nsw, self.E)
            e = np.arange(self.E)
            out["rev"] = g[self.ev_var, e] - self.ev_level * self.b[self.ev_var]
            out["gx"] = gx[self.ev_var, e, :]
            out["gt"] = gt[self.ev_var, e]
        else:
            out["rev"] = np.zeros(0)
        if self.autonomous:
            out["rphase"] = np.array([self.f_ref @ (X[0, 0] - self.x_ref)])
        if jac:
            out["fx"], out["ft"] = fx, ft
        return out

    def excitation_points(self, t, seg):
        """Excitation at a few points (no cache)."""
        ns = self.system.n_exc
        if ns == 0:
            return np.zeros((0, t.size)), np.zeros((0, t.size))
        phi = np.asarray(t, dtype=float) / self.T
        if self.settings.events:
            S, dS = self._map("exc", t.size)(phi[None, :], self._selector(seg)[None, :])
        else:
            S, dS = self._map("exc_plain", t.size)(phi[None, :])
        return np.asarray(S).reshape(ns, t.size), np.asarray(dS).reshape(ns, t.size) / self.T

    @staticmethod
    def residual_vector(ev) -> np.ndarray:
        parts = [ev["rcol"].ravel(), ev["rcont"].ravel(), ev["rev"]]
        if "rphase" in ev:
            parts.append(ev["rphase"])
        return np.concatenate(parts)

    # --- condensation ------------------------------------------------------
    def interval_blocks(self, ev):
        """Per interval the linearised collocation equations: the block ``A``
        (M, d nx, d nx) of the collocation states, ``Bm`` (d nx, nx) of the
        interval's start state, and ``ga``, ``gb`` (M, d, nx), the derivatives
        of the residuals by the segment's boundary times a and b (the node
        times move with them).  Shared by the orbit's condensation and the
        continuation's bordered one (:mod:`casgear.orbits._cont_methods`)."""
        tab, nx, M, d = self.tab, self.nx, self.M, self.tab.degree
        h = ev["h"]
        I = np.eye(nx)
        A = np.zeros((M, d, nx, d, nx))
        for j in range(d):
            for k in range(d):
                A[:, j, :, k, :] = tab.C[j, k + 1] * I
            A[:, j, :, j, :] -= h[:, None, None] * ev["fx"][:, j]
        A = A.reshape(M, d * nx, d * nx)
        Bm = np.kron(tab.C[:, :1], I)                    # (d nx, nx)
        f, ft = ev["f"], ev["ft"]
        dr_dt0 = -(h[:, None, None] * ft)                # (M, d, nx)
        dr_dh = -f - h[:, None, None] * tab.c[None, :, None] * ft
        Nn = self.N[self.seg_of].astype(float)
        fr = self.frac
        ga = dr_dt0 * (1 - fr)[:, None, None] - dr_dh / Nn[:, None, None]
        gb = dr_dt0 * fr[:, None, None] + dr_dh / Nn[:, None, None]
        return A, Bm, ga, gb

    def _intervals_linear(self, ev):
        """Per interval: eliminate the collocation states.  Returns T (M, nx, nx),
        alpha, beta, c (M, nx) with ``dX_{i+1} = T dX_i + alpha da + beta db + c``
        and the solved pieces for the back-substitution."""
        tab, nx, M, d = self.tab, self.nx, self.M, self.tab.degree
        I = np.eye(nx)
        A, Bm, ga, gb = self.interval_blocks(ev)
        rhs = np.concatenate([np.broadcast_to(Bm, (M, d * nx, nx)), ga.reshape(M, d * nx, 1),
                              gb.reshape(M, d * nx, 1), ev["rcol"].reshape(M, d * nx, 1)], axis=2)
        Y = np.linalg.solve(A, rhs)                      # (M, d nx, nx + 3)
        Yr = Y.reshape(M, d, nx, nx + 3)
        DcY = np.einsum("k,ikna->ina", tab.D[1:], Yr)    # (M, nx, nx + 3)
        T = tab.D[0] * I[None] - DcY[:, :, :nx]
        alpha = -DcY[:, :, nx]
        beta = -DcY[:, :, nx + 1]
        c = -DcY[:, :, nx + 2] - ev["rcont"]
        return T, alpha, beta, c, Y

    def _linear(self, ev):
        """Interval eliminations and their products along each segment
        (cached in ``ev``).  With ``v = [dX; da; db; 1]`` an interval maps
        ``v`` by ``A_i = [[T_i, alpha_i, beta_i, c_i], [0, I_3]]``;
        ``prefix[i]`` is the product of the ``A`` of the intervals before
        ``i`` in its segment, ``seg[j]`` the product over segment ``j``."""
        if "_lin" in ev:
            return ev["_lin"]
        nx, M = self.nx, self.M
        T, alpha, beta, c, Y = self._intervals_linear(ev)
        A = np.zeros((M, nx + 3, nx + 3))
        A[:, :nx, :nx] = T
        A[:, :nx, nx], A[:, :nx, nx + 1], A[:, :nx, nx + 2] = alpha, beta, c
        A[:, nx:, nx:] = np.eye(3)
        prefix = np.empty_like(A)
        segp = np.empty((self.nb - 1, nx + 3, nx + 3))
        I = np.eye(nx + 3)
        for j in range(self.nb - 1):
            P = I
            for i in range(self.first[j], self.first[j] + self.N[j]):
                prefix[i] = P
                P = A[i] @ P
            segp[j] = P
        ev["_lin"] = (prefix, segp, Y)
        return ev["_lin"]

    def newton_step(self, ev) -> np.ndarray:
        """The Newton step by condensation (module docstring)."""
        nx, M, d = self.nx, self.M, self.tab.degree
        prefix, segp, Y = self._linear(ev)
        auto = self.autonomous
        nz = nx + int(auto)
        # boundary time sensitivities: dt_b = tP[b] . z + tq[b]
        tP = np.zeros((self.nb, nz))
        tq = np.zeros(self.nb)
        if auto:
            tP[~self.kind, nx] = self.sigma[~self.kind]
        P = np.zeros((nx, nz))
        P[:, :nx] = np.eye(nx)
        q = np.zeros(nx)
        nseg = self.nb - 1
        Pseg = np.zeros((nseg, nx, nz))
        qseg = np.zeros((nseg, nx))
        ev_pos = {int(bi): e for e, bi in enumerate(self.ev_b)}
        for j in range(nseg):
            Pseg[j], qseg[j] = P, q
            S = segp[j]
            Phi, ab, bb, cb = S[:nx, :nx], S[:nx, nx], S[:nx, nx + 1], S[:nx, nx + 2]
            P = Phi @ P + np.outer(ab, tP[j])
            q = Phi @ q + ab * tq[j] + cb
            if self.kind[j + 1]:
                e = ev_pos[j + 1]
                gx, gt = ev["gx"][e], ev["gt"][e]
                den = gx @ bb + gt
                if not np.isfinite(den) or den == 0.0:
                    raise ConvergenceError("collocation: a switching condition is tangent to the orbit "
                                           "(grazing): its event time is undetermined")
                tP[j + 1] = -(gx @ P) / den
                tq[j + 1] = -(ev["rev"][e] + gx @ q) / den
            P = P + np.outer(bb, tP[j + 1])
            q = q + bb * tq[j + 1]
        # periodicity (and phase condition)
        Amat = P.copy()
        Amat[:, :nx] -= np.eye(nx)
        rhs = -q
        if auto:
            Amat = np.vstack([Amat, np.concatenate([self.f_ref, [0.0]])])
            rhs = np.concatenate([rhs, -ev["rphase"]])
        z = np.linalg.solve(Amat, rhs)
        tb_d = tP @ z + tq
        # back-substitution: v_i = prefix_i [dX_seg_start; da; db; 1]
        dXs = np.einsum("jna,a->jn", Pseg, z) + qseg
        seg = self.seg_of
        v = np.concatenate([dXs[seg], tb_d[seg][:, None], tb_d[seg + 1][:, None], np.ones((M, 1))], axis=1)
        dX0 = np.einsum("imk,ik->im", prefix[:, :nx, :], v)
        da, db = tb_d[seg], tb_d[seg + 1]
        # collocation states: dXc = -(Y_B dX0 + Y_a da + Y_b db + Y_r)
        dXc = -(np.einsum("ika,ia->ik", Y[:, :, :nx], dX0) + Y[:, :, nx] * da[:, None]
                + Y[:, :, nx + 1] * db[:, None] + Y[:, :, nx + 2])
        dX = np.concatenate([dX0[:, None, :], dXc.reshape(M, d, nx)], axis=1)
        parts = [dX.ravel(), tb_d[self.ev_b]]
        if auto:
            parts.append([z[nx]])
        return np.concatenate(parts)

    def factors(self, ev, *, frozen_events: bool = False) -> list[np.ndarray]:
        """Transition matrices of the linearised collocation equations from
        fixed boundary to fixed boundary (event times eliminated by their
        switching conditions; ``frozen_events``: held fixed instead, the
        saltation check).  Their product is the monodromy."""
        _, segp, _ = self._linear(ev)
        return self.segment_factors(segp, ev, frozen_events=frozen_events)

    def segment_factors(self, segp, ev, *, frozen_events: bool = False) -> list[np.ndarray]:
        """:meth:`factors` from the segment products ``segp`` (``[Phi, alpha,
        beta, ...]`` in their first ``nx + 2`` columns), also those of the
        continuation's bordered condensation."""
        nx = self.nx
        ev_pos = {int(bi): e for e, bi in enumerate(self.ev_b)}
        out = []
        P = np.eye(nx)
        tP = np.zeros((self.nb, nx))
        for j in range(self.nb - 1):
            if not self.kind[j]:
                P = np.eye(nx)  # restart at a fixed boundary (its time does not move)
            S = segp[j]
            Phi, ab, bb = S[:nx, :nx], S[:nx, nx], S[:nx, nx + 1]
            P = Phi @ P if frozen_events else Phi @ P + np.outer(ab, tP[j])
            if self.kind[j + 1] and not frozen_events:
                e = ev_pos[j + 1]
                gx, gt = ev["gx"][e], ev["gt"][e]
                tP[j + 1] = -(gx @ P) / (gx @ bb + gt)
                P = P + np.outer(bb, tP[j + 1])
            if not self.kind[j + 1]:
                out.append(P.copy())
        return out

    # --- polynomials -------------------------------------------------------
    def trajectory(self, X, tb):
        """``x(tau)`` from the interval polynomials (vectorised callable)."""
        t0, h = self.interval_times(tb)
        tab = self.tab
        t_end = tb[-1]

        def xf(tau):
            tau = np.atleast_1d(np.asarray(tau, dtype=float))
            i = np.clip(np.searchsorted(t0, tau, side="right") - 1, 0, self.M - 1)
            s = np.clip((tau - t0[i]) / h[i], 0.0, 1.0)
            Bv = tab.basis(s)                                # (n, d+1)
            return np.einsum("nk,nkx->nx", Bv, X[i])

        return xf


class _NodeFunctions:
    """The CasADi functions evaluated at collocation nodes and events, built
    (and compiled) once per system, called through zero-copy buffers."""

    def __init__(self, fns: dict[str, ca.Function]):
        self.fns = fns
        self._maps: dict = {}

    @classmethod
    def of(cls, system, use_modes: bool, compiled: bool) -> "_NodeFunctions":
        return system.cached(("collocation_fns", use_modes, compiled),
                             lambda: cls(_compile(system, _make_functions(system, use_modes)) if compiled
                                         else _make_functions(system, use_modes)))

    def __contains__(self, name):
        return name in self.fns

    def mapped(self, name: str, n: int):
        """A callable ``(*args) -> outputs`` of ``fns[name]`` mapped over ``n``
        columns; an argument with a single column is broadcast."""
        k = (name, n)
        if k not in self._maps:
            if len(self._maps) > 64:
                self._maps.clear()
            F = self.fns[name].map(n) if n > 1 else self.fns[name]
            self._maps[k] = lambda *args, F=F: _call(F, args)
        return self._maps[k]


def _call(F: ca.Function, args) -> list[np.ndarray]:
    """Evaluate ``F`` on numpy arrays through ``Function.buffer`` (no DM
    conversions: 30x faster than a DM call for ~10^4 columns).  Outputs are
    dense ``(rows, cols)`` arrays."""
    buf, run = F.buffer()
    keep = []
    for i, a in enumerate(args):
        r, c = F.size_in(i)
        a = np.asarray(a, dtype=float)
        if a.size == r * c:
            a = a.reshape(c, r) if a.ndim == 1 or c == 1 else a.reshape(r, c).T
        elif a.size == r:
            a = np.broadcast_to(a.reshape(1, r), (c, r))
        else:
            raise ValueError(f"{F.name()}: input {i} has {a.size} values, expected {r} x {c}")
        a = np.ascontiguousarray(a)
        keep.append(a)
        buf.set_arg(i, memoryview(a))
    outs = []
    for i in range(F.n_out()):
        r, c = F.size_out(i)
        o = np.empty((c, r))
        outs.append(o)
        buf.set_res(i, memoryview(o))
    run()
    return [o.T for o in outs]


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
    if use_modes:
        m = ca.SX.sym("m", sysm.switching.n)
        f = sysm.switching.rhs_mode(tau, x, p, s, m)
    else:
        m = ca.SX.sym("m", 0)
        f = sysm.rhs(tau, x, p, s)
    dn = ca.densify
    fx = ca.jacobian(f, x)
    ft = ca.jacobian(f, tau) + (ca.mtimes(ca.jacobian(f, s), sd) if ns else 0)
    out = {"f": ca.Function("coll_f", [tau, x, p, s, m], [dn(f)]),
           "fj": ca.Function("coll_fj", [tau, x, p, s, sd, m], [dn(f), dn(fx), dn(ft)])}
    if sysm.switching is not None:
        dd = sysm.switching.deflection(tau, x, p, s)
        out["g"] = ca.Function("coll_g", [tau, x, p, s, sd],
                               [dn(dd), dn(ca.jacobian(dd, x)),
                                dn(ca.jacobian(dd, tau) + (ca.mtimes(ca.jacobian(dd, s), sd) if ns else 0))])
        out["defl"] = ca.Function("coll_defl", [tau, x, p, s], [dn(dd)])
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


def _compile(system, fns: dict[str, ca.Function]) -> dict[str, ca.Function]:
    """The node functions as compiled C (``gcc -O3``, cached on disk by content
    hash, :mod:`casgear.solve.compiled`): the CasADi virtual machine is the
    bottleneck of the residual (the PEM excitation is ~1300 operations per
    node).  Falls back to the interpreted functions with one warning."""
    import hashlib

    from casgear.solve import compiled

    names = sorted(fns)
    h = hashlib.sha256()
    for nm in names:
        ser = fns[nm].serialize()
        h.update(ser.encode() if isinstance(ser, str) else bytes(ser))
    h.update(("collocation", ca.__version__).__repr__().encode())
    fp = h.hexdigest()
    try:
        path = compiled.index_lookup(fp)
        if path is None:
            path = compiled.build_library([fns[nm] for nm in names], label=f"{system.name} (collocation)")
            compiled.index_store(fp, path)
        try:
            return {nm: ca.external(fns[nm].name(), str(path)) for nm in names}
        except RuntimeError as exc:
            raise compiled.CompileError(f"cannot load {path}: {str(exc).splitlines()[0][:200]}") from None
    except compiled.CompileError as exc:
        warnings.warn(f"casgear: cannot compile the collocation functions of {system.name!r} ({exc}); "
                      "using the interpreted CasADi functions (same results, slower)", RuntimeWarning, stacklevel=3)
        return fns


# ---------------------------------------------------------------------------
# Floquet multipliers of a product
# ---------------------------------------------------------------------------

def product_eigenvalues(factors: Sequence[np.ndarray], max_blocks: int = 8) -> np.ndarray:
    """Eigenvalues of ``F_K ... F_2 F_1`` without forming the product.

    The factors are grouped into at most ``max_blocks`` consecutive blocks
    ``G_1..G_K`` (each multiplied out); the eigenvalues ``lambda`` of the
    block-cyclic matrix ``[[0, .., G_K], [G_1, 0, ..], .., [.., G_{K-1}, 0]]``
    satisfy ``lambda^K = mu``, the eigenvalues of the product.  Each ``mu``
    is taken from its root with argument in ``(-pi/K, pi/K]``; their
    absolute error ``eps |G|`` is a relative error ``K eps |G| / |mu|^(1/K)``
    in ``mu``, so multipliers far below ``eps`` times the largest one keep
    digits (an explicit product loses them).  ``max_blocks`` is small
    because LAPACK's QR iteration converges slowly on the block-cyclic
    structure (measured: 8 ms for 8 blocks of 8 x 8, 0.6 s for 16).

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
        pick_mu = np.array([mu_all[np.argmin(np.abs(mu_all - m))] for m in direct])
        return sort_multipliers(pick_mu)
    return sort_multipliers(pick ** K)


def _prod(G):
    g = np.eye(G[0].shape[0])
    for f in G:
        g = f @ g
    return g


# ---------------------------------------------------------------------------
# the verb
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
    if not np.all(np.isfinite(r)):
        return x0
    for _ in range(iters):
        nr = np.max(np.abs(r))
        if nr <= 1e-12 * (1 + np.max(np.abs(x))):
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
            if np.all(np.isfinite(rn)) and np.max(np.abs(rn)) < nr:
                break
            a /= 2
        else:
            break
        x, r = xn, rn
    return x


def _initial_values(prob: _Problem, xf: Callable) -> np.ndarray:
    """The unknown vector of ``prob`` from a trajectory and the signature's times."""
    tb = np.asarray(prob.sig.times, dtype=float)
    te = tb[prob.ev_b]
    t0, h = prob.interval_times(tb)
    tn = prob.node_times(t0, h)
    pts = np.concatenate([t0[:, None], tn], axis=1)
    X = xf(pts.ravel()).reshape(prob.M, prob.tab.degree + 1, prob.nx)
    return prob.pack(X, te, prob.Ttot)


def _newton(prob: _Problem, w: np.ndarray, settings: Collocation, history: list):
    """Damped Newton.  Returns ``(w, ev, code, message)``; code ``ok``,
    ``not-converged`` or ``resegment`` (a segment collapsed)."""
    xscale = 1.0
    small = 0
    ev = prob.evaluate(w)
    for it in range(settings.max_iter + 1):
        r = prob.residual_vector(ev)
        if not np.all(np.isfinite(r)):
            return w, ev, "diverged", "collocation residual not finite"
        xscale = 1.0 + np.max(np.abs(ev["X"]))
        rn = float(np.max(np.abs(r))) if r.size else 0.0
        history.append(rn)
        if rn <= settings.tol * xscale:
            return w, ev, "ok", ""
        if it == settings.max_iter:
            break
        try:
            dw = prob.newton_step(ev)
        except (np.linalg.LinAlgError, ConvergenceError) as exc:
            return w, ev, "not-converged", f"linear solve failed: {exc}"
        # keep every segment's duration positive
        X, te, Ttot = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot)
        dX, dte, dT = prob.unpack(dw) if prob.autonomous else (*prob.unpack(dw)[:2], 0.0)
        dtb = np.zeros(prob.nb)
        dtb[prob.ev_b] = dte
        if prob.autonomous:
            dtb[~prob.kind] = prob.sigma[~prob.kind] * dT
        dur, ddur = np.diff(tb), np.diff(dtb)
        shrink = ddur < 0
        amax = np.min(-dur[shrink] / ddur[shrink]) if shrink.any() else np.inf
        alpha = 1.0 if amax > 1.0 else 0.5 * amax
        if alpha < 1e-10 or np.min(dur) < 1e-12 * prob.Ttot:
            return w, ev, "resegment", "a segment collapsed (an event reached its neighbour boundary)"
        phi0 = 0.5 * float(r @ r)
        while True:
            wn = w + alpha * dw
            evn = prob.evaluate(wn)
            rn_v = prob.residual_vector(evn)
            phin = 0.5 * float(rn_v @ rn_v) if np.all(np.isfinite(rn_v)) else np.inf
            if phin <= (1 - 1e-4 * alpha) * phi0 or alpha < 1.0 / 1024:
                break
            alpha *= 0.5
        if not np.isfinite(phin):
            return w, ev, "diverged", "collocation residual not finite after a Newton step"
        # Newton near a solution takes full steps; repeated short ones mean the
        # signature does not fit (a switching the guess has and the orbit has not)
        small = small + 1 if alpha < 0.25 else 0
        if small >= 3 and prob.E:
            return wn, evn, "resegment", "Newton stagnated (steps cut by the line search)"
        w, ev = wn, evn
    return w, ev, "not-converged", (f"Newton stopped after {settings.max_iter} iterations, residual "
                                    f"{history[-1]:.3g} > tol {settings.tol:g} (x scale {xscale:.3g})")


def _mode_violation(prob: _Problem, X, tb) -> float:
    """Largest excursion of a deflection off its segment's branch, sampled
    on every interval (0 when the signature is consistent)."""
    if not prob.use_modes:
        return 0.0
    sysm = prob.system
    tab = prob.tab
    t0, h = prob.interval_times(tb)
    ns_ = 2 * tab.degree + 2
    s = (np.arange(ns_) + 0.5) / ns_
    tt = (t0[:, None] + s[None, :] * h[:, None]).ravel()
    Bv = tab.basis(s)
    Xs = np.einsum("sk,ikx->isx", Bv, X).reshape(-1, prob.nx)
    seg = np.repeat(prob.seg_of, ns_)
    S, _ = prob.excitation_points(tt, seg)
    n = tt.size
    D = prob.fns.mapped("defl", n)(tt[None, :], Xs.T, prob.p, S)[0].reshape(prob.nsw, n)
    m = prob.modes[seg].T
    b = prob.b[:, None]
    viol = np.where(m > 0, b - D, np.where(m < 0, D + b, np.abs(D) - b))
    return float(max(0.0, viol.max()))


def resegment(orbit_or_problem, *, fixed=None) -> Signature:
    """The contact signature of a collocated orbit, detected anew on its polynomials.

    Use after continuation has moved an orbit across a grazing (an extremum
    of a deflection crossing ``+-b``): the old signature no longer fits,
    this one does, and :func:`solve_collocation` (``guess=``) re-solves with it.

    Parameters
    ----------
    orbit_or_problem : PeriodicOrbit (collocated) or the internal problem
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
    sysm = prob.system
    te = ev["te"]
    Xe = ev["X"][prob.first[prob.ev_b], 0, :]
    seg_after = prob.ev_b
    S, _ = prob.excitation_points(te, seg_after)
    jump, salt = 0.0, 0.0
    for e in range(prob.E):
        mb, ma = prob.modes[seg_after[e] - 1], prob.modes[seg_after[e]]
        fm = np.asarray(sysm.switching.rhs_mode(te[e], Xe[e], prob.p, S[:, e], mb)).ravel()
        fp = np.asarray(sysm.switching.rhs_mode(te[e], Xe[e], prob.p, S[:, e], ma)).ravel()
        n = ev["gx"][e]
        den = n @ fm + ev["gt"][e]
        Sm = np.eye(prob.nx) + np.outer(fp - fm, n) / den
        jump = max(jump, float(np.max(np.abs(fp - fm))))
        salt = max(salt, float(np.max(np.abs(Sm - np.eye(prob.nx)))))
    M = _prod(prob.factors(ev))
    Mf = _prod(prob.factors(ev, frozen_events=True))
    return {"jump": jump, "saltation": salt, "frozen": float(np.max(np.abs(M - Mf)) / np.max(np.abs(M)))}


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
        ``k``: the orbit repeats after ``k`` base periods (forced); for an
        autonomous orbit the number of equal pieces its period is cut into
        (the Poincaré points).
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
        Autonomous: the period's guess (required).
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
        signature after the allowed re-segmentations) or ``failed``;
        ``monodromy`` by condensation, ``multipliers`` from the product of
        the transition matrices (:func:`product_eigenvalues`), ``accuracy``
        the max-norm change of ``x0`` on a mesh refined twice (if
        ``settings.estimate_accuracy``), ``extrema`` of states and outputs
        from the polynomials, ``contact`` statistics per switching variable,
        ``extra``: ``signature``, ``events`` (times, variables, levels),
        ``intervals``, ``resegmentations``, ``factors`` (the transition
        matrices between fixed boundaries), ``liouville_integral``.

    Raises
    ------
    InputError
        Bad arguments, or an excitation without a CasADi form.
    """
    t_start = time.perf_counter()
    settings = Collocation() if settings is None else settings
    if not isinstance(settings, Collocation):
        raise InputError(f"settings: got {type(settings).__name__}, must be a Collocation(...) object")
    p = system.p_vector(p)
    periods = check_int("periods", periods, 1, "base periods")
    cycle0 = check_int("cycle0", cycle0, 0, "base cycles")
    status_msg = ""
    resegs = 0
    history: list[float] = []
    # --- window ------------------------------------------------------------
    if autonomous:
        if period_guess is None:
            raise InputError("autonomous orbits need period_guess= (the period in tau)")
        Ttot = float(period_guess)
        if not (math.isfinite(Ttot) and Ttot > 0):
            raise InputError(f"period_guess = {period_guess!r} (tau): must be > 0")
        tau0 = 0.0
    else:
        T = system.base_period(p)
        Ttot = periods * T
        tau0 = cycle0 * T
    fixed = _fixed_sigmas(system, settings, periods, cycle0, autonomous)
    intervals = settings.intervals_per_period * periods
    # --- the guess ---------------------------------------------------------
    x_ref = None
    if guess is not None:
        gx = guess.extra
        gprob, gX, gtb = gx["_problem"], gx["_X"], gx["_tb"]
        xf = gprob.trajectory(gX, gtb)
        # a continuation step moves the period: map the old window onto the new one
        scale = Ttot / (gtb[-1] - gtb[0])
        old0 = gtb[0]
        xf_new = (lambda f, s, o: (lambda t: f(o + (np.atleast_1d(t) - tau0) / s)))(xf, scale, old0)
        if autonomous:
            Ttot = float(gtb[-1] - gtb[0]) if period_guess is None else Ttot
        sig = signature or signature_from_trajectory(system, p, xf_new, tau0=tau0, duration=Ttot, fixed=fixed,
                                                     events=settings.events, compiled=settings.compiled)
        xfun = xf_new
        x_ref = np.asarray(guess.x0, dtype=float)
    else:
        from casgear.solve.poincare import solver_for
        from casgear.solve.settings import RK4

        pm = solver_for(system, RK4(steps_per_period=256) if integrator is None else integrator)
        if x0 is None:
            from casgear.solve.poincare import static_state

            xs = static_state(system, p)
            x0 = pm.advance(xs, p, 200 * periods * max(1, system.period_cycles), cycle0=cycle0)[-1]
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.size != system.nx or not np.all(np.isfinite(x0)):
            raise InputError(f"x0: must be {system.nx} finite values ({', '.join(system.states)})")
        if autonomous:
            Tb = system.base_period(p)
            nb = int(math.ceil(Ttot / Tb)) + 1
            tau_d, X_d = pm.dense(x0, p, nb, cycle0=0)
            x_ref = x0
        else:
            x_seed = _rk4_refine(pm, x0, p, periods, cycle0) if settings.refine_guess else x0
            tau_d, X_d = pm.dense(x_seed, p, periods, cycle0=cycle0)
            x_ref = x_seed
        if not np.all(np.isfinite(X_d)):
            return _failed(system, p, periods, cycle0, Ttot, autonomous, settings, integrator, x0,
                           Status("diverged", "the seeding simulation diverged"), t_start)
        xfun = _hermite(system, p, tau_d, X_d)
        sig = signature or signature_from_trajectory(system, p, xfun, tau0=tau0, duration=Ttot, fixed=fixed,
                                                     samples=None, events=settings.events,
                                                     compiled=settings.compiled)
    # --- solve, re-segmenting when the signature does not fit ---------------
    code, msg = "not-converged", ""
    prob = w = ev = None
    while True:
        prob = _Problem(system, p, sig, settings, periods=periods, cycle0=cycle0, autonomous=autonomous,
                        intervals=intervals, Ttot=Ttot, tau0=tau0)
        if autonomous:
            prob.x_ref = np.asarray(x_ref, dtype=float)
            prob.f_ref = system.f(0.0, prob.x_ref, p)
        w = _initial_values(prob, xfun)
        w, ev, code, msg = _newton(prob, w, settings, history)
        X, te, Ttot_s = prob.unpack(w)
        tb = prob.boundary_times(te, Ttot_s)
        if code == "ok":
            viol = _mode_violation(prob, X, tb)
            if viol <= MODE_TOL * (1 + np.max(np.abs(prob.b), initial=0.0)):
                break
            code, msg = "resegment", f"a deflection left its segment's branch by {viol:.3g}"
        if code != "resegment" or resegs >= settings.max_resegment:
            if code == "resegment":
                code, msg = "not-converged", (f"inconsistent contact signature after {resegs} re-segmentations: "
                                              f"{msg}")
            break
        try:
            sig_new = resegment((prob, X, tb))
        except Exception as exc:  # noqa: BLE001 - reported in the status
            code, msg = "not-converged", f"re-segmentation failed: {exc}"
            break
        if sig_new.same_pattern(sig) and code == "resegment" and "collapsed" in msg:
            code, msg = "not-converged", f"inconsistent contact signature (re-segmentation found it again): {msg}"
            break
        resegs += 1
        xfun = prob.trajectory(X, tb)
        if autonomous:
            Ttot = Ttot_s
        sig = sig_new
    X, te, Ttot_s = prob.unpack(w)
    tb = prob.boundary_times(te, Ttot_s)
    status = Status("ok") if code == "ok" else Status("diverged" if code == "diverged" else "not-converged", msg)
    return _result(prob, w, ev, status, history, resegs, integrator, t_start)


def _failed(system, p, periods, cycle0, Ttot, autonomous, settings, integrator, x0, status, t_start):
    nx = system.nx
    return PeriodicOrbit(system=system, p=p, x0=np.asarray(x0, dtype=float), periods=periods, cycle0=cycle0,
                         period=Ttot, autonomous=autonomous, method="collocation", settings=settings,
                         integrator=None, status=status, residual=float("nan"), iterations=0,
                         monodromy=np.full((nx, nx), np.nan), multipliers=np.full(nx, np.nan + 0j),
                         points=np.full((periods, nx), np.nan), seconds=time.perf_counter() - t_start)


def _result(prob: _Problem, w, ev, status: Status, history, resegs, integrator, t_start) -> PeriodicOrbit:
    sysm, settings = prob.system, prob.settings
    X, te, Ttot = prob.unpack(w)
    tb = prob.boundary_times(te, Ttot)
    nx = prob.nx
    x0 = X[0, 0].copy()
    xf = prob.trajectory(X, tb)
    k = prob.periods
    pts_t = prob.tau0 + np.arange(k) * Ttot / k
    points = xf(pts_t)
    points[0] = x0
    extra: dict[str, Any] = {"_problem": prob, "_X": X, "_tb": tb, "_ev": ev,
                             "signature": prob.sig.as_dict() | {"times": tb.tolist()},
                             "intervals": prob.M, "degree": prob.tab.degree, "scheme": prob.tab.scheme,
                             "resegmentations": resegs, "boundary_times": tb}
    sig_solved = Signature(prob.sig.boundaries, prob.sig.modes, tb.copy(), prob.sig.names)
    extra["signature_object"] = sig_solved
    extra["events"] = sig_solved.events()
    mono = np.full((nx, nx), np.nan)
    mult = np.full(nx, np.nan + 0j)
    liou = float("nan")
    if status.ok or np.all(np.isfinite(w)):
        try:
            evj = ev if "fx" in ev else prob.evaluate(w)
            facs = prob.factors(evj)
            mono = _prod(facs)
            try:  # the package's product-eigenvalue routine (the shooting layer's)
                from casgear.orbits.floquet import multipliers as _floquet_multipliers
            except ImportError:  # pragma: no cover - older trees
                _floquet_multipliers = product_eigenvalues
            mult = _floquet_multipliers(facs)
            extra["factors"] = np.array(facs)
            # Liouville: det M = exp(int tr J) by the collocation quadrature
            trJ = np.trace(evj["fx"], axis1=2, axis2=3)          # (M, d)
            integral = float(np.sum(evj["h"][:, None] * prob.tab.weights[None, :] * trJ))
            logdet = sum(np.linalg.slogdet(f)[1] for f in facs)
            sgn = np.prod([np.linalg.slogdet(f)[0] for f in facs])
            liou = float(abs(sgn * math.exp(logdet - integral) - 1.0)) if sgn != 0 else float("inf")
            extra["liouville_integral"] = integral
        except (np.linalg.LinAlgError, ConvergenceError, ValueError) as exc:
            extra["monodromy_error"] = str(exc)
    extrema = _extrema(prob, X, tb) if status.ok else {}
    contact = _contact(prob, tb) if status.ok else {}
    res = history[-1] if history else float("nan")
    orbit = PeriodicOrbit(
        system=sysm, p=prob.p.copy(), x0=x0, periods=k, cycle0=prob.cycle0, period=float(Ttot),
        autonomous=prob.autonomous, method="collocation", settings=settings,
        integrator=getattr(integrator, "settings", integrator), status=status, residual=float(res),
        iterations=max(0, len(history) - 1), monodromy=mono, multipliers=mult, points=points,
        extrema=extrema, contact=contact, liouville_defect=liou, iterations_history=tuple(history),
        seconds=0.0, extra=extra, _dense=_dense_fn(prob, X, tb))
    if status.ok and settings.estimate_accuracy:
        orbit = orbit.replace(accuracy=_accuracy(orbit))
    return orbit.replace(seconds=time.perf_counter() - t_start)


def _accuracy(orbit: PeriodicOrbit) -> float:
    """``max|x0 - x0'|`` with ``x0'`` the orbit on a mesh refined twice."""
    import dataclasses

    st = orbit.settings
    fine = dataclasses.replace(st, intervals_per_period=2 * st.intervals_per_period, estimate_accuracy=False)
    ref = solve_collocation(orbit.system, orbit.p, periods=orbit.periods, cycle0=orbit.cycle0, settings=fine,
                            autonomous=orbit.autonomous, period_guess=orbit.period if orbit.autonomous else None,
                            guess=orbit, signature=orbit.extra["signature_object"])
    if not ref.ok:
        return float("nan")
    orbit.extra["refined_x0"] = ref.x0
    orbit.extra["refined_multipliers"] = ref.multipliers
    return float(np.max(np.abs(ref.x0 - orbit.x0)))


def _dense_fn(prob: _Problem, X, tb):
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


def _extrema(prob: _Problem, X, tb) -> dict[str, tuple[float, float]]:
    """Min and max of every state (exact extrema of the piecewise polynomial)
    and output (sampled on every interval, refined by Brent's method on the
    polynomial) over the whole orbit."""
    sysm, tab = prob.system, prob.tab
    d = tab.degree
    t0, h = prob.interval_times(tb)
    out: dict[str, tuple[float, float]] = {}
    # states: polynomial coefficients per interval, roots of the derivative in (0, 1)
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
    # neighbours, 17 points each, four rounds (bracket / 8^4 -> value error ~1e-9 of a
    # smooth extremum's curvature scale); each bracket stays within one segment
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
        # keep the bracket inside its segment (branch and excitation piece)
        pts = np.clip(pts, tb[SG][:, None], tb[SG + 1][:, None])
        Yp = outputs(pts.ravel(), np.repeat(SG, grid.size)).reshape(ny, len(cand), grid.size)
        vals = SGN[:, None] * Yp[J, np.arange(len(cand))]
        best = vals.argmin(axis=1)
        width = (B - A) / (grid.size - 1)
        c = pts[np.arange(len(cand)), best]
        A, B = c - width, c + width
        for q, (j, sg, _) in enumerate(cand):
            v = sg * vals[q, best[q]]
            lo_v[j], hi_v[j] = (min(lo_v[j], v), hi_v[j]) if sg > 0 else (lo_v[j], max(hi_v[j], v))
    for j, name in enumerate(sysm.output_names):
        out[name] = (float(lo_v[j]), float(hi_v[j]))
    return out


def _contact(prob: _Problem, tb) -> dict[str, Any]:
    """Contact statistics per switching variable from the segments (exact
    durations between the solved event times)."""
    sysm = prob.system
    if sysm.switching is None:
        return {}
    dur = np.diff(tb)
    Ttot = float(tb[-1] - tb[0])
    out = {}
    if prob.use_modes:
        modes = prob.modes
    else:  # a uniform mesh: sample the branches instead
        return {}
    for i, name in enumerate(sysm.switching.names):
        m = modes[:, i]
        fr = {key: float(dur[m == v].sum() / Ttot) for v, key in ((1, "drive"), (0, "separated"), (-1, "back"))}
        n_changes = sum(1 for bd in prob.sig.boundaries for v, _ in bd.changes if v == i)
        out[name] = {**fr, "loses_contact": bool(fr["separated"] + fr["back"] > 0),
                     "touches_back": bool(fr["back"] > 0), "changes": n_changes,
                     "changes_per_base_period": n_changes / prob.periods}
    return out
