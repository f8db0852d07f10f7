"""One vocabulary: every analysis verb takes the same names for the same
things, with the same defaults (the table in casgear.solve.settings)."""
from __future__ import annotations

import inspect

import pytest

from casgear.dynamics import attractor, lyapunov, lyapunov_spectrum, sweep
from casgear.solve import simulate

#: The shared keywords and their one default (casgear/solve/settings.py's table).
SHARED = {"x0": None, "cycle0": 0, "transient": 500, "samples": 200, "integrator": None, "section": "mesh",
          "show_progress": False}

VERBS = [simulate, attractor, sweep, lyapunov, lyapunov_spectrum]

#: The one documented exception (casgear/solve/settings.py, docs/dynamics.md "Adaptive transients"): a
#: sweep discards ``transient="auto"`` periods by default -- brute-force diagrams spend most of their time
#: on transients -- while the single-point verbs keep the paper's fixed 500; both accept both.
EXCEPTIONS = {("sweep", "transient"): "auto"}


def _orbit_verbs():
    try:
        import casgear.orbits as orbits
    except ImportError as exc:  # pragma: no cover
        return [pytest.param(None, marks=pytest.mark.skip(reason=f"casgear.orbits not importable: {exc}"))] * 2
    out = []
    for name in ("find_orbit",):
        fn = getattr(orbits, name, None)
        out.append(pytest.param(fn, id=name) if fn is not None else pytest.param(
            None, id=name, marks=pytest.mark.skip(reason=f"casgear.orbits.{name} not written yet (the orbit "
                                                         f"layer is being built in parallel)")))
    return out


@pytest.mark.parametrize("verb", [pytest.param(v, id=v.__name__) for v in VERBS] + _orbit_verbs())
def test_verbs_share_names_and_defaults(verb):
    sig = inspect.signature(verb)
    params = list(sig.parameters.values())
    assert params[0].kind is inspect.Parameter.POSITIONAL_OR_KEYWORD  # the system
    assert params[1].name == "p" and params[1].kind is inspect.Parameter.POSITIONAL_OR_KEYWORD, \
        f"{verb.__name__}: the second argument must be p (positional or keyword), got {params[1].name}"
    positional = [q.name for q in params if q.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD]
    assert positional == positional[:2], f"{verb.__name__}: only system and p are positional: {positional}"
    for name, default in SHARED.items():
        if name not in sig.parameters:
            continue
        q = sig.parameters[name]
        assert q.kind is inspect.Parameter.KEYWORD_ONLY, f"{verb.__name__}: {name} must be keyword-only"
        default = EXCEPTIONS.get((verb.__name__, name), default)
        assert q.default == default, f"{verb.__name__}: {name} defaults to {q.default!r}, the vocabulary says {default!r}"
    # the words every sampling verb has (a sweep's points start at phase 0 or carry a warm chain's
    # cycle, so it has no cycle0); the orbit verbs take those of them they need
    if verb in VERBS:
        for name in ("x0", "transient", "samples", "integrator", "section"):
            assert name in sig.parameters, f"{verb.__name__} lacks the shared keyword {name}"


def test_continuation_verbs_start_from_an_orbit():
    """continuation(orbit, param, bounds, ...) and continuation_2p(point, params, bounds, ...) (issue 10's
    contract): they start from a found orbit, so its system and p are not repeated; the shared keywords
    they take are keyword-only with the vocabulary's defaults."""
    from casgear.orbits import continuation, continuation_2p

    for verb, names in ((continuation, ["orbit", "param", "bounds"]), (continuation_2p, ["point", "params", "bounds"])):
        sig = inspect.signature(verb)
        positional = [q.name for q in sig.parameters.values() if q.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD]
        assert positional == names, verb.__name__
        for name, default in SHARED.items():
            if name in sig.parameters:
                q = sig.parameters[name]
                assert q.kind is inspect.Parameter.KEYWORD_ONLY and q.default == default, (verb.__name__, name)


def test_no_retired_words():
    """The names the shared keywords replaced appear in no verb."""
    retired = {"periods", "discard", "steps_per_period", "method", "cache_dir", "period_map", "n_periods"}
    for verb in VERBS:
        assert not retired & set(inspect.signature(verb).parameters), verb.__name__


def test_settings_table_lists_every_shared_keyword():
    import casgear.solve.settings as settings

    doc = settings.__doc__
    for name, default in SHARED.items():
        assert f"``{name}``" in doc, name
    assert "``p``" in doc
    for (verb, name), default in EXCEPTIONS.items():
        assert f"``{verb}``" in doc and repr(default) in doc.replace("``", ""), (verb, name)
