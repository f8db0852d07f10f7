"""Jump-aligned RK4 grid (``period_map(..., grid="aligned")``): excitation
breakpoints, the grid, order 4 across excitation jumps against exact
solutions, compiled = interpreted, tangent maps, and the planetary TVMS."""
import pickle
import warnings

import casadi as ca
import numpy as np
import pytest

from casgear.model.system import Excitation, System
from casgear.solve import RK4, period_map, simulate
from casgear.model.examples import duffing
from casgear.solve.examples import forced_oscillator, square_oscillator_exact, table_oscillator
from casgear.solve.rk4 import aligned_grid, aligned_samples
from casgear.errors import InputError


class SquareWave:
    """``s = +1`` on ``[e_0, e_1)``, ``-1`` on ``[e_1, e_2)``, ... over
    ``[0, period_cycles)`` (edges sorted, ``e_0 = 0``): right-continuous, so
    at every jump ``sample`` returns the value after it."""

    def __init__(self, edges, period_cycles=1):
        self.edges = np.asarray(edges, dtype=float)
        self.period_cycles = int(period_cycles)

    def __call__(self, phi):
        u = np.mod(np.asarray(phi, dtype=float), self.period_cycles)
        n = np.searchsorted(self.edges, u, side="right")
        return np.where(n % 2 == 1, 1.0, -1.0)[None, :]

    def breakpoints(self):
        return self.edges


#: The exact solution (piecewise matrix exponentials), shared with casgear.solve.examples' own square oscillator.
square_exact = square_oscillator_exact


def square_oscillator(edges, period_cycles=1, publish=True):
    """``x'' + 2 zeta x' + x = F1 cos(omega tau) + F2 s(phi)``, s a square wave
    with jumps at ``edges``: linear, exact solution piecewise by expm."""
    x, p, t, s = ca.SX.sym("x", 2), ca.SX.sym("p", 4), ca.SX.sym("t"), ca.SX.sym("s", 1)
    rhs = ca.vertcat(x[1], -2 * p[1] * x[1] - x[0] + p[2] * ca.cos(p[0] * t) + p[3] * s[0])
    wave = SquareWave(edges, period_cycles)
    exc = Excitation(("square",), period_cycles, wave if publish else (lambda phi: wave(phi)))
    return System(name="square_oscillator", states=("x", "v"), params=("omega", "zeta", "F1", "F2"),
                  defaults=np.array([0.8, 0.05, 0.3, 0.5]), rhs=ca.Function("rhs", [t, x, p, s], [rhs]),
                  period=ca.Function("T", [p], [2 * ca.pi / p[0]]), excitation=exc)




EDGES1 = np.array([0.0, 1 / np.pi])                      # one cycle, jumps at 0 and 0.3183
EDGES3 = np.array([0.0, 0.4142135623730951, 1.2, 1.75, 2.0, 2.7320508075688772])  # 3 cycles


def _order(Ss, errs):
    return -np.polyfit(np.log(Ss), np.log(errs), 1)[0]


# --- breakpoints -------------------------------------------------------------

def test_excitation_breakpoints_api():
    wave = SquareWave(EDGES3, 3)
    assert np.array_equal(Excitation(("s",), 3, wave).breakpoints(), EDGES3)  # from evaluate
    # the field wins, is sorted, deduplicated and stored as a tuple (hashable)
    e = Excitation(("s",), 3, wave, breakpoint_phases=np.array([2.5, 0.5, 2.5]))
    assert e.breakpoint_phases == (2.5, 0.5, 2.5) and hash(e) is not None
    assert np.array_equal(e.breakpoints(), [0.5, 2.5])
    assert Excitation(("s",), 3, lambda phi: wave(phi)).breakpoints() is None
    assert table_oscillator(period_cycles=3).excitation.breakpoints() is None
    with pytest.raises(ValueError, match=r"\[0, 3\)"):
        Excitation(("s",), 3, wave, breakpoint_phases=(0.5, 3.0)).breakpoints()


# --- the grid ----------------------------------------------------------------

def test_aligned_grid_puts_every_breakpoint_on_a_step_boundary():
    sysm = square_oscillator(EDGES3, 3)
    S = 20
    g = aligned_grid(sysm, S)
    phi, dphi = g["phi"], g["dphi"]
    assert phi.shape == (3 * S,)
    ends = phi + dphi
    for r in range(3):  # S steps per base cycle, tiling it exactly
        sl = slice(r * S, (r + 1) * S)
        assert phi[sl][0] == r and abs(ends[sl][-1] - (r + 1)) < 1e-15
        assert np.allclose(ends[sl][:-1], phi[sl][1:], rtol=0, atol=1e-15)
    for b in EDGES3:
        k = int(np.argmin(np.abs(phi - b)))
        assert abs(phi[k] - b) < 1e-15 and g["jump_start"][k] and g["jump_end"][k - 1]
    assert g["jump_start"].sum() == g["jump_end"].sum() == EDGES3.size
    # steps spread over the pieces: none longer than 1/(S - pieces + 1), none much shorter
    assert dphi.max() <= 1 / (S - 3) and dphi.min() > 0.5 / S
    # one-sided samples: the start of the step after a jump sees the new value, the end the old
    E = aligned_samples(sysm, S)
    k = int(np.argmin(np.abs(phi - EDGES3[1])))
    assert E[2, k] == -1 and E[4, k - 1] == 1 and E[3, k] == -1
    assert E[4, 3 * S - 1] == -1  # left limit at the wrap (s(3 - eps), not s(0) = +1)
    with pytest.raises(InputError, match="at least 3 steps"):
        aligned_grid(square_oscillator(EDGES3, 3), 2)


def test_aligned_equals_uniform_without_breakpoints():
    """No breakpoints: the same steps (to rounding of h = dphi T vs T/S)."""
    for sysm, p, x0 in ((forced_oscillator(forcing="excitation"), None, [0.7, -0.2]),
                        (table_oscillator(period_cycles=3), None, [0.1, 0.2]),
                        (duffing(alpha=1.0, beta=0.1), None, [0.5, 0.0])):
        p = sysm.defaults
        u = period_map(sysm, steps_per_period=32).advance(x0, p, 9, cycle0=1)
        a = period_map(sysm, steps_per_period=32, grid="aligned").advance(x0, p, 9, cycle0=1)
        assert np.abs(a - u).max() <= 1e-12 * np.abs(u).max()
        assert np.array_equal(aligned_grid(sysm, 32)["phi"][:32], np.arange(32) / 32)


# --- order against exact solutions -----------------------------------------------

def test_order_four_across_jumps_uniform_order_one():
    sysm = square_oscillator(EDGES1)
    p, x0, n = sysm.defaults, np.array([0.3, -0.1]), 5
    exact = square_exact(sysm, x0, p, n)
    Ss = np.array([16, 32, 64, 128, 256])
    err = {g: [np.abs(period_map(sysm, steps_per_period=int(S), grid=g).advance(x0, p, n) - exact).max()
               for S in Ss] for g in ("uniform", "aligned")}
    ou, oa = _order(Ss, err["uniform"]), _order(Ss, err["aligned"])
    print(f"uniform {err['uniform']} order {ou:.2f}; aligned {err['aligned']} order {oa:.2f}")
    assert abs(oa - 4) < 0.3 and err["aligned"][-1] < 3e-7
    assert 0.6 < ou < 1.4 and err["uniform"][-1] > 1e-3


def test_multi_cycle_excitation_exact_and_bookkeeping():
    """A 3-cycle excitation with different jumps in each cycle, started mid-period."""
    sysm = square_oscillator(EDGES3, 3)
    p, x0 = sysm.defaults, np.array([0.2, 0.4])
    Ss = np.array([24, 48, 96, 192])
    errs = []
    for S in Ss:
        pm = period_map(sysm, steps_per_period=int(S), grid="aligned")
        errs.append(np.abs(pm.advance(x0, p, 7, cycle0=2) - square_exact(sysm, x0, p, 7, cycle0=2)).max())
    assert abs(_order(Ss, errs) - 4) < 0.3, errs
    pm = period_map(sysm, steps_per_period=24, grid="aligned")
    X = pm.advance(x0, p, 7, cycle0=2)
    # a run continued from its end state and cycle is the same run, bit for bit
    Xa = pm.advance(x0, p, 4, cycle0=2)
    assert np.array_equal(np.vstack([Xa, pm.advance(Xa[-1], p, 3, cycle0=6)]), X)
    tau, D = pm.dense(x0, p, 7, cycle0=2)
    assert tau.shape == (7 * 24 + 1,) and np.array_equal(D[24::24], X)
    T = pm.period(p)
    assert abs(tau[0] - 2 * T) < 1e-12 and abs(tau[-1] - 9 * T) < 1e-12 and np.all(np.diff(tau) > 0)
    for b in (3 + 0.4142135623730951, 4.2, 4.75, 8.7320508075688772):  # jumps are dense-output times
        assert np.min(np.abs(tau / T - b)) < 1e-12
    # simulate passes the grid through
    sol = simulate(sysm, p, x0=x0, samples=3, transient=4, cycle0=2, integrator=RK4(24, grid="aligned"))
    assert np.array_equal(sol.samples, X[4:]) and sol.integrator.grid == "aligned"
    # the default grid is the aligned one (RK4()); the paper's equal steps on request
    assert simulate(sysm, p, x0=x0, samples=3, transient=4).integrator.grid == "aligned"
    assert simulate(sysm, p, x0=x0, samples=3, transient=4, integrator=RK4(24, grid="uniform")).integrator.grid \
        == "uniform"
    with pytest.raises(InputError, match="grid"):
        period_map(sysm, grid="adaptive")
    with pytest.raises(InputError, match="grid"):
        RK4(grid="adaptive")


def test_monodromy_is_product_of_rk4_stability_polynomials():
    """Linear x' = A x + forcing: dP/dx0 = prod_k R(h_k A), h_k the aligned steps."""
    sysm = square_oscillator(EDGES3, 3)
    p, S = sysm.defaults, 30
    pm = period_map(sysm, steps_per_period=S, grid="aligned")
    A = np.array([[0.0, 1.0], [-1.0, -2 * p[1]]])
    h = aligned_grid(sysm, S)["dphi"] * pm.period(p)
    cycle0 = 4
    M = np.eye(2)
    for c in range(cycle0, cycle0 + 3):
        r = c % 3
        for hk in h[r * S:(r + 1) * S]:
            B = hk * A
            M = (np.eye(2) + B + B @ B / 2 + B @ B @ B / 6 + B @ B @ B @ B / 24) @ M
    x1, Mp = pm.monodromy([0.3, 0.1], p, cycle0=cycle0)
    assert np.abs(Mp - M).max() < 1e-12
    assert np.allclose(x1, pm.advance([0.3, 0.1], p, 3, cycle0=cycle0)[-1], rtol=0, atol=1e-14)
    x1v, q = pm.advance_tangent([0.3, 0.1], np.array([1.0, -2.0]), p, cycle0=cycle0)
    assert q.shape == (2,) and np.isfinite(q).all()


@pytest.mark.slow
def test_compiled_matches_interpreted_and_pickles(tmp_path):
    sysm = square_oscillator(EDGES3, 3)
    p, x0 = sysm.defaults, np.array([0.2, 0.4])
    pi = period_map(sysm, steps_per_period=16, grid="aligned")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a compiler fallback would hide the compiled path
        pc = period_map(sysm, steps_per_period=16, grid="aligned", method="compiled", cache_dir=tmp_path)
        pu = period_map(sysm, steps_per_period=16, grid="uniform", method="compiled", cache_dir=tmp_path)
    assert pc.method == "compiled" and pc.library_path != pu.library_path  # its own graph, own hash
    a, b = pc.advance(x0, p, 200, cycle0=1), pi.advance(x0, p, 200, cycle0=1)
    assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()
    assert np.abs(pc.dense(x0, p, 4, cycle0=2)[1] - pi.dense(x0, p, 4, cycle0=2)[1]).max() < 1e-12
    assert np.abs(pc.monodromy(x0, p, cycle0=2)[1] - pi.monodromy(x0, p, cycle0=2)[1]).max() < 1e-12
    # the hit from the cache, and a pickled map, give the same numbers
    hit = period_map(sysm, steps_per_period=16, grid="aligned", method="compiled", cache_dir=tmp_path)
    assert hit.library_path == pc.library_path and hit.grid == "aligned"
    back = pickle.loads(pickle.dumps(pc))
    assert back.grid == "aligned" and back.library_path == pc.library_path
    assert np.array_equal(back.advance(x0, p, 50, cycle0=1), a[:50])
    assert "grid='aligned'" in repr(pc)
    assert np.array_equal(pickle.loads(pickle.dumps(pi)).advance(x0, p, 5), pi.advance(x0, p, 5))


# --- the planetary model -------------------------------------------------------

@pytest.fixture(scope="module")
def fault_models():
    from casgear import load_model
    from casgear.model.planetary import build_planetary
    spec = load_model("paper-fault")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Sainsot fit-range warnings
        return {"exact": build_planetary(spec), "none": build_planetary(spec, backlash="none")}


def test_planetary_excitation_publishes_the_tvms_jumps(fault_models):
    sysm = fault_models["exact"]
    exc = sysm.excitation
    b = exc.breakpoints()
    pc = sysm.period_cycles
    assert pc == 18 and np.all(np.diff(b) > 0) and b[0] == 0 and b[-1] < pc
    # rows 0..5: the stiffness k_sp1..3, k_rp1..3 over k_ref
    jump = np.abs(exc.sample(b + 1e-10) - exc.sample(b - 1e-10))[:6].max(axis=0)
    # contact starts and ends: the stiffness jumps by a pair's stiffness (> 0.3 k_ref) at 4 phases
    # per mesh cycle (sun-planet and ring-planet entry and exit; the planets mesh in phase);
    # the chipped sun tooth adds, in each of the 3 sun-planet meshes, a piece boundary where
    # its curve turns healthy (continuous there: a kink)
    assert np.sum(jump > 0.3) == 4 * pc and b.size == 4 * pc + 3 and np.sum(jump < 1e-6) == 3
    # between breakpoints the stiffness is continuous (no missed jump)
    phi = np.linspace(0, pc, 200001)
    k = exc.sample(phi)[:6]
    steps = np.abs(np.diff(k, axis=1)).max(axis=0)
    bb = np.append(b, pc)  # the jump at 0 is also the one at the period's end
    inside = np.searchsorted(bb, phi[1:], "right") == np.searchsorted(bb, phi[:-1], "right")
    assert steps[inside].max() < 2e-3 < steps[~inside].max()
    # every breakpoint is a step boundary of the aligned grid
    g = aligned_grid(sysm, 64)
    assert np.all(np.min(np.abs(g["phi"][None, :] - b[:, None]), axis=1) < 1e-13)
    # a smooth (analytic) TVMS publishes nothing
    from casgear.model.planetary import AnalyticTVMS, PlanetaryExcitation
    assert PlanetaryExcitation(AnalyticTVMS(3, 3e8, 3.5e8, amp_sun_planet=0.2)).breakpoints() is None


def _errors(sysm, x0, p, n, Ss, S_ref, grids=("uniform", "aligned")):
    ref = period_map(sysm, steps_per_period=S_ref, grid="aligned").advance(x0, p, n)[-1]
    return {g: np.array([np.abs(period_map(sysm, steps_per_period=S, grid=g).advance(x0, p, n)[-1] - ref).max()
                         for S in Ss]) for g in grids}


@pytest.mark.slow
def test_planetary_linear_meshes_order_four(fault_models):
    """Real PEM TVMS, no backlash (no state kinks): aligned order 4, uniform 1."""
    from casgear.solve import static_state
    sysm = fault_models["none"]
    p = sysm.p(omega=0.5)
    Ss = np.array([32, 64, 128, 256])
    e = _errors(sysm, static_state(sysm, p), p, 18, Ss, 2048)
    ou, oa = _order(Ss, e["uniform"]), _order(Ss, e["aligned"])
    print(f"linear meshes: uniform {e['uniform']} order {ou:.2f}; aligned {e['aligned']} order {oa:.2f}")
    assert abs(oa - 4) < 0.3
    assert 0.6 < ou < 1.4
    assert e["aligned"][2] < 1e-3 * e["uniform"][2]


@pytest.mark.slow
def test_planetary_backlash_aligned_much_closer(fault_models):
    """Omega = 0.5, b = 2 (the ring-planet meshes lose contact): the aligned
    grid is far ahead of the uniform one, but the dead-zone kinks, which
    fall inside steps, cost it the clean fourth order."""
    from casgear.solve import static_state
    sysm = fault_models["exact"]
    p = sysm.p(omega=0.5)
    x0 = static_state(sysm, p)
    Ss = np.array([64, 128, 256, 512])
    e = _errors(sysm, x0, p, 18, Ss, 2048)
    print(f"backlash: uniform {e['uniform']}; aligned {e['aligned']}")
    assert np.all(e["aligned"] < 0.03 * e["uniform"])
    assert e["aligned"][2] < 2e-3 * e["uniform"][2] and e["aligned"][2] < 1e-6
    # contact loss does happen on this run (a kink RK4 steps across)
    pm = period_map(sysm, steps_per_period=256, grid="aligned")
    tau, X = pm.dense(x0, p, 18)
    c = sysm.output(tau, X, p)["contact_rp1"]
    assert np.unique(c).size == 2


@pytest.mark.slow
def test_planetary_against_cvodes(fault_models, tmp_path):
    """On the periodic orbit at Omega = 0.5, b = 2 (fault section), against
    CVODES (rtol 1e-8, exact excitation; 5e-8 from its rtol 1e-10 result
    here): ~60 s of CVODES for one fault period."""
    from casgear.solve import CvodesMap
    sysm = fault_models["exact"]
    p = sysm.p(omega=0.5)
    pc = sysm.period_cycles
    pm = period_map(sysm, steps_per_period=1024, grid="aligned", method="compiled", cache_dir=tmp_path)
    s = simulate(sysm, p, samples=1, transient=60 * pc, section="fault", integrator=pm)
    xs, c0 = s.samples[-1], int(s.cycles[-1])
    Xc, status, _ = CvodesMap(sysm, rtol=1e-8, atol=1e-10).run(xs, p, pc, cycle0=c0)
    assert status == "ok"
    err = {}
    for grid in ("uniform", "aligned"):
        pmS = period_map(sysm, steps_per_period=256, grid=grid, method="compiled", cache_dir=tmp_path)
        err[grid] = np.abs(pmS.advance(xs, p, 20 * pc, cycle0=c0)[-1] - Xc[-1]).max()
    print(err)
    assert err["uniform"] > 3e-4 and err["aligned"] < 3e-6


def test_aligned_samples_are_computed_once_per_system_and_read_only():
    """The scalar map and the batch kernel read one stage table per System and S (computed once: the TVMS
    sampling is most of a period map's set-up); it is read-only, so no reader can change another's; a
    System with other excitation data (a shared cache would be wrong) gets its own, the direct
    computation's."""
    from casgear.model import build_planetary
    from casgear.solve.rk4 import _aligned_samples
    from casgear.spec import load_model

    a, b = (build_planetary(load_model("paper-fault", [f"fault.depth_mm={d}"])) for d in (0.5, 1.5))
    E = aligned_samples(a, 64)
    assert aligned_samples(a, 64) is E and not E.flags.writeable
    with pytest.raises(ValueError):
        E[0, 0] = 1.0
    np.testing.assert_array_equal(E, _aligned_samples(a, 64))
    Eb = aligned_samples(b, 64)
    assert Eb is not E and not np.array_equal(Eb, E)
    np.testing.assert_array_equal(Eb, _aligned_samples(b, 64))
