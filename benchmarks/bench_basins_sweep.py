"""Do a sweep's cold starts pay on the batch kernel?  (issue 20 item 2, "where it pays, by sweeps")

A brute-force sweep (casgear.dynamics.sweep, the report's diagrams) integrates every point from its own
cold start (the static deflection at its parameters) for a transient and then its Poincaré samples, one
point per call of the scalar period map.  Its points differ in the parameters, so a batch kernel for them
needs one parameter vector per lane (``BatchMap.advance(X0, P)`` with ``P`` of shape (L, n_params): the
library's ``*_pl`` entry point, the parameters read per lane).

Measured here, on the default map (``RK4()``: aligned grid, events located), the healthy gearbox at b = 2,
Omega over the report's zoom 0.40..0.80 (periodic and chaotic points), the quick mode's fixed protocol
(300 transient + 144 sample mesh periods per point), one core, side by side in one run:

- scalar: ``period_map(system).advance(x0_i, p_i, 444)`` per point (what a sweep point costs in the
  integrator, without the sweep's own bookkeeping);
- batch: ``BatchMap(events=True).advance(X0, P, 444, 0)``, all points as lanes of one call (and in
  lane groups of 32);
- the agreement: the share of points whose last state equals the scalar one to 1e-8, split by the
  scalar run's motion (periodic by ``find_period`` on its 144 samples to 1e-6, or not): periodic points
  must agree; chaotic ones amplify the round-off difference and need not.

A real sweep also has its adaptive transient (``transient="auto"``) and the largest Lyapunov exponent (a
tangent per point, scalar); ``sweep(kernel="auto")`` now runs a chunk's cold starts as lanes of this kernel
with those decisions per lane: ``benchmarks/bench_sweep.py --kernels`` measures the real sweep end to end.

Usage::

    python benchmarks/bench_basins_sweep.py [--points N]
"""
from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np


def _load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def main(argv=None) -> None:
    from casgear import load_model
    from casgear.dynamics.batch import BatchMap
    from casgear.dynamics.classify import find_period
    from casgear.model import build_planetary
    from casgear.solve import period_map, static_state

    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=64)
    a = ap.parse_args(argv)
    print(f"load average before: {_load()}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = build_planetary(load_model("paper-health"))
    omegas = np.linspace(0.40, 0.80, a.points)
    P = np.vstack([s.p_vector({"omega": w, "backlash": 2.0}) for w in omegas])
    X0 = np.vstack([static_state(s, p) for p in P])
    n = 300 + 144
    pm = period_map(s)
    bm = BatchMap(s, events=True)
    pm.advance(X0[0], P[0], 2)  # warm-up: libraries loaded
    bm.advance(X0[:2], P[:2], 1, np.zeros(2))

    t = time.perf_counter()
    runs = [pm.advance(X0[i], P[i], n) for i in range(len(P))]
    t_scalar = time.perf_counter() - t
    ref = np.vstack([r[-1] for r in runs])
    # the scalar run's motion per point (the sweeps' test on its 144 samples)
    periodic = np.array([find_period(r[-144:], rtol=1e-6)[0] > 0 for r in runs])
    rows = [("scalar period map, one point per call", t_scalar, None)]
    for group in (len(P), 32):
        t = time.perf_counter()
        Y = np.vstack([bm.advance(X0[i:i + group], P[i:i + group], n, np.zeros(len(P[i:i + group])))[:, -1]
                       for i in range(0, len(P), group)])
        rows.append((f"batch kernel with events, lanes of {min(group, len(P))}", time.perf_counter() - t, Y))
    periods = len(P) * n
    for name, sec, Y in rows:
        agree = ""
        if Y is not None:
            d = np.max(np.abs(Y - ref), axis=1) / np.maximum(1.0, np.max(np.abs(ref), axis=1))
            ok = d <= 1e-8
            agree = (f"; last state = scalar's to 1e-8 at {np.mean(ok) * 100:.0f} % of the points "
                     f"({int(np.sum(ok & periodic))} of the {int(periodic.sum())} periodic ones, "
                     f"{int(np.sum(ok & ~periodic))} of the {int((~periodic).sum())} others)")
        print(f"{name:44s} {sec:7.2f} s  {periods / sec:8.0f} point-periods/s  ratio {t_scalar / sec:5.2f}{agree}")
    print(f"{len(P)} points, Omega {omegas[0]:g}..{omegas[-1]:g}, b = 2, {n} mesh periods each, 256 steps")
    print(f"load average after: {_load()}")


if __name__ == "__main__":
    main()
