"""Self-tests of the independent numerical oracles in tests/oracles.

Every oracle is compared with something independent of it: a closed form, a
tight-tolerance DOP853 integration (with event location for the dead zone),
a conservation law (Liouville), an exact series, or an arbitrary-precision
(mpmath) computation.  None of this imports casgear.
"""
import math
from fractions import Fraction

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from tests.oracles import deadzone as dz
from tests.oracles import duffing as df
from tests.oracles import mathieu as mt
from tests.oracles import smooth as sm

DOP = dict(method="DOP853", rtol=1e-12, atol=1e-14)


# =====================================================================================
# dead zone: independent reference = DOP853 with event location, restarted at each switch
# =====================================================================================
def _dz_reference(x0, t0, t1, p):
    b = p["b"]

    def f(t, y, r):
        x, v = y
        fx = x - b if r == 1 else (x + b if r == -1 else 0.0)
        return [v, p["F_m"] + p["F_a"] * math.cos(p["Omega"] * t) - 2 * p["zeta"] * v - fx]

    def ev(level, direction):
        e = lambda t, y, *a: y[0] - level  # noqa: E731
        e.terminal, e.direction = True, direction
        return e

    t, y, ev_list = t0, np.array(x0, float), []
    x, v = y
    r = 1 if x > b else (-1 if x < -b else 0)
    while t < t1:
        evs = {1: [ev(b, -1)], -1: [ev(-b, 1)], 0: [ev(b, 1), ev(-b, -1)]}[r]
        s = solve_ivp(f, (t, t1), y, events=evs, args=(r,), **DOP)
        y, t = s.y[:, -1], s.t[-1]
        if s.status == 1:
            nr = 0 if r != 0 else (1 if len(s.t_events[0]) else -1)
            ev_list.append((t, r, nr))
            r = nr
    return y, ev_list


@pytest.mark.parametrize("case", ["single_sided_p1", "double_sided_p1", "stable_p2"])
def test_deadzone_flow_matches_dop853_with_events(case):
    c = dz.CASES[case]
    p = c["params"]
    T = 2 * math.pi / p["Omega"]
    x0 = np.array(c["x0"]) + [0.05, -0.03]          # off the orbit: a transient
    y, Phi, events = dz.flow(x0, 0.0, 2 * T, p)
    yr, evr = _dz_reference(x0, 0.0, 2 * T, p)
    assert np.max(np.abs(y - yr)) < 1e-9
    assert [e[1:] for e in events] == [e[1:] for e in evr]
    assert max(abs(a[0] - b[0]) for a, b in zip(events, evr)) < 1e-9


def test_deadzone_stm_equals_finite_differences_of_exact_flow():
    for case in ("single_sided_p1", "double_sided_p1"):
        c = dz.CASES[case]
        p = c["params"]
        T = 2 * math.pi / p["Omega"]
        x0 = np.array(c["x0"]) + [0.02, 0.01]
        _, Phi, events = dz.flow(x0, 0.3, 0.3 + 1.5 * T, p)
        assert len(events) >= 2
        h = 1e-6
        FD = np.zeros((2, 2))
        for j in range(2):
            e = np.zeros(2)
            e[j] = h
            FD[:, j] = (dz.flow(x0 + e, 0.3, 0.3 + 1.5 * T, p)[0] - dz.flow(x0 - e, 0.3, 0.3 + 1.5 * T, p)[0]) / (2 * h)
        assert np.max(np.abs(Phi - FD)) < 1e-7 * max(1.0, np.max(np.abs(Phi)))


def test_deadzone_liouville_det_monodromy():
    for name in ("single_sided_p1", "unstable_p1", "stable_p2", "stable_p4", "double_sided_p1"):
        c = dz.CASES[name]
        p, k = c["params"], c["k"]
        xk, M = dz.period_map(c["x0"], p, k)
        exact = math.exp(-2 * p["zeta"] * k * 2 * math.pi / p["Omega"])
        # det of a product of exact factors: round-off ~ eps * ||M||^2
        assert abs(np.linalg.det(M) - exact) < 1e-14 * max(1.0, np.max(np.abs(M))) ** 2 * 10
        assert abs(np.prod(c["multipliers"]) - exact) < 1e-12


ORBIT_CASES = [n for n, c in dz.CASES.items() if "x0" in c]


@pytest.mark.parametrize("name", ORBIT_CASES)
def test_deadzone_cases_reproduce(name):
    c = dz.CASES[name]
    o = dz.periodic_orbit(c["x_guess"], c["params"], c["k"])
    assert o["residual"] < 1e-12
    assert np.max(np.abs(o["x0"] - c["x0"])) < 1e-10
    assert np.max(np.abs(o["multipliers"] - np.array(c["multipliers"]))) < 1e-9
    assert (np.max(np.abs(o["multipliers"])) < 1) == c["stable"]
    assert o["signature"] == c["signature"]
    assert o["events_per_period"] == c["events_per_period"]
    assert abs(o["x_min"] - c["x_min"]) < 1e-10 and abs(o["x_max"] - c["x_max"]) < 1e-10
    # independent periodicity check with the event-located DOP853 reference
    yr, _ = _dz_reference(o["x0"], 0.0, c["k"] * 2 * math.pi / c["params"]["Omega"], c["params"])
    assert np.max(np.abs(yr - o["x0"])) < 1e-9
    # not a lower-period orbit
    for j in range(1, c["k"]):
        if c["k"] % j == 0:
            yj, _ = dz.period_map(o["x0"], c["params"], j)
            assert np.max(np.abs(yj - o["x0"])) > 1e-3


def test_deadzone_case_properties():
    C = dz.CASES
    b = C["single_sided_p1"]["params"]["b"]
    assert C["single_sided_p1"]["x_min"] > -b and C["single_sided_p1"]["events_per_period"] == 2
    assert C["double_sided_p1"]["x_min"] < -b and -1 in C["double_sided_p1"]["signature"]
    mu = np.array(C["unstable_p1"]["multipliers"])
    assert abs(mu[0].imag) == 0 and mu[0].real < -1.1
    # the stable period-2 orbit coexists with the unstable period-1 orbit (same parameters)
    assert C["stable_p2"]["params"] == C["unstable_p1"]["params"]
    assert np.max(np.abs(np.array(C["stable_p2"]["x0"]) - C["unstable_p1"]["x0"])) > 0.1
    assert C["hysteresis_large"]["params"] == C["hysteresis_small"]["params"]
    assert C["hysteresis_small"]["events_per_period"] == 0
    for n in ORBIT_CASES:  # robust: not near grazing / tangency
        assert C[n]["grazing_margin"] > 0.02 and C[n]["min_switch_speed"] > 0.05


def test_deadzone_extrema_are_exact():
    c = dz.CASES["double_sided_p1"]
    p = c["params"]
    T = 2 * math.pi / p["Omega"]
    yr = [np.array(c["x0"], float)]
    ts = np.linspace(0, T, 1201)
    for a, b_ in zip(ts[:-1], ts[1:]):
        yr.append(dz.flow(yr[-1], a, b_, p)[0])
    xs = np.array([y[0] for y in yr])
    assert c["x_min"] <= xs.min() + 1e-13 and xs.min() - c["x_min"] < 1e-4
    assert c["x_max"] >= xs.max() - 1e-13 and c["x_max"] - xs.max() < 1e-4


def test_deadzone_permanent_contact_closed_form():
    p = dict(dz.CASES["grazing"]["params"], Omega=1.6)          # above the grazing Omega
    x_cf = dz.permanent_contact_orbit(p)
    o = dz.periodic_orbit(x_cf + [0.1, -0.1], p, 1)
    assert np.max(np.abs(o["x0"] - x_cf)) < 1e-13 and o["events_per_period"] == 0
    T = 2 * math.pi / p["Omega"]
    z = p["zeta"]
    lam = complex(-z, math.sqrt(1 - z * z))
    mu = dz.sort_multipliers([np.exp(lam * T), np.exp(lam.conjugate() * T)])
    assert np.max(np.abs(o["multipliers"] - mu)) < 1e-13
    assert np.max(np.abs(o["monodromy"] - expm(np.array([[0, 1], [-1, -2 * z]]) * T))) < 1e-13


def test_deadzone_grazing_closed_form_vs_exact_flow():
    g = dz.CASES["grazing"]
    p0 = g["params"]
    for Om in g["omegas"]:
        rho = math.sqrt((1 - Om ** 2) ** 2 + (2 * p0["zeta"] * Om) ** 2)
        assert abs(p0["F_a"] / rho - p0["F_m"]) < 1e-14          # amplitude = F_m
        p = dict(p0, Omega=Om)
        o = dz.periodic_orbit(dz.permanent_contact_orbit(p), p, 1)
        assert abs(o["x_min"] - p["b"]) < 1e-12                    # touches x = b
        lo = dz.periodic_orbit(o["x0"], dict(p, Omega=Om - 0.01), 1)
        hi = dz.periodic_orbit(o["x0"], dict(p, Omega=Om + 0.01), 1)
        assert hi["events_per_period"] == 0 and hi["x_min"] > p["b"]
        assert lo["events_per_period"] == 2 and lo["x_min"] < p["b"]
    E = dz.CASES["resonance_folds"]["params"]
    assert np.allclose(dz.grazing_omegas(E["zeta"], E["F_m"], E["F_a"]), dz.CASES["resonance_folds"]["grazing_omegas"],
                       rtol=0, atol=1e-15)


def test_deadzone_near_grazing_pair_of_crossings_is_found():
    """A penetration of ~1e-9 below x = b (two crossings 1e-4 apart, inside one grid cell)
    is resolved; crossing times agree with the closed form of the linear orbit."""
    p0 = dz.CASES["grazing"]["params"]
    Om_g = dz.CASES["grazing"]["omegas"][0]
    p = dict(p0, Omega=Om_g - 2e-9)
    x0 = dz.permanent_contact_orbit(p)
    T = 2 * math.pi / p["Omega"]
    y, Phi, events = dz.flow(x0, 0.0, T, p)
    assert [e[1:] for e in events] == [(1, 0), (0, 1)]
    # closed form: x = b + F_m + A cos(Omega tau - phi) = b  <=>  cos(Omega tau - phi) = -F_m / A
    Om, z = p["Omega"], p["zeta"]
    X = p["F_a"] / complex(1 - Om ** 2, 2 * z * Om)
    A, phi = abs(X), -np.angle(X)
    assert A > p["F_m"]
    s = math.acos(-p["F_m"] / A)
    t1, t2 = sorted(((phi + s) / Om) % T for s in (s, -s))
    assert 1e-6 < t2 - t1 < 1e-3
    # both crossings agree with the closed form to the conditioning of a near-double root
    assert abs(events[0][0] - t1) < 1e-8 and abs(events[1][0] - t2) < 1e-8
    # after the grazing excursion (force-free flight of ~1e-4) the state is back on the linear orbit
    assert np.max(np.abs(y - x0)) < 1e-12


def test_deadzone_pd_points_are_period_doublings():
    cas = dz.CASES["pd_cascade"]
    p0 = cas["params"]
    for pt in cas["points"]:
        p = dict(p0, Omega=pt["value"])
        xk, M = dz.period_map(pt["x0"], p, pt["k"])
        assert np.max(np.abs(xk - pt["x0"])) < 1e-11
        mu = np.linalg.eigvals(M)
        assert np.min(np.abs(mu + 1)) < 1e-9
        # sign change of det(M + I) within +-1e-10 of the stored value (orbits re-solved)
        g = []
        for dO in (-1e-10, 1e-10):
            o = dz.periodic_orbit(pt["x0"], dict(p0, Omega=pt["value"] + dO), pt["k"])
            g.append(1 + np.trace(o["monodromy"]) + np.linalg.det(o["monodromy"]))
        assert g[0] * g[1] < 0
    v = [pt["value"] for pt in cas["points"]]
    d = np.diff(v)
    assert np.allclose(d[:-1] / d[1:], cas["ratios"], rtol=1e-9)
    assert all(3.5 < r < 5 for r in cas["ratios"])       # on the way to Feigenbaum's 4.669


def test_deadzone_locate_first_period_doubling():
    pt = dz.CASES["pd_cascade"]["points"][0]
    r = dz.locate_period_doubling(dz.CASES["pd_cascade"]["params"], "Omega", pt["bracket"], pt["k"], pt["guess"])
    assert abs(r["value"] - pt["value"]) < 1e-12


@pytest.mark.slow
def test_deadzone_locate_all_period_doublings():
    for pt in dz.CASES["pd_cascade"]["points"][1:]:
        r = dz.locate_period_doubling(dz.CASES["pd_cascade"]["params"], "Omega", pt["bracket"], pt["k"], pt["guess"])
        assert abs(r["value"] - pt["value"]) < 1e-12


def _omega_on_branch(xi, p, v_guess, Om_guess):
    """Independent fold check: solve the orbit with x(0) = xi fixed for (v(0), Omega)."""
    z = np.array([v_guess, Om_guess])
    for _ in range(30):
        def F(zz):
            y, M = dz.period_map([xi, zz[0]], dict(p, Omega=zz[1]), 1)
            return y - [xi, zz[0]], M
        R, M = F(z)
        h = 1e-7
        dOm = (F(z + [0, h])[0] - F(z - [0, h])[0]) / (2 * h)
        J = np.c_[M[:, 1] - [0, 1], dOm]
        dz_ = np.linalg.solve(J, -R)
        z = z + dz_
        if np.max(np.abs(dz_)) < 1e-14:
            break
    return z[1]


def test_deadzone_folds_located_and_are_extrema_of_the_branch():
    rf = dz.CASES["resonance_folds"]
    p = rf["params"]
    for f, sense in zip(rf["folds"], (-1, +1)):     # lower fold: Omega minimum; upper: maximum
        Om_g, xg = f["guess"]
        r = dz.locate_fold(dict(p, Omega=Om_g), "Omega", xg, Om_g, 1)
        assert abs(r["value"] - f["value"]) < 1e-12
        assert np.max(np.abs(r["x0"] - f["x0"])) < 1e-9
        assert abs(r["multipliers"][0] - 1) < 1e-10
        # Omega(xi) along the branch has an extremum at the fold
        xi0, v0 = f["x0"]
        d = 5e-4
        Oms = [_omega_on_branch(xi0 + s * d, p, v0, f["value"]) for s in (-1, 0, 1)]
        assert abs(Oms[1] - f["value"]) < 1e-12
        assert sense * (Oms[1] - Oms[0]) > 0 and sense * (Oms[1] - Oms[2]) > 0
        vertex = Oms[1] - (Oms[2] - Oms[0]) ** 2 / (8 * (Oms[2] - 2 * Oms[1] + Oms[0]))
        assert abs(vertex - f["value"]) < 2e-9             # parabola through 3 points: O(d^2) error


def test_deadzone_parameters_by_name_only():
    c = dz.CASES["single_sided_p1"]
    shuffled = {k: c["params"][k] for k in reversed(list(c["params"]))}
    a = dz.period_map(c["x0"], c["params"])[0]
    b = dz.period_map(c["x0"], shuffled)[0]
    assert np.array_equal(a, b)
    with pytest.raises(KeyError):
        dz.period_map(c["x0"], {k: v for k, v in c["params"].items() if k != "b"})


def test_sort_multipliers_convention():
    mu = [0.5, -2.0, 1j * 2, -1j * 2, 0.1 + 0.1j]
    s = dz.sort_multipliers(mu)
    assert list(s[:3]) == [-2j, 2j, -2.0]        # |2| first, ties by argument ascending
    for mod in (sm, mt, df):
        assert np.array_equal(mod.sort_multipliers(mu), s)


# =====================================================================================
# Mathieu
# =====================================================================================
MATHIEU_POINTS = [dict(delta=0.3, epsilon=0.4, zeta=0.02), dict(delta=0.25, epsilon=0.1, zeta=0.0),
                  dict(delta=1.7, epsilon=1.2, zeta=0.05), dict(delta=-0.2, epsilon=0.8, zeta=0.0)]


@pytest.mark.parametrize("p", MATHIEU_POINTS)
def test_mathieu_monodromy_vs_dop853_and_liouville(p):
    M = mt.monodromy(p)

    def f(t, y):
        X = y.reshape(2, 2)
        return np.array([X[1], -2 * p["zeta"] * X[1] - (p["delta"] + p["epsilon"] * math.cos(t)) * X[0]]).ravel()

    s = solve_ivp(f, (0, 2 * math.pi), np.eye(2).ravel(), method="DOP853", rtol=1e-13, atol=1e-15)
    assert np.max(np.abs(s.y[:, -1].reshape(2, 2) - M)) < 1e-10
    assert abs(np.linalg.det(M) - math.exp(-4 * math.pi * p["zeta"])) < 1e-14


def test_mathieu_monodromy_vs_mpmath_30_digits():
    p = MATHIEU_POINTS[0]
    Mm = np.array(mt.monodromy_mp(p, dps=30).tolist(), dtype=float)
    assert np.max(np.abs(mt.monodromy(p) - Mm)) < 5e-15


def test_mathieu_tongue_series_classic_terms_and_symmetry():
    up = mt.tongue_series_coefficients(8, +1)
    lo = mt.tongue_series_coefficients(8, -1)
    assert up[:4] == [Fraction(1, 4), Fraction(1, 2), Fraction(-1, 8), Fraction(-1, 32)]
    assert lo[:4] == [Fraction(1, 4), Fraction(-1, 2), Fraction(-1, 8), Fraction(1, 32)]
    assert all(lo[n] == (-1) ** n * up[n] for n in range(9))
    assert up[4:8] == [Fraction(-1, 384), Fraction(11, 4608), Fraction(49, 36864), Fraction(55, 294912)]
    assert tuple(up) == mt.TONGUE_SERIES[:9]


def test_mathieu_tongue_boundary_and_series_truncation():
    for eps in (0.02, 0.05, 0.1, 0.2):
        for br in (+1, -1):
            d = mt.tongue_boundary(eps, br)
            M = mt.monodromy(delta=d, epsilon=eps)
            assert abs(np.trace(M) + 2) < 1e-13
            # classic 3rd-order series: error is the eps^4 term -eps^4/384 (+- 11 eps^5/4608 ...)
            err3 = d - mt.tongue_series(eps, br, 3)
            assert abs(err3 - (-eps ** 4 / 384 + br * 11 * eps ** 5 / 4608)) < 2 * eps ** 6 / 36864 * 49 + 1e-15
            # 12th-order series: error O(eps^13)
            assert abs(d - mt.tongue_series(eps, br, 12)) < max(3e-3 * eps ** 13, 4e-16)
    # inside the tongue unstable, outside stable (zeta = 0)
    assert np.max(np.abs(mt.multipliers(delta=0.25, epsilon=0.1))) > 1.01
    assert abs(np.max(np.abs(mt.multipliers(delta=0.35, epsilon=0.1))) - 1) < 1e-13


def test_mathieu_tongue_boundary_against_mpmath():
    import mpmath as mp
    eps = 0.3
    d = mt.tongue_boundary(eps, +1)
    with mp.workdps(35):
        def g(dd):
            M = mt.monodromy_mp(delta=dd, epsilon=eps, dps=30)
            return 1 + M[0, 0] + M[1, 1] + mp.det(M)
        g0 = g(mp.mpf(d))
        slope = (g(mp.mpf(d) + mp.mpf("1e-8")) - g0) / mp.mpf("1e-8")
        assert abs(g0 / slope) < 1e-14


def test_mathieu_damped_tongue_boundary():
    z = 0.01
    d = mt.tongue_boundary(0.3, +1, zeta=z)
    mu = mt.multipliers(delta=d, epsilon=0.3, zeta=z)
    assert abs(mu[-1] + 1) < 1e-12 or abs(mu[0] + 1) < 1e-12
    assert np.allclose(sorted(mu.real), sorted([-1.0, -math.exp(-4 * math.pi * z)]), atol=1e-12)
    assert d < mt.tongue_boundary(0.3, +1)            # damping shrinks the tongue


# =====================================================================================
# Duffing
# =====================================================================================
def test_duffing_folds_harmonic_balance_converged_and_reproduced():
    p = df.CASE["params"]
    for f in df.CASE["folds"]:
        c = np.r_[0.0, f["guess"]["a1b1"]]            # (a0, a1, b1), padded with zeros
        r25 = df.hb_fold(p, omega_guess=f["guess"]["omega"], c_guess=c, H=25)
        r13 = df.hb_fold(p, omega_guess=f["guess"]["omega"], c_guess=c, H=13)
        assert abs(r25["omega"] - f["omega"]) < 1e-13
        assert abs(r25["omega"] - r13["omega"]) < 1e-13
        assert np.max(np.abs(r25["x0"] - f["x0"])) < 1e-11


def test_duffing_folds_confirmed_by_dop853_monodromy():
    p = df.CASE["params"]
    for f in df.CASE["folds"]:
        q = dict(p, omega=f["omega"])
        xT, M, mu = df.monodromy_dop853(f["x0"], q)
        assert np.max(np.abs(xT - f["x0"])) < 1e-10
        assert abs(mu[0] - 1) < 1e-9 and abs(mu[1] - f["multipliers"][1]) < 1e-7
        assert abs(np.linalg.det(M) - math.exp(-p["delta"] * 2 * math.pi / f["omega"])) < 1e-11
    lo, up = (f["omega"] for f in df.CASE["folds"])
    assert lo < up


def test_duffing_branch_points():
    p = df.CASE["params"]
    counts = {}
    for b in df.CASE["branch"]:
        q = dict(p, omega=b["omega"])
        xT, M, mu = df.monodromy_dop853(b["x0"], q)
        assert np.max(np.abs(xT - b["x0"])) < 1e-10
        assert np.max(np.abs(mu - np.array(b["multipliers"]))) < 1e-7
        assert (np.max(np.abs(mu)) < 1) == b["stable"]
        counts[b["omega"]] = counts.get(b["omega"], 0) + 1
    lo, up = (f["omega"] for f in df.CASE["folds"])
    for om, n in counts.items():
        assert n == (3 if lo < om < up else 1)
    mids = [b for b in df.CASE["branch"] if b["omega"] == 1.5 and not b["stable"]]
    assert len(mids) == 1 and mids[0]["multipliers"][0].real > 1


@pytest.mark.slow
def test_duffing_fold_by_shooting_matches_harmonic_balance():
    p = df.CASE["params"]
    for f in df.CASE["folds"]:
        r = df.shooting_fold(p, x_guess=np.array(f["x0"]) + [1e-3, -1e-3], omega_guess=f["omega"] + 1e-4)
        assert abs(r["omega"] - f["omega"]) < 1e-9


# =====================================================================================
# smooth closed forms
# =====================================================================================
@pytest.mark.parametrize("zeta", [0.05, 1.0, 2.5])
def test_linear_oscillator_closed_form(zeta):
    p = dict(zeta=zeta, w0=1.3, F=0.7, omega=0.9)
    o = sm.linear_orbit(p, k=2)
    s = solve_ivp(sm.linear_rhs, (0, 2 * o["T"]), o["x0"], args=(p,), **DOP)
    assert np.max(np.abs(s.y[:, -1] - o["x0"])) < 1e-10
    A = np.array([[0, 1], [-p["w0"] ** 2, -2 * zeta * p["w0"]]])
    assert np.max(np.abs(o["monodromy"] - expm(A * 2 * o["T"]))) < 1e-13
    assert np.allclose(np.sort_complex(o["multipliers"]), np.sort_complex(np.linalg.eigvals(o["monodromy"])),
                       rtol=1e-9, atol=1e-14)


def test_stuart_landau_closed_form():
    p = dict(lam=0.7, w=2.0, beta=0.8)
    o = sm.stuart_landau_orbit(p)

    lam, w, beta = p["lam"], p["w"], p["beta"]

    def f(t, y):
        x, yy = y[0], y[1]
        r2 = x * x + yy * yy
        J = np.array([[lam - r2 - 2 * x * (x - beta * yy), -w + beta * r2 - 2 * yy * (x - beta * yy)],
                      [w - beta * r2 - 2 * x * (beta * x + yy), lam - r2 - 2 * yy * (beta * x + yy)]])
        return np.r_[sm.stuart_landau_rhs(t, y[:2], p), (J @ y[2:].reshape(2, 2)).ravel()]

    s = solve_ivp(f, (0, o["T"]), np.r_[o["x0"], np.eye(2).ravel()], **DOP)
    assert np.max(np.abs(s.y[:2, -1] - o["x0"])) < 1e-10
    assert np.max(np.abs(s.y[2:, -1].reshape(2, 2) - o["monodromy"])) < 1e-10
    assert np.allclose(o["multipliers"], [1.0, math.exp(-2 * 0.7 * o["T"])], rtol=0, atol=1e-15)
    assert o["T"] == pytest.approx(2 * math.pi / (2.0 - 0.8 * 0.7), rel=1e-15)


def test_van_der_pol_mu1_against_dop853():
    V = sm.VAN_DER_POL_MU1
    assert abs(V["T"] - 6.663286859323130) < 1e-15                  # literature value
    p = {"mu": 1.0}

    def f(t, y):
        x, v = y[0], y[1]
        X = y[3:].reshape(2, 2)
        J = np.array([[0.0, 1.0], [-2 * x * v - 1.0, 1 - x * x]])
        return np.r_[sm.van_der_pol_rhs(t, y[:2], p), 1 - x * x, (J @ X).ravel()]

    s = solve_ivp(f, (0, V["T"]), np.r_[V["x0"], 0.0, np.eye(2).ravel()], method="DOP853", rtol=1e-13, atol=1e-15)
    yT = s.y[:, -1]
    assert np.max(np.abs(yT[:2] - V["x0"])) < 1e-10
    assert abs(yT[2] - V["trace_integral"]) < 1e-10
    mu = sm.sort_multipliers(np.linalg.eigvals(yT[3:].reshape(2, 2)))
    assert abs(mu[0] - 1) < 1e-8 and abs(mu[1] - V["mu2"]) < 1e-9
    assert V["mu2"] == pytest.approx(math.exp(V["trace_integral"]), rel=1e-15)


@pytest.mark.slow
def test_van_der_pol_mu1_taylor_reproduces_stored_values():
    r = sm.van_der_pol_taylor_orbit(1.0, dps=20, order=20)
    V = sm.VAN_DER_POL_MU1
    assert abs(float(r["T"]) - V["T"]) < 1e-15
    assert abs(float(r["x0"]) - V["x0"][0]) < 1e-15
    assert abs(float(r["trace_integral"]) - V["trace_integral"]) < 1e-14
