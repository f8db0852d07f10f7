"""Stiffness benchmark: the fault-period TVMS of every mesh at 256 points per
mesh cycle, against baselines measured in the same run.

    python benchmarks/bench_stiffness.py [--model paper-fault] [--points 256] [--repeat 5]

Rows:

* casgear build      -- ``planetary_tvms(spec)``: the PEM integrals on the
  spline nodes of the healthy and chipped pair curves (both meshes);
* casgear evaluate   -- ``tvms.k_all(phi)`` for every planet and both meshes
  at ``points`` samples per mesh cycle over the fault period (exact
  evaluation of the pair-sum representation);
* casgear total      -- build + evaluate (the bar: < 2 s);
* direct PEM, vectorised -- the same samples, every pair in contact
  evaluated by the PEM integrals directly (one vectorised call per mesh and
  pair slot, no interpolation);
* direct PEM, point by point -- the naive code: the PEM integrals of every
  pair in contact recomputed for each sample separately.  Timed on the first
  ``--naive-cycles`` mesh cycles and scaled to the whole period (printed as
  such).

Times are CPU seconds of this process (best and median of ``--repeat``);
the agreement of the three results is printed too.
"""
from __future__ import annotations

import argparse
import math
import statistics
import time
import warnings

import numpy as np

from casgear.gears.stiffness import FitRangeWarning, Material, _tooth, chip_plane_for, pair_compliances, planetary_tvms
from casgear.spec import load_model

warnings.simplefilter("ignore", FitRangeWarning)


def timed(fn, repeat):
    ts, out = [], None
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        ts.append(time.process_time() - t0)
    return min(ts), statistics.median(ts), out


def direct_models(spec, tvms):
    """Tooth models for direct PEM evaluation (the same the build uses)."""
    geo = tvms.geometry
    mat = Material(spec.get("material.youngs_modulus"), spec.get("material.poisson_ratio"))
    nq = spec.get("numerics.quadrature_points")
    sun, planet, ring = (_tooth(g, spec, mat, nq, warn=False) for g in (geo.sun, geo.planet, geo.ring))
    chip = {}
    if tvms.fault is not None and tvms.fault.plane is not None:
        f = spec.values["fault"]
        g = geo.sun if f["gear"] == "sun" else geo.planet
        plane = chip_plane_for(g, spec)
        if f["gear"] == "sun":
            chip["sun_planet"] = (planet, _tooth(geo.sun, spec, mat, nq, chip=plane, warn=False))
        else:
            chip["sun_planet"] = (_tooth(geo.planet, spec, mat, nq, chip=plane, warn=False), sun)
            chip["ring_planet"] = (_tooth(geo.planet, spec, mat, nq, chip=plane, chip_side=-1, warn=False), ring)
    return {"sun_planet": (planet, sun), "ring_planet": (planet, ring)}, chip


def direct_eval(tvms, models, chip, phi, kind, i, pointwise=False):
    """Mesh stiffness at phi by summing directly evaluated pairs."""
    mesh = tvms.geometry.sun_planet if kind == "sun_planet" else tvms.geometry.ring_planet
    eps = mesh.contact_ratio
    rule = tvms._chip_rule(kind, i)
    out = np.zeros(phi.size)
    for u, J in tvms._pairs(kind, i, phi):
        on = u <= eps
        hit = np.zeros(phi.size, bool) if rule is None else (np.mod(J - rule[1], rule[2]) == 0)
        for sel, (p, m) in ((on & ~hit, models[kind]), (on & hit, chip.get(kind, models[kind]))):
            if not np.any(sel):
                continue
            if pointwise:
                for j in np.flatnonzero(sel):
                    out[j] += pair_compliances(mesh, p, m, u[j:j + 1])["k"][0]
            else:
                out[sel] += pair_compliances(mesh, p, m, u[sel])["k"]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="paper-fault")
    ap.add_argument("--points", type=int, default=256, help="samples per mesh cycle")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--naive-cycles", type=int, default=1, help="mesh cycles timed for the point-by-point baseline")
    a = ap.parse_args()
    spec = load_model(a.model)

    tb, tbm, tvms = timed(lambda: planetary_tvms(spec, warn=False), a.repeat)
    P, N = tvms.period_cycles, tvms.n_planets
    phi = np.arange(P * a.points) / a.points
    te, tem, K = timed(lambda: tvms.k_all(phi), a.repeat)
    n_eval = K.size

    models, chip = direct_models(spec, tvms)
    kinds = [("sun_planet", i) for i in range(N)] + [("ring_planet", i) for i in range(N)]
    tv, tvm, Kv = timed(lambda: np.stack([direct_eval(tvms, models, chip, phi, k, i) for k, i in kinds]),
                        max(1, a.repeat // 2))
    nc = min(a.naive_cycles, P)
    sub = phi[: nc * a.points]
    tn, _, Kn = timed(lambda: np.stack([direct_eval(tvms, models, chip, sub, k, i, pointwise=True) for k, i in kinds]), 1)
    tn_full = tn * P / nc

    err_v = float(np.max(np.abs(K - Kv)) / np.max(K))
    err_n = float(np.max(np.abs(K[:, : sub.size] - Kn)) / np.max(K))
    print(f"model {a.model}: {N} planets, fault period {P} mesh cycles, {a.points} points/cycle, "
          f"{n_eval} mesh-stiffness values ({2 * N} meshes)")
    print(f"{'':34s}{'best [s]':>12s}{'median [s]':>12s}")
    print(f"{'casgear build (PEM on nodes)':34s}{tb:12.4f}{tbm:12.4f}")
    print(f"{'casgear evaluate (k_all)':34s}{te:12.4f}{tem:12.4f}   {n_eval / te / 1e6:.2f} M values/s")
    print(f"{'casgear total':34s}{tb + te:12.4f}{tbm + tem:12.4f}   (bar: < 2 s)")
    print(f"{'direct PEM, vectorised':34s}{tv:12.4f}{tvm:12.4f}   x{tv / (tb + te):.1f} of casgear total; "
          f"max |diff| / k_max = {err_v:.1e}")
    print(f"{'direct PEM, point by point':34s}{tn_full:12.4f}{'':12s}   scaled from {nc} cycle(s) ({tn:.2f} s); "
          f"x{tn_full / (tb + te):.0f} of casgear total; max |diff| / k_max = {err_n:.1e}")


if __name__ == "__main__":
    main()
