"""Lyapunov exponents from the tangent map: analytic and literature oracles.

* damped linear oscillator: both exponents are exactly -zeta w0;
* Lorenz (10, 28, 8/3): LLE 0.906 (Sprott 2003: 0.9056), sum -(sigma + 1 + beta);
* Ueda x'' + 0.05 x' + x^3 = 7.5 cos t: LLE 0.103 (Sprott: 0.0999), sum -0.05;
* forced van der Pol: the sum of the spectrum equals the time average of
  the Jacobian's trace along the orbit, computed independently from the
  dense RK4 trajectory and ``System.jacobian`` (state-dependent divergence);
* the gearbox: LLE < 0 at a period-1 point, > 0 at a chaotic one.
"""
import casadi as ca
import numpy as np
import pytest

from casgear.dynamics import benettin, lyapunov, lyapunov_spectrum
from casgear.model.system import System
from casgear.solve import RK4, period_map


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cg-cache")


def linear_oscillator(zeta=0.1, w0=1.3):
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("tau")
    rhs = ca.vertcat(x[1], -2 * zeta * w0 * x[1] - w0 ** 2 * x[0] + 0.7 * ca.cos(t))
    return System.from_ode("linear_osc", x, rhs, tau=t, period=2 * np.pi)


def van_der_pol(mu=1.0, A=5.0, w=2.466):
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("tau")
    rhs = ca.vertcat(x[1], mu * (1 - x[0] ** 2) * x[1] - x[0] + A * ca.cos(w * t))
    return System.from_ode("vdp", x, rhs, tau=t, period=2 * np.pi / w)


@pytest.mark.slow
def test_linear_oscillator_exact(cache):
    zeta, w0 = 0.1, 1.3
    sysl = linear_oscillator(zeta, w0)
    pm = period_map(sysl, steps_per_period=128, method="compiled", cache_dir=cache)
    ex = lyapunov_spectrum(sysl, x0=[0.3, 0.0], transient=0, samples=400, integrator=pm)
    # eigenvalues -zeta w0 +- i w_d: both exponents are the real part (the
    # per-period QR logs oscillate, so average over many periods)
    assert ex == pytest.approx([-zeta * w0, -zeta * w0], abs=2e-3)
    assert ex.sum() == pytest.approx(-2 * zeta * w0, rel=1e-5)  # RK4: det of the discrete map, O(h^4)


@pytest.mark.slow
def test_lorenz(cache):
    from casgear.model.examples import lorenz

    L = lorenz(sample=1.0)  # base period = sampling interval 1 time unit, h = 0.01
    pm = period_map(L, steps_per_period=100, method="compiled", cache_dir=cache)
    r = lyapunov_spectrum(L, x0=[1.0, 1.0, 1.0], transient=50, samples=2000, integrator=pm, full_output=True)
    assert r.exponents[0] == pytest.approx(0.906, rel=0.03)
    assert abs(r.exponents[1]) < 0.02  # the flow direction
    # sum = trace of the Jacobian = -(sigma + 1 + beta), a constant for Lorenz
    assert r.exponents.sum() == pytest.approx(-(10 + 1 + 8 / 3), rel=1e-4)
    assert r.history.shape == (2000, 3)
    # the LLE alone (k = 1) on the same orbit agrees with the spectrum's first
    lle = lyapunov(L, x0=[1.0, 1.0, 1.0], transient=50, samples=2000, integrator=pm)
    assert lle == pytest.approx(r.exponents[0], rel=0.02)


@pytest.mark.slow
def test_ueda(cache):
    from casgear.model.examples import ueda

    U = ueda()
    pm = period_map(U, steps_per_period=128, method="compiled", cache_dir=cache)
    # The finite-time LLE of Ueda's attractor scatters: +-0.003 over 2000
    # forcing periods, +-0.0012 over 10000.  Average four orbits of 4000.
    ex = np.array([lyapunov_spectrum(U, x0=x0, transient=100, samples=4000, integrator=pm)
                   for x0 in ([1.0, 0.0], [-1.5, 0.5], [0.3, 2.0], [2.0, -1.0])])
    lle = ex[:, 0].mean()
    # Reference: 16 orbits of 20000 forcing periods here give 0.1036 +- 0.0002
    # per unit time at 128 steps per period (0.1030 +- 0.0002 from 8 orbits at
    # 256, 0.1037 from 3 at 1024).  Sprott's 0.0999 (RK4, h = 0.001, Chaos
    # and Time-Series Analysis, 2003) is 3.5 % lower -- a finite-time
    # estimate, within the scatter above of a run of a few thousand periods --
    # so it is checked at 6 %, the converged value at 2.5 %.
    assert lle == pytest.approx(0.1035, rel=0.025)
    assert lle == pytest.approx(0.0999, rel=0.06)
    assert ex.sum(axis=1) == pytest.approx(np.full(4, -0.05), rel=1e-3)  # = -k exactly (RK4: to O(h^4))


@pytest.mark.slow
def test_spectrum_sum_equals_mean_trace(cache):
    vdp = van_der_pol()
    S = 200
    pm = period_map(vdp, steps_per_period=S, method="compiled", cache_dir=cache)
    p = vdp.defaults
    x_start = pm.advance(np.array([1.0, 0.0]), p, 100)[-1]
    n = 300
    res = benettin(pm, x_start, p, n, k=2, cycle0=100)
    # independent: trace of df/dx along the dense trajectory, trapezoidal mean
    tau, X = pm.dense(x_start, p, n, cycle0=100)
    Jm = vdp.jacobian().map(len(tau))
    Js = np.asarray(Jm(tau[None, :], X.T, np.repeat(p[:, None], len(tau), 1), ca.DM(0, len(tau))))
    tr = Js[0, 0::2] + Js[1, 1::2]  # map stacks the 2 x 2 Jacobians side by side
    mean_trace = np.trapezoid(tr, tau) / (tau[-1] - tau[0])
    assert abs(mean_trace) > 0.1  # the test would not see a constant-trace mistake otherwise
    assert np.ptp(tr) > 1.0
    assert res.exponents.sum() == pytest.approx(mean_trace, rel=2e-4)


def test_divergence_reported_not_raised(cache):
    x = ca.SX.sym("x", 1)
    blow = System.from_ode("blowup", x, x ** 2, period=1.0)
    pm = period_map(blow, steps_per_period=16, method="rk4")
    r = benettin(pm, np.array([1.0]), np.zeros(0), 50)
    assert r.status == "diverged" and np.isnan(r.exponents).all()
    assert "non-finite" in r.message


# --- the gearbox ----------------------------------------------------------
def _planetary(name):
    pytest.importorskip("casgear.gears.stiffness")
    from casgear.model.planetary import build_planetary
    from casgear.spec import load_model

    return build_planetary(load_model(name))


@pytest.mark.parametrize("omega, sign", [(0.5, -1), (1.0, +1)])
@pytest.mark.slow
def test_gear_lle_sign(cache, omega, sign):
    from casgear.dynamics import attractor

    sysg = _planetary("paper-health")
    a = attractor(sysg, {"omega": omega, "backlash": 2.0}, transient=500, samples=200, lyapunov=True,
                  integrator=RK4(cache_dir=cache))
    assert a.status == "ok"
    if sign < 0:
        assert a.lle < -0.01 and a.motion.kind == "periodic" and a.motion.period == 1
    else:
        assert a.lle > 0.005 and a.motion.kind == "chaotic"
