"""``casgear.solve.simulation.uniform_dense``: a dense output on the jump-aligned
grid (the default) resampled on the uniform phases ``j / S``, against the exact
solution of a linear oscillator forced by a square wave (its jumps are
excitation breakpoints, so they are aligned-grid nodes)."""
import numpy as np
import pytest
from scipy.linalg import expm

from casgear.errors import InputError
from casgear.solve.rk4 import aligned_grid
from casgear.solve.simulation import uniform_dense

from tests.test_rk4_aligned import EDGES1, square_oscillator


def _exact(system, x0, p, tau):
    """States at increasing times ``tau`` from ``x0`` at 0: the augmented system
    ``[x, v, cos, sin, s]`` is linear between jumps, one matrix exponential per piece."""
    om, zeta, F1, F2 = (float(v) for v in p)
    T = 2 * np.pi / om
    A = np.zeros((5, 5))
    A[0, 1], A[1, 0], A[1, 1], A[1, 2], A[1, 4] = 1, -1, -2 * zeta, F1, F2
    A[2, 3], A[3, 2] = -om, om
    z = np.array([x0[0], x0[1], 1.0, 0.0, 0.0])
    phi_end = tau[-1] / T
    jumps = np.concatenate([EDGES1 + k for k in range(int(np.ceil(phi_end)) + 1)])
    out, now = [], 0.0
    for t in tau:
        cuts = np.concatenate([[now], jumps[(jumps > now) & (jumps < t / T)], [t / T]])
        for a, b in zip(cuts[:-1], cuts[1:]):
            if b > a:
                z[4] = system.excitation.sample(np.array([0.5 * (a + b)]))[0, 0]
                z = expm(A * (b - a) * T) @ z
        now = t / T
        out.append(z[:2].copy())
    return np.array(out)


def _d4_bound(p, X):
    """A bound of |x''''| and |v''''| along states ``X``, both sides of every jump: from the
    equation x'' = a = -2 zeta v - x + F1 cos + F2 s, x''' = -2 zeta a - v - F1 om sin,
    x'''' = -2 zeta x''' - a - F1 om^2 cos, v'''' = -2 zeta x'''' - x''' + F1 om^3 sin
    (|cos|, |sin|, |s| <= 1)."""
    om, zeta, F1, F2 = (float(v) for v in p)
    x, v = X[:, 0], X[:, 1]
    a = np.abs(2 * zeta * v + x) + abs(F1) + abs(F2)
    d3 = 2 * zeta * a + np.abs(v) + abs(F1) * om
    d4 = 2 * zeta * d3 + a + abs(F1) * om ** 2
    d5 = 2 * zeta * d4 + d3 + abs(F1) * om ** 3
    return float(max(d4.max(), d5.max()))


def test_resampled_aligned_output_is_fourth_order_across_the_jumps():
    sysm = square_oscillator(EDGES1)
    p = sysm.defaults
    T = 2 * np.pi / p[0]
    x0 = np.array([0.2, -0.1])
    for S in (32, 64, 128, 256):
        g = aligned_grid(sysm, S)
        assert g["breakpoints"].size == 2       # the jumps are grid nodes (a non-uniform grid)
        n = 2                                    # two base periods
        phi = np.concatenate([np.concatenate([c + g["frac"] for c in range(n)]), [float(n)]])
        tau = phi * T
        X = _exact(sysm, x0, p, tau)             # exact values at the aligned nodes
        tu, Xu = uniform_dense(sysm, p, tau, X, S)
        assert tu.size == n * S + 1 and np.allclose(np.diff(tu), T / S, rtol=1e-12)
        err = np.abs(Xu - _exact(sysm, x0, p, tu)).max()
        # cubic Hermite interpolation of a smooth piece: error <= h^4 / 384 max|y''''|.  A slope taken
        # from the wrong side of a jump would add up to h |jump of x''| / 4 = F2 h / 2 beside it
        # (6e-3 at S = 256), far above the bound.
        h = float(np.max(np.diff(tau)))
        bound = h ** 4 / 384 * _d4_bound(p, X)
        assert err <= bound, (S, err, bound)


def test_bad_records():
    sysm = square_oscillator(EDGES1)
    p = sysm.defaults
    T = 2 * np.pi / p[0]
    tau = np.linspace(0.5, 2.0, 9) * T
    with pytest.raises(InputError, match="whole base cycle"):
        uniform_dense(sysm, p, tau, np.zeros((9, 2)), 16)
    with pytest.raises(InputError, match="steps_per_period"):
        uniform_dense(sysm, p, tau - 0.5 * T, np.zeros((9, 2)), 2)
    with pytest.raises(InputError, match="rows"):
        uniform_dense(sysm, p, tau - 0.5 * T, np.zeros((8, 2)), 16)


def test_orbit_dense_output_is_fourth_order_across_the_jumps():
    """The shooting orbit's dense output (orbit.dense(n), its extrema) on the default jump-aligned map:
    the Hermite interpolant uses the slope of each side of a jump node (casgear.orbits.shooting.
    dense_slopes).  Oracle: the exact flow from the orbit's own nodes (so only interpolation is tested),
    error <= 2 x (node error) + h^4 / 384 max|y''''|; one slope for both sides would add ~F2 h / 2."""
    from casgear.orbits import find_orbit

    sysm = square_oscillator(EDGES1)
    p = sysm.defaults
    T = 2 * np.pi / p[0]
    o = find_orbit(sysm, p, periods=1, method="shooting", estimate_accuracy=False)
    assert o.ok
    tau, X = o.dense()                                     # the aligned nodes
    node_err = np.abs(X - _exact(sysm, o.x0, p, tau)).max()
    tu, Xu = o.dense(512)
    err = np.abs(Xu - _exact(sysm, o.x0, p, tu)).max()
    h = float(np.max(np.diff(tau)))
    bound = 2 * node_err + h ** 4 / 384 * _d4_bound(p, X)
    assert err <= bound, (err, bound, node_err)
    assert 0.5 * p[3] * h > 100 * bound                    # the test can tell the wrong-side slope apart
    # the extrema of the interpolant: within the same bound of the exact orbit's, sampled finely
    fine = _exact(sysm, o.x0, p, np.linspace(0, T, 8001))
    assert abs(o.extrema["x"][1] - fine[:, 0].max()) <= bound + 1e-6 and \
        abs(o.extrema["x"][0] - fine[:, 0].min()) <= bound + 1e-6


def test_one_sided_slopes_stay_one_sided_at_large_cycle_numbers():
    """Past 2^14 cycles tau / T rounds by more than ONE_SIDED_EPS: a fixed offset rounded back onto
    the node and both slopes of an excitation jump came from one side (an O(h) error at every jump:
    4.6e-5 relative at cycle 16391, review of 2026-12-24).  The same motion recorded from a
    phase-equivalent small cycle (the excitation is periodic: the records are equal) must resample to
    the same states within the fraction rounding of uniform_dense, 4 eps (tau / h) max |dX| (each
    record's own) plus the interpolants' rounding 32 eps max |X| (tests/test_diagnosis_maps.py)."""
    import warnings

    from casgear.model import build_planetary
    from casgear.solve.simulation import solver_for
    from casgear.spec import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = build_planetary(load_model("paper-fault"))
    p = s.p_vector({"omega": 0.5, "backlash": 2.0})
    pm = solver_for(s, None)
    x = pm.advance(np.zeros(s.nx), p, 300)[-1]
    eps = np.finfo(float).eps
    for big in (16391, 72011):
        small = 11 + (big - 11) % s.period_cycles
        tb, Xb = pm.dense(x, p, 20, cycle0=big)
        ts, Xs = pm.dense(x, p, 20, cycle0=small)
        np.testing.assert_array_equal(Xb, Xs)
        ub, us = uniform_dense(s, p, tb, Xb, 256)[1], uniform_dense(s, p, ts, Xs, 256)[1]
        dX = np.max(np.abs(np.diff(Xb, axis=0)))
        bound = 4 * eps * (tb[-1] + ts[-1]) / np.diff(ts).min() * dX + 64 * eps * np.max(np.abs(Xb))
        assert np.max(np.abs(ub - us)) <= bound, big
