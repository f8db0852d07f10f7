"""Where a sweep's chunks of points run: this process, local processes, a Dask cluster.

A chunk (:class:`_Task`) is the unit of work and of checkpointing.  Every
backend offers ``submit(task) -> future``, ``wait(futures) -> finished``
and ``close(cancel)``; the sweep driver (:mod:`casgear.dynamics.sweep`)
does not know which one runs.

* :class:`_Serial` (``workers=1``): in this process, one chunk per ``wait``
  so that every finished chunk is checkpointed before the next starts.
* :class:`_Processes` (``workers=N``): a spawn-context
  ``ProcessPoolExecutor``, all workers started at once with one BLAS thread
  each; ``__main__`` hidden while they start.
* :class:`_Dask` (``scheduler=ADDRESS`` or a ``distributed.Client``): the
  context scattered once (``broadcast=True``).

Workers get the System, the settings and the period map once (the map
pickles as its compiled library's path: a worker loads it, it generates and
compiles nothing).
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import pickle
import sys
import time
import types
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from casgear.dynamics.point import _compute_point, _Settings, fault_period
from casgear.dynamics.results import POINTS
from casgear.solve.poincare import solver_for

__all__ = ["default_workers"]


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


_WORKER_CTX: _Context | None = None


def _pm_for(ctx: _Context):
    # the map travels with the context; else it is built once per System (cached on it, by content)
    return ctx.pm if ctx.pm is not None else solver_for(ctx.system, ctx.settings.integrator)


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
        m = a.motion
        pf, label = fault_period(m, system.period_cycles)
        row = POINTS.row(
            key={"direction": task.direction, "point": pid, "chain": task.chain, "i": i, "j": j},
            params=dict(zip(ctx.param_names, vals)),
            motion=dict(start="warm" if warm_here else "cold", status=a.status.code, message=a.status.message,
                        motion=m.kind, period=m.period, section=m.section, period_fault=pf, label=label,
                        n_distinct=m.n_distinct, size=m.size, residual=m.residual, divergence=m.divergence,
                        lle=a.lle if st.lyapunov else float("nan")),
            exponents=a.exponents[:st.lyapunov] if st.lyapunov > 1 else (),
            cycles=(prev_c if warm_here else 0, a.cycle_final), states=sname,
            x0=a.x0 if a.x0 is not None else np.full(system.nx, np.nan), x_final=a.x_final, wall_s=wall)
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


def _failed_chunk(system, chunk: dict, ctx: _Context, exc: BaseException) -> _ChunkOut:
    msg = f"worker error: {type(exc).__name__}: {exc}".replace("\n", " ")[:500]
    rows = []
    for (pid, i, j, *vals) in chunk["points"]:
        r = dict(zip(POINTS.key, (system.name, chunk["direction"], pid, chunk["chain"], i, j)))
        r.update({n: float(v) for n, v in zip(ctx.param_names, vals)})
        r.update(start="cold", status="failed", message=msg, motion="failed", period=0,
                 section=ctx.settings.section, label="failed")
        rows.append(r)
    return _ChunkOut(chunk["chunk"], chunk["chain"], pd.DataFrame(rows), pd.DataFrame(),
                     np.full(system.nx, np.nan), 0, False)
