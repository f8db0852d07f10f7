"""Analysis of a System's attractors: sweeps (bifurcation diagrams, 2-D
maps), Lyapunov exponents, motion classification, spectra.

One function per analysis with the shared keywords of
:mod:`casgear.solve.settings` (``p``, ``x0``, ``cycle0``, ``transient``,
``samples``, ``integrator``, ``section``, ``show_progress``)::

    from casgear.dynamics import attractor, sweep, lyapunov, load_sweep

    a = attractor(system, {"omega": 0.5}, lyapunov=True)      # one point
    res = sweep(system, {"omega": np.linspace(0.1, 2, 500),     # a diagram
                         "backlash": 2.0}, lyapunov=True, out="results/omega")
    res = load_sweep("results/omega")                          # later
    res.points, res.samples, res.intervals()

See docs/dynamics.md.
"""
from casgear.dynamics.classify import (
    MOTION_KINDS,
    Motion,
    classify_motion,
    cluster_points,
    find_period,
    motion_intervals,
    neighbour_divergence,
    same_attractor,
)
from casgear.dynamics.lyapunov import LyapunovResult, benettin, lyapunov, lyapunov_spectrum
from casgear.dynamics.signals import along, signal, signal_rate
from casgear.dynamics.results import SweepResult, fault_section, load_sweep, read_table, write_table
from casgear.dynamics.point import AutoTransient
from casgear.dynamics.sweep import Attractor, attractor, default_workers, orbit_diagram, sweep
from casgear.dynamics import spectrum as _spectrum
from casgear.dynamics.spectrum import (WINDOWS, Peak, Sideband, Spectrum, amplitude_spectrum, mesh_markers, peak,
                                       sidebands, trim_to_periods)

__all__ = [
    # sweeps
    "sweep",
    "orbit_diagram",
    "attractor",
    "Attractor",
    "AutoTransient",
    "default_workers",
    # Lyapunov exponents
    "lyapunov",
    "lyapunov_spectrum",
    "benettin",
    "LyapunovResult",
    # motion classification
    "MOTION_KINDS",
    "Motion",
    "classify_motion",
    "find_period",
    "cluster_points",
    "neighbour_divergence",
    "same_attractor",
    "motion_intervals",
    # results
    "SweepResult",
    "load_sweep",
    "write_table",
    "read_table",
    "fault_section",
    # signals along a trajectory
    "along",
    "signal",
    "signal_rate",
    # spectra: every public name of casgear.dynamics.spectrum
    *_spectrum.__all__,
]
