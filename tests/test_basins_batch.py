"""The batch kernel (casgear.dynamics.batch): the plain-step RK4 period map on the jump-aligned (default)
or uniform grid, many lanes in lock step.

Oracle: the scalar PeriodMap of casgear.solve, the same discrete map.  The two differ only by the order of
floating-point operations (-ffast-math reassociates; SIMD lanes and the scalar epilogue use FMA alike), so
over a few non-chaotic periods they agree to round-off times the map's Lipschitz growth: 1e-10 relative is
a bound with room (measured 1e-15 .. 1e-14).  Checked on a time-forced system (Duffing: tau enters the
rhs, so the per-lane start cycle matters), on a three-cycle table excitation (period_cycles = 3: the
section is every third base period, the table column (c mod 3) S + k), on the dead-zone gearbox on both
grids (the aligned grid's steps differ in length: the TVMS jumps of the gearbox are step boundaries), and
with a diverging lane among finite ones.
"""
from __future__ import annotations

import numpy as np
import pytest

from casgear.dynamics import basins
from casgear.dynamics.batch import BatchMap
from casgear.model.examples import duffing
from casgear.solve import period_map
from casgear.solve.examples import table_oscillator

TOL = 1e-10


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


@pytest.fixture(scope="module")
def duff():
    s = duffing(delta=0.1, alpha=1.0, beta=1.0, gamma=0.3, omega=1.6)
    return s, period_map(s), BatchMap(s)


def test_lanes_equal_the_scalar_map_with_their_own_start_cycles(duff):
    s, pm, bm = duff
    rng = np.random.default_rng(0)
    X = rng.uniform(-2, 2, (13, 2))  # 13: SIMD body and scalar remainder both used
    cyc = np.arange(13) * 5  # every lane at its own excitation phase / time
    Y = bm.advance(X, None, 6, cyc)
    assert Y.shape == (13, 6, 2)
    for l in range(13):
        ref = pm.advance(X[l], None, 6, cycle0=int(cyc[l]))
        assert _rel(Y[l], ref) <= TOL
    assert bm.matches(pm, None, X[0])


def test_three_cycle_excitation():
    s = table_oscillator(period_cycles=3)
    pm = period_map(s, events=False)  # the batch kernel is the plain grid (a dead zone: the default locates events)
    bm = BatchMap(s)
    X = np.array([[0.1, 0.0], [0.8, -0.3], [-0.5, 0.2]])
    cyc = np.array([0, 3, 9])
    Y = bm.advance(X, None, 4, cyc)  # 4 sections = 12 base periods
    for l in range(3):
        ref = pm.advance(X[l], None, 12, cycle0=int(cyc[l]))[2::3]
        assert _rel(Y[l], ref) <= TOL
    with pytest.raises(Exception, match="multiple of period_cycles"):
        bm.advance(X, None, 1, [0, 1, 3])
    # every base period, from cycles of one phase (1 mod 3): what a sweep's watch reads
    cyc = np.array([1, 4, 10])
    Y = bm.advance_periods(X, None, 7, cyc)
    assert Y.shape == (3, 7, 2)
    for l in range(3):
        assert _rel(Y[l], pm.advance(X[l], None, 7, cycle0=int(cyc[l]))) <= TOL
    with pytest.raises(Exception, match="one phase"):
        bm.advance_periods(X, None, 1, [1, 2, 4])


@pytest.mark.parametrize("grid", ["aligned", "uniform"])
def test_gearbox_lanes(grid):
    import warnings

    from casgear import load_model
    from casgear.model import build_planetary
    from casgear.solve import static_state

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = build_planetary(load_model("paper-health"))
    p = s.p_vector({"omega": 0.5, "backlash": 2.0})
    xs = static_state(s, p)
    # plain steps: the batch kernel's map (it has no event location, which the default adds)
    pm = period_map(s, events=False, grid=grid)
    bm = BatchMap(s, grid=grid)
    X = xs + np.random.default_rng(1).uniform(-1, 1, (6, 8))
    Y = bm.advance(X, p, 3, np.zeros(6))
    for l in range(6):
        assert _rel(Y[l], pm.advance(X[l], p, 3)) <= TOL
    # the other grid's kernel is another map (the uniform grid's TVMS error, ~1e-3): refused by matches
    other = BatchMap(s, grid="uniform" if grid == "aligned" else "aligned")
    assert bm.matches(pm, p, X[0]) and not other.matches(pm, p, X[0])


def test_a_diverging_lane_leaves_the_others_alone(duff):
    s, pm, bm = duff
    X = np.array([[0.5, 0.1], [1e120, 1e120], [-0.3, 0.4]])
    Y = bm.advance(X, None, 3, [0, 0, 0])
    assert not np.all(np.isfinite(Y[1, -1])) or np.max(np.abs(Y[1, -1])) > 1e100
    for l in (0, 2):
        assert _rel(Y[l], pm.advance(X[l], None, 3)) <= TOL


def test_basins_same_labels_with_either_kernel(duff):
    s, pm, bm = duff
    grid = {"x": (-3.0, 3.0, 12), "v": (-3.0, 3.0, 12)}
    a = basins(s, None, grid, base=[0.0, 0.0], integrator=pm, kernel="batch")
    b = basins(s, None, grid, base=[0.0, 0.0], integrator=pm, kernel="scalar")
    assert a.settings["kernel"] == "batch" and b.settings["kernel"] == "scalar"
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.periods, b.periods)


# --- the batch kernel with located events (the default map, RK4(events=True)) ----------------------------
#
# Oracle: the scalar default map period_map(system) (RK4(): aligned grid, events located), lane by lane.
# Both evaluate the same SX instructions of EventStep (the fast step, the event-located step), so they
# differ only by rounding: the kernel's SIMD loop is compiled with -ffast-math (reassociation, FMA), the
# event step with the scalar map's flags.  Bound: each of the n_ops instructions of a step rounds
# differently by at most eps times the state's size X (a conservative stand-in for its operands' size),
# a local difference delta = n_ops eps X per step; the difference after N steps is at most
# sum_k |Phi(N, k)| delta <= N delta G, with G = prod_i max(1, |M_i|) over the periods' monodromy matrices
# M_i of the lane (the growth of a difference made inside period i is taken as that period's).  A lane
# whose event were missed or misplaced differs by O(h^2) (the plain kernel: 1e-4 .. 1e-3 on both systems).


def _event_bound(pm, bm, X0, p, n_periods):
    from casgear.dynamics.batch import _event_parts

    parts = _event_parts(pm.system, pm.steps_per_period)
    n_ops = parts["fast"].n_instructions()
    eps = np.finfo(float).eps
    bounds = []
    for x in X0:
        G, xs, size = 1.0, np.array(x, dtype=float), max(1.0, float(np.max(np.abs(x))))
        for i in range(n_periods):
            xs, M = pm.monodromy(xs, p, cycle0=i)
            G *= max(1.0, float(np.linalg.norm(M, 2)))
            size = max(size, float(np.max(np.abs(xs))))
        bounds.append(n_periods * pm.steps_per_period * n_ops * eps * size * G)
    return np.array(bounds)


def test_event_kernel_is_the_default_map_on_the_deadzone_oscillator():
    from casgear.model.examples import deadzone_oscillator

    s = deadzone_oscillator(zeta=0.1, b=1.0)  # a period-4 attractor with contact loss (zeta 0.05: chaotic)
    pm = period_map(s)  # the default: aligned grid, events located
    assert pm.events
    bm = BatchMap(s, events=True)
    plain = BatchMap(s)
    assert bm.events and not plain.events
    rng = np.random.default_rng(3)
    X = rng.uniform(-3, 3, (64, 2))
    cyc = np.arange(64) % 7 * 3  # own start cycles: tau enters the forcing
    n = 6
    Y, Yp = bm.advance(X, None, n, cyc), plain.advance(X, None, n, cyc)
    bound = _event_bound(pm, bm, X, None, n)
    worst_plain = 0.0
    for l in range(64):
        ref = pm.advance(X[l], None, n, cycle0=int(cyc[l]))
        assert np.max(np.abs(Y[l] - ref)) <= bound[l], l
        worst_plain = max(worst_plain, float(np.max(np.abs(Yp[l] - ref))))
    assert worst_plain > 100 * bound.max()  # the oracle tells the plain kernel from the event map
    assert bm.matches(pm, None, X[0]) and not plain.matches(pm, None, X[0])


def test_event_kernel_is_the_default_map_on_the_gearbox():
    import warnings

    from casgear import load_model
    from casgear.model import build_planetary
    from casgear.solve import static_state

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = build_planetary(load_model("paper-health"))
    p = s.p_vector({"omega": 0.5, "backlash": 2.0})
    pm = period_map(s)
    bm = BatchMap(s, events=True)
    assert bm.events and bm.chunk_steps == 8
    X = static_state(s, p) + np.random.default_rng(4).uniform(-1.5, 1.5, (24, 8))
    n = 4
    Y = bm.advance(X, p, n, np.zeros(24))
    bound = _event_bound(pm, bm, X, p, n)
    for l in range(24):
        ref = pm.advance(X[l], p, n)
        assert np.max(np.abs(Y[l] - ref)) <= bound[l], l
    assert bm.matches(pm, p, X[0])
    assert not BatchMap(s).matches(pm, p, X[0])  # the plain kernel is not the default map


def test_events_on_the_uniform_grid_are_refused_and_basins_fall_back():
    from casgear.model.examples import deadzone_oscillator
    from casgear.solve import RK4

    s = deadzone_oscillator(b=1.0)
    with pytest.raises(Exception, match="aligned grid only"):
        BatchMap(s, grid="uniform", events=True)
    pm = period_map(s, RK4(grid="uniform"))
    grid = {"x": (-2.0, 2.0, 3), "v": (-2.0, 2.0, 3)}
    with pytest.raises(Exception, match="kernel = 'batch'"):
        basins(s, None, grid, base=[0.0, 0.0], integrator=pm, kernel="batch")


def test_basins_on_the_default_map_use_the_event_kernel():
    from casgear.model.examples import deadzone_oscillator

    s = deadzone_oscillator(zeta=0.1, b=1.0)  # not chaotic: the stopping decisions see round-off only
    grid = {"x": (-3.0, 3.0, 10), "v": (-3.0, 3.0, 10)}
    a = basins(s, None, grid, base=[0.0, 0.0])
    b = basins(s, None, grid, base=[0.0, 0.0], kernel="scalar")
    assert a.settings["kernel"] == "batch" and b.settings["kernel"] == "scalar"
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.periods, b.periods)


def test_one_parameter_vector_per_lane():
    # a sweep's points as lanes: P (L, n_params), each lane its own forcing frequency and dead zone
    from casgear.model.examples import deadzone_oscillator

    s = deadzone_oscillator(zeta=0.1, b=1.0)
    pm = period_map(s)
    bm = BatchMap(s, events=True)
    L = 12
    P = np.tile(s.defaults, (L, 1))
    P[:, s.params.index("omega")] = np.linspace(0.8, 1.3, L)
    P[:, s.params.index("b")] = np.linspace(0.5, 1.5, L)
    X = np.random.default_rng(5).uniform(-3, 3, (L, 2))
    Y = bm.advance(X, P, 5, np.zeros(L))
    for l in range(L):
        bound = _event_bound(pm, bm, X[l:l + 1], P[l], 5)[0]
        assert np.max(np.abs(Y[l] - pm.advance(X[l], P[l], 5))) <= bound, l
    # the same vector in every lane is the shared-parameter call (to rounding: the per-lane entry point
    # reads p in the lane loop, the shared one lets the compiler hoist it)
    same = bm.advance(X, np.tile(s.defaults, (L, 1)), 5, np.zeros(L))
    shared = bm.advance(X, None, 5, np.zeros(L))
    assert np.max(np.abs(same - shared)) <= _event_bound(pm, bm, X, None, 5).max()
    with pytest.raises(Exception, match="one parameter vector per lane"):
        bm.advance(X, P[:3], 1, np.zeros(L))


def test_a_kernel_is_found_by_its_fingerprint_without_generating_its_c(tmp_path, monkeypatch):
    """The batch kernel's library is recorded under a fingerprint of everything its C depends on (the
    period map's fingerprint, this generator, compiler, flags, CPU): two chip depths (the same code, other
    TVMS tables) share one library, and the second finds it without building the event step's graphs or
    generating C; both advance as their own tables say (the second equals a kernel built the full way).  A
    record pointing to a missing library is ignored (the kernel is built again), and the kernel is
    rebuilt under another fingerprint when the code changes (here: the flags)."""
    import casgear.dynamics.batch as batch
    from casgear.model import build_planetary
    from casgear.solve.simulation import solver_for
    from casgear.spec import load_model

    a, b = (build_planetary(load_model("paper-fault", [f"fault.depth_mm={d}"])) for d in (0.5, 1.5))
    p = a.p({"omega": 0.7, "backlash": 2.0})
    x = solver_for(a, None).advance(np.zeros(a.nx), p, 36)[-1]
    ka = batch.BatchMap(a, 256, cache_dir=tmp_path, events=True)
    full = batch.BatchMap(b, 256, cache_dir=tmp_path / "other", events=True)    # the full way, elsewhere
    built = []
    real = batch._event_parts
    monkeypatch.setattr(batch, "_event_parts", lambda *a_, **k: built.append(1) or real(*a_, **k))
    kb = batch.BatchMap(b, 256, cache_dir=tmp_path, events=True)
    assert not built and kb.library_path == ka.library_path and kb.events and kb.chunk_steps == full.chunk_steps
    X = np.array([x, x * (1 + 1e-4)])
    np.testing.assert_array_equal(kb.advance_periods(X, p, 36, [0, 0]), full.advance_periods(X, p, 36, [0, 0]))
    assert not np.array_equal(kb.advance_periods(X, p, 36, [0, 0]), ka.advance_periods(X, p, 36, [0, 0]))
    fp = batch._fingerprint(b, 256, "aligned", True)
    batch._index_store(fp, tmp_path / "casgear_batch_missing.so", tmp_path)   # a record of a missing library
    kc = batch.BatchMap(b, 256, cache_dir=tmp_path, events=True)
    assert built and kc.library_path == ka.library_path                  # built again, the same library
    assert batch._index_lookup(fp, tmp_path) == ka.library_path         # and recorded again
    monkeypatch.setenv("CASGEAR_BATCH_CFLAGS", "-O2 -fopenmp-simd")
    assert batch._fingerprint(b, 256, "aligned", True) != fp


def test_the_fingerprints_see_each_surfaces_continuity():
    """A surface's continuity is a constant of the event step (its sliding test), decided by measurement for
    surfaces not built from fmax/fmin/fabs (at the System's defaults and mean excitation) or given by hand:
    two Systems of the same graphs whose surfaces differ in it get different fingerprints, the period map's
    and the batch kernel's (no index can hand one the other's library)."""
    import dataclasses

    import casgear.dynamics.batch as batch
    from casgear.model.examples import deadzone_oscillator
    from casgear.solve.rk4 import _fingerprint

    a = deadzone_oscillator()
    sw = a.switching
    flipped = dataclasses.replace(sw, surfaces=tuple(dataclasses.replace(s, continuous=not s.continuous)
                                                     for s in sw.surfaces))
    b = dataclasses.replace(a, switching=flipped)
    assert b.rhs is a.rhs and [s.continuous for s in b.switching.surfaces] != [s.continuous for s in sw.surfaces]
    assert _fingerprint(a, 64, 8, "aligned", True) != _fingerprint(b, 64, 8, "aligned", True)
    assert batch._fingerprint(a, 64, "aligned", True) != batch._fingerprint(b, 64, "aligned", True)
    assert _fingerprint(a, 64, 8, "aligned", True) == _fingerprint(dataclasses.replace(a), 64, 8, "aligned", True)
