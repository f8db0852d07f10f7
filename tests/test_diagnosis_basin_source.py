"""sensor_signal / mesh_forces on an attractor from casgear.dynamics.basins (issue 21: ``source`` is a
Solution, a PeriodicOrbit or an attractor from ``basins``), and Structure's damping-ratio range.

Oracles that can fail:
* a basins attractor with a converged orbit gives the orbit's own signal, bit for bit (np.array_equal),
  and the same indicators (the orbit passed by hand is the independent path);
* an attractor without an orbit (a real chaotic cloud of the default model at its default parameters;
  a real period-1 attractor whose orbit is replaced by one Newton that did not converge) is simulated on
  from its last section point ``points[-1]`` at base cycle ``(len(points) - 1) * period_cycles`` with the
  run's parameters: the same signal, bit for bit, as ``continue_attractor`` called by hand with them;
  for the period-1 attractor that continuation is the orbit again, to the integration's round-off (its
  last point is the orbit's start), which checks the state and parameters picked, not only the plumbing;
* what is not accepted is an InputError naming what is missing and the accepted kinds.
"""
import dataclasses
import warnings

import numpy as np
import pytest

from casgear.diagnosis import Structure, indicator_values, mesh_forces, sensor_signal
from casgear.diagnosis.sensor import continue_attractor
from casgear.dynamics import basins
from casgear.errors import InputError
from casgear.model import build_planetary
from casgear.orbits import Shooting, find_orbit
from casgear.spec import load_model

P = {"omega": 0.5, "backlash": 2.0}        # two stable period-1 orbits coexist here (docs/basins.md)
GRID = {"z": (2.0, 6.0, 2), "y1": (0.0, 4.0, 2)}   # four starts: cheap


@pytest.fixture(scope="module")
def health():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")    # the fillet-fit range warning of the default gears
        return build_planetary(load_model("paper-health"))


@pytest.fixture(scope="module")
def periodic(health):
    b = basins(health, P, GRID, find_orbit=find_orbit)
    assert b.attractors and all(a.kind == "period-1 (mesh)" and a.orbit.ok for a in b.attractors)
    return b


@pytest.fixture(scope="module")
def chaotic(health):
    # the default parameters (Omega = 1, b = 2) are chaotic: every start ends in one cloud, no orbit
    b = basins(health, None, GRID, find_orbit=find_orbit, max_periods=100, cloud_samples=50)
    assert [a.kind for a in b.attractors] == ["chaotic"] and b.attractors[0].orbit is None
    return b


def _same_indicators(a, b):
    ia, ib = indicator_values(a), indicator_values(b)
    assert list(ia) == list(ib)
    np.testing.assert_array_equal(np.array(list(ia.values())), np.array(list(ib.values())))


def test_attractor_with_orbit_is_its_orbit_exactly(health, periodic):
    for a in periodic.attractors:
        want = sensor_signal(health, a.orbit)
        for src in (a, (periodic, a)):
            got = sensor_signal(health, src)
            assert got.source == "orbit" and got.revolutions == want.revolutions
            assert np.array_equal(got.values, want.values)
            _same_indicators(got, want)
        torque = sensor_signal(health, a, sensor="torque", structure=Structure())
        assert np.array_equal(torque.values, sensor_signal(health, a.orbit, sensor="torque",
                                                           structure=Structure()).values)
        phi, out, p, kind = mesh_forces(health, a)
        phi_o, out_o, p_o, kind_o = mesh_forces(health, a.orbit)
        assert kind == kind_o == "orbit" and np.array_equal(phi, phi_o) and np.array_equal(p, p_o)
        assert all(np.array_equal(out[n], out_o[n]) for n in out_o)


def test_chaotic_attractor_is_simulated_on_from_its_last_point(health, chaotic):
    a = chaotic.attractors[0]
    # no orbit and no parameters on the attractor: refused, saying what to pass
    with pytest.raises(InputError, match=r"no converged periodic orbit.*parameter vector.*"
                                         r"source=\(result, result\.attractors\[0\]\)"):
        sensor_signal(health, a)
    got = sensor_signal(health, (chaotic, a), revolutions=2)
    pc = int(health.period_cycles)
    sol = continue_attractor(health, a.points[-1], (len(a.points) - 1) * pc, chaotic.p, 2)
    want = sensor_signal(health, sol)
    assert got.source == "attractor" and got.revolutions == want.revolutions == 2
    assert np.array_equal(got.values, want.values)
    _same_indicators(got, want)
    phi, out, p, kind = mesh_forces(health, (chaotic, a), revolutions=2)
    assert kind == "attractor" and np.array_equal(p, chaotic.p)
    assert np.array_equal(out["force_rp1_N"], mesh_forces(health, sol)[1]["force_rp1_N"])


def test_attractor_with_failed_orbit_uses_its_points_and_parameters(health, periodic):
    a = periodic.attractors[0]
    # a real Newton that did not converge: one iteration from far off (its x0 is not on the attractor)
    failed = find_orbit(health, P, x0=a.points[0] + 0.5, method=Shooting(max_iter=1), estimate_accuracy=False)
    assert not failed.ok
    att = dataclasses.replace(a, orbit=failed)
    got = sensor_signal(health, att)
    sol = continue_attractor(health, att.points[-1], (len(att.points) - 1) * int(health.period_cycles),
                             periodic.p, 1)
    want = sensor_signal(health, sol)
    assert got.source == "attractor" and np.array_equal(got.values, want.values)
    _same_indicators(got, want)
    # paired with its run: the run's parameters, the same signal
    assert np.array_equal(sensor_signal(health, (periodic, att)).values, got.values)
    # the state picked is the stable orbit's start: the continuation is the orbit to round-off
    orb = sensor_signal(health, a.orbit)
    scale = np.max(np.abs(orb.values))
    # the continuation starts at the orbit's own first point (a Newton solution to 1e-10 of the state); a
    # stable orbit's continuation stays within that, and a force is at most ~10x as sensitive as the state:
    # 1e-9 (3e-14 measured; the other stable orbit is 0.05 of the state away, 8 orders more)
    assert np.max(np.abs(got.values - orb.values)) <= 1e-9 * scale


def test_bad_sources_name_what_is_accepted(health, periodic, chaotic):
    kinds = ("PeriodicOrbit", "PeriodicRecord", "Solution", "basins attractor", "(result, attractor)",
             "x_final, cycle_final, p")
    for bad in (42, object(), (periodic, "A0"), (1, 2)):
        with pytest.raises(InputError) as e:
            sensor_signal(health, bad)
        msg = str(e.value)
        if isinstance(bad, tuple) and bad[0] is periodic:
            assert "second item must be one of its attractors" in msg
        else:
            assert all(k in msg for k in kinds), msg
    with pytest.raises(InputError) as e:
        mesh_forces(health, object())
    assert all(k in str(e.value) for k in kinds)
    # an attractor of another run is not paired with this one's parameters
    with pytest.raises(InputError, match="is not one of the .* attractors of the Basins result"):
        sensor_signal(health, (periodic, chaotic.attractors[0]))
    # the refusal of an orbit-less attractor names the accepted kinds too
    with pytest.raises(InputError) as e:
        sensor_signal(health, chaotic.attractors[0])
    assert all(k in str(e.value) for k in kinds)


def test_structure_damping_ratio_range():
    assert Structure(damping_ratio=0.999).damping_ratio == 0.999
    for bad in (1.0, 1.5, 0.0, -0.1, float("nan"), float("inf")):
        with pytest.raises(InputError, match=r"structure damping_ratio = .* \(-\): must be (a finite number )?> 0"):
            Structure(damping_ratio=bad)
    with pytest.raises(InputError, match=r"structure damping_ratio = 1\.0 \(-\): must be > 0 and < 1"):
        Structure(damping_ratio=1.0)
    with pytest.raises(InputError, match="must be a number"):
        Structure(damping_ratio="0.05")


def test_carrier_angle_of_an_orbit_matters_only_through_its_phase(health):
    # what the basins convention (a refined orbit's first point at cycle 0) costs.  An orbit of least period
    # one excitation period is the same motion whichever whole cycle its start is labelled with: the same
    # signal, bit for bit, so a basins attractor's orbit of that period gives the motion's signal exactly.
    # A longer orbit's label picks one of its phases against the carrier: labelled one cycle later it is the
    # orbit started from its second point (to Newton's tolerance), and that signal is another one (82 % of
    # its peak apart here) -- which is why the detectability map compares every phase.
    p1 = {"omega": 0.5, "backlash": 2.0}
    o1 = find_orbit(health, p1, estimate_accuracy=False)
    s1 = sensor_signal(health, o1)
    for k in (1, 7, 20):                  # one cycle, and beyond a third of the carrier revolution (54 cycles)
        o = find_orbit(health, p1, x0=o1.x0, cycle0=o1.cycle0 + k, estimate_accuracy=False)
        assert o.ok and o.cycle0 == o1.cycle0 + k
        assert np.array_equal(sensor_signal(health, o).values, s1.values)
    p2 = {"omega": 0.6, "backlash": 2.0}  # the stable period-2 motion of docs/diagnosis.md ("phases")
    o2 = find_orbit(health, p2, periods=2, estimate_accuracy=False)
    assert o2.ok and o2.stable and np.max(np.abs(o2.points[1] - o2.points[0])) > 0.1
    s2 = sensor_signal(health, o2)
    later = sensor_signal(health, find_orbit(health, p2, periods=2, x0=o2.x0, cycle0=o2.cycle0 + 1,
                                             estimate_accuracy=False))
    other = sensor_signal(health, find_orbit(health, p2, periods=2, x0=o2.points[1], cycle0=o2.cycle0,
                                             estimate_accuracy=False))
    scale = float(np.max(np.abs(s2.values)))
    # the two are one orbit found twice by Newton (tolerance 1e-10 on the state): 5e-14 measured
    assert np.max(np.abs(later.values - other.values)) <= 1e-8 * scale
    assert np.max(np.abs(later.values - s2.values)) >= 0.1 * scale
