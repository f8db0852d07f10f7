"""Benchmark: the sensor signal and the condition indicators of one periodic orbit
(issue 21 target: indicators of one orbit <= 50 ms).

Rows, one core, side by side in one run:
* ``sensor_signal`` of the healthy period-1 orbit and of the chipped model's
  18-period orbit (Omega = 0.5, b = 2; 256 steps per mesh cycle, 13824
  samples per carrier revolution);
* ``indicators`` (the tidy table) and ``indicator_values`` (the dict) of
  each signal;
* baselines: one ``numpy.fft.rfft`` of a revolution (the floor: every
  indicator needs about six transforms) and one Newton re-solve of the same
  orbit from its own fixed point (``find_orbit(x0=orbit.x0)``, what a point of
  a detectability map costs anyway).

Model building, the compiled-code cache and the first orbit are outside the
timings; so is the first sensor signal of a system, which samples the
excitation on the grid once (about 20 ms for the fault model's 18 x 256
phases; every later orbit of that system, at any Omega, reuses it).  Run: ``PYTHONPATH=. python benchmarks/diagnosis_indicators.py``.
"""
from __future__ import annotations

import os
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from casgear.diagnosis import indicator_values, indicators, sensor_signal  # noqa: E402
from casgear.model import build_planetary  # noqa: E402
from casgear.orbits import find_orbit  # noqa: E402
from casgear.spec import load_model  # noqa: E402

P = {"omega": 0.5, "backlash": 2.0}
TARGET = 0.050


def best(fn, repeat=7):
    ts = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), out


def main():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        models = {"health": build_planetary(load_model("paper-health")),
                  "fault 1.5 mm": build_planetary(load_model("paper-fault"))}
    print(f"{'row':44s} {'best':>10s}")
    for label, s in models.items():
        orb = find_orbit(s, P, periods=s.period_cycles, estimate_accuracy=False)
        t_sig, sig = best(lambda: sensor_signal(s, orb))
        t_tab, _ = best(lambda: indicators(sig))
        t_val, _ = best(lambda: indicator_values(sig))
        t_fft, _ = best(lambda: np.fft.rfft(sig.values), repeat=50)
        t_newton, _ = best(lambda: find_orbit(s, P, periods=s.period_cycles, x0=orb.x0, estimate_accuracy=False),
                           repeat=3)
        total = t_sig + t_tab
        print(f"{label + ': sensor_signal':44s} {1e3 * t_sig:8.2f} ms")
        print(f"{label + ': indicators (table)':44s} {1e3 * t_tab:8.2f} ms")
        print(f"{label + ': indicator_values (dict)':44s} {1e3 * t_val:8.2f} ms")
        print(f"{label + ': signal + table':44s} {1e3 * total:8.2f} ms  (target {1e3 * TARGET:.0f} ms, "
              f"{'ok' if total <= TARGET else 'MISSED'})")
        print(f"{label + ': baseline one rfft of a revolution':44s} {1e3 * t_fft:8.3f} ms  "
              f"(indicators = {t_val / t_fft:.0f} rffts)")
        print(f"{label + ': baseline Newton re-solve of the orbit':44s} {1e3 * t_newton:8.2f} ms  "
              f"(signal + table = {total / t_newton:.2f} of it)")


if __name__ == "__main__":
    main()
