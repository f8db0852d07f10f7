"""Fixed-step RK4 as a CasADi graph that advances whole base periods.

The graph (built once per ``(system, steps_per_period)``; every parameter
vector ``p`` is an input, so one build and one compiled library serve every
``Omega`` and backlash ``b``)::

    W(p, c) -> w                    (p, c), or with hoist=True the step's loop invariants
    step(z, e, w) -> z+             one RK4 step, SX (the rhs inlined 4 times); z = [x; s_start]
    base(x0, s0, E_c, p, c) -> x_T  fold of ``step`` over the S steps of one base cycle
    exc(x0, s0, E, p, c0) -> X      mapaccum of ``base`` over the period_cycles cycles
                                    of one excitation period (period-end states)
    block(x0, s0, E, p, c0) -> X    m calls of ``exc`` (m * period_cycles base periods)
    dense(x0, s0, E_c, p, c) -> X   mapaccum of ``step``: the state after every step
    dense_exc(x0, S0, E, p, c0)     mapaccum of ``dense`` over the period_cycles cycles of one
                                    excitation period (each cycle from its own start, ``S0`` the
                                    cycles' start excitations): the dense record of a whole
                                    excitation period in one call
    dense_starts(X0, S0, E, p, c0)  ``dense`` mapped over the period_cycles cycles, cycle ``i``
                                    from its own start ``X0[:, i]`` (an orbit's Poincare points)
    tangent_k(z0, s0, E_c, p, c)    fold of the RK4 step and its forward derivative:
                                    z = [x; vec(Q)], Q (nx x k) pushed through every step
    tangent_xp(z0, s0, E_c, p, c)   the same with the parameter derivative as well:
                                    z = [x; vec(A); vec(B)], A = dx/dx0 (nx x nx),
                                    B = dx/dp (nx x n_params), T(p) inside h and tau included
                                    (its own library, built on first use: see
                                    :func:`build_param_tangent`)

``mapaccum``/``fold`` build a tower of nested loops of at most ``base``
calls (CasADi option, default 10), never an unrolled SX expression:
DESIGN.md measured 155 kB of C for the fold version against 700 MB for the
SX-unrolled one.

Excitation
----------
Step ``k`` (0 <= k < S) of base cycle ``c`` starts at the forcing phase
``phi = c + k/S`` (cycles) and time ``tau = (c + k/S) T(p)``, with step
``h = T(p)/S``.  RK4 evaluates the excitation at ``phi = c + k/S``,
``c + (k + 1/2)/S`` (stages 2 and 3) and ``c + (k + 1)/S``.  These values
come from ``system.excitation.sample`` once per ``(system, S)``, in numpy,
and enter the graph as the columns of ``E``::

    E[:, c*S + k] = [k/S; s(c + k/S); s(c + (k+1/2)/S); s(c + (k+1)/S)]

(``1 + 3 ns`` rows, ``S * period_cycles`` columns; :func:`excitation_samples`).
The graph reads the compact form ``[k/S; s_mid; s_end]`` (:func:`compact_samples`)
and carries ``s_start = s_end`` of the step before in its accumulator
(``s0`` starts it).  Since ``s`` depends on the phase only, the same table
serves every ``Omega``: no interpolation in the hot loop, and a TVMS jump
lands where ``excitation.sample`` puts it.
Run a faulty system from base cycle ``cycle0`` and the table is rolled by
``cycle0 mod period_cycles`` cycles, so each cycle sees its own excitation.

Jump-aligned grid (``grid="aligned"``)
--------------------------------------
The uniform grid puts the TVMS jumps (contact changes) inside steps, where
RK4 is first order.  With ``grid="aligned"`` the ``S`` steps of base cycle
``c`` are spread over the pieces between the excitation's breakpoints
(:meth:`casgear.model.system.Excitation.breakpoints`) that fall in
``[c, c + 1)``: piece ``j`` of length ``L_j`` (cycles) gets ``n_j >= 1`` equal
steps, ``sum n_j = S``, ``n_j`` about ``S L_j`` (chosen to minimise the
largest step), so every breakpoint is a step boundary and the cost per base
period is the same as the uniform grid's (:func:`aligned_grid`).  The steps
differ in length, so the table carries the phase increment of each step
and the excitation at all three stage phases; a stage on a breakpoint is
sampled ``ONE_SIDED_EPS`` cycles inside its step (the one-sided limit)::

    E[:, c*S + k] = [f_k; dphi_k; s(start+); s(mid); s(end-)]

(``2 + 3 ns`` rows; :func:`aligned_samples`), ``tau_k = (c + f_k) T(p)``,
``h_k = dphi_k T(p)``.  No excitation value is carried from step to step
(across a jump the start of a step is not the end of the one before).
"""
from __future__ import annotations

import hashlib
import math
import warnings
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from casgear.errors import InputError
from casgear.model.system import System
from casgear.solve.buffered import Buffered
from casgear.solve.settings import GRIDS, RK4, check_int

__all__ = ["PeriodMap", "period_map", "excitation_samples", "compact_samples", "aligned_grid",
           "aligned_samples", "build_functions", "build_param_tangent", "FUNCTION_NAMES", "PARAM_TANGENT_NAMES",
           "GRIDS", "ONE_SIDED_EPS"]

#: Names of the functions in a period-map library, in generation order.
FUNCTION_NAMES = ("block", "exc", "base", "dense", "tangent_1", "tangent_n", "lle_block", "lle_small", "small",
                  "dense_exc", "dense_starts")

#: The parameter-tangent library (pseudo-arclength continuation), compiled
#: on the first :meth:`PeriodMap.advance_tangent_p`.  Not part of the main
#: library: for the planetary model it doubles the C source and took the
#: compile from 5 s to 28 s, which every sweep would pay without using it.
PARAM_TANGENT_NAMES = ("tangent_xp",)


#: Offset (cycles) of a stage sample from a breakpoint it lies on, into the
#: step: far below any step (>= 1e-9 cycles after merging) and far above the
#: rounding of a phase (< 1e-13 for phases below 100 cycles).
ONE_SIDED_EPS = 1e-12

#: Breakpoints closer than this (cycles) to each other or to a cycle
#: boundary are merged (no step of a sliver): the excitation there is off by
#: at most a jump over this phase interval.
MERGE_TOL = 1e-9


def excitation_samples(system: System, steps_per_period: int) -> np.ndarray:
    """The stage-excitation table ``E`` (``1 + 3 ns`` x ``S * period_cycles``).

    Column ``c*S + k`` holds ``k/S`` and the exact excitation at the three
    RK4 stage phases of step ``k`` of base cycle ``c`` (module docstring).
    """
    S = int(steps_per_period)
    pc = system.period_cycles
    g = np.arange(S * pc)
    frac = (g % S) / S
    if system.n_exc == 0:
        return frac[None, :].astype(float)
    exc = system.excitation
    s0 = exc.sample(g / S)
    sm = exc.sample((g + 0.5) / S)
    s1 = exc.sample((g + 1.0) / S)
    E = np.vstack([frac[None, :], s0, sm, s1])
    if not np.all(np.isfinite(E)):
        raise InputError(f"system {system.name!r}: excitation.sample returned non-finite values "
                        f"at the RK4 stage phases (steps_per_period = {S})")
    return E


def _allocate(lengths: np.ndarray, S: int) -> np.ndarray:
    """Steps per piece: ``n_j >= 1``, ``sum n_j = S``, the largest step
    ``max L_j / n_j`` minimal (greedy from ``floor(S L_j)``)."""
    L = np.asarray(lengths, dtype=float)
    n = np.maximum(1, np.floor(S * L + 1e-9).astype(int))
    while n.sum() > S:  # only from the n_j >= 1 floor: take a step where it costs least
        cand = np.where(n > 1, L / np.maximum(n - 1, 1), np.inf)
        n[int(np.argmin(cand))] -= 1
    while n.sum() < S:
        n[int(np.argmax(L / n))] += 1
    return n


def aligned_grid(system: System, steps_per_period: int) -> dict[str, np.ndarray]:
    """The jump-aligned RK4 grid over one excitation period.

    Each base cycle ``c`` is cut at the breakpoints of the excitation in
    ``(c, c + 1)`` (merged within ``MERGE_TOL``); piece ``j`` of length
    ``L_j`` gets ``n_j >= 1`` equal steps with ``sum n_j = S`` and
    ``n_j ~ S L_j`` (:func:`_allocate`).  Without breakpoints in a cycle its
    steps are the uniform ones (``f_k = k / S``).

    Parameters
    ----------
    system : System
    steps_per_period : int
        ``S``, steps per base period; must be at least the number of pieces
        of every base cycle.

    Returns
    -------
    dict
        ``phi`` (start phase of each step, cycles, ``[0, period_cycles)``),
        ``dphi`` (phase increment), ``frac`` (start phase within its base
        cycle), ``jump_start``/``jump_end`` (bool: the step starts/ends on a
        breakpoint), ``breakpoints`` (the merged breakpoints), each of
        length ``S * period_cycles`` except the last.

    Raises
    ------
    casgear.spec.InputError
        ``S`` smaller than the pieces of some base cycle.
    """
    S = int(steps_per_period)
    pc = system.period_cycles
    raw = system.excitation.breakpoints() if system.excitation is not None else None
    b = np.zeros(0) if raw is None else np.asarray(raw, dtype=float)
    # snap to cycle boundaries, then merge neighbours (a sliver step would only cost a step)
    near = np.round(b)
    b = np.where(np.abs(b - near) <= MERGE_TOL, near, b)
    b = np.mod(b, pc)
    b = np.unique(b)
    if b.size > 1:
        keep = np.concatenate([[True], np.diff(b) > MERGE_TOL])
        b = b[keep]
        if b.size > 1 and b[-1] > pc - MERGE_TOL:  # wraps onto 0
            b = b[:-1]
    on_cycle = {int(v) for v in b if v == np.floor(v)}  # breakpoints at a cycle boundary
    phi, dphi, frac, j0, j1 = [], [], [], [], []
    for r in range(pc):
        inner = b[(b > r) & (b < r + 1)] - r
        edges = np.concatenate([[0.0], inner, [1.0]])
        if edges.size - 1 > S:
            raise InputError(f"steps_per_period = {S}: the aligned grid needs at least {edges.size - 1} steps per base "
                      f"period (base cycle {r} of the excitation has {edges.size - 1} pieces between breakpoints); "
                             f"use at least {edges.size - 1} steps, or RK4(grid='uniform') for the paper's equal steps")
        n = _allocate(np.diff(edges), S)
        start_bp = [r in on_cycle] + [True] * inner.size
        end_bp = [True] * inner.size + [(r + 1) % pc in on_cycle]
        for a, bb, nj, sb, eb in zip(edges[:-1], edges[1:], n, start_bp, end_bp):
            k = np.arange(nj)
            frac.append(a + (bb - a) * k / nj)
            dphi.append(np.full(nj, (bb - a) / nj))
            j0.append(np.concatenate([[sb], np.zeros(nj - 1, bool)]))
            j1.append(np.concatenate([np.zeros(nj - 1, bool), [eb]]))
    frac = np.concatenate(frac)
    cyc = np.repeat(np.arange(pc), S)
    return {"phi": cyc + frac, "frac": frac, "dphi": np.concatenate(dphi),
            "jump_start": np.concatenate(j0).astype(bool), "jump_end": np.concatenate(j1).astype(bool),
            "breakpoints": b}


def aligned_samples(system: System, steps_per_period: int) -> np.ndarray:
    """The stage-excitation table of the aligned grid (``2 + 3 ns`` x ``S * period_cycles``).

    Column ``c*S + k``: ``[f_k; dphi_k; s(start); s(mid); s(end)]`` with
    ``f_k`` the step's start phase within base cycle ``c`` and the
    excitation at the stage phases ``c + f_k``, ``c + f_k + dphi_k / 2`` and
    ``c + f_k + dphi_k``; a start (end) on a breakpoint is sampled
    ``ONE_SIDED_EPS`` cycles later (earlier): the limit from inside the step.
    Computed once per System and ``S`` (the scalar map and the batch kernel read the same table;
    read-only).
    """
    def make():
        E = _aligned_samples(system, int(steps_per_period))
        E.flags.writeable = False
        return E

    return system.cached(("aligned_samples", int(steps_per_period)), make)


def _aligned_samples(system: System, steps_per_period: int) -> np.ndarray:
    g = aligned_grid(system, steps_per_period)
    phi, dphi = g["phi"], g["dphi"]
    if system.n_exc == 0:
        return np.vstack([g["frac"], dphi])
    exc = system.excitation
    # the end of the last step of a piece is the piece's edge: recompute it from the next
    # step's start (exact edges), the excitation period's end for the very last step
    end = np.append(phi[1:], float(system.period_cycles))
    end = np.where(g["jump_end"] | (np.append(g["frac"][1:], 0.0) == 0.0), end, phi + dphi)
    s0 = exc.sample(phi + np.where(g["jump_start"], ONE_SIDED_EPS, 0.0))
    sm = exc.sample(phi + 0.5 * dphi)
    s1 = exc.sample(end - np.where(g["jump_end"], ONE_SIDED_EPS, 0.0))
    E = np.vstack([g["frac"][None, :], dphi[None, :], s0, sm, s1])
    if not np.all(np.isfinite(E)):
        raise InputError(f"system {system.name!r}: excitation.sample returned non-finite values "
                        f"at the aligned RK4 stage phases (steps_per_period = {steps_per_period})")
    return E


def _symbolic_rhs(system: System):
    """The rhs and period as SX functions when possible (inlined into the
    step: one flat expression, CSE'd), else the MX originals (call nodes)."""
    f, T = system.rhs, system.period
    try:
        if not f.is_a("SXFunction"):
            f = f.expand()
        if not T.is_a("SXFunction"):
            T = T.expand()
        return f, T, ca.SX
    except RuntimeError:  # e.g. an interpolant or external inside: keep MX
        return system.rhs, system.period, ca.MX


def _rows(v, a: int, b: int):
    """``v[a:b]`` as a column, also when empty (CasADi slices ``v[1:1]`` of a
    1x1 to 1x0, which ``vertcat`` then counts as a row)."""
    return v[a:b] if b > a else type(v)(0, 1)


def _rk4_stages(f, T, x, s1, e, p, c, S, ns):
    """One RK4 step from ``x`` at phase ``c + e[0]``; ``s1`` the excitation at
    the start, ``e = [k/S; s_mid; s_end]``."""
    Tp = T(p)
    h = Tp / S
    t0 = (c + e[0]) * Tp
    s2, s3 = _rows(e, 1, 1 + ns), _rows(e, 1 + ns, 1 + 2 * ns)
    k1 = f(t0, x, p, s1)
    k2 = f(t0 + h / 2, x + (h / 2) * k1, p, s2)
    k3 = f(t0 + h / 2, x + (h / 2) * k2, p, s2)
    k4 = f(t0 + h, x + h * k3, p, s3)
    return x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)


def _rk4_stages_aligned(f, T, x, e, p, c, ns):
    """One RK4 step of the aligned grid from ``x``:
    ``e = [f_k; dphi_k; s_start; s_mid; s_end]``, ``h = dphi_k T(p)``."""
    Tp = T(p)
    h = e[1] * Tp
    t0 = (c + e[0]) * Tp
    s1, s2, s3 = _rows(e, 2, 2 + ns), _rows(e, 2 + ns, 2 + 2 * ns), _rows(e, 2 + 2 * ns, 2 + 3 * ns)
    k1 = f(t0, x, p, s1)
    k2 = f(t0 + h / 2, x + (h / 2) * k1, p, s2)
    k3 = f(t0 + h / 2, x + (h / 2) * k2, p, s2)
    k4 = f(t0 + h, x + h * k3, p, s3)
    return x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)


def compact_samples(E: np.ndarray, ns: int) -> np.ndarray:
    """The graph's table: ``[k/S; s_mid; s_end]`` per step (``1 + 2 ns`` rows).

    The excitation at the start of a step is the one at the end of the step
    before: the loop carries it (in the accumulator) instead of reading it
    again, which cuts the table, streamed from memory every excitation
    period, by a third (2 MB -> 1.4 MB for the fault model: ~10 % faster).
    """
    return np.ascontiguousarray(np.vstack([E[:1], E[1 + ns:1 + 3 * ns]]))


def _event_step(system: System, S: int, aligned: bool, events: bool):
    """The :class:`casgear.solve.events.EventStep` builder, or None (plain grid,
    or a system without state-dependent switching surfaces)."""
    if not events:
        return None
    from casgear.solve.events import EventStep, event_switching

    sw = event_switching(system)
    return None if sw is None else EventStep(system, sw, S, aligned)


def build_functions(system: System, steps_per_period: int = 256, *, block_periods: int = 64,
                    tangent_dirs: int | None = None, loop_base: int = 10,
                    hoist: bool = False, grid: str = "uniform", events: bool = False) -> dict[str, ca.Function]:
    """Build the CasADi period-map functions (see the module docstring).

    Parameters
    ----------
    system : System
    steps_per_period : int
        RK4 steps per base period ``S``.
    block_periods : int
        Minimum base periods per ``block`` call (rounded up to whole
        excitation periods).  Larger blocks amortise the call overhead.
    tangent_dirs : int, optional
        Directions of ``tangent_n`` (default ``nx``: the full Jacobian).
    loop_base : int
        CasADi's mapaccum ``base`` option: unrolled calls per loop level.
    hoist : bool
        Move the loop invariants of the step (``h``, damping coefficients,
        square roots, divisions by Omega) into ``W(p, c)``, evaluated once
        per base period.  Measured neutral on the planetary model, compiled
        and interpreted (gcc inlines the step into the unrolled loop levels
        and moves the invariants itself), so off by default (and not
        available with ``events``).
    grid : {"uniform", "aligned"}
        ``"aligned"``: the step reads its phase increment and all three
        stage samples from the table (:func:`aligned_samples`) and nothing
        is carried from step to step; the functions keep their signatures
        (``s0`` is then unused).
    events : bool
        The event-located step (:mod:`casgear.solve.events`): the loop also
        carries the modes ``sigma`` of the switching surfaces and a status
        code, and ``block``, ``exc``, ``base``, ``small`` and ``dense`` have
        a second output ``code`` (one per column: 0 ok, else
        :data:`casgear.solve.events.CODE_MESSAGES`).  A system without
        state-dependent surfaces gets the plain functions.

    Returns
    -------
    dict of name -> casadi.Function, keys :data:`FUNCTION_NAMES`.  Inputs
    ``(x0 or z0, s0, E, p, c)``: ``s0`` the excitation at the start phase,
    ``E`` the compact table (:func:`compact_samples`) of one base cycle
    (``base``, ``dense``, ``tangent_k``) or of a whole excitation period
    rolled to the start cycle (``exc``, ``block``).
    """
    S = int(steps_per_period)
    nx, npar, ns, pc = system.nx, system.n_params, system.n_exc, system.period_cycles
    aligned = grid == "aligned"
    ne = 2 + 3 * ns if aligned else 1 + 2 * ns
    nc = 0 if aligned else ns  # excitation carried in the accumulator
    ev = _event_step(system, S, aligned, events)
    nk = ev.carry if ev is not None else nc  # rows of the accumulator between x and the tangent
    f, T, Sym = _symbolic_rhs(system)
    opts_sx = {"cse": True} if Sym is ca.SX else {}
    e, p, c = Sym.sym("e", ne), Sym.sym("p", npar), Sym.sym("c")

    def hoisted(name: str, zin, out):
        """``(step(zin, e, w), W(p, c))``; with ``hoist`` the subexpressions
        of ``out`` that depend on ``p`` and ``c`` only are computed by ``W``
        once per base period instead of in every step."""
        if Sym is ca.SX and hoist:
            out_h, syms, pars = ca.extract_parametric(out, ca.vertcat(p, c), {"extract_trivial": True})
            w = ca.vertcat(*syms) if syms else ca.SX(0, 1)
            wv = ca.vertcat(*pars) if pars else ca.SX(0, 1)
        else:  # pass (p, c) through
            out_h, w, wv = out, ca.vertcat(p, c), ca.vertcat(p, c)
        W = ca.Function(f"{name}_w", [p, c], [wv], ["p", "c"], ["w"], opts_sx)
        stepf = ca.Function(name, [zin, e, w], [out_h], ["z", "e", "w"], ["zf"], opts_sx)
        return stepf, W

    def make_step(name: str, k: int):
        """Accumulator ``z = [x; carry; vec(Q)]`` (``Q`` nx x k, k = 0: no tangent)."""
        if ev is not None:
            ps, cs = ca.SX.sym("p", npar), ca.SX.sym("c")
            W = ca.Function(f"{name}_w", [ps, cs], [ca.vertcat(ps, cs)], ["p", "c"], ["w"])
            return ev.functions(name, k), W
        z = Sym.sym("z", nx + nc + nx * k)
        if aligned:
            xz = z[:nx]
            xn = _rk4_stages_aligned(f, T, xz, e, p, c, ns)
            out = [xn]
        else:
            xz, sz = z[:nx], _rows(z, nx, nx + ns)
            xn = _rk4_stages(f, T, xz, sz, e, p, c, S, ns)
            out = [xn, _rows(e, 1 + ns, 1 + 2 * ns)]
        if k:
            Q = ca.reshape(z[nx + nc:], nx, k)
            out.append(ca.vec(ca.jtimes(xn, xz, Q)))
        return hoisted(name, z, ca.vertcat(*out))

    def start(X, S0_, Emat, P_, C_):
        """The accumulator's first rows ``[x; carry]`` at the start of a call."""
        if ev is not None:
            s_start = Emat[2:2 + ns, 0] if aligned else S0_
            return ca.vertcat(X, ev.init_carry(X, s_start, P_, C_))
        return X if aligned else ca.vertcat(X, S0_)

    def outs_of(Z):
        """``[X]`` or, with events, ``[X, code]`` of accumulator columns ``Z``."""
        return [Z[:nx, :]] + ([Z[nx + nk - 1, :]] if ev is not None else [])

    onames = ["X", "code"] if ev is not None else ["X"]
    lo = {"base": loop_base}
    step, W = make_step("cg_step", 0)
    X0, S0, P, C = ca.MX.sym("x0", nx), ca.MX.sym("s0", ns), ca.MX.sym("p", npar), ca.MX.sym("c")
    Ec = ca.MX.sym("E", ne, S)
    fold = ev.chunked("cg_step", S, step) if ev is not None else step.fold(S)
    zs = ca.MX.sym("z0", nx + nk)
    base_z = ca.Function("cg_base_z", [zs, Ec, P, C], [fold(zs, Ec, W(P, C))], ["z0", "E", "p", "c"], ["zf"])
    zb = base_z(start(X0, S0, Ec, P, C), Ec, P, C)
    base = ca.Function("cg_base", [X0, S0, Ec, P, C], outs_of(zb), ["x0", "s0", "E", "p", "c"],
                       ["xf"] + onames[1:])
    dense_acc = step.mapaccum("cg_dense_acc", S, 1, lo)
    dense = ca.Function("cg_dense", [X0, S0, Ec, P, C], outs_of(dense_acc(start(X0, S0, Ec, P, C), Ec, W(P, C))),
                        ["x0", "s0", "E", "p", "c"], onames)

    Ee = ca.MX.sym("E", ne, S * pc)
    cyc = C + ca.DM(np.arange(pc, dtype=float)).T
    exc_acc = base_z.mapaccum("cg_exc_acc", pc, 1, lo)
    exc_z = ca.Function("cg_exc_z", [zs, Ee, P, C], [exc_acc(zs, Ee, P, cyc)], ["z0", "E", "p", "c"], ["Z"])
    Z0e = start(X0, S0, Ee, P, C)
    exc = ca.Function("cg_exc", [X0, S0, Ee, P, C], outs_of(exc_z(Z0e, Ee, P, C)), ["x0", "s0", "E", "p", "c"], onames)

    def chained(nodes: int):
        zc, cols = Z0e, []
        for i in range(nodes):  # call nodes sharing the one table E (no repmat copies)
            Zi = exc_z(zc, Ee, P, C + i * pc)
            cols.append(Zi)
            zc = Zi[:, -1]
        return outs_of(ca.horzcat(*cols))

    m = max(1, math.ceil(block_periods / pc))
    block = ca.Function("cg_block", [X0, S0, Ee, P, C], chained(m), ["x0", "s0", "E", "p", "c"], onames)
    # at least 8 base periods: remainders without a call per period
    small = ca.Function("cg_small", [X0, S0, Ee, P, C], chained(max(1, math.ceil(8 / pc))),
                        ["x0", "s0", "E", "p", "c"], onames)

    # the dense record of a whole excitation period in one call: ``dense`` of every cycle (its own
    # start: the same calls as the per-period loop) chained in C, the cycles' tables read in place
    xd = ca.MX.sym("x", nx)
    Od = dense.call([xd, S0, Ec, P, C])
    dense_cyc = ca.Function("cg_dense_cyc", [xd, S0, Ec, P, C], [Od[0][:, -1]] + Od,
                            ["x0", "s0", "E", "p", "c"], ["xf"] + onames)
    S0e = ca.MX.sym("s0", ns, pc)
    Od = dense_cyc.mapaccum("cg_dense_exc_acc", pc, 1, lo).call([X0, S0e, Ee, P, cyc])
    dense_exc = ca.Function("cg_dense_exc", [X0, S0e, Ee, P, C], Od[1:], ["x0", "s0", "E", "p", "c"], onames)
    # the same cycles, each from its own given start (an orbit's Poincare points): dense mapped in C
    X0s = ca.MX.sym("x0", nx, pc)
    Os = dense.map("cg_dense_starts_map", "serial", pc, [3], []).call([X0s, S0e, Ee, P, cyc])
    dense_starts = ca.Function("cg_dense_starts", [X0s, S0e, Ee, P, C], Os, ["x0", "s0", "E", "p", "c"], onames)

    fns = {"block": block, "exc": exc, "base": base, "dense": dense, "small": small, "dense_exc": dense_exc,
           "dense_starts": dense_starts}
    kn = nx if tangent_dirs is None else int(tangent_dirs)
    for key, k in (("tangent_1", 1), ("tangent_n", kn)):
        tstep, TW = make_step(f"cg_tstep_{k}", k)
        tf = tstep.fold(S)
        Zt = ca.MX.sym("z0", nx * (1 + k))  # [x; vec(Q)]
        zf = tf(ca.vertcat(start(Zt[:nx], S0, Ec, P, C), Zt[nx:]), Ec, TW(P, C))
        fns[key] = ca.Function(f"cg_{key}", [Zt, S0, Ec, P, C], [ca.vertcat(zf[:nx], _rows(zf, nx + nk, zf.numel()))],
                               ["z0", "s0", "E", "p", "c"], ["zf"])
        if k == 1:
            t1_fold, t1_w = tf, TW
    fns.update(_lle_functions(t1_fold, t1_w, nx, npar, nk, ns, pc, S, ne, m, lo,
                              lambda X, S0_, E_, P_, C_: _rows(start(X, S0_, E_, P_, C_), nx, nx + nk)))
    return fns


def _lle_functions(tfold, TW, nx: int, npar: int, nc: int, ns: int, pc: int, S: int, ne: int, m: int, lo,
                   carry0=None):
    """``lle_block`` and ``lle_small``: many base periods of the state and one
    tangent direction, the direction renormalised after every period, in one
    call (Benettin's loop for the largest exponent without a Python call per
    period).  Inputs ``(z0 = [x; v], s0, E, p, c)`` with ``E`` the table of
    an excitation period rolled to the start cycle (as ``exc``); output
    ``X`` with one column ``[x; log |v|]`` per base period and ``v`` the
    unit direction at the end.  ``lle_block`` covers the periods of
    ``block``, ``lle_small`` one excitation period (at least 8 base
    periods).  ``nc`` rows of carry follow ``x`` in the accumulator;
    ``carry0(x, s0, E, p, c)`` gives them at the start (default ``s0[:nc]``)."""
    zz = ca.MX.sym("zz", nx + nc + nx + 1)  # [x; carry; v; log|v| of the period before (unused)]
    Ec = ca.MX.sym("E", ne, S)
    P, C = ca.MX.sym("p", npar), ca.MX.sym("c")
    zf = tfold(zz[:-1], Ec, TW(P, C))
    v = zf[nx + nc:]
    nv = ca.norm_2(v)
    per = ca.Function("cg_lle_period", [zz, Ec, P, C], [ca.vertcat(zf[:nx + nc], v / nv, ca.log(nv))],
                      ["z0", "E", "p", "c"], ["zf"])
    Ee = ca.MX.sym("E", ne, S * pc)
    cyc = C + ca.DM(np.arange(pc, dtype=float)).T
    acc = per.mapaccum("cg_lle_acc", pc, 1, lo)
    exc_z = ca.Function("cg_lle_exc_z", [zz, Ee, P, C], [acc(zz, Ee, P, cyc)], ["z0", "E", "p", "c"], ["Z"])
    Zt, S0 = ca.MX.sym("z0", 2 * nx), ca.MX.sym("s0", ns)
    carry = _rows(S0, 0, nc) if carry0 is None else carry0(Zt[:nx], S0, Ee, P, C)
    z0 = ca.vertcat(Zt[:nx], carry, Zt[nx:], ca.MX(0))
    out = {}
    for key, nodes in (("lle_block", m), ("lle_small", max(1, math.ceil(8 / pc)))):
        zc, cols = z0, []
        for i in range(nodes):  # call nodes sharing the one table E (no repmat copies)
            Zi = exc_z(zc, Ee, P, C + i * pc)
            cols.append(ca.vertcat(Zi[:nx, :], Zi[-1, :]))
            zc = Zi[:, -1]
        out[key] = ca.Function(f"cg_{key}", [Zt, S0, Ee, P, C], [ca.horzcat(*cols), zc[nx + nc:nx + nc + nx]],
                               ["z0", "s0", "E", "p", "c"], ["X", "v"])
    return out


def build_param_tangent(system: System, steps_per_period: int = 256, *, grid: str = "uniform",
                        events: bool = False) -> dict[str, ca.Function]:
    """The parameter-tangent function ``cg_tangent_xp`` of a period map
    (keys :data:`PARAM_TANGENT_NAMES`), built like :func:`build_functions`
    builds the others: the same step, stage phases and table (and with
    ``events`` the same event-located step, its event times differentiated
    in ``p`` too)."""
    S = int(steps_per_period)
    nx, npar, ns = system.nx, system.n_params, system.n_exc
    aligned = grid == "aligned"
    ev = _event_step(system, S, aligned, events)
    if ev is not None:
        nd = nx + npar
        stepf = ev.functions("cg_tstep_xp", nd, p_dirs=True)
        ps, cs = ca.SX.sym("p", npar), ca.SX.sym("c")
        W = ca.Function("cg_tstep_xp_w", [ps, cs], [ca.vertcat(ps, cs)], ["p", "c"], ["w"])
        X0, S0, P, C = ca.MX.sym("x0", nx), ca.MX.sym("s0", ns), ca.MX.sym("p", npar), ca.MX.sym("c")
        Ec = ca.MX.sym("E", 2 + 3 * ns if aligned else 1 + 2 * ns, S)
        Zt = ca.MX.sym("z0", nx * (1 + nd))  # [x; vec(A); vec(B)]
        s_start = Ec[2:2 + ns, 0] if aligned else S0
        z0 = ca.vertcat(Zt[:nx], ev.init_carry(Zt[:nx], s_start, P, C), Zt[nx:])
        zf = stepf.fold(S)(z0, Ec, W(P, C))
        fn = ca.Function("cg_tangent_xp", [Zt, S0, Ec, P, C], [ca.vertcat(zf[:nx], _rows(zf, nx + ev.carry, zf.numel()))],
                         ["z0", "s0", "E", "p", "c"], ["zf"])
        return {"tangent_xp": fn}
    ne = 2 + 3 * ns if aligned else 1 + 2 * ns
    nc = 0 if aligned else ns
    f, T, Sym = _symbolic_rhs(system)
    opts_sx = {"cse": True} if Sym is ca.SX else {}
    e, p, c = Sym.sym("e", ne), Sym.sym("p", npar), Sym.sym("c")
    X0, S0, P, C = ca.MX.sym("x0", nx), ca.MX.sym("s0", ns), ca.MX.sym("p", npar), ca.MX.sym("c")
    Ec = ca.MX.sym("E", ne, S)
    return {"tangent_xp": _tangent_xp(system, S, f, T, Sym, opts_sx, e, p, c, aligned, nc, ns, (X0, S0, Ec, P, C))}


def _tangent_xp(system, S, f, T, Sym, opts_sx, e, p, c, aligned, nc, ns, mx_inputs):
    """``cg_tangent_xp``: one base period of ``x``, ``A = dx/dx0 A0`` and
    ``B = dx/dx0 B0 + dx/dp`` (forward AD of every step, ``nx + n_params``
    directions), for pseudo-arclength continuation.

    The step is differentiated with respect to ``x`` and ``p`` at once, so
    ``B`` includes ``p``'s way into the step size ``h = T(p)/S`` and the
    stage times ``tau = (c + k/S) T(p)``: it is the exact derivative of the
    discrete map that ``base`` evaluates, not of the ODE's flow.  Its own
    step function and its own library, so the other functions' generated
    code (and results) do not change.
    """
    nx, npar = system.nx, system.n_params
    X0, S0, Ec, P, C = mx_inputs
    nd = nx + npar
    z = Sym.sym("z", nx + nc + nx * nd)
    xz = z[:nx]
    if aligned:
        xn = _rk4_stages_aligned(f, T, xz, e, p, c, ns)
        out = [xn]
    else:
        sz = _rows(z, nx, nx + ns)
        xn = _rk4_stages(f, T, xz, sz, e, p, c, S, ns)
        out = [xn, _rows(e, 1 + ns, 1 + 2 * ns)]
    AB = ca.reshape(z[nx + nc:], nx, nd)
    # seed [A B; 0 I]: d xn = dxn/dx (A, B) + dxn/dp (0, I)
    seed_p = ca.horzcat(Sym(npar, nx), Sym.eye(npar)) if npar else Sym(0, nd)
    out.append(ca.vec(ca.jtimes(xn, ca.vertcat(xz, p), ca.vertcat(AB, seed_p))))
    w = ca.vertcat(p, c)
    W = ca.Function("cg_tstep_xp_w", [p, c], [w], ["p", "c"], ["w"], opts_sx)
    stepf = ca.Function("cg_tstep_xp", [z, e, w], [ca.vertcat(*out)], ["z", "e", "w"], ["zf"], opts_sx)
    tf = stepf.fold(S)
    Zt = ca.MX.sym("z0", nx * (1 + nd))  # [x; vec(A); vec(B)]
    if aligned:
        zf = tf(Zt, Ec, W(P, C))
    else:
        zf = tf(ca.vertcat(Zt[:nx], S0, Zt[nx:]), Ec, W(P, C))
    return ca.Function("cg_tangent_xp", [Zt, S0, Ec, P, C], [ca.vertcat(zf[:nx], _rows(zf, nx + nc, zf.numel()))],
                       ["z0", "s0", "E", "p", "c"], ["zf"])


def _int_arg(name: str, value: Any, lo: int) -> int:
    return check_int(name, value, lo)


def _dense_calls_function(d: ca.Function, m: int, chained: bool) -> ca.Function:
    """``m`` calls of the per-period dense function ``d(x0, s0, E, p, c) -> (X, code...)`` in one
    MX function of ``(x0, s0[:, m], E[:, m W], p[:, m], c[1, m]) -> (X[:, m W], code[:, m W]...)``:
    ``chained``, each call from the last state of the one before (``x0`` one start); else call
    ``i`` from its own start ``x0[:, i]`` (:meth:`PeriodMap.dense_from`).  The very calls of a loop
    over the periods (the same bits), written out call by call (10 ms to build for 18 periods;
    ``Function.mapaccum`` of the same took 104 ms, and runs no faster, measured)."""
    W = d.size_in(2)[1]
    nx = d.size_in(0)[0]
    x = ca.MX.sym("x0", nx, 1 if chained else m)
    S0 = ca.MX.sym("s0", d.size_in(1)[0], m)
    E = ca.MX.sym("E", d.size_in(2)[0], W * m)
    P = ca.MX.sym("p", d.size_in(3)[0], m)
    C = ca.MX.sym("c", 1, m)
    outs = [[] for _ in range(d.n_out())]
    xx = x
    for i in range(m):
        o = d.call([xx if chained else x[:, i], S0[:, i], E[:, i * W:(i + 1) * W], P[:, i], C[0, i]])
        for k, v in enumerate(o):
            outs[k].append(v)
        xx = o[0][:, -1]
    return ca.Function(f"dense_{'chain' if chained else 'starts'}_{m}", [x, S0, E, P, C],
                       [ca.horzcat(*v) for v in outs], ["x0", "s0", "E", "p", "c"],
                       [d.name_out(k) for k in range(d.n_out())])


class PeriodMap:
    """The RK4 base-period map ``P(x0, p)`` of a system, interpreted or compiled.

    Build it with :func:`period_map`.  States, parameters and times follow
    ``docs/solve-api.md``: trajectories start at the beginning of base cycle
    ``cycle0`` (``tau0 = cycle0 * T(p)``); row ``j`` of :meth:`advance` is the
    state at ``tau = (cycle0 + j + 1) T(p)``.

    Attributes
    ----------
    system : System
    steps_per_period : int
    method : {"rk4", "compiled"}
        What actually runs ("rk4" after a compiler fallback).
    grid : {"uniform", "aligned"}
        The step grid (:func:`period_map`).
    events : bool
        Whether the event-located step runs (``RK4(events=True)`` and a
        system with state-dependent switching surfaces;
        :mod:`casgear.solve.events`); False: the plain fixed grid.
    last_status : str or None
        Set when the event-located map stopped a run (the states NaN from
        there): sliding motion or too many events in one step.
    period_cycles : int
    block_periods : int
        Base periods advanced per compiled call.
    library_path : pathlib.Path or None
        The shared library (method "compiled"); workers load it by path
        (pickling a PeriodMap ships the path, not the code).
    """

    def __init__(self, system: System, steps_per_period: int, method: str, fns: dict[str, ca.Function],
                 library_path: Path | None, E: np.ndarray, block_periods: int, tangent_dirs: int,
                 grid: str = "uniform", cache_dir: str | None = None, block_periods_asked: int | None = None,
                 events: bool = False, events_asked: bool | None = None):
        self.system = system
        self.events = bool(events)
        self.events_asked = self.events if events_asked is None else bool(events_asked)
        #: Why the last call stopped early (sliding, too many events), or None.
        self.last_status: str | None = None
        self.cache_dir = cache_dir
        self.block_periods_asked = int(block_periods_asked or block_periods)
        self.steps_per_period = int(steps_per_period)
        self.method = method
        self.grid = grid
        self.period_cycles = system.period_cycles
        self.library_path = library_path
        self.block_periods = block_periods
        self.tangent_dirs = tangent_dirs
        self._f = fns
        ns = system.n_exc
        if grid == "aligned":  # E is the aligned table itself; nothing is carried (s0 unused)
            self._E = np.ascontiguousarray(E)
            self._s_start = [ca.DM.zeros(ns)] * self.period_cycles
        else:
            self._E = compact_samples(E, ns)
            # excitation at the start of every base cycle: the s_end of the step before (cyclically),
            # the very value the loop carries, so results do not depend on where calls start
            # (at the wrap s(period_cycles) and s(0) may differ in the last bit, e.g. sin(2 pi 18))
            m = self.steps_per_period * self.period_cycles
            self._s_start = [ca.DM(E[1 + 2 * ns:1 + 3 * ns, (r * self.steps_per_period - 1) % m])
                             for r in range(self.period_cycles)]
        # the same start values as columns (the chained dense record's input, _dense_chain)
        self._s_start_cols = np.hstack([np.asarray(v, dtype=float).reshape(-1, 1) for v in self._s_start])
        self._E_phase: dict[int, np.ndarray] = {}
        self._E_cycle_flat: dict[int, np.ndarray] = {}
        self._buf: dict = {}

    # --- pickling: ship the library path, rebuild nothing -----------------
    def __reduce__(self):
        return (_restore, (self.system, self.steps_per_period, self.method, self.library_path,
                           self.block_periods, self.tangent_dirs, self.grid, self.cache_dir, self.block_periods_asked,
                           self.events, self.events_asked))

    def __repr__(self) -> str:
        lib = f", library={self.library_path.name}" if self.library_path else ""
        grid = f", grid={self.grid!r}" if self.grid != "uniform" else ""
        ev = ", events=True" if self.events else ""
        return (f"PeriodMap({self.system.name!r}, steps_per_period={self.steps_per_period}, "
                f"method={self.method!r}{grid}{ev}, period_cycles={self.period_cycles}{lib})")

    # --- excitation tables, cached (no copy per call) -----------------------
    def _table_phase(self, r: int) -> np.ndarray:
        """The whole table rolled to phase ``r``, flat in CasADi's column-major order: what the
        buffered calls bind as is (a DM would be built once and then converted to that array by
        every function it is passed to: ~6 ms per phase and function for the fault model's
        56 x 4608 table, measured)."""
        if r not in self._E_phase:
            S = self.steps_per_period
            t = np.ascontiguousarray(np.roll(self._E, -r * S, axis=1).ravel(order="F"))
            t.flags.writeable = False
            self._E_phase[r] = t
        return self._E_phase[r]

    def _cycle_table(self, r: int) -> np.ndarray:
        """Base cycle ``r``'s columns of the table, flat column-major (as :meth:`_table_phase`):
        what this map's own calls pass."""
        if r not in self._E_cycle_flat:
            S = self.steps_per_period
            t = np.ascontiguousarray(self._E[:, r * S:(r + 1) * S].ravel(order="F"))
            t.flags.writeable = False
            self._E_cycle_flat[r] = t
        return self._E_cycle_flat[r]

    def _check(self, x0, p, cycle0):
        sysm = self.system
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.size != sysm.nx:
            raise InputError(f"x0: {x0.size} values given, system {sysm.name!r} has {sysm.nx} states "
                             f"({', '.join(sysm.states)})")
        p = sysm.p_vector(p)
        cycle0 = _int_arg("cycle0", cycle0, 0)
        return x0, p, cycle0

    @property
    def settings(self) -> RK4:
        """The :class:`~casgear.solve.RK4` settings of what actually runs
        (``compiled=False`` after a compiler fallback)."""
        return RK4(steps_per_period=self.steps_per_period, grid=self.grid, compiled=self.method == "compiled",
                   cache_dir=self.cache_dir, block_periods=self.block_periods_asked, events=self.events_asked)

    def _call(self, fn, *args) -> list[np.ndarray]:
        """``fn(*args)`` through its per-thread buffer (:mod:`casgear.solve.buffered`:
        no work vector allocated and zeroed per call); dense outputs."""
        b = self._buf.get(id(fn))
        if b is None or b.fn is not fn:
            b = self._buf[id(fn)] = Buffered(fn)
        return b(*args)

    def _run(self, fn, *args) -> np.ndarray:
        """``fn(*args)`` as an array; with the event map, its status codes
        read into :attr:`last_status` (the states are NaN from a stop on)."""
        out = self._call(fn, *args)
        if len(out) > 1:
            self._read_status(out[1])
        return out[0]

    def _read_status(self, code: np.ndarray) -> None:
        """The first failure among the event map's status codes ``code`` (0 ok) into
        :attr:`last_status`."""
        code = np.asarray(code).ravel()
        bad = code > 0
        if bad.any():
            from casgear.solve.events import CODE_MESSAGES

            self.last_status = CODE_MESSAGES.get(int(code[bad][0]), f"event map status {int(code[bad][0])}")

    def period(self, p=None) -> float:
        """Base period ``T(p)`` (dimensionless time)."""
        return self.system.base_period(p)

    # --- the verbs ----------------------------------------------------------
    def advance(self, x0, p=None, n_periods: int = 1, *, cycle0: int = 0) -> np.ndarray:
        """States at the end of each of ``n_periods`` base periods.

        Parameters
        ----------
        x0 : array (nx,)
            State at ``tau = cycle0 * T(p)``.
        p : array (n_params,), optional
            Parameters (default ``system.defaults``).
        n_periods : int
        cycle0 : int
            Base cycle the run starts at (sets the excitation phase and ``tau``).

        Returns
        -------
        ndarray (n_periods, nx)
            Row ``j`` at ``tau = (cycle0 + j + 1) T(p)``.  Rows from the first
            non-finite state on are NaN (divergence never raises).
        """
        x0, p, cycle0 = self._check(x0, p, cycle0)
        n = _int_arg("n_periods", n_periods, 0)
        nx, pc = self.system.nx, self.period_cycles
        out = np.full((n, nx), np.nan)
        if not np.isfinite(x0).all():
            return out
        pd = p  # numpy: the buffered call reads it as is
        B = self.block_periods
        small = self._f.get("small")
        q = pc * max(1, math.ceil(8 / pc))
        x, c, j = x0, cycle0, 0
        while j < n:
            left = n - j
            if left >= B:
                X = self._run(self._f["block"], x, self._s_start[c % pc], self._table_phase(c % pc), pd, c)
            elif small is not None and left >= q:
                X = self._run(small, x, self._s_start[c % pc], self._table_phase(c % pc), pd, c)
            elif left >= pc and pc > 1:
                X = self._run(self._f["exc"], x, self._s_start[c % pc], self._table_phase(c % pc), pd, c)
            else:
                X = self._run(self._f["base"], x, self._s_start[c % pc], self._cycle_table(c % pc), pd, c)
            k = X.shape[1]
            if not np.isfinite(X).all():
                bad = ~np.isfinite(X).all(axis=0)
                first = int(np.argmax(bad))
                out[j:j + first] = X[:, :first].T
                return out
            out[j:j + k] = X.T
            x = X[:, -1]
            j += k
            c += k
        return out

    def dense(self, x0, p=None, n_periods: int = 1, *, cycle0: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Every RK4 step over ``n_periods`` base periods.

        Returns
        -------
        tau : ndarray (n_periods * S + 1,)
            From ``cycle0 * T`` to ``(cycle0 + n_periods) * T``, start included
            (on the aligned grid the steps' end times, not equally spaced).
        X : ndarray (n_periods * S + 1, nx)
            NaN from the first non-finite state on.
        """
        x0, p, cycle0 = self._check(x0, p, cycle0)
        n = _int_arg("n_periods", n_periods, 0)
        S, nx, pc = self.steps_per_period, self.system.nx, self.period_cycles
        tau = self._dense_times(n, p, cycle0)
        X = np.full((n * S + 1, nx), np.nan)
        X[0] = x0
        pd, x = p, x0
        i = 0
        while i < n and pc > 1 and n - i >= 2:
            # up to one excitation period in one call: the per-period dense function chained
            # (_dense_calls_function), the very calls of the loop below (the same bits) without
            # a Python round trip per period (18 periods: 2.6 -> 1.9 ms, measured)
            if not np.all(np.isfinite(x)):
                break
            m = min(n - i, pc)
            c = cycle0 + i
            Xi = self._dense_chain(m, x, pd, c)
            X[1 + i * S:1 + (i + m) * S] = Xi
            x = Xi[-1]
            i += m
        for i in range(i, n):
            if not np.all(np.isfinite(x)):
                break
            c = cycle0 + i
            Xi = self._run(self._f["dense"], x, self._s_start[c % pc], self._cycle_table(c % pc), pd, c).T
            X[1 + i * S:1 + (i + 1) * S] = Xi
            x = Xi[-1]
        if not np.isfinite(X).all():                   # (the row test alone costs 0.16 ms on 4609 rows)
            bad = ~np.all(np.isfinite(X), axis=1)
            X[int(np.argmax(bad)):] = np.nan
        return tau, X

    def _dense_times(self, n: int, p, cycle0: int) -> np.ndarray:
        """The times of :meth:`dense`'s rows over ``n`` base periods from cycle ``cycle0``: the
        start, then every step's end (on the aligned grid not equally spaced)."""
        S, pc = self.steps_per_period, self.period_cycles
        T = self.period(p)
        if self.grid == "aligned":
            ends = self._buf.get("step_ends")
            if ends is None:  # the end phase of every step within its base cycle (the next one's start)
                frac = self._E[0].reshape(pc, S)  # start phase of every step within its base cycle
                ends = self._buf["step_ends"] = np.hstack([frac[:, 1:], np.ones((pc, 1))])
            cyc = cycle0 + np.arange(n)
            return np.concatenate([[float(cycle0)], (cyc[:, None] + ends[cyc % pc]).ravel()]) * T
        g = np.arange(n * S + 1)
        return (cycle0 + g // S + (g % S) / S) * T

    def _cycles(self, whole: str, chained: bool, x, m: int, p, c: int) -> list[np.ndarray]:
        """``m <= period_cycles`` base periods from cycle ``c`` by the per-period ``dense``
        function: the library's function ``whole`` when ``m`` is the excitation period (the
        calls in C, no copies of the tables between them), else an MX function of the ``m``
        calls, ``chained`` or each from its own start (:func:`_dense_calls_function`, built once
        per ``m`` for this map).  The inputs of period
        ``i`` are the per-period loop's (``s_start``, the cycle's table columns, ``c + i``), so
        the outputs ``[X, code...]`` are its bits."""
        pc = self.period_cycles
        cols = (c + np.arange(m)) % pc
        E = self._table_phase(c % pc)[:m * self._cycle_table(0).size]      # columns of cycles c .. c + m - 1
        fn = self._f.get(whole)
        if m == pc and fn is not None:
            return list(self._call(fn, x, self._s_start_cols[:, cols], E, np.asarray(p, dtype=float), float(c)))
        key = (whole, m)
        b = self._buf.get(key)
        if b is None:
            b = self._buf[key] = Buffered(_dense_calls_function(self._f["dense"], m, chained))
        P = np.repeat(np.asarray(p, dtype=float).reshape(-1, 1), m, axis=1)
        C = (c + np.arange(m, dtype=float)).reshape(1, -1)
        return list(b(x, self._s_start_cols[:, cols], E, P, C))

    def _dense_chain(self, m: int, x, p, c: int) -> np.ndarray:
        """The steps of ``m <= period_cycles`` base periods from cycle ``c``, ``(m S, nx)``: the
        per-period ``dense`` function chained (the library's ``dense_exc`` over a whole
        excitation period, planetary 18 periods 1.45 -> 1.19 ms measured; else
        :func:`_dense_calls_function`; :meth:`_cycles`)."""
        out = self._cycles("dense_exc", True, x, m, p, c)
        if len(out) > 1:                                   # the event map's status codes
            # those of the periods the loop would have run: up to the first non-finite one
            fin = np.isfinite(out[0]).all(axis=0).reshape(m, -1).all(axis=1)
            k = m if fin.all() else int(np.argmin(fin)) + 1
            self._read_status(out[1][:, :k * (out[1].shape[1] // m)])
        return out[0].T

    def dense_from(self, starts, p=None, *, cycle0: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Every RK4 step over ``len(starts)`` consecutive base periods from cycle ``cycle0``,
        period ``i`` integrated from its own start ``starts[i]`` (the Poincare points of an
        orbit: an unstable orbit is not integrated across the whole period).

        The same numbers as ``dense(starts[i], p, 1, cycle0=cycle0 + i)`` for every ``i``, each
        without its first row except the first (the same calls, bit for bit), in one call per
        ``period_cycles`` periods.

        Returns
        -------
        tau : ndarray (n S + 1,)
            As :meth:`dense` of ``n`` periods.
        X : ndarray (n S + 1, nx)
            ``X[0] = starts[0]``; within each period NaN from its first non-finite state on.
        """
        starts = np.asarray(starts, dtype=float)
        nx = self.system.nx
        if starts.ndim != 2 or starts.shape[1] != nx or starts.shape[0] < 1:
            raise InputError(f"starts: shape {starts.shape}, must be (n, {nx}) with n >= 1")
        x0, p, cycle0 = self._check(starts[0], p, cycle0)
        n, S, pc = starts.shape[0], self.steps_per_period, self.period_cycles
        tau = self._dense_times(n, p, cycle0)
        X = np.full((n * S + 1, nx), np.nan)
        X[0] = x0
        good = np.isfinite(starts).all(axis=1)
        i = 0
        while i < n:
            m = min(n - i, pc)
            c = cycle0 + i
            if m == 1 or not good[i:i + m].all():
                for j in range(i, i + m):                 # the loop itself (a non-finite start: no call)
                    if good[j]:
                        cj = cycle0 + j
                        X[1 + j * S:1 + (j + 1) * S] = self._run(self._f["dense"], starts[j], self._s_start[cj % pc],
                                                                 self._cycle_table(cj % pc), p, cj).T
            else:
                out = self._cycles("dense_starts", False, np.ascontiguousarray(starts[i:i + m].T),
                                   m, p, c)
                X[1 + i * S:1 + (i + m) * S] = out[0].T
                if len(out) > 1:                           # the event map's status codes
                    self._read_status(out[1])
            i += m
        for j in range(n):                                 # NaN within a period from its first bad row
            blk = X[1 + j * S:1 + (j + 1) * S]
            if not np.isfinite(blk).all():
                bad = ~np.all(np.isfinite(blk), axis=1)
                blk[int(np.argmax(bad)):] = np.nan
        return tau, X

    def advance_tangent(self, x0, Q0, p=None, *, cycle0: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """One base period of the state and its tangent map.

        Returns ``x1 = P(x0)`` and ``Q1 = dP/dx0 @ Q0`` (``Q0``: nx x k, or a
        vector of nx), the exact derivative of the discrete RK4 map: forward
        AD pushed through every step in the same (compiled) loop.
        """
        x0, p, cycle0 = self._check(x0, p, cycle0)
        nx = self.system.nx
        Q0 = np.asarray(Q0, dtype=float)
        vec = Q0.ndim == 1
        Q0 = Q0.reshape(nx, -1) if vec or Q0.shape[0] == nx else Q0
        if Q0.ndim != 2 or Q0.shape[0] != nx:
            raise InputError(f"Q0: shape {np.shape(Q0)}, must be ({nx}, k) or ({nx},)")
        k = Q0.shape[1]
        r = cycle0 % self.period_cycles
        E, s0 = self._cycle_table(r), self._s_start[r]
        pd = p
        if k == 1:
            z = self._call(self._f["tangent_1"], np.concatenate([x0, Q0[:, 0]]), s0, E, pd, cycle0)[0].ravel()
            x1, Q1 = z[:nx], z[nx:].reshape(nx, 1)
        else:
            kn = self.tangent_dirs
            cols, x1 = [], None
            for a in range(0, k, kn):  # chunks of kn directions, zero-padded
                Qc = np.zeros((nx, kn))
                Qc[:, :min(kn, k - a)] = Q0[:, a:a + kn]
                z = self._call(self._f["tangent_n"], np.concatenate([x0, Qc.ravel(order="F")]), s0, E, pd,
                               cycle0)[0].ravel()
                x1 = z[:nx]
                cols.append(z[nx:].reshape(nx, kn, order="F")[:, :min(kn, k - a)])
            Q1 = np.hstack(cols)
        return x1, (Q1[:, 0] if vec else Q1)

    def tangent_run(self, x0, Q0, p=None, n_periods: int = 1, *, cycle0: int = 0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """``n_periods`` base periods of the state and an orthonormal tangent
        frame, re-orthonormalised (QR) after every period: the loop of
        Benettin's algorithm.

        Parameters
        ----------
        x0 : array (nx,)
        Q0 : array (nx, k)
            Orthonormal frame at ``x0``.
        p, cycle0 :
            As for :meth:`advance` (validated once for the whole run).

        Returns
        -------
        X : ndarray (n, nx)
            State at the end of each period (``n <= n_periods``: the run
            stops at the first non-finite state or tangent).
        logR : ndarray (n, k)
            ``log |R_jj|`` of each period's QR (the growth of each direction).
        Q : ndarray (nx, k)
            The frame after the last good period.
        n : int
            Periods done.

        Notes
        -----
        One compiled call per period, as :meth:`advance_tangent`, with the
        arguments prepared once; for one direction the QR is a
        normalisation.  The states are those of :meth:`advance_tangent`
        called period by period with ``cycle0`` reduced modulo
        ``period_cycles`` (the right-hand side is periodic in it), as
        Benettin's loop always did.
        """
        x0, p, cycle0 = self._check(x0, p, cycle0)
        n = _int_arg("n_periods", n_periods, 0)
        nx, pc = self.system.nx, self.period_cycles
        Q = np.asarray(Q0, dtype=float).reshape(nx, -1).copy()
        k = Q.shape[1]
        X = np.empty((n, nx))
        logR = np.empty((n, k))
        pd_ = p
        x = np.asarray(x0, dtype=float)
        j = 0
        if k == 1:
            f1 = self._f["tangent_1"]
            blk, small = self._f.get("lle_block"), self._f.get("lle_small")
            B = self.block_periods
            q = pc * max(1, math.ceil(8 / pc))
            v = Q[:, 0].copy()
            while j < n:
                left, r = n - j, (cycle0 + j) % pc
                if blk is not None and left >= q:
                    fn, cnt = (blk, B) if left >= B else (small, q)
                    Xo, vo = self._call(fn, np.concatenate([x, v]), self._s_start[r], self._table_phase(r), pd_, r)
                    vo = vo.ravel()
                    good = np.all(np.isfinite(Xo), axis=0)
                    if not good.all() or not np.all(np.isfinite(vo)):
                        i = int(np.argmin(good)) if not good.all() else cnt - 1
                        X[j:j + i], logR[j:j + i, 0] = Xo[:nx, :i].T, Xo[nx, :i]
                        return X[:j + i], logR[:j + i], np.full((nx, 1), np.nan), j + i
                    X[j:j + cnt], logR[j:j + cnt, 0] = Xo[:nx].T, Xo[nx]
                    x, v = Xo[:nx, -1], vo
                    j += cnt
                    continue
                z1 = self._call(f1, np.concatenate([x, v]), self._s_start[r], self._cycle_table(r), pd_, r)[0].ravel()
                v1 = z1[nx:]
                nv = math.sqrt(float(v1 @ v1))
                if not (np.all(np.isfinite(z1)) and math.isfinite(nv) and nv > 0):
                    return X[:j], logR[:j], v.reshape(nx, 1).copy(), j
                X[j], logR[j, 0] = z1[:nx], math.log(nv)
                x, v = z1[:nx], v1 / nv
                j += 1
            return X, logR, v.reshape(nx, 1).copy(), n
        for j in range(n):
            x1, Q1 = self.advance_tangent(x, Q, p, cycle0=(cycle0 + j) % pc)
            if not (np.all(np.isfinite(x1)) and np.all(np.isfinite(Q1))):
                return X[:j], logR[:j], Q, j
            Q, R = np.linalg.qr(Q1)
            with np.errstate(divide="ignore"):
                logR[j] = np.log(np.abs(np.diag(R)))
            X[j] = x = x1
        return X, logR, Q, n

    def advance_tangent_p(self, x0, p=None, *, cycle0: int = 0, A0=None, B0=None
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One base period of the state with its state and parameter tangents.

        Parameters
        ----------
        x0 : array (nx,)
            State at ``tau = cycle0 * T(p)``.
        p : array (n_params,), optional
        cycle0 : int
        A0, B0 : arrays (nx, nx) and (nx, n_params), optional
            Seeds (default ``I`` and ``0``): chain periods with
            ``A0, B0 = A, B`` of the period before.

        Returns
        -------
        x1 : ndarray (nx,)
            ``P(x0, p)``, the same map as :meth:`advance` (to rounding).
        A : ndarray (nx, nx)
            ``dP/dx0 @ A0``.
        B : ndarray (nx, n_params)
            ``dP/dx0 @ B0 + dP/dp``: exact for the discrete RK4 map,
            including ``p``'s way into the step ``h = T(p)/S`` and the stage
            times (e.g. the column of ``omega``).

        Notes
        -----
        One compiled call (``cg_tangent_xp``, its own library, compiled on
        the first call and cached): the forward derivative in ``nx +
        n_params`` directions pushed through every step of the same
        loop, for pseudo-arclength continuation (``[A - I, B]`` is the
        Jacobian of the shooting residual in ``(x, p)``).
        """
        x0, p, cycle0 = self._check(x0, p, cycle0)
        nx, npar = self.system.nx, self.system.n_params
        A0 = np.eye(nx) if A0 is None else np.asarray(A0, dtype=float)
        B0 = np.zeros((nx, npar)) if B0 is None else np.asarray(B0, dtype=float)
        if A0.shape != (nx, nx):
            raise InputError(f"A0: shape {A0.shape}, must be ({nx}, {nx})")
        if B0.shape != (nx, npar):
            raise InputError(f"B0: shape {B0.shape}, must be ({nx}, {npar})")
        r = cycle0 % self.period_cycles
        z0 = np.concatenate([x0, A0.ravel(order="F"), B0.ravel(order="F")])
        z = self._call(self._param_tangent(), z0, self._s_start[r], self._cycle_table(r), p, cycle0)[0].ravel()
        AB = z[nx:].reshape(nx, nx + npar, order="F")
        return z[:nx], AB[:, :nx], AB[:, nx:]

    def _param_tangent(self) -> ca.Function:
        """``cg_tangent_xp``, built (and for method "compiled" compiled and
        cached by content hash, like the main library) on first use."""
        fn = self._f.get("tangent_xp")
        if fn is not None:
            return fn
        sysm, S, grid, ev = self.system, self.steps_per_period, self.grid, self.events
        fns = None
        if self.method == "compiled":
            from casgear.solve import compiled
            fp = _fingerprint(sysm, S, 0, grid, ev) + ":tangent_xp"
            # the compiler and flags of the map's own library
            opts = dict(cache_dir=self.cache_dir, flags=compiled.library_flags(self.library_path),
                        compiler=compiled.library_compiler(self.library_path))
            try:
                path = compiled.index_lookup(fp, **opts)
                if path is None:
                    built = build_param_tangent(sysm, S, grid=grid, events=ev)
                    path = compiled.build_library([built[k] for k in PARAM_TANGENT_NAMES],
                                                  label=f"{sysm.name} (parameter tangent)", **opts)
                    compiled.index_store(fp, path, **opts)
                fns = compiled.load_library(path, PARAM_TANGENT_NAMES)
            except compiled.CompileError as exc:
                warnings.warn(f"casgear: cannot compile the parameter tangent of {sysm.name!r} ({exc}); "
                              f"using the interpreted graph (same results, slower)", RuntimeWarning, stacklevel=3)
        if fns is None:
            fns = build_param_tangent(sysm, S, grid=grid, events=ev)
        self._f = {**self._f, "tangent_xp": fns["tangent_xp"]}
        return self._f["tangent_xp"]

    def monodromy(self, x0, p=None, *, n_periods: int | None = None, cycle0: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Jacobian ``M = d x(n_periods) / d x0`` of the map over ``n_periods``
        base periods (default ``period_cycles``: one excitation period).

        Returns ``(x_end, M)``; ``M`` is the product of the per-period
        tangent maps (NaN if the state became non-finite).
        """
        x0, p, cycle0 = self._check(x0, p, cycle0)
        n = self.period_cycles if n_periods is None else _int_arg("n_periods", n_periods, 1)
        nx = self.system.nx
        x, M = x0, np.eye(nx)
        for i in range(n):
            x, M = self.advance_tangent(x, M, p, cycle0=cycle0 + i)
            if not (np.all(np.isfinite(x)) and np.all(np.isfinite(M))):
                return np.full(nx, np.nan), np.full((nx, nx), np.nan)
        return x, M


def _restore(system, S, method, library_path, block_periods, tangent_dirs, grid="uniform", cache_dir=None,
             block_asked=None, events=False, events_asked=None):
    """Unpickle a PeriodMap: load the compiled library by path (no code
    generation) when it is there, else rebuild."""
    from casgear.solve import compiled

    if (method == "compiled" and library_path is not None and Path(library_path).exists()
            and compiled.runs_here(library_path)):   # built for vector instructions this CPU lacks: rebuilt
        fns = compiled.load_library(Path(library_path), FUNCTION_NAMES)
        return PeriodMap(system, S, "compiled", fns, Path(library_path), _samples(system, S, grid),
                         block_periods, tangent_dirs, grid, cache_dir, block_asked, events, events_asked)
    return period_map(system, RK4(steps_per_period=S, grid=grid, compiled=method == "compiled", cache_dir=cache_dir,
                                  block_periods=block_asked or block_periods,
                                  events=bool(events if events_asked is None else events_asked)))


def _samples(system: System, S: int, grid: str) -> np.ndarray:
    return aligned_samples(system, S) if grid == "aligned" else excitation_samples(system, S)


def period_map(system: System, settings: RK4 | None = None, *, steps_per_period: int | None = None,
               method: str | None = None, grid: str | None = None, cache_dir: str | Path | None = None,
               block_periods: int | None = None, compiler: str | None = None,
               flags: tuple[str, ...] | None = None, events: bool | None = None) -> PeriodMap:
    """The RK4 base-period map of ``system``.

    Parameters
    ----------
    system : System
    settings : RK4, optional
        The integrator settings (default ``RK4()``: 256 steps per base
        period, jump-aligned grid, event-located, compiled).  The keywords below, when given,
        replace the corresponding fields (a shorthand for tests and
        scripts: ``period_map(system, steps_per_period=64)``).
    steps_per_period : int
        ``S`` fixed RK4 steps per base period, ``h = T(p) / S``.
    method : {"rk4", "compiled"}
        ``"rk4"``: the CasADi graph, interpreted by CasADi's virtual machine.
        ``"compiled"``: the same graph generated as C, compiled (``gcc -O3``)
        and loaded with ``casadi.external``; cached on disk by the SHA-256 of
        the C source, compiler and flags.  Falls back to ``"rk4"`` with a
        warning if no compiler works.
    grid : {"uniform", "aligned"}
        ``"uniform"``: ``h = T(p)/S``, the paper's scheme.  ``"aligned"``
        (the default of :class:`~casgear.solve.RK4`):
        still ``S`` steps per base period, spread over the pieces between
        the excitation's breakpoints so that every jump of the TVMS is a
        step boundary, sampled from inside each step (:func:`aligned_grid`);
        fourth order again where the excitation jumps.  Needs ``S`` at
        least the pieces per base cycle.  A different graph: its own
        compiled library.
    cache_dir : path, optional
        Library cache (default ``$CASGEAR_CACHE_DIR`` or ``~/.cache/casgear``).
    block_periods : int
        Minimum base periods per compiled call (rounded up to whole
        excitation periods).
    events : bool
        ``True`` (the default of :class:`~casgear.solve.RK4`): the
        event-located step (:mod:`casgear.solve.events`), fourth order
        across the switching surfaces found in the rhs
        (``System.switching``); a smooth system gets the plain map.
        ``False``: the plain fixed grid (the paper's scheme).
    compiler, flags : optional
        C compiler (default ``$CASGEAR_CC``, ``$CC`` or ``gcc``) and flags
        (default ``$CASGEAR_CFLAGS`` or :func:`casgear.solve.compiled.default_flags`: ``-O3``, with
        the x86-64-v3 vector instructions where the CPU has them, the same bits; ``-fPIC -shared``
        are always added).

    Returns
    -------
    PeriodMap
        ``pm.settings`` is the :class:`~casgear.solve.RK4` of what runs.
    """
    import dataclasses

    if not isinstance(system, System):
        raise InputError(f"system: got {type(system).__name__}, must be a casgear System")
    if settings is None:
        settings = RK4()
    elif not isinstance(settings, RK4):
        raise InputError(f"settings: got {type(settings).__name__}, must be an RK4(...) object")
    if method is not None and method not in ("rk4", "compiled"):
        raise InputError(f"method = {method!r}: must be 'rk4' or 'compiled'")
    over = {k: v for k, v in dict(steps_per_period=steps_per_period, grid=grid,
                                  cache_dir=None if cache_dir is None else str(cache_dir),
                                  block_periods=block_periods, events=events).items() if v is not None}
    if method is not None:
        over["compiled"] = method == "compiled"
    st = dataclasses.replace(settings, **over) if over else settings
    S, B, grid = st.steps_per_period, st.block_periods, st.grid
    ev = bool(st.events) and _event_step(system, S, grid == "aligned", True) is not None
    E = _samples(system, S, grid)
    pc = system.period_cycles
    Bp = max(1, math.ceil(B / pc)) * pc
    kn = system.nx
    extra = (st.cache_dir, B, ev, st.events)
    if st.compiled:
        from casgear.solve import compiled
        opts = dict(cache_dir=st.cache_dir, compiler=compiler, flags=flags)
        fp = _fingerprint(system, S, B, grid, ev)
        path = compiled.index_lookup(fp, **opts)
        if path is not None:  # fast cache hit: no graph, no code generation
            try:
                return PeriodMap(system, S, "compiled", compiled.load_library(path, FUNCTION_NAMES), path, E, Bp, kn,
                                 grid, *extra)
            except compiled.CompileError:
                pass
        fns = build_functions(system, S, block_periods=B, grid=grid, events=ev)
        try:
            label = system.name if grid == "uniform" else f"{system.name} ({grid} grid)"
            label += " (event-located)" if ev else ""
            path = compiled.build_library([fns[k] for k in FUNCTION_NAMES], label=label, **opts)
            loaded = compiled.load_library(path, FUNCTION_NAMES)
            compiled.index_store(fp, path, **opts)
            return PeriodMap(system, S, "compiled", loaded, path, E, Bp, kn, grid, *extra)
        except compiled.CompileError as exc:
            warnings.warn(f"casgear: cannot compile the period map of {system.name!r} ({exc}); "
                          f"falling back to the interpreted RK4 (same results, much slower)",
                          RuntimeWarning, stacklevel=2)
        return PeriodMap(system, S, "rk4", fns, None, E, Bp, kn, grid, *extra)
    return PeriodMap(system, S, "rk4", build_functions(system, S, block_periods=B, grid=grid, events=ev), None, E, Bp,
                     kn, grid, *extra)


def _fingerprint(system: System, S: int, B: int, grid: str = "uniform", events: bool = False) -> str:
    """Everything the generated source depends on (keys the cache index only)."""
    from casgear.solve import compiled

    h = hashlib.sha256()
    for fn in (system.rhs, system.period):
        ser = fn.serialize()
        h.update(ser.encode() if isinstance(ser, str) else bytes(ser))
    h.update(repr((system.nx, system.n_params, system.n_exc, system.period_cycles, S, B,
                   ca.__version__, compiled.generator_digest(__file__))).encode())
    if grid != "uniform":  # the uniform key as before
        h.update(grid.encode())
    if events:  # the event-located step depends on the switching functions and events.py too
        from casgear.solve import events as _ev

        from casgear.model import switching as _sw

        sw = system.switching
        for fn in (sw.g, sw.rhs_sigma):
            ser = fn.serialize()
            h.update(ser.encode() if isinstance(ser, str) else bytes(ser))
        # each surface's continuity is a constant of the event step (its sliding test): measured for
        # surfaces not built from fmax/fmin/fabs (at the system's defaults and mean excitation, which
        # differ between Systems of the same code) or given by hand, so not a function of the graphs
        h.update(repr(tuple(bool(x.continuous) for x in sw.surfaces)).encode())
        h.update(("events:" + compiled.generator_digest(_ev.__file__) + compiled.generator_digest(_sw.__file__))
                 .encode())
    return h.hexdigest()
