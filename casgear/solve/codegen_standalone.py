"""A standalone C solver of a System's period map: C that builds with gcc
alone (no Python, no CasADi runtime) and writes Poincaré samples.

What is generated (``generate(system, out_dir)``)::

    <prefix>_map.c, <prefix>_map.h    CasADi CodeGenerator output (with_header):
        <prefix>_period(x0[nx], p[np], cycle[1], E[rows, N]) -> x1[nx]
            one base (mesh) period of N fixed RK4 steps from the start of base
            cycle ``cycle`` (tau0 = cycle T(p)); E is that cycle's block of the
            excitation table below.
        <prefix>_static(p[np], s[ns]) -> x0[nx]
            the model's closed-form static state (System.static_guess,
            every mesh on its drive flank), when the System has one; else
        <prefix>_residual(x[nx], p[np], s[ns]) -> r[nx], J[nx x nx]
            the rhs averaged over one base period and its Jacobian, for the
            static-state iteration in main.c.
        <prefix>_output(tau, x[nx], p[np], s[ns]) -> y[ny]   (if the System has outputs)
        <prefix>_T(p[np]) -> T[1]
    <prefix>_data.c, <prefix>_data.h  the pre-sampled excitation as a C array,
        printed with 17 significant digits (bit-exact), the mean excitation,
        names and default parameters.
    main.c      command-line driver (see README.txt)
    Makefile, README.txt (with the one gcc line)

The excitation is data, not code: the table is the one of
:mod:`casgear.solve.rk4` for the chosen grid, and the step repeats its
arithmetic, so the standalone solver reproduces
``period_map(system, method="rk4", grid=grid, events=False)`` to rounding
(tests: 1e-10):

* ``grid="aligned"`` (the default, as ``RK4``'s):
  :func:`casgear.solve.rk4.aligned_samples`, column ``c N + k`` =
  ``[f_k; dphi_k; s(start+); s(mid); s(end-)]``, ``t0 = (c + f_k) T``,
  ``h = dphi_k T``: every TVMS jump on a step boundary (fourth order there);
* ``grid="uniform"``: :func:`casgear.solve.rk4.excitation_samples`, column
  ``c N + k`` = ``[k/N; s at the three stage phases]``, ``t0 = (c + k/N) T``,
  ``h = T/N`` (the paper's scheme).

It is the plain step on that grid, never the event-located one: the event
step (locating a contact change inside a step, docs/events.md) is not
generated, so across a contact change the standalone map is first order
where the default ``RK4()`` map is fourth order.  The steps
per period are fixed at generation (the table is sampled for them); every
parameter (Omega, b, damping, load ...) stays a run-time input.

Initial state in ``main.c``: ``--x0`` if given, otherwise the static
deflection at rest at the mean excitation: the model's closed form if it has
one, else the algorithm of :func:`casgear.solve.static_state` (Newton on the
rhs averaged over one base period, relaxation when Newton stalls).
"""
from __future__ import annotations

import os
import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from casgear.model.system import System
from casgear.solve.rk4 import aligned_samples, excitation_samples
from casgear.solve.settings import GRIDS
from casgear.errors import InputError
from casgear.io import atomic_write

__all__ = ["StandaloneSolver", "generate", "GCC_FLAGS"]

#: Flags of the Makefile and README line: portable (no -march=native, the binary
#: runs on other x86-64 machines) and no FMA contraction, so the results are
#: bit-identical to the interpreted RK4; -march=native is a few % faster.
GCC_FLAGS = "-O3 -ffp-contract=off"


@dataclass(frozen=True)
class StandaloneSolver:
    """Paths and facts of a generated standalone solver."""

    out_dir: Path
    prefix: str
    sources: tuple[Path, ...]
    gcc_line: str
    binary: str
    steps_per_period: int
    period_cycles: int
    positional: tuple[str, ...]
    table_bytes: int
    grid: str = "aligned"


#: Times per base period of the averaged static residual (as casgear.solve.static_state).
_STATIC_TAUS = 64


def _symbolic(fn: ca.Function) -> ca.Function:
    """SX version of a function when possible, so the step is one flat body."""
    if fn.is_a("SXFunction"):
        return fn
    try:
        return fn.expand()
    except RuntimeError:  # an interpolant or external inside: keep the call node
        return fn


def _rows_per_step(ns: int, grid: str) -> int:
    """Rows of one column of the excitation table: ``[k/N; s1; s2; s3]`` or
    ``[f_k; dphi_k; s1; s2; s3]`` (aligned)."""
    return (2 if grid == "aligned" else 1) + 3 * ns


def _step_function(system: System, N: int, grid: str = "aligned") -> ca.Function:
    """One RK4 step, the same arithmetic as :mod:`casgear.solve.rk4` (so the
    results agree to rounding), ``x + (h/6)(k1 + 2 k2 + 2 k3 + k4)``; uniform:
    ``t0 = (c + k/N) T``, ``h = T/N``, ``e = [k/N; s(t0); s(t0 + h/2); s(t0 + h)]``;
    aligned: ``t0 = (c + f_k) T``, ``h = dphi_k T``, ``e = [f_k; dphi_k; s1; s2; s3]``."""
    nx, npar, ns = system.nx, system.n_params, system.n_exc
    f, T = _symbolic(system.rhs), _symbolic(system.period)
    Sym = ca.SX if (f.is_a("SXFunction") and T.is_a("SXFunction")) else ca.MX
    o = 1 if grid == "aligned" else 0
    x, e, p, c = Sym.sym("x", nx), Sym.sym("e", _rows_per_step(ns, grid)), Sym.sym("p", npar), Sym.sym("c")
    Tp = T(p)
    h = e[1] * Tp if grid == "aligned" else Tp / N
    t0 = (c + e[0]) * Tp
    s1, s2, s3 = e[1 + o:1 + o + ns], e[1 + o + ns:1 + o + 2 * ns], e[1 + o + 2 * ns:1 + o + 3 * ns]
    k1 = f(t0, x, p, s1)
    k2 = f(t0 + h / 2, x + (h / 2) * k1, p, s2)
    k3 = f(t0 + h / 2, x + (h / 2) * k2, p, s2)
    k4 = f(t0 + h, x + h * k3, p, s3)
    xn = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("rk4_step", [x, e, p, c], [xn], ["x", "e", "p", "c"], ["xf"],
                       {"cse": True} if Sym is ca.SX else {})


def _functions(system: System, N: int, prefix: str, grid: str = "aligned") -> list[ca.Function]:
    nx, npar, ns = system.nx, system.n_params, system.n_exc
    step = _step_function(system, N, grid)
    fold = step.fold(N)  # a loop in the generated C, never unrolled
    x0 = ca.MX.sym("x0", nx)
    p = ca.MX.sym("p", npar)
    cyc = ca.MX.sym("cycle")
    E = ca.MX.sym("E", _rows_per_step(ns, grid), N)
    x1 = fold(x0, E, p, cyc)
    # densify: main.c indexes every result as a dense column-major array
    fns = [ca.Function(f"{prefix}_period", [x0, p, cyc, E], [ca.densify(x1)], ["x0", "p", "cycle", "E"], ["x1"])]
    xs, ps, ss = ca.SX.sym("x", nx), ca.SX.sym("p", npar), ca.SX.sym("s", ns)
    static = system.static_guess
    if isinstance(static, ca.Function) and static.n_in() == 2:
        # the model's own closed-form static state (p, s) -> x0
        fns.append(ca.Function(f"{prefix}_static", [ps, ss], [ca.densify(_symbolic(static)(ps, ss))],
                               ["p", "s"], ["x0"]))
    else:
        # the residual of casgear.solve.static_state: the rhs at the mean
        # excitation, averaged over 64 times of one base period
        f = _symbolic(system.rhs)
        Tp = _symbolic(system.period)(ps)
        r = sum(f(Tp * j / _STATIC_TAUS, xs, ps, ss) for j in range(_STATIC_TAUS)) / _STATIC_TAUS
        fns.append(ca.Function(f"{prefix}_residual", [xs, ps, ss], [ca.densify(r), ca.densify(ca.jacobian(r, xs))],
                               ["x", "p", "s"], ["r", "J"]))
    if system.outputs is not None:
        ts = ca.SX.sym("tau")
        fns.append(ca.Function(f"{prefix}_output", [ts, xs, ps, ss], [ca.densify(_symbolic(system.outputs)(ts, xs, ps, ss))],
                               ["tau", "x", "p", "s"], ["y"]))
    fns.append(ca.Function(f"{prefix}_T", [ps], [_symbolic(system.period)(ps)], ["p"], ["T"]))
    return fns


def _mean_excitation(system: System) -> np.ndarray:
    """Mean of each excitation signal over one excitation period (the
    excitation's uniform table, endpoint excluded), as the static state uses."""
    if system.n_exc == 0:
        return np.zeros(0)
    _, tab = system.excitation.table()
    return tab[:, :-1].mean(axis=1)


def _c_doubles(a: np.ndarray, per_line: int = 4) -> str:
    flat = [f"{v:.17g}" for v in np.asarray(a, dtype=float).ravel()]
    for i, v in enumerate(flat):
        if v in ("nan", "inf", "-inf"):
            raise InputError(f"excitation value {v} at index {i}: the standalone solver needs finite tables")
    return ",\n".join(", ".join(flat[i:i + per_line]) for i in range(0, len(flat), per_line)) or "0"


def _c_strings(names) -> str:
    return ", ".join('"' + n.replace("\\", "\\\\").replace('"', '\\"') + '"' for n in names) or '""'


def _find_param(system: System, candidates) -> str:
    for c in candidates:
        if c in system.params:
            return c
    raise InputError(f"System {system.name!r} has none of the parameters {list(candidates)} for the "
                    f"positional arguments of main.c; its parameters are: {', '.join(system.params)}")


def generate(system: System, out_dir: str | os.PathLike, *, steps_per_period: int = 256,
             prefix: str = "casgear", positional: tuple[str, ...] | None = None,
             grid: str = "aligned", events: bool = False) -> StandaloneSolver:
    """Write the standalone C solver of ``system`` into ``out_dir``.

    Parameters
    ----------
    system : System
    out_dir : path
        Created if missing; existing files of the same names are replaced
        (each written under a temporary name, then renamed).
    steps_per_period : int
        RK4 steps per base (mesh) period, >= 4; fixed in the generated code
        because the excitation table is sampled for it.
    prefix : str
        C identifier prefix of every generated symbol and file.
    positional : tuple of str, optional
        Parameters set by the leading positional arguments of ``main.c``.
        Default: the mesh frequency and backlash, ``("omega", "backlash")``
        (also accepted: ``Omega``, ``b``).
    grid : {"aligned", "uniform"}
        The RK4 grid (default ``"aligned"``, as :class:`casgear.solve.RK4`):
        the map is ``period_map(system, grid=grid, events=False)``.
    events : bool
        Must be False: the event-located step is not generated (an
        ``InputError`` says so); the standalone map is the plain step on
        ``grid``.

    Raises
    ------
    InputError
        Bad ``steps_per_period``, ``prefix``, ``grid``, ``events=True``, or
        ``steps_per_period`` below the aligned grid's pieces per base period.

    Returns
    -------
    StandaloneSolver
    """
    if not isinstance(steps_per_period, (int, np.integer)) or steps_per_period < 4:
        raise InputError(f"--steps-per-period = {steps_per_period!r} (-): must be an integer >= 4")
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", prefix):
        raise InputError(f"prefix = {prefix!r}: must be a C identifier")
    N = int(steps_per_period)
    if grid not in GRIDS:
        raise InputError(f"--grid = {grid!r}: must be one of {', '.join(GRIDS)}")
    if events:
        raise InputError("events = True: the standalone C solver does not generate the event-located step "
                         "(locating contact changes inside a step needs the event stage and its status "
                         "codes, docs/events.md); it is the plain RK4 step on the aligned or uniform grid, "
                         "i.e. period_map(system, grid=..., events=False). Use casgear's own RK4() map for "
                         "the event-located one")
    if positional is None:
        positional = (_find_param(system, ("omega", "Omega")), _find_param(system, ("backlash", "b")))
    for name in positional:
        system.param_index(name)
    nx, npar, ns = system.nx, system.n_params, system.n_exc
    # the very table casgear.solve's RK4 uses: column c*N + k = [k/N; s at the three stage phases]
    # (uniform) or [f_k; dphi_k; s(start+); s(mid); s(end-)] (aligned); first, so that too few steps for
    # the aligned grid are refused before anything is written
    E = aligned_samples(system, N) if grid == "aligned" else excitation_samples(system, N)
    ne = _rows_per_step(ns, grid)
    if E.shape[0] != ne:
        raise InputError(f"internal: excitation table has {E.shape[0]} rows, expected {ne}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pc = system.period_cycles
    ny = len(system.output_names) if system.outputs is not None else 0

    # --- CasADi-generated functions -------------------------------------------------
    fns = _functions(system, N, prefix, grid)
    with tempfile.TemporaryDirectory(dir=out) as tmp:
        cg = ca.CodeGenerator(f"{prefix}_map", {"with_header": True, "casadi_real": "double",
                                                "casadi_int": "long long int"})
        for fn in fns:
            cg.add(fn)
        cg.generate(tmp + os.sep)
        for ext in (".c", ".h"):
            os.replace(Path(tmp) / f"{prefix}_map{ext}", out / f"{prefix}_map{ext}")

    # --- excitation table, names, defaults ---------------------------------------------
    table = E.ravel(order="F")               # C layout [cycle][step][rows]
    s_mean = _mean_excitation(system)
    hdr = f"""/* Generated by casgear (casgear.solve.codegen_standalone): model data of {system.name!r}.
 * Excitation pre-sampled exactly at the RK4 stage phases; do not edit. */
#ifndef {prefix.upper()}_DATA_H
#define {prefix.upper()}_DATA_H
#define {prefix.upper()}_NX {nx}
#define {prefix.upper()}_NP {npar}
#define {prefix.upper()}_NS {ns}
#define {prefix.upper()}_NY {ny}
#define {prefix.upper()}_STEPS {N}
#define {prefix.upper()}_PERIOD_CYCLES {pc}
#define {prefix.upper()}_NE {ne}
#define {prefix.upper()}_S_START_ROW {ne - 3 * ns}
#define {prefix.upper()}_GRID "{grid}"
extern const char *{prefix}_model_name;
extern const char *{prefix}_code_hash;
extern const char *{prefix}_state_names[];
extern const char *{prefix}_param_names[];
extern const char *{prefix}_output_names[];
extern const double {prefix}_param_defaults[];
extern const double {prefix}_exc_mean[];
/* {grid} grid, [cycle][step][{"f_k, dphi_k" if grid == "aligned" else "k/N"}, s(stage 1), s(stages 2, 3), s(stage 4)]: {pc} x {N} x {ne} doubles */
extern const double {prefix}_exc[];
#endif
"""
    data = f"""/* Generated by casgear: data of {system.name!r} (code hash {system.code_hash()}). */
#include "{prefix}_data.h"
const char *{prefix}_model_name = {_c_strings([system.name])};
const char *{prefix}_code_hash = "{system.code_hash()}";
const char *{prefix}_state_names[] = {{{_c_strings(system.states)}}};
const char *{prefix}_param_names[] = {{{_c_strings(system.params)}}};
const char *{prefix}_output_names[] = {{{_c_strings(system.output_names if ny else [])}}};
const double {prefix}_param_defaults[] = {{{_c_doubles(system.defaults)}}};
const double {prefix}_exc_mean[] = {{{_c_doubles(s_mean) if ns else "0"}}};
const double {prefix}_exc[] = {{
{_c_doubles(table)}
}};
"""
    atomic_write(out / f"{prefix}_data.h", hdr)
    atomic_write(out / f"{prefix}_data.c", data)
    atomic_write(out / "main.c", _main_c(prefix, positional, system, any(f.name() == f"{prefix}_static" for f in fns)))
    sources = ("main.c", f"{prefix}_map.c", f"{prefix}_data.c")
    binary = f"{prefix}_solver"
    gcc = f"gcc {GCC_FLAGS} -o {binary} {' '.join(sources)} -lm"
    atomic_write(out / "Makefile", f"""# Generated by casgear: standalone solver of {system.name!r}. Needs gcc only.
CC ?= gcc
CFLAGS ?= {GCC_FLAGS}
{binary}: {' '.join(sources)} {prefix}_map.h {prefix}_data.h
\t$(CC) $(CFLAGS) -o $@ {' '.join(sources)} -lm
clean:
\trm -f {binary}
.PHONY: clean
""")
    atomic_write(out / "README.txt", _readme(system, prefix, positional, gcc, binary, N, pc, ny, grid))
    return StandaloneSolver(out_dir=out, prefix=prefix, sources=tuple(out / s for s in sources),
                            gcc_line=gcc, binary=binary, steps_per_period=N, period_cycles=pc,
                            positional=tuple(positional), table_bytes=int(table.size * 8), grid=grid)


def _readme(system, prefix, positional, gcc, binary, N, pc, ny, grid="aligned") -> str:
    a, b = positional
    pars = "\n".join(f"    {n:<28s} {v:.17g}" for n, v in zip(system.params, system.defaults))
    return f"""Standalone RK4 solver of the casgear model {system.name!r}
(code hash {system.code_hash()}), generated by `casgear codegen`.
Plain C99; needs gcc (or any C compiler) and libm, no Python, no CasADi.

Build (either):
    make
    {gcc}

Run:
    ./{binary} {a.upper()} {b.upper()} N_TRANSIENT N_KEPT [options] > poincare.csv

    {a.upper()}, {b.upper()}     values of the parameters {a!r} and {b!r}
    N_TRANSIENT    base (mesh) periods integrated and discarded
    N_KEPT         base periods kept after the transient
options:
    --section mesh|fault   Poincare sample every base period (default) or every
                           excitation period ({pc} base periods)
    --set NAME=VALUE       any other parameter (repeatable); names below
    --x0 v1,v2,...         initial state (default: static deflection at rest)
    --cycle0 C             start at the beginning of base cycle C (continuing a run)
    --out FILE             write the CSV to FILE instead of stdout
    --no-header            omit the CSV header line
    --time                 print steps per second to stderr
    --list                 print states, parameters and defaults, then exit

Output: CSV, one row per Poincare sample at the end of a base period:
    cycle,tau,<states>{",<outputs>" if ny else ""}
cycle = number of base periods since tau = 0; tau = cycle * T, T = the base
period (2 pi / Omega).  Numbers have 17 significant digits.
Exit status 0; 3 if the state became NaN/inf (rows up to then are written);
2 for bad arguments.

Fixed at generation: {N} RK4 steps per base period on the {grid} grid
({"every jump of the mesh stiffness on a step boundary" if grid == "aligned" else "equal steps"}; plain
RK4 steps, contact changes inside a step are not located); the excitation
repeats every {pc} base period(s) and is stored pre-sampled at the RK4 stage
phases in {prefix}_data.c.

Parameters and defaults:
{pars}
States: {", ".join(system.states)}
"""


def _main_c(prefix: str, positional, system: System, closed_static: bool) -> str:
    P = prefix.upper()
    a, b = positional
    ia, ib = system.param_index(a), system.param_index(b)
    out_decl = f'#include "{prefix}_map.h"'
    return f"""/* Generated by casgear: command-line driver of the standalone solver of {system.name!r}.
 * Usage: see README.txt or run with --help. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
{out_decl}
#include "{prefix}_data.h"

#define NX {P}_NX
#define NP {P}_NP
#define NS {P}_NS
#define NY {P}_NY
#define NSTEP {P}_STEPS
#define PC {P}_PERIOD_CYCLES
#define NE {P}_NE
{"#define HAVE_CLOSED_STATIC 1" if closed_static else ""}

typedef struct {{
  const casadi_real **arg; casadi_real **res; casadi_int *iw; casadi_real *w; int mem;
}} call_t;

static void call_init(call_t *c, int (*work)(casadi_int*, casadi_int*, casadi_int*, casadi_int*),
                      int (*checkout)(void)) {{
  casadi_int na, nr, niw, nw;
  work(&na, &nr, &niw, &nw);
  c->arg = calloc((size_t)na + 1, sizeof(*c->arg));
  c->res = calloc((size_t)nr + 1, sizeof(*c->res));
  c->iw = calloc((size_t)niw + 1, sizeof(*c->iw));
  c->w = calloc((size_t)nw + 1, sizeof(*c->w));
  c->mem = checkout();
}}

static void usage(FILE *f, const char *prog) {{
  fprintf(f, "usage: %s {a.upper()} {b.upper()} N_TRANSIENT N_KEPT [--section mesh|fault] [--set NAME=VALUE]...\\n"
             "       [--x0 v1,v2,...] [--cycle0 C] [--out FILE] [--no-header] [--time] [--list]\\n"
             "Standalone RK4 solver of %s (%d steps per base period). Writes Poincare samples as CSV.\\n",
          prog, {prefix}_model_name, NSTEP);
}}

static int fail(const char *msg, const char *what) {{
  fprintf(stderr, "error: %s%s\\n", msg, what ? what : "");
  return 2;
}}

static int parse_double(const char *s, double *v) {{
  char *end; *v = strtod(s, &end);
  return end != s && *end == '\\0' && isfinite(*v);
}}

static int parse_long(const char *s, long *v) {{
  char *end; *v = strtol(s, &end, 10);
  return end != s && *end == '\\0' && *v >= 0;
}}

/* Solve A x = b (n x n, column-major A as CasADi stores it) by Gaussian
 * elimination with partial pivoting; returns 0 if singular. */
static int solve_lin(int n, double *A, double *bv) {{
  for (int k = 0; k < n; ++k) {{
    int piv = k; double best = fabs(A[k + k * n]);
    for (int i = k + 1; i < n; ++i) if (fabs(A[i + k * n]) > best) {{ best = fabs(A[i + k * n]); piv = i; }}
    if (best < 1e-300) return 0;
    if (piv != k) {{
      for (int j = 0; j < n; ++j) {{ double t = A[k + j * n]; A[k + j * n] = A[piv + j * n]; A[piv + j * n] = t; }}
      double t = bv[k]; bv[k] = bv[piv]; bv[piv] = t;
    }}
    for (int i = k + 1; i < n; ++i) {{
      double m = A[i + k * n] / A[k + k * n];
      if (m == 0.0) continue;
      for (int j = k; j < n; ++j) A[i + j * n] -= m * A[k + j * n];
      bv[i] -= m * bv[k];
    }}
  }}
  for (int k = n - 1; k >= 0; --k) {{
    double s = bv[k];
    for (int j = k + 1; j < n; ++j) s -= A[k + j * n] * bv[j];
    bv[k] = s / A[k + k * n];
  }}
  return 1;
}}

#ifdef HAVE_CLOSED_STATIC
/* Static deflection at rest from the model's own closed form (every mesh on
 * its drive flank, velocities zero) at the mean excitation. */
static int static_state(const double *p, double *x) {{
  call_t c; call_init(&c, {prefix}_static_work, {prefix}_static_checkout);
  c.arg[0] = p; c.arg[1] = {prefix}_exc_mean; c.res[0] = x;
  {prefix}_static(c.arg, c.res, c.iw, c.w, c.mem);
  {prefix}_static_release(c.mem);
  int ok = 1; for (int i = 0; i < NX; ++i) ok &= isfinite(x[i]);
  return ok;
}}
#else
static double maxabs(const double *v) {{ double m = 0; for (int i = 0; i < NX; ++i) m = fmax(m, fabs(v[i])); return m; }}

typedef struct {{ call_t c; const double *p; }} resid_t;

static void resid(resid_t *R, const double *x, double *r, double *J) {{
  R->c.arg[0] = x; R->c.arg[1] = R->p; R->c.arg[2] = {prefix}_exc_mean;
  R->c.res[0] = r; R->c.res[1] = J;
  {prefix}_residual(R->c.arg, R->c.res, R->c.iw, R->c.w, R->c.mem);
}}

/* Newton with step halving on max|r|, as casgear.solve.static_state. */
static int newton(resid_t *R, double *x) {{
  double r[NX], J[NX * NX], dx[NX], xt[NX], rt[NX], Jt[NX * NX];
  resid(R, x, r, J);
  for (int it = 0; it < 50; ++it) {{
    double nr = maxabs(r);
    if (!isfinite(nr)) return 0;
    if (nr <= 1e-11 * (1 + maxabs(x))) return 1;
    for (int i = 0; i < NX; ++i) dx[i] = -r[i];
    memcpy(Jt, J, sizeof J);
    if (!solve_lin(NX, Jt, dx)) return 0;
    double a = 1.0;
    for (;;) {{
      for (int i = 0; i < NX; ++i) xt[i] = x[i] + a * dx[i];
      resid(R, xt, rt, Jt);
      if ((isfinite(maxabs(rt)) && maxabs(rt) < nr) || a <= 1e-6) break;
      a *= 0.5;
    }}
    memcpy(x, xt, sizeof xt); memcpy(r, rt, sizeof rt); memcpy(J, Jt, sizeof Jt);
  }}
  return maxabs(r) <= 1e-10 * (1 + maxabs(x));
}}

/* Static deflection at rest: the averaged rhs (64 times of one base period,
 * mean excitation) = 0.  Newton from x = 0; when it stalls (inside a backlash
 * dead zone the stiffness, hence the Jacobian, vanishes) the damped averaged
 * dynamics x' = r(x) are relaxed (RK4, 50 base periods at a time) and Newton
 * polishes the result. */
static int static_state(const double *p, double *x) {{
  resid_t R; call_init(&R.c, {prefix}_residual_work, {prefix}_residual_checkout); R.p = p;
  double T; {{ call_t tf; call_init(&tf, {prefix}_T_work, {prefix}_T_checkout);
               tf.arg[0] = p; tf.res[0] = &T; {prefix}_T(tf.arg, tf.res, tf.iw, tf.w, tf.mem); }}
  for (int i = 0; i < NX; ++i) x[i] = 0.0;
  double x0[NX]; memcpy(x0, x, sizeof x0);
  if (newton(&R, x)) return 1;
  double xr[NX], k1[NX], k2[NX], k3[NX], k4[NX], xt[NX], J[NX * NX];
  memcpy(xr, x0, sizeof xr);
  const double h = T / NSTEP;
  for (int seg = 0; seg < 40; ++seg) {{
    for (long j = 0; j < 50L * NSTEP; ++j) {{
      resid(&R, xr, k1, J);
      for (int i = 0; i < NX; ++i) xt[i] = xr[i] + 0.5 * h * k1[i];
      resid(&R, xt, k2, J);
      for (int i = 0; i < NX; ++i) xt[i] = xr[i] + 0.5 * h * k2[i];
      resid(&R, xt, k3, J);
      for (int i = 0; i < NX; ++i) xt[i] = xr[i] + h * k3[i];
      resid(&R, xt, k4, J);
      for (int i = 0; i < NX; ++i) xr[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }}
    if (!isfinite(maxabs(xr))) break;
    memcpy(x, xr, sizeof xr);
    if (newton(&R, x)) return 1;
  }}
  for (int i = 0; i < NX; ++i) x[i] = 0.0;
  return 0;
}}
#endif

int main(int argc, char **argv) {{
  double p[NP];
  memcpy(p, {prefix}_param_defaults, sizeof p);
  const char *pos[4]; int npos = 0, fault = 0, header = 1, timing = 0, have_x0 = 0;
  double x[NX]; long cycle0 = 0; const char *outpath = NULL;
  for (int i = 1; i < argc; ++i) {{
    const char *s = argv[i];
    if (!strcmp(s, "--help") || !strcmp(s, "-h")) {{ usage(stdout, argv[0]); return 0; }}
    else if (!strcmp(s, "--list")) {{
      printf("model %s (code hash %s), %d RK4 steps per base period, excitation period %d base periods\\n",
             {prefix}_model_name, {prefix}_code_hash, NSTEP, PC);
      for (int j = 0; j < NP; ++j) printf("param %s = %.17g\\n", {prefix}_param_names[j], {prefix}_param_defaults[j]);
      for (int j = 0; j < NX; ++j) printf("state %s\\n", {prefix}_state_names[j]);
      for (int j = 0; j < NY; ++j) printf("output %s\\n", {prefix}_output_names[j]);
      return 0;
    }}
    else if (!strcmp(s, "--section") && i + 1 < argc) {{
      const char *v = argv[++i];
      if (!strcmp(v, "fault")) fault = 1; else if (strcmp(v, "mesh")) return fail("--section must be mesh or fault, got ", v);
    }}
    else if (!strcmp(s, "--set") && i + 1 < argc) {{
      char buf[256]; strncpy(buf, argv[++i], sizeof buf - 1); buf[sizeof buf - 1] = 0;
      char *eq = strchr(buf, '=');
      if (!eq) return fail("--set needs NAME=VALUE, got ", argv[i]);
      *eq = 0; int k = -1;
      for (int j = 0; j < NP; ++j) if (!strcmp(buf, {prefix}_param_names[j])) k = j;
      if (k < 0) return fail("unknown parameter (see --list): ", buf);
      if (!parse_double(eq + 1, &p[k])) return fail("--set value is not a finite number: ", argv[i]);
    }}
    else if (!strcmp(s, "--x0") && i + 1 < argc) {{
      char *q = argv[++i]; int n = 0;
      while (*q && n < NX) {{ char *end; x[n++] = strtod(q, &end); if (end == q) break; q = (*end == ',') ? end + 1 : end; }}
      if (n != NX || *q) {{ fprintf(stderr, "error: --x0 needs %d comma-separated numbers\\n", NX); return 2; }}
      have_x0 = 1;
    }}
    else if (!strcmp(s, "--cycle0") && i + 1 < argc) {{ if (!parse_long(argv[++i], &cycle0)) return fail("--cycle0 must be an integer >= 0, got ", argv[i]); }}
    else if (!strcmp(s, "--out") && i + 1 < argc) outpath = argv[++i];
    else if (!strcmp(s, "--no-header")) header = 0;
    else if (!strcmp(s, "--time")) timing = 1;
    else if (s[0] == '-' && s[1] == '-') return fail("unknown option (try --help): ", s);
    else if (npos < 4) pos[npos++] = s;
    else return fail("too many positional arguments: ", s);
  }}
  if (npos != 4) {{ usage(stderr, argv[0]); return 2; }}
  long ntr, nkeep;
  if (!parse_double(pos[0], &p[{ia}])) return fail("{a.upper()} is not a finite number: ", pos[0]);
  if (!parse_double(pos[1], &p[{ib}])) return fail("{b.upper()} is not a finite number: ", pos[1]);
  if (!parse_long(pos[2], &ntr)) return fail("N_TRANSIENT must be an integer >= 0, got ", pos[2]);
  if (!parse_long(pos[3], &nkeep)) return fail("N_KEPT must be an integer >= 0, got ", pos[3]);
  if (!have_x0 && !static_state(p, x)) fprintf(stderr, "warning: static deflection not found; starting from x = 0 (give --x0)\\n");
  FILE *out = outpath ? fopen(outpath, "w") : stdout;
  if (!out) return fail("cannot open --out file ", outpath);

  call_t pm; call_init(&pm, {prefix}_period_work, {prefix}_period_checkout);
  call_t tf; call_init(&tf, {prefix}_T_work, {prefix}_T_checkout);
  double T; tf.arg[0] = p; tf.res[0] = &T; {prefix}_T(tf.arg, tf.res, tf.iw, tf.w, tf.mem);
#if NY > 0
  call_t yo; call_init(&yo, {prefix}_output_work, {prefix}_output_checkout);
  double y[NY];
#endif
  if (header) {{
    fprintf(out, "cycle,tau");
    for (int j = 0; j < NX; ++j) fprintf(out, ",%s", {prefix}_state_names[j]);
    for (int j = 0; j < NY; ++j) fprintf(out, ",%s", {prefix}_output_names[j]);
    fprintf(out, "\\n");
  }}
  double x1[NX], cyc;
  const int every = fault ? PC : 1;
  int status = 0;
  clock_t t0 = clock();
  for (long j = 0; j < ntr + nkeep; ++j) {{
    long c = cycle0 + j;
    cyc = (double)c;
    pm.arg[0] = x; pm.arg[1] = p; pm.arg[2] = &cyc;
    pm.arg[3] = {prefix}_exc + (size_t)(c % PC) * NSTEP * NE;
    pm.res[0] = x1;
    {prefix}_period(pm.arg, pm.res, pm.iw, pm.w, pm.mem);
    memcpy(x, x1, sizeof x);
    int finite = 1; for (int i = 0; i < NX; ++i) finite &= isfinite(x[i]);
    if (!finite) {{ fprintf(stderr, "diverged: non-finite state at the end of base cycle %ld\\n", c + 1); status = 3; break; }}
    long done = j + 1;  /* base periods since the start */
    if (done > ntr && (done - ntr) % every == 0) {{
      long cend = c + 1;
      fprintf(out, "%ld,%.17g", cend, (double)cend * T);
      for (int i = 0; i < NX; ++i) fprintf(out, ",%.17g", x[i]);
#if NY > 0
      double tau = (double)cend * T;
      yo.arg[0] = &tau; yo.arg[1] = x; yo.arg[2] = p;
      yo.arg[3] = {prefix}_exc + (size_t)(cend % PC) * NSTEP * NE + {P}_S_START_ROW;  /* s at phase 0 of the cycle */
      yo.res[0] = y;
      {prefix}_output(yo.arg, yo.res, yo.iw, yo.w, yo.mem);
      for (int i = 0; i < NY; ++i) fprintf(out, ",%.17g", y[i]);
#endif
      fprintf(out, "\\n");
    }}
  }}
  double secs = (double)(clock() - t0) / CLOCKS_PER_SEC;
  if (timing) fprintf(stderr, "%ld base periods, %.6g s, %.4g RK4 steps per second\\n", ntr + nkeep, secs,
                      secs > 0 ? (double)(ntr + nkeep) * NSTEP / secs : 0.0);
  if (outpath) fclose(out);
  return status;
}}
"""
