"""The design engineer's outputs along a sweep or a continued branch (issue 21 item 6).

:func:`casgear.diagnosis.design_outputs` reads them from one sensor signal: the dynamic factor
of every mesh (``kv_<mesh>``: peak dynamic mesh force over the static one, the quantity ISO 6336
calls ``K_v``, at the point's load; ``kv_sp``/``kv_rp`` the largest over the planets), the
fractions of the record each mesh spends separated (``separated_<mesh>``) and on the back flank
(``back_<mesh>``; either is rattle), and the dynamic transmission error in micrometres
(``dte_pp_um_<mesh>`` peak to peak, ``dte_max_um_<mesh>``), with the mesh frequency (Hz) and the
input (carrier) speed (rpm) of the model.  :func:`design_along` gives them for every point of

* a sweep (:class:`casgear.dynamics.SweepResult`): each point's attractor (its final state
  after the transient and the samples, :func:`casgear.orbits.seed_from_sweep`) is simulated on
  for ``revolutions`` whole carrier revolutions (started on a whole revolution) on the sweep's
  own RK4 map, and the outputs are read from that whole record: the largest force, the DTE's
  range, the fractions of the whole window.  A periodic attractor whose period divides the
  window gives its orbit's values; a chaotic one the peaks of the window simulated, which grow
  with the window (its design value is a statistic: give the revolutions with it).  A point that
  is not ``ok`` is not run (NaN); ``design_status`` says why, or why the simulation failed;
* a continued branch (:class:`casgear.orbits.Branch`, with the branches switched to from it):
  each orbit's exact outputs over one orbit period (no transient, stable and unstable orbits
  alike).

The values are the healthy or faulty gearbox's according to the system given: the model the
sweep or the branch was computed on (checked by name and model hash)."""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from casgear.errors import InputError

__all__ = ["design_along"]


def _attractor(system, seed: dict, revolutions: int, skw) -> dict:
    """:func:`design_outputs` of ``revolutions`` whole carrier revolutions simulated on from a sweep point
    (``seed``: :func:`casgear.orbits.seed_from_sweep`'s ``x0``, ``cycle0``, ``p`` and the sweep's
    ``integrator``), read from the whole record; ``design_status`` says whether it ran."""
    from casgear.diagnosis.maps import design_outputs
    from casgear.diagnosis.sensor import continue_attractor, sensor_signal

    sol = continue_attractor(system, seed["x0"], seed["cycle0"], seed["p"], revolutions, seed.get("integrator"))
    if not sol.ok:
        return {"design_status": f"{sol.status.code}: {sol.status.message}"}
    return {"design_status": "ok", **design_outputs(sensor_signal(system, sol, **skw))}


def _check_model_hash(system, want, what: str) -> None:
    """The same model values as ``what`` was computed with (``want``: its model hash, None: unknown)."""
    have = (system.meta or {}).get("model_hash")
    if want not in (None, "n/a") and have is not None and want != have:
        raise InputError(f"system {system.name!r}: model hash {have}, {what}'s {want}: the same name, other "
                         f"model values (overrides, an edited file); build the System {what} was computed on")


def _check_system(system, other, what: str) -> None:
    """``system`` is the planetary model ``other`` (the System ``what`` was computed on): name and hash."""
    if other.name != system.name:
        raise InputError(f"system {system.name!r}: {what} was computed on {other.name!r}; give that model's "
                         f"System (build_planetary of the same model file and overrides)")
    _check_model_hash(system, (other.meta or {}).get("model_hash"), what)


def design_along(system, source, *, revolutions: int = 1, sensor_kw: Mapping[str, Any] | None = None,
                 show_progress: bool = False):
    """Design outputs (module docstring) at every point of a sweep or along a continued branch.

    Parameters
    ----------
    system : casgear.System
        The planetary model the sweep or branch was computed on.
    source : SweepResult or Branch
        A sweep (:func:`casgear.dynamics.sweep`, or loaded with
        :func:`casgear.dynamics.load_sweep`; only its rows of ``system``'s model), or a branch of
        :func:`casgear.orbits.continuation` (and the branches switched to from it).
    revolutions : int
        Sweeps only: carrier revolutions simulated from each point's attractor (>= 1).
    sensor_kw : mapping, optional
        Keywords of :func:`casgear.diagnosis.sensor_signal` (the design outputs read the mesh
        forces, DTE and contact states, which do not depend on the sensor).
    show_progress : bool
        A progress bar over the points.

    Returns
    -------
    pandas.DataFrame
        A sweep: one row per point of the model (``model``, ``point``, ``direction``, ``i``,
        ``j``, the swept parameters, ``status``, ``label``, ``design_status``, then the design
        outputs; ``revolutions``).  A branch: one row per orbit (``branch``, ``step``, the parameter,
        ``stable``, then the design outputs).

    Raises
    ------
    InputError
        ``revolutions`` not an integer >= 1, a source of another kind, a sweep or branch of another
        model (by name and model hash), a system without gear-set metadata.
    """
    import pandas as pd
    from tqdm.auto import tqdm

    from casgear.diagnosis.maps import design_outputs
    from casgear.diagnosis.sensor import sensor_signal

    if isinstance(revolutions, (bool, np.bool_)) or not isinstance(revolutions, (int, np.integer)) or revolutions < 1:
        raise InputError(f"revolutions = {revolutions!r} (carrier revolutions): must be an integer >= 1")
    skw = dict(sensor_kw or {})
    is_sweep = hasattr(source, "points") and hasattr(source, "samples") and hasattr(source, "meta")
    if not is_sweep and not (hasattr(source, "all_branches") and hasattr(source, "param")):
        if hasattr(source, "x_final") and hasattr(source, "cycle_final") and hasattr(source, "p"):
            raise InputError(f"source = {type(source).__name__}: one attractor; its design outputs are "
                             "design_outputs(sensor_signal(system, source))")
        raise InputError(f"source = {type(source).__name__}: must be a SweepResult (casgear.dynamics.sweep) or a "
                         "Branch (casgear.orbits.continuation)")
    from casgear.diagnosis.sensor import gear_set

    gear_set(system)                                    # an InputError for a system that is no planetary gearbox
    if is_sweep:
        from casgear.orbits import seed_from_sweep

        pts = source.points
        models = list(dict.fromkeys(pts["model"])) if len(pts) else []
        if system.name not in models:
            raise InputError(f"system {system.name!r}: the sweep holds the models {models}; give the System "
                             "of one of them (build_planetary of the same model file and overrides)")
        meta = source.meta if "sweep" in source.meta else source.meta.get("runs", {}).get(system.name, {})
        _check_model_hash(system, meta.get("model_hash"), "the sweep")
        params = list(meta.get("sweep", {}).get("params", []))
        rows = pts[pts["model"] == system.name]
        keys = [c for c in ("model", "point", "direction", "i", "j", *params, "status", "label") if c in rows]
        out = []
        for i, (_, r) in enumerate(tqdm(rows.iterrows(), total=len(rows), desc="design outputs", unit="pt",
                                        disable=not show_progress)):
            rec = {k: r[k] for k in keys}
            if r.get("status") == "ok":
                rec.update(_attractor(system, seed_from_sweep(source, i, model=system.name), int(revolutions), skw))
            else:
                rec["design_status"] = f"not run: the point is {r.get('status')!r}"
            rec["revolutions"] = int(revolutions)
            out.append(rec)
        return pd.DataFrame(out)
    _check_system(system, source.system, "the branch")                                        # a branch
    out = []
    branches = source.all_branches()
    bar = tqdm(total=sum(len(b.points) for b in branches), desc="design outputs", unit="orbit",
               disable=not show_progress)
    for b in branches:
        for step, (orb, v) in enumerate(zip(b.points, b.values)):
            rec = {"branch": b.label, "step": step, b.param: float(v), "stable": bool(orb.stable)}
            rec.update(design_outputs(sensor_signal(system, orb, **skw)))
            out.append(rec)
            bar.update(1)
    bar.close()
    return pd.DataFrame(out)
