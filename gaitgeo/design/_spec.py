"""Design studies from TOML specs, parsed with precise errors (running them: `_run.py`;
their reports: `_report.py`).

A spec names a study (`[study]`: the model and its scenarios), the design variables
with bounds (`[variables]`), constraints (`[constraints]`), the objective
(`[objective]`) and the optimiser (`[optimiser]`); see the shipped specs
(`gaitgeo/design/specs/*.toml`, [`example_specs`][]) and the README. Every key is
checked: an unknown key, variable, measure or method, a bound that excludes the start,
or an infeasible starting key state raises [`SpecError`][] naming the key and the
reason, before anything is written.
"""

import math
import os
import tomllib
from dataclasses import dataclass, field
from typing import Any

import jax.numpy as jnp
import numpy as np
import optax

from .._motion.measures import MEASURES
from .._motion.trajectory import TIMINGS
from .._solver import EnergyMinimisation, Shooting
from .._walking.effort import EFFORTS
from ._objective import PLANNERS, gait_effort
from ._studies import SWING_LEG_UNITS, URDF_LEG_UNITS, LIPMStepDesign, SwingLegDesign, URDFLegDesign
from ._walk import WALK_UNITS, WalkStudy, walk_study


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
    "urdf-leg": (
        URDFLegDesign,
        {
            "robot": str,
            "step_lengths": list,
            "step_heights": list,
            "durations": list,
            "crouch": float,
            "clearance": list,
            "forward_offset": float,
            "lateral": list,
            "turn": list,
        },
        URDF_LEG_UNITS,
    ),
    "walk": (
        walk_study,
        {"robot": str, "steps": float, "swing": str, "com": str, "speed": float},
        WALK_UNITS,
    ),
}
_SECTIONS = ("study", "variables", "constraints", "objective", "optimiser")
_OBJECTIVE_KEYS = ("measure", "planner", "method", "timing", "samples")
_OPTIMISER_KEYS = ("name", "learning_rate", "steps", "tol", "line_search")
_OPTIMISERS = ("lbfgs", "adam", "sgd")
_METHODS = ("default", "shooting", "energy")


@dataclass
class DesignSpec:
    """A parsed, validated spec (see the module docs). A walk study (`WalkStudy`) takes
    only `measure` from `[objective]`; its `planner` is the walk's swing planner and
    `method_name`, `timing` and `samples` are unused."""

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
        if tight:
            # The independent check: adaptive diffrax integration (not the fixed-step
            # flow the study used) at tight tolerances.
            return Shooting(steps=None, tol=1e-10, rtol=1e-11, atol=1e-11)
        return {
            "default": None,
            "shooting": Shooting(),
            "energy": EnergyMinimisation(),
        }[self.method_name]

    def objective(self, *, tight: bool = False):
        if isinstance(self.study, WalkStudy):  # checked by Pinocchio, not re-solved
            return self.study.objective(self.measure)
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
    """The design specs that ship with gaitgeo: `{name: path}` (`swing_leg`, `lipm_step`,
    `g1_gears`, `walk_g1`)."""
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
    """Validate a spec given as a dict (the parsed TOML): each table in turn, then
    whether the study's key states are reachable at the start."""
    _check_keys("spec", raw, _SECTIONS)
    for section in _SECTIONS:
        if section in raw and not isinstance(raw[section], dict):
            raise SpecError(f"[{section}] must be a table.")
    name, study, units = _parse_study(raw)
    params0, lower, upper = _parse_variables(raw, name, study)
    spec = DesignSpec(
        study_name=name,
        study=study,
        params0=params0,
        lower=lower,
        upper=upper,
        fixed_sum=_parse_constraints(raw, params0),
        **_parse_objective(raw, study),
        **_parse_optimiser(raw),
        units=units,
        source=raw,
    )
    _check_reachable(spec)
    return spec


def _parse_study(raw: dict):
    """`[study]`: the study's name, the study built from its options, and its units."""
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
        elif kwargs_types[key] is str:
            if not isinstance(value, str):
                raise SpecError(f"study.{key}: expected a string, got {value!r}.")
            kwargs[key] = value
        else:
            kwargs[key] = _number(f"study.{key}", value)
    try:
        study = ctor(**kwargs)
    except (ValueError, TypeError) as e:
        raise SpecError(f"[study]: {e}") from None
    units = {k: _unit(units, k) for k in study.defaults}
    return name, study, units


def _unit(units: dict[str, str], variable: str) -> str:
    """A variable's unit: its own entry, or its family's (`N3` -> `N`)."""
    return units.get(variable, units.get(variable.rstrip("0123456789"), ""))


def _parse_variables(raw: dict, name: str, study):
    """`[variables]`: the start, lower and upper bound of each design variable."""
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
    return params0, lower, upper


def _parse_constraints(raw: dict, params0) -> list[tuple[str, ...]]:
    """`[constraints]`: the fixed-sum groups."""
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
    return fixed_sum


def _parse_walk_objective(obj: dict, study: WalkStudy) -> dict:
    """A walk study's `[objective]`: its `measure`, one of `EFFORTS` (per metre)."""
    _check_keys("[objective] (a walk study)", obj, ("measure",))
    measure = obj.get("measure", "copper_loss")
    if measure not in EFFORTS:
        raise SpecError(
            f"objective.measure: a walk study minimises one of {', '.join(EFFORTS)} per "
            f"metre; got {measure!r}."
        )
    return {
        "measure": measure,
        "planner": study.swing,
        "method_name": "default",
        "timing": "uniform",
        "samples": 101,
    }


def _parse_objective(raw: dict, study) -> dict:
    """`[objective]`: measure, planner, method, timing and samples (`DesignSpec` fields)."""
    obj = dict(raw.get("objective", {}))
    if isinstance(study, WalkStudy):
        return _parse_walk_objective(obj, study)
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
    return {
        "measure": measure,
        "planner": planner,
        "method_name": method_name,
        "timing": timing,
        "samples": samples,
    }


def _parse_optimiser(raw: dict) -> dict:
    """`[optimiser]`: name, learning rate, steps, tolerance, line search."""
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
    return {
        "optimiser_name": opt_name,
        "learning_rate": lr,
        "steps": steps,
        "tol": tol,
        "line_search": line_search,
    }


def _check_reachable(spec: DesignSpec) -> None:
    """The starting key states must exist (inverse kinematics in reach). A walk study's
    are not solved here (a walk compiles in tens of seconds): its objective is
    infinite where the legs cannot reach, and the optimiser steps back from it."""
    if isinstance(spec.study, WalkStudy):
        return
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
            f"the leg (or whose duration is not positive): "
            f"{spec.study.describe_scenario(i, spec.params0)}."
        )


# -- running and reporting -------------------------------------------------------------
