"""The fast post-processing of ``casgear simulate`` (issue 11) gives the
values of the slow path: every output of ``System.output`` and the chain-rule
rate of ``signal_rate``, evaluated point by point through CasADi, to 1e-12
(compiled and interpreted, breakpoints of the TVMS on the grid included);
the time-series parquet holds exactly those values; the phase portraits draw
a bounded number of vertices and keep the envelope of the whole record.
Speed is measured in benchmarks/bench_simulate_cli.py, not here."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from casgear.cli.main import main
from casgear.dynamics.signals import along, signal_rate
from casgear.model.planetary import build_planetary
from casgear.solve import RK4, simulate
from casgear.spec import load_model


@pytest.fixture(scope="module")
def fault():
    s = build_planetary(load_model("paper-fault"))
    p = s.p(omega=0.5)
    sol = simulate(s, p, transient=3, samples=40, integrator=RK4(64, compiled=False), dense=True)
    return s, p, sol


def _close(a: np.ndarray, b: np.ndarray, tol: float = 1e-12) -> float:
    """max |a - b| over max(1, max |b|)."""
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def _compiler_works() -> bool:
    from casgear.errors import CompileError
    from casgear.solve.compiled import compiler_command

    try:
        compiler_command()
    except CompileError:
        return False
    return True


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=pytest.mark.skipif(
    not _compiler_works(), reason="no C compiler"))])
def test_along_is_the_slow_path(fault, compiled):
    s, p, sol = fault
    tau, X = sol.tau, sol.X
    # the grid (64 steps per mesh period) lands on TVMS breakpoints (phases 0 and 1/2 of every cycle)
    bp = s.excitation.breakpoints()
    on_bp = np.isin(np.round(np.mod(tau / s.base_period(p), s.period_cycles), 12), np.round(bp, 12))
    assert on_bp.sum() > 40
    slow = s.output(tau, X, p)
    outs, rates = along(s, tau, X, p, ["dte_sp1", "force_sp2_N", "y1"], compiled=compiled)
    assert list(outs) == list(s.output_names)
    for k in s.output_names:
        assert _close(outs[k], slow[k]) <= 1e-12, k
    for k in ("dte_sp1", "force_sp2_N", "y1"):
        assert _close(rates[k], signal_rate(s, k, tau, X, p)) <= 1e-12, k
    # the chunking (8192 points, the last one padded) is invisible: any sub-range gives the same values
    o2, r2 = along(s, tau[5:700], X[5:700], p, ["dte_sp1"], compiled=compiled)
    assert np.array_equal(o2["dte_sp1"], outs["dte_sp1"][5:700]) and np.array_equal(r2["dte_sp1"],
                                                                                  rates["dte_sp1"][5:700])


@pytest.mark.skipif(not _compiler_works(), reason="no C compiler")
def test_along_compiles_once_and_caches(fault, tmp_path):
    from casgear.dynamics.signals import _along_mapped

    s, _, _ = fault
    F, is_c = _along_mapped(s, ("dte_sp1",), True, tmp_path)
    assert is_c and F.is_a("External")
    assert len(list(tmp_path.glob("casgear_*.so"))) == 1
    assert _along_mapped(s, ("dte_sp1",), True, tmp_path)[0] is F


def test_rate_is_periodic_in_the_phase(fault):
    # the excitation's phase derivative is taken at the phase reduced modulo the excitation period:
    # the same state one thousand excitation periods later has the same rate (unreduced, phi +- 1e-6
    # lost ulp(phi)/2e-6 = 1e-7 of it at 18 000 cycles)
    s, p, sol = fault
    tau, X = sol.tau[:300], sol.X[:300]
    late = tau + 1000 * s.period_cycles * s.base_period(p)
    a, b = signal_rate(s, "dte_sp1", tau, X, p), signal_rate(s, "dte_sp1", late, X, p)
    assert _close(b, a) <= 1e-10


def test_the_parquet_holds_the_slow_path_values(tmp_path):
    out = tmp_path / "r"
    assert main(["simulate", "paper-fault", "--omega", "0.5", "--transient", "3", "--samples", "30",
                 "--steps-per-period", "64", "--method", "rk4", "--no-figures", "--out", str(out)]) == 0
    ts = pd.read_parquet(out / "paper-fault.timeseries.parquet")
    s = build_planetary(load_model("paper-fault"))
    p = s.p(omega=0.5)
    tau, X = ts["tau"].to_numpy(), ts[list(s.states)].to_numpy()
    slow = s.output(tau, X, p)
    for k, v in slow.items():
        col = ts[k].to_numpy()
        if k.startswith("contact_"):
            assert ts[k].dtype == np.int8 and np.array_equal(col, v), k
        else:
            assert _close(col, v) <= 1e-12, k
    assert _close(ts["dte_sp1_rate"].to_numpy(), signal_rate(s, "dte_sp1", tau, X, p)) <= 1e-12


# --------------------------------------------------------------------------------------
# figures: bounded vertices, the envelope kept
# --------------------------------------------------------------------------------------

def _trace(n: int):
    from casgear.plots.response import Trace

    T = 2 * np.pi
    tau = np.linspace(0, 2000 * T, n)
    rng = np.random.default_rng(3)
    amp = 1 + 0.3 * np.sin(tau / 97.0)  # a slowly breathing loop: the envelope comes from early periods too
    y = amp * np.cos(tau) + 0.01 * rng.normal(size=n)
    yd = -amp * np.sin(tau)
    y[n // 3] = 2.5  # one far excursion long before the end
    k = np.arange(0, n, n // 2000)
    return Trace(label="t", omega=1.0, backlash=2.0, section="mesh", period_cycles=1, T=T, signal="y",
                 signal_label="y", signal_unit="-", tau=tau, y=y, ydot=yd, tau_p=tau[k], y_p=y[k], ydot_p=yd[k])


@pytest.mark.parametrize("fig_name", ["phase_portrait_figure", "overview_figure"])
def test_phase_portraits_draw_a_bounded_line_and_the_whole_envelope(fig_name):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from casgear.plots import response

    tr = _trace(300_000)
    fig = getattr(response, fig_name)([tr])
    try:
        ax = fig.axes[0]
        sizes = [ln.get_xydata().shape[0] for ln in ax.get_lines()]
        assert max(sizes) <= response.PHASE_VERTICES
        (img,) = ax.get_images()
        x0, x1, y0, y1 = img.get_extent()
        assert (x0, x1) == (tr.y.min(), tr.y.max()) and (y0, y1) == (tr.ydot.min(), tr.ydot.max())
        mask = img.get_array()[..., 3] > 0
        # the far excursion, long before the line's span, is in the shade
        assert mask[:, -1].any() and mask[:, 0].any() and mask[0].any() and mask[-1].any()
        x_lo, x_hi = ax.get_xlim()
        assert x_lo <= tr.y.min() and x_hi >= tr.y.max()
    finally:
        plt.close(fig)
    # short records are one line, as before
    fig = response.phase_portrait_figure([_trace(20_000)])
    try:
        assert not fig.axes[0].get_images()
        assert max(ln.get_xydata().shape[0] for ln in fig.axes[0].get_lines()) == 20_000
    finally:
        plt.close(fig)


def test_occupancy_counts_every_point():
    from casgear.plots.response import occupancy

    rng = np.random.default_rng(0)
    x, y = rng.normal(size=50_000), rng.normal(size=50_000)
    x[7], y[9] = np.nan, np.inf
    mask, (x0, x1, y0, y1) = occupancy(x, y, bins=(40, 30))
    ok = np.isfinite(x) & np.isfinite(y)
    assert (x0, x1, y0, y1) == (x[ok].min(), x[ok].max(), y[ok].min(), y[ok].max())
    H, _, _ = np.histogram2d(y[ok], x[ok], bins=(30, 40), range=((y0, y1), (x0, x1)))
    assert np.array_equal(mask, H > 0)


@pytest.mark.parametrize("fig_name", ["time_history_figure", "spectrum_figure",
                                      pytest.param("overview_figure", marks=pytest.mark.slow)])  # ~7 s loaded
@pytest.mark.slow
def test_save_figure_png_has_the_pixels_of_savefig(tmp_path, fig_name):
    # save_figure draws a PNG in one pass (layout and rendering at once); savefig lays out, then renders
    import matplotlib

    matplotlib.use("Agg")
    from PIL import Image

    from casgear.dynamics.spectrum import amplitude_spectrum
    from casgear.plots import response
    from casgear.plots.base import save_figure

    tr = _trace(100_000)
    tr.spectrum = amplitude_spectrum(tr.y[-65536:], float(tr.tau[1] - tr.tau[0]))
    tr.f_mesh = 1 / tr.T
    fn = getattr(response, fig_name)
    fig = fn([tr])
    fig.savefig(tmp_path / "a.png", dpi=150)
    matplotlib.pyplot.close(fig)
    save_figure(fn([tr]), tmp_path / "b.png")
    with Image.open(tmp_path / "a.png") as ia, Image.open(tmp_path / "b.png") as ib:
        a, b, dpi = np.asarray(ia), np.asarray(ib), ib.info["dpi"]
    assert a.shape == b.shape and np.array_equal(a, b)
    assert dpi == pytest.approx((150, 150), abs=0.05)


@pytest.mark.parametrize("transient,samples,cycle0", [(0, 54, 7), (30, 36, 0), (3, 18, 5)])
def test_dense_simulation_integrates_the_kept_periods_once(fault, transient, samples, cycle0, monkeypatch):
    """A dense RK4 simulation used to advance every period and then integrate the kept ones again for
    their dense record, whose period ends replaced the advanced rows; now only the transient is
    advanced first.  The result is bit for bit the former one (the same steps from the same state:
    with a progress bar the former path still runs), and the kept periods go through the period map
    once: counted here."""
    import contextlib
    import io

    from casgear.solve import simulation

    s, p, _ = fault
    integ = RK4(64, compiled=False)
    with contextlib.redirect_stderr(io.StringIO()):
        two = simulate(s, p, transient=transient, samples=samples, cycle0=cycle0, integrator=integ, dense=True,
                       show_progress=True)
    real = simulation._advance
    periods = []

    def counted(solver, x0, p_, total, *a, **k):
        periods.append(total)
        return real(solver, x0, p_, total, *a, **k)

    monkeypatch.setattr(simulation, "_advance", counted)
    one = simulate(s, p, transient=transient, samples=samples, cycle0=cycle0, integrator=integ, dense=True)
    assert periods == [transient]
    for k in ("samples", "tau", "X", "x_final", "tau_samples", "cycles"):
        assert np.array_equal(getattr(one, k), getattr(two, k)), k
    assert one.status.ok and one.cycle_final == two.cycle_final == cycle0 + transient + samples
