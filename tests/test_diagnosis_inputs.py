"""Input checks of the condition indicators and the order spectrum
(casgear.diagnosis.condition, casgear.diagnosis.orders): a non-signal argument
or a malformed ``reference`` raises InputError naming the argument and its
value; the valid calls keep their values (closed forms on synthetic signals);
every indicator cites a published source listed in the module's References.
"""
import math
import re
import types

import numpy as np
import pytest

from casgear.diagnosis import (INDICATORS, SensorSignal, indicator_values, indicators, order_spectrum,
                               split_signal)
from casgear.diagnosis import condition
from casgear.errors import InputError

ZR, N = 54, 3
M = 64 * ZR
TH = 2 * np.pi * np.arange(M) / M


def sig(values):
    return SensorSignal.from_values(values, teeth_ring=ZR, n_planets=N, teeth_sun=18)


def same(a, b):
    """Two indicator dicts equal bit for bit (NaN equal to NaN)."""
    return a.keys() == b.keys() and all(a[k] == b[k] or (math.isnan(a[k]) and math.isnan(b[k])) for k in a)


SINE = 3.0 * np.cos(10 * TH + 0.4) + 7.0       # order 10: no mesh harmonic, sideband or low order


# --- a non-signal argument ----------------------------------------------------

NOT_SIGNALS = [(np.zeros(100), r"signal = ndarray of shape \(100,\)"),
               ([0.0] * 100, r"signal = list of length 100"),
               (None, r"signal = None"),
               ("fm4", r"signal = 'fm4'"),
               (3.5, r"signal = 3\.5")]


@pytest.mark.parametrize("fn", [indicators, indicator_values, split_signal, order_spectrum],
                         ids=lambda f: f.__name__)
@pytest.mark.parametrize("bad,match", NOT_SIGNALS, ids=["ndarray", "list", "None", "str", "float"])
def test_a_non_signal_is_refused(fn, bad, match):
    with pytest.raises(InputError, match=match) as e:
        fn(bad)
    msg = str(e.value)
    assert "must be a SensorSignal" in msg and "sensor_signal" in msg
    assert "no values" in msg                 # what it lacks


def test_a_partial_signal_names_what_it_lacks():
    s = sig(SINE)
    part = types.SimpleNamespace(values=s.values, unit="N")          # no gear data
    with pytest.raises(InputError, match=r"signal = SimpleNamespace.*no teeth_ring, n_planets"):
        indicator_values(part)
    with pytest.raises(InputError, match=r"signal = SimpleNamespace.*no carrier_hz, mesh_hz, teeth_ring"):
        order_spectrum(part)
    no_unit = types.SimpleNamespace(values=s.values, teeth_ring=ZR, n_planets=N)
    assert same(indicator_values(no_unit), indicator_values(s))        # the dict does not need the unit
    with pytest.raises(InputError, match=r"signal = SimpleNamespace.*no unit"):
        indicators(no_unit)


def test_order_spectrum_takes_any_object_with_the_gear_data():
    # the docstring allows "any object with values over one carrier revolution and its gear data"
    s = sig(SINE)
    duck = types.SimpleNamespace(**{f: getattr(s, f) for f in ("values", "unit", "carrier_hz", "mesh_hz",
                                                                "teeth_ring", "teeth_sun", "n_planets")})
    a, b = order_spectrum(s), order_spectrum(duck)
    np.testing.assert_array_equal(a.amplitude, b.amplitude)
    np.testing.assert_array_equal(a.phase, b.phase)


# --- reference ----------------------------------------------------------------

@pytest.mark.parametrize("fn", [indicators, indicator_values], ids=lambda f: f.__name__)
def test_bad_reference(fn):
    cur = sig(SINE)
    with pytest.raises(InputError, match=r"reference = SensorSignal: must be a sequence of SensorSignal.*\[healthy\]"):
        fn(cur, reference=cur)                                        # one signal, not a sequence
    with pytest.raises(InputError, match=r"reference = ndarray of shape \(3456,\): must be a sequence"):
        fn(cur, reference=np.zeros(M))
    with pytest.raises(InputError, match=r"reference = 'healthy': must be a sequence"):
        fn(cur, reference="healthy")
    with pytest.raises(InputError, match=r"reference = 5: must be a sequence"):
        fn(cur, reference=5)
    with pytest.raises(InputError, match=r"reference\[1\] = ndarray of shape \(100,\): must be a SensorSignal"):
        fn(cur, reference=[cur, np.zeros(100)])


def test_reference_forms_agree():
    a, b = 1.0, 2.0
    cur = sig(a * np.cos(10 * TH) + 3 * np.cos(ZR * TH))
    ref = sig(b * np.cos(11 * TH) + 3 * np.cos(ZR * TH))
    want = (3 * a ** 4 / 8) / ((a * a + b * b) / 4) ** 2        # tests/test_diagnosis_indicators.py
    got = indicator_values(cur, reference=[ref])
    assert got["na4"] == pytest.approx(want, rel=1e-12)
    for form in ((ref,), (r for r in [ref])):
        assert same(indicator_values(cur, reference=form), got)
    none, empty = indicator_values(cur, reference=None), indicator_values(cur)
    assert same(none, empty)
    assert empty["na4"] == pytest.approx(1.5, rel=1e-12)      # without reference: the residual's kurtosis


# --- the valid paths keep their values ---------------------------------------

def test_valid_values_unchanged():
    x = SINE
    v = indicator_values(sig(x))
    c = x - x.mean()
    assert v["rms"] == pytest.approx(3 / math.sqrt(2), rel=1e-13)
    assert v["rms"] == pytest.approx(math.sqrt(np.mean(c * c)), rel=1e-15)
    assert v["kurtosis"] == pytest.approx(1.5, rel=1e-12)
    assert v["fm4"] == pytest.approx(1.5, rel=1e-12)
    assert v["m6a"] == pytest.approx(2.5, rel=1e-12)
    assert v["m8a"] == pytest.approx(35 / 8, rel=1e-12)
    assert v["crest"] == pytest.approx(np.max(np.abs(c)) / math.sqrt(np.mean(c * c)), rel=1e-14)
    assert math.isnan(v["fm0"])
    # the table carries the dict's values, bit for bit
    df = indicators(sig(x)).set_index("indicator")
    assert same(df["value"].to_dict(), v)
    # the order spectrum: amplitude 3 at order 10, the mean 7 at order 0, phase 0.4
    sp = order_spectrum(sig(x))
    assert sp.at(10) == pytest.approx(3.0, rel=1e-13) and sp.at(0) == pytest.approx(7.0, rel=1e-13)
    assert sp.phase[10] == pytest.approx(0.4, rel=1e-12)
    rest = np.delete(sp.amplitude, [0, 10])
    assert rest.max() < 1e-12


# --- sources ------------------------------------------------------------------

CITE = re.compile(r"([A-Z][A-Za-z-]+)(?: et al\.)? ((?:19|20)\d\d)")


def test_every_indicator_cites_a_listed_reference():
    refs = condition.__doc__.split("References\n----------\n", 1)[1]
    listed = {(m.group(1), m.group(2)) for m in re.finditer(r"^([A-Z][A-Za-z-]+), .*?\(((?:19|20)\d\d)\)", refs,
                                                              re.M)}
    assert ("Lebold", "2000") in listed and ("Stewart", "1977") in listed
    for name, (_, _, source) in INDICATORS.items():
        cited = CITE.findall(source)
        assert source.strip().strip("-") and cited, f"{name}: source {source!r} names no published work"
        assert any(c in listed for c in cited), f"{name}: {source!r} cites none of the References {sorted(listed)}"


def test_spectrum_frame_names_its_unit_as_the_signal_frame_does():
    # the tidy tables' column units: N, or m_s2 through a structure (no '/' or '^' in a column name)
    import warnings

    from casgear.diagnosis import Structure, order_spectrum, sensor_signal
    from casgear.model import build_planetary
    from casgear.orbits import find_orbit
    from casgear.spec import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = build_planetary(load_model("paper-health"))
    o = find_orbit(s, {"omega": 0.5, "backlash": 2.0}, estimate_accuracy=False)
    for structure, tag in ((None, "N"), (Structure(), "m_s2")):
        sig = sensor_signal(s, o, structure=structure)
        assert f"signal_{tag}" in sig.frame().columns
        cols = order_spectrum(sig).frame().columns
        assert f"amplitude_{tag}" in cols and not any("/" in c or "^" in c for c in cols)
