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
