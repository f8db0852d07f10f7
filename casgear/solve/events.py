"""The event-located RK4 step: switching surfaces located inside steps.

Fixed-step RK4 across a contact change is only first order (the stages
straddle the kink).  The event-located step of :func:`casgear.solve.period_map`
(``RK4(events=True)``, the default) keeps the grid and its cost, and adds:

1. **Modes in the loop.**  The accumulator carries ``sigma_i = sign(g_i)`` of
   every switching surface of the system (:class:`casgear.model.switching.Switching`:
   ``g(tau, x, p, s)``, ``rhs_sigma(tau, x, p, s, sigma)``).  A step is the RK4
   step of the smooth branch ``rhs_sigma(., sigma)``, modes fixed.
2. **A check.**  ``g`` at the step's end; if no ``g_i sigma_i < 0`` the step is
   accepted (the common path: one evaluation of ``g``, a few comparisons).
3. **Otherwise, the step in pieces** (the event branch, a CasADi
   ``Function.conditional`` called from the step, so the generated C has a
   real ``if``: the common path never evaluates it).  On the interval left,
   from ``(theta_a, x_a)`` to the trial end ``(1, x_b)`` (``theta`` the
   fraction of the step), each surface that changed sign is located on the
   cubic Hermite interpolant of ``g`` through ``g(x_a), g(x_b)`` and their
   time derivatives ``dg/dtheta = h (g_tau + g_x f) + g_s ds/dtheta`` (error
   O(h^4), the order of the step itself), its root found to round-off by a
   safeguarded Newton iteration (Newton steps kept inside the bracket,
   bisection otherwise).  The earliest crossing ``theta_e`` is taken: RK4 from
   ``theta_a`` to ``theta_e``, the mode flipped, RK4 from ``theta_e`` to the end,
   and the end checked again; at most :data:`MAX_EVENTS` events per step.
4. **The excitation inside a step** is the quadratic through the step's three
   stage samples ``s(0), s(1/2), s(1)`` (``s`` is smooth inside a step: its
   jumps are grid-aligned, ``grid="aligned"``); its error O(h^3) enters the
   field of an event step only, over a length O(h): O(h^4) per event, the
   order of RK4 over a period (tests/test_event_map.py measures it).

Tangent: the exact derivative of this map.  The event time is differentiated
implicitly: with ``u_c`` the located root (held constant) the graph uses
``u = u_c - p(u_c) / p'(u_c)``, one Newton correction whose derivative is
``-p_v / p'`` (``p`` the Hermite cubic, ``v`` the inputs it depends on); the
pieces before and after the event then carry the sensitivity of the event
time: where the field jumps this is the discrete form of the saltation
matrix ``S = I + (f+ - f-) g_x^T / (g_x^T f-)``, the identity for a
continuous field (tested against finite differences and the closed form of
a relay oscillator).

Sliding: at an event on a surface across which the field jumps, the new
branch's ``dg/dtau`` is checked: if it pushes back across the surface (both
sides push into it: Filippov sliding), the map stops (the state becomes NaN
with status code :data:`CODE_SLIDING`), it does not integrate chatter.  More
than :data:`MAX_EVENTS` events in one step gives :data:`CODE_TOO_MANY`.

Not located: a surface crossed twice within one step (a contact shorter than
a step whose both ends fall in it): the check only sees the step's end, so
that step stays on its starting branch.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from casgear.errors import InputError

__all__ = ["EventStep", "MAX_EVENTS", "NEWTON_ITERATIONS", "CODE_OK", "CODE_SLIDING", "CODE_TOO_MANY",
           "CODE_MESSAGES", "event_switching"]

#: Events located in one step at most (crossings within
#: :data:`GROUP_TOL` of each other count as one event: the planets of a
#: symmetric gear set cross their surfaces at the same instant).
MAX_EVENTS = 8
#: Crossings this close (fraction of the step left) to the earliest one are
#: switched with it: an error O((GROUP_TOL h)^2) where the field is
#: continuous, and no separate event for the symmetric copies of one mesh.
GROUP_TOL = 1e-10
#: Safeguarded Newton iterations on the Hermite cubic (quadratic convergence
#: from the secant start: round-off after 4-5).
NEWTON_ITERATIONS = 6

#: CasADi name of the state-only event stage (``EventStep.stage_function(tangent=False)``):
#: not a cold name (:data:`casgear.solve.compiled.COLD_SUFFIX`), so it is compiled with the hot path's flags.
STATE_STAGE_NAME = "cg_event_stage_x"

CODE_OK, CODE_SLIDING, CODE_TOO_MANY = 0, 1, 2
CODE_MESSAGES = {
    CODE_SLIDING: "sliding motion (Filippov): both sides of a discontinuous switching surface push into it; "
                  "the event-located map stops there instead of integrating chatter",
    CODE_TOO_MANY: f"more than {MAX_EVENTS} switching events in one RK4 step; use more steps_per_period",
}


def event_switching(system):
    """The detected switching of ``system`` for the event map, or None if it
    has no state-dependent surface.

    Raises
    ------
    InputError
        Non-smooth operations of the state that the map cannot locate
        (``floor``, ``ceil``, ``fmod``, ``remainder``).
    """
    sw = system.switching
    if sw is None or getattr(sw, "g", None) is None or getattr(sw, "rhs_sigma", None) is None:
        return None  # nothing found, or a hand-made object without surfaces: the plain grid
    if getattr(sw, "unsupported", ()):
        raise InputError(f"system {system.name!r}: the event-located RK4 map cannot locate "
                         f"{', '.join(sw.unsupported)} (infinitely many switching surfaces); use "
                         f"RK4(events=False), the plain grid")
    return sw if sw.n_surfaces else None


def _rows(v, a: int, b: int):
    return v[a:b] if b > a else type(v)(0, 1)


def _sx(fn: ca.Function) -> ca.Function:
    return fn if fn.is_a("SXFunction") else fn.expand()


class EventStep:
    """Builder of the event-located step functions of one system and grid.

    Parameters
    ----------
    system : System
    switching : Switching
        The detected surfaces (:func:`event_switching`).
    S : int
        Steps per base period (uniform grid: ``h = T / S``).
    aligned : bool
        The step reads ``[f_k; dphi_k; s_start; s_mid; s_end]`` (aligned
        grid) instead of ``[k/S; s_mid; s_end]`` with ``s_start`` carried.
    """

    def __init__(self, system, switching, S: int, aligned: bool):
        self.system, self.sw = system, switching
        self.S, self.aligned = int(S), bool(aligned)
        self.nx, self.npar, self.ns = system.nx, system.n_params, system.n_exc
        self.ng = switching.n_surfaces
        self.nc = 0 if aligned else self.ns
        self.ne = 2 + 3 * self.ns if aligned else 1 + 2 * self.ns
        self.f = _sx(switching.rhs_sigma)
        self.G = _sx(switching.g)
        self.T = _sx(system.period)
        self.disc = np.array([0.0 if s.continuous else 1.0 for s in switching.surfaces])
        tau, x, p, s = (ca.SX.sym(n, *self.f.size_in(i)) for i, n in enumerate(("tau", "x", "p", "s")))
        dt, dx, ds = ca.SX.sym("dt"), ca.SX.sym("dx", self.nx), ca.SX.sym("ds", self.ns)
        gv = self.G(tau, x, p, s)
        self.Gdot = ca.Function("gdot", [tau, x, p, s, dt, dx, ds],
                                [ca.jtimes(gv, ca.vertcat(tau, x, s), ca.vertcat(dt, dx, ds))])
        self._passes: dict = {}

    # --- sizes of the accumulator ---------------------------------------------
    @property
    def carry(self) -> int:
        """Rows between ``x`` and the tangent in the loop state: ``[s_start (uniform); sigma; code]``."""
        return self.nc + self.ng + 1

    def init_carry(self, x0, s_start, p, c):
        """The carry at the start of a call: ``[s_start; sign(g); 0]`` (MX or SX)."""
        Tp = self.T(p)
        g = self.G(c * Tp, x0, p, s_start)
        sig = ca.if_else(g >= 0, 1, -1) if self.ng else type(x0)(0, 1)
        parts = ([s_start] if self.nc else []) + [sig, type(x0).zeros(1, 1)]
        return ca.vertcat(*parts)

    # --- the step's geometry ---------------------------------------------------
    def _geometry(self, e, s_carry, p, c):
        ns = self.ns
        Tp = self.T(p)
        if self.aligned:
            h = e[1] * Tp
            s0, sm, s1 = _rows(e, 2, 2 + ns), _rows(e, 2 + ns, 2 + 2 * ns), _rows(e, 2 + 2 * ns, 2 + 3 * ns)
        else:
            h = Tp / self.S
            s0, sm, s1 = s_carry, _rows(e, 1, 1 + ns), _rows(e, 1 + ns, 1 + 2 * ns)
        t0 = (c + e[0]) * Tp
        c1 = -3 * s0 + 4 * sm - s1
        c2 = 2 * s0 - 4 * sm + 2 * s1
        return {"t0": t0, "h": h, "s0": s0, "sm": sm, "s1": s1, "c1": c1, "c2": c2}

    @staticmethod
    def _s(geo, th):
        """The excitation's quadratic interpolant at ``theta`` and its ``d/dtheta``."""
        return geo["s0"] + th * (geo["c1"] + th * geo["c2"]), geo["c1"] + 2 * th * geo["c2"]

    def _plain(self, x, sig, geo, p):
        """The RK4 step of branch ``sig`` (the arithmetic of ``rk4._rk4_stages``)."""
        f, h, t0 = self.f, geo["h"], geo["t0"]
        k1 = f(t0, x, p, geo["s0"], sig)
        k2 = f(t0 + h / 2, x + (h / 2) * k1, p, geo["sm"], sig)
        k3 = f(t0 + h / 2, x + (h / 2) * k2, p, geo["sm"], sig)
        k4 = f(t0 + h, x + h * k3, p, geo["s1"], sig)
        return x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)

    def _sub(self, x, tha, thb, sig, geo, p, end_one: bool):
        """RK4 from ``theta_a`` to ``theta_b`` (fractions of the step)."""
        f, h, t0 = self.f, geo["h"], geo["t0"]
        H = (thb - tha) * h
        ta = t0 + tha * h
        sa = self._s(geo, tha)[0]
        smid = self._s(geo, 0.5 * (tha + thb))[0]
        sb = geo["s1"] if end_one else self._s(geo, thb)[0]
        k1 = f(ta, x, p, sa, sig)
        k2 = f(ta + H / 2, x + (H / 2) * k1, p, smid, sig)
        k3 = f(ta + H / 2, x + (H / 2) * k2, p, smid, sig)
        k4 = f(ta + H, x + H * k3, p, sb, sig)
        return x + (H / 6) * (k1 + 2 * k2 + 2 * k3 + k4), k1

    def _gdot(self, th, x, fx, geo, p):
        """``dg/dtheta`` along the field value ``fx`` at ``(theta, x)``."""
        s, ds = self._s(geo, th)
        h = geo["h"]
        return self.Gdot(geo["t0"] + th * h, x, p, s, h, h * fx, ds)

    @staticmethod
    def _any(v):
        return ca.sum1(v) > 0 if v.numel() else ca.SX(0)

    @staticmethod
    def _crossed(g, sig):
        """1 if some ``g_i sigma_i < 0`` (a surface on the other side than its
        mode): the smallest product against 0, by a pairwise ``fmin`` tree
        (``n - 1`` minima and one comparison instead of ``n`` comparisons and
        ``n - 1`` additions; the check runs at every step)."""
        v = [g[i] * sig[i] for i in range(g.numel())]
        if not v:
            return ca.SX(0)
        while len(v) > 1:
            v = [ca.fmin(v[i], v[i + 1]) for i in range(0, len(v) - 1, 2)] + (v[-1:] if len(v) % 2 else [])
        return v[0] < 0

    # --- the root of one surface's Hermite cubic -------------------------------
    def _root_function(self) -> ca.Function:
        """``(mism, g_a, g_b, c1, c2, c3, sigma) -> u``: the root in ``[0, 1]``
        of the cubic ``P(u) = g_a + u (c1 + u (c2 + u c3))`` (one surface), by
        the safeguarded Newton iteration (bracket ``[lo, hi]``, the
        ``sigma`` side at ``lo``, from the secant start; Newton steps kept
        inside the bracket, bisection otherwise; :data:`NEWTON_ITERATIONS`),
        if ``mism`` (the surface changed sign in the step), else 2.  A
        CasADi conditional called once per surface from the stage's SX
        graph, so the generated C runs the iteration only for the surfaces
        that changed sign (one or a few of the gearbox's 12: the 6
        iterations on every surface were half of the stage's instructions,
        docs/events.md)."""
        if "root" in self._passes:
            return self._passes["root"]
        ga, gb, c1, c2, c3, sig = (ca.SX.sym(n) for n in ("ga", "gb", "c1", "c2", "c3", "sig"))
        c0 = ga
        den = ga - gb
        u = ca.if_else(den != 0, ga / ca.if_else(den != 0, den, 1), 0.5)
        u = ca.fmin(ca.fmax(u, 0), 1)
        lo, hi = ca.SX(0), ca.SX(1)
        for _ in range(NEWTON_ITERATIONS):
            pu = c0 + u * (c1 + u * (c2 + u * c3))
            dpu = c1 + u * (2 * c2 + u * 3 * c3)
            same = (pu * sig) > 0  # still on the start side: the root is above u
            lo = ca.if_else(same, u, lo)
            hi = ca.if_else(same, hi, u)
            un = u - pu / ca.if_else(dpu != 0, dpu, 1)
            ok = (dpu != 0) * (un > lo) * (un < hi)
            u = ca.if_else(ok, un, 0.5 * (lo + hi))
        ins = [ga, gb, c1, c2, c3, sig]
        names = ["ga", "gb", "c1", "c2", "c3", "sig"]
        newton = ca.Function("cg_event_root_newton", ins, [u], names, ["u"], {"cse": True})
        none = ca.Function("cg_event_root_none", ins, [ca.SX(2)], names, ["u"])
        cond = ca.Function.conditional("cg_event_root_cond", [none], newton)
        # inside an MX function that SX graphs call as a function (as _switch): the C branches
        mx = [ca.MX.sym(n) for n in ["mism"] + names]
        fn = ca.Function("cg_event_root", mx, [cond(*mx)], ["mism"] + names, ["u"], {"never_inline": True})
        self._passes["root"] = fn
        return fn

    # --- the stage: one located event ----------------------------------------
    def _stage(self, xa, xb, tha, sig, geo, p, uc):
        """Value expressions of one event stage (module docstring, step 3);
        ``uc`` (symbol) stands for the located root, held constant."""
        ng = self.ng
        h = geo["h"]
        s_a = self._s(geo, tha)[0]
        ga = self.G(geo["t0"] + tha * h, xa, p, s_a)
        gb = self.G(geo["t0"] + h, xb, p, geo["s1"])
        fa = self.f(geo["t0"] + tha * h, xa, p, s_a, sig)
        fb = self.f(geo["t0"] + h, xb, p, geo["s1"], sig)
        L = 1 - tha
        da = L * self._gdot(tha, xa, fa, geo, p)
        db = L * self._gdot(ca.SX(1), xb, fb, geo, p)
        # Hermite cubic on u in [0, 1]: P(u) = c0 + u (c1 + u (c2 + u c3))
        c0, c1 = ga, da
        c2 = -3 * ga - 2 * da + 3 * gb - db
        c3 = 2 * ga + da - 2 * gb + db
        mism = (gb * sig) < 0
        # the located root of each surface that changed sign (2 for the others): one call per surface
        # of a conditional that runs the Newton iteration only where the sign changed
        root = self._root_function()
        uu = ca.vertcat(*[root(mism[i], ga[i], gb[i], c1[i], c2[i], c3[i], sig[i]) for i in range(ng)])
        umin = ca.mmin(uu)
        first = mism * (uu <= umin)  # the earliest surface: its root is the event time
        flip = mism * (uu <= umin + GROUP_TOL)  # switched together with it
        # the differentiable root: one Newton correction from the held u_c
        P = ca.sum1(first * (c0 + uc * (c1 + uc * (c2 + uc * c3))))
        dP = ca.sum1(first * (c1 + uc * (2 * c2 + uc * 3 * c3)))
        ud = uc - P / ca.if_else(dP != 0, dP, 1)
        the = tha + L * ud
        xe, _ = self._sub(xa, tha, the, sig, geo, p, end_one=False)
        sig2 = sig - 2 * flip * sig
        xb2, fe = self._sub(xe, the, ca.SX(1), sig2, geo, p, end_one=True)
        # sliding: the new branch pushes back to the old side of a discontinuous surface
        ge_new = self._gdot(the, xe, fe, geo, p)
        slide = self._any(flip * ca.DM(self.disc) * ((sig * ge_new) > 0))
        gb2 = self.G(geo["t0"] + h, xb2, p, geo["s1"])
        mism2 = self._any((gb2 * sig2) < 0)
        return {"xe": xe, "xb": xb2, "the": the, "sig": sig2, "slide": slide, "mism": mism2, "umin": umin}

    # --- functions ------------------------------------------------------------
    def _unpack(self, u, k: int):
        """The parts of a stage vector ``u`` with ``k`` tangent directions."""
        nx, ng, nc = self.nx, self.ng, self.nc
        i, parts = 0, {}
        for key, n_ in (("xa", nx), ("xb", nx), ("tha", 1), ("sig", ng), ("code", 1), ("s0", nc),
                        ("Qa", nx * k), ("Qb", nx * k), ("dth", k)):
            parts[key] = _rows(u, i, i + n_)
            i += n_
        return parts

    def _nu(self, k: int) -> int:
        return 2 * self.nx + 1 + self.ng + 1 + self.nc + 2 * self.nx * k + k

    def stage_function(self, tangent: bool = True) -> ca.Function:
        """The one event stage of this system.

        ``tangent=True``: with ONE tangent direction ``(dx_a, dx_b,
        dtheta_a)`` and its parameter direction ``dp``: ``(u, e, w, dp) ->
        (u_next, flag)``.  Every tangent step function (any number of
        directions, with or without parameter directions) calls this one
        function once per direction, so the generated C holds it once (it is
        cold code, compiled at :data:`casgear.solve.compiled.COLD_LEVEL`:
        its name ends with :data:`~casgear.solve.compiled.COLD_SUFFIX`).

        ``tangent=False``: the state-only stage ``(u, e, w) -> (u_next,
        flag)`` with ``u = [x_a; x_b; theta_a; sigma; code; s_start]`` (no
        tangent rows): the same value expressions (the same located root, the
        same pieces), without the forward derivative, for the state-only
        step (``functions(name, 0)``: ``advance``, sweeps, the batch
        kernel).  Its name does not end with the cold suffix: it is compiled
        with the library's own flags (the hot path's)."""
        key = "stage" if tangent else "stage_x"
        if key in self._passes:
            return self._passes[key]
        npar, ne = self.npar, self.ne
        k = 1 if tangent else 0
        us, e, w, dp = ca.SX.sym("u", self._nu(k)), ca.SX.sym("e", ne), ca.SX.sym("w", npar + 1), ca.SX.sym("dp", npar)
        p, c = _rows(w, 0, npar), w[npar]
        q = self._unpack(us, k)
        geo = self._geometry(e, q["s0"], p, c)
        uc = ca.SX.sym("uc")
        st = self._stage(q["xa"], q["xb"], q["tha"], q["sig"], geo, p, uc)
        code = ca.fmax(q["code"], st["slide"] * CODE_SLIDING)
        parts = [st["xe"], st["xb"], st["the"], st["sig"], code, q["s0"]]
        if tangent:
            vals = ca.vertcat(st["xe"], st["xb"], st["the"])
            v = ca.vertcat(q["xa"], q["xb"], q["tha"], p)
            V = ca.vertcat(q["Qa"], q["Qb"], q["dth"], dp)
            parts.append(ca.jtimes(vals, v, V))
        u_new = ca.vertcat(*parts)
        flag = st["mism"] * (code == 0)
        # the value of the held root is the located one (its Newton correction is then ~0)
        u_new, flag = ca.substitute([u_new, flag], [uc], [st["umin"]])
        if tangent:
            fn = ca.Function("cg_event_stage", [us, e, w, dp], [u_new, flag], ["u", "e", "w", "dp"],
                             ["u_next", "flag"], {"cse": True})
        else:
            fn = ca.Function(STATE_STAGE_NAME, [us, e, w], [u_new, flag], ["u", "e", "w"], ["u_next", "flag"],
                             {"cse": True})
        self._passes[key] = fn
        return fn

    def _stage_k(self, name: str, k: int, pseed) -> ca.Function:
        """``(u, e, w) -> (u_next, flag)`` for ``k`` directions (MX): the
        single-direction stage mapped over the directions (the values are
        recomputed per direction: event steps are few); ``k = 0``: the
        state-only stage (``stage_function(tangent=False)``)."""
        nx, npar, ne = self.nx, self.npar, self.ne
        um, em, wm = ca.MX.sym("u", self._nu(k)), ca.MX.sym("e", ne), ca.MX.sym("w", npar + 1)
        if not k:  # the state only: the stage without its tangent (compiled hot)
            Un, fl = self.stage_function(tangent=False)(um, em, wm)
            return ca.Function(f"{name}_stages", [um, em, wm], [Un, fl], ["u", "e", "w"], ["u_next", "flag"])
        st1 = self.stage_function()
        q = self._unpack(um, k)
        head = ca.vertcat(q["xa"], q["xb"], q["tha"], q["sig"], q["code"], q["s0"])
        Qa, Qb = ca.reshape(q["Qa"], nx, k), ca.reshape(q["Qb"], nx, k)
        U = ca.vertcat(ca.repmat(head, 1, k), Qa, Qb, ca.reshape(q["dth"], 1, k))
        D = ca.DM(pseed) if pseed is not None else ca.DM.zeros(npar, k)
        mapped = st1 if k == 1 else st1.map(f"{name}_stage_map", "serial", k, [1, 2], [])
        Un, fl = mapped(U, em, wm, D)
        nh = head.numel()
        outs = [Un[:nh, 0], ca.vec(Un[nh:nh + nx, :]), ca.vec(Un[nh + nx:nh + 2 * nx, :]), ca.vec(Un[nh + 2 * nx, :])]
        return ca.Function(f"{name}_stages", [um, em, wm], [ca.vertcat(*outs), fl[0]], ["u", "e", "w"],
                           ["u_next", "flag"])

    # --- functions ------------------------------------------------------------
    def functions(self, name: str, k: int, p_dirs: bool = False):
        """``step(z, e, w) -> zf`` with ``z = [x; s_start (uniform); sigma; code; vec(Q)]``.

        ``k`` tangent directions (0: the state only); ``p_dirs``: the last
        ``n_params`` of them are the parameter directions (seed ``[0 I]``,
        ``tangent_xp``)."""
        nx, npar, ng, nc, ne = self.nx, self.npar, self.ng, self.nc, self.ne
        pseed = ca.horzcat(ca.DM(npar, k - npar), ca.DM.eye(npar)) if p_dirs else None
        nu = self._nu(k)
        nout = nx + ng + 1 + nx * k
        e, w = ca.SX.sym("e", ne), ca.SX.sym("w", npar + 1)
        p, c = _rows(w, 0, npar), w[npar]

        def final(u, code):
            q = self._unpack(u, k)
            bad = code > 0
            nan = ca.SX(np.nan)
            xf = ca.if_else(bad, nan * ca.SX.ones(nx), q["xb"])
            Qf = ca.if_else(bad, nan * ca.SX.ones(nx * k), q["Qb"]) if k else ca.SX(0, 1)
            return ca.vertcat(xf, q["sig"], code, Qf)

        us = ca.SX.sym("u", nu)
        q = self._unpack(us, k)
        pass_fn = ca.Function(f"{name}_pass", [us, e, w], [final(us, q["code"])], ["u", "e", "w"], ["out"],
                              {"cse": True})
        fail_fn = ca.Function(f"{name}_fail", [us, e, w], [final(us, ca.fmax(q["code"], CODE_TOO_MANY))],
                              ["u", "e", "w"], ["out"], {"cse": True})

        # the chain: stage j, then (if still a sign change) stage j + 1, ..., then fail
        um, em, wm = ca.MX.sym("u", nu), ca.MX.sym("e", ne), ca.MX.sym("w", npar + 1)
        uo, fl = self._stage_k(name, k, pseed)(um, em, wm)
        nxt = fail_fn
        for j in range(MAX_EVENTS, 0, -1):
            wrap = self._switch(f"{name}_sw{j + 1}", pass_fn, nxt, nu, ne, npar)
            nxt = ca.Function(f"{name}_ev{j}", [um, em, wm], [wrap(fl, uo, em, wm)], ["u", "e", "w"], ["out"])
        first = self._switch(f"{name}_sw1", pass_fn, nxt, nu, ne, npar)

        # the step: the plain RK4 step of the current branch, then the check
        nz = nx + self.carry + nx * k
        z = ca.SX.sym("z", nz)
        x0 = z[:nx]
        s_c = _rows(z, nx, nx + nc)
        sig = _rows(z, nx + nc, nx + nc + ng)
        code_in = z[nx + nc + ng]
        Q0 = _rows(z, nx + self.carry, nz)
        geo = self._geometry(e, s_c, p, c)
        x1 = self._plain(x0, sig, geo, p)
        if k:
            Qm = ca.reshape(Q0, nx, k)
            if p_dirs:
                Q1 = ca.jtimes(x1, ca.vertcat(x0, p), ca.vertcat(Qm, pseed))
            else:
                Q1 = ca.jtimes(x1, x0, Qm)
            tan0 = [Q0, ca.vec(Q1), ca.SX.zeros(k)]
        else:
            tan0 = []
        g1 = self.G(geo["t0"] + geo["h"], x1, p, geo["s1"])
        flag = self._crossed(g1, sig)
        u0 = ca.vertcat(x0, x1, ca.SX(0), sig, ca.SX(0), s_c, *tan0)
        out = first(flag, u0, e, w)
        xo = out[:nx]
        so = _rows(out, nx, nx + ng)
        co = ca.fmax(code_in, out[nx + ng])
        Qo = _rows(out, nx + ng + 1, nout)
        carry = ([geo["s1"]] if nc else []) + [so, co]
        zf = ca.vertcat(xo, *carry, Qo)
        return ca.Function(name, [z, e, w], [zf], ["z", "e", "w"], ["zf"], {"cse": True})

    #: Steps per chunk at most (:meth:`chunked`).
    CHUNK = 8

    @classmethod
    def chunk_steps(cls, S: int) -> int:
        """Steps per chunk of :meth:`chunked`: the largest divisor of ``S`` up to :attr:`CHUNK`."""
        return max(c for c in range(1, min(cls.CHUNK, int(S)) + 1) if int(S) % c == 0)

    def fast_step(self, x, sig, e, p, c, s_carry=None):
        """The common path of one step (SX): the RK4 step of branch ``sig``
        and the check at its end.  Returns ``(x1, flag, s_end)``: ``flag``
        1 if some ``g_i sigma_i < 0`` there (the step must be redone by the
        event-located step), ``s_end`` the excitation at the end (the
        uniform grid's carry).  :meth:`chunked` and the batch kernel
        (:mod:`casgear.dynamics.batch`) are built on it."""
        geo = self._geometry(e, s_carry, p, c)
        x1 = self._plain(x, sig, geo, p)
        g1 = self.G(geo["t0"] + geo["h"], x1, p, geo["s1"])
        return x1, self._crossed(g1, sig), geo["s1"]

    def chunked(self, name: str, S: int, step: ca.Function) -> ca.Function:
        """``fold`` of the state-only event step over ``S`` steps, in chunks:
        each chunk of ``C`` steps (the largest divisor of ``S`` up to
        :attr:`CHUNK`) first runs the plain steps of its modes with no call
        (one check of ``g`` per step, the flag accumulated); only if some
        step of the chunk saw a sign change is the chunk run again from its
        start by ``step`` (the event-located step, ``functions(name, 0)``),
        whose results replace the fast ones.  The same map: where no sign
        change occurs the event step is that plain step (the same arithmetic;
        tests compare the chunked and per-step folds); the common
        path makes one conditional call per chunk instead of one per step
        (planetary model, 256 steps, same run: the event map cost 1.6x the
        plain map per period with a call per step; 1.32x / 1.21x / 1.22x
        with chunks of 16 / 8 / 4 steps, uniform grid).  Redoing a chunk
        from its first flagged step only (the state frozen there by a select
        in every fast step, as the batch kernel does) measured slower on the
        gearbox, and chunks of 4 no faster than 8 (docs/events.md, "Cost")."""
        C = self.chunk_steps(S)
        if C == 1:
            return step.fold(S)
        nx, npar, ng, nc, ne = self.nx, self.npar, self.ng, self.nc, self.ne
        nz = nx + self.carry
        e, w = ca.SX.sym("e", ne), ca.SX.sym("w", npar + 1)
        p, c = _rows(w, 0, npar), w[npar]
        z = ca.SX.sym("z", nz + 1)  # [x; s_start; sigma; code; pending]
        x0 = z[:nx]
        s_c = _rows(z, nx, nx + nc)
        sig = _rows(z, nx + nc, nx + nc + ng)
        x1, flag, s_end = self.fast_step(x0, sig, e, p, c, s_c)
        carry = ([s_end] if nc else []) + [sig, z[nz - 1]]
        fast = ca.Function(f"{name}_fast", [z, e, w], [ca.vertcat(x1, *carry, ca.fmax(z[nz], flag))],
                           ["z", "e", "w"], ["zf"], {"cse": True})
        zm, Em, wm = ca.MX.sym("z", nz), ca.MX.sym("E", ne, C), ca.MX.sym("w", npar + 1)
        zq = ca.MX.sym("zq", nz)
        keep = ca.Function(f"{name}_keep", [zm, Em, wm, zq], [zq], ["z", "E", "w", "zq"], ["zf"])
        slow = ca.Function(f"{name}_redo", [zm, Em, wm, zq], [step.fold(C)(zm, Em, wm)], ["z", "E", "w", "zq"],
                           ["zf"])
        pick = ca.Function.conditional(f"{name}_pick", [keep], slow)
        zf = fast.fold(C)(ca.vertcat(zm, 0), Em, wm)
        chunk = ca.Function(f"{name}_chunk", [zm, Em, wm], [pick(zf[nz], zm, Em, wm, zf[:nz])], ["z", "E", "w"],
                            ["zf"])
        return chunk.fold(S // C)

    @staticmethod
    def _switch(name, pass_fn, ev_fn, nu, ne, npar):
        """``(flag, u, e, w) -> ev(u, e, w) if flag else pass(u, e, w)``: a
        CasADi conditional inside an MX function that SX graphs call as a
        function (``never_inline``), so the generated C branches."""
        sw = ca.Function.conditional(f"{name}_cond", [pass_fn], ev_fn)
        fl, u, e, w = ca.MX.sym("flag"), ca.MX.sym("u", nu), ca.MX.sym("e", ne), ca.MX.sym("w", npar + 1)
        return ca.Function(name, [fl, u, e, w], [sw(fl, u, e, w)], ["flag", "u", "e", "w"], ["out"],
                           {"never_inline": True})
