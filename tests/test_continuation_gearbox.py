"""Continuation on the gearbox (paper-health, b = 2) against brute-force sweeps.

Shooting continues the fixed point of the very RK4 map the sweeps iterate
(256 steps per mesh period), so a stable stretch of a branch must coincide
with the sweep's period-1 points, point for point, and the sweep's period-1
must end at a period doubling of the branch (within the sweep's grid step).

What the branch shows (docs/continuation.md): two stable period-1 orbits
coexist for 0.44 < Omega < 0.535; the one reached from low speed (stretch
A) doubles at Omega = 0.5349 (RK4 map; the ODE, by collocation: 0.5351), the
one the cold-start sweep sits on above Omega ~ 0.5 (stretch C) at 0.5379
(ODE: 0.5394): that is where the sweep's period-1 ends.  A third stable
stretch (B, 0.543..0.558) is a hidden attractor the cold sweep never finds.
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
    assert first2 - last1 == pytest.approx(0.001)
    pds = [sp.value for sp in branch.special("period-doubling")]
    # a period doubling of the branch inside the sweep's last grid step
    assert any(last1 <= v <= first2 for v in pds), (pds, last1, first2)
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
    each stable stretch: the difference is the sweep's discretisation error
    (the map and the ODE differ by ~1e-4 here), and the ODE's first PD of
    stretch A is 2e-4 above the map's."""
    from casgear.orbits import Collocation

    for lo, hi, stable, idx in _stretches(branch):
        if not stable or hi - lo < 0.02:
            continue
        om = 0.5 * (lo + hi)
        o = _orbit_at(health, branch, idx, om)
        oc = find_orbit(health, o.p, x0=o.x0, method=Collocation(estimate_accuracy=False))
        assert oc.ok
        assert 1e-7 < np.max(np.abs(oc.x0 - o.x0)) < 1e-2
        assert oc.stable
