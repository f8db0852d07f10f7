"""RK4 period map (interpreted CasADi graph): order, excitation bookkeeping,
continuation, tangent map, divergence."""
import pickle

import numpy as np
import pytest

from casgear.solve import period_map
from casgear.model.examples import duffing
from casgear.solve.examples import forced_oscillator, forced_oscillator_exact, table_oscillator
from casgear.solve.rk4 import excitation_samples
from casgear.errors import InputError


@pytest.mark.parametrize("forcing", ["tau", "excitation"])
def test_convergence_order_four(forcing):
    """Global error against the exact forced-oscillator solution ~ h^4."""
    sysm = forced_oscillator(forcing=forcing)
    p = sysm.defaults
    x0 = np.array([0.7, -0.2])
    n = 6
    T = 2 * np.pi / p[0]
    exact = forced_oscillator_exact(T * np.arange(1, n + 1), x0, p)
    Ss = np.array([12, 24, 48, 96])
    errs = []
    for S in Ss:
        X = period_map(sysm, steps_per_period=int(S)).advance(x0, p, n)
        errs.append(np.max(np.abs(X - exact)))
    order = -np.polyfit(np.log(Ss), np.log(errs), 1)[0]
    print(f"forcing={forcing}: errors {errs}, observed order {order:.3f}")
    assert abs(order - 4) < 0.3
    assert errs[-1] < 1e-5


def _numpy_rk4(sysm, x0, p, n_periods, S, cycle0):
    """Independent RK4: numpy loop, excitation sampled at the exact stage phases."""
    T = float(sysm.period(p))
    h = T / S
    x = np.array(x0, dtype=float)
    out = []

    def f(t, x, phi):
        s = sysm.excitation.sample(np.array([phi]))[:, 0]
        return np.asarray(sysm.rhs(t, x, p, s)).ravel()

    for c in range(cycle0, cycle0 + n_periods):
        for k in range(S):
            t = (c + k / S) * T
            k1 = f(t, x, c + k / S)
            k2 = f(t + h / 2, x + h / 2 * k1, c + (k + 0.5) / S)
            k3 = f(t + h / 2, x + h / 2 * k2, c + (k + 0.5) / S)
            k4 = f(t + h, x + h * k3, c + (k + 1) / S)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x.copy())
    return np.array(out)


def test_matches_independent_rk4_on_faulty_table_system():
    """Excitation samples per cycle of a 3-cycle excitation, started mid-period."""
    sysm = table_oscillator(period_cycles=3)
    p = sysm.p(omega=0.9)
    x0 = np.array([1.2, 0.3])
    S = 32
    ref = _numpy_rk4(sysm, x0, p, 5, S, cycle0=2)
    pm = period_map(sysm, steps_per_period=S, block_periods=3)
    X = pm.advance(x0, p, 5, cycle0=2)
    np.testing.assert_allclose(X, ref, rtol=1e-13, atol=1e-13)


def test_excitation_table_layout():
    sysm = table_oscillator(period_cycles=3)
    S = 8
    E = excitation_samples(sysm, S)
    assert E.shape == (1 + 3 * sysm.n_exc, 3 * S)
    g = 13  # cycle 1, step 5
    np.testing.assert_allclose(E[0, g], 5 / S)
    np.testing.assert_allclose(E[1:4, g], sysm.excitation.sample(np.array([13 / S]))[:, 0])
    np.testing.assert_allclose(E[4:7, g], sysm.excitation.sample(np.array([13.5 / S]))[:, 0])
    np.testing.assert_allclose(E[7:10, g], sysm.excitation.sample(np.array([14 / S]))[:, 0])


def test_block_exc_and_base_paths_agree_and_continue_seamlessly():
    sysm = table_oscillator(period_cycles=3)
    p = sysm.defaults
    x0 = np.array([1.5, 0.0])
    pm = period_map(sysm, steps_per_period=64, block_periods=6)  # block = 6, exc = 3, base = 1
    X = pm.advance(x0, p, 17, cycle0=1)  # 2 blocks, 1 exc, 2 base calls
    Y1 = pm.advance(x0, p, 4, cycle0=1)
    Y2 = pm.advance(Y1[-1], p, 13, cycle0=5)
    np.testing.assert_allclose(np.vstack([Y1, Y2]), X, rtol=0, atol=1e-14)
    # one period at a time through the base function only
    x, rows = x0, []
    for j in range(17):
        x = pm.advance(x, p, 1, cycle0=1 + j)[0]
        rows.append(x)
    np.testing.assert_allclose(np.array(rows), X, rtol=0, atol=1e-14)
    # the rhs does not use tau: a shift by one excitation period changes nothing
    np.testing.assert_array_equal(pm.advance(x0, p, 9, cycle0=4), pm.advance(x0, p, 9, cycle0=1))
    # but a shift by one base cycle does (different excitation)
    assert np.max(np.abs(pm.advance(x0, p, 3, cycle0=2) - pm.advance(x0, p, 3, cycle0=1))) > 1e-3


def test_tau_advances_with_the_cycle():
    """An explicit-time system sees tau = cycle0 * T at the start."""
    sysm = forced_oscillator(forcing="tau", omega=1.0)
    sysm_e = forced_oscillator(forcing="excitation", omega=1.0)
    x0 = np.array([0.1, 0.2])
    a = period_map(sysm, steps_per_period=64).advance(x0, None, 5, cycle0=7)
    b = period_map(sysm_e, steps_per_period=64).advance(x0, None, 5, cycle0=7)
    np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-12)


def test_dense_matches_advance():
    sysm = table_oscillator(period_cycles=3)
    pm = period_map(sysm, steps_per_period=32)
    x0 = np.array([1.5, 0.0])
    tau, X = pm.dense(x0, None, 4, cycle0=2)
    T = pm.period()
    assert tau.shape == (4 * 32 + 1,) and X.shape == (4 * 32 + 1, 2)
    np.testing.assert_allclose(tau[[0, 32, -1]], [2 * T, 3 * T, 6 * T])
    np.testing.assert_allclose(np.diff(tau), T / 32)
    np.testing.assert_allclose(X[32::32], pm.advance(x0, None, 4, cycle0=2), rtol=0, atol=1e-14)


@pytest.mark.parametrize("method,grid", [("compiled", "uniform"), ("rk4", "uniform"), ("compiled", "aligned")])
def test_dense_is_the_per_period_loop_bit_for_bit(method, grid):
    """Dense over whole excitation periods (the library's dense_exc, one call per excitation
    period) and a remainder (the per-period function chained) is the per-period dense calls bit
    for bit; on the uniform grid the excitation at a cycle's start is carried from the step before."""
    sysm = table_oscillator(period_cycles=3)
    pm = period_map(sysm, steps_per_period=32, method=method, grid=grid)
    assert pm.grid == grid
    assert "dense_exc" in pm._f
    x0 = np.array([1.5, 0.0])
    tau, X = pm.dense(x0, None, 8, cycle0=2)
    p = sysm.p_vector(None)
    rows, x = [x0[None, :]], x0
    for i in range(8):
        c = 2 + i
        Xi = pm._run(pm._f["dense"], x, pm._s_start[c % 3], pm._cycle_table(c % 3), p, c).T
        rows.append(Xi)
        x = Xi[-1]
    np.testing.assert_array_equal(X, np.vstack(rows))


@pytest.mark.parametrize("method,grid", [("compiled", "uniform"), ("rk4", "uniform"), ("compiled", "aligned")])
def test_dense_from_is_one_dense_call_per_period_bit_for_bit(method, grid):
    """dense_from (each base period from its own start, one call per excitation period) equals
    dense(starts[i], p, 1, cycle0=c0 + i) per period bit for bit (each without its first row but
    the first); a NaN start leaves only its own period NaN; starts not on one trajectory (the
    Poincare points of an unstable orbit are not) are taken as given."""
    sysm = table_oscillator(period_cycles=3)
    pm = period_map(sysm, steps_per_period=32, method=method, grid=grid)
    rng = np.random.default_rng(3)
    starts = rng.normal(size=(8, 2))
    starts[5] = np.nan
    tau, X = pm.dense_from(starts, None, cycle0=2)
    taus, rows = [], []
    for i, x in enumerate(starts):
        t, Xi = pm.dense(x, None, 1, cycle0=2 + i)
        taus.append(t if i == 0 else t[1:])
        rows.append(Xi if i == 0 else Xi[1:])
    np.testing.assert_array_equal(tau, np.concatenate(taus))
    np.testing.assert_array_equal(X, np.vstack(rows))
    assert np.isnan(X[1 + 5 * 32:1 + 6 * 32]).all() and np.isfinite(X[1 + 6 * 32:]).all()
    with pytest.raises(InputError, match="starts"):
        pm.dense_from(np.zeros((3, 5)), None)


def test_dense_from_on_the_planetary_event_map_is_the_per_period_calls():
    """The gearbox's event-located map (aligned grid, 18-cycle excitation): dense_from over 20
    periods from a cycle inside the excitation period (a whole excitation period in one call,
    then a remainder) equals dense per period bit for bit."""
    import warnings

    from casgear.model import build_planetary
    from casgear.solve.simulation import solver_for
    from casgear.spec import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sysm = build_planetary(load_model("paper-fault"))
    pm = solver_for(sysm, None)
    p = sysm.p({"omega": 0.5, "backlash": 2.0})
    x = pm.advance(np.zeros(sysm.nx), p, 40)
    starts = x[-20:] * (1 + 1e-3 * np.arange(20))[:, None]     # not one trajectory
    tau, X = pm.dense_from(starts, p, cycle0=5)
    rows = [pm.dense(s, p, 1, cycle0=5 + i)[1][(0 if i == 0 else 1):] for i, s in enumerate(starts)]
    np.testing.assert_array_equal(X, np.vstack(rows))
    np.testing.assert_array_equal(tau, pm.dense(starts[0], p, 20, cycle0=5)[0])


def _rk4_stability_matrix(A, h):
    Z = h * A
    I = np.eye(A.shape[0])
    return I + Z + Z @ Z / 2 + Z @ Z @ Z / 6 + Z @ Z @ Z @ Z / 24


def test_monodromy_of_linear_system_is_rk4_polynomial_power():
    """For x' = A x + g(t) the RK4 map's Jacobian is exactly R(hA)^S."""
    sysm = forced_oscillator(forcing="excitation")
    p = sysm.defaults
    om, ze, w = p[0], p[1], p[2]
    A = np.array([[0, 1], [-w ** 2, -2 * ze * w]])
    S = 40
    h = 2 * np.pi / om / S
    R = np.linalg.matrix_power(_rk4_stability_matrix(A, h), S)
    pm = period_map(sysm, steps_per_period=S)
    x1, M = pm.monodromy(np.array([0.3, 0.1]), p)
    np.testing.assert_allclose(M, R, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(x1, pm.advance([0.3, 0.1], p, 1)[0], atol=1e-14)


@pytest.mark.parametrize("make,x0", [(lambda: duffing(alpha=1.0, beta=0.1), [0.4, -0.1]), (lambda: table_oscillator(period_cycles=3), [1.9, 0.2])])
def test_tangent_equals_finite_differences(make, x0):
    sysm = make()
    pm = period_map(sysm, steps_per_period=64)
    x0 = np.array(x0)
    p = sysm.defaults
    Q0 = np.array([[1.0, 0.3, -0.5], [0.2, -1.0, 0.7]])  # 3 directions on 2 states: chunked
    x1, Q1 = pm.advance_tangent(x0, Q0, p, cycle0=1)
    np.testing.assert_allclose(x1, pm.advance(x0, p, 1, cycle0=1)[0], atol=1e-14)
    eps = 1e-6
    fd = np.column_stack([(pm.advance(x0 + eps * q, p, 1, cycle0=1)[0] - pm.advance(x0 - eps * q, p, 1, cycle0=1)[0])
                          / (2 * eps) for q in Q0.T])
    np.testing.assert_allclose(Q1, fd, rtol=1e-6, atol=1e-7)
    # a single vector goes through the 1-direction function
    _, q1 = pm.advance_tangent(x0, Q0[:, 0], p, cycle0=1)
    np.testing.assert_allclose(q1, Q1[:, 0], rtol=1e-12, atol=1e-14)
    # monodromy over the excitation period = product of the per-period maps
    xe, M = pm.monodromy(x0, p)
    n = sysm.period_cycles
    fdM = np.column_stack([(pm.advance(x0 + eps * e, p, n)[-1] - pm.advance(x0 - eps * e, p, n)[-1]) / (2 * eps)
                           for e in np.eye(2)])
    np.testing.assert_allclose(M, fdM, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(xe, pm.advance(x0, p, n)[-1], atol=1e-13)


def test_divergence_gives_nan_rows_not_an_exception():
    sysm = duffing(alpha=1.0, beta=0.1)
    pm = period_map(sysm, steps_per_period=16)
    X = pm.advance([3.0, 0.0], sysm.p(beta=50.0), 100)  # h too large for the hard spring: blows up
    bad = ~np.all(np.isfinite(X), axis=1)
    assert bad.any()
    first = int(np.argmax(bad))
    assert np.all(bad[first:])
    assert np.all(np.isnan(X[first:]))
    tau, Xd = pm.dense([3.0, 0.0], sysm.p(beta=50.0), 3)
    assert np.isnan(Xd[-1]).all()
    assert np.all(np.isnan(pm.advance([np.nan, 0.0], None, 3)))


def test_input_errors_are_spec_errors():
    sysm = duffing(alpha=1.0, beta=0.1)
    with pytest.raises(InputError, match="steps_per_period"):
        period_map(sysm, steps_per_period=0)
    with pytest.raises(InputError, match="method"):
        period_map(sysm, method="euler")
    pm = period_map(sysm, steps_per_period=8)
    with pytest.raises(InputError, match="x0"):
        pm.advance([1.0, 2.0, 3.0], None, 2)
    with pytest.raises(InputError, match="p:"):
        pm.advance([1.0, 2.0], [1.0], 2)
    with pytest.raises(InputError, match="n_periods"):
        pm.advance([1.0, 2.0], None, -1)
    with pytest.raises(InputError, match="cycle0"):
        pm.advance([1.0, 2.0], None, 2, cycle0=1.5)


def test_pickle_roundtrip_interpreted():
    sysm = table_oscillator(period_cycles=3)
    pm = period_map(sysm, steps_per_period=16)
    pm2 = pickle.loads(pickle.dumps(pm))
    x0 = np.array([1.0, 0.0])
    np.testing.assert_array_equal(pm2.advance(x0, None, 7), pm.advance(x0, None, 7))


def test_one_build_serves_every_parameter():
    """Omega changes the period (and step) through the input p only."""
    sysm = forced_oscillator(forcing="excitation")
    pm = period_map(sysm, steps_per_period=256)
    x0 = np.array([0.0, 0.0])
    for om in (0.7, 1.9):
        p = sysm.p(omega=om)
        T = 2 * np.pi / om
        X = pm.advance(x0, p, 3)
        np.testing.assert_allclose(X, forced_oscillator_exact(T * np.arange(1, 4), x0, p), atol=2e-6)
