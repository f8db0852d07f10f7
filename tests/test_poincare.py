"""simulate, Solution, sections, static state, hyperplane crossings."""
import casadi as ca
import numpy as np
import pytest

from casgear.model.system import System
from casgear.solve import CVODES, RK4, Section, hyperplane_section, period_map, simulate, static_state
from casgear.model.examples import duffing
from casgear.solve.examples import forced_oscillator, forced_oscillator_exact, table_oscillator
from casgear.solve.simulation import mean_excitation
from casgear.errors import InputError


def test_static_state_linear_two_dof():
    """K x = F with velocities zero: independent linear solve."""
    x = ca.SX.sym("x", 4)
    K = np.array([[3.0, -1.0], [-1.0, 2.0]])
    F = np.array([0.5, -0.2])
    acc = -ca.mtimes(ca.DM(K), x[:2]) - 0.1 * x[2:] + ca.DM(F)
    sysm = System.from_ode("two_dof", x, ca.vertcat(x[2:], acc))
    xs = static_state(sysm)
    np.testing.assert_allclose(xs[:2], np.linalg.solve(K, F), atol=1e-13)
    np.testing.assert_allclose(xs[2:], 0, atol=1e-13)


def test_static_state_dead_zone_via_relaxation():
    """From zeros the state sits inside the dead zone (zero Jacobian): the
    relaxation path must find x = b + F / k_mean."""
    sysm = table_oscillator(period_cycles=3)
    k_mean = mean_excitation(sysm)[0]
    b, F = sysm.defaults[2], sysm.defaults[3]
    xs = static_state(sysm)
    np.testing.assert_allclose(xs, [b + F / k_mean, 0.0], atol=1e-10)
    # explicit forcing cos(tau) averages out
    np.testing.assert_allclose(static_state(forced_oscillator()), [0, 0], atol=1e-12)


def test_simulate_sections_and_continuation():
    sysm = table_oscillator(period_cycles=3)
    rk = RK4(steps_per_period=64)
    a = simulate(sysm, samples=12, transient=7, integrator=rk, cycle0=2)
    f = simulate(sysm, samples=4, transient=7, integrator=rk, cycle0=2, section="fault")
    assert a.status == "ok" and a.section == "mesh" and a.samples.shape == (12, 2)
    np.testing.assert_array_equal(a.cycles, 2 + 7 + 1 + np.arange(12))
    np.testing.assert_allclose(a.tau_samples, a.cycles * a.period)
    assert np.all(f.cycles % 3 == 0) and f.samples.shape == (4, 2)
    np.testing.assert_array_equal(f.cycles, [12, 15, 18, 21])
    sel = np.isin(a.cycles, f.cycles)
    np.testing.assert_array_equal(f.samples, a.samples[sel])
    assert a.cycle_final == 2 + 19
    # the transient is rounded up to the section's phase: from cycle 2 with 8
    # discarded periods the first fault sample is at cycle 15
    g = simulate(sysm, samples=2, transient=8, integrator=rk, cycle0=2, section="fault")
    assert g.transient == 10 and list(g.cycles) == [15, 18]
    # continue from the end: identical to one longer run
    b = simulate(sysm, x0=a.x_final, samples=5, transient=0, integrator=rk, cycle0=a.cycle_final)
    c = simulate(sysm, samples=24, transient=0, integrator=rk, cycle0=2)
    np.testing.assert_allclose(np.vstack([a.samples, b.samples]), c.samples[7:], rtol=0, atol=1e-13)
    df = a.frame()
    assert list(df.columns) == ["tau", "cycle", "x", "v"] and len(df) == 12


def test_simulate_dense_output_and_methods():
    sysm = forced_oscillator(forcing="excitation")
    x0 = np.array([0.2, 0.0])
    s = simulate(sysm, x0=x0, samples=3, transient=2, integrator=RK4(128), dense=True)
    assert s.tau.shape == (3 * 128 + 1,) and s.X.shape == (3 * 128 + 1, 2)
    np.testing.assert_allclose(s.tau[[0, -1]], [2 * s.period, 5 * s.period])
    np.testing.assert_allclose(s.X, forced_oscillator_exact(s.tau, x0, sysm.defaults), atol=1e-6)
    np.testing.assert_array_equal(s.X[128::128], s.samples)
    pm = period_map(sysm, steps_per_period=128)
    s2 = simulate(sysm, x0=x0, samples=3, transient=2, integrator=pm)
    np.testing.assert_array_equal(s2.samples, s.samples)
    s3 = simulate(sysm, x0=x0, samples=3, transient=2, integrator=CVODES(dense_points=16), dense=True)
    assert s3.method == "cvodes" and s3.integrator.rtol == 1e-10 and s3.X.shape == (3 * 16 + 1, 2)
    np.testing.assert_allclose(s3.X, forced_oscillator_exact(s3.tau, x0, sysm.defaults), atol=1e-8)


def test_divergence_is_a_status_not_a_crash():
    sysm = duffing(alpha=1.0, beta=0.1)
    sol = simulate(sysm, {"beta": 50.0}, x0=[3.0, 0.0], samples=50, transient=10, integrator=RK4(16))
    assert sol.status == "diverged" and "non-finite" in sol.message
    assert np.isnan(sol.x_final).all()
    assert sol.samples.shape == (50, 2)


def test_hyperplane_crossings_refined_to_fourth_order():
    """x = A cos(w t + c) sampled coarsely: upward zero crossings at known times."""
    w, A, c = 1.3, 0.8, 0.4
    x = ca.SX.sym("x", 2)
    sysm = System.from_ode("sho", x, ca.vertcat(x[1], -w ** 2 * x[0]), states=("x", "v"))
    errs = []
    for n in (40, 80, 160):
        t = np.linspace(0, 20, n)
        X = np.column_stack([A * np.cos(w * t + c), -A * w * np.sin(w * t + c)])
        tc, Xc = hyperplane_section(t, X, "x", 0.0, +1, system=sysm)
        exact = (1.5 * np.pi - c + 2 * np.pi * np.arange(len(tc))) / w
        errs.append(np.max(np.abs(tc - exact)))
        np.testing.assert_allclose(Xc[:, 0], 0.0, atol=1e-12)
        np.testing.assert_allclose(Xc[:, 1], A * w, rtol=1e-3)
        td, _ = hyperplane_section(t, X, 0, 0.0, -1, system=sysm)
        assert np.all(np.abs(np.cos(w * td + c)) < 1e-2) and np.all(np.sin(w * td + c) > 0)
        tb, _ = hyperplane_section(t, X, 0, 0.0, 0, system=sysm)
        assert len(tb) == len(tc) + len(td)
    order = np.log2(errs[0] / errs[1]), np.log2(errs[1] / errs[2])
    assert min(order) > 3.5, (errs, order)
    with pytest.warns(RuntimeWarning, match="numpy.gradient"):
        hyperplane_section(t, X, 0, 0.0)


def test_input_errors():
    sysm = duffing(alpha=1.0, beta=0.1)
    with pytest.raises(InputError, match="section"):
        simulate(sysm, x0=[0, 0], section="hyper", samples=2, transient=0)
    with pytest.raises(InputError, match="samples"):
        simulate(sysm, x0=[0, 0], samples=0, transient=0)
    with pytest.raises(InputError, match="x0"):
        simulate(sysm, x0=[0, 0, 0], samples=2, transient=0)
    with pytest.raises(InputError, match="integrator"):
        simulate(sysm, x0=[0, 0], samples=2, transient=0, integrator="euler")
    with pytest.raises(InputError, match="steps_per_period"):
        RK4(steps_per_period=1)
    with pytest.raises(InputError, match="parameter omega"):
        simulate(sysm, {"omega": "abc"}, x0=[0, 0])
    with pytest.raises(InputError, match="did you mean 'beta'"):
        simulate(sysm, {"betta": 1.0}, x0=[0, 0])
    with pytest.raises(InputError, match="direction"):
        hyperplane_section([0, 1], [[0, 0], [1, 1]], 0, 0.5, direction=2)


def test_hyperplane_section_in_simulate():
    """A hyperplane section from simulate: the upward zero crossings of x of
    the forced linear oscillator's periodic response, at its exact phase."""
    sysm = forced_oscillator(forcing="excitation")
    om, ze, w, F = sysm.defaults
    H = F / (w ** 2 - om ** 2 + 2j * ze * w * om)   # x = |H| cos(om tau + arg H)
    sol = simulate(sysm, transient=400, samples=6, integrator=RK4(128),
                   section=Section("hyperplane", state="x", value=0.0, direction=+1))
    assert sol.ok and len(sol.tau_samples) == 6
    phase = (om * sol.tau_samples + np.angle(H)) % (2 * np.pi)   # upward zero: phase 3 pi / 2
    np.testing.assert_allclose(phase, 1.5 * np.pi, atol=1e-6)
    np.testing.assert_allclose(sol.samples[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(sol.samples[:, 1], abs(H) * om, rtol=1e-6)


def test_former_module_name_still_imports():
    """casgear.solve.poincare, the module's former name, gives the same objects (compatibility for users'
    scripts; the package itself imports casgear.solve.simulation)."""
    import casgear.solve.poincare as old
    import casgear.solve.simulation as new

    assert old.simulate is new.simulate and old.static_state is new.static_state
    assert set(old.__all__) == set(new.__all__)
