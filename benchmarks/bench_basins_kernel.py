"""Batch kernel benchmark: states x periods per second per core on the healthy gearbox (8 states,
6 meshes, table TVMS; b = 2, Omega = 0.5), the batch kernel (casgear.dynamics.batch: lanes in lock step,
SIMD C) against the scalar compiled period map (casgear.solve.PeriodMap.advance, one start per call),
both in this process on one core, on the same starts, measured side by side.

Issue 20's target: the batch kernel's rate >= 2x the scalar kernel's.  Printed per number of lanes and
for two call lengths (8 periods per call: what the basin engine asks per round; 64: long calls, where
the scalar map's per-call overhead is amortised).  The load average is printed before and after.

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
    from casgear.solve import period_map, static_state

    print(f"load average before: {_load()}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = build_planetary(load_model("paper-health"))
    p = s.p_vector({"omega": 0.5, "backlash": 2.0})
    xs = static_state(s, p)
    pm = period_map(s)
    bm = BatchMap(s)
    assert bm.matches(pm, p, xs)
    rng = np.random.default_rng(0)
    for periods in (8, 64):
        for L in (8, 32, 64, 128):
            X = xs + rng.uniform(-1, 1, (L, s.nx))
            tb = _best(lambda: bm.advance(X, p, periods, np.zeros(L)))
            ts = _best(lambda: [pm.advance(X[i], p, periods) for i in range(L)], repeat=2)
            rb, rs = L * periods / tb, L * periods / ts
            print(f"{periods:3d} periods/call, {L:4d} lanes: batch {rb:8.0f} start-periods/s "
                  f"({rb * 256 / 1e6:6.2f} M steps/s), scalar {rs:8.0f} ({rs * 256 / 1e6:5.2f} M steps/s): "
                  f"ratio {rb / rs:5.2f}")
    print(f"load average after: {_load()}")


if __name__ == "__main__":
    main()
