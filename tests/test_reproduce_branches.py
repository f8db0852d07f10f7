"""casgear reproduce's continuation part (casgear.report.branches): the
overlays on Figs 6, 9 and 16 and the section "beyond the paper".

* On a short health sweep across the end of the period-1 interval at b = 2
  (the sweep's period-1 ends at a period doubling of the branch it sits on,
  tests/test_continuation_gearbox.py), the interval record names that
  period doubling with the value a direct ``continuation`` call gives, the
  period-2 interval begins at it, and the overlay figure marks exactly
  those values.
* The smoke report has the three overlay figures, the section and its
  records (method stated), and the claims table carries the continuation's
  values next to the brute-force intervals.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from casgear.report import MODES, StudyContext
from casgear.report.branches import BranchStudy, overlay_figure, periodic_runs, stretches

OMEGAS = np.round(np.linspace(0.515, 0.555, 9), 6)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    import dataclasses

    # the quick mode's continuation (shooting, its settings) on a sweep of a few points
    mode = dataclasses.replace(MODES["smoke"], name="quick")
    ctx = StudyContext(tmp_path_factory.mktemp("rb"), mode, workers=1, show_progress=False)
    res = ctx.sweep("pd", "health", {"omega": OMEGAS}, fix={"backlash": 2.0}, transient=300, samples=64)
    bs = BranchStudy(ctx, res, "omega", {"backlash": 2.0}, "6")
    return ctx, res, bs.run()


@pytest.mark.slow
def test_periodic_runs_of_the_sweep(study):
    _, res, _ = study
    runs = periodic_runs(res, "omega", min_points=1)
    assert [r["label"] for r in runs][:2] == ["period-1 (mesh)", "period-2 (mesh)"]
    assert runs[0]["hi"] < runs[1]["lo"]
    assert runs[0]["hi"] == pytest.approx(0.535) and runs[1]["lo"] == pytest.approx(0.54)


def test_interval_ends_at_the_period_doubling_of_a_direct_continuation(study):
    ctx, res, bs = study
    from casgear.orbits import continuation, find_orbit, seed_from_sweep

    p1, p2 = bs.intervals[0], bs.intervals[1]
    assert p1["motion"] == "period-1 (mesh)" and p1["end_kind"] == "period-doubling"
    assert p1["ends"].startswith("period doubling at omega = 0.5")
    # the sweep's period-1 ends within its grid step after the period doubling
    assert p1["hi"] <= p1["end_value"] <= p2["lo"]
    # period-2 begins at the same period doubling (its branch was switched there) and goes on
    assert p2["begin_kind"] == "period-doubling" and p2["begin_value"] == p1["end_value"]
    assert "period-1 orbit" in p2["begins"]
    # a direct continuation from the same sweep point gives the same value
    P = res.points.sort_values("omega")
    row = int(np.flatnonzero(P["omega"].to_numpy() == p1["hi"])[0])
    kw = seed_from_sweep(res, row)
    o = find_orbit(ctx.system("health"), kw["p"], periods=kw["periods"], x0=kw["x0"], cycle0=kw["cycle0"],
                   integrator=ctx.period_map("health"), estimate_accuracy=False)
    br = bs.branches[0]
    direct = continuation(o, "omega", br.bounds, settings=bs._settings())
    pds = [sp.value for sp in direct.special("period-doubling")]
    assert min(abs(v - p1["end_value"]) for v in pds) < 1e-9, (pds, p1["end_value"])


def test_cascade_records_and_stretches(study):
    _, _, bs = study
    casc = [r for r in bs.records() if r["item"] == "period-doubling cascade"]
    assert casc and casc[0]["periods"] == 1 and casc[0]["value"] == bs.intervals[0]["end_value"]
    # the stretch the sweep ends on is stable and ends at that period doubling
    br = bs.branches[0]
    ends = [s["ends"][1] for s in stretches(br) if s["stable"]]
    assert any(e is not None and e.kind == "period-doubling" and e.value == casc[0]["value"] for e in ends)
    meth = [r for r in bs.records() if r["item"] == "method"]
    assert meth and meth[0]["method"] == "shooting" and meth[0]["orbits"] > 10


def test_overlay_marks_the_special_points(study):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from casgear.plots.branches import SPECIAL_STYLE

    _, _, bs = study
    fig = overlay_figure(bs, title="t")
    try:
        mk, col, _ = SPECIAL_STYLE["period-doubling"]
        xs = [x for ln in fig.axes[0].get_lines() if ln.get_marker() == mk and ln.get_markerfacecolor() == col
              for x in np.atleast_1d(ln.get_xdata())]
        want = [sp.value for b in bs._all() for sp in b.special("period-doubling")]
        assert want and all(min(abs(x - v) for x in xs) < 1e-12 for v in want)
        # stable branches solid, unstable dashed
        styles = {ln.get_linestyle() for ln in fig.axes[0].get_lines() if ln.get_marker() in ("None", "", None)}
        assert {"-", "--"} <= styles
    finally:
        plt.close(fig)


@pytest.mark.slow
def test_smoke_report_has_overlays_and_beyond_section(smoke_report):
    html = (smoke_report / "index.html").read_text()
    for stem in ("fig06_branches_health", "fig09_branches_zoom", "fig16_branches_health"):
        assert (smoke_report / "figures" / f"{stem}.png").exists(), stem
        assert f"src='figures/{stem}.png'" in html
    assert "<h2 id='beyond'>Beyond the paper" in html
    doc = json.loads((smoke_report / "reproduce.json").read_text())
    recs = [r for s in doc["studies"] for r in s.get("beyond", [])]
    meth = [r for r in recs if r["item"] == "method"]
    assert {r["figure"] for r in meth} == {"6", "9", "16"}
    assert all(r["method"] == "shooting" and r["mode"] == "smoke" for r in meth)
    assert "by <b>shooting</b>" in html


def test_one_stretch_continued_in_two_pieces_is_not_two_stretches():
    """Two continuations of the same stable orbit family over neighbouring ranges (a sweep interval's
    two ends seeded separately, as the report does) end where their ranges end: one stretch in two
    pieces (the report once called the gap between such pieces a "cut" of the period-3 window).  A
    stretch that ends at a fold is a real end."""
    from casgear.model.examples import duffing
    from casgear.orbits import continuation, find_orbit
    from casgear.report.branches import pieces_of_one_stretch
    from casgear.solve import RK4

    from tests.oracles import duffing as df

    s = duffing(delta=0.2, alpha=1.0, beta=0.1, gamma=0.05, omega=0.5)   # weakly forced: no folds
    rk = RK4(steps_per_period=128)
    a = continuation(find_orbit(s, {"omega": 0.5}, integrator=rk, estimate_accuracy=False), "omega",
                     (0.5, 0.7), show_progress=False)
    b = continuation(find_orbit(s, {"omega": 0.72}, integrator=rk, estimate_accuracy=False), "omega",
                     (0.71, 0.9), show_progress=False)
    (sa,), (sb,) = stretches(a), stretches(b)
    assert sa["stable"] and sb["stable"] and not a.special("fold") and not b.special("fold")
    assert pieces_of_one_stretch(sa, sb)
    # the large-amplitude branch of the resonance: its stable stretch ends at the upper fold
    c = df.CASE
    big = continuation(find_orbit(duffing(**c["params"], omega=1.5), {"omega": 1.5}, x0=c["branch"][2]["x0"],
                                  integrator=RK4(steps_per_period=256), estimate_accuracy=False),
                       "omega", (1.45, 2.0), ds=0.05, show_progress=False)
    st = [x for x in stretches(big) if x["stable"]]
    up = max(st, key=lambda x: x["hi"])
    assert up["ends"][1] is not None and up["ends"][1].kind == "fold"
    assert not pieces_of_one_stretch(up, sb | {"lo": up["hi"] + 0.01, "hi": up["hi"] + 0.1})


@pytest.mark.slow
def test_a_subcritical_doubling_and_its_fold_are_named_as_such(tmp_path):
    """Over b at Omega = 1.6 the period-1 orbit doubles subcritically (b = 0.12834): the period-2
    branch is born unstable towards smaller b and gains its stability at a fold (b = 0.11708;
    docs/continuation.md).  The period-2 interval of the sweep begins at that fold, and the record
    says so and names the doubling; the period-1 interval ends at the doubling."""
    import dataclasses

    mode = dataclasses.replace(MODES["smoke"], name="quick")
    ctx = StudyContext(tmp_path, mode, workers=1, show_progress=False)
    bvals = np.round(np.linspace(0.105, 0.15, 13), 6)
    res = ctx.sweep("pdb", "health", {"backlash": bvals}, fix={"omega": 1.6}, transient=300, samples=64)
    bs = BranchStudy(ctx, res, "backlash", {"omega": 1.6}, "16").run()
    p1 = [r for r in bs.intervals if r["motion"] == "period-1 (mesh)"]
    p2 = [r for r in bs.intervals if r["motion"] == "period-2 (mesh)"]
    assert p1 and p2, [r["motion"] for r in bs.intervals]
    pd = p1[0]["end_value"]
    assert p1[0]["end_kind"] == "period-doubling" and abs(pd - 0.12834) < 1e-3
    assert p2[0]["begin_kind"] == "fold", p2[0]["begins"]
    assert p2[0]["begin_value"] < pd and abs(p2[0]["begin_value"] - 0.11708) < 1e-3
    assert "subcritical period doubling" in p2[0]["begins"] and f"{pd:.6f}" in p2[0]["begins"]
    # the same fold reached on the branch switched at the doubling (continued both ways from it)
    from casgear.orbits import continuation, find_orbit
    from casgear.report.branches import _born_at

    o = find_orbit(ctx.system("health"), {"omega": 1.6, "backlash": 0.11}, integrator=ctx.period_map("health"),
                   estimate_accuracy=False)
    child = [b for b in continuation(o, "backlash", (0.1, 0.14), switch_pd=1).all_branches()
             if b.parent is not None and b.periods == 2][0]
    folds = child.special("fold")
    assert folds and abs(folds[0].value - p2[0]["begin_value"]) < 1e-3
    assert _born_at(child, folds[0]) == pytest.approx(child.parent.value, abs=1e-12)
    assert abs(child.parent.value - pd) < 1e-3


def test_an_interval_over_two_coexisting_stretches_is_continued_from_both_ends(tmp_path):
    """At b = 2 the cold-start sweep's period-1 interval runs on stretch A (from low speed) up to
    Omega ~ 0.5 and on stretch C above it (docs/continuation.md: two stable period-1 orbits coexist
    for 0.44 < Omega < 0.535).  The branch continued from the interval's last point (C) does not reach
    its first point, so the study continues from that one too, also when the interval begins at the
    diagram's start: two period-1 branches (P1, P1b), and the record says the interval spans two
    stable stretches."""
    import dataclasses

    mode = dataclasses.replace(MODES["smoke"], name="quick")
    ctx = StudyContext(tmp_path, mode, workers=1, show_progress=False)
    om = np.round(np.linspace(0.42, 0.54, 13), 6)
    res = ctx.sweep("ac", "health", {"omega": om}, fix={"backlash": 2.0}, transient=300, samples=64)
    bs = BranchStudy(ctx, res, "omega", {"backlash": 2.0}, "9").run(cascade=False)
    p1 = [r for r in bs.intervals if r["motion"] == "period-1 (mesh)"][0]
    assert p1["lo"] == pytest.approx(0.42)
    labels = [b.label for b in bs.branches]
    assert labels[:2] == ["P1", "P1b"], labels
    assert "spans two stable stretches" in p1["ends"], p1
    assert p1["end_kind"] == "period-doubling" and abs(p1["end_value"] - 0.53937) < 1e-3
    # a narrower diagram over the same sweep reusing these branches (as Fig 9's zoom reuses Fig 6's):
    # its period-1 interval begins on a stretch that is stable from before the diagram's start
    from casgear.dynamics import SweepResult

    P = res.points[res.points["omega"] >= 0.43 - 1e-9].reset_index(drop=True)
    S = res.samples[res.samples["point"].isin(P["point"])].reset_index(drop=True)
    zoom = BranchStudy(ctx, SweepResult(P, S, dict(res.meta), res.path, res.complete), "omega",
                       {"backlash": 2.0}, "9z", bounds=(0.43, 0.54))
    zoom.pool = list(bs.branches)
    zoom.run(cascade=False)
    z1 = [r for r in zoom.intervals if r["motion"] == "period-1 (mesh)"][0]
    assert z1["begins"].startswith("stable from before the diagram's start (the stable stretch reaches omega = "), z1
    assert z1["begin_value"] < 0.43


def test_a_special_point_not_localised_says_so_with_its_error():
    # A localisation that did not converge (its error is the interval it left, e.g. 4.3e-4 for a
    # grazing on the gearbox's period-4 branch found with the second-order predictor) must not read
    # like a six-digit value in the report's claims.
    from casgear.orbits import SpecialPoint
    from casgear.report.branches import _name

    ok = SpecialPoint(kind="period-doubling", value=0.6480810125, orbit=None, error=1e-11, converged=True)
    bad = SpecialPoint(kind="grazing", value=0.6487181306, orbit=None, error=4.25e-4, converged=False)
    assert _name(ok, None, "omega") == "period doubling at omega = 0.648081"
    assert bad.at("omega", ".6f") == "omega = 0.648718 (not localised: within 4.2e-04)"
    assert _name(bad, None, "omega").endswith("(not localised: within 4.2e-04)")
    # the CLI's line (SpecialPoint.describe) says so too
    assert bad.describe("omega").startswith("grazing at omega = 0.6487181306 (not localised: within 4.2e-04)")
    assert ok.at("omega") == "omega = 0.6480810125"
