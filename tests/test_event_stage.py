"""The state-only event stage (``EventStep.stage_function(tangent=False)``,
used by ``advance``/``dense``/sweeps and the batch kernel, compiled with the
hot path's flags) against the tangent-carrying stage (``tangent=True``,
monodromy, LLE, ``dP/dp``; compiled cold): the same states to round-off,
and the tangent paths still on the tangent-carrying stage.

Round-off bound used below.  Both stages evaluate the same value expressions
(the tangent stage only adds the forward-derivative rows), so in IEEE
arithmetic they can differ only where an evaluation order or a fused
multiply-add differs: at most one rounding per operation on the longest
dependency chain of a step.  That chain (four RK4 stages of the field, the
Hermite cubic, six Newton iterations, the two pieces of the split step) is
shorter than ``CHAIN = 200`` operations, each of relative error ``eps``
on values of size ``max(1, |x|)``: a step's states agree to
``CHAIN * eps * max(1, |x|)``.  Over ``n`` steps the differences are carried
by the map's transition matrices, bounded (Gronwall) by ``exp(L t)`` with
``L`` the largest norm of the field's Jacobian on either branch.  A stage
that were wrong in any part (the flip of the modes, the located time, a
piece) would differ by O(h) ~ 1e-2 or at best by the plain grid's 5e-4
(tests/test_event_map.py), far above these bounds (<= 1e-6).
"""
import math

import casadi as ca
import numpy as np

from casgear.model.examples import deadzone_oscillator
from casgear.solve import RK4, period_map
from casgear.solve import compiled
from casgear.solve.events import STATE_STAGE_NAME, EventStep, event_switching
from casgear.solve.rk4 import aligned_samples

EPS = np.finfo(float).eps
CHAIN = 200
OMEGA, S = 0.8, 256
X0 = np.array([1.5, 0.3])
N_PERIODS = 3  # 7 contact changes (tests/test_event_map.py)


def _lipschitz(sysm, p):
    """Largest 2-norm of the field's Jacobian on both sides of the dead zone (``|x| > b`` and inside)."""
    x, t = ca.SX.sym("x", sysm.nx), ca.SX.sym("t")
    J = ca.Function("J", [t, x], [ca.jacobian(sysm.rhs(t, x, p, ca.SX(0, 1)), x)])
    return max(np.linalg.norm(np.asarray(J(0.0, xs)), 2) for xs in ([2.0, 0.0], [0.0, 0.0], [-2.0, 0.0]))


def _steps(sysm):
    ev = EventStep(sysm, event_switching(sysm), S, aligned=True)
    return ev, ev.functions("t_state", 0), ev.functions("t_tan", 1)


def test_state_only_step_equals_the_tangent_carrying_step_each_step():
    """Step by step along 3 periods with 7 contact changes: the same input
    ``z`` to the state-only step and to the one-direction tangent step
    (seed ``e_1``); their states, modes and codes agree to ``CHAIN eps
    max(1, |x|)`` at every step, event steps included."""
    sysm = deadzone_oscillator(omega=OMEGA, b=1.0)
    p = sysm.defaults.copy()
    ev, f0, f1 = _steps(sysm)
    E = aligned_samples(sysm, S)
    nx, ng = sysm.nx, ev.ng
    z = np.concatenate([X0, np.asarray(ev.init_carry(ca.DM(X0), ca.DM(0, 1), ca.DM(p), 0)).ravel()])
    switches = 0
    for n in range(N_PERIODS):
        w = np.append(p, float(n))
        for k in range(S):
            za = np.asarray(f0(z, E[:, k], w)).ravel()
            zb = np.asarray(f1(np.concatenate([z, np.eye(nx)[:, 0]]), E[:, k], w)).ravel()
            tol = CHAIN * EPS * max(1.0, np.abs(z[:nx]).max())
            assert np.abs(za[:nx] - zb[:nx]).max() <= tol, (n, k)
            assert np.array_equal(za[nx:nx + ng + 1], zb[nx:nx + ng + 1]), (n, k)  # modes and code
            switches += int(np.any(za[nx:nx + ng] != z[nx:nx + ng]))
            z = za
    assert switches >= 6  # the event stage ran on the crossings (both flanks, several times)


def test_compiled_state_map_equals_the_tangent_map_state(tmp_path):
    """The compiled library: ``advance`` (chunked fold, state-only stage at
    the hot flags) against the state rows of ``monodromy`` (tangent stage,
    cold flags) over one period from each of 3 starts on the orbit with
    events; bound ``S CHAIN eps max(1, |x|) exp(L T)`` (module docstring)."""
    sysm = deadzone_oscillator(omega=OMEGA, b=1.0)
    p = sysm.defaults.copy()
    pm = period_map(sysm, RK4(steps_per_period=S, events=True, cache_dir=str(tmp_path)))
    assert pm.method == "compiled" and pm.events
    src = next(tmp_path.glob("casgear_*.c")).read_text()
    # the tangent stage compiled cold, the state-only one with the library's flags
    cold = src.split(f'#pragma GCC optimize ("{compiled.COLD_LEVEL}")')
    assert len(cold) == 2 and cold[1].split("#pragma GCC pop_options")[0].count("/* cg_event_stage:") == 1
    assert f"/* {STATE_STAGE_NAME}:" in src and f"/* {STATE_STAGE_NAME}:" not in cold[1].split("#pragma GCC pop")[0]
    growth = math.exp(_lipschitz(sysm, p) * pm.period(p))  # Gronwall over one period
    X = pm.advance(X0, p, N_PERIODS)
    starts = np.vstack([X0, X[:-1]])
    for j, x in enumerate(starts):
        xa = pm.advance(x, p, 1, cycle0=j)[0]
        xm, _ = pm.monodromy(x, p, n_periods=1, cycle0=j)
        bound = S * CHAIN * EPS * max(1.0, np.abs(x).max()) * growth
        assert np.abs(xa - xm).max() <= bound, j
    assert bound < 1e-6  # far below what a wrong stage gives (module docstring)


def test_tangent_paths_keep_the_tangent_carrying_stage():
    """Monodromy, LLE and ``dP/dp`` steps (``functions(name, k >= 1)``,
    with or without parameter directions) call the one-direction tangent
    stage and never the state-only one; the state-only step calls only the
    state-only stage."""
    sysm = deadzone_oscillator(omega=OMEGA, b=1.0)
    ev = EventStep(sysm, event_switching(sysm), S, aligned=True)

    def called(fn):
        return {g.name() for g in fn.find_functions()}

    assert STATE_STAGE_NAME in called(ev.functions("a", 0)) and "cg_event_stage" not in called(ev.functions("a", 0))
    for k, pd in ((1, False), (2, False), (sysm.nx + sysm.n_params, True)):
        names = called(ev.functions(f"b{k}", k, p_dirs=pd))
        assert "cg_event_stage" in names and STATE_STAGE_NAME not in names, (k, pd)
    # the tangent stage's value rows are the state-only stage's (same inputs, zero tangent)
    st1, st0 = ev.stage_function(), ev.stage_function(tangent=False)
    assert st1.size1_in(0) == st0.size1_in(0) + 2 * sysm.nx + 1
    assert st0.n_in() == 3 and st1.n_in() == 4


def test_the_check_is_any_surface_on_the_wrong_side():
    """The per-step check (``EventStep._crossed``: one pairwise ``fmin`` of
    ``g_i sigma_i`` against 0) flags exactly the steps where some
    ``g_i sigma_i < 0``, for 1..13 surfaces (odd and even counts of the
    tree), values with exact zeros and signed zeros included."""
    rng = np.random.default_rng(3)
    for n in range(1, 14):
        g, sg = ca.SX.sym("g", n), ca.SX.sym("s", n)
        F = ca.Function("F", [g, sg], [EventStep._crossed(g, sg)])
        for _ in range(200):
            gv = rng.choice([-1.0, -0.0, 0.0, 1.0], n) * rng.uniform(0.5, 2.0, n)
            sv = rng.choice([-1.0, 1.0], n)
            assert float(F(gv, sv)) == float(np.any(gv * sv < 0)), (gv, sv)
