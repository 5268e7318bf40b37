"""Joint limits as constraints: avoided along the path, not only reported."""

import jax.numpy as jnp

from .._custom_types import Array, Config, Scalar
from .base import AbstractConstraint


class JointLimits(AbstractConstraint):
    """Every joint kept `margin` (rad or m) inside its position limits.

    `JointLimits(model)` takes the model's limits (a URDF's `<limit>`s); or give
    `lower` and `upper` (`(n,)`; `±inf` where a joint has none). Margins: `q − lower −
    margin` then `upper − q − margin`, for the joints with a finite limit.
    """

    lower: Array
    upper: Array
    margin: Array

    def __init__(self, model=None, *, lower=None, upper=None, margin=0.0):
        if model is not None:
            limits = model.position_limits
            if limits is None:
                raise ValueError("JointLimits: this model has no position limits; give them.")
            lower, upper = limits
        if lower is None or upper is None:
            raise ValueError("JointLimits: give a model with limits, or `lower` and `upper`.")
        f = jnp.result_type(float)
        lo, hi = jnp.asarray(lower, f), jnp.asarray(upper, f)
        if lo.shape != hi.shape or lo.ndim != 1:
            raise ValueError(
                f"JointLimits: lower and upper must both be (n,); got {lo.shape}, {hi.shape}."
            )
        # Unlimited joints: a margin that can never bind (finite, so no inf - inf).
        self.lower = jnp.where(jnp.isfinite(lo), lo, -1e30)
        self.upper = jnp.where(jnp.isfinite(hi), hi, 1e30)
        self.margin = jnp.asarray(margin, f)

    def __call__(self, q: Config, s: Scalar) -> Array:
        del s
        return jnp.concatenate([q - self.lower - self.margin, self.upper - q - self.margin])
