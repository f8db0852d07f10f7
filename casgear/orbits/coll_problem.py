"""The discretised collocation problem of one contact signature and mesh, and
its one condensation chain.

Layout
------
The window ``[tau0, tau0 + Ttot]`` is cut at the signature's boundaries into
segments; segment ``j`` is divided into intervals at fixed *fractions* of its
duration (``mesh[j]``: equal by default, equidistributed by the adaptive
mesh), so the nodes move with the segment's end times (events are
unknowns).  On every interval the state is a polynomial of degree ``d``
(values at the interval start and the ``d`` collocation points).  Unknowns
``w = (X, t_e[, T])``: the interval states, the event times and, for an
autonomous orbit, the period.  Residuals: collocation ``C X_i - h f``,
continuity ``X_{i+1,0} - D X_i`` (the last interval closes periodically),
switching conditions ``d(t_e, x(t_e)) - level b`` and the phase condition.

Condensation (:meth:`Problem.chain`)
------------------------------------
Each interval's collocation states are eliminated (batched dense solves),
leaving the interval transition ``dX_{i+1,0} = T_i dX_{i,0} + alpha_i da +
beta_i db + l_i dlam + c_i`` (``a``, ``b`` the segment's boundary times).  The
transitions are chained along every segment; each event time is eliminated by
its linearised switching condition on the way; the boundary times of fixed
boundaries move with ``T`` (autonomous) or with ``T(lam)`` (forced).  What is
left is the condensed system in ``z = (dx0[, dT], dlam)``: periodicity ``(P -
I) z + q = 0`` (and the phase row).  This is block elimination of the sparse
Jacobian in O(intervals) work with no fill-in; the same chain, restarted at
each fixed boundary with the events eliminated, gives the transition
matrices whose product is the monodromy (:meth:`Problem.factors`).
"""
from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from casgear.errors import ConvergenceError
from casgear.orbits.coll_signature import (FUSED_CHUNK, Signature, collocation_functions, deflections_at,
                                           linearisation_functions,
                                           period_functions, tableau)
from casgear.orbits.switching import DeadZones

__all__ = ["Problem", "Chain", "uniform_mesh", "equidistributed_mesh", "sample_polynomials", "MESH_FLOOR", "REMESH_RATIO", "REMESH_SETTLE", "MAX_REMESH"]

#: Floor of the mesh monitor's density, as a fraction of its mean: every
#: segment keeps a share of the intervals near its share of the window, and a
#: stretch where the solution is a polynomial of degree <= d still gets some.
MESH_FLOOR = 0.1
#: Re-mesh when the largest interval's share of the monitor exceeds the mean
#: share by this factor (about ``REMESH_RATIO^(d+1)`` = 7.6 at d = 4 in the
#: error indicator); a freshly equidistributed mesh is near 1.
REMESH_RATIO = 1.5
#: Once re-meshed, a solution is re-meshed again (at most :data:`MAX_REMESH`
#: times in all) while its ratio exceeds this.
REMESH_SETTLE = 1.15
#: Successive re-meshes of one solve (a coarse solution's monitor is rough: the
#: first re-mesh from equal intervals may need another).
MAX_REMESH = 2


_SAMPLE_BASIS: dict = {}
_ONE_SEGMENT: dict = {}
_EYES: dict = {}


def _eye(n: int, m: int) -> np.ndarray:
    """``np.eye(n, m)``, read-only, made once."""
    e = _EYES.get((n, m))
    if e is None:
        e = _EYES[(n, m)] = np.eye(n, m)
        e.setflags(write=False)
    return e


def sample_basis(tab, ns: int, shift: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``s = (arange(ns) + shift) / ns`` and the basis values ``tab.basis(s)``
    (ns, d+1), computed once per tableau and sampling (read-only arrays)."""
    key = (tab.degree, tab.scheme, int(ns), float(shift))
    got = _SAMPLE_BASIS.get(key)
    if got is None:
        sv = (np.arange(ns) + shift) / ns
        Bv = tab.basis(sv)
        sv.setflags(write=False)
        Bv.setflags(write=False)
        got = _SAMPLE_BASIS[key] = (sv, Bv)
    return got


def sample_polynomials(Bv: np.ndarray, X: np.ndarray) -> np.ndarray:
    """The interval polynomials ``X`` (M, d+1, nx) at the samples whose basis
    values are ``Bv`` (ns, d+1): ``(M ns, nx)``, interval after interval (one
    matrix product; an ``einsum`` over the intervals costs ~6x more)."""
    M, k, nx = X.shape
    Y = Bv @ X.transpose(1, 0, 2).reshape(k, M * nx)        # (ns, M nx)
    return Y.reshape(Bv.shape[0], M, nx).transpose(1, 0, 2).reshape(-1, nx)


def base_period(system, p, e=None):
    """``T(p)`` (and with ``e``, ``(T, dT/dp e)``) through the buffered
    :func:`~casgear.orbits.coll_signature.period_functions`."""
    p = np.asarray(p, dtype=float)
    pf = period_functions(system)

    def build():                      # one input (p, e) and one output (T, dT): one buffer each
        import casadi as ca

        n = p.size
        pe = ca.MX.sym("pe", 2 * n)
        return ca.Function("coll_T_pe", [pe], [ca.vertcat(*pf.fns["T"](pe[:n], pe[n:]))])

    F = pf.composed("T_pe", build)
    out = F(np.concatenate([p, np.zeros_like(p) if e is None else np.asarray(e, dtype=float)]))[0]
    return float(out[0, 0]) if e is None else (float(out[0, 0]), float(out[1, 0]))


def uniform_mesh(intervals: int, durations: np.ndarray, total: float) -> list[np.ndarray]:
    """Interval fractions per segment: ``N_j = max(1, round(intervals * dur_j /
    total))`` equal intervals (the fractions ``0, 1/N_j, ..., 1``)."""
    N = np.maximum(1, np.round(intervals * np.asarray(durations) / total).astype(int))
    return [np.linspace(0.0, 1.0, int(n) + 1) for n in N]


def _allocate(weights: np.ndarray, total: int) -> np.ndarray:
    """``total`` intervals over segments in proportion to ``weights``, at least
    one each (largest remainder; more segments than ``total``: one each)."""
    n = weights.size
    if total <= n:
        return np.ones(n, dtype=int)
    share = weights / weights.sum() * (total - n)
    N = np.floor(share).astype(int)
    rest = total - n - int(N.sum())
    if rest > 0:
        N[np.argsort(-(share - N), kind="stable")[:rest]] += 1
    return N + 1


def equidistributed_mesh(prob: "Problem", X: np.ndarray, tb: np.ndarray, intervals: int,
                         floor: float = MESH_FLOOR, above: float = 0.0) -> tuple[list[np.ndarray] | None, float]:
    """The mesh that equidistributes the collocation error indicator of the
    solution ``X`` (boundary times ``tb``) over ``intervals`` intervals, and
    how far the current mesh is from it.

    The indicator is AUTO-07p's: on interval ``i`` of width ``h_i`` the
    polynomial's ``d``-th derivative ``x^(d)_i`` is constant; the ``(d+1)``-th
    is estimated by the differences of ``x^(d)`` between neighbouring intervals
    of the same segment (one-sided at the segment's ends; a segment of one
    interval: ``|x^(d)| / h``), in the max-norm over the state, and the
    monitor density is ``rho = |x^(d+1)|^(1/(d+1))`` (plus ``floor`` times its
    mean), so that ``h_i^(d+1) |x^(d+1)|`` (the local error) is the same on
    every interval when ``h_i rho_i`` is.  The intervals are allotted to the
    segments by their integrals of ``rho`` (at least one each; segment
    boundaries, the events and the excitation's breakpoints, stay put) and
    placed inside each segment at equal increments of the integral of the
    piecewise-constant density.

    Returns
    -------
    mesh : list of ndarray
        Interval fractions per segment (for :class:`Problem`).
    ratio : float
        ``max_i h_i rho_i`` over the mean ``sum_i h_i rho_i / M`` on the
        current mesh: 1 when it is equidistributed.

    With ``above``, the mesh is None when ``ratio <= above`` (not built: the
    caller keeps the current one).
    """
    d = prob.tab.degree
    t0, h = prob.interval_times(tb)
    lead = prob.tab.coef[d]                                   # d-th derivative of l_k, over d!
    Dd = math.factorial(d) * np.einsum("k,ikx->ix", lead, X) / h[:, None] ** d
    seg = prob.seg_of
    M = prob.M
    q = np.zeros(M)
    cnt = np.zeros(M)
    same = seg[1:] == seg[:-1]
    if M > 1:
        g = np.abs(Dd[1:] - Dd[:-1]).max(axis=1) / (0.5 * (h[1:] + h[:-1]))
        g = np.where(same, g, 0.0)
        q[:-1] += g
        q[1:] += g
        cnt[:-1] += same
        cnt[1:] += same
    alone = cnt == 0
    q = np.where(alone, np.abs(Dd).max(axis=1) / h, q / np.maximum(cnt, 1))
    rho = q ** (1.0 / (d + 1))
    if not np.isfinite(rho).all():
        raise ConvergenceError("mesh monitor: non-finite derivatives")
    Ttot = float(h.sum())
    mean = float((h * rho).sum()) / Ttot
    rho = rho + (floor * mean if mean > 0 else 1.0)
    m = h * rho
    ratio = float(m.max() / (m.sum() / M))
    if ratio <= above:
        return None, ratio
    nseg = prob.nb - 1
    Iseg = np.bincount(seg, weights=m, minlength=nseg)
    Nseg = _allocate(Iseg, int(intervals))
    mesh = []
    for j in range(nseg):
        sel = seg == j
        wf = prob.wfrac[sel]
        cum = np.concatenate([[0.0], np.cumsum(m[sel])])
        cum /= cum[-1]
        edges = np.concatenate([[0.0], np.cumsum(wf)])
        edges /= edges[-1]
        fr = np.interp(np.linspace(0.0, 1.0, int(Nseg[j]) + 1), cum, edges)
        fr[0], fr[-1] = 0.0, 1.0
        mesh.append(fr)
    return mesh, ratio


def _back_function(lf, nc: int, M: int, nx: int, d: int, nseg: int):
    """The fused back-substitution as one call: ``(vt, G, Pin, Y) -> dX``, the
    per-segment vectors ``vt`` ((nx+4), nseg) spread over the intervals by the
    one-hot ``G`` (nseg, M padded: products with 1 and sums with 0, exact),
    ``back`` mapped over the chunks, the ``M`` intervals' states as one column
    (``dX.ravel()`` of :meth:`Problem.back`)."""
    def build():                          # ~0.4 ms, kept on the System's functions
        import casadi as ca

        n4 = nx + 4
        Mp = nc * FUSED_CHUNK
        bk = lf.fns["back"].map(int(nc)) if nc > 1 else lf.fns["back"]
        vts = ca.MX.sym("vt", n4, nseg)
        Gs = ca.MX.sym("G", nseg, Mp)
        Ps = ca.MX.sym("P", nx * n4, Mp)
        Ys = ca.MX.sym("Y", d * nx * n4, Mp)
        v = vts if nseg == 1 and Mp == 1 else ca.mtimes(vts, Gs)
        dX = bk(Ps, Ys, v)[:, :M]
        return ca.Function("coll_back_one", [vts, Gs, Ps, Ys], [ca.vec(dX)])

    return lf.composed(("back1", int(nc), int(M), int(nseg)), build)


#: Segments up to which :meth:`Problem.back` spreads the segments' vectors in the
#: compiled call (a one-hot product of nseg x intervals)
_BACK_SEGMENTS = 16


class Chain:
    """The condensation of one linearisation (module docstring): the
    per-segment start sensitivities ``Pseg``/``qseg``, the boundary-time
    sensitivities ``tP``/``tq`` (in ``z``), the window-end ``P``/``q``, and
    what the back-substitution needs (``prefix``, ``segp``, ``Y``)."""

    __slots__ = ("Pseg", "qseg", "tP", "tq", "P", "q", "prefix", "segp", "Y", "nz", "i_T", "i_l", "fused")


class Problem:
    """The multi-segment collocation problem of one signature and mesh.

    Parameters
    ----------
    system, p :
        The system and the parameter vector.
    sig : Signature
    settings : Collocation
    periods, cycle0, autonomous :
        The orbit's window (forced: ``tau0 = cycle0 T``, ``Ttot = periods T``).
    Ttot, tau0 : float
        The window (autonomous: ``tau0 = 0`` and ``Ttot`` the period guess).
    mesh : list of ndarray, optional
        Interval fractions per segment (each from 0 to 1, increasing);
        default :func:`uniform_mesh` with ``intervals`` intervals in all.
    intervals : int
        Intervals of the default mesh.
    """

    def __init__(self, system, p, sig: Signature, settings, *, periods: int, cycle0: int, autonomous: bool,
                 Ttot: float, tau0: float, intervals: int | None = None, mesh: list[np.ndarray] | None = None):
        self.system, self.p, self.sig, self.settings = system, np.asarray(p, dtype=float), sig, settings
        self.periods, self.cycle0, self.autonomous = int(periods), int(cycle0), bool(autonomous)
        self.tab = tableau(settings.degree, settings.scheme)
        self.nx = system.nx
        self.tau0 = float(tau0)
        self.Ttot = float(Ttot)
        self.T = base_period(system, self.p) if not autonomous else float("nan")
        bd = sig.boundaries
        self.nb = len(bd)
        self.kind = np.array([b.kind == "event" for b in bd])
        self.sigma = np.array([b.sigma if b.kind == "fixed" else 0.0 for b in bd])
        self.ev_b = np.nonzero(self.kind)[0]          # boundary index of each event
        self.E = self.ev_b.size
        self.ev_var = np.array([bd[j].var for j in self.ev_b], dtype=int)
        self.ev_level = np.array([bd[j].level for j in self.ev_b], dtype=float)
        # no event and a fixed window: every segment's duration is fixed and positive
        # (no step can collapse one: Newton's admissible fraction is 1 without a check)
        self.rigid = (self.E == 0 and not autonomous and self.nb > 1
                      and float(np.min(np.diff(self.sigma))) >= 1e-12)
        self.dz = DeadZones.of(system)
        self.use_modes = bool(settings.events) and self.dz is not None
        self.nsw = self.dz.n if self.use_modes else 0
        self.b = self.dz.half_width(p) if self.use_modes else np.zeros(0)
        # fixed piece of every segment: the excitation's smooth piece is selected
        # by the phase of the fixed piece's midpoint (right-continuous jumps do not
        # matter then: every node and event is evaluated on its own piece)
        times = np.asarray(sig.times, dtype=float)
        fixed_idx = np.nonzero(~self.kind)[0]
        nseg = self.nb - 1
        self.seg_piece = np.searchsorted(fixed_idx, np.arange(nseg), side="right") - 1
        self.fixed_idx = fixed_idx
        if mesh is None:
            mesh = uniform_mesh(intervals, np.diff(times), self.Ttot)
        if len(mesh) != nseg:
            raise ValueError(f"mesh: {len(mesh)} segments given, the signature has {nseg}")
        self.mesh = [np.asarray(m, dtype=float) for m in mesh]
        self.N = np.array([m.size - 1 for m in self.mesh], dtype=int)
        self.M = int(self.N.sum())
        self.seg_of = np.repeat(np.arange(nseg), self.N)
        self.first = np.concatenate([[0], np.cumsum(self.N)[:-1]]).astype(int)
        self.frac = np.concatenate([m[:-1] for m in self.mesh])      # interval start, fraction of its segment
        self.wfrac = np.concatenate([np.diff(m) for m in self.mesh])  # interval width, fraction of its segment
        self.fns = collocation_functions(system, self.use_modes, bool(getattr(settings, "compiled", False)))
        self._exc_cache = None
        # the fused linearisation (one compiled call for every interval's residuals and
        # condensed transition; False: the numpy path, also where d nx is too large)
        self.fused = True
        self._linfns = None
        self._blocks0 = None             # the constant parts of the interval blocks
        self._fused_const = None         # the fused linearisation's constant inputs (read only)
        self._segments_const = None      # the segment chain's per-problem constants
        self._T_memo: dict = {}
        self.x_ref = self.f_ref = None   # phase condition (autonomous)
        # successive adaptive re-meshes that made this mesh: at most MAX_REMESH before the
        # next continuation step (its predictor clears the count), so a monitor that does
        # not settle (a kink inside an interval) cannot loop
        self.remeshed = 0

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

    def times(self, w) -> np.ndarray:
        X, te, Ttot = self.unpack(w)
        return self.boundary_times(te, Ttot)

    def durations(self, w) -> np.ndarray:
        return np.diff(self.times(w))

    def interval_times(self, tb):
        seg = self.seg_of
        a, b = tb[seg], tb[seg + 1]
        h = (b - a) * self.wfrac
        t0 = a + (b - a) * self.frac
        return t0, h

    def node_times(self, t0, h):
        return t0[:, None] + self.tab.c[None, :] * h[:, None]

    def at(self, p) -> "Problem":
        """The same signature and mesh at another parameter vector (the window
        follows ``T(p)``)."""
        q = object.__new__(type(self))                  # copy.copy (a plain instance dict), faster
        q.__dict__.update(self.__dict__)
        q.p = np.asarray(p, dtype=float)
        if not self.autonomous:
            memo = self._T_memo                          # shared by the copies: T(p) once per p
            key = q.p.tobytes()
            T = memo.get(key)
            if T is None:
                if len(memo) > 64:
                    memo.clear()
                T = memo[key] = base_period(self.system, q.p)
            q.T = T
            q.Ttot = self.periods * T
            q.tau0 = self.cycle0 * T
        if self.use_modes:
            q.b = self.dz.half_width(q.p)
        q._exc_cache = None
        return q

    # --- excitation at nodes -------------------------------------------------
    def _selector(self, seg_idx):
        """Phase (cycles) selecting the excitation piece of segments."""
        fi = self.fixed_idx
        ps = self.seg_piece[seg_idx]
        ta = self.tau0 + self.sigma[fi[ps]] * self.Ttot
        tb = self.tau0 + self.sigma[fi[ps + 1]] * self.Ttot
        return 0.5 * (ta + tb) / self.T

    def excitation(self, tn: np.ndarray, seg_idx: np.ndarray):
        """``(s, ds/dtau)`` at times ``tn`` (flat) of segments ``seg_idx`` (cached)."""
        ns = self.system.n_exc
        n = tn.size
        if ns == 0:
            return np.zeros((0, n)), np.zeros((0, n))
        c = self._exc_cache
        if c is not None and c[0].shape == tn.shape and np.array_equal(c[0], tn) and np.array_equal(c[1], seg_idx):
            return c[2], c[3]
        S, dS = self.excitation_points(tn, seg_idx)
        self._exc_cache = (tn.copy(), np.asarray(seg_idx).copy(), S, dS)
        return S, dS

    def excitation_points(self, t, seg):
        """Excitation and its rate at times ``t`` of segments ``seg`` (no cache)."""
        ns = self.system.n_exc
        t = np.asarray(t, dtype=float)
        if ns == 0:
            return np.zeros((0, t.size)), np.zeros((0, t.size))
        phi = t / self.T
        if self.settings.events:
            S, dS = self.fns.mapped("exc", t.size)(phi[None, :], self._selector(np.asarray(seg))[None, :])
        else:
            S, dS = self.fns.mapped("exc_plain", t.size)(phi[None, :])
        return np.asarray(S).reshape(ns, t.size), np.asarray(dS).reshape(ns, t.size) / self.T

    # --- residual and linearisation ----------------------------------------
    def linearisation_functions(self):
        """The fused linearisation's functions (:func:`~casgear.orbits.coll_signature.linearisation_functions`),
        None when not used."""
        if not self.fused:
            return None
        if self._linfns is None:
            fns = linearisation_functions(self.system, self.use_modes, self.tab,
                                          bool(getattr(self.settings, "compiled", False)))
            self._linfns = False if fns is None else fns
        return self._linfns or None

    def evaluate(self, w, jac: bool = True, lam=None) -> dict[str, Any]:
        """Residuals at ``w`` and (``jac``) the linearisation.

        With the fused linearisation (:meth:`linearisation_functions`) the
        interval condensation is done here, in two compiled calls (``Y`` and
        the transitions' top rows, then their running products ``prefix`` and
        ``segp``, restarted at each segment); ``lam = (e, dT_dlam)`` (the
        continuation parameter's unit vector and the base period's rate) adds
        its column; :meth:`chain` then only chains the segments."""
        tab, nx, M, d = self.tab, self.nx, self.M, self.tab.degree
        X, te, Ttot = self.unpack(w)
        tb = self.boundary_times(te, Ttot)
        t0, h = self.interval_times(tb)
        tn = self.node_times(t0, h)                      # (M, d)
        seg_n = getattr(self, "_seg_n", None)
        if seg_n is None:                                # the nodes' segments (the mesh is fixed per problem)
            seg_n = self._seg_n = np.repeat(self.seg_of, d)
        tflat = tn.ravel()
        S, dS = self.excitation(tflat, seg_n)
        mn = self.sig.modes[seg_n].T.astype(float) if self.nsw else np.zeros((0, M * d))
        N = M * d
        lf = self.linearisation_functions() if jac else None
        if lf is None:
            Xn = X[:, 1:, :].reshape(M * d, nx).T         # (nx, M d)
        if lf is not None:
            out = self._fused(lf, X, te, Ttot, tb, t0, h, tn, S, dS, mn, lam)
        elif jac:
            f, fx, ft = self.fns.mapped("fj", N)(tflat[None, :], Xn, self.p, S, dS, mn)
            fx = np.asarray(fx).reshape(nx, N, nx).transpose(1, 0, 2).reshape(M, d, nx, nx)
            ft = np.asarray(ft).reshape(nx, N).T.reshape(M, d, nx)
        else:
            f = self.fns.mapped("f", N)(tflat[None, :], Xn, self.p, S, mn)[0]
        if lf is None:
            f = np.asarray(f).reshape(nx, N).T.reshape(M, d, nx)
            rcol = np.einsum("jk,ikn->ijn", tab.C, X) - h[:, None, None] * f
            Xend = np.einsum("k,ikn->in", tab.D, X)
            Xnext = np.roll(X[:, 0, :], -1, axis=0)
            rcont = Xnext - Xend
            out = {"X": X, "te": te, "Ttot": Ttot, "tb": tb, "t0": t0, "h": h, "tn": tn, "f": f,
                   "rcol": rcol, "rcont": rcont}
        return self._events(out, X, te, fx_ft=(fx, ft) if jac and lf is None else None)

    def _events(self, out, X, te, fx_ft=None):
        """:meth:`evaluate`'s switching conditions and phase row."""
        nx = self.nx
        # switching conditions at the events: the state at an event is the start of the next segment
        if self.E:
            Xe = X[self.first[self.ev_b], 0, :]          # (E, nx)
            Se, dSe = self.excitation_points(te, self.ev_b)
            g, gx, gt = self.fns.mapped("g", self.E)(te[None, :], Xe.T, self.p, Se, dSe)
            nsw = self.dz.n
            g = np.asarray(g).reshape(nsw, self.E)
            gx = np.asarray(gx).reshape(nsw, self.E, nx)
            gt = np.asarray(gt).reshape(nsw, self.E)
            e = np.arange(self.E)
            out["rev"] = g[self.ev_var, e] - self.ev_level * self.b[self.ev_var]
            out["gx"] = gx[self.ev_var, e, :]
            out["gt"] = gt[self.ev_var, e]
            out["ev_at"] = (Xe, Se, dSe)                 # (the parameter column's events reuse them)
        else:
            out["rev"] = np.zeros(0)
        if self.autonomous:
            out["rphase"] = np.array([self.f_ref @ (X[0, 0] - self.x_ref)])
        if fx_ft is not None:
            out["fx"], out["ft"] = fx_ft
        return out

    def _fused(self, lf, X, te, Ttot, tb, t0, h, tn, S, dS, mn, lam) -> dict[str, Any]:
        """The fused linearisation (:meth:`evaluate`): one call of the compiled
        interval function mapped over the chunks of intervals, one of the
        running product (restarted at each segment's first interval)."""
        nx, M, d = self.nx, self.M, self.tab.degree
        n4 = nx + 4
        K = FUSED_CHUNK
        nc = -(-M // K)
        Mp = nc * K

        def cols(a, k):                                   # (k, M d) node-major -> (d k, M)
            return a.reshape(k, M, d).transpose(2, 0, 1).reshape(d * k, M)

        ns = S.shape[0]
        if lam is None:
            e = np.zeros(self.system.n_params)
        else:
            e, dTl = lam
        nsw = mn.shape[0]
        # per interval (a row of Z, column-major (rows, Mp) as the buffer wants): its states,
        # the next interval's start, node times, width, mesh fractions, then the excitation
        m1 = (d + 1) * nx
        nrow = m1 + nx + d + 3 + ns * d * 3 + nsw * d
        Z = np.zeros((Mp, nrow))
        Z[:M, :m1] = X.reshape(M, m1)
        Z[:M - 1, m1:m1 + nx] = X[1:, 0, :]
        Z[M - 1, m1:m1 + nx] = X[0, 0, :]
        o = m1 + nx
        Z[:M, o:o + d] = tn
        Z[:M, o + d] = h
        Z[:M, o + d + 1] = self.frac
        Z[:M, o + d + 2] = self.wfrac
        o += d + 3
        extra = []
        if ns:
            V = np.zeros((ns, M * d)) if lam is None else -dS * tn.ravel()[None, :] * (dTl / self.T)
            extra += [cols(S, ns), cols(dS, ns)]
        if nsw:
            extra.append(cols(mn, nsw))
        if ns:
            extra.append(cols(V, ns))
        for r in extra:
            Z[:M, o:o + r.shape[0]] = r.T
            o += r.shape[0]
        out = lf.mapped("blk", nc)(Z.T, self.p, e)[0]     # (rows, Mp)
        nA, nY = nx * n4, d * nx * n4
        o1, o2, o3 = d * nx + nx, d * nx + nx + nA, d * nx + nx + nA + nY
        At, Yv = out[o1:o2, :M], out[o2:o3, :M]
        # one sum: a NaN or an infinity anywhere makes it non-finite
        if not math.isfinite(float(np.sum(out[o1:o3, :M]))):
            raise ConvergenceError("collocation: singular interval block")
        c = self._fused_const
        if c is None or c[0] != Mp:
            eye_f = np.eye(nx, n4).ravel(order="F")
            reset = np.zeros((1, Mp))
            reset[0, self.first] = 1.0
            c = self._fused_const = (Mp, eye_f, reset, self.first + self.N - 1)
        _, eye_f, reset, last = c
        Atp = np.empty((nA, Mp))
        Atp[:, :M] = At
        Atp[:, M:] = eye_f[:, None]
        _, Pn, Pin = lf.accumulated("acc", nc)(eye_f, Atp, reset)
        return {"X": X, "te": te, "Ttot": Ttot, "tb": tb, "t0": t0, "h": h, "tn": tn,
                "_fused": (lf, nc, Pin, out[o2:o3]),
                "rcol": out[:d * nx, :M].T.reshape(M, d, nx), "rcont": out[d * nx:o1, :M].T,
                "trJ": out[o3:, :M].T,
                "Y": Yv.T.reshape(M, n4, d * nx).transpose(0, 2, 1),
                "prefix": Pin[:, :M].T.reshape(M, n4, nx).transpose(0, 2, 1),
                "segp": Pn[:, last].T.reshape(-1, n4, nx).transpose(0, 2, 1),
                "lam": lam is not None}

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
        times move with them)."""
        tab, nx, M, d = self.tab, self.nx, self.M, self.tab.degree
        h = ev["h"]
        if self._blocks0 is None:
            I = np.eye(nx)
            self._blocks0 = (np.kron(tab.C[:, 1:], I), np.kron(tab.C[:, :1], I))   # (d nx, d nx), (d nx, nx)
        C0, Bm = self._blocks0
        A = np.broadcast_to(C0, (M, d * nx, d * nx)).copy()
        # minus h f_x on the diagonal blocks (node j of interval i)
        A5 = A.reshape(M, d, nx, d, nx)
        j = np.arange(d)
        A5[:, j, :, j, :] -= h[None, :, None, None] * ev["fx"].transpose(1, 0, 2, 3)
        f, ft = ev["f"], ev["ft"]
        dr_dt0 = -(h[:, None, None] * ft)                # (M, d, nx)
        dr_dh = -f - h[:, None, None] * tab.c[None, :, None] * ft
        fr, wf = self.frac, self.wfrac
        ga = dr_dt0 * (1 - fr)[:, None, None] - dr_dh * wf[:, None, None]
        gb = dr_dt0 * fr[:, None, None] + dr_dh * wf[:, None, None]
        return A, Bm, ga, gb

    def chain(self, ev, fl=None, gl=None, dT_dlam: float = 0.0) -> Chain:
        """The condensation of the linearisation ``ev`` (module docstring).

        ``fl`` (M, d, nx) and ``gl`` (E,): the explicit parameter derivatives of
        the field at the nodes and of the switching conditions (None: no
        parameter); ``dT_dlam``: the base period's (forced orbits)."""
        if "_chain" in ev and fl is None and gl is None:
            return ev["_chain"]
        tab, nx, M, d = self.tab, self.nx, self.M, self.tab.degree
        chain = self._chain_one if self.nb == 2 and not self.E and not self.autonomous else self._chain_segments
        if "segp" in ev:
            return chain(ev, ev["prefix"], ev["segp"], ev["Y"], gl, dT_dlam, cache=not ev["lam"])
        I = np.eye(nx)
        A, Bm, ga, gb = self.interval_blocks(ev)
        h = ev["h"]
        glam = np.zeros((M, d, nx)) if fl is None else -(h[:, None, None] * fl)
        rhs = np.concatenate([np.broadcast_to(Bm, (M, d * nx, nx)), ga.reshape(M, d * nx, 1),
                              gb.reshape(M, d * nx, 1), glam.reshape(M, d * nx, 1),
                              ev["rcol"].reshape(M, d * nx, 1)], axis=2)
        Y = np.linalg.solve(A, rhs)                      # (M, d nx, nx + 4)
        if not np.isfinite(Y).all():
            raise ConvergenceError("collocation: singular interval block")
        Yr = Y.reshape(M, d, nx, nx + 4)
        DcY = np.einsum("k,ikna->ina", tab.D[1:], Yr)    # (M, nx, nx + 4)
        Aint = np.zeros((M, nx + 4, nx + 4))
        Aint[:, :nx, :nx] = tab.D[0] * I[None] - DcY[:, :, :nx]
        Aint[:, :nx, nx] = -DcY[:, :, nx]
        Aint[:, :nx, nx + 1] = -DcY[:, :, nx + 1]
        Aint[:, :nx, nx + 2] = -DcY[:, :, nx + 2]
        Aint[:, :nx, nx + 3] = -DcY[:, :, nx + 3] - ev["rcont"]
        Aint[:, nx:, nx:] = np.eye(4)
        nb, nseg = self.nb, self.nb - 1
        prefix = np.empty_like(Aint)
        segp = np.empty((nseg, nx + 4, nx + 4))
        I4 = np.eye(nx + 4)
        for j in range(nseg):
            P = I4
            for i in range(self.first[j], self.first[j] + self.N[j]):
                prefix[i] = P
                P = Aint[i] @ P
            segp[j] = P
        return chain(ev, prefix, segp, Y, gl, dT_dlam, cache=fl is None)

    def _chain_segments(self, ev, prefix, segp, Y, gl, dT_dlam, cache: bool) -> Chain:
        """The segments' transitions ``segp`` chained over the window, the event
        times eliminated (:meth:`chain`)."""
        nx = self.nx
        nb, nseg = self.nb, self.nb - 1
        aut = self.autonomous
        nz = nx + int(aut) + 1
        i_T = nx if aut else -1
        i_l = nz - 1
        c = self._segments_const
        if c is None:
            # per problem: the fixed boundaries, the event of each boundary (None: fixed)
            fixed = ~self.kind
            ev_of = [None] * nb
            for e, bi in enumerate(self.ev_b):
                ev_of[int(bi)] = e
            c = self._segments_const = (fixed, self.sigma[fixed], ev_of)
        fixed, sg_fixed, ev_of = c
        tP = np.zeros((nb, nz))
        tq = np.zeros(nb)
        if aut:
            tP[fixed, i_T] = sg_fixed
        else:
            # fixed boundaries tau0 + sigma k T move with T(lam)
            tP[fixed, i_l] = (self.cycle0 + sg_fixed * self.periods) * dT_dlam
        P = np.eye(nx, nz)
        q = np.zeros(nx)
        Pseg = np.empty((nseg, nx, nz))
        qseg = np.empty((nseg, nx))
        if self.E:
            gxs, gts, revs = ev["gx"], ev["gt"], ev["rev"]
        for j in range(nseg):
            Pseg[j] = P
            qseg[j] = q
            S = segp[j]
            Phi = S[:nx, :nx]
            ab, bb, lb, cb = S[:nx, nx], S[:nx, nx + 1], S[:nx, nx + 2], S[:nx, nx + 3]
            P = Phi @ P + ab[:, None] * tP[j]
            P[:, i_l] += lb                               # the parameter's own column
            q = Phi @ q + ab * tq[j] + cb
            e = ev_of[j + 1]
            if e is not None:
                gx = gxs[e]
                den = float(gx @ bb + gts[e])
                if not math.isfinite(den) or abs(den) < 1e-300:
                    raise ConvergenceError("collocation: a switching condition is tangent to the orbit "
                                           "(grazing): its event time is undetermined")
                gle = 0.0 if gl is None else gl[e]
                row = tP[j + 1]
                row[:] = -(gx @ P) / den
                row[i_l] -= gle / den
                tq[j + 1] = -(revs[e] + gx @ q) / den
            P += bb[:, None] * tP[j + 1]
            q = q + bb * tq[j + 1]
        ch = Chain()
        ch.Pseg, ch.qseg, ch.tP, ch.tq, ch.P, ch.q = Pseg, qseg, tP, tq, P, q
        ch.prefix, ch.segp, ch.Y, ch.nz, ch.i_T, ch.i_l = prefix, segp, Y, nz, i_T, i_l
        ch.fused = ev.get("_fused")
        if cache:
            ev["_chain"] = ch
        return ch

    def _chain_one(self, ev, prefix, segp, Y, gl, dT_dlam, cache: bool) -> Chain:
        """:meth:`_chain_segments` of one segment without events (a forced
        orbit of a smooth system): the same numbers, written out (the
        window's ends move with ``T(lam)``; ``P = [Phi, l + a t_a + b t_b]``,
        ``q = c``)."""
        nx = self.nx
        nz = nx + 1
        sg = self.sigma
        tP = np.zeros((2, nz))
        tP[0, nx] = (self.cycle0 + sg[0] * self.periods) * dT_dlam
        tP[1, nx] = (self.cycle0 + sg[1] * self.periods) * dT_dlam
        S = segp[0]
        P = np.empty((nx, nz))
        P[:, :nx] = S[:nx, :nx]
        P[:, nx] = (S[:nx, nx] * tP[0, nx] + S[:nx, nx + 2]) + S[:nx, nx + 1] * tP[1, nx]
        ch = Chain()
        c = _ONE_SEGMENT.get(nx)
        if c is None:                                    # read-only constants
            c = _ONE_SEGMENT[nx] = (_eye(nx, nz)[None], np.zeros((1, nx)), np.zeros(2))
            for a in c:
                a.setflags(write=False)
        ch.Pseg, ch.qseg, ch.tP, ch.tq = c[0], c[1], tP, c[2]
        ch.P, ch.q = P, S[:nx, nx + 3].copy()
        ch.prefix, ch.segp, ch.Y, ch.nz, ch.i_T, ch.i_l = prefix, segp, Y, nz, -1, nz - 1
        ch.fused = ev.get("_fused")
        if cache:
            ev["_chain"] = ch
        return ch

    def back(self, ch: Chain, z: np.ndarray, residual: bool) -> np.ndarray:
        """``dw`` from the condensed ``z = (dx0[, dT], dlam)``; ``residual``: the
        inhomogeneous part included."""
        nx, M, d = self.nx, self.M, self.tab.degree
        dl = float(z[ch.i_l])
        dXs = ch.Pseg @ z
        tb_d = ch.tP @ z
        if residual:
            dXs = dXs + ch.qseg
            tb_d = tb_d + ch.tq
        seg = self.seg_of
        if ch.fused is not None and self.nb - 1 <= _BACK_SEGMENTS:
            lf, nc, Pin, Yraw = ch.fused
            # v per segment (its start's rate, its end times' rates, dl, the residual's weight),
            # spread over its intervals inside the call (_back_function)
            nseg = self.nb - 1
            vt = np.empty((nx + 4, nseg))
            vt[:nx] = dXs.T
            vt[nx] = tb_d[:-1]
            vt[nx + 1] = tb_d[1:]
            vt[nx + 2] = dl
            vt[nx + 3] = 1.0 if residual else 0.0
            G = self.__dict__.get("_gather")
            if G is None or G.shape[1] != Pin.shape[1]:
                G = np.zeros((nseg, Pin.shape[1]))
                G[seg, np.arange(M)] = 1.0
                self._gather = G
            dX = _back_function(lf, nc, M, nx, d, nseg)(vt, G, Pin, Yraw)[0]
        elif ch.fused is not None:
            dX = self._back_intervals(ch, dXs, tb_d, dl, residual)
        else:
            dX = self._back_numpy(ch, dXs, tb_d, dl, residual)
        if not self.E and not self.autonomous:
            return dX.ravel()
        parts = [dX.ravel(), tb_d[self.ev_b]]
        if self.autonomous:
            parts.append([z[ch.i_T]])
        return np.concatenate(parts)

    def _back_numpy(self, ch: Chain, dXs, tb_d, dl: float, residual: bool) -> np.ndarray:
        """The back-substitution in numpy (no fused functions): ``dX`` (M, d+1, nx)."""
        nx, M, d = self.nx, self.M, self.tab.degree
        seg = self.seg_of
        one = np.ones((M, 1)) if residual else np.zeros((M, 1))
        v = np.concatenate([dXs[seg], tb_d[seg][:, None], tb_d[seg + 1][:, None], np.full((M, 1), dl), one], axis=1)
        dX0 = np.einsum("imk,ik->im", ch.prefix[:, :nx, :], v)
        da, db = tb_d[seg], tb_d[seg + 1]
        Y = ch.Y
        dXc = -(np.einsum("ika,ia->ik", Y[:, :, :nx], dX0) + Y[:, :, nx] * da[:, None]
                + Y[:, :, nx + 1] * db[:, None] + Y[:, :, nx + 2] * dl)
        if residual:
            dXc = dXc - Y[:, :, nx + 3]
        return np.concatenate([dX0[:, None, :], dXc.reshape(M, d, nx)], axis=1)

    def _back_intervals(self, ch: Chain, dXs, tb_d, dl: float, residual: bool) -> np.ndarray:
        """The fused back-substitution with ``v`` formed per interval in numpy
        (:meth:`back` beyond :data:`_BACK_SEGMENTS` segments): ``dX`` (M, d+1, nx)."""
        nx, M, d = self.nx, self.M, self.tab.degree
        seg = self.seg_of
        lf, nc, Pin, Yraw = ch.fused
        # v per interval: its start's rate, its segment's end times' rates, dl, the residual's weight
        vp = np.zeros((Pin.shape[1], nx + 4))
        vp[:M, :nx] = dXs[seg]
        vp[:M, nx] = tb_d[seg]
        vp[:M, nx + 1] = tb_d[seg + 1]
        vp[:M, nx + 2] = dl
        if residual:
            vp[:M, nx + 3] = 1.0
        return lf.mapped("back", nc)(Pin, Yraw, vp.T)[0][:, :M].T.reshape(M, d + 1, nx)

    def factors(self, ev, *, frozen_events: bool = False, ch: Chain | None = None) -> list[np.ndarray]:
        """Transition matrices of the linearised collocation equations from
        fixed boundary to fixed boundary (event times eliminated by their
        switching conditions; ``frozen_events``: held fixed instead, the
        saltation check).  Their product is the monodromy."""
        segp = (self.chain(ev) if ch is None else ch).segp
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
    def trajectory(self, X, tb) -> Callable[[np.ndarray], np.ndarray]:
        """``x(tau)`` from the interval polynomials (vectorised callable)."""
        t0, h = self.interval_times(tb)
        tab = self.tab

        def xf(tau):
            tau = np.atleast_1d(np.asarray(tau, dtype=float))
            i = np.clip(np.searchsorted(t0, tau, side="right") - 1, 0, self.M - 1)
            s = np.clip((tau - t0[i]) / h[i], 0.0, 1.0)
            Bv = tab.basis(s)                                # (n, d+1)
            return np.einsum("nk,nkx->nx", Bv, X[i])

        return xf

    def initial_values(self, xf: Callable) -> np.ndarray:
        """The unknown vector from a trajectory and the signature's times."""
        tb = np.asarray(self.sig.times, dtype=float)
        te = tb[self.ev_b]
        t0, h = self.interval_times(tb)
        tn = self.node_times(t0, h)
        pts = np.concatenate([t0[:, None], tn], axis=1)
        X = xf(pts.ravel()).reshape(self.M, self.tab.degree + 1, self.nx)
        return self.pack(X, te, self.Ttot)

    def mode_violation(self, w) -> float:
        """Largest excursion of a deflection off its segment's branch, sampled
        on every interval (0 when the signature is consistent)."""
        if not self.use_modes:
            return 0.0
        X, te, Ttot = self.unpack(w)
        tb = self.boundary_times(te, Ttot)
        tab = self.tab
        t0, h = self.interval_times(tb)
        ns_ = 2 * tab.degree + 2
        s, Bv = sample_basis(tab, ns_, 0.5)
        tt = (t0[:, None] + s[None, :] * h[:, None]).ravel()
        Xs = sample_polynomials(Bv, X)
        seg = np.repeat(self.seg_of, ns_)
        S, _ = self.excitation_points(tt, seg)
        n = tt.size
        D = deflections_at(self.fns, tt, Xs.T, self.p, S).reshape(self.nsw, n)
        m = self.sig.modes[seg].T
        b = self.b[:, None]
        viol = np.where(m > 0, b - D, np.where(m < 0, D + b, np.abs(D) - b))
        return float(max(0.0, viol.max()))

    def deflections(self, tt, xs, seg) -> np.ndarray:
        """Deflections ``(nsw, len(tt))`` at states ``xs`` of segments ``seg``."""
        S, _ = self.excitation_points(tt, seg)
        n = np.size(tt)
        return deflections_at(self.fns, np.atleast_1d(tt), np.atleast_2d(xs).T, self.p, S).reshape(self.dz.n, n)

    def signature_key(self):
        """Events per (variable, level): changes between neighbours mean a grazing."""
        from collections import Counter

        c = Counter()
        for j in self.ev_b:
            for v, lev in self.sig.boundaries[j].changes:
                c[(int(v), int(lev))] += 1
        return c
