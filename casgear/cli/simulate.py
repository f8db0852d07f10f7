"""``casgear simulate``: one long run (or a health/fault pair), its data and figures.

Writes into ``--out DIR`` (every file under a temporary name, then
``os.replace``: nothing on disk is ever half-written)::

    <model>.timeseries.parquet   kept trajectory on the RK4 grid: tau, cycle
                                 (tau / T), states, outputs, <signal>_rate
    <model>.poincare.csv         the Poincaré samples (section mesh or fault)
    run.json                     versions, model hashes, solver settings,
                                 status, final state and cycle (--continue)
    time_history.png, phase_portrait.png, poincare_map.png, spectrum.png,
    overview.png                 one panel per model, side by side

The plotted signal defaults to ``dte_sp1``, the dimensionless sun-planet
dynamic transmission error of planet 1 (the paper's output); its rate
(``<signal>_rate``, the phase portrait's ordinate) comes from the chain rule
through the model's equations, not from finite differences of the samples.
"""
from __future__ import annotations

import dataclasses

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from casgear import __version__
from casgear.cli.main import add_model_args
from casgear.errors import StaticStateError
from casgear.spec import ModelSpec, SpecError, load_model

DEFAULT_SIGNAL = "dte_sp1"
#: Base periods per solver call: progress granularity (rounded to whole excitation periods).
CHUNK_PERIODS = 360

EPILOG = """\
examples:
  casgear simulate paper-health paper-fault --omega 0.5 --backlash 2 --out runs/om0.5
  casgear simulate paper-fault --omega 1.0 --backlash 2 --section fault --periods 1800 --out runs/f1
  casgear simulate paper-fault --continue runs/f1 --periods 900 --out runs/f1b
  casgear simulate models/my.toml --set mesh.damping_ratio_sun_planet=0.08 --out runs/z08

Initial state: the static deflection at rest (default), --x0, or the final
state and cycle of a previous run (--continue DIR; Omega and b default to
that run's, the transient to 0, and the excitation phase carries on).

Poincaré sections are stroboscopic: every mesh period T = 2 pi/Omega
("mesh"), or every excitation period ("fault": z_s mesh periods with a
chipped sun tooth).  "period-n" in the summary says which period it counts.

Exit status: 0 ok; 1 the run diverged or the solver failed (status and
message in run.json); 2 bad input.
"""


# --------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------

def register(sub) -> None:
    p = sub.add_parser(
        "simulate", help="simulate one model (or health and fault side by side): data, Poincaré samples, figures",
        description="Integrate the dimensionless planetary model at one (Omega, b), keep the steady part\n"
                    "and write the time history (parquet), the Poincaré samples (CSV), run.json and the\n"
                    "figures: time history, phase portrait with Poincaré points, Poincaré map, amplitude\n"
                    "spectrum with mesh/fault markers and labelled sidebands.  Give two models (health and\n"
                    "fault) to draw them side by side.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_model_args(p, nargs="+")
    for a in p._actions:  # the shared MODEL argument: say that a second one is welcome
        if a.dest == "model":
            a.help = ("model file (models/*.toml) or bundled name, e.g. paper-fault; give a second one "
                      "(e.g. paper-health paper-fault) to draw both side by side")
    p.usage = ("casgear simulate MODEL [MODEL2] [--omega W] [--backlash B] [--periods P] [--discard D]\n"
               "       [--steps-per-period S] [--method {rk4,cvodes,compiled}] [--section {mesh,fault}]\n"
               "       [--x0 V1,V2,... | --continue RUN_DIR] [--signal NAME] [--set SECTION.KEY=VALUE] --out DIR")
    g = p.add_argument_group("operating point")
    g.add_argument("--omega", type=float, metavar="W",
                   help="dimensionless mesh frequency Omega = w_m/w_n (default: the model file's dynamics.omega)")
    g.add_argument("--backlash", type=float, metavar="B",
                   help="dimensionless backlash half-width b = b_real/b_c (default: dynamics.backlash)")
    g = p.add_argument_group("integration")
    g.add_argument("--periods", type=int, default=None, metavar="P",
                   help="mesh periods kept after the transient (default 360 = 20 fault periods of z_s = 18)")
    g.add_argument("--discard", type=int, default=None, metavar="D",
                   help="transient mesh periods integrated and dropped (default 500; 0 with --continue)")
    g.add_argument("--steps-per-period", type=int, default=256, metavar="S",
                   help="RK4 steps per mesh period (default 256); also the output grid")
    g.add_argument("--method", choices=("rk4", "cvodes", "compiled"), default="compiled",
                   help="compiled: generated C RK4, cached (default; falls back to rk4 without a compiler); "
                        "rk4: the same RK4 interpreted; cvodes: adaptive SUNDIALS CVODES for accuracy checks")
    g.add_argument("--rtol", type=float, default=1e-10, help="CVODES relative tolerance (default 1e-10)")
    g.add_argument("--atol", type=float, default=1e-12, help="CVODES absolute tolerance (default 1e-12)")
    g.add_argument("--section", choices=("mesh", "fault"), default="mesh",
                   help="Poincaré section: every mesh period (default) or every excitation (fault) period")
    ic = g.add_mutually_exclusive_group()
    ic.add_argument("--x0", metavar="V1,V2,...",
                    help="initial state (comma separated, one value per state; default: static deflection)")
    ic.add_argument("--continue", dest="continue_dir", metavar="RUN_DIR",
                    help="start from the final state and cycle recorded in RUN_DIR/run.json")
    g = p.add_argument_group("output")
    g.add_argument("--out", metavar="DIR", required=True, help="output directory (created)")
    g.add_argument("--signal", default=DEFAULT_SIGNAL, metavar="NAME",
                   help="output or state to plot (default dte_sp1: sun-planet DTE of planet 1, over b_c)")
    g.add_argument("--window", default="hann", choices=("hann", "rect", "hamming", "blackman", "flattop"),
                   help="FFT window of the spectrum (default hann)")
    g.add_argument("--plot-periods", type=float, default=None, metavar="N",
                   help="mesh periods shown in the time history (default: 2 excitation periods, at least 20)")
    g.add_argument("--no-figures", action="store_true", help="write data and run.json only")
    p.set_defaults(func=run)


# --------------------------------------------------------------------------------------
# atomic file writing
# --------------------------------------------------------------------------------------

def _atomic(path: Path, write) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _write_json(path: Path, obj: Any) -> Path:
    def w(tmp):
        with open(tmp, "w") as fh:
            json.dump(obj, fh, indent=2, default=_json_default)
            fh.write("\n")
    return _atomic(path, w)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    return str(o)


# --------------------------------------------------------------------------------------
# one run
# --------------------------------------------------------------------------------------

@dataclass
class Run:
    """Setup and results of one model's run."""

    spec: ModelSpec
    system: Any
    label: str
    p: np.ndarray
    x0: np.ndarray
    x0_source: str
    cycle0: int
    status: str = "ok"
    message: str = ""
    method: str = ""
    tau_s: np.ndarray | None = None
    samples: np.ndarray | None = None
    tau: np.ndarray | None = None
    X: np.ndarray | None = None
    x_final: np.ndarray | None = None
    cycle_final: int = 0
    elapsed: float = 0.0
    files: dict = field(default_factory=dict)
    period_text: str = ""
    period_n: int | None = None
    y: np.ndarray | None = None          # the signal on the dense grid, its rate, at the samples
    ydot: np.ndarray | None = None
    y_p: np.ndarray | None = None
    ydot_p: np.ndarray | None = None


def _parse_x0(text: str, system) -> np.ndarray:
    try:
        vals = np.array([float(v) for v in text.replace(" ", "").split(",") if v != ""])
    except ValueError:
        raise SpecError(f"--x0 {text!r}: must be {system.nx} comma-separated numbers "
                        f"({', '.join(system.states)})") from None
    if vals.size != system.nx or not np.all(np.isfinite(vals)):
        raise SpecError(f"--x0 {text!r}: {vals.size} values, must be {system.nx} finite numbers "
                        f"({', '.join(system.states)})")
    return vals


def _read_previous(run_dir: str) -> dict:
    path = Path(run_dir) / "run.json"
    if not path.is_file():
        raise SpecError(f"--continue {run_dir}: no run.json there (give the --out directory of a previous simulate)")
    try:
        prev = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise SpecError(f"--continue {run_dir}: run.json is not valid JSON ({exc})") from None
    if not prev.get("runs"):
        raise SpecError(f"--continue {run_dir}: run.json records no runs")
    return prev


def _labels(specs: list[ModelSpec]) -> list[str]:
    names = [s.name for s in specs]
    if len(set(names)) < len(names):
        return [f"{n}-{i + 1}" for i, n in enumerate(names)]
    return names


def _integrate(run: Run, args, pm, bar) -> None:
    """Advance the transient and the kept part in chunks (progress bar),
    collecting the samples and the dense kept trajectory."""
    from casgear.solve import simulate

    system = run.system
    pc = system.period_cycles
    chunk = max(pc, (CHUNK_PERIODS // pc) * pc)
    from casgear.solve import CVODES

    integ = pm if pm is not None else CVODES(rtol=args.rtol, atol=args.atol, dense_points=args.steps_per_period)
    x, c = run.x0, run.cycle0
    t0 = time.perf_counter()

    def call(n, dense, section):
        sol = simulate(system, run.p, x0=x, cycle0=c, transient=0, samples=n, section="mesh", dense=dense,
                       integrator=integ)
        if section == "fault":  # the kept samples at the excitation period's phase
            sel = sol.cycles % pc == 0
            sol = dataclasses.replace(sol, samples=sol.samples[sel], cycles=sol.cycles[sel],
                                      tau_samples=sol.tau_samples[sel])
        return sol

    left = args.discard
    while left > 0:
        n = min(chunk, left)
        sol = call(n, False, "mesh")
        run.method = sol.method
        if sol.status != "ok":
            run.status, run.message = sol.status, _message(sol, c, "transient")
            run.x_final, run.cycle_final = sol.x_final, sol.cycle_final
            run.elapsed = time.perf_counter() - t0
            return
        x, c = np.asarray(sol.x_final, dtype=float), int(sol.cycle_final)
        left -= n
        bar.update(n)
    taus, Ss, ts, Xs = [], [], [], []
    left = args.periods
    while left > 0:
        n = min(chunk, left)
        sol = call(n, True, args.section)
        run.method = sol.method
        if sol.tau_samples is not None and len(sol.tau_samples):
            taus.append(np.asarray(sol.tau_samples, float))
            Ss.append(np.asarray(sol.samples, float))
        if sol.tau is not None and len(sol.tau):
            t, X = np.asarray(sol.tau, float), np.asarray(sol.X, float)
            if ts and abs(t[0] - ts[-1][-1]) <= 1e-9 * max(1.0, abs(t[0])):
                t, X = t[1:], X[1:]  # each chunk repeats its start point
            ts.append(t)
            Xs.append(X)
        x, c = np.asarray(sol.x_final, dtype=float), int(sol.cycle_final)
        left -= n
        bar.update(n)
        if sol.status != "ok":
            run.status, run.message = sol.status, _message(sol, c - n, "kept part")
            break
    nx = system.nx
    run.tau_s = np.concatenate(taus) if taus else np.zeros(0)
    run.samples = np.concatenate(Ss) if Ss else np.zeros((0, nx))
    run.tau = np.concatenate(ts) if ts else np.zeros(0)
    run.X = np.concatenate(Xs) if Xs else np.zeros((0, nx))
    run.x_final, run.cycle_final = x, c
    run.elapsed = time.perf_counter() - t0


def _message(sol, c_start: int, where: str) -> str:
    """The solver's message in the run's own terms (absolute base cycles),
    not those of the chunk that failed."""
    if sol.status != "diverged":
        return sol.message
    T = float(sol.period)
    bad_at = None
    if sol.X is not None and len(sol.X):
        bad = ~np.all(np.isfinite(sol.X), axis=1)
        if bad.any():
            bad_at = int(np.ceil(sol.tau[int(np.argmax(bad))] / T - 1e-9))
    if bad_at is None and len(sol.samples):
        bad = ~np.all(np.isfinite(sol.samples), axis=1)
        if bad.any():
            bad_at = int(sol.cycles[int(np.argmax(bad))])
    if bad_at is None:
        bad_at = sol.cycle_final
    return (f"state non-finite (NaN or overflow) in the {where}, by the end of base cycle {bad_at} "
            f"(tau = {bad_at * T:.6g}); try more --steps-per-period or check the parameters")


# --------------------------------------------------------------------------------------
# analysis helpers
# --------------------------------------------------------------------------------------

def period_guess(samples: np.ndarray, *, rtol: float = 1e-6, max_n: int | None = None) -> int | None:
    """Smallest n with ``samples[j + n] == samples[j]`` (to ``rtol`` times the
    attractor's size) over the last samples, or None (quasi-periodic, chaotic,
    or a longer period than ``max_n``, default a third of the samples)."""
    X = np.asarray(samples, dtype=float)
    if X.ndim != 2 or len(X) < 3 or not np.all(np.isfinite(X)):
        return None
    size = float(np.max(np.abs(X))) + float(np.max(np.ptp(X, axis=0)))
    tol = rtol * max(size, 1e-300)
    max_n = max_n or len(X) // 3
    for n in range(1, max_n + 1):
        m = min(len(X) - n, 2 * n + 16)  # compare the last m pairs: at least two repeats
        if np.max(np.abs(X[-m:] - X[-m - n:-n])) <= tol:
            return n
    return None


def _period_text(n: int | None, section: str, pc: int, nsamp: int) -> str:
    if nsamp < 3:
        return ""
    if n is None:
        unit = "mesh periods" if section == "mesh" else f"fault periods ({pc} T)"
        return f"no period <= {nsamp // 3} {unit}: quasi-periodic or chaotic?"
    if section == "mesh" or pc == 1:
        txt = f"period-{n} (mesh periods)" + (" (healthy: fault section = mesh section)" if section == "fault" else "")
        if pc > 1 and n % pc == 0:
            txt += f" = period-{n // pc} (fault periods)"
        return txt
    return f"period-{n} (fault periods of {pc} T)"


def _signal_meta(system, name: str) -> tuple[str, str]:
    """Axis label and unit of a signal."""
    if name.startswith("dte_") and system.output_units.get(name) == "-":
        mesh = name[4:]
        kind = {"sp": "sun-planet", "rp": "ring-planet"}.get(mesh[:2], mesh)
        return f"DTE {kind} {mesh[2:]}", "$b_c$"
    unit = system.output_units.get(name, "-")
    return name, unit


def _static(system, p: np.ndarray) -> np.ndarray:
    """:func:`casgear.solve.static_state` with a one-line input error."""
    from casgear.solve import static_state

    try:
        return np.asarray(static_state(system, p), dtype=float)
    except StaticStateError as exc:
        raise SpecError(f"{system.name}: no static deflection found ({str(exc).splitlines()[0]}); "
                        "give --x0") from None


def _signal(system, name: str, tau: np.ndarray, X: np.ndarray, p: np.ndarray, outs=None) -> np.ndarray:
    if name in system.states:
        return X[:, system.states.index(name)]
    return (outs if outs is not None else system.output(tau, X, p))[name]


def _rate(system, name: str, tau: np.ndarray, X: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``dy/dtau`` of a state or output along a trajectory, by the chain rule:
    ``dy/dx f(tau, x, p, s) + dy/dtau + dy/ds ds/dtau`` (CasADi Jacobians; the
    excitation's phase derivative by a central difference of
    ``excitation.sample``, exact enough: y depends on the smooth STE rows)."""
    import casadi as ca

    tau = np.atleast_1d(np.asarray(tau, dtype=float))
    if tau.size == 0:
        return np.zeros(0)
    if name in system.states:
        fn = system.rhs
        i = system.states.index(name)
        sel = lambda tt, xx, pp, ss, dss: fn(tt, xx, pp, ss)[i]  # noqa: E731
    else:
        i = system.output_names.index(name)
        fo = system.outputs
        sel = None
    nx, npar, ns = system.nx, system.n_params, system.n_exc
    t, x, pp, ss, ds = (ca.MX.sym(n, k) for n, k in (("t", 1), ("x", nx), ("p", npar), ("s", ns), ("ds", ns)))
    if sel is not None:
        expr = sel(t, x, pp, ss, ds)
    else:
        y = fo(t, x, pp, ss)[i]
        xdot = system.rhs(t, x, pp, ss)
        expr = ca.jtimes(y, x, xdot) + ca.jacobian(y, t)
        if ns:
            expr = expr + ca.jtimes(y, ss, ds)
    F = ca.Function("rate", [t, x, pp, ss, ds], [expr]).map(tau.size)
    S = system.excitation_at(tau, p)
    if ns:
        T = float(system.period(p))
        h = 1e-6
        phi = tau / T
        dS = (system.excitation.sample(phi + h) - system.excitation.sample(phi - h)) / (2 * h * T)
    else:
        dS = np.zeros((0, tau.size))
    out = F(tau[None, :], np.asarray(X, dtype=float).T, np.repeat(np.asarray(p, float)[:, None], tau.size, 1), S, dS)
    return np.asarray(out).ravel()


# --------------------------------------------------------------------------------------
# the command
# --------------------------------------------------------------------------------------

def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"casgear: warning: {str(message).splitlines()[0]}", file=sys.stderr if file is None else file)


def run(args) -> int:
    # warnings as one line each ("casgear: warning: ..."), never a source dump
    warnings.showwarning = _one_line_warning
    return _run(args)


def _run(args) -> int:
    import pandas as pd

    from casgear.dynamics.spectrum import amplitude_spectrum, mesh_markers, sidebands, trim_to_periods
    from casgear.model.planetary import build_planetary
    from casgear.solve import period_map

    if len(args.model) > 2:
        raise SpecError(f"MODEL: {len(args.model)} models given ({', '.join(args.model)}); give one, or two "
                        "(health and fault) to draw side by side")
    if args.steps_per_period < 4:
        raise SpecError(f"--steps-per-period = {args.steps_per_period} (-): must be an integer >= 4")
    prev = _read_previous(args.continue_dir) if args.continue_dir else None
    if prev is not None and len(prev["runs"]) != len(args.model):
        raise SpecError(f"--continue {args.continue_dir}: that run has {len(prev['runs'])} model(s), "
                        f"{len(args.model)} given here")
    if args.discard is None:
        args.discard = 0 if prev else 500
    if args.periods is None:
        args.periods = 360
    for opt, v, lo in (("--periods", args.periods, 1), ("--discard", args.discard, 0)):
        if v < lo:
            raise SpecError(f"{opt} = {v} (mesh periods): must be an integer >= {lo}")
    for opt, v in (("--rtol", args.rtol), ("--atol", args.atol)):
        if not (v > 0 and math.isfinite(v)):
            raise SpecError(f"{opt} = {v}: must be a number > 0")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    specs = [load_model(m, args.overrides) for m in args.model]
    labels = _labels(specs)
    t_build = time.perf_counter()
    systems = [build_planetary(s) for s in specs]
    t_build = time.perf_counter() - t_build
    for sysm in systems:
        if args.signal not in sysm.output_names and args.signal not in sysm.states:
            raise SpecError(f"--signal {args.signal!r}: not an output or state of {sysm.name!r}; outputs: "
                            + ", ".join(sysm.output_names[:12]) + ", ...; states: " + ", ".join(sysm.states))

    runs: list[Run] = []
    for i, (spec, sysm, label) in enumerate(zip(specs, systems, labels)):
        pr = prev["runs"][i] if prev else None
        if pr is not None and pr.get("model_hash") != spec.model_hash():
            raise SpecError(f"--continue {args.continue_dir}: {label} has model hash {spec.model_hash()}, "
                            f"the previous run used {pr.get('model_hash')} ({pr.get('model')}); "
                            "continue with the same model and --set values")
        omega = args.omega if args.omega is not None else (pr["omega"] if pr else float(sysm.p()[sysm.param_index("omega")]))
        b = args.backlash if args.backlash is not None else (pr["backlash"] if pr else float(sysm.p()[sysm.param_index("backlash")]))
        if not (omega > 0 and math.isfinite(omega)):
            raise SpecError(f"--omega = {omega} (-): the dimensionless mesh frequency must be > 0")
        if not (b >= 0 and math.isfinite(b)):
            raise SpecError(f"--backlash = {b} (-): the dimensionless backlash must be >= 0")
        p = sysm.p(omega=omega, backlash=b)
        if pr is not None:
            x0, src, c0 = np.asarray(pr["x_final"], dtype=float), f"continued from {args.continue_dir}", int(pr["cycle_final"])
            if x0.size != sysm.nx or not np.all(np.isfinite(x0)):
                raise SpecError(f"--continue {args.continue_dir}: {label} ended with status "
                                f"{pr.get('status')!r}; its final state cannot start a run")
        elif args.x0:
            x0, src, c0 = _parse_x0(args.x0, sysm), "given (--x0)", 0
        else:
            x0, src, c0 = _static(sysm, p), "static deflection", 0
        runs.append(Run(spec=spec, system=sysm, label=label, p=p, x0=x0, x0_source=src, cycle0=c0))

    # integrate (one progress bar over every run)
    from tqdm import tqdm
    total = sum(args.discard + args.periods for _ in runs)
    t_all = time.perf_counter()
    with tqdm(total=total, unit="T", desc="simulate", disable=None, leave=False,
              bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} mesh periods [{elapsed}<{remaining}]") as bar:
        for r in runs:
            bar.set_description(r.label)
            pm = None
            try:
                if args.method in ("rk4", "compiled"):
                    with warnings.catch_warnings(record=True) as caught:
                        warnings.simplefilter("always")
                        pm = period_map(r.system, steps_per_period=args.steps_per_period, method=args.method)
                    for w in caught:
                        print(f"casgear: warning: {w.message}", file=sys.stderr)
                _integrate(r, args, pm, bar)
            except SpecError:
                raise
            except Exception as exc:  # a solver failure is a recorded status, not a traceback
                r.status, r.message = "failed", f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"
    t_all = time.perf_counter() - t_all

    # data files
    traces = []
    for r in runs:
        sysm = r.system
        T = 2 * np.pi / float(r.p[sysm.param_index("omega")])
        if r.samples is not None and len(r.samples):
            ok = np.all(np.isfinite(r.samples), axis=1)
            r.period_n = period_guess(r.samples[ok]) if ok.all() else None
            r.period_text = _period_text(r.period_n, args.section, sysm.period_cycles, int(ok.sum()))
        if r.tau is not None and len(r.tau):
            fin = np.all(np.isfinite(r.X), axis=1)
            tau, X = r.tau[fin], r.X[fin]
            outs = sysm.output(tau, X, r.p) if sysm.outputs is not None else {}
            y = _signal(sysm, args.signal, tau, X, r.p, outs)
            r.y, r.ydot = y, _rate(sysm, args.signal, tau, X, r.p)
            cols = {"tau": tau, "cycle": tau / T}
            cols.update({s: X[:, j] for j, s in enumerate(sysm.states)})
            cols.update(outs)
            cols[f"{args.signal}_rate"] = r.ydot
            for k, v in list(cols.items()):
                if k.startswith("contact_") and np.isin(v, (-1.0, 0.0, 1.0)).all():
                    cols[k] = v.astype(np.int8)  # contact states: exactly -1, 0, +1
            df = pd.DataFrame(cols)
            path = out / f"{r.label}.timeseries.parquet"
            _atomic(path, lambda tmp: df.to_parquet(tmp, index=False, compression="zstd"))
            r.files["timeseries"] = path.name
        if r.samples is not None and len(r.samples):
            fin = np.all(np.isfinite(r.samples), axis=1)
            ts, S = r.tau_s[fin], r.samples[fin]
            cols = {"cycle": np.rint(ts / T).astype(int), "tau": ts}
            cols.update({s: S[:, j] for j, s in enumerate(sysm.states)})
            if sysm.outputs is not None:
                cols.update(sysm.output(ts, S, r.p))
            r.y_p = _signal(sysm, args.signal, ts, S, r.p, cols)
            r.ydot_p = _rate(sysm, args.signal, ts, S, r.p)
            dfp = pd.DataFrame(cols)
            path = out / f"{r.label}.poincare.csv"
            _atomic(path, lambda tmp: dfp.to_csv(tmp, index=False, float_format="%.17g"))
            r.files["poincare"] = path.name

    ok_all = all(r.status == "ok" for r in runs)
    figures = []
    if ok_all and not args.no_figures:
        from casgear.plots import FIGURES, Trace, save_figure
        for r in runs:
            sysm = r.system
            omega = float(r.p[sysm.param_index("omega")])
            T = 2 * np.pi / omega
            y, yd, y_p, yd_p = r.y, r.ydot, r.y_p, r.ydot_p
            pc = sysm.period_cycles
            fm, ff = mesh_markers(omega, pc)
            dt = float(np.median(np.diff(r.tau)))
            n_sp = trim_to_periods(len(y) - 1, args.steps_per_period, pc)
            spec = amplitude_spectrum(y[-n_sp:], dt, window=args.window)
            sbs = sidebands(spec, fm, ff, harmonics=3, orders=4)
            lab, unit = _signal_meta(sysm, args.signal)
            traces.append(Trace(label=r.label, omega=omega, backlash=float(r.p[sysm.param_index("backlash")]),
                                section=args.section, period_cycles=pc, T=T, signal=args.signal,
                                signal_label=lab, signal_unit=unit, tau=r.tau, y=y, ydot=yd, tau_p=r.tau_s,
                                y_p=y_p, ydot_p=yd_p, spectrum=spec, sidebands=sbs, f_mesh=fm, f_fault=ff,
                                period_guess=r.period_text))
            r.files["sidebands"] = [dict(label=s.label, expected=s.expected, freq=s.freq, amplitude=s.amplitude)
                                    for s in sbs if s.found]
        for stem, fn in FIGURES.items():
            kw = {"periods": args.plot_periods} if stem == "time_history" else {}
            path = save_figure(fn(traces, **kw), out / f"{stem}.png")
            figures.append(path.name)

    # run.json
    import casadi
    meta = {
        "casgear_version": __version__,
        "casadi_version": casadi.__version__,
        "git_revision": _git_revision(),
        "python": platform.python_version(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "command": ["casgear", "simulate", *sys.argv[2:]] if sys.argv and sys.argv[0].endswith("casgear") else None,
        "status": "ok" if ok_all else "error",
        "elapsed_s": {"build_models": round(t_build, 3), "integrate": round(t_all, 3)},
        "figures": figures,
        "runs": [],
    }
    for r in runs:
        sysm = r.system
        meta["runs"].append({
            "label": r.label, "model": r.spec.name, "source": r.spec.source, "model_hash": r.spec.model_hash(),
            "code_hash": sysm.code_hash(), "overrides": list(args.overrides),
            "omega": float(r.p[sysm.param_index("omega")]), "backlash": float(r.p[sysm.param_index("backlash")]),
            "params": {n: float(v) for n, v in zip(sysm.params, r.p)},
            "solver": {"method_requested": args.method, "method": r.method, "steps_per_period": args.steps_per_period,
                       "discard": args.discard, "periods": args.periods, "section": args.section,
                       "rtol": args.rtol if args.method == "cvodes" else None,
                       "atol": args.atol if args.method == "cvodes" else None},
            "period_cycles": sysm.period_cycles,
            "signal": args.signal,
            "x0": r.x0, "x0_source": r.x0_source, "cycle0": r.cycle0,
            "status": r.status, "message": r.message,
            "x_final": r.x_final if r.x_final is not None else None, "cycle_final": r.cycle_final,
            "states": list(sysm.states),
            "samples": 0 if r.samples is None else int(len(r.samples)),
            "period_guess": r.period_text, "period_n": r.period_n,
            "elapsed_s": round(r.elapsed, 3),
            "files": r.files,
        })
    _write_json(out / "run.json", meta)

    # summary
    for r in runs:
        sysm = r.system
        om, b = float(r.p[sysm.param_index("omega")]), float(r.p[sysm.param_index("backlash")])
        print(f"{r.label}: {r.status}, Omega = {om:g}, b = {b:g}, {args.discard} + {args.periods} mesh periods, "
              f"{r.method or args.method}, {args.steps_per_period} steps/period, {r.elapsed:.2f} s; x0: {r.x0_source}")
        if r.status == "ok":
            print(f"  Poincaré ({args.section} section): {len(r.samples)} points"
                  + (f", {r.period_text}" if r.period_text else ""))
    files = ["run.json"] + [f for r in runs for k, f in r.files.items() if k in ("timeseries", "poincare")] + figures
    print(f"files in {out}: " + ", ".join(files))
    if not ok_all:
        bad = [r for r in runs if r.status != "ok"]
        msg = "; ".join(f"{r.label} {r.status}: {r.message}" for r in bad)
        print(f"casgear: error: simulate: {msg} (recorded in {out / 'run.json'})", file=sys.stderr)
        return 1
    return 0


def _git_revision() -> str | None:
    try:
        here = Path(__file__).resolve().parents[2]
        r = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        return r.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None
