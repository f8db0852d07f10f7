"""Mesh stiffness by the potential energy method (casgear.gears.stiffness).

Oracles: the PEM integrals redone here with adaptive quadrature over x (not
the profile parameters the module uses), the load angle and the foundation's
u_f from the involute's own normal (2-D line geometry), exact scaling laws
(k proportional to L and to E), the symmetry of a pair of equal gears, exact
identity for a zero-size chip, monotonicity in chip size, periodicity, the
mean number of pairs in contact equal to the contact ratio, Sainsot's
polynomial written out, and ISO 6336-1 by hand.
"""
import math
import pickle
import warnings

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from casgear.gears import (FitRangeWarning, Material, ToothModel, chip_plane_for, iso6336_check, iso6336_stiffness,
                           planetary_set, planetary_tvms, sainsot_coefficients, single_pair_stiffness)
from casgear.gears.stiffness import TERMS
from casgear.errors import InputError
from casgear.spec import load_model

pytestmark = pytest.mark.filterwarnings("ignore::casgear.gears.stiffness.FitRangeWarning")


@pytest.fixture(scope="module")
def health():
    return load_model("paper-health")


@pytest.fixture(scope="module")
def fault():
    return load_model("paper-fault")


@pytest.fixture(scope="module")
def T_h(health):
    return planetary_tvms(health)


@pytest.fixture(scope="module")
def T_f(fault):
    return planetary_tvms(fault)


# ---------------------------------------------------------------- the PEM itself
def _h_of_x(g, x):
    """Half-thickness at height x, by root finding on the profile (independent
    of the module's parameterised quadrature)."""
    if not g.internal:
        Xf, _, _, _ = g.fillet(g._phi_form)
        if x + g.r_f <= float(Xf):
            p = brentq(lambda p: float(g.fillet(p)[0]) - g.r_f - x, g._phi_form, g.phi_clamp, xtol=1e-16)
            return float(g.fillet(p)[1])
        a_lo, a_hi = math.acos(g.r_b / g.r_form), math.acos(g.r_b / g.r_a)
        a = brentq(lambda a: float(g.involute(a)[0]) - g.r_f - x, a_lo, a_hi, xtol=1e-16)
        return float(g.involute(a)[1])
    a = brentq(lambda a: g.X_clamp - float(g.involute(a)[0]) - x, math.acos(g.r_b / g.r_a),
               math.acos(g.r_b / g.r_f), xtol=1e-16)
    return float(g.involute(a)[1])


@pytest.mark.parametrize("which", ["sun", "ring"])
def test_beam_integrals_against_adaptive_quadrature(health, which):
    ps = planetary_set(health)
    g = ps.sun if which == "sun" else ps.ring
    E, nu, L = 206e9, 0.3, 20e-3
    mat = Material(E, nu)
    tooth = ToothModel(g, mat, L, 64, foundation="none", warn=False)
    G = mat.G
    rolls = np.array([0.35, 0.6, 0.85]) * (math.sqrt(g.r_a ** 2 - g.r_b ** 2)) + (
        0.15 * math.sqrt(g.r_a ** 2 - g.r_b ** 2) if not g.internal else 0.0)
    if g.internal:
        lo, hi = math.sqrt(g.r_a ** 2 - g.r_b ** 2), math.sqrt(g.r_f ** 2 - g.r_b ** 2)
        rolls = lo + np.array([0.05, 0.4, 0.8]) * (hi - lo)
    c = tooth.compliances(rolls)
    cp = g.contact_point(rolls)
    x_form = float(g.height(g.involute(math.acos(g.r_b / g.r_form))[0])) if not g.internal else None
    for k in range(rolls.size):
        d, h, a1 = cp["d"][k], cp["h"][k], cp["alpha_1"][k]
        pts = [x_form] if x_form is not None and x_form < d else None
        I = lambda x: (2 * _h_of_x(g, x)) ** 3 * L / 12
        A = lambda x: 2 * _h_of_x(g, x) * L
        kb = quad(lambda x: ((d - x) * math.cos(a1) - h * math.sin(a1)) ** 2 / (E * I(x)), 0, d, points=pts,
                  epsabs=0, epsrel=1e-11, limit=200)[0]
        ks = quad(lambda x: 1.2 * math.cos(a1) ** 2 / (G * A(x)), 0, d, points=pts, epsabs=0, epsrel=1e-11, limit=200)[0]
        ka = quad(lambda x: math.sin(a1) ** 2 / (E * A(x)), 0, d, points=pts, epsabs=0, epsrel=1e-11, limit=200)[0]
        assert c["bending"][k] == pytest.approx(kb, rel=1e-8)
        assert c["shear"][k] == pytest.approx(ks, rel=1e-8)
        assert c["axial"][k] == pytest.approx(ka, rel=1e-8)


@pytest.mark.parametrize("which", ["sun", "ring"])
def test_load_angle_and_foundation_distance_from_the_involute_normal(health, which):
    """alpha_1 (external a_c - psi, internal a_c + psi) is the angle between the
    profile normal and the normal to the tooth centre line; u_f is where that
    normal line crosses the centre line."""
    ps = planetary_set(health)
    g = ps.sun if which == "sun" else ps.ring
    for a in np.linspace(math.acos(g.r_b / max(g.r_form, g.r_b * 1.0001)) + 0.02 if not g.internal
                         else math.acos(g.r_b / g.r_a) + 0.01, math.acos(g.r_b / g.r_a) - 0.01
                         if not g.internal else math.acos(g.r_b / g.r_f) - 0.01, 5):
        X, Y, dX, dY = (float(v) for v in g.involute(a))
        nX, nY = dY, -dX          # normal to the profile
        a1 = math.atan2(abs(nX), abs(nY))
        cp = g.contact_point(np.array([g.r_b * math.tan(a)]))
        # |alpha_1| from the normal; its sign (negative near the base circle, where alpha_c < psi) is
        # checked by the crossing point below
        assert abs(cp["alpha_1"][0]) == pytest.approx(a1, abs=1e-12)
        # crossing of the normal line with Y = 0, measured from the root circle along the centre line
        X_cross = X - Y * nX / nY
        uf = (X_cross - g.r_f) if not g.internal else (g.r_f - X_cross)
        uf_code = cp["d"][0] + (g.r_f - g.X_clamp if g.internal else 0.0) - cp["h"][0] * math.tan(cp["alpha_1"][0])
        assert uf_code == pytest.approx(uf, rel=1e-10)


def test_sainsot_polynomial_and_foundation(health):
    # DESIGN.md's coefficients, written out independently
    co = {"L": (-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045),
          "M": (60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086),
          "P": (-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236),
          "Q": (-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904)}
    h, t = 2.325, 0.16738
    got = sainsot_coefficients(h, t)
    for k, (A, B, C, D, E, F) in co.items():
        assert got[k] == pytest.approx(A / t ** 2 + B * h ** 2 + C * h / t + D / t + E * h + F, rel=1e-14)
    assert got["L"] == pytest.approx(6.880, abs=2e-3) and got["P"] == pytest.approx(2.900, abs=2e-3)
    ps = planetary_set(health)
    g = ps.sun
    tooth = ToothModel(g, Material(206e9, 0.3), 20e-3, 16, warn=False)
    roll = np.array([12e-3])
    cp = g.contact_point(roll)
    a1 = cp["alpha_1"][0]
    uf = cp["d"][0] - cp["h"][0] * math.tan(a1)
    Sf = 2 * g.r_f * g.theta_f
    c = sainsot_coefficients(g.r_f / g.bore, g.theta_f)
    want = math.cos(a1) ** 2 / (206e9 * 20e-3) * (c["L"] * (uf / Sf) ** 2 + c["M"] * uf / Sf + c["P"] * (1 + c["Q"] * math.tan(a1) ** 2))
    assert tooth.compliances(roll)["foundation"][0] == pytest.approx(want, rel=1e-13)


def test_fit_range_warning(health):
    ps = planetary_set(health)
    with pytest.warns(FitRangeWarning, match=r"theta_f = 0.1674 rad \(sun, z = 18\) outside the fitted 0.01..0.12 rad; "
                      r"theta_f = 3.013/z .* \(inside for 26 <= z <= 301\), no bore radius changes it"):
        ToothModel(ps.sun, Material(206e9, 0.3), 20e-3, 8)
    big = planetary_set(load_model("paper-health", {"gears.teeth_sun": 40, "gears.teeth_planet": 40,
                                                    "gears.teeth_ring": 120, "planets.count": 4,
                                                    "gears.bore_radius_sun_mm": 20}))
    with warnings.catch_warnings():
        warnings.simplefilter("error", FitRangeWarning)
        ToothModel(big.sun, Material(206e9, 0.3), 20e-3, 8)  # theta_f 0.0746, h_fi 2.8: inside, no warning


def test_hertz_term_exact(health):
    df = single_pair_stiffness(health, "sun_planet", points=5)
    assert np.allclose(df.c_hertz_m_per_N, 4 * (1 - 0.3 ** 2) / (math.pi * 206e9 * 20e-3), rtol=1e-14)


def test_equal_gears_give_a_symmetric_pair_curve(health):
    df = single_pair_stiffness(health, "sun_planet", points=41)
    k = df.k_N_per_m.values
    assert np.allclose(k, k[::-1], rtol=1e-12)
    assert np.allclose(df.c_bending_planet_m_per_N.values, df.c_bending_mate_m_per_N.values[::-1], rtol=1e-12)


def test_scaling_laws(health):
    k0 = planetary_tvms(health).k_ref
    kL = planetary_tvms(health.with_overrides({"gears.face_width_mm": 10.0})).k_ref
    kE = planetary_tvms(health.with_overrides({"material.youngs_modulus_GPa": 103.0})).k_ref
    assert kL == pytest.approx(k0 / 2, rel=1e-12)
    assert kE == pytest.approx(k0 / 2, rel=1e-12)


def test_magnitude_and_iso_ratio(health, T_h):
    assert 3e8 < T_h.k_ref < 5e8
    iso = iso6336_check(T_h, health)
    # by hand: q' = C1 + C2/18 + C3/18, c' = 0.8 * 0.975 / q'
    q = 0.04723 + 0.15551 / 18 + 0.25791 / 18
    assert iso["iso6336.sun_planet.q_prime"] == pytest.approx(q, rel=1e-14)
    assert iso["iso6336.sun_planet.c_prime"] == pytest.approx(0.8 * 0.975 / q, rel=1e-14)
    eps = T_h.contact_ratio_sun_planet
    assert iso["iso6336.sun_planet.k_mesh_N_per_m"] == pytest.approx(0.8 * 0.975 / q * (0.75 * eps + 0.25) * 20 * 1e6)
    assert 0.75 <= iso["iso6336.ratio_sun_planet"] <= 1.35
    # shift terms enter as ISO's C4..C9
    r = iso6336_stiffness(20, 40, 0.2, -0.2, 1.6, 0.02)
    q2 = 0.04723 + 0.15551 / 20 + 0.25791 / 40 - 0.00635 * 0.2 - 0.11654 * 0.2 / 20 + 0.00193 * 0.2 \
        + 0.24188 * 0.2 / 40 + 0.00529 * 0.04 + 0.00182 * 0.04
    assert r["q_prime"] == pytest.approx(q2, rel=1e-14)


# ---------------------------------------------------------------- quadrature and interpolation
@pytest.mark.parametrize("mesh", ["sun_planet", "ring_planet"])
@pytest.mark.parametrize("chipped", [False, True])
def test_quadrature_converged(fault, mesh, chipped):
    spec = fault.with_overrides({"fault.gear": "planet"}) if mesh == "ring_planet" else fault
    if mesh == "ring_planet":
        spec = spec.with_overrides({"mesh.ring_foundation": "sainsot"})
    u = np.linspace(0.001, 1.5, 60)
    k1 = single_pair_stiffness(spec, mesh, u, chipped=chipped).k_N_per_m.values
    k2 = single_pair_stiffness(spec, mesh, u, chipped=chipped, quadrature_points=128).k_N_per_m.values
    m = k1 > 0
    assert np.max(np.abs(k2[m] - k1[m]) / k1[m]) < 1e-3
    k3 = single_pair_stiffness(spec, mesh, u, chipped=chipped, quadrature_points=32).k_N_per_m.values
    assert np.max(np.abs(k3[m] - k1[m]) / k1[m]) < 1e-3


def test_pair_curves_interpolate_the_pem(fault, T_f):
    u = np.random.default_rng(1).uniform(0, T_f.contact_ratio_sun_planet, 300)
    direct = single_pair_stiffness(fault, "sun_planet", u).k_N_per_m.values
    assert np.max(np.abs(T_f.pair_sun_planet(u) - direct) / direct) < 1e-7
    chip = single_pair_stiffness(fault, "sun_planet", u, chipped=True).k_N_per_m.values
    assert np.max(np.abs(T_f.chipped_sun_planet(u) - chip)) < 1e-7 * direct.max()
    ur = np.random.default_rng(2).uniform(0, T_f.contact_ratio_ring_planet, 300)
    direct = single_pair_stiffness(fault, "ring_planet", ur).k_N_per_m.values
    assert np.max(np.abs(T_f.pair_ring_planet(ur) - direct) / direct) < 1e-7


# ---------------------------------------------------------------- the chip
@pytest.mark.parametrize("over", [{"fault.depth_mm": 0.0}, {"fault.length_mm": 0.0}, {"fault.width_mm": 0.0},
                                  {"fault.depth_mm": 0.0, "fault.gear": "planet", "fault.planet": 2}])
def test_zero_chip_is_exactly_healthy(fault, T_h, over):
    T0 = planetary_tvms(fault.with_overrides(over))
    phi = np.linspace(-3.0, 40.0, 20011)
    for i in range(3):
        assert np.array_equal(T0.k_sun_planet(i, phi), T_h.k_sun_planet(i, phi))
        assert np.array_equal(T0.k_ring_planet(i, phi), T_h.k_ring_planet(i, phi))
    assert T0.mean_sun_planet == T_h.mean_sun_planet and T0.k_ref == T_h.k_ref


def _u_grid(n=400):
    return np.linspace(0.0, 1.5297, n)


def _chipped(spec, **over):
    return single_pair_stiffness(spec.with_overrides(over), "sun_planet", _u_grid(), chipped=True).k_N_per_m.values


def test_stiffness_never_rises_with_chip_depth_or_length(fault):
    tol = 1e-9 * 3e8
    ks = [_chipped(fault, **{"fault.depth_mm": d}) for d in (0.25, 0.5, 1.0, 1.5, 2.5, 3.5)]
    for a, b in zip(ks, ks[1:]):
        assert np.all(b <= a + tol)
        assert np.any(b < a - 1e3)
    ks = [_chipped(fault, **{"fault.length_mm": L}) for L in (1.0, 3.0, 7.0, 12.0, 20.0)]
    for a, b in zip(ks, ks[1:]):
        assert np.all(b <= a + tol) and np.any(b < a - 1e3)


def test_chip_width_sections_nested_contact_line_not(fault, health):
    """Width does not nest the removed regions: on the curved flank the plane
    through A, B, C tilts away from the flank as C moves across the tip land,
    so a wider chip removes more section (above chip.flank_sag_width, 0.1 um
    here) but leaves a *longer* contact line.  The section terms must grow
    with the width, the contact line must too, and no width may stiffen the
    pair beyond the healthy one."""
    u = _u_grid()
    kh = single_pair_stiffness(health, "sun_planet", u).k_N_per_m.values
    prev = None
    for w in (0.2, 0.5, 1.0, 1.5, 2.0, "full"):
        d = single_pair_stiffness(fault.with_overrides({"fault.width_mm": w}), "sun_planet", u, chipped=True)
        beam = (d.c_bending_mate_m_per_N + d.c_shear_mate_m_per_N + d.c_axial_mate_m_per_N).values
        lc, k = d.contact_length_m.values, d.k_N_per_m.values
        assert np.all(k <= kh * (1 + 1e-12))
        if prev is not None:
            ok = np.isfinite(beam) & np.isfinite(prev[0])
            assert np.all(beam[ok] >= prev[0][ok] * (1 - 1e-12)) and np.any(beam[ok] > prev[0][ok] * (1 + 1e-6))
            assert np.all(lc >= prev[1] - 1e-15)
        prev = (beam, lc)


def test_chipped_pair_below_healthy_only_while_the_chip_is_in_contact(fault, health):
    ps = planetary_set(fault)
    s = ps.sun
    depth = 1.5e-3
    # the sun's contact passes the radius of point A at this path position (sun roll decreases along the path)
    roll_tip = math.sqrt(s.r_a ** 2 - s.r_b ** 2)
    roll_A = math.sqrt((s.r_a - depth) ** 2 - s.r_b ** 2)
    u_star = (roll_tip - roll_A) / s.base_pitch
    u = np.linspace(0, ps.sun_planet.contact_ratio, 2001)
    kc = single_pair_stiffness(fault, "sun_planet", u, chipped=True).k_N_per_m.values
    kh = single_pair_stiffness(health, "sun_planet", u).k_N_per_m.values
    inside = u < u_star - 1e-9
    assert np.all(kc[inside] < kh[inside])
    assert np.array_equal(kc[u >= u_star + 1e-9], kh[u >= u_star + 1e-9])
    # whole face and whole tip land: no contact line at the tip, the pair carries nothing there
    assert kc[0] == 0.0
    T = planetary_tvms(fault)
    assert T.chipped_sun_planet.breaks[1] == pytest.approx(u_star, abs=1e-9)


def test_fault_seen_by_every_planet_at_its_own_time(T_f, T_h):
    """A chipped sun tooth n meets planet i at phi = n + z_s i / N (mod z_s)."""
    eps = T_f.contact_ratio_sun_planet
    phi = np.linspace(0, 18, 18 * 512, endpoint=False)
    for i in range(3):
        diff = T_h.k_sun_planet(i, phi) - T_f.k_sun_planet(i, phi)
        changed = phi[diff > 0]
        start = (0 + 18 * i / 3) % 18
        assert changed.min() >= start - 1e-12 and changed.max() <= start + eps
        assert np.all(diff >= 0)
    for i in range(3):
        assert np.array_equal(T_f.k_ring_planet(i, phi), T_h.k_ring_planet(i, phi))
    T = planetary_tvms(load_model("paper-fault", {"gears.teeth_sun": 22, "gears.teeth_ring": 58,
                                                  "planets.count": 5, "fault.tooth": 3}))
    for i in range(5):
        start = (3 + 22 * i / 5) % 22
        assert T.chipped_pair_start(i) == pytest.approx(start, abs=1e-12)
        p = np.array([start + 0.01, start - 0.01 + 22])
        assert T.k_sun_planet(i, p)[0] < T.k_healthy("sun_planet", i, p)[0]
        assert T.k_sun_planet(i, p)[1] == T.k_healthy("sun_planet", i, p)[1]


def test_planet_chip(fault, T_h):
    T = planetary_tvms(fault.with_overrides({"fault.gear": "planet", "fault.planet": 2, "fault.tooth": 4}))
    assert T.period_cycles == 18
    phi = np.linspace(0, 36, 36 * 256, endpoint=False)
    for i in (0, 2):
        assert np.array_equal(T.k_sun_planet(i, phi), T_h.k_sun_planet(i, phi))
        assert np.array_equal(T.k_ring_planet(i, phi), T_h.k_ring_planet(i, phi))
    for kind in ("sun_planet", "ring_planet"):
        d = T.k_healthy(kind, 1, phi) - T._mesh(kind, 1, phi)
        assert np.all(d >= -1e-6) and d.max() > 1e6
        start = T.chipped_pair_start(1, kind)
        eps = T._eps[kind]
        hit = np.mod(phi[d > 0] - start, 18)
        assert hit.max() <= eps + 1e-9
    # the planet tooth meets the ring gamma_rs (mod z_p) cycles after the sun, as the phasing says
    lag = (T.chipped_pair_start(1, "ring_planet") - T.chipped_pair_start(1, "sun_planet")) % 18
    assert lag == pytest.approx((-T.geometry.gamma_rs) % 18, abs=1e-9)


# ---------------------------------------------------------------- the TVMS
def test_periodicity(T_h, T_f):
    phi = np.random.default_rng(3).uniform(-50, 50, 5000)
    for i in range(3):
        for f in (T_h.k_sun_planet, T_h.k_ring_planet):
            assert np.allclose(f(i, phi + 1.0), f(i, phi), rtol=1e-12, atol=0)
        assert np.allclose(T_f.k_sun_planet(i, phi + 18.0), T_f.k_sun_planet(i, phi), rtol=1e-12, atol=0)
        assert not np.allclose(T_f.k_sun_planet(i, phi + 1.0), T_f.k_sun_planet(i, phi), rtol=1e-3)
    assert T_h.period_cycles == 1 and T_f.period_cycles == 18


def test_mean_pairs_in_contact_equals_contact_ratio(T_h):
    phi = (np.arange(200000) + 0.5) / 200000
    for kind, eps in (("sun_planet", T_h.contact_ratio_sun_planet), ("ring_planet", T_h.contact_ratio_ring_planet)):
        n = T_h.pairs_in_contact(kind, 0, phi)
        assert n.mean() == pytest.approx(eps, abs=1e-5)
        assert set(np.unique(n)) == {1, 2}


def test_means_are_exact_integrals(T_h, T_f):
    phi = (np.arange(400000) + 0.5) / 400000
    assert T_h.k_sun_planet(0, phi).mean() == pytest.approx(T_h.k_ref, rel=2e-6)
    assert T_h.k_ring_planet(1, phi).mean() == pytest.approx(T_h.mean_ring_planet, rel=2e-6)
    # the fault changes the mean by the chipped pair's missing integral, once per z_s cycles
    c = T_f.chipped_sun_planet
    lost = sum(quad(lambda u: float(T_f.pair_sun_planet(np.array([u]))[0] - c(np.array([u]))[0]), a, b,
                    epsabs=0, epsrel=1e-10)[0] for a, b in zip(c.breaks[:-1], c.breaks[1:]))
    assert T_f.mean_sun_planet == pytest.approx(T_h.k_ref - lost / 18, rel=1e-10)
    phi18 = (np.arange(18 * 40000) + 0.5) / 40000
    m = np.mean([T_f.k_sun_planet(i, phi18).mean() for i in range(3)])
    assert m == pytest.approx(T_f.mean_sun_planet, rel=2e-5)  # sampling error of the jumps ~ 1e-5
    assert T_f.k_ref == T_h.k_ref  # k_ref is the healthy mean


def test_jumps_sit_exactly_at_contact_changes(T_h):
    eps = T_h.contact_ratio_sun_planet
    e = 1e-12
    k = lambda p: T_h.k_sun_planet(0, np.array([p]))[0]
    assert k(e) - k(-e) > 1e8              # a pair enters at phi = 0
    assert k(eps - 1 - e) - k(eps - 1 + e) > 1e8   # the previous pair leaves at eps - 1
    assert abs(k(0.3 + e) - k(0.3 - e)) < 1.0


def test_compliance_terms_add_up(T_f):
    tab = T_f.table(32)
    assert len(tab) == 2 * 3 * 18 * 32
    csum = tab[[f"c_{t}_m_per_N" for t in TERMS]].sum(axis=1)
    ok = tab.k_N_per_m > 0
    assert np.allclose(csum[ok] * tab.k_N_per_m[ok], 1.0, rtol=1e-6)
    assert list(tab.columns[:5]) == ["mesh", "planet", "mesh_cycle", "k_N_per_m", "n_pairs"]
    assert set(tab.planet) == {1, 2, 3}


def test_pickle_and_api(T_f):
    T2 = pickle.loads(pickle.dumps(T_f))
    phi = np.linspace(0, 18, 999)
    assert np.array_equal(T2.k_all(phi), T_f.k_all(phi))
    assert T_f.k_all(phi).shape == (6, 999)
    with pytest.raises(InputError, match="planet index 3"):
        T_f.k_sun_planet(3, phi)
    assert T_f.summary()["fault.max_reduction_percent"] > 30


def test_chip_point_a_is_a_radial_depth(fault):
    ps = planetary_set(fault)
    plane = chip_plane_for(ps.sun, fault)
    x_a = plane.x_min
    # A lies on the flank at radius r_a - depth
    r = ps.sun.r_a - 1.5e-3
    x, h = ps.sun.point_at_radius(r)
    assert x_a == pytest.approx(x, abs=1e-15)
    X = x + ps.sun.r_f
    assert math.hypot(X, h) == pytest.approx(r, rel=1e-12)


def test_healthy_mate_foundation_uses_the_shortened_contact_line(fault, health):
    """Both teeth of the chipped pair carry the load on the same shortened
    line: the healthy planet tooth's foundation compliance scales as L / L_c
    (Sainsot: 1/(E L)), while its beam terms do not change."""
    u = np.linspace(0.02, 0.3, 8)  # inside the chipped region (contact starts at the sun's tip)
    kc = single_pair_stiffness(fault, "sun_planet", u, chipped=True)
    kh = single_pair_stiffness(health, "sun_planet", u)
    L = health.get("gears.face_width")
    lc = kc.contact_length_m.values
    assert np.all((lc > 0) & (lc < L))
    ratio = kc.c_foundation_planet_m_per_N.values / kh.c_foundation_planet_m_per_N.values
    np.testing.assert_allclose(ratio, L / lc, rtol=1e-12)
    np.testing.assert_allclose(kc.c_bending_planet_m_per_N.values, kh.c_bending_planet_m_per_N.values, rtol=1e-12)


# ---------------------------------------------------------------- the TVMS cache
def _same_tvms(a, b):
    """Every number a PlanetaryTVMS gives, compared bit for bit."""
    P = a.period_cycles
    assert b.period_cycles == P
    phi = np.concatenate([np.linspace(-2.0, P + 3.0, 40001), a.jump_phases(), a.jump_phases() + 1e-12])
    assert np.array_equal(a.k_all(phi), b.k_all(phi))
    for kind in ("sun_planet", "ring_planet"):
        for i in range(a.n_planets):
            assert np.array_equal(a.terms(kind, i, phi[::7]), b.terms(kind, i, phi[::7]))
            assert np.array_equal(a.pairs_in_contact(kind, i, phi), b.pairs_in_contact(kind, i, phi))
            assert np.array_equal(a.k_healthy(kind, i, phi), b.k_healthy(kind, i, phi))
    assert np.array_equal(a.jump_phases(), b.jump_phases())
    sa, sb = a.summary(), b.summary()
    assert sa.keys() == sb.keys() and all(sa[k] == sb[k] for k in sa)
    assert a.reduction_percent() == b.reduction_percent()
    for att in ("k_ref", "mean_sun_planet", "mean_ring_planet", "healthy_mean_ring_planet", "spec_hash"):
        assert getattr(a, att) == getattr(b, att)
    assert a.table(64).equals(b.table(64))
    da, db = a.chebyshev_data(), b.chebyshev_data()
    assert repr(da) == repr(db)


@pytest.fixture
def tvms_cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("CASGEAR_CACHE_DIR", str(d))
    return d


@pytest.mark.parametrize("over", [{}, {"fault.type": "none"},
                                  {"fault.gear": "planet", "fault.planet": 2, "fault.tooth": 4,
                                   "mesh.ring_foundation": "sainsot"}])
@pytest.mark.slow
def test_cached_tvms_is_bit_identical(fault, tvms_cache, over):
    spec = fault.with_overrides(over)
    computed = planetary_tvms(spec, cache=False)
    assert not tvms_cache.exists() or not list(tvms_cache.glob("casgear_tvms_*"))
    first = planetary_tvms(spec)                      # computes and stores
    files = list(tvms_cache.glob("casgear_tvms_*.npz"))
    assert len(files) == 1 and not list(tvms_cache.glob(".casgear_tvms_*"))  # atomic: no temporary left
    with np.load(files[0], allow_pickle=False) as z:  # plain arrays, no pickle
        assert "__meta__" in z.files and any(n.endswith(".k") for n in z.files)
    loaded = planetary_tvms(spec)                     # from the file
    _same_tvms(computed, first)
    _same_tvms(computed, loaded)
    if spec.has_fault and over.get("fault.gear", "sun") == "sun":  # the shared healthy spline stays shared
        assert loaded.chipped_sun_planet.segments[-1] is loaded.pair_sun_planet.segments[0]


def test_cache_hit_warns_like_a_computation(fault, tvms_cache):
    planetary_tvms(fault)
    with pytest.warns(FitRangeWarning):
        planetary_tvms(fault)


def test_cache_key_covers_what_planetary_tvms_reads(fault):
    """Record every model-file value the computation reads: all must be in the key."""
    from casgear.gears.stiffness import TVMS_SPEC_KEYS, tvms_cache_key
    from casgear.spec import ModelSpec

    seen = set()

    class Rec(dict):
        def __init__(self, d, sec=None):
            super().__init__({k: (Rec(v, k) if isinstance(v, dict) and sec is None else v) for k, v in d.items()})
            self.sec = sec

        def __getitem__(self, k):
            if self.sec is not None:
                seen.add((self.sec, k))
            return super().__getitem__(k)

        def get(self, k, default=None):
            if self.sec is not None:
                seen.add((self.sec, k))
            return super().get(k, default)

    for over in ({}, {"fault.gear": "planet", "mesh.ring_foundation": "sainsot"}, {"fault.type": "none"}):
        spec = fault.with_overrides(over)
        rec = ModelSpec(raw=Rec({s: dict(v) for s, v in spec.raw.items()}),
                        values=Rec({s: dict(v) for s, v in spec.values.items()}), source=spec.source)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            planetary_tvms(rec, cache=False)
    from casgear.spec import SI_KEYS

    # the key names file keys (spec.raw); the computation reads SI names (spec.values)
    file_key = {(sec, si): fk for sec, m in SI_KEYS.items() for fk, si in m.items()}
    seen = {(sec, file_key.get((sec, k), k)) for sec, k in seen}
    covered = {(sec, k) for sec, k in seen if sec in TVMS_SPEC_KEYS and
               (TVMS_SPEC_KEYS[sec] == "*" or k in TVMS_SPEC_KEYS[sec])}
    assert len(seen) > 20 and seen - covered == {("numerics", "points_per_cycle")}, seen - covered
    key = tvms_cache_key(fault)
    for same in ({"dynamics.omega": 1.7}, {"meta.name": "other"}, {"mesh.damping_ratio_sun_planet": 0.02},
                 {"numerics.points_per_cycle": 512}, {"bodies.sun_inertia_kg_m2": 2e-4}):
        assert tvms_cache_key(fault.with_overrides(same)) == key, same
    for other in ({"fault.depth_mm": 1.4}, {"numerics.quadrature_points": 32}, {"mesh.ring_foundation": "sainsot"},
                  {"material.youngs_modulus_GPa": 200.0}, {"gears.face_width_mm": 21.0}):
        assert tvms_cache_key(fault.with_overrides(other)) != key, other
    assert tvms_cache_key(fault, nodes_per_segment=80) != key
    assert tvms_cache_key(fault, quadrature_points=64) == key  # resolved: the spec's own value


@pytest.mark.parametrize("damage", ["truncate", "garbage", "other_key", "bad_shape"])
@pytest.mark.slow
def test_corrupt_cache_file_is_rebuilt_with_one_warning(fault, tvms_cache, damage):
    ref = planetary_tvms(fault, cache=False)
    planetary_tvms(fault)
    (f,) = tvms_cache.glob("casgear_tvms_*.npz")
    if damage == "truncate":
        f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    elif damage == "garbage":
        f.write_bytes(b"not a zip file at all")
    else:
        with np.load(f, allow_pickle=False) as z:
            arrays = {n: z[n] for n in z.files}
        if damage == "other_key":
            import json
            meta = json.loads(str(arrays["__meta__"]))
            meta["key"] = "0" * 64
            arrays["__meta__"] = np.array(json.dumps(meta))
        else:  # a coefficient array of the wrong shape (digest recomputed so only the shape check can catch it)
            name = next(n for n in arrays if n.endswith(".k"))
            arrays[name] = arrays[name][:, :-1]
            import json
            from casgear.gears.stiffness import _arrays_digest
            meta = json.loads(str(arrays.pop("__meta__")))
            meta["digest"] = _arrays_digest(arrays)
            arrays["__meta__"] = np.array(json.dumps(meta))
        with open(f, "wb") as fh:
            np.savez(fh, **arrays)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        t = planetary_tvms(fault, warn=False)
    msgs = [str(x.message) for x in w if issubclass(x.category, RuntimeWarning)]
    assert len(msgs) == 1 and "TVMS cache file" in msgs[0], msgs
    _same_tvms(ref, t)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        _same_tvms(ref, planetary_tvms(fault, warn=False))  # rewritten: a clean hit now


def test_unusable_cache_directory_falls_back_with_one_warning(fault, tmp_path, monkeypatch):
    from casgear import cachedir

    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    monkeypatch.setenv("CASGEAR_CACHE_DIR", str(blocker / "cache"))  # cannot be created
    cachedir._FALLBACK_DIRS.clear()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t = planetary_tvms(fault, warn=False)
        t2 = planetary_tvms(fault, warn=False)  # the private directory serves the second call, silently
    msgs = [str(w.message) for w in caught if "cannot be used" in str(w.message)]
    assert len(msgs) == 1, msgs
    _same_tvms(planetary_tvms(fault, cache=False, warn=False), t)
    _same_tvms(t, t2)
