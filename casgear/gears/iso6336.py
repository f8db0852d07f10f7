"""The independent check of the PEM: ISO 6336-1 method B mesh stiffness."""
from __future__ import annotations

import math

from casgear.spec import ModelSpec

__all__ = ["iso6336_stiffness", "iso6336_check", "ISO_C"]


#: ISO 6336-1:2006 Table 8: q' = C1 + C2/z_n1 + C3/z_n2 + C4 x1 + C5 x1/z_n1 + C6 x2 + C7 x2/z_n2 + C8 x1^2 + C9 x2^2.
ISO_C = (0.04723, 0.15551, 0.25791, -0.00635, -0.11654, -0.00193, -0.24188, 0.00529, 0.00182)


def iso6336_stiffness(z1: int, z2: int | None, x1: float, x2: float, contact_ratio: float, face_width: float,
                      *, rack_dedendum: float = 1.25, pressure_angle: float = math.radians(20.0),
                      C_M: float = 0.8, C_R: float = 1.0) -> dict[str, float]:
    """Single and mesh stiffness of a spur pair after ISO 6336-1 method B.

    Parameters
    ----------
    z1, z2 : int
        Teeth; ``z2 = None`` for an internal gear (``z_n2 = inf``).
    x1, x2 : float
        Profile shifts.
    contact_ratio : float
        Transverse contact ratio eps_alpha.
    face_width : float
        b (m).
    rack_dedendum : float
        h_fP / m of the basic rack (ha* + c*).
    pressure_angle : float
        alpha_n (rad).
    C_M, C_R : float
        Correction factor (0.8) and gear blank factor (1, solid).

    Returns
    -------
    dict
        ``q_prime`` (mm um/N), ``c_th`` and ``c_prime`` (N/(mm um)),
        ``C_B``, ``c_gamma_alpha`` (N/(mm um)), ``k_mesh_N_per_m``
        (``c_gamma_alpha b``) and ``k_single_N_per_m`` (``c' b``).

    Notes
    -----
    ``c' = c_th C_M C_R C_B``, ``C_B = [1 + 0.5 (1.2 - h_fP/m)][1 - 0.02 (20 -
    alpha_n/deg)]`` (0.975 for the 1.25 m dedendum of DESIGN.md), and
    ``c_gamma_alpha = c' (0.75 eps_alpha + 0.25)``.  ISO's low-load factor
    ``(F_t K_A / b / 100 N/mm)^0.25`` is *not* applied (DESIGN.md's check).
    """
    C1, C2, C3, C4, C5, C6, C7, C8, C9 = ISO_C
    inv_z2 = 0.0 if z2 is None else 1.0 / z2
    q = C1 + C2 / z1 + C3 * inv_z2 + C4 * x1 + C5 * x1 / z1 + C6 * x2 + C7 * x2 * inv_z2 + C8 * x1 ** 2 + C9 * x2 ** 2
    c_th = 1.0 / q
    C_B = (1 + 0.5 * (1.2 - rack_dedendum)) * (1 - 0.02 * (20.0 - math.degrees(pressure_angle)))
    c_p = c_th * C_M * C_R * C_B
    c_ga = c_p * (0.75 * contact_ratio + 0.25)
    b_mm = face_width * 1e3
    return {"q_prime": q, "c_th": c_th, "C_B": C_B, "c_prime": c_p, "c_gamma_alpha": c_ga,
            "k_mesh_N_per_m": c_ga * b_mm * 1e6, "k_single_N_per_m": c_p * b_mm * 1e6}


def iso6336_check(tvms: PlanetaryTVMS, spec: ModelSpec) -> dict[str, float]:
    """PEM mean (healthy) over ISO's ``c_gamma_alpha b`` for both meshes.

    Returns flat keys ``iso6336.<mesh>.*`` and ``iso6336.ratio_<mesh>``.
    The ring-planet value uses ``z_n2 = inf`` (the ring as a rack), outside
    what ISO 6336-1 was fitted for: informative only.
    """
    g = spec.values["gears"]
    geo = tvms.geometry
    out = {}
    for kind, z2, x2, eps, mean in (
            ("sun_planet", g["teeth_sun"], g["shift_sun"], geo.sun_planet.contact_ratio, tvms.k_ref),
            ("ring_planet", None, g["shift_ring"], geo.ring_planet.contact_ratio, tvms.healthy_mean_ring_planet)):
        iso = iso6336_stiffness(g["teeth_planet"], z2, g["shift_planet"], x2, eps, g["face_width"],
                                rack_dedendum=g["addendum_coeff"] + g["clearance_coeff"],
                                pressure_angle=g["pressure_angle"])
        for k, v in iso.items():
            out[f"iso6336.{kind}.{k}"] = v
        out[f"iso6336.ratio_{kind}"] = mean / iso["k_mesh_N_per_m"]
    return out
