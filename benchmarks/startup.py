"""Start-up cost of a small continuation in a fresh process (issue 19, last bullet).

Prints, side by side in one run (median of ``--repeat`` fresh interpreters each):

* ``bare``: ``python -c "import casadi, numpy"``;
* ``continue``: a fresh process that builds a small ``System.from_ode``
  (the forced Duffing oscillator), finds its orbit and continues a short
  branch (20 steps) by shooting;
* ``fixed cost``: their difference minus the continuation's own work, i.e.
  the process's time up to its first Newton iteration (imports, building
  and compiling nothing yet), measured inside the process;
* the largest cumulative imports of ``python -X importtime`` for the job.

Target: the fixed cost beyond the bare imports <= 0.5 s.

    python benchmarks/startup.py [--repeat 5]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

JOB = r"""
import time, json
t0 = time.perf_counter()
import casadi as ca, numpy as np
t_bare = time.perf_counter()
from casgear.model.system import System
from casgear.orbits import continuation, find_orbit
x, p, t = ca.SX.sym("x", 2), ca.SX.sym("p", 1), ca.SX.sym("tau")
rhs = ca.vertcat(x[1], -0.05 * x[1] - x[0] - 0.1 * x[0] ** 3 + 0.18 * ca.cos(p[0] * t))
sysm = System.from_ode("duffing", x, rhs, p=p, tau=t, states=("x", "v"), params=("W",), defaults=[0.9],
                       period=2 * ca.pi / p[0])
t_ready = time.perf_counter()
o = find_orbit(sysm, estimate_accuracy=False)
t_orbit = time.perf_counter()
br = continuation(o, "W", (0.9, 1.0), max_steps=20, detect=False)
t_end = time.perf_counter()
print(json.dumps({"bare_imports": t_bare - t0, "casgear_imports_and_build": t_ready - t_bare,
                  "find_orbit": t_orbit - t_ready, "continuation": t_end - t_orbit, "points": len(br.points)}))
"""


def _env() -> dict:
    # as a user runs it: bytecode caches written and used (a session that sets
    # PYTHONDONTWRITEBYTECODE would recompile every casgear module in every process)
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _wall(args) -> float:
    t = time.perf_counter()
    subprocess.run(args, check=True, capture_output=True, env=_env())
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    py = sys.executable
    bare, job, inner = [], [], []
    subprocess.run([py, "-c", JOB], check=True, capture_output=True, env=_env())   # warm: bytecode, compiled maps
    for _ in range(a.repeat):      # alternating, so that the machine's load hits both alike
        bare.append(_wall([py, "-c", "import casadi, numpy"]))
        t = time.perf_counter()
        r = subprocess.run([py, "-c", JOB], check=True, capture_output=True, text=True, env=_env())
        job.append(time.perf_counter() - t)
        inner.append(json.loads(r.stdout.strip().splitlines()[-1]))
    med = statistics.median
    b, j = med(bare), med(job)
    work = med([d["find_orbit"] + d["continuation"] for d in inner])
    print(f"bare  python -c 'import casadi, numpy' : {b:.3f} s (median of {a.repeat})")
    print(f"job   from_ode + find_orbit + 20 steps : {j:.3f} s")
    print(f"      inside: casgear imports + build  : {med([d['casgear_imports_and_build'] for d in inner]):.3f} s")
    print(f"      inside: find_orbit               : {med([d['find_orbit'] for d in inner]):.3f} s")
    print(f"      inside: continuation             : {med([d['continuation'] for d in inner]):.3f} s")
    print(f"fixed cost beyond the bare imports      : {j - b:.3f} s (target <= 0.5 s)")
    print(f"      of which the numerical work       : {work:.3f} s")
    # the import tree of the job
    r = subprocess.run([py, "-X", "importtime", "-c", JOB], check=True, capture_output=True, text=True, env=_env())
    rows = []
    for line in r.stderr.splitlines():
        if line.startswith("import time:") and "|" in line:
            parts = [s.strip() for s in line[len("import time:"):].split("|")]
            try:
                rows.append((int(parts[1]), parts[2]))
            except ValueError:
                pass
    print("largest cumulative imports (us):")
    for us, name in sorted(rows, reverse=True)[:15]:
        print(f"  {us:>9d}  {name}")


if __name__ == "__main__":
    main()
