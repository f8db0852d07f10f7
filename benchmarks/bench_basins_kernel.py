"""Batch kernel benchmark: states x periods per second per core on the healthy gearbox (8 states,
6 meshes, 12 dead-zone switching surfaces, table TVMS; b = 2, Omega = 0.5), the batch kernel
(casgear.dynamics.batch: lanes in lock step, SIMD C) against the scalar compiled period map
(casgear.solve.PeriodMap.advance, one start per call), both in this process on one core, on the same
starts, measured side by side.

Both on the default map, ``RK4()`` (aligned grid, events located): the batch kernel with located events
(``BatchMap(events=True)``: plain SIMD steps, a lane's chunk of 8 steps redone by the scalar map's event
step where a switching function changed sign) against ``period_map(system)``.  For reference the same
run also times the plain-step batch kernel (``BatchMap()``, the map ``RK4(events=False)``, which is NOT
the default map) against the scalar plain map.

Issue 20's target: the batch kernel's rate >= 2x the scalar kernel's.  Printed per number of lanes and
for two call lengths (8 periods per call: what the basin engine asks per round; 64: long calls, where
the scalar map's per-call overhead is amortised), for starts scattered around the static state (the
transients a basin computation runs: contact changes in many chunks) and for starts on the stable
period-1 orbit's neighbourhood (the attractor's own contact changes only).  The share of chunks the
event step redoes is printed (``BatchMap.last_redone``).  The load
average is printed before and after.

Usage::

    python benchmarks/bench_basins_kernel.py
"""
from __future__ import annotations

import os
import time
import warnings

import numpy as np


def _load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def _best(fn, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    from casgear import load_model
    from casgear.dynamics.batch import BatchMap
    from casgear.model import build_planetary
    from casgear.solve import RK4, period_map, static_state

    print(f"load average before: {_load()}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = build_planetary(load_model("paper-health"))
    p = s.p_vector({"omega": 0.5, "backlash": 2.0})
    xs = static_state(s, p)
    pm = period_map(s)  # the default map
    pm_plain = period_map(s, RK4(events=False))
    bm = BatchMap(s, events=True)
    bm_plain = BatchMap(s)
    assert bm.events and bm.matches(pm, p, xs) and bm_plain.matches(pm_plain, p, xs)
    x_att = pm.advance(xs, p, 300)[-1]  # the attractor reached from the static state
    rng = np.random.default_rng(0)
    print("default map (events located): batch kernel with events vs scalar period_map()")
    for where, centre, spread in (("scattered", xs, 1.0), ("attractor", x_att, 1e-3)):
        for periods in (8, 64):
            for L in (8, 32, 64, 128):
                X = centre + rng.uniform(-spread, spread, (L, s.nx))
                tb = _best(lambda: bm.advance(X, p, periods, np.zeros(L)))
                share = bm.last_redone / (L * periods * s.period_cycles * 256 / bm.chunk_steps)
                ts = _best(lambda: [pm.advance(X[i], p, periods) for i in range(L)], repeat=2)
                rb, rs = L * periods / tb, L * periods / ts
                print(f"  {where:9s} {periods:3d} periods/call, {L:4d} lanes: batch {rb:8.0f} start-periods/s "
                      f"({rb * 256 / 1e6:6.2f} M steps/s, {100 * share:4.1f} % chunks redone), scalar {rs:8.0f} "
                      f"({rs * 256 / 1e6:5.2f} M steps/s): ratio {rb / rs:5.2f}")
    print("reference, plain steps (RK4(events=False), not the default map): plain batch vs scalar plain map")
    for periods in (8, 64):
        for L in (32, 128):
            X = xs + rng.uniform(-1, 1, (L, s.nx))
            tb = _best(lambda: bm_plain.advance(X, p, periods, np.zeros(L)))
            ts = _best(lambda: [pm_plain.advance(X[i], p, periods) for i in range(L)], repeat=2)
            rb, rs = L * periods / tb, L * periods / ts
            print(f"  scattered {periods:3d} periods/call, {L:4d} lanes: batch {rb:8.0f}, scalar {rs:8.0f}: "
                  f"ratio {rb / rs:5.2f}")
    # end to end: basin_fractions on the default map with either kernel (the same starts; no refinement);
    # the kernel's build (SX graph, C source, library load: once per process and system) timed apart
    from casgear.dynamics import basin_fractions
    from casgear.dynamics.batch import _BUILT, batch_map

    _BUILT.clear()
    t = time.perf_counter()
    batch_map(s, 256, grid="aligned", events=True)
    t_build = time.perf_counter() - t
    box = {name: (x - 0.5, x + 0.5) for name, x in zip(s.states, xs)}
    for kernel in ("batch", "scalar"):  # warm-up: the period map's library loaded, first calls made
        basin_fractions(s, p, samples=8, box=box, seed=1, kernel=kernel)
    for n in (256, 1024):
        runs = {}
        for kernel in ("batch", "scalar"):
            t = time.perf_counter()
            runs[kernel] = basin_fractions(s, p, samples=n, box=box, seed=5, kernel=kernel)
            runs[kernel + "_t"] = time.perf_counter() - t
        a, b = runs["batch"], runs["scalar"]
        same = float(np.mean(a.labels == b.labels))
        print(f"basin_fractions, {n} starts in all 8 states, default map: batch kernel {runs['batch_t']:.2f} s "
              f"(kernel built before, {t_build:.2f} s once per process), scalar {runs['scalar_t']:.2f} s: "
              f"{runs['scalar_t'] / runs['batch_t']:.2f}x; labels equal on {100 * same:.1f} % of the starts; "
              f"{int(a.periods.sum())} start-periods (median {np.median(a.periods):.0f}); {a!r}")
    print(f"load average after: {_load()}")


if __name__ == "__main__":
    main()
