"""``casgear modes``: natural frequencies and mode shapes of the linear model.

The linear model is the planetary model at mean mesh stiffness, without
backlash and STE, undamped (``M q'' + K q = 0``, ring fixed, rigid rotation
removed: N + 1 modes, none at zero frequency).  Mode shapes are given in the
line-of-action body coordinates (sun, planets, carrier; zero rigid
momentum, largest entry 1) and in the reduced coordinates ``z, y_i``.
Modes are classified after Lin & Parker (1999): *planet* modes (sun and
carrier at rest, multiplicity N - 1) and *rotational* modes.

With sun and carrier at rest only the planets' spin moves in a planet mode,
so its frequency is sqrt((k_sp + k_rp) / m_p) / 2 pi with m_p = I_p / r_bp^2
(bodies.planet_inertia_kg_m2 on the planet's base circle); the planet's
orbiting mass (bodies.planet_mass_kg) moves with the carrier and enters
the rotational modes only.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from casgear.cli.main import add_model_args
from casgear.cli.options import add_stiffness_arg, tvms_from_args
from casgear.spec import SpecError, load_model

EPILOG = """\
examples:
  casgear modes paper-health
  casgear modes paper-health --set planets.count=4 --json
  casgear modes paper-health --mean-stiffness 4e8 5e8
"""


def register(sub) -> None:
    p = sub.add_parser("modes", help="natural frequencies (Hz) and mode shapes of the linear model",
                       description=__doc__.split("\n\n")[0] + " " + __doc__.split("\n\n")[1],
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_model_args(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    add_stiffness_arg(p)
    p.set_defaults(func=run)


def modes_summary(spec, tvms=None) -> dict:
    """The ``modes`` result as a plain dict (the JSON of ``--json``)."""
    from casgear.model.planetary import default_tvms, linear_model, planetary_geometry, planetary_model
    planetary_geometry(spec)  # geometry errors before the (slower) stiffness
    tvms = default_tvms(spec) if tvms is None else tvms
    lm = linear_model(spec, tvms=tvms)
    model = planetary_model(spec, "none", tvms=tvms)
    f, V, U = lm.modes()
    n = lm.geometry.n_planets
    kinds = []
    for k in range(len(f)):
        u = U[:, k]
        kinds.append("planet" if abs(u[0]) < 1e-8 and abs(u[-1]) < 1e-8 else "rotational")
    mult = [int(np.sum(np.isclose(f, fk, rtol=1e-8))) for fk in f]
    Vn = V / np.abs(V).max(axis=0, keepdims=True)
    for k in range(Vn.shape[1]):
        j = int(np.argmax(np.abs(Vn[:, k])))
        Vn[:, k] *= np.sign(Vn[j, k])
    sc = model.scales
    return {
        "model": spec.name,
        "model_hash": spec.model_hash(),
        "n_planets": n,
        "frequencies_hz": [float(v) for v in f],
        "frequencies_over_w_n": [float(v * 2 * math.pi / sc["w_n"]) for v in f],
        "mode_types": kinds,
        "multiplicity": mult,
        "body_coordinates": list(lm.body_names),
        "mode_shapes": [{b: float(U[i, k]) for i, b in enumerate(lm.body_names)} for k in range(len(f))],
        "reduced_coordinates": list(lm.coordinates),
        "mode_shapes_reduced": [{c: float(Vn[i, k]) for i, c in enumerate(lm.coordinates)} for k in range(len(f))],
        "mean_stiffness_N_per_m": {"sun_planet": lm.k_sun_planet, "ring_planet": lm.k_ring_planet},
        # planet modes (Lin & Parker 1999): sun and carrier at rest, so only the planets' spin moves; the
        # orbiting mass planet_mass_kg rides with the carrier and takes no part
        "planet_mode_formula_hz": math.sqrt((lm.k_sun_planet + lm.k_ring_planet) / lm.geometry.m_p_eq) / (2 * math.pi),
        "planet_mode_mass_kg": lm.geometry.m_p_eq,
        "planet_mass_kg": lm.geometry.m_p,
        "w_n_rad_per_s": sc["w_n"],
        "f_n_hz": sc["f_n"],
    }


def run(args) -> int:
    spec = load_model(args.model, args.overrides)
    out = modes_summary(spec, tvms_from_args(spec, args))
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        print()
        return 0
    ms = out["mean_stiffness_N_per_m"]
    print(f"{out['model']}: linear model ({out['n_planets']} planets, mean stiffness, no backlash, undamped)")
    print(f"  mean mesh stiffness: sun-planet {ms['sun_planet']:.4e} N/m, ring-planet {ms['ring_planet']:.4e} N/m")
    print(f"  w_n = {out['w_n_rad_per_s']:.6g} rad/s ({out['f_n_hz']:.6g} Hz)")
    if out["n_planets"] > 1:
        print(f"  planet modes (multiplicity N - 1 = {out['n_planets'] - 1}): sqrt((k_sp + k_rp)/m_p)/(2 pi) = "
              f"{out['planet_mode_formula_hz']:.6g} Hz with m_p = I_p/r_bp^2 = {out['planet_mode_mass_kg']:.4g} kg, "
              f"the planet's spin inertia on its base circle (sun and carrier at rest; the orbiting "
              f"bodies.planet_mass_kg = {out['planet_mass_kg']:.4g} kg moves with the carrier, not in these modes)")
    names = out["body_coordinates"]
    head = f"  {'mode':>4}  {'f (Hz)':>12}  {'w/w_n':>8}  {'type':<10} {'mult':>4}  " + " ".join(f"{b:>9}" for b in names)
    print(head)
    for k, f in enumerate(out["frequencies_hz"]):
        shape = out["mode_shapes"][k]
        print(f"  {k + 1:>4}  {f:>12.2f}  {out['frequencies_over_w_n'][k]:>8.4f}  {out['mode_types'][k]:<10} "
              f"{out['multiplicity'][k]:>4}  " + " ".join(f"{(shape[b] if abs(shape[b]) >= 5e-5 else 0.0):>9.4f}" for b in names))
    print("  mode shapes: line-of-action displacements u (zero rigid momentum), largest entry 1")
    return 0
