"""design_along (casgear.diagnosis.design): the design outputs along a sweep and a continued branch.

Oracles: at a stable periodic operating point the sweep's attractor (after 500 mesh periods of
transient, |mu|^500 < 1e-100 of the start's distance) is the periodic orbit, so the outputs of one
simulated revolution equal those of the exact orbit found independently by Newton
(find_orbit -> sensor_signal -> design_outputs), to the attractor's distance from the orbit
(round-off: 1e-12 relative at most here), for any number of revolutions, on the sweep's own
integrator and parameters (a non-default backlash, 64 RK4 steps, the fault model's 18-period
orbit); on a chaotic attractor the first revolution is the same deterministic record whatever the
number of revolutions, so the peaks over three revolutions are >= those of one (exact, on any
machine); along a branch every orbit's outputs equal those of the orbit Newton finds at its
parameter value; the dynamic factor is the raw peak of the mesh force over the static one at the
point's load (the mean force of every mesh, by torque balance): checked against the raw record
of an orbit whose period does not divide a carrier revolution (there the time-synchronous
average's peak is 6-9 % lower) and at load 2.
"""
import numpy as np
import pytest

from casgear.diagnosis import design_along, design_outputs, sensor_signal
from casgear.errors import InputError


@pytest.fixture(scope="module")
def health():
    from casgear.model import build_planetary
    from casgear.spec import load_model

    return build_planetary(load_model("paper-health"))


@pytest.fixture(scope="module")
def swept(health):
    from casgear.dynamics import sweep

    # 0.45, 0.5: stable period-1 (|mu| 0.50, 0.45); 0.75: chaotic at b = 2 (largest Lyapunov exponent ~ +0.06)
    return sweep(health, {"omega": np.array([0.45, 0.5, 0.75]), "backlash": 2.0}, transient=500, samples=20,
                 workers=1)


def _orbit_design(system, omega):
    from casgear.orbits import find_orbit

    o = find_orbit(system, {"omega": omega, "backlash": 2.0}, periods=1, estimate_accuracy=False)
    assert o.ok and o.stable
    return design_outputs(sensor_signal(system, o))


def test_sweep_points_equal_the_exact_orbits_outputs(health, swept):
    d = design_along(health, swept)
    assert list(d.omega) == [0.45, 0.5, 0.75] and (d.status == "ok").all() and (d.revolutions == 1).all()
    assert {"mesh_hz", "carrier_rpm", "kv_sp", "kv_rp", "kv_sp1", "separated_rp2", "back_sp3",
            "dte_pp_um_sp1", "dte_max_um_rp1"} <= set(d.columns)
    for w in (0.45, 0.5):
        ref = _orbit_design(health, w)
        row = d[d.omega == w].iloc[0]
        for k, v in ref.items():
            assert row[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    kv = d[[c for c in d.columns if c.startswith("kv_")]].to_numpy(float)
    assert np.all(kv >= 1.0)


def test_several_revolutions(health, swept):
    one = design_along(health, swept)
    three = design_along(health, swept, revolutions=3)
    assert (three.revolutions == 3).all()
    per = [c for c in one.columns if c.startswith(("kv_", "dte_", "separated_", "back_"))]
    for w in (0.45, 0.5):                                   # periodic: every revolution the same
        a, b = one[one.omega == w].iloc[0], three[three.omega == w].iloc[0]
        for c in per:
            assert b[c] == pytest.approx(a[c], rel=1e-9, abs=1e-12), c
    # the chaotic attractor: only what holds exactly on any machine (its trajectory does not)
    a, b = one[one.omega == 0.75].iloc[0], three[three.omega == 0.75].iloc[0]
    peaks = [c for c in per if c.startswith(("kv_", "dte_"))]
    assert all(b[c] >= a[c] for c in peaks)                 # the first revolution is the same record
    frac = [c for c in per if c.startswith(("separated_", "back_"))]
    assert all(0.0 <= b[c] <= 1.0 for c in frac) and b.separated_rp1 > 0      # the meshes separate there


def test_branch_orbits_equal_newtons(health):
    from casgear.orbits import continuation, find_orbit

    o = find_orbit(health, {"omega": 0.45, "backlash": 2.0}, periods=1, estimate_accuracy=False)
    br = continuation(o, "omega", (0.45, 0.5), ds=0.02, direction="forward")
    d = design_along(health, br)
    assert len(d) == len(br.points) >= 3 and list(d.step) == list(range(len(d)))
    assert (d.branch == br.label).all() and d.stable.all()
    for _, row in d.iloc[1::3].iterrows():                  # orbits the continuation found (row 0 is the seed)
        ref = _orbit_design(health, float(row.omega))
        for k in ("kv_sp", "kv_rp", "dte_pp_um_sp1", "separated_rp1", "mesh_hz"):
            assert row[k] == pytest.approx(ref[k], rel=1e-7), k
    from casgear.model import build_planetary
    from casgear.spec import load_model

    other = build_planetary(load_model("paper-health", ["load.input_torque_N_m=400"]))
    with pytest.raises(InputError, match="model hash"):                 # the same name, other values
        design_along(other, br)


def test_a_point_that_is_not_ok_has_no_values(health, swept):
    import dataclasses

    pts = swept.points.copy()
    pts.loc[pts.omega == 0.5, "status"] = "diverged"
    d = design_along(health, dataclasses.replace(swept, points=pts))
    row = d[d.omega == 0.5].iloc[0]
    assert row.status == "diverged" and np.isnan(row.kv_sp) and "not run" in row.design_status
    assert np.isfinite(d[d.omega == 0.45].iloc[0].kv_sp)


def test_bad_input(health, swept):
    from casgear.model import build_planetary
    from casgear.spec import load_model

    with pytest.raises(InputError, match="revolutions = 0"):
        design_along(health, swept, revolutions=0)
    with pytest.raises(InputError, match="revolutions = 1.5"):
        design_along(health, swept, revolutions=1.5)
    fault = build_planetary(load_model("paper-fault"))
    with pytest.raises(InputError, match="the sweep holds the models"):
        design_along(fault, swept)
    with pytest.raises(InputError, match="must be a SweepResult"):
        design_along(health, [1, 2])
    other = build_planetary(load_model("paper-health", ["load.input_torque_N_m=400"]))
    assert other.name == health.name
    with pytest.raises(InputError, match="model hash"):                 # the same name, other values
        design_along(other, swept)


def test_cli_sweep_and_continue_write_the_design_table(tmp_path, health):
    """``casgear sweep --design`` and ``casgear continue --design``: design.parquet, one row per point or
    orbit, the exact orbit's K_v at a stable point; a rerun without --design removes the former table
    (it would not match the new points)."""
    import pandas as pd

    from casgear.cli.main import main

    sw = tmp_path / "sw"
    argv = ["sweep", "paper-health", "--param", "omega", "--range", "0.45", "0.5", "--points", "2", "--fix",
            "backlash=2", "--transient", "500", "--samples", "20", "--out", str(sw), "--no-figures", "--quiet"]
    assert main(argv + ["--design"]) == 0
    d = pd.read_parquet(sw / "design.parquet")
    assert list(d.omega) == [0.45, 0.5] and (d.revolutions == 1).all()
    assert d.kv_sp.iloc[0] == pytest.approx(_orbit_design(health, 0.45)["kv_sp"], rel=1e-9)
    assert main(argv + ["--design", "0"]) == 2                     # refused before any work:
    assert (sw / "design.parquet").exists()                         # the finished table is kept
    assert main(argv) == 0 and not (sw / "design.parquet").exists()
    co = tmp_path / "co"
    assert main(["continue", "paper-health", "--param", "omega", "--range", "0.45", "0.47", "--start", "0.45",
                 "--fix", "backlash=2", "--design", "--out", str(co), "--no-figures", "--quiet"]) == 0
    c = pd.read_parquet(co / "design.parquet")
    assert len(c) >= 2 and (c.branch == "P1").all() and c.stable.all()
    row = c.iloc[0]
    assert row.kv_rp == pytest.approx(_orbit_design(health, float(row.omega))["kv_rp"], rel=1e-7)
    # a rerun without --design: the former table goes (it would not match the new branch)
    assert main(["continue", "paper-health", "--param", "omega", "--range", "0.45", "0.46", "--start", "0.45",
                 "--fix", "backlash=2", "--out", str(co), "--no-figures", "--quiet"]) == 0
    assert not (co / "design.parquet").exists()
    # a fresh sweep into the directory clears it with the former points, before it computes anything
    assert main(argv + ["--design"]) == 0 and (sw / "design.parquet").exists()
    from casgear.dynamics import sweep

    sweep(health, {"omega": np.array([0.45]), "backlash": 2.0}, transient=10, samples=2, workers=1, out=sw)
    assert not (sw / "design.parquet").exists()
    # with figures: design.png next to the table (and gone with it)
    assert main([a for a in argv if a != "--no-figures"] + ["--design"]) == 0
    assert (sw / "design.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(argv) == 0 and not (sw / "design.png").exists()


def test_the_sweeps_own_parameters_integrator_and_model(health):
    """A backlash other than the default (the sweep's base vector, not the System's defaults), 64 RK4 steps
    (the sweep's integrator, not the default 256) and the fault model's 18-period orbit (started on a
    whole carrier revolution, 54 mesh cycles, from the sweep's final cycle)."""
    from casgear.dynamics import sweep
    from casgear.model import build_planetary
    from casgear.orbits import find_orbit
    from casgear.solve import RK4
    from casgear.spec import load_model

    def orbit(system, w, b, k, integ=None):
        o = find_orbit(system, {"omega": w, "backlash": b}, periods=k, estimate_accuracy=False, integrator=integ)
        assert o.ok and o.stable
        return design_outputs(sensor_signal(system, o))

    r = sweep(health, {"omega": np.array([0.45]), "backlash": 1.5}, transient=500, samples=10, workers=1,
              integrator=RK4(64))
    row = design_along(health, r).iloc[0]
    ref, ref256 = orbit(health, 0.45, 1.5, 1, RK4(64)), orbit(health, 0.45, 1.5, 1)
    assert row.kv_rp == pytest.approx(ref["kv_rp"], rel=1e-9) and row.kv_rp != pytest.approx(ref256["kv_rp"],
                                                                                                 rel=1e-7)
    from casgear.orbits import seed_from_sweep

    plain = sweep(health, {"omega": np.array([0.45]), "backlash": 1.5}, transient=50, samples=2, workers=1,
                  integrator=RK4(64, events=False))
    assert seed_from_sweep(plain, 0)["integrator"].as_dict()["events"] is False     # not the default's True
    fault = build_planetary(load_model("paper-fault"))
    rf = sweep(fault, {"omega": np.array([0.5]), "backlash": 2.0}, transient=540, samples=7, workers=1)
    rowf = design_along(fault, rf).iloc[0]
    reff = orbit(fault, 0.5, 2.0, 18)
    for k in ("kv_sp", "kv_sp1", "kv_rp2", "dte_pp_um_sp1", "separated_rp1"):
        assert rowf[k] == pytest.approx(reff[k], rel=1e-8, abs=1e-12), k


def test_dynamic_factor_is_the_raw_peak_over_the_static_force_at_the_load(health):
    from casgear.diagnosis import mesh_forces
    from casgear.orbits import find_orbit

    # a period-4 orbit (Omega 0.645, b = 2): its signal period, lcm(4, 54) = 108 mesh cycles, is two carrier
    # revolutions, whose average has lower peaks than the record
    o = find_orbit(health, {"omega": 0.645, "backlash": 2.0}, periods=4, estimate_accuracy=False)
    assert o.ok
    sig = sensor_signal(health, o)
    assert sig.revolutions == 2
    _, out, _, _ = mesh_forces(health, o)
    d = design_outputs(sig)
    F0 = sig.static_mesh_force_N
    for m in ("sp1", "rp2"):
        f = np.asarray(out[f"force_{m}_N"])
        assert d[f"kv_{m}"] == pytest.approx(f.max() / F0, rel=1e-12)
        assert np.max(sig.forces[f"force_{m}_N"]) < 0.97 * f.max()           # the average's peak is lower
        dte = np.asarray(out[f"dte_{m}_m"])
        assert d[f"dte_pp_um_{m}"] == pytest.approx(1e6 * (dte.max() - dte.min()), rel=1e-12)
        c = np.rint(np.asarray(out[f"contact_{m}"]))
        assert d[f"separated_{m}"] == pytest.approx(np.mean(c == 0), abs=1e-15)
    # load 2: both torques doubled, the static force too (the mean force of every mesh, torque balance)
    for load in (1.0, 2.0):
        o = find_orbit(health, {"omega": 0.45, "backlash": 2.0, "load": load}, periods=1, estimate_accuracy=False)
        sig = sensor_signal(health, o)
        _, out, _, _ = mesh_forces(health, o)
        for m in ("sp1", "rp1"):
            # the mean of 256 samples a mesh period over a force that jumps with the TVMS: within
            # sum |jump| / (2 S) ~ 3e-3 of the exact mean (tests/test_diagnosis.py); 1.6e-3 measured
            assert np.mean(out[f"force_{m}_N"]) / sig.static_mesh_force_N == pytest.approx(1.0, abs=3e-3)
        assert design_outputs(sig)["kv_rp1"] == pytest.approx(np.max(out["force_rp1_N"]) / sig.static_mesh_force_N,
                                                              rel=1e-12)
    import dataclasses

    d0 = design_outputs(dataclasses.replace(sig, static_mesh_force_N=0.0))       # no torque: no dynamic factor
    assert np.isnan(d0["kv_rp1"]) and np.isfinite(d0["dte_pp_um_rp1"])


def test_design_figure_draws_the_table(health, swept):
    """The figure's points are the table's values (K_v of each mesh kind, the largest fractions and DTE
    ranges), periodic points filled and the others hollow, Omega also in mesh Hz and input rpm."""
    import matplotlib.pyplot as plt

    from casgear.plots.diagnosis import design_figure

    d = design_along(health, swept)
    fig = design_figure(d, health)
    axes = [a for a in fig.axes if a.get_ylabel()]
    assert len(axes) == 3 and "K_v" in axes[0].get_ylabel()
    labels = " ".join(c.get_xlabel() for a in fig.axes for c in [a, *a.child_axes])
    assert "mesh frequency [Hz]" in labels and "rpm" in labels
    filled = {ln.get_label(): ln for ln in axes[0].lines if ln.get_label() in ("sun-planet", "ring-planet")}
    periodic = d.label.str.startswith("period-").to_numpy()
    for name, col in (("sun-planet", "kv_sp"), ("ring-planet", "kv_rp")):
        x, y = filled[name].get_data()
        np.testing.assert_array_equal(x, d.omega.to_numpy()[periodic])
        np.testing.assert_array_equal(y, d[col].to_numpy()[periodic])
    dte = [ln for ln in axes[2].lines if ln.get_label() == "ring-planet"][0].get_ydata()
    cols = [c for c in d.columns if c.startswith("dte_pp_um_rp")]
    np.testing.assert_array_equal(dte, d[cols].max(axis=1).to_numpy()[periodic])
    plt.close(fig)
