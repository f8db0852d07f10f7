"""Event-aware collocation (casgear.orbits.collocation) against exact oracles.

The acceptance numbers of issue 9 are checked against the EXACT closed-form
solution of the dead-zone oscillator (tests/oracles/deadzone.py): x0 within
1e-8, multipliers within 1e-6, for stable and unstable orbits of period 1, 2
and 4 with single- and double-sided impacts.
"""
from __future__ import annotations

import dataclasses
import warnings

import casadi as ca
import numpy as np
import pytest

from casgear.errors import InputError
from casgear.model.examples import deadzone_oscillator, mathieu, van_der_pol, duffing
from casgear.orbits.collocation import (product_eigenvalues, resegment, saltation_defects,
                                        solve_collocation, tableau)
from casgear.orbits.find import find_orbit
from casgear.orbits.orbit import Collocation, sort_multipliers
from casgear.solve.examples import table_oscillator
from casgear.solve.settings import RK4
from tests.oracles import deadzone as dz
from tests.oracles.smooth import van_der_pol_period

SEED = RK4(steps_per_period=512, compiled=False)
FAST = Collocation(estimate_accuracy=False)


@pytest.fixture(scope="module")
def dzsys():
    return deadzone_oscillator()


def _p(sysm, q):
    return sysm.p(zeta=q["zeta"], F_m=q["F_m"], F_a=q["F_a"], omega=q["Omega"], b=q["b"])


ORBIT_CASES = ["single_sided_p1", "unstable_p1", "stable_p2", "stable_p4", "double_sided_p1", "hysteresis_large",
               "hysteresis_small"]


# ---------------------------------------------------------------------------
# the switching spec
# ---------------------------------------------------------------------------

def _mode_equality(sysm, scale, rng, n=200):
    sw = sysm.switching
    p = sysm.defaults
    b = np.asarray(sw.half_width(p)).ravel()
    seen = set()
    for _ in range(n):
        x = rng.normal(size=sysm.nx) * scale
        tau = rng.uniform(0, 30)
        s = sysm.excitation_at(tau, p)[:, 0]
        d = np.asarray(sw.deflection(tau, x, p, s)).ravel()
        m = sw.contact(d, b)
        seen.update(m.tolist())
        a = np.asarray(sysm.rhs(tau, x, p, s)).ravel()
        c = np.asarray(sw.rhs_mode(tau, x, p, s, m)).ravel()
        assert np.array_equal(a, c), (sysm.name, x, m, a - c)  # bit for bit (+0 == -0)
    return seen


def test_rhs_mode_equals_rhs_bitwise():
    from casgear.model.planetary import AnalyticTVMS, build_planetary
    from casgear.model.spur import build_spur_pair
    from casgear.spec import load_model

    rng = np.random.default_rng(1)
    assert _mode_equality(deadzone_oscillator(), 2.0, rng) == {-1, 0, 1}
    assert _mode_equality(table_oscillator(), 1.0, rng) == {-1, 0, 1}
    assert _mode_equality(build_spur_pair(), 2.0, rng) == {-1, 0, 1}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = load_model("paper-health")
    tv = AnalyticTVMS(3, 3e8, 3.5e8, amp_sun_planet=0.2, amp_ring_planet=0.1, phase_ring_planet=[0.5] * 3)
    plan = build_planetary(spec, tvms=tv)
    assert plan.switching.names == ("sp1", "sp2", "sp3", "rp1", "rp2", "rp3")
    assert _mode_equality(plan, 3.0, rng) == {-1, 0, 1}
    # a smooth model has no switching surfaces
    assert build_planetary(spec, "smooth", tvms=tv).switching is None


def test_rhs_mode_branches_differ():
    """The equality above is no tautology: the wrong branch gives another field."""
    sysm = deadzone_oscillator()
    p = sysm.defaults
    x = np.array([1.7, 0.3])
    f = [np.asarray(sysm.switching.rhs_mode(0.3, x, p, np.zeros(0), m)).ravel()[1] for m in (1, 0, -1)]
    assert len(set(f)) == 3


# ---------------------------------------------------------------------------
# the exact dead-zone oracle: acceptance numbers
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", ORBIT_CASES)
def test_deadzone_orbits_against_exact_oracle(dzsys, name):
    case = dz.CASES[name]
    q = case["params"]
    ex = dz.periodic_orbit(case["x_guess"], q, k=case["k"])
    orb = solve_collocation(dzsys, _p(dzsys, q), periods=case["k"], x0=case["x_guess"], integrator=SEED)
    assert orb.ok, orb.status
    assert np.max(np.abs(orb.x0 - ex["x0"])) < 1e-8
    mu_ex = sort_multipliers(ex["multipliers"])
    assert np.max(np.abs(orb.multipliers - mu_ex)) < 1e-6
    assert orb.stable == case["stable"]
    assert len(orb.extra["events"]) == len(ex["events"])
    # exact extrema of the piecewise polynomial (interior accuracy O(h^(d+1)))
    assert abs(orb.extrema["x"][0] - ex["x_min"]) < 1e-8 and abs(orb.extrema["x"][1] - ex["x_max"]) < 1e-8
    # accuracy estimate (refined mesh) is honest: it bounds the true error within x10
    err = np.max(np.abs(orb.x0 - ex["x0"]))
    assert orb.accuracy < 1e-8 and err < 10 * orb.accuracy + 1e-12
    # Liouville: det M = exp(-2 zeta k T)
    assert orb.liouville_defect < 1e-8
    # Poincare points lie on the exact orbit
    x = ex["x0"]
    for j in range(case["k"]):
        assert np.max(np.abs(orb.points[j] - x)) < 1e-8
        x = dz.period_map(x, q, 1)[0] if isinstance(dz.period_map(x, q, 1), tuple) else dz.period_map(x, q, 1)


def test_contact_statistics_double_sided(dzsys):
    case = dz.CASES["double_sided_p1"]
    orb = solve_collocation(dzsys, _p(dzsys, case["params"]), periods=1, x0=case["x_guess"], integrator=SEED,
                            settings=FAST)
    c = orb.contact["x"]
    assert c["touches_back"] and c["loses_contact"] and c["changes"] == 4
    assert abs(c["drive"] + c["separated"] + c["back"] - 1) < 1e-12
    assert min(c["drive"], c["separated"], c["back"]) > 0.05
    sig = orb.extra["signature"]
    assert [b["kind"] for b in sig["boundaries"]].count("event") == 4
    # the regions in time order are the oracle's signature
    ex = dz.periodic_orbit(case["x_guess"], case["params"])
    modes = [m[0] for m in sig["modes"]]
    assert modes == ex["signature"]


def test_dense_output_on_exact_flow(dzsys):
    case = dz.CASES["single_sided_p1"]
    q = case["params"]
    orb = solve_collocation(dzsys, _p(dzsys, q), periods=1, x0=case["x_guess"], integrator=SEED, settings=FAST)
    tau, X = orb.dense(50)
    assert tau[0] == 0.0 and np.allclose(X[0], X[-1], atol=1e-14)
    ref = np.array([np.asarray(dz.flow(orb.x0, 0.0, t, q)[0] if isinstance(dz.flow(orb.x0, 0.0, t, q), tuple)
                               else dz.flow(orb.x0, 0.0, t, q)).ravel()[:2] for t in tau[1:-1:7]])
    assert np.max(np.abs(X[1:-1:7] - ref)) < 1e-8


# ---------------------------------------------------------------------------
# why the design matters: convergence order with and without event boundaries
# ---------------------------------------------------------------------------

def _errors(sysm, p, case, degree, events, meshes):
    ex = dz.periodic_orbit(case["x_guess"], case["params"])
    out = []
    for n in meshes:
        # equal intervals: the order with and without event boundaries (the adaptive
        # mesh recovers much of the order lost at the kinks by itself)
        st = Collocation(degree=degree, intervals_per_period=n, events=events, estimate_accuracy=False,
                         adaptive_mesh=False)
        o = solve_collocation(sysm, p, periods=1, x0=case["x_guess"], integrator=SEED, settings=st)
        assert o.ok, o.status
        out.append(np.max(np.abs(o.x0 - ex["x0"])))
    return np.array(out)


def test_convergence_order_events_vs_uniform(dzsys):
    case = dz.CASES["double_sided_p1"]
    p = _p(dzsys, case["params"])
    meshes = (16, 32, 64)
    e_ev = _errors(dzsys, p, case, 2, True, meshes)
    e_un = _errors(dzsys, p, case, 2, False, meshes)
    order_ev = np.log2(e_ev[0] / e_ev[-1]) / 2
    order_un = np.log2(e_un[0] / e_un[-1]) / 2
    # Gauss-Legendre d = 2: order 2d = 4 with segment boundaries on the switchings
    assert order_ev > 3.3, e_ev
    # on a uniform mesh the kink of x''' inside intervals costs the order (measured ~1-2)
    assert order_un < 2.5, e_un
    assert e_un[-1] > 100 * e_ev[-1]


def test_radau_scheme(dzsys):
    case = dz.CASES["unstable_p1"]
    ex = dz.periodic_orbit(case["x_guess"], case["params"])
    st = Collocation(scheme="radau", degree=5, estimate_accuracy=False)
    orb = solve_collocation(dzsys, _p(dzsys, case["params"]), periods=1, x0=case["x_guess"], integrator=SEED,
                            settings=st)
    assert orb.ok and np.max(np.abs(orb.x0 - ex["x0"])) < 1e-8
    assert np.max(np.abs(orb.multipliers - sort_multipliers(ex["multipliers"]))) < 1e-6


def test_tableau_orders():
    """Gauss collocation with d points is the (d, d) Pade approximant of exp on x' = x: order 2d.

    The oracle is exact (the closed-form Pade coefficients), so the tolerance is round-off only: the
    d x d collocation solve and the quadrature sum, a few ulp times the size of the values (<= e)."""
    from math import factorial
    for d in (1, 2, 3, 4):
        tab = tableau(d, "legendre")
        coef = [factorial(2 * d - j) * factorial(d) / (factorial(2 * d) * factorial(j) * factorial(d - j))
                for j in range(d + 1)]
        for h in (1.0, 0.5, 0.25, 0.1):
            # linear collocation system for x' = x on [0, h], x(0) = 1
            A = tab.C[:, 1:] - h * np.eye(d)
            xc = np.linalg.solve(A, -tab.C[:, 0])
            num = sum(c * h ** j for j, c in enumerate(coef))
            den = sum(c * (-h) ** j for j, c in enumerate(coef))
            assert abs(tab.D[0] + tab.D[1:] @ xc - num / den) < 64 * d * np.finfo(float).eps * np.exp(h)
        # and the Pade error is h^(2d+1) (mpmath, 30 digits): not h^(d+1), as plain interpolation would give
        import mpmath
        with mpmath.workdps(30):
            mc = [mpmath.mpf(factorial(2 * d - j) * factorial(d)) / (factorial(2 * d) * factorial(j) * factorial(d - j))
                  for j in range(d + 1)]
            err = [abs(mpmath.exp(h) - sum(c * h ** j for j, c in enumerate(mc))
                       / sum(c * (-h) ** j for j, c in enumerate(mc))) for h in (mpmath.mpf(1) / 50, mpmath.mpf(1) / 100)]
            assert abs(float(mpmath.log(err[0] / err[1], 2)) - (2 * d + 1)) < 0.05
    assert abs(tableau(3, "radau").c[-1] - 1.0) < 1e-14
    assert abs(tableau(4).weights.sum() - 1.0) < 1e-14


# ---------------------------------------------------------------------------
# saltation = identity, monodromy against finite differences of the exact flow
# ---------------------------------------------------------------------------

def _exact_map(x, q, k):
    r = dz.period_map(np.asarray(x, dtype=float), q, k)
    return np.asarray(r[0] if isinstance(r, tuple) else r, dtype=float).ravel()[:2]


def test_saltation_is_identity(dzsys):
    case = dz.CASES["double_sided_p1"]
    q = case["params"]
    orb = solve_collocation(dzsys, _p(dzsys, q), periods=1, x0=case["x_guess"], integrator=SEED, settings=FAST)
    chk = saltation_defects(orb)
    assert chk["jump"] < 1e-10          # the two branches agree on the switching surface
    assert chk["saltation"] < 1e-9      # S = I + (f+ - f-) n^T / (n^T f-) = I
    assert chk["frozen"] < 1e-8         # event-time sensitivities contribute nothing
    # the monodromy (no saltation term anywhere) against central differences of the exact flow
    h = 1e-6
    M_fd = np.column_stack([(_exact_map(orb.x0 + h * e, q, 1) - _exact_map(orb.x0 - h * e, q, 1)) / (2 * h)
                            for e in np.eye(2)])
    assert np.max(np.abs(orb.monodromy - M_fd)) < 1e-6


def test_saltation_check_can_fail():
    """A jump of the field at a switching gives a saltation != I: the check sees it."""
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 2)
    t = ca.SX.sym("tau")
    m = ca.SX.sym("m", 1)
    # a friction-like law whose branches differ by a constant on the surface x = +-b
    f_exact = ca.if_else(x[0] > p[1], x[0] - p[1] + 0.5, ca.if_else(x[0] < -p[1], x[0] + p[1] - 0.5, 0))
    f_mode = m[0] * m[0] * x[0] - m[0] * p[1] + 0.5 * m[0]
    rhs = ca.vertcat(x[1], -0.1 * x[1] - f_exact + 0.3 * ca.cos(p[0] * t))
    from casgear.model.system import Switching, System

    sysm = System.from_ode("jump", x, rhs, p=p, tau=t, params=("omega", "b"), defaults=[0.8, 0.5],
                           period=2 * ca.pi / p[0])
    s0 = ca.SX(0, 1)
    args = [t, x, p, s0]
    sw = Switching(("x",), ca.Function("d", args, [x[0]]), ca.Function("b", [p], [p[1]]),
                   ca.Function("fm", args + [m], [ca.vertcat(x[1], -0.1 * x[1] - f_mode + 0.3 * ca.cos(p[0] * t))]))
    sysm = dataclasses.replace(sysm, switching=sw)
    orb = solve_collocation(sysm, None, periods=1, x0=[1.0, 0.0], integrator=SEED,
                            settings=dataclasses.replace(FAST, max_resegment=1))
    if orb.ok and orb.extra["events"]:
        chk = saltation_defects(orb)
        assert chk["jump"] > 0.1 and chk["saltation"] > 1e-3 and chk["frozen"] > 1e-3


# ---------------------------------------------------------------------------
# re-segmentation (grazing) and statuses
# ---------------------------------------------------------------------------

def test_resegmentation_across_grazing(dzsys):
    q = dict(dz.CASES["grazing"]["params"])
    om_g = dz.CASES["grazing"]["omegas"][0]
    q_above = {**q, "Omega": om_g + 0.05}   # permanent contact
    x_above = dz.permanent_contact_orbit(q_above)
    o1 = solve_collocation(dzsys, _p(dzsys, q_above), periods=1, x0=x_above, integrator=SEED, settings=FAST)
    assert o1.ok and not o1.extra["events"] and not o1.contact["x"]["loses_contact"]
    q_below = {**q, "Omega": om_g - 0.02}   # past the grazing: contact is lost briefly each period
    o2 = solve_collocation(dzsys, _p(dzsys, q_below), periods=1, guess=o1, settings=FAST)
    assert o2.ok, o2.status
    assert o2.extra["resegmentations"] >= 1 and len(o2.extra["events"]) == 2
    ex = dz.periodic_orbit(o2.x0, q_below)
    assert np.max(np.abs(o2.x0 - ex["x0"])) < 1e-8
    # resegment() on the new orbit finds the same signature again
    assert resegment(o2).same_pattern(o2.extra["signature_object"])


def test_status_not_converged_and_input_errors(dzsys):
    case = dz.CASES["stable_p4"]
    p = _p(dzsys, case["params"])
    orb = solve_collocation(dzsys, p, periods=4, x0=np.array(case["x_guess"]) + 0.05, integrator=SEED,
                            settings=Collocation(max_iter=1, estimate_accuracy=False, refine_guess=False))
    assert orb.status == "not-converged" and orb.status.message
    with pytest.raises(InputError):
        solve_collocation(van_der_pol(), None, periods=1, x0=[2.0, 0.0], autonomous=True)
    with pytest.raises(InputError):
        Collocation(scheme="lobatto")


# ---------------------------------------------------------------------------
# smooth systems against shooting, autonomous orbit
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("make,x0", [(lambda: duffing(alpha=1.0, beta=0.1), [0.5, 0.0]), (lambda: mathieu(delta=0.4, epsilon=0.2, zeta=0.05),
                                                            [0.0, 0.0])])
def test_smooth_against_shooting(make, x0):
    from casgear.orbits.find import find_orbit

    sysm = make()
    col = solve_collocation(sysm, None, periods=1, x0=x0, integrator=SEED)
    sh = find_orbit(sysm, None, x0=x0, method="shooting", integrator=RK4(steps_per_period=1024, compiled=False))
    assert col.ok and sh.ok
    assert np.max(np.abs(col.x0 - sh.x0)) < 1e-8
    assert np.max(np.abs(col.multipliers - sh.multipliers)) < 1e-8
    assert col.accuracy < 1e-10 and col.liouville_defect < 1e-9


def test_van_der_pol_period():
    orb = solve_collocation(van_der_pol(), None, periods=1, x0=[2.0, 0.0], autonomous=True, period_guess=6.6,
                            integrator=SEED)
    assert orb.ok, orb.status
    assert abs(orb.period - 6.663286859323130) < 1e-8
    assert abs(orb.multipliers[orb.trivial_index] - 1.0) < 1e-8
    assert orb.stable


# ---------------------------------------------------------------------------
# jumps of the excitation (table) and a dead zone: both kinds of event
# ---------------------------------------------------------------------------

def _table_flow(sysm, p, x0, k):
    """Reference: DOP853 (rtol 1e-13) restarted at every table knot, on the
    numpy form of the equation (the dead zone's kink in the third derivative
    is crossed by the adaptive steps); shares no code with the collocation."""
    from scipy.integrate import solve_ivp

    om, ze, b, F, ea = (float(v) for v in p)
    T = 2 * np.pi / om
    ev = sysm.excitation.evaluate
    cuts = np.unique(np.concatenate([ev.knots() + c for c in range(0, k, sysm.period_cycles)] + [[k]])) * T

    def f(t, y, at):
        kk, _, sn = _piece(ev, t / T, at)
        d = y[0] - ea * sn
        fb = d - b if d > b else (d + b if d < -b else 0.0)
        return [y[1], -2 * ze * y[1] - kk * fb + F]

    x = np.asarray(x0, dtype=float)
    for a, c in zip(cuts[:-1], cuts[1:]):
        x = solve_ivp(f, (a, c), x, method="DOP853", rtol=1e-13, atol=1e-14, args=(0.5 * (a + c) / T,)).y[:, -1]
    return x


def _piece(ev, phi, at):
    """The table's linear piece containing phase ``at``, evaluated at ``phi``."""
    m = ev.values.shape[1]
    P = ev.period_cycles
    i = int(np.floor(np.mod(at, P) * m / P)) % m
    w = (phi - (np.floor(at / P) * P + i * P / m)) * m / P
    return ev.values[:, i] * (1 - w) + ev.values[:, (i + 1) % m] * w


def test_table_oscillator_jumps_and_dead_zone():
    sysm = table_oscillator(period_cycles=3, points_per_cycle=16, omega=1.2, backlash=0.5, ste=0.5, load=0.2)
    p = sysm.defaults
    from casgear.solve.simulation import solver_for

    pm = solver_for(sysm, SEED)
    x = pm.advance([1.0, 0.0], p, 300)[-1]
    orb = solve_collocation(sysm, p, periods=3, x0=x, integrator=pm)
    assert orb.ok, orb.status
    assert len(orb.extra["events"]) >= 4, "expected contact changes"
    x3 = _table_flow(sysm, p, orb.x0, 3)
    assert np.max(np.abs(x3 - orb.x0)) < 1e-8
    assert orb.accuracy < 1e-8
    # a uniform mesh, blind to both kinds of event, is far off
    un = solve_collocation(sysm, p, periods=3, x0=x, integrator=pm,
                           settings=Collocation(events=False, estimate_accuracy=False, adaptive_mesh=False))
    assert un.ok and np.max(np.abs(un.x0 - orb.x0)) > 1e3 * max(orb.accuracy, 1e-13)


# ---------------------------------------------------------------------------
# Floquet product
# ---------------------------------------------------------------------------

def test_product_eigenvalues_small_multipliers():
    rng = np.random.default_rng(3)
    n, K = 4, 30
    D = np.diag([1.5, 0.5, 1e-3, 1e-6]) ** (1.0 / K)
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    F = [Q @ D @ Q.T for _ in range(K)]  # product Q diag(1.5, 0.5, 1e-3, 1e-6) Q^T
    mu = product_eigenvalues(F)
    assert np.allclose(np.abs(mu), [1.5, 0.5, 1e-3, 1e-6], rtol=1e-9)


# ---------------------------------------------------------------------------
# the gearbox
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def health():
    from casgear.model.planetary import build_planetary
    from casgear.spec import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_planetary(load_model("paper-health"))


@pytest.mark.slow
def test_gearbox_health_against_shooting(health):
    """Omega = 0.5, b = 2: collocation is the ODE's orbit; shooting on the RK4
    map (aligned grid) converges to it as S grows, fourth order."""
    from casgear.orbits.find import find_orbit
    from casgear.solve.simulation import solver_for, static_state

    p = health.p(omega=0.5, backlash=2.0)
    pm = solver_for(health, RK4(steps_per_period=256))
    x = pm.advance(static_state(health, p), p, 300)[-1]
    col = solve_collocation(health, p, periods=1, x0=x, integrator=pm)
    assert col.ok, col.status
    assert col.accuracy < 1e-8 and col.liouville_defect < 1e-8
    assert col.stable and col.contact["rp1"]["loses_contact"] and not col.contact["sp1"]["loses_contact"]
    diffs, mdiffs = [], []
    for S in (128, 512):
        sh = find_orbit(health, p, x0=col.x0, method="shooting",
                        integrator=RK4(steps_per_period=S, grid="aligned", compiled=False))
        assert sh.ok, sh.status
        diffs.append(np.max(np.abs(sh.x0 - col.x0)))
        mdiffs.append(np.max(np.abs(sh.multipliers - col.multipliers)))
    # 4x the steps: the RK4 map converges to the collocated orbit (order ~2.5, not 4: the
    # ring meshes' contact changes fall inside RK4 steps, a kink in the third derivative)
    assert diffs[1] < diffs[0] / 8
    assert diffs[1] < 1e-6
    # the RK4 map's monodromy is only ~first order across a contact change inside a
    # step (measured 6e-3, 2.4e-4, 1.2e-4 at S = 128, 512, 2048); collocation's is the
    # flow's (its refined mesh agrees to 1e-10, and on the exact oracle to 1e-12)
    assert mdiffs[1] < mdiffs[0] and mdiffs[1] < 1e-3
    assert np.max(np.abs(col.extra["refined_multipliers"] - col.multipliers)) < 1e-8


@pytest.mark.slow
def test_gearbox_fault_period_orbit():
    """The chipped sun's 18-period orbit (Omega = 0.5, b = 2) against shooting."""
    from casgear.model.planetary import build_planetary
    from casgear.orbits.find import find_orbit
    from casgear.solve.simulation import solver_for, static_state
    from casgear.spec import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fault = build_planetary(load_model("paper-fault"))
    p = fault.p(omega=0.5, backlash=2.0)
    pm = solver_for(fault, RK4(steps_per_period=256))
    x = pm.advance(static_state(fault, p), p, 18 * 30)[-1]
    col = solve_collocation(fault, p, periods=18, x0=x, integrator=pm)
    assert col.ok, col.status
    assert col.points.shape == (18, fault.nx) and col.accuracy < 1e-7
    sh = find_orbit(fault, p, x0=col.x0, periods=18, method="shooting",
                    integrator=RK4(steps_per_period=512, grid="aligned"))
    assert sh.ok and np.max(np.abs(sh.x0 - col.x0)) < 1e-6
    assert np.max(np.abs(sh.multipliers - col.multipliers)) < 1e-6


# ---------------------------------------------------------------------------
# the adaptive mesh (issue 17.3)
# ---------------------------------------------------------------------------
def test_adaptive_mesh_van_der_pol_relaxation_period():
    """Van der Pol at mu = 5 (a relaxation oscillation: fast jumps, slow drifts).
    The reference period: DOP853 at rtol 1e-13 from the orbit's start (on the
    strongly attracting cycle), between two upward zero crossings of x.  The
    adaptive mesh of 64 intervals reaches what 64 equal ones miss by five orders
    (measured 6.5e-10 against 1.4e-4); the refined-mesh estimate (twice the
    intervals, superconvergent order 2d = 8 at the mesh points: the coarse error
    is the difference to within a factor 1 + 2^-8; 10 % allowed for a refined
    mesh that is not exactly half as wide) bounds the error, with the
    reference's own ~1e-12."""
    from casgear.orbits.coll_problem import equidistributed_mesh

    mu = 5.0
    sysm = van_der_pol(mu=mu)

    def ref_period(x0, T):
        return van_der_pol_period(mu, x0, T)   # DOP853 at rtol 1e-13 (tests/oracles/smooth.py)

    ad = find_orbit(sysm, method=Collocation(), estimate_accuracy=True)
    un = find_orbit(sysm, method=Collocation(adaptive_mesh=False), estimate_accuracy=True)
    assert ad.ok and un.ok
    ref = ref_period(ad.x0, ad.period)
    err_ad, err_un = abs(ad.period - ref), abs(un.period - ref)
    assert err_ad <= 1e-9 * ref, (ad.period, ref)
    assert err_un > 100 * err_ad
    assert err_ad <= 1.1 * ad.extra["period_accuracy"] + 1e-11 * ref
    # the solved mesh is equidistributed (ratio near 1), the uniform one far from it;
    # the number of intervals and the segment boundaries are kept
    prob, X, tb = ad.extra["_problem"], ad.extra["_X"], ad.extra["_tb"]
    assert prob.M == 64
    assert equidistributed_mesh(prob, X, tb, 64)[1] < 1.5
    uprob = un.extra["_problem"]
    assert equidistributed_mesh(uprob, un.extra["_X"], un.extra["_tb"], 64)[1] > 3


def test_equidistributed_mesh_keeps_segments_and_counts():
    """The dead-zone orbit's segments (between events) keep their boundaries; the
    intervals in all stay the requested number, at least one per segment; the
    fractions run from 0 to 1, increasing."""
    from casgear.orbits.coll_problem import equidistributed_mesh

    case = dz.CASES["double_sided_p1"]
    sysm = deadzone_oscillator()
    orb = solve_collocation(sysm, _p(sysm, case["params"]), periods=1, x0=case["x_guess"], integrator=SEED,
                            settings=Collocation(estimate_accuracy=False))
    prob, X, tb = orb.extra["_problem"], orb.extra["_X"], orb.extra["_tb"]
    for n in (prob.nb - 1, 40, 64, 200):
        mesh, ratio = equidistributed_mesh(prob, X, tb, n)
        assert len(mesh) == prob.nb - 1
        assert sum(m.size - 1 for m in mesh) == n
        for m in mesh:
            assert m[0] == 0.0 and m[-1] == 1.0 and np.all(np.diff(m) > 0)
    ex = dz.periodic_orbit(case["x_guess"], case["params"])
    assert np.max(np.abs(orb.x0 - ex["x0"])) < 1e-10


# ---------------------------------------------------------------------------
# the fused (compiled) linearisation against the numpy condensation (issue 17.5)
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["forced", "events"])
def test_one_call_back_substitution_and_one_segment_chain_match(dzsys, which):
    """The fused back-substitution as one call (``Problem.back``: the segments'
    vectors spread over their intervals by a one-hot product inside the call)
    against the per-interval packing (``Problem._back_intervals``), and the
    one-segment chain written out (``_chain_one``) against the general segment
    loop (``_chain_segments``): the same floating-point operations on the same
    numbers (products with 1, sums with exact zeros), so the bound is 0; a
    wrong segment, column or sign gives O(1)."""
    from casgear.orbits.collocation import CollocationMethod

    if which == "forced":
        system = duffing(delta=0.05, alpha=1.0, beta=0.1, gamma=0.18, omega=1.2)
        # 44 intervals: not a multiple of the chunk (padded columns)
        orb = find_orbit(system, system.p(omega=1.2),
                         method=Collocation(intervals_per_period=44, estimate_accuracy=False))
        par = "omega"
    else:
        case = dz.CASES["double_sided_p1"]
        orb = solve_collocation(dzsys, _p(dzsys, case["params"]), x0=case["x_guess"], integrator=SEED,
                                settings=Collocation(intervals_per_period=60, estimate_accuracy=False))
        system, par = dzsys, "omega"
    assert orb.ok
    m = CollocationMethod(system, orb.p, index=list(system.params).index(par), settings=orb.settings)
    ctx, w = m.start(orb)
    assert ctx.linearisation_functions() is not None and ctx.M % 8 != 0
    assert (ctx.nb == 2 and ctx.E == 0) if which == "forced" else ctx.E == 4
    w = w * (1 + 1e-6 * np.sin(np.arange(w.size)))       # off the solution: the residual columns matter
    lam = float(orb.p[m.index]) * (1 + 1e-7)
    prob = m.problem_at(ctx, lam)
    lr = (m._e, m.dT(prob.p))
    ev = prob.evaluate(w, lam=lr)
    gl = m._lam_events(prob, ev)
    ch = prob.chain(ev, None, gl, lr[1])
    z = np.cos(np.arange(ch.nz))
    for res in (True, False):
        dw = prob.back(ch, z, res)
        dXs, tb_d = ch.Pseg @ z + (ch.qseg if res else 0.0), ch.tP @ z + (ch.tq if res else 0.0)
        ref = prob._back_intervals(ch, dXs, tb_d, float(z[ch.i_l]), res)
        assert np.array_equal(dw[:ref.size], ref.ravel())
        assert np.array_equal(dw[ref.size:], tb_d[prob.ev_b])
    if which == "forced":
        loop = prob._chain_segments(ev, ev["prefix"], ev["segp"], ev["Y"], gl, lr[1], cache=False)
        for key in ("P", "q", "Pseg", "qseg", "tP", "tq"):
            assert np.array_equal(getattr(ch, key), getattr(loop, key)), key
        for res in (True, False):
            assert np.array_equal(prob.back(ch, z, res), prob.back(loop, z, res))


@pytest.mark.parametrize("which", ["events", "autonomous"])
def test_fused_linearisation_matches_the_numpy_condensation(dzsys, which):
    """Both paths compute the same condensed system; they differ only by the
    elimination order inside an interval block (static pivots against LAPACK's
    partial pivoting), so by round-off times the blocks' condition (~1e2 here):
    1e-11 relative is a bound with margin, a wrong sign or column gives O(1)."""
    import copy

    from casgear.orbits.collocation import CollocationMethod

    if which == "events":
        case = dz.CASES["double_sided_p1"]
        # 60 intervals over 5 segments: not a multiple of the chunk, segment starts inside chunks
        settings = Collocation(intervals_per_period=60, estimate_accuracy=False)
        orb = solve_collocation(dzsys, _p(dzsys, case["params"]), x0=case["x_guess"], integrator=SEED,
                                settings=settings)
        assert orb.ok and len(orb.extra["events"]) == 4
        system, par = dzsys, "omega"
    else:
        system = van_der_pol(mu=2.0)
        orb = find_orbit(system, x0=[2.0, 0.0], period_guess=7.6,
                         method=Collocation(intervals_per_period=44, estimate_accuracy=False))
        assert orb.ok
        par = "mu"
    m = CollocationMethod(system, orb.p, index=list(system.params).index(par), autonomous=orb.autonomous,
                          settings=orb.settings)
    ctx, w = m.start(orb)
    assert ctx.linearisation_functions() is not None and ctx.M % 8 != 0
    w = w * (1 + 1e-6 * np.sin(np.arange(w.size)))       # off the solution: the residual columns matter
    lam = float(orb.p[m.index])
    plain = copy.copy(ctx)
    plain.fused = False
    a, b = m.linearize(ctx, w, lam), m.linearize(plain, w, lam)
    assert "segp" in a.ev and "segp" not in b.ev
    for name in ("A", "b", "q"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.max(np.abs(x - y)) <= 1e-11 * (1 + np.max(np.abs(y))), name
    assert np.max(np.abs(a.F - b.F)) <= 1e-13 * a.xscale
    cx = np.ones(system.nx)
    for res in (True, False):
        z = np.cos(np.arange(a.ch.nz))
        da, db = ctx.back(a.ch, z, res), plain.back(b.ch, z, res)
        assert np.max(np.abs(da - db)) <= 1e-11 * np.max(np.abs(db))
    (d1, l1), (d2, l2) = a.solve(cx, 0.3, 0.1), b.solve(cx, 0.3, 0.1)
    assert np.max(np.abs(d1 - d2)) <= 1e-11 * np.max(np.abs(d2)) and abs(l1 - l2) <= 1e-11 * abs(l2)
    assert np.max(np.abs(a.multipliers() - b.multipliers())) <= 1e-11


# ---------------------------------------------------------------------------
# an accuracy target instead of an interval count (issue 17.3)
# ---------------------------------------------------------------------------
def test_accuracy_target_grows_the_mesh_until_the_estimate_meets_it():
    from casgear.orbits import continuation

    mu = 2.0
    sysm = van_der_pol(mu=mu)
    coarse = find_orbit(sysm, method=Collocation(intervals_per_period=8))
    assert coarse.ok and coarse.accuracy > 1e-7            # 8 intervals are far from the target
    orb = find_orbit(sysm, method=Collocation(intervals_per_period=8, accuracy=1e-10))
    assert orb.ok
    rec = orb.extra["accuracy_target"]
    assert rec["met"] and rec["rounds"] >= 1 and rec["intervals_first"] == 8
    assert orb.accuracy <= 1e-10
    n = orb.settings.intervals_per_period
    assert n > 8 and orb.extra["intervals"] == n == rec["intervals"]
    # the estimate is honest: the period against DOP853 (rtol 1e-13) from the orbit's own start
    ref = van_der_pol_period(mu, orb.x0, orb.period)
    assert abs(orb.period - ref) <= 1e-9 * ref
    assert abs(orb.period - ref) <= 1.1 * orb.extra["period_accuracy"] + 1e-11 * ref
    # a continuation from it keeps the mesh size the target asked for
    br = continuation(orb, "mu", (2.0, 2.1))
    assert br.ok and all(q.extra["intervals"] == n for q in br.points)


def test_accuracy_target_is_validated():
    for bad in (0.0, -1e-9, float("nan"), "1e-9x"):
        with pytest.raises(InputError, match="accuracy"):
            Collocation(accuracy=bad)
    assert Collocation().accuracy is None and Collocation(accuracy=1e-9).accuracy == 1e-9


def test_the_accuracy_estimate_follows_the_methods_flag_unless_find_orbit_says(dzsys):
    """One concept, one answer: ``find_orbit(estimate_accuracy=None)`` (default) takes
    ``Collocation(estimate_accuracy=...)``; an explicit True / False overrides it.  An estimate
    is the max-norm change of x0 on the mesh refined twice (finite, and at this mesh far below the
    orbit's size); none is NaN."""
    q = dz.CASES["hysteresis_small"]
    p = _p(dzsys, q["params"])
    kw = dict(x0=q["x_guess"], integrator=SEED, checks=False)
    off = find_orbit(dzsys, p, method=FAST, **kw)
    on = find_orbit(dzsys, p, method=Collocation(), **kw)
    forced = find_orbit(dzsys, p, method=FAST, estimate_accuracy=True, **kw)
    skipped = find_orbit(dzsys, p, method=Collocation(), estimate_accuracy=False, **kw)
    assert off.ok and on.ok and forced.ok and skipped.ok
    assert np.isnan(off.accuracy) and np.isnan(skipped.accuracy)
    assert 0 <= on.accuracy < 1e-6 and on.accuracy == forced.accuracy
    np.testing.assert_array_equal(off.x0, on.x0)
