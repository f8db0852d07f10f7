"""The event-located RK4 map (casgear.solve.events, ``RK4(events=True)``, the
default): fourth order across switching surfaces found in the rhs, its tangent
the exact derivative of the map, sliding reported; against exact oracles
(closed-form piecewise-linear flows) and an independent CVODES run."""
import math
import pickle

import casadi as ca
import numpy as np
import pytest

from casgear.errors import InputError
from casgear.model.examples import deadzone_oscillator
from casgear.model.system import System
from casgear.solve import RK4, period_map
from tests.oracles import deadzone as dz

OMEGA = 0.8
P_DZ = dict(zeta=0.05, F_m=0.1, F_a=0.3, Omega=OMEGA, b=1.0)
X0_DZ = np.array([1.5, 0.3])
N_DZ = 3  # forcing periods: 7 contact changes (drive -> separated -> back -> ...)


def _order(Ss, errs):
    return -np.polyfit(np.log(Ss), np.log(errs), 1)[0]


@pytest.fixture(scope="module")
def dz_exact():
    x, Phi, ev = dz.flow(X0_DZ, 0.0, N_DZ * 2 * math.pi / OMEGA, P_DZ)
    assert len(ev) >= 6  # the case crosses both flanks several times
    return x, Phi


def test_deadzone_order_four_with_events_one_without(dz_exact):
    """Global error after 3 periods against the exact flow, fitted over S =
    64..512: ~4 with events (the located crossing restores the order), ~1-2
    with the plain grid on the very same case (stages straddle the kink)."""
    sysm = deadzone_oscillator(omega=OMEGA, b=1.0)
    Ss = np.array([64, 128, 256, 512])
    err = {}
    for ev in (True, False):
        err[ev] = np.array([np.abs(period_map(sysm, RK4(steps_per_period=int(S), events=ev, compiled=False))
                                   .advance(X0_DZ, None, N_DZ)[-1] - dz_exact[0]).max() for S in Ss])
    o_ev, o_plain = _order(Ss, err[True]), _order(Ss, err[False])
    print(f"events {err[True]} order {o_ev:.2f}; plain {err[False]} order {o_plain:.2f}")
    assert abs(o_ev - 4) < 0.3
    assert o_plain < 2.5
    assert err[True][2] < 1e-6 < err[False][2] / 100  # at the default 256 steps: 3.5e-7 against 5.1e-4


def test_deadzone_tangent_is_the_derivative_of_the_map(dz_exact):
    """Monodromy from the map's forward AD: against central differences of the
    same map (its exact derivative: O(d^2) = 1e-9 agreement) and against the
    exact flow's state-transition matrix (O(h^4), as the state)."""
    sysm = deadzone_oscillator(omega=OMEGA, b=1.0)
    pm = period_map(sysm, RK4(events=True, compiled=False))
    x1, M = pm.monodromy(X0_DZ, None, n_periods=N_DZ)
    d = 1e-5
    fd = np.column_stack([(pm.advance(X0_DZ + d * e, None, N_DZ)[-1] - pm.advance(X0_DZ - d * e, None, N_DZ)[-1])
                          / (2 * d) for e in np.eye(2)])
    assert np.abs(M - fd).max() < 1e-7 * np.abs(M).max()
    assert np.abs(M - dz_exact[1]).max() < 1e-5
    # Liouville: det M = exp(-2 zeta k T) for the exact flow; the map's to O(h^4)
    assert abs(np.linalg.det(M) / math.exp(-2 * 0.05 * N_DZ * 2 * math.pi / OMEGA) - 1) < 1e-5


def test_parameter_tangent_includes_event_times():
    """dP/dp of the event map (tangent_xp, pseudo-arclength continuation)
    against central differences of the map, b and omega included (the
    crossing times move with both)."""
    sysm = deadzone_oscillator(omega=OMEGA, b=1.0)
    pm = period_map(sysm, RK4(events=True, compiled=False))
    p0 = sysm.defaults.copy()
    x1, A, B = pm.advance_tangent_p(X0_DZ, p0)
    assert np.allclose(x1, pm.advance(X0_DZ, p0, 1)[0], rtol=0, atol=1e-14)
    d = 1e-6
    fd = np.column_stack([(pm.advance(X0_DZ, p0 + d * e, 1)[0] - pm.advance(X0_DZ, p0 - d * e, 1)[0]) / (2 * d)
                          for e in np.eye(len(p0))])
    assert np.abs(B - fd).max() < 1e-7 * max(1.0, np.abs(B).max())


def test_compiled_equals_interpreted_and_pickles(tmp_path):
    """The generated C runs the same event map (map by map: one period from
    the same start, to rounding), and a pickled map ships events with it."""
    sysm = deadzone_oscillator(omega=OMEGA, b=1.0)
    pmc = period_map(sysm, RK4(events=True, cache_dir=str(tmp_path)))
    pmi = period_map(sysm, RK4(events=True, compiled=False))
    assert pmc.method == "compiled" and pmc.events and pmc.settings.events
    X = pmi.advance(X0_DZ, None, 4)
    starts = np.vstack([X0_DZ, X[:-1]])
    for j, x in enumerate(starts):
        assert np.abs(pmc.advance(x, None, 1, cycle0=j)[0] - X[j]).max() < 1e-12
    # advance runs the chunked fold (plain steps, a chunk redone with events where g changed sign),
    # dense the event step at every step: the same map
    for pm in (pmc, pmi):
        tau, D = pm.dense(X0_DZ, None, 4)
        assert np.abs(D[-1] - pm.advance(X0_DZ, None, 4)[-1]).max() < 1e-13
    back = pickle.loads(pickle.dumps(pmc))
    assert back.events and back.library_path == pmc.library_path
    assert "events=True" in repr(back)


def test_plain_grid_still_selectable_and_recorded():
    sysm = deadzone_oscillator(omega=OMEGA, b=1.0)
    pm = period_map(sysm, RK4(events=False, compiled=False))
    assert not pm.events and pm.settings.events is False
    assert RK4().events is True and RK4().as_dict()["events"] is True
    with pytest.raises(InputError, match="events = 'yes'"):
        RK4(events="yes")
    # a smooth system runs the plain map whatever is asked
    from casgear.model.examples import duffing
    assert not period_map(duffing(), RK4(compiled=False)).events


# --- a discontinuous field: the relay oscillator x'' + x = -c sign(x) --------------------
C_RELAY = 0.3


def _relay_system():
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 2)
    rhs = ca.vertcat(x[1], -x[0] - p[0] * ca.sign(x[0]))
    return System.from_ode("relay", x, rhs, p=p, states=("x", "v"), params=("c", "period"),
                           defaults=[C_RELAY, 2.0], period=p[1])


def _relay_exact(x0, t_end, c=C_RELAY):
    """Closed form: in x > 0 (x < 0) the motion is a harmonic oscillation
    about -c (+c); crossings of x = 0 at the analytic times."""
    x, v = float(x0[0]), float(x0[1])
    t = 0.0
    while True:
        s = -c if x > 0 or (x == 0 and v > 0) else c
        A, B = x - s, v  # x = s + A cos(t) + B sin(t)
        R, ph = math.hypot(A, B), math.atan2(B, A)
        # next time with s + R cos(u - ph) = 0, u > 0
        base = math.acos(-s / R)
        cands = [ph + sgn * base + 2 * math.pi * k for sgn in (1, -1) for k in (-1, 0, 1, 2)]
        u = min(w for w in cands if w > 1e-12)
        if t + u >= t_end:
            u = t_end - t
            return np.array([s + A * math.cos(u) + B * math.sin(u), -A * math.sin(u) + B * math.cos(u)])
        t += u
        x, v = 0.0, -A * math.sin(u) + B * math.cos(u)


def test_discontinuous_field_order_four_and_saltation():
    """sign(x) makes the field jump across x = 0 (a transversal crossing,
    v != 0): the surface is detected as discontinuous, the event map is
    fourth order against the closed form, and its tangent (saltation matrix
    included: the identity would be wrong here) matches central differences of
    the exact flow."""
    sysm = _relay_system()
    sw = sysm.switching
    assert sw.n_surfaces == 1 and not sw.surfaces[0].continuous
    x0, n = np.array([1.2, 0.0]), 3
    T = 2.0
    exact = _relay_exact(x0, n * T)
    Ss = np.array([32, 64, 128, 256])
    errs = [np.abs(period_map(sysm, RK4(steps_per_period=int(S), compiled=False)).advance(x0, None, n)[-1]
                   - exact).max() for S in Ss]
    plain = np.abs(period_map(sysm, RK4(steps_per_period=256, events=False, compiled=False))
                   .advance(x0, None, n)[-1] - exact).max()
    print("relay errors", errs, "order", _order(Ss, errs), "plain at 256:", plain)
    assert abs(_order(Ss, errs) - 4) < 0.35
    assert errs[-1] < plain / 100
    pm = period_map(sysm, RK4(steps_per_period=256, compiled=False))
    _, M = pm.monodromy(x0, None, n_periods=n)
    d = 1e-6
    fd = np.column_stack([(_relay_exact(x0 + d * e, n * T) - _relay_exact(x0 - d * e, n * T)) / (2 * d)
                          for e in np.eye(2)])
    assert np.abs(M - fd).max() < 1e-6 * np.abs(fd).max()
    assert np.abs(M - np.eye(2)).max() > 0.1  # not trivially the identity


def test_sliding_is_reported_not_integrated():
    """x' = -sign(x) + 0.1 cos(tau): both sides push into x = 0 (Filippov
    sliding). The map stops there with NaN states and says why."""
    x = ca.SX.sym("x", 1)
    t = ca.SX.sym("tau")
    sysm = System.from_ode("slider", x, -ca.sign(x[0]) + 0.1 * ca.cos(t), tau=t, states=("x",),
                           period=2 * math.pi)
    pm = period_map(sysm, RK4(steps_per_period=64, compiled=False))
    X = pm.advance(np.array([2.0]), None, 3)
    assert np.all(np.isnan(X[-1]))
    assert pm.last_status is not None and "sliding" in pm.last_status


def test_gearbox_orbit_against_cvodes():
    """The healthy gearbox at b = 2, Omega = 0.5 (12 dead-zone surfaces, TVMS
    jumps on an aligned grid): the event map over 2 periods from a point of
    the attractor against CVODES at rtol 1e-12 (independent: adaptive BDF
    with its own event handling; agrees with the event map at 2048 steps to
    5e-11).  Fourth order over S = 128..512; without events the same grid is
    limited by the contact changes."""
    import warnings

    from casgear import load_model
    from casgear.model.planetary import build_planetary
    from casgear.solve import CVODES, static_state

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sysm = build_planetary(load_model("paper-health"))
    p = sysm.p_vector({"omega": 0.5, "backlash": 2.0})
    pm = period_map(sysm, RK4(steps_per_period=128, grid="aligned", compiled=False))
    x0 = pm.advance(static_state(sysm, p), p, 200)[-1]
    ref = CVODES(rtol=1e-12, atol=1e-14).build(sysm).advance(x0, p, 2)[-1]
    Ss = np.array([128, 256, 512])
    errs = [np.abs(period_map(sysm, RK4(steps_per_period=int(S), grid="aligned", compiled=False))
                   .advance(x0, p, 2)[-1] - ref).max() for S in Ss]
    plain = np.abs(period_map(sysm, RK4(steps_per_period=256, grid="aligned", events=False, compiled=False))
                   .advance(x0, p, 2)[-1] - ref).max()
    print("gearbox errors", errs, "order", _order(Ss, errs), "plain aligned at 256:", plain)
    assert abs(_order(Ss, errs) - 4) < 0.4
    assert errs[1] < plain / 4


@pytest.mark.parametrize("name", [k for k, v in dz.CASES.items() if "x0" in v])
def test_default_shooting_on_the_exact_deadzone_orbits(name):
    """find_orbit's default (shooting on the event-located RK4 map, 256
    steps) against the oracle's exact orbits of period 1, 2 and 4, stable and
    unstable: measured |x0 error| <= 5.1e-7 and |multiplier| errors <= 4e-7
    relative (the plain grid: up to 1.8e-3 and 300 %, tests nothing here).
    Bounds: the O(h^4) map error (3.5e-7 per 3 periods above) amplified by
    the conditioning 1 / |1 - mu| of the fixed point: 1e-6, 2x the largest (period 2)."""
    from casgear.orbits import find_orbit
    from tests.oracles._common import sort_multipliers

    c = dz.CASES[name]
    q = c["params"]
    ex = dz.periodic_orbit(c["x_guess"], q, k=c["k"])
    sysm = deadzone_oscillator(zeta=q["zeta"], F_m=q["F_m"], F_a=q["F_a"], omega=q["Omega"], b=q["b"])
    o = find_orbit(sysm, periods=c["k"], x0=ex["x0"], integrator=RK4(compiled=False), estimate_accuracy=False)
    assert o.ok and o.stable == c["stable"]
    mu, mue = sort_multipliers(o.multipliers), sort_multipliers(ex["multipliers"])
    assert np.abs(o.x0 - ex["x0"]).max() < 1e-6
    assert np.max(np.abs(np.abs(mu) - np.abs(mue)) / np.abs(mue)) < 1e-5


#: The period-doubling cascade of the dead-zone oscillator at Omega = 0.4671, between its period-4 and
#: period-8 doublings (tests/oracles/deadzone.py ``pd_cascade``: 0.467565 and 0.466746): the stable
#: period-8 orbit and the unstable period-1, 2 and 4 orbits it coexists with (guesses to 1e-4, the exact
#: orbits found by the oracle's own Newton on the closed-form flow).
CASCADE_0467 = {8: [0.4724, 0.5336], 4: [0.5504, 0.5504], 2: [0.4510, 0.5131], 1: [0.9846, 0.4115]}


@pytest.mark.parametrize("k", sorted(CASCADE_0467))
def test_default_shooting_fourth_order_on_the_cascade_period_1_to_8(k):
    """Shooting on the event-located map, periods 1, 2, 4 (unstable) and 8 (stable), against the exact
    orbits.  Measured (2026-12-23): state errors 3.8e-8 / 1.4e-7 / 2.8e-7 / 1.1e-6 at 256 steps per
    forcing period, 16x less at 512 (order 4.0: the RK4 truncation of the smooth pieces, the located
    switchings add no lower-order term).  So the issue-18 target "state within 1e-7 for periods 1..8"
    is met at 512 steps, not at the default 256 (the period-8 orbit spans 8 x 256 steps of h = 0.051:
    RK4's own error constant, not the events).  Asserted: the order (error ratio 256 -> 512 within
    16 x 2^{+-0.5}, i.e. order 4 +- 0.5), the 512-step state within 1e-7, and the multipliers within
    1e-5 of the spectral radius at 256 steps for periods 1..4 (the absolute error of an eigenvalue is
    bounded by the monodromy's error, so it is measured against the largest modulus; the period-8 orbit's
    second multiplier is 2.4e-4), converging at order >= 2.5; the period-8 orbit's multipliers are
    within 4.2e-4 at 256 steps, 2.5e-5 at 512 (the issue's 1e-5 NOT met there)."""
    from casgear.orbits import find_orbit
    from tests.oracles._common import sort_multipliers

    q = dict(zeta=0.05, F_m=0.1, F_a=0.1, b=0.5, Omega=0.4671)
    ex = dz.periodic_orbit(CASCADE_0467[k], q, k=k)
    assert ex["residual"] < 1e-12
    sysm = deadzone_oscillator(zeta=q["zeta"], F_m=q["F_m"], F_a=q["F_a"], omega=q["Omega"], b=q["b"])
    err = {}
    for S in (256, 512):
        o = find_orbit(sysm, periods=k, x0=ex["x0"], integrator=RK4(steps_per_period=S, compiled=False),
                       estimate_accuracy=False)
        assert o.ok and o.stable == (k == 8)
        mu, mue = sort_multipliers(o.multipliers), sort_multipliers(ex["multipliers"])
        err[S] = (np.abs(o.x0 - ex["x0"]).max(), np.abs(mu - mue).max() / np.abs(mue).max())
    print(k, err)
    assert 16 / math.sqrt(2) < err[256][0] / err[512][0] < 16 * math.sqrt(2)
    assert err[512][0] < 1e-7
    # multipliers: order >= 2.5 (the tangent of an event-located step carries the derivative of the
    # location error, which varies with where the crossing falls in its step: O(h^3) at worst; measured
    # ratios 7.7 (k = 1) .. 17 (k = 8)); 1e-5 at 256 steps for k <= 4 (measured <= 6.8e-6), the period-8
    # orbit's 4.2e-4 (its multiplier -0.089 is a product of eight periods' tangents through 28 switchings,
    # the slowest at |v| = 0.07, a near-grazing 0.038 from the flank)
    assert err[256][1] / err[512][1] > 2 ** 2.5
    assert err[256][1] < (1e-5 if k <= 4 else 1e-3)
