"""A design objective through a whole walk: `WalkDesign`, for [`optimise`][]."""

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from .._custom_types import Array
from .._walking import Walker, WalkingMotion, walk, walk_effort
from .._walking.effort import EFFORTS
from .._walking.ik import REACH_TOL

#: The walk's design variables (traced by `walk`, so one compiled program serves them).
WALK_VARIABLES = ("step_length", "com_height")


class WalkDesign(eqx.Module):
    """The effort per metre of a straight walk's steady steps, as a design objective of
    its step length and COM height (m): `params = {"step_length": ..., "com_height":
    ...}` (either may be left out: the walk's default).

    The value is `walk_effort(..., steady=True).per_metre(measure)` plus
    `penalty · Σ max(|τᵢ| / limitᵢ − 1, 0)²` over the walk's samples (torques past the
    URDF's effort limits), or infinity where the legs cannot reach the plan (inverse
    kinematics residual above `REACH_TOL`). `value_and_grad` differentiates in forward mode, one
    tangent per variable (the walk's Newton loops have traced iteration counts, which
    reverse mode cannot go through), so it serves [`optimise`][]. The ZMP margin and
    the rest of the checks are Pinocchio's (`check_walk`) on the result: they are not
    differentiable.

    **Fields:** `walker`; static `steps`, `swing`, `com` (`walk`'s), `measure`
    (`"copper_loss"`, `"torque_sq"` or `"work"`); `penalty`.
    """

    walker: Walker
    penalty: Array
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
        return walk(
            self.walker,
            steps=self.steps,
            step_length=params.get("step_length", 0.2),
            com_height=params.get("com_height"),
            swing=self.swing,
            com=self.com,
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
) -> WalkDesign:
    """A [`WalkDesign`][] objective; see there."""
    if measure not in EFFORTS:
        raise ValueError(f"walk_design: measure must be one of {EFFORTS}; got {measure!r}.")
    if steps < 3:
        raise ValueError(f"walk_design: a steady gait needs at least 3 steps; got {steps}.")
    f = walker.bent.dtype
    return WalkDesign(walker, jnp.asarray(penalty, f), steps, swing, com, measure)
