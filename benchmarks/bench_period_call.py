"""The period map's compiled calls: DM arguments against the per-thread buffer (casgear.solve.buffered).

A DM call of a CasADi Function allocates and zeroes the function's work vector every call; for the
gearbox's block function that is ~3.7 MB, above glibc's mmap threshold, so every call maps, zeroes and
unmaps fresh pages.  This runs the same `PeriodMap.advance` calls both ways in one process, alternated
(rounds), and prints calls per second side by side with the ratio:

- "sweep point": one 700-period advance (the paper's 500 + 200 periods) of the fault model
  (paper-fault, 18 mesh cycles per excitation period) and of the healthy one, b = 2, Omega = 1;
- "one period": 200 single-period advances (Newton / continuation style) of the healthy model.

The DM way is the same function called as before (``fn(*args)`` then ``.full()``); the results are
checked equal bit for bit.  Absolute rates differ 3x between machines of this kind: read the ratios.

Usage::

    python benchmarks/bench_period_call.py [--rounds 5]
"""
from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np


def main(argv=None) -> None:
    from casgear import load_model
    from casgear.model import build_planetary
    from casgear.solve import period_map, static_state

    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args(argv)
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    cases = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in ("paper-fault", "paper-health"):
            s = build_planetary(load_model(name))
            p = s.p_vector({"omega": 1.0, "backlash": 2.0})
            pm = period_map(s)
            cases.append((f"{name}: one 700-period advance", pm, static_state(s, p), p, 1, 700))
        cases.append(("paper-health: 200 one-period advances", pm, static_state(s, p), p, 200, 1))

    def dm_call(pm):
        def call(fn, *args):
            out = fn(*args)
            out = out if isinstance(out, (list, tuple)) else [out]
            return [np.asarray(o.full()) for o in out]
        return call

    rows = []
    for label, pm, x0, p, calls, n in cases:
        buffered = pm._call
        pm.advance(x0, p, n)  # compile / load once
        t = {"DM": [], "buffer": []}
        ref = {}
        for _ in range(a.rounds):
            for way in ("DM", "buffer"):
                pm._call = dm_call(pm) if way == "DM" else buffered
                t0 = time.perf_counter()
                for _ in range(calls):
                    X = pm.advance(x0, p, n)
                t[way].append((time.perf_counter() - t0) / calls)
                ref[way] = X
        pm._call = buffered
        same = np.array_equal(ref["DM"], ref["buffer"], equal_nan=True)
        rows.append((label, min(t["DM"]), np.median(t["DM"]), min(t["buffer"]), np.median(t["buffer"]), same))
    print(f"{'case':44s} {'DM best/median (ms)':>22s} {'buffer best/median (ms)':>26s} {'ratio best/median':>19s} same")
    for label, db, dm, bb, bm, same in rows:
        print(f"{label:44s} {db * 1e3:10.2f} / {dm * 1e3:8.2f} {bb * 1e3:12.2f} / {bm * 1e3:9.2f} "
              f"{db / bb:9.2f} / {dm / bm:6.2f}  {same}")
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
