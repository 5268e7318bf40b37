"""Direct minimisation of the discretised path energy."""

import functools
from typing import Any

import jax
import jax.numpy as jnp
import optax
import optimistix as optx

from ._base import AbstractGeodesicSolver
from ._custom_types import Array, BoolScalar, Config, Scalar, Velocity
from ._geometry import geodesic_acceleration
from ._metric import Metric
from ._misc import default_tolerance, safe_sqrt
from ._solution import RESULTS, Geodesic


def _segment_squares(metric: Metric, q: Array) -> Array:
    """`Δ_kᵀ M(q̄_k) Δ_k` for each segment of a path `q` of shape `(N+1, n)`."""
    delta = jnp.diff(q, axis=0)
    m = jax.vmap(metric)(0.5 * (q[1:] + q[:-1]))
    return jnp.einsum("ki,kij,kj->k", delta, m, delta)


def discrete_energy(metric: Metric, q: Array) -> Scalar:
    """`E_h = Σ_k Δ_kᵀ M(q̄_k) Δ_k / h` over the segments of a path `q` of shape `(N+1, n)`.

    `Δ_k = q_{k+1} − q_k`, `q̄_k` the segment midpoint and `h = 1/N`: the midpoint rule
    for `E = ∫ q'ᵀ M q' ds`, second-order accurate in `h`.
    """
    return (q.shape[0] - 1) * jnp.sum(_segment_squares(metric, q))


def discrete_length(metric: Metric, q: Array) -> Scalar:
    """`L_h = Σ_k √(Δ_kᵀ M(q̄_k) Δ_k)`, the midpoint-rule length of a path `q`."""
    return jnp.sum(safe_sqrt(_segment_squares(metric, q)))


def _node_velocities(q: Array, h: float) -> Array:
    """Second-order finite differences: central inside, one-sided at the two ends."""
    first = (-3.0 * q[0] + 4.0 * q[1] - q[2]) / (2.0 * h)
    last = (3.0 * q[-1] - 4.0 * q[-2] + q[-3]) / (2.0 * h)
    inner = (q[2:] - q[:-2]) / (2.0 * h)
    return jnp.concatenate([first[None], inner, last[None]])


def _energy_of_interior(x, args):
    metric, qa, qb = args
    return discrete_energy(metric, jnp.concatenate([qa[None], x, qb[None]]))


def _gradient_of_interior(x, args):
    return jax.grad(_energy_of_interior)(x, args)


class EnergyMinimisation(AbstractGeodesicSolver):
    """Minimise the discretised path energy over the interior nodes.

    The path is `nodes` equally spaced configurations from `qa` to `qb` (ends clamped);
    its energy is [`gaitgeo.discrete_energy`][], the midpoint rule for
    `∫ q'ᵀ M q' ds`. Minimising it over the `(nodes − 2) × n` interior values is a
    discrete geodesic: nodes converge to the geodesic at second order in the node
    spacing. It starts from the straight line in joint space, which makes it robust
    where shooting from a straight-line guess is not, and costs no ODE integration.

    Gradients with respect to `qa`, `qb` and metric parameters come from optimistix's
    implicit adjoint (the Hessian of the discrete energy at the optimum), not from
    unrolling the optimiser.

    **Arguments:**

    - `nodes`: number of nodes, ends included (at least 3).
    - `solver`: default `optimistix.BFGS`. Also accepted: any optimistix minimiser;
        any optimistix root finder (then applied to the gradient, for instance
        `optimistix.Newton`, which converges quadratically with the exact Hessian);
        or an optax `GradientTransformation` (wrapped in `optimistix.OptaxMinimiser`).
    - `tol`: relative and absolute tolerance of the optimiser. Default `1e-11`
        (float64) / `1e-5` (float32).
    - `max_steps`: optimiser steps at most. Default 512.

    `v_guess` is not used: the initial path is always the straight line.
    """

    nodes: int = 33
    solver: Any = None
    tol: float | None = None
    max_steps: int = 512

    def __check_init__(self):
        if self.nodes < 3:
            raise ValueError(
                f"EnergyMinimisation(nodes=...) needs at least 3 nodes, got {self.nodes}."
            )

    def _run(self, x0, args, tol):
        solver = self.solver
        common = dict(args=args, max_steps=self.max_steps, throw=False)
        if solver is None:
            solver = optx.BFGS(rtol=tol, atol=tol)
        elif isinstance(solver, optax.GradientTransformation):
            solver = optx.OptaxMinimiser(solver, rtol=tol, atol=tol)
        if isinstance(solver, optx.AbstractMinimiser):
            return optx.minimise(_energy_of_interior, solver, x0, **common)
        if isinstance(solver, optx.AbstractRootFinder):
            return optx.root_find(_gradient_of_interior, solver, x0, **common)
        raise TypeError(
            "EnergyMinimisation(solver=...) must be an optimistix minimiser or root "
            f"finder, or an optax GradientTransformation; got {type(solver).__name__}."
        )

    def solve(
        self,
        metric: Metric,
        qa: Config,
        qb: Config,
        active: BoolScalar,
        v_guess: Velocity | None = None,
    ) -> Geodesic:
        del v_guess
        dtype = qa.dtype
        tol = default_tolerance(dtype, 1e-11, 1e-5) if self.tol is None else self.tol
        s = jnp.linspace(0.0, 1.0, self.nodes, dtype=dtype)
        line = qa + s[:, None] * (qb - qa)
        x0 = line[1:-1]
        sol = self._run(x0, (metric, qa, qb), tol)
        x = jnp.where(active, sol.value, x0)
        q = jnp.concatenate([qa[None], x, qb[None]])
        h = 1.0 / (self.nodes - 1)
        v = _node_velocities(q, h)
        accel = jax.vmap(functools.partial(geodesic_acceleration, metric))(q, v)
        energy = discrete_energy(metric, q)
        length = discrete_length(metric, q)
        mid = 0.5 * (q[1:] + q[:-1])
        admissible = jnp.all(jax.vmap(metric.is_admissible)(q)) & jnp.all(
            jax.vmap(metric.is_admissible)(mid)
        )
        result = RESULTS.promote(sol.result)
        finite = jnp.all(jnp.isfinite(q)) & jnp.isfinite(energy)
        result = RESULTS.where(finite, result, RESULTS.nonfinite)
        result = RESULTS.where(admissible, result, RESULTS.metric_not_positive_definite)
        return Geodesic(
            s=s,
            q=q,
            v=v,
            a=accel,
            v0=v[0],
            length=length,
            energy=energy,
            endpoint_error=jnp.zeros((), dtype),
            error_estimate=jnp.zeros((), dtype),
            iterations=jnp.asarray(sol.stats["num_steps"], dtype=jnp.int32),
            result=result,
            success=result == RESULTS.successful,
        )
