"""Run sizes of ``casgear reproduce`` (full, quick, smoke) and the studies' constants."""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

__all__ = ["MODELS", "VARIABLE", "Mode", "MODES", "mode_for"]


#: Health and fault model files of the studies (bundled names, DESIGN.md's default model).
MODELS = {"health": "paper-health", "fault": "paper-fault"}
#: The model fitted to the paper's interval ends (studies/paper_fit.py; the default model stays the default).
MODELS.update({"fitted": "paper-fitted", "fitted-fault": "paper-fitted-fault"})
#: The diagram variable: sun-planet dynamic transmission error of planet 1 (over b_c).
VARIABLE = "dte_sp1"


# --------------------------------------------------------------------------
# run sizes
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Mode:
    """Sizes of one reproduce run.

    Attributes
    ----------
    name : {"full", "quick", "smoke"}
    points : int
        Values per main 1-D sweep (Figs 6-7, 16-17).
    zoom_points, line_points : int
        Values of the zoom sweep (Fig 9) and per line of the several-b /
        several-Omega sweeps (Figs 10, 20).
    transient : int
        Mesh periods discarded at every point (the paper: 500); with
        ``auto_transient`` the most discarded.
    auto_transient : bool
        Discard only until the motion has settled
        (:class:`casgear.dynamics.AutoTransient` with ``max=transient``):
        the quick mode, which does not claim the paper's protocol.  False in
        the full mode: the paper's fixed 500 periods at every point.
    samples_health : int
        Mesh periods sampled per point for the health system (>= 2 x 64 to
        resolve every period up to 64).
    fault_periods : int
        Fault periods sampled per point for the fault system (a sample every
        mesh period: ``fault_periods * z_s`` samples; the fault section gets
        ``fault_periods`` of them, periods up to ``fault_periods // 2``).
    portrait_health, portrait_fault_periods : int
        Poincaré samples of the phase-portrait points: mesh periods (health),
        fault periods (fault).
    dense_periods : int
        Mesh periods of trajectory drawn in the phase portraits.
    steps_per_period : int
        RK4 steps per mesh period.
    rtol : float
        Point-identity tolerance of the motion classification, relative to
        the attractor size.  1e-5, not the classifier's 1e-3: the chipped
        tooth modulates the mesh-section samples of a fault-periodic orbit by
        ~3e-4 of its size, and 1e-3 would report a period-18 (mesh) orbit as
        period-6.
    workers : int or None
        Local processes per sweep (None: every core).
    chunks : int or None
        Chunks (units of work and checkpoints) per sweep; None: the sweep's
        default (``ceil(n / 32)`` points each).  Fewer chunks write fewer
        checkpoint files (the quick mode: 12).
    dpi : int
    """

    name: str
    points: int
    zoom_points: int
    line_points: int
    transient: int
    samples_health: int
    fault_periods: int
    portrait_health: int
    portrait_fault_periods: int
    dense_periods: int
    auto_transient: bool = False
    steps_per_period: int = 256
    rtol: float = 1e-5
    workers: int | None = None
    chunks: int | None = None
    dpi: int = 130

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def transient_setting(self):
        """What the sweeps get as ``transient``: the fixed number, or
        ``AutoTransient(max=transient)``."""
        if not self.auto_transient:
            return self.transient
        from casgear.dynamics.point import AutoTransient

        return AutoTransient(max=self.transient)

    def transient_text(self) -> str:
        if self.auto_transient:
            return (f"adaptive transient: mesh periods discarded until the Poincaré section recurs (a periodic "
                    f"orbit to 1/10 of the classification tolerance), at most {self.transient}; not the "
                    f"paper's fixed 500")
        return f"{self.transient} transient mesh periods discarded at every point" + (
            " (the paper's protocol)" if self.transient == 500 else "")


MODES: dict[str, Mode] = {
    "full": Mode("full", points=1000, zoom_points=400, line_points=400, transient=500, samples_health=200,
                 fault_periods=36, portrait_health=1000, portrait_fault_periods=300, dense_periods=72),
    "quick": Mode("quick", points=200, zoom_points=150, line_points=80, transient=300, samples_health=144,
                  fault_periods=12, portrait_health=400, portrait_fault_periods=100, dense_periods=36,
                  auto_transient=True, chunks=12),
    # tests: a few points and periods, in-process (no worker start-up)
    "smoke": Mode("smoke", points=5, zoom_points=4, line_points=3, transient=20, samples_health=24,
                  fault_periods=2, portrait_health=24, portrait_fault_periods=2, dense_periods=4,
                  workers=1, dpi=60),
}


def mode_for(quick: bool = False, smoke: bool = False) -> Mode:
    """``smoke`` > ``quick`` > full."""
    return MODES["smoke" if smoke else "quick" if quick else "full"]
