"""The fit of the unknown parameters to the paper's interval ends (studies/paper_fit.py, docs/paper-fit.md).

Fast: the fitted model files load, say what they are, carry the fitted values they declare, and their
declared residuals are the declared ends minus the paper's; the interval-end logic on synthetic branches.
Slow: a fresh continuation of the default model gives its first period doubling (0.535), and a fresh
continuation of the *fitted model file* (its own b_c, b = 2) reproduces the declared first end.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from casgear.errors import InputError
from casgear.spec import load_model


@pytest.fixture(scope="module")
def pf():
    from casgear.report import load_study_module, studies_dir

    return load_study_module("paper_fit", studies_dir() / "paper_fit.py")


@pytest.fixture(scope="module")
def rec(pf):
    r = pf.declared_fit()
    assert r, "models/paper-fitted.toml carries no '# fit.' record"
    return r


def test_fitted_model_files_load_and_are_labelled(pf, rec):
    h, f = load_model("paper-fitted"), load_model("paper-fitted-fault")
    assert h.name == "paper-fitted" and not h.has_fault
    assert f.name == "paper-fitted-fault" and f.has_fault
    for spec in (h, f):
        assert "FITTED to the paper's reported interval ends" in spec.raw["meta"]["description"]
    # the fault file is the health file with the default chip
    for sec in ("gears", "bodies", "load", "mesh", "dynamics", "material", "planets"):
        assert h.raw[sec] == f.raw[sec], sec
    assert f.raw["fault"] == load_model("paper-fault").raw["fault"]


def test_declared_parameters_are_the_files_values_and_plausible(pf, rec):
    par = pf.Params(**rec["params"])
    raw = load_model("paper-fitted").raw
    assert raw["mesh"]["ste_amplitude_sun_planet_um"] == pytest.approx(par.ste_um, rel=1e-5)
    assert raw["mesh"]["ste_amplitude_ring_planet_um"] == pytest.approx(par.ste_um, rel=1e-5)
    assert raw["mesh"]["damping_ratio_sun_planet"] == pytest.approx(par.zeta, rel=1e-5)
    assert raw["mesh"]["damping_ratio_ring_planet"] == pytest.approx(par.zeta, rel=1e-5)
    assert raw["load"]["input_torque_N_m"] == pytest.approx(par.torque, rel=1e-5)
    assert raw["mesh"]["ste_phasing"] == par.phasing
    assert raw["dynamics"]["length_scale_m"] == pytest.approx(par.scale * 1e-5, rel=1e-5)
    for k, (lo, hi) in pf.RANGES.items():
        assert lo <= getattr(par, k) <= hi, k
    # everything else is the default model's
    d = load_model("paper-health").raw
    for sec in ("gears", "bodies", "material", "planets"):
        assert raw[sec] == d[sec], sec


def test_declared_residuals_are_ends_minus_paper(pf, rec):
    ends, res = rec["ends"], rec["residuals"]
    assert set(res) == set(pf.TARGETS)
    for k, t in pf.TARGETS.items():
        if ends.get(k) is None:
            assert res[k] is None
        else:
            assert res[k] == pytest.approx(ends[k] - t, abs=1e-12)
    assert ends["omega_p1_end"] is not None and math.isfinite(ends["omega_p1_end"])
    # the objective declared is the objective of the declared residuals
    r = {k: (float("nan") if v is None else v) for k, v in res.items()}
    assert rec["objective"] == pytest.approx(pf.objective(r), rel=1e-9)


def test_params_are_validated(pf):
    with pytest.raises(InputError, match="phasing"):
        pf.Params(phasing="random")
    with pytest.raises(InputError, match="zeta"):
        pf.Params(zeta=-0.1)
    ov = pf.Params(scale=0.5, torque=200.0).overrides()
    assert ov["dynamics.length_scale_m"] == pytest.approx(5e-6) and ov["load.input_torque_N_m"] == 200.0


def _fake_branch(values, stable, specials, bounds=(0.3, 1.6)):
    pts = [SimpleNamespace(stable=s) for s in stable]
    sps = [SimpleNamespace(kind=k, value=v, index=i) for k, v, i in specials]
    return SimpleNamespace(points=pts, values=np.asarray(values, float), special_points=sps, bounds=bounds)


def test_period1_end_is_where_the_union_of_stable_stretches_ends(pf):
    """An S-shaped branch: stable to a fold at 0.84, back (unstable) to 0.63, stable again 0.63..0.66 (a
    Neimark-Sacker there), unstable forward, stable 0.72..0.9: a cold-start sweep on the branch stays
    period-1 up to 0.9 (it jumps at the fold onto the stretch above), not to the first NS at 0.66."""
    v = [0.3, 0.5, 0.84, 0.7, 0.63, 0.66, 0.68, 0.72, 0.9, 1.0, 1.2, 1.3, 1.5]
    st = [True, True, True, False, True, True, False, True, True, False, True, True, False]
    br = _fake_branch(v, st, [("fold", 0.84, 2), ("neimark-sacker", 0.66, 5), ("period-doubling", 0.9, 8),
                              ("period-doubling", 1.25, 10)])
    cov = pf.covered(pf.stable_stretches(br))
    assert cov == [(0.3, 0.9), (1.2, 1.3)]
    assert pf.p1_end(br, 0.3) == (0.9, "period-doubling")
    assert pf.first_loss(br) == (0.66, "neimark-sacker")
    assert math.isnan(pf.p1_end(_fake_branch([0.3, 1.6], [True, True], []), 0.3)[0])  # stable to the bound


def test_first_loss_skips_folds_and_unstable_crossings(pf):
    v = [0.3, 0.4, 0.45, 0.44, 0.5, 0.6, 0.7]
    st = [True, True, False, True, True, False, False]
    # a fold pair inside the stable range, a PD on an unstable stretch first in the list is skipped
    br = _fake_branch(v, st, [("fold", 0.45, 1), ("period-doubling", 0.47, 2), ("period-doubling", 0.55, 4)])
    assert pf.first_loss(br) == (0.55, "period-doubling")
    assert pf.stable_stretches(br) == [(0.3, 0.4), (0.44, 0.5)]
    assert math.isnan(pf.first_loss(_fake_branch(v, st, [("fold", 0.45, 1)]))[0])


def test_window_and_bracket(pf):
    st = [(0.3, 0.6), (0.7, 0.705), (1.2, 1.4), (1.6, 1.7)]
    assert pf._window(st, 0.6, 1.28, 1.48) == (1.2, 1.4)
    assert pf._window(st, 1.5, 1.28, 1.48) == (1.6, 1.7)       # none overlaps: the nearest above
    assert all(math.isnan(x) for x in pf._window(st, 1.8, 1.28, 1.48))
    x = np.array([0.68, 0.684, 0.688, 0.692, 0.696])
    assert pf._bracket(x, [True, True, True, False, False], 0.690, rising=False) == (0.688, 0.692)
    assert pf._bracket(x, [False, False, True, True, True], 0.686, rising=True) == (0.688, 0.684)
    # the grid point at the end itself (rounded to 1e-6) is on the bifurcation: it counts on neither side
    assert pf._bracket(x, [True, True, False, False, False], 0.6880004, rising=False) == (0.684, 0.692)
    assert pf._bracket(x, [True, True, True, False, False], 0.6879996, rising=False) == (0.684, 0.692)


@pytest.mark.slow
def test_interval_end_of_the_default_model_is_its_period_doubling_where_the_sweep_ends(pf):
    """tests/test_continuation_gearbox.py: the branch's first PD along it is 0.5349 (stretch A), the cold
    sweep's period-1 ends at the PD of stretch C, where the union of stable stretches ends.  The exact
    flow has that PD at 0.5393722 (collocation; the jump-aligned event-located map, the default, within
    1e-6 of it: docs/events.md).  ``p1_end`` is the last stable point of the branch, so the exact PD lies
    between it and the branch's next point (one continuation step; 0.5387 on the uniform grid's
    first-order map, 0.5379 on its plain steps)."""
    branches = {}
    ends = pf.interval_ends(pf.DEFAULT, which=("omega",), omega_hi=0.56, branches=branches)
    assert ends["omega_p1_kind"] == "period-doubling"
    e, br = ends["omega_p1_end"], branches["omega"]
    i = int(np.flatnonzero(np.isclose(br.values, e, rtol=0, atol=1e-12))[0])
    nxt = float(br.values[i + 1])
    assert br.points[i].stable and not br.points[i + 1].stable
    assert e - 1e-6 <= 0.5393722 <= nxt + 1e-6, (e, nxt)


@pytest.mark.slow
def test_fitted_file_reproduces_its_declared_first_end(pf, rec):
    """The fitted model file (its own b_c, the paper's b = 2) continued afresh: the declared first end,
    which the fit computed on the default system with b scaled by s."""
    from casgear.model import build_planetary
    from casgear.orbits import continuation, find_orbit
    from casgear.solve import RK4

    e = rec["ends"]["omega_p1_end"]
    sysm = build_planetary(load_model("paper-fitted"))
    o = None
    for start in pf.OMEGA_STARTS:
        # the fit (fit.ends in the file) was computed on the plain uniform grid, before the event-located
        # map and the jump-aligned default grid (the file is the fit helper's: its numbers stay as computed)
        o = find_orbit(sysm, {"omega": start, "backlash": 2.0}, estimate_accuracy=False,
                       integrator=RK4(events=False, grid="uniform"))
        if o.ok and o.stable:
            break
    br = continuation(o, "omega", (start, 1.6), direction="forward", detect=pf.DETECT, max_steps=1500)
    assert br.stops["forward"] == "bound", br.stops
    v, kind = pf.p1_end(br, start)
    assert kind == rec["ends"]["omega_p1_kind"]
    assert v == pytest.approx(e, abs=1e-4)  # the same RK4 map in other length units


def test_claims_table_gets_the_fitted_column(tmp_path):
    """A study's ``fitted_claims`` fill the fitted-model column of another study's matching rows."""
    from casgear.report import Claim, StudyResult, claims_markdown, write_index

    a = StudyResult("fig06_09_omega", "A", claims=[Claim("Health: p1 to 0.69.", "to 0.536", "partly", where="Fig 6"),
                                                   Claim("Fault: similar.", "94 %", "yes", where="Fig 7")])
    b = StudyResult("paper_fit", "B", claims=[Claim("end", "0.535", "no", fitted="0.658", fitted_agree="partly")],
                    fitted_claims={"fig06_09_omega": [{"where": "Fig 6", "paper": "Health: p1 to 0.69.",
                                                       "ours": "to 0.66", "agree": "partly"}]})
    md = claims_markdown([a, b]).splitlines()
    assert md[0].endswith("fitted model | agree? (fitted) |")
    assert "| to 0.66 | **partly** |" in md[2]
    assert "(not run)" in md[3]
    assert "| 0.658 | **partly** |" in md[4]
    assert claims_markdown([a]).splitlines()[0].endswith("| agree? |")  # no fitted model: no column
    html = write_index(tmp_path, [a, b], {"mode": "smoke"}).read_text()
    assert "fitted model (models/paper-fitted.toml)" in html and "to 0.66" in html
