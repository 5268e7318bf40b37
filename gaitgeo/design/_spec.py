"""Design studies from TOML specs: parsing with precise errors, running, and reports.

A spec names a study (`[study]`: the model and its scenarios), the design variables
with bounds (`[variables]`), constraints (`[constraints]`), the objective
(`[objective]`) and the optimiser (`[optimiser]`); see the shipped specs
(`gaitgeo/design/specs/*.toml`, [`example_specs`][]) and the README. Every key is
checked: an unknown key, variable, measure or method, a bound that excludes the start,
or an infeasible starting key state raises [`SpecError`][] naming the key and the
reason, before anything is written.
"""

import csv
import json
import math
import os
import tomllib
from dataclasses import dataclass, field
from typing import Any

import jax.numpy as jnp
import numpy as np
import optax

from .._effort import MEASURES
from .._io import atomic_write, write_csv
from .._trajectory import TIMINGS
from ._objective import PLANNERS, gait_effort
from ._optimise import DesignResult, _layout, _names, optimise
from ._studies import SWING_LEG_UNITS, LIPMStepDesign, SwingLegDesign


class SpecError(ValueError):
    """A design spec that cannot be run: the message names the key and the reason."""


#: Study name -> (constructor, its keyword arguments with types, variable units).
_STUDIES = {
    "swing-leg": (
        SwingLegDesign,
        {
            "step_lengths": list,
            "durations": list,
            "hip_height": float,
            "clearance": list,
            "foot_angle": list,
            "forward_offset": float,
        },
        SWING_LEG_UNITS,
    ),
    "lipm-step": (
        LIPMStepDesign,
        {
            "speeds": list,
            "com_height": float,
            "step_length": float,
            "mass": float,
            "gravity": float,
            "max_leg_length": float,
        },
        {"com_height": "m", "step_length": "m", "mass": "kg", "gravity": "m/s^2", "speed": "m/s"},
    ),
}
_SECTIONS = ("study", "variables", "constraints", "objective", "optimiser")
_OBJECTIVE_KEYS = ("measure", "planner", "method", "timing", "samples")
_OPTIMISER_KEYS = ("name", "learning_rate", "steps", "tol", "line_search")
_OPTIMISERS = ("lbfgs", "adam", "sgd")
_METHODS = ("default", "shooting", "energy")


@dataclass
class DesignSpec:
    """A parsed, validated spec (see the module docs)."""

    study_name: str
    study: Any
    params0: dict[str, Any]
    lower: dict[str, float]
    upper: dict[str, float]
    fixed_sum: list[tuple[str, ...]]
    measure: Any
    planner: str
    method_name: str
    timing: str
    samples: int
    optimiser_name: str
    learning_rate: float | None
    steps: int
    tol: float
    line_search: bool | None
    units: dict[str, str] = field(default_factory=dict)
    source: dict = field(default_factory=dict)

    def method(self, tight: bool = False):
        import gaitgeo

        if tight:
            # The independent check: adaptive diffrax integration (not the fixed-step
            # flow the study used) at tight tolerances.
            return gaitgeo.Shooting(steps=None, tol=1e-10, rtol=1e-11, atol=1e-11)
        return {
            "default": None,
            "shooting": gaitgeo.Shooting(),
            "energy": gaitgeo.EnergyMinimisation(),
        }[self.method_name]

    def objective(self, *, tight: bool = False):
        samples = 401 if tight else self.samples
        return gait_effort(
            self.study,
            measure=self.measure,
            planner=self.planner,
            method=self.method(tight),
            timing=self.timing,
            samples=samples,
        )

    def optimiser(self):
        if self.optimiser_name == "lbfgs":
            return None
        return {"adam": optax.adam, "sgd": optax.sgd}[self.optimiser_name](self.learning_rate)


def _check_keys(where: str, table: dict, allowed) -> None:
    for key in table:
        if key not in allowed:
            raise SpecError(f"{where}: unknown key {key!r}; valid keys: {', '.join(allowed)}.")


def _number(where: str, x) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise SpecError(f"{where}: expected a finite number, got {x!r}.")
    return float(x)


SPECS_DIR = os.path.join(os.path.dirname(__file__), "specs")


def example_specs() -> dict[str, str]:
    """The design specs that ship with gaitgeo: `{name: path}` (`swing_leg`, `lipm_step`)."""
    return {
        os.path.splitext(f)[0]: os.path.join(SPECS_DIR, f)
        for f in sorted(os.listdir(SPECS_DIR))
        if f.endswith(".toml")
    }


def load_spec(path: str | os.PathLike) -> DesignSpec:
    """Read and validate a TOML design spec; [`SpecError`][] on anything wrong.

    `path` is a file, or the name of a shipped spec (see [`example_specs`][]).
    """
    shipped = example_specs()
    if not os.path.exists(path) and str(path) in shipped:
        path = shipped[str(path)]
    try:
        with open(path, "rb") as f:
            raw = tomllib.load(f)
    except FileNotFoundError:
        raise SpecError(f"{path}: no such file.") from None
    except tomllib.TOMLDecodeError as e:
        raise SpecError(f"{path}: not valid TOML: {e}.") from None
    return parse_spec(raw)


def parse_spec(raw: dict) -> DesignSpec:
    """Validate a spec given as a dict (the parsed TOML)."""
    _check_keys("spec", raw, _SECTIONS)
    for section in _SECTIONS:
        if section in raw and not isinstance(raw[section], dict):
            raise SpecError(f"[{section}] must be a table.")
    study_t = dict(raw.get("study", {}))
    name = study_t.pop("name", None)
    if name not in _STUDIES:
        raise SpecError(f"study.name: expected one of {', '.join(_STUDIES)}, got {name!r}.")
    ctor, kwargs_types, units = _STUDIES[name]
    _check_keys("[study]", study_t, ("name", *kwargs_types))
    kwargs = {}
    for key, value in study_t.items():
        if kwargs_types[key] is list:
            if not isinstance(value, list) or not value:
                raise SpecError(f"study.{key}: expected a non-empty list of numbers.")
            kwargs[key] = [_number(f"study.{key}", v) for v in value]
        else:
            kwargs[key] = _number(f"study.{key}", value)
    try:
        study = ctor(**kwargs)
    except (ValueError, TypeError) as e:
        raise SpecError(f"[study]: {e}") from None
    # The LIPM study's per-scenario variable is `speed`.
    units = {**units, **{k: units.get(k, "") for k in study.defaults}}

    variables = raw.get("variables", {})
    if not variables:
        raise SpecError("[variables]: the spec has no design variables.")
    params0, lower, upper = {}, {}, {}
    for var, opts in variables.items():
        if var not in study.variables:
            raise SpecError(
                f"variables.{var}: unknown design variable for study {name!r}; valid: "
                f"{', '.join(study.variables)}."
            )
        if not isinstance(opts, dict):
            raise SpecError(f"variables.{var}: expected a table {{start, lower, upper}}.")
        _check_keys(f"variables.{var}", opts, ("start", "lower", "upper"))
        default = np.asarray(study.defaults[var])
        if "start" in opts:
            start = opts["start"]
            start = [start] if not isinstance(start, list) else start
            start = np.asarray([_number(f"variables.{var}.start", v) for v in start])
            if default.ndim == 0:
                if start.size != 1:
                    raise SpecError(f"variables.{var}.start: expected one number.")
                start = start.reshape(())
            elif start.shape != default.shape:
                raise SpecError(
                    f"variables.{var}.start: expected {default.size} values, got {start.size}."
                )
        else:
            start = default
        params0[var] = jnp.asarray(start, dtype=float)
        for key, store in (("lower", lower), ("upper", upper)):
            if key in opts:
                store[var] = _number(f"variables.{var}.{key}", opts[key])
        lo, hi = lower.get(var, -math.inf), upper.get(var, math.inf)
        if not lo <= hi:
            raise SpecError(f"variables.{var}: lower {lo:g} is above upper {hi:g}.")
        if np.any(start < lo) or np.any(start > hi):
            raise SpecError(
                f"variables.{var}: the start {np.asarray(start).tolist()} is outside its bounds "
                f"[{lo:g}, {hi:g}]."
            )

    cons = dict(raw.get("constraints", {}))
    _check_keys("[constraints]", cons, ("fixed_sum",))
    fixed_sum = []
    for k, group in enumerate(cons.get("fixed_sum", [])):
        group = [group] if isinstance(group, str) else group
        if not isinstance(group, list) or not all(isinstance(g, str) for g in group):
            raise SpecError(f"constraints.fixed_sum[{k}]: expected a list of variable names.")
        for g in group:
            if g not in params0:
                raise SpecError(
                    f"constraints.fixed_sum[{k}]: {g!r} is not one of the design variables "
                    f"({', '.join(params0)})."
                )
        size = sum(int(np.asarray(params0[g]).size) for g in group)
        if size < 2:
            raise SpecError(
                f"constraints.fixed_sum[{k}]: a sum over {group} fixes the variable; leave it "
                "out of [variables] instead."
            )
        fixed_sum.append(tuple(group))
    flat = [g for group in fixed_sum for g in group]
    if len(flat) != len(set(flat)):
        raise SpecError("constraints.fixed_sum: a variable appears in two groups.")

    obj = dict(raw.get("objective", {}))
    _check_keys("[objective]", obj, _OBJECTIVE_KEYS)
    measure = obj.get("measure", "copper_loss")
    names = (
        [measure]
        if isinstance(measure, str)
        else list(measure)
        if isinstance(measure, dict)
        else None
    )
    if names is None:
        raise SpecError("objective.measure: expected a measure name or a table {name = weight}.")
    for m in names:
        if m not in MEASURES:
            raise SpecError(
                f"objective.measure: unknown effort measure {m!r}; valid: {', '.join(MEASURES)}."
            )
    if isinstance(measure, dict):
        measure = {m: _number(f"objective.measure.{m}", w) for m, w in measure.items()}
    planner = obj.get("planner", "geodesic")
    if planner not in PLANNERS:
        raise SpecError(
            f"objective.planner: expected one of {', '.join(PLANNERS)}, got {planner!r}."
        )
    method_name = obj.get("method", "shooting")
    if method_name not in _METHODS:
        raise SpecError(
            f"objective.method: expected one of {', '.join(_METHODS)}, got {method_name!r}."
        )
    timing = obj.get("timing", "uniform")
    if timing not in TIMINGS:
        raise SpecError(f"objective.timing: expected one of {', '.join(TIMINGS)}, got {timing!r}.")
    samples = obj.get("samples", 101)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 3:
        raise SpecError(f"objective.samples: expected an integer >= 3, got {samples!r}.")

    opt = dict(raw.get("optimiser", {}))
    _check_keys("[optimiser]", opt, _OPTIMISER_KEYS)
    opt_name = opt.get("name", "lbfgs")
    if opt_name not in _OPTIMISERS:
        raise SpecError(
            f"optimiser.name: expected one of {', '.join(_OPTIMISERS)}, got {opt_name!r}."
        )
    lr = opt.get("learning_rate")
    if opt_name != "lbfgs":
        if lr is None:
            raise SpecError(f"optimiser.learning_rate: required for {opt_name!r}.")
        lr = _number("optimiser.learning_rate", lr)
        if lr <= 0:
            raise SpecError("optimiser.learning_rate: must be positive.")
    elif lr is not None:
        raise SpecError(
            "optimiser.learning_rate: L-BFGS takes no learning rate (it has a line search)."
        )
    steps = opt.get("steps", 100)
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise SpecError(f"optimiser.steps: expected a non-negative integer, got {steps!r}.")
    tol = _number("optimiser.tol", opt.get("tol", 1e-6))
    if tol <= 0:
        raise SpecError("optimiser.tol: must be positive.")
    line_search = opt.get("line_search")
    if line_search is not None and not isinstance(line_search, bool):
        raise SpecError(f"optimiser.line_search: expected true or false, got {line_search!r}.")

    spec = DesignSpec(
        name,
        study,
        params0,
        lower,
        upper,
        fixed_sum,
        measure,
        planner,
        method_name,
        timing,
        samples,
        opt_name,
        lr,
        steps,
        tol,
        line_search,
        units,
        raw,
    )
    _check_reachable(spec)
    return spec


def _check_reachable(spec: DesignSpec) -> None:
    """The starting key states must exist (inverse kinematics in reach)."""
    _, scen = spec.study(spec.params0)
    ok = np.all(np.isfinite(np.asarray(scen.qa)), axis=1) & np.all(
        np.isfinite(np.asarray(scen.qb)), axis=1
    )
    ok &= np.asarray(scen.duration) > 0
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise SpecError(
            f"[variables]/[study]: the starting design has {int((~ok).sum())} infeasible "
            f"scenario(s); the first is scenario {i}, whose key states are out of reach of "
            f"the leg (or whose duration is not positive): {_describe_scenario(spec, i)}."
        )


def _describe_scenario(spec: DesignSpec, i: int) -> str:
    d = {**spec.study.defaults, **spec.params0}
    if spec.study_name == "swing-leg":
        s, t = np.meshgrid(np.asarray(d["step_lengths"]), np.asarray(d["durations"]), indexing="ij")
        return f"step length {s.ravel()[i]:g} m, duration {t.ravel()[i]:g} s"
    return f"speed {np.asarray(d['speed'])[i]:g} m/s"


# -- running and reporting -------------------------------------------------------------


def _flat_names(params) -> list[str]:
    """Column names of the flat variables, in the optimiser's (pytree) order."""
    return _names(params, _layout(params))


def write_history(path: str, history: dict, names: list[str]) -> None:
    cols = {
        "iteration": np.arange(len(history["value"]), dtype=float),
        "objective": np.asarray(history["value"], float),
        "projected_gradient": np.asarray(history["projected_gradient"], float),
        "step": np.asarray(history["step"], float),
        "trials": np.asarray(history["trials"], float),
    }
    x = np.asarray(history["x"], float).reshape(len(history["value"]), -1)
    for j, n in enumerate(names):
        cols[n] = x[:, j]
    write_csv(path, cols)


def read_history(path: str) -> dict[str, np.ndarray]:
    """`history.csv` as columns (for tests and notebooks)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.asarray([float(r[k]) for r in rows]) for k in rows[0]} if rows else {}


def run_spec(spec: DesignSpec, out: str, *, resume: bool = False, progress: bool = True):
    """Run a spec into the folder `out`.

    Writes `history.csv` after every step (and a checkpoint, so that `resume=True`
    continues a killed run from its last completed step), then, when the optimiser
    stops: `best.json`, `before_after.md` and `.csv` (every effort measure of the
    initial and the optimised design, re-solved at tight tolerance) and
    `convergence.png` (if matplotlib is installed). Returns the
    [`DesignResult`][] and the before/after table.
    """
    os.makedirs(out, exist_ok=True)
    checkpoint = os.path.join(out, "checkpoint.npz")
    history_csv = os.path.join(out, "history.csv")
    names = _flat_names(spec.params0)
    objective = spec.objective()

    def on_step(k, row):
        hist["value"].append(row["value"])
        for key in ("projected_gradient", "step", "trials", "x"):
            hist[key].append(row[key])
        write_history(history_csv, hist, names)

    hist = {"value": [], "projected_gradient": [], "step": [], "trials": [], "x": []}
    if resume and os.path.exists(checkpoint):
        with np.load(checkpoint) as f:
            for key in hist:
                hist[key] = list(f[f"history_{key}"])
    result = optimise(
        objective,
        spec.params0,
        optimiser=spec.optimiser(),
        lower=spec.lower or None,
        upper=spec.upper or None,
        fixed_sum=spec.fixed_sum,
        steps=spec.steps,
        tol=spec.tol,
        line_search=spec.line_search,
        progress=progress,
        checkpoint=checkpoint,
        resume=resume,
        callback=on_step,
    )
    write_history(history_csv, result.history, names)
    table = before_after(
        spec, spec.params0, result.params, values=(result.history["value"][0], result.value)
    )
    _write_report(out, spec, result, table, names)
    return result, table


def before_after(spec: DesignSpec, params0, params, values=None) -> list[dict]:
    """Every effort measure (mean over the scenarios, as the objective) for two designs,
    re-solved with an independent tight-tolerance solver and 401 samples, beside the
    objective as the study computed it (`values`: those two numbers if known, e.g.
    from the optimiser's history; computed otherwise)."""
    tight = spec.objective(tight=True)
    rows = []
    ev0, ev1 = tight.evaluate(params0), tight.evaluate(params)
    for name, (unit, desc) in MEASURES.items():
        a = float(np.mean(np.asarray(ev0.measures[name])))
        b = float(np.mean(np.asarray(ev1.measures[name])))
        rows.append(
            {
                "measure": name,
                "unit": unit,
                "initial": a,
                "optimised": b,
                "ratio": b / a if a != 0 else math.nan,
                "description": desc,
            }
        )
    rows.append(
        {
            "measure": "objective (tight re-solve)",
            "unit": "",
            "initial": float(ev0.value),
            "optimised": float(ev1.value),
            "ratio": float(ev1.value) / float(ev0.value),
            "description": "the study's objective, re-solved at tight tolerance",
        }
    )
    if values is None:
        study_obj = spec.objective()
        values = (study_obj(params0), study_obj(params))
    v0, v1 = float(values[0]), float(values[1])
    rows.append(
        {
            "measure": "objective (as optimised)",
            "unit": "",
            "initial": v0,
            "optimised": v1,
            "ratio": v1 / v0,
            "description": "the objective with the study's own solver",
        }
    )
    rows.append(
        {
            "measure": "all scenarios solved",
            "unit": "",
            "initial": float(np.all(ev0.success)),
            "optimised": float(np.all(ev1.success)),
            "ratio": math.nan,
            "description": "1 if every scenario's tight re-solve succeeded",
        }
    )
    return rows


def _write_report(out, spec, result: DesignResult, table, names):
    best = {
        "study": spec.study_name,
        "converged": result.converged,
        "message": result.message,
        "iterations": result.iterations,
        "objective": result.value,
        "projected_gradient": result.projected_gradient,
        "params": {k: np.asarray(v).tolist() for k, v in result.params.items()},
        "start": {k: np.asarray(v).tolist() for k, v in spec.params0.items()},
        "grad": {k: np.asarray(v).tolist() for k, v in result.grad.items()},
        "units": {k: spec.units.get(k, "") for k in result.params},
    }
    atomic_write(
        os.path.join(out, "best.json"),
        lambda tmp: open(tmp, "w").write(json.dumps(best, indent=2) + "\n"),
    )
    cols = ("measure", "unit", "initial", "optimised", "ratio")

    def write_table_csv(tmp):
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for r in table:
                w.writerow([r[c] if isinstance(r[c], str) else repr(r[c]) for c in cols])

    atomic_write(os.path.join(out, "before_after.csv"), write_table_csv)
    atomic_write(
        os.path.join(out, "before_after.md"),
        lambda tmp: open(tmp, "w").write(before_after_markdown(spec, result, table)),
    )
    from .._plots import design_convergence

    try:
        design_convergence(os.path.join(out, "convergence.png"), result.history)
    except ImportError:  # pragma: no cover - matplotlib is optional
        pass


def before_after_markdown(spec, result: DesignResult, table) -> str:
    lines = [
        f"# Design study: {spec.study_name}",
        "",
        f"{'Converged' if result.converged else 'Not converged'} after {result.iterations} "
        f"steps ({result.message}).",
        "",
        "| variable | start | optimised | unit |",
        "|---|---|---|---|",
    ]
    for k, v in result.params.items():
        lines.append(f"| {k} | {_fmt(spec.params0[k])} | {_fmt(v)} | {spec.units.get(k, '')} |")
    lines += [
        "",
        "Effort measures, mean over the scenarios, re-solved with an independent "
        "tight-tolerance solver (adaptive diffrax shooting, tol 1e-10, 401 samples):",
        "",
        "| measure | unit | initial | optimised | optimised / initial |",
        "|---|---|---|---|---|",
    ]
    for r in table:
        ratio = "" if math.isnan(r["ratio"]) else f"{r['ratio']:.4f}"
        a, b = f"{r['initial']:.6g}", f"{r['optimised']:.6g}"
        lines.append(f"| {r['measure']} | {r['unit']} | {a} | {b} | {ratio} |")
    return "\n".join(lines) + "\n"


def _fmt(x) -> str:
    x = np.asarray(x)
    if x.ndim == 0:
        return f"{float(x):.6g}"
    return "[" + ", ".join(f"{float(v):.4g}" for v in x.ravel()) + "]"
