"""Issue 11: adaptive transients, diverged points kept out of the tables and
figures, refused parameter grids."""
from pathlib import Path

import numpy as np
import pytest

from casgear.dynamics import AutoTransient, attractor, same_attractor, sweep
from casgear.errors import InputError
from casgear.model.examples import duffing
from casgear.solve import RK4

from tests.test_sweep import cache, hardening  # noqa: F401 (the module's compiled-code cache fixture, the Duffing)

REPO = Path(__file__).resolve().parents[1]


# --- transient="auto" ---------------------------------------------------------------------------------------
@pytest.mark.slow
def test_auto_transient_stops_early_on_a_periodic_orbit(cache):
    s = hardening()
    kw = dict(integrator=RK4(64, cache_dir=cache), samples=60, lyapunov=True)
    fixed = attractor(s, transient=500, **kw)
    auto = attractor(s, transient="auto", **kw)
    assert fixed.transient == 500 and fixed.motion.label == "period-1 (mesh)"
    assert auto.motion.label == fixed.motion.label
    assert auto.transient < 200  # settles within a few windows, not the fixed 500
    assert same_attractor(auto.samples, fixed.samples, rtol=1e-3)
    # auto refines the orbit by a Newton step on its monodromy: the samples repeat to round-off, not to the
    # watch's tolerance, and the exponent is the Floquet exponent.  Oracle (Liouville): the trace of the
    # Jacobian is -delta everywhere, so the multipliers' product is exp(-delta T); they are a complex pair
    # here, so both exponents are -delta / 2 exactly (up to RK4's O(h^4) error of the map).
    assert np.max(np.abs(np.diff(auto.samples, axis=0))) < 1e-10
    assert abs(auto.lle + 0.05) < 1e-5
    assert abs(fixed.lle + 0.05) < 0.03 * 0.05  # Benettin over 60 periods only approaches it
    two = attractor(s, transient="auto", **{**kw, "lyapunov": 2})
    np.testing.assert_allclose(two.exponents, [-0.05, -0.05], atol=1e-5)
    assert abs(two.exponents.sum() + 0.1) < 1e-6
    # the samples really follow the chosen transient
    assert auto.cycles[0] == auto.transient + 1


def test_auto_transient_period5_and_chaos_agree_with_the_fixed_protocol(cache):
    s = duffing()  # double well: period-5 at gamma = 0.3, chaos at 0.35
    kw = dict(integrator=RK4(64, cache_dir=cache), samples=200, lyapunov=True)
    for gamma, label in ((0.3, "period-5 (mesh)"), (0.35, "chaotic")):
        fixed = attractor(s, {"gamma": gamma}, transient=500, **kw)
        auto = attractor(s, {"gamma": gamma}, transient="auto", **kw)
        assert fixed.motion.label == auto.motion.label == label, gamma
        assert auto.transient <= 500
    # a chaotic set never recurs: sampled so that its samples end where the fixed protocol's transient does
    assert auto.transient == 500 - 200


def test_auto_transient_settings_are_validated():
    assert AutoTransient().max == 500 and AutoTransient(max=80).max == 80
    with pytest.raises(InputError, match="transient max"):
        AutoTransient(max=-1)
    with pytest.raises(InputError, match="transient rtol"):
        AutoTransient(rtol=2.0)
    with pytest.raises(InputError, match="'auto'"):
        attractor(duffing(), transient="soon", integrator=RK4(16, compiled=False), samples=2)


def test_sweep_defaults_to_auto_and_records_the_transient(cache):
    s = duffing()
    g = np.linspace(0.25, 0.5, 6)
    res = sweep(s, {"gamma": g}, integrator=RK4(64, cache_dir=cache), samples=100, workers=1)
    fixed = sweep(s, {"gamma": g}, integrator=RK4(64, cache_dir=cache), samples=100, workers=1, transient=500)
    assert res.meta["sweep"]["transient"]["mode"] == "auto"
    assert fixed.meta["sweep"]["transient"] == 500
    tr = res.points["transient"].to_numpy()
    assert (tr <= 500).all() and (tr < 500).any() and (fixed.points["transient"] == 500).all()
    assert (res.points["label"].to_numpy() == fixed.points["label"].to_numpy()).mean() >= 5 / 6
    # the samples of each point start right after its own transient
    first = res.samples.groupby("point")["cycle"].min()
    np.testing.assert_array_equal(first.to_numpy(), tr[first.index] + 1)


# --- diverged points ----------------------------------------------------------------------------------------
def test_diverged_points_keep_where_but_not_their_samples(cache, tmp_path):
    """RK4 with 4 steps per period is unstable at low Omega: the point at
    0.63 blows up in its 7th period, i.e. during the samples (transient 2).
    Its finite pre-blow-up samples must not reach the tables or figures."""
    from casgear.plots import save_sweep_figures

    s = hardening()
    om = [0.4, 0.63, 0.7, 1.0]
    res = sweep(s, {"omega": om}, integrator=RK4(4, compiled=False), transient=2, samples=40, workers=1,
                out=tmp_path / "sw")
    P = res.points
    assert P["status"].tolist() == ["diverged", "diverged", "ok", "ok"]
    assert P.loc[1, "diverged_period"] == 7
    assert np.isclose(P.loc[1, "diverged_tau"], 7 * 2 * np.pi / 0.63)
    assert (P.loc[2:, "diverged_period"] == 0).all() and P.loc[2:, "diverged_tau"].isna().all()
    assert "base period 7" in P.loc[1, "message"]
    assert set(res.samples["point"]) == {2, 3}
    num = res.samples.select_dtypes("number")
    assert np.isfinite(num.to_numpy()).all() and num[["x", "v"]].abs().max().max() < 10
    paths = save_sweep_figures(res, tmp_path / "sw", variable="x")
    assert paths
    from casgear.plots import plot_bifurcation

    fig = plot_bifurcation(res, "x")
    lo, hi = fig.axes[0].get_ylim()
    assert np.isfinite([lo, hi]).all() and hi - lo < 10
    # the same from disk
    from casgear.dynamics import load_sweep

    back = load_sweep(tmp_path / "sw")
    assert set(back.samples["point"]) == {2, 3} and back.points.loc[1, "diverged_period"] == 7


def test_a_run_growing_past_1e100_is_diverged_though_still_finite():
    """Negative damping, linear: x grows like exp(0.25 tau), past 1e100 near
    tau = 921 (period 147 at Omega = 1) and would overflow only near period
    452: 300 sampled periods used to be 'ok' samples up to 1e160."""
    from casgear.dynamics.point import DIVERGED_ABS

    s = duffing(delta=-0.5, alpha=1.0, beta=0.0, gamma=0.1, omega=1.0)
    a = attractor(s, x0=[1.0, 0.0], transient=0, samples=300, integrator=RK4(16, compiled=False))
    assert a.status.code == "diverged" and len(a.samples) == 0
    T = 2 * np.pi
    assert 140 <= a.diverged_period <= 155 and np.isclose(a.diverged_tau, a.diverged_period * T)
    assert f"{DIVERGED_ABS:.0e}" in a.status.message


# --- refused grids ------------------------------------------------------------------------------------------
def test_cli_refuses_a_grid_over_one_parameter_twice(tmp_path, capsys):
    from casgear.cli.main import main

    out = tmp_path / "out"
    rc = main(["sweep", "paper-health", "--param", "omega", "--range", "0.1", "1", "--points", "2",
               "--param2", "Omega", "--range2", "0.1", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "--param2" in lines[0] and "same parameter" in lines[0]
    assert not out.exists()


@pytest.mark.slow  # builds the fault model and compiles its 6-step map
def test_cli_fault_sweep_at_a_coarse_step_keeps_diverged_points_out_of_samples_and_figures(tmp_path):
    """The issue's case (range up to 1.5 instead of 0.6 so that some points
    survive): RK4 with 6 steps per mesh period diverges at low Omega; the diverged points are in the points table (status, period,
    tau), their samples are not, and the diagram's axis fits the good points.  (6, not the issue's 4: the
    default jump-aligned grid needs at least 5 steps per mesh period on this model, one per piece between
    TVMS jumps; at 6 the lower 5 points diverge and the upper 3 survive.)"""
    import subprocess
    import sys

    from casgear.dynamics import load_sweep
    from casgear.plots import plot_bifurcation

    out = tmp_path / "sw"
    r = subprocess.run([sys.executable, "-m", "casgear.cli.main", "sweep", "paper-fault", "--param", "omega",
                        "--range", "0.02", "1.5", "--points", "8", "--steps-per-period", "6", "--samples", "20",
                        "--workers", "1", "--quiet", "--out", str(out)],
                       capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    res = load_sweep(out)
    P = res.points
    div = P[P["status"] == "diverged"]
    assert len(div) >= 1 and (div["diverged_period"] >= 1).all() and np.isfinite(div["diverged_tau"]).all()
    assert (P["status"] == "ok").sum() >= 2  # the upper points are stable at this step
    assert not set(div["point"]) & set(res.samples["point"])
    num = res.samples.select_dtypes("number").to_numpy()
    assert np.isfinite(num).all() and np.abs(num).max() < 1e6
    assert (out / "bifurcation.png").stat().st_size > 5000
    fig = plot_bifurcation(res)
    for ax in fig.axes:
        lo, hi = ax.get_ylim()
        assert np.isfinite([lo, hi]).all() and abs(hi - lo) < 1e6


def test_auto_on_the_chipped_sun_refines_its_period_18_orbit():
    """The chipped sun forces every 18 mesh periods: its period-1 (fault)
    orbit at Omega = 0.3 contracts by ~e^-20 per fault period, so auto must
    settle within a few fault periods (it waited the whole 500 while the
    divisor test compared different phases of the 18-cycle).  Oracle: the
    orbit and multipliers of ``find_orbit`` (shooting, its own Newton
    iteration on the same RK4 map): the samples are its points and the LLE
    is its Floquet exponent log|mu_1| / (18 T)."""
    import warnings

    import casgear
    from casgear.model.planetary import build_planetary
    from casgear.orbits import find_orbit

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fault = build_planetary(casgear.load_model("paper-fault"))
    p = fault.p(omega=0.3, backlash=2.0)
    kw = dict(samples=108, lyapunov=True, classify={"rtol": 1e-5})
    auto = attractor(fault, p, transient="auto", **kw)
    fixed = attractor(fault, p, transient=500, **kw)
    assert auto.motion.label == fixed.motion.label == "period-18 (mesh)"
    assert auto.transient <= 72
    o = find_orbit(fault, p, periods=18, x0=auto.x_final, cycle0=auto.cycle_final)
    assert o.ok
    scale = np.max(np.abs(o.points))
    # the orbit's points start at its x0 = the last sample: the last 18 samples are its points one on
    np.testing.assert_allclose(auto.samples[-18:], np.roll(o.points, -1, axis=0), atol=1e-8 * scale)
    T = fault.base_period(p)
    assert abs(auto.lle - np.log(np.abs(o.multipliers[0])) / (18 * T)) < 1e-6 * abs(auto.lle)
    assert abs(fixed.lle - auto.lle) < 0.05 * abs(auto.lle)
