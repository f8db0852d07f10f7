"""Issue 21 item 6: every figure over Omega also in the model's mesh frequency (Hz) and input (carrier)
speed (rpm).  Before this, only `casgear sweep`'s own figures, the continuation and the design figures had
the axes: the sweeps of `casgear reproduce` (Figs 6, 7, 9, 10), the LLE figure on its own (Fig 8), the
basin fractions, the two-parameter motion maps and the codim-2 curves had none.

The oracle is :func:`casgear.model.speeds.operating_speeds`, the closed form f_m = Omega f_n and
n_c = 60 f_m / z_r: each secondary axis must show exactly the primary axis' Omega range in those units."""
import warnings

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from casgear import load_model  # noqa: E402
from casgear.model import build_planetary  # noqa: E402
from casgear.model.speeds import operating_speeds, speed_meta  # noqa: E402
from casgear.plots.base import SPEED_LABELS, has_speed_axes  # noqa: E402

RPM = "input (carrier) speed [rpm], z_r = 54"


@pytest.fixture(scope="module")
def health():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_planetary(load_model("paper-health"))


@pytest.fixture(scope="module")
def sweeps(health):
    from casgear.dynamics import sweep

    one = sweep(health, {"omega": [0.4, 0.5, 0.6], "backlash": 2.0}, transient=20, samples=8, workers=1,
                lyapunov=True, show_progress=False)
    two = sweep(health, {"omega": [0.4, 0.6], "backlash": [1.0, 2.0]}, transient=20, samples=8, workers=1,
                show_progress=False)
    return one, two


def _speed_children(ax):
    """``{label: (lo, hi)}`` of the secondary axes of ``ax`` (after a draw)."""
    ax.figure.canvas.draw()
    return {c.get_xlabel(): c.get_xlim() for c in ax.child_axes if c.get_xlabel()}


def _assert_exact(ax, system):
    """The Hz and rpm axes of ``ax`` span its Omega range in the model's units (closed form)."""
    got = _speed_children(ax)
    lo, hi = ax.get_xlim()
    s = operating_speeds(system, [lo, hi])
    assert set(got) == {SPEED_LABELS[0], RPM}
    assert got[SPEED_LABELS[0]] == pytest.approx(tuple(s.mesh_hz), rel=1e-12)
    assert got[RPM] == pytest.approx(tuple(s.carrier_rpm), rel=1e-12)
    assert got[RPM][0] == pytest.approx(60 * got[SPEED_LABELS[0]][0] / 54, rel=1e-12)   # z_r = 54 teeth per turn
    # and not only the code's own conversion: the default gearbox's f_n = w_n / 2 pi = 9659.8 Hz
    # (docs/gears.md, the operating_speeds example; the model file's values)
    assert got[SPEED_LABELS[0]] == pytest.approx((lo * 9659.83, hi * 9659.83), rel=1e-5)


def test_a_sweep_keeps_its_models_speeds(health, sweeps):
    """`casgear.dynamics.sweep` records what the figures need (the CLI used to add it itself), and a
    caller's own meta still wins."""
    from casgear.dynamics import sweep

    from casgear.io import jsonable

    one, _ = sweeps
    assert one.meta["speeds"] == jsonable(speed_meta(health)) and one.meta["speeds"]["scales"]["f_n"] > 0
    given = sweep(health, {"omega": [0.5], "backlash": 2.0}, transient=2, samples=2, workers=1,
                  show_progress=False, meta={"speeds": None})
    assert given.meta["speeds"] is None


def test_bifurcation_and_lle_figures_over_omega(health, sweeps):
    from casgear.plots import plot_bifurcation
    from casgear.plots.bifurcation import plot_lle

    one, _ = sweeps
    fig = plot_bifurcation(one)
    top = [a for a in fig.axes if a.child_axes]
    assert len(top) == 1                                   # over the first diagram only
    _assert_exact(top[0], health)
    plt.close(fig)

    fig = plot_lle(one)                                    # a figure of its own (Fig 8)
    _assert_exact(fig.axes[0], health)
    assert fig.axes[0].get_xlabel() == r"$\Omega = \omega_m/\omega_n$"
    plt.close(fig)
    fig, ax = plt.subplots()
    plot_lle(one, ax=ax)                                   # a panel of another figure: that figure's choice
    assert not has_speed_axes(ax)
    plot_lle(one, ax=ax, speeds=True)
    assert has_speed_axes(ax)
    plt.close(fig)


def test_a_healthy_and_a_chipped_model_share_the_axes(health, sweeps):
    """The report's pairs (Figs 8, 9: health beside fault) are one gearbox: their speed records differ
    by the fault entry only, so they share the Hz and rpm axes (Fig 8 had none: the whole records were
    compared); another f_n or ring has another scale, and then no common axis is drawn."""
    import copy

    from casgear.dynamics import SweepResult
    from casgear.plots.bifurcation import _shared_speeds, plot_lle

    one, _ = sweeps

    def twin(edit):
        meta = copy.deepcopy(one.meta)
        edit(meta["speeds"])
        return SweepResult(one.points.assign(model="fault"), one.samples, meta, None, True)

    chipped = twin(lambda s: s["gear_set"].update(fault={"type": "tip_chip", "gear": "sun", "depth_m": 0.0015}))
    assert chipped.meta["speeds"] != one.meta["speeds"]
    assert _shared_speeds([one, chipped]) == one.meta["speeds"]
    fig = plot_lle([one, chipped])
    _assert_exact(fig.axes[0], health)
    plt.close(fig)
    other_fn = twin(lambda s: s["scales"].update(f_n=2 * s["scales"]["f_n"]))
    other_ring = twin(lambda s: s["gear_set"].update(teeth_ring=72))
    assert _shared_speeds([one, other_fn]) is None and _shared_speeds([one, other_ring]) is None
    fig = plot_lle([one, other_fn])
    assert not has_speed_axes(fig.axes[0])
    plt.close(fig)


def test_two_parameter_figures(health, sweeps):
    """The motion map over (Omega, b) and the codim-2 curves drawn over it: one pair of axes, not two."""
    from casgear.plots.bifurcation import plot_motion_map
    from casgear.plots.branches import plot_codim2

    _, two = sweeps
    fig = plot_motion_map(two)
    _assert_exact(fig.axes[0], health)
    plt.close(fig)
    curve = pd.DataFrame({"kind": ["fold"] * 3, "s": [0.0, 1.0, 2.0], "i": [0, 1, 2],
                          "omega": [0.45, 0.5, 0.55], "backlash": [1.2, 1.5, 1.8]})
    curve.attrs.update(p1="omega", p2="backlash")
    fig = plot_codim2(curve, sweep=two, title="a fold curve")
    ax = fig.axes[0]
    _assert_exact(ax, health)
    assert sum(c.get_xlabel() == SPEED_LABELS[0] for c in ax.child_axes) == 1
    from matplotlib.legend import Legend

    legends = [c for c in ax.get_children() if isinstance(c, Legend)]
    assert len(legends) == 2                               # the motion colours kept beside the curve's

    # the title above the two secondary axes, not on them
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    assert ax.title.get_window_extent(r).y0 >= max(c.get_tightbbox(r).y1 for c in ax.child_axes) - 1
    plt.close(fig)
    fig = plot_motion_map(two)
    assert fig.axes[0].get_title() == "paper-health: motion type"      # the model's name, not the System's
    plt.close(fig)
    # curves layered by hand, two calls on one axes: the motion legend once and one legend of all the curves
    # (the first call's curve legend is not kept beside it: the review found it doubled)
    fig = plot_codim2(curve, sweep=two)
    plot_codim2(curve.assign(kind="period-doubling"), ax=fig.axes[0])
    legends = [c for c in fig.axes[0].get_children() if isinstance(c, Legend)]
    texts = sorted([t.get_text() for t in leg.get_texts()] for leg in legends)
    assert len(legends) == 2 and ["fold curve", "period-doubling curve"] in texts and ["fold curve"] not in texts
    plt.close(fig)


def test_basin_fractions_over_omega_not_over_b(health):
    from casgear.dynamics import attractor_continuation
    from casgear.plots import plot_fractions
    from casgear.solve import static_state

    p = health.p_vector({"omega": 0.5, "backlash": 2.0})
    box = {n: (x - 0.2, x + 0.2) for n, x in zip(health.states, static_state(health, p))}
    df = attractor_continuation(health, "omega", [0.42, 0.44], p={"backlash": 2.0}, samples=6, box=box, seed=1)
    assert df.attrs["speeds"] == speed_meta(health)
    fig = plot_fractions(df, "omega", title="fractions")
    _assert_exact(fig.axes[0], health)
    plt.close(fig)
    fig = plot_fractions(df, "omega", speeds=False)
    assert not has_speed_axes(fig.axes[0])
    plt.close(fig)
    renamed = df.rename(columns={"omega": "backlash"})     # another parameter: no Omega axis to convert
    fig = plot_fractions(renamed, "backlash")
    assert not has_speed_axes(fig.axes[0])
    plt.close(fig)
    assert np.isfinite(df["fraction"]).all()


def test_the_paper_fit_stability_chart(health):
    """The report's stability chart (studies/paper_fit.py, the full run's `paper_fit_stability_chart`): every
    panel is over Omega at b = 2 and gets the healthy model's axes (no scanned parameter changes f_n)."""
    from casgear.report import load_study_module, studies_dir

    pf = load_study_module("paper_fit", studies_dir() / "paper_fit.py")
    rows = [{"param": k, "value": v, "omega_p1_end": 0.69} for k, vals in pf.SCAN.items() for v in vals]
    stretches = [{"sweep": "omega", "param": k, "value": vals[0], "lo": 0.3, "hi": 0.69} for k, vals in pf.SCAN.items()]
    fig = pf._chart_figure({"rows": rows, "stretches": stretches}, health)
    panels = [a for a in fig.axes if a.get_xlabel().startswith("Omega")]
    assert len(panels) == len(pf.SCAN)
    for ax in panels:
        _assert_exact(ax, health)
    plt.close(fig)
