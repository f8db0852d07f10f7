"""The excitation as CasADi code (``evaluate.casadi``, ``Excitation.function``).

Oracles: the numeric ``Excitation.sample`` (the path of every RK4 table) at
random phases and just left and right of every breakpoint; the potential
energy method evaluated directly (``single_pair_stiffness``) for the PEM
meshes, which the Chebyshev form follows more closely than the cubic
splines behind ``sample`` do; finite differences of the AD derivatives inside
every smooth piece (C-infinity there); periodicity; pickling.
"""
import math
import pickle
import warnings

import casadi as ca
import numpy as np
import pytest

from casgear import load_model
from casgear.gears import planetary_tvms, single_pair_stiffness
from casgear.model.planetary import AnalyticTVMS, PlanetaryExcitation, build_planetary
from casgear.model.system import Excitation, TableExcitation
from casgear.solve.examples import CosSinPhase, SquareWave, forced_oscillator, square_oscillator, table_oscillator

pytestmark = pytest.mark.filterwarnings("ignore::casgear.gears.stiffness.FitRangeWarning")

#: |symbolic - sample| of the PEM stiffness signals, relative to the signal's maximum: the cubic
#: splines of ``sample`` are off the PEM by up to 6.0e-10 of the maximum (ring-planet mesh,
#: 1.8e-10 sun-planet), the Chebyshev series by ~1e-14 (measured; docs/stiffness.md)
SPLINE_TOL = 1.5e-9
#: the same for signals without a spline behind them (STE, analytic TVMS, tables, examples)
EXACT_TOL = 1e-12


@pytest.fixture(scope="module")
def models():
    return {name: build_planetary(load_model(name)) for name in ("paper-health", "paper-fault")}


def _eval(fn, phi, at=None):
    phi = np.asarray(phi, dtype=float)
    F = fn.map(phi.size)
    args = [phi[None, :]] if at is None else [phi[None, :], np.asarray(at, dtype=float)[None, :]]
    return np.asarray(F(*args))


def _rel_err(a, b):
    """max over phases of |a - b| per signal, relative to the signal's max |b|."""
    return np.abs(a - b).max(axis=1) / np.maximum(np.abs(b).max(axis=1), 1e-300)


def _is_stiffness(exc):
    return np.array([n.startswith("k_") for n in exc.names])


# ------------------------------------------------------------ agreement at random phases
@pytest.mark.parametrize("name", ["paper-health", "paper-fault"])
def test_planetary_pem_agrees_with_sample_at_random_phases(models, name):
    exc = models[name].excitation
    F = exc.function()
    assert F is not None and F.name() == "excitation" and F.size_out(0) == (exc.n, 1)
    assert F.is_a("SXFunction")
    P = exc.period_cycles
    phi = np.random.default_rng(7).uniform(-P, 2 * P, 30000)  # beyond one period: the wrap
    err = _rel_err(_eval(F, phi), exc.sample(phi))
    k = _is_stiffness(exc)
    print(f"\n{name}: worst |symbolic - sample| / max: stiffness {err[k].max():.2e}, STE {err[~k].max():.2e}")
    assert err[k].max() < SPLINE_TOL
    assert err[~k].max() < EXACT_TOL


def _pem_mesh(tv, spec, kind, i, phi):
    """The mesh stiffness with the PEM evaluated directly for every pair
    (the splines of PlanetaryTVMS replaced by the exact PEM)."""
    eps = tv._eps[kind]
    rule = tv._chip_rule(kind, i)
    out = np.zeros(phi.shape)
    for u, J in tv._pairs(kind, i, phi):
        inside = (u >= 0) & (u < eps)
        if not inside.any():
            continue
        k = np.zeros(phi.shape)
        k[inside] = single_pair_stiffness(spec, kind, u[inside]).k_N_per_m.values
        if rule is not None:
            hit = inside & (np.mod(J - rule[1], rule[2]) == 0)
            if hit.any():
                k[hit] = single_pair_stiffness(spec, kind, u[hit], chipped=True).k_N_per_m.values
        out += k
    return out


@pytest.mark.parametrize("name, over", [("paper-fault", {}),
                                        ("paper-fault", {"fault.gear": "planet", "fault.planet": 2,
                                                         "fault.tooth": 4, "mesh.ring_foundation": "sainsot"})])
def test_chebyshev_form_follows_the_pem_closer_than_the_splines(name, over):
    """Against the PEM itself the symbolic meshes are exact to ~1e-13 of the
    maximum; ``sample``'s splines are 1e-10..1e-9 off (reported)."""
    spec = load_model(name, over)
    tv = planetary_tvms(spec)
    exc = build_planetary(spec, tvms=tv).excitation
    F = exc.function()
    phi = np.random.default_rng(11).uniform(0, exc.period_cycles, 600)
    # the chipped pairs' cycles too, where the chip is in contact
    for kind in ("sun_planet", "ring_planet"):
        for i in range(tv.n_planets):
            st = tv.chipped_pair_start(i, kind)
            if st is not None:
                phi = np.concatenate([phi, st + np.random.default_rng(i).uniform(0, tv._eps[kind], 200)])
    sym = _eval(F, phi)
    num = exc.sample(phi)
    n = tv.n_planets
    worst_sym = worst_spl = 0.0
    for row, (kind, i) in enumerate([("sun_planet", i) for i in range(n)] + [("ring_planet", i) for i in range(n)]):
        pem = _pem_mesh(tv, spec, kind, i, phi) / tv.k_ref
        scale = np.abs(pem).max()
        worst_sym = max(worst_sym, np.abs(sym[row] - pem).max() / scale)
        worst_spl = max(worst_spl, np.abs(num[row] - pem).max() / scale)
    print(f"\n{over or 'sun chip'}: |symbolic - PEM| {worst_sym:.1e}, |spline (sample) - PEM| {worst_spl:.1e} of the max")
    assert worst_sym < 2e-13
    assert worst_spl > 10 * worst_sym  # the splines are the less accurate of the two


def test_pair_series_against_the_pem():
    spec = load_model("paper-fault")
    tv = planetary_tvms(spec)
    from casgear.gears.stiffness import chebyshev_eval
    for kind, curve, chipped in (("sun_planet", tv.pair_sun_planet, False), ("ring_planet", tv.pair_ring_planet, False),
                                 ("sun_planet", tv.chipped_sun_planet, True)):
        u = np.random.default_rng(3).uniform(0, curve.support, 400)
        pem = single_pair_stiffness(spec, kind, u, chipped=chipped).k_N_per_m.values
        ser = np.zeros_like(u)
        for j, sc in enumerate(curve.chebyshev()):
            m = (u >= curve.breaks[j]) & (u < curve.breaks[j + 1])
            if sc is not None:
                ser[m] = chebyshev_eval(sc[2], sc[0], sc[1], u[m])
            assert sc is None or len(sc[2]) < 40  # truncated: degree ~30
        assert np.abs(ser - pem).max() < 1e-13 * pem.max()


# ------------------------------------------------------------ breakpoints
@pytest.mark.parametrize("name", ["paper-health", "paper-fault"])
def test_planetary_at_every_breakpoint(models, name):
    """Just left and right of every breakpoint the symbolic form agrees with
    ``sample``; exactly on it, it is the right limit, and with ``at`` on the
    left piece the left limit: the jumps sit exactly at the breakpoints."""
    exc = models[name].excitation
    F, Fs = exc.function(), exc.function(select=True)
    bp = exc.breakpoints()
    assert bp.size == (75 if name == "paper-fault" else 4)
    k = _is_stiffness(exc)
    d = 1e-10  # far below the pieces' lengths, far above rounding
    for side in (-1, 1):
        ph = bp + side * d
        assert _rel_err(_eval(F, ph), exc.sample(ph))[k].max() < SPLINE_TOL
    left, right = exc.sample(bp - d), exc.sample(bp + d)
    scale = np.abs(exc.sample(np.linspace(0, exc.period_cycles, 4000))).max(axis=1)[:, None]
    on = _eval(F, bp)
    assert np.max(np.abs(on - right)[k] / scale[k]) < SPLINE_TOL
    on_left = _eval(Fs, bp, bp - 1e-6)  # the piece ending at bp, evaluated at bp
    assert np.max(np.abs(on_left - left)[k] / scale[k]) < SPLINE_TOL
    jump = np.abs(right - left)[k].max(axis=0)
    assert np.sum(jump > 0.05) >= (4 if name == "paper-health" else 72)  # contact changes are real jumps
    # a shifted jump would show at d = 1e-10: the jumps are ~0.3 of the stiffness
    assert np.max(np.abs(on_left - on)[k]) > 0.1


def test_select_continues_each_piece_analytically(models):
    """``at`` inside a piece: the piece's own smooth function on both sides of its ends."""
    exc = models["paper-fault"].excitation
    Fs = exc.function(select=True)
    bp = exc.breakpoints()
    a, b = bp[10], bp[11]
    mid = 0.5 * (a + b)
    x = np.linspace(a - 1e-4, b + 1e-4, 401)
    y = _eval(Fs, x, np.full(x.size, mid))
    inside = (x > a) & (x < b)
    assert _rel_err(y[:, inside], exc.sample(x[inside]))[_is_stiffness(exc)].max() < SPLINE_TOL
    # beyond the ends: no jump, the same polynomial continued (second differences stay
    # O(h^2) ~ 1e-5; a jump would put ~0.3 into them) ...
    d2 = np.diff(y, 2, axis=1)
    assert np.abs(d2).max() < 1e-4
    # ... while sample (and the unselected form) jump there
    k = _is_stiffness(exc)
    out = ~inside
    assert np.abs(y[:, out] - exc.sample(x[out]))[k].max() > 0.05


# ------------------------------------------------------------ smoothness inside pieces
def _derivs(F, order):
    phi = ca.SX.sym("phi")
    out = [F(phi)]
    for _ in range(order):
        out.append(ca.jacobian(out[-1], phi))
    return ca.Function("d", [phi], out)


def _smoothness_defect(F, pieces, rows, order=4, h=1e-4, n=157):
    """Largest mismatch, relative to the derivative's scale, between the AD
    derivative of order ``q`` and the central difference of order ``q - 1``
    inside the pieces, ``q = 1..order``."""
    D = _derivs(F, order)
    worst = 0.0
    for a, b in pieces:
        if b - a < 20 * h:
            continue
        x = np.linspace(a + 5 * h, b - 5 * h, n)
        Dm = D.map(x.size)
        lo, mid, hi = (Dm(v[None, :]) for v in (x - h, x, x + h))
        for q in range(1, order + 1):
            fd = (np.asarray(hi[q - 1]) - np.asarray(lo[q - 1])) / (2 * h)
            ad = np.asarray(mid[q])
            scale = np.abs(ad[rows]).max() + 1e-30
            worst = max(worst, np.abs(fd - ad)[rows].max() / scale)
    return worst


@pytest.mark.parametrize("name", ["paper-health", "paper-fault"])
@pytest.mark.slow
def test_derivatives_are_smooth_inside_pieces(models, name):
    """Inside each piece between breakpoints the AD derivatives of orders 1..4
    match central differences of the order below to O(h^2): no hidden kinks."""
    exc = models[name].excitation
    bp = np.append(exc.breakpoints(), exc.period_cycles)
    pieces = list(zip(bp[:-1], bp[1:]))
    assert _smoothness_defect(exc.function(), pieces[:12] + pieces[-3:], _is_stiffness(exc)) < 1e-4


def test_smoothness_check_detects_a_cubic_spline():
    """The same check on a cubic spline (what ``sample`` evaluates): its third
    derivative jumps at every knot, and the check says so."""
    from scipy.interpolate import CubicSpline
    x = np.linspace(0, 1, 21)
    cs = CubicSpline(x, np.cos(3 * x) + x ** 5)
    phi = ca.SX.sym("phi")
    expr = ca.SX(0)
    for j in range(x.size - 1):
        t = phi - x[j]
        c = cs.c[:, j]
        expr += ca.if_else(ca.logic_and(phi >= x[j], phi < x[j + 1]), ((c[0] * t + c[1]) * t + c[2]) * t + c[3], 0)
    F = ca.Function("spline", [phi], [expr])
    assert _smoothness_defect(F, [(0.0, 1.0)], np.array([True]), order=2) < 1e-4  # C2 ...
    assert _smoothness_defect(F, [(0.0, 1.0)], np.array([True]), order=4) > 1e-2  # ... but not C3, C4


# ------------------------------------------------------------ the other evaluate classes
def test_analytic_tvms_is_exact():
    tv = AnalyticTVMS(3, 3e8, 3.5e8, amp_sun_planet=0.2, amp_ring_planet=0.15,
                      phase_sun_planet=[0, 1 / 3, 2 / 3], phase_ring_planet=[0.1, 0.4, 0.7], period_cycles=18)
    exc = build_planetary(load_model("paper-health"), tvms=tv).excitation
    assert exc.breakpoints() is None
    phi = np.random.default_rng(2).uniform(-20, 40, 5000)
    assert _rel_err(_eval(exc.function(), phi), exc.sample(phi)).max() < EXACT_TOL


def test_unsupported_stiffness_provider_gives_no_function():
    class Opaque:  # a TVMS-like object without a symbolic form
        n_planets, k_ref, period_cycles = 3, 3e8, 1
        phase_sun_planet = phase_ring_planet = np.zeros(3)

        def k_sun_planet(self, i, phi):
            return np.full(np.shape(phi), 3e8)

        k_ring_planet = k_sun_planet

    exc = Excitation(PlanetaryExcitation(Opaque()).names(), 1, PlanetaryExcitation(Opaque()))
    assert exc.function() is None
    assert Excitation(("c", "s"), 1, lambda phi: CosSinPhase()(phi)).function() is None  # no casadi method


def test_table_excitation_is_exact():
    sysm = table_oscillator(period_cycles=3, points_per_cycle=16)
    exc = sysm.excitation
    assert isinstance(exc.evaluate, TableExcitation)
    phi = np.concatenate([np.random.default_rng(4).uniform(-4, 8, 3000),
                          np.arange(-48, 96) / 16.0])  # the samples themselves
    assert _rel_err(_eval(exc.function(), phi), exc.sample(phi)).max() < EXACT_TOL
    # selected piece continued linearly
    Fs = exc.function(select=True)
    x = np.array([1.0 / 16 + 1e-3])
    assert np.allclose(_eval(Fs, x, np.array([0.5 / 16])), exc.sample(np.array([1.0 / 16])) +
                       (exc.sample(np.array([1.0 / 16])) - exc.sample(np.array([0.0]))) * (1e-3 * 16), atol=1e-12)


@pytest.mark.parametrize("make", [lambda: forced_oscillator(forcing="excitation"),
                                  lambda: table_oscillator(smooth=True),
                                  lambda: square_oscillator((0.0, 0.4142135623730951, 1.2, 1.75, 2.0, 2.7320508075688772), 3)])
def test_small_examples_are_exact(make):
    exc = make().excitation
    phi = np.random.default_rng(5).uniform(-5, 10, 4000)
    assert _rel_err(_eval(exc.function(), phi), exc.sample(phi)).max() < EXACT_TOL
    bp = exc.breakpoints()
    if bp is not None:
        assert np.array_equal(_eval(exc.function(), bp), exc.sample(bp))  # right-continuous, like sample
        assert np.array_equal(_eval(exc.function(), bp - 1e-12), exc.sample(bp - 1e-12))


def test_square_wave_edges_are_checked():
    with pytest.raises(ValueError, match="edges"):
        SquareWave([0.3, 0.5])


# ------------------------------------------------------------ caching and pickling
def test_function_is_cached_and_not_pickled(models):
    exc = models["paper-health"].excitation
    F = exc.function()
    assert exc.function() is F and exc.function(select=True) is exc.function(select=True)
    assert exc.function(select=True) is not F and exc.function(select=True).n_in() == 2
    exc2 = pickle.loads(pickle.dumps(exc))
    assert "_function_cache" not in exc2.__dict__ and exc2.names == exc.names
    phi = np.linspace(0, 1, 37)
    np.testing.assert_array_equal(_eval(exc2.function(), phi), _eval(F, phi))
    tv = models["paper-fault"].excitation.evaluate.tvms
    tv.pair_sun_planet.chebyshev()
    assert "_chebyshev_cache" not in pickle.loads(pickle.dumps(tv.pair_sun_planet)).__dict__


def test_sample_is_untouched(models):
    """The numeric path (every RK4 table) does not see the symbolic form."""
    exc = models["paper-fault"].excitation
    phi = np.linspace(0, 18, 1001)
    before = exc.sample(phi)
    exc.function()
    exc.function(select=True)
    np.testing.assert_array_equal(exc.sample(phi), before)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fresh = build_planetary(load_model("paper-fault")).excitation
    np.testing.assert_array_equal(fresh.sample(phi), before)
    assert math.isfinite(float(np.abs(before).max()))
