"""continuation_2p on the method protocol (issue 17.1): the curve method's conformance and
independent checks of its curves.

* Every point of a period-doubling curve is a period doubling: the orbit solved again at the
  point's two parameters by find_orbit (the ordinary shooting Newton, no bordered system) has
  a multiplier -1 within the bound that the curve's residual implies (derivation below), and a
  one-parameter continuation at the point's second parameter localises its period doubling
  (Illinois on |mu| - 1 along a branch) at the curve's first parameter within that
  localisation's error bound plus the curve's own.
* The curve method's condensed linearisation is the derivative of its residual (central
  differences).
* codim2.py has no corrector, tangent or step loop of its own (structure).

Bound on the multiplier.  The bordered system ``[[A, b], [c^T, 0]] [v; g] = [0; 1]``, ``A = M
+ I``: with ``l`` a unit left eigenvector of ``A`` (``l^T A = (lam + 1) l^T``), ``l^T A v + l^T b
g = 0`` gives ``g = -(lam + 1) l^T v / l^T b``; near the singularity ``v = r / (c^T r)`` (``r``
the unit right eigenvector) to first order, so ``|lam + 1| = |g| |l^T b| |c^T r| / |l^T r| <=
kappa |g|`` with ``kappa = 1 / |l^T r|`` (unit borders).  The orbit solved again has a
monodromy ``M'`` that differs from the curve point's by ``dM``, which moves the eigenvalue by
at most ``kappa ||dM||`` (first order); the eigenvalue's own rounding is ``kappa eps ||M||``.
The factor 2 covers the second-order terms.
"""
from __future__ import annotations

import ast
import inspect

import numpy as np
import pytest

from casgear.model.examples import deadzone_oscillator, mathieu
from casgear.orbits import codim2, continuation, continuation_2p, find_orbit
from casgear.orbits.protocol import CondensedLinearisation, OrbitMethod
from casgear.solve.settings import RK4

MAP = RK4(steps_per_period=512)
EPS = np.finfo(float).eps


def _kappa(M, lam):
    """Condition number ``1 / |l^T r|`` of the eigenvalue of ``M`` nearest ``lam`` (unit vectors)."""
    w, V = np.linalg.eig(M)
    i = int(np.argmin(np.abs(w - lam)))
    wl, U = np.linalg.eig(M.T)
    j = int(np.argmin(np.abs(wl - w[i])))
    r, l_ = V[:, i] / np.linalg.norm(V[:, i]), U[:, j] / np.linalg.norm(U[:, j])
    return complex(w[i]), 1.0 / abs(np.vdot(l_, r))


def _check_multipliers(curve, sysm, crit, rows=None):
    """Every curve point's (or the ``rows``') orbit solved again by find_orbit: a multiplier
    ``crit`` within the bound."""
    f = curve.frame()
    assert len(f) >= 5
    pts = curve.points
    if rows is not None:
        f, pts = f.iloc[rows], [pts[i] for i in rows]
    worst = 0.0
    for row, orb in zip(f.itertuples(), pts):
        p = dict(zip(sysm.params, orb.p))
        o = find_orbit(sysm, p, x0=orb.x0, integrator=orb.integrator, estimate_accuracy=False, checks=False)
        assert o.ok, o.status
        M = np.asarray(o.monodromy)
        lam, kappa = _kappa(M, crit)
        dM = float(np.linalg.norm(M - np.asarray(orb.monodromy), 2))
        bound = 2 * kappa * (abs(row.g) + dM + 10 * EPS * np.linalg.norm(M, 2))
        assert abs(lam - crit) <= bound, (row, lam, bound)
        worst = max(worst, abs(lam - crit) / bound)
    return worst


@pytest.fixture(scope="module")
def damped_pd():
    """The lower boundary of the damped Mathieu 2:1 tongue at epsilon = 0.2, from a branch in delta."""
    s = mathieu(delta=0.1, epsilon=0.2, zeta=0.02)
    o = find_orbit(s, {"delta": 0.1, "epsilon": 0.2, "zeta": 0.02}, x0=[0.0, 0.0], integrator=MAP,
                   estimate_accuracy=False)
    br = continuation(o, "delta", (0.1, 0.45), ds=0.05, detect=["period-doubling"])
    sps = sorted(br.special("period-doubling"), key=lambda sp: sp.value)
    assert len(sps) == 2                                      # both boundaries of the tongue
    curve = continuation_2p(sps[0], ("delta", "epsilon"), ((0.0, 0.6), (0.12, 0.3)), ds=0.02)
    assert curve.ok, curve.stops
    return s, curve


def test_damped_mathieu_curve_points_are_period_doublings(damped_pd):
    s, curve = damped_pd
    f = curve.frame()
    assert f["epsilon"].min() == pytest.approx(0.12, abs=1e-12)
    assert f["epsilon"].max() == pytest.approx(0.3, abs=1e-12)
    _check_multipliers(curve, s, -1.0)


def test_damped_mathieu_curve_against_one_parameter_branches(damped_pd):
    """At three of the curve's epsilons a branch in delta localises the period doubling where
    the curve has it: within the localisation's error plus the curve's own (``kappa |g| /
    |d mu / d delta|``, the slope from the branch's ends)."""
    s, curve = damped_pd
    f = curve.frame()
    for i in np.linspace(0, len(f) - 1, 3).astype(int):
        row, orb = f.iloc[i], curve.points[i]
        d_c, e_c = float(row["delta"]), float(row["epsilon"])
        p = {"delta": d_c - 0.02, "epsilon": e_c, "zeta": 0.02}
        o = find_orbit(s, p, x0=[0.0, 0.0], integrator=MAP, estimate_accuracy=False)
        br = continuation(o, "delta", (d_c - 0.02, d_c + 0.02), ds=0.01, detect=["period-doubling"])
        sps = [sp for sp in br.special("period-doubling") if abs(sp.value - d_c) < 0.01]
        assert len(sps) == 1, [sp.value for sp in br.special("period-doubling")]
        sp = sps[0]
        _, kappa = _kappa(np.asarray(orb.monodromy), -1.0)
        mu_lo = min(np.asarray(br.points[0].multipliers), key=lambda m: abs(m + 1))
        mu_hi = min(np.asarray(br.points[-1].multipliers), key=lambda m: abs(m + 1))
        slope = abs(abs(mu_hi) - abs(mu_lo)) / 0.04
        assert abs(sp.value - d_c) <= sp.error + 2 * kappa * abs(float(row["g"])) / slope, (sp.value, d_c, sp.error)


def test_dead_zone_pd_curve_points_are_period_doublings():
    """The dead-zone oscillator's first period doubling (tests/oracles/deadzone.py, pd_cascade,
    Omega 0.48756) followed in (omega, F_a) on the RK4 map of 256 steps."""
    s = deadzone_oscillator(zeta=0.05, F_m=0.1, F_a=0.1, b=0.5, omega=0.4875644024746648)
    o = find_orbit(s, {"omega": 0.4875644024746648}, x0=[0.9803067004580863, 0.42526040289617634],
                   integrator=RK4(steps_per_period=256), estimate_accuracy=False)
    c = continuation_2p(o, ("omega", "F_a"), ((0.3, 0.7), (0.08, 0.12)), kind="period-doubling", ds=0.01)
    assert c.ok, c.stops
    assert c.stops == {"forward": "bound", "backward": "bound"}
    _check_multipliers(c, s, -1.0)


def test_curve_method_linearisation_is_the_residuals_derivative(damped_pd):
    """``[A | b]`` of the curve method against central differences of its residual in ``(w,
    lam)``: the orbit rows are exact (AD of the map), the g row central differences of an AD
    product (step 1e-6: error ~ 1e-12 h^-0 + eps / h ~ 1e-10); the check's own differences
    (step 1e-5) err by ~ h^2 |F'''| + eps |F| / h < 1e-8 here."""
    s, curve = damped_pd
    orb = curve.points[len(curve.points) // 2]
    from casgear.orbits import protocol
    from casgear.orbits.orbit import Shooting

    i1, i2 = s.param_index("delta"), s.param_index("epsilon")
    shoot = protocol.method_for(Shooting(), s, orb.p, index=i1, periods=1, cycle0=0, integrator=orb.integrator)
    m = codim2.CurveMethod(shoot, i2, "period-doubling")
    assert isinstance(m, OrbitMethod)
    ctx, w = m.start(orb)
    lam = float(orb.p[i1])
    w = w + np.array([1e-3, -2e-3, 1e-3])            # off the curve and off the trivial orbit
    lin = m.linearize(ctx, w, lam)
    assert isinstance(lin, CondensedLinearisation)
    J = np.hstack([lin.A, lin.b[:, None]])
    h = 1e-5
    Jfd = np.empty_like(J)
    for j in range(w.size + 1):
        e = np.zeros(w.size + 1)
        e[j] = h
        Fp, _ = m.residual(ctx, w + e[:-1], lam + e[-1])
        Fm, _ = m.residual(ctx, w - e[:-1], lam - e[-1])
        Jfd[:, j] = (Fp - Fm) / (2 * h)
    assert np.max(np.abs(J - Jfd)) <= 1e-7 * (1 + np.max(np.abs(J))), np.abs(J - Jfd)
    # the residual the linearisation carries is the residual
    F, xs = m.residual(ctx, w, lam)
    assert np.array_equal(F, lin.F) and xs == lin.xscale


def test_codim2_has_no_corrector_tangent_or_step_loop_of_its_own():
    """codim2.py solves no linear system (the one Newton and the engine do), has no while
    loop, and drives the engine's run_direction; its map comes from the registered shooting
    method (protocol.method_for), not from the PeriodMap."""
    src = inspect.getsource(codim2)
    tree = ast.parse(src)
    calls = set()
    for node in ast.walk(tree):
        assert not isinstance(node, ast.While), f"a while loop at line {node.lineno}"
        if isinstance(node, ast.Call):
            calls.add(ast.unparse(node.func))
    for banned in ("np.linalg.solve", "np.linalg.inv", "np.linalg.lstsq", "newton", "solver_for",
                   "Buffered", "advance_tangent_p", "advance_tangent", "floquet.product"):
        assert banned not in calls, banned
    assert "run_direction" in calls and "protocol.method_for" in calls
    imports = {a.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) for a in node.names} | \
              {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert "casgear.orbits.shooting" not in imports and "casgear.solve.simulation" not in imports
    assert issubclass(codim2.CurveMethod, OrbitMethod)


def test_curve_table_save_and_metadata(damped_pd, tmp_path):
    """The table's columns (as before the protocol), values() and the saved parquet with its metadata."""
    import pandas as pd

    from casgear.io import read_table

    s, curve = damped_pd
    f = curve.frame()
    assert list(f.columns) == ["kind", "step", "s", "delta", "epsilon", "mu_re", "mu_im", "n_unstable_other", "g",
                               "x0_x", "x0_v"]
    assert np.array_equal(curve.values, f[["delta", "epsilon"]].to_numpy())
    assert np.all(np.diff(curve.s) > 0) and curve.s[f.index[f["step"] == 0][0]] <= 0.0
    assert all(o.method == "shooting" and o.extra["codim2"] == "period-doubling" for o in curve.points)
    df, meta = read_table(curve.save(tmp_path / "curve.parquet"))
    pd.testing.assert_frame_equal(df.reset_index(drop=True), f.reset_index(drop=True))
    c2 = meta["codim2"]
    assert c2["kind"] == "period-doubling" and c2["params"] == ["delta", "epsilon"] and c2["status"] == "ok"
    assert c2["integrator"]["steps_per_period"] == 512


def test_leaps_over_the_kinks_of_a_rough_map():
    """On the dead zone's RK4 map of 64 steps per period the PD curve meets kinks of the map
    (contact changes crossing stage times: the test function jumps, the corrector finds no
    point just beyond): the engine leaps over them (``CurveMethod.leap_kinks``), reports
    them, and reaches the bound; the points on either side of every leap are period
    doublings within the bound.  Whether a step lands just beyond a kink depends on the
    step sequence (the step control's): three settings (first step, ds_min; the leaps are
    30..30000 ds_min), each must reach the bound, and together they must leap (measured:
    4, 1 and 1 leaps).  Never a point outside the box (a leap across the bound ends on it)."""
    s = deadzone_oscillator(zeta=0.05, F_m=0.1, F_a=0.1, b=0.5, omega=0.4875644024746648)
    o = find_orbit(s, {"omega": 0.4875644024746648}, x0=[0.9803067004580863, 0.42526040289617634],
                   integrator=RK4(steps_per_period=64), estimate_accuracy=False)
    n_leaps = 0
    for ds, ds_min in ((0.005, 1e-5), (0.005, 1e-4), (0.003, 1e-6)):
        c = continuation_2p(o, ("omega", "F_a"), ((0.38, 0.7), (0.02, 0.3)), kind="period-doubling", ds=ds,
                            ds_min=ds_min, direction="backward")
        assert np.all(c.values[:, 0] >= 0.38 - 1e-12) and np.all(c.values[:, 1] >= 0.02 - 1e-12)
        assert c.ok and c.stops == {"backward": "bound"}, c.stops
        assert c.values[0, 0] == pytest.approx(0.38, abs=1e-12)
        n_leaps += len(c.leaps)
        vals = c.values
        near = set()
        for p1, p2 in c.leaps:
            i = int(np.argmin(np.hypot(vals[:, 0] - p1, vals[:, 1] - p2)))
            assert np.hypot(vals[i, 0] - p1, vals[i, 1] - p2) <= 1e-12     # a leap starts at a curve point
            near |= {max(i - 1, 0), i}                                        # it and the point beyond it
        _check_multipliers(c, s, -1.0, rows=sorted(near | set(range(0, len(vals), 20))))
    assert n_leaps >= 1


def test_sweep_at_parameter_columns_are_the_maps_derivatives(damped_pd):
    """``ShootingMethod.sweep_at(x, p, cols)``: one column per parameter asked, each the
    map's derivative in that parameter (central differences of ``lin.F``, step 1e-5: error
    ~ h^2 |P'''| + eps |P| / h < 1e-8 here), and ``lin.Pl`` the method's own parameter's."""
    s, curve = damped_pd
    orb = curve.points[len(curve.points) // 2]
    from casgear.orbits import protocol
    from casgear.orbits.orbit import Shooting

    i1, i2 = s.param_index("delta"), s.param_index("epsilon")
    shoot = protocol.method_for(Shooting(), s, orb.p, index=i1, periods=1, cycle0=0, integrator=orb.integrator)
    p = np.asarray(orb.p, dtype=float)
    lin, Pc = shoot.sweep_at(orb.x0, p, cols=(i1, i2))
    assert Pc.shape == (s.nx, 2)
    h = 1e-5
    for c, i in enumerate((i1, i2)):
        e = np.zeros_like(p)
        e[i] = h
        fd = (shoot.sweep_at(orb.x0, p + e)[0].F - shoot.sweep_at(orb.x0, p - e)[0].F) / (2 * h)
        assert np.abs(Pc[:, c] - fd).max() <= 1e-7 * (1 + np.abs(fd).max()), (c, Pc[:, c], fd)
    assert np.allclose(Pc[:, 0], lin.Pl, rtol=0, atol=1e-12 * (1 + np.abs(lin.Pl).max()))
    assert shoot.sweep_at(orb.x0, p)[1].shape == (s.nx, 0)
    assert shoot.sweep_at(orb.x0, p, cols=(i2,))[1].shape == (s.nx, 1)     # (nx, nx) before 2026-12-24
