"""Minimum-effort motions: the reference every planner is measured against.

`minimum_effort(model, qa, qb, duration)` finds the motion from `qa` to `qb` in
`duration` seconds that minimises an effort integral, `∫ τᵀτ dt` by default, under the
robot's full dynamics (gravity included), with the end velocities fixed or free.

**Transcription.** Legendre–Gauss–Lobatto pseudo-spectral collocation: the motion is one
polynomial of degree `nodes − 1` per joint, held by its values at the LGL nodes, whose
velocities and accelerations are exact (the spectral differentiation matrix `D` and
`D²`). The integral is Gauss–Legendre quadrature on `points` (default `2 · nodes`) points
where the polynomial is evaluated: quadrature at the nodes alone lets the optimiser
hide torque between them. gaitgeo's robots are fully actuated, so the dynamics
constraint `M(q)q̈ + C(q, q̇)q̇ + G(q) = τ` is satisfied exactly by *defining* the torques
through the inverse dynamics: what remains are linear
constraints (end positions; end velocities when fixed), which are eliminated with a
null-space basis, leaving an unconstrained problem in the free nodal values. Its KKT
conditions are `∇J = 0` in those coordinates.

**Solver.** Newton's method on those KKT conditions (an `optimistix.AbstractRootFinder`,
run by `optimistix.root_find`), globalised by Levenberg–Marquardt damping (Cholesky,
raised until positive definite), since the problem is not convex under gravity. The
exact Hessian is assembled from per-point Hessians of the integrand with respect to
`(q, q̇, q̈)` at each quadrature point (each `3n × 3n`), because the collocation couples
points only linearly: this is much cheaper than differentiating the whole gradient.
Optima are local: several starts (`guess=`) can reach different ones.
Gradients of the result with respect to the model, the boundary states and the duration
are implicit (`optimistix.ImplicitAdjoint`), so design studies can differentiate through
the optimum.

Joint limits are *checked* on the optimum, not enforced: a result that leaves them gets a
result code, not a silently infeasible motion.
"""

import abc
import functools
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._ahead import Program
from ._checks import check_config, check_duration
from ._custom_types import Array, Config, Scalar
from ._motion.trajectory import AbstractTrajectory
from ._sharding import map_rows, padded_rows, row_sharding
from ._solution import RESULTS
from ._trace import count_trace, is_traced, strong_types
from .models._base import AbstractRobotModel
from .models._motor import ActuatedModel, MotorModel

__all__ = [
    "AbstractCost",
    "TorqueSquared",
    "CopperLoss",
    "MechanicalWork",
    "WeightedTorqueSquared",
    "EffortIntegrand",
    "COSTS",
    "Optimum",
    "CollocationTrajectory",
    "lgl_nodes",
    "minimum_effort",
    "minimum_effort_program",
    "minimum_effort_batch",
    "halving",
    "restart_ladders",
    "EffortOptions",
    "solve_with",
]


# -- costs ----------------------------------------------------------------------------


class AbstractCost(eqx.Module):
    """An effort integrand `φ(τ, q̇)`: the cost is `∫ φ dt` over the motion."""

    @abc.abstractmethod
    def __call__(self, torque: Array, velocity: Array) -> Scalar:
        """The integrand at one instant, from the joint torques (N m) and velocities."""

    def compiled_form(self, n_joints: int, dtype) -> "AbstractCost":
        """The same integrand as the solver compiles it. Costs that are one function of
        different data (`∫τᵀτ dt`, copper loss and smoothed work are all an
        [`EffortIntegrand`][]) return one class holding that data as arrays, so that
        they share one compiled program. A cost of its own keeps its own program."""
        return self


class EffortIntegrand(AbstractCost):
    """`∫ Σ aᵢ τᵢ² + bᵢ (√((τᵢ q̇ᵢ)² + ε²) − ε) dt`: the one form that gaitgeo's costs
    compile to ([`TorqueSquared`][], [`CopperLoss`][], [`WeightedTorqueSquared`][] and
    [`MechanicalWork`][] are its weights `a`, `b` (shape `(n,)`) and smoothing `ε`), so
    that every one of them runs the same compiled program."""

    torque_weights: Array
    work_weights: Array
    smoothing: Array

    def __call__(self, torque, velocity):
        p = torque * velocity
        eps = self.smoothing
        work = jnp.sqrt(p**2 + eps**2) - eps
        return jnp.sum(self.torque_weights * torque**2) + jnp.sum(self.work_weights * work)


def _integrand(torque_weights, work_weights, smoothing, n_joints, dtype) -> EffortIntegrand:
    def weights(w):
        return jnp.broadcast_to(jnp.asarray(w, dtype), (n_joints,))

    return EffortIntegrand(
        weights(torque_weights), weights(work_weights), jnp.asarray(smoothing, dtype)
    )


class WeightedTorqueSquared(AbstractCost):
    """`∫ Σ wᵢ τᵢ² dt` with per-joint weights `w` (shape `(n,)`)."""

    weights: Array

    def __call__(self, torque, velocity):
        return jnp.sum(self.weights * torque**2)

    def compiled_form(self, n_joints, dtype):
        return _integrand(self.weights, 0.0, 1.0, n_joints, dtype)


class TorqueSquared(AbstractCost):
    """`∫ τᵀτ dt` (N² m² s): the `torque_sq` measure of [`gaitgeo.effort`][]."""

    def __call__(self, torque, velocity):
        return jnp.sum(torque**2)

    def compiled_form(self, n_joints, dtype):
        return _integrand(1.0, 0.0, 1.0, n_joints, dtype)


class CopperLoss(AbstractCost):
    """`∫ Σ R iᵢ² dt` (J) with `i = τ / (k_t N η)`: the `copper_loss` measure."""

    motor: MotorModel = MotorModel()

    def __call__(self, torque, velocity):
        i = self.motor.current(torque)
        return jnp.sum(jnp.broadcast_to(jnp.asarray(self.motor.resistance), i.shape) * i**2)

    def compiled_form(self, n_joints, dtype):
        unit = self.motor.current(jnp.ones(n_joints, dtype))  # A per N m, per joint
        r = jnp.broadcast_to(jnp.asarray(self.motor.resistance, dtype), (n_joints,))
        return _integrand(r * unit**2, 0.0, 1.0, n_joints, dtype)


class MechanicalWork(AbstractCost):
    """`∫ Σ |τᵢ q̇ᵢ| dt` (J, no regeneration), with the absolute value smoothed as
    `√(p² + ε²) − ε` so that Newton's method applies. `smoothing` is `ε` (W); the
    smoothed cost is below the true work by at most `ε` times the duration per joint."""

    smoothing: float = 1e-2

    def __call__(self, torque, velocity):
        p = torque * velocity
        eps = jnp.asarray(self.smoothing, p.dtype)
        return jnp.sum(jnp.sqrt(p**2 + eps**2) - eps)

    def compiled_form(self, n_joints, dtype):
        return _integrand(0.0, 1.0, self.smoothing, n_joints, dtype)


#: The Newton Hessians of `minimum_effort(..., hessian=...)`.
HESSIANS = ("exact", "gauss-newton")

#: Cost names accepted by `minimum_effort(..., cost=...)`.
COSTS = {"torque_sq": TorqueSquared, "copper_loss": CopperLoss, "work": MechanicalWork}


def _as_cost(cost, model) -> AbstractCost:
    """`cost` as an [`AbstractCost`][gaitgeo.optimal.AbstractCost]: a name of
    [`COSTS`][gaitgeo.optimal.COSTS] (copper loss through the model's motors where it
    has them), or the cost itself."""
    if isinstance(cost, AbstractCost):
        return cost
    if cost == "copper_loss" and isinstance(model, ActuatedModel):
        return CopperLoss(model.motor)
    if isinstance(cost, str) and cost in COSTS:
        return COSTS[cost]()
    raise ValueError(
        f"cost must be one of {sorted(COSTS)} or a gaitgeo.optimal.AbstractCost, got {cost!r}."
    )


# -- the transcription ------------------------------------------------------------------


@functools.lru_cache(maxsize=32)
def lgl_nodes(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Legendre–Gauss–Lobatto nodes `x` on `[−1, 1]` (ascending), quadrature weights `w`
    and the differentiation matrix `D` (`p′(x) = D p(x)` for polynomials of degree < n)."""
    if n < 2:
        raise ValueError(f"LGL collocation needs at least 2 nodes, got {n}.")
    leg = np.polynomial.legendre
    c = np.zeros(n)
    c[-1] = 1.0  # P_{n-1}
    interior = np.sort(np.real(leg.legroots(leg.legder(c)))) if n > 2 else np.zeros(0)
    # One Newton polish of the interior roots of P'_{n-1} (legroots is a companion eig).
    d1, d2 = leg.legder(c), leg.legder(c, 2)
    if n > 2:
        interior = interior - leg.legval(interior, d1) / leg.legval(interior, d2)
    x = np.concatenate([[-1.0], interior, [1.0]])
    pn = leg.legval(x, c)
    w = 2.0 / (n * (n - 1) * pn**2)
    # Barycentric weights and D with the negative-sum trick on the diagonal.
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    bary = 1.0 / np.prod(diff, axis=1)
    D = (bary[None, :] / bary[:, None]) / diff
    np.fill_diagonal(D, 0.0)
    np.fill_diagonal(D, -D.sum(axis=1))
    return x, w, D


@functools.lru_cache(maxsize=64)
def _transcription(n: int, m: int, fix_a: bool, fix_b: bool):
    """Constant matrices of the transcription (NumPy, float64), of the same shapes for
    every end condition, so that one compiled program serves them all.

    Nodal values `Q = E0 ⊗ qa + E1 ⊗ qb + Ev (va, vb)ᵀ T/2 + R Y`, where `Y` are the
    free coordinates: the first columns of `R` are an orthonormal basis of the interior
    values that leave the end positions and the fixed end velocities unchanged, and the
    rest (one per fixed end velocity) are zero, with `free` zero there. `Ev`'s column
    for a free end is zero.
    """
    x, w, D = lgl_nodes(n)
    ends = [r for r, fixed in ((0, fix_a), (n - 1, fix_b)) if fixed]
    A = D[ends][:, 1:-1]  # (fixed, n-2): velocity rows on the interior values
    if A.shape[0]:
        pinv = np.linalg.pinv(A)
        _, _, vt = np.linalg.svd(A)
        null = vt[A.shape[0] :].T
    else:
        pinv = np.zeros((n - 2, 0))
        null = np.eye(n - 2)
    E0 = np.zeros(n)
    E1 = np.zeros(n)
    E0[0], E1[-1] = 1.0, 1.0
    E0[1:-1] = -pinv @ D[ends, 0] if ends else 0.0
    E1[1:-1] = -pinv @ D[ends, -1] if ends else 0.0
    Ev = np.zeros((n, 2))
    columns = [c for c, fixed in ((0, fix_a), (1, fix_b)) if fixed]
    Ev[1:-1, columns] = pinv
    R = np.zeros((n, n - 2))
    R[1:-1, : null.shape[1]] = null
    free = np.zeros(n - 2)
    free[: null.shape[1]] = 1.0
    Vinv = np.linalg.inv(np.polynomial.legendre.legvander(x, n - 1))  # values -> Legendre
    # Quadrature: Gauss–Legendre points z (m of them), where the polynomial and its first
    # two derivatives are evaluated from the nodal values: S0 q, S1 q, S2 q.
    z, wz = np.polynomial.legendre.leggauss(m)
    S0 = np.polynomial.legendre.legvander(z, n - 1) @ Vinv
    return dict(
        x=x,
        w=wz,
        E0=E0,
        E1=E1,
        Ev=Ev,
        R=R,
        free=free,
        Vinv=Vinv,
        D=D,
        S=np.stack([S0, S0 @ D, S0 @ D @ D]),
    )


class _Problem(eqx.Module):
    """One minimum-effort problem: `args` of the root find."""

    model: AbstractRobotModel
    cost: AbstractCost
    qa: Array
    qb: Array
    va: Array  # zero where that end is free (its column of `Ev` is zero)
    vb: Array
    duration: Array
    tr: dict
    gauss_newton: bool = eqx.field(static=True, default=False)

    def positions(self, y: Array) -> Array:
        tr, T = self.tr, self.duration
        q = jnp.outer(tr["E0"], self.qa) + jnp.outer(tr["E1"], self.qb) + tr["R"] @ y
        return q + tr["Ev"] @ (jnp.stack([self.va, self.vb]) * (T / 2))

    def _pinned(self, y: Array) -> Array:
        """`½ Σ y²` over the coordinates that are not free (zero columns of `R`): it
        holds them at zero with unit curvature, so that the Hessian and the implicit
        adjoint's Jacobian stay nonsingular."""
        return 0.5 * jnp.sum((1 - self.tr["free"])[:, None] * y**2)

    def _scales(self):
        s = 2 / self.duration
        return jnp.stack([jnp.ones_like(s), s, s**2])

    def states(self, q: Array) -> Array:
        """`(points, 3, n)`: `(q, q̇, q̈)` at every quadrature point."""
        x = jnp.einsum("p,pkj,ja->kpa", self._scales(), self.tr["S"], q)
        return x

    def node_cost(self, x: Array, weight: Scalar) -> Scalar:
        tau = self.model.inverse_dynamics(x[0], x[1], x[2])
        return (self.duration / 2) * weight * self.cost(tau, x[1])

    def objective(self, y: Array) -> Scalar:
        x = self.states(self.positions(y))
        return jnp.sum(jax.vmap(self.node_cost)(x, self.tr["w"])) + self._pinned(y)

    def value_grad_hess(self, y: Array):
        """`J`, `∇J` and the exact `∇²J` in the free coordinates, from per-node
        derivatives: `x_k = Σ_p L_p[k] Y + x0_k` is linear in `Y`."""
        tr = self.tr
        L = jnp.einsum("p,pkj,jl->pkl", self._scales(), tr["S"], tr["R"])  # (3, points, free)
        x = self.states(self.positions(y))

        local = self._gauss_newton_point if self.gauss_newton else self._exact_point
        f, g, h = jax.vmap(local)(x, tr["w"])  # (N,), (N, 3, n), (N, 3, n, 3, n)
        pinned = jnp.broadcast_to((1 - tr["free"])[:, None], y.shape)
        grad = jnp.einsum("pkj,kpa->ja", L, g) + pinned * y
        tmp = jnp.einsum("kparb,rkl->kpalb", h, L)
        hess = jnp.einsum("pkj,kpalb->jalb", L, tmp)
        m, n = y.shape
        hess = hess.reshape(m * n, m * n) + jnp.diag(pinned.reshape(m * n))
        return jnp.sum(f) + self._pinned(y), grad, hess

    def _exact_point(self, xk: Array, wk: Scalar):
        """One point's cost, gradient and exact Hessian in `(q, q̇, q̈)`: forward over
        reverse through the inverse dynamics (their second derivatives)."""

        def grad_twice(z):  # the value and gradient ride along as the primal
            value, grad = jax.value_and_grad(self.node_cost)(z, wk)
            return grad, (value, grad)

        hess, (value, grad) = jax.jacfwd(grad_twice, has_aux=True)(xk)
        return value, grad, hess

    def _gauss_newton_point(self, xk: Array, wk: Scalar):
        """One point's cost, gradient and Gauss–Newton Hessian for a torque-squared
        [`EffortIntegrand`][] `Σ aᵢτᵢ²` (no work term): `Jτᵀ 2a Jτ`, positive
        semidefinite, from the first derivatives of the inverse dynamics only (`3n`
        forward tangents), not their second. It leaves out `Σ 2aᵢτᵢ ∇²τᵢ`, which
        vanishes only where the torques do: Newton with it converges linearly."""

        def torque(z):
            tau = self.model.inverse_dynamics(z[0], z[1], z[2])
            return tau, tau

        jt, tau = jax.jacfwd(torque, has_aux=True)(xk)  # (n, 3, n), (n,)
        a = self.cost.torque_weights
        scale = (self.duration / 2) * wk
        value = scale * jnp.sum(a * tau**2)
        grad = scale * jnp.einsum("i,ikj->kj", 2 * a * tau, jt)
        hess = scale * jnp.einsum("ikj,i,ilm->kjlm", jt, 2 * a, jt)
        return value, grad, hess


def _reduced_gradient(y, problem: _Problem):
    return jax.grad(problem.objective)(y)


# -- the solver ---------------------------------------------------------------------------


class _NewtonState(eqx.Module):
    """The accepted point's cost, gradient and Hessian, and the damping. `evaluated` is
    false before the first step, which only evaluates the first guess: the costly
    `value_grad_hess` is then traced once per program (in `step`), not twice (`init`
    and `step`)."""

    initial: Scalar
    value: Scalar
    grad: Array
    hess: Array
    damping: Scalar
    growth: Scalar
    converged: Array
    evaluated: Array
    step: Array


def _cholesky_solve(matrix: Array, rhs: Array) -> tuple[Array, Array]:
    """`matrix⁻¹ rhs` by Cholesky, and whether `matrix` is positive definite (a failed
    factorisation is NaN); both batched over leading axes (`matrix` `(..., m, m)`,
    `rhs` `(..., m)`), one LAPACK call each for the factorisation and the two
    triangular solves."""
    chol = jnp.linalg.cholesky(matrix)
    ok = jnp.all(jnp.isfinite(chol), axis=(-2, -1))
    tmp = jax.scipy.linalg.solve_triangular(chol, rhs[..., None], lower=True)
    out = jax.scipy.linalg.solve_triangular(chol, tmp, lower=True, trans="T")
    return out[..., 0], ok


def _newton_and_damped(hess: Array, grad: Array, damping: Scalar, max_tries: int = 40):
    """The Newton step `H⁻¹ g` (for the decrement) with whether `H` is positive
    definite, and the Levenberg–Marquardt step `−(H + μI)⁻¹ g`, the damping `μ` raised
    fourfold until `H + μI` is positive definite (at most `max_tries` more
    factorisations, enough for `μ` to grow by 4⁴⁰). Returns `(H⁻¹g, positive, δ, μ)`.

    The first two factorisations are one batched LAPACK call, not two independent ones:
    with the batch split over CPU devices, XLA would run two independent LAPACK kernels
    of one device at once, and each blocks an intra-op pool worker while its chunks wait
    for another (docs/DESIGN.md, "The two-device hang"); `use_cpu_devices` sizes the
    pool for one such kernel in flight per device."""
    eye = jnp.eye(grad.size, dtype=grad.dtype)
    pair = jnp.stack([hess, hess + damping * eye])
    solutions, ok = _cholesky_solve(pair, jnp.stack([grad, grad]))

    def cond(carry):
        _, _, ok, tries = carry
        return ~ok & (tries < max_tries)

    def body(carry):
        mu, _, _, tries = carry
        mu = 4 * mu
        step, ok = _cholesky_solve(hess + mu * eye, grad)
        return mu, -step, ok, tries + 1

    init = (damping, -solutions[1], ok[1], 0)
    mu, step, ok_damped, _ = jax.lax.while_loop(cond, body, init)
    return solutions[0], ok[0], jnp.where(ok_damped, step, jnp.nan), mu


class _DampedNewton(optx.AbstractRootFinder):
    """Newton's method for `∇J(y) = 0` with Levenberg–Marquardt damping, for a
    nonconvex `J` (minimum effort under gravity has negative curvature: the Hessian at
    the cubic guess is indefinite). Each step solves `(H + μI)δ = −g` by Cholesky, in
    coordinates scaled by the Hessian's diagonal (whose entries span ~9 decades at 32
    nodes, from smooth to high-frequency modes), raising `μ` until `H + μI` is positive
    definite; the step is kept only if `J` falls, and `μ` follows the gain ratio
    (Nielsen's rule). It stops when the Hessian at the current point is positive
    definite and the Newton decrement `½ gᵀH⁻¹g` is below `rtol (|J| + 1e-6 |J0|) +
    atol`, `J0` the first guess's cost (or `options["initial"]`: in a nested
    iteration, the first level's). Needs `args` to be a `_Problem`, for the exact
    structured Hessian.

    (Cholesky factorisations, not one eigendecomposition per step as the exact
    trust-region step it replaces: 0.10 against 0.92 ms at 32 nodes on the paper's
    leg, the gap growing as n³ with the robot.)"""

    rtol: float
    atol: float
    norm: Callable = optx.max_norm

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        # A zero gradient and unit Hessian make the first step zero: it evaluates `y`.
        m, dtype = y.size, y.dtype
        nan = jnp.asarray(jnp.nan, dtype)
        false = jnp.array(False)
        return _NewtonState(
            initial=jnp.asarray(options.get("initial", nan), dtype),
            value=nan,
            grad=jnp.zeros_like(y),
            hess=jnp.eye(m, dtype=dtype),
            damping=jnp.asarray(1e-3, dtype),
            growth=jnp.asarray(2.0, dtype),
            converged=false,
            evaluated=false,
            step=jnp.array(0),
        )

    def step(self, fn, y, args, options, state, tags):
        m = state.grad.size
        diag = jnp.abs(jnp.diag(state.hess))
        d = jnp.sqrt(jnp.maximum(diag, 1e-12 * jnp.max(diag)))
        hs = state.hess / jnp.outer(d, d)
        gs = state.grad.reshape(m) / d
        first = ~state.evaluated
        # Relative to the cost, or to a millionth of the first guess's when the optimum
        # is zero (free end velocities without gravity: the geodesic). NaN at the first
        # step, which is accepted whatever it measures.
        scale = jnp.abs(state.value) + 1e-6 * jnp.abs(state.initial)
        newton, positive, s, mu = _newton_and_damped(hs, gs, state.damping)
        # The convergence test, at the current point: the Newton decrement.
        decrement = 0.5 * (gs @ newton)
        converged = ~first & positive & (decrement <= self.rtol * scale + self.atol)
        predicted = -(gs @ s + 0.5 * s @ (hs @ s))
        y_new = y + (s / d).reshape(y.shape)
        value, grad, hess = args.value_grad_hess(y_new)
        initial = jnp.where(first & jnp.isnan(state.initial), value, state.initial)
        actual = state.value - value
        rounding = 1e4 * jnp.finfo(value.dtype).eps * scale  # J's own evaluation noise
        finite = jnp.isfinite(value) & jnp.all(jnp.isfinite(s))
        rho = actual / jnp.where(predicted > 0, predicted, jnp.inf)
        tiny = predicted <= rounding
        accept = first | (finite & ((rho > 1e-4) | (tiny & (actual >= -rounding))))
        # Nielsen's rule: a good step relaxes the damping (at most threefold), a
        # rejected one raises it ever faster.
        relax = jnp.maximum(1 / 3, 1 - (2 * jnp.clip(rho, 0, 1) - 1) ** 3)
        damping = jnp.where(accept, mu * relax, mu * state.growth)
        growth = jnp.where(accept, 2.0, 2 * state.growth)
        damping = jnp.where(first, state.damping, damping)
        new = _NewtonState(
            initial=initial,
            value=jnp.where(accept, value, state.value),
            grad=jnp.where(accept, grad, state.grad),
            hess=jnp.where(accept, hess, state.hess),
            damping=jnp.clip(damping, 1e-20, 1e20),
            growth=jnp.minimum(growth, 2.0**20),
            converged=converged,
            evaluated=jnp.array(True),
            step=state.step + 1,
        )
        return jnp.where(accept, y_new, y), new, None

    def terminate(self, fn, y, args, options, state, tags):
        return state.converged, optx.RESULTS.successful

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return y, aux, {}


# -- results ------------------------------------------------------------------------------


class CollocationTrajectory(AbstractTrajectory):
    """The collocation polynomial through the nodal values, as a trajectory in time
    (its Legendre series, evaluated by the three-term recurrence: exact derivatives by
    JVPs, no singularity at the nodes)."""

    coefficients: Array  # (nodes, n): Legendre coefficients on [−1, 1]
    duration: Scalar

    def position(self, t):
        x = 2 * t / self.duration - 1
        n = self.coefficients.shape[0]

        def body(carry, k):
            p_prev, p = carry
            p_next = ((2 * k + 1) * x * p - k * p_prev) / (k + 1)
            return (p, p_next), p

        ones = jnp.ones_like(x)
        _, ps = jax.lax.scan(body, (ones, x), jnp.arange(1, n + 1, dtype=x.dtype))
        ps = jnp.concatenate([ones[None], ps[: n - 1]])
        return ps @ self.coefficients


class Optimum(eqx.Module):
    """A minimum-effort motion (the output of [`minimum_effort`][]).

    - `t`, `q`, `qd`, `qdd`, `torque`: the LGL node times (s) and, at every node, the
      positions, velocities, accelerations and joint torques (`(nodes, n)`).
    - `cost`: the minimised integral, by the collocation's quadrature.
    - `result`: a [`gaitgeo.RESULTS`][] code. `successful` means Newton converged
      (decrement test) and the motion stays within the model's limits.
    - `iterations`: damped Newton steps taken (accepted or not) at `nodes`;
      `coarse_iterations`: those taken on the coarse levels before (`coarse=`), each
      a fraction of a step at `nodes` (zero without coarse levels).
    - `gradient_norm`: `‖∇J‖∞` in the free coordinates at the solution (the KKT
      residual of the reduced problem, in cost units per rad).
    - `trajectory`: the motion as a [`gaitgeo.AbstractTrajectory`][] for
      [`gaitgeo.effort`][] and plots.
    """

    t: Array
    q: Array
    qd: Array
    qdd: Array
    torque: Array
    cost: Scalar
    result: RESULTS
    iterations: Array
    coarse_iterations: Array
    gradient_norm: Scalar
    trajectory: CollocationTrajectory

    @property
    def success(self):
        return self.result == RESULTS.successful


def _limits_result(model: AbstractRobotModel, q, qd, tau) -> RESULTS:
    inside = jax.vmap(model.within_limits)(q).all()
    fast = jnp.any(jnp.abs(qd) > model.velocity_limits.astype(qd.dtype))
    strong = jnp.any(jnp.abs(tau) > model.effort_limits.astype(tau.dtype))
    res = RESULTS.where(fast | strong, RESULTS.effort_limits_exceeded, RESULTS.successful)
    return RESULTS.where(inside, res, RESULTS.joint_limits_exceeded)


def _concrete(x) -> np.ndarray | None:
    """`x` as NumPy when it is a concrete value, `None` under tracing."""
    try:
        return np.asarray(x)
    except jax.errors.TracerArrayConversionError:
        return None


def _check_velocity(name, v, n, model):
    if v is None:
        return None
    v = check_config(name, v, n)
    value = _concrete(v)
    if value is not None and not np.all(np.isfinite(value)):
        raise ValueError(f"`{name}` must be finite, got {value}.")
    _check_speeds(name, v[None], model, batched=False)
    return v


def minimum_effort(
    model: AbstractRobotModel,
    qa: Config,
    qb: Config,
    duration,
    *,
    va: Config | None = None,
    vb: Config | None = None,
    cost: str | AbstractCost = "torque_sq",
    nodes: int = 32,
    points: int | None = None,
    guess: AbstractTrajectory | None = None,
    coarse: tuple[int, ...] | str = "auto",
    rtol: float = 1e-12,
    max_steps: int = 256,
    hessian: str = "exact",
) -> Optimum:
    """The motion from `qa` to `qb` in `duration` seconds of least effort, under the
    robot's full dynamics (gravity included).

    **Arguments:**

    - `model`: a fully actuated robot ([`gaitgeo.AbstractRobotModel`][]).
    - `qa`, `qb`: end positions, shape `(n,)`.
    - `duration`: seconds, `> 0`.
    - `va`, `vb`: end velocities; `None` (default) leaves that end free. Rest to rest
      is `va=vb=zeros`.
    - `cost`: `"torque_sq"` (`∫ τᵀτ dt`, default), `"copper_loss"` (`∫ Σ R i² dt`,
      through the model's motors if it has them), `"work"` (`∫ Σ |τᵢ q̇ᵢ| dt`,
      smoothed), or any [`gaitgeo.optimal.AbstractCost`][].
    - `nodes`: LGL collocation nodes (a polynomial of degree `nodes − 1` per joint).
    - `guess`: a trajectory to start Newton from (projected onto the boundary
      conditions); by default the cubic through the end states (the straight line at
      constant speed for a free end velocity).
    - `coarse`: node counts solved first, in increasing order, each from the last's
      optimum (nested iteration; the guess starts the first). `"auto"` (default) halves
      down to 8 nodes from the default start ([`halving`][gaitgeo.optimal.halving]:
      `(8, 16)` at 32 nodes, none below 16) and solves a given `guess` at `nodes`
      only, as `()` does. A coarse step is cheaper (a step
      at 16 nodes costs ~1/3 of one at 32), and its optimum starts the next level
      near a minimum, so the costly steps at `nodes` are fewer (half as many on the
      benchmark's problems). It can lead to a different local minimum than the direct
      solve from the guess; on the benchmark's problems it was more often lower.
    - `rtol`: stop when the estimated cost gap is below `rtol` times the cost.
    - `max_steps`: Newton steps at most; running out gives
      `RESULTS.nonlinear_max_steps_reached`.
    - `hessian`: `"exact"` (default: per-point Hessians through the inverse dynamics'
      second derivatives, quadratic convergence) or `"gauss-newton"` (their first
      derivatives only, `Jτᵀ 2a Jτ`: positive semidefinite, about 3× cheaper per step,
      linear convergence, so more steps and a tighter `rtol` for the same accuracy;
      for the torque-squared costs).

    **Returns:** an [`gaitgeo.optimal.Optimum`][]. Under `jax.vmap` every problem
    reports its own `result`; nothing raises for a problem that does not converge.

    Differentiable with respect to the model's parameters, the boundary states and the
    duration (implicit function theorem at the optimum).
    """
    return minimum_effort_program(
        model, qa, qb, duration, va=va, vb=vb, cost=cost, nodes=nodes, points=points,
        guess=guess, coarse=coarse, rtol=rtol, max_steps=max_steps, hessian=hessian,
    )()  # fmt: skip


def minimum_effort_program(
    model: AbstractRobotModel,
    qa: Config,
    qb: Config,
    duration,
    *,
    va: Config | None = None,
    vb: Config | None = None,
    cost: str | AbstractCost = "torque_sq",
    nodes: int = 32,
    points: int | None = None,
    guess: AbstractTrajectory | None = None,
    coarse: tuple[int, ...] | str = "auto",
    rtol: float = 1e-12,
    max_steps: int = 256,
    hessian: str = "exact",
) -> Program:
    """The program that [`gaitgeo.optimal.minimum_effort`][] runs for these arguments
    (the same ones, with the same defaults), not run: `.compile()` compiles it ahead,
    for instance on a [`gaitgeo.CompileAhead`][] thread; `()` runs it. Every end
    condition and built-in cost of one model, node count and dtype shares one program."""
    if not isinstance(model, AbstractRobotModel):
        raise TypeError(
            "minimum_effort needs a robot model (gaitgeo.AbstractRobotModel) for its "
            f"inverse dynamics, got {type(model).__name__}."
        )
    n = model.n_joints
    qa = check_config("qa", qa, n)
    qb = check_config("qb", qb, n)
    va = _check_velocity("va", va, n, model)
    vb = _check_velocity("vb", vb, n, model)
    duration = check_duration(duration)
    nodes = int(nodes)
    need = 2 + (va is not None) + (vb is not None) + 1
    if nodes < need:
        raise ValueError(
            f"nodes={nodes} is too few for these boundary conditions: the end positions"
            f"{' and fixed end velocities' if need > 3 else ''} take {need - 1} of the "
            f"polynomial's coefficients, leaving none free. Use nodes >= {need} (32 is "
            "the default)."
        )
    qa, qb, va, vb, duration = strong_types((qa, qb, va, vb, duration))
    given = _as_cost(cost, model)
    cost = given.compiled_form(n, qa.dtype)
    if hessian not in HESSIANS:
        raise ValueError(f"hessian must be one of {HESSIANS}, got {hessian!r}.")
    if hessian == "gauss-newton" and not isinstance(
        given, (TorqueSquared, CopperLoss, WeightedTorqueSquared)
    ):
        raise ValueError(
            "hessian='gauss-newton' is for the torque-squared costs (torque_sq, "
            f"copper_loss, WeightedTorqueSquared), got {type(given).__name__}: the "
            "smoothed work's curvature through the powers τᵢq̇ᵢ, which Gauss–Newton leaves "
            "out, is not small, and it did not converge in 512 steps."
        )
    points = 2 * nodes if points is None else int(points)
    if points < nodes:
        raise ValueError(f"points={points} must be at least nodes={nodes}.")
    coarse = _check_coarse(coarse, nodes, need, guess is not None)
    # The guess enters as its values at the first level's nodes (one compiled program
    # for every kind of guess trajectory).
    q0 = _values_at_nodes(guess, (coarse + (nodes,))[0], qa, qb, va, vb, duration)
    # The end conditions enter as data: one compiled program for every one of them.
    levels = _levels(coarse, nodes, points, va is not None, vb is not None, qa.dtype)
    va = jnp.zeros_like(qa) if va is None else va
    vb = jnp.zeros_like(qa) if vb is None else vb
    args = (model, cost, qa, qb, va, vb, duration, levels, q0, rtol, max_steps)
    return Program(_minimum_effort, args + (hessian == "gauss-newton",))


def halving(nodes: int, smallest: int = 8) -> tuple[int, ...]:
    """The default coarse levels below `nodes`: `nodes // 2`, `nodes // 4`, … down to
    `smallest` (`(8, 16)` at 32 nodes, `(8,)` at 16, none below 16)."""
    levels, c = [], nodes // 2
    while c >= smallest:
        levels.insert(0, c)
        c //= 2
    return tuple(levels)


def _check_coarse(coarse, nodes: int, need: int, guessed: bool) -> tuple[int, ...]:
    """The coarse node counts as a strictly increasing tuple of ints in `[need, nodes)`
    (`"auto"`: [`halving`][gaitgeo.optimal.halving] from the default start, none from
    a given guess)."""
    if isinstance(coarse, str):
        if coarse != "auto":
            raise ValueError(f"coarse must be 'auto' or a tuple of node counts, got {coarse!r}.")
        return () if guessed else halving(nodes, max(8, need))
    try:
        levels = tuple(int(c) for c in coarse)
    except TypeError:
        raise TypeError(f"coarse must be a sequence of node counts, got {coarse!r}.") from None
    if any(b <= a for a, b in zip(levels, levels[1:])) or any(
        not need <= c < nodes for c in levels
    ):
        raise ValueError(
            f"coarse={levels} must be node counts in increasing order, each at least "
            f"{need} (for these boundary conditions) and below nodes={nodes}; for example "
            f"{tuple(c for c in (8, 16, 32) if need <= c < nodes)}."
        )
    return levels


def _levels(coarse, nodes, points, fix_a, fix_b, dtype) -> tuple[dict, ...]:
    """Each level's transcription (as arrays), coarse to fine: a coarse level of `c`
    nodes has `points · c / nodes` quadrature points (rounded up); from the second
    level on, `"up"` prolongs the previous level's nodal values to its own nodes."""
    out, previous = [], None
    for c in coarse + (nodes,):
        consts = dict(_transcription(c, max(c, -(-points * c // nodes)), fix_a, fix_b))
        if previous is not None:
            consts["up"] = _prolongation(previous, c)
        out.append({k: jnp.asarray(v, dtype) for k, v in consts.items()})
        previous = c
    return tuple(out)


def _values_at_nodes(guess, nodes: int, qa, qb, va, vb, duration) -> Array:
    """The guess's positions at the LGL nodes, `(nodes, n)`: by default the Hermite
    cubic through the end states (constant speed `(qb − qa)/T` at a free end)."""
    x = jnp.asarray(lgl_nodes(nodes)[0], qa.dtype)
    if guess is not None:
        if not isinstance(guess, AbstractTrajectory):
            raise TypeError(f"guess must be a gaitgeo trajectory, got {type(guess).__name__}.")
        t_nodes = (x + 1) * (duration / 2)
        return _positions(guess, t_nodes.astype(jnp.result_type(guess.duration))).astype(qa.dtype)
    s = (x + 1) / 2
    v0 = (qb - qa) / duration if va is None else va
    v1 = (qb - qa) / duration if vb is None else vb
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    q0 = jnp.outer(h00, qa) + jnp.outer(h10, duration * v0)
    return q0 + jnp.outer(h01, qb) + jnp.outer(h11, duration * v1)


@eqx.filter_jit
def _positions(trajectory: AbstractTrajectory, t: Array) -> Array:
    """A trajectory's positions at the times `t`: one small program per kind of
    trajectory (evaluated op by op, a guess took ~60 ms of the study's ~120 ms solves)."""
    count_trace("guess_positions")
    return jax.vmap(trajectory.position)(t)


def _prolongation(coarse: int, fine: int) -> np.ndarray:
    """`(fine, coarse)`: the values at `fine` LGL nodes of the polynomial through values
    at `coarse` ones (exact: a polynomial of lower degree is one of higher degree)."""
    x_fine = lgl_nodes(fine)[0]
    vinv = np.linalg.inv(np.polynomial.legendre.legvander(lgl_nodes(coarse)[0], coarse - 1))
    return np.polynomial.legendre.legvander(x_fine, coarse - 1) @ vinv


def _solve_level(problem: _Problem, q0: Array, rtol, max_steps, initial=None):
    """Damped Newton on one level's problem from the nodal values `q0`: the root find's
    solution (its `value` the free coordinates). `initial`: the cost that the
    convergence test's floor is relative to (by default the start's own; a finer
    level keeps the first level's, since its start may already cost ~0)."""
    tr = problem.tr
    zero = jnp.zeros((tr["R"].shape[1], problem.qa.shape[0]), problem.qa.dtype)
    y0 = tr["R"].T @ (q0 - problem.positions(zero))
    solver = _DampedNewton(rtol=rtol, atol=0.0)
    # One more step than Newton steps: the first only evaluates the guess (_NewtonState).
    options = {} if initial is None else {"initial": initial}
    return optx.root_find(
        _reduced_gradient, solver, y0, problem, options, max_steps=max_steps + 1, throw=False
    )


@eqx.filter_jit
def _minimum_effort(
    model, cost, qa, qb, va, vb, duration, levels, q0, rtol, max_steps, gauss_newton=False
):
    """`levels`: the transcription of each node count, coarse to fine, with `"up"` (from
    the second on) prolonging the previous level's nodal values; `q0` the guess at the
    first level's nodes. Each coarse optimum (converged or not) starts the next level;
    only the last is differentiated (its implicit adjoint does not depend on its start)."""
    count_trace("minimum_effort")
    coarse_steps, initial = jnp.array(0), None
    for tr, finer in zip(levels[:-1], levels[1:]):
        problem = _Problem(model, cost, qa, qb, va, vb, duration, tr, gauss_newton)
        sol = _solve_level(problem, q0, rtol, max_steps, initial)
        q0 = finer["up"] @ jax.lax.stop_gradient(problem.positions(sol.value))
        coarse_steps = coarse_steps + sol.stats["num_steps"] - 1
        initial = jax.lax.stop_gradient(sol.state.initial)
    tr = levels[-1]
    problem = _Problem(model, cost, qa, qb, va, vb, duration, tr, gauss_newton)
    sol = _solve_level(problem, q0, rtol, max_steps, initial)
    y = sol.value
    q = problem.positions(y)
    s = 2 / duration
    qd, qdd = s * (tr["D"] @ q), s**2 * (tr["D"] @ (tr["D"] @ q))
    torque = jax.vmap(model.inverse_dynamics)(q, qd, qdd)
    value = problem.objective(y)
    result = RESULTS.promote(sol.result)
    finite = jnp.isfinite(value) & jnp.all(jnp.isfinite(q))
    result = RESULTS.where(finite, result, RESULTS.nonlinear_divergence)
    limits = _limits_result(model, q, qd, torque)
    result = RESULTS.where(result == RESULTS.successful, limits, result)
    return Optimum(
        t=(tr["x"] + 1) * (duration / 2),
        q=q,
        qd=qd,
        qdd=qdd,
        torque=torque,
        cost=value,
        result=result,
        iterations=sol.stats["num_steps"] - 1,
        coarse_iterations=coarse_steps,
        gradient_norm=jnp.max(jnp.abs(jax.lax.stop_gradient(sol.state.grad))),
        trajectory=CollocationTrajectory(tr["Vinv"] @ q, duration),
    )


# -- batches -------------------------------------------------------------------------------


def _rows_of(name: str, x, rows: int, n: int | None, dtype) -> Array | None:
    """`x` broadcast to `rows` problems: `(rows,)` for a duration (`n is None`), `(rows,
    n)` for a state; a shared value (a scalar duration, an `(n,)` velocity) is repeated."""
    if x is None:
        return None
    x = jnp.asarray(x, dtype)
    one = () if n is None else (n,)
    if x.shape == one:
        return jnp.broadcast_to(x, (rows, *one))
    if x.shape != (rows, *one):
        raise ValueError(
            f"`{name}` has shape {x.shape}: give one value {one} for every problem or one "
            f"per problem {(rows, *one)}."
        )
    return x


def _check_rows(name: str, x, positive: bool = False) -> None:
    """Concrete per-problem checks, naming the first bad problem (nothing under tracing)."""
    value = None if x is None else _concrete(x)
    if value is None:
        return
    axes = tuple(range(1, value.ndim))
    bad = ~np.isfinite(value).all(axis=axes)
    if positive:
        bad |= ~(value > 0).all(axis=axes)
    if bad.any():
        i = int(np.argmax(bad))
        what = "positive and finite" if positive else "finite"
        raise ValueError(f"`{name}` must be {what}; problem {i} has {value[i]}.")


def _check_speeds(name: str, v, model: AbstractRobotModel, batched: bool = True) -> None:
    """Fixed end velocities `(rows, n)` within the model's limits, naming the first
    joint (and, for a batch, the problem) that is not; nothing under tracing."""
    value = None if v is None else _concrete(v)
    limit = _concrete(model.velocity_limits)
    if value is None or limit is None:
        return
    over = np.abs(value) > limit
    if over.any():
        i, j = (int(k) for k in np.argwhere(over)[0])
        which = f" of problem {i}" if batched else ""
        raise ValueError(
            f"Infeasible boundary condition: `{name}`{which} asks joint "
            f"{model.joint_names[j]!r} for {value[i, j]:.4g} /s, beyond its velocity limit "
            f"{limit[j]:.4g} /s. No motion within the robot's limits starts or ends this fast."
        )


def _batch_rows(qa, qb, duration, va, vb):
    """The batch's inputs, each with a leading axis of problems, in one floating dtype,
    checked problem by problem."""
    qa = jnp.asarray(qa)
    if qa.ndim != 2:
        raise ValueError(
            f"minimum_effort_batch needs qa of shape (rows, n), got {qa.shape}. For one "
            "problem use minimum_effort."
        )
    rows, n = qa.shape
    if rows == 0:
        raise ValueError("minimum_effort_batch needs at least one problem (qa has 0 rows).")
    dtype = jnp.result_type(qa, float)
    qa = qa.astype(dtype)
    qb = _rows_of("qb", qb, rows, n, dtype)
    duration = _rows_of("duration", duration, rows, None, dtype)
    va, vb = _rows_of("va", va, rows, n, dtype), _rows_of("vb", vb, rows, n, dtype)
    for name, x in (("qa", qa), ("qb", qb), ("va", va), ("vb", vb)):
        _check_rows(name, x)
    _check_rows("duration", duration, positive=True)
    return qa, qb, duration, va, vb


def _first(x):
    return None if x is None else x[0]


def minimum_effort_batch(
    model: AbstractRobotModel,
    qa,
    qb,
    duration,
    *,
    va=None,
    vb=None,
    cost: str | AbstractCost = "torque_sq",
    nodes: int = 32,
    points: int | None = None,
    coarse: tuple[int, ...] | str = "auto",
    restarts: tuple[tuple[int, ...], ...] = (),
    rtol: float = 1e-12,
    max_steps: int = 256,
    devices=None,
) -> Optimum:
    """Many minimum-effort problems of one model: each solved on its own, one after
    another on each device, the problems split over `devices` (default: every local
    device; on CPU, `gaitgeo.use_cpu_devices()` makes one per core).

    `qa`, `qb` are `(rows, n)`; `duration` a scalar or `(rows,)`; `va`, `vb` `None`
    (free), one `(n,)` for every problem or `(rows, n)`. The other arguments are
    [`minimum_effort`][]'s, and every problem starts from its default cubic.
    `restarts`: more coarse ladders (each as `coarse`) to solve every problem from,
    keeping its lowest successful optimum (multi-start; for example
    [`restart_ladders(nodes)`][gaitgeo.optimal.restart_ladders]); `iterations` and
    `coarse_iterations` then count every start's steps. Returns an [`Optimum`][] whose
    fields have a leading axis of `rows`, each problem with its own `result`; nothing
    raises for a problem that does not converge.

    Why not `jax.vmap(minimum_effort)`: under `vmap` every problem runs as many Newton
    steps as the slowest (at 32 nodes a mean of 78 against a maximum of 209 on 64 of
    the benchmark's problems), and on CPU a vmapped step costs ~4.6x a single one per
    problem (batched small Cholesky factorisations and Hessian assemblies); here a
    `lax.map` over each device's problems lets each stop on its own (`jax.shard_map`:
    the devices do not wait for each other either). On a GPU, `vmap` is the better
    layout. From ~64 nodes each Newton step's Cholesky factorisations are large enough
    that OpenBLAS (jaxlib's LAPACK) starts threads of its own, which oversubscribe the
    cores that the devices already keep busy (two devices ran at 0.62x one device's
    speed at 64 nodes): `gaitgeo.use_cpu_devices()` asks OpenBLAS for one thread per
    call, and then two devices run at 1.63x one.

    Compiled once per (model structure, cost kind, end conditions, shapes, options,
    devices). Differentiable as `minimum_effort` is (implicitly); under a
    transformation (`jax.grad`, `jax.jit`) the problems run on one device.
    """
    qa, qb, duration, va, vb = _batch_rows(qa, qb, duration, va, vb)
    rows = qa.shape[0]
    restarts = _check_restarts(restarts, int(nodes))
    # The first problem prepared as every one will be: the model's and the options'
    # errors (nodes, points, cost, coarse levels) before anything compiles.
    for ladder in (coarse, *restarts):
        minimum_effort_program(
            model, qa[0], qb[0], duration[0], va=_first(va), vb=_first(vb), cost=cost,
            nodes=nodes, points=points, coarse=ladder, rtol=rtol, max_steps=max_steps,
        )  # fmt: skip
    for name, v in (("va", va), ("vb", vb)):
        _check_speeds(name, v, model)
    devices = list(jax.local_devices() if devices is None else devices)
    if is_traced((model, cost, qa, qb, duration, va, vb)):
        # Under a transformation, one device: the implicit adjoint's closure conversion
        # (equinox) rejects the per-device arguments of a `shard_map` when differentiated.
        devices = devices[:1]
    per_device = -(-rows // len(devices))
    pad = padded_rows(0, per_device * len(devices), rows)
    batch = jax.tree.map(lambda x: x[pad], (qa, qb, duration, va, vb))
    if len(devices) > 1:
        batch = jax.device_put(batch, row_sharding(devices))
    coarse = coarse if isinstance(coarse, str) else tuple(int(c) for c in coarse)
    options = EffortOptions(cost, int(nodes), points, coarse, restarts, float(rtol), int(max_steps))
    out = _minimum_effort_rows(model, options, batch, tuple(devices))
    return jax.tree.map(lambda x: x[:rows], out)


def restart_ladders(nodes: int) -> tuple[tuple[int, ...], ...]:
    """Coarse ladders for `minimum_effort_batch(..., restarts=...)` besides the default
    halving: the direct solve and nested iterations from 5 and 6 nodes, doubling
    (`((), (5, 10, 20), (6, 12, 24))` at 32 nodes). Each leads Newton's first, coarse
    steps through a different basin; on the optimal-control benchmark's problems the
    four together reached a lower optimum than the default alone on 4 of 16 at 32
    nodes (and on 0 and 2 of 16 at 16 nodes), at four times the work."""
    ladders = [()]
    for first in (5, 6):
        levels, c = [], first
        while c < nodes:
            levels.append(c)
            c *= 2
        if levels and tuple(levels) != halving(nodes):
            ladders.append(tuple(levels))
    return tuple(ladders)


def _check_restarts(restarts, nodes: int) -> tuple[tuple[int, ...], ...]:
    """`restarts` as a tuple of ladders (each then checked as `coarse` is)."""
    try:
        return tuple(tuple(int(c) for c in ladder) for ladder in restarts)
    except TypeError:
        raise TypeError(
            "restarts must be a sequence of coarse ladders (tuples of node counts), "
            f"for example optimal.restart_ladders({nodes}); got {restarts!r}."
        ) from None


class EffortOptions(eqx.Module):
    """What the problems of a batch share besides the model: [`minimum_effort`][]'s
    options (the cost, `nodes`, `points`, `coarse`, `rtol`, `max_steps`) and the
    batch's `restarts`, for [`solve_with`][gaitgeo.optimal.solve_with] (the batch
    planner, the least-effort sweep)."""

    cost: str | AbstractCost
    nodes: int = eqx.field(static=True)
    points: int | None = eqx.field(static=True)
    coarse: tuple[int, ...] | str = eqx.field(static=True)
    restarts: tuple[tuple[int, ...], ...] = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)


def _solve_one(shared, row) -> Optimum:
    """One problem of a batch (`row`) under the batch's `(model, options)`."""
    model, options = shared
    return solve_with(model, options, *row)


def solve_with(model, options: EffortOptions, qa, qb, duration, va, vb) -> Optimum:
    """One problem under a batch's options, inside a traced function: solved from
    `options.coarse` and from every ladder of `options.restarts`, keeping the lowest
    successful optimum (the first where none succeeds), its steps those of them all.
    `va`, `vb`: `None` for a free end."""
    optima = [
        minimum_effort(
            model,
            qa,
            qb,
            duration,
            va=va,
            vb=vb,
            cost=options.cost,
            nodes=options.nodes,
            points=options.points,
            coarse=ladder,
            rtol=options.rtol,
            max_steps=options.max_steps,
        )  # fmt: skip
        for ladder in (options.coarse, *options.restarts)
    ]
    return _lowest(optima)


def _lowest(optima: list[Optimum]) -> Optimum:
    """The lowest-cost successful optimum of several solves of one problem (the first
    where none succeeds), with `iterations` and `coarse_iterations` summed over all."""
    if len(optima) == 1:
        return optima[0]
    costs = jnp.stack([jnp.where(o.success, o.cost, jnp.inf) for o in optima])
    best = jnp.argmin(costs)  # 0 where every cost is inf
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *optima)
    chosen = jax.tree.map(lambda x: x[best], stacked)
    return eqx.tree_at(
        lambda o: (o.iterations, o.coarse_iterations),
        chosen,
        (stacked.iterations.sum(), stacked.coarse_iterations.sum()),
    )


@eqx.filter_jit
def _minimum_effort_rows(model, options: EffortOptions, batch, devices: tuple) -> Optimum:
    count_trace("minimum_effort_batch")
    # Each device solves its rows one after another, each stopping on its own.
    return map_rows(_solve_one, (model, options), batch, devices)
