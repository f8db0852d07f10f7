"""Involute geometry and the planetary set (casgear.gears.geometry).

Oracles: hand values of the default gears, the textbook tooth-thickness
formula, a brute-force envelope of the cutter's tip rounding for the fillet,
closed-form contact ratios written out here, the undercut limit
z_min = 2 (h* - x) / sin^2 alpha, Parker & Lin's even/odd rule for the
pitch-point phase of the two meshes of a planet, and the rotational symmetry
of the set.
"""
import math

import numpy as np
import pytest

from casgear.gears.geometry import external_gear, internal_gear, inv, inv_inverse, planetary_set
from casgear.errors import InputError
from casgear.spec import load_model

A20 = math.radians(20.0)


def default(**over):
    return planetary_set(load_model("paper-health", {k: v for k, v in over.items()}))


def test_default_radii_by_hand():
    ps = default()
    s, p, r = ps.sun, ps.planet, ps.ring
    assert s.r == pytest.approx(27e-3) and p.r == pytest.approx(27e-3) and r.r == pytest.approx(81e-3)
    assert s.r_b == pytest.approx(27e-3 * math.cos(A20))
    assert s.r_a == pytest.approx(30e-3) and s.r_f == pytest.approx(23.25e-3)
    assert r.r_f == pytest.approx(84.75e-3)
    assert r.r_a_standard == pytest.approx(78e-3)
    assert ps.a == pytest.approx(54e-3)
    assert s.base_pitch == pytest.approx(math.pi * 3e-3 * math.cos(A20))


@pytest.mark.parametrize("x", [-0.3, 0.0, 0.4])
def test_tooth_thickness_textbook(x):
    # s(d) = d (s_p / d_p + inv alpha - inv alpha_d), s_p = m (pi/2 + 2 x tan alpha)
    m, z = 3e-3, 25
    g = external_gear("sun", z, m, A20, 1.0, 0.25, 0.38, x, 10e-3)
    d_p = m * z
    s_p = m * (math.pi / 2 + 2 * x * math.tan(A20))
    for d in (0.9 * d_p + 0.1 * 2 * g.r_b, d_p, 2 * g.r_a):
        ad = math.acos(2 * g.r_b / d)
        s = d * (s_p / d_p + inv(A20) - inv(ad))
        assert 2 * (d / 2) * g.psi(d / 2) == pytest.approx(s, rel=1e-12)
    # internal: the ring's space is an external tooth of shift x
    ring = internal_gear("ring", 60, m, A20, 1.0, 0.25, x)
    e_p = m * (math.pi / 2 + 2 * x * math.tan(A20))
    assert 2 * ring.r * ring.psi(ring.r) == pytest.approx(math.pi * m - e_p, rel=1e-12)


def test_inv_inverse():
    for a in (0.05, 0.3, 0.6, 1.0):
        assert inv_inverse(float(inv(a))) == pytest.approx(a, rel=1e-13)


@pytest.mark.parametrize("z,x,rho", [(18, 0.0, 0.38), (30, 0.0, 0.25), (14, 0.4, 0.38), (40, -0.3, 0.2)])
def test_fillet_is_the_envelope_of_the_cutter_rounding(z, x, rho):
    """Brute force: every fillet point lies on one position of the cutter's
    tip circle and outside all others (the cutter never enters the tooth)."""
    m = 3e-3
    g = external_gear("sun", z, m, A20, 1.0, 0.25, rho, x, 5e-3)
    phis = np.linspace(g._phi_form, g._phi_root, 41)
    X, Y, _, _ = g.fillet(phis)
    # rounding centres in tooth coordinates for a fine sweep of rack positions
    sweep = np.linspace(g._phi_form - 0.05, g._phi_root + 0.05, 40001)
    cx, cy = g._u_c - g.r * sweep, np.full_like(sweep, g.r - g._v_c)
    c, s = np.cos(-sweep), np.sin(-sweep)
    px, py = c * cx - s * cy, s * cx + c * cy
    b = -(math.pi / 2 - math.pi / z)
    CX, CY = math.cos(b) * px - math.sin(b) * py, math.sin(b) * px + math.cos(b) * py
    rho_m = rho * m
    for Xi, Yi in zip(X, Y):
        dist = np.hypot(CX - Xi, CY - Yi)
        assert dist.min() == pytest.approx(rho_m, abs=2e-9 + 1e-4 * rho_m)
        assert dist.min() >= rho_m - 2e-9
    # ends: tangent to the root circle, and continuous with the involute at the form circle
    assert math.hypot(X[-1], Y[-1]) == pytest.approx(g.r_f, rel=1e-12)
    Xi, Yi, dXi, dYi = g.involute(math.acos(g.r_b / g.r_form))
    assert (X[0], Y[0]) == pytest.approx((float(Xi), float(Yi)), abs=1e-12)
    _, _, dX, dY = g.fillet(g._phi_form)
    cross = float(dX * dYi - dY * dXi) / (math.hypot(dX, dY) * math.hypot(dXi, dYi))
    assert abs(cross) < 1e-9  # same tangent line


def test_undercut_limit():
    # h* = ha + c - rho (1 - sin a) = 1.0 for the default rack: z_min = 2 / sin^2(20 deg) = 17.10
    g = external_gear("sun", 18, 3e-3, A20, 1.0, 0.25, 0.38, 0.0, 5e-3)
    assert g.roll_form > 0
    with pytest.raises(InputError, match=r"gears.teeth_sun = 17 .*undercut.*z >= 17.10.*gears.shift_sun >= 0.006"):
        external_gear("sun", 17, 3e-3, A20, 1.0, 0.25, 0.38, 0.0, 5e-3)
    external_gear("sun", 17, 3e-3, A20, 1.0, 0.25, 0.38, 0.01, 5e-3)


def contact_ratio_external(g1, g2, a, aw):
    return (math.sqrt(g1.r_a ** 2 - g1.r_b ** 2) + math.sqrt(g2.r_a ** 2 - g2.r_b ** 2) - a * math.sin(aw)) / g1.base_pitch


def contact_ratio_internal(gp, gr, a, aw):
    return (math.sqrt(gp.r_a ** 2 - gp.r_b ** 2) - math.sqrt(gr.r_a ** 2 - gr.r_b ** 2) + a * math.sin(aw)) / gp.base_pitch


@pytest.mark.parametrize("over", [{}, {"gears.teeth_sun": 24, "gears.teeth_ring": 60},
                                  {"gears.teeth_sun": 24, "gears.teeth_planet": 24, "gears.teeth_ring": 72,
                                   "gears.shift_sun": 0.2, "gears.shift_planet": -0.2, "gears.shift_ring": -0.2},
                                  # coaxial with an operating angle != 20 deg: x_r - x_p = x_s + x_p (z_r - z_p = z_s + z_p)
                                  {"gears.shift_sun": 0.3, "gears.shift_planet": 0.1, "gears.shift_ring": 0.5},
                                  {"gears.pressure_angle_deg": 25.0, "gears.tip_radius_coeff": 0.25}])
def test_contact_ratios_closed_form(over):
    ps = default(**over)
    sp, rp = ps.sun_planet, ps.ring_planet
    assert sp.contact_ratio == pytest.approx(contact_ratio_external(ps.sun, ps.planet, ps.a, sp.alpha_w), rel=1e-12)
    assert rp.contact_ratio == pytest.approx(contact_ratio_internal(ps.planet, ps.ring, ps.a, rp.alpha_w), rel=1e-12)
    # operating pressure angles from the centre distance
    assert math.cos(sp.alpha_w) * ps.a == pytest.approx(ps.sun.r_b + ps.planet.r_b, rel=1e-14)
    assert math.cos(rp.alpha_w) * ps.a == pytest.approx(ps.ring.r_b - ps.planet.r_b, rel=1e-14)


def test_default_contact_ratio_values():
    ps = default()
    # by hand: (2 sqrt(30^2 - 25.3717^2) - 54 sin 20) / (3 pi cos 20)
    assert ps.sun_planet.contact_ratio == pytest.approx(1.52977, abs=1e-5)
    assert ps.ring_tip_raised
    # the raised ring tip makes the ring's contact end exactly at the planet's form circle
    assert ps.ring_planet.roll_planet_end == pytest.approx(ps.planet.roll_form, abs=1e-15)


def test_internal_tip_rule_textbook_comparison():
    # the textbook reduction ha*^2 / (z_r tan^2 a) leaves the tip 15 um short of clearing the fillet
    ps = default()
    textbook = 81e-3 - (1.0 - 1.0 / (54 * math.tan(A20) ** 2)) * 3e-3
    assert textbook < ps.ring.r_a < textbook + 20e-6


def test_pitch_point_phases_parker_lin_even_odd():
    """Parker & Lin: for unshifted gears the pitch-point passages of the sun-
    and ring-planet meshes of a planet are half a cycle apart for even z_p and
    in phase for odd z_p; for shifted planets the offset is z_p/2 + z_p psi_p/pi."""
    for zs, zp, n in ((18, 18, 3), (19, 19, 4), (21, 21, 3), (18, 23, 2), (20, 20, 4), (24, 19, 2)):
        ps = default(**{"gears.teeth_sun": zs, "gears.teeth_planet": zp, "gears.teeth_ring": zs + 2 * zp,
                        "planets.count": n})
        a, b = ps.pitch_point_phases()
        expect = 0.5 if zp % 2 == 0 else 0.0
        assert math.isclose((b - a) % 1.0, expect, abs_tol=1e-10) or math.isclose((b - a) % 1.0, expect + 1, abs_tol=1e-10)
    ps = default(**{"gears.teeth_sun": 24, "gears.teeth_planet": 24, "gears.teeth_ring": 72,
                    "gears.shift_sun": -0.2, "gears.shift_planet": 0.2, "gears.shift_ring": 0.2})
    a, b = ps.pitch_point_phases()
    zp = ps.planet.z
    expect = (zp / 2 + zp * ps.planet.psi_pitch / math.pi) % 1.0
    assert (b - a) % 1.0 == pytest.approx(expect, abs=1e-10)


def test_planet_phases():
    # z_s = 22, N = 5: phases -22 i / 5 mod 1 = 0, .6, .2, .8, .4
    ps = default(**{"gears.teeth_sun": 22, "gears.teeth_planet": 18, "gears.teeth_ring": 58, "planets.count": 5})
    assert ps.phase_sun_planet == pytest.approx([0.0, 0.6, 0.2, 0.8, 0.4], abs=1e-12)
    # ring-planet phases between planets equal the sun-planet ones (z_s + z_r divisible by N)
    d = np.mod(ps.phase_ring_planet - ps.phase_sun_planet - ps.gamma_rs, 1.0)
    assert np.allclose(np.minimum(d, 1 - d), 0, atol=1e-12)
    # ring teeth reach planet i z_r i / N cycles before planet 0: the same phase mod 1
    assert np.allclose(np.mod(ps.phase_ring_planet - ps.phase_ring_planet[0] - 58 * np.arange(5) / 5 + 1e-12, 1.0),
                       0.0, atol=1e-9)
    # tooth offsets are integers consistent with the phases
    for i in range(5):
        assert ps.sun_tooth_offset(i) == pytest.approx(ps.phase_sun_planet[i] + 22 * i / 5, abs=1e-12)


BAD = [
    ({"planets.count": 6}, ["planets.count = 6", "collide", "allowed counts that fit and assemble: 1, 2, 3, 4"]),
    ({"gears.teeth_sun": 12, "gears.teeth_ring": 48}, ["gears.teeth_sun = 12", "undercut"]),
    ({"gears.addendum_coeff": 0.5}, ["gears.addendum_coeff = 0.5", "contact ratio", "< 1"]),
    ({"gears.shift_sun": 0.3}, ["gears.shift_ring", "not coaxial"]),
    ({"gears.addendum_coeff": 1.3, "gears.tip_radius_coeff": 0.25, "gears.shift_sun": 0.8, "gears.shift_ring": 0.8},
     ["gears.shift_sun = 0.8", "pointed"]),
    ({"gears.shift_sun": 1.1, "gears.shift_ring": 1.1}, ["gears.shift_sun = 1.1", "not supported", "< 0.87"]),
    ({"gears.tip_radius_coeff": 0.6}, ["gears.tip_radius_coeff = 0.6", "does not fit", "<= 0.4719"]),
    ({"gears.bore_radius_sun_mm": 30.0}, ["gears.bore_radius_sun_mm = 30", "root circle"]),
]


@pytest.mark.parametrize("over,needles", BAD)
def test_impossible_sets_one_clear_line(over, needles):
    with pytest.raises(InputError) as ei:
        default(**over)
    msg = str(ei.value)
    assert "\n" not in msg
    for n in needles:
        assert n in msg, (n, msg)


def test_outline_and_contact_point():
    ps = default()
    X, Y = ps.sun.outline(100)
    r = np.hypot(X, Y)
    assert r[0] == pytest.approx(ps.sun.r_f) and r[-1] == pytest.approx(ps.sun.r_a)
    assert np.all(np.diff(X) > 0)  # the centre-line coordinate rises from root to tip
    cp = ps.sun.contact_point(np.array([ps.sun.r_b * math.tan(A20)]))
    assert cp["r"][0] == pytest.approx(ps.sun.r)
    assert cp["alpha_1"][0] == pytest.approx(A20 - ps.sun.psi_pitch)
    ring = ps.ring.contact_point(np.array([ps.ring.r_b * math.tan(A20)]))
    assert ring["alpha_1"][0] == pytest.approx(A20 + ps.ring.psi_pitch)
    assert ring["d"][0] > 0
