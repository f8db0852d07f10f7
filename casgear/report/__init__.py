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
from casgear import _lazy_attributes

# name -> module: imported on first use (PEP 562), so importing the package is cheap
__getattr__, __dir__ = _lazy_attributes(__name__, {
    "amplitudes": "casgear.report.analysis",
    "back_contact": "casgear.report.analysis",
    "chaotic_amplitude": "casgear.report.analysis",
    "coarse_kind": "casgear.report.analysis",
    "compare_motions": "casgear.report.analysis",
    "complexity_rank": "casgear.report.analysis",
    "complexity_summary": "casgear.report.analysis",
    "fault_section": "casgear.dynamics.results",
    "intervals_text": "casgear.report.analysis",
    "line_results": "casgear.report.analysis",
    "lle_figure": "casgear.report.analysis",
    "matches": "casgear.report.analysis",
    "pair_diagrams": "casgear.report.analysis",
    "portrait_figures": "casgear.report.analysis",
    "relabel": "casgear.report.analysis",
    "true_runs": "casgear.report.analysis",
    "Portrait": "casgear.report.context",
    "StudyContext": "casgear.report.context",
    "SweepPair": "casgear.report.context",
    "MODELS": "casgear.report.modes",
    "MODES": "casgear.report.modes",
    "VARIABLE": "casgear.report.modes",
    "Mode": "casgear.report.modes",
    "mode_for": "casgear.report.modes",
    "claims_markdown": "casgear.report.page",
    "write_index": "casgear.report.page",
    "Claim": "casgear.report.records",
    "Figure": "casgear.report.records",
    "StudyResult": "casgear.report.records",
    "load_study": "casgear.report.records",
    "save_study": "casgear.report.records",
    "Study": "casgear.report.runner",
    "discover": "casgear.report.runner",
    "load_study_module": "casgear.report.runner",
    "run_metadata": "casgear.report.runner",
    "studies_dir": "casgear.report.runner",
    "study_main": "casgear.report.runner",
})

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
