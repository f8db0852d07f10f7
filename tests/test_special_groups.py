"""Special points of symmetric systems (issue 23 item 2) and the coverage of a branch (item 1).

Oracles:

* N identical oscillators coupled through their mean with a parametrically
  modulated stiffness, ``y_i'' + d y_i' + y_i + N c (1 + e cos w t)(y_i - ybar)
  = g cos w t``, are invariant under every permutation of the oscillators.
  On the synchronous orbit the transverse motions (``sum eta_i = 0``) obey
  one damped Mathieu equation ``eta'' + d eta' + (1 + N c (1 + e cos w t))
  eta = 0``, N - 1 times: each of its multipliers is an (N - 1)-fold
  multiplier of the whole system, and its period doublings (multiplier -1,
  found here by DOP853 at rtol 1e-12 and Brent's method, independently of
  casgear) are period doublings of multiplicity N - 1 in planet modes.  The
  synchronous motion is ``y'' + d y' + y = g cos w t``: its multipliers are
  ``exp((-d/2 +- i sqrt(1 - d^2/4)) T)`` in closed form, simple.
* Duffing's smooth folds (harmonic balance, tests/oracles/duffing.py): a
  fold's multiplier is 1, so ``|mu - 1|`` is the map's multiplier error.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from casgear.model.examples import duffing
from casgear.model.system import System
from casgear.orbits import SpecialPoint, continuation, find_orbit
from casgear.plots.special import FOLD_MU_TOL, fold_check, planet_mode_share, special_groups
from casgear.solve import RK4

from oracles import duffing as df

D, C, E, G = 0.05, 0.2, 0.5, 0.3


def coupled(N: int, eps=None) -> System:
    """N oscillators coupled through their mean (states y1..yN, y1_dot..yN_dot)."""
    x = ca.SX.sym("x", 2 * N)
    p = ca.SX.sym("p", 5)
    t = ca.SX.sym("tau")
    d, c, e, g, w = (p[i] for i in range(5))
    y, v = x[:N], x[N:]
    mean = sum(y[j] for j in range(N)) / N
    acc = [-d * v[i] - (1 + (eps[i] if eps is not None else 0.0)) * y[i]
           - N * c * (1 + e * ca.cos(w * t)) * (y[i] - mean) + g * ca.cos(w * t) for i in range(N)]
    names = tuple(f"y{i + 1}" for i in range(N)) + tuple(f"y{i + 1}_dot" for i in range(N))
    return System.from_ode(f"coupled{N}", x, ca.vertcat(v, *acc), p=p, tau=t, states=names,
                           params=("d", "c", "e", "g", "omega"), defaults=[D, C, E, G, 2.0], period=2 * ca.pi / w)


def mathieu_monodromy(N: int, w: float, eps=None) -> np.ndarray:
    """The whole linear system's monodromy by DOP853 (rtol 1e-12), no casgear."""
    eps = np.zeros(N) if eps is None else np.asarray(eps, float)
    K0 = np.diag(1 + eps)
    P = np.eye(N) - np.ones((N, N)) / N

    def f(t, z):
        Z = z.reshape(2 * N, 2 * N)
        return np.vstack([Z[N:], -D * Z[N:] - (K0 + N * C * (1 + E * np.cos(w * t)) * P) @ Z[:N]]).ravel()

    r = solve_ivp(f, (0, 2 * np.pi / w), np.eye(2 * N).ravel(), method="DOP853", rtol=1e-12, atol=1e-14)
    return r.y[:, -1].reshape(2 * N, 2 * N)


def transverse_pd(w_lo: float, w_hi: float) -> float:
    """Where the transverse Mathieu equation's multiplier is -1: det(M + I) = 0 of its 2x2 monodromy."""
    def f(w):
        def rhs(t, z):
            Z = z.reshape(2, 2)
            return np.vstack([Z[1], -D * Z[1] - (1 + 3 * C * (1 + E * np.cos(w * t))) * Z[0]]).ravel()

        r = solve_ivp(rhs, (0, 2 * np.pi / w), np.eye(2).ravel(), method="DOP853", rtol=1e-12, atol=1e-14)
        return float(np.linalg.det(r.y[:, -1].reshape(2, 2) + np.eye(2)))

    return brentq(f, w_lo, w_hi, xtol=1e-13)


@pytest.fixture(scope="module")
def symmetric_branch():
    s = coupled(3)
    o = find_orbit(s, s.defaults.copy(), periods=1, integrator=RK4(steps_per_period=256), estimate_accuracy=False)
    assert o.ok
    return o, continuation(o, "omega", (2.0, 3.2), show_progress=False)


def test_symmetric_multipliers_repeated(symmetric_branch):
    o, _ = symmetric_branch
    w = 2.0
    T = 2 * np.pi / w
    sync = np.exp((-D / 2 + 1j * np.sqrt(1 - D ** 2 / 4)) * T)
    mu = o.multipliers
    # the synchronous pair: simple, in closed form (RK4 at 256 steps: (w T / 256)^4 ~ 4e-7 relative)
    assert np.sum(np.abs(mu - sync) < 1e-5) == 1 and np.sum(np.abs(mu - np.conj(sync)) < 1e-5) == 1
    # the transverse (planet-mode) multipliers: each N - 1 = 2 times, equal to the Mathieu equation's
    ref = np.linalg.eigvals(mathieu_monodromy(3, w))
    for m in mu:
        assert np.min(np.abs(ref - m)) < 1e-5
    rest = [m for m in mu if abs(m - sync) > 1e-5 and abs(m - np.conj(sync)) > 1e-5]
    assert len(rest) == 4
    for m in rest:
        assert np.sum(np.abs(np.array(rest) - m) < 1e-7) == 2


def test_symmetric_period_doubling_one_group_of_multiplicity_n_minus_1(symmetric_branch):
    _, br = symmetric_branch
    assert br.ok
    want = [transverse_pd(2.3, 2.5), transverse_pd(2.55, 2.75)]
    groups = [g for g in special_groups(br) if g["kind"] == "period-doubling"]
    assert len(groups) == 2, [g["text"] for g in special_groups(br)]
    for g, w in zip(groups, want):
        # RK4 at 256 steps: multipliers to ~4e-7, d mu / d omega ~ O(1): 1e-5 in omega is generous
        assert abs(g["value"] - w) < 1e-5, (g["value"], w)
        assert g["multiplicity"] == 2                   # N - 1 for N = 3, not two points of multiplicity 1
        assert g["planet_mode"] is not None and g["planet_mode"] > 0.999
        assert "x" not in g["text"] or "2 nearly equal multipliers" in g["text"]
    # crossings 0.2 apart are not merged
    assert groups[1]["value"] - groups[0]["value"] > 0.1


def test_split_degeneracy_located_separately():
    """Four oscillators with slightly different stiffnesses (the symmetry split): three transverse
    multipliers cross -1 about 1.8e-3 apart in Omega, inside one continuation step; each is located on its
    own root (the engine's rank test function), against det(M + I) = 0 of the DOP853 monodromy."""
    eps = (0.0, 2e-3, 4e-3, 6e-3)
    s = coupled(4, eps)
    o = find_orbit(s, {"omega": 2.4}, periods=1, integrator=RK4(steps_per_period=256), estimate_accuracy=False)
    br = continuation(o, "omega", (2.4, 2.7), show_progress=False)

    def f(w):
        return float(np.real(np.linalg.det(mathieu_monodromy(4, w, eps) + np.eye(8))))

    grid = np.linspace(2.53, 2.56, 61)
    vals = [f(w) for w in grid]
    want = [brentq(f, a, b, xtol=1e-12) for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:])
            if fa * fb < 0]
    assert len(want) == 3          # three split planet-mode crossings, ~1e-3 apart
    got = sorted(sp.value for sp in br.special("period-doubling") if 2.53 < sp.value < 2.56)
    assert len(got) == 3 and np.allclose(got, want, atol=1e-5), (got, want)
    g = [g for g in special_groups(br) if g["kind"] == "period-doubling" and 2.53 < g["value"] < 2.56]
    assert len(g) == 1 and g[0]["multiplicity"] == 3


def test_planet_mode_share():
    s = coupled(3)
    v = np.zeros(6)
    v[[0, 1]] = 1, -1
    assert planet_mode_share(s, v[:, None]) == pytest.approx(1.0)
    v = np.zeros(6)
    v[[0, 1, 2]] = 1
    assert planet_mode_share(s, v[:, None]) == pytest.approx(0.0, abs=1e-15)
    v = np.zeros(6)
    v[0] = 1                                        # one planet alone: sqrt(2/3) of it is planet mode
    assert planet_mode_share(s, v[:, None]) == pytest.approx(np.sqrt(2 / 3))
    assert planet_mode_share(duffing(), np.eye(2)) is None


@pytest.fixture(scope="module")
def duffing_from_upper():
    """The large-amplitude Duffing branch from omega = 1.5, asked for [1.45, 2.0]: it turns at the upper
    fold (1.6577) onto the saddle branch and runs back to the bound 1.45 it came from."""
    c = df.CASE
    s = duffing(**c["params"], omega=1.5)
    big = c["branch"][2]
    o = find_orbit(s, {"omega": 1.5}, x0=big["x0"], integrator=RK4(steps_per_period=256), estimate_accuracy=False)
    assert o.ok
    return continuation(o, "omega", (1.45, 2.0), ds=0.05, show_progress=False)


def test_smooth_fold_multiplier_is_one(duffing_from_upper):
    br = duffing_from_upper
    folds = br.special("fold")
    assert len(folds) == 1
    assert abs(folds[0].value - df.CASE["folds"][1]["omega"]) < 1e-7 * 1.66
    chk = fold_check(folds[0])
    assert chk["smooth"] and chk["mu_minus_1"] <= FOLD_MU_TOL, chk
    g = [g for g in special_groups(br) if g["kind"] == "fold"][0]
    assert g["fold"]["smooth"] and "fold check |mu - 1|" in g["text"]


def test_fold_check_flags_a_turn_without_unit_multiplier():
    sp = SpecialPoint(kind="fold", value=0.5, orbit=None, multiplier=1.03 + 0j)
    chk = fold_check(sp)
    assert not chk["smooth"] and chk["mu_minus_1"] == pytest.approx(0.03) and "non-smooth" in chk["text"]


def test_coverage_of_a_branch_that_folds_back(duffing_from_upper):
    from casgear.cli.continue_ import coverage

    br = duffing_from_upper
    cov = coverage(br, 1.45, 2.0, 1.5)
    fold = df.CASE["folds"][1]["omega"]
    assert cov["covered"][0] == pytest.approx(1.45, abs=1e-12)
    assert cov["covered"][1] == pytest.approx(fold, abs=1e-7 * fold)   # the fold, where the branch turns
    assert len(cov["uncovered"]) == 1 and cov["uncovered"][0][1] == 2.0
    assert cov["fraction"] == pytest.approx((fold - 1.45) / 0.55, abs=1e-6)
    assert "turns back at the fold at omega = 1.65767" in cov["text"] and "--start" in cov["text"]
    # the API states the same: Branch.covered, and Branch.uncovered against its own bounds
    assert br.covered == tuple(cov["covered"])
    assert tuple(br.bounds) == (1.45, 2.0) and br.uncovered == [(br.covered[1], 2.0)]
    full = coverage(br, 1.45, 1.6, 1.5)
    assert full["uncovered"] == [] and "covers" in full["text"]
    fwd = coverage(br, 1.45, 2.0, 1.5, "backward")
    assert fwd["asked"] == [1.45, 1.5] and fwd["uncovered"] == []
