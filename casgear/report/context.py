"""Where a study runs: output directory, run sizes, the two default models
(built once per process), checkpointed sweeps and phase portraits."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from casgear.errors import InputError, Status
from casgear.report.modes import MODELS, VARIABLE, Mode
from casgear.report.records import Figure

__all__ = ["StudyContext", "Portrait", "SweepPair"]


_BUILT: dict[str, tuple[Any, Any, Any]] = {}


def _build(kind: str):
    """(spec, tvms, System) of the health or fault default model, built once
    per process (the TVMS over the fault period takes ~1 s)."""
    hit = _BUILT.get(kind)
    if hit is None:
        import warnings

        from casgear.diagnosis.maps import built
        from casgear.model import default_tvms
        from casgear.spec import load_model

        spec = load_model(MODELS[kind])
        with warnings.catch_warnings():
            # Sainsot's fit range warning: documented in docs/stiffness.md, said once per run in the report
            warnings.simplefilter("ignore")
            tvms = default_tvms(spec)
            system = built(spec)        # the process's one System of this model (the map's too): the same
            #                             as build_planetary(spec, tvms=tvms), its pickle bit for bit
        hit = _BUILT[kind] = (spec, tvms, system)
    return hit


@dataclass
class Portrait:
    """One operating point of a phase-portrait study, for one model.

    ``traces`` maps the section ("mesh", and "fault" for the fault system) to
    a :class:`casgear.plots.Trace`; ``labels`` to the motion label in that
    section; ``lle`` is the largest Lyapunov exponent (per unit tau).
    """

    kind: str
    omega: float
    backlash: float
    traces: dict[str, Any]
    labels: dict[str, str]
    motions: dict[str, tuple[str, int]]
    lle: float
    amplitude: float
    status: Status

    @property
    def ok(self) -> bool:
        return self.status.ok


@dataclass
class SweepPair:
    """The health and fault sweeps over the same values (cold starts: point
    ``i`` of one matches point ``i`` of the other), and the fault sweep in
    its own section (one sample per fault period)."""

    health: Any
    fault: Any
    fault_fs: Any

    def __iter__(self):  # h, f, ff = ctx.sweep_pair(...)
        return iter((self.health, self.fault, self.fault_fs))


class StudyContext:
    """Where a study runs: output directory, run sizes, resume flag, models.

    Parameters
    ----------
    out : path
        The reproduce output directory (figures go to ``out/figures``,
        sweeps to ``out/sweeps``).
    mode : Mode
    resume : bool
        Continue interrupted sweeps (and reuse finished ones) found in
        ``out/sweeps``.
    workers : int, optional
        Override the mode's worker count.
    show_progress : bool
    """

    def __init__(self, out: str | Path, mode: Mode, *, resume: bool = False, workers: int | None = None,
                 show_progress: bool = True):
        self.out = Path(out)
        self.mode = mode
        self.resume = bool(resume)
        self.workers = workers if workers is not None else mode.workers
        self.show_progress = show_progress
        self.fig_dir = self.out / "figures"
        self.sweep_dir = self.out / "sweeps"
        self.fig_dir.mkdir(parents=True, exist_ok=True)
        self.sweep_dir.mkdir(parents=True, exist_ok=True)
        self.sweeps: dict[str, dict[str, Any]] = {}
        self._pms: dict[str, Any] = {}
        #: figures being drawn by the worker pool (:meth:`save`), and whether to use it
        self._renders: list[tuple[Any, Path]] = []
        self.render_in_pool = True
        self._executor = None  # the thread of background()
        self._builds: dict[str, Any] = {}  # period maps being compiled by the pool (prepare())

    # models -------------------------------------------------------------
    def spec(self, kind: str):
        return _build(kind)[0]

    def tvms(self, kind: str):
        return _build(kind)[1]

    def system(self, kind: str):
        return _build(kind)[2]

    def prepare(self, kinds: Sequence[str] = ("health", "fault")) -> None:
        """Start compiling the period maps of ``kinds`` in the worker pool,
        one model per worker, while this process goes on (the C compiler is
        most of a cold start: ~5 s per model, and two compile side by side
        on two cores).  :meth:`period_map` waits for its model's build and
        then finds the library in the compiled-code cache; a build that
        failed there is simply done again (and fails with its own message)
        in this process.  Nothing happens with one worker."""
        pool = self._pool()
        if pool is None:
            return
        for kind in kinds:
            if kind not in self._pms and kind not in self._builds:
                self._builds[kind] = pool.submit(_prebuild_period_map, (self.system(kind),
                                                                        self.mode.steps_per_period))

    def period_map(self, kind: str):
        pm = self._pms.get(kind)
        build = self._builds.pop(kind, None)
        if pm is None and build is not None:
            pool = self._pool()
            while pool is not None and not build.done():
                pool.wait([build])
        if pm is None:
            import warnings

            from casgear.solve import period_map

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                pm = self._pms[kind] = period_map(self.system(kind), steps_per_period=self.mode.steps_per_period)
        return pm

    def samples_for(self, kind: str) -> int:
        """Mesh-period samples per point: ``samples_health``, or whole fault
        periods for the fault system."""
        if kind == "fault" or self.system(kind).period_cycles > 1:
            return self.mode.fault_periods * self.system(kind).period_cycles
        return self.mode.samples_health

    # sweeps -------------------------------------------------------------
    def sweep(self, name: str, kind: str, params, *, fix: Mapping[str, float] | None = None,
              lyapunov: bool = True, samples: int | None = None, transient: int | None = None,
              chunk_size: int | None = None):
        """A checkpointed sweep of the health or fault model into
        ``out/sweeps/<name>`` (mesh section, cold starts: the paper's
        protocol), resumed when the context resumes.

        Returns the SweepResult; its wall time is recorded in :attr:`sweeps`.
        """
        from casgear.dynamics import sweep

        system = self.system(kind)
        n_samp = samples if samples is not None else self.samples_for(kind)
        axes = dict(params) if isinstance(params, Mapping) else dict([params])
        if chunk_size is None and self.mode.chunks:
            n = int(np.prod([np.size(v) for v in axes.values() if np.ndim(v) > 0]))
            chunk_size = max(1, -(-n // int(self.mode.chunks)))
        t0 = time.perf_counter()
        res = sweep(system, axes, fix=fix, transient=self.mode.transient_setting() if transient is None else transient,
                    samples=n_samp, integrator=self.period_map(kind), section="mesh",
                    lyapunov=lyapunov, keep_samples=n_samp, workers=self.workers,
                    chunk_size=chunk_size, out=self.sweep_dir / name, resume=self.resume,
                    show_progress=self.show_progress, classify={"rtol": self.mode.rtol},
                    meta={"study_sweep": name, "model_file": MODELS[kind], "reproduce_mode": self.mode.name})
        wall = time.perf_counter() - t0
        ex = res.meta.get("execution", {})
        # compute_s: the sweep's own execution time when it ran (a resumed or reloaded sweep keeps it)
        self.sweeps[name] = {"model": MODELS[kind], "points": int(len(res.points)), "wall_s": round(wall, 2),
                             "compute_s": round(float(ex.get("wall_s", wall)), 2),
                             "backend": ex.get("backend"), "workers": ex.get("workers"),
                             "resumed_chunks": ex.get("resumed_chunks"),
                             "dir": str(Path("sweeps") / name)}
        return res

    def sweep_pair(self, name: str, params, *, fix: Mapping[str, float] | None = None,
                   then: Any = None) -> SweepPair:
        """The health and the fault model swept over the same ``params``
        (``<name>-health``, ``<name>-fault``), and the fault sweep's fault
        section: the pair every health-vs-fault comparison starts from.

        ``then(health_result)``, when given, is called between the two
        sweeps: the place to start work on the health sweep with
        :meth:`background` while the fault sweep runs."""
        h = self.sweep(f"{name}-health", "health", params, fix=fix)
        if then is not None:
            then(h)
        f = self.sweep(f"{name}-fault", "fault", params, fix=fix)
        return SweepPair(h, f, self.fault_section(f))

    def background(self, fn, *args, **kwargs):
        """Run ``fn(*args, **kwargs)`` in a thread of this process and return
        its :class:`concurrent.futures.Future` (``.result()`` waits, and
        raises what ``fn`` raised).

        For in-process work that depends on one sweep only (the continuation
        of its periodic intervals) while the next sweeps run in the worker
        pool: this process only waits for the pool then, so the thread gets
        the CPU that would otherwise idle.  ``fn`` must not use the pool or
        matplotlib (neither is shared between threads); its result does not
        depend on the timing."""
        import concurrent.futures

        if self._executor is None:
            self._executor = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="casgear-study")
        return self._executor.submit(fn, *args, **kwargs)

    def fault_section(self, result):
        """:func:`casgear.dynamics.fault_section` of a fault-model sweep, at this mode's ``rtol``."""
        from casgear.dynamics import fault_section

        return fault_section(result, self.system("fault").period_cycles, rtol=self.mode.rtol)

    @staticmethod
    def no_lle(result):
        """A copy without the LLE column's values (figures drawing it once)."""
        from casgear.dynamics import SweepResult

        P = result.points.copy()
        P["lle"] = np.nan
        return SweepResult(P, result.samples, dict(result.meta), result.path, result.complete)

    # figures ------------------------------------------------------------
    def save(self, fig, stem: str, caption: str, paper: str = "") -> Figure:
        """Save a matplotlib figure as ``figures/<stem>.png`` (atomic) and
        return its record.

        With worker processes (``workers`` not 1) the figure is pickled and
        drawn by the persistent worker pool while this process goes on (the
        next figure, the next sweep): drawing (text layout, rasterising, PNG
        encoding) is most of a figure's cost.  :meth:`finish_figures` waits
        for them; a figure that does not pickle is drawn here."""
        import pickle

        from casgear.plots import save_figure

        path = self.fig_dir / f"{stem}.png"
        pool = self._figure_pool()
        blob = None
        if pool is not None:
            try:
                blob = pickle.dumps(fig, protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:  # noqa: BLE001 - an unpicklable artist: draw it here
                blob = None
        if blob is None:
            save_figure(fig, path, dpi=self.mode.dpi)
        else:
            import matplotlib.pyplot as plt

            from casgear.plots.base import render_pickled_figure

            plt.close(fig)
            self._renders.append((pool.submit(render_pickled_figure, (blob, str(path), self.mode.dpi)), path))
        return Figure(str(path.relative_to(self.out)), caption, paper)

    def _figure_pool(self):
        return self._pool() if self.render_in_pool else None

    def _pool(self):
        """The persistent worker pool of the sweeps, or None with one worker."""
        if self.workers == 1:
            return None
        from casgear.dynamics import default_workers
        from casgear.dynamics.pool import worker_pool

        return worker_pool(self.workers or default_workers()) if (self.workers or default_workers()) > 1 else None

    def finish_figures(self) -> None:
        """Wait until every figure given to the worker pool is written;
        raise :class:`casgear.errors.SolverError` naming those that were not."""
        if not self._renders:
            return
        from casgear.dynamics.pool import worker_pool
        from casgear.errors import SolverError

        pool = worker_pool(1)
        tasks = [t for t, _ in self._renders]
        while not all(t.done() for t in tasks):
            pool.wait([t for t in tasks if not t.done()])
        bad = []
        for t, path in self._renders:
            try:
                t.result()
            except Exception as exc:  # noqa: BLE001 - reported below
                bad.append(f"{path.name} ({type(exc).__name__}: {exc})")
        self._renders = []
        if bad:
            raise SolverError(f"figures not written: {'; '.join(bad)}")

    # phase portraits ----------------------------------------------------
    def portraits(self, name: str, points: Sequence[Mapping[str, float]]) -> dict[str, list[Portrait]]:
        """Phase portraits and Poincaré maps of both models at a few points.

        The attractor of each point (transient, Poincaré samples, LLE) comes
        from a checkpointed "sweep" over the listed points (one per chunk, so
        they run in parallel and resume); the drawn trajectory is a dense
        continuation of ``dense_periods`` mesh periods from each point's
        final state (RK4 steps of the same compiled map).

        Parameters
        ----------
        name : str
            Sweep directory stem (``<name>-health``, ``<name>-fault``).
        points : sequence of {"omega": .., "backlash": ..}
            Every point must set the same parameters.

        Returns
        -------
        {"health": [Portrait, ...], "fault": [...]} in the order of ``points``.
        """
        from casgear.dynamics import along, signal_rate
        from casgear.dynamics.results import POINTS
        from casgear.plots import Trace, signal_label

        names = sorted(points[0])
        out: dict[str, list[Portrait]] = {}
        mode = self.mode
        for kind in ("health", "fault"):
            system = self.system(kind)
            pc = system.period_cycles
            n_samp = mode.portrait_health if kind == "health" else mode.portrait_fault_periods * pc
            varying = [k for k in names if len({float(p[k]) for p in points}) > 1]
            if len(varying) != 1:
                raise InputError(f"portraits: the points must differ in exactly one parameter, got {varying}")
            var = varying[0]
            fix = {k: float(points[0][k]) for k in names if k != var}
            vals = np.array([float(p[var]) for p in points])
            res = self.sweep(f"{name}-{kind}", kind, {var: vals}, fix=fix, samples=n_samp, chunk_size=1)
            fres = self.fault_section(res) if pc > 1 else None
            pm = self.period_map(kind)
            lst = []
            for q, pt in enumerate(points):
                row = res.points[np.isclose(res.points[var], vals[q])].iloc[0]
                pvec = system.p({**fix, var: float(vals[q])})
                S = res.samples[res.samples["point"] == row["point"]]
                omega, b = float(pvec[system.param_index("omega")]), float(pvec[system.param_index("backlash")])
                T = system.base_period(pvec)
                labels = {"mesh": str(row["label"])}
                motions = {"mesh": (str(row["motion"]), int(row["period"]))}
                if fres is not None:
                    fr = fres.points[fres.points["point"] == row["point"]].iloc[0]
                    labels["fault"] = str(fr["label"])
                    motions["fault"] = (str(fr["motion"]), int(fr["period"]))
                if row["status"] != "ok" or len(S) == 0:
                    st = Status(str(row["status"]), str(row.get("message") or "")) if row["status"] != "ok" else \
                        Status("failed", "no Poincaré samples")
                    lst.append(Portrait(kind, omega, b, {}, labels, motions, float(row["lle"]), float("nan"), st))
                    continue
                xf = POINTS.final_state(row, system.states)
                tau_d, Xd = pm.dense(xf, pvec, mode.dense_periods, cycle0=int(row["cycle_final"]))
                outs, rts = along(system, tau_d, Xd, pvec, rates=(VARIABLE,))  # the excitation once per phase
                y, yd = outs[VARIABLE], rts[VARIABLE]
                tau_s = S["tau"].to_numpy()
                Xs = S[list(system.states)].to_numpy()
                y_s = S[VARIABLE].to_numpy()
                yd_s = signal_rate(system, VARIABLE, tau_s, Xs, pvec)
                lab, unit = signal_label(system, VARIABLE)
                traces = {}
                for sec in (("mesh", "fault") if pc > 1 else ("mesh",)):
                    sel = np.ones(len(S), bool) if sec == "mesh" else (S["cycle"].to_numpy() % pc == 0)
                    guess = labels[sec] + f"; LLE {float(row['lle']):+.3f}"
                    traces[sec] = Trace(label=kind, omega=omega, backlash=b, section=sec, period_cycles=pc, T=T,
                                        signal=VARIABLE, signal_label=lab, signal_unit=unit, tau=tau_d, y=y,
                                        ydot=yd, tau_p=tau_s[sel], y_p=y_s[sel], ydot_p=yd_s[sel],
                                        period_guess=guess)
                lst.append(Portrait(kind, omega, b, traces, labels, motions, float(row["lle"]),
                                    float(np.ptp(y_s)), Status()))
            out[kind] = lst
        return out


def _prebuild_period_map(system, steps_per_period: int) -> None:
    """A worker's job of :meth:`StudyContext.prepare`: build (compile and
    cache) the period map of ``system``."""
    import warnings

    from casgear.solve import period_map

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        period_map(system, steps_per_period=steps_per_period)
