"""Inverse dynamics by autodiff of the Lagrangian: `τ = d/dt ∂L/∂q̇ − ∂L/∂q`."""

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp

from ._custom_types import Array, Config, Scalar, Velocity
from ._metric import Metric, as_metric
from ._misc import count_trace
from ._model import AbstractRobotModel


def euler_lagrange(
    lagrangian: Callable[[Config, Velocity], Scalar], q: Config, qd: Velocity, qdd: Velocity
) -> Array:
    """Generalised forces `τ = d/dt (∂L/∂q̇) − ∂L/∂q` along a motion `(q, q̇, q̈)`.

    The time derivative of the momentum `p(q, q̇) = ∂L/∂q̇` is one JVP of `p` along
    `(q̇, q̈)`: for `L = ½ q̇ᵀM(q)q̇ − V(q)` this is `M q̈ + C(q, q̇) q̇ + G(q)`, the
    manipulator equation, without ever forming `C` or the Christoffel symbols.
    """
    momentum = jax.grad(lagrangian, argnums=1)
    _, dp = jax.jvp(momentum, (q, qd), (qd, qdd))
    return dp - jax.grad(lagrangian, argnums=0)(q, qd)


def lagrangian_inverse_dynamics(
    metric: Metric, potential, q: Config, qd: Velocity, qdd: Velocity, gravity: bool
) -> Array:
    """`τ` by [`euler_lagrange`][] of `L = ½ q̇ᵀ M q̇ − V` (`V` left out when `potential`
    is `None` or `gravity` is false)."""

    def lagrangian(q, qd):
        ell = metric.kinetic_energy(q, qd)
        if gravity and potential is not None:
            ell = ell - potential(q)
        return ell

    return euler_lagrange(lagrangian, q, qd, qdd)


def inverse_dynamics(
    model: Any, q: Config, qd: Velocity, qdd: Velocity, *, gravity: bool = True
) -> Array:
    """Joint torques `τ = M(q)q̈ + C(q, q̇)q̇ + G(q)` for any model or metric.

    **Arguments:**

    - `model`: a robot model ([`gaitgeo.AbstractRobotModel`][]: its own
        `inverse_dynamics`, by default autodiff of its Lagrangian) or a bare
        [`gaitgeo.Metric`][] (no gravity).
    - `q`, `qd`, `qdd`: configuration, velocity and acceleration, shape `(n,)`.
    - `gravity`: include the gravity torques `G(q)`. Ignored (treated as `False`) for a
        bare metric.

    `jax.vmap` it over samples of a trajectory; it is differentiable in every
    argument and in the model's parameters.
    """
    return _inverse_dynamics(model, q, qd, qdd, gravity)


@eqx.filter_jit
def _inverse_dynamics(model, q, qd, qdd, gravity):
    count_trace("inverse_dynamics")
    if isinstance(model, AbstractRobotModel):
        return model.inverse_dynamics(q, qd, qdd, gravity=gravity)
    return lagrangian_inverse_dynamics(as_metric(model), None, q, qd, qdd, False)


def coriolis_torques(model: Any, q: Config, qd: Velocity) -> Array:
    """`C(q, q̇) q̇`, the Coriolis and centrifugal torques (inverse dynamics at `q̈ = 0`)."""
    return inverse_dynamics(model, q, qd, jnp.zeros_like(qd), gravity=False)
