"""Start-up cost of the command line, side by side with the interpreter's own.

Every figure is the median wall time of ``--repeat`` fresh processes, each
run in the same conditions as the baselines printed next to it (``python -c
pass``, ``import numpy``, ``import casadi``): absolute times vary by 3x
between machines and with load, ratios do not (DESIGN.md, performance bar).
The TVMS and compiled-code caches are warmed first, so the figures are the
fixed cost a user pays on every command, not the first run's.

    python benchmarks/bench_startup.py                        # this tree (CLI commands and a small continuation)
    python benchmarks/bench_startup.py --baseline /path/to/old/checkout
    python benchmarks/bench_startup.py --importtime           # import breakdown of the sweep command

``--baseline DIR`` runs the same commands with ``PYTHONPATH=DIR`` (e.g. a
``git archive`` of an older commit), in the same loop, alternating, so that
both see the same load.
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SWEEP = ["sweep", "paper-fault", "--param", "omega", "--range", "0.5", "0.6", "--points", "2", "--workers", "1",
         "--transient", "10", "--samples", "10", "--quiet"]
SIMULATE = ["simulate", "paper-fault", "--transient", "10", "--samples", "10", "--no-figures"]

#: A small continuation in a fresh process (issue 19): a 2-state ``System.from_ode`` (the forced Duffing
#: oscillator), its orbit and 20 continuation steps by shooting; its figure less the bare
#: ``import casadi, numpy`` is the fixed cost a Python user pays (target <= 0.5 s).
CONTINUE_JOB = """
import casadi as ca
from casgear.model.system import System
from casgear.orbits import continuation, find_orbit
x, p, t = ca.SX.sym("x", 2), ca.SX.sym("p", 1), ca.SX.sym("tau")
rhs = ca.vertcat(x[1], -0.05 * x[1] - x[0] - 0.1 * x[0] ** 3 + 0.18 * ca.cos(p[0] * t))
s = System.from_ode("duffing", x, rhs, p=p, tau=t, states=("x", "v"), params=("W",), defaults=[0.9],
                    period=2 * ca.pi / p[0])
br = continuation(find_orbit(s, estimate_accuracy=False), "W", (0.9, 1.0), max_steps=20, detect=False)
assert len(br.points) > 10
"""
CONTINUE_LABEL = "from_ode + find_orbit + 20 continuation steps"
BARE_LABEL = "import casadi, numpy"

CASES = [
    ("python -c pass", ["-c", "pass"], False),
    (BARE_LABEL, ["-c", "import casadi, numpy"], False),
    (CONTINUE_LABEL, ["-c", CONTINUE_JOB], True),
    ("import numpy", ["-c", "import numpy"], False),
    ("import casadi", ["-c", "import casadi"], False),
    ("import casgear", ["-c", "import casgear"], True),
    ("casgear --help", ["-m", "casgear.cli.main", "--help"], True),
    ("casgear simulate --omega -1 (input error)", ["-m", "casgear.cli.main", "simulate", "paper-fault", "--omega", "-1",
                                                    "--out", "{out}"], True),
    ("casgear stiffness --no-files (cached TVMS)", ["-m", "casgear.cli.main", "stiffness", "paper-fault",
                                                     "--no-files"], True),
    ("casgear simulate 20 periods --no-figures", ["-m", "casgear.cli.main", *SIMULATE, "--out", "{out}"], True),
    ("casgear sweep --points 2 --workers 1 --no-figures", ["-m", "casgear.cli.main", *SWEEP, "--no-figures",
                                                            "--out", "{out}"], True),
    ("casgear sweep --points 2 --workers 1 (with figure)", ["-m", "casgear.cli.main", *SWEEP, "--out", "{out}"], True),
]


#: Bytecode cache of the measured processes (set in main): an installed package has its .pyc files,
#: so the figures must not include compiling casgear's sources, as they would under
#: PYTHONDONTWRITEBYTECODE=1 (0.3-0.7 s per process here); ``--no-bytecode`` measures that case.
PYCACHE: Path | None = None


def _env(tree: Path | None) -> dict:
    env = dict(os.environ)
    if PYCACHE is not None:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(PYCACHE)
    if tree is not None:
        env["PYTHONPATH"] = str(tree) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _time(argv: list[str], tree: Path | None, tmp: Path) -> float:
    out = Path(tempfile.mkdtemp(dir=tmp)) / "out"
    args = [a.replace("{out}", str(out)) for a in argv]
    t0 = time.perf_counter()
    # cwd: a neutral directory (``python -m`` puts the working directory first on sys.path)
    r = subprocess.run([sys.executable, *args], env=_env(tree), capture_output=True, text=True, cwd=tmp)
    dt = time.perf_counter() - t0
    if r.returncode not in (0, 2):
        raise SystemExit(f"{' '.join(args)} failed ({r.returncode}):\n{r.stderr[-2000:]}")
    return dt


#: third-party packages whose import time is reported (the first import of each, wherever it nests)
HEAVY = ("numpy", "casadi", "pandas", "pyarrow", "pyarrow.parquet", "scipy", "scipy.interpolate", "scipy.optimize",
         "scipy.linalg", "matplotlib", "matplotlib.pyplot", "dask", "distributed", "tqdm")


def importtime(tree: Path, tmp: Path) -> str:
    """Cumulative import time of the heavy packages (and casgear's subpackages)
    in the sweep command, from ``python -X importtime``."""
    out = Path(tempfile.mkdtemp(dir=tmp)) / "out"
    r = subprocess.run([sys.executable, "-X", "importtime", "-m", "casgear.cli.main", *SWEEP, "--no-figures", "--out",
                        str(out)], env=_env(tree), capture_output=True, text=True, cwd=tmp)
    rows = {}
    total = 0
    for line in r.stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)", line)
        if not m:
            continue
        self_us, cum_us, name = int(m[1]), int(m[2]), m[4]
        total += self_us
        if name in HEAVY or (name.startswith("casgear") and name.count(".") <= 1 and name != "casgear.cli"):
            rows[name] = max(rows.get(name, 0), cum_us)
    lines = [f"  {'module (where first imported)':<32} {'cumulative ms':>14}"]
    for name, us in sorted(rows.items(), key=lambda kv: -kv[1])[:18]:
        lines.append(f"  {name:<32} {us / 1e3:>14.0f}")
    lines.append(f"  {'all imports (self times summed)':<32} {total / 1e3:>14.0f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="processes per figure (median; default 5)")
    ap.add_argument("--baseline", type=Path, default=None, help="an older checkout to compare with")
    ap.add_argument("--importtime", action="store_true", help="also print the import breakdown of the sweep command")
    ap.add_argument("--no-bytecode", action="store_true",
                    help="keep PYTHONDONTWRITEBYTECODE as set (sources compiled in every process)")
    args = ap.parse_args(argv)
    trees = [("this", ROOT)] + ([("baseline", args.baseline.resolve())] if args.baseline else [])
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        global PYCACHE
        PYCACHE = None if args.no_bytecode else tmp / "pycache"
        for _, tree in trees:  # warm the TVMS, compiled-code and bytecode caches
            _time(["-m", "casgear.cli.main", *SWEEP, "--out", "{out}"], tree, tmp)
        res: dict[tuple[str, str], list[float]] = {}
        for _ in range(args.repeat):
            for label, argv_, per_tree in CASES:
                for name, tree in (trees if per_tree else trees[:1]):
                    res.setdefault((label, name), []).append(_time(argv_, tree, tmp))
        ref = statistics.median(res[("python -c pass", "this")])
        cas = statistics.median(res[("import casadi", "this")])
        head = f"{'command':<52} {'this tree':>10}" + (f" {'baseline':>10} {'speed-up':>9}" if args.baseline else "")
        print(f"median of {args.repeat} fresh processes each (s); python -c pass = {ref:.3f} s, "
              f"import casadi = {cas:.3f} s on this machine now (load average {os.getloadavg()[0]:.1f}); "
              f"bytecode {'not cached' if args.no_bytecode else 'cached'}")
        print(head)
        for label, _, per_tree in CASES:
            a = statistics.median(res[(label, "this")])
            line = f"{label:<52} {a:>10.3f}"
            if args.baseline and per_tree:
                b = statistics.median(res[(label, "baseline")])
                line += f" {b:>10.3f} {b / a:>8.2f}x"
            print(line)
        fixed = statistics.median(res[(CONTINUE_LABEL, "this")]) - statistics.median(res[(BARE_LABEL, "this")])
        print(f"fixed cost of the continuation job beyond '{BARE_LABEL}': {fixed:.3f} s (target <= 0.5 s)")
        if args.importtime:
            for name, tree in trees:
                print(f"\nimport breakdown of the sweep command ({name} tree, -X importtime):")
                print(importtime(tree, tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
