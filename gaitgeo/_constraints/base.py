"""The constraint interface: margins `g(q, s)` that a path must keep non-negative."""

import abc
from collections.abc import Callable, Sequence

import equinox as eqx
import jax.numpy as jnp

from .._custom_types import Array, Config, Scalar


class AbstractConstraint(eqx.Module):
    """Inequalities `g(q, s) >= 0` at every point `q = q(s)` of a path, `s ∈ [0, 1]`.

    Subclasses implement `__call__(q, s)`, returning the margins as a 1-D array (in
    the constraint's own unit: m for clearances and obstacles, rad or m for joint
    limits). A margin is how far the point is inside the allowed set; negative means
    violated. It must be differentiable in `q` (and in every array the constraint
    holds, for gradients with respect to obstacles or profiles).
    """

    @abc.abstractmethod
    def __call__(self, q: Config, s: Scalar) -> Array:
        """The margins at configuration `q` and path parameter `s`, shape `(k,)`."""

    def rising(self, t: Scalar, qa: Config, qb: Config) -> "AbstractConstraint":
        """This constraint at stage `t` in `(0, 1]` of the continuation of
        `ConstrainedEnergy(rise=...)`, between the key states `qa` and `qb`: at `t = 1`
        the constraint itself (its margins exactly). The default is itself at every
        stage; [`gaitgeo.Avoid`][] raises its obstacles from the floor."""
        del t, qa, qb
        return self


class Constraint(AbstractConstraint):
    """A constraint from a function: `Constraint(fn, params)` has margins
    `fn(q, s, params)` (a scalar or 1-D array). Define `fn` once, at module level:
    it is static, and a new function means a new compilation; `params` (any pytree
    of arrays) is differentiable."""

    fn: Callable[..., Array] = eqx.field(static=True)
    params: object = None

    def __call__(self, q: Config, s: Scalar) -> Array:
        return jnp.atleast_1d(self.fn(q, s, self.params))


def constraint_values(constraints: Sequence[AbstractConstraint], q: Config, s: Scalar) -> Array:
    """Every constraint's margins at `(q, s)`, concatenated: shape `(k,)`."""
    return jnp.concatenate([jnp.atleast_1d(c(q, s)).astype(q.dtype) for c in constraints])


def as_constraints(constraints, where: str) -> tuple[AbstractConstraint, ...]:
    """One constraint or a sequence of them as a non-empty tuple, each checked; `where`
    names the caller in the errors."""
    if isinstance(constraints, AbstractConstraint):
        constraints = (constraints,)
    constraints = tuple(constraints)
    if not constraints:
        raise ValueError(f"{where}: give at least one constraint.")
    for i, c in enumerate(constraints):
        if not isinstance(c, AbstractConstraint):
            raise TypeError(
                f"{where}: constraint {i} must be a gaitgeo constraint (Clearance, Avoid, "
                f"JointLimits, Constraint), got {type(c).__name__}."
            )
    return constraints
