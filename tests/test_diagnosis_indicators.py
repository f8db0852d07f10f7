"""Condition indicators (casgear.diagnosis.condition) against closed forms on
synthetic signals, and on the model: a chipped sun tooth of zero depth gives
the healthy indicators to round-off, and the indicators grow with the depth.

Closed forms (central moments of one period, exact for sampled sines whose
order is below the Nyquist order / 4, so that sin^8 has no alias):
sine: m4/m2^2 = 3/2, m6/m2^3 = 5/2, m8/m2^4 = 35/8, crest sqrt(2);
one impulse per Q samples: kurtosis (Q^2 - 3Q + 3)/(Q - 1), crest sqrt(Q - 1);
pure mesh tone A cos(z_r theta): FM0 = 2A / A = 2.
"""
import math
import warnings

import numpy as np
import pytest

from casgear.diagnosis import INDICATORS, SensorSignal, indicator_values, indicators, sensor_signal, split_signal
from casgear.errors import InputError

ZR, N = 54, 3
M = 64 * ZR
TH = 2 * np.pi * np.arange(M) / M


def sig(values):
    return SensorSignal.from_values(values, teeth_ring=ZR, n_planets=N, teeth_sun=18)


def test_sine_moments():
    # order 10: neither a mesh harmonic nor a first-order sideband nor a low order: d = r = x
    v = indicator_values(sig(3.0 * np.cos(10 * TH + 0.4) + 7.0))
    assert v["rms"] == pytest.approx(3 / math.sqrt(2), rel=1e-13)
    assert v["kurtosis"] == pytest.approx(1.5, rel=1e-12)
    assert v["fm4"] == pytest.approx(1.5, rel=1e-12)
    assert v["na4"] == pytest.approx(1.5, rel=1e-12)
    assert v["m6a"] == pytest.approx(2.5, rel=1e-12)
    assert v["m8a"] == pytest.approx(35 / 8, rel=1e-12)
    # the crest of a sampled sine: its largest sample over the rms (the peak is within half a sample)
    peak = np.max(np.abs(np.cos(10 * TH + 0.4)))
    assert v["crest"] == pytest.approx(math.sqrt(2) * peak, rel=1e-12)
    assert math.isnan(v["fm0"])      # no mesh harmonic: FM0 is undefined


def test_gaussian_kurtosis():
    rng = np.random.default_rng(7)
    x = rng.standard_normal(M)
    v = indicator_values(sig(x))
    # standard error of the sample kurtosis sqrt(24 / M) = 0.042: 6 sigma
    assert v["kurtosis"] == pytest.approx(3.0, abs=0.25)
    assert v["fm4"] == pytest.approx(3.0, abs=0.3)   # the difference signal keeps ~90 % of white noise


def test_fm0_of_a_mesh_tone():
    # 64 samples per mesh cycle hit the tone's phases 0 and pi: the sampled peak-to-peak is exactly 2 A
    v = indicator_values(sig(5.0 * np.cos(ZR * TH)))
    assert v["fm0"] == pytest.approx(2.0, rel=1e-12)
    y = 5.0 * np.cos(ZR * TH + 1.0)
    assert indicator_values(sig(y))["fm0"] == pytest.approx((y.max() - y.min()) / 5.0, rel=1e-12)
    x = 5.0 * np.cos(ZR * TH) + 2.0 * np.cos(2 * ZR * TH)
    assert indicator_values(sig(x))["fm0"] == pytest.approx((x.max() - x.min()) / 7.0, rel=1e-12)
    assert math.isnan(v["fm4"])      # the difference signal is zero


def test_impulse_train():
    for per_rev in (1, 3, 6):
        x = np.zeros(M)
        x[:: M // per_rev] = 2.5
        Q = M // per_rev
        v = indicator_values(sig(x))
        assert v["kurtosis"] == pytest.approx((Q * Q - 3 * Q + 3) / (Q - 1), rel=1e-11)
        assert v["crest"] == pytest.approx(math.sqrt(Q - 1), rel=1e-12)


def test_energy_ratio_and_sideband_level():
    A, B, C, D = 4.0, 0.5, 1.0, 0.25
    x = A * np.cos(ZR * TH) + B * np.cos(10 * TH) + C * np.cos((ZR - N) * TH + 0.3) + D * np.cos((ZR + N) * TH)
    v = indicator_values(sig(x))
    # regular = mesh tone + first-order sidebands (+-N orders); difference = the order-10 tone
    assert v["er"] == pytest.approx(B / math.sqrt(A * A + C * C + D * D), rel=1e-12)
    assert v["slf"] == pytest.approx((C + D) / math.sqrt((A * A + B * B + C * C + D * D) / 2), rel=1e-12)
    parts = split_signal(sig(x))
    np.testing.assert_allclose(parts["difference"], B * np.cos(10 * TH), atol=1e-12)
    np.testing.assert_allclose(parts["residual"], B * np.cos(10 * TH) + C * np.cos((ZR - N) * TH + 0.3)
                               + D * np.cos((ZR + N) * TH), atol=1e-12)
    # another sideband step moves the sidebands into the difference signal
    # (FFT round-off per bin ~ eps log2 M sum |amplitudes| ~ 1e-14 over an rms of ~3: 1e-12 with margin;
    # 5.5e-15 measured; a wrong split gives 0.43)
    assert indicator_values(sig(x), sideband_order=1)["slf"] == pytest.approx(0.0, abs=1e-12)


def test_na4_run_average():
    a, b = 1.0, 2.0
    cur = sig(a * np.cos(10 * TH) + 3 * np.cos(ZR * TH))
    ref = sig(b * np.cos(11 * TH) + 3 * np.cos(ZR * TH))
    na4 = indicator_values(cur, reference=[ref])["na4"]
    # m4 of the current residual 3 a^4 / 8 over the mean variance ((a^2 + b^2)/4)^2
    assert na4 == pytest.approx((3 * a ** 4 / 8) / ((a * a + b * b) / 4) ** 2, rel=1e-12)


def test_table_is_tidy():
    df = indicators(sig(np.cos(ZR * TH) + 0.1 * np.cos(7 * TH)))
    assert list(df["indicator"]) == list(INDICATORS)
    assert list(df.columns) == ["indicator", "value", "unit", "signal", "definition", "source"]
    assert df.set_index("indicator").loc["rms", "unit"] == "N"
    # every indicator names its published source: no empty or placeholder ("-") entries
    assert all(isinstance(v, str) and v.strip().strip("-") for v in df["source"]), list(df["source"])


@pytest.mark.parametrize("kw,match", [({"sideband_order": 0}, "sideband_order"),
                                      ({"sideband_order": 54}, "sideband_order"),
                                      ({"sideband_order": 1.5}, "sideband_order")])
def test_bad_input(kw, match):
    with pytest.raises(InputError, match=match):
        indicators(sig(np.cos(ZR * TH)), **kw)
    with pytest.raises(InputError, match="teeth_ring"):
        SensorSignal.from_values(np.ones(100), teeth_ring=ZR, n_planets=N)


# --- on the model -----------------------------------------------------------

def _fault_signal(depth_mm):
    from casgear.model import build_planetary
    from casgear.orbits import find_orbit
    from casgear.spec import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = build_planetary(load_model("paper-fault", [f"fault.depth_mm={depth_mm}"]))
    orb = find_orbit(s, {"omega": 0.5, "backlash": 2.0}, periods=s.period_cycles, estimate_accuracy=False)
    assert orb.ok and orb.stable
    return sensor_signal(s, orb)


@pytest.fixture(scope="module")
def health_signal():
    from casgear.model import build_planetary
    from casgear.orbits import find_orbit
    from casgear.spec import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = build_planetary(load_model("paper-health"))
    orb = find_orbit(s, {"omega": 0.5, "backlash": 2.0}, estimate_accuracy=False)
    return sensor_signal(s, orb)


@pytest.mark.slow
def test_chip_indicators_grow_with_depth(health_signal):
    h = indicator_values(health_signal)
    zero = indicator_values(_fault_signal(0.0))
    for k in INDICATORS:
        if math.isfinite(h[k]):
            # the same orbit, found by Newton on 18 periods instead of 1: agreement to its tolerance
            assert zero[k] == pytest.approx(h[k], rel=1e-8, abs=1e-12), k
    vals = [indicator_values(_fault_signal(d)) for d in (0.5, 1.5)]
    # measured (docs/diagnosis.md): these four grow monotonically over 0, 0.5, 1.5 mm; crest, kurtosis, FM0
    # and NA4 change by a few per cent and not monotonically, RMS and SLF by < 0.1 %
    for k in ("fm4", "m6a", "m8a", "er"):
        assert h[k] < vals[0][k] < vals[1][k], (k, h[k], vals[0][k], vals[1][k])
