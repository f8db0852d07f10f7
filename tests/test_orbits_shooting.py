"""Shooting and multiple shooting (casgear.orbits.find_orbit) against exact or
independent results; the parameter tangent of the RK4 map."""
import dataclasses
import json
import warnings

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sl
from scipy.integrate import solve_ivp

from casgear.errors import InputError
from casgear.model.examples import deadzone_oscillator, mathieu, van_der_pol
from casgear.orbits import (MultipleShooting, Shooting, find_orbit, is_autonomous, seed_from_solution,
                            seed_from_static, seed_from_sweep)
from casgear.solve import RK4, period_map, simulate
from casgear.solve.examples import forced_oscillator, forced_oscillator_exact, table_oscillator
from tests.oracles import deadzone as dz_oracle

INTERP = dict(compiled=False)  # small systems: the interpreted map, no compile in the test run


def _rk4_poly(Z):
    I = np.eye(Z.shape[0])
    return I + Z + Z @ Z / 2 + Z @ Z @ Z / 6 + Z @ Z @ Z @ Z / 24


# --------------------------------------------------------------------------
# forced linear oscillator: closed form
# --------------------------------------------------------------------------
def test_forced_linear_oscillator_orbit_and_multipliers():
    sysm = forced_oscillator(forcing="excitation")
    p = sysm.defaults
    om, ze, w, F = p
    S = 64
    o = find_orbit(sysm, p, x0=[0.0, 0.0], integrator=RK4(steps_per_period=S, **INTERP))
    assert o.ok and o.iterations <= 2 and o.method == "shooting"
    # the exact periodic solution A cos(om t) + B sin(om t) at t = 0
    H = F / (w ** 2 - om ** 2 + 2j * ze * w * om)
    x_exact = np.array([H.real, -H.imag * om])
    err = np.max(np.abs(o.x0 - x_exact))
    assert err < 1e-5
    # the accuracy estimate (orbit at 2S) within 16/15 of the true error, asymptotically
    assert 0.7 < o.accuracy / err < 1.3
    # the RK4 map's own multipliers: eigenvalues of R(hA)^S, to 1e-12
    A = np.array([[0, 1], [-w ** 2, -2 * ze * w]])
    T = 2 * np.pi / om
    R = np.linalg.matrix_power(_rk4_poly(A * T / S), S)
    mu_rk4 = np.sort_complex(np.linalg.eigvals(R))
    np.testing.assert_allclose(np.sort_complex(o.multipliers), mu_rk4, rtol=1e-12, atol=1e-14)
    # the ODE's multipliers exp(eig(A) T), up to the RK4 error
    mu_ode = np.sort_complex(np.linalg.eigvals(sl.expm(A * T)))
    np.testing.assert_allclose(np.sort_complex(o.multipliers), mu_ode, atol=1e-4)
    assert o.stable and o.instability == "none"
    # Liouville: det R^S against exp(T tr A) = the RK4 determinant error, small here
    assert o.liouville_defect < 1e-4
    np.testing.assert_allclose(o.extra["trace_integral"], -2 * ze * w * T, rtol=1e-12)
    # points, dense, frame
    assert o.points.shape == (1, 2)
    tau, X = o.dense()
    np.testing.assert_allclose(X[-1], X[0], atol=1e-12)
    np.testing.assert_allclose(X, forced_oscillator_exact(tau, x_exact, p), atol=2e-5)
    # extrema over the whole orbit (continuous time): x amplitude |H|
    lo, hi = o.extrema["x"]
    assert abs(hi - abs(H)) < 1e-5 and abs(lo + abs(H)) < 1e-5
    assert abs(X[:, 0].max() - abs(H)) > 5 * abs(hi - abs(H))  # the step points alone miss the peak by more
    df = o.frame()
    assert list(df.columns[:5]) == ["j", "cycle", "tau", "x", "v"]


def test_multiple_shooting_agrees_with_shooting_and_segments():
    sysm = table_oscillator(period_cycles=3)
    p = sysm.p(omega=0.8)
    integ = RK4(steps_per_period=64, **INTERP)
    sol = simulate(sysm, p, transient=300, samples=3, integrator=integ)
    seed = seed_from_solution(sol)
    o = find_orbit(sysm, periods=3, method="shooting", **seed)
    m1 = find_orbit(sysm, periods=3, method="multiple-shooting", **seed)
    m2 = find_orbit(sysm, periods=3, method=MultipleShooting(segments_per_period=4), estimate_accuracy=False, **seed)
    assert o.ok and m1.ok and m2.ok
    for m in (m1, m2):
        np.testing.assert_allclose(m.x0, o.x0, rtol=0, atol=1e-11)
        np.testing.assert_allclose(m.points, o.points, atol=1e-11)
        np.testing.assert_allclose(m.multipliers, o.multipliers, rtol=1e-7, atol=1e-12)
    assert m2.extra["segments"] == 12 and m1.extra["segments"] == 3
    # the orbit is the attractor the simulation converged to (the same discrete map)
    np.testing.assert_allclose(o.x0, sol.x_final, atol=1e-10)
    assert o.points.shape == (3, 2)
    assert np.allclose(o.frame()["cycle"], o.cycle0 + np.arange(3))


# --------------------------------------------------------------------------
# parameter tangent of the RK4 map
# --------------------------------------------------------------------------
@pytest.mark.parametrize("make", [lambda: forced_oscillator(forcing="excitation"),
                                  lambda: forced_oscillator(forcing="tau"),
                                  lambda: table_oscillator(period_cycles=3)])
def test_parameter_tangent_equals_finite_differences(make):
    sysm = make()
    pm = period_map(sysm, RK4(steps_per_period=48, **INTERP))
    p = sysm.defaults.copy()
    x0 = np.array([0.9, -0.3])
    x1, A, B = pm.advance_tangent_p(x0, p, cycle0=1)
    np.testing.assert_allclose(x1, pm.advance(x0, p, 1, cycle0=1)[0], atol=1e-14)
    _, M = pm.advance_tangent(x0, np.eye(2), p, cycle0=1)
    np.testing.assert_allclose(A, M, rtol=1e-13, atol=1e-14)
    for j in range(sysm.n_params):
        e = 1e-6 * max(1.0, abs(p[j]))
        pp, pm_ = p.copy(), p.copy()
        pp[j] += e
        pm_[j] -= e
        fd = (pm.advance(x0, pp, 1, cycle0=1)[0] - pm.advance(x0, pm_, 1, cycle0=1)[0]) / (2 * e)
        np.testing.assert_allclose(B[:, j], fd, rtol=1e-6, atol=1e-7, err_msg=sysm.params[j])
    # chaining two periods with seeds = the two-period derivative
    x2, A2, B2 = pm.advance_tangent_p(x1, p, cycle0=2, A0=A, B0=B)
    e = 1e-6
    pp, pm_ = p.copy(), p.copy()
    pp[0] += e
    pm_[0] -= e
    fd = (pm.advance(x0, pp, 2, cycle0=1)[-1] - pm.advance(x0, pm_, 2, cycle0=1)[-1]) / (2 * e)
    np.testing.assert_allclose(B2[:, 0], fd, rtol=1e-6, atol=1e-7)


def test_parameter_tangent_against_closed_form_flow():
    """dP/dp of the RK4 map -> d/dp of the exact flow map
    ``x(T(p); x0, p)`` (T = 2 pi / omega included) as S grows (order 4)."""
    sysm = forced_oscillator(forcing="tau")
    p = sysm.defaults.copy()
    x0 = np.array([0.4, 0.2])

    def flow(pv):
        return forced_oscillator_exact(np.array([2 * np.pi / pv[0]]), x0, pv)[0]

    exact = np.column_stack([(flow(p + dp) - flow(p - dp)) / 2e-5 for dp in 1e-5 * np.eye(4)])
    errs = []
    for S in (64, 128):
        _, _, B = period_map(sysm, RK4(steps_per_period=S, **INTERP)).advance_tangent_p(x0, p)
        errs.append(np.max(np.abs(B - exact)))
    print(f"\n|dP/dp - exact|: {errs}")
    assert errs[1] < 1e-5 and 10 < errs[0] / errs[1] < 22


# --------------------------------------------------------------------------
# Mathieu: multipliers against DOP853
# --------------------------------------------------------------------------
@pytest.mark.parametrize("delta,epsilon,zeta", [(0.3, 0.1, 0.02), (0.25, 0.2, 0.01)])
def test_mathieu_multipliers_against_dop853(delta, epsilon, zeta):
    sysm = mathieu(delta=delta, epsilon=epsilon, zeta=zeta)
    p = sysm.defaults
    T = 2 * np.pi

    def f(t, y):
        Y = y.reshape(2, 2)
        Amat = np.array([[0, 1], [-(delta + epsilon * np.cos(t)), -2 * zeta]])
        return (Amat @ Y).ravel()

    ref = solve_ivp(f, (0, T), np.eye(2).ravel(), method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1].reshape(2, 2)
    mu_ref = np.sort_complex(np.linalg.eigvals(ref))
    errs = []
    for S in (128, 256):
        o = find_orbit(sysm, p, x0=[0.0, 0.0], integrator=RK4(steps_per_period=S, **INTERP), estimate_accuracy=False)
        assert o.ok and np.max(np.abs(o.x0)) < 1e-14  # the orbit of a linear homogeneous system
        errs.append(np.max(np.abs(np.sort_complex(o.multipliers) - mu_ref)))
    print(f"\nMathieu {delta, epsilon, zeta}: mu {mu_ref}, |mu_RK4 - mu_DOP853| S=128, 256: {errs}")
    assert errs[1] < 1e-8 and 12 < errs[0] / errs[1] < 20
    unstable = delta == 0.25  # inside the first tongue
    assert o.stable is (not unstable)
    if unstable:
        assert o.instability == "real-negative"  # the period-2 tongue: mu < -1


# --------------------------------------------------------------------------
# van der Pol: autonomous, unknown period, phase condition
# --------------------------------------------------------------------------
VDP_PERIOD = 6.663286859323130


@pytest.mark.slow
def test_van_der_pol_period():
    sysm = van_der_pol(mu=1.0)
    assert is_autonomous(sysm)
    errs = []
    for S in (256, 512, 1024):
        o = find_orbit(sysm, integrator=RK4(steps_per_period=S, **INTERP), estimate_accuracy=(S == 1024))
        assert o.ok and o.autonomous
        errs.append(abs(o.period - VDP_PERIOD))
    print(f"\nvan der Pol period errors S = 256, 512, 1024: {errs}")
    assert errs[-1] < 3e-9
    assert 12 < errs[0] / errs[1] < 20 and 12 < errs[1] / errs[2] < 20
    # the trivial multiplier, the other one exp(int tr J)
    assert abs(o.multipliers[o.trivial_index] - 1) < 1e-7
    assert o.stable and o.instability == "none"
    assert o.liouville_defect < 1e-7
    assert 0.7 < o.extra["period_accuracy"] / errs[-1] < 1.3  # |T(S) - T(2S)| estimates the error
    # the phase condition holds at the start
    pc = o.extra["phase_condition"]
    assert abs(np.dot(pc["normal"], o.x0 - np.asarray(pc["x_ref"]))) < 1e-12
    tau, X = o.dense()
    assert abs(tau[-1] - o.period) < 1e-12 and np.max(np.abs(X[-1] - X[0])) < 1e-10
    lo, hi = o.extrema["x"]
    assert abs(hi - 2.00861986087484) < 1e-6 and abs(lo + 2.00861986087484) < 1e-6  # amplitude at mu = 1


# --------------------------------------------------------------------------
# dead-zone oscillator: the exact orbit (closed-form piecewise-linear flow, tests/oracles/deadzone.py)
# --------------------------------------------------------------------------
def _deadzone_reference(p, guess):
    """The exact period-1 orbit: Newton on the closed-form map (residual < 1e-13, the oracle's own
    test), its switching times in [0, T) and T."""
    ze, Fm, Fa, w, b = p
    ref = dz_oracle.periodic_orbit(guess, dict(zeta=ze, F_m=Fm, F_a=Fa, Omega=w, b=b))
    assert ref["residual"] < 1e-12
    return ref["x0"], [e[0] for e in ref["events"]], ref["T"]


@pytest.fixture(scope="module")
def deadzone():
    sysm = deadzone_oscillator(omega=0.8, F_a=0.6, F_m=0.1, b=1.0, zeta=0.05)
    o = find_orbit(sysm, integrator=RK4(steps_per_period=512, **INTERP), estimate_accuracy=False)
    x_ref, events, T = _deadzone_reference(sysm.defaults, o.x0)
    return sysm, x_ref, events, T


@pytest.mark.slow
def test_deadzone_orbit_converges_to_the_exact_orbit(deadzone):
    sysm, x_ref, events, T = deadzone
    # the event-located map (the default) is fourth order: S from 64 (at 2048 the error, ~1e-13, is
    # below Newton's tolerance and the start x_ref is already converged)
    Ss = np.array([64, 128, 256, 512])
    errs = []
    for S in Ss:
        o = find_orbit(sysm, x0=x_ref, integrator=RK4(steps_per_period=int(S), **INTERP), estimate_accuracy=False)
        assert o.ok
        errs.append(np.max(np.abs(o.x0 - x_ref)))
    order = -np.polyfit(np.log(Ss), np.log(errs), 1)[0]
    print(f"\ndead zone: |x0 - exact| for S = {Ss.tolist()}: {errs}; fitted order {order:.2f}")
    assert order > 3.5 and errs[-1] < 1e-7


class _StandIn:
    """What the model layer's ``System.switching`` will provide (frozen
    object: names, deflection (tau, x, p, s) -> d, half_width p -> b)."""

    def __init__(self, sysm):
        tau, x = ca.SX.sym("tau"), ca.SX.sym("x", 2)
        p, s = ca.SX.sym("p", 5), ca.SX.sym("s", 0)
        self.names = ("mesh",)
        self.deflection = ca.Function("d", [tau, x, p, s], [x[0]])
        self.half_width = ca.Function("b", [p], [p[4]])
        self.rhs_mode = "continuous"


@pytest.mark.slow
def test_deadzone_contact_statistics_and_extrema(deadzone):
    sysm, x_ref, events, T = deadzone
    sysm = dataclasses.replace(sysm)
    object.__setattr__(sysm, "switching", _StandIn(sysm))
    o = find_orbit(sysm, x0=x_ref, integrator=RK4(steps_per_period=1024, **INTERP), estimate_accuracy=False)
    c = o.contact["meshes"]["mesh"]
    # the exact orbit switches len(events) times per period: count and time fractions
    assert o.contact["changes_per_period"] == len(events) == c["changes"]
    b = sysm.defaults[4]
    tt = np.concatenate([[0.0], events, [T]])
    mids = 0.5 * (tt[:-1] + tt[1:])
    xm = simulate(sysm, None, x0=x_ref, transient=0, samples=1, dense=True,
                  integrator=RK4(steps_per_period=4096, **INTERP))
    xmid = np.interp(mids, xm.tau, xm.X[:, 0])
    dur = np.diff(tt) / T
    exact_sep = dur[np.abs(xmid) <= b].sum()
    exact_back = dur[xmid < -b].sum()
    assert abs(c["fraction_separated"] - exact_sep) < 2e-3
    assert abs(c["fraction_back"] - exact_back) < 2e-3
    assert c["loses_contact"] and c["back_flank"] == (exact_back > 0)
    # extrema of x over the whole orbit, against a fine DOP853 run
    fine = solve_ivp(lambda t, y: sysm.f(t, y, sysm.defaults), (0, T), x_ref, method="DOP853", rtol=1e-12,
                     atol=1e-13, dense_output=True, max_step=T / 512)
    xs = fine.sol(np.linspace(0, T, 200001))[0]
    # (to the RK4 orbit's own error at S = 1024, 2.5e-5 in x0)
    assert abs(o.extrema["x"][1] - xs.max()) < 3e-5 and abs(o.extrema["x"][0] - xs.min()) < 3e-5
    assert c["max"] == pytest.approx(o.extrema["x"][1], abs=1e-8)


# --------------------------------------------------------------------------
# statuses, input errors, seeds, export
# --------------------------------------------------------------------------
def test_not_converged_is_a_status_not_an_exception():
    sysm = deadzone_oscillator(omega=0.8, F_a=0.6)
    o = find_orbit(sysm, x0=[5.0, -3.0], method=Shooting(max_iter=1), integrator=RK4(steps_per_period=64, **INTERP))
    assert o.status == "not-converged" and not o.ok and not o.stable
    assert "Newton" in o.status.message or "line search" in o.status.message
    assert o.iterations_history


def test_input_errors():
    fo = forced_oscillator(forcing="excitation")
    tab = table_oscillator(period_cycles=3)
    integ = RK4(steps_per_period=32, **INTERP)
    with pytest.raises(InputError, match="multiple of 3"):
        find_orbit(tab, periods=2, integrator=integ)
    with pytest.raises(InputError, match="periods = 0"):
        find_orbit(fo, periods=0, integrator=integ)
    with pytest.raises(InputError, match="method = 'newton'"):
        find_orbit(fo, method="newton", integrator=integ)
    with pytest.raises(InputError, match="CVODES"):
        find_orbit(fo, integrator="cvodes")
    with pytest.raises(InputError, match="forced"):
        find_orbit(fo, autonomous=True, integrator=integ)
    with pytest.raises(InputError, match="period_guess"):
        find_orbit(fo, period_guess=3.0, integrator=integ)
    with pytest.raises(InputError, match="x0"):
        find_orbit(fo, x0=[1.0, 2.0, 3.0], integrator=integ)
    with pytest.raises(InputError, match="parameter"):
        find_orbit(fo, {"omegaa": 1.0}, integrator=integ)
    with pytest.raises(InputError, match="must divide"):
        find_orbit(fo, method=MultipleShooting(segments_per_period=5), integrator=integ)


def test_collocation_is_dispatched_and_exact_on_the_linear_oscillator():
    """find_orbit(method="collocation") seeds like shooting and solves the
    ODE itself: the forced linear oscillator's closed-form orbit to 1e-10
    (shooting on the RK4 map is off by its discretisation error)."""
    fo = forced_oscillator(forcing="excitation")
    om, ze, w, F = fo.defaults
    H = F / (w ** 2 - om ** 2 + 2j * ze * w * om)   # x = Re(H e^{i om tau})
    exact = np.array([H.real, -H.imag * om])
    o = find_orbit(fo, method="collocation", transient=50)
    assert o.ok and o.method == "collocation"
    np.testing.assert_allclose(o.x0, exact, rtol=0, atol=1e-10)
    T = 2 * np.pi / om
    lam = -ze * w + 1j * w * np.sqrt(1 - ze ** 2)
    np.testing.assert_allclose(np.sort_complex(o.multipliers), np.sort_complex(np.exp([lam * T, np.conj(lam) * T])),
                               rtol=1e-8)
def test_seeds_and_json(tmp_path):
    from casgear.dynamics import sweep

    sysm = table_oscillator(period_cycles=3)
    integ = RK4(steps_per_period=32, **INTERP)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = sweep(sysm, {"omega": [0.7, 0.8]}, transient=150, samples=30, integrator=integ, workers=1)
    seed = seed_from_sweep(res, 1)
    assert seed["periods"] % 3 == 0 and seed["integrator"].steps_per_period == 32
    assert seed["p"][sysm.param_index("omega")] == 0.8
    o = find_orbit(sysm, **seed)
    assert o.ok
    np.testing.assert_allclose(o.x0, res.points.iloc[1][[f"xf_{s}" for s in sysm.states]].to_numpy(float), atol=1e-8)
    s2 = seed_from_static(sysm, {"omega": 0.1})
    assert s2["x0"].shape == (2,)
    with pytest.raises(InputError, match="row"):
        seed_from_sweep(res, 5)
    path = o.to_json(tmp_path / "orbit.json")
    d = json.loads(path.read_text())  # strict JSON
    assert d["status"] == "ok" and len(d["multipliers"]) == 2 and d["periods"] == o.periods
    assert d["extrema"]["x"][0] <= d["x0"]["x"] <= d["extrema"]["x"][1]


# --------------------------------------------------------------------------
# the gearbox
# --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def healthy():
    import casgear
    from casgear.model.planetary import build_planetary

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_planetary(casgear.load_model("paper-health"))


def test_gearbox_orbit_is_the_brute_force_attractor(healthy):
    from casgear.dynamics import attractor

    p = healthy.p(omega=0.5, backlash=2.0)
    a = attractor(healthy, p, transient=500, samples=10)
    assert a.motion.kind == "periodic" and a.motion.period == 1
    # from a poor guess (the static state): Newton, not the transient, finds it
    o = find_orbit(healthy, p, **{k: v for k, v in seed_from_static(healthy, p).items() if k != "p"},
                   estimate_accuracy=False)
    assert o.ok
    scale = np.max(np.abs(a.samples[-1]))
    assert np.max(np.abs(o.x0 - a.samples[-1])) <= 1e-9 * scale
    assert o.stable and np.max(np.abs(o.multipliers)) < 1
    # Liouville from the multipliers equals the one from the factors' determinants:
    # the multipliers' product is right; both measure the RK4 determinant error
    assert o.liouville_defect < 1e-4
    assert abs(o.liouville_defect - o.extra["det_defect"]) < 1e-9
    assert o.extrema["dte_sp1"][0] > 2.0  # no contact loss at Omega = 0.5
    assert np.isfinite(o.extrema["dte_sp1"][1])


def test_gearbox_unstable_period_one_orbit_inside_chaos(healthy):
    from casgear.dynamics import attractor

    p = healthy.p(omega=1.0, backlash=2.0)
    a = attractor(healthy, p, transient=500, samples=40)
    assert a.motion.kind == "chaotic"
    o = None
    for j in range(len(a.samples)):
        o = find_orbit(healthy, p, x0=a.samples[j], cycle0=int(a.cycles[j]), estimate_accuracy=False)
        if o.ok:
            break
    assert o is not None and o.ok
    assert not o.stable and abs(o.max_multiplier) > 1
    print(f"\nunstable period-1 orbit at Omega = 1, b = 2: |mu| = {np.abs(o.multipliers)}, {o.instability}")
    m = find_orbit(healthy, p, x0=o.x0, cycle0=o.cycle0, method="multiple-shooting", estimate_accuracy=False)
    assert m.ok and np.max(np.abs(m.x0 - o.x0)) < 1e-9 * np.max(np.abs(o.x0))


@pytest.mark.slow
def test_gearbox_fault_orbit_18_periods():
    import casgear
    from casgear.dynamics import attractor
    from casgear.model.planetary import build_planetary


    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fault = build_planetary(casgear.load_model("paper-fault"))
    p = fault.p(omega=0.5, backlash=2.0)
    a = attractor(fault, p, transient=540, samples=4, section="fault")
    o = find_orbit(fault, p, periods=18, x0=a.x_final, cycle0=a.cycle_final)
    m = find_orbit(fault, p, periods=18, x0=a.x_final, cycle0=a.cycle_final, method="multiple-shooting",
                   estimate_accuracy=False)
    assert o.ok and m.ok and o.points.shape == (18, 8)
    np.testing.assert_allclose(m.x0, o.x0, atol=1e-9 * np.max(np.abs(o.x0)))
    np.testing.assert_allclose(o.x0, a.samples[-1], atol=1e-9 * np.max(np.abs(o.x0)))
    print(f"\nfault orbit (18 T): |mu| = {np.abs(o.multipliers)}, Liouville {o.liouville_defect:.3e}, "
          f"det {o.extra['det_defect']:.3e}, accuracy {o.accuracy:.3e}")
    assert o.stable
    assert abs(o.liouville_defect - o.extra["det_defect"]) < 1e-9
    np.testing.assert_allclose(np.abs(m.multipliers), np.abs(o.multipliers), rtol=1e-8)
    assert np.isfinite(o.accuracy)


@pytest.mark.slow
def test_parameter_tangent_compiled_matches_interpreted(tmp_path):
    """cg_tangent_xp: compiled (its own library, on first use) with the
    interpreted graph's numbers; the main library does not change."""
    from casgear.solve.rk4 import FUNCTION_NAMES

    assert "tangent_xp" not in FUNCTION_NAMES
    sysm = table_oscillator(period_cycles=3)
    pmi = period_map(sysm, RK4(steps_per_period=32, compiled=False))
    pmc = period_map(sysm, RK4(steps_per_period=32, cache_dir=str(tmp_path)))
    assert pmc.method == "compiled"
    x0 = np.array([1.2, 0.1])
    n_before = len(list(tmp_path.glob("*.so")))
    for a, b in zip(pmi.advance_tangent_p(x0, None, cycle0=2), pmc.advance_tangent_p(x0, None, cycle0=2)):
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12)
    assert len(list(tmp_path.glob("*.so"))) == n_before + 1  # the parameter-tangent library
    pm2 = period_map(sysm, RK4(steps_per_period=32, cache_dir=str(tmp_path)))
    pm2.advance_tangent_p(x0, None)  # found by the index: nothing compiled
    assert len(list(tmp_path.glob("*.so"))) == n_before + 1


def test_simpson_exact_for_quadratics_on_irregular_points_and_fourth_order():
    # the trace integral's rule (numpy only: no scipy.integrate at start-up)
    from casgear.orbits.shooting import simpson

    rng = np.random.default_rng(7)
    for n in (3, 4, 5, 10, 11, 256, 257):
        x = np.sort(rng.uniform(0.0, 3.0, n))
        exact = lambda t: t + t ** 2 - t ** 3  # noqa: E731 - antiderivative of 1 + 2t - 3t^2
        got = simpson(1 + 2 * x - 3 * x ** 2, x)
        assert abs(got - (exact(x[-1]) - exact(x[0]))) <= 1e-13 * 30, n
    # fourth order on a smooth integrand (errors fall 16x per halving, within a margin)
    errs = []
    for n in (33, 65, 129):
        x = np.linspace(0.0, np.pi, n)
        errs.append(abs(simpson(np.sin(x), x) - 2.0))
    assert 12 < errs[0] / errs[1] < 20 and 12 < errs[1] / errs[2] < 20, errs
