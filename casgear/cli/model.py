"""``casgear model``: the derived equations of motion and the parameter table.

Prints the dimensionless equations that the Lagrange layer derived for the
model (``M q'' + sum_j F_j dd_j/dq = Q``), the mass, linear stiffness and
damping matrices with the state names, the force laws of every mesh, the
symbolic parameters with units and defaults, and the scales and
dimensionless groups (``w_n``, ``m_e``, ``k_ref``, ``b_c``, static mesh force).
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from casgear.cli.main import add_model_args
from casgear.cli.options import add_stiffness_arg, tvms_from_args
from casgear.spec import load_model

EPILOG = """\
examples:
  casgear model paper-health
  casgear model paper-fault --backlash smooth --smooth-width 0.05
  casgear model paper-health --set planets.count=4 --json
"""


def register(sub) -> None:
    p = sub.add_parser("model", help="print the derived equations of motion and the parameter table",
                       description=__doc__.split("\n\n")[1], epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_model_args(p)
    p.add_argument("--backlash", choices=("exact", "smooth", "none"), default="exact",
                   help="backlash law of the printed model (default exact)")
    p.add_argument("--smooth-width", type=float, default=0.05, metavar="EPS",
                   help="width of the smoothed dead zone, in units of b_c (with --backlash smooth)")
    p.add_argument("--json", action="store_true", help="print matrices, scales and parameters as JSON")
    add_stiffness_arg(p)
    p.set_defaults(func=run)


def _matrix(name: str, A: np.ndarray, rows, cols, fmt="{:>10.5f}") -> list[str]:
    w = max(len(c) for c in cols)
    width = max(10, w)
    lines = [f"  {name} ="]
    lines.append("    " + " " * 8 + " ".join(f"{c:>{width}}" for c in cols))
    for i, r in enumerate(rows):
        vals = " ".join(f"{(0.0 if abs(v) < 1e-14 else v):>{width}.5f}" for v in A[i])
        lines.append(f"    {r:>8}" + vals)
    return lines


def _lin_text(coeffs, names) -> str:
    out = ""
    for c, n in zip(coeffs, names):
        if abs(c) < 1e-14:
            continue
        sign = "-" if c < 0 else "+"
        mag = abs(c)
        term = n if abs(mag - 1) < 1e-12 else f"{mag:.6g} {n}"
        out += f" {sign} {term}" if out else (f"-{term}" if c < 0 else term)
    return out or "0"


def describe(model) -> dict:
    """Everything ``casgear model`` prints, as a dict."""
    from casgear.model.planetary import PARAMS, planetary_model
    from casgear.model.speeds import fault_period
    from casgear.spec import phasing_text

    sysm = model.system
    lin = model if model.backlash == "none" else planetary_model(model.spec, "none", tvms=model.tvms)
    mats = lin.linear_matrices(sysm.defaults)
    geo = model.geometry
    sc = model.scales
    dl = model.dimensionless
    n = geo.n_planets
    q = list(model.equations.coordinates)
    A = sysm.meta["deflection_matrix"]
    meshes = list(sysm.meta["mesh_names"])
    laws = []
    for j, m in enumerate(meshes):
        kind = "sp" if m.startswith("sp") else "rp"
        i = int(m[2:])
        d = _lin_text(A[j], q)
        dd = _lin_text(A[j], [f"{v}'" for v in q])
        laws.append({
            "mesh": m,
            "deflection": f"d_{m} = {d} - e_{m}",
            "force": f"F_{m} = k_{m}(phi) f(d_{m}) + c_{kind} (d_{m}')",
            "deflection_rate": f"d_{m}' = {dd} - e_{m}'",
            "ste": (f"e_{m} = ste * {dl['ste_weight_' + kind]:.6g} * sin(2 pi (phi + gamma_{m}) + phi_0), "
                    f"gamma_{m} = {float((model.tvms.phase_sun_planet if kind == 'sp' else model.tvms.phase_ring_planet)[i - 1]):.6g}"),
        })
    P = {k: float(v) for k, v in zip(sysm.params, sysm.defaults)}
    return {
        "model": model.spec.name,
        "model_hash": model.spec.model_hash(),
        "system": sysm.name,
        "code_hash": sysm.code_hash(),
        "backlash_law": model.backlash,
        "smooth_width": model.smooth_width if model.backlash == "smooth" else None,
        "states": list(sysm.states),
        "coordinates": dict(sysm.meta["coordinates"]),
        "excitation": list(sysm.excitation.names),
        "period_cycles": sysm.period_cycles,
        "fault_period": fault_period(sysm).text(),
        "phasing": phasing_text(geo.z_s, geo.n_planets),
        "mass_matrix": mats["M"].tolist(),
        "stiffness_matrix_mean": mats["K"].tolist(),
        "damping_matrix": mats["D"].tolist(),
        "load_vector": [0.0 if abs(v) < 1e-14 else float(v) for v in mats["Q"]],
        "force_laws": laws,
        "damping": {"c_sp": 2 * P["zeta_sp"] * math.sqrt(P["k_mean_sp"]),
                    "c_rp": 2 * P["zeta_rp"] * math.sqrt(P["k_mean_rp"] * dl["mu_rp"])},
        "parameters": [{"name": k, "default": P[k], "unit": PARAMS[k][0], "meaning": PARAMS[k][1]}
                       for k in sysm.params],
        "scales": {
            "w_n_rad_per_s": sc["w_n"], "f_n_hz": sc["f_n"], "m_e_kg": sc["m_e"], "k_ref_N_per_m": sc["k_ref"],
            "b_c_m": sc["b_c"], "F_ref_N": sc["F_ref"], "t_ref_s": sc["t_ref"],
        },
        "geometry": {
            "r_bs_mm": geo.r_bs * 1e3, "r_bp_mm": geo.r_bp * 1e3, "r_br_mm": geo.r_br * 1e3,
            "r_c_mm": geo.r_c * 1e3, "alpha_sp_deg": math.degrees(geo.alpha_sp),
            "alpha_rp_deg": math.degrees(geo.alpha_rp),
            "m_s_kg": geo.m_s_eq, "m_p_kg": geo.m_p_eq, "m_c_kg": geo.m_c_eq,
        },
        "groups": {
            "static_mesh_force_N": geo.static_mesh_force,
            "static_mesh_force": dl["static_mesh_force"],
            "T_c_N_m": geo.T_c, "T_s_N_m": geo.T_s,
            "mass_sun": dl["mass_sun"], "mass_planet": dl["mass_planet"], "mass_carrier": dl["mass_carrier"],
            "force_sun": dl["force_sun"], "force_carrier": dl["force_carrier"],
            "mean_stiffness_sp": P["k_mean_sp"], "mean_stiffness_rp": P["k_mean_rp"],
            "mesh_frequency_hz_at_default_omega": P["omega"] * sc["f_n"],
        },
        "n_planets": n,
        # what the event-located RK4 map switches on (found in the rhs graph, docs/events.md)
        "switching": None if sysm.switching is None else sysm.switching.as_dict(),
        "switching_text": (["0 switching surfaces (a smooth model: the event-located map runs as the plain map)"]
                           if sysm.switching is None else sysm.switching.describe()),
    }


def _text(d: dict) -> str:
    L = []
    L.append(f"{d['model']} (model hash {d['model_hash']}): {d['system']}, code hash {d['code_hash']}")
    law = d["backlash_law"] + (f" (smoothed, width {d['smooth_width']:g})" if d["smooth_width"] else "")
    L.append(f"  backlash law: {law}; {d['n_planets']} planets, {d['phasing']}; excitation period "
             f"{d['period_cycles']} mesh cycle(s) ({d['fault_period']})")
    L.append("")
    L.append("Equations of motion (dimensionless, tau = w_n t, lengths over b_c, ' = d/dtau):")
    L.append("  M q'' = -sum_j F_j dd_j/dq + Q,   q = (" + ", ".join(d["coordinates"]) + ")")
    for k, v in d["coordinates"].items():
        L.append(f"    {k:>4} = {v}")
    L.append("  rigid rotation eliminated as the cyclic coordinate (M = Schur complement, see docs/model.md)")
    q = list(d["coordinates"])
    L += _matrix("M", np.array(d["mass_matrix"]), q, q)
    L += _matrix("K (mean stiffness, no backlash)", np.array(d["stiffness_matrix_mean"]), q, q)
    L += _matrix("D (damping at the default zeta)", np.array(d["damping_matrix"]), q, q)
    L.append("  Q (load = 1) = (" + ", ".join(f"{v:.6g}" for v in d["load_vector"]) + ")")
    L.append("")
    L.append("Mesh force laws (f: dead zone of half-width b: d - b, 0, d + b; phi = tau / T, T = 2 pi / omega):")
    for fl in d["force_laws"]:
        L.append(f"  {fl['deflection']}")
        L.append(f"    {fl['force']},  {fl['ste']}")
    L.append(f"  c_sp = 2 zeta_sp sqrt(k_mean_sp) = {d['damping']['c_sp']:.6g},  "
             f"c_rp = 2 zeta_rp sqrt(k_mean_rp m_p/m_e) = {d['damping']['c_rp']:.6g}")
    L.append("")
    L.append("Switching surfaces (found in the rhs; the event-located RK4 map splits a step at each crossing):")
    L += [f"  {line}" for line in d["switching_text"]]
    L.append("")
    L.append("Parameters (symbolic; changing them never rebuilds the model):")
    L.append(f"  {'name':<10} {'default':>12}  {'unit':<4}  meaning")
    for p in d["parameters"]:
        L.append(f"  {p['name']:<10} {p['default']:>12.6g}  {p['unit']:<4}  {p['meaning']}")
    L.append("")
    s, g, geo = d["scales"], d["groups"], d["geometry"]
    L.append("Scales and dimensionless groups:")
    rows = [
        ("w_n = sqrt(k_ref/m_e)", f"{s['w_n_rad_per_s']:.6g} rad/s = {s['f_n_hz']:.6g} Hz"),
        ("m_e = m_s m_p/(m_s + m_p)", f"{s['m_e_kg']:.6g} kg"),
        ("k_ref (healthy mean sun-planet)", f"{s['k_ref_N_per_m']:.6g} N/m"),
        ("b_c (length scale)", f"{s['b_c_m']:.6g} m"),
        ("F_ref = k_ref b_c", f"{s['F_ref_N']:.6g} N"),
        ("T_c input, T_s = T_c z_s/(z_s+z_r)", f"{g['T_c_N_m']:.6g} N m, {g['T_s_N_m']:.6g} N m"),
        ("static mesh force T_s/(N r_bs)", f"{g['static_mesh_force_N']:.6g} N = {g['static_mesh_force']:.6g} F_ref"),
        ("dimensionless load on sun / carrier", f"{g['force_sun']:.6g} / {g['force_carrier']:.6g}"),
        ("masses sun / planet / carrier over m_e", f"{g['mass_sun']:.6g} / {g['mass_planet']:.6g} / {g['mass_carrier']:.6g}"),
        ("mean stiffness sp / rp over k_ref", f"{g['mean_stiffness_sp']:.6g} / {g['mean_stiffness_rp']:.6g}"),
        ("mesh frequency at the default omega", f"{g['mesh_frequency_hz_at_default_omega']:.6g} Hz"),
        ("base radii sun / planet / ring", f"{geo['r_bs_mm']:.5g} / {geo['r_bp_mm']:.5g} / {geo['r_br_mm']:.5g} mm"),
        ("carrier radius r_c", f"{geo['r_c_mm']:.6g} mm"),
        ("operating pressure angles sp / rp", f"{geo['alpha_sp_deg']:.6g} / {geo['alpha_rp_deg']:.6g} deg"),
    ]
    w = max(len(a) for a, _ in rows)
    for a, b in rows:
        L.append(f"  {a:<{w}}  {b}")
    return "\n".join(L)


def run(args) -> int:
    from casgear.model.planetary import planetary_model
    spec = load_model(args.model, args.overrides)
    model = planetary_model(spec, args.backlash, smooth_width=args.smooth_width, tvms=tvms_from_args(spec, args))
    d = describe(model)
    if args.json:
        json.dump(d, sys.stdout, indent=2)
        print()
    else:
        print(_text(d))
    return 0
