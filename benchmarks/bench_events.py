"""Event-located RK4 map against the plain fixed grid, measured in this run.

    python benchmarks/bench_events.py [--model paper-health] [--omega 0.5] [--backlash 2]
                                      [--periods 640] [--repeat 5] [--steps 256]

Rows: the compiled period map with ``RK4(events=True)`` (the default: a
step whose switching function changes sign is split at the located
crossing) and with ``RK4(events=False)`` (the paper's plain grid), same
system, same start, same number of steps; rates in base (mesh) periods per
CPU second of this process, best and median of ``--repeat`` rounds (a round
runs both maps once, so machine load hits both alike), their ratio (issue
18's target: events <= 1.25x the plain cost), the compile time of each
library (wall), the share of steps that contained an event, and the
accuracy of both maps at ``--steps`` against the event-located map at 8x
the steps (its fourth-order limit: difference of the period-end state
after ``--accuracy-periods`` periods from the same start on the attractor).
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import warnings

import numpy as np


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="paper-health")
    ap.add_argument("--omega", type=float, default=0.5)
    ap.add_argument("--backlash", type=float, default=2.0)
    ap.add_argument("--periods", type=int, default=640)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--steps", type=int, default=256)
    ap.add_argument("--grid", default="aligned", choices=("uniform", "aligned"),
                    help="step grid of all maps (aligned: TVMS jumps on step boundaries, so the error shows "
                         "what the events change; uniform: the jumps inside steps dominate both maps' error)")
    ap.add_argument("--accuracy-periods", type=int, default=4)
    ap.add_argument("--cache-dir", default=None, help="library cache (default: a fresh temporary one)")
    a = ap.parse_args(argv)

    from casgear import load_model
    from casgear.model.planetary import build_planetary
    from casgear.solve import RK4, period_map, static_state

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sysm = build_planetary(load_model(a.model))
    p = sysm.p_vector({"omega": a.omega, "backlash": a.backlash})
    cache = a.cache_dir or tempfile.mkdtemp(prefix="casgear-bench-events-")
    maps, compile_s = {}, {}
    for ev in (False, True):
        t = time.perf_counter()
        maps[ev] = period_map(sysm, RK4(steps_per_period=a.steps, events=ev, grid=a.grid, cache_dir=cache))
        compile_s[ev] = time.perf_counter() - t
    x0 = maps[True].advance(static_state(sysm, p), p, 500)[-1]  # on the attractor
    rates = {False: [], True: []}
    for _ in range(a.repeat):
        for ev in (False, True):
            t = time.process_time()
            maps[ev].advance(x0, p, a.periods)
            rates[ev].append(a.periods / (time.process_time() - t))
    # share of steps with an event: sign changes of g between consecutive steps
    sw = sysm.switching
    tau, X = maps[True].dense(x0, p, 8)
    phase = tau / sysm.base_period(p)
    s_at = sysm.excitation.sample(phase) if sysm.n_exc else np.zeros((0, len(tau)))
    G = np.array([np.asarray(sw.g(tau[i], X[i], p, s_at[:, i])).ravel() for i in range(len(tau))])
    ev_steps = np.mean(np.any(np.sign(G[1:]) != np.sign(G[:-1]), axis=1))
    ref = period_map(sysm, RK4(steps_per_period=8 * a.steps, events=True, grid=a.grid, cache_dir=cache))
    xr = ref.advance(x0, p, a.accuracy_periods)[-1]
    err = {ev: float(np.max(np.abs(maps[ev].advance(x0, p, a.accuracy_periods)[-1] - xr))) for ev in (False, True)}

    print(f"model {a.model}: Omega {a.omega}, b {a.backlash}, {a.steps} steps per period ({a.grid} grid), "
          f"{sysm.switching.n_surfaces} switching surfaces; {a.periods} periods x {a.repeat} rounds")
    print(f"{'map':<26}{'best /s':>12}{'median /s':>12}{'compile s':>11}{'error':>11}")
    for ev, name in ((False, "plain grid (events=False)"), (True, "event-located (default)")):
        print(f"{name:<26}{max(rates[ev]):>12.1f}{statistics.median(rates[ev]):>12.1f}{compile_s[ev]:>11.1f}"
              f"{err[ev]:>11.2e}")
    print(f"cost ratio events/plain per period: best {max(rates[False]) / max(rates[True]):.3f}, "
          f"median {statistics.median(rates[False]) / statistics.median(rates[True]):.3f} (target <= 1.25)")
    print(f"steps containing a switching event: {100 * ev_steps:.2f} %")
    print(f"error: period-end state after {a.accuracy_periods} periods against the event-located map "
          f"at {8 * a.steps} steps")


if __name__ == "__main__":
    main()
