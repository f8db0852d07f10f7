"""Tooth tip chipping geometry (casgear.gears.chip) against independent oracles.

Oracles: closed-form triangle / strip / tetrahedron results, a 1-D adaptive
quadrature over z of the exact y-integrals, a midpoint grid with a rigorous
error bound, Monte Carlo with a fixed seed, additivity of a half-space and
its complement, and mirror/scale symmetries.
"""
import ast
import math
import pickle
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from casgear.gears.chip import ChipPlane, SectionProperties, flank_sag_width, healthy_sections
from casgear.errors import InputError

L = 20e-3  # face width [m]


# ------------------------------------------------------------------ helpers
def involute_profile(n=400, m=3e-3, z=18, alpha_deg=20.0):
    """(x, h) samples of an external involute tooth from base to tip circle,
    in tooth coordinates (x along the centre line from the root circle)."""
    a0 = math.radians(alpha_deg)
    rp = m * z / 2
    rb = rp * math.cos(a0)
    ra = rp + m
    rf = rp - 1.25 * m
    inv = lambda a: np.tan(a) - a
    r = np.linspace(max(rb, rf) * 1.0000001, ra, n)
    ar = np.arccos(rb / r)
    psi = math.pi / (2 * z) + inv(a0) - inv(ar)
    return r * np.cos(psi) - rf, r * np.sin(psi), r


def involute_chip(depth=1.5e-3, length=10e-3, width=None, n=400):
    """Chip plane on the involute tooth; A sits at radius r_a - depth."""
    x, h, r = involute_profile(n)
    ra = r[-1]
    xr, hr, rr = involute_profile(4001)
    # Point A on the flank at radius r_a - depth, by interpolation in r.
    xa = np.interp(ra - depth, rr, xr)
    ha = np.interp(ra - depth, rr, hr)
    p = ChipPlane.from_dimensions(x_a=xa, h_a=ha, x_tip=x[-1], h_tip=h[-1],
                                  length=length, width=width, face_width=L)
    return p, x, h


def quad_props(plane, x, h, Lw=L):
    """Independent section properties: exact y-integrals, adaptive quad in z."""
    c = float(plane.cut_rhs(x)) if x > plane.x_a else np.inf
    ny, nz = plane.n_y, plane.n_z

    def yrange(zz):
        if c == np.inf:
            return -h, h
        u = (c - nz * zz) / ny
        if ny > 0:
            lo, hi = -h, min(h, u)
        else:
            lo, hi = max(-h, u), h
        return lo, max(lo, hi)

    brk = []
    if nz != 0 and c != np.inf:
        for yy in (-h, h):
            zz = (c - ny * yy) / nz
            if 0 < zz < Lw:
                brk.append(zz)

    def integ(f):
        return quad(f, 0.0, Lw, points=brk or None, epsabs=0, epsrel=1e-13, limit=200)[0]

    A = integ(lambda zz: np.subtract(*yrange(zz)[::-1]))
    Sy = integ(lambda zz: (yrange(zz)[1] ** 2 - yrange(zz)[0] ** 2) / 2)
    Sz = integ(lambda zz: zz * (yrange(zz)[1] - yrange(zz)[0]))
    Syy = integ(lambda zz: (yrange(zz)[1] ** 3 - yrange(zz)[0] ** 3) / 3)
    Szz = integ(lambda zz: zz * zz * (yrange(zz)[1] - yrange(zz)[0]))
    Syz = integ(lambda zz: zz * (yrange(zz)[1] ** 2 - yrange(zz)[0] ** 2) / 2)
    if A == 0.0:
        return 0.0, 0.0, Lw / 2, 0.0, 0.0, 0.0
    yc, zc = Sy / A, Sz / A
    return A, yc, zc, Syy - A * yc ** 2, Szz - A * zc ** 2, Syz - A * yc * zc


def random_planes(rng, n):
    """Planes of every orientation, and (x, h) pairs that give every clip case."""
    out = []
    for _ in range(n):
        ang = rng.uniform(0, 2 * np.pi)
        ny, nz = np.cos(ang), np.sin(ang) * rng.choice([1e-3, 0.1, 1.0, 10.0])
        if abs(ny) < 1e-3:
            ny = 1e-3
        h = rng.uniform(0.3e-3, 2e-3)
        # c spread over [min, max] of n.(y, z) over the rectangle, and beyond.
        lo = -abs(ny) * h + min(nz * L, 0)
        hi = abs(ny) * h + max(nz * L, 0)
        c = rng.uniform(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
        out.append((ChipPlane(x_a=0.0, n_y=ny, n_z=nz, c_a=c, c_slope=0.0), 1e-3, h))
    return out


# ---------------------------------------------------- polygon vs oracles
def test_polygon_matches_quadrature_for_every_clip_case():
    rng = np.random.default_rng(12345)
    cases = random_planes(rng, 60)
    for plane, x, h in cases:
        p = plane.section_properties(np.array([x]), np.array([h]), L)
        got = [float(v[0]) for v in p]
        ref = quad_props(plane, x, h)
        A0 = 2 * h * L
        if ref[0] < 1e-9 * A0:  # (almost) empty: only the area is meaningful
            assert got[0] == pytest.approx(ref[0], abs=1e-12 * A0)
            continue
        # Scales for absolute tolerances: full-rectangle values.
        scale = [A0, h, L, (2 * h) ** 3 * L / 12, 2 * h * L ** 3 / 12, h * L * h * L]
        for g, r, s, name in zip(got, ref, scale, p._fields):
            assert abs(g - r) <= 1e-9 * s, (name, g, r, plane, h)


def test_midpoint_grid_bound():
    """Counting kept cell centres: only cells the line crosses can be wrong,
    and there are at most ny + nz + 1 of them, so |error| <= that many cells'
    worth of each integrand's bound."""
    p, x, h = involute_chip(depth=2.0e-3, length=12e-3, width=1.5e-3)
    Ny, Nz = 400, 800
    for xi, hi in zip(x[-80::20], h[-80::20]):
        if xi <= p.x_a:
            continue
        dy, dz = 2 * hi / Ny, L / Nz
        yc = -hi + dy * (np.arange(Ny) + 0.5)
        zc = dz * (np.arange(Nz) + 0.5)
        Y, Z = np.meshgrid(yc, zc, indexing="ij")
        keep = ~p.is_removed(np.full_like(Y, xi), Y, Z)
        dA = dy * dz
        A = keep.sum() * dA
        Sy = (Y * keep).sum() * dA
        # Exact y^2 integral over a full cell: (y_c^2 + dy^2/12) dA.
        Syy = ((Y ** 2 + dy ** 2 / 12) * keep).sum() * dA
        ncut = Ny + Nz + 1
        area, y_c, i_b = (v[0] for v in p.sections(np.array([xi]), np.array([hi]), L))
        assert area < 2 * hi * L  # the section is really cut
        assert abs(A - area) <= ncut * dA
        assert abs(Sy - area * y_c) <= ncut * dA * (hi + dy)
        assert abs(Syy - (i_b + area * y_c ** 2)) <= ncut * dA * (hi + dy) ** 2


def test_corner_triangle_closed_form():
    """Straight, parallel flanks (constant h): the chip at relative height
    s = (x - x_a)/depth is a right triangle with legs width*s (y) and
    length*s (z); kept properties by subtraction and the parallel-axis rule."""
    h0, d, l, w = 1.0e-3, 1.5e-3, 12e-3, 0.7e-3
    x_tip = 8e-3
    for ll, ww in ((l, w), (L, 2 * h0), (l, 2 * h0), (L, w)):  # incl. length = L, width = full
        p = ChipPlane.from_dimensions(x_a=x_tip - d, h_a=h0, x_tip=x_tip, h_tip=h0,
                                      length=ll, width=None if ww == 2 * h0 else ww, face_width=L)
        s = np.linspace(0.05, 1.0, 12)
        x = x_tip - d + s * d
        hh = np.full_like(x, h0)
        got = p.section_properties(x, hh, L)
        a, b = ww * s, ll * s                      # legs in y and z
        At = a * b / 2
        yt, zt = h0 - a / 3, b / 3                 # triangle centroid
        Ar = 2 * h0 * L
        Ak = Ar - At
        yk = -At * yt / Ak
        zk = (Ar * L / 2 - At * zt) / Ak
        Ik = (2 * h0) ** 3 * L / 12 + Ar * yk ** 2 - (b * a ** 3 / 36 + At * (yt - yk) ** 2)
        # Product of inertia of a right triangle about its centroid is
        # -a^2 b^2 / 72 with legs along +u, +v from the right angle; here the
        # legs run along -y and +z, which flips the sign.
        Pt = (a * b) ** 2 / 72
        Pk = 0.0 + Ar * (0 - yk) * (L / 2 - zk) - (Pt + At * (yt - yk) * (zt - zk))
        np.testing.assert_allclose(got.area, Ak, rtol=1e-13)
        np.testing.assert_allclose(got.y_c, yk, rtol=1e-11, atol=1e-18)
        np.testing.assert_allclose(got.z_c, zk, rtol=1e-13)
        np.testing.assert_allclose(got.i_bend, Ik, rtol=1e-12)
        np.testing.assert_allclose(got.i_prod, Pk, rtol=1e-9, atol=1e-12 * h0 * L * h0 * L)
        # Contact line on the flank: kept for z >= length * s.
        np.testing.assert_allclose(p.contact_length(x, hh, L), L - ll * s, rtol=1e-13)


def test_strip_when_plane_parallel_to_z():
    """n_z = 0: a strip y > c is lost over the whole face width."""
    h = 1.2e-3
    for c in (0.9e-3, 0.0, -0.5e-3, -1.1e-3):
        for sign in (1.0, -1.0):  # also the mirror: strip at the other flank
            # sign = -1: kept -y <= c, i.e. the strip y < -c is lost.
            p = ChipPlane(x_a=0.0, n_y=sign, n_z=0.0, c_a=c, c_slope=0.0)
            got = p.section_properties(np.array([1e-3]), np.array([h]), L)
            t = c + h  # kept thickness
            assert got.area[0] == pytest.approx(t * L, rel=1e-14)
            assert got.y_c[0] == pytest.approx(sign * (c - h) / 2, rel=1e-13, abs=1e-18)
            assert got.z_c[0] == pytest.approx(L / 2, rel=1e-14)
            assert got.i_bend[0] == pytest.approx(t ** 3 * L / 12, rel=1e-12)
            assert got.i_prod[0] == pytest.approx(0.0, abs=1e-14 * h * h * L * L)
            fl = p.contact_length(np.array([1e-3]), np.array([h]), L)[0]
            assert fl == (0.0 if sign > 0 else L)


def test_tetrahedron_volume_straight_flanks():
    """Straight flanks (constant or linearly tapered h): the chip is the
    tetrahedron E, A, B, C of volume depth * length * width / 6."""
    x_tip, h_tip = 7e-3, 0.9e-3
    for taper in (0.0, 0.25):
        h_of_x = lambda x: h_tip + taper * (x_tip - x)
        for d, l, w in ((1.5e-3, 10e-3, None), (0.3e-3, 20e-3, 0.4e-3), (3e-3, 2e-3, 1.8e-3)):
            p = ChipPlane.from_dimensions(x_a=x_tip - d, h_a=h_of_x(x_tip - d), x_tip=x_tip,
                                          h_tip=h_tip, length=l, width=w, face_width=L)
            ww = 2 * h_tip if w is None else w
            vol = p.removed_volume(h_of_x, x_tip, L)
            assert vol == pytest.approx(d * l * ww / 6, rel=1e-12)


def test_removed_volume_monte_carlo_involute():
    """Involute flank: removed volume against Monte Carlo over the tooth
    prism above x_a (fixed seed; tolerance 4 standard errors)."""
    p, x, h = involute_chip(depth=2e-3, length=15e-3, width=1.2e-3)
    h_of_x = lambda xx: np.interp(xx, x, h)
    vol = p.removed_volume(h_of_x, x[-1], L)
    rng = np.random.default_rng(7)
    n = 400_000
    hmax = float(h_of_x(p.x_a))
    # Sample a box around the chip: [x_a, x_tip] x [-hmax, hmax] x [0, L].
    xs = rng.uniform(p.x_a, x[-1], n)
    ys = rng.uniform(-hmax, hmax, n)
    zs = rng.uniform(0, L, n)
    hit = (np.abs(ys) <= h_of_x(xs)) & p.is_removed(xs, ys, zs)
    box = (x[-1] - p.x_a) * 2 * hmax * L
    f = hit.mean()
    se = math.sqrt(f * (1 - f) / n) * box
    assert abs(f * box - vol) <= 4 * se
    # Panels converge: doubling them changes the volume by < 1e-6 relative.
    assert p.removed_volume(h_of_x, x[-1], L, panels=128) == pytest.approx(vol, rel=1e-6)


# ------------------------------------------------------ exactness, zero chip
def test_healthy_bit_exact_below_chip_and_for_zero_chip():
    p, x, h = involute_chip()
    area, y_c, ib = p.sections(x, h, L)
    below = x <= p.x_a
    assert below.any() and (~below).any()
    a0, y0, i0 = healthy_sections(h, L)
    assert np.array_equal(area[below], (2.0 * h * L)[below])
    assert np.array_equal(ib[below], ((2.0 * h) ** 3 * L / 12.0)[below])
    assert np.array_equal(y_c[below], np.zeros(below.sum()))
    assert np.array_equal(area[below], a0[below]) and np.array_equal(ib[below], i0[below])
    assert np.array_equal(p.contact_length(x, h, L)[below], np.full(below.sum(), L))
    # At A itself, and where the cut just touches the corner (h = c(x)), nothing
    # is lost: healthy bits, not a polygon's rounding of them.
    xt = np.array([p.x_a, p.x_a + 0.3e-3, p.x_a + 0.9e-3])
    ht = np.array([p.c_a, 1.1e-3, 0.6e-3])
    ht[1:] = p.cut_rhs(xt[1:])
    at, yt, it = p.sections(xt, ht, L)
    for ref, val in zip(healthy_sections(ht, L), (at, yt, it)):
        assert np.array_equal(ref, val)
    assert np.array_equal(p.contact_length(xt, ht, L), np.full(3, L))
    # A plane that misses the rectangle at some height x > x_a: healthy there too.
    q = ChipPlane(x_a=0.0, n_y=1.0, n_z=-0.1, c_a=2e-3, c_slope=0.0)
    pr = q.section_properties(np.array([1e-3]), np.array([1e-3]), L)
    assert pr.area[0] == 2.0 * 1e-3 * L and pr.i_bend[0] == (2.0 * 1e-3) ** 3 * L / 12.0
    assert pr.y_c[0] == 0.0 and pr.i_prod[0] == 0.0
    # Zero size in any dimension: no chip at all.
    base = dict(x_a=p.x_a, h_a=1e-3, x_tip=x[-1], h_tip=h[-1], length=10e-3, width=1e-3, face_width=L)
    for key, val in (("x_a", x[-1]), ("length", 0.0), ("width", 0.0)):
        assert ChipPlane.from_dimensions(**{**base, key: val}) is None
    assert ChipPlane.from_dimensions(**base) is not None


def test_removed_side_contains_tip_corner_not_root():
    p, x, h = involute_chip(depth=1.5e-3, length=8e-3, width=0.8e-3)
    x_tip, h_tip = x[-1], h[-1]
    eps = 1e-9
    # E, just inside the tooth, is removed; the root and the far flank are not.
    assert p.is_removed(x_tip - eps, h_tip - eps, eps)
    assert not p.is_removed(0.0, 0.0, L / 2)
    assert not p.is_removed(0.0, h[0], 0.0)
    assert not p.is_removed(x_tip - eps, -h_tip + eps, L - eps)
    # A, B, C lie on the plane.
    ha = np.interp(p.x_a, x, h)
    for (px, py, pz) in ((p.x_a, p.c_a, 0.0), (x_tip, h_tip, 8e-3), (x_tip, h_tip - 0.8e-3, 0.0)):
        assert abs(p.n_y * py + p.n_z * pz - p.cut_rhs(px)) < 1e-15
    assert abs(p.c_a - ha) < 1e-6 * ha
    # Involute flanks are concave: the plane never reaches below A.
    assert not p.reaches_below_a(x, h)
    assert p.x_min == p.x_a


# ---------------------------------------------------------- monotonicity
def _assert_nonincreasing(seq, what):
    for a, b in zip(seq, seq[1:]):
        assert np.all(b <= a * (1 + 1e-14) + 1e-30), what


def test_monotone_in_depth_and_length_on_involute():
    x, h, _ = involute_profile()
    for sizes, kw in ((np.linspace(0.2e-3, 3e-3, 8), "depth"), (np.linspace(1e-3, L, 8), "length")):
        areas, ibs, cls = [], [], []
        for v in sizes:
            args = dict(depth=2e-3, length=10e-3, width=1.0e-3)
            args[kw] = v
            p, _, _ = involute_chip(**args)
            a, _, ib = p.sections(x, h, L)
            areas.append(a), ibs.append(ib), cls.append(p.contact_length(x, h, L))
        _assert_nonincreasing(areas, f"area vs {kw}")
        _assert_nonincreasing(ibs, f"I vs {kw}")
        _assert_nonincreasing(cls, f"contact length vs {kw}")
        assert np.all(areas[-1] <= areas[0]) and np.any(areas[-1] < areas[0])


def test_monotone_in_width_on_straight_flanks():
    """For straight flanks the chip for a wider cut contains the narrower one."""
    x_tip, h_tip = 7e-3, 0.9e-3
    h_of_x = lambda x: h_tip + 0.2 * (x_tip - x)
    x = np.linspace(0, x_tip, 300)
    hx = h_of_x(x)
    areas, ibs = [], []
    for w in np.linspace(0.05e-3, 2 * h_tip, 9):
        p = ChipPlane.from_dimensions(x_a=x_tip - 2e-3, h_a=h_of_x(x_tip - 2e-3), x_tip=x_tip,
                                      h_tip=h_tip, length=12e-3, width=w, face_width=L)
        a, _, ib = p.sections(x, hx, L)
        areas.append(a), ibs.append(ib)
        # Straight flank: the contact line does not depend on the width.
        s = np.clip((x - p.x_a) / 2e-3, 0, None)
        np.testing.assert_allclose(p.contact_length(x, hx, L), L - np.clip(12e-3 * s, 0, L), rtol=1e-12)
    _assert_nonincreasing(areas, "area vs width")
    _assert_nonincreasing(ibs, "I vs width")


def test_width_monotone_above_sag_width_on_involute():
    """Curved flank: area and I are non-increasing in the width for widths
    >= w* = max g/s (flank_sag_width), and the area is not for some width
    below w* (the narrow-chip sliver)."""
    x, h, r = involute_profile(1500)
    d = 1.5e-3
    p, _, _ = involute_chip(depth=d, width=None, n=1500)
    wstar = flank_sag_width(x, h, x_a=p.x_a, h_a=p.c_a, x_tip=x[-1], h_tip=h[-1])
    # Sag of an involute over 1.5 mm: ~ d^2 |h''| / 2 with |h''| ~ 0.1 /mm.
    assert 0.05e-3 < wstar < 0.3e-3
    for l in (5e-3, L):
        res = [involute_chip(depth=d, length=l, width=w, n=1500)[0].sections(x, h, L)
               for w in np.linspace(wstar, 2 * h[-1], 15)]
        _assert_nonincreasing([a for a, _, _ in res], "area vs width above w*")
        _assert_nonincreasing([i for _, _, i in res], "I vs width above w*")
        a_lo = involute_chip(depth=d, length=l, width=0.05 * wstar, n=1500)[0].sections(x, h, L)[0]
        a_hi = involute_chip(depth=d, length=l, width=0.5 * wstar, n=1500)[0].sections(x, h, L)[0]
        assert np.any(a_hi > a_lo * (1 + 1e-9))
    # Straight flanks have no sag.
    assert flank_sag_width(x, 1e-3 + 0.2 * (x[-1] - x), x_a=x[-1] - d, h_a=1e-3 + 0.2 * d,
                           x_tip=x[-1], h_tip=1e-3) == pytest.approx(0.0, abs=1e-15)


def test_curved_flank_contact_line_closed_form_and_width_effect():
    """On a curved (concave) flank the plane cuts the flank where
    z1 = length * (s + g(x)/width), g = h(x) - chord_AE(x) >= 0 the sag of the
    flank below the chord from A to the tip corner.  So a narrow chip leaves a
    *shorter* contact line than a wide one: exact plane geometry, documented
    in docs/chip.md."""
    x, h, _ = involute_profile()
    d, l = 2e-3, 10e-3
    prev = None
    for w in (0.02e-3, 0.2e-3, 1.0e-3, None):
        p, _, _ = involute_chip(depth=d, length=l, width=w)
        ww = 2 * h[-1] if w is None else w
        s = (x - p.x_a) / (x[-1] - p.x_a)
        chord = p.c_a + (h[-1] - p.c_a) * s
        z1 = l * (s + (h - chord) / ww)
        ref = np.where(x > p.x_a, L - np.clip(z1, 0, L), L)
        cl = p.contact_length(x, h, L)
        np.testing.assert_allclose(cl, ref, rtol=1e-9, atol=1e-12)
        assert np.all(cl >= 0) and np.all(cl <= L)
        if prev is not None:
            assert np.all(cl >= prev - 1e-15) and np.any(cl > prev)
        prev = cl


def test_contact_length_range_and_decreasing_with_height():
    x, h, _ = involute_profile()
    for w in (0.5e-3, None):
        for l in (5e-3, L):
            p, _, _ = involute_chip(depth=1.5e-3, length=l, width=w)
            cl = p.contact_length(x, h, L)
            assert np.all((cl >= 0) & (cl <= L))
            inside = x > p.x_a
            assert np.all(cl[~inside] == L)
            assert np.all(np.diff(cl[inside]) <= 1e-15)
            assert cl[-1] == pytest.approx(L - l, abs=1e-12)


# ------------------------------------------------------------ symmetries
def test_complement_additivity_and_mirrors():
    rng = np.random.default_rng(99)
    for plane, x, h in random_planes(rng, 40):
        xs, hs = np.array([x]), np.array([h])
        k = plane.section_properties(xs, hs, L)
        comp = ChipPlane(x_a=plane.x_a, n_y=-plane.n_y, n_z=-plane.n_z, c_a=-plane.c_a, c_slope=0.0)
        r = comp.section_properties(xs, hs, L)
        A0 = 2 * h * L
        # Kept + removed = rectangle for area, first moments and y^2 moment.
        assert k.area[0] + r.area[0] == pytest.approx(A0, rel=1e-13)
        assert k.area[0] * k.y_c[0] + r.area[0] * r.y_c[0] == pytest.approx(0.0, abs=1e-13 * A0 * h)
        assert (k.area[0] * k.z_c[0] + r.area[0] * r.z_c[0]) == pytest.approx(A0 * L / 2, rel=1e-12)
        syy = k.i_bend[0] + k.area[0] * k.y_c[0] ** 2 + r.i_bend[0] + r.area[0] * r.y_c[0] ** 2
        assert syy == pytest.approx((2 * h) ** 3 * L / 12, rel=1e-11)
        # Mirror y -> -y.
        my = ChipPlane(x_a=plane.x_a, n_y=-plane.n_y, n_z=plane.n_z, c_a=plane.c_a, c_slope=0.0)
        m = my.section_properties(xs, hs, L)
        assert m.area[0] == pytest.approx(k.area[0], rel=1e-12, abs=1e-15 * A0)
        assert m.y_c[0] == pytest.approx(-k.y_c[0], rel=1e-10, abs=1e-13 * h)
        assert m.i_bend[0] == pytest.approx(k.i_bend[0], rel=1e-10, abs=1e-13 * h ** 3 * L)
        # Mirror z -> L - z: n_z -> -n_z, c -> c - n_z L.
        mz = ChipPlane(x_a=plane.x_a, n_y=plane.n_y, n_z=-plane.n_z, c_a=plane.c_a - plane.n_z * L, c_slope=0.0)
        m = mz.section_properties(xs, hs, L)
        assert m.area[0] == pytest.approx(k.area[0], rel=1e-12, abs=1e-15 * A0)
        if k.area[0] > 1e-9 * A0:
            assert m.z_c[0] == pytest.approx(L - k.z_c[0], rel=1e-10)
            assert m.i_prod[0] == pytest.approx(-k.i_prod[0], rel=1e-8, abs=1e-12 * h * h * L * L)


def test_scaling_all_lengths():
    p, x, h = involute_chip(depth=1.7e-3, length=9e-3, width=1.1e-3)
    lam = 3.0
    q = ChipPlane.from_dimensions(x_a=lam * p.x_a, h_a=lam * p.c_a, x_tip=lam * x[-1], h_tip=lam * h[-1],
                                  length=lam * 9e-3, width=lam * 1.1e-3, face_width=lam * L)
    a, y, i = p.sections(x, h, L)
    a2, y2, i2 = q.sections(lam * x, lam * h, lam * L)
    np.testing.assert_allclose(a2, lam ** 2 * a, rtol=1e-12)
    np.testing.assert_allclose(y2, lam * y, rtol=1e-9, atol=1e-16)
    np.testing.assert_allclose(i2, lam ** 4 * i, rtol=1e-11)
    np.testing.assert_allclose(q.contact_length(lam * x, lam * h, lam * L),
                               lam * p.contact_length(x, h, L), rtol=1e-11, atol=1e-15)


# --------------------------------------------------------- API, validation
def test_vectorised_shapes_and_pickle():
    p, x, h = involute_chip()
    X = np.tile(x, (3, 1))
    H = np.tile(h, (3, 1))
    props = p.section_properties(X, H, L)
    assert isinstance(props, SectionProperties)
    assert all(v.shape == X.shape for v in props)
    one = p.section_properties(x, h, L)
    assert np.array_equal(props.area[1], one.area)
    # Scalars in, 0-d arrays out, same values.
    k = len(x) - 5
    a0, y0, i0 = p.sections(x[k], h[k], L)
    assert np.shape(a0) == () and a0 == one.area[k] and i0 == one.i_bend[k]
    assert p.contact_length(x[k], h[k], L) == p.contact_length(x, h, L)[k]
    assert pickle.loads(pickle.dumps(p)) == p
    with pytest.raises(Exception):
        p.x_a = 0.0  # frozen


BAD = [
    (dict(x_a=7.5e-3), "above the tip"),
    (dict(x_a=-1e-3), "deeper than the tooth"),
    (dict(length=-1e-3), "fault.length_mm"),
    (dict(length=25e-3), "fault.length_mm"),
    (dict(width=-1e-4), "fault.width_mm"),
    (dict(width=2.5e-3), "tip land"),
    (dict(width="half"), "not a number"),
    (dict(face_width=0.0), "face_width"),
    (dict(h_tip=0.0), "h_tip"),
    (dict(h_a=-1e-3), "h_a"),
    (dict(length=float("nan")), "not finite"),
]


@pytest.mark.parametrize("bad,needle", BAD)
def test_bad_inputs_one_line_spec_error(bad, needle):
    base = dict(x_a=5.5e-3, h_a=1.2e-3, x_tip=7e-3, h_tip=1.0e-3, length=10e-3, width=None, face_width=L)
    with pytest.raises(InputError) as e:
        ChipPlane.from_dimensions(**{**base, **bad})
    msg = str(e.value)
    assert needle in msg and "\n" not in msg


def test_width_full_and_face_width_mismatch():
    base = dict(x_a=5.5e-3, h_a=1.2e-3, x_tip=7e-3, h_tip=1.0e-3, length=10e-3, face_width=L)
    a = ChipPlane.from_dimensions(**base, width="full")
    b = ChipPlane.from_dimensions(**base, width=None)
    c = ChipPlane.from_dimensions(**base, width=2.0e-3)
    assert a == b == c
    with pytest.raises(InputError, match="built for"):
        a.sections(np.array([6e-3]), np.array([1e-3]), 2 * L)


def test_module_imports_numpy_only():
    src = Path(__file__).resolve().parents[1] / "casgear" / "gears" / "chip.py"
    mods = set()
    for node in ast.walk(ast.parse(src.read_text())):
        if isinstance(node, ast.Import):
            mods |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            mods.add(node.module)
    assert mods <= {"__future__", "math", "dataclasses", "typing", "numpy", "casgear.spec"}, mods
