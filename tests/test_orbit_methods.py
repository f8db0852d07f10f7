"""Conformance of every registered orbit method (issue 17.1): the same oracles through
find_orbit and continuation for each settings class in
:func:`casgear.orbits.protocol.registered`, so a method added later is tested the same way.

* The forced linear oscillator ``x'' + 2 zeta x' + x = cos(w tau)``: the orbit in closed form
  (``x = A cos w tau + B sin w tau``) and its multipliers ``exp((-zeta +- i sqrt(1 - zeta^2)) T)``,
  at one point and along a branch in ``w``.
* Van der Pol at ``mu = 1``: the period 6.663286859323130 with the period an unknown.

Tolerances: RK4 at 256 steps per period has a global error ~ (T/256)^4 |x''''| ~ 1e-7 here
(T <= 2 pi / 0.5); collocation's is far smaller; 1e-6 covers both with a margin of 10.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from casgear.model.examples import van_der_pol
from casgear.model.system import System
from casgear.orbits import continuation, find_orbit
from casgear.orbits.protocol import registered

SETTINGS = sorted(registered(), key=lambda t: t.__name__)
ZETA = 0.1


def _linear():
    x, p, t = ca.SX.sym("x", 2), ca.SX.sym("p", 1), ca.SX.sym("tau")
    rhs = ca.vertcat(x[1], -2 * ZETA * x[1] - x[0] + ca.cos(p[0] * t))
    return System.from_ode("forced_linear", x, rhs, p=p, tau=t, states=("x", "v"), params=("w",), defaults=[0.7],
                           period=2 * ca.pi / p[0])


def _exact(w):
    D = (1 - w * w) ** 2 + (2 * ZETA * w) ** 2
    A, B = (1 - w * w) / D, 2 * ZETA * w / D
    T = 2 * np.pi / w
    r = np.exp(-ZETA * T)
    th = np.sqrt(1 - ZETA ** 2) * T
    return np.array([A, B * w]), np.array([r * np.exp(1j * th), r * np.exp(-1j * th)])


@pytest.fixture(scope="module")
def linear():
    return _linear()


@pytest.mark.parametrize("settings", SETTINGS, ids=lambda t: t.__name__)
def test_forced_linear_orbit_and_branch(linear, settings):
    st = settings()
    o = find_orbit(linear, {"w": 0.7}, method=st, estimate_accuracy=False)
    assert o.ok and o.method == st.name
    x0, mu = _exact(0.7)
    assert np.max(np.abs(o.x0 - x0)) <= 1e-6
    got = np.sort_complex(o.multipliers)
    assert np.max(np.abs(got - np.sort_complex(mu))) <= 1e-6
    br = continuation(o, "w", (0.5, 0.9), detect=False)
    assert br.ok and br.stops == {"forward": "bound", "backward": "bound"}, br.stop_messages
    for q in br.points:
        assert np.max(np.abs(q.x0 - _exact(float(q.p[0]))[0])) <= 1e-6, (st.name, q.p[0])


@pytest.mark.parametrize("settings", SETTINGS, ids=lambda t: t.__name__)
def test_van_der_pol_period(settings):
    o = find_orbit(van_der_pol(mu=1.0), method=settings(), estimate_accuracy=False)
    assert o.ok and o.autonomous
    # collocation ~5e-12, the RK4 map at 256 steps 6e-8
    assert abs(o.period - 6.663286859323130) <= 1e-6 * 6.663286859323130
    assert abs(o.trivial_multiplier - 1) < 1e-8
