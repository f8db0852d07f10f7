"""Continuation benchmark: branches against the brute-force sweep of the same interval.

    PYTHONPATH=. python benchmarks/bench_continuation.py [--quick] [--skip-fault] [--skip-collocation]

Side by side in one run (absolute times vary 3x between machines and with
load, DESIGN.md), on one core (BLAS threads pinned to 1, the sweep with one
worker):

* ``sweep``: the brute-force diagram of Omega in [0.3, 0.7] at b = 2 that the
  branch is drawn over (cold start, 500 transient periods, 200 samples per
  point; 100 points, ``--quick`` 40);
* ``shooting``: the healthy period-1 branch over the same interval, from the
  orbit at 0.3, multipliers at every point, every special point detected and
  localised (the RK4 map of the sweep: 256 steps per mesh period);
* ``collocation``: the same branch of the ODE itself;
* ``fault``: the fault-period (18 T) branch of the chipped model by multiple
  shooting over the same interval, against a fault-section sweep.

Targets (issue 10): shooting <= 5 s, collocation <= 60 s, fault <= 2 min.
Compiled libraries are built (and cached) before timing.
"""
from __future__ import annotations

import argparse
import os
import time
import warnings

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402


class _T:
    """Wall and CPU seconds of one call (CPU: this process, every thread; the
    sweep runs in-process with one worker, BLAS on one thread, so on a loaded
    machine the CPU time is the one-core time the targets mean)."""

    def __init__(self, wall, cpu):
        self.wall, self.cpu = wall, cpu

    def __format__(self, spec):
        return f"{self.wall:7.1f} s wall {self.cpu:6.1f} s cpu"


def _timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return _T(time.perf_counter() - t0, time.process_time() - c0), out


def _kinds(br):
    from collections import Counter

    c = Counter(sp.kind for b in br.all_branches() for sp in b.special_points)
    return ", ".join(f"{v} {k}" for k, v in sorted(c.items()))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="40 sweep points instead of 100")
    ap.add_argument("--skip-fault", action="store_true")
    ap.add_argument("--skip-collocation", action="store_true")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    import casgear
    from casgear.dynamics.sweep import sweep
    from casgear.model.planetary import build_planetary
    from casgear.orbits import Collocation, continuation, find_orbit

    n = 40 if args.quick else 100
    grid = np.linspace(0.3, 0.7, n)
    rows = []
    health = build_planetary(casgear.load_model("paper-health"))
    p = {"omega": 0.3, "backlash": 2.0}
    # warm-up: every compiled library and cached function once
    o = find_orbit(health, p, estimate_accuracy=False)
    continuation(o, "omega", (0.3, 0.31), direction="forward")
    sweep(health, {"omega": grid[:2]}, fix={"backlash": 2.0}, workers=1, show_progress=False)
    t_sw, res = _timed(lambda: sweep(health, {"omega": grid}, fix={"backlash": 2.0}, workers=1,
                                     show_progress=False))
    t_sh, br = _timed(lambda: continuation(find_orbit(health, p, estimate_accuracy=False), "omega", (0.3, 0.7),
                                           direction="forward"))
    rows.append(("health P1, shooting", t_sw, n, t_sh, len(br.points), _kinds(br), 5.0, br.status.code))
    if not args.skip_collocation:
        oc = find_orbit(health, p, method=Collocation(estimate_accuracy=False))
        continuation(oc, "omega", (0.3, 0.305), direction="forward")
        t_c, brc = _timed(lambda: continuation(find_orbit(health, p, method=Collocation(estimate_accuracy=False)),
                                               "omega", (0.3, 0.7), direction="forward"))
        rows.append(("health P1, collocation", t_sw, n, t_c, len(brc.points), _kinds(brc), 60.0, brc.status.code))
    if not args.skip_fault:
        fault = build_planetary(casgear.load_model("paper-fault"))
        nf = max(n // 4, 10)
        gridf = np.linspace(0.3, 0.7, nf)
        of = find_orbit(fault, p, periods=18, method="multiple-shooting", estimate_accuracy=False)
        continuation(of, "omega", (0.3, 0.302), direction="forward")
        sweep(fault, {"omega": gridf[:1]}, fix={"backlash": 2.0}, workers=1, section="fault", show_progress=False)
        t_swf, _ = _timed(lambda: sweep(fault, {"omega": gridf}, fix={"backlash": 2.0}, workers=1,
                                        section="fault", show_progress=False))
        t_f, brf = _timed(lambda: continuation(
            find_orbit(fault, p, periods=18, method="multiple-shooting", estimate_accuracy=False), "omega",
            (0.3, 0.7), direction="forward", max_steps=1500))
        rows.append(("fault 18T, multiple shooting", t_swf, nf, t_f, len(brf.points), _kinds(brf), 120.0,
                     brf.status.code + (f" ({brf.stops['forward'][:60]})" if not brf.stops['forward'] == "bound"
                                        else "")))
    print(f"load average at the end: {os.getloadavg()[0]:.1f} (2 cores)")
    print(f"{'branch':30s} {'sweep (points)':>34s} {'continuation':>28s} {'orbits':>7s} {'target':>7s}  "
          f"status, special points")
    for name, t_sw_, nsw, t_c_, npts, kinds, targ, stat in rows:
        print(f"{name:30s} {t_sw_} ({nsw:3d}) {t_c_} {npts:7d} {targ:6.0f} s  {stat}; {kinds}")
    print("sweep: cold start, 500 transient + 200 samples per point, one worker; continuation: one core, "
          "multipliers at every orbit, every special point localised")


if __name__ == "__main__":
    main()
