"""The chunked deflection call (``defl_k``, :func:`casgear.orbits.coll_signature.deflections_at`)
against the one-column function mapped column by column (the path it replaces).

Both evaluate the same generated C of the same CasADi expression, column by
column, in the same order of operations, so they agree to the last bit; the
bound allowed is 8 ulp of the largest deflection (an FMA contraction of a few
operations by the compiler, if any, changes a result by at most an ulp each).
"""
from __future__ import annotations

import numpy as np
import pytest

from casgear.model.examples import deadzone_oscillator
from casgear.orbits.coll_signature import DEFL_CHUNK, collocation_functions, deflections_at


def _planetary():
    from casgear.model.planetary import build_planetary
    from casgear.spec import load_model

    return build_planetary(load_model("paper-health"))


@pytest.mark.parametrize("make", [deadzone_oscillator, _planetary], ids=["deadzone", "planetary"])
@pytest.mark.parametrize("n", [1, 5, DEFL_CHUNK, DEFL_CHUNK + 1, 3 * DEFL_CHUNK - 7])
def test_chunked_deflections_equal_the_column_map(make, n):
    s = make()
    fns = collocation_functions(s, True, True)
    assert "defl_k" in fns
    rng = np.random.default_rng(n)
    tau = rng.uniform(0.0, 10.0, n)
    X = rng.normal(size=(s.nx, n))
    p = np.asarray(s.p_vector(None), dtype=float)
    S = rng.uniform(-1.0, 1.0, (s.n_exc, n))
    ref = np.asarray(fns.mapped("defl", n)(tau[None, :], X, p, S)[0])
    got = deflections_at(fns, tau, X, p, S)
    assert got.shape == ref.shape
    assert np.all(np.isfinite(ref))
    bound = 8 * np.finfo(float).eps * (1.0 + np.abs(ref).max())
    assert np.max(np.abs(got - ref)) <= bound


def test_event_search_stops_at_an_exact_zero_and_at_round_off():
    """coll_signature._locate (the events of a predicted trajectory): a bracket whose
    trial hits an exact zero is done, and one whose function is at its round-off near
    the root stops when its trial no longer moves; before, the exact zero kept the
    search going all 60 iterations (62 evaluations, as on the dead zone's grazing
    steps).  Roots: exact, and within the round-off over the slope."""
    from casgear.orbits.coll_signature import _locate

    calls = {"n": 0}
    r1, r2 = 0.375, 2.0 / 3.0          # r1 exact in binary: regula falsi lands on it (g = 0)

    def g(t):
        calls["n"] += 1
        t = np.asarray(t, dtype=float)
        u = float(t[1])
        noise = 1e-15 * (1.0 if int(u * 2.0 ** 53) % 2 else -1.0)     # a round-off of either sign, never 0
        return np.array([8.0 * (t[0] - r1), 1e-2 * (u - r2) + (u - r2) ** 2 + noise])

    out = _locate(g, np.array([0.0, 0.66]), np.array([1.0, 0.9]))
    assert out[0] == r1
    assert abs(out[1] - r2) <= 2 * 1e-15 / 1e-2
    assert calls["n"] <= 40, calls["n"]


@pytest.mark.parametrize("g,root", [
    (lambda t: np.expm1(40.0 * (t - 0.1)), 0.1),      # |g(0)| / |g(1)| = 4e-18: the trials stall at t = 0
    (lambda t: 1e-16 - t ** 2, 1e-8),                  # an end 1e-16 above a tangency (a near grazing)
    (lambda t: 1e-17 - t ** 2, np.sqrt(1e-17)),
])
def test_event_search_does_not_stop_on_a_wide_bracket(g, root):
    """coll_signature._locate: where regula falsi's trials stall at one end of a
    wide bracket (the kept end's value many orders below the other's), the search
    goes on by bisection and stops only at an exact zero or a bracket one rounding
    wide (review F6: a stop at the stalled trial returned 4e-16 for the root 0.1,
    and 1e-16 - t^2 off by 1e-8).  Bound: the width tolerance, 4e-16 max(1, |t|)."""
    from casgear.orbits.coll_signature import _locate

    out = _locate(lambda t: g(np.asarray(t, dtype=float)), np.array([0.0]), np.array([1.0]))
    assert abs(out[0] - root) <= 4e-16, (out[0], root)
