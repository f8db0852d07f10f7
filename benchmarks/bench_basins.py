"""Basins benchmark: a 100 x 100 basin of the forced Duffing oscillator
``x'' + 0.1 x' + x + x^3 = 0.3 cos(1.6 t)`` (two coexisting period-1 orbits).

Prints, each measured in this run, side by side:

* baseline: a plain scalar C RK4 (written here, ``gcc -O3``, one core) that
  integrates every cell for a fixed 300 periods at 256 steps per period, and
  classifies the end state by its amplitude -- the brute-force protocol;
* ``casgear.dynamics.basins`` on the same grid (recurrence: each start stops
  when it sits in a known attractor's cells), on 1 worker and on 2 workers,
  periodic attractors refined by ``find_orbit``: wall time, ratio to the
  baseline, median excitation periods per start, agreement of the labels;
* the per-start cost of the period map call (``PeriodMap.advance`` of 8
  periods), the unit the recurrence engine pays per round and start.

Issue 20's target: the 2-worker basin in <= 0.25x the baseline's time.  The
machine's load average is printed before and after: other work makes every
figure worse (the ratio less so: both sides run in the same minutes).

Usage::

    python benchmarks/bench_basins.py            # the full benchmark
    python benchmarks/bench_basins.py --n 50     # a 50 x 50 grid (quicker)
"""
from __future__ import annotations

import argparse
import os
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

C_SOURCE = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
/* scalar RK4 of x'' + d x' + x + x^3 = F cos(W t), every cell for P periods of S steps */
static void f(double t, double x, double v, double d, double F, double W, double *dx, double *dv) {
    *dx = v; *dv = -d * v - x - x * x * x + F * cos(W * t);
}
int main(int argc, char **argv) {
    int n = atoi(argv[1]), P = atoi(argv[2]), S = atoi(argv[3]);
    double lo = atof(argv[4]), hi = atof(argv[5]), d = 0.1, F = 0.3, W = 1.6;
    double T = 2 * M_PI / W, h = T / S;
    long big = 0;
    for (int i = 0; i < n; i++) for (int j = 0; j < n; j++) {
        double x = lo + (hi - lo) * i / (n - 1), v = lo + (hi - lo) * j / (n - 1);
        for (long k = 0; k < (long)P * S; k++) {
            double t = (k % S) * h + (double)(k / S) * T, a1, b1, a2, b2, a3, b3, a4, b4;
            f(t, x, v, d, F, W, &a1, &b1);
            f(t + h / 2, x + h / 2 * a1, v + h / 2 * b1, d, F, W, &a2, &b2);
            f(t + h / 2, x + h / 2 * a2, v + h / 2 * b2, d, F, W, &a3, &b3);
            f(t + h, x + h * a3, v + h * b3, d, F, W, &a4, &b4);
            x += h / 6 * (a1 + 2 * a2 + 2 * a3 + a4);
            v += h / 6 * (b1 + 2 * b2 + 2 * b3 + b4);
        }
        int lab = sqrt(x * x + v * v / (W * W)) > 1.0;  /* the large orbit (amplitude 1.49) or the small (0.19) */
        big += lab;
        printf("%d\n", lab);
    }
    fprintf(stderr, "%ld large\n", big);
    return 0;
}
"""


def _load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def c_baseline(n: int, periods: int, steps: int, lo: float, hi: float) -> tuple[float, np.ndarray]:
    with tempfile.TemporaryDirectory() as d:
        src, exe = Path(d) / "rk4.c", Path(d) / "rk4"
        src.write_text(C_SOURCE)
        subprocess.run(["gcc", "-O3", "-o", str(exe), str(src), "-lm"], check=True)
        t = time.perf_counter()
        r = subprocess.run([str(exe), str(n), str(periods), str(steps), str(lo), str(hi)], check=True,
                           capture_output=True, text=True)
        wall = time.perf_counter() - t
    return wall, np.array([int(v) for v in r.stdout.split()]).reshape(n, n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=100, help="grid points per state (default 100)")
    ap.add_argument("--periods", type=int, default=300, help="the baseline's fixed periods (default 300)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-serial", action="store_true", help="only the parallel basin")
    args = ap.parse_args()
    from casgear.dynamics import basins
    from casgear.model.examples import duffing
    from casgear.orbits import find_orbit
    from casgear.solve import period_map

    lo, hi, n = -3.0, 3.0, args.n
    print(f"load average before: {_load()}")
    system = duffing(delta=0.1, alpha=1.0, beta=1.0, gamma=0.3, omega=1.6)
    pm = period_map(system)  # compiled once, outside the timings
    grid = {"x": (lo, hi, n), "v": (lo, hi, n)}
    basins(system, None, {"x": (lo, hi, 3), "v": (lo, hi, 3)}, base=[0.0, 0.0], integrator=pm)  # warm-up

    x = np.array([0.1, 0.2])
    t = time.perf_counter()
    for _ in range(200):
        pm.advance(x, None, 8)
    call = (time.perf_counter() - t) / 200
    t = time.perf_counter()
    pm.advance(x, None, 2000)
    per_period = (time.perf_counter() - t) / 2000
    print(f"period map: {1e6 * call:.0f} us per advance(8 periods) call, {1e6 * per_period:.1f} us per period "
          f"in long calls ({per_period / 256 * 1e9:.0f} ns per RK4 step)")

    base, lab_c = c_baseline(n, args.periods, 256, lo, hi)
    steps = n * n * args.periods * 256
    print(f"baseline: scalar C RK4, {n}x{n} cells x {args.periods} periods x 256 steps on 1 core: {base:.2f} s "
          f"({steps / base / 1e6:.1f} M steps/s)")

    runs = [] if args.skip_serial else [1]
    runs.append(args.workers)
    for w in runs:
        t = time.perf_counter()
        b = basins(system, None, grid, base=[0.0, 0.0], integrator=pm, find_orbit=find_orbit, workers=w)
        wall = time.perf_counter() - t
        big = max(b.attractors, key=lambda a: abs(a.points[0, 1])).id
        agree = float(np.mean((b.labels == big) == (lab_c == 1)))
        print(f"basins on {w} worker(s): {wall:.2f} s = {wall / base:.3f} x baseline; median "
              f"{int(np.median(b.periods))} excitation periods per start (mean {b.periods.mean():.1f}, baseline "
              f"{args.periods}); {len(b.attractors)} attractors "
              f"({', '.join(f'{a.kind} {100 * a.fraction:.1f} %' for a in b.attractors)}); labels agree with the "
              f"baseline on {100 * agree:.2f} % of the cells")
    print(f"load average after: {_load()}")


if __name__ == "__main__":
    main()
