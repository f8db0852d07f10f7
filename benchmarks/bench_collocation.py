"""Benchmark of the collocation orbit method (issue 9 targets, one core).

Rows: healthy gearbox period-1 orbit with multipliers from an attractor guess
(target <= 1 s) and the fault model's 18-period orbit (target <= 10 s), at
Omega = 0.5, b = 2, each without and with the accuracy estimate (a second
solve on a mesh refined twice).  Model building and the compiled-code cache
(first run: gcc) are outside the timings; a warm-up solve compiles.

Run: ``PYTHONPATH=. python benchmarks/bench_collocation.py``.  (The shooting
engineer's ``bench_orbits.py`` was not in this branch; these rows belong there.)
"""
from __future__ import annotations

import os
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, as the targets say

import numpy as np  # noqa: E402

from casgear.model.planetary import build_planetary  # noqa: E402
from casgear.orbits.collocation import solve_collocation  # noqa: E402
from casgear.orbits.orbit import Collocation  # noqa: E402
from casgear.solve.simulation import solver_for, static_state  # noqa: E402
from casgear.solve.settings import RK4  # noqa: E402
from casgear.spec import load_model  # noqa: E402


def row(label, system, p, periods, x, target, settings, repeat=3):
    pm = solver_for(system, RK4(steps_per_period=256))
    solve_collocation(system, p, periods=periods, x0=x, integrator=pm, settings=settings)  # warm-up, compiles
    ts, orb = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        orb = solve_collocation(system, p, periods=periods, x0=x, integrator=pm, settings=settings)
        ts.append(time.perf_counter() - t)
    best = min(ts)
    print(f"{label:44s} {best:7.2f} s  (target {target:4.1f} s, {'ok' if best <= target else 'MISSED'})  "
          f"status={orb.status} iters={orb.iterations} intervals={orb.extra['intervals']} "
          f"events={len(orb.extra['events'])} |mu|max={abs(orb.max_multiplier):.6f} acc={orb.accuracy:.1e}")


def main():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        health = build_planetary(load_model("paper-health"))
        fault = build_planetary(load_model("paper-fault"))
    for name, sysm, k, target in (("health period-1", health, 1, 1.0), ("fault 18-period", fault, 18, 10.0)):
        p = sysm.p(omega=0.5, backlash=2.0)
        pm = solver_for(sysm, RK4(steps_per_period=256))
        x = pm.advance(static_state(sysm, p), p, 300 if k == 1 else 18 * 30)[-1]  # attractor guess
        for acc in (False, True):
            st = Collocation(estimate_accuracy=acc)
            row(f"{name}, 64 int/period{', +accuracy' if acc else ''}", sysm, p, k, x, target, st,
                repeat=3 if k == 1 else 1)
        if k == 18:
            row(f"{name}, 32 int/period", sysm, p, k, x, target, Collocation(intervals_per_period=32,
                                                                             estimate_accuracy=False), repeat=1)


if __name__ == "__main__":
    main()
