"""Whole ``casgear simulate`` command against its integration, side by side (issue 11).

Target: ``casgear simulate paper-fault --samples 2000 --method compiled``
takes at most 3x its integration time + 5 s, the rest being imports, the
model build, the outputs and rates along the dense trajectory, the files and
the five figures.  Each round runs the command in a fresh process and reads
the stage times the command records in ``run.json`` (``elapsed_s`` wall,
``cpu_s`` CPU of the process); the whole command is timed from outside
(wall, and CPU of the child from ``getrusage``).  The machine is shared, so
CPU seconds are printed next to wall seconds and the target is evaluated on
both; the figures are the best (and median) of ``--repeat`` rounds.  The
compiled-code and TVMS caches are warmed first.

    python benchmarks/bench_simulate_cli.py [--repeat 3] [--samples 2000]
    python benchmarks/bench_simulate_cli.py --baseline /path/to/old/checkout   # before/after, same rounds
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(tree: Path, argv: list[str], tmp: Path) -> dict:
    out = Path(tempfile.mkdtemp(dir=tmp)) / "out"
    env = dict(os.environ, PYTHONPATH=str(tree) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "casgear.cli.main", *argv, "--out", str(out)], env=env, cwd=tmp,
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({r.returncode}):\n{r.stderr[-2000:]}")
    meta = json.loads((out / "run.json").read_text())
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    res = {"wall": wall, "cpu": cpu, "integrate_wall": meta["elapsed_s"]["integrate"],
           "integrate_cpu": meta.get("cpu_s", {}).get("integrate"), "stages_wall": meta["elapsed_s"],
           "stages_cpu": meta.get("cpu_s", {}), "bytes": sum(p.stat().st_size for p in out.iterdir())}
    for p in out.iterdir():
        p.unlink()
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="rounds (best and median are printed; default 3)")
    ap.add_argument("--samples", type=int, default=2000, help="mesh-period samples (default 2000)")
    ap.add_argument("--model", default="paper-fault")
    ap.add_argument("--baseline", type=Path, default=None, help="an older checkout, run in the same rounds")
    args = ap.parse_args(argv)
    cmd = ["simulate", args.model, "--samples", str(args.samples), "--method", "compiled"]
    trees = [("this", ROOT)] + ([("baseline", args.baseline.resolve())] if args.baseline else [])
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        for _, tree in trees:  # warm the caches (TVMS, compiled kernels, compiled outputs)
            _run(tree, ["simulate", args.model, "--samples", "10", "--transient", "2", "--method", "compiled"], tmp)
            _run(tree, cmd, tmp)
        res: dict[str, list[dict]] = {name: [] for name, _ in trees}
        for _ in range(args.repeat):
            for name, tree in trees:
                res[name].append(_run(tree, cmd, tmp))
    load1 = os.getloadavg()
    print(f"casgear {' '.join(cmd)}: best (median) of {args.repeat} rounds; load average "
          f"{load0[0]:.1f} -> {load1[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'tree':<9} {'clock':<5} {'integration':>12} {'whole command':>16} {'target 3x+5':>12} "
          f"{'whole/integ.':>12} {'met':>4}")
    for name, rows in res.items():
        for clock in ("wall", "cpu"):
            integ = [r[f"integrate_{clock}"] for r in rows if r[f"integrate_{clock}"] is not None]
            whole = [r[clock] for r in rows]
            if not integ:
                print(f"{name:<9} {clock:<5} {'-':>12} {min(whole):>8.2f} ({statistics.median(whole):.2f})")
                continue
            bi, bw = min(integ), min(whole)
            target = 3 * bi + 5
            print(f"{name:<9} {clock:<5} {bi:>5.2f} ({statistics.median(integ):.2f}) {bw:>8.2f} "
                  f"({statistics.median(whole):.2f}) {target:>12.2f} {bw / bi:>12.1f} {'yes' if bw <= target else 'no':>4}")
        best = min(rows, key=lambda r: r["cpu"])
        print(f"  {name} stages of the best round (wall | CPU, s): "
              + ", ".join(f"{k} {v:.2f} | {best['stages_cpu'].get(k, float('nan')):.2f}"
                          for k, v in best["stages_wall"].items())
              + f"; files {best['bytes'] / 1e6:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
