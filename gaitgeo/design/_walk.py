"""A design objective through a whole walk: `WalkDesign`, for [`optimise`][]."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from .._custom_types import Array
from .._walking import (
    COM_PLANS,
    SWINGS,
    WALKERS,
    Walker,
    WalkingMotion,
    check_walk,
    walk,
    walk_effort,
    walker,
)
from .._walking.effort import EFFORTS
from .._walking.ik import REACH_TOL

#: The walk's design variables (traced by `walk`, so one compiled program serves them).
WALK_VARIABLES = ("step_length", "com_height", "step_duration")
#: Their units.
WALK_UNITS = {"step_length": "m", "com_height": "m", "step_duration": "s"}
#: The walk's grid: its steps last this long (s) at time scale 1.
GRID_STEP = 0.8


class WalkDesign(eqx.Module):
    """The effort per metre of a straight walk's steady steps, as a design objective of
    its step length, COM height (m) and step duration (s): `params = {"step_length":
    ..., "com_height": ..., "step_duration": ...}` (any may be left out: the walk's
    default, 0.2 m, the robot's height and 0.8 s). With a `speed` (m/s) the step
    duration is not a variable: each step lasts `step_length / speed`, so the study
    compares gaits at one walking speed. The step duration is the walk's time scale
    (`walk(..., time_scale=...)`, its double support and standing scaled with it).

    The value is `walk_effort(..., steady=True).per_metre(measure)` plus
    `penalty · Σ max(|τᵢ| / limitᵢ − 1, 0)²` over the walk's samples (torques past the
    URDF's effort limits), or infinity where the legs cannot reach the plan (inverse
    kinematics residual above `REACH_TOL`). `value_and_grad` differentiates in forward mode, one
    tangent per variable (the walk's Newton loops have traced iteration counts, which
    reverse mode cannot go through), so it serves [`optimise`][]. The ZMP margin and
    the rest of the checks are Pinocchio's (`check_walk`) on the result: they are not
    differentiable.

    **Fields:** `walker`; static `steps`, `swing`, `com` (`walk`'s), `measure`
    (`"copper_loss"`, `"torque_sq"` or `"work"`); `penalty`; `speed` (or `None`).
    """

    walker: Walker
    penalty: Array
    speed: Array | None = None
    steps: int = eqx.field(static=True, default=6)
    swing: str = eqx.field(static=True, default="cubic")
    com: str = eqx.field(static=True, default="preview")
    measure: str = eqx.field(static=True, default="copper_loss")

    def motion(self, params) -> WalkingMotion:
        """The walk at `params`."""
        unknown = set(params) - set(WALK_VARIABLES)
        if unknown:
            raise ValueError(
                f"WalkDesign: unknown variable(s) {sorted(unknown)}; valid: {WALK_VARIABLES}."
            )
        length = params.get("step_length", 0.2)
        if self.speed is None:
            duration = params.get("step_duration", GRID_STEP)
        elif "step_duration" in params:
            raise ValueError("WalkDesign: with a speed, the step duration is step_length / speed.")
        else:
            duration = length / self.speed
        return walk(
            self.walker,
            steps=self.steps,
            step_length=length,
            com_height=params.get("com_height"),
            step_duration=GRID_STEP,
            swing=self.swing,
            com=self.com,
            time_scale=duration / GRID_STEP,
        )

    def value(self, params) -> Array:
        motion = self.motion(params)
        limits = jnp.asarray(self.walker.body.legs.effort_limit, motion.torque.dtype)
        over = jnp.maximum(jnp.abs(motion.torque) / limits - 1.0, 0.0)
        effort = walk_effort(self.walker, motion, steady=True).per_metre(self.measure)
        # A walk the legs cannot reach is no design: not finite (`optimise` halves a
        # step onto one until it is finite).
        reached = jnp.max(motion.ik_residual) <= REACH_TOL
        return jnp.where(reached, effort + self.penalty * jnp.sum(over**2), jnp.inf)

    def value_and_grad(self, params):
        flat, unravel = ravel_pytree(params)

        def along(tangent):
            return jax.jvp(lambda x: self.value(unravel(x)), (flat,), (tangent,))

        basis = jnp.eye(flat.shape[0], dtype=flat.dtype)
        value, slopes = jax.vmap(along, out_axes=(None, 0))(basis)
        return value, unravel(slopes)


def walk_design(
    walker: Walker,
    *,
    steps: int = 6,
    swing: str = "cubic",
    com: str = "preview",
    measure: str = "copper_loss",
    penalty: float = 1e5,
    speed: float | None = None,
) -> WalkDesign:
    """A [`WalkDesign`][] objective; see there."""
    if measure not in EFFORTS:
        raise ValueError(f"walk_design: measure must be one of {EFFORTS}; got {measure!r}.")
    if steps < 3:
        raise ValueError(f"walk_design: a steady gait needs at least 3 steps; got {steps}.")
    if speed is not None and not speed > 0:
        raise ValueError(f"walk_design: speed must be positive (m/s); got {speed}.")
    f = walker.bent.dtype
    pace = None if speed is None else jnp.asarray(speed, f)
    return WalkDesign(walker, jnp.asarray(penalty, f), pace, steps, swing, com, measure)


class WalkStudy(eqx.Module):
    """A spec's study of a whole walk (`[study] name = "walk"`): a straight walk of
    `steps` steps of a robot `gaitgeo walk` knows, with `swing` and `com` plans (as
    `walk`'s), its design variables `WALK_VARIABLES` (without `step_duration` when a
    walking `speed` (m/s) fixes it: `WalkDesign`). `objective(measure)` is its
    [`WalkDesign`][]; `before_after` checks two designs by Pinocchio's full dynamics
    (`check_walk`) instead of re-solving them at tight tolerance."""

    walker: Walker
    steps: int = eqx.field(static=True, default=6)
    swing: str = eqx.field(static=True, default="cubic")
    com: str = eqx.field(static=True, default="preview")
    speed: float | None = eqx.field(static=True, default=None)

    @property
    def variables(self) -> tuple[str, ...]:
        return tuple(self.defaults)

    @property
    def defaults(self) -> dict[str, float]:
        """The start of each variable: 0.2 m steps at the robot's own COM height, 0.8 s
        each (unless the speed sets it)."""
        start = {"step_length": 0.2, "com_height": float(self.walker.com_height)}
        return start if self.speed is not None else {**start, "step_duration": GRID_STEP}

    def objective(self, measure: str) -> WalkDesign:
        return walk_design(
            self.walker,
            steps=self.steps,
            swing=self.swing,
            com=self.com,
            measure=measure,
            speed=self.speed,
        )

    def before_after(self, measure: str, params0, params) -> list[dict]:
        """Rows (`measure`, `unit`, `initial`, `optimised`, `ratio`, `description`): each
        effort per metre of the steady steps, the least ZMP margin and the largest
        torque over its limit by Pinocchio, and whether every check of the walk holds."""
        design = self.objective(measure)
        walks = [design.motion(p) for p in (params0, params)]
        efforts = [walk_effort(self.walker, m, steady=True) for m in walks]
        checks = [check_walk(self.walker, m) for m in walks]
        rows = [
            _row(f"{name} per metre", unit, [float(e.per_metre(name)) for e in efforts], desc)
            for name, unit, desc in (
                ("copper_loss", "J/m", "∫ Σ R iᵢ² dt of the steady steps per metre"),
                ("torque_sq", "N² m² s/m", "∫ τᵀτ dt of the steady steps per metre"),
                ("work", "J/m", "∫ Σ|τᵢ q̇ᵢ| dt of the steady steps per metre"),
            )
        ]
        rows.append(
            _row(
                "least ZMP margin",
                "m",
                [float(np.min(c.zmp_margin)) for c in checks],
                "Pinocchio's ZMP inside the support polygon, least over the walk",
            )
        )
        rows.append(
            _row(
                "largest torque / limit",
                "",
                [float(np.max(c.torque_ratio)) for c in checks],
                "Pinocchio's joint torques over the URDF's effort limits",
            )
        )
        durations = [m.footsteps.step_duration * float(m.time_scale) for m in walks]
        rows.append(
            _row("step duration", "s", durations, "each step's time, double support included")
        )
        reached = [float(np.max(np.asarray(m.ik_residual)) <= REACH_TOL) for m in walks]
        rows.append(
            _row("legs reach the plan", "", reached, "1 if the IK residual is in tolerance")
        )
        return rows


def _row(measure: str, unit: str, values, description: str) -> dict:
    a, b = values
    return {
        "measure": measure,
        "unit": unit,
        "initial": a,
        "optimised": b,
        "ratio": b / a if a != 0 else float("nan"),
        "description": description,
    }


def walk_study(
    robot: str,
    steps: float = 6,
    swing: str = "cubic",
    com: str = "preview",
    speed: float | None = None,
):
    """The [`WalkStudy`][] of a spec's `[study]` table (each argument checked)."""
    if robot not in WALKERS:
        raise ValueError(f"robot: expected one of {', '.join(WALKERS)}, got {robot!r}.")
    if steps != int(steps) or steps < 3:
        raise ValueError(f"steps: a steady gait needs a whole number of at least 3; got {steps}.")
    if swing not in SWINGS:
        raise ValueError(f"swing: expected one of {', '.join(SWINGS)}, got {swing!r}.")
    if com not in COM_PLANS:
        raise ValueError(f"com: expected one of {', '.join(COM_PLANS)}, got {com!r}.")
    if speed is not None and not speed > 0:
        raise ValueError(f"speed: a walking speed (m/s) is positive; got {speed}.")
    return WalkStudy(walker(robot), int(steps), swing, com, speed)
