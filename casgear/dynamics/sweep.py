"""Brute-force parameter sweeps: bifurcation (orbit) diagrams and 2-D maps.

One function per analysis, the same keywords everywhere (DynamicalSystems.jl
style): :func:`attractor` analyses one parameter point, :func:`sweep` runs it
over a 1-D range or a 2-D grid of any symbolic parameters of a System.

Shared keywords
---------------
transient : int
    Base periods discarded at each point (rounded up so that samples fall
    on the section's phase: a multiple of ``period_cycles`` for the fault
    section).
samples : int
    Poincaré samples kept per point, in *section* periods (``samples *
    period_cycles`` base periods for the fault section).
integrator : RK4, optional
    The period map's settings (default ``RK4()``: 256 steps per base
    period, compiled); see :mod:`casgear.solve.settings`.
section : {"mesh", "fault"}
    ``mesh``: a sample every base period; ``fault``: every excitation period
    (``period_cycles`` base periods, 18 for a chipped 18-tooth sun).  Motion
    periods count in this section.
x0 : array, optional
    Initial state of every cold start; default ``static_state(system, p)``.
lyapunov : bool or int
    ``True``: the largest Lyapunov exponent over the sampled periods;
    an integer ``k``: the ``k`` largest exponents (``system.nx``: the whole
    spectrum, by QR).
show_progress : bool
    A tqdm progress bar.

Protocols
---------
Cold start (``warm=None``, the paper's protocol): every point starts from
``x0`` at phase 0.  Warm start (``warm="up" | "down" | "both"``): the points
of a line of the first parameter run in order of increasing ("up") or
decreasing ("down") value, each starting from the previous point's final
state *and* excitation cycle, so the sweep follows one attractor until it
disappears; "both" runs the two directions, and where they differ two
attractors coexist (hysteresis, marked by
:func:`casgear.plots_bifurcation.plot_bifurcation`).  A line of a warm
sweep is sequential; lines (and the two directions) run in parallel.

Execution
---------
The period map is built once in the calling process (method "compiled":
generated C, compiled once and cached on disk by content hash); workers
receive the System (it pickles) and the settings once, and load the
compiled library from the same cache.  ``workers=1`` runs in-process;
``workers=N`` uses N local processes (spawn); ``scheduler=ADDRESS`` (or a
``distributed.Client``) runs on a Dask cluster.  Points are grouped in
chunks; each finished chunk is written to ``out/chunks/`` (temp name, then
``os.replace``), so ``resume=True`` continues an interrupted sweep and gives
the same tables as an uninterrupted one.  A point that diverges or raises
is recorded with its status and message; the sweep goes on.
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import hashlib
import json
import math
import multiprocessing
import os
import pickle
import shutil
import sys
import time
import types
import uuid
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from casgear.dynamics.classify import Motion, classify_motion
from casgear.dynamics.lyapunov import benettin
from casgear.dynamics.results import SweepResult, _sort, read_table, run_metadata, write_table
from casgear.errors import InputError, Status
from casgear.solve.poincare import initial_state, solver_for, static_state
from casgear.solve.settings import RK4, as_integrator, as_section, check_int

__all__ = ["Attractor", "attractor", "sweep", "orbit_diagram", "hysteresis", "default_workers"]

_WARM = (None, "up", "down", "both")


# --------------------------------------------------------------------------
# settings and one point
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class _Settings:
    transient: int = 500
    samples: int = 200
    integrator: RK4 = RK4()
    section: str = "mesh"
    lyapunov: int = 0
    outputs: bool = True
    keep_samples: int | None = None
    x0: tuple[float, ...] | None = None
    classify: tuple[tuple[str, Any], ...] = ()

    def as_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "integrator"}
        d["classify"] = dict(self.classify)
        d["x0"] = None if self.x0 is None else list(self.x0)
        return d


def _validate_settings(system, *, transient, samples, integrator, section, lyapunov, outputs, keep_samples, x0,
                       classify) -> tuple[_Settings, Any]:
    """Validated settings and the built period map (a map given as
    ``integrator`` is used as is)."""
    transient = check_int("transient", transient, 0, "base periods")
    samples = check_int("samples", samples, 1, "section periods")
    sec = as_section(section, stroboscopic=True).kind
    if lyapunov is True:
        k = 1
    elif lyapunov is False or lyapunov is None:
        k = 0
    else:
        k = check_int("lyapunov", lyapunov, 0, "exponents")
        if k > system.nx:
            raise InputError(f"lyapunov = {k} (exponents): the system {system.name!r} has {system.nx} states, "
                             f"must be True/False or 1..{system.nx}")
    integ = as_integrator(integrator)
    if getattr(integ, "kind", None) == "cvodes" or getattr(getattr(integ, "settings", None), "kind", None) == "cvodes":
        raise InputError("integrator: sweeps and attractors iterate the RK4 period map; give RK4(...) "
                         "(CVODES is for accuracy checks with simulate)")
    pm = solver_for(system, integ)
    if keep_samples is not None:
        keep_samples = check_int("keep_samples", keep_samples, 0, "samples")
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.size != system.nx or not np.all(np.isfinite(x0)):
            raise InputError(f"x0: {x0.size} values, must be {system.nx} finite values "
                             f"({', '.join(system.states)})")
        x0 = tuple(float(v) for v in x0)
    cl = dict(classify or {})
    allowed = {"rtol", "max_period", "lle_tol", "floor", "scale", "divergence_threshold"}
    bad = set(cl) - allowed
    if bad:
        raise InputError(f"classify: unknown keys {sorted(bad)}; allowed: {', '.join(sorted(allowed))}")
    st = _Settings(transient, samples, pm.settings, sec, k, bool(outputs), keep_samples, x0,
                   tuple(sorted(cl.items())))
    return st, pm


@dataclass(frozen=True)
class Attractor:
    """The attractor reached at one parameter point.

    Attributes
    ----------
    p : ndarray
        Parameter vector.
    samples : ndarray (n, nx)
        Poincaré samples (section states after the transient).
    tau_samples : ndarray (n,)
    cycles : ndarray (n,) of int
        Base cycle of each sample (``tau_samples = cycles * T``), counted
        from ``tau = 0`` of this point's run, which starts at base cycle
        ``cycle0 mod period_cycles``.
    outputs : dict of name -> ndarray (n,)
        System outputs at the samples (e.g. the dynamic transmission errors).
    motion : Motion
    exponents : ndarray
        Lyapunov exponents per unit time (empty if not computed).
    x_final : ndarray (nx,)
    cycle_final : int
        Base cycle at the end (continue with ``x0=x_final, cycle0=cycle_final``).
    status : casgear.errors.Status
        ``ok``, ``diverged`` or ``failed`` with its message; ``.ok``.
    section : str
    states : tuple of str
    x0 : ndarray or None
        The start state of the run.
    """

    p: np.ndarray
    samples: np.ndarray
    tau_samples: np.ndarray
    cycles: np.ndarray
    outputs: dict
    motion: Motion
    exponents: np.ndarray
    x_final: np.ndarray
    cycle_final: int
    status: Status
    section: str
    states: tuple[str, ...] = ()
    x0: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        return self.status.ok

    @property
    def message(self) -> str:
        return self.status.message

    @property
    def lle(self) -> float:
        return float(self.exponents[0]) if len(self.exponents) else float("nan")

    def frame(self) -> pd.DataFrame:
        """Samples as a DataFrame: ``tau``, ``cycle``, states, outputs (the
        schema of every result's ``frame()``)."""
        df = pd.DataFrame(self.samples, columns=list(self.states) or None)
        df.insert(0, "cycle", self.cycles)
        df.insert(0, "tau", self.tau_samples)
        for k, v in self.outputs.items():
            df[k] = v
        return df


def _compute_point(pm, system, p: np.ndarray, x0: np.ndarray | None, cycle0: int, st: _Settings) -> Attractor:
    """Transient, samples (and tangent) at one point; never raises."""
    nx = system.nx
    c = system.period_cycles if st.section == "fault" else 1
    pc = max(int(system.period_cycles), 1)
    cycle0 = int(cycle0) % pc
    cl = dict(st.classify)
    empty = np.empty((0, nx))
    xs = None
    try:
        if x0 is None:
            xs = static_state(system, p) if st.x0 is None else np.asarray(st.x0, dtype=float)
        else:
            xs = np.asarray(x0, dtype=float).ravel()
        if not np.all(np.isfinite(xs)):
            raise FloatingPointError("non-finite initial state")
        # round the transient up so that the samples fall on the section's phase
        ntr = st.transient + (-(cycle0 + st.transient)) % c
        nsp = st.samples * c
        T = system.base_period(p)
        if st.lyapunov == 0:
            X = np.asarray(pm.advance(xs, p, ntr + nsp, cycle0=cycle0), dtype=float).reshape(-1, nx)
            bad = ~np.all(np.isfinite(X), axis=1)
            rows = np.arange(ntr + c - 1, ntr + nsp, c)
            S = X[rows]
            cyc = cycle0 + rows + 1
            x_final = X[-1]
            status, message, exps = "ok", "", np.empty(0)
            if bad.any():
                first = int(np.argmax(bad))
                status = "diverged"
                message = f"non-finite state in base period {first + 1} (tau = {(cycle0 + first + 1) * T:.6g})"
                keep = np.all(np.isfinite(S), axis=1)
                S, cyc = S[keep], cyc[keep]
        else:
            if ntr:
                Xt = np.asarray(pm.advance(xs, p, ntr, cycle0=cycle0), dtype=float).reshape(-1, nx)
                xt = Xt[-1]
            else:
                xt = xs
            if not np.all(np.isfinite(xt)):
                bad = ~np.all(np.isfinite(Xt), axis=1)
                first = int(np.argmax(bad))
                status = "diverged"
                message = f"non-finite state in base period {first + 1} (tau = {(cycle0 + first + 1) * T:.6g})"
                S, cyc, x_final, exps = empty, np.empty(0, int), xt, np.full(st.lyapunov, np.nan)
            else:
                br = benettin(pm, xt, p, nsp, k=st.lyapunov, cycle0=cycle0 + ntr, sample_every=c)
                S = br.samples
                cyc = cycle0 + ntr + c * np.arange(1, len(S) + 1)
                x_final, exps, status, message = br.x_final, br.exponents, br.status, br.message
        cycle_final = cycle0 + ntr + nsp
        tau = cyc * T
        if status == "ok":
            motion = classify_motion(S, lle=(exps[0] if len(exps) else None), section=st.section, **cl)
        else:
            motion = Motion("diverged", section=st.section, lle=float(exps[0]) if len(exps) else float("nan"))
        outputs = system.output(tau, S, p) if (st.outputs and len(S)) else {}
        return Attractor(p, S, tau, cyc.astype(int), outputs, motion, np.asarray(exps, dtype=float),
                         np.asarray(x_final, dtype=float), int(cycle_final), Status(str(status), message), st.section,
                         tuple(system.states), xs)
    except Exception as exc:  # a sweep records the failure and goes on
        msg = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:500]
        nanx = np.full(nx, np.nan)
        return Attractor(p, empty, np.empty(0), np.empty(0, int), {}, Motion("failed", section=st.section),
                         np.full(st.lyapunov, np.nan), nanx, int(cycle0), Status("failed", msg), st.section,
                         tuple(system.states), xs)


def attractor(system, p: Any = None, *, x0=None, cycle0: int = 0, transient: int = 500, samples: int = 200,
              integrator=None, section="mesh", lyapunov: bool | int = False, outputs: bool = True,
              classify: Mapping[str, Any] | None = None) -> Attractor:
    """Poincaré samples, motion type and (optionally) Lyapunov exponents at
    one parameter point.

    Parameters
    ----------
    system : casgear.System
    p : None, mapping name -> value, or full vector
        Parameters (default ``system.defaults``).
    x0, cycle0, transient, samples, integrator, section, lyapunov :
        The shared keywords (module docstring); continue a previous run with
        ``x0=a.x_final, cycle0=a.cycle_final``.
    outputs : bool
        Evaluate the system outputs at the samples.
    classify : mapping
        Keywords of :func:`casgear.dynamics.classify_motion`.

    Returns
    -------
    Attractor
        Failures do not raise: see ``status`` and ``message``.

    Examples
    --------
    >>> a = attractor(system, {"omega": 0.5}, lyapunov=True)      # doctest: +SKIP
    >>> a.motion.label, a.lle                                     # doctest: +SKIP
    ('period-1 (mesh)', -0.049)
    """
    pv = system.p_vector(p)
    st, pm = _validate_settings(system, transient=transient, samples=samples, integrator=integrator,
                                section=section, lyapunov=lyapunov, outputs=outputs, keep_samples=None, x0=None,
                                classify=classify)
    cycle0 = check_int("cycle0", cycle0, 0, "base cycles")
    if x0 is not None:
        x0 = initial_state(system, pv, x0)
    return _compute_point(pm, system, pv, x0, cycle0, st)


# --------------------------------------------------------------------------
# tasks (chunks of points) and workers
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class _Context:
    """What every worker needs once: the system, settings and the sweep axes."""

    token: str
    system: Any
    settings: _Settings
    base_p: np.ndarray
    param_idx: tuple[int, ...]
    param_names: tuple[str, ...]
    # The PeriodMap pickles as its compiled library's path: a worker loads
    # the library without generating or compiling code.
    pm: Any = None


@dataclass(frozen=True)
class _Task:
    chunk: int
    chain: int
    direction: str
    warm: bool
    # rows of (point id, i, j, value1[, value2])
    points: tuple[tuple, ...]
    x0: tuple[float, ...] | None
    cycle0: int


@dataclass
class _ChunkOut:
    chunk: int
    chain: int
    points: pd.DataFrame
    samples: pd.DataFrame
    x_final: np.ndarray
    cycle_final: int
    ok_final: bool


_PM_CACHE: dict[str, Any] = {}
_WORKER_CTX: _Context | None = None


def _pm_for(ctx: _Context):
    if ctx.pm is not None:
        return ctx.pm
    pm = _PM_CACHE.get(ctx.token)
    if pm is None:
        pm = _PM_CACHE[ctx.token] = solver_for(ctx.system, ctx.settings.integrator)
    return pm


def _run_task(ctx: _Context, task: _Task) -> _ChunkOut:
    import warnings as _w

    system, st = ctx.system, ctx.settings
    with _w.catch_warnings():
        _w.simplefilter("ignore")  # the driver already reported fallbacks
        pm = _pm_for(ctx)
    prev_x = None if task.x0 is None else np.asarray(task.x0, dtype=float)
    prev_c = int(task.cycle0)
    prow, srows = [], []
    sname = list(system.states)
    for (pid, i, j, *vals) in task.points:
        p = ctx.base_p.copy()
        for k, v in zip(ctx.param_idx, vals):
            p[k] = v
        warm_here = task.warm and prev_x is not None
        t0 = time.perf_counter()
        a = _compute_point(pm, system, p, prev_x if warm_here else None, prev_c if warm_here else 0, st)
        wall = time.perf_counter() - t0
        row = {"direction": task.direction, "point": pid, "chain": task.chain, "i": i, "j": j}
        for n, v in zip(ctx.param_names, vals):
            row[n] = float(v)
        m = a.motion
        pf, label = _fault_period(m, system.period_cycles)
        row.update(start="warm" if warm_here else "cold", status=a.status.code, message=a.status.message,
                   motion=m.kind, period=m.period, section=m.section, period_fault=pf, label=label,
                   n_distinct=m.n_distinct,
                   size=m.size, residual=m.residual, divergence=m.divergence,
                   lle=a.lle if st.lyapunov else float("nan"))
        for q in range(st.lyapunov if st.lyapunov > 1 else 0):
            row[f"lyap_{q}"] = float(a.exponents[q])
        row["cycle0"] = prev_c if warm_here else 0
        row["cycle_final"] = a.cycle_final
        x0v = a.x0 if a.x0 is not None else np.full(system.nx, np.nan)
        for n, v in zip(sname, x0v):
            row[f"x0_{n}"] = float(v)
        for n, v in zip(sname, a.x_final):
            row[f"xf_{n}"] = float(v)
        row["wall_s"] = wall
        prow.append(row)
        n_s = len(a.samples)
        keep = slice(None) if st.keep_samples is None else slice(max(n_s - st.keep_samples, 0), None)
        if n_s:
            sd = {"direction": np.full(n_s, task.direction), "point": np.full(n_s, pid),
                  "i": np.full(n_s, i), "j": np.full(n_s, j)}
            for n, v in zip(ctx.param_names, vals):
                sd[n] = np.full(n_s, float(v))
            sd["sample"] = np.arange(n_s)
            sd["cycle"] = a.cycles
            sd["tau"] = a.tau_samples
            for q, n in enumerate(sname):
                sd[n] = a.samples[:, q]
            for n, v in a.outputs.items():
                sd[n] = v
            srows.append(pd.DataFrame(sd).iloc[keep])
        ok = a.status == "ok" and np.all(np.isfinite(a.x_final))
        prev_x, prev_c = (a.x_final, a.cycle_final) if ok else (None, 0)
    points = pd.DataFrame(prow)
    points.insert(0, "model", system.name)
    samples = pd.concat(srows, ignore_index=True) if srows else pd.DataFrame()
    if len(samples):
        samples.insert(0, "model", system.name)
    xf = prev_x if prev_x is not None else np.full(system.nx, np.nan)
    return _ChunkOut(task.chunk, task.chain, points, samples, xf, prev_c, prev_x is not None)


def _fault_period(m: Motion, period_cycles: int) -> tuple[int, str]:
    """The period in excitation (fault) periods, 0 if it is not a whole
    number of them or the system has no fault, and the label saying both."""
    pc = int(period_cycles)
    if m.kind != "periodic" or pc <= 1:
        return 0, m.label
    if m.section == "fault":
        return m.period, m.label
    if m.period % pc == 0:
        return m.period // pc, f"{m.label} = period-{m.period // pc} (fault)"
    return 0, m.label


def _init_worker(ctx: _Context) -> None:
    global _WORKER_CTX
    _WORKER_CTX = ctx


def _run_task_in_worker(task: _Task) -> _ChunkOut:
    return _run_task(_WORKER_CTX, task)


def default_workers() -> int:
    """Every core this process may use."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not Linux
        return max(os.cpu_count() or 1, 1)


class _Done:
    """A finished 'future' for in-process execution."""

    def __init__(self, value=None, exc=None):
        self._v, self._e = value, exc

    def result(self):
        if self._e is not None:
            raise self._e
        return self._v


class _Serial:
    """In-process execution, one task per ``wait`` so that every finished
    chunk is checkpointed before the next one starts."""

    def __init__(self, ctx):
        self.ctx = ctx

    def submit(self, task):
        return _Done(task)

    def wait(self, futs):
        f = futs[0]
        task, f._v = f._v, None
        try:
            f._v = _run_task(self.ctx, task)
        except Exception as exc:  # noqa: BLE001 - re-raised by result()
            f._e = exc
        return [f]

    def close(self, cancel=False):
        pass


def _ping() -> int:
    return os.getpid()


@contextlib.contextmanager
def _main_hidden(obj):
    """Hide the ``__main__`` module while worker processes are spawned.

    A spawned child re-imports the parent's main script, so a study script
    that calls :func:`sweep` at top level (no ``if __name__ ==
    "__main__"`` guard) would start the sweep again in every worker.  The
    workers run casgear functions only, so they do not need ``__main__``
    -- unless the pickled context refers to it (a System whose excitation
    is a class defined in the script): then nothing is hidden and the
    script needs the guard, as usual with spawn.
    """
    try:
        refers = b"__main__" in pickle.dumps(obj)
    except Exception:  # noqa: BLE001 - the pool will report unpicklable objects
        refers = True
    main = sys.modules.get("__main__")
    if refers or main is None:
        yield
        return
    sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        yield
    finally:
        sys.modules["__main__"] = main


_BLAS_THREADS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")


@contextlib.contextmanager
def _single_threaded_blas():
    """One BLAS thread per worker (unless the user set a number): each
    worker is one core's worth of work, and OpenBLAS threads spinning after
    the tiny LAPACK calls (static state, QR) steal the other workers' cores.
    Spawned children copy the environment when they start, so it is set
    only while they start."""
    saved = {k: os.environ.get(k) for k in _BLAS_THREADS}
    for k in _BLAS_THREADS:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class _Processes:
    def __init__(self, ctx, n):
        self.pool = cf.ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                                           initializer=_init_worker, initargs=(ctx,))
        # Start every worker now, main hidden: with spawn the pool starts a
        # process per submit while no worker is idle, so n quick submits
        # start n processes; later submits find all n and start none.
        with _main_hidden(ctx), _single_threaded_blas():
            pings = [self.pool.submit(_ping) for _ in range(n)]
        cf.wait(pings)

    def submit(self, task):
        return self.pool.submit(_run_task_in_worker, task)

    def wait(self, futs):
        done, _ = cf.wait(futs, return_when=cf.FIRST_COMPLETED)
        return done

    def close(self, cancel=False):
        self.pool.shutdown(wait=not cancel, cancel_futures=cancel)


class _Dask:
    def __init__(self, ctx, scheduler):
        import distributed

        self._own = not isinstance(scheduler, distributed.Client)
        self.client = distributed.Client(scheduler) if self._own else scheduler
        self.ctx_future = self.client.scatter(ctx, broadcast=True, hash=False)
        self._wait = distributed.wait

    def submit(self, task):
        return self.client.submit(_run_task, self.ctx_future, task, pure=False)

    def wait(self, futs):
        return set(self._wait(list(futs), return_when="FIRST_COMPLETED").done)

    def close(self, cancel=False):
        if self._own:
            self.client.close()

    @property
    def n_workers(self) -> int:
        return len(self.client.scheduler_info().get("workers", {}))


# --------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------
def _axes(system, params) -> list[tuple[str, np.ndarray]]:
    if isinstance(params, Mapping):
        items = list(params.items())
    elif isinstance(params, tuple) and len(params) == 2 and isinstance(params[0], str):
        items = [params]
    else:
        items = list(params)
    if not 1 <= len(items) <= 2:
        raise InputError(f"params: {len(items)} parameters given, a sweep takes 1 (a diagram) or 2 (a grid)")
    out = []
    for name, vals in items:
        if name not in system.params:
            raise InputError(f"param = {name!r}: not a parameter of the system {system.name!r}; "
                            f"parameters: {', '.join(system.params)}")
        v = np.atleast_1d(np.asarray(vals, dtype=float)).ravel()
        if v.size == 0 or not np.all(np.isfinite(v)):
            raise InputError(f"values of {name!r}: must be a non-empty sequence of finite numbers")
        out.append((name, v))
    if len(out) == 2 and out[0][0] == out[1][0]:
        raise InputError(f"params: {out[0][0]!r} given twice; a grid needs two different parameters")
    return out


def _plan(axes, warm, chunk_size):
    """Chunks of points.  Returns (tasks list, chain -> ordered chunk ids, n_points)."""
    n1 = len(axes[0][1])
    n2 = len(axes[1][1]) if len(axes) > 1 else 1
    v1 = axes[0][1]
    v2 = axes[1][1] if len(axes) > 1 else None
    dirs = ["cold"] if warm is None else (["up", "down"] if warm == "both" else [warm])
    order_up = np.argsort(v1, kind="stable")
    chunks: list[dict] = []
    chains: dict[int, list[int]] = {}

    def row(q, i, j):
        pid = q * n1 * n2 + j * n1 + int(i)
        r = (pid, int(i), int(j), float(v1[i]))
        return r + ((float(v2[j]),) if v2 is not None else ())

    if warm is None:
        rows = [row(0, i, j) for j in range(n2) for i in range(n1)]
        for c0 in range(0, len(rows), chunk_size):
            cid = len(chunks)
            chunks.append(dict(chunk=cid, chain=cid, direction="cold", warm=False,
                               points=tuple(rows[c0:c0 + chunk_size])))
            chains[cid] = [cid]
    else:
        chain = 0
        for q, d in enumerate(dirs):
            order = order_up if d == "up" else order_up[::-1]
            for j in range(n2):
                rows = [row(q, i, j) for i in order]
                chains[chain] = []
                for c0 in range(0, len(rows), chunk_size):
                    cid = len(chunks)
                    chunks.append(dict(chunk=cid, chain=chain, direction=d, warm=True,
                                       points=tuple(rows[c0:c0 + chunk_size])))
                    chains[chain].append(cid)
                chain += 1
    return chunks, chains, n1 * n2 * len(dirs)


def _default_chunk(n_points: int, warm) -> int:
    # Independent of the worker count, so a sweep resumed with other
    # workers keeps its chunk plan.
    return int(min(64, max(1, math.ceil(n_points / (8 if warm else 32)))))


def _definition(system, axes, fix, base_p, warm, st: _Settings) -> dict[str, Any]:
    return {
        "model": system.name,
        "code_hash": system.code_hash(),
        "excitation_digest": system.excitation.digest() if system.excitation is not None else "none",
        "params": [n for n, _ in axes],
        "values": {n: [float(x) for x in v] for n, v in axes},
        "fix": {k: float(v) for k, v in (fix or {}).items()},
        "base_p": [float(x) for x in base_p],
        "warm": warm,
        **st.as_dict(),
        "integrator": {k: v for k, v in st.integrator.as_dict().items() if k != "cache_dir"},
    }


def _def_hash(d: Mapping[str, Any]) -> str:
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def _chunk_paths(out: Path, cid: int) -> tuple[Path, Path]:
    base = out / "chunks" / f"chunk-{cid:05d}"
    return Path(f"{base}.points.parquet"), Path(f"{base}.samples.parquet")


def _clear(out: Path) -> None:
    for name in ("points.parquet", "samples.parquet", "sweep.json"):
        (out / name).unlink(missing_ok=True)
    if (out / "chunks").is_dir():
        shutil.rmtree(out / "chunks")


def sweep(system, params, *, fix: Mapping[str, float] | None = None, x0=None, transient: int = 500,
          samples: int = 200, integrator=None, section="mesh", lyapunov: bool | int = False,
          warm: str | None = None, outputs: bool = True, keep_samples: int | None = None,
          workers: int | None = None, scheduler=None, chunk_size: int | None = None, out: str | Path | None = None,
          resume: bool = False, show_progress: bool = True, classify: Mapping[str, Any] | None = None,
          meta: Mapping[str, Any] | None = None) -> SweepResult:
    """Sweep one parameter (a bifurcation diagram) or two (a grid).

    Parameters
    ----------
    system : casgear.System
    params : mapping name -> values, or (name, values), or a list of pairs
        One or two symbolic parameters of ``system`` and their values.  The
        first is the one warm-start chains run along; on a grid the second
        selects the line.
    fix : mapping name -> value, optional
        Other parameters set for the whole sweep (default: ``system.defaults``).
    x0, transient, samples, integrator, section, lyapunov, show_progress :
        The shared keywords (module docstring); the integrator must be an
        RK4 (the period map is built, and compiled, once).
    warm : {None, "up", "down", "both"}
        None: cold start at every point (the paper's protocol).  Otherwise
        continue from the previous point's final state and cycle, in order
        of increasing ("up") or decreasing ("down") value, or both.
    outputs : bool
        Evaluate the system outputs (e.g. dynamic transmission errors) at
        the samples.
    keep_samples : int, optional
        Keep only the last ``keep_samples`` samples per point in the samples
        table (classification still uses all).  Default: all for a 1-D
        sweep, 16 for a grid.
    workers : int, optional
        Local processes (default: every core); 1 runs in this process.
    scheduler : str or distributed.Client, optional
        Dask scheduler address (``tcp://host:8786``) or a client: run there
        instead of local processes.
    chunk_size : int, optional
        Points per chunk (checkpoint granularity); default from the number
        of points (independent of the workers).
    out : path, optional
        Directory for the tables and the per-chunk checkpoints.  Without
        ``out`` nothing is written and nothing can be resumed.
    resume : bool
        Continue the sweep found in ``out`` (same definition required);
        without it an existing sweep in ``out`` is replaced.
    classify : mapping
        Keywords of :func:`casgear.dynamics.classify_motion`.
    meta : mapping
        Extra metadata stored with the tables (e.g. the model file).

    Returns
    -------
    SweepResult
        ``points`` (one row per point) and ``samples`` (one row per Poincaré
        sample); see :mod:`casgear.dynamics.results` for the columns.

    Raises
    ------
    InputError
        Bad arguments, or ``resume=True`` on a directory holding another sweep.

    Examples
    --------
    >>> res = sweep(system, {"omega": np.linspace(0.1, 2.0, 500)}, fix={"backlash": 2.0},
    ...             lyapunov=True, out="results/omega")            # doctest: +SKIP
    >>> res.points[["omega", "label", "lle"]]                       # doctest: +SKIP
    """
    axes = _axes(system, params)
    if warm not in _WARM:
        raise InputError(f"warm = {warm!r}: must be None (cold start), 'up', 'down' or 'both'")
    if keep_samples is None and len(axes) == 2:
        keep_samples = 16
    base_p = system.p_vector(dict(fix or {}))
    for name, vals in axes:  # every swept value inside the parameter's bounds
        for v in (vals.min(), vals.max()):
            q = base_p.copy()
            q[system.param_index(name)] = v
            system.check_params(q)
    t_build = time.perf_counter()
    st, pm = _validate_settings(system, transient=transient, samples=samples, integrator=integrator,
                                section=section, lyapunov=lyapunov, outputs=outputs, keep_samples=keep_samples,
                                x0=x0, classify=classify)
    t_build = time.perf_counter() - t_build
    swept = {n for n, _ in axes}
    clash = swept & set(fix or {})
    if clash:
        raise InputError(f"fix: {sorted(clash)} are swept; fix only the other parameters")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1):
        raise InputError(f"workers = {workers!r}: must be an integer >= 1")
    defn = _definition(system, axes, fix, base_p, warm, st)
    dhash = _def_hash(defn)

    outp = Path(out) if out is not None else None
    done: dict[int, _ChunkOut] = {}
    if outp is not None:
        outp.mkdir(parents=True, exist_ok=True)
        old = json.loads((outp / "sweep.json").read_text()) if (outp / "sweep.json").exists() else None
        if resume and old is not None:
            if old.get("sweep", {}).get("definition_hash") != dhash:
                raise InputError(f"resume: {outp} holds a different sweep (model, parameters, values or settings "
                                f"differ); use another --out or run without --resume to replace it")
            stored = int(old["sweep"]["chunk_size"])
            if chunk_size is not None and int(chunk_size) != stored:
                raise InputError(f"chunk_size = {chunk_size} (points): {outp} was started with chunk_size = {stored}; "
                                f"resume with the same value (or leave it out)")
            chunk_size = stored
            if (outp / "points.parquet").exists() and not (outp / "chunks").is_dir():
                from casgear.dynamics.results import load_sweep

                return load_sweep(outp)
        elif not resume:
            _clear(outp)
    n_total_guess = len(axes[0][1]) * (len(axes[1][1]) if len(axes) > 1 else 1)
    if chunk_size is None:
        chunk_size = _default_chunk(n_total_guess, warm)
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise InputError(f"chunk_size = {chunk_size!r} (points): must be an integer >= 1")
    chunks, chains, n_points = _plan(axes, warm, int(chunk_size))

    if scheduler is not None:
        backend = "dask"
        n_workers = None
    else:
        n_workers = default_workers() if workers is None else int(workers)
        n_workers = min(n_workers, len(chunks)) if warm is None else min(n_workers, len(chains))
        n_workers = max(n_workers, 1)
        backend = "serial" if n_workers == 1 else "processes"

    # The period map was built (and compiled) once, above: workers load its library.
    ctx = _Context(uuid.uuid4().hex, system, st, base_p, tuple(system.param_index(n) for n, _ in axes),
                   tuple(n for n, _ in axes), pm)

    sweep_meta = {
        "params": [n for n, _ in axes],
        "values": defn["values"],
        "fix": defn["fix"],
        "base_p": defn["base_p"],
        "warm": warm,
        "directions": sorted({c["direction"] for c in chunks}, key=["cold", "up", "down"].index),
        "n_points": n_points,
        "chunk_size": int(chunk_size),
        "definition_hash": dhash,
        **st.as_dict(),
    }
    solver_meta = {**st.integrator.as_dict(), "method": st.integrator.method, "build_s": t_build}
    meta_all = run_metadata(system, sweep=sweep_meta, solver=solver_meta, **dict(meta or {}))
    if outp is not None:
        (outp / "sweep.json").write_text(json.dumps(meta_all, indent=1))
        (outp / "chunks").mkdir(exist_ok=True)
        for c in chunks:
            pp, sp = _chunk_paths(outp, c["chunk"])
            if pp.exists():
                P, _ = read_table(pp)
                S = read_table(sp)[0] if sp.exists() else pd.DataFrame()
                last = P.iloc[-1]
                xf = np.array([last[f"xf_{n}"] for n in system.states], dtype=float)
                ok = last["status"] == "ok" and np.all(np.isfinite(xf))
                done[c["chunk"]] = _ChunkOut(c["chunk"], c["chain"], P, S, xf, int(last["cycle_final"]), ok)

    # Ready tasks: per chain, the first chunk not done (a chain's done chunks
    # are a prefix: the next chunk starts only when the previous is written).
    def task_for(cid: int, prev: _ChunkOut | None) -> _Task:
        c = chunks[cid]
        x0t, c0t = None, 0
        if c["warm"] and prev is not None and prev.ok_final:
            x0t, c0t = tuple(float(v) for v in prev.x_final), int(prev.cycle_final)
        return _Task(cid, c["chain"], c["direction"], c["warm"], c["points"], x0t, c0t)

    ready: list[_Task] = []
    for chain, cids in chains.items():
        prev = None
        for cid in cids:
            if cid in done:
                prev = done[cid]
                continue
            ready.append(task_for(cid, prev))
            break
    next_in_chain = {cid: (cids[k + 1] if k + 1 < len(cids) else None)
                     for cids in chains.values() for k, cid in enumerate(cids)}

    from tqdm.auto import tqdm

    n_done_pts = sum(len(d.points) for d in done.values())
    bar = tqdm(total=n_points, initial=n_done_pts, disable=not show_progress, unit="pt",
               desc=f"sweep {system.name} {'x'.join(n for n, _ in axes)}", smoothing=0.1)
    if backend == "serial":
        ex = _Serial(ctx)
    elif backend == "processes":
        ex = _Processes(ctx, n_workers)
    else:
        ex = _Dask(ctx, scheduler)
        n_workers = ex.n_workers
    t0 = time.perf_counter()
    n_resumed = len(done)
    inflight: dict[Any, int] = {}
    failed_chunks: list[str] = []
    try:
        for t in ready:
            inflight[ex.submit(t)] = t.chunk
        while inflight:
            for f in ex.wait(list(inflight)):
                cid = inflight.pop(f)
                try:
                    res = f.result()
                except Exception as exc:  # a worker crashed: record and go on
                    res = _failed_chunk(system, chunks[cid], ctx, exc)
                    failed_chunks.append(f"chunk {cid}: {type(exc).__name__}: {exc}")
                if outp is not None:
                    pp, sp = _chunk_paths(outp, cid)
                    write_table(res.samples, sp, {"chunk": cid})
                    write_table(res.points, pp, {"chunk": cid})
                done[cid] = res
                bar.update(len(res.points))
                nxt = next_in_chain[cid]
                if nxt is not None:
                    t = task_for(nxt, res)
                    inflight[ex.submit(t)] = t.chunk
    except BaseException:
        ex.close(cancel=True)
        bar.close()
        raise
    ex.close()
    bar.close()
    wall = time.perf_counter() - t0

    points, samples_df = _sort(pd.concat([d.points for d in done.values()], ignore_index=True),
                               pd.concat([d.samples for d in done.values() if len(d.samples)], ignore_index=True)
                               if any(len(d.samples) for d in done.values()) else pd.DataFrame())
    meta_all["execution"] = {"backend": backend, "workers": n_workers, "wall_s": wall,
                             "resumed_chunks": n_resumed,
                             "worker_errors": failed_chunks}
    if failed_chunks:
        warnings.warn(f"sweep: {len(failed_chunks)} chunk(s) failed in a worker: {failed_chunks[0]}", stacklevel=2)
    result = SweepResult(points, samples_df, meta_all, outp, True)
    if outp is not None:
        write_table(samples_df, outp / "samples.parquet", meta_all)
        write_table(points, outp / "points.parquet", meta_all)
        (outp / "sweep.json").write_text(json.dumps(meta_all, indent=1, default=str))
        shutil.rmtree(outp / "chunks", ignore_errors=True)
    return result


def _failed_chunk(system, chunk: dict, ctx: _Context, exc: BaseException) -> _ChunkOut:
    msg = f"worker error: {type(exc).__name__}: {exc}".replace("\n", " ")[:500]
    rows = []
    for (pid, i, j, *vals) in chunk["points"]:
        r = {"model": system.name, "direction": chunk["direction"], "point": pid, "chain": chunk["chain"],
             "i": i, "j": j}
        r.update({n: float(v) for n, v in zip(ctx.param_names, vals)})
        r.update(start="cold", status="failed", message=msg, motion="failed", period=0,
                 section=ctx.settings.section, label="failed")
        rows.append(r)
    return _ChunkOut(chunk["chunk"], chunk["chain"], pd.DataFrame(rows), pd.DataFrame(),
                     np.full(system.nx, np.nan), 0, False)


def orbit_diagram(system, param: str, values, **kw) -> SweepResult:
    """A 1-D sweep of ``param`` (a bifurcation/orbit diagram); the same
    keywords as :func:`sweep`.  Strictly, a brute-force diagram shows the
    attractors reached from the start states, not the unstable branches a
    continuation would find."""
    return sweep(system, {param: values}, **kw)


def hysteresis(result: SweepResult, *, model: str | None = None, rtol: float = 1e-2) -> pd.DataFrame:
    """Compare the up and down sweeps of a warm ``"both"`` sweep point by point.

    Parameters
    ----------
    result : SweepResult
        With directions "up" and "down".
    model : str, optional
        Restrict to one model.
    rtol : float
        Tolerance of :func:`casgear.dynamics.same_attractor` (relative to
        the attractor size), on the full state samples.  Different labels
        always mean different attractors; chaotic and quasi-periodic sets
        with one label are compared by their quantiles (25 % of the size:
        two 200-sample clouds of one chaotic set differ by up to ~10 %).

    Returns
    -------
    DataFrame with columns ``model, i, j``, the swept values, ``label_up``,
    ``label_down``, ``lle_up``, ``lle_down`` and ``same`` (False where the
    two sweeps reached different attractors: coexistence, hysteresis).
    """
    from casgear.dynamics.classify import same_attractor

    P, S = result.points, result.samples
    if model is not None:
        P = P[P["model"] == model]
        S = S[S["model"] == model] if len(S) else S
    states = [c[3:] for c in P.columns if c.startswith("xf_")]
    params = [c for c in (result.params or []) if c in P.columns] or \
        [c for c in P.columns if c not in _POINT_COLUMNS and not c.startswith(("xf_", "x0_", "lyap_"))]
    up, dn = P[P["direction"] == "up"], P[P["direction"] == "down"]
    if up.empty or dn.empty:
        return pd.DataFrame(columns=["model", "i", "j", *params, "label_up", "label_down", "lle_up", "lle_down",
                                     "same"])
    m = up.merge(dn, on=["model", "i", "j"], suffixes=("_up", "_down"))
    groups = {k: g[states].to_numpy() for k, g in S.groupby(["model", "point"])} if len(S) else {}
    rows = []
    for _, r in m.iterrows():
        A, B = groups.get((r["model"], r["point_up"])), groups.get((r["model"], r["point_down"]))
        if r["label_up"] != r["label_down"]:
            same = False
        elif A is None or B is None or len(A) == 0 or len(B) == 0:
            same = True
        else:
            same = same_attractor(A, B, rtol=rtol, cloud=r["motion_up"] != "periodic")
        rows.append({"model": r["model"], "i": r["i"], "j": r["j"],
                     **{n: r[f"{n}_up"] for n in params}, "label_up": r["label_up"],
                     "label_down": r["label_down"], "lle_up": r["lle_up"], "lle_down": r["lle_down"],
                     "same": bool(same)})
    return pd.DataFrame(rows).sort_values(["model", "j", "i"]).reset_index(drop=True)


_POINT_COLUMNS = {"model", "direction", "point", "chain", "i", "j", "start", "status", "message", "motion",
                  "period", "section", "period_fault", "label", "n_distinct", "size", "residual", "divergence", "lle",
                  "cycle0", "cycle_final", "wall_s"}
