"""Two-parameter continuation of period doublings and folds (casgear.orbits.continuation_2p).

* Mathieu's 2:1 tongue (tests/oracles/mathieu.py): both boundaries of the
  tongue, followed by PD continuation of the trivial orbit in (delta,
  epsilon), against the exact boundary (Brent on det(M + I) of a Taylor
  monodromy, 1e-15) and its 12th-order series at small epsilon.
* Duffing's fold curve in (omega, gamma): from the lower fold at gamma = 0.5
  through the cusp and back to gamma = 0.5 on the upper fold (harmonic
  balance values).
"""
from __future__ import annotations

import numpy as np
import pytest

from casgear.errors import InputError
from casgear.model.examples import duffing, mathieu
from casgear.orbits import continuation, continuation_2p, find_orbit
from casgear.solve.settings import RK4
from tests.oracles import duffing as df
from tests.oracles import mathieu as mt

MAP = RK4(steps_per_period=512)


@pytest.mark.parametrize("branch", [-1, +1])
def test_mathieu_tongue_boundary(branch):
    s = mathieu(delta=0.25, epsilon=0.1, zeta=0.0)
    eps = 0.1
    d0 = mt.tongue_series(eps, branch, order=3)       # a guess: the 3rd-order series is 3e-7 off
    o = find_orbit(s, {"delta": d0, "epsilon": eps, "zeta": 0.0}, x0=[0.0, 0.0], integrator=MAP,
                   estimate_accuracy=False)
    c = continuation_2p(o, ("delta", "epsilon"), ((0.0, 0.6), (0.005, 0.4)), kind="period-doubling", ds=0.02)
    assert c.ok, c.stops
    f = c.frame()
    assert f["epsilon"].min() == pytest.approx(0.005, abs=1e-12)
    assert len(f) >= 8
    err = max(abs(r.delta - mt.tongue_boundary(r.epsilon, branch)) for r in f.itertuples())
    assert err < 1e-9, err                                         # measured: 3e-11 (lower), 6e-11 (upper)
    small = f[f["epsilon"] <= 0.05]
    assert len(small)
    err_s = max(abs(r.delta - mt.tongue_series(r.epsilon, branch, order=12)) for r in small.itertuples())
    assert err_s < 1e-9
    # the critical multiplier is -1 all along (a Jordan block: the conservative boundary)
    assert np.allclose(f["mu_re"], -1.0, atol=1e-6)
    # the lower boundary lies below 1/4, the upper above (near epsilon -> 0: delta -> 1/4)
    assert np.all(branch * (f["delta"] - 0.25) >= -1e-9)


def test_duffing_fold_curve_through_the_cusp():
    c = df.CASE
    s = duffing(**c["params"], omega=1.2)
    o = find_orbit(s, {"omega": 1.2}, x0=c["branch"][1]["x0"], integrator=RK4(steps_per_period=256),
                   estimate_accuracy=False)
    br = continuation(o, "omega", (1.2, 1.8), ds=0.05, detect=["fold"])
    lower = min(br.special("fold"), key=lambda sp: sp.value)
    curve = continuation_2p(lower, ("omega", "gamma"), ((1.0, 2.0), (0.05, 0.5)), ds=0.02, ds_max=0.05,
                            direction="both")
    f = curve.frame()
    # the fold curve turns at the cusp (the smallest gamma on it) and returns to gamma = 0.5 at the upper fold
    at_top = f[np.isclose(f["gamma"], 0.5, atol=1e-12)]
    omegas = sorted(set(np.round(at_top["omega"], 9)))    # the start, reached again by the other half
    want = sorted(fo["omega"] for fo in c["folds"])
    assert len(omegas) == 2
    assert np.allclose(omegas, want, rtol=1e-7)                  # measured 4e-9 (the RK4 map's error)
    assert 0.05 < f["gamma"].min() < 0.5
    assert np.allclose(f["mu_re"], 1.0, atol=1e-6)


def test_codim2_inputs():
    s = mathieu(delta=0.25, epsilon=0.1, zeta=0.0)
    o = find_orbit(s, {"delta": 0.2, "epsilon": 0.1, "zeta": 0.0}, x0=[0.0, 0.0], integrator=MAP,
                   estimate_accuracy=False)
    with pytest.raises(InputError, match="kind"):
        continuation_2p(o, ("delta", "epsilon"), ((0, 1), (0, 1)))
    with pytest.raises(InputError, match="params"):
        continuation_2p(o, ("delta", "delta"), ((0, 1), (0, 1)), kind="fold")
    with pytest.raises(InputError, match="bounds"):
        continuation_2p(o, ("delta", "epsilon"), ((1, 0), (0, 1)), kind="fold")
    with pytest.raises(InputError, match="outside"):
        continuation_2p(o, ("delta", "epsilon"), ((0.3, 1), (0, 1)), kind="fold")
    with pytest.raises(InputError, match="point"):
        continuation_2p("orbit", ("delta", "epsilon"), ((0, 1), (0, 1)), kind="fold")


def test_a_curve_cut_by_max_steps_is_not_ok():
    """A direction that ends on the step budget before a bound is incomplete
    (issue 17.4): status not-converged, its stop says max-steps, as a Branch."""
    s = mathieu(delta=0.25, epsilon=0.1, zeta=0.0)
    eps = 0.1
    o = find_orbit(s, {"delta": mt.tongue_series(eps, -1, order=3), "epsilon": eps, "zeta": 0.0}, x0=[0.0, 0.0],
                   integrator=MAP, estimate_accuracy=False)
    c = continuation_2p(o, ("delta", "epsilon"), ((0.0, 0.6), (0.005, 0.4)), kind="period-doubling", ds=0.02,
                        max_steps=2)
    assert not c.ok
    assert c.status.code == "not-converged"
    assert "max-steps" in c.stops.values()
    assert "max_steps" in c.status.message
    full = continuation_2p(o, ("delta", "epsilon"), ((0.0, 0.6), (0.005, 0.4)), kind="period-doubling", ds=0.02)
    assert full.ok and set(full.stops.values()) == {"bound"}
