"""Inverse dynamics by autodiff of the Lagrangian: `τ = d/dt ∂L/∂q̇ − ∂L/∂q`."""

from collections.abc import Callable

import jax

from .._custom_types import Array, Config, Scalar, Velocity
from .metric import Metric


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
