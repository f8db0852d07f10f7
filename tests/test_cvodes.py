"""CVODES: exact solution, agreement with RK4 on periodic regimes, tolerances,
failure reporting; the compiled excitation path (agreement with the callback
and the interpolant, restarts at breakpoints against an exact piecewise
solution, compiler fallback)."""
import warnings

import numpy as np
import pytest

from casgear.errors import InputError
from casgear.model.examples import duffing
from casgear.solve import CVODES, RK4, CvodesMap, period_map, simulate
from casgear.solve.examples import (forced_oscillator, forced_oscillator_exact, square_oscillator,
                                    square_oscillator_exact, table_oscillator)


#: square wave with jumps off any simple grid over a 3-cycle period
EDGES3 = (0.0, 0.4142135623730951, 1.2, 1.75, 2.0, 2.7320508075688772)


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
    """Excitation not tabulated: CVODES evaluates it as compiled code (its
    symbolic form); the callback to excitation.sample stays available."""
    sysm = forced_oscillator(forcing="excitation")
    assert CvodesMap(sysm).excitation_mode == "compiled"
    assert CvodesMap(sysm, excitation="exact").excitation_mode == "exact"
    a, b = _poincare_pair(sysm, [0.0, 0.0], n_cv=20)
    err = np.max(np.abs(a.samples[-1] - b.samples[-1]))
    print(f"\nforced oscillator via excitation: max |RK4 - CVODES| = {err:.2e}")
    assert err < 1e-6


def test_cvodes_and_rk4_agree_on_tabulated_faulty_excitation():
    """A TableExcitation is interpolated on its own samples (exact); with the
    RK4 steps on the table's knots RK4 keeps its order despite the jumps."""
    sysm = table_oscillator(period_cycles=3, points_per_cycle=64, backlash=0.2)
    assert CvodesMap(sysm).excitation_mode == "compiled"
    assert CvodesMap(sysm, excitation="table").excitation_mode == "table"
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


@pytest.mark.slow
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


@pytest.mark.slow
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
    assert b.status == "ok" and b.extra["excitation"] == "compiled"
    assert np.ptp(b.samples[-3:], axis=0).max() < 1e-8
    err = np.max(np.abs(b.samples[-1] - a.samples[0]))
    print(f"\nplanetary, smooth stiffness: max |RK4 - CVODES| = {err:.2e} (|x| ~ {np.abs(a.samples).max():.2f})")
    assert err < 1e-6


# --- the compiled excitation path ----------------------------------------------

def test_compiled_path_matches_exact_solution_of_a_smooth_system():
    """Compiled rhs with the excitation inlined, Adams (auto) and BDF with the
    compiled Jacobian, against forced_oscillator_exact."""
    sysm = forced_oscillator(forcing="excitation")
    p, x0 = sysm.defaults, np.array([0.7, -0.2])
    T = 2 * np.pi / p[0]
    ex = forced_oscillator_exact(T * np.arange(1, 9), x0, p)
    for ms in ("auto", "bdf"):
        cv = CvodesMap(sysm, multistep=ms)
        assert cv.excitation_mode == "compiled" and cv.library_path.exists()
        assert cv.multistep == ("adams" if ms == "auto" else "bdf")
        err = np.abs(cv.advance(x0, p, 8) - ex).max()
        print(f"\nforced oscillator, compiled, {cv.multistep}: max error {err:.1e}")
        assert err < 5e-8
        if ms == "bdf":
            assert cv.stats["jacobian_evaluations"] > 0  # Newton with the compiled Jacobian
    assert CvodesMap(sysm, excitation="exact").multistep == "bdf"  # the old paths unchanged


def test_compiled_agrees_with_callback_and_interpolant_on_short_runs():
    """Same equations, three ways of evaluating the excitation."""
    sysm = forced_oscillator(forcing="excitation")
    x0 = np.array([0.3, 0.1])
    a = CvodesMap(sysm, multistep="bdf").run(x0, None, 3)[0]
    b = CvodesMap(sysm, excitation="exact").run(x0, None, 3)[0]
    np.testing.assert_allclose(a, b, atol=1e-8)
    tab = table_oscillator(period_cycles=3, points_per_cycle=16, backlash=0.2)
    c = CvodesMap(tab, multistep="bdf").run([1.5, 0.0], None, 3)[0]
    d = CvodesMap(tab, excitation="table").run([1.5, 0.0], None, 3)[0]
    np.testing.assert_allclose(c, d, atol=1e-7)
    # interpreted SX: the same function as the compiled one
    e = CvodesMap(tab, excitation="symbolic", multistep="bdf").run([1.5, 0.0], None, 3)[0]
    np.testing.assert_allclose(c, e, atol=1e-9)


def test_restarts_at_breakpoints_against_an_exact_piecewise_solution():
    """A linear oscillator forced by a square wave (jumps at published
    breakpoints): with restarts CVODES matches the piecewise matrix-exponential
    solution far better than when it steps across the jumps, and with fewer
    right-hand side evaluations."""
    sysm = square_oscillator(EDGES3, 3)
    p, x0 = sysm.defaults, np.array([0.3, 0.0])
    ex = square_oscillator_exact(sysm, x0, p, 12)
    out = {}
    for restart in (True, False):
        cv = CvodesMap(sysm, restart=restart)
        assert cv.restarts is restart and cv.multistep == "adams"
        X, status, _ = cv.run(x0, p, 12)
        assert status == "ok"
        out[restart] = (np.abs(X - ex).max(), cv.stats)
    (e1, s1), (e0, s0) = out[True], out[False]
    print(f"\nsquare wave, 12 periods: restarts {e1:.1e} ({s1['rhs_evaluations']} rhs, {s1['restarts']} restarts), "
          f"across the jumps {e0:.1e} ({s0['rhs_evaluations']} rhs)")
    assert s1["restarts"] == 4 * len(EDGES3) - 1 and s0["restarts"] == 0  # every jump inside (0, 12)
    assert e1 < 1e-8 and e0 > 20 * e1
    assert s1["rhs_evaluations"] < s0["rhs_evaluations"]
    # dense output across a period with jumps: the same trajectory
    tau, Xd = CvodesMap(sysm).dense(x0, p, 3, points_per_period=8)
    np.testing.assert_allclose(Xd[8::8], ex[:3], atol=1e-8)


def test_call_grid_puts_every_breakpoint_in_the_grid():
    sysm = square_oscillator(EDGES3, 3)
    cv = CvodesMap(sysm)
    grid, sel, is_out = cv._call_grid(1.0, np.arange(1, 5) / 2.0)  # phases 1 .. 3, outputs every half cycle
    # breakpoints 1.2, 1.75, 2.0 (an output: snapped), 2.7320508, 3.0 (the end: the next call's start)
    np.testing.assert_allclose(grid, [0.2, 0.5, 0.75, 1.0, 1.5, 1.7320508075688772, 2.0])
    assert is_out.tolist() == [False, True, False, True, True, False, True]
    # the selector is the middle of the breakpoint interval of each grid interval, absolute phase
    np.testing.assert_allclose(sel, [1.1, 1.475, 1.475, 1.875, 2.3660254037844384, 2.3660254037844384,
                                     2.8660254037844384])


def test_no_compiler_falls_back_with_a_warning(monkeypatch, tmp_path):
    monkeypatch.setenv("CASGEAR_CC", str(tmp_path / "no-such-cc"))
    sysm = forced_oscillator(forcing="excitation")
    with pytest.warns(RuntimeWarning, match="falling back to the callback"):
        cv = CvodesMap(sysm, cache_dir=tmp_path)
    assert cv.excitation_mode == "exact" and cv.library_path is None and cv.multistep == "bdf"
    with pytest.warns(RuntimeWarning, match="falling back to the interpolated"):
        assert CvodesMap(table_oscillator(period_cycles=3), cache_dir=tmp_path).excitation_mode == "table"
    assert not list(tmp_path.glob("*.so"))


def test_mode_errors():
    with pytest.raises(InputError, match="excitation"):
        CvodesMap(duffing(alpha=1.0, beta=0.1), excitation="fast")
    with pytest.raises(InputError, match="multistep"):
        CvodesMap(duffing(alpha=1.0, beta=0.1), multistep="rk45")
    from casgear.model.system import Excitation, System
    sysm = forced_oscillator(forcing="excitation")
    opaque = Excitation(("c", "s"), 1, lambda phi: np.vstack([np.cos(2 * np.pi * phi), np.sin(2 * np.pi * phi)]))
    bare = System(**{**{f: getattr(sysm, f) for f in ("name", "states", "params", "defaults", "rhs", "period")},
                     "excitation": opaque})
    with pytest.raises(InputError, match="no symbolic form"):
        CvodesMap(bare, excitation="compiled")
    assert CvodesMap(bare).excitation_mode == "exact"


@pytest.mark.slow
def test_compiled_matches_callback_on_the_default_fault_model():
    """The PEM TVMS as Chebyshev series in compiled code against the callback
    to sample (cubic splines, 6e-10 apart): one mesh period from the static
    state, and the compiled path with restarts."""
    from casgear import load_model
    from casgear.model.planetary import build_planetary
    from casgear.solve import static_state
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sysm = build_planetary(load_model("paper-fault"))
    p = sysm.defaults
    x0 = static_state(sysm, p)
    a = CvodesMap(sysm)
    assert a.excitation_mode == "compiled" and a.restarts and a.multistep == "adams"
    Xa = a.run(x0, p, 2)[0]
    Xb = CvodesMap(sysm, excitation="exact").run(x0, p, 2)[0]
    err = np.abs(Xa - Xb).max()
    print(f"\nfault model, 2 periods: |compiled - callback| = {err:.1e} (|x| ~ {np.abs(Xb).max():.1f})")
    assert err < 1e-7
    assert a.stats["restarts"] == np.count_nonzero(sysm.excitation.breakpoints() < 2) - 1
