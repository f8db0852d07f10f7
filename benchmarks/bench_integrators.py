"""Integrator benchmark: compiled casgear RK4 against baselines of the same
equations, all measured in this run, on one core.

    python benchmarks/bench_integrators.py [--model paper-fault] [--periods 720] [--repeat 5]
    python benchmarks/bench_integrators.py --cvodes-only --cvodes [--cvodes-accuracy]

Rows of the table:

* casgear compiled   -- ``period_map(system, method="compiled")``: the CasADi
  graph generated as C (gcc -O3), excitation pre-sampled at the RK4 stage
  phases and passed as an input (no lookup in the loop);
* casgear compiled, -march=native -- the same with ``-O3 -march=native``;
* casgear compiled, aligned grid -- ``grid="aligned"``: the same number of
  steps, with step boundaries on the TVMS jumps (a different scheme, so no
  agreement figure; its accuracy is in ``--accuracy``);
* casgear + in-loop interpolant -- the same RK4 graph, but the excitation is
  looked up in the loop by CasADi ``interpolant('linear')`` (DESIGN.md's
  prototype): what pre-sampling saves;
* casgear interpreted -- ``method="rk4"`` (CasADi virtual machine);
* hand-written C     -- RK4 of the same equations in plain C (written to a
  temporary directory, gcc -O3, called through ctypes), with its own table
  lookup (linear interpolation in a table of all excitation signals);
* numba              -- the same RK4 and lookup in numba;
* scipy solve_ivp    -- RK45 (rtol 1e-8, atol 1e-10) on a numpy right-hand
  side with the same table lookup; RK4-equivalent steps = rhs evaluations / 4.

The baselines take the model's numeric matrices from the System meta
(``inverse_mass``, ``deflection_matrix``, ``dimensionless`` weights, mesh
damping from the parameters) and the excitation table from
``system.excitation.sample`` at ``2 S`` points per mesh cycle, so every RK4
stage phase falls on a table knot: the baselines integrate the same equations
with the same excitation values and must agree with casgear to rounding.
The generalized load vector is probed from the rhs (zero state, zero
stiffness).  Each rate is in steps per CPU second of this (single-threaded)
process, best and median of ``--repeat`` rounds; a round runs every method
once, so that the load of other processes on the machine hits all methods
alike.  Compile times are wall times.
"""
from __future__ import annotations

import argparse
import ctypes
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


# ---------------------------------------------------------------------------
# the model and its numeric equations
# ---------------------------------------------------------------------------

def load_system(model: str, analytic: bool):
    from casgear import load_model
    from casgear.model.planetary import AnalyticTVMS, build_planetary

    spec = load_model(model)
    if analytic:
        tv = AnalyticTVMS(3, 3e8, 3.5e8, amp_sun_planet=0.2, amp_ring_planet=0.2,
                          phase_sun_planet=[0, 1 / 3, 2 / 3], phase_ring_planet=[0.1, 0.4, 0.7],
                          period_cycles=spec.values["gears"]["teeth_sun"] if spec.has_fault else 1)
        return build_planetary(spec, tvms=tv), "analytic cosine TVMS (stand-in)"
    return build_planetary(spec), "PEM TVMS tables"


class NumericModel:
    """The planetary equations as numpy arrays (for the baselines)."""

    def __init__(self, system, p: np.ndarray, S: int):
        m = system.meta
        dl = m["dimensionless"]
        n = int(m["n_planets"])
        self.n, self.nq, self.nm, self.nx, self.ns = n, n + 1, 2 * n, system.nx, system.n_exc
        P = dict(zip(system.params, p))
        self.Minv = np.ascontiguousarray(m["inverse_mass"], dtype=float)
        self.D = np.ascontiguousarray(m["deflection_matrix"], dtype=float)
        # generalized load: the rhs at rest with zero stiffness and no STE
        acc0 = np.asarray(system.rhs(0.0, np.zeros(self.nx), p, np.zeros(self.ns))).ravel()[self.nq:]
        self.Q = np.linalg.solve(self.Minv, acc0)
        self.a = P["ste"] * np.r_[np.full(n, dl["ste_weight_sp"]), np.full(n, dl["ste_weight_rp"])]
        self.c = np.r_[np.full(n, 2 * P["zeta_sp"] * math.sqrt(P["k_mean_sp"])),
                       np.full(n, 2 * P["zeta_rp"] * math.sqrt(P["k_mean_rp"] * dl["mu_rp"]))]
        self.omega, self.b = P["omega"], P["backlash"]
        self.T = 2 * math.pi / self.omega
        # excitation table: 2 S points per cycle over the excitation period, rows = phases
        self.pc = system.period_cycles
        self.ppc = 2 * S
        phi = np.arange(self.pc * self.ppc) / self.ppc
        self.table = np.ascontiguousarray(system.excitation.sample(phi).T)  # (m, ns)
        # signal indices: k (nm), then sin_sp, cos_sp, sin_rp, cos_rp
        self.i_sin = np.r_[np.arange(2 * n, 3 * n), np.arange(4 * n, 5 * n)]
        self.i_cos = np.r_[np.arange(3 * n, 4 * n), np.arange(5 * n, 6 * n)]

    def excitation(self, phi: float) -> np.ndarray:
        m = self.table.shape[0]
        u = phi * self.ppc
        fl = math.floor(u)
        w = u - fl
        i = int(fl) % m
        j = (i + 1) % m
        return self.table[i] + w * (self.table[j] - self.table[i])

    def rhs(self, x: np.ndarray, s: np.ndarray) -> np.ndarray:
        nq = self.nq
        q, v = x[:nq], x[nq:]
        k = s[:self.nm]
        e = self.a * s[self.i_sin]
        ed = self.a * self.omega * s[self.i_cos]
        d = self.D @ q - e
        dd = self.D @ v - ed
        b = self.b
        f = np.where(d > b, d - b, np.where(d < -b, d + b, 0.0))
        F = k * f + self.c * dd
        return np.concatenate([v, self.Minv @ (self.Q - self.D.T @ F)])


# ---------------------------------------------------------------------------
# baselines
# ---------------------------------------------------------------------------

C_SOURCE = r"""
#include <math.h>
#define NQ {nq}
#define NM {nm}
#define NX {nx}
#define NS {ns}
#define NP {n}

typedef struct {{
  double Minv[NQ * NQ], D[NM * NQ], Q[NQ], a[NM], c[NM], omega, b;
  const double *table; long m; double ppc;
}} model_t;

static void excitation(const model_t *M, double phi, double *s) {{
  double u = phi * M->ppc, fl = floor(u), w = u - fl;
  long i = ((long)fl) % M->m, j;
  if (i < 0) i += M->m;
  j = (i + 1 == M->m) ? 0 : i + 1;
  const double *A = M->table + i * NS, *B = M->table + j * NS;
  for (int r = 0; r < NS; ++r) s[r] = A[r] + w * (B[r] - A[r]);
}}

static void rhs(const model_t *M, const double *x, const double *s, double *dx) {{
  double F[NM], g[NQ];
  for (int j = 0; j < NM; ++j) {{
    int is = (j < NP) ? 2 * NP + j : 4 * NP + (j - NP);   /* sin of mesh j */
    double e = M->a[j] * s[is], ed = M->a[j] * M->omega * s[is + NP];
    double d = -e, dd = -ed;
    for (int k = 0; k < NQ; ++k) {{ d += M->D[j * NQ + k] * x[k]; dd += M->D[j * NQ + k] * x[NQ + k]; }}
    double f = d > M->b ? d - M->b : (d < -M->b ? d + M->b : 0.0);
    F[j] = s[j] * f + M->c[j] * dd;
  }}
  for (int k = 0; k < NQ; ++k) {{
    double acc = M->Q[k];
    for (int j = 0; j < NM; ++j) acc -= M->D[j * NQ + k] * F[j];
    g[k] = acc;
  }}
  for (int k = 0; k < NQ; ++k) {{
    double acc = 0;
    for (int l = 0; l < NQ; ++l) acc += M->Minv[k * NQ + l] * g[l];
    dx[k] = x[NQ + k];
    dx[NQ + k] = acc;
  }}
}}

/* n_periods base periods of S steps from cycle cycle0; period-end states to out */
int rk4(const model_t *M, double *x, long n_periods, int S, long cycle0, double *out) {{
  double T = 2 * M_PI / M->omega, h = T / S, k1[NX], k2[NX], k3[NX], k4[NX], y[NX], s0[NS], sm[NS], s1[NS];
  for (long c = cycle0; c < cycle0 + n_periods; ++c) {{
    for (int k = 0; k < S; ++k) {{
      excitation(M, c + (double)k / S, s0);
      excitation(M, c + (k + 0.5) / S, sm);
      excitation(M, c + (double)(k + 1) / S, s1);
      rhs(M, x, s0, k1);
      for (int i = 0; i < NX; ++i) y[i] = x[i] + 0.5 * h * k1[i];
      rhs(M, y, sm, k2);
      for (int i = 0; i < NX; ++i) y[i] = x[i] + 0.5 * h * k2[i];
      rhs(M, y, sm, k3);
      for (int i = 0; i < NX; ++i) y[i] = x[i] + h * k3[i];
      rhs(M, y, s1, k4);
      for (int i = 0; i < NX; ++i) x[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }}
    for (int i = 0; i < NX; ++i) out[(c - cycle0) * NX + i] = x[i];
  }}
  return 0;
}}
"""


def build_c_baseline(nm: NumericModel, workdir: Path, flags: list[str]):
    """Compile the C RK4 once; returns ``runner(numeric_model) -> run(x0, n, S)``."""
    src = workdir / "rk4_baseline.c"
    src.write_text(C_SOURCE.format(nq=nm.nq, nm=nm.nm, nx=nm.nx, ns=nm.ns, n=nm.n))
    so = workdir / f"rk4_baseline{'_native' if '-march=native' in flags else ''}.so"
    cc = shutil.which(os.environ.get("CASGEAR_CC") or "gcc")
    subprocess.run([cc, *flags, "-fPIC", "-shared", str(src), "-o", str(so), "-lm"], check=True)
    lib = ctypes.CDLL(str(so))
    D = ctypes.c_double
    fields = [("Minv", D * (nm.nq * nm.nq)), ("D", D * (nm.nm * nm.nq)), ("Q", D * nm.nq), ("a", D * nm.nm),
              ("c", D * nm.nm), ("omega", D), ("b", D), ("table", ctypes.POINTER(D)), ("m", ctypes.c_long),
              ("ppc", D)]
    Model = type("Model", (ctypes.Structure,), {"_fields_": fields})
    lib.rk4.argtypes = [ctypes.POINTER(Model), ctypes.POINTER(D), ctypes.c_long, ctypes.c_int, ctypes.c_long,
                        ctypes.POINTER(D)]

    def runner(nm: NumericModel):
        mod = Model()
        mod.Minv[:] = nm.Minv.ravel().tolist()
        mod.D[:] = nm.D.ravel().tolist()
        mod.Q[:] = nm.Q.tolist()
        mod.a[:] = nm.a.tolist()
        mod.c[:] = nm.c.tolist()
        mod.omega, mod.b = nm.omega, nm.b
        mod.table = nm.table.ctypes.data_as(ctypes.POINTER(D))
        mod.m, mod.ppc = nm.table.shape[0], float(nm.ppc)

        def run(x0, n_periods, S, cycle0=0):
            x = np.array(x0, dtype=float)
            out = np.empty((n_periods, nm.nx))
            lib.rk4(ctypes.byref(mod), x.ctypes.data_as(ctypes.POINTER(D)), n_periods, S, cycle0,
                    out.ctypes.data_as(ctypes.POINTER(D)))
            return out

        run.keep = (lib, mod, nm.table)
        return run

    return runner


def build_numba_baseline(nm: NumericModel):
    """JIT the numba RK4 once; returns ``runner(numeric_model) -> run(x0, n, S)``."""
    import numba

    NQ, NM, NX, NS, NP = nm.nq, nm.nm, nm.nx, nm.ns, nm.n

    @numba.njit(cache=False)
    def excitation(phi, s, table, ppc):
        m = table.shape[0]
        u = phi * ppc
        fl = math.floor(u)
        w = u - fl
        i = int(fl) % m
        j = 0 if i + 1 == m else i + 1
        for r in range(NS):
            s[r] = table[i, r] + w * (table[j, r] - table[i, r])

    @numba.njit(cache=False)
    def rhs(x, s, dx, F, g, Minv, Dm, Q, a, c, omega, b):
        for j in range(NM):
            is_ = 2 * NP + j if j < NP else 4 * NP + (j - NP)
            e = a[j] * s[is_]
            ed = a[j] * omega * s[is_ + NP]
            d = -e
            dd = -ed
            for k in range(NQ):
                d += Dm[j, k] * x[k]
                dd += Dm[j, k] * x[NQ + k]
            f = d - b if d > b else (d + b if d < -b else 0.0)
            F[j] = s[j] * f + c[j] * dd
        for k in range(NQ):
            acc = Q[k]
            for j in range(NM):
                acc -= Dm[j, k] * F[j]
            g[k] = acc
        for k in range(NQ):
            acc = 0.0
            for l in range(NQ):
                acc += Minv[k, l] * g[l]
            dx[k] = x[NQ + k]
            dx[NQ + k] = acc

    @numba.njit(cache=False)
    def rk4(x, n_periods, S, cycle0, out, Minv, Dm, Q, a, c, omega, b, table, ppc):
        T = 2 * math.pi / omega
        h = T / S
        k1, k2, k3, k4, y = np.empty(NX), np.empty(NX), np.empty(NX), np.empty(NX), np.empty(NX)
        s0, sm, s1 = np.empty(NS), np.empty(NS), np.empty(NS)
        F, g = np.empty(NM), np.empty(NQ)
        for c_ in range(cycle0, cycle0 + n_periods):
            for k in range(S):
                excitation(c_ + k / S, s0, table, ppc)
                excitation(c_ + (k + 0.5) / S, sm, table, ppc)
                excitation(c_ + (k + 1.0) / S, s1, table, ppc)
                rhs(x, s0, k1, F, g, Minv, Dm, Q, a, c, omega, b)
                for i in range(NX):
                    y[i] = x[i] + 0.5 * h * k1[i]
                rhs(y, sm, k2, F, g, Minv, Dm, Q, a, c, omega, b)
                for i in range(NX):
                    y[i] = x[i] + 0.5 * h * k2[i]
                rhs(y, sm, k3, F, g, Minv, Dm, Q, a, c, omega, b)
                for i in range(NX):
                    y[i] = x[i] + h * k3[i]
                rhs(y, s1, k4, F, g, Minv, Dm, Q, a, c, omega, b)
                for i in range(NX):
                    x[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
            for i in range(NX):
                out[c_ - cycle0, i] = x[i]

    def runner(nm: NumericModel):
        def run(x0, n_periods, S, cycle0=0):
            x = np.array(x0, dtype=float)
            out = np.empty((n_periods, NX))
            rk4(x, n_periods, S, cycle0, out, nm.Minv, nm.D, nm.Q, nm.a, nm.c, nm.omega, nm.b, nm.table,
                float(nm.ppc))
            return out

        return run

    runner(nm)(np.zeros(NX), 1, 4)  # compile
    return runner


def scipy_baseline(nm: NumericModel, x0, n_periods: int, cycle0: int = 0):
    from scipy.integrate import solve_ivp

    T = nm.T

    def fun(t, x):
        return nm.rhs(x, nm.excitation(t / T))

    t0 = time.process_time()
    r = solve_ivp(fun, (cycle0 * T, (cycle0 + n_periods) * T), np.asarray(x0, float), method="RK45",
                  rtol=1e-8, atol=1e-10, t_eval=T * (cycle0 + np.arange(1, n_periods + 1)))
    dt = time.process_time() - t0
    return r.y.T, r.nfev, dt


# ---------------------------------------------------------------------------
# casgear with an in-loop CasADi interpolant (what pre-sampling replaces)
# ---------------------------------------------------------------------------

def casadi_interpolant_variant(system, S: int, cache: Path, lookup_mode: str = "exact"):
    """Fold over one base period with ``s = interpolant(phi)`` in the loop."""
    import casadi as ca
    from casgear.solve import compiled

    pc, ppc = system.period_cycles, 2 * S
    phi_g = np.arange(pc * ppc + 1) / ppc
    vals = system.excitation.sample(phi_g)
    interp = ca.interpolant("exc", "linear", [phi_g], vals.ravel(order="F"), {"lookup_mode": [lookup_mode]})
    f = system.rhs
    nx, npar = system.nx, system.n_params
    x, p, c, kk = ca.MX.sym("x", nx), ca.MX.sym("p", npar), ca.MX.sym("c"), ca.MX.sym("k")
    T = system.period(p)
    h = T / S
    ph = lambda off: ca.fmod(c + (kk + off) / S, pc)  # noqa: E731
    s1, s2, s3 = interp(ph(0)), interp(ph(0.5)), interp(ph(1.0))
    t0 = (c + kk / S) * T
    k1 = f(t0, x, p, s1)
    k2 = f(t0 + h / 2, x + h / 2 * k1, p, s2)
    k3 = f(t0 + h / 2, x + h / 2 * k2, p, s2)
    k4 = f(t0 + h, x + h * k3, p, s3)
    step = ca.Function("istep", [x, kk, p, c], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    fold = step.fold(S)
    X0, P, C = ca.MX.sym("x0", nx), ca.MX.sym("p", npar), ca.MX.sym("c")
    base = ca.Function("cg_ibase", [X0, P, C], [fold(X0, ca.DM(np.arange(S, dtype=float)).T, P, C)])
    path = compiled.build_library([base], cache_dir=cache, flags=("-O3",), label="interpolant variant")
    fn = compiled.load_library(path, ["ibase"])["ibase"]

    def run(x0, p_, n_periods, cycle0=0):
        out = np.empty((n_periods, nx))
        xk = np.asarray(x0, float)
        pd = ca.DM(p_)
        for j in range(n_periods):
            xk = fn(xk, pd, cycle0 + j).full().ravel()
            out[j] = xk
        return out

    return run


# ---------------------------------------------------------------------------

def best_rate(fn, steps: int, repeat: int):
    """Steps per CPU second of this process (best and median of ``repeat``):
    CPU time, not wall time, so that waiting for the CPU does not count."""
    times = []
    out = None
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        times.append(time.process_time() - t0)
    return steps / min(times), steps / float(np.median(times)), out


def ablation(system, S: int, n: int, repeat: int, cache: Path) -> None:
    """What each code-generation choice is worth: step-loop invariants hoisted
    or not, CasADi's libm fmax/fmin or inline ternaries."""
    from casgear.solve import compiled, static_state
    from casgear.solve.rk4 import FUNCTION_NAMES, PeriodMap, build_functions, excitation_samples

    p = system.defaults
    x0 = static_state(system, p)
    E = excitation_samples(system, S)
    print(f"\nablation ({n} base periods, best of {repeat}, steps per CPU second):")
    print("| hoisted invariants | inline fmax/fmin | steps/s (best) | median | C source kB |")
    print("|---|---|---|---|---|")
    maps = {}
    for hoist, inline in ((False, False), (False, True), (True, False), (True, True)):
        fns = build_functions(system, S, hoist=hoist)
        src = compiled.generate_source([fns[k] for k in FUNCTION_NAMES], inline_minmax=inline)
        path = compiled.build_library([fns[k] for k in FUNCTION_NAMES], cache_dir=cache, flags=("-O3",),
                                      source=src, label=f"ablation hoist={hoist} inline={inline}")
        maps[hoist, inline] = (PeriodMap(system, S, "compiled", compiled.load_library(path, FUNCTION_NAMES), path,
                                         E, 72 if system.period_cycles == 18 else 64, system.nx), len(src))
    times = {k: [] for k in maps}
    for _ in range(repeat):  # interleaved rounds
        for k, (pm, _) in maps.items():
            t0 = time.process_time()
            pm.advance(x0, p, n)
            times[k].append(time.process_time() - t0)
    for (hoist, inline), (pm, nsrc) in maps.items():
        t = times[hoist, inline]
        print(f"| {'yes' if hoist else 'no'} | {'yes' if inline else 'no'} | {n * S / min(t):.3e} | "
              f"{n * S / float(np.median(t)):.3e} | {nsrc / 1e3:.0f} |")


def accuracy(system, omega: float, Ss: list[int], cache: Path, grids=("uniform", "aligned")) -> None:
    """RK4 at several S, on the uniform and the jump-aligned grid, against
    CVODES on a periodic regime of the model (Poincaré point at the fault
    section)."""
    from casgear.solve import CvodesMap, period_map, simulate

    p = system.p(omega=omega)
    pc = system.period_cycles
    S0 = 2048
    pm = period_map(system, method="compiled", cache_dir=cache, steps_per_period=S0, grid="aligned")
    s = simulate(system, p, samples=2, transient=60 * pc, section="fault", integrator=pm)
    xs, c0 = s.samples[-1], int(s.cycles[-1])
    print(f"\naccuracy at omega = {omega:g}: aligned RK4 orbit at S = {S0} repeats to "
          f"{np.abs(s.samples[-1] - s.samples[0]).max():.1e} over {s.samples.shape[0]} fault periods")
    t0 = time.perf_counter()
    Xc, status, msg = CvodesMap(system, rtol=1e-10, atol=1e-12).run(xs, p, 2 * pc, cycle0=c0)
    xc = Xc[-1]
    print(f"CVODES (rtol 1e-10, atol 1e-12, exact excitation) from that point, 2 fault periods: "
          f"{status} {msg} in {time.perf_counter() - t0:.0f} s; its orbit repeats to {np.abs(Xc[-1] - Xc[pc - 1]).max():.1e}")
    print("| S | grid | max abs diff to CVODES | max rel diff | s per fault period |")
    print("|---|---|---|---|---|")
    for S in Ss:
        for grid in grids:
            pmS = period_map(system, method="compiled", steps_per_period=S, cache_dir=cache, grid=grid)
            t0 = time.process_time()
            X = pmS.advance(xs, p, 20 * pc, cycle0=c0)  # 20 fault periods onto the S orbit
            dt = (time.process_time() - t0) / 20
            d = np.abs(X[-1] - xc).max()
            print(f"| {S} | {grid} | {d:.2e} | {d / np.abs(xc).max():.1e} | {dt:.3f} |", flush=True)


def deadzone_events(system):
    """``g = d^2 - b^2`` of every mesh deflection (the dte outputs): its sign
    changes are the contact changes d = +-b of the dead zone."""
    import casadi as ca
    tau, x = ca.SX.sym("tau"), ca.SX.sym("x", system.nx)
    p, s = ca.SX.sym("p", system.n_params), ca.SX.sym("s", system.n_exc)
    n = int(system.meta["n_planets"])
    d = system.outputs(tau, x, p, s)[:2 * n]
    b = p[system.param_index("backlash")]
    return ca.Function("deadzone", [tau, x, p, s], [d ** 2 - b ** 2])


def cvodes_speed(system, S: int, repeat: int, cache: Path, old_periods: int = 1) -> None:
    """CVODES on the compiled path against the compiled RK4 and the old
    callback path, time per mesh period (CPU seconds of this process), over
    18 and 36 periods from the static state at the defaults."""
    import casadi as ca
    from casgear.solve import CvodesMap, period_map, static_state
    from casgear.solve.cvodes import dae_function

    p = system.defaults
    x0 = static_state(system, p)
    print(f"\nCVODES (rtol 1e-10, atol 1e-12, the defaults) at the defaults "
          f"({', '.join(f'{k}={v:g}' for k, v in zip(system.params[:2], p[:2]))}), "
          f"{system.excitation.breakpoints().size if system.excitation.breakpoints() is not None else 0} "
          f"breakpoints per {system.period_cycles} periods")
    t0 = time.perf_counter()
    cv = CvodesMap(system, cache_dir=cache)
    t_cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    CvodesMap(system, cache_dir=cache)
    t_hit = time.perf_counter() - t0
    print(f"compiled CVODES library (rhs + Jacobian + forward derivative): cold build {t_cold:.1f} s, "
          f"from the cache {t_hit:.3f} s; C source {cv.library_path.with_suffix('.c').stat().st_size / 1e3:.0f} kB")
    variants = [
        ("compiled, Adams (default)", CvodesMap(system, cache_dir=cache)),
        ("compiled, BDF + compiled Jacobian", CvodesMap(system, cache_dir=cache, multistep="bdf")),
        ("compiled, Adams, no restarts", CvodesMap(system, cache_dir=cache, restart=False)),
        ("compiled, BDF, no restarts", CvodesMap(system, cache_dir=cache, restart=False, multistep="bdf")),
    ]
    pm = period_map(system, steps_per_period=S, method="compiled", cache_dir=cache)
    rows = {}
    for n in (18, 36):
        for name, m in variants:
            m.run(x0, p, n)  # builds the integrator of this grid (timed separately below)
        t_rk, t_cv = [], {name: [] for name, _ in variants}
        for _ in range(repeat):  # interleaved rounds
            t0 = time.process_time()
            pm.advance(x0, p, n)
            t_rk.append(time.process_time() - t0)
            for name, m in variants:
                m.stats = dict.fromkeys(m.stats, 0)
                t0 = time.process_time()
                X, status, msg = m.run(x0, p, n)
                t_cv[name].append(time.process_time() - t0)
                if status != "ok":
                    print(f"  {name}: {status} {msg}")
        rows[n] = (min(t_rk) / n, {name: (min(t) / n, m.stats["rhs_evaluations"] / n, m.stats["jacobian_evaluations"] / n,
                                          m.stats["restarts"] / n) for (name, m), t in zip(variants, t_cv.values())})
    # the old path: the callback to excitation.sample (BDF), a few periods only
    old = CvodesMap(system, excitation="exact")
    t0 = time.process_time()
    _, status, msg = old.run(x0, p, old_periods)
    t_old = (time.process_time() - t0) / old_periods
    t0 = time.perf_counter()
    CvodesMap(system, cache_dir=cache).run(x0, p, 5)  # fresh map: library from the cache + integrator build
    t_first = time.perf_counter() - t0
    print(f"old path (excitation='exact', callback, BDF): {t_old:.2f} s per period ({old_periods} periods, {status})")
    print(f"a fresh CvodesMap and its first 5 periods (library from the cache, integrator built): {t_first:.2f} s wall")
    print("| variant | periods | ms per period | vs RK4 S=%d | speed-up vs old path | rhs evals / period | "
          "Jacobians / period | restarts / period |" % S)
    print("|---|---|---|---|---|---|---|---|")
    for n, (trk, d) in rows.items():
        print(f"| compiled RK4, S = {S} | {n} | {trk * 1e3:.3f} | 1 | {t_old / trk:.0f} | {4 * S} | - | - |")
        for name, (t, nf, nj, nr) in d.items():
            print(f"| CVODES {name} | {n} | {t * 1e3:.2f} | {t / trk:.0f} | {t_old / t:.0f} | {nf:.0f} | {nj:.1f} | {nr:.2f} |")
    # CasADi's event support at the dead-zone contact changes d = +-b
    ev = deadzone_events(system)
    for ms in ("adams", "bdf"):
        dae = dae_function(system, select=True, events=ev)
        grid, sel, _ = cv._call_grid(0.0, np.arange(1.0, 3.0))
        opts = {"abstol": 1e-12, "reltol": 1e-10, "linear_multistep_method": ms, "max_events": 10 ** 9,
                "max_event_iter": 20, "event_tol": 1e-10}
        if ms == "adams":
            opts["nonlinear_solver_iteration"] = "functional"
        import contextlib
        import io
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
            I = ca.integrator("events", "cvodes", dae, 0.0, grid, opts)
        t0 = time.process_time()
        try:
            I(x0=x0, p=np.r_[p, 0.0], u=sel[None, :])
            res = f"ok in {time.process_time() - t0:.2f} s for 2 periods"
        except RuntimeError as exc:
            flag = next((w for w in str(exc).replace('"', " ").split() if w.startswith("CV_")), str(exc)[-80:])
            res = f"fails after {time.process_time() - t0:.2f} s: {flag}"
        print(f"dead-zone events (g = d^2 - b^2 per mesh, CasADi event support, {ms}, SX interpreted): {res}")


def cvodes_accuracy(system, omega: float, Ss: list[int], cache: Path) -> None:
    """CVODES on the compiled path (Chebyshev TVMS) at rtol 1e-10 and 1e-13,
    and the callback path (the splines of sample, what RK4 samples), against
    RK4 on the aligned grid at increasing S, on a periodic regime (Poincaré
    point at the fault section)."""
    from casgear.solve import CvodesMap, period_map, simulate

    p = system.p(omega=omega)
    pc = system.period_cycles
    pm = period_map(system, method="compiled", cache_dir=cache, steps_per_period=2048, grid="aligned")
    s = simulate(system, p=p, periods=2 * pc, discard=60 * pc, section="fault", period_map=pm)
    xs, c0 = s.samples[-1], int(s.cycle_samples[-1])
    print(f"\nCVODES accuracy at omega = {omega:g} (periodic with the fault period), start: aligned RK4 orbit at "
          f"S = 2048; |x| up to {np.abs(xs).max():.2f}; each CVODES run 2 fault periods, each RK4 run 20 fault periods")
    refs = {}
    for label, kw in (("compiled Adams rtol 1e-13", dict(rtol=1e-13, atol=1e-15)),
                      ("compiled BDF rtol 1e-13", dict(rtol=1e-13, atol=1e-15, multistep="bdf")),
                      ("compiled Adams rtol 1e-10 (default)", dict()),
                      ("compiled BDF rtol 1e-10", dict(multistep="bdf")),
                      ("callback (sample) BDF rtol 1e-10", dict(excitation="exact"))):
        cv = CvodesMap(system, cache_dir=cache, **kw)
        t0 = time.process_time()
        X, status, msg = cv.run(xs, p, 2 * pc, cycle0=c0)
        dt = (time.process_time() - t0) / (2 * pc)
        refs[label] = X[-1]
        print(f"  {label}: {status} {msg} {dt * 1e3:.1f} ms per period; orbit repeats to "
              f"{np.abs(X[-1] - X[pc - 1]).max():.1e}", flush=True)
    r13 = refs["compiled Adams rtol 1e-13"]
    for k, v in refs.items():
        print(f"  |{k} - compiled Adams rtol 1e-13| = {np.abs(v - r13).max():.2e}")
    cols = ["compiled Adams rtol 1e-13", "compiled Adams rtol 1e-10 (default)", "callback (sample) BDF rtol 1e-10"]
    print("| S | grid | " + " | ".join(f"max abs diff to {c}" for c in cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for S in Ss:
        for grid in ("aligned", "uniform") if S <= 1024 else ("aligned",):
            pmS = period_map(system, method="compiled", steps_per_period=S, cache_dir=cache, grid=grid)
            X = pmS.advance(xs, p, 20 * pc, cycle0=c0)
            print(f"| {S} | {grid} | " + " | ".join(f"{np.abs(X[-1] - refs[c]).max():.2e}" for c in cols) + " |",
                  flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="paper-fault")
    ap.add_argument("--periods", type=int, default=720, help="base periods per timed run (default 720)")
    ap.add_argument("--steps-per-period", type=int, default=256)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scipy-periods", type=int, default=3)
    ap.add_argument("--periodic-omega", type=float, default=0.5,
                    help="omega of the periodic regime used for the long agreement check (default 0.5)")
    ap.add_argument("--analytic", action="store_true", help="cosine TVMS stand-in instead of the PEM tables")
    ap.add_argument("--ablation", action="store_true", help="also measure the code-generation choices")
    ap.add_argument("--accuracy", action="store_true",
                    help="also compare RK4 (uniform and aligned grids) at S = 64 .. 32768 with CVODES on a "
                         "periodic regime (minutes)")
    ap.add_argument("--cvodes", action="store_true",
                    help="also time CVODES (compiled excitation path, variants, old callback path) against the "
                         "compiled RK4 over 18 and 36 periods at the defaults, and try CasADi's dead-zone events")
    ap.add_argument("--cvodes-only", action="store_true", help="only the --cvodes part (skip the RK4 table)")
    ap.add_argument("--cvodes-accuracy", action="store_true",
                    help="also compare CVODES (compiled and callback) with RK4 grid='aligned' at S = 64 .. 16384 "
                         "on a periodic regime (minutes)")
    ap.add_argument("--old-periods", type=int, default=1,
                    help="periods integrated on the old callback path in --cvodes (2.3 s each; default 1)")
    args = ap.parse_args(argv)

    import casadi as ca
    from casgear.solve import period_map, static_state

    S, n = args.steps_per_period, args.periods
    try:
        system, tvms_kind = load_system(args.model, args.analytic)
    except Exception as exc:  # noqa: BLE001 - the stiffness layer may be missing in a partial checkout
        print(f"note: cannot build {args.model} with its PEM TVMS ({exc}); using the analytic stand-in")
        system, tvms_kind = load_system(args.model, True)
    p = system.defaults
    x0 = static_state(system, p)
    print(f"model {args.model}: {system.name}, {system.nx} states, {system.n_exc} excitation signals, "
          f"period_cycles {system.period_cycles}, {tvms_kind}")
    print(f"parameters: " + ", ".join(f"{k}={v:g}" for k, v in zip(system.params, p)))
    print(f"S = {S} steps per base period; timed runs of {n} base periods ({n * S} steps), best of {args.repeat}")
    print(f"casadi {ca.__version__}, python {sys.version.split()[0]}, one core")
    steps = n * S
    rows = []
    if args.cvodes_only:
        with tempfile.TemporaryDirectory(prefix="casgear-bench-") as tmp:
            if args.cvodes:
                cvodes_speed(system, S, args.repeat, Path(tmp), args.old_periods)
            if args.cvodes_accuracy:
                cvodes_accuracy(system, args.periodic_omega, [64, 128, 256, 512, 1024, 2048, 4096, 8192, 16384],
                                Path(tmp))
        return 0

    with tempfile.TemporaryDirectory(prefix="casgear-bench-") as tmp:
        tmp = Path(tmp)
        # --- compile times: cold (empty cache) and cache hit
        t0 = time.perf_counter()
        pm = period_map(system, steps_per_period=S, method="compiled", cache_dir=tmp / "cache", flags=("-O3",))
        t_cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        pm_hit = period_map(system, steps_per_period=S, method="compiled", cache_dir=tmp / "cache", flags=("-O3",))
        t_hit = time.perf_counter() - t0
        assert pm_hit.library_path == pm.library_path
        src_kb = pm.library_path.with_suffix(".c").stat().st_size / 1e3
        t0 = time.perf_counter()
        pmn = period_map(system, steps_per_period=S, method="compiled", cache_dir=tmp / "cache",
                         flags=("-O3", "-march=native"))
        t_cold_native = time.perf_counter() - t0
        pmi = period_map(system, steps_per_period=S, method="rk4")
        t0 = time.perf_counter()
        pma = period_map(system, steps_per_period=S, method="compiled", cache_dir=tmp / "cache", flags=("-O3",),
                         grid="aligned")
        t_cold_aligned = time.perf_counter() - t0

        ref = pm.advance(x0, p, n)
        nmod = NumericModel(system, p, S)
        c_runner = build_c_baseline(nmod, tmp, ["-O3"])
        c_runner_n = build_c_baseline(nmod, tmp, ["-O3", "-march=native"])
        t0 = time.perf_counter()
        nb_runner = build_numba_baseline(nmod)
        t_numba = time.perf_counter() - t0
        c_run, c_run_n, nb_run = c_runner(nmod), c_runner_n(nmod), nb_runner(nmod)
        t0 = time.perf_counter()
        iv_run = casadi_interpolant_variant(system, S, tmp / "cache")
        t_iv = time.perf_counter() - t0

        # agreement, (a) over a short horizon at the benchmark point (chaotic at the defaults:
        # rounding differences grow there, so long runs cannot agree), (b) over the full run
        # length on a periodic regime
        p_per = system.p(omega=args.periodic_omega)
        x_per = static_state(system, p_per)
        nmod_per = NumericModel(system, p_per, S)
        n_short = 4
        ref_short = ref[:n_short]
        ref_per = pm.advance(x_per, p_per, n)
        scale = np.max(np.abs(ref_short))
        scale_per = np.max(np.abs(ref_per))

        def rel(a, b, sc):
            return float(np.max(np.abs(np.asarray(a) - b)) / sc)

        agree = {
            "casgear compiled (-O3)": (0.0, 0.0),
            "casgear compiled (-O3 -march=native)": (rel(pmn.advance(x0, p, n_short), ref_short, scale),
                                                     rel(pmn.advance(x_per, p_per, n), ref_per, scale_per)),
            "hand-written C (-O3)": (rel(c_run(x0, n_short, S), ref_short, scale),
                                     rel(c_runner(nmod_per)(x_per, n, S), ref_per, scale_per)),
            "hand-written C (-O3 -march=native)": (rel(c_run_n(x0, n_short, S), ref_short, scale),
                                                   rel(c_runner_n(nmod_per)(x_per, n, S), ref_per, scale_per)),
            "numba": (rel(nb_run(x0, n_short, S), ref_short, scale),
                      rel(nb_runner(nmod_per)(x_per, n, S), ref_per, scale_per)),
            "casgear + in-loop CasADi interpolant": (rel(iv_run(x0, p, n_short), ref_short, scale), float("nan")),
            "casgear interpreted (method='rk4')": (rel(pmi.advance(x0, p, n_short), ref_short, scale),
                                                   float("nan")),
            "casgear compiled, aligned grid": (float("nan"), float("nan")),
        }

        cases = [
            ("casgear compiled (-O3)", lambda: pm.advance(x0, p, n), steps, "pre-sampled stage excitation"),
            ("casgear compiled (-O3 -march=native)", lambda: pmn.advance(x0, p, n), steps, ""),
            ("casgear compiled, aligned grid", lambda: pma.advance(x0, p, n), steps,
             "grid='aligned': steps on the TVMS jumps"),
            ("hand-written C (-O3)", lambda: c_run(x0, n, S), steps, "own table lookup"),
            ("hand-written C (-O3 -march=native)", lambda: c_run_n(x0, n, S), steps, "own table lookup"),
            ("numba", lambda: nb_run(x0, n, S), steps, "own table lookup"),
            ("casgear + in-loop CasADi interpolant", lambda: iv_run(x0, p, max(1, n // 4)), max(1, n // 4) * S,
             "interpolant('linear', exact) per stage"),
            ("casgear interpreted (method='rk4')", lambda: pmi.advance(x0, p, max(1, n // 40)),
             max(1, n // 40) * S, ""),
        ]
        # rounds: every method once per round, so machine noise hits all alike
        times = {name: [] for name, *_ in cases}
        for _ in range(args.repeat):
            for name, fn, _st, _nt in cases:
                t0 = time.process_time()
                fn()
                times[name].append(time.process_time() - t0)
        for name, _fn, st, note in cases:
            rows.append((name, st / min(times[name]), st / float(np.median(times[name])), *agree[name], note))
        # scipy: one run (slow), rate = rhs evaluations / 4 per second
        ns_ = args.scipy_periods
        Y, nfev, dt = scipy_baseline(nmod, x0, ns_)
        rows.append(("scipy solve_ivp RK45 (rtol 1e-8)", nfev / 4 / dt, nfev / 4 / dt,
                     rel(Y[:n_short], ref[:min(ns_, n_short)], scale), float("nan"),
                     f"{nfev} rhs evaluations / 4, {ns_} periods"))

    c_best = next(r[1] for r in rows if r[0] == "hand-written C (-O3)")
    sp_best = rows[-1][1]
    print()
    print(f"| {'method':<38} | {'steps/s (best)':>14} | {'median':>10} | {'vs C':>5} | {'vs scipy':>8} | "
          f"{'diff, 4 periods':>15} | {'diff, periodic':>14} | note |")
    print(f"|{'-' * 40}|{'-' * 16}|{'-' * 12}|{'-' * 7}|{'-' * 10}|{'-' * 17}|{'-' * 16}|------|")
    for name, best, med, d_short, d_per, note in rows:
        print(f"| {name:<38} | {best:14.3e} | {med:10.3e} | {best / c_best:5.2f} | {best / sp_best:8.0f} | "
              f"{d_short:15.1e} | {d_per:14.1e} | {note} |")
    print()
    print(f"diff = max |x - x_casgear| / max |x_casgear| over the period-end states: 'diff, 4 periods' at the "
          f"benchmark point; 'diff, periodic' over {n} periods at omega = {args.periodic_omega:g} (periodic)")
    print(f"code generation + compilation, cold (-O3): {t_cold:.2f} s   (C source {src_kb:.0f} kB)")
    print(f"code generation + compilation, cold (-O3 -march=native): {t_cold_native:.2f} s")
    print(f"code generation + compilation, cold (-O3, grid='aligned'): {t_cold_aligned:.2f} s")
    print(f"period_map(..., method='compiled') from the cache: {t_hit:.3f} s")
    print(f"numba JIT compile: {t_numba:.2f} s; interpolant variant build: {t_iv:.2f} s")
    cg = rows[0][1]
    ok_c = cg >= c_best
    ok_sp = cg >= 200 * sp_best
    print(f"target: compiled >= hand-written C: {'yes' if ok_c else 'NO'} ({cg / c_best:.2f}x); "
          f">= 200x scipy: {'yes' if ok_sp else 'NO'} ({cg / sp_best:.0f}x); "
          f"cold build < 15 s: {'yes' if t_cold < 15 else 'NO'}; cache < 0.5 s: {'yes' if t_hit < 0.5 else 'NO'}")
    bad = [r[0] for r in rows if not r[0].startswith("scipy") and "aligned" not in r[0]
           and not (r[3] < 1e-9 and not (r[4] >= 1e-9))]
    if bad:
        print(f"WARNING: baselines disagree with casgear beyond 1e-9: {bad}")
    if args.ablation:
        with tempfile.TemporaryDirectory(prefix="casgear-bench-") as tmp:
            ablation(system, S, n, args.repeat, Path(tmp))
    if args.accuracy:
        with tempfile.TemporaryDirectory(prefix="casgear-bench-") as tmp:
            accuracy(system, args.periodic_omega, [64, 128, 256, 512, 1024, 2048, 4096, 8192, 16384, 32768],
                     Path(tmp))
    if args.cvodes or args.cvodes_accuracy:
        with tempfile.TemporaryDirectory(prefix="casgear-bench-") as tmp:
            if args.cvodes:
                cvodes_speed(system, S, args.repeat, Path(tmp), args.old_periods)
            if args.cvodes_accuracy:
                cvodes_accuracy(system, args.periodic_omega, [64, 128, 256, 512, 1024, 2048, 4096, 8192, 16384],
                                Path(tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
