"""Running studies: a study is data (:class:`Study`: name, title, one
function of a :class:`~casgear.report.context.StudyContext`), found in the
studies directory, run in a context, timed and recorded with the run's
provenance."""
from __future__ import annotations

import importlib.util
import math
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Sequence

from casgear.errors import InputError
from casgear.report.context import StudyContext, _build
from casgear.report.modes import MODELS, Mode, mode_for
from casgear.report.page import write_index
from casgear.report.records import StudyResult, save_study

__all__ = ["Study", "run_metadata", "studies_dir", "discover", "load_study_module", "study_main"]


@dataclass(frozen=True)
class Study:
    """One study of the report.

    Attributes
    ----------
    name : str
        File stem (``fig06_09_omega``); names the saved result.
    title : str
        Section title in ``index.html``.
    compute : callable
        ``compute(ctx) -> StudyResult`` with the figures, claims, notes and
        tables; :meth:`run` fills in the name, title, mode, sweeps and wall time.
    """

    name: str
    title: str
    compute: Callable[[StudyContext], StudyResult]

    def run(self, ctx: StudyContext) -> StudyResult:
        """Run in ``ctx`` and return the complete, timed result."""
        ctx.sweeps = {}
        t0 = time.perf_counter()
        res = self.compute(ctx)
        return replace(res, name=self.name, title=self.title, mode=ctx.mode.name, sweeps=dict(ctx.sweeps),
                       wall_s=time.perf_counter() - t0)

    def main(self, argv: Sequence[str] | None = None) -> int:
        """Command line of the study as a script (:func:`study_main`)."""
        return study_main(self, argv)


def run_metadata(mode: Mode, *, wall_s: float | None = None, studies: Sequence[StudyResult] = ()) -> dict[str, Any]:
    """Provenance of a reproduce run (:func:`casgear.io.provenance`) with the
    model and code hashes, solver settings, sizes and wall times."""
    from casgear.io import provenance

    meta: dict[str, Any] = {"mode": mode.name}
    meta.update(provenance(cores=os.cpu_count(),
                           command=" ".join(["casgear", *sys.argv[1:]]) if sys.argv else ""))
    for kind in ("health", "fault"):
        spec, _, system = _build(kind)
        meta[f"model_{kind}"] = f"{MODELS[kind]} (model hash {spec.model_hash()}, code hash {system.code_hash()}, " \
                                f"excitation {system.excitation.digest() if system.excitation else 'none'})"
    from casgear.solve import RK4

    rk = RK4()
    meta["solver"] = (f"RK4 fixed step, {mode.steps_per_period} steps per mesh period on the {rk.grid} grid"
                      f"{', event-located' if rk.events else ''}, generated C (compiled, "
                      f"cached by content hash); cold start from the static deflection at every point; "
                      f"{mode.transient_text()}")
    meta["sizes"] = {k: v for k, v in mode.as_dict().items() if k not in ("name", "dpi")}
    meta["classification"] = (f"period-n: x_(k+n) = x_k to {mode.rtol:g} of the attractor size (max-norm, all "
                              f"states), n <= 64 and <= samples/2; otherwise chaotic if LLE > 5e-3, "
                              f"quasi-periodic if |LLE| <= 5e-3, unresolved if LLE < -5e-3")
    if wall_s is not None:
        meta["wall_s"] = round(float(wall_s), 1)  # this session (a resumed run counts only its own part)
    if studies:
        meta["wall_s_per_study"] = {s.name: round(float(s.wall_s), 1) for s in studies}
        meta["wall_s_all_studies"] = round(float(sum(s.wall_s for s in studies if math.isfinite(s.wall_s))), 1)
    return meta


def studies_dir() -> Path:
    """Where the study scripts are: ``casgear/studies`` in an installed wheel
    (package data, mapped from the repository's top-level ``studies/``), else
    the checkout's ``studies/`` next to ``casgear/``."""
    pkg = Path(__file__).resolve().parent.parent
    for d in (pkg / "studies", pkg.parent / "studies"):
        if d.is_dir():
            return d
    return pkg.parent / "studies"


def discover(directory: Path | None = None) -> list[tuple[str, Path]]:
    """The study scripts ``fig*.py``, in paper order, then ``paper_fit.py``, then
    the sections beyond the paper ``beyond_*.py`` (in name order)."""
    d = Path(directory) if directory is not None else studies_dir()
    if not d.is_dir():
        raise InputError(f"studies directory {str(d)!r} not found: the studies ship with casgear "
                         f"(casgear/studies in a wheel, studies/ in a checkout)")
    found = [(p.stem, p) for p in sorted(d.glob("fig*.py"))]
    # beyond the paper, after its figures: the fit of the unknown parameters (docs/paper-fit.md)
    found += [(p.stem, p) for p in [d / "paper_fit.py"] if p.exists()]
    # which motion a start reaches (basins), what a sensor sees (diagnosis)
    found += [(p.stem, p) for p in sorted(d.glob("beyond_*.py"))]
    return found


def load_study_module(name: str, path: Path):
    """Import a study script as a module; it must define ``STUDY`` (a :class:`Study`)."""
    spec = importlib.util.spec_from_file_location(f"casgear_studies.{name}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    if not isinstance(getattr(mod, "STUDY", None), Study):
        raise InputError(f"study {path}: defines no STUDY = Study(name, title, compute)")
    return mod


def study_main(study: Study, argv: Sequence[str] | None = None) -> int:
    """Command line of one study script: ``python studies/NAME.py [--quick]
    --out DIR [--resume] [--workers N]``; writes the figures, ``DIR/index.html``
    (this study only) and ``DIR/studies/NAME.json``."""
    import argparse

    ap = argparse.ArgumentParser(prog=f"studies/{study.name}.py", description=f"casgear study {study.name}: "
                                                                               f"{study.title}")
    ap.add_argument("--quick", action="store_true", help="fewer points and periods (the quick reproduce)")
    ap.add_argument("--smoke", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", required=True, metavar="DIR")
    ap.add_argument("--resume", action="store_true", help="continue interrupted sweeps in DIR")
    ap.add_argument("--workers", type=int, default=None, metavar="N")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    mode = mode_for(a.quick, a.smoke)
    ctx = StudyContext(a.out, mode, resume=a.resume, workers=a.workers, show_progress=not a.quiet)
    res = study.run(ctx)
    ctx.finish_figures()
    save_study(a.out, res)
    write_index(a.out, [res], run_metadata(mode, wall_s=time.perf_counter() - t0, studies=[res]))
    print(f"{study.name}: {len(res.figures)} figures, {len(res.claims)} claims, {res.wall_s:.1f} s -> "
          f"{Path(a.out) / 'index.html'}")
    return 0
