"""The single-DOF spur pair: the equation by hand, energy, bad input."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from casgear.model.spur import CosineStiffness, build_spur_pair
from casgear.errors import InputError


def _dz(x, b, law):
    if law == "none":
        return x
    return x - b if x > b else (x + b if x < -b else 0.0)


@pytest.mark.parametrize("law", ["exact", "none"])
def test_equation_by_hand(law):
    k = CosineStiffness(1.0, 0.3, harmonic=2)
    sysm = build_spur_pair(stiffness=k, backlash=law)
    rng = np.random.default_rng(2)
    for _ in range(30):
        om, ze, b, Fm, Fe = 0.2 + 2 * rng.random(), 0.2 * rng.random(), rng.random(), rng.random(), rng.random()
        p = sysm.p(omega=om, zeta=ze, backlash=b, F_m=Fm, F_e=Fe)
        x, v, tau = 3 * rng.normal(), rng.normal(), 50 * rng.random()
        kk = 1 + 0.3 * math.cos(2 * om * tau)  # k(phi) with phi = tau omega / (2 pi), second harmonic
        want = -2 * ze * v - kk * _dz(x, b, law) + Fm + Fe * om ** 2 * math.cos(om * tau)
        got = sysm.f(tau, np.array([x, v]), p)
        assert got[0] == v
        assert got[1] == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_constant_stiffness_linear_pair_has_exact_solution():
    # x'' + 2 zeta x' + x = F_m from rest at 0: underdamped step response
    sysm = build_spur_pair(stiffness=1.0, backlash="none", zeta=0.1, F_m=0.5)
    p = sysm.defaults
    sol = solve_ivp(lambda t, y: sysm.f(t, y, p), (0, 20), [0.0, 0.0], rtol=1e-11, atol=1e-12, dense_output=True)
    t = np.linspace(0, 20, 50)
    z, wd = 0.1, math.sqrt(1 - 0.01)
    exact = 0.5 * (1 - np.exp(-z * t) * (np.cos(wd * t) + z / wd * np.sin(wd * t)))
    assert np.allclose(sol.sol(t)[0], exact, atol=1e-9)


@pytest.mark.slow
def test_energy_balance_with_backlash():
    sysm = build_spur_pair(stiffness=1.0, backlash="exact", zeta=0.02, b=0.5, F_m=0.1, F_e=0.2, omega=1.1)
    p = sysm.defaults
    en = sysm.energy

    def parts(t, x):
        s = sysm.excitation_at(t, p)[:, 0]
        T, V, Pl, Pe, Pd = (float(v) for v in en(t, x, p, s))
        return T + V, Pl + Pe - Pd

    sol = solve_ivp(lambda t, y: np.r_[sysm.f(t, y[:2], p), parts(t, y[:2])[1]], (0, 60), [2.0, 0.0, 0.0],
                    method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
    E0 = parts(0, [2.0, 0.0])[0]
    for t in np.linspace(0, 60, 30):
        y = sol.sol(t)
        assert parts(t, y[:2])[0] - E0 == pytest.approx(y[2], abs=1e-8)
    out = sysm.output(np.linspace(0, 60, 400), sol.sol(np.linspace(0, 60, 400))[:2].T, p)
    assert set(np.unique(out["contact"])) >= {-1.0, 0.0, 1.0}  # impacts on both flanks happened


def test_smooth_variant_and_period():
    sm = build_spur_pair(backlash="smooth", smooth_width=1e-4)
    ex = build_spur_pair(backlash="exact")
    for x in (-3.0, -0.5, 0.3, 2.0):
        assert np.allclose(sm.f(0.4, [x, 0.1], sm.defaults), ex.f(0.4, [x, 0.1], ex.defaults), atol=1e-4)
    assert float(ex.period(ex.p(omega=0.5))) == pytest.approx(4 * math.pi)


@pytest.mark.parametrize("kw, words", [
    ({"zeta": -0.1}, ["zeta", "-0.1", ">= 0"]),
    ({"b": -1.0}, ["b = -1.0", ">= 0"]),
    ({"omega": 0.0}, ["omega", "> 0"]),
    ({"stiffness": 0.0}, ["stiffness", "> 0"]),
    ({"stiffness": lambda phi: 1 - 2 * np.cos(2 * np.pi * phi)}, ["stiffness", "> 0"]),
    ({"backlash": "loose"}, ["backlash", "'loose'"]),
    ({"period_cycles": 0}, ["period_cycles", ">= 1"]),
])
def test_bad_input(kw, words):
    with pytest.raises(InputError) as err:
        build_spur_pair(**kw)
    for w in words:
        assert w in str(err.value), (w, str(err.value))
    with pytest.raises(InputError, match="parameter zeta"):
        build_spur_pair().p(zeta=-1)
