"""The kinetic-energy metric `M(q)` as an equinox Module."""

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp

from .._custom_types import Array, BoolScalar, Config, Matrix, Params, Scalar, Velocity
from .._solution import RESULTS
from .linalg import is_positive_definite


class Metric(eqx.Module):
    """A Riemannian metric on joint space: `q -> M(q)`, symmetric positive definite.

    For a robot, `M(q)` is the mass matrix, so that the kinetic energy is
    `T = ½ q̇ᵀ M(q) q̇`; the paper (Zhang & Zhou, Eq. 4) reads `ds² = dqᵀ M(q) dq`
    as the line element.

    **Arguments:**

    - `fn`: a function `fn(q, params) -> (n, n)` array. It is always called with two
        arguments, also when `params` is `None`. It must be written for a single
        configuration `q` of shape `(n,)`; batching is done with `jax.vmap`. Define it
        once (at module level): it is a static field, so a new lambda on every call
        means a new compilation.
    - `params`: any pytree of parameters (masses, lengths, ...). Its floating-point
        leaves are differentiable: `jax.grad` of anything gaitgeo computes flows back
        into them, and `jax.vmap` over them solves a family of metrics.
    - `domain`: optional `domain(q, params) -> bool`, true where `q` is an admissible
        configuration (joint limits, a leg length `h > 0`, ...). Outside it the metric
        is treated as degenerate, exactly like a metric that is not positive definite:
        a path that leaves the domain gets the result
        `RESULTS.metric_not_positive_definite`.
    - `limits`: optional joint position limits `(lower, upper)`, two arrays of shape
        `(n,)` (±inf for an unlimited joint). A path or input that leaves them gets
        its own result, `RESULTS.joint_limits_exceeded` (a robot's URDF limits are
        a constraint of the robot, not a degeneracy of the metric).
    - `coriolis`: optional `coriolis(q, v, params) -> C(q, v) v`, the Coriolis and
        centrifugal torques, supplied by a model that has a cheaper way to form them
        than autodiff of `M` (a URDF tree's Newton–Euler recursion). When given (and
        no `acceleration`), [`gaitgeo.geodesic_acceleration`][] solves
        `M q̈ = −C(q, v) v` with it, and the
        model is responsible for its agreement with `M` (the tests check it). Like
        `fn`, a static module-level function.
    - `acceleration`: optional `acceleration(q, v, params, armature) -> q̈`, the
        geodesic acceleration `−(M + diag(armature))⁻¹ C(q, v) v` computed by the
        model's own forward dynamics without forming `M` (a URDF tree's
        articulated-body algorithm); `armature` is `None` or an `(n,)` array that a
        wrapper adds to the diagonal of `M` (rotors behind gearboxes). When given,
        [`gaitgeo.geodesic_acceleration`][] returns it. A static module-level function.

    !!! example

        ```python
        import jax.numpy as jnp
        import gaitgeo

        def polar(q, params):
            theta, r = q
            return jnp.diag(jnp.array([r**2, 1.0]))

        metric = gaitgeo.Metric(polar)
        metric(jnp.array([0.0, 2.0]))  # [[4, 0], [0, 1]]
        ```
    """

    fn: Callable[[Config, Any], Matrix] = eqx.field(static=True)
    params: Params = None
    domain: Callable[[Config, Any], BoolScalar] | None = eqx.field(static=True, default=None)
    limits: tuple[Array, Array] | None = None
    coriolis: Callable[[Config, Velocity, Any], Velocity] | None = eqx.field(
        static=True, default=None
    )
    acceleration: Callable[[Config, Velocity, Any, Any], Velocity] | None = eqx.field(
        static=True, default=None
    )

    def with_params(self, params: Params) -> "Metric":
        """The same metric with other parameters (a row of a parameter sweep)."""
        return Metric(self.fn, params, self.domain, self.limits, self.coriolis, self.acceleration)

    def __call__(self, q: Config) -> Matrix:
        """`M(q)`, the `(n, n)` metric matrix at configuration `q`."""
        return self.fn(q, self.params)

    def kinetic_energy(self, q: Config, qdot: Velocity) -> Scalar:
        """`½ q̇ᵀ M(q) q̇`."""
        return 0.5 * jnp.dot(qdot, self(q) @ qdot)

    def is_regular(self, q: Config) -> BoolScalar:
        """True where `q` is inside the domain (if any) and `M(q)` is positive definite."""
        ok = is_positive_definite(self(q))
        if self.domain is not None:
            ok = ok & jnp.asarray(self.domain(q, self.params), dtype=bool)
        return ok

    def within_limits(self, q: Config) -> BoolScalar:
        """True where `q` is within the joint position limits (always, without limits)."""
        if self.limits is None:
            return jnp.asarray(True)
        lower, upper = self.limits
        return jnp.all((q >= lower) & (q <= upper))

    def is_admissible(self, q: Config) -> BoolScalar:
        """[`is_regular`][] and [`within_limits`][]: where a path may go."""
        return self.is_regular(q) & self.within_limits(q)

    def admissibility(self, qs: Array, result=None):
        """The result code for configurations `qs` (shape `(k, n)`, or `(n,)`):
        `metric_not_positive_definite` if any is outside the domain or where `M` is
        degenerate, else `joint_limits_exceeded` if any is outside the limits, else
        `result` (default: `successful`)."""

        qs = jnp.atleast_2d(qs)
        regular = jnp.all(jax.vmap(self.is_regular)(qs))
        inside = jnp.all(jax.vmap(self.within_limits)(qs))
        result = RESULTS.successful if result is None else result
        result = RESULTS.where(inside, result, RESULTS.joint_limits_exceeded)
        return RESULTS.where(regular, result, RESULTS.metric_not_positive_definite)

    def dimension(self, q: Config) -> int:
        """Check that `M(q)` is `(n, n)` for `q` of shape `(n,)`, and return `n`.

        Raises `ValueError` (at trace time) naming the shapes if they disagree.
        """
        q = jnp.asarray(q)
        if q.ndim != 1:
            raise ValueError(
                f"A configuration must be a 1-D array of joint values, got shape "
                f"{q.shape}. (Use jax.vmap for batches.)"
            )
        n = q.shape[0]
        try:
            out = jax.eval_shape(self, q)
        except (ValueError, TypeError, IndexError) as e:
            raise ValueError(
                f"The metric could not be evaluated at a configuration of shape "
                f"{q.shape}: {e}. Does the configuration have the model's number of "
                "joints?"
            ) from e
        if out.shape != (n, n):
            raise ValueError(
                f"The metric returned an array of shape {out.shape} for a configuration "
                f"of shape {q.shape}; expected ({n}, {n})."
            )
        return n
