"""design_along (casgear.diagnosis.design): the design outputs along a sweep and a continued branch.

Oracles: at a stable periodic operating point the sweep's attractor (after 500 mesh periods of
transient, |mu|^500 < 1e-100 of the start's distance) is the periodic orbit, so the outputs of one
simulated revolution equal those of the exact orbit found independently by Newton
(find_orbit -> sensor_signal -> design_outputs), to the attractor's distance from the orbit
(round-off: 1e-12 relative at most here) and for any number of revolutions (each repeats the
orbit); on a chaotic attractor the first revolution is the same deterministic record whatever
the number of revolutions, so the peaks over three revolutions are >= those of one; along a branch every orbit's outputs equal those of the orbit
Newton finds at the same parameter value; the static mesh force is the mean one (torque
balance), so every dynamic factor is >= 1.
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

    # 0.45, 0.5: stable period-1 (|mu| 0.50, 0.45); 0.75: chaotic at b = 2 (LLE +0.05)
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
    assert any(b[c] > a[c] for c in peaks)                  # and a longer window reaches higher
    frac = [c for c in per if c.startswith(("separated_", "back_"))]
    assert all(0.0 <= b[c] <= 1.0 for c in frac) and any(b[c] > 0 for c in frac)   # it rattles there


def test_branch_orbits_equal_newtons(health):
    from casgear.orbits import continuation, find_orbit

    o = find_orbit(health, {"omega": 0.45, "backlash": 2.0}, periods=1, estimate_accuracy=False)
    br = continuation(o, "omega", (0.45, 0.5), ds=0.02, direction="forward")
    d = design_along(health, br)
    assert len(d) == len(br.points) >= 3 and list(d.step) == list(range(len(d)))
    assert (d.branch == br.label).all() and d.stable.all()
    for _, row in d.iloc[[0, -1]].iterrows():
        ref = _orbit_design(health, float(row.omega))
        for k in ("kv_sp", "kv_rp", "dte_pp_um_sp1", "separated_rp1", "mesh_hz"):
            assert row[k] == pytest.approx(ref[k], rel=1e-7), k


def test_a_point_that_is_not_ok_has_no_values(health, swept):
    import dataclasses

    pts = swept.points.copy()
    pts.loc[pts.omega == 0.5, "status"] = "diverged"
    d = design_along(health, dataclasses.replace(swept, points=pts))
    row = d[d.omega == 0.5].iloc[0]
    assert row.status == "diverged" and np.isnan(row.kv_sp)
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
