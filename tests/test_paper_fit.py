"""The fit of the unknown parameters to the paper's interval ends (studies/paper_fit.py, docs/paper-fit.md).

Fast: the fitted model files load, say what they are, carry the fitted values they declare, their
declared residuals and score follow from the declared ends, and a protocol recomputation of the model file
at the two grid values next to its first end reproduces it; the interval-end logic on synthetic branches;
the protocol search's scoring on synthetic classified sweeps with known ends and its design's coverage.
Slow: a fresh continuation of the default model gives its period doubling where the union of its stable
stretches ends.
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
    """The record of the protocol search (studies/paper_search.py) names the file's own values, inside the
    search's stated ranges; everything else is the default model's."""
    pt = pf.fitted_point()
    assert pt is not None, "models/paper-fitted.toml carries no record of the protocol search"
    ps = pf.search_module()
    raw = load_model("paper-fitted").raw
    m = raw["mesh"]
    assert m["ste_amplitude_sun_planet_um"] == pytest.approx(pt.ste_um, rel=1e-5)
    assert m["ste_amplitude_ring_planet_um"] == pytest.approx(pt.ste_um, rel=1e-5)
    assert m["damping_ratio_sun_planet"] == pytest.approx(pt.zeta_sp, rel=1e-5)
    assert m["damping_ratio_ring_planet"] == pytest.approx(pt.zeta_rp, rel=1e-5)
    assert m["ste_phasing"] == pt.phasing
    assert m["ste_phase_deg"] == pytest.approx(pt.ste_phase_deg % 360, abs=1e-4)
    assert raw["load"]["input_torque_N_m"] == pytest.approx(rec["torque"]) == ps.TORQUE
    assert raw["dynamics"]["length_scale_m"] == pytest.approx(pt.scale * 1e-5, rel=1e-5)
    for k, (lo, hi, ax) in ps.RANGES.items():
        v = getattr(pt, k)
        assert (v in (lo, hi)) if ax == "cat" else (lo <= v <= hi), k
    d = load_model("paper-health").raw
    for sec in ("gears", "bodies", "material", "planets"):
        assert raw[sec] == d[sec], sec


def test_declared_residuals_and_score_follow_from_the_declared_ends(pf, rec):
    """Residual = end - paper; R_omega, R_b, J are the scoring of those ends (paper_search.score); the
    protocol is the paper's (500 transient periods, step 0.01) on the aligned event-located map."""
    ps = pf.search_module()
    ends, res = rec["ends"], rec["residuals"]
    assert set(res) == set(pf.TARGETS) == set(ps.TARGETS)
    for k, t in pf.TARGETS.items():
        if ends.get(k) is None:
            assert res[k] is None
        else:
            assert res[k] == pytest.approx(ends[k] - t, abs=1e-12)
    sc = ps.score({k: (float("nan") if v is None else v) for k, v in ends.items()})
    for k in ("R_omega", "R_b", "J"):
        assert rec[k] == pytest.approx(sc[k], rel=1e-12), k
    pr = rec["protocol"]
    assert pr["transient"] == 500 and pr["samples"] == 200
    assert pr["grids"]["omega"][2] == 0.01 and pr["grids"]["backlash"][2] == 0.01
    assert "aligned" in pr["map"] and "events=True" in pr["map"]
    # the acceptance: the cold-start Omega sweep leaves period-1 within 0.03 of 0.69
    assert abs(ends["omega_p1_end"] - 0.69) <= 0.03


def test_fitted_file_reproduces_its_declared_first_end_by_the_protocol(pf, rec):
    """A recomputation of one cheap end: the model file itself (its own b_c, the paper's b = 2), cold
    starts with 500 transient periods on the aligned event-located map, at the two values of the 0.0025
    grid next to the declared fine first end: period-1 below, not period-1 above, as the header says."""
    ps = pf.search_module()
    e, labels = rec["fine"]["omega_p1_end"]
    assert e is not None
    x = [e - ps.FINE_STEP / 2, e + ps.FINE_STEP / 2]
    lab = ps.file_labels("paper-fitted", "omega", x)
    assert lab[0] == ps.P1 and lab[1] != ps.P1, lab
    # the same labels as the declared 0.0025-grid check at those values
    declared = ps.expand(labels)
    vals = np.round(rec["ends"]["omega_p1_end"] + ps.FINE_STEP * (np.arange(-ps.FINE_N, ps.FINE_N) + 0.5), 6)
    for v, lb in zip(x, lab):
        j = int(np.argmin(np.abs(vals - v)))
        assert abs(vals[j] - v) < 1e-6 and declared[j] == lb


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


# ---------------------------------------------------------------------------
# the global search by the paper's protocol (studies/paper_search.py, issue 22)
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ps():
    import importlib.util
    import sys

    from casgear.report import studies_dir

    spec = importlib.util.spec_from_file_location("casgear_studies.paper_search", studies_dir() / "paper_search.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def _labels(x, p1):
    return [("period-1 (mesh)" if p1(v) else "chaotic") for v in x]


def test_sweep_ends_of_a_synthetic_sweep_with_known_ends(ps):
    """The paper's Omega sequence on a 0.01 grid: period-1 to 0.69, chaos, period-1 1.28..1.48, chaos;
    every end at the midpoint between the last period-1 value and the next one, so exactly 0.695 etc."""
    x = np.round(np.arange(0.3, 2.0 + 1e-9, 0.01), 9)
    lab = _labels(x, lambda v: v <= 0.69 + 1e-9 or 1.28 - 1e-9 <= v <= 1.48 + 1e-9)
    lab[50] = "period-2 (mesh)"  # 0.80: another non-period-1 motion changes nothing
    e = ps.sweep_ends(x, lab, (0.69, 1.28, 1.48))
    assert e == pytest.approx((0.695, 1.275, 1.485), abs=1e-12)
    sc = ps.score(dict(zip(ps.OMEGA_KEYS, e)))
    assert sc["residuals"]["omega_p1_end"] == pytest.approx(0.005, abs=1e-12)
    assert sc["R_omega"] == pytest.approx(0.005, abs=1e-12)
    # the b sweep is missing: every end costs CAP
    assert sc["R_b"] == pytest.approx(ps.CAP) and sc["J"] == pytest.approx(0.005 ** 2 + ps.CAP ** 2)


def test_sweep_ends_windows_missing_ends_and_caps(ps):
    x = np.round(np.arange(0.0, 3.0 + 1e-9, 0.05), 9)
    # period-1 only at b = 0 and 0.05, an isolated period-1 point at 1.0 (shorter than MIN_RUN), a window
    # 2.0..2.5 and one 1.3..1.5: the latter is nearer the paper's 1.29..1.53
    lab = _labels(x, lambda v: v <= 0.05 + 1e-9 or abs(v - 1.0) < 1e-9 or 2.0 - 1e-9 <= v <= 2.5 + 1e-9
                  or 1.3 - 1e-9 <= v <= 1.5 + 1e-9)
    e = ps.sweep_ends(x, lab, (1.095, 1.29, 1.53))
    assert e == pytest.approx((0.075, 1.275, 1.525), abs=1e-12)
    sc = ps.score(dict(zip(ps.B_KEYS, e)))
    assert sc["residuals"]["b_p1_end"] == pytest.approx(0.075 - 1.095)
    # capped: |r| = 1.02 costs CAP like a missing end
    assert sc["R_b"] == pytest.approx(math.sqrt((ps.CAP ** 2 + 0.015 ** 2 + 0.005 ** 2) / 3))
    # the start not period-1: no first end; period-1 everywhere: no end either (the run reaches the bound)
    assert math.isnan(ps.sweep_ends(x, _labels(x, lambda v: v > 1), (1.095, 1.29, 1.53))[0])
    assert all(math.isnan(v) for v in ps.sweep_ends(x, _labels(x, lambda v: True), (1.095, 1.29, 1.53)))
    with pytest.raises(InputError, match="increasing"):
        ps.sweep_ends([0.1, 0.1], ["chaotic", "chaotic"], (1, 2, 3))


def test_design_covers_every_range_stratum_by_stratum(ps):
    """A Latin hypercube: each continuous unknown's n equal strata (on its own axis, log or linear) hold
    exactly one set; both phasings appear half the time each; every value inside its stated range."""
    n = 64
    pts = ps.design(n, seed=3)
    assert len({p.key() for p in pts}) == n
    U = np.array([ps.to_unit(p) for p in pts])
    for j, d in enumerate(ps.DIMS):
        lo, hi, ax = ps.RANGES[d]
        if ax == "cat":
            vals = [getattr(p, d) for p in pts]
            assert vals.count(lo) == n // 2 and vals.count(hi) == n // 2, d
            continue
        v = np.array([getattr(p, d) for p in pts])
        assert v.min() >= lo and v.max() <= hi, d
        assert sorted(np.floor(U[:, j] * n).astype(int)) == list(range(n)), d
    p = pts[5]
    q = ps.from_unit(ps.to_unit(p))
    for d in ps.DIMS:
        if ps.RANGES[d][2] != "cat":
            assert getattr(q, d) == pytest.approx(getattr(p, d), rel=1e-9)
    with pytest.raises(InputError, match="zeta_sp"):
        ps.Point(zeta_sp=0.0)


def test_label_compression_round_trips(ps):
    lab = ["period-1 (mesh)", "chaotic", "period-12 (mesh)", "quasi-periodic", "period-2 (mesh)"]
    s = ps._compress(lab)
    assert s == "1Cp12,Qp2,"
    assert ps.expand(s) == lab


def test_pareto_front(ps):
    recs = [{"key": str(i), "R_omega": a, "R_b": b} for i, (a, b) in
            enumerate([(0.1, 0.5), (0.2, 0.3), (0.3, 0.35), (0.4, 0.1), (0.05, 0.5)])]
    assert [r["key"] for r in ps.pareto(recs)] == ["4", "1", "3"]


def test_choose_prefers_the_acceptance_then_the_nearest_first_end(ps):
    def rec(k, e1, J):
        return {"key": k, "J": J, "ends": {"omega_p1_end": e1}}
    assert ps.choose([rec("a", 0.5, 0.1), rec("b", 0.70, 0.3), rec("c", 0.675, 0.2)])["key"] == "c"
    assert ps.choose([rec("a", 0.5, 0.1), rec("b", 0.60, 0.3), rec("c", None, 0.05)])["key"] == "b"
