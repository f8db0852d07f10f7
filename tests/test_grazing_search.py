"""The one-sided grazing search (``Engine._one_sided``) on a branch written
out by hand, against its exact answers.

The branch is the parameter itself (``lam = s``, arclength from the point
``a``); a contact excursion exists for ``lam > g``.  The search is given the
points ``a`` (no excursion) and ``b`` (excursion) and must find ``g``:

* a corrector that fails on long trials (more than 0.2 from the trial it
  starts from) is no bound of the search: the excursion's depth is
  ``lam - g`` and the zero is found to ``loc_tol`` (the search once took the
  first failed trial as the far end and reported that point, converged);
* a depth that follows another excursion of the same mesh (it never
  vanishes) while the events per mesh change at ``g``: the signature's
  change is the grazing, bracketed to ``loc_tol``;
* a search that cannot converge (every trial fails) reports the whole
  interval left as its error.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from casgear.orbits import ContinuationSettings
from casgear.orbits.engine import Engine
from casgear.orbits.newton import ConvergenceError
from casgear.orbits.protocol import GrazingTest

G = 0.3


def _pt(lam):
    return SimpleNamespace(lam=float(lam), x0=np.array([float(lam)]), tx=np.zeros(1), tl=1.0,
                           key="exc" if lam > G else "none", orbit=None)


class _Search:
    """What ``_one_sided`` asks of its engine: the metric, the settings and a trial step."""

    def __init__(self, reach=math.inf, fail=False):
        self.st = ContinuationSettings()
        self.reach, self.fail, self.trials = reach, fail, 0

    _reported = Engine._reported

    @staticmethod
    def _graze_discretisation(pt, psi, f, slope):
        return float("nan")           # a branch written out by hand: no discretisation

    @staticmethod
    def dot(tx1, tl1, tx2, tl2):
        return float(tx1 @ tx2 + tl1 * tl2)

    def step_from(self, cur, target, anchor=None, max_iter=None):
        self.trials += 1
        lam = anchor.lam + target
        if self.fail or abs(lam - cur.lam) > self.reach:
            raise ConvergenceError("corrector: too far")
        return _pt(lam)


def _test(side, depth, duration, rate, exists=lambda p: p.key == "exc"):
    return GrazingTest(psi=lambda p: depth(p.lam) if exists(p) else None, two_sided=False, mesh="sp1",
                       meshes=("sp1",), flank="drive", event="contact-loss", side=side,
                       duration=lambda p: duration(p.lam), duration_rate=lambda p: rate(p.lam), test="depth")


def _run(eng, test, a, b):
    return Engine._one_sided(eng, a, b, b.lam - a.lam, test)


def test_a_failed_long_trial_is_no_bound_of_the_search():
    a, b = _pt(0.0), _pt(1.0)
    test = _test(b, lambda lam: lam - G, lambda lam: 2 * math.sqrt(lam - G), lambda lam: 1 / math.sqrt(lam - G))
    eng = _Search(reach=0.2)
    sp = _run(eng, test, a, b)
    assert sp.converged and abs(sp.value - G) <= 1e-11, (sp.value, sp.error, sp.info)
    assert abs(sp.value - G) <= sp.error + 1e-15 and sp.error < 1e-9, (sp.value, sp.error)
    assert eng.trials < 30


def test_the_search_from_the_lower_side():
    # the excursion exists below g: a is the side, the far end b
    a, b = _pt(0.0), _pt(1.0)
    for p in (a, b):
        p.key = "exc" if p.lam < G else "none"
    test = _test(a, lambda lam: G - lam, lambda lam: 2 * math.sqrt(G - lam), lambda lam: -1 / math.sqrt(G - lam),
                 exists=lambda p: p.lam < G)
    eng = _Search(reach=0.2)

    def step_from(cur, target, anchor=None, max_iter=None):
        eng.trials += 1
        lam = anchor.lam + target
        if abs(lam - cur.lam) > eng.reach:
            raise ConvergenceError("corrector: too far")
        p = _pt(lam)
        p.key = "exc" if lam < G else "none"
        return p

    eng.step_from = step_from
    sp = Engine._one_sided(eng, a, b, 1.0, test)
    assert sp.converged and abs(sp.value - G) <= 1e-11, (sp.value, sp.error, sp.info)


def test_a_depth_that_follows_another_excursion_is_bracketed_by_the_signature():
    a, b = _pt(0.0), _pt(1.0)
    test = _test(b, lambda lam: 0.01 + 1e-3 * lam, lambda lam: 0.5 + 0.01 * lam, lambda lam: 0.01)
    sp = _run(_Search(), test, a, b)
    assert sp.converged and sp.info["bracketed"], sp.info
    assert abs(sp.value - G) <= sp.error + 1e-15 and sp.error <= 1e-12, (sp.value, sp.error)


@pytest.mark.parametrize("depth", [lambda lam: 0.02, lambda lam: lam - G])
def test_a_search_whose_trials_all_fail_reports_the_interval_left(depth):
    a, b = _pt(0.0), _pt(1.0)
    test = _test(b, depth, lambda lam: 0.5, lambda lam: 0.0)
    sp = _run(_Search(fail=True), test, a, b)
    assert not sp.converged
    assert abs(sp.value - G) <= sp.error, (sp.value, sp.error)
