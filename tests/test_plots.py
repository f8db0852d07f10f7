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


def test_special_point_labels_that_would_overlap_share_one():
    """Issue 23: the N - 1 = 3 Neimark-Sacker crossings of 4 identical planets land within 0.002 in
    Omega; their "NS" labels printed over each other.  Points closer than 2.5 % of the axes' span share
    one label with their count; a point further away keeps its own."""
    import matplotlib.pyplot as plt

    from casgear.plots.branches import _label_groups

    fig, ax = plt.subplots()
    ax.set_xlim(0.3, 1.0)
    ax.set_ylim(0.0, 4.0)
    x = np.array([0.6512, 0.6500, 0.6519, 0.90, 0.6505])
    y = np.array([2.00, 2.01, 2.02, 2.0, 3.5])  # the last one: same Omega, far away in the diagram
    groups = _label_groups(ax, x, y)
    assert sorted(c for _, c in groups) == [1, 1, 3]
    assert ((0.6500, 2.01), 3) in groups and ((0.90, 2.0), 1) in groups
    assert _label_groups(ax, np.array([]), np.array([])) == []
    plt.close(fig)
