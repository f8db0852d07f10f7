"""The paper-reproduction report: study settings, study results, the claims
table and ``index.html``.

``casgear reproduce`` (:mod:`casgear.cli.reproduce`) runs the studies
one after the other.  A study is data: ``STUDY = Study(name, title,
compute)`` in a script of ``studies/`` (shipped in the wheel as
``casgear/studies``), ``compute(ctx)`` returning a :class:`StudyResult` (its
figures with captions, its rows of the claims table); this package writes
them into one page, ``OUT/index.html``, with the run's provenance (casgear
version, git revision, model hashes, solver settings).

Modules, one job each: :mod:`~casgear.report.modes` (run sizes),
:mod:`~casgear.report.records` (figure, claim and study records, saved as
JSON), :mod:`~casgear.report.context` (the two default models, built once per
process; checkpointed sweeps; phase portraits), :mod:`~casgear.report.analysis`
(the paper-specific comparisons), :mod:`~casgear.report.page` (HTML, JSON,
Markdown), :mod:`~casgear.report.runner` (:class:`Study`, discovery, the
run's provenance, one study as a script).

Layout of ``OUT``::

    index.html            every figure with its caption, the claims table, metadata
    reproduce.json        the same content, machine readable
    claims.md             the claims table in Markdown
    figures/*.png         one file per figure, named after the paper's figure numbers
    sweeps/<name>/        the sweep tables (casgear.dynamics.load_sweep) and, while
                          a sweep runs, its per-chunk checkpoints (resume)
    studies/<study>.json  one finished study's result (``--resume`` skips it)

What the studies share lives here: the run sizes (:data:`MODES`), the two
default models built once per process (:class:`StudyContext`), sweeps that
checkpoint into ``OUT/sweeps`` and resume (:meth:`StudyContext.sweep`, and
the health-vs-fault pair :meth:`StudyContext.sweep_pair`), the fault
system's second Poincaré section (one sample per fault period,
:func:`fault_section`), the "more complex" comparison of two motions
(:func:`complexity_rank`) and the figure/claim records.

Conventions
-----------
* Everything is dimensionless (DESIGN.md): ``omega`` = Omega = w_m / w_n,
  ``backlash`` = b / b_c; the diagram variable is ``dte_sp1``, the
  sun-planet dynamic transmission error of planet 1 over ``b_c``.
* Every "period-n" says the section it counts in: "(mesh)" = samples every
  mesh period T, "(fault)" = samples every fault period ``z_s T`` (18 T for
  the default model's chipped sun tooth).  The fault system is swept with a
  sample every mesh period over a whole number of fault periods; its
  fault-section samples are the mesh samples at base cycles that are
  multiples of ``z_s`` (fault phase 0), classified again with the same LLE.
* Motion complexity (:func:`complexity_rank`, :func:`compare_motions`):
  period-n counts ``n`` in fault periods for both systems (a health orbit of
  period n (mesh) repeats after ``lcm(n, z_s) / z_s`` fault periods),
  quasi-periodic 100, chaotic 1000.  Sampled per mesh period instead, every
  fault-periodic orbit is "multi-period" (18 points), which is the paper's
  view and is reported too.
"""
from casgear.report.analysis import (amplitudes, back_contact, chaotic_amplitude, coarse_kind, compare_motions,
                                     complexity_rank, complexity_summary, fault_section, intervals_text,
                                     line_results, lle_figure, matches, pair_diagrams, portrait_figures,
                                     relabel, true_runs)
from casgear.report.context import Portrait, StudyContext, SweepPair
from casgear.report.modes import MODELS, MODES, VARIABLE, Mode, mode_for
from casgear.report.page import claims_markdown, write_index
from casgear.report.records import Claim, Figure, StudyResult, load_study, save_study
from casgear.report.runner import Study, discover, load_study_module, run_metadata, studies_dir, study_main

__all__ = [
    "Mode",
    "MODES",
    "MODELS",
    "VARIABLE",
    "mode_for",
    "Figure",
    "Claim",
    "StudyResult",
    "save_study",
    "load_study",
    "Study",
    "StudyContext",
    "SweepPair",
    "Portrait",
    "fault_section",
    "complexity_rank",
    "coarse_kind",
    "intervals_text",
    "line_results",
    "chaotic_amplitude",
    "amplitudes",
    "back_contact",
    "compare_motions",
    "complexity_summary",
    "relabel",
    "matches",
    "portrait_figures",
    "pair_diagrams",
    "lle_figure",
    "true_runs",
    "write_index",
    "claims_markdown",
    "run_metadata",
    "discover",
    "load_study_module",
    "study_main",
    "studies_dir",
]
