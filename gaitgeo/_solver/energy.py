"""Direct minimisation of a discretised path energy: structured Newton, GEORCE, or any
optimistix / optax optimiser.

A discrete path is a list of node states `z_0 … z_N` (the configurations, and for the
fourth-order rule also the velocities `dq/ds`), and its energy a sum of segment
energies `e(z_k, z_{k+1})`: each segment couples two neighbouring nodes, so the
Hessian of the energy is block tridiagonal. The default solver uses that: Newton's
method with a block-tridiagonal `L D Lᵀ` factorisation, O(N m³) per iteration for
blocks of size `m`, never an `(N m)²` matrix, globalised by Levenberg–Marquardt damping
(a step is taken only if it lowers the energy), each element of a batch stopping on
its own criterion. Gradients of the result are the implicit function theorem with the
same block solve.
"""

import dataclasses
import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import optax
import optimistix as optx

from .._custom_types import Array, BoolScalar, Config, Scalar, Velocity
from .._geometry.connection import geodesic_acceleration
from .._geometry.linalg import is_positive_definite, safe_sqrt, spd_solve
from .._geometry.metric import Metric
from .._solution import RESULTS, Geodesic
from .._trace import count_trace, default_tolerance
from .base import AbstractGeodesicSolver

DISCRETISATIONS = ("midpoint", "hermite", "left")
_ORDER = {"midpoint": 2, "hermite": 4, "left": 1}
# Three-point Gauss–Legendre on [0, 1]: exact for the quartic integrand of a cubic
# segment under a constant metric. (Two points leave a zero-energy mode per segment,
# `dq/ds ∝ t² − t + 1/6`, and a singular Hessian.)
_GAUSS = (0.5 - 0.5 * math.sqrt(0.6), 0.5, 0.5 + 0.5 * math.sqrt(0.6))
_GAUSS_WEIGHTS = (5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0)


# -- discretisations -------------------------------------------------------------------


def _segment_points(za: Array, zb: Array, h: float, rule: str):
    """The rule's quadrature points of one segment: configurations `q` and `u = dq/ds`
    (each `(k, n)`, linear in the segment's end states) and their weights."""
    if rule == "hermite":
        n = za.shape[0] // 2
        qa, va, qb, vb = za[:n], za[n:], zb[:n], zb[n:]
        qs, us = [], []
        for t in _GAUSS:
            h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
            h01, h11 = -2 * t**3 + 3 * t**2, t**3 - t**2
            d00, d10 = 6 * t**2 - 6 * t, 3 * t**2 - 4 * t + 1
            d01, d11 = -6 * t**2 + 6 * t, 3 * t**2 - 2 * t
            qs.append(h00 * qa + h10 * h * va + h01 * qb + h11 * h * vb)
            us.append((d00 * qa + d01 * qb) / h + d10 * va + d11 * vb)
        return jnp.stack(qs), jnp.stack(us), _GAUSS_WEIGHTS
    where = 0.5 * (za + zb) if rule == "midpoint" else za
    return where[None], ((zb - za) / h)[None], (1.0,)


def _segment_speed2(metric: Metric, za: Array, zb: Array, h: float, rule: str):
    """`(q'ᵀ M q')` at the rule's quadrature points of one segment, and their weights."""
    q, u, weights = _segment_points(za, zb, h, rule)
    return jax.vmap(lambda x, dx: jnp.dot(dx, metric(x) @ dx))(q, u), weights


def _segment_energy(metric, za, zb, h, rule):
    speed2, weights = _segment_speed2(metric, za, zb, h, rule)
    return h * sum(w * speed2[i] for i, w in enumerate(weights))


def _segment_energy_and_length(metric, za, zb, h, rule):
    speed2, weights = _segment_speed2(metric, za, zb, h, rule)
    energy = h * sum(w * speed2[i] for i, w in enumerate(weights))
    return energy, h * sum(w * safe_sqrt(speed2[i]) for i, w in enumerate(weights))


def path_energy(metric: Metric, z: Array, rule: str = "midpoint") -> Scalar:
    """The discrete energy `Σ_k e(z_k, z_{k+1})` of node states `z`, shape `(N+1, m)`."""
    h = 1.0 / (z.shape[0] - 1)
    return jnp.sum(jax.vmap(lambda a, b: _segment_energy(metric, a, b, h, rule))(z[:-1], z[1:]))


def path_energy_and_length(metric: Metric, z: Array, rule: str = "midpoint"):
    """`(energy, length)` of node states `z` under the same rule, from one evaluation of
    the metric at the quadrature points."""
    h = 1.0 / (z.shape[0] - 1)
    energy, length = jax.vmap(lambda a, b: _segment_energy_and_length(metric, a, b, h, rule))(
        z[:-1], z[1:]
    )
    return jnp.sum(energy), jnp.sum(length)


def path_length(metric: Metric, z: Array, rule: str = "midpoint") -> Scalar:
    """The discrete length of node states `z` under the same rule."""
    return path_energy_and_length(metric, z, rule)[1]


def discrete_energy(metric: Metric, q: Array) -> Scalar:
    """`E_h = Σ_k Δ_kᵀ M(q̄_k) Δ_k / h` over the segments of a path `q` of shape `(N+1, n)`.

    `Δ_k = q_{k+1} − q_k`, `q̄_k` the segment midpoint and `h = 1/N`: the midpoint rule
    for `E = ∫ q'ᵀ M q' ds`, second-order accurate in `h`.
    """
    return path_energy(metric, q, "midpoint")


def discrete_length(metric: Metric, q: Array) -> Scalar:
    """`L_h = Σ_k √(Δ_kᵀ M(q̄_k) Δ_k)`, the midpoint-rule length of a path `q`."""
    return path_length(metric, q, "midpoint")


# -- block-tridiagonal Newton ------------------------------------------------------------


_SEGMENTS_AT_ONCE = 4


HESSIANS = ("exact", "first-derivatives")


def _segment_exact(metric, pair, h, rule):
    """Energy, gradient `(2m,)` and exact Hessian `(2m, 2m)` of one segment's energy, by
    one forward-over-reverse pass (the energy and gradient are its primal)."""
    m = pair.shape[0] // 2

    def grad_twice(p):
        e, g = jax.value_and_grad(lambda x: _segment_energy(metric, x[:m], x[m:], h, rule))(p)
        return g, (e, g)

    hess, (energy, grad) = jax.jacfwd(grad_twice, has_aux=True)(pair)
    return energy, grad, hess


def _segment_first_derivatives(metric, pair, h, rule):
    """Energy, gradient (exact) and Hessian without the metric's second derivatives of one
    segment's energy `h Σ_t w_t u_tᵀ M(q_t) u_t`, `q_t = B_t z` and `u_t = C_t z` linear
    in the segment's end states `z`:

        ∇e  = h Σ w (2 Cᵀ M u + Bᵀ Jᵀ u),
        ∇²e ≈ h Σ w (2 Cᵀ M C + 2 Cᵀ J B + 2 Bᵀ Jᵀ C),

    `J = ∂(M u)/∂q` at fixed `u` (one forward-mode Jacobian of the metric). The term
    left out, `h Bᵀ ∂²(uᵀ M u)/∂q² B`, is `O(h)` against the leading `O(1/h)`."""
    m = pair.shape[0] // 2
    q, u, weights = _segment_points(pair[:m], pair[m:], h, rule)
    # q and u are linear in the end states: B and C, each (k, n, 2m), are their Jacobians.
    B, C = jax.jacfwd(lambda p: _segment_points(p[:m], p[m:], h, rule)[:2])(pair)

    def metric_twice(x):  # M(x) as the output and, for its primal, as the aux
        mx = metric(x)
        return mx, mx

    dM, M = jax.vmap(jax.jacfwd(metric_twice, has_aux=True))(q)
    J = jnp.einsum("tikj,tk->tij", dM, u)  # dM[t, i, k, j] = ∂_j M_ik at q_t
    w = h * jnp.asarray(weights, pair.dtype)
    Mu = jnp.einsum("tik,tk->ti", M, u)
    grad = jnp.einsum("t,tia,ti->a", 2 * w, C, Mu) + jnp.einsum("t,tja,tij,ti->a", w, B, J, u)
    CJB = jnp.einsum("tia,tij,tjb->ab", C, J * w[:, None, None], B)
    hess = 2 * jnp.einsum("tia,tij,tjb->ab", C, M * w[:, None, None], C) + 2 * (CJB + CJB.T)
    return jnp.dot(w, jnp.einsum("ti,ti->t", u, Mu)), grad, hess


class EnergyBlocks(eqx.Module):
    """The discrete energy of a path and its Newton model, from one evaluation of the
    metric (and its derivatives) at the quadrature points: `energy`, `grad` `(N+1, m)`
    and the Hessian's diagonal `(N+1, m, m)` and super-diagonal `(N, m, m)` blocks,
    pinned entries (`free == 0`) turned into identity rows."""

    energy: Scalar
    grad: Array
    diag: Array
    upper: Array


def energy_blocks(metric, z, free, rule, hessian="exact") -> EnergyBlocks:
    """The energy and its gradient and Hessian blocks (module notes), with pinned entries
    (`free == 0`) turned into identity rows: the Newton step leaves them where they are.
    `hessian` is one of `HESSIANS` (the energy and gradient are exact either way)."""
    h = 1.0 / (z.shape[0] - 1)
    m = z.shape[1]
    segment = _segment_exact if hessian == "exact" else _segment_first_derivatives
    pairs = jnp.concatenate([z[:-1], z[1:]], axis=1)
    # Segments go `_SEGMENTS_AT_ONCE` at a time: all at once, the second derivatives of
    # a URDF tree's mass matrix held ~3 MiB of buffers per problem at 17 nodes (6
    # joints), 12 GB for a batch of 4096.
    e_seg, g_seg, h_seg = jax.lax.map(  # (N,), (N, 2m), (N, 2m, 2m)
        lambda p: segment(metric, p, h, rule), pairs, batch_size=min(_SEGMENTS_AT_ONCE, len(pairs))
    )
    zero = jnp.zeros((1, m), z.dtype)
    grad = jnp.concatenate([g_seg[:, :m], zero]) + jnp.concatenate([zero, g_seg[:, m:]])
    zero_m = jnp.zeros((1, m, m), z.dtype)
    diag = jnp.concatenate([h_seg[:, :m, :m], zero_m]) + jnp.concatenate([zero_m, h_seg[:, m:, m:]])
    upper = h_seg[:, :m, m:]
    mask = free[:, :, None] * free[:, None, :]
    diag = diag * mask + jax.vmap(jnp.diag)(1.0 - free)
    upper = upper * free[:-1, :, None] * free[1:, None, :]
    return EnergyBlocks(jnp.sum(e_seg), grad * free, diag, upper)


def _blocks(metric, z, free, rule, hessian="exact"):
    """`(grad, diag, upper)` of [`energy_blocks`][]."""
    b = energy_blocks(metric, z, free, rule, hessian)
    return b.grad, b.diag, b.upper


def block_tridiagonal_factor(diag: Array, upper: Array):
    """The Schur complements `S_0 = D_0`, `S_k = D_k − B_{k−1}ᵀ S_{k−1}⁻¹ B_{k−1}` of a
    symmetric block-tridiagonal matrix (diagonal blocks `(K, m, m)`, super-diagonal
    blocks `(K−1, m, m)`), and whether all are positive definite (the matrix is SPD)."""

    def step(s_prev, inputs):
        d, b = inputs  # b couples the previous block to this one
        s = d - b.T @ spd_solve(s_prev, b)
        return s, s

    _, rest = jax.lax.scan(step, diag[0], (diag[1:], upper))
    schur = jnp.concatenate([diag[:1], rest])
    ok = jnp.all(jax.vmap(is_positive_definite)(schur))
    return schur, ok


def block_tridiagonal_apply(schur: Array, upper: Array, rhs: Array) -> Array:
    """`A⁻¹ rhs` from the Schur complements of [`block_tridiagonal_factor`][]: block
    forward elimination and back substitution as two `lax.scan`s, linear in `rhs` (so
    JAX transposes it)."""

    def forward(y_prev, inputs):
        s_prev, b, r = inputs
        y = r - b.T @ spd_solve(s_prev, y_prev)
        return y, y

    _, y_rest = jax.lax.scan(forward, rhs[0], (schur[:-1], upper, rhs[1:]))
    ys = jnp.concatenate([rhs[:1], y_rest])

    def backward(x_next, inputs):
        s, y, b = inputs  # b couples this block to the next
        x = spd_solve(s, y - b @ x_next)
        return x, x

    x_last = spd_solve(schur[-1], ys[-1])
    _, x_rest = jax.lax.scan(backward, x_last, (schur[:-1], ys[:-1], upper), reverse=True)
    return jnp.concatenate([x_rest, x_last[None]])


def block_tridiagonal_solve(diag: Array, upper: Array, rhs: Array):
    """Solve `A x = rhs` for a symmetric positive-definite block-tridiagonal `A` (block
    `L D Lᵀ`, the block Thomas algorithm): O(K m³), never the `(K m)²` matrix.

    Returns `(x, ok)`; `ok` is false if a Schur complement is not positive definite
    (the matrix is not SPD).
    """
    schur, ok = block_tridiagonal_factor(diag, upper)
    return block_tridiagonal_apply(schur, upper, rhs), ok


def _newton(method, metric, z0, free, active):
    """Damped Newton on the discrete energy; returns `(z, iterations, converged)`."""
    rule = method.discretisation
    dtype = z0.dtype
    tol = method.tolerance(dtype)

    def energy(z):
        return path_energy(metric, z, rule)

    def cond(carry):
        _, _, _, it, done = carry
        return active & jnp.invert(done) & (it < method.max_steps)

    def body(carry):
        z, e, lam, it, _ = carry
        grad, diag, upper = _blocks(metric, z, free, rule, method.hessian)
        scale = jnp.maximum(jnp.max(jnp.abs(jnp.diagonal(diag, axis1=1, axis2=2))), 1e-30)
        damped = diag + (lam * scale) * jax.vmap(jnp.diag)(free)
        step, ok = block_tridiagonal_solve(damped, upper, -grad)
        trial = z + step
        e_trial = energy(trial)
        finite = jnp.all(jnp.isfinite(step)) & jnp.isfinite(e_trial)
        better = ok & finite & (e_trial <= e + 1e-14 * jnp.abs(e))
        small = jnp.max(jnp.abs(step)) <= tol
        z = jnp.where(better, trial, z)
        e = jnp.where(better, e_trial, e)
        lam = jnp.where(better, jnp.maximum(lam * 0.1, 1e-12), jnp.minimum(lam * 10.0, 1e12))
        done = (better & small) | jnp.invert(jnp.isfinite(lam))
        return z, e, lam, it + 1, done

    init = (z0, energy(z0), jnp.asarray(1e-6, dtype), jnp.array(0), jnp.array(False))
    z, _, _, it, done = jax.lax.while_loop(cond, body, init)
    return z, it, done


def _georce(method, metric, z0, free, active):
    """GEORCE (Rygaard & Hauberg 2025): each iteration solves the linear–quadratic
    surrogate of the discrete energy in closed form (metric frozen at the current path,
    its dependence on the nodes linearised) and line-searches towards it."""
    rule = method.discretisation
    n = z0.shape[1]
    segments = z0.shape[0] - 1
    h = 1.0 / segments
    tol = method.tolerance(z0.dtype)
    qa, qb = z0[0], z0[-1]

    def energy(z):
        return path_energy(metric, z, rule)

    def where_metric(z):
        return 0.5 * (z[:-1] + z[1:]) if rule == "midpoint" else z[:-1]

    def cond(carry):
        _, _, it, done = carry
        return active & jnp.invert(done) & (it < method.max_steps)

    def body(carry):
        z, e, it, _ = carry
        u = jnp.diff(z, axis=0)  # controls: z_{k+1} = z_k + u_k
        g = jax.vmap(metric)(where_metric(z))  # (N, n, n), frozen
        # ν_k = ∂E/∂z_k with the controls held fixed, for the interior nodes.
        nu = jax.grad(lambda x: path_energy_fixed_u(metric, x, u, h, rule))(z)[1:-1]
        ginv = jax.vmap(lambda m: spd_solve(m, jnp.eye(n, dtype=m.dtype)))(g)
        # u_k = −(h/2) G_k⁻¹ (μ + Σ_{j>k} ν_j); Σ u_k = qb − qa fixes μ.
        tail = jnp.concatenate([jnp.cumsum(nu[::-1], axis=0)[::-1], jnp.zeros((1, n), z.dtype)])
        total = jnp.sum(ginv, axis=0)
        rhs = -2.0 / h * (qb - qa) - jnp.einsum("kij,kj->i", ginv, tail)
        mu = spd_solve(total, rhs)
        u_new = -0.5 * h * jnp.einsum("kij,kj->ki", ginv, mu + tail)
        z_new = jnp.concatenate([qa[None], qa + jnp.cumsum(u_new, axis=0)])
        z_new = z_new.at[-1].set(qb)

        def trial(alpha):
            return energy(z + alpha * (z_new - z))

        # Backtracking on the energy (Armijo-free halving; GEORCE's own line search).
        def ls_cond(c):
            alpha, e_a, k = c
            return (e_a > e) & (k < 20)

        def ls_body(c):
            alpha, _, k = c
            return 0.5 * alpha, trial(0.5 * alpha), k + 1

        alpha, e_a, _ = jax.lax.while_loop(ls_cond, ls_body, (1.0, trial(1.0), 0))
        step = alpha * (z_new - z)
        ok = jnp.isfinite(e_a) & (e_a <= e)
        z = jnp.where(ok, z + step, z)
        done = jnp.invert(ok) | (jnp.max(jnp.abs(step)) <= tol)
        return z, jnp.where(ok, e_a, e), it + 1, done

    z, _, it, done = jax.lax.while_loop(
        cond, body, (z0, energy(z0), jnp.array(0), jnp.array(False))
    )
    # GEORCE stops on a small step; count as converged only if that is why it stopped.
    return z, it, done & (it < method.max_steps)


def path_energy_fixed_u(metric, z, u, h, rule):
    """The energy as a function of the nodes with the controls `u` held fixed."""
    where = 0.5 * (z[:-1] + z[1:]) if rule == "midpoint" else z[:-1]
    return jnp.sum(jax.vmap(lambda q, du: jnp.dot(du, metric(q) @ du))(where, u)) / h


# -- the implicit function theorem, with the same block solve ---------------------------


@eqx.filter_custom_jvp
def _optimum(method, metric, z, free):
    """`z`, promised to be a stationary point of the discrete energy, with its derivative."""
    del method, metric, free
    return z


@_optimum.def_jvp
def _optimum_jvp(primals, tangents):
    """`dz = t_pin − H⁻¹ ∂g/∂(θ, z_pinned) · (dθ, t_pin)`, `g` the gradient on the free
    entries: the pinned end configurations move with `qa`, `qb`, the rest by the
    implicit function theorem. One JVP of the gradient and one block solve: linear in
    the tangents, so JAX transposes it."""
    count_trace("energy_jvp")
    method, metric, z, free = primals
    _, t_metric, t_z, _ = tangents
    rule = method.discretisation
    t_pin = jnp.zeros_like(z) if t_z is None else t_z * (1.0 - free)
    _, diag, upper = _blocks(metric, z, free, rule)
    t_metric = jtu.tree_map(lambda _: None, metric) if t_metric is None else t_metric

    def grad_free(m, zz):
        return jax.grad(lambda x: path_energy(m, x, rule))(zz) * free

    _, dg = eqx.filter_jvp(grad_free, (metric, z), (t_metric, t_pin))
    schur, _ = block_tridiagonal_factor(diag, upper)
    step = block_tridiagonal_apply(schur, upper, -dg)
    return z, t_pin + step * free


class EnergyMinimisation(AbstractGeodesicSolver):
    """Minimise a discretised path energy over the free node states.

    The path has `nodes` equally spaced nodes from `qa` to `qb` (ends clamped) and
    starts from the straight line in joint space, which makes the method robust where
    shooting from a poor guess is not; it integrates no ODE.

    **Discretisations** (`discretisation=`):

    - `"midpoint"` (default): `Σ_k Δ_kᵀ M(q̄_k) Δ_k / h`, [`gaitgeo.discrete_energy`][];
        nodes converge at second order in the spacing.
    - `"hermite"`: the node velocities are unknowns too; each segment is the cubic
        Hermite interpolant of its end states and its energy is integrated by
        three-point Gauss quadrature: fourth order.
    - `"left"`: the metric at the left node of each segment, GEORCE's rule: first order.

    **Solvers** (`solver=`):

    - `None` (default): Newton's method on the block-tridiagonal Hessian (see the
        module notes), Levenberg–Marquardt damped, O(nodes · m³) per iteration.
    - `"georce"`: GEORCE's closed-form linear–quadratic step and line search
        (midpoint or left rule).
    - any optimistix minimiser; any optimistix root finder (applied to the gradient,
        e.g. `optimistix.Newton` with the dense Hessian); or an optax
        `GradientTransformation` (wrapped in `optimistix.OptaxMinimiser`).

    With `error_estimate=True` (default) the problem is solved again on every other node
    (warm-started, a couple of Newton iterations) and Richardson's estimate
    `max|q_N − q_{N/2}| / (2^p − 1)` at the shared nodes is `Geodesic.error_estimate`
    (this needs an even number of segments). Success means what it means for every
    method: converged, and within the stated accuracy by the method's own estimate;
    a converged path whose estimate exceeds `accuracy` is
    `RESULTS.discretisation_error`, with its estimate. To have the discrete solution
    whatever its error, ask for it: `accuracy=float("inf")` (the estimate is still
    reported) or `error_estimate=False` (no estimate; success means converged).
    Gradients with respect to `qa`, `qb` and metric parameters come from the implicit
    function theorem (structured Newton and GEORCE: the block solve; optimistix
    solvers: optimistix's implicit adjoint).

    **Arguments:**

    - `nodes`: number of nodes, ends included (at least 3).
    - `discretisation`: see above.
    - `solver`: see above.
    - `tol`: convergence tolerance on the step (max-norm of the node change). Default
        `1e-10` (float64) / `1e-5` (float32); optimistix solvers use it as rtol/atol.
    - `max_steps`: iterations at most. Default 50 (Newton, GEORCE); 512 otherwise.
    - `error_estimate`: whether to compute the Richardson estimate.
    - `accuracy`: the largest `error_estimate` (joint units: rad, m) that counts as
        success. Default `1e-4` (float64) / `1e-3` (float32).
    - `hessian`: for the structured Newton solver, `"exact"` (default: quadratic
        convergence) or `"first-derivatives"`: the Hessian without the metric's second
        derivatives, whose term is `O(h²)` relative to the rest (`h` the node spacing),
        so convergence is linear at a rate of that order. It needs one forward-mode
        Jacobian of the metric instead of forward-over-reverse, which matters for a
        URDF tree's mass matrix: on the Talos 6-joint leg the Hessian blocks compile
        2.4x and run 5x faster, and the default method (whose warm start uses it)
        compiles 1.8x faster. The gradient, the stopping test and the
        implicit-function-theorem derivatives stay exact.

    `v_guess` is not used: the initial path is always the straight line.
    """

    nodes: int = 33
    discretisation: str = "midpoint"
    solver: Any = None
    tol: float | None = None
    max_steps: int | None = None
    error_estimate: bool = True
    accuracy: float | None = None
    hessian: str = "exact"

    def __check_init__(self):
        if self.hessian not in HESSIANS:
            raise ValueError(
                f"EnergyMinimisation(hessian=...) must be one of {HESSIANS}, got {self.hessian!r}."
            )
        if self.hessian != "exact" and self.solver is not None:
            raise ValueError(
                "EnergyMinimisation(hessian=...) applies to the structured Newton solver "
                f"(solver=None); got solver={self.solver!r}."
            )
        if self.nodes < 3:
            raise ValueError(
                f"EnergyMinimisation(nodes=...) needs at least 3 nodes, got {self.nodes}."
            )
        if self.discretisation not in DISCRETISATIONS:
            raise ValueError(
                f"EnergyMinimisation(discretisation=...) must be one of {DISCRETISATIONS}, "
                f"got {self.discretisation!r}."
            )
        if self.error_estimate and (self.nodes - 1) % 2:
            raise ValueError(
                f"EnergyMinimisation(error_estimate=True) halves the segments, so nodes - 1 "
                f"must be even; got nodes={self.nodes}. Pass error_estimate=False or an odd "
                "number of nodes."
            )
        if self.solver == "georce" and self.discretisation == "hermite":
            raise ValueError("GEORCE works on node positions: use 'midpoint' or 'left'.")
        if not (
            self.solver is None
            or self.solver == "georce"
            or isinstance(
                self.solver,
                (optx.AbstractMinimiser, optx.AbstractRootFinder, optax.GradientTransformation),
            )
        ):
            raise TypeError(
                "EnergyMinimisation(solver=...) must be None (structured Newton), "
                "'georce', an optimistix minimiser or root finder, or an optax "
                f"GradientTransformation; got {type(self.solver).__name__}."
            )

    @property
    def order(self) -> int:
        return _ORDER[self.discretisation]

    @property
    def iteration_cap(self) -> int:
        if self.max_steps is not None:
            return self.max_steps
        return 50 if self.solver is None or self.solver == "georce" else 512

    def tolerance(self, dtype) -> float:
        return default_tolerance(dtype, 1e-10, 1e-5) if self.tol is None else self.tol

    def accuracy_target(self, dtype) -> float:
        if self.accuracy is None:
            return default_tolerance(dtype, 1e-4, 1e-3)
        return self.accuracy

    def _initial(self, qa, qb, nodes):
        s = jnp.linspace(0.0, 1.0, nodes, dtype=qa.dtype)
        line = qa + s[:, None] * (qb - qa)
        n = qa.shape[0]
        if self.discretisation == "hermite":
            z = jnp.concatenate([line, jnp.broadcast_to(qb - qa, line.shape)], axis=1)
            free = jnp.ones_like(z).at[0, :n].set(0.0).at[-1, :n].set(0.0)
        else:
            z = line
            free = jnp.ones_like(z).at[0].set(0.0).at[-1].set(0.0)
        return z, free

    def _minimise(self, metric, qa, qb, active, nodes, start=None):
        z0, free = self._initial(qa, qb, nodes)
        method = dataclasses.replace(self, max_steps=self.iteration_cap)
        begin = z0 if start is None else jnp.where(free == 0, z0, start)
        if self.solver is None:
            z, it, ok = _newton(method, metric, begin, free, active)
        elif self.solver == "georce":
            z, it, ok = _georce(method, metric, begin, free, active)
        else:
            return self._optimistix(metric, qa, qb, z0, free, active)
        # The pinned entries carry the tangents of qa and qb; the free ones get theirs
        # from the implicit function theorem.
        pinned = jax.lax.stop_gradient(z) * free + z0 * (1.0 - free)
        z = _optimum(method, metric, pinned, free)
        result = RESULTS.where(ok, RESULTS.successful, RESULTS.nonlinear_max_steps_reached)
        return z, it, result

    def _optimistix(self, metric, qa, qb, z0, free, active):
        tol = self.tolerance(qa.dtype)
        solver = self.solver
        if isinstance(solver, optax.GradientTransformation):
            solver = optx.OptaxMinimiser(solver, rtol=tol, atol=tol)
        common = dict(args=(metric, qa, qb, self.discretisation), max_steps=self.iteration_cap)
        x0 = z0[1:-1] if self.discretisation != "hermite" else z0
        if isinstance(solver, optx.AbstractMinimiser):
            sol = optx.minimise(_energy_of_free, solver, x0, throw=False, **common)
        else:
            sol = optx.root_find(_gradient_of_free, solver, x0, throw=False, **common)
        x = jnp.where(active, sol.value, x0)
        z = _assemble(x, qa, qb, self.discretisation)
        return z, sol.stats["num_steps"], RESULTS.promote(sol.result)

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
        n = qa.shape[0]
        rule = self.discretisation
        z, iterations, result = self._minimise(metric, qa, qb, active, self.nodes)
        q = z[:, :n]
        s = jnp.linspace(0.0, 1.0, self.nodes, dtype=dtype)
        if rule == "hermite":
            v = z[:, n:]
        else:
            v = _node_velocities(q, 1.0 / (self.nodes - 1))
        accel = jax.vmap(lambda a, b: geodesic_acceleration(metric, a, b))(q, v)
        energy = path_energy(metric, z, rule)
        length = path_length(metric, z, rule)
        if self.error_estimate:
            coarse = dataclasses.replace(self, nodes=(self.nodes + 1) // 2, error_estimate=False)
            fixed = jax.lax.stop_gradient((metric, qa, qb, z))
            zc, _, _ = coarse._minimise(*fixed[:3], active, coarse.nodes, start=fixed[3][::2])
            estimate = jnp.max(jnp.abs(jax.lax.stop_gradient(q[::2]) - zc[:, :n])) / (
                2**self.order - 1
            )
            rough = (result == RESULTS.successful) & jnp.invert(
                estimate <= self.accuracy_target(dtype)
            )
            result = RESULTS.where(rough, RESULTS.discretisation_error, result)
        else:
            estimate = jnp.zeros((), dtype)
        mid = 0.5 * (q[1:] + q[:-1])
        finite = jnp.all(jnp.isfinite(z)) & jnp.isfinite(energy)
        result = RESULTS.where(finite, result, RESULTS.nonfinite)
        result = metric.admissibility(jnp.concatenate([q, mid]), result)
        return Geodesic(
            s=s,
            q=q,
            v=v,
            a=accel,
            v0=v[0],
            length=length,
            energy=energy,
            endpoint_error=jnp.zeros((), dtype),
            error_estimate=estimate,
            iterations=jnp.asarray(iterations, dtype=jnp.int32),
            evaluations=jnp.zeros((), jnp.int32),
            result=result,
            success=result == RESULTS.successful,
        )


def _assemble(x, qa, qb, rule):
    if rule == "hermite":
        n = qa.shape[0]
        return x.at[0, :n].set(qa).at[-1, :n].set(qb)
    return jnp.concatenate([qa[None], x, qb[None]])


def _energy_of_free(x, args):
    metric, qa, qb, rule = args
    return path_energy(metric, _assemble(x, qa, qb, rule), rule)


def _gradient_of_free(x, args):
    return jax.grad(_energy_of_free)(x, args)


def _node_velocities(q: Array, h: float) -> Array:
    """Second-order finite differences: central inside, one-sided at the two ends."""
    first = (-3.0 * q[0] + 4.0 * q[1] - q[2]) / (2.0 * h)
    last = (3.0 * q[-1] - 4.0 * q[-2] + q[-3]) / (2.0 * h)
    inner = (q[2:] - q[:-2]) / (2.0 * h)
    return jnp.concatenate([first[None], inner, last[None]])
