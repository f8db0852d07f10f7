"""CVODES: exact solution, agreement with RK4 on periodic regimes, tolerances,
failure reporting."""
import numpy as np
import pytest

from casgear.solve import CvodesMap, period_map, simulate, CVODES, RK4
from casgear.model.examples import duffing
from casgear.solve.examples import forced_oscillator, forced_oscillator_exact, table_oscillator
from casgear.errors import InputError


@pytest.mark.parametrize("forcing", ["tau", "excitation"])
def test_cvodes_matches_exact_solution(forcing):
    sysm = forced_oscillator(forcing=forcing)
    p = sysm.defaults
    x0 = np.array([0.7, -0.2])
    X = CvodesMap(sysm).advance(x0, p, 8, cycle0=0)
    T = 2 * np.pi / p[0]
    np.testing.assert_allclose(X, forced_oscillator_exact(T * np.arange(1, 9), x0, p), atol=1e-8)


def _poincare_pair(sysm, x0, S=256, n_cv=16, **kw):
    """RK4 onto its periodic orbit, then CVODES from RK4's Poincaré point for
    ``n_cv`` sampling periods (enough for the difference of the two orbits to
    be reached: the transient decays by a factor < 1e-2 over them)."""
    a = simulate(sysm, x0=x0, samples=3, transient=300, integrator=RK4(S, compiled=False), **kw)
    c = int(a.cycles[-1])
    b = simulate(sysm, x0=a.samples[-1], samples=n_cv, transient=0, integrator=CVODES(dense_points=S), cycle0=c, **kw)
    assert a.status == "ok" and b.status == "ok", (a.message, b.message)
    assert np.ptp(b.samples[-3:], axis=0).max() < 1e-8  # CVODES settled on its orbit
    return a, b


def test_cvodes_and_rk4_agree_on_periodic_duffing(alpha=1.0, beta=0.1):
    a, b = _poincare_pair(duffing(alpha=1.0, beta=0.1), [0.1, 0.0])
    assert np.ptp(a.samples, axis=0).max() < 1e-9  # period-1 at the mesh section: converged
    err = np.max(np.abs(a.samples[-1] - b.samples[-1]))
    print(f"\nDuffing period-1: max |RK4 - CVODES| = {err:.2e}")
    assert err < 1e-6


def test_cvodes_and_rk4_agree_with_exact_excitation_callback():
    """Excitation not tabulated: CVODES evaluates excitation.sample exactly."""
    sysm = forced_oscillator(forcing="excitation")
    cv = CvodesMap(sysm)
    assert cv.excitation_mode == "exact"
    a, b = _poincare_pair(sysm, [0.0, 0.0], n_cv=20)
    err = np.max(np.abs(a.samples[-1] - b.samples[-1]))
    print(f"\nforced oscillator via excitation: max |RK4 - CVODES| = {err:.2e}")
    assert err < 1e-6


def test_cvodes_and_rk4_agree_on_tabulated_faulty_excitation():
    """A TableExcitation is interpolated on its own samples (exact); with the
    RK4 steps on the table's knots RK4 keeps its order despite the jumps."""
    sysm = table_oscillator(period_cycles=3, points_per_cycle=64, backlash=0.2)
    assert CvodesMap(sysm).excitation_mode == "table"
    a, b = _poincare_pair(sysm, [1.5, 0.0], n_cv=7, section="fault")
    assert np.all(a.cycles % 3 == 0) and np.all(b.cycles % 3 == 0)
    assert np.ptp(a.samples, axis=0).max() < 1e-8  # periodic with the fault period
    err = np.max(np.abs(a.samples[-1] - b.samples[-1]))
    print(f"\ntabulated 3-cycle excitation: max |RK4 - CVODES| = {err:.2e}")
    assert err < 1e-6


def test_tolerances_are_used():
    sysm = forced_oscillator()
    p, x0 = sysm.defaults, np.array([0.7, -0.2])
    T = 2 * np.pi / p[0]
    ex = forced_oscillator_exact(T * np.arange(1, 6), x0, p)
    loose = np.abs(CvodesMap(sysm, rtol=1e-4, atol=1e-6).advance(x0, p, 5) - ex).max()
    tight = np.abs(CvodesMap(sysm, rtol=1e-11, atol=1e-13).advance(x0, p, 5) - ex).max()
    assert loose > 100 * tight


def test_failure_and_divergence_are_reported():
    sysm = duffing(alpha=1.0, beta=0.1)
    X, status, msg = CvodesMap(sysm, max_num_steps=5).run([0.1, 0.0], None, 3)
    assert status == "failed" and "CVODES failed" in msg and np.isnan(X).all()
    sol = simulate(sysm, {"alpha": -1.0, "beta": -5.0, "delta": 0.0}, x0=[0.1, 0.0], samples=2, transient=0,
                   integrator=CVODES(rtol=1e-6, atol=1e-8))  # softening spring escapes to infinity
    assert sol.status in ("diverged", "failed") and sol.message
    assert not np.all(np.isfinite(sol.x_final))


def test_dense_grid_matches_rk4_grid():
    sysm = duffing(alpha=1.0, beta=0.1)
    tau_c, Xc = CvodesMap(sysm).dense([0.1, 0.0], None, 2, cycle0=3, points_per_period=64)
    tau_r, Xr = period_map(sysm, steps_per_period=64).dense([0.1, 0.0], None, 2, cycle0=3)
    np.testing.assert_allclose(tau_c, tau_r, rtol=1e-14)
    np.testing.assert_allclose(Xc, Xr, atol=5e-6)


def test_bad_tolerance_is_spec_error():
    with pytest.raises(InputError, match="rtol"):
        CvodesMap(duffing(alpha=1.0, beta=0.1), rtol=-1)


def test_cvodes_and_rk4_agree_on_planetary_with_smooth_stiffness():
    """The planetary model with cosine mesh stiffness and linear meshes (no
    jumps, no dead zone): RK4 at S = 256 and CVODES agree on the periodic
    orbit to 1e-6 (CVODES started on RK4's orbit, then 14 periods on its own)."""
    from casgear import load_model
    from casgear.model.planetary import AnalyticTVMS, build_planetary

    tv = AnalyticTVMS(3, 3e8, 3.5e8, amp_sun_planet=0.2, amp_ring_planet=0.2,
                      phase_sun_planet=[0, 1 / 3, 2 / 3], phase_ring_planet=[0.1, 0.4, 0.7])
    sysm = build_planetary(load_model("paper-health"), backlash="none", tvms=tv)
    p = sysm.p(omega=1.0)
    a = simulate(sysm, p, samples=6, transient=200, integrator="rk4")
    assert np.ptp(a.samples, axis=0).max() < 1e-10
    b = simulate(sysm, p, x0=a.samples[0], samples=14, transient=0, integrator="cvodes", cycle0=int(a.cycles[0]))
    assert b.status == "ok" and b.extra["excitation"] == "exact"
    assert np.ptp(b.samples[-3:], axis=0).max() < 1e-8
    err = np.max(np.abs(b.samples[-1] - a.samples[0]))
    print(f"\nplanetary, smooth stiffness: max |RK4 - CVODES| = {err:.2e} (|x| ~ {np.abs(a.samples).max():.2f})")
    assert err < 1e-6
