"""The default RK4 map (jump-aligned grid, event-located) against the other grid/step choices, in one run.

    python benchmarks/bench_events.py [--model paper-health] [--omega 0.5] [--backlash 2]
                                      [--periods 640] [--repeat 5] [--steps 256] [--grids aligned,uniform]

Rows: the compiled period map on both grids (``grid="aligned"``, the
default: every TVMS jump on a step boundary; ``grid="uniform"``: the paper's
equal steps) with ``events=True`` (the default: a step whose switching
function changes sign is split at the located crossing) and
``events=False`` (plain steps); same system, same start, same number of
steps; rates in base (mesh) periods per CPU second of this process, best and
median of ``--repeat`` rounds (a round runs every map once, so machine load
hits all alike); the cost ratios per period (issue 18's target: events <=
1.25x the plain map; and the new default against the old one, aligned
against uniform, both event-located), the compile time of each library
(wall), the share of steps that contained an event, and the accuracy of
every map at ``--steps`` against the default map at 8x the steps (its
fourth-order limit; CVODES at rtol 1e-12 agrees with it to 4.5e-11 here,
docs/events.md): difference of the period-end state after
``--accuracy-periods`` periods from the same start on the attractor.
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
    ap.add_argument("--accuracy-periods", type=int, default=4)
    ap.add_argument("--grids", default="uniform,aligned",
                    help="grids to run (comma-separated; the default map's grid, aligned, is always run)")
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
    grids = [g for g in ("uniform", "aligned") if g in a.grids.split(",") or g == "aligned"]
    keys = [(g, ev) for g in grids for ev in (False, True)]
    maps, compile_s = {}, {}
    for k in keys:
        t = time.perf_counter()
        maps[k] = period_map(sysm, RK4(steps_per_period=a.steps, grid=k[0], events=k[1], cache_dir=cache))
        compile_s[k] = time.perf_counter() - t
    default = ("aligned", True)
    assert RK4().grid == default[0] and RK4().events == default[1]
    x0 = maps[default].advance(static_state(sysm, p), p, 500)[-1]  # on the attractor
    rates = {k: [] for k in keys}
    for _ in range(a.repeat):
        for k in keys:
            t = time.process_time()
            maps[k].advance(x0, p, a.periods)
            rates[k].append(a.periods / (time.process_time() - t))
    # share of steps with an event: sign changes of g between consecutive steps
    sw = sysm.switching
    tau, X = maps[default].dense(x0, p, 8)
    phase = tau / sysm.base_period(p)
    s_at = sysm.excitation.sample(phase) if sysm.n_exc else np.zeros((0, len(tau)))
    G = np.array([np.asarray(sw.g(tau[i], X[i], p, s_at[:, i])).ravel() for i in range(len(tau))])
    ev_steps = np.mean(np.any(np.sign(G[1:]) != np.sign(G[:-1]), axis=1))
    ref = period_map(sysm, RK4(steps_per_period=8 * a.steps, cache_dir=cache))
    xr = ref.advance(x0, p, a.accuracy_periods)[-1]
    err = {k: float(np.max(np.abs(maps[k].advance(x0, p, a.accuracy_periods)[-1] - xr))) for k in keys}

    print(f"model {a.model}: Omega {a.omega}, b {a.backlash}, {a.steps} steps per period, "
          f"{sysm.switching.n_surfaces} switching surfaces; {a.periods} periods x {a.repeat} rounds")
    print(f"{'map':<34}{'best /s':>12}{'median /s':>12}{'compile s':>11}{'error':>11}")
    for k in keys:
        name = f"{k[0]}, {'event-located' if k[1] else 'plain'}" + (" (default)" if k == default else "")
        print(f"{name:<34}{max(rates[k]):>12.1f}{statistics.median(rates[k]):>12.1f}{compile_s[k]:>11.1f}"
              f"{err[k]:>11.2e}")

    def ratio(num, den):
        return (f"best {max(rates[den]) / max(rates[num]):.3f}, "
                f"median {statistics.median(rates[den]) / statistics.median(rates[num]):.3f}")

    uni = "uniform" in grids
    print(f"cost per period, events/plain: aligned {ratio(('aligned', True), ('aligned', False))}"
          + (f"; uniform {ratio(('uniform', True), ('uniform', False))}" if uni else "") + " (target <= 1.25)")
    if uni:
        print(f"cost per period, aligned/uniform (both event-located: the new default against the old): "
              f"{ratio(('aligned', True), ('uniform', True))}")
        print(f"cost per period, default against the paper's plain uniform map: "
              f"{ratio(('aligned', True), ('uniform', False))}")
    print(f"steps containing a switching event: {100 * ev_steps:.2f} %")
    print(f"error: period-end state after {a.accuracy_periods} periods against the default map "
          f"at {8 * a.steps} steps")


if __name__ == "__main__":
    main()
