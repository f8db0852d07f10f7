"""Options several commands share, parsed and checked in one place.

* parameter names and their aliases (:func:`param_name`), ``--fix NAME=VALUE``
  (:func:`parse_fixes`), ``--seed simulate|static|SWEEP_DIR:ROW``
  (:func:`parse_seed`), ``--mean-stiffness`` (:func:`add_stiffness_arg`,
  :func:`tvms_from_args`);
* sizes: :func:`check_size` bounds a count by the memory it would need
  (named, with the reason, before any work starts);
* texts that depend on the model at hand: :func:`section_text` (what
  "the fault section" is for this gear set), :func:`speed_text` (Omega in
  mesh Hz and input rpm);
* what to try when no periodic orbit is found (:func:`orbit_advice`: it
  changes with what was tried).

Only the standard library and casgear's light modules are imported here
(``--help`` and input errors stay fast); the command modules import this
one, never each other.
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from casgear.errors import InputError

__all__ = ["ALIASES", "canonical", "param_name", "parse_fixes", "parse_seed", "add_stiffness_arg", "tvms_from_args",
           "check_size", "memory_budget", "section_text", "speed_text", "speed_number", "FAULT_PERIOD_RULE",
           "orbit_advice", "strip_generic_advice"]

#: Friendly aliases of System parameter names.
ALIASES = {"b": "backlash", "Omega": "omega", "Om": "omega", "zeta": "zeta_sp", "e": "ste"}

#: The fault (excitation) period in words, for help texts that cannot know the model.
FAULT_PERIOD_RULE = ("the chipped gear's tooth count of mesh periods: z_s for a chipped sun tooth, z_p for a "
                     "chipped planet tooth, 1 when healthy")


def canonical(name: str) -> str:
    """A parameter name with its alias resolved, for comparisons before the model is built."""
    return ALIASES.get(name, name).lower()


def param_name(name: str, system, opt: str = "--param") -> str:
    """The System parameter ``name`` means (exact, alias or case-insensitive).

    Raises
    ------
    InputError
        Not a parameter of the system (lists them).
    """
    if name in system.params:
        return name
    alias = ALIASES.get(name) or next((q for q in system.params if q.lower() == name.lower()), None)
    if alias in system.params:
        return alias
    raise InputError(f"{opt} {name!r}: not a parameter of {system.name!r}; parameters: {', '.join(system.params)}")


def parse_fixes(items, system) -> dict[str, float]:
    """``--fix NAME=VALUE`` (repeatable) as ``{parameter: value}``.

    Raises
    ------
    InputError
        Not NAME=VALUE, a value that is not a finite number, an unknown
        parameter, or one parameter fixed twice with two values.
    """
    out: dict[str, float] = {}
    for it in items:
        if "=" not in it:
            raise InputError(f"--fix {it!r}: must be NAME=VALUE, e.g. --fix backlash=2")
        k, v = it.split("=", 1)
        try:
            val = float(v)
        except ValueError:
            raise InputError(f"--fix {it!r}: the value {v!r} is not a number") from None
        if not math.isfinite(val):
            raise InputError(f"--fix {it!r}: the value must be a finite number")
        try:
            name = param_name(k.strip(), system, "--fix")
        except InputError:  # the whole item in the message, as the other checks here
            raise InputError(f"--fix {it!r}: {k.strip()!r} is not a parameter of {system.name!r}; parameters: "
                             f"{', '.join(system.params)}") from None
        if name in out and out[name] != val:
            raise InputError(f"--fix {it!r}: {name} is already fixed at {out[name]:g}; give it once")
        out[name] = val
    return out


def parse_seed(text: str):
    """``--seed``: ``("simulate", None, None)``, ``("static", None, None)`` or
    ``("sweep", SWEEP_DIR, ROW)``."""
    if text in ("simulate", "static"):
        return text, None, None
    if ":" not in text:
        raise InputError(f"--seed {text!r}: must be 'simulate', 'static' or SWEEP_DIR:ROW (e.g. results/omega:12)")
    d, row = text.rsplit(":", 1)
    try:
        r = int(row)
    except ValueError:
        raise InputError(f"--seed {text!r}: ROW {row!r} is not an integer (SWEEP_DIR:ROW)") from None
    if not Path(d).is_dir():
        raise InputError(f"--seed {text!r}: {d} is not a directory (give the --out of a casgear sweep)")
    return "sweep", d, r


def add_stiffness_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mean-stiffness", nargs=2, type=float, metavar=("K_SP", "K_RP"), default=None,
                   help="use constant mesh stiffness (N/m) for the sun-planet and ring-planet meshes instead of "
                        "the potential-energy-method TVMS")


def tvms_from_args(spec, args):
    """The stiffness provider: constant stiffness from ``--mean-stiffness`` or None (the PEM TVMS)."""
    if getattr(args, "mean_stiffness", None):
        from casgear.model.planetary import AnalyticTVMS

        ksp, krp = args.mean_stiffness
        for opt, v in (("K_SP", ksp), ("K_RP", krp)):
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"--mean-stiffness {opt} = {v:g} (N/m): must be > 0")
        return AnalyticTVMS(int(spec.get("planets.count")), ksp, krp)
    return None


def memory_budget() -> int:
    """Bytes a command may plan to hold at once: half the machine's memory
    (``CASGEAR_MAX_MEMORY_MB`` overrides it; 4 GB where the size is unknown)."""
    env = os.environ.get("CASGEAR_MAX_MEMORY_MB")
    if env:
        try:
            return int(float(env) * 1e6)
        except ValueError:
            raise InputError(f"CASGEAR_MAX_MEMORY_MB = {env!r}: must be a number of megabytes") from None
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2)
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not Linux
        return 4 * 10 ** 9


def _bytes(n: float) -> str:
    for unit, f in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= f:
            return f"{n / f:.4g} {unit}"
    return f"{n:.0f} B"


def check_size(opt: str, value: int, *, unit: str, bytes_each: float, what: str, fixed: float = 0.0,
               budget: int | None = None) -> None:
    """Refuse a size whose data would not fit: ``value * bytes_each + fixed``
    bytes against :func:`memory_budget`.

    Parameters
    ----------
    opt : str
        The option (``--samples``), named in the message.
    value : int
        Its value.
    unit : str
        What it counts (``"section periods"``).
    bytes_each : float
        Bytes held per unit.
    what : str
        What is held (``"the kept trajectory, 256 steps x 26 columns x 8 B per period"``).

    Raises
    ------
    InputError
        One line: the option, the value, the memory it would need, the
        budget, the largest value that fits.
    """
    budget = memory_budget() if budget is None else budget
    need = value * bytes_each + fixed
    if need > budget:
        fit = max(0, int((budget - fixed) // bytes_each)) if bytes_each > 0 else 0
        src = ("CASGEAR_MAX_MEMORY_MB" if os.environ.get("CASGEAR_MAX_MEMORY_MB") else
               "half the machine's memory; CASGEAR_MAX_MEMORY_MB sets it")
        raise InputError(f"{opt} = {value} ({unit}): would need {_bytes(need)} of memory for {what}, more than the "
                         f"{_bytes(budget)} allowed ({src}); at most {fit} fits")


def section_text(system) -> str:
    """What each Poincaré section of ``system`` samples, from its gear set:
    ``"mesh: every mesh period T; fault: every 25 T (chipped planet 1 tooth: fault period z_p = 25 mesh periods)"``."""
    from casgear.model.speeds import fault_period, speed_meta

    pc = int(system.period_cycles)
    if speed_meta(system) is None:
        return f"mesh: every base period T; fault: every excitation period, {pc} T"
    fp = fault_period(system)
    if fp.gear is None:
        return "mesh: every mesh period T; fault: the same (healthy, the excitation repeats every T)"
    return f"mesh: every mesh period T; fault: every {pc} T ({fp.text()})"


def speed_text(system, omega: float) -> str:
    """``"2930 Hz mesh, 2476 rpm input"`` for a gearbox (``""`` for a System without gear-set metadata)."""
    from casgear.model.speeds import operating_speeds, speed_meta

    if speed_meta(system) is None:
        return ""
    sp = operating_speeds(system, omega)
    return f"{speed_number(sp.mesh_hz)} Hz mesh, {speed_number(sp.carrier_rpm)} rpm input"


def speed_number(v) -> str:
    """A speed or frequency as an engineer writes it: ``10733`` (not ``1.073e+04``), ``466.7``, ``0.5``."""
    v = float(v)
    return f"{v:.0f}" if abs(v) >= 1000 else f"{v:.4g}"


#: The orbit layer's one-size advice, replaced by :func:`orbit_advice` in the CLI.
_GENERIC_ADVICE = ("; try another x0 or multiple shooting", " try another x0 or multiple shooting")

_METHOD_HINT = {
    "shooting": "--method shooting (one segment: the sweeps' own map)",
    "multiple-shooting": "--method multiple-shooting (one segment per mesh period: for long or unstable orbits)",
    "collocation": "--method collocation (the ODE's own orbit, segmented at the contact changes)",
}


def strip_generic_advice(message: str) -> str:
    """The orbit layer's status message without its generic "try another x0 or
    multiple shooting" (the CLI says what to try from what it tried)."""
    for g in _GENERIC_ADVICE:
        message = message.replace(g, "")
    return message


def orbit_advice(*, method: str, seed: str, transient: int, periods: int, omega: float | None = None,
                 simulated_period: int | None = None, period_cycles: int = 1, param: str = "omega") -> str:
    """What was tried and what to try next when no periodic orbit was found.

    Parameters
    ----------
    method : {"shooting", "multiple-shooting", "collocation"}
        The method that failed; the advice names the others.
    seed : str
        ``simulate``, ``static`` or ``SWEEP_DIR:ROW`` (as given).
    transient : int
        Mesh periods of the seeding simulation (``seed == "simulate"``).
    periods : int
        Mesh periods of the orbit sought.
    omega : float, optional
        The parameter value (for the "nearby value" advice).
    simulated_period : int, optional
        The least period (in mesh periods) of the simulated motion, 0 when
        it did not repeat within the samples, None when not measured.  A
        motion that repeats after another number of periods than the one
        asked for, or never, is the most common reason.
    period_cycles : int
        The model's excitation period (mesh periods): the multiple any
        ``--periods`` must be.
    param : str
        The parameter's name in the texts.

    Returns
    -------
    str
        ``"tried: ...; try: ..."`` (one line).
    """
    seed_txt = (f"a simulated guess ({transient} transient mesh periods)" if seed == "simulate" else
                "the static deflection" if seed == "static" else f"the sweep point {seed}")
    tried = f"tried: {method} from {seed_txt}, a period-{periods} orbit"
    todo = []
    if simulated_period is not None and simulated_period != periods:
        if simulated_period == 0:
            todo.append("the simulated motion does not repeat (quasi-periodic or chaotic here?): an unstable "
                        "period-k orbit may still exist; seed it from a nearby stable one with casgear continue")
        elif simulated_period % period_cycles == 0:
            todo.append(f"the simulated motion repeats after {simulated_period} mesh periods: --periods "
                        f"{simulated_period}")
        else:
            k = simulated_period * period_cycles // math.gcd(simulated_period, period_cycles)
            todo.append(f"the simulated motion repeats after {simulated_period} mesh periods: --periods {k}")
    todo += [h for m, h in _METHOD_HINT.items() if m != method]
    if seed == "simulate":
        todo.append(f"--transient {max(4 * transient, 2000)} (the motion may not have settled)")
        todo.append("--seed static (near the static deflection: low speed, light load)")
    elif seed == "static":
        todo.append("--seed simulate (start from the attractor a simulation reaches)")
    else:
        todo.append("--seed simulate")
    if seed in ("simulate", "static"):
        todo.append("--seed SWEEP_DIR:ROW (a casgear sweep's point at this operating point)")
    if omega is not None and math.isfinite(omega):
        lo, hi = omega * 0.95, omega * 1.05
        todo.append(f"find the orbit at a nearby {param} ({lo:.4g} or {hi:.4g}) and continue it across "
                    f"{param} = {omega:.4g} (casgear continue --start {hi:.4g} --range {lo:.4g} {hi:.4g})")
    return tried + "; try: " + "; ".join(todo)
