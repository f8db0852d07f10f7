"""Start-up stays cheap (issue 11): ``import casgear`` and the command line's
parser load no heavy library, a model built from the cached TVMS needs no
scipy.interpolate/optimize, pandas or matplotlib, the lazy package attributes
(PEP 562) resolve to the same objects as the modules', and the numpy
piecewise cubic that replaces scipy's evaluation at load is bit-identical to
it.  Wall times are measured in benchmarks/bench_startup.py, not here."""
from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("numpy", "casadi", "pandas", "pyarrow", "scipy.interpolate", "scipy.optimize", "scipy.linalg", "matplotlib",
         "dask", "distributed")


def _loaded(code: str) -> list[str]:
    """The HEAVY modules loaded after running ``code`` in a fresh interpreter."""
    prog = f"import sys, json\n{code}\nprint(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, "-W", "ignore", "-c", prog], capture_output=True, text=True, env=env, cwd=REPO)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_import_casgear_loads_nothing_heavy():
    assert _loaded("import casgear; casgear.__version__") == []


def test_parser_and_help_load_nothing_heavy_but_numpy():
    assert set(_loaded("from casgear.cli.main import build_parser; build_parser()")) <= {"numpy"}


def test_a_model_from_the_cached_tvms_needs_no_scipy_pandas_or_matplotlib():
    code = ("from casgear import load_model\nfrom casgear.model import build_planetary\n"
            "build_planetary(load_model('paper-fault'))")
    _loaded(code)  # fills the TVMS cache if it is cold
    assert set(_loaded(code)) <= {"numpy", "casadi"}


@pytest.mark.parametrize("package", ["casgear", "casgear.model", "casgear.gears", "casgear.solve", "casgear.orbits",
                                     "casgear.plots", "casgear.report"])
def test_lazy_attributes_resolve_to_the_modules_objects(package):
    pkg = importlib.import_module(package)
    exports = pkg.__getattr__.exports
    assert set(exports) == set(pkg.__all__) - {"__version__"}
    for name, module in exports.items():
        assert getattr(pkg, name) is getattr(importlib.import_module(module), name), name
        assert name in dir(pkg)
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        getattr(pkg, "no_such_name")


def test_lazy_submodule_access():
    import casgear.model as m

    assert m.planetary.build_planetary is m.build_planetary
    from casgear.solve import RK4, simulate  # noqa: F401 - the from-import form works too


def test_piecewise_cubic_is_scipys_bit_for_bit():
    from scipy.interpolate import CubicSpline

    from casgear.gears.stiffness import PiecewiseCubic

    rng = np.random.default_rng(11)
    x = np.concatenate([[0.0], np.sort(rng.uniform(0, 1.7, 159)), [1.7]])
    u = np.concatenate([rng.uniform(-0.2, 1.9, 20000), x, [np.nan]])
    cs = CubicSpline(x, rng.normal(size=x.size))
    pc = PiecewiseCubic.from_spline(cs)
    assert np.array_equal(cs(u), pc(u), equal_nan=True)
    assert np.array_equal(cs(u[:2000].reshape(100, 20)), pc(u[:2000].reshape(100, 20)), equal_nan=True)
    ts = CubicSpline(x, rng.normal(size=(7, x.size)), axis=1)
    pt = PiecewiseCubic.from_spline(ts)
    assert pt(u).shape == (7, u.size) and np.array_equal(ts(u), pt(u), equal_nan=True)
    for a, b in ((0.0, 1.7), (0.3, 1.2), (1.2, 0.3), (x[5], x[100]), (-0.2, 1.9), (0.5, 0.5)):
        assert pc.integrate(a, b) == cs.integrate(a, b), (a, b)
    import pickle

    back = pickle.loads(pickle.dumps(pt))
    assert np.array_equal(back(u), pt(u), equal_nan=True) and back.axis == 1
