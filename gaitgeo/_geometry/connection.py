"""Christoffel symbols and geodesic accelerations, by automatic differentiation."""

import jax
import jax.numpy as jnp

from .._custom_types import Christoffel, Config, Velocity
from .linalg import small_matvec, spd_solve
from .metric import Metric


def christoffel(metric: Metric, q: Config) -> Christoffel:
    """Christoffel symbols of the second kind (paper Eq. 2), by autodiff of `M(q)`.

    `Γ^i_jk = ½ g^{im} (∂_k g_jm + ∂_j g_km − ∂_m g_jk)`.

    **Arguments:**

    - `metric`: a [`gaitgeo.Metric`][].
    - `q`: a configuration, shape `(n,)`.

    **Returns:**

    An `(n, n, n)` array `Γ` with `Γ[i, j, k] = Γ^i_jk`, symmetric in `j, k`.

    This materialises all `n³` symbols; to integrate geodesics use
    [`gaitgeo.geodesic_acceleration`][], which never forms them.
    """
    q = jnp.asarray(q)
    n = metric.dimension(q)
    m = metric(q)
    dm = jax.jacfwd(metric)(q)  # dm[a, b, c] = ∂_c g_ab
    # First kind, indexed [m, j, k]: ½ (∂_k g_jm + ∂_j g_km − ∂_m g_jk).
    first = 0.5 * (
        jnp.transpose(dm, (1, 0, 2)) + jnp.transpose(dm, (1, 2, 0)) - jnp.transpose(dm, (2, 0, 1))
    )
    second = jnp.linalg.solve(m, first.reshape(n, n * n))
    return second.reshape(n, n, n)


@jax.jit
def geodesic_acceleration(metric: Metric, q: Config, v: Velocity) -> Velocity:
    """The geodesic acceleration `q̈^i = −Γ^i_jk v^j v^k`, without forming `Γ`.

    From the Euler–Lagrange equations of `½ vᵀ M(q) v`:
    `M q̈ = ½ ∇_q(vᵀ M v) − (∂_v M) v`, where `∂_v M` is one Jacobian-vector product of
    `M` along `v` and `∇_q(vᵀ M v)` one vector-Jacobian product; then one `L D Lᵀ`
    solve, written out. Cost: a few evaluations of `M`, against `n` for the full
    Christoffel symbols.

    **Arguments:**

    - `metric`: a [`gaitgeo.Metric`][].
    - `q`: configuration, shape `(n,)`.
    - `v`: velocity `dq/ds`, shape `(n,)`.

    **Returns:**

    `d²q/ds²`, shape `(n,)`. NaN where `M(q)` is not positive definite.

    A metric with a model-supplied `acceleration` (a URDF tree's articulated-body
    algorithm) returns it; one with a model-supplied `coriolis` (Newton–Euler terms)
    is solved as `M q̈ = −C(q, v) v`.
    """
    if metric.acceleration is not None:
        return metric.acceleration(q, v, metric.params, None)
    if metric.coriolis is not None:
        return -spd_solve(metric(q), metric.coriolis(q, v, metric.params))
    m, dm_v = jax.jvp(metric, (q,), (v,))
    _, vjp = jax.vjp(metric, q)
    (grad_vmv,) = vjp((v[:, None] * v[None, :]).astype(m.dtype))
    return spd_solve(m, 0.5 * grad_vmv - small_matvec(dm_v, v))
