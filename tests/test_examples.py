"""Classic ODEs wrapped as Systems: fixed points, conservation, a stability chart."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from casgear.model.examples import duffing, lorenz, mathieu, ueda


def test_lorenz_fixed_points_and_jacobian():
    L = lorenz()
    s, r, b = L.defaults
    c = math.sqrt(b * (r - 1))
    for fp in ([0, 0, 0], [c, c, r - 1], [-c, -c, r - 1]):
        assert np.abs(L.f(0.0, np.array(fp, float), L.defaults)).max() < 1e-12
    J = np.array(L.jacobian()(0, np.zeros(3), L.defaults, np.zeros(0)))
    assert np.allclose(J, [[-s, s, 0], [r, -1, 0], [0, 0, -b]])
    assert float(L.period(L.defaults)) == 1.0


def test_ueda_and_duffing_rhs():
    U = ueda()
    x = np.array([1.3, -0.4])
    assert U.f(2.0, x, U.defaults)[1] == pytest.approx(-0.05 * -0.4 - 1.3 ** 3 + 7.5 * math.cos(2.0))
    D = duffing()
    d, a, bb, g, w = D.defaults
    assert D.f(0.7, x, D.defaults)[1] == pytest.approx(-d * -0.4 - a * 1.3 - bb * 1.3 ** 3 + g * math.cos(w * 0.7))
    assert float(D.period(D.defaults)) == pytest.approx(2 * math.pi / w)


@pytest.mark.slow
def test_duffing_conserves_energy_without_damping_and_forcing():
    D = duffing()
    p = D.p(delta=0.0, gamma=0.0)
    sol = solve_ivp(lambda t, y: D.f(t, y, p), (0, 30), [0.3, 0.8], rtol=1e-11, atol=1e-12)

    def H(y):
        return 0.5 * y[1] ** 2 + 0.5 * p[1] * y[0] ** 2 + 0.25 * p[2] * y[0] ** 4

    assert H(sol.y[:, -1]) == pytest.approx(H(sol.y[:, 0]), rel=1e-8)


def _monodromy_trace(sysm, p):
    T = float(sysm.period(p))
    cols = []
    for x0 in ([1.0, 0.0], [0.0, 1.0]):
        sol = solve_ivp(lambda t, y: sysm.f(t, y, p), (0, T), x0, rtol=1e-11, atol=1e-12)
        cols.append(sol.y[:, -1])
    return np.trace(np.array(cols).T)


def test_mathieu_first_tongue():
    M = mathieu()
    # inside the tongue |delta - 1/4| < eps/2: unstable, |trace| > 2
    assert abs(_monodromy_trace(M, M.p(delta=0.25, epsilon=0.1))) > 2
    # outside: stable, |trace| < 2
    assert abs(_monodromy_trace(M, M.p(delta=0.32, epsilon=0.1))) < 2
    assert abs(_monodromy_trace(M, M.p(delta=0.18, epsilon=0.1))) < 2
