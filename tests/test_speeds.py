"""Operating speeds (casgear.model.speeds) against the kinematics of a fixed-ring planetary set.

Oracle, independent of the code: with the ring fixed, a carrier turning at
f_c carries every planet past the z_r ring teeth, so the mesh frequency is
f_m = z_r f_c; the Willis equation (f_s - f_c)/(f_r - f_c) = -z_r/z_s with
f_r = 0 gives f_s = f_c (1 + z_r/z_s).  Omega = f_m / f_n by definition of
the dimensionless time.
"""
import numpy as np
import pytest

from casgear.errors import InputError
from casgear.model import build_planetary, omega_for, operating_speeds
from casgear.spec import load_model


@pytest.fixture(scope="module")
def fault():
    return build_planetary(load_model("paper-fault"))


def test_kinematics(fault):
    gs = fault.meta["gear_set"]
    zs, zr, n = gs["teeth_sun"], gs["teeth_ring"], gs["n_planets"]
    assert (zs, zr, n) == (18, 54, 3)
    f_n = fault.meta["scales"]["f_n"]
    om = np.array([0.25, 0.5, 1.6])
    s = operating_speeds(fault, om)
    f_c = om * f_n / zr                                     # carrier from the mesh frequency
    # Willis with the ring fixed, written as the sun's speed relative to the carrier
    f_s = f_c - (0.0 - f_c) * zr / zs
    np.testing.assert_allclose(s.mesh_hz, om * f_n, rtol=1e-15)
    np.testing.assert_allclose(s.carrier_rpm, 60 * f_c, rtol=1e-14)
    np.testing.assert_allclose(s.sun_hz, f_s, rtol=1e-14)
    np.testing.assert_allclose(s.planet_pass_hz, n * f_c, rtol=1e-14)
    # a sun tooth meets one planet once per relative sun revolution
    np.testing.assert_allclose(s.sun_tooth_hz, (f_s - f_c), rtol=1e-14)
    assert s.as_dict()["omega"] == om.tolist()


def test_inverse_round_trip(fault):
    s = operating_speeds(fault, 0.7)
    assert float(omega_for(fault, mesh_hz=float(s.mesh_hz))) == pytest.approx(0.7, rel=1e-14)
    assert float(omega_for(fault, carrier_rpm=float(s.carrier_rpm))) == pytest.approx(0.7, rel=1e-14)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "fast"])
def test_bad_omega_names_the_key(fault, bad):
    with pytest.raises(InputError, match="omega"):
        operating_speeds(fault, bad)


def test_inverse_needs_exactly_one(fault):
    with pytest.raises(InputError, match="exactly one"):
        omega_for(fault)
    with pytest.raises(InputError, match="exactly one"):
        omega_for(fault, mesh_hz=1.0, carrier_rpm=1.0)
    with pytest.raises(InputError, match="carrier_rpm"):
        omega_for(fault, carrier_rpm=-3)


def test_not_a_gearbox():
    from casgear.model import duffing
    with pytest.raises(InputError, match="gear-set metadata"):
        operating_speeds(duffing(), 1.0)
