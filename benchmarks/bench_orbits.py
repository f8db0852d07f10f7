"""Orbit benchmark: shooting against the brute-force transient it replaces.

    PYTHONPATH=. python benchmarks/bench_orbits.py [--repeat N]

Side by side in one run (absolute times vary 3x between machines and with
load, DESIGN.md): for the healthy model at Omega = 0.5, b = 2 (period-1
orbit) and the fault model (18-period orbit),

* ``brute force``: the 500-period transient a sweep point integrates, plus
  the monodromy by ``PeriodMap.monodromy`` (what the orbit replaces);
* ``shooting``: ``find_orbit`` from an attractor guess, multipliers
  included (``estimate_accuracy=False``: the orbit and its multipliers);
* ``shooting + accuracy``: also the orbit at 2S steps;
* ``multiple shooting``.

Targets (issue 9): healthy orbit with multipliers <= 50 ms, fault orbit
<= 0.5 s, by shooting on one core.  Libraries are compiled (and cached)
before timing; the medians of ``--repeat`` runs are printed.
"""
from __future__ import annotations

import argparse
import time
import warnings

import numpy as np


def _median(fn, n):
    ts = []
    out = None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    import casgear
    from casgear.dynamics import attractor
    from casgear.model.planetary import build_planetary
    from casgear.orbits import find_orbit
    from casgear.solve import solver_for

    rows = []
    for name, k, targ in (("paper-health", 1, 0.05), ("paper-fault", 18, 0.5)):
        sysm = build_planetary(casgear.load_model(name))
        p = sysm.p(omega=0.5, backlash=2.0)
        pm = solver_for(sysm, None)
        a = attractor(sysm, p, transient=540, samples=2, section="fault" if k > 1 else "mesh")
        # warm up every library and cached function once
        find_orbit(sysm, p, periods=k, x0=a.x_final, cycle0=a.cycle_final)
        find_orbit(sysm, p, periods=k, x0=a.x_final, cycle0=a.cycle_final, method="multiple-shooting",
                   estimate_accuracy=False)
        x_static = casgear.solve.static_state(sysm, p)

        def brute():
            X = pm.advance(x_static, p, 540)
            return pm.monodromy(X[-1], p, n_periods=k, cycle0=540)

        t_b, _ = _median(brute, args.repeat)
        t_s, o = _median(lambda: find_orbit(sysm, p, periods=k, x0=a.x_final, cycle0=a.cycle_final,
                                            estimate_accuracy=False), args.repeat)
        t_a, oa = _median(lambda: find_orbit(sysm, p, periods=k, x0=a.x_final, cycle0=a.cycle_final),
                          args.repeat)
        t_m, om = _median(lambda: find_orbit(sysm, p, periods=k, x0=a.x_final, cycle0=a.cycle_final,
                                             method="multiple-shooting", estimate_accuracy=False), args.repeat)
        # from a poor guess: the static state
        t_st, ost = _median(lambda: find_orbit(sysm, p, periods=k, x0=x_static, estimate_accuracy=False),
                            args.repeat)
        rows.append((name, k, t_b, t_s, t_a, t_m, t_st, ost.iterations, targ, o, oa))
    print(f"{'model':14s} {'k':>3s} {'brute 540T+M':>13s} {'shooting':>10s} {'+accuracy':>10s} {'mult.shoot':>10s} "
          f"{'from static':>12s} {'target':>7s}")
    for name, k, t_b, t_s, t_a, t_m, t_st, it, targ, o, oa in rows:
        print(f"{name:14s} {k:3d} {t_b * 1e3:10.1f} ms {t_s * 1e3:7.1f} ms {t_a * 1e3:7.1f} ms {t_m * 1e3:7.1f} ms "
              f"{t_st * 1e3:7.1f} ms ({it} it) {targ * 1e3:5.0f} ms  {'ok' if t_s <= targ else 'MISSED'}")
    for name, k, *_, o, oa in rows:
        print(f"{name}: |mu| = {np.array2string(np.abs(o.multipliers), precision=4)}; Liouville "
              f"{o.liouville_defect:.2e}; accuracy {oa.accuracy:.2e}")


if __name__ == "__main__":
    main()
