"""casgear.plots draws any System: a Duffing Solution, a Duffing sweep, the gearbox."""
import matplotlib

matplotlib.use("Agg")  # the tests choose the backend, as the CLI does; casgear.plots does not

import numpy as np
import pytest

from casgear.dynamics import attractor, sweep
from casgear.model.examples import duffing
from casgear.plots import (FIGURES, Trace, plot_bifurcation, plot_lle, plot_phase_portrait, plot_poincare,
                           plot_time_history, save_figure)
from casgear.solve import RK4, simulate

RK = RK4(32, compiled=False)


def _pixels(fig, path):
    import matplotlib.image as mpimg

    save_figure(fig, path, dpi=60)
    img = mpimg.imread(path)
    return float(np.std(img[..., :3]))  # a blank canvas has zero spread


@pytest.mark.slow
def test_duffing_solution_and_attractor_draw(tmp_path):
    s = duffing(alpha=1.0, beta=0.1)
    sol = simulate(s, x0=[0.1, 0.0], transient=20, samples=12, integrator=RK, dense=True)
    for k, fn in enumerate((plot_time_history, plot_phase_portrait, plot_poincare)):
        assert _pixels(fn(sol), tmp_path / f"s{k}.png") > 0
    a = attractor(s, transient=20, samples=12, integrator=RK)
    assert _pixels(plot_poincare(a), tmp_path / "a.png") > 0
    # the simulate figures from a Duffing Solution (no omega/backlash, no spectrum needed)
    tr = Trace.from_solution(s, sol)
    assert tr.signal == "x" and tr.backlash is None and "b =" not in tr.title()
    for stem in ("time_history", "phase_portrait", "poincare_map", "overview"):
        assert _pixels(FIGURES[stem]([tr]), tmp_path / f"{stem}.png") > 0
    assert not list(tmp_path.glob(".*")), "temporary files left behind"


def test_duffing_sweep_draws(tmp_path):
    s = duffing(alpha=1.0, beta=0.1)
    res = sweep(s, {"gamma": np.linspace(0.2, 0.4, 4)}, transient=20, samples=10, integrator=RK, workers=1,
                lyapunov=True, show_progress=False)
    assert _pixels(plot_bifurcation(res), tmp_path / "b.png") > 0
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    assert plot_bifurcation(res, ax=ax) is fig and plot_lle(res, ax=ax) is fig
    assert _pixels(fig, tmp_path / "b2.png") > 0


def test_gearbox_solution_draws(tmp_path):
    from casgear.model.planetary import AnalyticTVMS, build_planetary
    from casgear.spec import load_model

    spec = load_model("paper-health")
    gb = build_planetary(spec, tvms=AnalyticTVMS(3, 4e8, 5e8))
    sol = simulate(gb, {"omega": 0.5}, transient=10, samples=6, integrator=RK, dense=True)
    tr = Trace.from_solution(gb, sol, "dte_sp1")
    assert tr.omega == pytest.approx(0.5) and tr.signal_label.startswith("DTE sun-planet")
    assert _pixels(FIGURES["overview"]([tr, tr]), tmp_path / "g.png") > 0
    assert _pixels(plot_phase_portrait(sol, "dte_sp1", "y1", system=gb), tmp_path / "g2.png") > 0
