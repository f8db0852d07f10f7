"""Where a sweep's chunks of points run: this process, local processes, a Dask cluster.

A chunk (:class:`_Task`) is the unit of work and of checkpointing.  Every
backend offers ``submit(task) -> future``, ``wait(futures) -> finished``
and ``close(cancel)``; the sweep driver (:mod:`casgear.dynamics.sweep`)
does not know which one runs.  A future's ``result()`` returns the chunk's
:class:`_ChunkOut` or raises: then the chunk could not be computed (its
worker was lost, the cluster went away) and its points are *missing*, never
results.

* :class:`_Serial` (``workers=1``): in this process, one chunk per ``wait``
  so that every finished chunk is checkpointed before the next starts.
* :class:`_Processes` (``workers=N``): the process's persistent
  :class:`~casgear.dynamics.pool.WorkerPool` (started once, reused by every
  later sweep; workers die with their parent, a dead worker is replaced and
  its chunk rerun).
* :class:`_Dask` (``scheduler=ADDRESS`` or a ``distributed.Client``): the
  model scattered once (``broadcast=True``); lost workers are Dask's to
  replace, a cluster left without workers ends the sweep with the missing
  points named.

Workers get the model -- the System and its period map, which pickles as
its compiled library's path: a worker loads it, it generates and compiles
nothing -- once (:class:`_Model`, cached in the worker under a token), and
the sweep's settings (:class:`_Context`, small) with every chunk.
"""
from __future__ import annotations

import math
import os
import pickle
import re
import socket
import time
import uuid
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from casgear.dynamics.point import _compute_point, _Settings, batch_transients, fault_period
from casgear.dynamics.results import POINTS
from casgear.errors import InputError, stop_requested
from casgear.solve.simulation import solver_for, static_state

__all__ = ["default_workers"]


@dataclass(frozen=True)
class _Model:
    """What a worker loads once per model: the System and its period map
    (the map pickles as its compiled library's path)."""

    system: Any
    pm: Any = None


@dataclass(frozen=True)
class _Context:
    """What every chunk of one sweep needs besides the model: the settings and the sweep axes."""

    token: str
    settings: _Settings
    base_p: np.ndarray
    param_idx: tuple[int, ...]
    param_names: tuple[str, ...]
    #: "batch": a cold chunk's transients run as lanes of the batch kernel (:func:`_batch_pre`); "scalar":
    #: point after point (the sweep's ``kernel`` option, resolved by the driver).
    kernel: str = "scalar"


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


def _pm_for(model: _Model, st: _Settings):
    # the map travels with the model; else it is built once per System (cached on it, by content)
    return model.pm if model.pm is not None else solver_for(model.system, st.integrator)


def _run_task(model: _Model, ctx: _Context, task: _Task) -> _ChunkOut:
    """One chunk of points (in whatever process runs it)."""
    import warnings as _w

    system, st = model.system, ctx.settings
    with _w.catch_warnings():
        _w.simplefilter("ignore")  # the driver already reported fallbacks
        pm = _pm_for(model, st)
    prev_x = None if task.x0 is None else np.asarray(task.x0, dtype=float)
    prev_c = int(task.cycle0)
    prow, srows = [], []
    sname = list(system.states)
    pvs = []
    for (pid, i, j, *vals) in task.points:
        p = ctx.base_p.copy()
        for k, v in zip(ctx.param_idx, vals):
            p[k] = v
        pvs.append(p)
    pre, pre_wall = _batch_pre(model, ctx, task, pm, pvs)
    for q, (pid, i, j, *vals) in enumerate(task.points):
        p = pvs[q]
        warm_here = task.warm and prev_x is not None
        t0 = time.perf_counter()
        a = _compute_point(pm, system, p, prev_x if warm_here else None, prev_c if warm_here else 0, st,
                           pre=pre[q])
        wall = time.perf_counter() - t0 + pre_wall[q]
        m = a.motion
        pf, label = fault_period(m, system.period_cycles)
        row = POINTS.row(
            key={"direction": task.direction, "point": pid, "chain": task.chain, "i": i, "j": j},
            params=dict(zip(ctx.param_names, vals)),
            motion=dict(start="warm" if warm_here else "cold", status=a.status.code, message=a.status.message,
                        motion=m.kind, period=m.period, section=m.section, period_fault=pf, label=label,
                        n_distinct=m.n_distinct, size=m.size, residual=m.residual, divergence=m.divergence,
                        lle=a.lle if st.lyapunov else float("nan"), transient=a.transient,
                        diverged_period=a.diverged_period, diverged_tau=a.diverged_tau),
            exponents=a.exponents[:st.lyapunov] if st.lyapunov > 1 else (),
            cycles=(prev_c if warm_here else 0, a.cycle_final), states=sname,
            x0=a.x0 if a.x0 is not None else np.full(system.nx, np.nan), x_final=a.x_final, wall_s=wall)
        prow.append(row)
        n_s = len(a.samples)
        keep = slice(None) if st.keep_samples is None else slice(max(n_s - st.keep_samples, 0), None)
        if n_s:  # the columns of this point's samples (one frame per chunk below, not one per point)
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
            srows.append({k: np.asarray(v)[keep] for k, v in sd.items()})
        ok = a.status == "ok" and np.all(np.isfinite(a.x_final))
        prev_x, prev_c = (a.x_final, a.cycle_final) if ok else (None, 0)
    points = pd.DataFrame(prow)
    points.insert(0, "model", system.name)
    samples = pd.DataFrame({k: np.concatenate([r[k] for r in srows]) for k in srows[0]}) if srows else pd.DataFrame()
    if len(samples):
        samples.insert(0, "model", system.name)
    xf = prev_x if prev_x is not None else np.full(system.nx, np.nan)
    return _ChunkOut(task.chunk, task.chain, points, samples, xf, prev_c, prev_x is not None)


#: Cold starts a chunk needs for its transients to run on the batch kernel (a single lane gains nothing).
BATCH_MIN_LANES = 2


def _batch_pre(model: _Model, ctx: _Context, task: _Task, pm, pvs: list) -> tuple[list, np.ndarray]:
    """The transients of a cold chunk's points as lanes of the batch kernel (``ctx.kernel == "batch"``;
    :func:`casgear.dynamics.point.batch_transients`), one record per point for ``_compute_point(pre=)``
    (None: the point runs its transient itself, as every point of a warm chunk or of the scalar kernel),
    and the batch's wall time shared out over the points by the base periods each lane ran."""
    n = len(pvs)
    none = [None] * n, np.zeros(n)
    if ctx.kernel != "batch" or task.warm or n < BATCH_MIN_LANES:
        return none
    from casgear.dynamics.batch import batch_map_for

    system, st = model.system, ctx.settings
    bm = batch_map_for(system, pm)  # kept per process: a worker builds (loads) it once per model
    if bm is None:
        return none
    t0 = time.perf_counter()
    idx, XS = [], []
    for q, p in enumerate(pvs):  # the cold start of each point (a point whose start fails runs scalar: its message)
        try:
            xs = static_state(system, p) if st.x0 is None else np.asarray(st.x0, dtype=float)
        except Exception:  # noqa: BLE001 - recorded by the point's own scalar run
            if stop_requested():
                raise KeyboardInterrupt from None
            continue
        if np.all(np.isfinite(xs)):
            idx.append(q)
            XS.append(np.asarray(xs, dtype=float))
    if len(idx) < BATCH_MIN_LANES:
        return none
    try:
        got = batch_transients(bm, system, np.vstack([pvs[q] for q in idx]), np.vstack(XS), st, pm)
    except Exception:  # noqa: BLE001 - the kernel failed (no memory for its work space): the scalar path
        if stop_requested():
            raise KeyboardInterrupt from None
        return none
    pre = [None] * n
    work = np.zeros(n)
    for q, g in zip(idx, got):
        pre[q] = g
        work[q] = g.diverged if g.diverged else max(len(g.H), 1)
    wall = time.perf_counter() - t0
    return pre, wall * work / max(float(work.sum()), 1.0)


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

    n_workers = 1

    def __init__(self, model: _Model, ctx: _Context):
        self.model, self.ctx = model, ctx

    def submit(self, task):
        return _Done(task)

    def wait(self, futs):
        f = futs[0]
        task, f._v = f._v, None
        try:
            f._v = _run_task(self.model, self.ctx, task)
        except Exception as exc:  # noqa: BLE001 - re-raised by result()
            f._e = exc
        return [f]

    def close(self, cancel=False):
        pass

    def events(self) -> list[str]:
        return []


def _payload(model: _Model) -> tuple[str, bytes]:
    """Token and pickled bytes of a model, made once per System and map
    (cached on the System): every sweep of the same model in this process
    sends workers the same token, and a worker that holds it loads nothing."""
    pm = model.pm

    def make():
        return uuid.uuid4().hex, pickle.dumps(model, protocol=pickle.HIGHEST_PROTOCOL), pm

    token, blob, _ = model.system.cached(("pool-payload", id(pm)), make)
    return token, blob


class _Processes:
    """Local worker processes: the persistent pool of this process
    (:func:`casgear.dynamics.pool.worker_pool`), or a pool of this sweep's
    own when the model refers to the main script (its classes must be
    importable in the workers, so ``__main__`` cannot be hidden) or another
    thread holds the persistent one."""

    def __init__(self, model: _Model, ctx: _Context, n: int):
        from casgear.dynamics.pool import WorkerPool, worker_pool

        self.ctx, self.n_workers = ctx, int(n)
        self.token, blob = _payload(model)
        self._own = None
        if b"__main__" not in blob:
            pool = worker_pool(self.n_workers)
            self._hold = pool.acquire()
            if self._hold.__enter__():
                self.pool = pool
            else:
                self._hold.__exit__(None, None, None)
                self.pool = self._own = WorkerPool(self.n_workers)
        else:
            self._hold = None
            self.pool = self._own = WorkerPool(self.n_workers, hide_main=False)
        self.pool.register(self.token, blob)
        self.group = object()
        self._events0 = len(self.pool.events)
        self.cpu0 = self.pool.cpu_seconds()

    def submit(self, task):
        return self.pool.submit(_run_task, (self.ctx, task), token=self.token, group=self.group)

    def wait(self, futs):
        return self.pool.wait(futs, limit=self.n_workers)

    def events(self) -> list[str]:
        """Worker deaths during this sweep (one line each)."""
        return self.pool.events[self._events0:]

    def close(self, cancel=False):
        if cancel:
            self.pool.cancel(self.group)
        if self._own is not None:
            self._own.shutdown()
        elif self._hold is not None:
            self._hold.__exit__(None, None, None)
            self._hold = None


#: Seconds a Dask cluster may have no worker before the sweep gives up on it
#: (the environment variable ``CASGEAR_DASK_NO_WORKERS_TIMEOUT`` overrides it).
DASK_NO_WORKERS_TIMEOUT = 60.0
#: Seconds to connect to a Dask scheduler.
DASK_CONNECT_TIMEOUT = 10.0

_ADDRESS = re.compile(r"^(?:(?P<proto>[a-z]+)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(?P<port>[0-9]{1,5})$")


def check_scheduler(address: Any, timeout: float = 3.0) -> Any:
    """Check a Dask scheduler address before anything else happens: its
    syntax (``[tcp://]host:port``) and that something listens there (a TCP
    connection within ``timeout`` seconds).  A ``distributed.Client`` is
    returned as is.

    Raises
    ------
    InputError
        Naming the address and what is wrong with it.
    """
    if not isinstance(address, str):
        if type(address).__name__ == "Client" and hasattr(address, "submit"):
            return address
        raise InputError(f"scheduler = {address!r}: must be an address like tcp://host:8786 or a distributed.Client")
    addr = address.strip()
    if addr.startswith("inproc://"):
        return addr
    m = _ADDRESS.match(addr)
    if m is None:
        raise InputError(f"scheduler = {address!r}: not a Dask scheduler address; must be [tcp://]host:port, "
                         f"e.g. tcp://10.0.0.5:8786")
    proto = m["proto"] or "tcp"
    if proto not in ("tcp", "tls", "ws", "wss", "ucx"):
        raise InputError(f"scheduler = {address!r}: protocol {proto!r} unknown; use tcp://host:port")
    port = int(m["port"])
    if not 1 <= port <= 65535:
        raise InputError(f"scheduler = {address!r}: port {port} must be 1..65535")
    host = m["host"].strip("[]")
    if proto in ("tcp", "tls", "ws", "wss"):
        try:
            with socket.create_connection((host, port), timeout=timeout):
                pass
        except OSError as exc:
            why = exc.strerror or type(exc).__name__
            if isinstance(exc, socket.timeout):
                why = f"no answer within {timeout:g} s"
            raise InputError(f"scheduler = {address!r}: cannot connect to {host}:{port} ({why}); is the Dask "
                             f"scheduler running there?") from None
    return addr if m["proto"] else f"tcp://{addr}"


def _env_seconds(name: str, default: float) -> float:
    text = os.environ.get(name, "").strip()
    if not text:
        return default
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name} = {text!r} (seconds): must be a positive number")
    return v


class _Dask:
    def __init__(self, model: _Model, ctx: _Context, scheduler, *, no_workers_timeout: float | None = None):
        import distributed

        self.ctx = ctx
        self.address = scheduler if isinstance(scheduler, str) else getattr(scheduler, "scheduler", None)
        self._own = not isinstance(scheduler, distributed.Client)
        if self._own:
            addr = check_scheduler(scheduler)
            try:
                self.client = distributed.Client(addr, timeout=DASK_CONNECT_TIMEOUT)
            except (OSError, TimeoutError) as exc:
                raise InputError(f"scheduler = {scheduler!r}: no Dask scheduler answered within "
                                 f"{DASK_CONNECT_TIMEOUT:g} s ({type(exc).__name__})") from None
        else:
            self.client = scheduler
        if no_workers_timeout is None:
            no_workers_timeout = _env_seconds("CASGEAR_DASK_NO_WORKERS_TIMEOUT", DASK_NO_WORKERS_TIMEOUT)
        self.no_workers_timeout = float(no_workers_timeout)
        self.model_future = self.client.scatter(model, broadcast=True, hash=False)
        self._wait = distributed.wait
        self._since_no_workers: float | None = None

    def submit(self, task):
        return self.client.submit(_run_task, self.model_future, self.ctx, task, pure=False)

    def wait(self, futs):
        from concurrent.futures import CancelledError

        from casgear.dynamics.pool import WorkerLost

        futs = list(futs)
        while True:
            try:
                done = set(self._wait(futs, timeout=2.0, return_when="FIRST_COMPLETED").done)
            except (TimeoutError, OSError):
                done = set()
            except CancelledError:  # FuturesCancelledError: the scheduler dropped them
                done = {f for f in futs if f.done()} or set(futs)
            if done:
                return done
            n = self.n_workers
            if n:
                self._since_no_workers = None
            elif self._since_no_workers is None:
                self._since_no_workers = time.perf_counter()
            elif time.perf_counter() - self._since_no_workers > self.no_workers_timeout:
                raise WorkerLost(f"the Dask cluster{' at ' + self.address if self.address else ''} has had no "
                                 f"worker for {self.no_workers_timeout:g} s")

    def events(self) -> list[str]:
        return []

    def failure_reason(self, exc: BaseException) -> str:
        """Why a chunk's future failed, in words (the chunk is missing, not a result)."""
        from concurrent.futures import CancelledError

        where = f" at {self.address}" if self.address else ""
        if isinstance(exc, CancelledError):
            return (f"the Dask cluster{where} lost its workers and cancelled the work "
                    f"({self.n_workers} worker(s) left)")
        if type(exc).__name__ == "KilledWorker":
            return f"the Dask worker running it died on every attempt (cluster{where})"
        return f"{type(exc).__name__}: {exc}".replace("\n", " ")[:300]

    def close(self, cancel=False):
        if self._own:
            import contextlib

            with contextlib.suppress(Exception):
                self.client.close(timeout=5)

    @property
    def n_workers(self) -> int:
        try:
            return len(self.client.scheduler_info().get("workers", {}))
        except Exception:  # noqa: BLE001 - a lost connection counts as no workers
            return 0
