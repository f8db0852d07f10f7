"""Benchmark: the fixed cost of every orbit a detectability map finds (issue 21): its dense record,
sensor signal, indicators and design outputs, the baseline's code and this tree's side by side in
one run, with the largest relative difference of every value between the two.

Sources (paper-fault 1.5 mm and paper-health, Omega = 0.5, b = 2; 256 aligned RK4 steps per mesh
cycle): an 18-period :class:`~casgear.diagnosis.PeriodicRecord` (what ``maps._iterate`` records, 4609
nodes), the same orbit found by Newton (a ``PeriodicOrbit``: its ``dense()`` is part of the signal),
and the healthy model's period-1 orbit.

Rows per source, best of ``--repeat`` (default 30) calls, old and new called alternately, ms: ``dense`` (``PeriodMap.dense`` of one
orbit period; ``advance`` of as many periods beside it), ``sensor_signal`` (an orbit's own dense
record is computed once and kept by the orbit: not in this row), ``indicator_values``,
``design_outputs``, and their sum with ``dense`` (what every orbit a map finds costs once).  The baseline is
``casgear/diagnosis/sensor.py``, ``condition.py`` and ``casgear/solve/rk4.py`` of git revision
``--baseline`` (default 4ad47b2, the branch's start) loaded as modules beside this tree's (the
baseline's ``PeriodMap`` class on this tree's compiled library: its ``dense`` chains the per-period
function in one MX function, this tree's calls the library's ``dense_exc``; both records are
compared bit for bit).  Differences: ``max |new - old| / max |old|`` of the signal, of every force / DTE /
contact array, and ``|new - old| / |old|`` of every indicator and design value (the values are the
same to round-off: the interpolant's fraction from the phase, not from ``tau``; the regular signal
as the raw minus the difference).
Run: ``PYTHONPATH=. python benchmarks/diagnosis_signal.py [--repeat N] [--baseline REV]``.
"""
from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _arg(name, default):
    return sys.argv[sys.argv.index(name) + 1] if name in sys.argv else default


def baseline_module(rev: str, rel: str, name: str):
    """``rel`` at git revision ``rev`` as a module named ``name`` (imports resolve in this tree)."""
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{rel}"], check=True, capture_output=True,
                         text=True).stdout
    spec = importlib.util.spec_from_loader(name, loader=None)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    exec(compile(src, f"{rev}:{rel}", "exec"), mod.__dict__)
    return mod


def best(fn, repeat):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * min(ts)


def best_pair(fo, fn, repeat):
    """``best`` of two functions called alternately (a load change hits both alike)."""
    to, tn = [], []
    for _ in range(repeat):
        for f, ts in ((fo, to), (fn, tn)):
            t = time.perf_counter()
            f()
            ts.append(time.perf_counter() - t)
    return 1e3 * min(to), 1e3 * min(tn)


def rel_dict(a: dict, b: dict) -> float:
    worst = 0.0
    for k in b:
        x, y = float(a[k]), float(b[k])
        if np.isnan(x) and np.isnan(y):
            continue
        worst = max(worst, abs(x - y) / max(abs(y), 1e-300))
    return worst


def rel_arrays(a: dict, b: dict) -> float:
    return max((float(np.max(np.abs(a[k] - b[k])) / max(np.max(np.abs(b[k])), 1e-300)) for k in b), default=0.0)


def main():
    repeat = int(_arg("--repeat", 30))
    rev = _arg("--baseline", "4ad47b2")
    from casgear.diagnosis import condition, sensor
    from casgear.diagnosis.maps import _iterate, design_outputs
    from casgear.model import build_planetary
    from casgear.orbits import find_orbit
    from casgear.solve.simulation import solver_for
    from casgear.spec import load_model

    old_s = baseline_module(rev, "casgear/diagnosis/sensor.py", "casgear_baseline_sensor")
    old_c = baseline_module(rev, "casgear/diagnosis/condition.py", "casgear_baseline_condition")
    old_r = baseline_module(rev, "casgear/solve/rk4.py", "casgear_baseline_rk4")
    P = {"omega": 0.5, "backlash": 2.0}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fault = build_planetary(load_model("paper-fault"))
        health = build_planetary(load_model("paper-health"))
        rec, _, _ = _iterate(fault, P, 18, None, 0, 500)
        orb = find_orbit(fault, P, periods=18, x0=rec.x0, cycle0=rec.cycle0, estimate_accuracy=False)
        orb1 = find_orbit(health, P, periods=1, estimate_accuracy=False)
    sources = [("fault 18-period record", fault, rec), ("fault 18-period orbit", fault, orb),
               ("health period-1 orbit", health, orb1)]
    load0 = os.getloadavg()
    print(f"baseline {rev} (old) against this tree (new); best of {repeat}, ms per orbit")
    print(f"{'source: row':48s} {'old':>8s} {'new':>8s} {'new/old':>8s}")
    for label, s, src in sources:
        pm = solver_for(s, None)
        pv = s.p_vector(P)
        k = int(src.periods)
        x0, c0 = np.asarray(src.x0, dtype=float), int(src.cycle0)
        t_adv = best(lambda: pm.advance(x0, pv, k, cycle0=c0), repeat)
        # the baseline's PeriodMap class on this tree's library (its dense: the per-period function
        # chained in one MX function; this tree's: the library's dense_exc per excitation period)
        pm_o = old_r.PeriodMap(s, pm.steps_per_period, pm.method, pm._f, pm.library_path,
                               old_r._samples(s, pm.steps_per_period, pm.grid), pm.block_periods, pm.tangent_dirs,
                               pm.grid, pm.cache_dir, pm.block_periods_asked, pm.events, pm.events_asked)
        t_dense, t_dense_new = best_pair(lambda: pm_o.dense(x0, pv, k, cycle0=c0),
                                         lambda: pm.dense(x0, pv, k, cycle0=c0), repeat)
        same = all(np.array_equal(a, b) for a, b in zip(pm_o.dense(x0, pv, k, cycle0=c0), pm.dense(x0, pv, k, cycle0=c0)))
        src_o = src
        if isinstance(src, sensor.PeriodicRecord):   # the baseline's own class (its isinstance test)
            src_o = old_s.PeriodicRecord(**{f: getattr(src, f) for f in src.__dataclass_fields__})
        for mod, x in ((old_s, src_o), (sensor, src)):   # warm both paths (caches, compiled functions)
            mod.sensor_signal(s, x)
        so, sn = old_s.sensor_signal(s, src_o), sensor.sensor_signal(s, src)
        rows = [("sensor_signal", lambda: old_s.sensor_signal(s, src_o), lambda: sensor.sensor_signal(s, src)),
                ("indicator_values", lambda: old_c.indicator_values(so), lambda: condition.indicator_values(sn)),
                ("design_outputs", lambda: design_outputs(so), lambda: design_outputs(sn))]
        tot_o, tot_n = t_dense, t_dense_new
        print(f"{label + ': advance (' + str(k) + ' periods)':48s} {t_adv:8.2f} {t_adv:8.2f}")
        print(f"{label + ': dense (' + str(k) + ' periods)':48s} {t_dense:8.2f} {t_dense_new:8.2f} "
              f"{t_dense_new / t_dense:8.2f}  (tau, X bit for bit: {same})")
        for name, fo, fn in rows:
            a, b = best_pair(fo, fn, repeat)
            tot_o += a
            tot_n += b
            print(f"{label + ': ' + name:48s} {a:8.2f} {b:8.2f} {b / a:8.2f}")
        print(f"{label + ': dense + the three':48s} {tot_o:8.2f} {tot_n:8.2f} {tot_n / tot_o:8.2f}")
        vo, vn = old_c.indicator_values(so), condition.indicator_values(sn)
        do, dn = design_outputs(so), design_outputs(sn)
        d_sig = float(np.max(np.abs(sn.values - so.values)) / np.max(np.abs(so.values)))
        print(f"  differences: signal {d_sig:.1e}, forces {rel_arrays(sn.forces, so.forces):.1e}, "
              f"dte {rel_arrays(sn.dte_m, so.dte_m):.1e}, contact {rel_arrays(sn.contact, so.contact):.1e}, "
              f"indicators {rel_dict(vn, vo):.1e} (on the same signal "
              f"{rel_dict(condition.indicator_values(sn), old_c.indicator_values(sn)):.1e}), "
              f"design {rel_dict(dn, do):.1e}")
    load1 = os.getloadavg()
    print(f"load average (1 min) before {load0[0]:.2f}, after {load1[0]:.2f} ({os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
