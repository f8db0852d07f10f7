"""A batch kernel: the RK4 period map advancing many states in lock step.

:class:`BatchMap` integrates ``L`` initial conditions of one System at one
parameter vector (or one per lane) together.  The states are stored as a structure of arrays
(``X[i * L + l]``: state ``i`` of lane ``l``), and the RK4 step is generated
as C straight from the CasADi SX graph of ``system.rhs`` (one C statement
per SX instruction) inside a ``#pragma omp simd`` loop over the lanes, so
that the C compiler vectorises across initial conditions (gcc ``-O3
-march=native -ffast-math -fopenmp-simd``: 4 lanes per AVX2 instruction).  The loop
over the steps of a base period is outside the lane loop: every lane reads
the same excitation column.  The grid is the period map's: ``"aligned"``
(the default, as :class:`casgear.solve.RK4`'s) reads the columns of
:func:`casgear.solve.rk4.aligned_samples` (``[f_k; dphi_k; s1; s2; s3]``:
a fixed, non-uniform step list per excitation period with every TVMS jump
on a step boundary, the same for every lane, so SIMD is unaffected);
``"uniform"`` those of :func:`casgear.solve.rk4.excitation_samples`.

It is the same discrete map as the plain-step :class:`casgear.solve.PeriodMap`
on that grid (the same RK4 formula and excitation samples), to round-off.

**Located events** (``BatchMap(..., events=True)``, the default map
``RK4(events=True)`` on the aligned grid): the kernel is the event-located map
of :mod:`casgear.solve.events`, built from the scalar map's own
:class:`~casgear.solve.events.EventStep`.  Every lane carries the modes
``sigma`` of the switching surfaces (``NG x L``, set from ``sign g`` at the
start of a call, as the scalar map does).  Per chunk of ``C`` steps (the
scalar map's chunks, :meth:`EventStep.chunk_steps`) all lanes take the plain
RK4 step of their branch ``rhs_sigma(., sigma)`` in the SIMD loop and check
``g sigma < 0`` at each step's end (the vectorised common path); a lane whose
check fired keeps its state at the start of that step (select, still
vectorised), and after the chunk it is redone from that step to the chunk's
end, lane by lane, by the event-located step (CasADi's C of
``EventStep.functions``, compiled into the same library with the scalar
map's flags).  The scalar map redoes the whole chunk by the event step; on
the steps before the first sign change that is the same plain step and
check, so the two differ only by rounding.  So each lane follows
the event map; tests/test_basins_batch.py bounds the difference (round-off
of the operation order, times the lanes' monodromy growth).  A stop of the
event step (sliding, too many events) leaves the lane NaN (the caller's
"diverged", as the scalar map's NaN rows).  Events on the uniform grid are
not offered (``InputError``; basins then uses the scalar map).
:meth:`BatchMap.matches` checks the kernel against a given period map (grid,
steps, event location, one period from a start), and
:func:`casgear.dynamics.basins` uses the batch kernel only where it passes.

**Parameters per lane**: ``advance(X0, P)`` with ``P`` of shape ``(L, n_params)``
runs every lane at its own parameters (the library's ``*_pl`` entry points read
them in the lane loop): a sweep's points as lanes (``sweep(kernel="auto")``,
:func:`casgear.dynamics.point.batch_transients`).  :meth:`BatchMap.advance_periods`
returns the state after every base period (not only every excitation period), from
start cycles of one phase of the excitation period: what a sweep's watch of the
transient reads.

Early retirement is the caller's: :meth:`advance` moves whatever lanes it
is given, and the recurrence engine of :mod:`casgear.dynamics.basins`
drops finished starts and refills the lanes between calls.

The library is cached in :func:`casgear.cachedir.cache_dir` under the
SHA-256 of its C source and flags (never a model name); compiled to a
temporary name and moved into place.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import subprocess
import time
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from casgear.errors import CompileError, InputError

__all__ = ["BatchMap", "batch_map", "kernel_for", "KERNELS", "BATCH_FLAGS"]

#: Compiler flags of the batch kernel (``$CASGEAR_BATCH_CFLAGS`` replaces them).
#: ``-ffast-math``: gcc vectorises ``fmax``/``fmin`` (the dead zones) only with finite-math semantics and
#: calls libmvec's vector ``sin``/``cos`` only under ``__FAST_MATH__``; without it no loop is vectorised
#: (measured, gcc 12).  Its reassociation changes results at round-off level (:meth:`BatchMap.matches`).
#: A lane that diverges still ends non-finite or huge; the caller tests that.
#: ``--param=vect-max-peeling-for-alignment=0``: no lanes peeled off the vector loop to align its buffers
#: (peeled lanes run scalar code, scalar libm and other FMA contractions, and which ones are peeled would
#: depend on the buffer's address); with the lanes padded to a multiple of the vector width
#: (:data:`casgear.diagnosis.maps.LANE_MULTIPLE`) every lane then runs the same instructions
#: (tests/test_diagnosis_maps.py: every lane position the same bits).  On this machine's gcc 12 the kernel
#: was the same without it (a detectability map identical bit for bit, 2026-12-25).
BATCH_FLAGS = ("-O3", "-march=native", "-ffast-math", "-fopenmp-simd", "--param=vect-max-peeling-for-alignment=0")

_UNARY = {"OP_NEG": "(-{0})", "OP_TWICE": "(2.0*{0})", "OP_SQ": "({0}*{0})", "OP_SQRT": "sqrt({0})",
          "OP_FABS": "fabs({0})", "OP_SIN": "sin({0})", "OP_COS": "cos({0})", "OP_TAN": "tan({0})",
          "OP_EXP": "exp({0})", "OP_LOG": "log({0})", "OP_INV": "(1.0/{0})", "OP_TANH": "tanh({0})",
          "OP_FLOOR": "floor({0})", "OP_CEIL": "ceil({0})", "OP_NOT": "(!{0})", "OP_ASSIGN": "{0}",
          "OP_SIGN": "(({0})>0 ? 1.0 : (({0})<0 ? -1.0 : 0.0))", "OP_ERF": "erf({0})",
          "OP_ATAN": "atan({0})", "OP_SINH": "sinh({0})", "OP_COSH": "cosh({0})"}
_BINARY = {"OP_ADD": "({0}+{1})", "OP_SUB": "({0}-{1})", "OP_MUL": "({0}*{1})", "OP_DIV": "({0}/{1})",
           "OP_FMAX": "fmax({0},{1})", "OP_FMIN": "fmin({0},{1})", "OP_POW": "pow({0},{1})",
           "OP_CONSTPOW": "pow({0},{1})", "OP_LT": "({0}<{1})", "OP_LE": "({0}<={1})", "OP_EQ": "({0}=={1})",
           "OP_NE": "({0}!={1})", "OP_AND": "({0}&&{1})", "OP_OR": "({0}||{1})",
           "OP_IF_ELSE_ZERO": "({0} ? {1} : 0.0)", "OP_ATAN2": "atan2({0},{1})", "OP_FMOD": "fmod({0},{1})",
           "OP_COPYSIGN": "copysign({0},{1})", "OP_HYPOT": "hypot({0},{1})"}
_OPS = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}


def _rows(ns: int, grid: str) -> int:
    """Rows of one excitation column: ``[k/S; s1; s2; s3]`` or ``[f_k; dphi_k; s1; s2; s3]``."""
    return (2 if grid == "aligned" else 1) + 3 * ns


def _step_sx(system, S: int, grid: str = "aligned") -> ca.Function:
    """One RK4 step ``(x, e, p, c) -> x+`` as an SX function, ``e`` a column of
    :func:`excitation_samples` (``[k/S; s_start; s_mid; s_end]``, ``h = T/S``) or,
    on the aligned grid, of :func:`aligned_samples` (``[f_k; dphi_k; ...]``, ``h = dphi_k T``)."""
    f, T = system.rhs, system.period
    if not f.is_a("SXFunction"):
        f = f.expand()
    if not T.is_a("SXFunction"):
        T = T.expand()
    nx, ns, npar = system.nx, system.n_exc, system.n_params
    x, e, p, c = ca.SX.sym("x", nx), ca.SX.sym("e", _rows(ns, grid)), ca.SX.sym("p", npar), ca.SX.sym("c")
    o = 1 if grid == "aligned" else 0

    def rows(a, b):
        return e[a:b] if b > a else ca.SX(0, 1)

    s1, s2, s3 = rows(1 + o, 1 + o + ns), rows(1 + o + ns, 1 + o + 2 * ns), rows(1 + o + 2 * ns, 1 + o + 3 * ns)
    Tp = T(p)
    h = e[1] * Tp if grid == "aligned" else Tp / S
    t0 = (c + e[0]) * Tp
    k1 = f(t0, x, p, s1)
    k2 = f(t0 + h / 2, x + (h / 2) * k1, p, s2)
    k3 = f(t0 + h / 2, x + (h / 2) * k2, p, s2)
    k4 = f(t0 + h, x + h * k3, p, s3)
    xn = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("batch_step", [x, e, p, c], [xn], {"cse": True})


def _c_body(fn: ca.Function, src: dict[int, str] | None = None) -> tuple[str, int]:
    """C statements of ``fn`` for one lane: inputs ``x`` (lane-strided), ``e``, ``p`` (shared), ``cc``
    (``src``: input index -> C expression with ``{nz}``); the outputs' nonzeros go to ``Y0, Y1, ...``."""
    src = src or {0: "X{nz}[l]", 1: "e[{nz}]", 2: "p[{nz}]", 3: "cc"}
    lines = []
    for k in range(fn.n_instructions()):
        op = _OPS.get(fn.instruction_id(k), "?")
        i, o = fn.instruction_input(k), fn.instruction_output(k)
        if op == "OP_INPUT":
            lines.append(f"w{o[0]} = {src[i[0]].format(nz=i[1])};")
        elif op == "OP_OUTPUT":
            lines.append(f"Y{o[1]} = w{i[0]};")
        elif op == "OP_CONST":
            lines.append(f"w{o[0]} = {float(fn.instruction_constant(k))!r};")
        elif op in _UNARY:
            lines.append(f"w{o[0]} = {_UNARY[op].format(f'w{i[0]}')};")
        elif op in _BINARY:
            lines.append(f"w{o[0]} = {_BINARY[op].format(f'w{i[0]}', f'w{i[1]}')};")
        else:
            raise CompileError(f"batch kernel: CasADi operation {op} is not supported; basins falls back to "
                               f"the scalar period map")
    return "\n            ".join(lines).replace("inf;", "INFINITY;").replace("nan;", "NAN;"), fn.sz_w()


def _source(system, S: int, grid: str = "aligned") -> str:
    """C of the plain-step kernel: ``casgear_batch`` (one parameter vector) and ``casgear_batch_pl`` (one
    per lane, ``NP x nl``)."""
    fn = _step_sx(system, S, grid)
    nx = system.nx
    head = f"""/* casgear batch kernel: {system.name}, {S} RK4 steps per base period ({grid} grid), lanes in lock step */
#include <math.h>
#include <string.h>
#define NX {nx}
#define NE {_rows(system.n_exc, grid)}
"""
    out = [head]
    for per_lane in (False, True):
        body, nw = _c_body(fn, {0: "X{nz}[l]", 1: "e[{nz}]", 2: "P{nz}[l]" if per_lane else "p[{nz}]", 3: "cc"})
        decl = ", ".join(f"w{j}" for j in range(nw))
        ydecl = ", ".join(f"Y{j}" for j in range(nx))
        store = " ".join(f"X{j}[l] = Y{j};" for j in range(nx))
        rows = " ".join(f"double *restrict X{j} = X + {j}L * nl;" for j in range(nx))
        if per_lane:
            rows += " " + " ".join(f"const double *restrict P{j} = p + {j}L * nl;" for j in range(system.n_params))
        out.append(f"""
/* Advance nl lanes (X: NX x nl, structure of arrays, in place) by ncyc base periods starting at cycle
   cyc[l] (all lanes at the same phase r0 = cyc[l] mod pc, so every lane reads excitation column
   ((c + r0) % pc) * S + k); after every every-th period (pc: the sections; 1: every base period) the
   states go to out[(c + 1) / every - 1] (NX x nl each).  p: {"NP x nl (per lane)" if per_lane else "NP"}. */
void casgear_batch{"_pl" if per_lane else ""}(int nl, int ncyc, int pc, int r0, int every, int S, double *restrict X, const double *restrict cyc,
                   const double *restrict p, const double *restrict E, double *restrict out) {{
    for (int c = 0; c < ncyc; ++c) {{
        const int r = (c + r0) % pc;
        for (int k = 0; k < S; ++k) {{
{_lane_loop(rows, decl, ydecl, body, store, "            ")}
        }}
        if ((c + 1) % every == 0)
            memcpy(out + (long)((c + 1) / every - 1) * NX * nl, X, sizeof(double) * NX * nl);
    }}
}}
""")
    return "".join(out)


def _lane_loop(rows: str, decl: str, ydecl: str, body: str, store: str, pad: str) -> str:
    """C text of one step k for every lane: the excitation column, the lanes' state rows and the SIMD
    loop over lanes (structure of arrays), shared by the plain and the event-located kernels."""
    return (f"{pad}const double *restrict e = E + (long)(r * S + k) * NE;\n"
            f"{pad}{rows}\n"
            "#pragma omp simd\n"
            f"{pad}for (int l = 0; l < nl; ++l) {{\n"
            f"{pad}const double cc = cyc[l] + (double)c;\n"
            f"{pad}double {decl};\n"
            f"{pad}double {ydecl};\n"
            f"{pad}{body}\n"
            f"{pad}{store}\n"
            f"{pad}}}")


#: Name of the event-located step in the generated C (CasADi's code generator; the scalar map's own).
_EV_NAME = "cg_batch_event_step"


def _event_parts(system, S: int, ev=None):
    """The event-located pieces of the batch kernel, or None (no state-dependent switching surface: the
    event map is the plain map there).  Built from :class:`casgear.solve.events.EventStep`, the builder
    of the scalar default map itself: ``fast`` ``(x, sigma, e, p, c) -> [x1; flag]`` (its common path:
    the RK4 step of branch ``sigma`` and the check ``g sigma < 0`` at the step's end), ``init``
    ``(x, e, p, c) -> sigma`` (the modes at the start of a call, as the scalar map's), ``step``
    ``(z, e, w) -> zf`` the event-located step (``z = [x; sigma; code]``, ``w = [p; c]``) and ``C`` the
    steps per chunk (:meth:`EventStep.chunk_steps`)."""
    from casgear.solve.events import EventStep, event_switching

    if ev is None:
        sw = event_switching(system)
        if sw is None:
            return None
        ev = EventStep(system, sw, S, aligned=True)
    nx, ng, ns, npar = system.nx, ev.ng, system.n_exc, system.n_params
    x, sg, e, p, c = (ca.SX.sym("x", nx), ca.SX.sym("sg", ng), ca.SX.sym("e", ev.ne), ca.SX.sym("p", npar),
                      ca.SX.sym("c"))
    x1, flag, _ = ev.fast_step(x, sg, e, p, c)
    fast = ca.Function("batch_fast", [x, sg, e, p, c], [ca.vertcat(x1, flag)], {"cse": True})
    s_start = e[2:2 + ns] if ns else ca.SX(0, 1)
    init = ca.Function("batch_sigma0", [x, e, p, c], [ev.init_carry(x, s_start, p, c)[:ng]], {"cse": True})
    return {"ev": ev, "fast": fast, "init": init, "step": ev.functions(_EV_NAME, 0), "C": ev.chunk_steps(S),
            "ng": ng}


class _EventParts:
    """The event-located kernel's sizes (``C``, ``ng``: cheap, from :class:`casgear.solve.events.EventStep`)
    and, built on demand (:meth:`full`: tens of ms of CasADi graphs, only to generate a library not
    yet in the cache), :func:`_event_parts`."""

    def __init__(self, system, S: int, ev):
        self.system, self.S, self.ev = system, int(S), ev
        self.C, self.ng = ev.chunk_steps(self.S), ev.ng
        self._full = None

    @classmethod
    def of(cls, system, S: int):
        """The parts of ``system`` on ``S`` steps, or None (no state-dependent switching surface)."""
        from casgear.solve.events import EventStep, event_switching

        sw = event_switching(system)
        return None if sw is None else cls(system, S, EventStep(system, sw, S, aligned=True))

    def full(self) -> dict:
        if self._full is None:
            self._full = _event_parts(self.system, self.S, self.ev)
        return self._full


def _fingerprint(system, S: int, grid: str, events: bool) -> str:
    """Everything the kernel's C depends on (keys the index, :func:`_index_lookup`): the period map's own
    fingerprint (the rhs, period, sizes, switching functions, CasADi and the generators rk4.py, events.py,
    compiled.py), this module, the compiler, both flag sets and the CPU (``-march=native``)."""
    from casgear.solve import compiled
    from casgear.solve.rk4 import _fingerprint as map_fingerprint

    parts = [map_fingerprint(system, S, 0, grid, events), compiled.generator_digest(__file__),
             _compiler(), " ".join(_flags()), " ".join(compiled.default_flags()), _cpu()]
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()


def _index_lookup(fp: str, cache_dir) -> Path | None:
    """The library a kernel of fingerprint ``fp`` was built as (no graph, no C generated: a System
    rebuilt in a worker, or one chip depth after another, the same code with other tables), if recorded
    and sound: the library cache's own index (:func:`casgear.solve.compiled.index_lookup`, a read-only
    cache's too), under the kernel's flags and compiler (:func:`_compiler`: a compiler that does not run
    is not asked again)."""
    from casgear.solve import compiled

    return compiled.index_lookup(fp, cache_dir=cache_dir, flags=_flags(), compiler_id=_compiler())


def _index_store(fp: str, library: Path, cache_dir) -> None:
    """Record ``library`` as the kernel of ``fp`` (:func:`casgear.solve.compiled.index_store`; a cache
    that cannot be written keeps no index: the next build generates the C again)."""
    from casgear.solve import compiled

    try:
        compiled.index_store(fp, library, cache_dir=cache_dir, flags=_flags(), compiler_id=_compiler())
    except (OSError, InputError, CompileError):
        pass


def _event_source(system, S: int, parts) -> str:
    """C of the batch kernel with located events (module docstring): the lanes' plain steps in a SIMD
    loop per step, per chunk of ``C`` steps; a lane whose check saw a sign change has its chunk redone
    from its first flagged step by the event-located step (CasADi's C of it, another translation unit).
    Two entry points: ``casgear_batch_events`` (one parameter vector for all lanes) and
    ``casgear_batch_events_pl`` (a parameter vector per lane, ``NP x nl``: a sweep's points)."""
    nx, ng, C = system.nx, parts["ng"], parts["C"]
    fast = parts["fast"]
    sbody, nw = _c_body(fast, {0: "x[{nz}]", 1: "sg[{nz}]", 2: "e[{nz}]", 3: "p[{nz}]", 4: "cc"})
    sstore = " ".join(f"y[{j}] = Y{j};" for j in range(nx + 1))
    decl = ", ".join(f"w{j}" for j in range(nw))
    ydecl = ", ".join(f"Y{j}" for j in range(nx + 1))
    nz = nx + ng + 1
    head = f"""/* casgear batch kernel with located events: {system.name}, {S} RK4 steps per base period (aligned
   grid), chunks of {C} steps, lanes in lock step; a lane whose switching functions changed sign in a chunk
   has that chunk redone by the event-located step {_EV_NAME}, from the first step whose check fired */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#define NX {nx}
#define NG {ng}
#define NZ {nz}
#define NP {system.n_params}
#define NE {parts['ev'].ne}
#define CH {C}
int {_EV_NAME}(const double **arg, double **res, long long int *iw, double *w, int mem);

/* One lane's fast step (the SIMD loop's body): y = [x1; flag]. */
static void fast1(const double *restrict x, const double *restrict sg, const double *restrict e,
                  const double *restrict p, const double cc, double *restrict y) {{
    double {decl};
    double {ydecl};
    {sbody}
    {sstore}
}}
"""
    return head + _event_variant(system, parts, False) + _event_variant(system, parts, True)


def _event_variant(system, parts, per_lane: bool) -> str:
    """One entry point of :func:`_event_source`: ``p`` shared, or per lane (``per_lane``: ``P{i}[l]``)."""
    nx, ng, npar = system.nx, parts["ng"], system.n_params
    fast, init, step = parts["fast"], parts["init"], parts["step"]
    ps = "P{nz}[l]" if per_lane else "p[{nz}]"
    body, nw = _c_body(fast, {0: "X{nz}[l]", 1: "G{nz}[l]", 2: "e[{nz}]", 3: ps, 4: "cc"})
    ibody, niw = _c_body(init, {0: "X{nz}[l]", 1: "e[{nz}]", 2: ps, 3: "cc"})
    decl = ", ".join(f"w{j}" for j in range(nw))
    idecl = ", ".join(f"w{j}" for j in range(niw))
    ydecl = ", ".join(f"Y{j}" for j in range(nx + 1))
    iydecl = ", ".join(f"Y{j}" for j in range(ng))
    # a lane flagged in this chunk keeps its state at the start of its first flagged step (K: that step)
    store = (f"const double fl = fmax(F[l], Y{nx}); K[l] = (F[l] > 0.0 || !(Y{nx} > 0.0)) ? K[l] : (double)k; "
             + " ".join(f"X{j}[l] = (fl > 0.0) ? X{j}[l] : Y{j};" for j in range(nx)) + " F[l] = fl;")
    istore = " ".join(f"G{j}[l] = Y{j};" for j in range(ng))
    prow = " ".join(f"const double *restrict P{j} = p + {j}L * nl;" for j in range(npar)) if per_lane else ""
    rows = (" ".join(f"double *restrict X{j} = X + {j}L * nl;" for j in range(nx)) + " "
            + " ".join(f"double *restrict G{j} = SG + {j}L * nl;" for j in range(ng)) + " " + prow)
    sfx = "_pl" if per_lane else ""
    lane_p = ("for (int i = 0; i < NP; ++i) wv[i] = p[(long)i * nl + l];" if per_lane else "")
    return f"""
static void sigma0{sfx}(int nl, const double *restrict X, double *restrict SG, const double *restrict cyc,
                   const double *restrict p, const double *restrict e) {{
    {rows.replace("double *restrict X", "const double *restrict X")}
#pragma omp simd
    for (int l = 0; l < nl; ++l) {{
        const double cc = cyc[l];
        double {idecl};
        double {iydecl};
        {ibody}
        {istore}
    }}
}}

/* As casgear_batch, with the modes SG (NG x nl, +-1) of every lane; F and K (nl) are scratch; p has
   {"NP x nl values (one parameter vector per lane, structure of arrays)" if per_lane else "NP values"}.
   Returns the number of (lane, chunk) pairs redone by the event step, or -1 if its work space could not
   be allocated. */
int casgear_batch_events{sfx}(int nl, int ncyc, int pc, int r0, int every, int S, double *restrict X, double *restrict SG,
                         const double *restrict cyc, const double *restrict p, const double *restrict E,
                         double *restrict out, double *restrict F, double *restrict K) {{
    long long int *iw = (long long int *)malloc(sizeof(long long int) * ({step.sz_iw()} + 1));
    double *wk = (double *)malloc(sizeof(double) * ({step.sz_w()} + 1));
    const double *arg[{step.sz_arg()} + 1];
    double *res[{step.sz_res()} + 1];
    double z[NZ], zf[NZ], y[NX + 1], wv[NP + 1];
    int redone = 0;
    if (!iw || !wk) {{ free(iw); free(wk); return -1; }}
    sigma0{sfx}(nl, X, SG, cyc, p, E + (long)r0 * S * NE);  /* the excitation at the call's start */
    for (int i = 0; i < NP; ++i) wv[i] = p[i];
    for (int c = 0; c < ncyc; ++c) {{
        const int r = (c + r0) % pc;
        for (int k0 = 0; k0 < S; k0 += CH) {{
            memset(F, 0, sizeof(double) * nl);
            for (int k = k0; k < k0 + CH; ++k) {{
{_lane_loop(rows, decl, ydecl, body, store, "                ")}
            }}
            for (int l = 0; l < nl; ++l) {{
                if (!(F[l] > 0.0)) continue;
                ++redone;
                {lane_p}
                for (int j = 0; j < NX; ++j) z[j] = X[(long)j * nl + l];
                for (int j = 0; j < NG; ++j) z[NX + j] = SG[(long)j * nl + l];
                z[NX + NG] = 0.0;
                wv[NP] = cyc[l] + (double)c;
                for (int k = (int)K[l]; k < k0 + CH; ++k) {{
                    const double *e = E + (long)(r * S + k) * NE;
                    if (k > (int)K[l]) {{  /* the fast step first: the event step only where its check fires */
                        fast1(z, z + NX, e, wv, wv[NP], y);
                        if (!(y[NX] > 0.0)) {{ memcpy(z, y, sizeof(double) * NX); continue; }}
                    }}
                    arg[0] = z; arg[1] = e; arg[2] = wv; res[0] = zf;
                    {_EV_NAME}(arg, res, iw, wk, 0);
                    memcpy(z, zf, sizeof(double) * NZ);
                }}
                for (int j = 0; j < NX; ++j) X[(long)j * nl + l] = z[j];
                for (int j = 0; j < NG; ++j) SG[(long)j * nl + l] = z[NX + j];
            }}
        }}
        if ((c + 1) % every == 0)
            memcpy(out + (long)((c + 1) / every - 1) * NX * nl, X, sizeof(double) * NX * nl);
    }}
    free(iw);
    free(wk);
    return redone;
}}
"""


def _flags() -> tuple[str, ...]:
    """``$CASGEAR_BATCH_CFLAGS``, else :data:`BATCH_FLAGS`, without the ``--param`` (gcc's own option) where
    the compiler is not gcc (clang rejects gcc's parameters; it does not peel for alignment by default)."""
    env = os.environ.get("CASGEAR_BATCH_CFLAGS")
    if env:
        return tuple(shlex.split(env))
    cc = _compiler().lower()
    if "gcc" in cc and "clang" not in cc:
        return BATCH_FLAGS
    return tuple(f for f in BATCH_FLAGS if not f.startswith("--param"))


def _cpu() -> str:
    """The CPU model and its feature flags (``-march=native`` builds for this CPU: a shared cache must not
    serve another, nor the same model with instructions hidden; :func:`casgear.solve.compiled._cpu_key`)."""
    from casgear.solve.compiled import _cpu_key

    return _cpu_key()


def _compiler() -> str:
    """The C compiler as the cache keys name it: its resolved path and the first line of its ``--version``
    (:func:`casgear.solve.compiled._compiler_identity`), so that an upgraded compiler builds its own
    kernels; the command itself where it does not run (the build then says why).  Once per process and
    command, a failure too (a compiler that hangs is not asked again for every key)."""
    from casgear.solve import compiled

    return _compiler_of(compiled.compiler_command(), compiled._compiler_identity)


@lru_cache(maxsize=8)
def _compiler_of(cc: str, identity) -> str:
    try:
        return identity(cc)
    except CompileError:
        return cc


def _library_key(source: str, extra: str | None = None) -> str:
    """The cache key of a kernel library (:func:`_library`): its C, the compiler (:func:`_compiler`), both
    flag sets and the CPU."""
    from casgear.solve.compiled import default_flags

    parts = [source, _compiler(), " ".join(_flags()), _cpu()] + \
        ([extra, " ".join(default_flags())] if extra is not None else [])
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()[:24]


def _library(source: str, cache_dir: str | Path | None, extra: str | None = None, label: str = "") -> Path:
    """The shared library of ``source`` (compiled with :func:`_flags`) and, if given, of ``extra`` (CasADi's
    C of the event-located step: compiled apart with the scalar map's flags,
    :func:`casgear.solve.compiled.default_flags`, no ``-ffast-math``; linked ``-Bsymbolic`` so that its
    symbols bind inside this library), ``casgear_batch_<key>.so`` in the library cache
    (:func:`casgear.solve.compiled.cached_library`: checked against its recorded size and SHA-256 before
    it is loaded, built under a lock, a read-only cache's copy used as it is)."""
    from casgear.solve.compiled import cached_library, compiler_command, default_flags

    cc = compiler_command()
    flags = _flags()
    eflags = default_flags()
    key = _library_key(source, extra)

    def run(cmd):
        try:
            r = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as exc:
            raise CompileError(f"batch kernel: {cc!r} failed to start: {exc}") from None
        if r.returncode != 0:
            raise CompileError(f"batch kernel: {cc} failed ({r.stderr.strip().splitlines()[-1:]})")

    def build(d: Path, tmp_so: str) -> dict:
        from casgear.io import atomic_write

        c = d / f"casgear_batch_{key}.c"
        stem = f".casgear_batch_{key}.{os.getpid()}"
        tmp_e = d / f"{stem}.ev.c"
        tmp_o = [d / f"{stem}.{i}.o" for i in range(2)]
        t0 = time.perf_counter()
        try:
            atomic_write(c, source)                       # kept for inspection, as the scalar maps' C
            if extra is None:
                run([cc, *flags, "-fPIC", "-shared", "-o", tmp_so, str(c), "-lm"])
            else:
                tmp_e.write_text(extra)
                run([cc, *flags, "-fPIC", "-c", "-o", str(tmp_o[0]), str(c)])
                run([cc, *eflags, "-fPIC", "-c", "-o", str(tmp_o[1]), str(tmp_e)])
                run([cc, "-shared", "-Wl,-Bsymbolic", "-o", tmp_so, str(tmp_o[0]), str(tmp_o[1]), "-lm"])
        finally:
            for t in (tmp_e, *tmp_o):
                if t.exists():
                    t.unlink()
        return {"label": f"{label} (batch kernel)" if label else "batch kernel", "compiler": _compiler(),
                "flags": list(flags),
                "event_step_flags": list(eflags) if extra is not None else None, "source_bytes": len(source),
                "seconds_compile": round(time.perf_counter() - t0, 3)}

    return cached_library(key, build, cache_dir=cache_dir, prefix="casgear_batch_")


class BatchMap:
    """Lock-step RK4 period map of ``system`` over many initial conditions (module docstring).

    Attributes
    ----------
    system : System
    steps_per_period : int
    grid : {"aligned", "uniform"}
        The RK4 grid (default ``"aligned"``, as :class:`casgear.solve.RK4`).
    events : bool
        Whether the kernel is the event-located map (``RK4(events=True)``, the default map; asked with
        ``events=True`` and the system has switching surfaces), else the plain-step map.
    chunk_steps : int or None
        Steps per chunk of the event kernel (the scalar map's, :meth:`EventStep.chunk_steps`).
    library_path : pathlib.Path
    """

    def __init__(self, system, steps_per_period: int = 256, *, cache_dir: str | Path | None = None,
                 grid: str = "aligned", events: bool = False):
        from casgear.solve.rk4 import aligned_samples, excitation_samples
        from casgear.solve.settings import GRIDS

        if grid not in GRIDS:
            raise InputError(f"grid = {grid!r}: must be one of {', '.join(repr(g) for g in GRIDS)}")
        self.system = system
        self.grid = grid
        self.events_asked = bool(events)
        self.steps_per_period = S = int(steps_per_period)
        E = aligned_samples(system, S) if grid == "aligned" else excitation_samples(system, S)
        parts = _EventParts.of(system, S) if events else None
        if parts is not None and grid != "aligned":
            raise InputError(f"grid = {grid!r} with events: the batch kernel locates events on the aligned grid "
                             f"only; use RK4(grid='aligned') or the scalar period map")
        self.events = parts is not None
        self.chunk_steps = parts.C if parts is not None else None
        self._ng = parts.ng if parts is not None else 0
        #: (lane, chunk) pairs the event step redid in the last :meth:`advance` (events only).
        self.last_redone = 0
        dp = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
        ci = ctypes.c_int
        fp = _fingerprint(system, S, grid, parts is not None)
        path = _index_lookup(fp, cache_dir)
        if path is None:
            if parts is None:
                path = _library(_source(system, S, grid), cache_dir, label=f"{system.name}, {grid} grid")
            else:
                from casgear.solve.compiled import generate_source

                path = _library(_event_source(system, S, parts.full()), cache_dir,
                                extra=generate_source([parts.full()["step"]]), label=f"{system.name}, events")
            _index_store(fp, path, cache_dir)
        self.library_path = path
        if parts is None:
            self._lib = ctypes.CDLL(str(self.library_path))
            self._fn, self._fn_pl = self._lib.casgear_batch, self._lib.casgear_batch_pl
            for f in (self._fn, self._fn_pl):
                f.argtypes = [ci, ci, ci, ci, ci, ci, dp, dp, dp, dp, dp]
                f.restype = None
        else:
            self._lib = ctypes.CDLL(str(self.library_path))
            self._fn, self._fn_pl = self._lib.casgear_batch_events, self._lib.casgear_batch_events_pl
            for f in (self._fn, self._fn_pl):
                f.argtypes = [ci, ci, ci, ci, ci, ci, dp, dp, dp, dp, dp, dp, dp, dp]
                f.restype = ci
        self._E = np.ascontiguousarray(E.T)  # one contiguous column per step

    def __reduce__(self):  # workers rebuild it from the cache (the library is found by its source hash)
        return (_rebuild, (self.system, self.steps_per_period, self.grid, self.events_asked))

    def advance(self, X0, p, n_sections: int, cycle0) -> np.ndarray:
        """Section samples of every lane.

        Parameters
        ----------
        X0 : array (L, nx)
            States at the start of base cycle ``cycle0[l]``.
        p : array (n_params,), mapping, or array (L, n_params)
            One parameter vector for every lane, or one per lane (a sweep's points: the entry point
            ``*_pl`` of the library, parameters read per lane, nothing hoisted out of the lane loop).
        n_sections : int
            Excitation periods (``period_cycles`` base periods each).
        cycle0 : array (L,) of int
            Start cycles, multiples of ``period_cycles``.

        Returns
        -------
        ndarray (L, n_sections, nx)
            The state after each excitation period (NaN/inf once a lane diverged).
        """
        pc = int(self.system.period_cycles)
        cyc = np.ascontiguousarray(np.asarray(cycle0, dtype=float).ravel())
        L = np.asarray(X0).shape[0]
        if cyc.size != L or np.any(np.mod(cyc, pc) != 0):
            raise InputError(f"cycle0: {cyc.size} start cycles for {L} lanes, each a multiple of period_cycles = {pc}")
        return self._call(X0, p, int(n_sections) * pc, cyc, 0, pc)

    def advance_periods(self, X0, p, n_periods: int, cycle0) -> np.ndarray:
        """The state of every lane after each base period (not only each excitation period).

        As :meth:`advance`, but ``n_periods`` counts base periods and the start cycles ``cycle0`` (L,)
        may be any cycles of one phase (``cycle0[l] mod period_cycles`` the same for all lanes: every
        lane reads the same excitation column); returns ``(L, n_periods, nx)``.  What a sweep's watch of
        the transient reads (:func:`casgear.dynamics.point.batch_transients`)."""
        pc = int(self.system.period_cycles)
        cyc = np.ascontiguousarray(np.asarray(cycle0, dtype=float).ravel())
        L = np.asarray(X0).shape[0]
        ph = np.mod(cyc, pc)
        if cyc.size != L or np.any(ph != ph[0]) or np.any(cyc != np.round(cyc)):
            raise InputError(f"cycle0: {cyc.size} start cycles for {L} lanes, whole cycles of one phase modulo "
                             f"period_cycles = {pc}")
        return self._call(X0, p, int(n_periods), cyc, int(ph[0]) if L else 0, 1)

    def _call(self, X0, p, ncyc: int, cyc: np.ndarray, r0: int, every: int) -> np.ndarray:
        """One call of the library: ``ncyc`` base periods from cycles ``cyc`` (phase ``r0``), the states
        after every ``every``-th period, ``(L, ncyc // every, nx)``."""
        sysm = self.system
        X0 = np.asarray(X0, dtype=float)
        L, nx = X0.shape
        pc = int(sysm.period_cycles)
        n_out = ncyc // every
        X = np.ascontiguousarray(X0.T).ravel().copy()
        out = np.empty(n_out * nx * L)
        per_lane = not isinstance(p, Mapping) and p is not None and np.ndim(p) == 2
        if per_lane:
            P = np.asarray(p, dtype=float)
            if P.shape != (L, sysm.n_params):
                raise InputError(f"p: shape {P.shape} for {L} lanes; give ({L}, {sysm.n_params}) (one parameter "
                                 f"vector per lane: {', '.join(sysm.params)}) or one vector for all")
            pv = np.ascontiguousarray(np.vstack([sysm.p_vector(row) for row in P]).T).ravel()
        else:
            pv = np.ascontiguousarray(sysm.p_vector(p), dtype=float)
        fn = self._fn_pl if per_lane else self._fn
        S = self.steps_per_period
        with np.errstate(all="ignore"):
            if not self.events:
                fn(L, ncyc, pc, r0, every, S, X, cyc, pv, self._E, out)
            else:
                SG, F, K = np.empty(self._ng * L), np.empty(L), np.zeros(L)
                n = fn(L, ncyc, pc, r0, every, S, X, SG, cyc, pv, self._E, out, F, K)
                if n < 0:
                    raise MemoryError("batch kernel: no memory for the event-located step's work space")
                self.last_redone = int(n)
        return out.reshape(n_out, nx, L).transpose(2, 0, 1)

    def matches(self, pm, p, x0, *, rtol: float = 1e-9) -> bool:
        """Whether this kernel is ``pm``'s map: the same system, steps, grid and event location (a plain
        kernel is not an event map even where one period has no contact change), and one excitation
        period from ``x0`` by both agrees to ``rtol`` of the state's size (round-off of a different
        operation order is ~1e-14)."""
        if (getattr(pm, "system", self.system) is not self.system
                or int(getattr(pm, "steps_per_period", self.steps_per_period)) != self.steps_per_period
                or getattr(pm, "grid", self.grid) != self.grid):
            return False
        if self.events != bool(getattr(pm, "events", False)) and _event_parts_cheap(self.system):
            return False
        pc = int(self.system.period_cycles)
        a = pm.advance(np.asarray(x0, dtype=float), p, pc)[-1]
        b = self.advance(np.asarray(x0, dtype=float)[None, :], p, 1, [0])[0, -1]
        return bool(np.all(np.isfinite(a)) and np.max(np.abs(a - b)) <= rtol * max(1.0, float(np.max(np.abs(a)))))


def _event_parts_cheap(system) -> bool:
    """Whether ``system`` has switching surfaces the event map locates (then plain and event maps differ)."""
    from casgear.solve.events import event_switching

    try:
        return event_switching(system) is not None
    except InputError:
        return False


def _rebuild(system, steps_per_period, grid, events=False):
    return BatchMap(system, steps_per_period, grid=grid, events=events)


def batch_map(system, steps_per_period: int = 256, *, cache_dir=None, grid: str = "aligned",
              events: bool = False) -> BatchMap | None:
    """A :class:`BatchMap`, or None when it cannot be built (an operation it does not know, no compiler,
    ``steps_per_period`` below the aligned grid's pieces per base period, events on the uniform grid).
    Kept per process for the same system object (the kernel holds no state between calls)."""
    key = (id(system), int(steps_per_period), grid, bool(events), str(cache_dir))
    hit = _BUILT.get(key)
    if hit is not None and hit.system is system:  # built before in this process (attractor_continuation)
        return hit
    try:
        bm = BatchMap(system, steps_per_period, cache_dir=cache_dir, grid=grid, events=events)
    except (CompileError, OSError, RuntimeError, InputError):
        return None
    while len(_BUILT) >= 8:
        _BUILT.pop(next(iter(_BUILT)))
    _BUILT[key] = bm
    return bm


#: Batch kernels built in this process, by system (identity), steps, grid, events and cache directory.
_BUILT: dict = {}


#: The ``kernel`` choices of basins, basin_fractions, attractor_continuation and sweep.
KERNELS = ("auto", "batch", "scalar")


def check_kernel(choice) -> str:
    """``kernel`` checked (one of :data:`KERNELS`)."""
    if choice not in KERNELS:
        raise InputError(f"kernel = {choice!r}: must be 'auto', 'batch' or 'scalar'")
    return choice


def batch_map_for(system, pm) -> BatchMap | None:
    """:func:`batch_map` with the period map ``pm``'s steps, grid, event setting and cache directory (not
    checked against ``pm``: :func:`kernel_for` does that)."""
    return batch_map(system, pm.steps_per_period, cache_dir=getattr(pm, "cache_dir", None),
                     grid=getattr(pm, "grid", "aligned"), events=bool(getattr(pm, "events", False)))


def kernel_for(system, pm, p, x0, choice: str) -> BatchMap | None:
    """The batch kernel for the period map ``pm`` (``choice`` "auto": when it builds and is ``pm``'s map,
    :meth:`BatchMap.matches` at ``p`` from ``x0``), or None ("scalar", or "auto" where it is not);
    "batch" raises :class:`InputError` where it is not ``pm``'s map."""
    check_kernel(choice)
    if choice == "scalar":
        return None
    bm = batch_map_for(system, pm)
    ok = bm is not None and bm.matches(pm, p, x0)
    if choice == "batch" and not ok:
        raise InputError("kernel = 'batch': the batch kernel is not this integrator's map (it is the RK4 map "
                         "on the integrator's grid, plain or with located events on the aligned grid, "
                         "RK4(grid='uniform', events=True) excepted) or could not be compiled; use "
                         "kernel='auto' or 'scalar'")
    return bm if ok else None
