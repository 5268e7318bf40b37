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
`(q, q̇, q̈)` at each quadrature point (each `3n × 3n`, the model's
`integrand_derivatives`: in closed form for a planar chain, by autodiff otherwise),
because the collocation couples points only linearly: this is much cheaper than
differentiating the whole gradient.
Optima are local: several starts (`guess=`) can reach different ones.
Gradients of the result with respect to the model, the boundary states and the duration
are implicit (`optimistix.ImplicitAdjoint`), so design studies can differentiate through
the optimum.

Joint limits are *checked* on the optimum, not enforced: a result that leaves them gets a
result code, not a silently infeasible motion. Path constraints (`constraints=`: a
swing foot's clearance, obstacles, joint limits as `JointLimits`) are enforced, by the
exponential method of multipliers around a Newton method with a line search
(`_SearchedNewton`), and checked between the quadrature points.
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
from ._constraints.augmented import (
    Multipliers,
    margins_and_jacobians,
    multiplier_curvature,
    penalties,
    penalty_blocks,
    smooth_multipliers,
    smooth_penalty,
    smooth_penalty_blocks,
    smooth_weights,
    tighten,
    values,
)
from ._constraints.base import AbstractConstraint, as_constraints
from ._custom_types import Array, Config, Scalar
from ._motion.measures import mechanical_work
from ._motion.trajectory import AbstractTrajectory
from ._sharding import map_rows, padded_rows, row_sharding
from ._solution import RESULTS
from ._trace import count_trace, default_tolerance, is_traced, no_gradient, strong_types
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
    "OffsetTrajectory",
    "lgl_nodes",
    "minimum_effort",
    "minimum_effort_program",
    "minimum_work",
    "WorkOptimum",
    "WORK_SMOOTHING",
    "work_bound",
    "minimum_effort_batch",
    "halving",
    "restart_ladders",
    "DURATION_CONTINUATION",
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


#: Samples per node of the continuous check of a constrained motion's margins.
DENSE = 8


@functools.lru_cache(maxsize=64)
def _transcription(n: int, m: int, fix_a: bool, fix_b: bool, acc_a=False, acc_b=False):
    """Constant matrices of the transcription (NumPy, float64), of the same shapes for
    every end condition, so that one compiled program serves them all.

    Nodal values `Q = E0 ⊗ qa + E1 ⊗ qb + Ev (va T/2, vb T/2, aa T²/4, ab T²/4)ᵀ + R Y`,
    where `Y` are the free coordinates: the first columns of `R` are an orthonormal
    basis of the interior values that leave the end positions and the fixed end
    velocities (`fix_a`, `fix_b`) and accelerations (`acc_a`, `acc_b`, each with its
    velocity) unchanged, and the rest (one per fixed end derivative) are zero, with
    `free` zero there. `Ev`'s column for a derivative that is not fixed is zero.
    """
    x, w, D = lgl_nodes(n)
    DD = D @ D
    # One row per fixed end derivative: (matrix, row, column of Ev).
    fixed = [
        (M, r, c)
        for M, r, c, on in (
            (D, 0, 0, fix_a), (D, n - 1, 1, fix_b), (DD, 0, 2, acc_a), (DD, n - 1, 3, acc_b),
        )
        if on
    ]  # fmt: skip
    rows = np.array([M[r] for M, r, _ in fixed]).reshape(len(fixed), n)
    A = rows[:, 1:-1]  # (fixed, n-2): the derivative rows on the interior values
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
    E0[1:-1] = -pinv @ rows[:, 0]
    E1[1:-1] = -pinv @ rows[:, -1]
    Ev = np.zeros((n, 4))
    Ev[1:-1, [c for _, _, c in fixed]] = pinv
    R = np.zeros((n, n - 2))
    R[1:-1, : null.shape[1]] = null
    free = np.zeros(n - 2)
    free[: null.shape[1]] = 1.0
    Vinv = np.linalg.inv(np.polynomial.legendre.legvander(x, n - 1))  # values -> Legendre
    # Quadrature: Gauss–Legendre points z (m of them), where the polynomial and its first
    # two derivatives are evaluated from the nodal values: S0 q, S1 q, S2 q.
    z, wz = np.polynomial.legendre.leggauss(m)
    S0 = np.polynomial.legendre.legvander(z, n - 1) @ Vinv
    # The constraints' check between the points: positions at DENSE · n equally spaced
    # times, the ends included.
    uniform = np.linspace(-1.0, 1.0, DENSE * n)
    nearest = np.argmin(np.abs(uniform[:, None] - z[None, :]), axis=1)
    return dict(
        beside=np.eye(m)[nearest],  # (DENSE · n, m): each sample's nearest point
        x=x,
        z=z,
        w=wz,
        dense=np.polynomial.legendre.legvander(uniform, n - 1) @ Vinv,
        uniform=uniform,
        E0=E0,
        E1=E1,
        Ev=Ev,
        R=R,
        free=free,
        Vinv=Vinv,
        D=D,
        S=np.stack([S0, S0 @ D, S0 @ D @ D]),
    )


class _Shift(eqx.Module):
    """A known motion added to the polynomial, where the transcription reads it:
    `(q, q̇, q̈)` at the quadrature points `(points, 3, n)` and at the nodes `(3, nodes,
    n)`, and positions at the dense samples `(samples, n)`."""

    points: Array
    nodes: Array
    dense: Array


def _shift_of(offset: AbstractTrajectory, tr: dict, duration) -> _Shift:
    """The offset's derivatives at one level's quadrature points, nodes and samples."""

    def at(x):
        t = (x + 1) * (duration / 2)
        return jax.vmap(lambda tk: jnp.stack(offset.derivatives(tk)[:3]))(t)

    nodes = at(tr["x"])
    return _Shift(at(tr["z"]), jnp.moveaxis(nodes, 1, 0), at(tr["uniform"])[:, 0])


class PathTerms(eqx.Module):
    """The path constraints of a minimum-effort problem (margins `g(q, s) >= 0`, `s =
    t / T`), imposed at the quadrature points, and the multipliers' state there
    (`Multipliers`, `(points, p)`): the smooth terms of the method of multipliers
    (`smooth_penalty`), or, `held`, the quadratic ones that hold the active
    constraints for the implicit function theorem (`penalty`)."""

    constraints: tuple[AbstractConstraint, ...]
    state: Multipliers
    held: bool = eqx.field(static=True, default=False)

    def terms(self, margins: Array) -> Scalar:
        """The constraints' terms at the margins `(points, p)`."""
        state = self.state
        if self.held:
            return penalties(margins, jnp.ones(margins.shape[:1], margins.dtype), state)
        return jnp.sum(smooth_penalty(margins - state.offset, state.lam, state.rho))

    def blocks(self, margins: Array, jac: Array):
        """Their gradient and Gauss–Newton Hessian blocks at each point, and the
        multipliers' weights (`penalty_blocks`, `smooth_penalty_blocks`)."""
        c = margins - self.state.offset
        if self.held:
            return penalty_blocks(c, jac, jnp.ones(c.shape[:1], c.dtype), self.state)
        return smooth_penalty_blocks(c, jac, self.state)


class _Problem(eqx.Module):
    """One minimum-effort problem: `args` of the root find. With `path`, the objective
    is the effort plus the augmented-Lagrangian terms of its constraints."""

    model: AbstractRobotModel
    cost: AbstractCost
    qa: Array
    qb: Array
    va: Array  # zero where that end is free (its column of `Ev` is zero)
    vb: Array
    duration: Array
    tr: dict
    gauss_newton: bool = eqx.field(static=True, default=False)
    path: PathTerms | None = None
    accelerations: Array | None = None  # (2, n): aa, ab; zero where not fixed
    shift: _Shift | None = None

    def positions(self, y: Array) -> Array:
        tr, h = self.tr, self.duration / 2
        q = jnp.outer(tr["E0"], self.qa) + jnp.outer(tr["E1"], self.qb) + tr["R"] @ y
        acc = jnp.zeros((2,) + self.qa.shape, self.qa.dtype)
        acc = acc if self.accelerations is None else self.accelerations
        ends = jnp.concatenate([jnp.stack([self.va, self.vb]) * h, acc * h**2])
        return q + tr["Ev"] @ ends

    def _pinned(self, y: Array) -> Array:
        """`½ Σ y²` over the coordinates that are not free (zero columns of `R`): it
        holds them at zero with unit curvature, so that the Hessian and the implicit
        adjoint's Jacobian stay nonsingular."""
        return 0.5 * jnp.sum((1 - self.tr["free"])[:, None] * y**2)

    def _scales(self):
        s = 2 / self.duration
        return jnp.stack([jnp.ones_like(s), s, s**2])

    def states(self, q: Array) -> Array:
        """`(points, 3, n)`: `(q, q̇, q̈)` at every quadrature point (the offset's
        added)."""
        x = jnp.einsum("p,pkj,ja->kpa", self._scales(), self.tr["S"], q)
        return x if self.shift is None else x + self.shift.points

    def constraint_points(self, q: Array) -> tuple[Array, Array]:
        """The positions `(points, n)` at the quadrature points, where the constraints
        are imposed, and their path parameters `s = t / T` `(points,)`."""
        pts = self.tr["S"][0] @ q
        pts = pts if self.shift is None else pts + self.shift.points[:, 0]
        return pts, (self.tr["z"] + 1) / 2

    def dense_positions(self, q: Array) -> Array:
        """The positions at the dense samples `(samples, n)` (`tr["uniform"]`)."""
        pts = self.tr["dense"] @ q
        return pts if self.shift is None else pts + self.shift.dense

    def node_cost(self, x: Array, weight: Scalar) -> Scalar:
        tau = self.model.inverse_dynamics(x[0], x[1], x[2])
        return (self.duration / 2) * weight * self.cost(tau, x[1])

    def effort(self, y: Array) -> Scalar:
        """The effort integral by the quadrature (without the constraints' terms)."""
        x = self.states(self.positions(y))
        return jnp.sum(jax.vmap(self.node_cost)(x, self.tr["w"]))

    def objective(self, y: Array) -> Scalar:
        value = self.effort(y) + self._pinned(y)
        if self.path is None:
            return value
        pts, s = self.constraint_points(self.positions(y))
        return value + self.path.terms(values(self.path.constraints, pts, s))

    def value_grad_hess(self, y: Array):
        """`J`, `∇J` and the exact (or Gauss–Newton) `∇²J` in the free coordinates, from
        the model's per-point derivatives of the integrand (`integrand_derivatives`):
        `x_k = Σ_p L_p[k] Y + x0_k` is linear in `Y`."""
        tr = self.tr
        L = jnp.einsum("p,pkj,jl->pkl", self._scales(), tr["S"], tr["R"])  # (3, points, free)
        q = self.positions(y)
        x = self.states(q)

        d = self.model.integrand_derivatives(x, self.cost, curvature=not self.gauss_newton)
        scale = (self.duration / 2) * tr["w"]  # (N,)
        f = scale * d.value
        g = scale[:, None, None] * d.gradient  # (N, 3, n)
        h = scale[:, None, None, None, None] * d.hessian  # (N, 3, n, 3, n)
        pinned = jnp.broadcast_to((1 - tr["free"])[:, None], y.shape)
        grad = jnp.einsum("pkj,kpa->ja", L, g) + pinned * y
        tmp = jnp.einsum("kparb,rkl->kpalb", h, L)
        hess = jnp.einsum("pkj,kpalb->jalb", L, tmp)
        value = jnp.sum(f) + self._pinned(y)
        if self.path is not None:
            f_c, g_c, h_c = self._path_blocks(q)
            value, grad, hess = value + f_c, grad + g_c, hess + h_c
        m, n = y.shape
        hess = hess.reshape(m * n, m * n) + jnp.diag(pinned.reshape(m * n))
        return value, grad, hess

    def _path_blocks(self, q: Array):
        """The constraints' terms, their gradient `(free, n)` and Hessian `(free, n,
        free, n)` in the free coordinates, from each point's margins and Jacobians
        (the multipliers' curvature left out for `gauss_newton`)."""
        path, tr = self.path, self.tr
        pts, s = self.constraint_points(q)
        c, jac = margins_and_jacobians(path.constraints, pts, s)
        g, h, w = path.blocks(c, jac)
        if not self.gauss_newton:
            h = h - multiplier_curvature(path.constraints, pts, s, w)
        lc = tr["S"][0] @ tr["R"]  # (points, free)
        grad = jnp.einsum("kj,ka->ja", lc, g)
        hess = jnp.einsum("kj,kab,kl->jalb", lc, h, lc)
        return path.terms(c), grad, hess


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


def _scaled(state: _NewtonState):
    """A Newton step's data in coordinates scaled by the Hessian's diagonal: the scale
    `d`, the scaled Hessian and gradient, whether this is the first step (which only
    evaluates the guess), and the cost scale of the convergence test: the cost, or a
    millionth of the first guess's when the optimum is zero (free end velocities
    without gravity: the geodesic); NaN at the first step, which is accepted whatever
    it measures."""
    diag = jnp.abs(jnp.diag(state.hess))
    d = jnp.sqrt(jnp.maximum(diag, 1e-12 * jnp.max(diag)))
    hs = state.hess / jnp.outer(d, d)
    gs = state.grad.reshape(state.grad.size) / d
    scale = jnp.abs(state.value) + 1e-6 * jnp.abs(state.initial)
    return d, hs, gs, ~state.evaluated, scale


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
        d, hs, gs, first, scale = _scaled(state)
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


#: The searched Newton's backtracking: `α = 2^-k` for `k = 0, ..., _TRIALS − 1`.
_TRIALS = 40


class _SearchedNewton(_DampedNewton):
    """Newton's method for `∇J(y) = 0` with a backtracking line search, for problems
    with path constraints: each step solves `(H + μI)δ = −g` (in the same scaled
    coordinates) with the least shift `μ`, from `1e-10`, that makes the Hessian
    positive definite, then halves the step until `J` falls enough (Armijo). The
    augmented Lagrangian's terms are once, not twice, differentiable where a
    constraint turns on, so a full step's model does not see a constraint that the
    step breaks: the search cuts the step at such a kink, and the next step's model has
    it. (With Levenberg–Marquardt damping the active set flipped at every step and the
    solve crawled along the boundary: a G1 swing ran 256 steps without converging.)
    The convergence test is `_DampedNewton`'s."""

    def step(self, fn, y, args, options, state, tags):
        d, hs, gs, first, scale = _scaled(state)
        newton, positive, s, _ = _newton_and_damped(hs, gs, jnp.asarray(1e-10, gs.dtype))
        decrement = 0.5 * (gs @ newton)
        converged = ~first & positive & (decrement <= self.rtol * scale + self.atol)
        direction = (s / d).reshape(y.shape)
        slope = gs @ s
        alpha = _backtrack(args, y, direction, state.value, slope)
        alpha = jnp.where(first | converged, 1.0, alpha)
        y_new = y + alpha * direction
        value, grad, hess = args.value_grad_hess(y_new)
        initial = jnp.where(first & jnp.isnan(state.initial), value, state.initial)
        accept = first | (jnp.isfinite(value) & (value <= state.value + 1e-4 * alpha * slope))
        new = _NewtonState(
            initial=initial,
            value=jnp.where(accept, value, state.value),
            grad=jnp.where(accept, grad, state.grad),
            hess=jnp.where(accept, hess, state.hess),
            damping=state.damping,
            growth=state.growth,
            converged=converged | (~first & ~accept),
            evaluated=jnp.array(True),
            step=state.step + 1,
        )
        return jnp.where(accept, y_new, y), new, None


def _backtrack(problem: "_Problem", y: Array, direction: Array, value: Scalar, slope: Scalar):
    """The longest `α = 2^-k` along `direction` whose objective falls by Armijo's
    `1e-4 α slope` (the last trial if none does): a loop of objective evaluations,
    which cost a small part of a Hessian's."""

    def enough(alpha):
        trial = problem.objective(y + alpha * direction)
        return jnp.isfinite(trial) & (trial <= value + 1e-4 * alpha * slope)

    def cond(carry):
        alpha, k, ok = carry
        return ~ok & (k < _TRIALS)

    def body(carry):
        alpha, k, _ = carry
        alpha = 0.5 * alpha
        return alpha, k + 1, enough(alpha)

    one = jnp.ones((), y.dtype)
    alpha, _, _ = jax.lax.while_loop(cond, body, (one, jnp.array(1), enough(one)))
    return alpha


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


class OffsetTrajectory(AbstractTrajectory):
    """A collocation polynomial plus a known motion: `minimum_effort(..., offset=...)`'s
    motion, `polynomial(t) + offset(t)`."""

    polynomial: CollocationTrajectory
    offset: AbstractTrajectory

    @property
    def duration(self):
        return self.polynomial.duration

    def position(self, t):
        return self.polynomial.position(t) + self.offset.position(t)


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
    - `clearance`: with `constraints=`, the least margin of the constraints over
      `DENSE · nodes` equally spaced times (the ends included; `+inf` without).
    - `trajectory`: the motion as a [`gaitgeo.AbstractTrajectory`][] (a
      [`CollocationTrajectory`][gaitgeo.optimal.CollocationTrajectory], or with
      `offset=` an [`OffsetTrajectory`][gaitgeo.optimal.OffsetTrajectory]) for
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
    clearance: Scalar
    trajectory: AbstractTrajectory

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


def _check_acceleration(name, a, v, n):
    """An end acceleration: `(n,)` and finite, for an end whose velocity is fixed."""
    if a is None:
        return None
    if v is None:
        end = "va" if name == "aa" else "vb"
        raise ValueError(
            f"`{name}` fixes an end acceleration, which needs that end's velocity fixed too "
            f"(`{end}`); it is None (free)."
        )
    a = check_config(name, a, n)
    value = _concrete(a)
    if value is not None and not np.all(np.isfinite(value)):
        raise ValueError(f"`{name}` must be finite, got {value}.")
    return a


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
    aa: Config | None = None,
    ab: Config | None = None,
    cost: str | AbstractCost = "torque_sq",
    nodes: int = 32,
    points: int | None = None,
    guess: AbstractTrajectory | None = None,
    coarse: tuple[int, ...] | str = "auto",
    rtol: float = 1e-12,
    max_steps: int = 256,
    hessian: str = "exact",
    constraints=None,
    constraint_tol: float | None = None,
    outer_steps: int = 50,
    offset: AbstractTrajectory | None = None,
) -> Optimum:
    """The motion from `qa` to `qb` in `duration` seconds of least effort, under the
    robot's full dynamics (gravity included).

    **Arguments:**

    - `model`: a fully actuated robot ([`gaitgeo.AbstractRobotModel`][]).
    - `qa`, `qb`: end positions, shape `(n,)`.
    - `duration`: seconds, `> 0`.
    - `va`, `vb`: end velocities; `None` (default) leaves that end free. Rest to rest
      is `va=vb=zeros`.
    - `aa`, `ab`: end accelerations, for an end whose velocity is fixed; `None`
      (default) leaves them free (the least-effort motion from rest starts with an
      acceleration of its own).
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
      derivatives only, `Jτᵀ 2a Jτ`: positive semidefinite, linear convergence, so more
      steps and a tighter `rtol` for the same accuracy; for the torque-squared costs).
      Through autodiff a Gauss–Newton step is about 3× cheaper; on a planar chain,
      whose derivatives are closed forms, the two cost about the same.
    - `constraints`: path constraints, one [`gaitgeo.AbstractConstraint`][] or a
      sequence ([`gaitgeo.Clearance`][], [`gaitgeo.Avoid`][],
      [`gaitgeo.JointLimits`][], a [`gaitgeo.Constraint`][]; their path parameter
      is `s = t / T`), kept at the quadrature points by the exponential method of
      multipliers around a Newton method with a line search (`λ ← λ e^{−ρg}` between
      solves, safeguarded; `ρ` raised tenfold when the violation stalls) and checked
      between them
      (`Optimum.clearance`). `RESULTS.constraint_infeasible` when an end state
      violates one; `nonlinear_max_steps_reached` after `outer_steps` multiplier
      updates without KKT to `constraint_tol` at the points and the motion inside to
      ten times it between them (default 1e-8 in float64, 1e-4 in float32, in the
      constraints' units). The derivative holds the active
      constraints as equalities (implicit function theorem on the KKT point).
    - `offset`: a known motion added to the planned one (an
      [`gaitgeo.AbstractTrajectory`][] over `[0, duration]`): the motion is the
      polynomial that meets the end conditions plus `offset(t)`, and its effort and
      constraints are the sum's (a walk's swing: a path at rest at its ends plus the
      key states' own velocities and accelerations).

    **Returns:** an [`gaitgeo.optimal.Optimum`][]. Under `jax.vmap` every problem
    reports its own `result`; nothing raises for a problem that does not converge.

    Differentiable with respect to the model's parameters, the boundary states and the
    duration (implicit function theorem at the optimum).
    """
    return minimum_effort_program(
        model, qa, qb, duration, va=va, vb=vb, aa=aa, ab=ab, cost=cost, nodes=nodes,
        points=points, guess=guess, coarse=coarse, rtol=rtol, max_steps=max_steps,
        hessian=hessian, constraints=constraints, constraint_tol=constraint_tol,
        outer_steps=outer_steps, offset=offset,
    )()  # fmt: skip


def minimum_effort_program(
    model: AbstractRobotModel,
    qa: Config,
    qb: Config,
    duration,
    *,
    va: Config | None = None,
    vb: Config | None = None,
    aa: Config | None = None,
    ab: Config | None = None,
    cost: str | AbstractCost = "torque_sq",
    nodes: int = 32,
    points: int | None = None,
    guess: AbstractTrajectory | None = None,
    coarse: tuple[int, ...] | str = "auto",
    rtol: float = 1e-12,
    max_steps: int = 256,
    hessian: str = "exact",
    constraints=None,
    constraint_tol: float | None = None,
    outer_steps: int = 50,
    offset: AbstractTrajectory | None = None,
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
    aa, ab = (_check_acceleration(k, a, v, n) for k, a, v in (("aa", aa, va), ("ab", ab, vb)))
    duration = check_duration(duration)
    nodes = int(nodes)
    fixed = [x is not None for x in (va, vb, aa, ab)]
    need = 2 + sum(fixed) + 1
    if nodes < need:
        raise ValueError(
            f"nodes={nodes} is too few for these boundary conditions: the end positions"
            f"{' and fixed end derivatives' if need > 3 else ''} take {need - 1} of the "
            f"polynomial's coefficients, leaving none free. Use nodes >= {need} (32 is "
            "the default)."
        )
    qa, qb, va, vb, aa, ab, duration = strong_types((qa, qb, va, vb, aa, ab, duration))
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
    levels = _levels(coarse, nodes, points, *fixed, qa.dtype)
    va, vb, aa, ab = (jnp.zeros_like(qa) if v is None else v for v in (va, vb, aa, ab))
    args = (model, cost, qa, qb, va, vb, jnp.stack([aa, ab]), duration, levels, q0, rtol,
            max_steps)  # fmt: skip
    path = _check_path(constraints, constraint_tol, outer_steps, qa.dtype)
    if offset is not None and not isinstance(offset, AbstractTrajectory):
        raise TypeError(f"offset must be a gaitgeo trajectory, got {type(offset).__name__}.")
    return Program(_minimum_effort, args + (hessian == "gauss-newton", *path, offset))


def _check_path(constraints, constraint_tol, outer_steps, dtype):
    """`(constraints, outer_steps, constraint_tol)` for `_minimum_effort`: the
    constraints as a tuple (or `None`), the tolerance by the dtype by default."""
    if constraints is None:
        return None, 1, 0.0
    constraints = as_constraints(constraints, "minimum_effort")
    if int(outer_steps) < 1:
        raise ValueError(f"minimum_effort: outer_steps must be positive, got {outer_steps}.")
    ctol = default_tolerance(dtype, 1e-8, 1e-4) if constraint_tol is None else constraint_tol
    if not float(ctol) > 0:
        raise ValueError(f"minimum_effort: constraint_tol must be positive, got {ctol}.")
    return constraints, int(outer_steps), float(ctol)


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


def _levels(coarse, nodes, points, fix_a, fix_b, acc_a, acc_b, dtype) -> tuple[dict, ...]:
    """Each level's transcription (as arrays), coarse to fine: a coarse level of `c`
    nodes has `points · c / nodes` quadrature points (rounded up); from the second
    level on, `"up"` prolongs the previous level's nodal values to its own nodes."""
    out, previous = [], None
    for c in coarse + (nodes,):
        m = max(c, -(-points * c // nodes))
        consts = dict(_transcription(c, m, fix_a, fix_b, acc_a, acc_b))
        if previous is not None:
            consts["up"] = _prolongation(previous, c)
        out.append({k: jnp.asarray(v, dtype) for k, v in consts.items()})
        previous = c
    return tuple(out)


def _check_guess_covers(guess: AbstractTrajectory, duration) -> None:
    """A guess must cover `[0, duration]`: read beyond its own duration, a polynomial
    guess is extrapolated (a cost of 1e53 from a continuation's guess built for the
    wrong duration). Checked where both durations are concrete."""
    have, need = _concrete(guess.duration), _concrete(duration)
    if have is not None and need is not None and float(have) < float(need) * (1 - 1e-9):
        raise ValueError(
            f"guess lasts {float(have):.6g} s but the problem lasts {float(need):.6g} s: "
            "a guess must cover [0, duration] (rebuild it for this duration, for example "
            "CollocationTrajectory(optimum.trajectory.coefficients, duration))."
        )


def _values_at_nodes(guess, nodes: int, qa, qb, va, vb, duration) -> Array:
    """The guess's positions at the LGL nodes, `(nodes, n)`: by default the Hermite
    cubic through the end states (constant speed `(qb − qa)/T` at a free end)."""
    x = jnp.asarray(lgl_nodes(nodes)[0], qa.dtype)
    if guess is not None:
        if not isinstance(guess, AbstractTrajectory):
            raise TypeError(f"guess must be a gaitgeo trajectory, got {type(guess).__name__}.")
        _check_guess_covers(guess, duration)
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


def _coordinates(problem: _Problem, q0: Array) -> Array:
    """The free coordinates of the nodal values `q0` (projected onto the end
    conditions)."""
    zero = jnp.zeros((problem.tr["R"].shape[1], problem.qa.shape[0]), problem.qa.dtype)
    return problem.tr["R"].T @ (q0 - problem.positions(zero))


def _solve_level(problem: _Problem, q0: Array, rtol, max_steps, initial=None):
    """Damped Newton on one level's problem from the nodal values `q0`: the root find's
    solution (its `value` the free coordinates). `initial`: the cost that the
    convergence test's floor is relative to (by default the start's own; a finer
    level keeps the first level's, since its start may already cost ~0)."""
    y0 = _coordinates(problem, q0)
    method = _DampedNewton if problem.path is None else _SearchedNewton
    solver = method(rtol=rtol, atol=0.0)
    # One more step than Newton steps: the first only evaluates the guess (_NewtonState).
    options = {} if initial is None else {"initial": initial}
    return optx.root_find(
        _reduced_gradient, solver, y0, problem, options, max_steps=max_steps + 1, throw=False
    )


# -- path constraints: the method of multipliers around the searched Newton -------------

#: The implicit function theorem holds the active constraints by a penalty this much
#: stiffer than the augmented Lagrangian's (as the constrained geodesic does).
_STIFF = 1e8


class _Outer(eqx.Module):
    """The augmented Lagrangian's loop state: the free coordinates `y`, the
    multipliers, the last violation at the points, the outer iterations and the
    Newton steps taken, and whether it has converged."""

    y: Array
    state: Multipliers
    violation: Scalar
    outer: Array
    steps: Array
    done: Array


def _with_state(problem: _Problem, state: Multipliers) -> _Problem:
    return eqx.tree_at(lambda p: p.path.state, problem, state)


def _initial_multipliers(problem: _Problem, y: Array) -> Multipliers:
    """The method of multipliers' start, per margin (each column of `(points, p)`,
    since a problem's margins come in different units and sizes: a sole's in cm, joint
    limits' in rad): `ρ₀ = 10 / max|g|` over that margin's points, so that the smooth
    terms bend over a tenth of its size, and `λ₀ = |J| / (K max|g|)`, `K` margins, so
    that together they weigh about as much as the effort (`|J|` at the start); the
    multipliers of the constraints that do not hold the optimum then decay by
    `exp(−ρg)` at each update. (One `ρ` for all, from the largest margin, left a Solo12
    sole 8 cm below the floor: its joint limits are 8.5 rad away.)"""
    pts, s = problem.constraint_points(problem.positions(y))
    c = values(problem.path.constraints, pts, s)
    size = jnp.maximum(jnp.max(jnp.abs(c), axis=0), 1e-6)  # (p,)
    effort = jnp.maximum(jnp.abs(problem.effort(y)), 1e-12)
    lam = jnp.broadcast_to(effort / (c.size * size), c.shape)
    return Multipliers(lam, jnp.zeros_like(c), 10.0 / size)


def _dense_margins(problem: _Problem, q: Array) -> Array:
    """The constraints' margins between the points `(samples, p)`: at each dense sample
    that is a local minimum, the least of the parabola through it and its two
    neighbours (a sampled curve's own minimum lies between samples: at 8 samples a node
    the paper's leg's hip went 7e-5 rad past a ceiling that every sample kept), the
    sample's own margin elsewhere."""
    s = (problem.tr["uniform"] + 1) / 2
    m = values(problem.path.constraints, problem.dense_positions(q), s)
    before, after = jnp.roll(m, 1, axis=0), jnp.roll(m, -1, axis=0)
    curvature = after - 2 * m + before
    slope = 0.5 * (after - before)
    # Only at a sample that is a local minimum (its vertex then within half a sample):
    # beside a touch at an end, where the margin rises as `τ³`, a parabola through
    # three samples dips below zero where the margin does not, and the tightening
    # chased that dip until the motion blew up (a Solo12 swing).
    low = (m <= before) & (m <= after)
    inside = low & (curvature > 0)
    vertex = m - slope**2 / (2 * jnp.where(inside, curvature, 1.0))
    interior = jnp.arange(m.shape[0])[:, None]
    interior = (interior > 0) & (interior < m.shape[0] - 1)
    return jnp.where(inside & interior, jnp.minimum(m, vertex), m)


def _dips(problem: _Problem, y: Array) -> Array:
    """How far the motion goes below its constraints between the points beside each
    point `(points, p)`: the largest dip (zero if none) of the dense margins
    (`_dense_margins`) nearest that point."""
    dip = jnp.maximum(0.0, -_dense_margins(problem, problem.positions(y)))
    return jnp.max(problem.tr["beside"][:, :, None] * dip[:, None, :], axis=0)


def _outer_update(problem: _Problem, y, state: Multipliers, violation, rho0, inner_ok, ctol):
    """The multiplier, penalty and tightening updates after a Newton solve: `(state,
    violation, converged)`, converged when the solve did, KKT holds to `ctol` at the
    points and the dense samples between them are inside to `10 ctol`. A point next to
    samples that dip below a constraint has it tightened by the dip (as the
    constrained geodesic's nodes), once the points hold."""
    pts, s = problem.constraint_points(problem.positions(y))
    margins = values(problem.path.constraints, pts, s)
    c = margins - state.offset
    new_violation = jnp.max(jnp.maximum(-c, 0.0))
    lam = smooth_multipliers(c, state)
    w = smooth_weights(c, state)
    slack = jnp.max(w * jnp.maximum(c, 0.0)) / (1.0 + jnp.max(w))
    near = _dips(problem, y)
    stol = 10.0 * ctol
    raise_here = (near > stol) & (new_violation <= 10.0 * ctol)
    # By the dip itself: the polynomial's bulge between the points moves with them (a
    # raise of twice the dip left 0.4 mrad of slack on the paper's leg).
    raised = tighten(state.offset, c, near, raise_here, ctol, first=1.0, later=1.0)
    offset = state.offset + raised
    stalled = (new_violation > 0.25 * violation) & (new_violation > ctol)
    rho = jnp.where(stalled, jnp.minimum(state.rho * 10.0, rho0 * 1e8), state.rho)
    inside = jnp.max(near) <= stol
    converged = inner_ok & (new_violation <= ctol) & (slack <= ctol) & inside
    return Multipliers(lam, offset, rho), new_violation, converged


def _augmented_lagrangian(problem: _Problem, q0, rtol, max_steps, initial, outer_steps, ctol):
    """Damped Newton on the effort plus the constraints' terms at fixed multipliers,
    then the multiplier, penalty and tightening updates (`_outer_update`), until KKT
    holds to `ctol` at the points and the motion between them is inside, or
    `outer_steps` updates. Each solve starts where the last
    ended. `problem` carries no gradient (the implicit function theorem is applied
    once, at the end: `_held`)."""
    y0 = _coordinates(problem, q0)
    start = _initial_multipliers(problem, y0)
    rho0 = start.rho
    init = _Outer(
        y=y0,
        state=start,
        violation=jnp.asarray(jnp.inf, y0.dtype),
        outer=jnp.array(0),
        steps=jnp.array(0),
        done=jnp.array(False),
    )

    def cond(o: _Outer):
        return ~o.done & (o.outer < outer_steps)

    def body(o: _Outer):
        staged = _with_state(problem, o.state)
        sol = _solve_level(staged, staged.positions(o.y), rtol, max_steps, initial)
        ok = sol.result == optx.RESULTS.successful
        state, violation, done = _outer_update(
            staged, sol.value, o.state, o.violation, rho0, ok, ctol
        )
        steps = o.steps + sol.stats["num_steps"] - 1
        return _Outer(sol.value, state, violation, o.outer + 1, steps, done)

    return jax.lax.while_loop(cond, body, init)


def _held(problem: _Problem, y: Array, state: Multipliers, ctol: float) -> _Problem:
    """The problem whose optimum `y` is with the constraints that hold it (on their
    tightened boundary to `1e3 ctol`) as equalities through `y` itself, by a stiff
    quadratic penalty with their multipliers `λ` (so their weight there is exactly
    `λ`), and the others out of it: its root find's implicit adjoint is the KKT
    point's derivative, the active constraints held (the smooth terms' small weights
    on the constraints that are inside are dropped)."""
    pts, s = problem.constraint_points(problem.positions(y))
    c = jax.lax.stop_gradient(values(problem.path.constraints, pts, s))
    holds = c - state.offset <= 1e3 * ctol
    lam = jnp.where(holds, state.lam, 0.0)
    offset = jnp.where(holds, c, -1e30)
    rho = _STIFF * jnp.maximum(jnp.max(lam * state.rho), 1e-30)  # the smooth terms' λρ
    held = PathTerms(problem.path.constraints, Multipliers(lam, offset, rho), held=True)
    return eqx.tree_at(lambda p: p.path, problem, held)


class _Level(eqx.Module):
    """One level's solve: the root find's solution (its implicit adjoint the
    optimum's derivative), the Newton steps taken, whether the method of multipliers
    converged (true without constraints), the cost the convergence test's floor is
    relative to, and `‖∇J‖∞` at the solution."""

    solution: optx.Solution
    steps: Array
    kept: Array
    initial: Scalar
    gradient_norm: Scalar


class _Found(optx.AbstractRootFinder):
    """A root finder that takes no step: its `y0` is the root, found already (by the
    method of multipliers). Run by `optimistix.root_find`, it attaches the implicit
    adjoint of `fn` at that root without evaluating, or tracing, the solve again."""

    rtol: float = 0.0
    atol: float = 0.0
    norm: Callable = optx.max_norm

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        return None

    def step(self, fn, y, args, options, state, tags):
        return y, state, None

    def terminate(self, fn, y, args, options, state, tags):
        return jnp.array(True), optx.RESULTS.successful

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return y, aux, {}


def _solve_constrained(problem: _Problem, q0, rtol, max_steps, initial, outer_steps, ctol):
    """One level with path constraints: the method of multipliers without gradients,
    then its optimum as the root of the held problem (`_held`), whose implicit
    adjoint differentiates the KKT point."""
    fixed = no_gradient(problem)
    if initial is None:  # the start's cost, for every solve of the method
        initial = fixed.effort(_coordinates(fixed, q0))
    found = _augmented_lagrangian(fixed, q0, rtol, max_steps, initial, outer_steps, ctol)
    held = _held(problem, found.y, no_gradient(found.state), ctol)
    sol = optx.root_find(_reduced_gradient, _Found(), found.y, held, throw=False)
    residual = jnp.max(jnp.abs(_reduced_gradient(found.y, no_gradient(held))))
    return _Level(sol, found.steps, found.done, initial, residual)


def _solve(problem: _Problem, q0, rtol, max_steps, initial, outer_steps, ctol) -> _Level:
    """One level, with its path constraints if it has any."""
    if problem.path is not None:
        return _solve_constrained(problem, q0, rtol, max_steps, initial, outer_steps, ctol)
    sol = _solve_level(problem, q0, rtol, max_steps, initial)
    residual = jnp.max(jnp.abs(sol.state.grad))
    return _Level(sol, sol.stats["num_steps"] - 1, jnp.array(True), sol.state.initial, residual)


def _path_terms(constraints, tr: dict, qa: Array) -> PathTerms:
    """Empty multipliers for the constraints at the quadrature points of `tr`."""
    s = (tr["z"] + 1) / 2
    p = eqx.filter_eval_shape(values, constraints, jnp.zeros((s.shape[0],) + qa.shape, qa.dtype),
                              s).shape[-1]  # fmt: skip
    zeros = jnp.zeros((s.shape[0], p), qa.dtype)
    return PathTerms(constraints, Multipliers(zeros, zeros, jnp.ones((), qa.dtype)))


def _clearance(problem: _Problem, q: Array) -> Scalar:
    """The least margin of the constraints between the points (`_dense_margins`; `+inf`
    without)."""
    if problem.path is None:
        return jnp.asarray(jnp.inf, q.dtype)
    return jnp.min(_dense_margins(problem, q))


def _constrained_result(result, problem: _Problem, q, level: _Level, ctol):
    """`constraint_infeasible` when an end state violates a constraint,
    `nonlinear_max_steps_reached` when the augmented Lagrangian ran out of outer
    iterations (converged, the motion is inside its constraints to `ctol` at the points
    and `10 ctol` between them); `result` otherwise. A motion that an unfinished method
    left below its constraints is no proof that none keeps them: reported infeasible
    until the twenty-second session, 11 of 192 G1 swings that 50 updates left up to
    8e-7 m under the floor were met by 200."""
    if problem.path is None:
        return result
    s_ends = jnp.stack([jnp.zeros_like(problem.duration), jnp.ones_like(problem.duration)])
    ends = values(problem.path.constraints, jnp.stack([q[0], q[-1]]), s_ends)
    infeasible = jnp.any(ends < -ctol)
    result = RESULTS.where(level.kept, result, RESULTS.nonlinear_max_steps_reached)
    return RESULTS.where(infeasible, RESULTS.constraint_infeasible, result)


@eqx.filter_jit
def _minimum_effort(
    model, cost, qa, qb, va, vb, accelerations, duration, levels, q0, rtol, max_steps,
    gauss_newton=False,
    constraints=None, outer_steps=30, ctol=1e-8, offset=None,
):  # fmt: skip
    """`levels`: the transcription of each node count, coarse to fine, with `"up"` (from
    the second on) prolonging the previous level's nodal values; `q0` the guess at the
    first level's nodes. Each coarse optimum (converged or not) starts the next level;
    only the last is differentiated (its implicit adjoint does not depend on its start).
    With `constraints`, every level is solved with them (`_solve_constrained`)."""
    count_trace("minimum_effort")

    def problem_at(tr):
        terms = None if constraints is None else _path_terms(constraints, tr, qa)
        shift = None if offset is None else _shift_of(offset, tr, duration)
        return _Problem(model, cost, qa, qb, va, vb, duration, tr, gauss_newton, terms,
                        accelerations, shift)  # fmt: skip

    coarse_steps, initial = jnp.array(0), None
    for tr, finer in zip(levels[:-1], levels[1:]):
        problem = problem_at(tr)
        level = _solve(problem, q0, rtol, max_steps, initial, outer_steps, ctol)
        q0 = finer["up"] @ jax.lax.stop_gradient(problem.positions(level.solution.value))
        coarse_steps = coarse_steps + level.steps
        initial = jax.lax.stop_gradient(level.initial)
    tr = levels[-1]
    problem = problem_at(tr)
    level = _solve(problem, q0, rtol, max_steps, initial, outer_steps, ctol)
    sol = level.solution
    y = sol.value
    poly = problem.positions(y)
    s = 2 / duration
    q, qd, qdd = poly, s * (tr["D"] @ poly), s**2 * (tr["D"] @ (tr["D"] @ poly))
    polynomial = CollocationTrajectory(tr["Vinv"] @ poly, duration)
    trajectory = polynomial
    if problem.shift is not None:
        q, qd, qdd = (a + b for a, b in zip((q, qd, qdd), problem.shift.nodes))
        trajectory = OffsetTrajectory(polynomial, offset)
    torque = jax.vmap(model.inverse_dynamics)(q, qd, qdd)
    value = problem.effort(y)
    result = RESULTS.promote(sol.result)
    finite = jnp.isfinite(value) & jnp.all(jnp.isfinite(q))
    result = RESULTS.where(finite, result, RESULTS.nonlinear_divergence)
    clearance = _clearance(problem, jax.lax.stop_gradient(poly))
    result = _constrained_result(result, problem, q, level, ctol)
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
        iterations=level.steps,
        coarse_iterations=coarse_steps,
        gradient_norm=jax.lax.stop_gradient(level.gradient_norm),
        clearance=clearance,
        trajectory=trajectory,
    )


# -- the least work -------------------------------------------------------------------------

#: The smoothing `ε` (W) of [`minimum_work`][gaitgeo.optimal.minimum_work]'s solves, in
#: order, each started from the last one's optimum: the first rounds the kinks of
#: `|τᵢ q̇ᵢ|` off enough for Newton from the cubic, the last leaves the smoothed cost
#: within `ε` per joint and second of the true work.
WORK_SMOOTHING = (1e-1, 1e-2, 1e-3, 1e-4)


class WorkOptimum(eqx.Module):
    """The least mechanical work (what
    [`minimum_work`][gaitgeo.optimal.minimum_work] returns).

    - `optimum`: the [`Optimum`][gaitgeo.optimal.Optimum] of the last solve that
      succeeded (of the first solve, with its result code, if none did); its `cost` is
      the smoothed work at that solve's smoothing.
    - `work`: that motion's unsmoothed `∫ Σ |τᵢ q̇ᵢ| dt` (J), by Simpson's rule on
      equally spaced samples: what any planner's work is measured by.
    - `bound`: a hard lower bound on the least work with these boundary conditions.
      The torques' work is the change of energy `ΔT + ΔV`, and `Σ |τᵢ q̇ᵢ| ≥ |τᵀq̇|`, so
      the work is at least `|ΔT + ΔV|`; at a free end velocity the kinetic energy there
      is any `T ≥ 0`, and the bound is how near zero that leaves `ΔT + ΔV` (zero with
      both ends free).
    - `solved`, `iterations`: each solve's success and Newton steps, in smoothing order.

    The least work lies in `[bound, work]`: `gap = work − bound` says how far from the
    least possible the motion can be, whatever local optimum the solves reached.
    """

    optimum: Optimum
    work: Scalar
    bound: Scalar
    solved: Array
    iterations: Array

    @property
    def result(self) -> RESULTS:
        return self.optimum.result

    @property
    def success(self):
        return self.optimum.success

    @property
    def gap(self) -> Scalar:
        """`work − bound` (J): at most this far above the least work possible."""
        return self.work - self.bound

    @property
    def trajectory(self) -> AbstractTrajectory:
        return self.optimum.trajectory


def minimum_work(
    model: AbstractRobotModel,
    qa: Config,
    qb: Config,
    duration,
    *,
    va: Config | None = None,
    vb: Config | None = None,
    nodes: int = 32,
    points: int | None = None,
    guess: AbstractTrajectory | None = None,
    smoothing: tuple[float, ...] = WORK_SMOOTHING,
    samples: int = 4001,
    rtol: float = 1e-12,
    max_steps: int = 512,
) -> WorkOptimum:
    """The motion from `qa` to `qb` in `duration` seconds of least mechanical work
    `∫ Σ |τᵢ q̇ᵢ| dt` (no regeneration), under the robot's full dynamics, with a
    certificate: its hard lower bound `|ΔT + ΔV|`.

    The absolute value has a kink wherever a joint's power changes sign, which defeats
    both Newton's method and the quadrature: at `2 · nodes` Gauss points and a small
    smoothing, the optimiser puts the power's sign changes between the points, and the
    motion's true work came out 3–5 % above its own cost and above the planners' it
    started from (measured on the paper's leg). So the work is minimised by
    [`minimum_effort`][gaitgeo.optimal.minimum_effort] with
    [`MechanicalWork`][gaitgeo.optimal.MechanicalWork] smoothed by each `ε` of
    `smoothing` in turn (continuation: each solve starts from the last one's
    optimum), on `points` (default `8 · nodes`) Gauss points, and the result's work
    is measured unsmoothed on `samples` equally spaced samples.

    **Arguments:** as [`minimum_effort`][gaitgeo.optimal.minimum_effort]'s (`guess`
    starts the first solve), and

    - `smoothing`: the `ε` of each solve (W), positive;
      [`WORK_SMOOTHING`][gaitgeo.optimal.WORK_SMOOTHING] by default.
    - `samples`: odd, at least 3: the samples of the unsmoothed work (its kinks and
      the polynomial's wiggles need many: on the paper's leg at 0.3 s Simpson's rule
      read one optimum 5e-4 low at 401 samples, 8e-7 at 2001, 2e-7 at 4001).

    **Returns:** a [`WorkOptimum`][gaitgeo.optimal.WorkOptimum]. Works under `jax.jit`
    and `jax.vmap` (each problem keeps its own last successful solve); the two kinds
    of solve (from the default cubic with its coarse levels, and from a guess) are one
    compiled program each, whatever the smoothing.
    """
    smoothing = tuple(float(e) for e in smoothing)
    if not smoothing or not all(e > 0 for e in smoothing):
        raise ValueError(
            f"minimum_work: smoothing must be positive values of ε (W), got {smoothing}."
        )
    samples = int(samples)
    if samples < 3 or samples % 2 == 0:
        raise ValueError(
            f"minimum_work: samples must be odd and at least 3 (Simpson's rule), got {samples}."
        )
    points = 8 * int(nodes) if points is None else points
    best, solved, iterations = None, [], []
    for eps in smoothing:
        start = guess if best is None else best.trajectory
        opt = minimum_effort(
            model, qa, qb, duration, va=va, vb=vb, cost=MechanicalWork(eps), nodes=nodes,
            points=points, guess=start, rtol=rtol, max_steps=max_steps,
        )  # fmt: skip
        solved.append(opt.success)
        iterations.append(opt.iterations)
        best = opt if best is None else _kept(opt, best)
    work = _unsmoothed_work(model, best.trajectory, samples)
    bound = work_bound(model, qa, qb, va, vb)
    return WorkOptimum(best, work, bound, jnp.stack(solved), jnp.stack(iterations))


def _kept(new: Optimum, last: Optimum) -> Optimum:
    """`new` where it succeeded or `last` did not, else `last` (per problem under vmap)."""
    keep = new.success | ~last.success
    return jax.tree.map(lambda a, b: jnp.where(keep, a, b), new, last)


@eqx.filter_jit
def _unsmoothed_work(model, trajectory: AbstractTrajectory, samples: int) -> Scalar:
    """`∫ Σ |τᵢ q̇ᵢ| dt` on `samples` equally spaced samples (Simpson's rule)."""
    count_trace("unsmoothed_work")
    s = trajectory.sample(samples)
    return mechanical_work(s.t, jax.vmap(model.inverse_dynamics)(s.q, s.qd, s.qdd), s.qd)


@eqx.filter_jit
def work_bound(model, qa, qb, va=None, vb=None) -> Scalar:
    """A hard lower bound on the mechanical work `∫ Σ |τᵢ q̇ᵢ| dt` of every motion from
    `(qa, va)` to `(qb, vb)`, in any time: the torques' work is the change of energy
    `ΔT + ΔV`, and `Σ |τᵢ q̇ᵢ| ≥ |τᵀq̇|`, so the work is at least `|ΔT + ΔV|`. A free
    end velocity (`None`) leaves that end's energy anywhere from its potential energy
    up, and the bound is then the distance from zero to the interval of `ΔT + ΔV` that
    leaves (zero with both ends free)."""
    count_trace("work_bound")

    def energies(q, v):
        potential = model.potential_energy(q)
        if v is None:
            return potential, jnp.asarray(jnp.inf, potential.dtype)
        e = potential + model.kinetic_energy(q, v)
        return e, e

    low_a, high_a = energies(qa, va)
    low_b, high_b = energies(qb, vb)
    zero = jnp.zeros_like(low_a)
    return jnp.maximum(zero, jnp.maximum(low_b - high_a, low_a - high_b))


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
    continuation: tuple[float, ...] = (),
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
    `coarse_iterations` then count every start's steps. `continuation`: duration
    factors `k` (`> 0`) of more starts, each the optimum in `k` times the problem's
    duration rescaled to it (for example
    [`DURATION_CONTINUATION`][gaitgeo.optimal.DURATION_CONTINUATION]; two solves each).
    Returns an [`Optimum`][] whose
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
    continuation = _check_continuation(continuation)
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
    options = EffortOptions(
        cost, int(nodes), points, coarse, restarts, float(rtol), int(max_steps), continuation
    )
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


def _check_continuation(continuation) -> tuple[float, ...]:
    """`continuation` as a tuple of positive duration factors."""
    try:
        factors = tuple(float(k) for k in continuation)
    except (TypeError, ValueError):
        raise TypeError(
            "continuation must be a sequence of duration factors, for example "
            f"optimal.DURATION_CONTINUATION; got {continuation!r}."
        ) from None
    bad = [k for k in factors if not (k > 0 and np.isfinite(k))]
    if bad:
        raise ValueError(f"continuation factors must be positive and finite, got {bad}.")
    return factors


class EffortOptions(eqx.Module):
    """What the problems of a batch share besides the model: [`minimum_effort`][]'s
    options (the cost, `nodes`, `points`, `coarse`, `rtol`, `max_steps`) and the
    batch's `restarts` and `continuation`, for [`solve_with`][gaitgeo.optimal.solve_with] (the batch
    planner, the least-effort sweep)."""

    cost: str | AbstractCost
    nodes: int = eqx.field(static=True)
    points: int | None = eqx.field(static=True)
    coarse: tuple[int, ...] | str = eqx.field(static=True)
    restarts: tuple[tuple[int, ...], ...] = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    continuation: tuple[float, ...] = eqx.field(static=True, default=())


def _solve_one(shared, row) -> Optimum:
    """One problem of a batch (`row`) under the batch's `(model, options)`."""
    model, options = shared
    return solve_with(model, options, *row)


def solve_with(model, options: EffortOptions, qa, qb, duration, va, vb) -> Optimum:
    """One problem under a batch's options, inside a traced function: solved from
    `options.coarse`, from every ladder of `options.restarts` and by every duration
    continuation of `options.continuation` (`_continued`), keeping the lowest
    successful optimum (the first where none succeeds), its steps those of them all.
    `va`, `vb`: `None` for a free end."""

    def solve(ladder, T, guess=None) -> Optimum:
        return minimum_effort(
            model, qa, qb, T, va=va, vb=vb, cost=options.cost, nodes=options.nodes,
            points=options.points, coarse=ladder, rtol=options.rtol,
            max_steps=options.max_steps, guess=guess,
        )  # fmt: skip

    optima = [solve(ladder, duration) for ladder in (options.coarse, *options.restarts)]
    optima += [_continued(solve, options.coarse, duration, k) for k in options.continuation]
    return _lowest(optima)


def _continued(solve, coarse, duration, factor: float) -> Optimum:
    """A continuation start in the duration: the problem solved in `factor` times its
    duration (from `coarse`), and its optimum, the same polynomial in normalised time
    (`CollocationTrajectory`), solved again in the problem's own duration (its end
    velocities projected back onto the boundary conditions). Its steps count both."""
    longer = solve(coarse, factor * duration)
    guess = CollocationTrajectory(longer.trajectory.coefficients, duration)
    resumed = solve((), duration, guess)
    return _with_steps_of(resumed, (longer, resumed))


#: Duration factors of [`minimum_effort_batch`][]'s continuation starts for a
#: multi-start (`continuation=DURATION_CONTINUATION`): on the optimal-control benchmark's
#: problems, the optimum in 1.4 and 2 times the duration, rescaled, started Newton in
#: the basin of IPOPT's lower optimum on 3 of the 4 problems at 32 nodes where the
#: coarse ladders did not, and 1.7 times on one more (docs/optimality.md: how the
#: factors were chosen, and a problem set that was not looked at).
DURATION_CONTINUATION = (1.4, 1.7, 2.0)


def _lowest(optima: list[Optimum]) -> Optimum:
    """The lowest-cost successful optimum of several solves of one problem (the first
    where none succeeds), with `iterations` and `coarse_iterations` summed over all."""
    if len(optima) == 1:
        return optima[0]
    costs = jnp.stack([jnp.where(o.success, o.cost, jnp.inf) for o in optima])
    best = jnp.argmin(costs)  # 0 where every cost is inf
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *optima)
    return _with_steps_of(jax.tree.map(lambda x: x[best], stacked), optima)


def _with_steps_of(optimum: Optimum, solves) -> Optimum:
    """`optimum` with `iterations` and `coarse_iterations` summed over `solves` (every
    solve that went into it)."""
    return eqx.tree_at(
        lambda o: (o.iterations, o.coarse_iterations),
        optimum,
        (sum(o.iterations for o in solves), sum(o.coarse_iterations for o in solves)),
    )


@eqx.filter_jit
def _minimum_effort_rows(model, options: EffortOptions, batch, devices: tuple) -> Optimum:
    count_trace("minimum_effort_batch")
    # Each device solves its rows one after another, each stopping on its own.
    return map_rows(_solve_one, (model, options), batch, devices)
