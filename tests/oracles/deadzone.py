r"""Exact (closed-form, piecewise) solution of the forced dead-zone oscillator.

Equation
--------
.. math::

    x'' + 2\zeta x' + f(x) = F_m + F_a \cos(\Omega \tau),\qquad
    f(x) = \begin{cases} x - b & x > b \quad\text{(drive flank, region +1)}\\
                         0     & |x| \le b \quad\text{(separated, region 0)}\\
                         x + b & x < -b \quad\text{(back flank, region -1)}\end{cases}

Natural frequency 1 in contact.  Parameters (always passed by NAME, as a dict
or keywords): ``zeta`` (0 < zeta < 1), ``F_m``, ``F_a``, ``Omega`` (> 0),
``b`` (> 0).  States are ``(x, v)`` with ``v = dx/dtau``.  A periodic orbit
starts at ``tau = 0`` (forcing phase 0) and repeats after ``k`` forcing
periods ``T = 2 pi / Omega``.

Method
------
In each region the ODE is linear with constant coefficients,
``x'' + 2 zeta x' + kappa x = c + F_a cos(Omega tau)`` with ``kappa = 1,
c = F_m + r b`` in contact (region ``r = +-1``) and ``kappa = 0, c = F_m`` in
the dead zone.  The solution is written in closed form: harmonic particular
solution ``P cos + Q sin``, a constant (``kappa = 1``) or a linear drift
``c s / (2 zeta)`` (``kappa = 0``) and the homogeneous part
``Phi_r(s) y0`` with the exact matrix exponential ``Phi_r(s) = exp(A_r s)``,
``A_r = [[0, 1], [-kappa, -2 zeta]]``.

Switching times (``x = +-b``) are found on the closed form, never by
sampling alone.  The segment is cut into cells of 1/48 of the shortest period
(``2 pi / max(1, Omega)``).  With ``g`` the distance to a boundary
(``g' = +-v``) and a rigorous bound ``A`` of ``|x''|`` on the cell (from the
closed form: ``max(|a(lo)|, |a(hi)|) + Jmax w/2`` with ``Jmax`` a bound of
the third derivative), a cell is *certified crossing-free* when the
quadratic lower bounds ``g(lo) + g'(lo) t - A t^2/2`` (left half) and its
mirror from ``hi`` (right half) stay positive, and *certified to hold exactly
one crossing* when ``g`` changes sign and ``g' + A w < 0`` at one end (then
Brent's method on the cell).  Every other cell -- in practice only cells
where x comes close to a boundary with small speed, i.e. near grazing -- is
subdivided into 8 sub-cells, recursively, down to ``A w^2/8 < 1e-14``; there
the zero of the acceleration and the zeros of ``v`` (extrema of x) are
located by Brent's method, which splits the cell into pieces on which x is
monotone, and the first piece on which ``g`` changes sign holds the
crossing (Brent, ~1e-16 in local time).  The state is then put exactly on the
boundary.  So a near-grazing pair of crossings inside one cell is found
(tested down to a penetration of ~1e-9, crossings 1e-4 apart), and a pair
can only be missed if it penetrates by less than ``_PEN_TOL = 1e-13``: such
a touch is treated as a tangency without switching (an error of order
``1e-13 * sqrt(1e-13)`` in the state).

Saltation and monodromy
-----------------------
The vector field is continuous across ``x = +-b`` (``f`` is continuous), so
the saltation matrix at every switching event is the identity:
``S = I + (F+ - F-) n^T / (n^T F-) = I``.  The state-transition matrix of
the flow is therefore the ordered product of the exact segment matrices
``Phi_r(Delta tau_i)``, and the monodromy of a k-period orbit is that
product over ``k T``.  As the trace of the Jacobian is ``-2 zeta``
everywhere, ``det M = exp(-2 zeta k T)`` exactly (Liouville).  Both facts
are checked in ``tests/test_oracles.py`` (finite differences of the exact
flow, DOP853 with event location).

Accuracy
--------
Over 4 forcing periods with 8-16 switchings, end states and switching
times agree with ``solve_ivp(DOP853)`` with event location and restart at
each switch to 1.6e-11 / 5e-11 at rtol 1e-12 and to 7e-13 / 2e-12 at rtol
1e-13: the differences are the reference's and shrink with its tolerance;
the closed form is accurate to a few ulp per segment.  ``det M`` equals
``exp(-2 zeta k T)`` to ~1e-15 (round-off ``eps ||M||^2``).  Periodic
orbits are converged by Newton on the exact map to ``|P(x0) - x0| < 1e-13``;
located bifurcation parameters are reproducible to ~3e-15.

Everything here is numpy/scipy only and shares no code with casgear.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from ._common import sort_multipliers

__all__ = [
    "PARAM_NAMES", "REGION_NAMES", "flow", "period_map", "periodic_orbit", "grazing_omegas",
    "locate_period_doubling", "locate_fold", "continue_orbit", "sort_multipliers", "region_of",
    "rhs", "permanent_contact_orbit", "CASES",
]

PARAM_NAMES = ("zeta", "F_m", "F_a", "Omega", "b")
REGION_NAMES = {1: "drive", 0: "separated", -1: "back"}

_CELLS_PER_PERIOD = 48
_BRENT_XTOL = 1e-16
_BRENT_RTOL = 4 * np.finfo(float).eps
#: a dip of less than this below a boundary at an extremum of x is a tangency, not a switch
_PEN_TOL = 1e-13


# ----------------------------------------------------------------------------------------
# parameters, regions, vector field
# ----------------------------------------------------------------------------------------
def _params(p=None, **kw):
    d = dict(p or {})
    d.update(kw)
    missing = [n for n in PARAM_NAMES if n not in d]
    if missing:
        raise KeyError(f"missing parameters {missing}; need {PARAM_NAMES} by name")
    q = {n: float(d[n]) for n in PARAM_NAMES}
    if not 0.0 < q["zeta"] < 1.0:
        raise ValueError("zeta must be in (0, 1)")
    if q["Omega"] <= 0 or q["b"] <= 0:
        raise ValueError("Omega and b must be positive")
    return q




def rhs(tau, y, p):
    """Vector field ``(v, F_m + F_a cos(Omega tau) - 2 zeta v - f(x))`` (for reference integrators)."""
    q = _params(p)
    x, v = y[0], y[1]
    b = q["b"]
    f = x - b if x > b else (x + b if x < -b else 0.0)
    return np.array([v, q["F_m"] + q["F_a"] * math.cos(q["Omega"] * tau) - 2 * q["zeta"] * v - f])


def region_of(x, v, tau, p):
    """Region (+1 drive, 0 separated, -1 back) of state ``(x, v)`` at ``tau``.

    On a boundary ``x = +-b`` the region is the one the trajectory enters:
    decided by the sign of ``v`` (or of the acceleration when ``v = 0``)."""
    q = _params(p)
    b = q["b"]
    if x > b:
        return 1
    if x < -b:
        return -1
    if -b < x < b:
        return 0
    s = v
    if s == 0.0:  # acceleration is the same on both sides (continuous field)
        s = q["F_m"] + q["F_a"] * math.cos(q["Omega"] * tau)
    if x == b:
        return 1 if s > 0 else 0
    return -1 if s < 0 else 0


@dataclass
class _Reg:
    """Closed-form data of one linear region."""
    r: int
    kappa: float
    c: float
    P: float
    Q: float
    zeta: float
    Om: float
    Fa: float
    wd: float = 0.0
    # boundaries: (sigma, level, target region); inside <=> sigma (x - level) > 0
    bounds: list = field(default_factory=list)

    def phi(self, s):
        """Exact ``exp(A_r s)`` for array ``s``: returns four arrays (11, 12, 21, 22)."""
        s = np.asarray(s, dtype=float)
        z = self.zeta
        if self.kappa == 0.0:
            e2 = np.exp(-2 * z * s)
            return np.ones_like(s), -np.expm1(-2 * z * s) / (2 * z), np.zeros_like(s), e2
        wd = self.wd
        e = np.exp(-z * s)
        C, S = np.cos(wd * s), np.sin(wd * s)
        return e * (C + z / wd * S), e * S / wd, -e * S / wd, e * (C - z / wd * S)

    def acc_bound(self, h0):
        """Rigorous bounds ``(Amax, Jmax)`` of the second and third derivative of x on
        s >= 0 for the homogeneous initial value ``h0`` (every derivative of the
        homogeneous part is bounded by its amplitude, since |eigenvalue| = 1 in contact
        and 2 zeta in the gap; the harmonic part gains a factor Omega per derivative)."""
        H = math.hypot(self.P, self.Q)
        if self.kappa == 0.0:
            amp2 = 2 * self.zeta * abs(h0[1])
            return amp2 + self.Om ** 2 * H, 2 * self.zeta * amp2 + self.Om ** 3 * H
        amp = math.hypot(h0[0], (h0[1] + self.zeta * h0[0]) / self.wd)
        return amp + self.Om ** 2 * H, amp + self.Om ** 3 * H

    def phi_mat(self, s):
        a, b_, c, d = self.phi(float(s))
        return np.array([[float(a), float(b_)], [float(c), float(d)]])

    def particular(self, tau, s):
        """Particular solution (x, v) at absolute time ``tau`` and local time ``s``."""
        w = self.Om
        ct, st = np.cos(w * tau), np.sin(w * tau)
        xp = self.P * ct + self.Q * st
        vp = w * (-self.P * st + self.Q * ct)
        if self.kappa == 0.0:
            drift = self.c / (2 * self.zeta)
            return xp + drift * s, vp + drift
        return xp + self.c, vp

    def start(self, tau0, y0):
        xp, vp = self.particular(tau0, 0.0)
        return np.array([y0[0] - xp, y0[1] - vp])

    def eval(self, tau0, h0, s):
        """x, v, a at local times ``s`` (array) of the segment starting at ``tau0`` with
        homogeneous initial value ``h0``."""
        s = np.asarray(s, dtype=float)
        f11, f12, f21, f22 = self.phi(s)
        tau = tau0 + s
        xp, vp = self.particular(tau, s)
        x = f11 * h0[0] + f12 * h0[1] + xp
        v = f21 * h0[0] + f22 * h0[1] + vp
        a = self.c + self.Fa * np.cos(self.Om * tau) - self.kappa * x - 2 * self.zeta * v
        return x, v, a


def _regions(q):
    z, Fm, Fa, Om, b = (q[n] for n in PARAM_NAMES)
    out = {}
    for r in (1, 0, -1):
        kappa = 0.0 if r == 0 else 1.0
        c = Fm + r * b * kappa
        # (kappa - Om^2) P + 2 z Om Q = Fa ; -2 z Om P + (kappa - Om^2) Q = 0
        D = (kappa - Om ** 2) ** 2 + (2 * z * Om) ** 2
        P = Fa * (kappa - Om ** 2) / D
        Q = Fa * 2 * z * Om / D
        reg = _Reg(r, kappa, c, P, Q, z, Om, Fa, wd=math.sqrt(1 - z * z) if kappa else 0.0)
        if r == 1:
            reg.bounds = [(1.0, b, 0)]
        elif r == -1:
            reg.bounds = [(-1.0, -b, 0)]
        else:
            reg.bounds = [(-1.0, b, 1), (1.0, -b, -1)]
        out[r] = reg
    return out


# ----------------------------------------------------------------------------------------
# exact propagation
# ----------------------------------------------------------------------------------------
def _zeros_in(fun, lo, hi, flo, fhi):
    """Root of ``fun`` on [lo, hi] if it changes sign strictly (else None)."""
    if flo * fhi < 0:
        return brentq(fun, lo, hi, xtol=_BRENT_XTOL, rtol=_BRENT_RTOL)
    return None


def _segment(reg, tau0, y0, s_end, h, entry_bound, extrema):
    """Advance in region ``reg`` from ``tau0`` (state ``y0``) for at most ``s_end``.

    Returns ``(s_stop, new_region_or_None)`` and appends the extrema
    ``(tau, x)`` found on ``[0, s_stop]`` to ``extrema`` (if it is a list).

    Crossing search: see the module docstring (certified crossing-free cells,
    certified single crossings, recursive subdivision of the rest, Brent on
    monotone pieces; tangencies shallower than ``_PEN_TOL`` are not switches).
    """
    h0 = reg.start(tau0, y0)
    amax, jmax = reg.acc_bound(h0)
    bounds = reg.bounds
    want = isinstance(extrema, list)

    def X(s):
        return float(reg.eval(tau0, h0, s)[0])

    def V(s):
        return float(reg.eval(tau0, h0, s)[1])

    def A(s):
        return float(reg.eval(tau0, h0, s)[2])

    def crit_points(lo, hi, vl, vh, al, ah):
        crit = []
        sa = _zeros_in(A, lo, hi, al, ah)
        if sa is None:
            sv = _zeros_in(V, lo, hi, vl, vh)
            if sv is not None:
                crit.append(sv)
        else:
            va = V(sa)
            sv = _zeros_in(V, lo, sa, vl, va)
            if sv is not None:
                crit.append(sv)
            if va == 0.0:
                crit.append(sa)
            sv = _zeros_in(V, sa, hi, va, vh)
            if sv is not None:
                crit.append(sv)
        return crit

    def pieces(lo, hi, xl, xh, vl, vh, al, ah, Gl, Gh, look):
        crit = crit_points(lo, hi, vl, vh, al, ah)
        xs = [X(s) for s in crit]
        if look:
            pts = [lo] + crit + [hi]
            gv = [Gl] + [np.array([sg * (xx - lv) for (sg, lv, _) in bounds]) for xx in xs] + [Gh]
            for j in range(len(pts) - 1):
                crit_end = j + 1 < len(pts) - 1          # the piece ends at an extremum of x
                for bi, (sg, lv, target) in enumerate(bounds):
                    gl, gr = gv[j][bi], gv[j + 1][bi]
                    cross = (gl > 0 and gr <= 0) or (gr < 0 and gl >= -_PEN_TOL and (pts[j] > 0 or gl == 0))
                    if not cross:
                        continue
                    if crit_end and gr >= -_PEN_TOL:
                        continue    # touches the boundary without penetrating (tangency): no switch
                    if gl > 0 and gr < 0:
                        sr = brentq(lambda s: sg * (X(s) - lv), pts[j], pts[j + 1],
                                    xtol=_BRENT_XTOL, rtol=_BRENT_RTOL)
                    elif gl > 0:
                        sr = pts[j + 1]
                    else:           # already on/behind the boundary at the piece start (round-off)
                        sr = pts[j]
                    if want:
                        extrema.extend((tau0 + s, xx) for s, xx in zip(crit, xs) if s <= sr)
                    return sr, target
        if want:
            extrema.extend((tau0 + s, xx) for s, xx in zip(crit, xs))
        return None

    sig = np.array([sg for (sg, _, _) in bounds])[:, None]
    lev = np.array([lv for (_, lv, _) in bounds])[:, None]

    def search(grid, depth):
        x, v, a = reg.eval(tau0, h0, grid)
        G = sig * (x - lev)          # distance to each boundary, > 0 inside
        D = sig * v                  # its derivative; |D'| <= amax
        if entry_bound is not None and grid[0] == 0.0:
            G[entry_bound, 0] = 0.0
        w = grid[1:] - grid[:-1]
        Gl, Gr, Dl, Dr = G[:, :-1], G[:, 1:], D[:, :-1], D[:, 1:]
        # local bound of |x''| on the cell: |a(s)| <= max(|a(lo)|, |a(hi)|) + Jmax w / 2
        aloc = np.minimum(amax, np.maximum(np.abs(a[:-1]), np.abs(a[1:])) + jmax * w / 2)
        q = aloc * w * w / 8 * (1 + 1e-9) + 1e-300
        # rigorous: g >= Gl + Dl t - amax t^2/2 on the left half, mirrored on the right half
        safe_b = ((Gl >= 0) & (Gr > 0) & ((Gl > 0) | (Dl > 0))
                  & (Gl + Dl * w / 2 - q > 0) & (Gr - Dr * w / 2 - q > 0))
        safe = safe_b.all(axis=0)
        # rigorous: one transversal crossing (g' < 0 on the whole cell)
        mono = (Gl > 0) & (Gr <= 0) & ((Dl + aloc * w < 0) | (Dr + aloc * w < 0))
        simple = (mono & (safe_b | mono).all(axis=0)).any(axis=0)
        cand = ~safe
        if want:
            cand |= (np.sign(v[:-1]) * np.sign(v[1:]) < 0) | (np.sign(a[:-1]) * np.sign(a[1:]) < 0)
        for i in np.nonzero(cand)[0]:
            lo, hi = grid[i], grid[i + 1]
            if hi <= lo:
                continue
            if safe[i]:
                pieces(lo, hi, x[i], x[i + 1], v[i], v[i + 1], a[i], a[i + 1], G[:, i], G[:, i + 1], False)
                continue
            if simple[i]:
                bi = int(np.nonzero(mono[:, i])[0][0])
                sg, lv, target = bounds[bi]
                if G[bi, i + 1] == 0:
                    return hi, target
                sr = brentq(lambda s: sg * (X(s) - lv), lo, hi, xtol=_BRENT_XTOL, rtol=_BRENT_RTOL)
                return sr, target
            if q[i] > 1e-14 and depth < 12:
                hit = search(np.linspace(lo, hi, 9), depth + 1)
            else:
                hit = pieces(lo, hi, x[i], x[i + 1], v[i], v[i + 1], a[i], a[i + 1],
                             G[:, i], G[:, i + 1], True)
            if hit is not None:
                return hit
        return None

    n_cells = max(1, int(math.ceil(s_end / h)))
    chunk = 64
    for c0 in range(0, n_cells, chunk):
        c1 = min(n_cells, c0 + chunk)
        grid = np.arange(c0, c1 + 1) * h
        if c1 == n_cells:
            grid[-1] = s_end
        hit = search(grid, 0)
        if hit is not None:
            return hit
    return s_end, None


def _flow(x0, tau0, tau1, q, want_extrema=False):
    regs = _regions(q)
    y = np.array(x0, dtype=float).reshape(2)
    tau = float(tau0)
    Phi = np.eye(2)
    events, extrema, segments = [], ([] if want_extrema else None), []
    r = region_of(y[0], y[1], tau, q)
    h = 2 * math.pi / max(1.0, q["Omega"]) / _CELLS_PER_PERIOD
    entry = None
    if y[0] == q["b"] or y[0] == -q["b"]:
        lev_idx = {1: 0, -1: 0}.get(r)
        if r == 0:
            lev_idx = 0 if y[0] == q["b"] else 1
        entry = lev_idx
    guard = 0
    while tau < tau1:
        guard += 1
        if guard > 100000:
            raise RuntimeError("too many switching events")
        reg = regs[r]
        s_end = tau1 - tau
        s, new = _segment(reg, tau, y, s_end, h, entry, extrema)
        h0 = reg.start(tau, y)
        xs, vs, _ = reg.eval(tau, h0, np.array([s]))
        Phi = reg.phi_mat(s) @ Phi
        segments.append((tau, tau + s if new is not None else tau1, r))
        if new is None:
            y = np.array([xs[0], vs[0]])
            tau = tau1
            break
        tau_sw = tau + s
        lev = reg.bounds[[t for (_, _, t) in reg.bounds].index(new)][1]
        y = np.array([lev, vs[0]])
        events.append((tau_sw, r, new, float(vs[0])))
        # entry boundary index in the new region
        nb = regs[new].bounds
        entry = [i for i, (_, lv, _) in enumerate(nb) if lv == lev][0]
        r = new
        tau = tau_sw
    return y, Phi, events, extrema, segments


def flow(x0, tau0, tau1, p):
    """Exact flow of the dead-zone oscillator from ``tau0`` to ``tau1``.

    Parameters
    ----------
    x0 : array_like, shape (2,)
        ``(x, v)`` at ``tau0``.
    tau0, tau1 : float
        Start and end time, ``tau1 >= tau0``.
    p : dict
        Parameters by name: ``zeta, F_m, F_a, Omega, b``.

    Returns
    -------
    x1 : ndarray, shape (2,)
        Exact state at ``tau1``.
    Phi : ndarray, shape (2, 2)
        Exact state-transition matrix ``d x1 / d x0``: the ordered product of
        the segment matrices ``exp(A_r dtau)`` (the saltation matrices are the
        identity because the vector field is continuous across ``x = +-b``).
    events : list of (tau, from_region, to_region)
        Switching events, regions +1 (drive, x > b), 0 (separated), -1 (back).
    """
    q = _params(p)
    if tau1 < tau0:
        raise ValueError("flow needs tau1 >= tau0")
    y, Phi, ev, _, _ = _flow(x0, tau0, tau1, q)
    return y, Phi, [e[:3] for e in ev]


def period_map(x0, p, k=1):
    """The k-period stroboscopic map from ``tau = 0`` to ``k 2 pi / Omega``.

    Returns ``(x_k, M)`` with ``M = d x_k / d x0`` exact."""
    q = _params(p)
    T = 2 * math.pi / q["Omega"]
    y, Phi, _, _, _ = _flow(x0, 0.0, k * T, q)
    return y, Phi


def _newton_orbit(x_guess, q, k, tol=1e-13, maxit=60):
    x = np.array(x_guess, dtype=float).reshape(2)
    T = 2 * math.pi / q["Omega"]
    res_norm = np.inf
    for it in range(maxit):
        y, M, _, _, _ = _flow(x, 0.0, k * T, q)
        F = y - x
        res_norm = float(np.max(np.abs(F)))
        if res_norm < tol:
            return x, res_norm
        dx = np.linalg.solve(M - np.eye(2), -F)
        lam = 1.0
        while True:  # simple backtracking on the residual
            xn = x + lam * dx
            yn, _, _, _, _ = _flow(xn, 0.0, k * T, q)
            if np.max(np.abs(yn - xn)) < (1 - 0.25 * lam) * res_norm or lam < 1e-4 or res_norm < 1e-11:
                break
            lam *= 0.5
        x = xn
    y, _, _, _, _ = _flow(x, 0.0, k * T, q)
    res_norm = float(np.max(np.abs(y - x)))
    if res_norm > 1e-11:
        raise RuntimeError(f"Newton on the exact {k}-period map did not converge (residual {res_norm:.3g})")
    return x, res_norm


def periodic_orbit(x_guess, p, k=1, tol=1e-13):
    """Period-k orbit of the exact stroboscopic map (Newton, exact Jacobian ``M - I``).

    Returns
    -------
    dict with keys
        ``x0`` (state at tau = 0), ``residual`` (max |P^k(x0) - x0|),
        ``monodromy`` M, ``multipliers`` (sorted by modulus desc., ties by
        argument), ``events`` (all switching events over k periods),
        ``events_per_period`` (number of events / k), ``x_min``, ``x_max``
        (exact extrema over the orbit, from zeros of v on the closed form),
        ``signature`` (ordered regions visited from tau = 0, one entry per
        segment; the last entry equals the first one for a closed orbit),
        ``k``, ``T`` (forcing period), ``params``, ``grazing_margin``
        (smallest distance of a local extremum of x from ``+-b``: small
        means near grazing) and ``min_switch_speed`` (smallest ``|v|`` at a
        switching event: small means a nearly tangential crossing).
    """
    q = _params(p)
    x0, res = _newton_orbit(x_guess, q, k, tol=tol)
    T = 2 * math.pi / q["Omega"]
    y, M, ev, ext, _ = _flow(x0, 0.0, k * T, q, want_extrema=True)
    xs = [x0[0]] + [e[1] for e in ext]
    sig = [region_of(x0[0], x0[1], 0.0, q)] + [e[2] for e in ev]
    b = q["b"]
    ext_x = [e[1] for e in ext]
    margin = min((min(abs(xx - b), abs(xx + b)) for xx in ext_x), default=float("inf"))
    vmin = min((abs(e[3]) for e in ev), default=float("inf"))  # transversality of the crossings
    ev = [e[:3] for e in ev]
    return {
        "x0": x0, "residual": res, "monodromy": M,
        "multipliers": sort_multipliers(np.linalg.eigvals(M)),
        "events": ev, "events_per_period": len(ev) / k,
        "x_min": float(min(xs)), "x_max": float(max(xs)),
        "signature": sig, "k": k, "T": T, "params": q,
        "grazing_margin": float(margin), "min_switch_speed": float(vmin),
    }


def continue_orbit(x_guess, p, name, values, k=1):
    """Natural-parameter continuation of a period-k orbit over ``values`` of
    parameter ``name`` (each solve starts from the previous solution).
    Returns a list of :func:`periodic_orbit` dicts."""
    q = dict(_params(p))
    out, x = [], np.array(x_guess, float)
    for val in values:
        q[name] = float(val)
        o = periodic_orbit(x, q, k)
        out.append(o)
        x = o["x0"]
    return out


# ----------------------------------------------------------------------------------------
# closed-form grazing of the permanent-contact orbit
# ----------------------------------------------------------------------------------------
def grazing_omegas(zeta, F_m, F_a):
    r"""Omega values where the permanent-contact period-1 orbit grazes ``x = b``.

    In permanent contact the orbit is ``x = b + F_m + A cos(Omega tau - phi)``
    with ``A = F_a / sqrt((1 - Omega^2)^2 + (2 zeta Omega)^2)``; it touches
    ``x = b`` when ``A = F_m``, i.e. at the positive roots of
    ``(1 - W)^2 + 4 zeta^2 W = (F_a / F_m)^2`` with ``W = Omega^2`` (a
    quadratic in W).  Returns the sorted positive Omega roots (0, 1 or 2).
    """
    rho2 = (F_a / F_m) ** 2
    # W^2 + (4 z^2 - 2) W + 1 - rho2 = 0
    B = 4 * zeta ** 2 - 2
    C = 1 - rho2
    disc = B * B - 4 * C
    if disc < 0:
        return np.array([])
    sq = math.sqrt(disc)
    # numerically stable pair
    w1 = (-B - math.copysign(sq, B)) / 2
    roots = [w1, C / w1 if w1 != 0 else (-B + math.copysign(sq, B)) / 2]
    return np.array(sorted(math.sqrt(W) for W in roots if W > 0))


def permanent_contact_orbit(p):
    """Closed-form x0 = (x, v) at tau = 0 of the permanent-contact period-1 orbit
    ``x = b + F_m + P cos(Omega tau) + Q sin(Omega tau)`` (valid while its
    minimum ``b + F_m - A`` stays above ``b``)."""
    q = _params(p)
    reg = _regions(q)[1]
    return np.array([q["b"] + q["F_m"] + reg.P, q["Omega"] * reg.Q])


# ----------------------------------------------------------------------------------------
# bifurcations on the exact flow
# ----------------------------------------------------------------------------------------
class _Branch:
    """Cache of solved orbits along a parameter, guesses from the nearest solved value."""

    def __init__(self, q, name, k, x_guess, lam_guess):
        self.q, self.name, self.k = dict(q), name, k
        self.sol = {}
        qq = dict(q)
        qq[name] = lam_guess
        x, _ = _newton_orbit(x_guess, qq, k)
        self.sol[lam_guess] = x

    def orbit(self, lam):
        lam = float(lam)
        if lam in self.sol:
            x = self.sol[lam]
        else:
            near = min(self.sol, key=lambda l_: abs(l_ - lam))
            x0 = self.sol[near]
            qq = dict(self.q)
            # walk in small steps if far
            n = max(1, int(math.ceil(abs(lam - near) / 0.002)))
            for j in range(1, n + 1):
                qq[self.name] = near + (lam - near) * j / n
                x0, _ = _newton_orbit(x0, qq, self.k)
            x = x0
            self.sol[lam] = x
        qq = dict(self.q)
        qq[self.name] = lam
        T = 2 * math.pi / qq["Omega"]
        y, M, ev, _, _ = _flow(x, 0.0, self.k * T, qq)
        return x, M, ev


def locate_period_doubling(p, name="Omega", bracket=None, k=1, x_guess=None, xtol=1e-14):
    r"""Locate a period-doubling point of a period-k orbit on the exact flow.

    Solves the augmented system ``P^k(x0; lam) - x0 = 0``, ``det(M + I) = 0``
    (i.e. ``1 + tr M + det M = 0``: a multiplier equals -1) for ``(x0, lam)``
    with ``lam = p[name]``.  Since ``M - I`` is regular at a period doubling,
    ``x0`` is eliminated by Newton on the exact map at each ``lam`` (implicit
    function theorem) and the scalar equation is solved by Brent's method on
    ``bracket`` (which must contain one sign change), to ``xtol`` in ``lam``.

    Returns dict: ``value`` (the parameter), ``x0``, ``multipliers``,
    ``residual`` (|det(M + I)| at the root), ``events_per_period``.
    """
    a, b_ = map(float, bracket)
    q = _params({name: a, **dict(p)})      # the parameter ``name`` may be omitted from p
    br = _Branch(q, name, k, x_guess if x_guess is not None else [q["b"] + q["F_m"], 0.0], a)

    def g(lam):
        _, M, _ = br.orbit(lam)
        return float(1.0 + np.trace(M) + np.linalg.det(M))

    ga, gb = g(a), g(b_)
    if ga * gb > 0:
        raise ValueError(f"no sign change of det(M+I) on {bracket}: {ga:.3g}, {gb:.3g}")
    lam = brentq(g, a, b_, xtol=xtol, rtol=_BRENT_RTOL, maxiter=200)
    x, M, ev = br.orbit(lam)
    return {"value": lam, "x0": x, "multipliers": sort_multipliers(np.linalg.eigvals(M)),
            "residual": abs(g(lam)), "events_per_period": len(ev) / k, "name": name, "k": k}


def locate_fold(p, name="Omega", x_guess=None, lam_guess=None, k=1, tol=1e-13, maxit=50, fd=1e-7):
    r"""Locate a fold (saddle-node, a multiplier +1) of a period-k orbit on the exact flow.

    Newton on the augmented system in the unknowns ``(x0, v0, lam)``:

    .. math::  P^k(x_0; \lambda) - x_0 = 0, \qquad \det(M(x_0;\lambda) - I) = 0,

    with the exact ``M`` in the ``x0`` block of the Jacobian and central
    finite differences (step ``fd``) for the ``lam`` column and the gradient
    of ``det(M - I)``.  Converged when the Newton step is below ``tol``
    (in ``lam`` and ``x0``) and the residual is below 1e-12.  The approximate
    Jacobian only affects the rate of convergence, not the solution.

    Returns dict: ``value``, ``x0``, ``multipliers``, ``residual``,
    ``events_per_period``.
    """
    lam = float(lam_guess if lam_guess is not None else p[name])
    q = dict(_params({**dict(p), name: lam}))
    z = np.array([*np.asarray(x_guess, float), lam])

    def G(zz, need_M=False):
        qq = dict(q)
        qq[name] = zz[2]
        T = 2 * math.pi / qq["Omega"]
        y, M, ev, _, _ = _flow(zz[:2], 0.0, k * T, qq)
        res = np.array([y[0] - zz[0], y[1] - zz[1], np.linalg.det(M - np.eye(2))])
        return res, M, ev

    step = np.inf
    for it in range(maxit):
        F, M, ev = G(z)
        J = np.zeros((3, 3))
        J[:2, :2] = M - np.eye(2)
        for j in range(3):
            e = np.zeros(3)
            e[j] = fd * max(1.0, abs(z[j]))
            Fp, _, _ = G(z + e)
            Fm, _, _ = G(z - e)
            d = (Fp - Fm) / (2 * e[j])
            if j == 2:
                J[:, 2] = d
            else:
                J[2, j] = d[2]
        dz = np.linalg.solve(J, -F)
        z = z + dz
        step = float(np.max(np.abs(dz)))
        if step < tol:
            break
    F, M, ev = G(z)
    if np.max(np.abs(F)) > 1e-11:
        raise RuntimeError(f"fold Newton did not converge: residual {F}")
    return {"value": float(z[2]), "x0": z[:2].copy(), "multipliers": sort_multipliers(np.linalg.eigvals(M)),
            "residual": float(np.max(np.abs(F))), "last_step": step,
            "events_per_period": len(ev) / k, "name": name, "k": k}


# ----------------------------------------------------------------------------------------
# catalogue of reproducible cases (computed with this module; regenerate with the
# functions above -- every number is re-checked in tests/test_oracles.py)
# ----------------------------------------------------------------------------------------
#: Documented cases.  Orbit cases: ``params`` (by name), ``k``, a rough ``x_guess``
#: (4 digits, from which :func:`periodic_orbit` converges), the exact ``x0`` at
#: tau = 0, ``multipliers`` (sorted), ``stable``, ``events_per_period``,
#: ``signature``, exact ``x_min``/``x_max``, ``grazing_margin`` and
#: ``min_switch_speed`` (robustness: distance from grazing / tangency).
#: ``resonance_folds``: the two folds (value, x0, multipliers, Newton guess).
#: ``pd_cascade``: PD points of the period-k orbit, k = 1, 2, 4, 8 (value, x0,
#: bracket and guess for :func:`locate_period_doubling`) and the ratios
#: ``(Om_n - Om_{n+1}) / (Om_{n+1} - Om_{n+2})`` (Feigenbaum: 4.669...).
#: ``grazing``: closed-form grazing Omegas of the permanent-contact orbit.
CASES: dict = {'single_sided_p1': {'description': 'stable period-1 orbit with contact loss and drive-flank impacts only '
                                    '(x_min > -b)',
                     'params': {'zeta': 0.05, 'F_m': 0.1, 'F_a': 0.1, 'b': 0.5, 'Omega': 0.8},
                     'k': 1,
                     'x_guess': [0.0664, 0.0808],
                     'x0': [0.06635378403793064, 0.08081014296994705],
                     'multipliers': [(-0.5183392409902535-0.4327384418047975j),
                                     (-0.5183392409902535+0.4327384418047975j)],
                     'stable': True,
                     'events_per_period': 2.0,
                     'signature': [0, 1, 0],
                     'x_min': 0.049495575866181696,
                     'x_max': 0.8841610230627752,
                     'grazing_margin': 0.3841610230627752,
                     'min_switch_speed': 0.33819936263109274},
 'unstable_p1': {'description': 'unstable period-1 orbit past the first period doubling (PD1 = 0.48756...), '
                                'real multiplier < -1; double-sided',
                 'params': {'zeta': 0.05, 'F_m': 0.1, 'F_a': 0.1, 'b': 0.5, 'Omega': 0.48},
                 'k': 1,
                 'x_guess': [0.9821, 0.4195],
                 'x0': [0.9820656112395284, 0.41954916966285727],
                 'multipliers': [(-1.160402979953482+0j), (-0.2327560707874512+0j)],
                 'stable': False,
                 'events_per_period': 4.0,
                 'signature': [1, 0, -1, 0, 1],
                 'x_min': -0.6889213036242906,
                 'x_max': 1.1925187160714457,
                 'grazing_margin': 0.1889213036242906,
                 'min_switch_speed': 0.20648741214018695},
 'stable_p2': {'description': "stable period-2 orbit coexisting with 'unstable_p1' (born at PD1)",
               'params': {'zeta': 0.05, 'F_m': 0.1, 'F_a': 0.1, 'b': 0.5, 'Omega': 0.48},
               'k': 2,
               'x_guess': [0.5666, 0.5542],
               'x0': [0.5665829011122128, 0.554230063392651],
               'multipliers': [(0.10477680859349056-0.24893951319608223j),
                               (0.10477680859349056+0.24893951319608223j)],
               'stable': True,
               'events_per_period': 4.0,
               'signature': [1, 0, -1, 0, 1, 0, -1, 0, 1],
               'x_min': -0.809396237835321,
               'x_max': 1.2084102828975996,
               'grazing_margin': 0.07802013580704281,
               'min_switch_speed': 0.10447377841428251},
 'stable_p4': {'description': 'stable period-4 orbit inside the cascade, between PD2 and PD3 (3.5 switchings '
                              'per period: one back-flank contact of four is missing)',
               'params': {'zeta': 0.05, 'F_m': 0.1, 'F_a': 0.1, 'b': 0.5, 'Omega': 0.4694},
               'k': 4,
               'x_guess': [0.4825, 0.5364],
               'x0': [0.4825108922545804, 0.5364471221180125],
               'multipliers': [(-0.001012682824134368-0.06875389232124379j),
                               (-0.001012682824134368+0.06875389232124379j)],
               'stable': True,
               'events_per_period': 3.5,
               'signature': [0, 1, 0, -1, 0, 1, 0, 1, 0, -1, 0, 1, 0, -1, 0],
               'x_min': -0.8146589894897646,
               'x_max': 1.2066186861729844,
               'grazing_margin': 0.0431601831936399,
               'min_switch_speed': 0.07461767880833481},
 'double_sided_p1': {'description': 'stable double-sided period-1 orbit: drive and back flank every period',
                     'params': {'zeta': 0.05, 'F_m': 0.1, 'F_a': 0.1, 'b': 0.5, 'Omega': 0.6},
                     'k': 1,
                     'x_guess': [0.9147, 0.5935],
                     'x0': [0.9146546075469661, 0.5935073353350777],
                     'multipliers': [(0.058436328002154966-0.589495549387809j),
                                     (0.058436328002154966+0.589495549387809j)],
                     'stable': True,
                     'events_per_period': 4.0,
                     'signature': [1, 0, -1, 0, 1],
                     'x_min': -0.9150459089050615,
                     'x_max': 1.3017549584804198,
                     'grazing_margin': 0.41504590890506154,
                     'min_switch_speed': 0.45147698480191323},
 'hysteresis_large': {'description': "inside the hysteresis loop of 'resonance_folds': stable "
                                     'large-amplitude contact-loss orbit (drive flank only)',
                      'params': {'zeta': 0.05, 'F_m': 0.1, 'F_a': 0.05, 'b': 2.0, 'Omega': 0.6},
                      'k': 1,
                      'x_guess': [1.3961, 0.1904],
                      'x0': [1.3961252588093698, 0.19039786453522442],
                      'multipliers': [(0.14600373185995574-0.5741103704527354j),
                                      (0.14600373185995574+0.5741103704527354j)],
                      'stable': True,
                      'events_per_period': 2.0,
                      'signature': [0, 1, 0],
                      'x_min': 1.2612059842801728,
                      'x_max': 2.4765223619643635,
                      'grazing_margin': 0.4765223619643635,
                      'min_switch_speed': 0.3815390801075236},
 'hysteresis_small': {'description': "inside the hysteresis loop of 'resonance_folds': stable "
                                     'permanent-contact orbit (no switching), closed form',
                      'params': {'zeta': 0.05, 'F_m': 0.1, 'F_a': 0.05, 'b': 2.0, 'Omega': 0.6},
                      'k': 1,
                      'x_guess': [2.1774, 0.0044],
                      'x0': [2.1774443368828655, 0.0043562439496611545],
                      'multipliers': [(-0.30288644692774647-0.5090968546808124j),
                                      (-0.30288644692774647+0.5090968546808124j)],
                      'stable': True,
                      'events_per_period': 0.0,
                      'signature': [1],
                      'x_min': 2.0222160760891184,
                      'x_max': 2.177783923910882,
                      'grazing_margin': 0.022216076089118353,
                      'min_switch_speed': math.inf},
 'resonance_folds': {'description': 'period-1 resonance branch with two smooth folds (multiplier +1), '
                                    'single-sided impacts; between them the branch is unstable and two '
                                    'stable orbits coexist (hysteresis). Lower fold: the large-amplitude '
                                    'branch ends (jump down when Omega decreases); upper fold: contact-loss '
                                    'branch born at grazing (Omega_g = 0.71069) turns back.',
                     'params': {'zeta': 0.05, 'F_m': 0.1, 'F_a': 0.05, 'b': 2.0},
                     'name': 'Omega',
                     'k': 1,
                     'folds': [{'value': 0.45053905185501025,
                                'x0': [1.4531018426284796, 0.4041215442307279],
                                'multipliers': [(0.9999999999999872+0j), (0.2479339674401504+0j)],
                                'guess': (0.4509, [1.4531, 0.4041]),
                                'events_per_period': 2.0},
                               {'value': 0.7481043062023941,
                                'x0': [2.2321242131594627, 0.022628189484809096],
                                'multipliers': [(1.0000000000000142+0j), (0.4317619358669207+0j)],
                                'guess': (0.7481, [2.2321, 0.0226]),
                                'events_per_period': 2.0}],
                     'grazing_omegas': [0.7106873690939233, 1.2185743569476413]},
 'pd_cascade': {'description': 'period-doubling cascade of the double-sided period-1 orbit as Omega '
                               'decreases: PD of the period-k orbit for k = 1, 2, 4, 8 (multiplier -1). '
                               'Between PD2 and PD3 the period-4 orbit loses one back-flank contact at a '
                               'grazing (3.5 switchings/period at PD3 and PD4).',
                'params': {'zeta': 0.05, 'F_m': 0.1, 'F_a': 0.1, 'b': 0.5},
                'name': 'Omega',
                'points': [{'k': 1,
                            'value': 0.4875644024746648,
                            'x0': [0.9803067004580863, 0.42526040289617634],
                            'multipliers': [(-0.9999999999999785+0j), (-0.2756320984822711+0j)],
                            'bracket': [0.485, 0.49],
                            'guess': [0.9803, 0.4253],
                            'events_per_period': 4.0,
                            'residual': 1.5709655798445965e-14},
                           {'k': 2,
                            'value': 0.4712148950939779,
                            'x0': [0.3817877809370871, 0.5060208448883312],
                            'multipliers': [(-0.9999999999999847+0j), (-0.06947401352366214+0j)],
                            'bracket': [0.4711, 0.4713],
                            'guess': [0.3818, 0.506],
                            'events_per_period': 4.0,
                            'residual': 1.444677710793485e-14},
                           {'k': 4,
                            'value': 0.4675654584107436,
                            'x0': [0.5384677209361775, 0.5486119036604901],
                            'multipliers': [(-0.9999999999980878+0j), (-0.004629831525986283+0j)],
                            'bracket': [0.4674, 0.4677],
                            'guess': [0.5385, 0.5486],
                            'events_per_period': 3.5,
                            'residual': 1.9057420572177186e-12},
                           {'k': 8,
                            'value': 0.4667461488234515,
                            'x0': [0.4507969644203011, 0.5278126957511469],
                            'multipliers': [(-1.0000000000019096+0j), (-2.103462664315714e-05+0j)],
                            'bracket': [0.4667, 0.46678],
                            'guess': [0.4508, 0.5278],
                            'events_per_period': 3.5,
                            'residual': 1.9323570081021795e-12}],
                'ratios': [4.480008505366692, 4.45428289847808]},
 'grazing': {'description': 'closed-form grazing of the permanent-contact period-1 orbit with x = b',
             'params': {'zeta': 0.05, 'F_m': 0.1, 'F_a': 0.1, 'b': 0.5},
             'omegas': [1.4106735979665885]}}
