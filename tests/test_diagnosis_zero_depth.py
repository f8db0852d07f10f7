"""A chip of zero depth is the healthy tooth: the same motion gives the same sensor signal and the same
condition indicators to round-off (issue 21, "equal the healthy ones at zero depth to round-off").

Oracle: the healthy model (period 1) and the fault model at depth 0 (period 18) are different Systems
(different compiled kernels, different excitation tables over 1 and 18 mesh cycles), but zero depth gives
back the healthy TVMS exactly.  Both are integrated from the *same* state (the healthy period-1 orbit's)
over the same 18 mesh periods and recorded densely; the records are then the same motion, not two orbits
each converged to its own Newton tolerance (the comparison of those is in
tests/test_diagnosis_indicators.py, to Newton's 1e-11 times the indicators' sensitivity).

Error analysis for the bound: the two integrations differ only by the order of floating-point operations,
~eps = 1.1e-16 per operation; over 4608 RK4 steps of a strongly stable orbit (|mu| ~ 4e-7 per fault
period) the states stay within ~1e2 eps relative (measured 1.9e-15).  The indicators are moments of the
TSA's parts; the difference signal is ~3 % of the raw one (energy ratio 0.028), so its relative error is
~36x the raw signal's, and an eighth moment (M8A) multiplies a relative error by 8: ~3e2 x 1e2 eps ~ 3e-12
at most (measured 2e-13 for M8A, 1e-13 for FM4).  1e-11 allows that with a margin; the former bug (the
healthy gearbox given the chipped model's mean stiffness, 0.4 % lower mean stiffness in the damping) moved FM4 by 4e-4.
"""
import warnings

import numpy as np
import pytest

from casgear.diagnosis import indicator_values, sensor_signal
from casgear.diagnosis.condition import INDICATORS
from casgear.diagnosis.sensor import PeriodicRecord
from casgear.model import build_planetary
from casgear.orbits import find_orbit
from casgear.solve.simulation import solver_for
from casgear.spec import load_model

POINT = {"omega": 0.5, "backlash": 2.0}


def _record(system, x0, periods: int):
    """The dense record of ``periods`` mesh periods of ``system`` from ``x0`` at cycle 0, at the system's own
    parameters (a PeriodicRecord: the source sensor_signal treats as one orbit period)."""
    pm = solver_for(system, None)
    pv = system.p_vector(POINT)
    tau, X = pm.dense(np.asarray(x0, dtype=float), pv, periods, cycle0=0)
    return PeriodicRecord(system=system, p=pv, periods=periods, period=periods * float(pm.period(pv)), tau=tau, X=X,
                          recurrence=0.0, cycle0=0)


def test_zero_depth_indicators_equal_healthy_to_round_off():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        health = build_planetary(load_model("paper-health"))
        zero = build_planetary(load_model("paper-fault", ["fault.depth_mm=0"]))
    k = int(zero.period_cycles)
    assert k == 18 and int(health.period_cycles) == 1
    # zero depth: the fault model's own parameters are the healthy model's (its mean stiffness too)
    assert np.array_equal(health.p_vector(POINT), zero.p_vector(POINT))
    orb = find_orbit(health, POINT, periods=1, estimate_accuracy=False)
    assert orb.ok and orb.stable
    rh, rz = _record(health, orb.x0, k), _record(zero, orb.x0, k)
    assert np.max(np.abs(rh.X - rz.X)) <= 1e-13 * np.max(np.abs(rh.X))       # the same motion (1e2 eps above)
    vh = indicator_values(sensor_signal(health, rh))
    vz = indicator_values(sensor_signal(zero, rz))
    for name in INDICATORS:
        assert vz[name] == pytest.approx(vh[name], rel=1e-11, abs=0.0), name


def test_a_record_of_another_depth_is_refused():
    # a chip-depth variant of one model file keeps the System's name: the model content tells them apart
    from casgear.errors import InputError

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        zero = build_planetary(load_model("paper-fault", ["fault.depth_mm=0"]))
        chip = build_planetary(load_model("paper-fault", ["fault.depth_mm=1.5"]))
    assert zero.name == chip.name
    rec = _record(zero, np.zeros(zero.nx), 18)
    with pytest.raises(InputError, match="a record of another model"):
        sensor_signal(chip, rec)
    assert sensor_signal(zero, rec).values.size > 0
