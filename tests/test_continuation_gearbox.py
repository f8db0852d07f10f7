"""Continuation on the gearbox (paper-health, b = 2) against brute-force sweeps.

Shooting continues the fixed point of the very RK4 map the sweeps iterate
(256 steps per mesh period), so a stable stretch of a branch must coincide
with the sweep's period-1 points, point for point, and the sweep's period-1
must end at a period doubling of the branch (within the sweep's grid step).

What the branch shows (docs/continuation.md): two stable period-1 orbits
coexist for 0.44 < Omega < 0.535; the one reached from low speed (stretch
A) doubles near Omega = 0.535, the one the cold-start sweep sits on above
Omega ~ 0.5 (stretch C) at 0.53937 (the exact flow: 0.5393722; the default
map is the jump-aligned event-located RK4, fourth order): that is where the
sweep's period-1 ends.  A third stable stretch (B, 0.543..0.558) is a
hidden attractor the cold sweep never finds.
"""
from __future__ import annotations

import numpy as np
import pytest

from casgear.model.planetary import build_planetary
from casgear.orbits import continuation, find_orbit
from casgear.spec import load_model

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def health():
    return build_planetary(load_model("paper-health"))


@pytest.fixture(scope="module")
def branch(health):
    o = find_orbit(health, {"omega": 0.3, "backlash": 2.0}, estimate_accuracy=False)
    return continuation(o, "omega", (0.3, 0.56), direction="forward")


def _stretches(br):
    """``[(lo, hi, stable, [indices])]`` along the branch."""
    st = [o.stable for o in br.points]
    out, i0 = [], 0
    for i in range(1, len(st) + 1):
        if i == len(st) or st[i] != st[i0]:
            idx = list(range(i0, i))
            v = br.values[idx]
            out.append((float(v.min()), float(v.max()), st[i0], idx))
            i0 = i
    return out


def _orbit_at(health, br, idx, omega):
    """The branch's orbit at exactly ``omega`` on the stretch ``idx``: Newton
    from the interpolated start state."""
    v = br.values[idx]
    X = np.array([br.points[i].x0 for i in idx])
    order = np.argsort(v)
    x0 = np.array([np.interp(omega, v[order], X[order, j]) for j in range(X.shape[1])])
    return find_orbit(health, {"omega": omega, "backlash": 2.0}, x0=x0, estimate_accuracy=False)


def test_first_pd_where_the_sweeps_period_1_ends(health, branch):
    from casgear.dynamics.sweep import sweep

    grid = np.round(np.arange(0.530, 0.5451, 0.001), 6)
    res = sweep(health, {"omega": grid}, fix={"backlash": 2.0}, workers=2, show_progress=False)
    P = res.points.sort_values("omega")
    per = P["period"].to_numpy()
    last1 = float(P["omega"][per == 1].max())
    first2 = float(P["omega"][(per == 2) & (P["omega"] > last1)].min())
    pds = [sp.value for sp in branch.special("period-doubling")]
    # a period doubling of the branch between the sweep's last period-1 and first period-2 point
    assert any(last1 <= v <= first2 for v in pds), (pds, last1, first2)
    # points between them are not settled: the multiplier there is close to -1 (critical slowing down at
    # the doubling), so the transient of at most 500 periods cannot reach the period test's tolerance
    # (|mu|^500 > 1e-3, the recurrence tolerance, for |mu| > 0.986); here the one grid point 3.7e-4 below
    # the doubling (0.539)
    between = P[(P["omega"] > last1) & (P["omega"] < first2)]
    assert len(between) <= 1 and (between["period"] != 1).all() and (between["period"] != 2).all()
    for om in between["omega"]:
        near = [idx for lo, hi, stable, idx in _stretches(branch) if stable and lo <= om <= hi]
        assert near, om
        mu = abs(_orbit_at(health, branch, near[0], float(om)).max_multiplier)
        assert mu > 0.986, (om, mu)
    # ... on the stretch the sweep follows: the sweep's attractor at last1 is the branch's orbit there
    row = P[P["omega"] == last1].iloc[0]
    xf = row[[f"xf_{s}" for s in health.states]].to_numpy(float)
    dists = []
    for lo, hi, stable, idx in _stretches(branch):
        if stable and lo <= last1 <= hi:
            o = _orbit_at(health, branch, idx, last1)
            dists.append(float(np.max(np.abs(o.x0 - xf))))
    assert dists and min(dists) < 1e-7, dists
    # the first period doubling along the branch (from low speed) lies on the other stable stretch, 3e-3 below
    first = next(sp for sp in branch.special_points if sp.kind == "period-doubling").value   # along the branch
    assert first < last1 and last1 - first < 0.005


def test_stable_stretches_coincide_with_the_sweep(health, branch):
    from casgear.dynamics.sweep import sweep

    grid = np.round(np.arange(0.30, 0.5351, 0.015), 6)
    res = sweep(health, {"omega": grid}, fix={"backlash": 2.0}, workers=2, show_progress=False)
    stretches = [s for s in _stretches(branch) if s[2]]
    matched = 0
    for r in res.points.itertuples():
        if int(r.period) != 1:
            continue
        xf = np.array([getattr(r, f"xf_{s}") for s in health.states])
        best = np.inf
        for lo, hi, _, idx in stretches:
            if lo - 1e-12 <= r.omega <= hi + 1e-12 and len(idx) >= 2:
                o = _orbit_at(health, branch, idx, r.omega)
                best = min(best, float(np.max(np.abs(o.x0 - xf))))
        assert best < 1e-7, (r.omega, best)
        matched += 1
    assert matched >= 14
    # two stable period-1 orbits coexist at 0.5 (stretches A and C); B above the first PD is stable too
    cover = [s for s in stretches if s[0] <= 0.5 <= s[1]]
    assert len(cover) >= 2
    assert any(s[0] > 0.54 for s in stretches)


def test_collocation_agrees_with_the_rk4_branch_to_its_discretisation_error(health, branch):
    """The ODE's orbit (collocation) against the RK4 map's at one point of
    each stable stretch: the difference is the map's discretisation error.
    The default map (jump-aligned, event-located, 256 steps) is fourth order:
    its one-period error on this branch is 4e-8 (docs/events.md: 7.4e-8 over
    two periods against CVODES at rtol 1e-12), the fixed point's error that
    times ||(I - M)^-1|| <= 1 / (1 - |mu|) ~ 2 (|mu| <= 0.6 in the middle of
    the stable stretches): ~1e-7, bounded here by 1e-6; the uniform grid's
    first-order map differed from the ODE by ~1e-4."""
    from casgear.orbits import Collocation

    for lo, hi, stable, idx in _stretches(branch):
        if not stable or hi - lo < 0.02:
            continue
        om = 0.5 * (lo + hi)
        o = _orbit_at(health, branch, idx, om)
        oc = find_orbit(health, o.p, x0=o.x0, method=Collocation(estimate_accuracy=False))
        assert oc.ok
        assert np.max(np.abs(oc.x0 - o.x0)) < 1e-6, (om, np.max(np.abs(oc.x0 - o.x0)))
        assert oc.stable


def test_branch_to_the_zero_backlash_bound_keeps_its_order(health):
    """Collocation over b in [0, 0.05] at Omega = 1.6 from b = 0.01, both directions.  At b = 0 the
    dead zone closes (the back flank meets the drive flank): the point on the bound is a Newton
    solve at fixed b that need not lie ahead along the last tangent, and the back-flank grazing there
    is degenerate.  The branch has no fold here, so its points in arclength order must have monotone
    b (the bound point's arclength is its chord's length: a signed projection once put it in the
    middle of the forward half), and every special point lies inside the bounds (an unconverged
    grazing secant once reported b = 0.2657)."""
    from casgear.orbits import Collocation

    o = find_orbit(health, {"omega": 1.6, "backlash": 0.01}, method=Collocation(), estimate_accuracy=False)
    assert o.ok
    br = continuation(o, "backlash", (0.0, 0.05))
    assert not br.special("fold")
    assert np.all(np.diff(br.values) > 0), br.values
    f = br.frame()
    f = f[f["point_type"] == "regular"].sort_values("s")
    assert np.all(np.diff(f["backlash"].to_numpy()) > 0), f[["s", "backlash"]]
    assert br.values[0] == pytest.approx(0.0, abs=1e-12) and br.values[-1] == pytest.approx(0.05, abs=1e-12)
    for sp in br.special_points:
        assert 0.0 <= sp.value <= 0.05, (sp.kind, sp.value, sp.converged)


def test_two_excursions_born_close_together_are_both_localised(health):
    # Omega 0.658..0.671 on the period-1 collocation branch (b = 2): each sun-planet mesh gains
    # two contact-loss excursions, at 0.6622644 and 0.6672810 (0.005 apart). The grazing tests
    # localise one excursion per mesh and level, so a step across both reported only one; the
    # engine now shortens a step where two of one mesh and level change
    # (OrbitMethod.contact_changes). Both found at the default step bound, at the same values
    # as with short steps (the path does not matter).
    from casgear.orbits import Collocation

    o = find_orbit(health, {"omega": 0.655, "backlash": 2.0}, method=Collocation(estimate_accuracy=False))
    assert o.ok
    vals = {}
    for dsm in (0.5, 0.01):
        br = continuation(o, "omega", (0.655, 0.672), direction="forward", ds_max=dsm, ds=min(0.01, dsm))
        assert br.ok, br.stop_messages
        vals[dsm] = sorted(sp.value for sp in br.special("grazing"))
    assert len(vals[0.5]) == len(vals[0.01]) == 2, vals
    assert np.allclose(vals[0.5], [0.6622644, 0.6672810], atol=2e-7), vals
    assert np.allclose(vals[0.5], vals[0.01], atol=1e-9), vals
    # the meshes that graze together are listed in the system's order (sp1, sp2, sp3), whichever
    # was found first (the report printed "sp2,sp1,sp3" for the same set)
    for sp in br.special("grazing"):
        assert len(sp.meshes) == 3 and sp.meshes == ("sp1", "sp2", "sp3"), sp.meshes


def test_contact_changes_counts_excursions_per_mesh_and_level():
    from collections import Counter

    from casgear.orbits.collocation import CollocationMethod

    cc = CollocationMethod.contact_changes
    a = Counter({(3, 1): 2, (4, 1): 2})
    assert cc(None, a, a) == 0
    assert cc(None, a, Counter({(3, 1): 2, (4, 1): 2, (0, 1): 2})) == 1
    assert cc(None, a, Counter({(3, 1): 2, (4, 1): 2, (0, 1): 4, (1, 1): 4})) == 2
    assert cc(None, a, Counter({(4, 1): 2})) == 1


def _excursions_below(health, orbit, mesh: str, n: int = 4000) -> int:
    """How many contact-loss excursions (local minima of the deflection below
    the drive-flank level ``+b``) ``mesh`` makes over ``orbit``'s period,
    from the orbit's dense samples (parabola-refined minima): independent of
    the engine's grazing tests."""
    from casgear.orbits.profile import parabola_extremum, phase_samples
    from casgear.orbits.switching import DeadZones

    dz = DeadZones.of(health)
    tau, X = orbit.dense(n)
    tau, X = tau[:-1], X[:-1]
    p = health.p_vector(orbit.p)
    S = phase_samples(health, np.round(tau / float(health.base_period(p)), 12))
    i = list(dz.names).index(mesh)
    d = dz.deflections(tau, X, p, S)[i] - dz.half_width(p)[i]
    k = [j for j in range(d.size) if d[j] < d[j - 1] and d[j] <= d[(j + 1) % d.size]]
    return sum(parabola_extremum(tau, d, j, 1.0) < 0.0 for j in k)


def test_a_grazing_past_a_period_doubling_is_found_where_the_excursion_is_born(health):
    # The period-4 branch (collocation, b = 2) doubles at Omega 0.648081 and, on the unstable
    # orbit beyond, each sun-planet mesh gains a fourth contact-loss excursion at 0.6482927 (an
    # independent scan of fixed-Omega orbits: the new local minimum's depth +9.02e-5 at 0.6482,
    # -7.03e-6 at 0.6483, the same on 64 and 256 intervals to 1e-9). The one-sided localisation
    # took a corrector that failed on its first, long trial as the excursion's end: its trials
    # closed in on that failed point and reported it, 0.6483668 with error 0.0. The check here is
    # that independent count, on orbits solved at the reported value -+ (its error + 2e-7).
    from casgear.orbits import Collocation

    o = find_orbit(health, {"omega": 0.645, "backlash": 2.0}, periods=4, estimate_accuracy=False)
    oc = find_orbit(health, o.p, periods=4, x0=o.x0, cycle0=o.cycle0, method=Collocation(estimate_accuracy=False))
    assert o.ok and oc.ok
    br = continuation(oc, "omega", (0.643, 0.650))
    assert br.ok, br.stop_messages
    pd = br.special("period-doubling")
    assert len(pd) == 1 and abs(pd[0].value - 0.648081) < 1e-6, [sp.value for sp in pd]
    gz = [sp for sp in br.special("grazing") if sp.value > pd[0].value]
    assert len(gz) == 1 and gz[0].converged, [(sp.value, sp.error) for sp in br.special("grazing")]
    v, e = gz[0].value, gz[0].error
    assert e < 1e-9, e
    near = br.points[int(np.argmin(np.abs(br.values - v)))]
    counts = []
    for w in (v - e - 2e-7, v + e + 2e-7):
        q = find_orbit(health, {"omega": w, "backlash": 2.0}, periods=4, x0=near.x0, cycle0=near.cycle0,
                       method=Collocation(estimate_accuracy=False))
        assert q.ok
        counts.append([_excursions_below(health, q, m) for m in ("sp1", "sp2", "sp3")])
    assert counts == [[3, 3, 3], [4, 4, 4]], (v, e, counts)
