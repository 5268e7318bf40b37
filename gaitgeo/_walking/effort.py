"""A walk's effort in JAX (differentiable through the plan): the integrals of
`gaitgeo walk`'s summary, from the walk's own torques and currents (the summary's come
from Pinocchio's, which agree to rounding: `WalkCheck.torque_agreement`)."""

import equinox as eqx
import jax.numpy as jnp

from .._custom_types import Array
from .._motion.measures import integrate
from .planner import WalkingMotion
from .robot import Walker

#: The integrated efforts of a walk, each also per metre.
EFFORTS = ("torque_sq", "copper_loss", "work")


class WalkEffort(eqx.Module):
    """A walk's whole effort: `torque_sq` `∫ τᵀτ dt` (N² m² s), `copper_loss`
    `∫ Σ R iᵢ² dt` (J), `work` `∫ Σ |τᵢ q̇ᵢ| dt` (J), and the `distance` walked (m);
    `per_metre(name)` divides one by the distance."""

    torque_sq: Array
    copper_loss: Array
    work: Array
    distance: Array

    def per_metre(self, name: str) -> Array:
        if name not in EFFORTS:
            raise ValueError(f"WalkEffort: no measure {name!r} ({', '.join(EFFORTS)}).")
        return getattr(self, name) / self.distance


def _steady(motion: WalkingMotion) -> slice:
    """The samples of the steady steps: from the start of the second step to the start
    of the last (the first step starts the walk, the last closes the feet)."""
    steps = motion.footsteps
    if steps.steps < 3:
        raise ValueError(
            f"walk_effort: a steady gait needs at least 3 steps (got {steps.steps}): the "
            "first starts the walk and the last closes the feet."
        )
    return slice(
        motion.sample(steps.step_start(1)), motion.sample(steps.step_start(steps.steps - 1)) + 1
    )


def walk_effort(walker: Walker, motion: WalkingMotion, *, steady: bool = False) -> WalkEffort:
    """The effort of `motion` (a walk of `walker`), by Simpson's rule over its samples.

    `steady=True` counts the steady steps only (from the second step's start to the
    last's, the distance the COM advances meanwhile): the whole walk's effort per metre
    includes standing at each end, whose holding torques cost copper loss for no
    distance. Jittable and differentiable: `jax.jvp` of
    `walk_effort(...).per_metre(...)` through [`walk`][gaitgeo.gait.walk] is a design
    gradient (forward mode: the walk's Newton loops have traced iteration counts)."""
    rows = _steady(motion) if steady else slice(None)
    t, tau, current, qd = (a[rows] for a in (motion.t, motion.torque, motion.current, motion.qd))
    resistance = jnp.broadcast_to(jnp.asarray(walker.motor.resistance, tau.dtype), tau.shape[1:])
    com = motion.com[rows, 0]
    return WalkEffort(
        torque_sq=integrate(t, jnp.sum(tau**2, axis=1)),
        copper_loss=integrate(t, jnp.sum(resistance * current**2, axis=1)),
        work=integrate(t, jnp.sum(jnp.abs(tau * qd), axis=1)),
        distance=com[-1] - com[0] if steady else motion.distance,
    )
