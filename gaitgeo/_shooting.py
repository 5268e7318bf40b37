"""Differentiable shooting: root-find `v0 ↦ exp_qa(v0) − qb` with optimistix."""

import functools

import diffrax as dfx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import optimistix as optx

from ._base import AbstractGeodesicSolver
from ._custom_types import Array, BoolScalar, Config, Velocity
from ._geometry import geodesic_acceleration
from ._ivp import (
    _OK,
    Integrator,
    default_tolerance,
    flow,
    flow_known,
    flow_result,
    geodesic_from_flow,
)
from ._metric import Metric
from ._solution import RESULTS, Geodesic


def midpoint_guess(metric: Metric, qa: Config, qb: Config) -> Velocity:
    """A third-order initial velocity: `v0 ≈ Δ − ½ Γ(q̄)(Δ, Δ)`, `Δ = qb − qa`, `q̄` the midpoint.

    From the Taylor expansion of the geodesic about `s = ½`; exact for flat metrics,
    with error `O(|Δ|³)` otherwise.
    """
    delta = qb - qa
    return delta - 0.5 * geodesic_acceleration(metric, 0.5 * (qa + qb), delta)


def _rk4_endpoint(metric: Metric, q0: Config, v0: Velocity, steps: int) -> Config:
    """`q(1)` by `steps` fixed steps of the classical Runge–Kutta method (a cheap flow)."""
    h = 1.0 / steps

    def f(q, v):
        return v, geodesic_acceleration(metric, q, v)

    def step(y, _):
        q, v = y
        k1q, k1v = f(q, v)
        k2q, k2v = f(q + 0.5 * h * k1q, v + 0.5 * h * k1v)
        k3q, k3v = f(q + 0.5 * h * k2q, v + 0.5 * h * k2v)
        k4q, k4v = f(q + h * k3q, v + h * k3v)
        q = q + h / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
        v = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        return (q, v), None

    (q, _), _ = jax.lax.scan(step, (q0, v0), None, length=steps)
    return q


def _predictor_residual(v, args, *, steps):
    metric, qa, qb, active = args
    r = _rk4_endpoint(metric, qa, v, steps) - qb
    return jnp.where(active, r, 0.0)


def _default_float_norm(x) -> Array:
    # optimistix starts FixedPointIteration's error at `jnp.array(inf)`, in the default
    # float dtype; keep the norm in that dtype so float32 solves work with x64 enabled.
    return optx.max_norm(x).astype(jnp.result_type(float))


def _corrector_step(v, args, *, ts, integrator):
    metric, qa, qb, precond, active = args
    qs, vs, status, _ = flow(metric, qa, v, active, ts=ts, integrator=integrator)
    new_v = v - precond @ (qs[-1] - qb)
    # Stop at once (a zero update) where there is nothing to do or the flow failed:
    # the failure is reported from `status`, and a batch is not held up by it.
    keep = active & (status == _OK) & jnp.all(jnp.isfinite(new_v))
    return jnp.where(keep, new_v, v), (v, qs, vs, status)


class Shooting(AbstractGeodesicSolver):
    """Shooting for the geodesic BVP, with gradients by the implicit function theorem.

    Solves `F(v0) = exp_qa(v0) − qb = 0` for the initial velocity in two stages:

    1. **Predictor.** Newton's method (`optimistix.Newton`) on a cheap flow: a few fixed
        steps of an eighth-order Runge–Kutta scheme, started from
        [`gaitgeo.midpoint_guess`][] or from `v_guess`. This gives `v0` to roughly the
        cheap flow's accuracy and its Jacobian `J`.
    2. **Corrector.** Preconditioned fixed-point iteration (`optimistix.fixed_point`)
        on the accurate adaptive diffrax flow, `v ← v − J⁻¹ (exp_qa(v) − qb)`. Each
        iteration costs one integration (no Jacobians of the accurate flow) and
        converges at the rate of the predictor's error, typically in two iterations.

    The path returned is the one integrated at the last corrector iteration, so
    `endpoint_error` is measured, not estimated. Gradients of everything with respect
    to `qa`, `qb` and the metric's parameters come from optimistix's implicit adjoint
    on the corrector (the Jacobian of the accurate flow is computed only then), not
    from unrolling the iterations.

    **Arguments:**

    - `nodes`: number of equally spaced nodes of the returned path (at least 2).
    - `tol`: endpoint tolerance: `success` requires `max|q(1) − qb| <= tol`.
        Default `1e-8` (float64) / `1e-3` (float32).
    - `solver`: diffrax solver of the accurate flow; default `diffrax.Dopri8()`.
    - `rtol`, `atol`: its step-size tolerances; default `1e-10` / `1e-6`.
    - `max_steps`: corrector iterations at most (each is one integration; under
        `vmap` the batch runs as long as its slowest element). Default 8.
    - `ode_max_steps`: ODE steps at most per integration. Default 256.
    - `predictor_steps`: fixed RK steps of the predictor's flow. Default 2.
    - `predictor_iterations`: Newton iterations of the predictor. Default 3.
    """

    nodes: int = 33
    tol: float | None = None
    solver: dfx.AbstractSolver = dfx.Dopri8()
    rtol: float | None = None
    atol: float | None = None
    max_steps: int = 8
    ode_max_steps: int = 256
    predictor_steps: int = 8
    predictor_iterations: int = 3

    def __check_init__(self):
        if self.nodes < 2:
            raise ValueError(f"Shooting(nodes=...) must be at least 2, got {self.nodes}.")
        if self.max_steps < 1 or self.predictor_steps < 1:
            raise ValueError("Shooting(max_steps, predictor_steps) must be positive.")

    def integrator(self, dtype) -> Integrator:
        return Integrator(
            solver=self.solver,
            rtol=default_tolerance(dtype, 1e-10, 1e-6) if self.rtol is None else self.rtol,
            atol=default_tolerance(dtype, 1e-10, 1e-6) if self.atol is None else self.atol,
            dt0=None,
            max_steps=self.ode_max_steps,
        )

    def endpoint_tolerance(self, dtype) -> float:
        return default_tolerance(dtype, 1e-8, 1e-3) if self.tol is None else self.tol

    def predict(
        self,
        metric: Metric,
        qa: Config,
        qb: Config,
        active: BoolScalar,
        v_guess: Velocity | None,
    ) -> tuple[Velocity, Array]:
        """Stage 1: `(v0, J⁻¹)` from Newton on the cheap flow (no gradients flow here)."""
        metric, qa, qb = jtu.tree_map(jax.lax.stop_gradient, (metric, qa, qb))
        v = midpoint_guess(metric, qa, qb) if v_guess is None else jax.lax.stop_gradient(v_guess)
        v = jnp.where(active & jnp.all(jnp.isfinite(v)), v, 0.0)
        residual = functools.partial(_predictor_residual, steps=self.predictor_steps)
        tol = 0.01 * self.endpoint_tolerance(qa.dtype)
        sol = optx.root_find(
            residual,
            optx.Newton(rtol=tol, atol=tol),
            v,
            args=(metric, qa, qb, active),
            max_steps=self.predictor_iterations,
            throw=False,
        )
        v = jnp.where(jnp.all(jnp.isfinite(sol.value)), sol.value, v)
        jac = jax.jacfwd(lambda w: _rk4_endpoint(metric, qa, w, self.predictor_steps))(v)
        n = qa.shape[0]
        jac = jnp.where(active, jac, jnp.eye(n, dtype=jac.dtype))
        return v, jnp.linalg.inv(jac)

    def solve(
        self,
        metric: Metric,
        qa: Config,
        qb: Config,
        active: BoolScalar,
        v_guess: Velocity | None = None,
    ) -> Geodesic:
        dtype = qa.dtype
        integrator = self.integrator(dtype)
        tol = self.endpoint_tolerance(dtype)
        ts = jnp.linspace(0.0, 1.0, self.nodes, dtype=dtype)
        v_pred, precond = self.predict(metric, qa, qb, active, v_guess)
        precond = jnp.where(jnp.all(jnp.isfinite(precond)), precond, 0.0)
        step = functools.partial(_corrector_step, ts=ts, integrator=integrator)
        sol = optx.fixed_point(
            step,
            optx.FixedPointIteration(rtol=0.0, atol=0.01 * tol, norm=_default_float_norm),
            v_pred,
            args=(metric, qa, qb, precond, active),
            has_aux=True,
            max_steps=self.max_steps,
            throw=False,
        )
        v_last, qs, vs, status = jax.lax.stop_gradient(sol.aux)
        # The returned v0 is the iterate whose path was integrated (value), with the
        # implicit-function-theorem derivative of the fixed point (tangent).
        v0 = v_last + (sol.value - jax.lax.stop_gradient(sol.value))
        qs, vs = flow_known(metric, qa, v0, active, qs, vs, ts=ts, integrator=integrator)
        endpoint_error = jnp.max(jnp.abs(jax.lax.stop_gradient(qs[-1]) - qb))
        result = flow_result(status, qs, vs)
        # Success is judged on the measured endpoint error; if that misses, say why.
        missed = (result == RESULTS.successful) & jnp.invert(endpoint_error <= tol)
        why = RESULTS.where(
            sol.result == optx.RESULTS.successful,
            RESULTS.endpoint_mismatch,
            RESULTS.promote(sol.result),
        )
        result = RESULTS.where(missed, why, result)
        return geodesic_from_flow(
            metric, ts, qs, vs, v0, endpoint_error, sol.stats["num_steps"], result
        )
