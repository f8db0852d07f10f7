"""The standalone C solver (casgear codegen) builds with gcc alone and
reproduces casgear.solve's RK4 period map."""
import io
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from casgear.solve.codegen_standalone import generate
from casgear.solve.examples import table_oscillator
from casgear.solve import period_map, static_state

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def _fault_system():
    """The default fault model (paper-fault: chipped sun tooth, 18-cycle excitation)."""
    from casgear.model.planetary import build_planetary
    from casgear.spec import load_model
    return build_planetary(load_model("paper-fault"))


def _static(system, p):
    return np.asarray(static_state(system, p), dtype=float)


@pytest.fixture(scope="module")
def fault_build(tmp_path_factory):
    system = _fault_system()
    out = tmp_path_factory.mktemp("standalone")
    gen = generate(system, out, steps_per_period=128)
    # exactly the README's one gcc line, nothing from Python or CasADi
    subprocess.run(gen.gcc_line, shell=True, cwd=out, check=True, capture_output=True)
    assert (out / gen.binary).exists()
    return system, gen


def _run(gen, *args):
    r = subprocess.run([str(gen.out_dir / gen.binary), *map(str, args)], capture_output=True, text=True)
    return r


def _csv(r):
    assert r.returncode == 0, r.stderr
    return pd.read_csv(io.StringIO(r.stdout))


@pytest.mark.slow
def test_files_and_build(fault_build):
    system, gen = fault_build
    names = {p.name for p in gen.out_dir.iterdir()}
    for f in ("main.c", "casgear_map.c", "casgear_map.h", "casgear_data.c", "casgear_data.h",
              "Makefile", "README.txt"):
        assert f in names
    readme = (gen.out_dir / "README.txt").read_text()
    assert gen.gcc_line in readme
    # no casadi runtime needed: nothing includes a casadi header or links a casadi library
    for f in ("main.c", "casgear_map.c", "casgear_data.c"):
        src = (gen.out_dir / f).read_text()
        assert "#include <casadi" not in src and "casadi/" not in src
    assert "-lcasadi" not in gen.gcc_line
    listing = _run(gen, "--list").stdout
    assert f"excitation period {system.period_cycles} base periods" in listing
    assert "param backlash" in listing


@pytest.mark.parametrize("omega", [0.5, 1.0])
def test_matches_python_rk4(fault_build, omega):
    """The C's period map is Python's, compared map by map, never along a trajectory.

    At Omega = 1 the motion is chaotic: two compilers that contract a*b + c differently (FMA) differ
    by ulps per step, and a trajectory amplifies that by e^(lambda n) over n periods (1e-5 after 36
    periods on one machine, 1e-10 on another).  So each row of the C run starts from Python's own
    state of the cycle before (``--cycle0 k --x0 X[k]``): one period of 128 steps, whose round-off
    (ulps of |x| ~ 4 per step, times the one-period growth of a few) stays far below 1e-10 |x|."""
    system, gen = fault_build
    p = system.p(omega=omega, backlash=2.0)
    x0 = _static(system, p)
    pm = period_map(system, steps_per_period=128, method="rk4", events=False)
    X = np.vstack([x0, pm.advance(x0, p, 60)])  # X[k]: the state at the start of cycle k
    scale = np.abs(X).max()
    for k in (0, 7, 24, 41, 59):
        row = ",".join(f"{v:.17g}" for v in X[k])
        df = _csv(_run(gen, omega, 2.0, 0, 1, "--cycle0", k, "--x0", row))
        assert df["cycle"].tolist() == [k + 1]
        assert np.abs(df[list(system.states)].to_numpy()[0] - X[k + 1]).max() <= 1e-10 * scale
        assert df["tau"].iloc[0] == pytest.approx((k + 1) * 2 * np.pi / omega, rel=1e-15)
        # outputs at the sample (the excitation at phase 0 of the cycle)
        Y = system.output(df["tau"].to_numpy(), X[k + 1][None, :], p)
        assert abs(df["dte_sp1"].iloc[0] - Y["dte_sp1"][0]) <= 1e-10 * scale
    # a non-chaotic start over many periods: the whole trajectory, bit for bit up to round-off
    if omega == 0.5:
        df = _csv(_run(gen, omega, 2.0, 24, 36, "--x0", ",".join(f"{v:.17g}" for v in x0)))
        assert np.array_equal(df["cycle"].to_numpy(), np.arange(25, 61))
        assert np.abs(df[list(system.states)].to_numpy() - X[25:]).max() <= 1e-10 * scale


def test_default_start_is_the_static_deflection(fault_build):
    # the C's own static state (the model's closed form at the mean excitation):
    # one period from it agrees with one period from casgear.solve.static_state
    system, gen = fault_build
    p = system.p(omega=0.5, backlash=2.0)
    X = period_map(system, steps_per_period=128, events=False).advance(_static(system, p), p, 1)
    df = _csv(_run(gen, 0.5, 2.0, 0, 1))
    assert np.abs(df[list(system.states)].to_numpy() - X).max() <= 1e-9 * np.abs(X).max()


def test_fault_section_given_x0_and_continuation(fault_build):
    system, gen = fault_build
    pc = system.period_cycles
    p = system.p(omega=0.5, backlash=2.0)
    x0 = _static(system, p) + 0.1
    pm = period_map(system, steps_per_period=128, method="rk4", events=False)
    X = pm.advance(x0, p, 3 * pc)
    x0s = ",".join(f"{v:.17g}" for v in x0)
    full = _csv(_run(gen, 0.5, 2.0, 0, 3 * pc, "--x0", x0s))
    assert np.abs(full[list(system.states)].to_numpy() - X).max() <= 1e-10 * np.abs(X).max()
    fault = _csv(_run(gen, 0.5, 2.0, 0, 3 * pc, "--x0", x0s, "--section", "fault"))
    assert fault["cycle"].tolist() == [pc, 2 * pc, 3 * pc]
    np.testing.assert_array_equal(fault.to_numpy(), full[full["cycle"] % pc == 0].to_numpy())
    # continuing from the row of cycle 7 at --cycle0 7 reproduces the rest (the excitation phase follows)
    row = full[full["cycle"] == 7][list(system.states)].to_numpy().ravel()
    cont = _csv(_run(gen, 0.5, 2.0, 0, 3 * pc - 7, "--cycle0", 7, "--x0", ",".join(f"{v:.17g}" for v in row)))
    np.testing.assert_array_equal(cont.to_numpy(), full[full["cycle"] > 7].to_numpy())


def test_other_parameters_by_name(fault_build):
    system, gen = fault_build
    p = system.p(omega=0.5, backlash=1.0, zeta_sp=0.08)
    x0 = _static(system, p)
    X = period_map(system, steps_per_period=128, events=False).advance(x0, p, 10)
    df = _csv(_run(gen, 0.5, 1.0, 0, 10, "--set", "zeta_sp=0.08"))
    assert np.abs(df[list(system.states)].to_numpy() - X).max() <= 1e-10 * np.abs(X).max()


def test_bad_arguments_exit_2_with_one_line(fault_build):
    _, gen = fault_build
    for args in [("x", 2, 1, 1), (1.0, 2.0, -1, 1), (1.0, 2.0, 1, 1, "--set", "nope=1"),
                 (1.0, 2.0, 1, 1, "--section", "ring"), (1.0, 2.0, 1, 1, "--x0", "1,2")]:
        r = _run(gen, *args)
        assert r.returncode == 2, args
        assert r.stderr.strip().count("\n") == 0 and r.stderr.startswith("error:"), r.stderr


def test_generic_system_without_closed_form_static(tmp_path):
    # table_oscillator: a jumpy 3-cycle table, parameter "b" for the backlash
    system = table_oscillator()
    gen = generate(system, tmp_path, steps_per_period=64, prefix="tab")
    subprocess.run(["make", "-s"], cwd=tmp_path, check=True, capture_output=True)
    p = system.p(omega=0.8, b=0.5)
    x0 = np.array([0.3, -0.1])
    X = period_map(system, steps_per_period=64, events=False).advance(x0, p, 12)
    df = _csv(_run(gen, 0.8, 0.5, 0, 12, "--x0", "0.3,-0.1"))
    assert np.abs(df[["x", "v"]].to_numpy() - X).max() <= 1e-12
    # default start: the static deflection (Newton stalls in the dead zone at x = 0, relaxation
    # then Newton, as casgear.solve.static_state): one period from it matches Python's
    r = _run(gen, 0.8, 0.5, 0, 3)
    assert "warning" not in r.stderr, r.stderr
    xs = _static(system, p)
    assert abs(xs[0]) > 0.5  # out of the dead zone |x| <= b = 0.5: a real contact state
    X0 = period_map(system, steps_per_period=64, events=False).advance(xs, p, 3)
    assert np.abs(_csv(r)[["x", "v"]].to_numpy() - X0).max() <= 1e-8


def test_diverging_run_exits_3(tmp_path):
    system = table_oscillator()
    gen = generate(system, tmp_path, steps_per_period=4, prefix="div")
    subprocess.run(gen.gcc_line, shell=True, cwd=tmp_path, check=True, capture_output=True)
    # 4 steps per period at a huge stiffness-to-step ratio: RK4 is unstable and overflows
    r = _run(gen, 0.01, 0.0, 0, 400, "--x0", "1,0")
    assert r.returncode == 3
    assert "diverged" in r.stderr


def test_cli_codegen_builds_and_runs(tmp_path, capsys):
    from casgear.cli.main import main
    out = tmp_path / "solver"
    assert main(["codegen", "paper-fault", "--out", str(out), "--steps-per-period", "32", "--build"]) == 0
    text = capsys.readouterr().out
    assert "gcc -O3 -ffp-contract=off" in text and "built" in text
    r = subprocess.run([str(out / "casgear_solver"), "0.5", "2", "2", "3"], capture_output=True, text=True)
    assert r.returncode == 0 and len(r.stdout.strip().splitlines()) == 4  # header + 3 samples


def test_uniform_grid_matches_the_uniform_plain_map(tmp_path):
    # grid="uniform": the paper's equal steps; the C is period_map(grid="uniform", events=False), the plain
    # map on that grid (the standalone never generates the event-located step).  The aligned default
    # differs from it by the uniform grid's first-order TVMS error (~1e-3 |x|), so matching both grids
    # to 1e-10 checks that each table and step is the one asked for.
    system = _fault_system()
    gen = generate(system, tmp_path, steps_per_period=64, grid="uniform")
    assert gen.grid == "uniform"
    subprocess.run(gen.gcc_line, shell=True, cwd=tmp_path, check=True, capture_output=True)
    p = system.p(omega=0.5, backlash=2.0)
    x0 = _static(system, p)
    X = period_map(system, steps_per_period=64, grid="uniform", events=False).advance(x0, p, 4)
    Xa = period_map(system, steps_per_period=64, grid="aligned", events=False).advance(x0, p, 4)
    df = _csv(_run(gen, 0.5, 2.0, 0, 4))
    got = df[list(system.states)].to_numpy()
    scale = np.abs(X).max()
    assert np.abs(got - X).max() <= 1e-10 * scale
    assert np.abs(got - Xa).max() > 1e-6 * scale  # the grids are really different maps here
    assert "uniform grid" in (tmp_path / "README.txt").read_text()


def test_events_and_bad_grid_are_refused_before_writing(tmp_path):
    from casgear.errors import InputError
    system = table_oscillator()
    with pytest.raises(InputError, match="event-located step"):
        generate(system, tmp_path / "a", steps_per_period=16, events=True)
    with pytest.raises(InputError, match="grid"):
        generate(system, tmp_path / "b", steps_per_period=16, grid="jumpy")
    # too few steps for the aligned grid (the fault model's mesh cycle has 5 pieces between TVMS jumps)
    with pytest.raises(InputError, match="at least 5 steps"):
        generate(_fault_system(), tmp_path / "c", steps_per_period=4)
    assert not any((tmp_path / d).exists() for d in ("a", "b", "c"))
