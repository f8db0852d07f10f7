"""Pseudo-arclength continuation (casgear.orbits.continuation) against independent oracles.

* The exact piecewise-linear dead-zone oscillator (tests/oracles/deadzone.py):
  the resonance branch's folds and grazings (CASES['resonance_folds']), the
  period-doubling cascade by branch switching (CASES['pd_cascade']), the
  grazing of the no-impact orbit against its closed form
  ``(1 - W)^2 + 4 zeta^2 W = (F_a/F_m)^2``.
* Duffing's resonance folds against harmonic balance (tests/oracles/duffing.py).
* A closed branch (a circle of equilibria of a forced system): closed-loop stop,
  two folds at known places.
* Statuses, input errors, tables, checkpoints and resume.
"""
from __future__ import annotations

import math
import re

import casadi as ca
import numpy as np
import pytest

from casgear.errors import InputError, Status
from casgear.model.examples import deadzone_oscillator, duffing
from casgear.model.system import System
from casgear.orbits import (SPECIAL_KINDS, Branch, Collocation, ContinuationSettings, continuation, find_orbit,
                            pd_cascade, switch_period_doubling)
from casgear.solve.settings import RK4
from tests.oracles import deadzone as dz
from tests.oracles import duffing as df

COLL = Collocation(estimate_accuracy=False)


@pytest.fixture(scope="module")
def dzsys():
    return deadzone_oscillator()


def _dzp(q, omega):
    return {"zeta": q["zeta"], "F_m": q["F_m"], "F_a": q["F_a"], "b": q["b"], "omega": omega}


# ---------------------------------------------------------------------------
# dead zone: resonance folds and grazings (collocation: the ODE's own orbits)
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def resonance(dzsys):
    case = dz.CASES["resonance_folds"]
    small = dz.CASES["hysteresis_small"]
    o = find_orbit(dzsys, _dzp(case["params"], 0.6), x0=small["x_guess"], method=COLL)
    assert o.ok
    return continuation(o, "omega", (0.4, 1.3), ds=0.02)


@pytest.mark.slow
def test_resonance_folds_against_exact_flow(resonance):
    br = resonance
    assert br.ok, br.status.message
    assert br.stops == {"forward": "bound", "backward": "bound"}
    folds = br.special("fold")
    want = sorted(f["value"] for f in dz.CASES["resonance_folds"]["folds"])
    got = sorted(sp.value for sp in folds)
    assert len(got) == 2
    for g, w in zip(got, want):
        assert abs(g - w) <= 1e-8 * w, (g, w)        # measured: 4e-12 and 3e-10 (earlier 4e-13, 5e-15)
    for sp in folds:
        assert abs(sp.multiplier - 1) < 1e-6
        assert sp.converged
        # the reported error bounds the true one
        w = min(want, key=lambda v: abs(v - sp.value))
        assert abs(sp.value - w) <= sp.error, (sp.value, w, sp.error)


def test_resonance_grazings_against_closed_form(resonance):
    q = dz.CASES["resonance_folds"]["params"]
    want = sorted(dz.grazing_omegas(q["zeta"], q["F_m"], q["F_a"]))
    gr = sorted(resonance.special("grazing"), key=lambda sp: sp.value)
    assert [round(sp.value, 6) for sp in gr] == [round(w, 6) for w in want]
    for sp, w in zip(gr, want):
        assert abs(sp.value - w) <= 1e-10 * w, (sp.value, w)   # measured: 7e-14, 1.4e-14
        assert abs(sp.value - w) <= sp.error, (sp.value, w, sp.error)   # 5.5e-14 / 6.4e-15 within 1.0e-11 / 1.2e-11
        assert sp.mesh == "x" and sp.flank == "drive" and sp.event == "contact-loss"
    # below the low grazing the contact loss exists for increasing Omega, above the high one for decreasing
    assert [sp.appears for sp in gr] == ["increasing", "decreasing"]


def test_resonance_stability_and_order(resonance):
    br = resonance
    vals = br.values
    assert np.all(np.diff(br.s) > 0)
    assert len(br.points) == len(vals) == len(br.s)
    # between the folds the middle branch is unstable (a real multiplier > 1), elsewhere stable
    f_lo, f_hi = sorted(sp.value for sp in br.special("fold"))
    unstable = [o for o in br.points if not o.stable]
    assert unstable and all(f_lo - 1e-9 <= o.p[3] <= f_hi + 1e-9 for o in unstable)
    assert all(o.instability == "real-positive" for o in unstable)
    df_ = br.frame()
    assert set(df_["point_type"]) == {"regular", "special"}
    assert (df_["special"] != "").sum() == len(br.special_points)
    assert {"x_min", "x_max", "mu_max_abs", "mu_max_arg", "stable", "omega", "s"} <= set(df_.columns)
    # the orbit's extrema in the table are the orbit's own (collocation polynomial)
    i = int(np.argmin(np.abs(vals - 0.6)))
    lo, hi = br.points[i].extrema["x"]
    assert abs(df_[df_.point_type == "regular"]["x_min"].iloc[i] - lo) < 1e-6


def test_a_long_step_does_not_jump_over_the_fold_pair(dzsys):
    """With the multiplier guard off (max_dmu 1.6) a step from the small branch
    just below its fold (Omega 0.73) converged on the large branch at 0.93: the
    S between, both folds with it, lost, and the branch said "ok".  The step's
    chord (3.7 times its arclength) tells: halved until it stays on the branch."""
    case = dz.CASES["resonance_folds"]
    o = find_orbit(dzsys, _dzp(case["params"], 0.6), x0=dz.CASES["hysteresis_small"]["x_guess"],
                   method="shooting", integrator=RK4(steps_per_period=256))
    br = continuation(o, "omega", (0.4, 1.3), settings=ContinuationSettings(ds=0.02, max_angle=0.5, max_dmu=1.6))
    assert br.ok, br.status.message
    want = sorted(f["value"] for f in case["folds"])
    got = sorted(sp.value for sp in br.special("fold"))
    assert len(got) == 2, got
    for g, w in zip(got, want):
        # a coarse cap: the event-located RK4 map's own error, fourth order, is 3.4e-8 at 256 steps
        # a period (measured; 2.4e-9 at 512); the derived check is the reported error, below
        assert abs(g - w) <= 1e-6 * w, (g, w)
    q = case["params"]
    graz = sorted(sp.value for sp in br.special("grazing"))
    want_g = sorted(dz.grazing_omegas(q["zeta"], q["F_m"], q["F_a"]))
    assert len(graz) == 2 and all(abs(g - w) <= 1e-6 * w for g, w in zip(graz, want_g)), (graz, want_g)
    # each reported error bounds the true one (the map's discretisation error included:
    # measured 3.4e-8 within 6.4e-8, 2.0e-9 within 4.1e-9)
    for sp in br.special_points:
        w = min(want if sp.kind == "fold" else want_g, key=lambda v: abs(v - sp.value))
        assert abs(sp.value - w) <= sp.error, (sp.kind, sp.value, w, sp.error)


# ---------------------------------------------------------------------------
# dead zone: period-doubling cascade by branch switching
# ---------------------------------------------------------------------------
def _cascade(dzsys, depth, lo):
    case = dz.CASES["double_sided_p1"]
    o = find_orbit(dzsys, _dzp(case["params"], case["params"]["Omega"]), x0=case["x_guess"], method=COLL)
    return continuation(o, "omega", (lo, 0.6), ds=0.02, direction="backward", switch_pd=depth)


@pytest.mark.slow
def test_pd_cascade_two_levels(dzsys):
    br = _cascade(dzsys, 1, 0.468)
    pts = dz.CASES["pd_cascade"]["points"]
    c = pd_cascade(br)
    assert list(c["periods"]) == [1, 2]
    for v, ref in zip(c["value"], pts):
        assert abs(v - ref["value"]) <= 1e-8 * ref["value"], (v, ref["value"])   # measured 4e-13, 1e-13
    # the error estimates bound the true errors (issue 17.4)
    for sp, ref in zip((br.special("period-doubling")[0], br.children[0].special("period-doubling")[0]), pts):
        assert abs(sp.value - ref["value"]) <= sp.error, (sp.value, ref["value"], sp.error)
    child = br.children[0]
    assert child.parent is br.special("period-doubling")[0]
    assert child.periods == 2 and child.label == "P1>P2"
    # the doubled orbit starts on the parent's orbit twice over, then splits
    o0 = child.points[0]
    assert np.allclose(o0.points[1], o0.points[0], atol=1e-8)
    assert np.max(np.abs(child.points[-1].points[1] - child.points[-1].points[0])) > 1e-2
    # period 2 is stable right after the PD (supercritical), period 1 is not
    stable2 = [o.stable for o in child.points[1:4]]
    assert all(stable2)


@pytest.mark.slow
def test_pd_cascade_to_period_8_and_ratios(dzsys):
    br = _cascade(dzsys, 3, 0.466)
    ref = dz.CASES["pd_cascade"]
    c = pd_cascade(br)
    assert list(c["periods"]) == [1, 2, 4, 8]
    for v, r in zip(c["value"], ref["points"]):
        assert abs(v - r["value"]) <= 1e-8 * r["value"], (v, r["value"])     # measured <= 4e-13
    assert np.allclose(c["ratio"].to_numpy()[2:], ref["ratios"], rtol=1e-6)   # 4.480009, 4.454283
    # between PD2 and PD4 the period-4 orbit loses a back-flank contact (a grazing), and its
    # branch has two folds close together, both confirmed by the exact flow
    p4 = br.children[0].children[0]
    assert any(sp.flank == "back" for sp in p4.special("grazing"))
    for sp in p4.special("fold"):
        ex = dz.locate_fold(ref["params"], "Omega", x_guess=sp.orbit.x0, lam_guess=sp.value, k=4)
        assert abs(ex["value"] - sp.value) < 1e-8


# ---------------------------------------------------------------------------
# a period doubling next to a grazing (issue 17.4)
# ---------------------------------------------------------------------------
def test_period_doubling_below_a_back_flank_grazing(dzsys):
    """F_a = 0.2, b = 1: going down in Omega the period-1 orbit gains a back-flank
    contact at a grazing (0.54413), then doubles its period 6.4e-5 lower (exact
    0.544068585178721) and turns at a fold.  The default step crosses all three at
    once; the multipliers are continuous but not smooth at the grazing, so the
    localisation must not bracket across it.  Oracles: the exact piecewise-linear
    flow's period doubling (Brent on det(M + I)) and fold (Newton on the
    augmented map).  Every located point's error estimate bounds its true error."""
    q = {"zeta": 0.05, "F_m": 0.1, "F_a": 0.2, "b": 1.0}
    o = find_orbit(dzsys, {**q, "omega": 0.6}, x0=[1.35, 0.42], method=COLL)
    br = continuation(o, "omega", (0.5, 0.6), ds=0.02, direction="backward")
    assert br.ok
    (pd,) = br.special("period-doubling")
    (gr,) = br.special("grazing")
    (fold,) = br.special("fold")
    ex_pd = dz.locate_period_doubling(q, bracket=(0.5438, 0.54412), x_guess=pd.orbit.x0)
    ex_fold = dz.locate_fold(q, "Omega", x_guess=fold.orbit.x0, lam_guess=fold.value)
    assert abs(ex_pd["value"] - 0.544068585178721) < 1e-12
    assert abs(pd.value - ex_pd["value"]) <= 1e-8, (pd.value, ex_pd["value"])    # measured 1.2e-13
    assert abs(pd.value - ex_pd["value"]) <= pd.error, (pd.value, pd.error)
    assert abs(fold.value - ex_fold["value"]) <= fold.error, (fold.value, ex_fold["value"], fold.error)
    assert pd.value < gr.value and gr.value - pd.value > 5e-5
    assert gr.flank == "back" and gr.event == "back-contact"
    assert fold.value < pd.value


# ---------------------------------------------------------------------------
# grazing of the no-impact orbit: closed form, collocation and shooting
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("method,tol", [("collocation", 1e-10), ("shooting", 1e-5)])
def test_grazing_of_no_impact_orbit(dzsys, method, tol):
    g = dz.CASES["grazing"]
    q = g["params"]
    om = 1.6
    x0 = dz.permanent_contact_orbit({**q, "Omega": om})
    meth = COLL if method == "collocation" else "shooting"
    o = find_orbit(dzsys, _dzp(q, om), x0=x0, method=meth, integrator=RK4(steps_per_period=512),
                   estimate_accuracy=False)
    br = continuation(o, "omega", (1.3, 1.6), ds=0.02, direction="backward", detect=["grazing"])
    (sp,) = br.special("grazing")
    W = sp.value ** 2
    closed = (1 - W) ** 2 + 4 * q["zeta"] ** 2 * W - (q["F_a"] / q["F_m"]) ** 2
    assert abs(sp.value - g["omegas"][0]) <= tol * g["omegas"][0], (sp.value, g["omegas"][0])
    assert abs(closed) < 1e3 * tol
    # the reported error bounds the true one: shooting's includes the map's discretisation (the test
    # on the map at twice the steps; measured 2.7e-10 against 6.0e-10; before, the bracket alone:
    # 6e-14), collocation's the corrector's tolerance (1.2e-14 against 1.5e-11)
    assert abs(sp.value - g["omegas"][0]) <= sp.error, (sp.value, g["omegas"][0], sp.error, sp.info)
    assert sp.event == "contact-loss" and sp.flank == "drive" and sp.appears == "decreasing"


# ---------------------------------------------------------------------------
# Duffing's folds (harmonic balance)
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("method,integ,tol", [("collocation", None, 1e-9),
                                              ("shooting", RK4(steps_per_period=256), 1e-7),
                                              ("multiple-shooting", RK4(steps_per_period=256), 1e-7)])
@pytest.mark.slow
def test_duffing_folds(method, integ, tol):
    c = df.CASE
    s = duffing(**c["params"], omega=1.2)
    b0 = c["branch"][1]
    meth = COLL if method == "collocation" else method
    o = find_orbit(s, {"omega": 1.2}, x0=b0["x0"], method=meth, integrator=integ, estimate_accuracy=False)
    br = continuation(o, "omega", (1.2, 2.0), ds=0.05)
    assert br.ok
    got = sorted(sp.value for sp in br.special("fold"))
    want = sorted(f["omega"] for f in c["folds"])
    assert len(got) == 2
    for g_, w in zip(got, want):
        assert abs(g_ - w) <= tol * w, (method, g_, w)   # collocation 5e-11, RK4 S=256: 4e-9
    assert not br.special("period-doubling") and not br.special("neimark-sacker")
    # the saddle between the folds (omega = 1.5: real multiplier 1.70)
    sad = df.CASE["branch"][3]
    i = np.argmin([np.linalg.norm(o_.x0 - sad["x0"]) + abs(o_.p[4] - 1.5) for o_ in br.points])
    assert not br.points[i].stable


# ---------------------------------------------------------------------------
# a closed branch with two folds
# ---------------------------------------------------------------------------
def _circle():
    """``x' = (x^2 + lam^2 - 1) / 10 + 1e-3 cos(tau)``: its periodic orbits
    lie close to the circle ``x^2 + lam^2 = 1`` (a closed branch) with folds
    near ``lam = +-1``; multiplier ``exp(0.2 x T)`` to first order."""
    x = ca.SX.sym("x", 1)
    p = ca.SX.sym("p", 1)
    t = ca.SX.sym("tau")
    rhs = 0.1 * (x[0] ** 2 + p[0] ** 2 - 1) + 1e-3 * ca.cos(t)
    return System.from_ode("circle", x, ca.vertcat(rhs), p=p, tau=t, states=("x",), params=("lam",),
                           defaults=[0.6], period=2 * ca.pi)


def test_closed_loop_and_its_folds():
    s = _circle()
    o = find_orbit(s, {"lam": 0.6}, x0=[-0.8], integrator=RK4(steps_per_period=128), estimate_accuracy=False)
    assert o.ok
    br = continuation(o, "lam", (-2, 2), ds=0.05, ds_max=0.1)
    assert br.stops["forward"] == "closed-loop"
    assert br.stops["backward"].startswith("closed-loop")
    folds = sorted(sp.value for sp in br.special("fold"))
    assert len(folds) == 2
    assert abs(folds[0] + folds[1]) < 1e-6 and 0.99 < folds[1] < 1.0
    # the lower half (x < 0) is stable (mu = exp(2 x T) < 1), the upper unstable
    for orb in br.points:
        assert orb.stable == (orb.x0[0] < -1e-3) or abs(orb.x0[0]) < 0.05


# ---------------------------------------------------------------------------
# statuses, inputs, settings
# ---------------------------------------------------------------------------
def _ns_bubble(l0):
    """``x'' + 2 zeta(l) x' + (3 + 6 l) x = cos tau`` (base period 2 pi): the complex
    pair's modulus is ``exp(-2 pi zeta(l))``, ``zeta = z0 - c exp(-((l - l0)/0.012)^2)``
    with ``z0 = ln 2 / (2 pi)`` (modulus 1/2, 0.5 from the unit circle) and ``c`` so
    that the modulus peaks at 3: the pair leaves the circle of radius 1/2, crosses
    ``|mu| = 1`` at ``l0 -+ 0.012 sqrt(ln(c / z0))`` (two Neimark-Sacker points, exact)
    and comes back, rotating with ``k(l)`` (review F4, 2026-12-24)."""
    T = 2 * math.pi
    z0, zmin = math.log(2.0) / T, -math.log(3.0) / T
    c = z0 - zmin
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 1)
    t = ca.SX.sym("tau")
    zeta = z0 - c * ca.exp(-((p[0] - l0) / 0.012) ** 2)
    rhs = ca.vertcat(x[1], -2 * zeta * x[1] - (3.0 + 6.0 * p[0]) * x[0] + ca.cos(t))
    s = System.from_ode("nsbump", x, rhs, p=p, tau=t, states=("x", "v"), params=("lam",), defaults=[0.0],
                        period=T)
    w = 0.012 * math.sqrt(math.log(c / z0))
    return s, (l0 - w, l0 + w)


def test_a_narrow_neimark_sacker_bubble_far_from_the_circle_is_not_stepped_over():
    """A pair 0.5 from the unit circle at both ends of a step may still have been
    outside it in between: the multiplier-move limit does not grow with the
    distance to the circle (a rule that let the chord reach half the two distances
    stepped 0.58 -> 0.70 over this bubble, docs/continuation.md, "Step control")."""
    s, want = _ns_bubble(0.66)
    o = find_orbit(s, estimate_accuracy=False)
    br = continuation(o, "lam", (0.0, 1.2), ds=0.02)
    ns = sorted(br.special("neimark-sacker"), key=lambda sp: sp.value)
    assert len(ns) == 2, [sp.value for sp in ns]
    # measured (shooting, default integrator): 1.1e-9 and 1.2e-9 from exact, errors 3.8e-9 and 5.2e-9
    for sp, w in zip(ns, want):
        assert abs(sp.value - w) <= sp.error, (sp.value, w, sp.error)


def test_settings_validated():
    with pytest.raises(InputError, match="ds"):
        ContinuationSettings(ds=-1)
    with pytest.raises(InputError, match="ds_min"):
        ContinuationSettings(ds=1e-9)
    with pytest.raises(InputError, match="theta"):
        ContinuationSettings(theta=1.0)
    with pytest.raises(InputError, match="detect"):
        ContinuationSettings(detect=("cusp",))
    st = ContinuationSettings(detect=False)
    assert st.detect == ()
    assert ContinuationSettings(detect=True).detect == SPECIAL_KINDS


def test_input_errors(dzsys):
    case = dz.CASES["double_sided_p1"]
    o = find_orbit(dzsys, _dzp(case["params"], 0.6), x0=case["x_guess"], integrator=RK4(steps_per_period=128),
                   estimate_accuracy=False)
    with pytest.raises(InputError, match="param"):
        continuation(o, "Omega", (0.5, 0.7))
    with pytest.raises(InputError, match="outside"):
        continuation(o, "omega", (0.7, 0.9))
    with pytest.raises(InputError, match="bounds"):
        continuation(o, "omega", (0.7, 0.5))
    with pytest.raises(InputError, match="direction"):
        continuation(o, "omega", (0.5, 0.7), direction="sideways")
    with pytest.raises(InputError, match="orbit"):
        continuation(o.replace(status=Status("not-converged", "x")), "omega", (0.5, 0.7))
    with pytest.raises(InputError, match="orbit"):
        continuation("orbit", "omega", (0.5, 0.7))


def test_failing_corrector_is_a_status(dzsys):
    case = dz.CASES["double_sided_p1"]
    o = find_orbit(dzsys, _dzp(case["params"], 0.6), x0=case["x_guess"], integrator=RK4(steps_per_period=128),
                   estimate_accuracy=False)
    # one Newton iteration at a tolerance no step reaches in one iteration (the start, converged to 4e-16, passes)
    st = ContinuationSettings(ds=0.01, ds_min=0.0025, max_iter=1, tol=1e-15)
    br = continuation(o, "omega", (0.5, 0.7), settings=st, direction="forward")
    assert br.status == "not-converged"
    assert br.stops["forward"] == "corrector-failed" and "ds_min" in br.stop_messages["forward"]
    assert "forward" in br.status.message and "ds_min" in br.status.message
    assert len(br.points) == 1   # the start only


def test_one_direction_and_max_steps(dzsys):
    case = dz.CASES["double_sided_p1"]
    o = find_orbit(dzsys, _dzp(case["params"], 0.6), x0=case["x_guess"], integrator=RK4(steps_per_period=128),
                   estimate_accuracy=False)
    br = continuation(o, "omega", (0.5, 0.7), direction="up", max_steps=3, ds=0.01, ds_max=0.01)
    assert br.stops == {"forward": "max-steps"}
    # a budget that ran out before the bound: the branch is incomplete, not "ok"
    assert br.status == "not-converged" and "max_steps = 3" in br.status.message
    assert len(br.points) == 4
    assert np.all(np.diff(br.values) > 0)
    br = continuation(o, "omega", (0.55, 0.7), direction="down", ds=0.02)
    assert br.stops == {"backward": "bound"}
    assert abs(br.values[0] - 0.55) < 1e-12   # corrected onto the bound
    assert br.s[0] < 0 and br.s[-1] == 0


def test_switch_needs_a_period_doubling(resonance):
    with pytest.raises(InputError, match="period doubling"):
        switch_period_doubling(resonance, resonance.special("fold")[0])


# ---------------------------------------------------------------------------
# tables and checkpoints
# ---------------------------------------------------------------------------
def test_save_tables_with_metadata(resonance, tmp_path):
    from casgear.io import read_table

    paths = resonance.save(tmp_path)
    df_, meta = read_table(paths["frame"])
    assert len(df_) == len(resonance.points) + len(resonance.special_points)
    cm = meta["continuation"]
    assert cm["param"] == "omega" and cm["method"] == "collocation" and cm["status"] == "ok"
    assert len(cm["special_points"]) == len(resonance.special_points)
    assert meta["model"] == "deadzone_oscillator" and "git_revision" in meta
    sp, _ = read_table(paths["special"])
    assert set(sp["kind"]) == {"fold", "grazing"}
    pc, _ = read_table(paths["poincare"])
    assert {"j", "cycle", "x", "v", "omega", "stable"} <= set(pc.columns)


def test_checkpoint_resume_gives_the_same_branch(dzsys, tmp_path, interrupt_steps):
    q = dz.CASES["resonance_folds"]["params"]
    o = find_orbit(dzsys, _dzp(q, 0.6), x0=dz.CASES["hysteresis_small"]["x_guess"],
                   integrator=RK4(steps_per_period=256), estimate_accuracy=False)
    ref = continuation(o, "omega", (0.42, 0.9), ds=0.02)
    ck = tmp_path / "branch"
    interrupt_steps(40)
    with pytest.raises(KeyboardInterrupt):
        continuation(o, "omega", (0.42, 0.9), ds=0.02, checkpoint=ck)
    interrupt_steps(None)
    assert ck.exists()
    log = {f.name: f.read_bytes() for f in ck.iterdir()}
    assert "definition.json" in log and len(log) >= 3
    br = continuation(o, "omega", (0.42, 0.9), ds=0.02, checkpoint=ck, resume=True)
    # bit for bit the uninterrupted branch: every point, tangent-driven step and special point
    assert len(br.points) == len(ref.points)
    assert np.array_equal(br.values, ref.values) and np.array_equal(br.s, ref.s)
    assert np.array_equal(np.array([q.x0 for q in br.points]), np.array([q.x0 for q in ref.points]))
    assert [repr(sp.summary()) for sp in br.special_points] == [repr(sp.summary()) for sp in ref.special_points]
    # append-only: the interrupted run's log is still there, unchanged; the resumed run added to it
    after = {f.name: f.read_bytes() for f in ck.iterdir()}
    assert all(after[k] == v for k, v in log.items()) and len(after) > len(log)
    # another definition refuses the checkpoint
    with pytest.raises(InputError, match="another continuation"):
        continuation(o, "omega", (0.42, 0.8), ds=0.02, checkpoint=ck, resume=True)
    # a truncated log entry: an error naming the file (not a zip error), nothing resumed
    entry = sorted(f for f in ck.iterdir() if f.suffix == ".npz")[1]
    entry.write_bytes(entry.read_bytes()[:100])
    with pytest.raises(InputError, match=re.escape(f"{entry.name}: truncated or corrupt continuation checkpoint")):
        continuation(o, "omega", (0.42, 0.9), ds=0.02, checkpoint=ck, resume=True)
    # without resume the old log is replaced
    continuation(o, "omega", (0.42, 0.9), ds=0.02, checkpoint=ck, max_steps=3)
    assert entry.name not in {f.name for f in ck.iterdir()} or entry.read_bytes() != log[entry.name][:100]


# ---------------------------------------------------------------------------
# Neimark-Sacker and branch point: closed forms
# ---------------------------------------------------------------------------
def _forced_linear(omega):
    """``x'' + 2 zeta x' + x = cos(omega tau)`` with ``zeta`` free of sign:
    multipliers ``exp((-zeta +- i sqrt(1 - zeta^2)) T)``, ``T = 2 pi / omega``;
    a complex pair crosses the unit circle at ``zeta = 0`` with angle
    ``T`` (mod 2 pi)."""
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 1)
    t = ca.SX.sym("tau")
    rhs = ca.vertcat(x[1], -2 * p[0] * x[1] - x[0] + ca.cos(omega * t))
    return System.from_ode("forced_linear", x, rhs, p=p, tau=t, states=("x", "v"), params=("zeta",),
                           defaults=[0.05], period=2 * ca.pi / omega)


@pytest.mark.parametrize("method", ["shooting", "collocation"])
def test_neimark_sacker_of_the_forced_linear_oscillator(method):
    om = 0.7
    s = _forced_linear(om)
    meth = COLL if method == "collocation" else "shooting"
    o = find_orbit(s, {"zeta": 0.05}, x0=[0.0, 0.0], method=meth, integrator=RK4(steps_per_period=256),
                   estimate_accuracy=False)
    br = continuation(o, "zeta", (-0.05, 0.05), ds=0.01, direction="backward")
    (ns,) = br.special("neimark-sacker")
    T = 2 * math.pi / om
    want_angle = abs(math.remainder(T, 2 * math.pi))
    assert abs(ns.value) < (1e-12 if method == "collocation" else 1e-9), ns.value
    assert abs(ns.angle - want_angle) < (1e-9 if method == "collocation" else 1e-6)   # RK4: 1.1e-7
    assert abs(abs(ns.multiplier) - 1) < 1e-10
    assert not br.special("period-doubling") and not br.special("fold")
    # stable for zeta > 0, unstable (complex pair outside) below
    assert all(orb.stable == (orb.p[0] > 0) for orb in br.points if abs(orb.p[0]) > 1e-9)
    assert all(orb.instability == "complex" for orb in br.points if orb.p[0] < -1e-9)


def _pitchfork():
    """``x' = lam x - x^3 + 0.3 x cos(tau)``: the orbit ``x = 0`` has the
    multiplier ``exp(2 pi lam)``; a pitchfork (branch point) at ``lam = 0``."""
    x = ca.SX.sym("x", 1)
    p = ca.SX.sym("p", 1)
    t = ca.SX.sym("tau")
    rhs = p[0] * x[0] - x[0] ** 3 + 0.3 * x[0] * ca.cos(t)
    return System.from_ode("pitchfork", x, ca.vertcat(rhs), p=p, tau=t, states=("x",), params=("lam",),
                           defaults=[-0.3], period=2 * ca.pi)


def test_branch_point_of_a_pitchfork():
    s = _pitchfork()
    o = find_orbit(s, {"lam": -0.3}, x0=[0.0], integrator=RK4(steps_per_period=256), estimate_accuracy=False)
    br = continuation(o, "lam", (-0.3, 0.3), ds=0.05, direction="forward")
    (bp,) = br.special("branch-point")
    assert abs(bp.value) < 1e-9
    assert bp.info["bordered_det_changes"]
    assert not br.special("fold")
    assert abs(bp.multiplier - 1) < 1e-8


# ---------------------------------------------------------------------------
# bad API input, bounds (issue 19: 5, 10, 12)
# ---------------------------------------------------------------------------
def _duffing_c():
    """``x'' + 0.1 x' + x + c x^3 = 0.3 cos(tau)``, ``c >= 0`` (param_bounds)."""
    x, p, t = ca.SX.sym("x", 2), ca.SX.sym("p", 1), ca.SX.sym("tau")
    rhs = ca.vertcat(x[1], -0.1 * x[1] - x[0] - p[0] * x[0] ** 3 + 0.3 * ca.cos(t))
    import dataclasses

    sysm = System.from_ode("duffing_c", x, rhs, p=p, tau=t, states=("x", "v"), params=("c",), defaults=[0.1],
                           period=2 * ca.pi)
    return dataclasses.replace(sysm, param_bounds={"c": (0.0, np.inf)})


@pytest.fixture(scope="module")
def duff_c():
    sysm = _duffing_c()
    return sysm, find_orbit(sysm, estimate_accuracy=False)


def test_a_branch_reaching_the_parameters_limit_stops_on_it(duff_c):
    # c < 0 is outside the allowed range: the step across c = 0 cannot be corrected,
    # so the branch ends on the bound itself, complete ("bound", not a corrector failure)
    sysm, o = duff_c
    br = continuation(o, "c", (0.0, 0.2), ds=0.05)
    assert br.ok and br.stops == {"forward": "bound", "backward": "bound"}
    assert br.values[0] == 0.0 and br.values[-1] == pytest.approx(0.2, abs=1e-12)
    with pytest.raises(InputError, match=re.escape("bounds = (-1, 0.2): c must lie in [0, inf]")):
        continuation(o, "c", (-1.0, 0.2))


@pytest.mark.parametrize("call,needle", [
    (lambda o, b: switch_period_doubling(None, None), "branch: got NoneType, must be a Branch"),
    (lambda o, b: switch_period_doubling(o, None), "branch: got PeriodicOrbit"),
    (lambda o, b: switch_period_doubling(b, None), "sp: got NoneType, must be a SpecialPoint"),
    (lambda o, b: switch_period_doubling(b, 3), "sp: got int"),
    (lambda o, b: pd_cascade(None), "branch: got NoneType"),
    (lambda o, b: pd_cascade(o), "branch: got PeriodicOrbit"),
    (lambda o, b: continuation(o, "c", (0, 1), detect=42), "detect = 42"),
    (lambda o, b: continuation(o, "c", (0, 1), ds="abc"), "ds = 'abc': must be a number"),
    (lambda o, b: continuation(o, "c", (0, 1), resume="yes"), "resume = 'yes': must be True or False"),
    (lambda o, b: continuation(o, "c", (0, 1), resume=True), "resume = True needs checkpoint="),
    (lambda o, b: continuation(o, "c", (0, 1), switch_pd=10 ** 6), "switch_pd = 1000000"),
    (lambda o, b: find_orbit(o.system, x0="abc"), "x0 = 'abc'"),
    (lambda o, b: find_orbit(o.system, cycle0=1e20), "cycle0 = 1e+20"),
    (lambda o, b: find_orbit(o.system, estimate_accuracy="no"), "estimate_accuracy = 'no': must be None (the method's own setting), True or False"),
])
def test_bad_api_arguments_are_named(duff_c, call, needle):
    sysm, o = duff_c
    b = continuation(o, "c", (0.05, 0.15), max_steps=2)
    with pytest.raises(InputError) as ei:     # InputError is a ValueError
        call(o, b)
    assert isinstance(ei.value, ValueError) and needle in str(ei.value) and "\n" not in str(ei.value)


def test_an_orbit_not_found_reports_no_stability(duff_c):
    from casgear.orbits import Shooting

    sysm, _ = duff_c
    o = find_orbit(sysm, x0=[40.0, -30.0], method=Shooting(max_iter=1), estimate_accuracy=False)
    assert not o.ok
    d = o.as_dict()
    assert d["status"] != "ok" and "x0" in d
    for k in ("stable", "instability", "multipliers", "max_abs_multiplier", "monodromy", "accuracy",
              "liouville_defect"):
        assert k not in d, k


@pytest.mark.parametrize("method,tol", [("collocation", 1e-9), ("shooting", 1e-6)])
def test_lightly_damped_duffing_reaches_both_folds_at_the_defaults(method, tol):
    # issue 17.4: x'' + 0.05 x' + x + 0.1 x^3 = 0.18 cos(W tau), W in [0.9, 1.5], default settings.
    # The multipliers stay within 0.15 of the unit circle on the whole branch, so a step cap
    # there (needed only where a map's multipliers jump: switching surfaces) stalled shooting.
    P = dict(delta=0.05, alpha=1.0, beta=0.1, gamma=0.18)
    s = duffing(**P, omega=0.9)
    o = find_orbit(s, s.p(omega=0.9), method=method, estimate_accuracy=False)
    br = continuation(o, "omega", (0.9, 1.5))
    assert br.ok and br.stops == {"forward": "bound", "backward": "bound"}, br.stop_messages
    folds = br.special("fold")
    assert len(folds) == 2
    hb = df.HB(25)
    for sp in folds:
        # the independent reference: harmonic balance's fold from this orbit's Fourier coefficients,
        # its first (fixed-omega) solve 1e-7 inside the branch: at the fold's own omega, the edge of
        # the fixed-omega solutions' existence, that Newton may diverge (it did, 3e-12 beyond HB's fold)
        tau, X = sp.orbit.dense(hb.N)
        side = math.copysign(1.0, br.points[sp.index].p[4] - sp.value)
        ref = df.hb_fold(dict(P), omega_guess=sp.value + 1e-7 * side, c_guess=hb.P @ np.asarray(X)[:hb.N, 0])
        assert ref["residual"] < 1e-12
        assert abs(sp.value - ref["omega"]) <= tol * ref["omega"], (method, sp.value, ref["omega"])
        # the estimate (the bracket and the refined discretisation's fold) bounds the error
        assert abs(sp.value - ref["omega"]) <= sp.error, (method, sp.value, ref["omega"], sp.error)


# ---------------------------------------------------------------------------
# autonomous orbits: van der Pol, the period an unknown (issue 17.2)
# ---------------------------------------------------------------------------
def _vdp_period(mu: float, x0, T: float) -> float:
    """The independent reference period (tests/oracles/smooth.py: DOP853 at rtol 1e-13)."""
    from tests.oracles.smooth import van_der_pol_period

    return van_der_pol_period(mu, x0, T)


@pytest.mark.parametrize("method,tol", [("collocation", 1e-9), ("shooting", 1e-6)])
def test_van_der_pol_orbit_without_a_period_guess(method, tol):
    from casgear.model.examples import van_der_pol

    o = find_orbit(van_der_pol(mu=1.0), method=method)
    assert o.ok and o.autonomous
    assert abs(o.period - 6.663286859323130) <= tol * 6.663286859323130, o.period
    # the trivial multiplier, reported apart: 1 up to the discretisation
    assert abs(o.trivial_multiplier - 1) < 1e-9
    assert o.nontrivial_multipliers.size == 1 and abs(o.nontrivial_multipliers[0]) < 1e-3
    assert o.summary()["trivial_multiplier"]["defect"] < 1e-9


@pytest.mark.slow
def test_van_der_pol_branch_in_mu_with_the_period_unknown():
    from casgear.model.examples import van_der_pol
    from casgear.orbits import Collocation

    s = van_der_pol(mu=1.0)
    # the default adaptive mesh of 64 intervals keeps the relaxation oscillation at mu = 5 to
    # 1e-9 (measured 2e-10; 64 equal intervals: 1.5e-6 there, 6e-10 at mu = 2); shooting's RK4
    # map at 256 steps per period: 9e-5 at mu = 5, 1e-6 at mu <= 2.5
    for method, tol, mus in (("collocation", 1e-9, (0.1, 1.0, 2.5, 5.0)),
                             (Collocation(adaptive_mesh=False), 1e-9, (0.1, 1.0, 2.0)),
                             ("shooting", 2e-4, (0.1, 2.5, 5.0))):
        o = find_orbit(s, method=method, estimate_accuracy=False)
        br = continuation(o, "mu", (0.1, 5.0))
        assert br.ok and br.stops == {"forward": "bound", "backward": "bound"}, br.stop_messages
        assert not br.special_points          # the trivial multiplier is no crossing
        mu_b = np.array([q.p[0] for q in br.points])
        T_b = np.array([q.period for q in br.points])
        assert mu_b[0] == 0.1 and mu_b[-1] == pytest.approx(5.0, abs=1e-12)
        for mu in mus:
            i = int(np.argmin(np.abs(mu_b - mu)))
            ref = _vdp_period(float(mu_b[i]), br.points[i].x0, T_b[i])
            assert abs(T_b[i] - ref) <= tol * ref, (method, mu_b[i], T_b[i], ref)
        assert np.all(np.diff(T_b) > 0)           # the period grows with mu


# ---------------------------------------------------------------------------
# the second-order predictor (issue 17.5): tangents compared across meshes
# ---------------------------------------------------------------------------
def test_a_tangent_transported_to_another_mesh_is_exact_for_polynomials():
    # dw's node values from a cubic in the segment fraction: the interval polynomials (degree 4)
    # hold it exactly, so its values at another mesh's nodes are the cubic's there (round-off)
    from casgear.orbits.branches import method_of

    s = duffing(delta=0.05, alpha=1.0, beta=0.1, gamma=0.18, omega=1.0)
    o = find_orbit(s, s.p(omega=1.0), method=Collocation(intervals_per_period=16, estimate_accuracy=False))
    m = method_of(o, s.param_index("omega"))
    a, w = m.start(o)
    X, te, T = a.unpack(w)
    mesh = [np.sort(np.concatenate([[0.0, 1.0], np.random.default_rng(1).uniform(0.02, 0.98, 22)]))]
    b = m.new_problem(a.sig, a.p, mesh=mesh)
    assert b.M == 23 and not np.array_equal(b.frac[:16], a.frac)

    def cubic(u):
        return np.stack([1 - 2 * u + 3 * u ** 3, 0.5 + u ** 2], axis=-1)

    def nodes(prob):
        u = np.arange(prob.nb, dtype=float)
        t0, h = prob.interval_times(u)
        return np.concatenate([t0[:, None], prob.node_times(t0, h)], axis=1)

    dw = a.pack(cubic(nodes(a)), te)
    out = m.transported(a, dw, b)
    assert out.shape == (b.n_unknowns,)
    assert np.max(np.abs(out - b.pack(cubic(nodes(b)), te))) < 1e-13
    assert m.transported(a, dw, a) is dw
    # the protocol's default (a method that cannot compare tangents): None, first order
    from casgear.orbits.protocol import OrbitMethod
    assert OrbitMethod.transported(m, a, dw, b) is None


def test_the_second_order_predictor_lands_closer_and_the_branch_is_the_same():
    # Duffing's resonance branch from W = 1.05 over its two folds (1.2696, 1.1157): the predictor residual with the tangent's rate is
    # smaller than the first-order one at the same steps (a Taylor term of the branch), and
    # the converged points, the folds, do not depend on the predictor (to the localisation)
    from casgear.orbits import engine

    P = dict(delta=0.05, alpha=1.0, beta=0.1, gamma=0.18)
    s = duffing(**P, omega=1.05)
    o = find_orbit(s, s.p(omega=1.05), method=COLL)
    out = {}
    r0 = {}
    orig = engine.newton
    engine_default = engine.Engine.second_order
    try:
        for so in (False, True):
            engine.Engine.second_order = so
            hist = []

            def spy(*a, **k):
                res = orig(*a, **k)
                hist.append(res.history[0] if res.history else np.nan)
                return res

            engine.newton = spy
            out[so] = continuation(o, "omega", (1.05, 1.3), direction="forward", ds=0.05, ds_max=0.05,
                                   detect="fold")
            r0[so] = np.array(hist)
            engine.newton = orig
    finally:
        engine.newton = orig
        engine.Engine.second_order = engine_default
    a, b = out[False], out[True]
    assert a.ok and b.ok
    fa, fb = a.special("fold"), b.special("fold")
    assert len(fa) == len(fb) == 2                # over the upper fold, down to the lower one
    for x, y in zip(fa, fb):
        assert abs(x.value - y.value) <= x.error + y.error, (x.value, y.value)
    # the corrector's first residuals (the start's, then one per step) of the first steps (the
    # same lengths: ds_max throughout), from the second step on (a predecessor known): at least
    # 5x smaller each (measured 12x: 1.9e-4 -> 1.6e-5)
    n = 6
    assert len(r0[False]) > n and len(r0[True]) > n
    assert np.all(r0[True][2:n] < r0[False][2:n] / 5), (r0[False][:n], r0[True][:n])


def test_checkpoint_resume_keeps_the_second_order_predictor(tmp_path, interrupt_steps, monkeypatch):
    # collocation: the tangent's rate is part of a point's stored state (bit for bit again)
    from casgear.orbits import engine

    monkeypatch.setattr(engine.Engine, "second_order", True)    # an option (off by default)
    s = duffing(delta=0.05, alpha=1.0, beta=0.1, gamma=0.18, omega=1.05)
    o = find_orbit(s, s.p(omega=1.05), method=COLL)
    kw = dict(direction="forward", ds=0.05, ds_max=0.05, detect="fold")
    ref = continuation(o, "omega", (1.05, 1.2), **kw)
    interrupt_steps(8)
    with pytest.raises(KeyboardInterrupt):
        continuation(o, "omega", (1.05, 1.2), checkpoint=tmp_path / "b", **kw)
    interrupt_steps(None)
    br = continuation(o, "omega", (1.05, 1.2), checkpoint=tmp_path / "b", resume=True, **kw)
    assert len(br.points) == len(ref.points) > 8
    assert np.array_equal(br.values, ref.values)
    assert np.array_equal(np.array([q.x0 for q in br.points]), np.array([q.x0 for q in ref.points]))


def test_a_switch_never_returns_the_parent_orbit_traversed_twice(dzsys):
    """Branch switching at a period doubling: the doubled map's pitchfork carries the parent
    orbit traversed twice as well; a first step that falls back onto it is not a doubled branch
    (the full report once drew such a "P8" branch: the P4 orbit twice over). The test that
    tells them apart (branches._parent_twice) on both: the switched branch (its first step's
    halves differ by about the step) and the parent continued as a 2-period orbit (halves equal
    to the corrector's tolerance)."""
    from casgear.orbits.branches import _parent_twice

    case = dz.CASES["double_sided_p1"]
    p = _dzp(case["params"], case["params"]["Omega"])
    o = find_orbit(dzsys, p, x0=case["x_guess"], method=COLL)
    br = continuation(o, "omega", (0.468, 0.6), ds=0.02, direction="backward", detect="period-doubling")
    pd = br.special("period-doubling")[0]
    child = switch_period_doubling(br, pd)
    assert not _parent_twice(child, 1)
    d1 = np.abs(child.points[1].points[1] - child.points[1].points[0]).max()
    assert d1 > 1e-4, d1
    # the parent orbit as a 2-period orbit, continued: its halves agree all along
    twice = find_orbit(dzsys, p, x0=o.x0, periods=2, method=COLL)
    assert np.abs(twice.points[1] - twice.points[0]).max() < 1e-8
    bt = continuation(twice, "omega", (case["params"]["Omega"] - 0.02, case["params"]["Omega"]), ds=0.01,
                      direction="backward", detect=False, max_steps=3)
    assert _parent_twice(bt, 1)
