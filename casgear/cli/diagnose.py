"""``casgear diagnose``: what a sensor on the ring sees, its condition
indicators, and where a chipped sun tooth can be detected.

One operating point (``--omega``, ``--backlash``) writes into ``--out DIR``
(each file atomically)::

    signal.csv       the time-synchronous average over one carrier revolution
                     (healthy and faulty): carrier angle, time, signal, the
                     planet-pass windows, every mesh force (N)
    spectrum.csv     its order spectrum: order, Hz, k f_m + n f_c label,
                     healthy and faulty amplitudes
    indicators.csv   RMS, crest, kurtosis, FM0, FM4, NA4, M6A, M8A, ER, SLF:
                     healthy, faulty, relative change, definition, source
    design.csv       dynamic factor K_v, separation and back-flank fractions,
                     DTE (um) of every mesh, healthy and faulty
    signal.png       the two signals over the revolution
    spectrum.png     the two order spectra with the mesh harmonics, the
                     planet-pass sidebands and the chip's order marked
    diagnose.json    summary and provenance

A map (``--param omega|backlash --range START STOP N`` with ``--depths``) writes
``map.csv`` (one row per depth, Omega and indicator), ``points.csv`` (the
orbits and the design outputs), ``map.png`` (indicator change over chip depth
and Omega, detections and false alarms) and ``diagnose.json``.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from casgear.cli.main import add_model_args
from casgear.errors import InputError

EPILOG = """\
examples:
  casgear diagnose paper-health paper-fault --omega 0.5 --backlash 2 --out runs/diag05
  casgear diagnose paper-fault --omega 0.5 --accel --out runs/diag05a
  casgear diagnose paper-health paper-fault --param omega --range 0.3 1.6 40 --depths 0.25,0.5,1,1.5 --out runs/map
  casgear diagnose paper-health paper-fault --set planets.count=4 --omega 0.5 --out runs/diag4
  casgear diagnose paper-health paper-fault --omega 1.6 --param backlash --range 0 3 31 --out runs/bmap

MODEL is the healthy gearbox (a fault section in it is switched off);
MODEL_FAULT the one with the chipped sun tooth (default: MODEL itself, which
then must have one).  The healthy reference is the fault model at chip depth
0 on the same motion (an orbit of z_s mesh periods): zero depth is the
healthy tooth exactly.  Orbits are exact periodic responses (shooting on the
RK4 map), no transient and no noise in the signals.

Exit status: 0 done; 1 an orbit was not found at the single operating point
(recorded in diagnose.json); 2 bad input.
"""


def register(sub) -> None:
    p = sub.add_parser("diagnose", help="ring-sensor signal, order spectrum, condition indicators, detectability maps",
                       description=__doc__.split("\n\n")[0], epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_model_args(p)
    p.add_argument("fault_model", metavar="MODEL_FAULT", nargs="?", default=None,
                   help="model with the chipped sun tooth (default: MODEL)")
    g = p.add_argument_group("operating point")
    g.add_argument("--omega", type=float, metavar="W", help="dimensionless mesh frequency (default: the model's)")
    g.add_argument("--backlash", type=float, metavar="B", help="dimensionless backlash b (default: the model's)")
    g.add_argument("--depth", type=float, metavar="MM", default=None,
                   help="chip depth (mm) of the single point (default: the fault model's)")
    g.add_argument("--length", type=float, metavar="MM", default=None,
                   help="chip length (mm) along the face width (default: the fault model's)")
    g = p.add_argument_group("sensor")
    g.add_argument("--sensor", choices=("ring", "torque"), default="ring",
                   help="ring: transducer on the ring with planet-pass windows (default); torque: the ring's reaction")
    g.add_argument("--sensor-angle", type=float, default=0.0, metavar="DEG",
                   help="sensor position (deg) from planet 1's position at t = 0, in the carrier's sense (default 0)")
    g.add_argument("--window", type=float, default=None, metavar="DEG",
                   help="planet-pass (Hann) window half-width (deg, 0 < DEG <= 180; default 57.3 = 1 rad)")
    g.add_argument("--sun-gain", type=float, default=0.0, metavar="G",
                   help="path gain of the sun-mesh forces relative to the ring-mesh forces (default 0)")
    g.add_argument("--accel", action="store_true",
                   help="output in m/s^2 through a one-mode structure (--mode-hz, --mode-mass, --mode-zeta)")
    g.add_argument("--mode-hz", type=float, default=5000.0, metavar="HZ", help="structure's natural frequency (Hz)")
    g.add_argument("--mode-mass", type=float, default=2.0, metavar="KG", help="structure's modal mass (kg)")
    g.add_argument("--mode-zeta", type=float, default=0.05, metavar="Z", help="structure's damping ratio")
    g = p.add_argument_group("map")
    g.add_argument("--param", choices=("omega", "backlash"), default=None,
                   help="sweep this parameter (a detectability map; backlash: at --omega)")
    g.add_argument("--range", nargs=3, metavar=("START", "STOP", "N"), default=None,
                   help="START STOP N: N values from START to STOP, continued in this order")
    g.add_argument("--depths", default="0.5,1.0,1.5", metavar="MM,MM,...",
                   help="chip depths (mm) of the map (default 0.5,1.0,1.5)")
    g.add_argument("--threshold", type=float, default=0.1, metavar="X",
                   help="relative indicator change counted as a detection (default 0.1)")
    g.add_argument("--indicators", default=None, metavar="NAME,...", help="indicators of the map (default all)")
    g.add_argument("--cold-start", action="store_true",
                   help="where a branch is lost, also seek the orbit from the static state (more orbits, slower)")
    g = p.add_argument_group("output")
    g.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    g.add_argument("--no-figures", action="store_true", help="tables and JSON only")
    g.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run)


def _finite(opt, v, *, lo=None, lo_open=False, hi=None, unit="-"):
    if v is None:
        return None
    ok = math.isfinite(v) and (lo is None or (v > lo if lo_open else v >= lo)) and (hi is None or v <= hi)
    if not ok:
        rng = "finite" if lo is None else f"{'>' if lo_open else '>='} {lo:g}"
        if hi is not None:
            rng += f" and <= {hi:g}"
        raise InputError(f"{opt} = {v} ({unit}): must be {rng}")
    return float(v)


def _floats(opt, text, unit):
    try:
        vals = [float(t) for t in str(text).split(",") if t.strip()]
    except ValueError:
        raise InputError(f"{opt} {text!r} ({unit}): must be numbers separated by commas, e.g. 0.5,1,1.5") from None
    if not vals:
        raise InputError(f"{opt} {text!r} ({unit}): give at least one value")
    for v in vals:
        _finite(opt, v, lo=0.0, unit=unit)
    return vals


def _sensor_kw(args):
    from casgear.diagnosis import PlanetPassWindow, Structure

    kw = {"sensor": args.sensor, "sensor_angle": math.radians(_finite("--sensor-angle", args.sensor_angle,
                                                                        unit="deg")),
          "sun_gain": _finite("--sun-gain", args.sun_gain, unit="-")}
    if args.window is not None:
        kw["window"] = PlanetPassWindow(math.radians(_finite("--window", args.window, lo=0.0, lo_open=True,
                                                             hi=180.0, unit="deg")))
    if args.accel:
        kw["structure"] = Structure(mass_kg=_finite("--mode-mass", args.mode_mass, lo=0.0, lo_open=True, unit="kg"),
                                    natural_hz=_finite("--mode-hz", args.mode_hz, lo=0.0, lo_open=True, unit="Hz"),
                                    damping_ratio=_finite("--mode-zeta", args.mode_zeta, lo=0.0, lo_open=True,
                                                          hi=1.0, unit="-"))
    return kw


def run(args) -> int:
    from casgear.cli.main import use_agg_backend

    # validate everything before anything is built or written
    _finite("--omega", args.omega, lo=0.0, lo_open=True)
    _finite("--backlash", args.backlash, lo=0.0)
    _finite("--depth", args.depth, lo=0.0, unit="mm")
    _finite("--length", args.length, lo=0.0, lo_open=True, unit="mm")
    _finite("--threshold", args.threshold, lo=0.0, lo_open=True)
    skw = _sensor_kw(args)
    if (args.param is None) != (args.range is None):
        raise InputError("--param and --range go together: --param omega --range START STOP N")
    if args.param == "omega" and args.omega is not None:
        raise InputError("--omega is the single operating point; a map sweeps it with --param omega --range ...")
    if args.param == "backlash" and args.backlash is not None:
        raise InputError("--backlash is the single operating point; a map sweeps it with --param backlash --range ...")
    rng = None
    if args.range is not None:
        try:
            a, b, n = float(args.range[0]), float(args.range[1]), int(args.range[2])
        except ValueError:
            raise InputError(f"--range {' '.join(args.range)}: must be START STOP N (two numbers and an integer)") \
                from None
        _finite("--range START", a, lo=0.0, lo_open=args.param == "omega")
        _finite("--range STOP", b, lo=0.0, lo_open=args.param == "omega")
        if n < 1:
            raise InputError(f"--range N = {n}: must be an integer >= 1")
        rng = (a, b, n)
    depths = _floats("--depths", args.depths, "mm")
    names = None
    if args.indicators is not None:
        from casgear.diagnosis import INDICATORS

        names = [t.strip() for t in args.indicators.split(",") if t.strip()]
        bad = [t for t in names if t not in INDICATORS]
        if bad or not names:
            raise InputError(f"--indicators {args.indicators!r}: unknown {bad}; allowed: {', '.join(INDICATORS)}")
    out = Path(args.out)
    if not args.no_figures:
        use_agg_backend()
    if rng is not None:
        return _run_map(args, rng, depths, names, skw, out)
    return _run_point(args, skw, out)


def _models(args):
    from casgear.spec import load_model

    fsrc = args.fault_model if args.fault_model is not None else args.model
    fspec = load_model(fsrc, args.overrides)
    if not fspec.has_fault:
        raise InputError(f"MODEL_FAULT {fsrc!r}: has no fault (fault.type = 'none'); give a model with a tip chip, "
                         "e.g. casgear diagnose paper-health paper-fault ...")
    return fsrc, fspec


def _provenance(args, extra):
    from casgear import __version__

    return {"command": {"argv": ["casgear", "diagnose", *sys.argv[2:]]
                        if sys.argv and sys.argv[0].endswith("casgear") else None,
                        "model": args.model, "fault_model": args.fault_model, "overrides": list(args.overrides)},
            "casgear_version": __version__, **extra}


def _run_point(args, skw, out: Path) -> int:
    import numpy as np
    import pandas as pd

    from casgear.diagnosis import (design_outputs, energy_outside, indicator_values, INDICATORS, order_spectrum,
                                   sensor_signal)
    from casgear.io import atomic_write, provenance, write_json
    from casgear.model import build_planetary
    from casgear.orbits import find_orbit
    from casgear.spec import load_model

    fsrc, fspec = _models(args)
    depth = float(fspec.values["fault"]["depth"]) * 1e3 if args.depth is None else args.depth
    extra = [] if args.length is None else [f"fault.length_mm={args.length}"]
    t0 = time.perf_counter()
    hsys = build_planetary(load_model(fsrc, list(args.overrides) + ["fault.depth_mm=0"] + extra))
    fsys = build_planetary(load_model(fsrc, list(args.overrides) + [f"fault.depth_mm={depth}"] + extra))
    over = {k: v for k, v in (("omega", args.omega), ("backlash", args.backlash)) if v is not None}
    p = fsys.p(over)
    k = int(fsys.period_cycles)
    orbs = {}
    for label, s in (("healthy", hsys), ("faulty", fsys)):
        orbs[label] = find_orbit(s, p, periods=k, estimate_accuracy=False)
        if not args.quiet:
            o = orbs[label]
            print(f"{label}: orbit of {k} mesh periods: {o.status.code}, "
                  f"{'stable' if o.ok and o.stable else 'unstable'}, max |mu| = {abs(o.max_multiplier):.3g}")
    out.mkdir(parents=True, exist_ok=True)
    summary = {"omega": float(p[fsys.param_index("omega")]), "backlash": float(p[fsys.param_index("backlash")]),
               "depth_mm": depth, "orbits": {lab: o.summary() for lab, o in orbs.items()}}
    if not all(o.ok for o in orbs.values()):
        write_json(out / "diagnose.json", _provenance(args, {"summary": summary, "provenance": provenance(fsys)}))
        bad = [lab for lab, o in orbs.items() if not o.ok]
        print(f"casgear: error: diagnose: no {' and no '.join(bad)} orbit at this point "
              f"({orbs[bad[0]].status.message}); recorded in {out / 'diagnose.json'}", file=sys.stderr)
        return 1
    sig = {lab: sensor_signal(s, orbs[lab], **skw) for lab, s in (("healthy", hsys), ("faulty", fsys))}
    spec_ = {lab: order_spectrum(v) for lab, v in sig.items()}
    ind = {lab: indicator_values(v) for lab, v in sig.items()}
    des = {lab: design_outputs(v) for lab, v in sig.items()}
    unit = sig["faulty"].unit

    frames = []
    for lab, v in sig.items():
        df = v.frame()
        df.insert(0, "motion", lab)
        frames.append(df)
    fr = spec_["faulty"].frame()
    sp_df = fr.rename(columns={f"amplitude_{unit}": f"faulty_{unit}"}).drop(columns=["phase_rad"])
    sp_df.insert(len(sp_df.columns) - 1, f"healthy_{unit}", spec_["healthy"].amplitude)
    rows = []
    for n, (sig_kind, definition, source) in INDICATORS.items():
        h, f = ind["healthy"][n], ind["faulty"][n]
        rows.append({"indicator": n, "healthy": h, "faulty": f,
                     "change": (f - h) / abs(h) if np.isfinite(h) and h != 0 else float("nan"),
                     "unit": unit if n == "rms" else "-", "signal": sig_kind, "definition": definition,
                     "source": source})
    ind_df = pd.DataFrame(rows)
    des_df = pd.DataFrame([{"quantity": q, "healthy": des["healthy"].get(q, float("nan")), "faulty": val}
                           for q, val in des["faulty"].items()])
    files = [atomic_write(out / "signal.csv", lambda t: pd.concat(frames).to_csv(t, index=False)).name,
             atomic_write(out / "spectrum.csv", lambda t: sp_df.to_csv(t, index=False)).name,
             atomic_write(out / "indicators.csv", lambda t: ind_df.to_csv(t, index=False)).name,
             atomic_write(out / "design.csv", lambda t: des_df.to_csv(t, index=False)).name]
    summary.update({"unit": unit, "sensor": sig["faulty"].settings, "mesh_hz": sig["faulty"].mesh_hz,
                    "carrier_rpm": 60 * sig["faulty"].carrier_hz,
                    "energy_outside_sideband_rule": {lab: energy_outside(s) for lab, s in spec_.items()},
                    "indicators": ind, "design": des, "seconds": time.perf_counter() - t0})
    if not args.no_figures:
        files.append(_signal_figure(sig, out / "signal.png").name)
        files.append(_spectrum_figure(spec_, sig["faulty"], out / "spectrum.png").name)
    files.append(write_json(out / "diagnose.json",
                            _provenance(args, {"summary": summary, "provenance": provenance(fsys)})).name)
    if not args.quiet:
        print(f"Omega = {summary['omega']:g} ({summary['mesh_hz']:.1f} Hz mesh, {summary['carrier_rpm']:.0f} rpm "
              f"carrier), b = {summary['backlash']:g}, chip depth {depth:g} mm; sensor {args.sensor}, signal in {unit}")
        print(ind_df[["indicator", "healthy", "faulty", "change"]].to_string(index=False,
                                                                            float_format=lambda v: f"{v:.5g}"))
    print(f"files in {out}: {', '.join(files)}")
    return 0


def _run_map(args, rng, depths, names, skw, out: Path) -> int:
    import numpy as np
    import pandas as pd

    from casgear.diagnosis import detectability_map
    from casgear.io import atomic_write, write_json

    fsrc, _ = _models(args)
    vals = np.linspace(rng[0], rng[1], rng[2])
    omega, backlash = (vals, args.backlash) if args.param == "omega" else (args.omega, vals)
    if omega is None:                                   # a b map at the model file's Omega
        from casgear.spec import load_model

        omega = float(load_model(fsrc, args.overrides).get("dynamics.omega"))
    m = detectability_map(args.model, fsrc, omega=omega, depths_mm=depths, backlash=backlash,
                          length_mm=args.length, threshold=args.threshold, indicators=names,
                          overrides=list(args.overrides), sensor_kw=skw, cold_start=args.cold_start,
                          show_progress=not args.quiet)
    out.mkdir(parents=True, exist_ok=True)
    files = [atomic_write(out / "map.csv", lambda t: m.table.to_csv(t, index=False)).name,
             atomic_write(out / "points.csv", lambda t: m.points.to_csv(t, index=False)).name]
    if not args.no_figures:
        files.append(_map_figure(m, out / "map.png").name)
    t = m.table
    summ = {"settings": m.settings, "seconds": m.seconds, "points": int(len(m.points)),
            "detected_fraction": {n: float(g.detected.mean()) for n, g in t.groupby("indicator")},
            "false_alarm_fraction": {n: float(g.false_alarm.mean()) for n, g in t.groupby("indicator")}}
    files.append(write_json(out / "diagnose.json", _provenance(args, {"summary": summ})).name)
    if not args.quiet:
        print(f"map: {len(depths)} depths x {len(vals)} {args.param} values in {m.seconds:.1f} s")
        print(pd.DataFrame({"detected": summ["detected_fraction"],
                            "false alarm": summ["false_alarm_fraction"]}).to_string(float_format=lambda v: f"{v:.2f}"))
    print(f"files in {out}: {', '.join(files)}")
    return 0


# ---------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------

def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    from casgear.io import atomic_write

    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=130, format="png"))
    finally:
        plt.close(fig)


def _title(sig) -> str:
    return (f"Omega = {sig.omega:g}: mesh {sig.mesh_hz:.0f} Hz, carrier {60 * sig.carrier_hz:.0f} rpm; "
            f"{sig.n_planets} planets, z_r = {sig.teeth_ring}")


def _signal_figure(sig, path: Path) -> Path:
    import matplotlib.pyplot as plt
    import numpy as np

    h, f = sig["healthy"], sig["faulty"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 5.6), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    deg = np.degrees(f.angle)
    a1.plot(deg, f.values, lw=0.7, color="C3", label="chipped sun tooth")
    a1.plot(deg, h.values, lw=0.7, color="0.35", label="healthy (same motion)")
    a1.set_ylabel(f"ring sensor ({f.unit})")
    a1.set_title("Time-synchronous average over one carrier revolution\n" + _title(f), fontsize=10)
    a1.legend(loc="upper right", fontsize=8)
    for i, w in enumerate(f.windows):
        a2.plot(deg, w, lw=1.0, label=f"planet {i + 1}")
    a2.set_ylabel("window")
    a2.set_xlabel("carrier angle (deg) from planet 1's start position")
    a2.set_xlim(0, 360)
    a2.legend(loc="upper right", fontsize=7, ncol=f.n_planets)
    fig.tight_layout()
    return _save(fig, path)


def _spectrum_figure(spec, sig, path: Path) -> Path:
    import matplotlib.pyplot as plt
    import numpy as np

    from casgear.diagnosis import allowed_orders, energy_outside

    zr, n = sig.teeth_ring, sig.n_planets
    top = int(min(4 * zr + zr // 2, spec["faulty"].orders[-1]))
    peak = max(s.amplitude[1:top + 1].max() for s in spec.values())
    floor = peak * 1e-8
    fig, axes = plt.subplots(2, 1, figsize=(10.5, 6.4), sharex=True, sharey=True)
    for ax, lab in zip(axes, ("healthy", "faulty")):
        s = spec[lab]
        o = s.orders[1:top + 1]
        a = np.maximum(s.amplitude[1:top + 1], floor)
        ok = allowed_orders(o, n)
        ax.vlines(o[ok], floor, a[ok], color="C0", lw=1.0, label=f"k z_r + n = 0 (mod {n}): the sideband rule")
        ax.vlines(o[~ok], floor, a[~ok], color="C1", lw=1.0,
                  label=f"off the rule (energy fraction {energy_outside(s):.1e})")
        ax.set_yscale("log")
        ax.set_ylim(floor, 3 * peak)
        for k in range(1, top // zr + 1):
            ax.axvline(k * zr, color="0.5", lw=0.6, ls=":")
            ax.text(k * zr + 0.8, 1.2 * peak, f"{k} f_m" if k > 1 else "f_m", color="0.3", fontsize=8)
        ax.axvline(n * sig.fault_order, color="C3", lw=0.8, ls="--",
                   label=f"chipped tooth meets any planet: {n * sig.fault_order:g} orders")
        ax.set_ylabel(f"{lab}\namplitude ({sig.unit})")
        ax.legend(loc="lower right", fontsize=7, framealpha=0.9)
    axes[-1].set_xlim(0, top)
    axes[-1].set_xlabel(f"carrier order (x f_c = {sig.carrier_hz:.2f} Hz; mesh frequency f_m = order z_r = {zr})")
    axes[0].set_title("Order spectrum at the ring sensor (exact: TSA of periodic orbits)\n" + _title(sig), fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def _map_figure(m, path: Path) -> Path:
    import matplotlib.pyplot as plt
    import numpy as np

    t = m.table
    par = m.settings.get("param", "omega")
    avail = list(dict.fromkeys(t["indicator"]))
    pick = [n for n in ("fm4", "er", "na4", "m6a", "kurtosis", "fm0") if n in avail][:4] or avail[:4]
    pts = m.points
    om = np.sort(t[par].unique())
    dep = np.sort(t["depth_mm"].unique())
    g = pts.drop_duplicates("omega").set_index("omega")
    w0 = float(g.index[0])
    hz_per_omega = float(g["mesh_hz"].iloc[0] / w0)
    rpm_per_omega = float(g["carrier_rpm"].iloc[0] / w0)
    fig, axes = plt.subplots(len(pick), 1, figsize=(10, 2.3 * len(pick) + 2.4), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], pick):
        sub = t[t.indicator == name]
        C = sub.pivot(index="depth_mm", columns=par, values="change").loc[dep, om].to_numpy()
        D = sub.pivot(index="depth_mm", columns=par, values="detected").loc[dep, om].to_numpy().astype(bool)
        F = sub.drop_duplicates(par).set_index(par).loc[om, "false_alarm"].to_numpy().astype(bool)
        with np.errstate(divide="ignore", invalid="ignore"):
            L = np.log10(np.abs(C))
        y = np.arange(dep.size)
        im = ax.pcolormesh(om, y, np.ma.masked_invalid(L), shading="nearest", cmap="viridis", vmin=-3, vmax=1)
        yy, xx = np.nonzero(D)
        dw = 0.5 * (np.diff(om).min() if om.size > 1 else 0.05)
        for w in om[F]:
            ax.axvspan(w - dw, w + dw, facecolor="none", edgecolor="C3", hatch="///", lw=0.0)
        ax.plot(om[xx], y[yy], "o", ms=3.5, mfc="none", mec="w")
        ax.set_yticks(y, [f"{d:g}" for d in dep])
        ax.set_ylabel(f"{name}\nchip depth (mm)", fontsize=9)
        cb = fig.colorbar(im, ax=ax, pad=0.01)
        cb.set_label("log10 |change|", fontsize=8)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Line2D([], [], ls="none", marker="o", mfc="none", mec="k", label=f"detected: |change| >= {m.threshold:g}"),
               Patch(facecolor="none", edgecolor="C3", hatch="///",
                     label=f"false alarm: the healthy gearbox's own bifurcation changes it by >= {m.threshold:g}"),
               Patch(facecolor="w", edgecolor="0.5", label="white: no orbit of z_s mesh periods found (chaos, other period)")]
    fig.legend(handles=handles, loc="lower center", ncol=1, fontsize=8, frameon=False)
    if par == "omega":
        axes[-1, 0].set_xlabel("Omega = w_m / w_n")
        top = axes[0, 0].secondary_xaxis("top", functions=(lambda w: w * hz_per_omega, lambda f: f / hz_per_omega))
        top.set_xlabel("mesh frequency (Hz)", fontsize=8)
        bot = axes[-1, 0].secondary_xaxis(-0.45, functions=(lambda w: w * rpm_per_omega,
                                                             lambda r: r / rpm_per_omega))
        bot.set_xlabel("input (carrier) speed (rpm)", fontsize=8)
        fixed = f"b = {float(t['backlash'].iloc[0]):g}"
    else:
        axes[-1, 0].set_xlabel("backlash b = b_real / b_c (b_c = 10 um)")
        fixed = (f"Omega = {w0:g}: mesh {w0 * hz_per_omega:.0f} Hz, carrier {w0 * rpm_per_omega:.0f} rpm")
    fig.suptitle(f"Where the chipped sun tooth shows: relative indicator change over the healthy value on the same "
                 f"motion\n({fixed})", fontsize=10)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return _save(fig, path)
