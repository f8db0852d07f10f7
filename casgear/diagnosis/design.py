"""The design engineer's outputs along a sweep or a continued branch (issue 21 item 6).

:func:`casgear.diagnosis.design_outputs` reads them from one sensor signal: the dynamic factor
of every mesh (``kv_<mesh>``: peak dynamic mesh force over the static one, the quantity ISO 6336
calls ``K_v``; ``kv_sp``/``kv_rp`` the largest over the planets), the fractions of the carrier
revolution each mesh spends separated (``separated_<mesh>``) and on the back flank
(``back_<mesh>``: rattle), and the dynamic transmission error in micrometres
(``dte_pp_um_<mesh>`` peak to peak, ``dte_max_um_<mesh>``), with the mesh frequency (Hz) and the
input (carrier) speed (rpm) of the model.  :func:`design_along` gives them for every point of

* a sweep (:class:`casgear.dynamics.SweepResult`): each point's attractor (its final state
  after the transient and the samples) is simulated on for ``revolutions`` whole carrier
  revolutions on the sweep's own RK4 map, one revolution (``z_r`` mesh cycles, started on a
  whole revolution) at a time.  Per revolution the outputs are those of the raw record (a
  revolution's time-synchronous average is the record itself); over several the peaks are the
  largest (``kv_*``, ``dte_*``) and the fractions the mean.  A periodic attractor gives the same
  values for any number of revolutions (each one repeats it); a chaotic one gives the peak of
  the window simulated, which grows with the window (the design value of a chaotic motion is a
  statistic, not a number: say how many revolutions).  A point that is not ``ok`` (diverged,
  failed) has no values (NaN);
* a continued branch (:class:`casgear.orbits.Branch`, with the branches switched to from it):
  each orbit's exact outputs (:func:`casgear.diagnosis.sensor_signal` of the orbit: no
  transient, one signal period).

The values are the healthy or faulty gearbox's according to the system given: the model the
sweep or the branch was computed on (checked by name)."""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from casgear.errors import InputError

__all__ = ["design_along"]


def _aggregate(rows: list[dict]) -> dict:
    """Design outputs of several revolutions of one attractor: peaks the largest, fractions the mean."""
    out = dict(rows[0])
    for k in out:
        vals = [r[k] for r in rows]
        if k.startswith(("separated_", "back_")):
            out[k] = float(np.mean(vals))
        elif k.startswith(("kv_", "dte_")):
            out[k] = float(np.max(vals))
    return out


def _attractor(system, x, cycle: int, p, revolutions: int, skw) -> dict:
    """:func:`design_outputs` of ``revolutions`` carrier revolutions simulated on from ``(x, cycle)``."""
    from casgear.diagnosis.maps import design_outputs
    from casgear.diagnosis.sensor import gear_set, sensor_signal
    from casgear.solve.simulation import simulate

    zr = int(gear_set(system)["teeth_ring"])
    rows = []
    for _ in range(revolutions):
        sol = simulate(system, p, x0=x, cycle0=cycle, transient=(-cycle) % zr, samples=zr, dense=True)
        if not sol.ok:
            return {}
        rows.append(design_outputs(sensor_signal(system, sol, **skw)))
        x, cycle = sol.x_final, int(sol.cycle_final)
    return _aggregate(rows)


def _check_system(system, name: str, what: str) -> None:
    from casgear.diagnosis.sensor import gear_set

    gear_set(system)                                    # an InputError for a system that is no planetary gearbox
    if name != system.name:
        raise InputError(f"system {system.name!r}: {what} was computed on {name!r}; give that model's System "
                         f"(build_planetary of the same model file and overrides)")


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
        ``j``, the swept parameters, ``status``, ``label``, then the design outputs;
        ``revolutions``).  A branch: one row per orbit (``branch``, ``step``, the parameter,
        ``stable``, then the design outputs).

    Raises
    ------
    InputError
        ``revolutions`` not an integer >= 1, a source of another kind, a sweep or branch of another
        model, a system without gear-set metadata.
    """
    import pandas as pd
    from tqdm.auto import tqdm

    from casgear.diagnosis.maps import design_outputs
    from casgear.diagnosis.sensor import sensor_signal

    if isinstance(revolutions, (bool, np.bool_)) or not isinstance(revolutions, (int, np.integer)) or revolutions < 1:
        raise InputError(f"revolutions = {revolutions!r} (carrier revolutions): must be an integer >= 1")
    skw = dict(sensor_kw or {})
    if hasattr(source, "points") and hasattr(source, "samples") and hasattr(source, "meta"):   # a sweep
        from casgear.diagnosis.sensor import gear_set

        gear_set(system)                                # an InputError for a system that is no planetary gearbox
        pts = source.points
        models = list(dict.fromkeys(pts["model"])) if len(pts) else []
        if system.name not in models:
            raise InputError(f"system {system.name!r}: the sweep holds the models {models}; give the System "
                             "of one of them (build_planetary of the same model file and overrides)")
        meta = source.meta if "sweep" in source.meta else source.meta["runs"][system.name]
        params = list(meta["sweep"]["params"])
        base = np.asarray(meta["sweep"]["base_p"], dtype=float)
        rows = pts[pts["model"] == system.name]
        keys = [c for c in ("model", "point", "direction", "i", "j", *params, "status", "label") if c in rows]
        xcols = [f"xf_{s}" for s in system.states]
        out = []
        for _, r in tqdm(rows.iterrows(), total=len(rows), desc="design outputs", unit="pt",
                         disable=not show_progress):
            rec = {k: r[k] for k in keys}
            x = r[xcols].to_numpy(dtype=float) if all(c in r for c in xcols) else None
            if r.get("status") == "ok" and x is not None and np.all(np.isfinite(x)):
                p = base.copy()
                for n in params:
                    p[system.param_index(n)] = float(r[n])
                rec.update(_attractor(system, x, int(r["cycle_final"]), p, int(revolutions), skw))
            rec["revolutions"] = int(revolutions)
            out.append(rec)
        return pd.DataFrame(out)
    if hasattr(source, "all_branches") and hasattr(source, "param"):                                # a branch
        _check_system(system, source.system.name, "the branch")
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
    # the same idea as sensor_signal's own check: name what is accepted
    if hasattr(source, "x_final") and hasattr(source, "cycle_final") and hasattr(source, "p"):
        raise InputError(f"source = {type(source).__name__}: one attractor; its design outputs are "
                         "design_outputs(sensor_signal(system, source))")
    raise InputError(f"source = {type(source).__name__}: must be a SweepResult (casgear.dynamics.sweep) or a "
                     "Branch (casgear.orbits.continuation)")
