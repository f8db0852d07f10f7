"""``casgear codegen``: write a standalone C solver (no Python, no CasADi needed)."""
from __future__ import annotations

import argparse
import shutil
import subprocess
import time
from pathlib import Path

from casgear.cli.main import add_model_args
from casgear.spec import SpecError, load_model

EPILOG = """\
The generated directory holds the period map as C (CasADi code generation),
the pre-sampled excitation as a C array, main.c, a Makefile and README.txt
with the one gcc line.  Build and run without Python:

  casgear codegen paper-fault --out solver/
  cd solver && make
  ./casgear_solver 1.0 2.0 500 200 > poincare.csv     # OMEGA B N_TRANSIENT N_KEPT
  ./casgear_solver 0.5 2.0 500 200 --section fault --set zeta_sp=0.08 --out p.csv

The solver is the plain RK4 map on the chosen grid: `period_map(system,
grid=GRID, events=False)` to rounding (same steps, same excitation samples).
--grid aligned (the default, as casgear's own RK4) puts every mesh-stiffness
jump on a step boundary; --grid uniform is the paper's equal steps.  The
event-located step of casgear's default map (contact changes located inside
a step, docs/events.md) is not generated: across a contact change the
standalone map is first order.
"""


def register(sub) -> None:
    p = sub.add_parser(
        "codegen", help="write a standalone C solver (gcc only) that writes Poincaré samples",
        description="Generate a standalone C solver of the model's RK4 period map: C source, header, "
                    "main.c, Makefile and README.txt.  It builds with gcc alone (no Python, no CasADi "
                    "runtime) and writes Poincaré samples as CSV for given Omega and b.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_model_args(p)
    p.add_argument("--out", metavar="DIR", required=True, help="output directory (created; files replaced)")
    p.add_argument("--steps-per-period", metavar="S", type=int, default=256,
                   help="RK4 steps per mesh period, fixed in the generated code (default 256)")
    p.add_argument("--grid", choices=("aligned", "uniform"), default="aligned",
                   help="RK4 grid: aligned (default; every mesh-stiffness jump on a step boundary) or uniform "
                        "(the paper's equal steps); plain steps either way, no event location")
    p.add_argument("--prefix", default="casgear", help="C identifier prefix of the generated symbols (default casgear)")
    p.add_argument("--build", action="store_true", help="also run the gcc line and report the binary")
    p.set_defaults(func=run)


def run(args) -> int:
    from casgear.model.planetary import build_planetary
    from casgear.solve.codegen_standalone import generate

    if args.steps_per_period < 4:
        raise SpecError(f"--steps-per-period = {args.steps_per_period} (-): must be an integer >= 4")
    spec = load_model(args.model, args.overrides)
    t0 = time.perf_counter()
    system = build_planetary(spec)
    gen = generate(system, args.out, steps_per_period=args.steps_per_period, prefix=args.prefix, grid=args.grid)
    t_gen = time.perf_counter() - t0
    out = Path(args.out)
    print(f"standalone solver of {spec.name} ({system.nx} states, {system.n_params} parameters, "
          f"{args.steps_per_period} RK4 steps per mesh period on the {args.grid} grid, excitation period {system.period_cycles} "
          f"mesh periods) written in {t_gen:.1f} s:")
    for f in sorted(out.iterdir()):
        if f.is_file() and not f.name.startswith("."):
            print(f"  {f}  ({f.stat().st_size / 1024:.0f} kB)")
    print(f"build:  cd {out} && {gen.gcc_line}    (or: make)")
    print(f"run:    ./{gen.binary} OMEGA B N_TRANSIENT N_KEPT [--section fault] > poincare.csv")
    if args.build:
        if shutil.which("gcc") is None:
            raise SpecError("--build: gcc not found on PATH; build the files elsewhere with the line above")
        t0 = time.perf_counter()
        r = subprocess.run(gen.gcc_line, shell=True, cwd=out, capture_output=True, text=True)
        if r.returncode:
            first = (r.stderr.strip().splitlines() or ["(no message)"])[0]
            raise SpecError(f"--build: gcc failed: {first}")
        print(f"built {out / gen.binary} in {time.perf_counter() - t0:.1f} s")
    return 0
