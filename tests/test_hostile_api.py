"""The hostile test of issue 11, through the Python API: every bad input
raises :class:`casgear.errors.InputError` (a ``SpecError`` for model files and
overrides) with one line naming the argument or key, the value and what is
allowed; nothing runs, nothing returns "ok"."""
from __future__ import annotations

import numpy as np
import pytest

from casgear import load_model
from casgear.errors import InputError, SpecError
from casgear.model import AnalyticTVMS, build_planetary
from casgear.model.planetary import OMEGA_MAX, PARAM_BOUNDS
from casgear.solve import RK4, simulate

TINY = dict(transient=1, samples=2, integrator=RK4(16, compiled=False))


@pytest.fixture(scope="module")
def spec():
    return load_model("paper-health")


@pytest.fixture(scope="module")
def system(spec):
    return build_planetary(spec, tvms=AnalyticTVMS(3, 4e8, 5e8))


def one_line(exc_info, *needles: str) -> str:
    msg = str(exc_info.value)
    assert "\n" not in msg, msg
    for n in needles:
        assert n in msg, (n, msg)
    return msg


# --------------------------------------------------------------------------------------
# load_model
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("source", [123, None, 4.5, b"paper-fault", ["paper-fault"], ""])
def test_load_model_of_what_is_no_model(source):
    with pytest.raises(SpecError) as ei:
        load_model(source)
    one_line(ei, "model = ", "bundled model", "paper-fault")


@pytest.mark.parametrize("overrides,needles", [
    ({"gears": 3}, ["override key 'gears'", "section.key"]),
    ({"gears.module_mm.x": 3}, ["override key 'gears.module_mm.x'"]),
    ({".module_mm": 3}, ["override key '.module_mm'"]),
    ({3: 3}, ["override key 3"]),
    ("gears.module_mm=3", ["overrides = 'gears.module_mm=3'", "list"]),
    ([3], ["3 is not a 'section.key=value' string"]),
    (5, ["overrides = 5"]),
])
def test_override_keys_without_a_dot(overrides, needles):
    with pytest.raises(SpecError) as ei:
        load_model("paper-fault", overrides)
    one_line(ei, *needles)


def test_numpy_numbers_are_numbers():
    s = load_model("paper-health", {"gears.teeth_sun": np.int64(18), "gears.teeth_planet": np.int32(18),
                                    "gears.module_mm": np.float32(3.0), "planets.count": np.uint8(3),
                                    "dynamics.omega": np.float64(0.5)})
    assert s.raw["gears"]["teeth_sun"] == 18 and type(s.raw["gears"]["teeth_sun"]) is int
    assert type(s.raw["gears"]["module_mm"]) is float and type(s.raw["planets"]["count"]) is int
    assert s.model_hash() == load_model("paper-health", {"dynamics.omega": 0.5}).model_hash()
    # still refused: a non-integral value, a bool, a string
    for bad, word in ((np.float64(18.5), "wrong type"), (np.bool_(True), "wrong type"), ("18", "wrong type")):
        with pytest.raises(SpecError) as ei:
            load_model("paper-health", {"gears.teeth_sun": bad})
        one_line(ei, "gears.teeth_sun", word, "an integer")


@pytest.mark.parametrize("name", ["../../escaped", "", " ", ".hidden", "a/b", "a\\b", "x..y", "_x", "n" * 121])
def test_model_names_that_could_name_a_path(name):
    with pytest.raises(SpecError) as ei:
        load_model("paper-health", {"meta.name": name})
    one_line(ei, "meta.name", repr(name)[:20], "starting with a letter or digit")


def test_model_file_errors(tmp_path):
    (tmp_path / "bin.toml").write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff")
    with pytest.raises(SpecError) as ei:
        load_model(tmp_path / "bin.toml")
    one_line(ei, "bin.toml", "not a text (UTF-8) file")
    with pytest.raises(SpecError) as ei:
        load_model(tmp_path)
    one_line(ei, str(tmp_path), "is a directory")


# --------------------------------------------------------------------------------------
# build_planetary
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("spec_arg", ["text", None, 3, {"gears": {}}])
def test_build_planetary_of_no_spec(spec_arg):
    with pytest.raises(InputError) as ei:
        build_planetary(spec_arg)
    one_line(ei, "spec = ", "must be a ModelSpec", "load_model")


@pytest.mark.parametrize("tvms", ["x", 3, object()])
def test_build_planetary_of_no_tvms(spec, tvms):
    with pytest.raises(InputError) as ei:
        build_planetary(spec, tvms=tvms)
    one_line(ei, "tvms = ", "not a mesh-stiffness provider", "AnalyticTVMS")


@pytest.mark.parametrize("kw,needles", [
    ({"backlash": "soft"}, ["backlash = 'soft'", "'exact'"]),
    ({"forces": "newton"}, ["forces = 'newton'", "'constitutive'"]),
    ({"name": 3}, ["name = 3"]),
])
def test_build_planetary_other_arguments(spec, kw, needles):
    with pytest.raises(InputError) as ei:
        build_planetary(spec, tvms=AnalyticTVMS(3, 4e8, 5e8), **kw)
    one_line(ei, *needles)


# --------------------------------------------------------------------------------------
# parameters: System.p and every verb's p
# --------------------------------------------------------------------------------------

def test_unknown_parameter_is_an_input_error_with_a_suggestion(system):
    with pytest.raises(InputError) as ei:
        system.p(nope=1)
    msg = one_line(ei, "parameter 'nope'", "no such parameter", "omega, backlash")
    assert not isinstance(ei.value, KeyError), msg
    with pytest.raises(InputError) as ei:
        system.p(omgea=1)
    one_line(ei, "parameter 'omgea'", "did you mean 'omega'?")


@pytest.mark.parametrize("value", ["abc", None, [1, 2], True])
def test_parameter_value_that_is_no_number(system, value):
    with pytest.raises(InputError) as ei:
        system.p(omega=value)
    one_line(ei, "parameter omega = ", "(-)", "must be a number")


@pytest.mark.parametrize("name,value,needles", [
    ("omega", -1.0, ["parameter omega = -1", "(-)", "[1e-09, 100]"]),
    ("omega", 0.0, ["parameter omega = 0"]),
    ("omega", 1e300, ["parameter omega = 1e+300", "100"]),
    ("omega", float("nan"), ["parameter omega = nan", "finite"]),
    ("backlash", -1.0, ["parameter backlash = -1", "[0, 10000]"]),
    ("zeta_sp", -0.1, ["parameter zeta_sp = -0.1"]),
    ("k_mean_sp", 0.0, ["parameter k_mean_sp = 0"]),
])
def test_parameter_bounds_for_every_form_of_p(system, name, value, needles):
    i = system.param_index(name)
    raw = system.p()
    raw[i] = value
    for p in ({name: value}, raw, list(raw)):  # a mapping, a vector, a sequence: the same check
        with pytest.raises(InputError) as ei:
            simulate(system, p, **TINY)
        one_line(ei, *needles)


def test_bounds_changed_after_a_check_are_the_ones_checked():
    """check_params keeps the bounds as arrays; a bound changed afterwards (param_bounds is a
    plain dict, and a model may share one between its Systems) is the one checked."""
    from casgear.model.examples import deadzone_oscillator

    s = deadzone_oscillator()
    s.p_vector({"zeta": 0.05})                                  # checked once: the arrays built
    s.param_bounds["zeta"] = (0.1, np.inf)
    with pytest.raises(InputError) as ei:
        s.p_vector({"zeta": 0.05})
    one_line(ei, "parameter zeta = 0.05", "0.1")
    s.param_bounds["zeta"] = (0.0, np.inf)
    assert s.p_vector({"zeta": 0.05})[s.param_index("zeta")] == 0.05


def test_omega_upper_bound_is_the_documented_one(system):
    assert PARAM_BOUNDS["omega"] == (1e-9, OMEGA_MAX) and OMEGA_MAX == 100.0
    assert system.p(omega=OMEGA_MAX)[system.param_index("omega")] == OMEGA_MAX
    # far above the highest natural frequency of the linear model (docs: the model means nothing there)
    from casgear.model import linear_model
    from casgear.spec import load_model as lm

    f, _, _ = linear_model(lm("paper-health"), tvms=AnalyticTVMS(3, 4e8, 5e8)).modes()
    w_n = build_planetary(lm("paper-health"), tvms=AnalyticTVMS(3, 4e8, 5e8)).meta["scales"]["w_n"]
    assert 20 * (2 * np.pi * f.max() / w_n) < OMEGA_MAX


@pytest.mark.parametrize("p,needles", [
    ("omega", ["p = 'omega'", "mapping", "8 numbers"]),
    (b"x", ["p = b'x'", "mapping"]),
    ({"omega": "fast"}, ["parameter omega = 'fast'", "must be a number"]),
    (np.zeros(3), ["p: 3 values given", "8 parameters"]),
    ([[1, 2], [3]], ["p = ", "8 numbers"]),
])
def test_p_of_the_wrong_form(system, p, needles):
    with pytest.raises(InputError) as ei:
        simulate(system, p, **TINY)
    one_line(ei, *needles)


def test_sweep_checks_every_swept_value(system, tmp_path):
    from casgear.dynamics import sweep

    for p, needles in (({"omega": [-0.5]}, ["parameter omega = -0.5"]),
                       ({"omega": [0.5, 1.0, 200.0]}, ["parameter omega = 200"]),
                       ({"backlash": [2.0, -1.0], "omega": 0.5}, ["parameter backlash = -1"])):
        with pytest.raises(InputError) as ei:
            sweep(system, p, workers=1, out=tmp_path / "sw", **TINY)
        one_line(ei, *needles)
        assert not (tmp_path / "sw").exists()


@pytest.mark.parametrize("steps", [1, 0, -4, 3, 4.5, "256"])
def test_steps_per_period_below_four_or_not_an_integer(system, steps):
    with pytest.raises(InputError) as ei:
        RK4(steps)
    one_line(ei, "steps_per_period")
    with pytest.raises(InputError):
        simulate(system, None, transient=1, samples=2, integrator=RK4(steps_per_period=steps, compiled=False))


def test_steps_per_period_numpy_integer_is_an_integer(system):
    assert RK4(np.int64(16)).steps_per_period == 16
