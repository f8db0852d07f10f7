"""Sweep benchmark: a 1000-point Omega bifurcation diagram of the healthy
default model (b = 2; 500 transient + 200 sampled mesh periods, 256 RK4
steps per period), as the paper computes it.

Prints, each measured in this run:

* baseline: the bare integration floor -- one compiled ``advance`` call per
  point in a plain loop in this process (no static state, no classification,
  no tables) -- and its RK4 step rate;
* the sweep on 1 worker (in-process) and on every core (local processes),
  the speed-up, and the sweep's overhead over the floor;
* warm start (up; and up + down on two workers) against cold start: wall
  time and agreement of the motion labels and attractors.

``--kernels``: the real ``sweep`` end to end with ``kernel="scalar"`` (every
point on the scalar period map) against ``kernel="auto"`` (a chunk's cold
starts as the lanes of the batch kernel, casgear.dynamics.batch), in one
run, alternated, best of ``--repeat`` rounds, on 1 worker and on every core:
the report's Omega zoom (b = 2, 0.40..0.80, the quick mode's protocol:
auto transient up to 300 periods, 144 samples, LLE, its 12 chunks; the
healthy and the chipped-sun model, 12 fault periods sampled) and the
paper's diagram (``--points`` values, 500 + 200 periods, no LLE), beside
the bare scalar advance loop (the integration floor) of the paper's points.

The machine's load average is printed before and after: other work on the
machine makes the parallel figures worse than they are.

Usage::

    python benchmarks/bench_sweep.py              # the full benchmark
    python benchmarks/bench_sweep.py --points 200 # a quicker look
    python benchmarks/bench_sweep.py --kernels --repeat 2   # batch kernel against scalar
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np


def _cpu() -> float:
    """CPU seconds of this process, of its finished children and of the
    persistent pool's live workers (which report their CPU time after each
    task: :meth:`casgear.dynamics.pool.WorkerPool.cpu_seconds`)."""
    from casgear.dynamics import pool as _pool

    t = os.times()
    live = _pool._POOL.cpu_seconds() if _pool._POOL is not None else 0.0
    return t.user + t.system + t.children_user + t.children_system + live


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--transient", type=int, default=500)
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--steps-per-period", type=int, default=256)
    ap.add_argument("--workers", type=int, default=None, help="default: every core")
    ap.add_argument("--skip-warm", action="store_true")
    ap.add_argument("--repeat", type=int, default=1, help="rounds of the cold 1-worker / W-worker pair")
    ap.add_argument("--auto", type=int, default=0, metavar="N",
                    help="only the adaptive-transient comparison: N Omega values of the Fig 6/7 sweeps")
    ap.add_argument("--kernels", action="store_true",
                    help="only sweep(kernel='scalar') against kernel='auto' (the batch kernel), end to end: the "
                         "report's zoom (quick protocol) and the paper's --points diagram")
    ap.add_argument("--case", choices=("zoom", "fault", "paper", "all"), default="all",
                    help="with --kernels: which sweeps (zoom: health and fault)")
    args = ap.parse_args()
    if args.auto:
        return bench_auto(args.auto, args.steps_per_period, args.workers)
    if args.kernels:
        return bench_kernels(args.points, args.workers, args.repeat, args.case)

    from casgear.dynamics import default_workers, same_attractor, sweep
    from casgear.solve import static_state as _static
    from casgear.model.planetary import build_planetary
    from casgear.solve import period_map
    from casgear.spec import load_model

    W = args.workers or default_workers()
    print(f"cores available: {default_workers()}; load average before: {os.getloadavg()}")
    t = time.perf_counter()
    system = build_planetary(load_model("paper-health"))
    print(f"model build (PEM TVMS + CasADi EOM): {time.perf_counter() - t:.2f} s")
    t = time.perf_counter()
    pm = period_map(system, steps_per_period=args.steps_per_period, method="compiled")
    print(f"period map (compiled, cached): {time.perf_counter() - t:.2f} s, {pm}")
    om = np.linspace(0.1, 2.0, args.points)
    n_per = args.transient + args.samples
    kw = dict(fix={"backlash": 2.0}, transient=args.transient, samples=args.samples,
              integrator=pm, show_progress=False)

    # --- baseline: the integration floor ---------------------------------
    x0 = _static(system, system.p(omega=1.0, backlash=2.0))
    c0, t = time.process_time(), time.perf_counter()
    for w in om:
        pm.advance(x0, system.p(omega=w, backlash=2.0), n_per)
    t_floor, c_floor = time.perf_counter() - t, time.process_time() - c0
    steps = args.points * n_per * args.steps_per_period
    print(f"\nbaseline, bare advance loop, 1 core: {t_floor:.2f} s wall, {c_floor:.2f} s CPU for {args.points} "
          f"points ({steps / c_floor / 1e6:.2f} M RK4 steps per CPU second)")

    # --- the machine's own parallel scaling: W bare loops side by side ------
    # (each its share of the points, in its own process, timed between a barrier and its end): what
    # two cores of this host give to perfectly parallel work, the ceiling of any pool's speed-up
    t_par = _bare_parallel(W, om, n_per, args.steps_per_period)
    print(f"baseline, {W} bare advance loops side by side: {t_par:.2f} s wall for the same points; "
          f"the host's own speed-up {t_floor / t_par:.2f}x (ideal {W}x)")

    # --- the sweep: 1 worker and every core --------------------------------
    # CPU seconds as well as wall time: on a machine shared with other work
    # the wall-time speed-up understates what the cores would give; the
    # CPU time shows whether the parallel run wastes any work.
    best = {}
    # the persistent pool: started by the first W-worker sweep and reused by the later ones (as in
    # casgear reproduce, which runs dozens of sweeps in one process); round 1 includes its start-up
    for rnd in range(args.repeat):  # interleaved rounds; the best of each is reported
        c0, t = _cpu(), time.perf_counter()
        r1 = sweep(system, {"omega": om}, workers=1, **kw)
        t1, cpu1 = time.perf_counter() - t, _cpu() - c0
        print(f"[round {rnd + 1}] sweep, 1 worker:  {t1:6.2f} s wall, {cpu1:6.2f} s CPU; "
              f"load {os.getloadavg()[0]:.2f}")
        c0, t = _cpu(), time.perf_counter()
        rW = sweep(system, {"omega": om}, workers=W, **kw)
        tW, cpuW = time.perf_counter() - t, _cpu() - c0
        print(f"[round {rnd + 1}] sweep, {W} workers: {tW:6.2f} s wall, {cpuW:6.2f} s CPU; "
              f"the workers had {cpuW / (W * tW):.0%} of their {W} cores; speed-up {t1 / tW:.2f}x; "
              f"load {os.getloadavg()[0]:.2f}")
        for k, v in (("t1", t1), ("cpu1", cpu1), ("tW", tW), ("cpuW", cpuW)):
            best[k] = min(best.get(k, np.inf), v)
    t1, cpu1, tW, cpuW = best["t1"], best["cpu1"], best["tW"], best["cpuW"]
    print(f"sweep, 1 worker (best):   {t1:6.2f} s wall, {cpu1:6.2f} s CPU ({cpu1 / args.points * 1e3:.1f} CPU ms/point; "
          f"{(cpu1 - c_floor) / args.points * 1e3:+.1f} ms/point against the floor: static state, "
          f"classification, tables)")
    print(f"sweep, {W} workers (best): {tW:6.2f} s wall (target < 60 s), {cpuW:6.2f} s CPU")
    print(f"  speed-up {t1 / tW:.2f}x wall (target >= 1.85x); CPU-time ratio {cpuW / cpu1:.2f} "
          f"(1.00 = no parallel overhead)")
    print(f"  idle-machine projection: {cpuW / W:.1f} s wall, speed-up {W * cpu1 / cpuW:.2f}x "
          f"(the CPU seconds spread over {W} cores)")
    same = (r1.points.drop(columns="wall_s").equals(rW.points.drop(columns="wall_s"))
            and r1.samples.equals(rW.samples))
    print(f"  1-worker and {W}-worker tables identical: {same}")
    lab = r1.points["label"].value_counts()
    print("  motion counts: " + ", ".join(f"{k} {v}" for k, v in lab.items()))

    if args.skip_warm:
        print(f"\nload average after: {os.getloadavg()}")
        return
    # --- warm versus cold ------------------------------------------------------
    def timed(**extra):
        c0, t = _cpu(), time.perf_counter()
        r = sweep(system, {"omega": om}, **{**kw, **extra})
        return r, time.perf_counter() - t, _cpu() - c0

    st = list(system.states)
    cold = r1.points.set_index("i")
    S1 = {i: g for i, g in r1.samples.groupby("i")}

    def agreement(rw):
        up = rw.points[rw.points["direction"] == "up"].set_index("i")
        Sw = {i: g for i, g in rw.samples[rw.samples["direction"] == "up"].groupby("i")}
        lab = float((cold["label"] == up["label"]).mean())
        # attractor identity is meaningful for periodic motions (200 samples
        # of a chaotic set are two different clouds on the same attractor)
        per = [i for i in cold.index if cold.loc[i, "motion"] == "periodic" and up.loc[i, "motion"] == "periodic"
               and i in S1 and i in Sw]
        att = np.mean([same_attractor(S1[i][st].to_numpy(), Sw[i][st].to_numpy(), rtol=1e-2) for i in per]) \
            if per else float("nan")
        return lab, att, len(per)

    print()
    for tr in (args.transient, 100):
        rw, tw, cw = timed(warm="up", workers=1, transient=tr)
        lab, att, nper = agreement(rw)
        print(f"warm up, 1 worker, transient {tr:3d}: {tw:6.2f} s wall, {cw:6.2f} s CPU "
              f"({cw / cpu1:.2f} x the cold 1-worker CPU); load {os.getloadavg()[0]:.2f}")
        print(f"  vs cold: same motion label at {lab:.1%} of the points; where both are periodic ({nper} points) "
              f"the same orbit (Hausdorff < 1 % of its size) at {att:.1%}")
    rb, tb, cb = timed(warm="both", workers=W)
    bt = rb.points.pivot_table(index="i", columns="direction", values="label", aggfunc="first")
    coexist = int((bt["up"] != bt["down"]).sum())
    print(f"warm up + down, {W} workers (two chains): {tb:6.2f} s wall, {cb:6.2f} s CPU for {2 * args.points} points")
    print(f"  up vs down: different motion labels at {coexist} of {args.points} Omega values "
          f"(coexisting attractors, or chaotic windows that a sweep enters at different points)")
    print(f"\nload average after: {os.getloadavg()}")


def _bare_loop(args) -> float:
    """One process's share of the bare advance loop (after a barrier): its seconds."""
    import warnings

    from casgear.model.planetary import build_planetary
    from casgear.solve import period_map
    from casgear.solve import static_state as _static
    from casgear.spec import load_model

    barrier, om, n_per, steps = args
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        system = build_planetary(load_model("paper-health"))
        pm = period_map(system, steps_per_period=steps, method="compiled")
    x0 = _static(system, system.p(omega=1.0, backlash=2.0))
    pm.advance(x0, system.p(omega=1.0, backlash=2.0), 2)  # library loaded before the clock starts
    barrier.wait()
    t = time.perf_counter()
    for w in om:
        pm.advance(x0, system.p(omega=w, backlash=2.0), n_per)
    return time.perf_counter() - t


def _bare_parallel(W: int, om, n_per: int, steps: int) -> float:
    """Wall time of ``W`` processes each running the bare loop over its share of ``om``."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    with ctx.Manager() as man:
        barrier = man.Barrier(W)
        with ctx.Pool(W) as pool:
            times = pool.map(_bare_loop, [(barrier, om[k::W], n_per, steps) for k in range(W)])
    return max(times)


def bench_kernels(points: int, workers, repeat: int, case: str = "all") -> None:
    """``sweep(kernel="scalar")`` against ``kernel="auto"`` end to end (module docstring)."""
    import math
    import warnings

    from casgear.dynamics import default_workers, sweep
    from casgear.model.planetary import build_planetary
    from casgear.report.modes import MODES
    from casgear.solve import period_map
    from casgear.solve import static_state as _static
    from casgear.spec import load_model

    W = workers or default_workers()
    print(f"cores: {default_workers()}; load average before: {os.getloadavg()}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        system = build_planetary(load_model("paper-health"))
    pm = period_map(system)
    q = MODES["quick"]
    zoom = np.linspace(0.40, 0.80, q.zoom_points)
    paper = np.linspace(0.1, 2.0, points)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fault = build_planetary(load_model("paper-fault"))
    pm_fault = period_map(fault)
    nf = q.fault_periods * fault.period_cycles
    cases = [
        (f"zoom {len(zoom)} pts, quick (auto <= {q.transient} + {q.samples_health}, LLE)", zoom,
         dict(transient=q.transient_setting(), samples=q.samples_health, lyapunov=True,
              keep_samples=q.samples_health, classify={"rtol": q.rtol}, chunk_size=math.ceil(len(zoom) / q.chunks))),
        (f"fault zoom {len(zoom)} pts, quick (chipped sun, auto <= {q.transient} + {nf}, LLE)", zoom,
         dict(transient=q.transient_setting(), samples=nf, lyapunov=True, keep_samples=nf,
              classify={"rtol": q.rtol}, chunk_size=math.ceil(len(zoom) / q.chunks), _system=fault,
              integrator=pm_fault)),
        (f"paper {len(paper)} pts (500 + 200, no LLE)", paper, dict(transient=500, samples=200)),
    ]
    cases = [c for c in cases if case == "all" or c[0].startswith(case) or (case == "zoom" and "zoom" in c[0])]
    t_floor = None
    if case in ("paper", "all"):  # the integration floor of the paper's points: one scalar advance call per point, one core
        x0 = _static(system, system.p(omega=1.0, backlash=2.0))
        pm.advance(x0, system.p(omega=1.0, backlash=2.0), 2)
        c0, t = time.process_time(), time.perf_counter()
        for w in paper:
            pm.advance(x0, system.p(omega=w, backlash=2.0), 700)
        t_floor, c_floor = time.perf_counter() - t, time.process_time() - c0
        print(f"floor: bare scalar advance loop over the paper's {len(paper)} points, 700 periods, 1 core: "
              f"{t_floor:.2f} s wall, {c_floor:.2f} s CPU")
    for name, om, extra in cases:
        extra = dict(extra)
        sysm = extra.pop("_system", system)
        kw = {**dict(fix={"backlash": 2.0}, integrator=pm, show_progress=False), **extra}
        best: dict = {}
        res = {}
        for rnd in range(repeat):
            for nw in sorted({1, W}):
                for kernel in ("scalar", "auto"):
                    c0, t = _cpu(), time.perf_counter()
                    r = sweep(sysm, {"omega": om}, workers=nw, kernel=kernel, **kw)
                    wall, cpu = time.perf_counter() - t, _cpu() - c0
                    key = (nw, kernel)
                    b = best.get(key, (np.inf, np.inf))
                    best[key] = (min(b[0], wall), min(b[1], cpu))
                    res[key] = r
                    print(f"[round {rnd + 1}] {name}: {nw} worker(s), kernel {kernel:6s} ({r.meta['sweep']['kernel_used']}, "
                          f"chunks of {r.meta['sweep']['chunk_size']}): {wall:6.2f} s wall, {cpu:6.2f} s CPU; "
                          f"load {os.getloadavg()[0]:.2f}")
        for nw in sorted({1, W}):
            (ws, cs), (wa, ca) = best[(nw, "scalar")], best[(nw, "auto")]
            print(f"{name}, {nw} worker(s): scalar / auto = {ws / wa:.2f}x wall, {cs / ca:.2f}x CPU "
                  f"(best: scalar {ws:.2f} s, auto {wa:.2f} s wall)")
        a, b = res[(1, "scalar")].points, res[(1, "auto")].points
        same = a["label"].to_numpy() == b["label"].to_numpy()
        per = (a["motion"] == "periodic").to_numpy() & (b["motion"] == "periodic").to_numpy()
        st = list(sysm.states)
        dx = np.max(np.abs(a.loc[per, [f"xf_{n}" for n in st]].to_numpy()
                           - b.loc[per, [f"xf_{n}" for n in st]].to_numpy())) if per.any() else float("nan")
        print(f"  same label at {same.mean():.1%} of {len(same)} points; periodic at both {per.sum()}, their "
              f"final states differ by at most {dx:.2e} (a chaotic transient may end on another phase of the orbit, "
              f"or the watch a window later: compare orbits, tests/test_sweep_batch.py); transient equal "
              f"at {np.mean(a['transient'].to_numpy() == b['transient'].to_numpy()):.1%}")
        if name.startswith("paper"):
            (wa, ca) = best[(1, "auto")]
            print(f"  the floor (bare scalar loop, 1 core) / sweep auto 1 worker: {t_floor / wa:.2f}x wall, "
                  f"{c_floor / ca:.2f}x CPU")
    print(f"load average after: {os.getloadavg()}")


def bench_auto(points: int, steps: int, workers) -> None:
    """``transient="auto"`` against the paper's 500 fixed periods on the
    Fig 6/7 sweeps (studies/fig06_09_omega.py, the full reproduce mode's
    protocol): Omega 0.05..2.0 at b = 2, health (200 mesh-period samples) and
    fault (36 fault periods = 648 samples), LLE at every point, mesh
    section, classification rtol 1e-5, cold starts.  Prints CPU time of
    both, their ratio and the share of points with the same motion label."""
    from casgear.dynamics import sweep
    from casgear.model.planetary import build_planetary
    from casgear.report.modes import MODES
    from casgear.solve import period_map
    from casgear.spec import load_model

    m = MODES["full"]
    om = np.linspace(0.05, 2.0, points)
    print(f"cores: {os.cpu_count()}; load average before: {os.getloadavg()}; {points} Omega values in 0.05..2.0")
    tot = {"fixed": 0.0, "auto": 0.0}
    agree_all, n_all = 0, 0
    for kind in ("health", "fault"):
        system = build_planetary(load_model(f"paper-{kind}"))
        pm = period_map(system, steps_per_period=steps, method="compiled")
        samples = m.samples_health if kind == "health" else m.fault_periods * system.period_cycles
        kw = dict(fix={"backlash": 2.0}, samples=samples, integrator=pm, lyapunov=True, section="mesh",
                  keep_samples=samples, classify={"rtol": m.rtol}, workers=workers or 1, show_progress=False)
        res, cpus = {}, {500: float("inf"), "auto": float("inf")}
        # alternated and repeated, the least CPU of each kept: this machine's speed drifts by up to 30 %
        # between minutes (a shared host), which would otherwise enter the ratio
        for rnd in range(2):
            for tr in (500, "auto"):
                c0, t = _cpu(), time.perf_counter()
                res[tr] = sweep(system, {"omega": om}, transient=tr, **kw)
                cpu, wall = _cpu() - c0, time.perf_counter() - t
                cpus[tr] = min(cpus[tr], cpu)
                print(f"{kind:6s} transient {str(tr):>4s} (round {rnd + 1}): {cpu:7.2f} s CPU, {wall:7.2f} s wall; "
                      f"load {os.getloadavg()[0]:.2f}")
        tot["fixed"] += cpus[500]
        tot["auto"] += cpus["auto"]
        a, b = res[500].points, res["auto"].points
        # where the time goes: per motion kind of the fixed protocol, the points' own compute time
        for k in ("periodic", "chaotic"):
            sel = a["motion"].astype(str).to_numpy() == k
            if sel.any():
                wa, wb = float(a["wall_s"].to_numpy()[sel].sum()), float(b["wall_s"].to_numpy()[sel].sum())
                print(f"{kind:6s}   {k:8s} points: {sel.sum():3d} of {len(sel)}, fixed {wa:6.2f} s, auto {wb:6.2f} s "
                      f"({wa / wb:.2f}x)")
        same = (a["label"].to_numpy() == b["label"].to_numpy())
        agree_all += int(same.sum())
        n_all += len(same)
        ntr = b["transient"].to_numpy()
        print(f"{kind:6s} fixed / auto CPU: {cpus[500] / cpus['auto']:.2f}x")
        print(f"{kind:6s} same motion label at {same.mean():.1%} of {len(same)} points; auto transient "
              f"median {np.median(ntr):.0f}, mean {ntr.mean():.0f} periods (min {ntr.min()}, max {ntr.max()})")
        for i in np.flatnonzero(~same):
            print(f"    Omega = {om[i]:.4f}: fixed {a['label'].iloc[i]!r} (lle {a['lle'].iloc[i]:+.4f}), "
                  f"auto {b['label'].iloc[i]!r} (lle {b['lle'].iloc[i]:+.4f}, transient {ntr[i]})")
    print(f"\nboth sweeps: fixed 500 {tot['fixed']:.2f} s CPU, auto {tot['auto']:.2f} s CPU, "
          f"ratio {tot['fixed'] / tot['auto']:.2f}x (target >= 3x); same label at {agree_all / n_all:.1%} "
          f"(target >= 99 %)")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
