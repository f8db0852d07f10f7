"""The event-located RK4 map's crossings against an RK4 whose crossings are located exactly.

tests/oracles/deadzone_rk4.py is an independent fixed-step RK4 of the dead-zone oscillator that
locates each crossing as the root of the RK4 sub-step itself (Brent to ~1e-15 relative, no interpolant).  Its
fixed points carry RK4's truncation on the smooth pieces and nothing else.  casgear's default map
locates the crossings on the step's cubic Hermite interpolant of ``g`` (casgear/solve/events.py) and
then takes the same sub-steps: if that location were off by more than round-off, its fixed points
would differ from the oracle's: a time error ``dt`` of a switching moves the state by ``~ dt^2 |v| / 2``
(the field is continuous, its slope jumps by 1), so the 1 % bound below catches a location off by more
than ~0.1 % (period 1) to ~0.5 % (period 8) of the step h = 0.051.  (The Hermite location's own error is
O(h^3) in time, O(h^6) in the state: round-off here.)

Measured (2026-12-24): casgear - oracle 1.7e-15 / 2.3e-14 / 7.8e-13 / 7.5e-12 for periods 1 / 2 / 4 / 8
at 256 steps, while both are 3.8e-8 / 1.4e-7 / 2.8e-7 / 1.1e-6 from the exact flow.  Asserted: the
difference below 1 % of the oracle's own error (a location error that mattered would show at 10-100 %),
and, as a fact about the method the issue's target names: the period-8 orbit of an RK4 with EXACT
location is more than 1e-7 from the flow at 256 steps (issue 18 asks 1e-7 there; its 512-step error is
below 1e-7 and 16x smaller: RK4's h^4)."""
from __future__ import annotations

import numpy as np
import pytest

from casgear.model.examples import deadzone_oscillator
from casgear.solve import RK4
from tests.oracles import deadzone as dz
from tests.oracles.deadzone_rk4 import fixed_point_rk4

Q = dict(zeta=0.05, F_m=0.1, F_a=0.1, b=0.5, Omega=0.4671)
#: the cascade's orbits at Omega = 0.4671 (tests/test_event_map.py CASCADE_0467): guesses to 1e-4
GUESSES = {8: [0.4724, 0.5336], 4: [0.5504, 0.5504], 2: [0.4510, 0.5131], 1: [0.9846, 0.4115]}


@pytest.fixture(scope="module")
def system():
    return deadzone_oscillator(zeta=Q["zeta"], F_m=Q["F_m"], F_a=Q["F_a"], omega=Q["Omega"], b=Q["b"])


@pytest.mark.parametrize("k", sorted(GUESSES))
def test_located_crossings_add_nothing_to_rk4_truncation(system, k):
    from casgear.orbits import find_orbit

    ex = dz.periodic_orbit(GUESSES[k], Q, k=k)
    M = dz.period_map(ex["x0"], Q, k)[1]
    xo = fixed_point_rk4(ex["x0"], M, Q, S=256, k=k)
    o = find_orbit(system, periods=k, x0=ex["x0"], integrator=RK4(steps_per_period=256, compiled=False),
                   estimate_accuracy=False)
    assert o.ok
    trunc = np.abs(xo - ex["x0"]).max()
    diff = np.abs(o.x0 - xo).max()
    print(k, "oracle vs flow", trunc, "casgear vs oracle", diff)
    assert trunc > 1e-8  # the truncation is resolved (not round-off), so the comparison means something
    assert diff < 1e-2 * trunc


def test_exactly_located_rk4_misses_1e_7_on_period_8_at_256_steps():
    ex = dz.periodic_orbit(GUESSES[8], Q, k=8)
    M = dz.period_map(ex["x0"], Q, 8)[1]
    e256 = np.abs(fixed_point_rk4(ex["x0"], M, Q, S=256, k=8) - ex["x0"]).max()
    e512 = np.abs(fixed_point_rk4(ex["x0"], M, Q, S=512, k=8) - ex["x0"]).max()
    print("exact-location RK4, period 8:", e256, e512)
    assert e256 > 1e-7 > e512
    assert 16 / np.sqrt(2) < e256 / e512 < 16 * np.sqrt(2)  # h^4: the method's truncation, not a defect


def test_period_8_multiplier_error_is_the_rk4_maps_own(system):
    """The default map's tangent is the derivative of the map: its period-8 multipliers equal central
    differences of the exact-location oracle map (step 1e-7; their error is O(step): 1.5e-3 / 1.5e-5 /
    4.9e-7 at 1e-5 / 1e-6 / 1e-7, measured) within 10 % of their distance to the exact flow's
    (3.7e-5 at 256 steps, i.e. 4.2e-4 of the spectral radius 0.089: issue 18's 1e-5 relative is beyond
    RK4 at this step, as the state's 1e-7 is)."""
    from casgear.orbits import find_orbit
    from tests.oracles.deadzone_rk4 import period_map_rk4

    k, S, eps = 8, 256, 1e-7
    ex = dz.periodic_orbit(GUESSES[k], Q, k=k)
    Me = dz.period_map(ex["x0"], Q, k)[1]
    xo = fixed_point_rk4(ex["x0"], Me, Q, S=S, k=k, iterations=3)
    J = np.column_stack([(period_map_rk4(xo + eps * d, Q, S, k) - period_map_rk4(xo - eps * d, Q, S, k)) / (2 * eps)
                         for d in np.eye(2)])
    o = find_orbit(system, periods=k, x0=ex["x0"], integrator=RK4(steps_per_period=S, compiled=False),
                   estimate_accuracy=False)
    assert np.isreal(np.linalg.eigvals(Me)).all() and np.isreal(np.asarray(o.multipliers)).all()
    mu_fd = np.sort(np.linalg.eigvals(J).real)  # both real here (sorted ascending)
    mu = np.sort(np.asarray(o.multipliers).real)
    mu_exact = np.sort(np.linalg.eigvals(Me).real)
    err = np.abs(mu - mu_exact).max()
    print("casgear - FD of the oracle", np.abs(mu - mu_fd).max(), "casgear - exact", err)
    assert err > 1e-5 * np.abs(mu_exact).max()
    assert np.abs(mu - mu_fd).max() < 0.1 * err
