"""Design objectives: an effort measure of planned gaits, averaged over scenarios."""

from collections.abc import Callable, Mapping
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu

from .. import optimal
from .._constraints.base import AbstractConstraint, as_constraints
from .._custom_types import Array
from .._motion.measures import MEASURES, compiled_effort
from .._motion.trajectory import TIMINGS, CubicSpline, GeodesicTrajectory, MinimumJerk
from .._solve import compiled_solve
from .._solver.base import AbstractGeodesicSolver
from .._solver.constrained import ConstrainedEnergy
from .._trace import count_trace, strong_types
from ..models._motor import ActuatedModel, MotorModel

PLANNERS = ("geodesic", "cubic", "minimum-jerk", "least-effort")


class Scenarios(eqx.Module):
    """A batch of gait scenarios: move from `qa` to `qb` in `duration`.

    **Arguments:**

    - `qa`, `qb`: key states, shape `(B, n)` (one row per scenario).
    - `duration`: time of each motion (s), a scalar or shape `(B,)`.
    - `per`: each scenario's effort is divided by this (a scalar or `(B,)`; default
        1), e.g. the distance walked for an effort per metre.
    - `constraints`: constraints the geodesic planner keeps (a swing foot's
        [`gaitgeo.Clearance`][], obstacles, joint limits), solved by
        [`gaitgeo.ConstrainedEnergy`][]: one constraint or a sequence, the same for
        every scenario; or, with `batched=True`, one per scenario: every array leaf
        with a leading axis of `B`, as `jax.vmap` of a constructor makes them
        (`jax.vmap(lambda h: Clearance(leg, foot, sole, height=h))(heights)` for a
        clearance height per scenario).

    Key states computed by inverse kinematics with `check=False` are NaN where a
    foot target is out of reach; [`GaitEffort`][] reports those scenarios as
    infeasible and gives the design the value NaN, which the optimiser rejects.
    """

    qa: Array
    qb: Array
    duration: Array
    per: Array
    constraints: tuple[AbstractConstraint, ...] | None

    def __init__(self, qa, qb, duration, per=1.0, constraints=None, batched=False):
        qa = jnp.asarray(qa)
        if not jnp.issubdtype(qa.dtype, jnp.inexact):
            qa = qa.astype(jnp.result_type(float))
        qb = jnp.asarray(qb, dtype=qa.dtype)
        if qa.ndim == 1:
            qa, qb = qa[None], jnp.broadcast_to(qb, (1,) + qb.shape[-1:]) if qb.ndim == 1 else qb
        if qa.ndim != 2 or qb.shape != qa.shape:
            raise ValueError(
                f"Scenarios: qa and qb must both have shape (B, n); got {qa.shape} and {qb.shape}."
            )
        b = qa.shape[0]
        duration = jnp.asarray(duration, dtype=qa.dtype)
        per = jnp.asarray(per, dtype=qa.dtype)
        for name, x in (("duration", duration), ("per", per)):
            if x.ndim > 1 or (x.ndim == 1 and x.shape[0] != b):
                raise ValueError(
                    f"Scenarios: `{name}` must be a scalar or have one value per scenario "
                    f"({b}); got shape {x.shape}."
                )
        self.qa, self.qb = qa, qb
        self.duration = jnp.broadcast_to(duration, (b,))
        self.per = jnp.broadcast_to(per, (b,))
        self.constraints = _scenario_constraints(constraints, batched, b)

    @property
    def size(self) -> int:
        return self.qa.shape[0]


def _scenario_constraints(constraints, batched: bool, b: int):
    """The scenarios' constraints with a leading axis of `b` on every array leaf (`None`
    without any), checked."""
    if constraints is None:
        return None
    constraints = as_constraints(constraints, "Scenarios")
    if not batched:
        return jtu.tree_map(
            lambda x: jnp.broadcast_to(x, (b,) + x.shape) if eqx.is_array(x) else x, constraints
        )
    for leaf in jtu.tree_leaves(eqx.filter(constraints, eqx.is_array)):
        if leaf.ndim == 0 or leaf.shape[0] != b:
            raise ValueError(
                f"Scenarios(batched=True): every array of the constraints needs a leading "
                f"axis of one entry per scenario ({b}); got an array of shape {leaf.shape}."
            )
    return constraints


class Evaluation(eqx.Module):
    """Every effort measure of every scenario of a design (see [`GaitEffort.evaluate`][]).

    `measures[name]` has shape `(B,)`, already divided by `Scenarios.per`;
    `feasible` is false where a key state is NaN (out of reach) or the duration is
    not positive, `success` where, in addition, the planner succeeded (always, for
    the splines); `value` is the objective.
    """

    value: Array
    measures: dict[str, Array]
    feasible: Array
    success: Array


def _least_effort_measure(weights) -> str | None:
    """The objective's own measure when it is one that `optimal.minimum_effort` can
    minimise (what the least-effort planner minimises), else `None`."""
    if len(weights) != 1 or weights[0][0] not in optimal.COSTS:
        return None
    return weights[0][0]


def _least_effort_cost(weights, model, motor) -> optimal.AbstractCost | None:
    """The cost of `_least_effort_measure` (`None` where it has none: `gait_effort`
    refuses the least-effort planner there)."""
    name = _least_effort_measure(weights)
    if name is None:
        return None
    if name == "copper_loss":
        return optimal.CopperLoss(model.motor if isinstance(model, ActuatedModel) else motor)
    return optimal.COSTS[name]()


def _weights(measure) -> tuple[tuple[str, float], ...]:
    if isinstance(measure, str):
        measure = {measure: 1.0}
    if not isinstance(measure, Mapping) or not measure:
        raise ValueError(
            f"measure must be a measure name or a {{name: weight}} mapping; got {measure!r}."
        )
    out = []
    for name, w in measure.items():
        if name not in MEASURES:
            raise ValueError(f"Unknown effort measure {name!r}; valid: {', '.join(MEASURES)}.")
        out.append((name, float(w)))
    return tuple(out)


class GaitEffort(eqx.Module):
    """A scalar design objective: a weighted effort of planned gaits, averaged over scenarios.

    Built by [`gait_effort`][]. Call it on a design's parameters for the value;
    [`value_and_grad`][] and [`evaluate`][] are the other entry points. Each is one
    compiled program per parameter structure: calling it again with new values,
    in an optimiser's loop, does not re-trace.
    """

    build: Callable[[Any], tuple[Any, Scenarios]]
    planner: str = eqx.field(static=True)
    method: AbstractGeodesicSolver | None
    timing: str = eqx.field(static=True)
    weights: tuple[tuple[str, float], ...] = eqx.field(static=True)
    samples: int = eqx.field(static=True)
    motor: MotorModel | None
    nodes: int = eqx.field(static=True, default=32)

    def __call__(self, params) -> Array:
        """The objective's value at `params`."""
        return _value(self, strong_types(params))

    def value_and_grad(self, params):
        """`(value, ∂value/∂params)`; the gradient has the structure of `params`."""
        return _value_and_grad(self, strong_types(params))

    def _value_and_grad_traced(self, params):
        """`value_and_grad` to be traced inside another compiled program (an
        optimiser's step): the same computation without a nested jit."""
        return jax.value_and_grad(lambda p: self._measures(p)[0])(params)

    def evaluate(self, params) -> Evaluation:
        """Every measure of every scenario, feasibility and success, and the value."""
        return _evaluate(self, strong_types(params))

    def _measures(self, params):
        model, scen = self.build(params)
        if not isinstance(scen, Scenarios):
            raise TypeError(
                f"The design's build function must return (model, Scenarios); got a "
                f"{type(scen).__name__} as the second element."
            )
        motor = self.motor
        if motor is None:
            motor = model.motor if isinstance(model, ActuatedModel) else MotorModel()
        names = tuple(MEASURES)
        least = _least_effort_cost(self.weights, model, motor)

        def one(qa, qb, duration, per, constraints):
            feasible = jnp.all(jnp.isfinite(qa)) & jnp.all(jnp.isfinite(qb)) & (duration > 0)
            # Infeasible rows are planned on a harmless stand-in and masked out, so
            # that their NaNs reach neither the other rows nor any gradient.
            qa_ = jnp.where(feasible, qa, 0.0)
            qb_ = jnp.where(feasible, qb, 0.0)
            t_ = jnp.where(feasible, duration, 1.0)
            if self.planner == "geodesic":
                method = _with_scenario_constraints(self.method, constraints)
                geo = compiled_solve(model.metric, qa_, qb_, method, None)
                traj = GeodesicTrajectory(geo, t_, self.timing)
                ok = geo.success
            elif self.planner == "least-effort":  # rest to rest, by the measure itself
                rest = jnp.zeros_like(qa_)
                opt = optimal.minimum_effort(
                    model, qa_, qb_, t_, va=rest, vb=rest, cost=least, nodes=self.nodes
                )
                traj, ok = opt.trajectory, opt.success
            elif self.planner == "cubic":
                traj = CubicSpline.between(qa_, qb_, t_)
                ok = jnp.asarray(True)
            else:
                traj = MinimumJerk(qa_, qb_, t_)
                ok = jnp.asarray(True)
            eff = compiled_effort(model, traj, self.samples, motor)
            vals = {k: getattr(eff, k) / per for k in names}
            return vals, feasible, ok & feasible

        if scen.constraints is not None and self.planner != "geodesic":
            raise ValueError(
                f"Scenarios with constraints are planned by the constrained geodesic; the "
                f"{self.planner!r} planner would ignore them (planner='geodesic')."
            )
        rows = (scen.qa, scen.qb, scen.duration, scen.per, scen.constraints)
        if self.planner == "least-effort":  # each scenario's Newton loop stops on its own
            vals, feasible, success = jax.lax.map(lambda row: one(*row), rows)
        else:
            vals, feasible, success = eqx.filter_vmap(one)(*rows)
        cost = sum(w * vals[k] for k, w in self.weights)
        value = jnp.where(jnp.all(success), jnp.mean(jnp.where(success, cost, 0.0)), jnp.nan)
        return value, vals, feasible, success


def _with_scenario_constraints(method, constraints):
    """The geodesic method for a scenario's constraints: `ConstrainedEnergy` with its
    defaults, or the given `ConstrainedEnergy`'s settings with these constraints."""
    if constraints is None:
        return method
    if method is None:
        return ConstrainedEnergy(constraints)
    if not isinstance(method, ConstrainedEnergy):
        raise ValueError(
            "Scenarios with constraints are solved by ConstrainedEnergy; give "
            f"method=ConstrainedEnergy(...) (its constraints are replaced), not "
            f"{type(method).__name__}."
        )
    return eqx.tree_at(lambda m: m.constraints, method, tuple(constraints))


#: XLA's expensive LLVM passes take a third of the compile time of these programs
#: (the geodesic solve, its implicit derivative and the effort's reverse pass) and buy
#: no run-time speed on them (benchmarks/design_study.py measures both).
COMPILER_OPTIONS = {"xla_llvm_disable_expensive_passes": True}


@eqx.filter_jit(compiler_options=COMPILER_OPTIONS)
def _value(objective: GaitEffort, params) -> Array:
    count_trace("design_value")
    return objective._measures(params)[0]


@eqx.filter_jit(compiler_options=COMPILER_OPTIONS)
def _value_and_grad(objective: GaitEffort, params):
    count_trace("design_value_and_grad")
    return objective._value_and_grad_traced(params)


@eqx.filter_jit(compiler_options=COMPILER_OPTIONS)
def _evaluate(objective: GaitEffort, params) -> Evaluation:
    count_trace("design_evaluate")
    value, vals, feasible, success = objective._measures(params)
    return Evaluation(value, vals, feasible, success)


def gait_effort(
    build: Callable[[Any], tuple[Any, Scenarios]],
    *,
    measure: str | Mapping[str, float] = "copper_loss",
    planner: str = "geodesic",
    method: AbstractGeodesicSolver | None = None,
    timing: str = "uniform",
    samples: int = 101,
    motor: MotorModel | None = None,
    nodes: int = 32,
) -> GaitEffort:
    """A design objective: the mean over scenarios of an effort measure of planned gaits.

    **Arguments:**

    - `build`: `build(params) -> (model, scenarios)`: the robot (any gaitgeo model,
        with motors attached by [`gaitgeo.models.with_motors`][] for gear ratios and
        rotor inertias) and the [`Scenarios`][] for design parameters `params` (any
        pytree of floating-point arrays). Define it once, at module level or as an
        equinox Module ([`SwingLegDesign`][], [`LIPMStepDesign`][]): it is static
        data, so a new lambda per call means a new compilation.
    - `measure`: an effort measure's name (`gaitgeo.MEASURES`) or a weighted mix
        `{name: weight}`.
    - `planner`: `"geodesic"` (solved with `method`, default that of
        [`gaitgeo.solve_geodesic`][], then timed by `timing`), `"cubic"` (the
        rest-to-rest cubic spline, the paper's baseline), `"minimum-jerk"`, or
        `"least-effort"`: each scenario's rest-to-rest motion of least `measure` under
        the full dynamics ([`gaitgeo.optimal.minimum_effort`][] on `nodes` LGL nodes),
        so that the design minimises the least effort possible. Its `measure` must be
        one that `minimum_effort` minimises (`torque_sq`, `copper_loss` or `work`).
    - `timing`: the geodesic's time law, `"uniform"` or `"rest-to-rest"`.
    - `samples`: samples per motion for the effort integrals (odd: Simpson's rule).
    - `motor`: motors for the currents of a model without attached motors
        (default `MotorModel()`); an [`ActuatedModel`][] uses its own.

    The value is NaN when any scenario is infeasible (a key state out of reach) or
    its geodesic fails; [`GaitEffort.evaluate`][] says which. Differentiable with
    respect to every parameter: the geodesic solves by the implicit function theorem.
    """
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r}.")
    if timing not in TIMINGS:
        raise ValueError(f"timing must be one of {TIMINGS}, got {timing!r}.")
    if samples < 3:
        raise ValueError(f"samples must be at least 3, got {samples}.")
    if not callable(build):
        raise TypeError(f"build must be a callable params -> (model, Scenarios), got {build!r}.")
    weights = _weights(measure)
    if planner == "least-effort" and _least_effort_measure(weights) is None:
        raise ValueError(
            "planner='least-effort' minimises the objective's own measure: give one of "
            f"{', '.join(optimal.COSTS)}, got {measure!r}."
        )
    return GaitEffort(build, planner, method, timing, weights, int(samples), motor, int(nodes))
