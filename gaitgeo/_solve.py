"""`solve_geodesic`: the boundary value problem, with validation and error handling."""

import equinox as eqx
import jax.numpy as jnp

from ._base import AbstractGeodesicSolver
from ._custom_types import Config, Velocity
from ._ivp import check_config, check_pair, screen_inputs, screened_result
from ._metric import Metric, as_metric
from ._solution import RESULTS, Geodesic


def solve_geodesic(
    metric: Metric,
    qa: Config,
    qb: Config,
    method: AbstractGeodesicSolver | None = None,
    *,
    v_guess: Velocity | None = None,
    throw: bool = True,
) -> Geodesic:
    """The geodesic from `qa` (at `s = 0`) to `qb` (at `s = 1`).

    **Arguments:**

    - `metric`: a [`gaitgeo.Metric`][], or a robot model with a `.metric`.
    - `qa`, `qb`: boundary configurations, shape `(n,)` each.
    - `method`: [`gaitgeo.Shooting`][], [`gaitgeo.EnergyMinimisation`][], or
        [`gaitgeo.WarmStartShooting`][] (the default: a coarse energy minimisation
        warm-starts shooting, which is robust for long paths and accurate to the
        shooting tolerance).
    - `v_guess`: optional initial guess for `dq/ds` at `s = 0`.
    - `throw`: if true, raise when the solve fails (under `vmap`, when any element
        fails). If false, every element carries its own `result` and `success`, and
        a failing element does not change the others' answers.

    **Returns:**

    A [`gaitgeo.Geodesic`][].

    **Raises:**

    `ValueError` at trace time if the shapes of `qa`, `qb` and the metric disagree.
    With `throw=True`, a runtime error carrying the `RESULTS` message if the solve
    fails: NaN/inf input (`nonfinite`), a boundary state or path where the metric is
    not positive definite (`metric_not_positive_definite`), non-convergence.

    !!! example

        ```python
        import jax
        jax.config.update("jax_enable_x64", True)
        import jax.numpy as jnp
        import gaitgeo

        leg = gaitgeo.models.swing_leg()
        geo = gaitgeo.solve_geodesic(leg, jnp.array([-0.50, 1.03, -0.49]),
                                     jnp.array([-0.80, 1.24, -0.41]))
        geo.v0, geo.length, geo.success
        ```
    """
    from ._warm import WarmStartShooting

    metric = as_metric(metric)
    if method is None:
        method = WarmStartShooting()
    if not isinstance(method, AbstractGeodesicSolver):
        raise TypeError(
            f"`method` must be a gaitgeo solver (Shooting, EnergyMinimisation, "
            f"WarmStartShooting), got {type(method).__name__}."
        )
    qa, qb = check_pair(metric, ("qa", "qb"), qa, qb)
    if v_guess is not None:
        v_guess = check_config("v_guess", v_guess, qa.shape[0])
    qa_safe, qb_safe, finite, admissible = screen_inputs(metric, qa, qb, other_is_config=True)
    active = finite & admissible
    geo = method.solve(metric, qa_safe, qb_safe, active, v_guess)
    result = screened_result(geo.result, finite, admissible)
    geo = eqx.tree_at(lambda g: (g.result, g.success), geo, (result, result == RESULTS.successful))
    if throw:
        geo = result.error_if(geo, jnp.invert(geo.success))
    return geo
