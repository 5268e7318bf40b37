"""Constrained geodesics: the shortest path of the metric that keeps constraints
`g(q(s), s) >= 0` (a swing foot's clearance, obstacles, joint limits).

The path is the energy method's (midpoint rule, `nodes` nodes, ends clamped), and the
constraints are kept by an augmented Lagrangian: multiplier updates
`λ ← max(0, λ − ρ g)` between solves by the structured Newton of the energy method,
whose merit `E(q) + Σ ψ(g_k)` only adds a block to each node's diagonal, so the
block-tridiagonal solve is kept (both in one loop, so that under `vmap` each element
pays only its own Newton steps). Where no constraint is active the path is the
discrete geodesic; where one is, it slides along the boundary.

The constraints are imposed at the nodes and must hold along the continuous path (the
quintic Hermite interpolant of `Geodesic.evaluate`): after each outer iteration the
path is sampled `samples` times per segment, and a node next to a segment that dips
below a constraint has that constraint tightened by the dip, until the samples hold to
`sample_tol`. Gradients with respect to `qa`, `qb`, the metric's and the
constraints' parameters come from the implicit function theorem on the KKT point, the
active constraints held as equalities by a stiff penalty (relative error ~1e-8).
"""

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu

from .._constraints.augmented import Multipliers, multiplier_curvature, tighten
from .._constraints.augmented import margins_and_jacobians as _node_margins
from .._constraints.augmented import penalties as _penalties
from .._constraints.augmented import penalty_blocks as _penalty_blocks
from .._constraints.augmented import values as _values
from .._constraints.base import AbstractConstraint, as_constraints, constraint_values
from .._custom_types import Array, BoolScalar, Config, Scalar, Velocity
from .._geometry.metric import Metric
from .._solution import QUINTIC_HERMITE, RESULTS, Geodesic, monomials
from .._trace import count_trace, default_tolerance, no_gradient
from .base import AbstractGeodesicSolver
from .energy import (
    HESSIANS,
    EnergyBlocks,
    _blocks,
    _node_velocities,
    block_tridiagonal_apply,
    block_tridiagonal_factor,
    block_tridiagonal_solve,
    energy_blocks,
    path_energy,
    path_energy_and_length,
)

#: The implicit function theorem holds the active constraints by a penalty this much
#: stiffer than the energy's own curvature: their residual motion is ~1e-8 relative.
_STIFF = 1e8


class ALResult(eqx.Module):
    """What the augmented Lagrangian found: the nodes `z`, its state, the outer and
    Newton iterations, and whether it converged (KKT to tolerance, samples inside)."""

    z: Array
    state: Multipliers
    outer: Array
    newton: Array
    converged: BoolScalar


def _node_derivatives(q: Array, h: float) -> tuple[Array, Array]:
    """`dq/ds` and `d²q/ds²` at the nodes by second-order finite differences (central
    inside, one-sided at the ends)."""
    v = _node_velocities(q, h)
    a_first = (2.0 * q[0] - 5.0 * q[1] + 4.0 * q[2] - q[3]) / h**2
    a_last = (2.0 * q[-1] - 5.0 * q[-2] + 4.0 * q[-3] - q[-4]) / h**2
    a = jnp.concatenate([a_first[None], (q[2:] - 2.0 * q[1:-1] + q[:-2]) / h**2, a_last[None]])
    return v, a


def _between_nodes(q: Array, samples: int) -> tuple[Array, Array]:
    """The path's quintic Hermite interpolant (as `Geodesic.evaluate`) at `samples − 1`
    interior points of each segment: configurations `(N − 1, samples − 1, n)` and their
    `s`."""
    n_nodes = q.shape[0]
    h = 1.0 / (n_nodes - 1)
    v, a = _node_derivatives(q, h)
    t = jnp.arange(1, samples, dtype=q.dtype) / samples
    powers = jax.vmap(lambda x: monomials(x, 6))(t).T
    basis = jnp.asarray(QUINTIC_HERMITE, q.dtype) @ powers  # (6, S)
    pts = (
        basis[0][None, :, None] * q[:-1, None]
        + basis[1][None, :, None] * h * v[:-1, None]
        + basis[2][None, :, None] * h**2 * a[:-1, None]
        + basis[3][None, :, None] * q[1:, None]
        + basis[4][None, :, None] * h * v[1:, None]
        + basis[5][None, :, None] * h**2 * a[1:, None]
    )
    s = (jnp.arange(n_nodes - 1, dtype=q.dtype)[:, None] + t[None]) * h
    return pts, s


def _merit(metric, constraints, z, s, mask, state: Multipliers):
    """The merit `E + Σ ψ(g − offset)` at nodes `z`."""
    return path_energy(metric, z, "midpoint") + _penalties(_values(constraints, z, s), mask, state)


def _constraint_blocks(constraints, z, s, mask, state: Multipliers):
    """The gradient and Hessian blocks of the augmented-Lagrangian terms at `z`
    ([`penalty_blocks`][]) with the multipliers' curvature `− Σ w ∇²g` (the exact
    Hessian the implicit function theorem needs)."""
    c, jac = _node_margins(constraints, z, s)
    grad, hess, w = _penalty_blocks(c - state.offset, jac, mask, state)
    return grad, hess - multiplier_curvature(constraints, z, s, w) * mask[:, None, None]


class _Evaluation(eqx.Module):
    """Everything a Newton iteration of the augmented Lagrangian reads at one path `z`,
    from one evaluation of the metric and of the constraints there (so the loop traces
    each once): the energy and its Newton model, the margins at the nodes `c` `(N, p)`
    (offsets not taken off) and their Jacobians `jac` `(N, p, n)`, and the least
    margin of each segment's samples between the nodes, `between` `(N − 1, p)`."""

    energy: EnergyBlocks
    c: Array
    jac: Array
    between: Array


def _evaluate(method, metric, constraints, z, free, s) -> _Evaluation:
    energy = energy_blocks(metric, z, free, "midpoint", method.hessian)
    c, jac = _node_margins(constraints, z, s)
    pts, s_mid = _between_nodes(z, method.samples)
    between = jnp.min(_values(constraints, pts, s_mid), axis=1)
    return _Evaluation(energy, c, jac, between)


def _merit_at(ev: _Evaluation, mask, state: Multipliers) -> Scalar:
    """The merit of an evaluated path (as [`_merit`][])."""
    return ev.energy.energy + _penalties(ev.c, mask, state)


def _direction(ev: _Evaluation, free, state: Multipliers) -> tuple[Array, Array, BoolScalar]:
    """The Newton step on the merit at fixed multipliers, and the merit's gradient: the
    energy's blocks plus the constraints' Gauss–Newton blocks, shifted by the smallest
    multiple of the largest diagonal entry (from 1e-10, ×100) that makes the model
    positive definite. `(step, gradient, ok)`."""
    g_c, h_c, _ = _penalty_blocks(ev.c - state.offset, ev.jac, free[:, 0], state)
    grad, diag = ev.energy.grad + g_c, ev.energy.diag + h_c
    scale = jnp.maximum(jnp.max(jnp.abs(jnp.diagonal(diag, axis1=1, axis2=2))), 1e-30)
    eye = jax.vmap(jnp.diag)(free)

    def cond(c):
        shift, _, ok = c
        return jnp.invert(ok) & (shift < 1e6)

    def body(c):  # the first pass solves at 1e-10: one solve traced
        shift = c[0] * 100.0
        step, ok = block_tridiagonal_solve(diag + (shift * scale) * eye, ev.energy.upper, -grad)
        return shift, step, ok

    start = (jnp.asarray(1e-12, grad.dtype), jnp.zeros_like(grad), jnp.asarray(False))
    _, step, ok = jax.lax.while_loop(cond, body, start)
    return step, grad, ok


def _initial_penalty(ev: _Evaluation) -> Scalar:
    """`ρ₀`: ten times the energy's largest curvature over the constraints' largest
    squared gradient, so that the penalty is felt at once and the units agree."""
    curv = jnp.max(jnp.abs(jnp.diagonal(ev.energy.diag, axis1=1, axis2=2)))
    size = jnp.max(jnp.sum(ev.jac**2, axis=-1))
    return 10.0 * curv / jnp.maximum(size, 1e-12)


def _outer_update(method, ev: _Evaluation, mask, state: Multipliers, violation, rho0, inner_ok):
    """The multiplier, penalty and tightening updates after a Newton solve at `state`,
    from the evaluated path: `(state, violation at the nodes, converged)`, converged
    when KKT holds to `constraint_tol` at the nodes and the samples between them are
    inside."""
    ctol = method.constraint_tolerance(ev.c.dtype)
    c = ev.c - state.offset
    new_violation = jnp.max(mask[:, None] * jnp.maximum(-c, 0.0))
    lam = mask[:, None] * jnp.maximum(0.0, state.lam - state.rho * c)
    slack = jnp.max(lam * jnp.maximum(c, 0.0)) / (1.0 + jnp.max(lam))
    # Between the nodes: tighten a node's constraint by the dip of either segment (once
    # the nodes hold: before, the path is still moving towards the boundary).
    dip = jnp.maximum(0.0, -ev.between)  # (N-1, p)
    near = jnp.maximum(jnp.pad(dip, ((1, 0), (0, 0))), jnp.pad(dip, ((0, 1), (0, 0))))
    stol = method.sample_tolerance(ev.c.dtype)
    settled = (new_violation <= 10.0 * ctol) & method.refine
    raise_here = (near > stol) & settled & (mask[:, None] > 0)
    offset = state.offset + tighten(state.offset, c, near, raise_here, ctol)
    stalled = (new_violation > 0.25 * violation) & (new_violation > ctol)
    rho = jnp.where(stalled, jnp.minimum(state.rho * 10.0, rho0 * 1e6), state.rho)
    inside = (jnp.max(dip) <= stol) | (not method.refine)
    converged = inner_ok & (new_violation <= ctol) & (slack <= ctol) & inside
    return Multipliers(lam, offset, rho), new_violation, converged


class _Progress(eqx.Module):
    """The augmented Lagrangian's loop state: the accepted nodes `z` and their merit;
    the Newton direction from them (`step`, the merit's slope along it, whether it is
    `usable` and whether it is `small`, i.e. converged); the multipliers and `ρ₀`; the
    Newton iterations of the current outer iteration, the outer and total Newton
    iterations; the last violation at the nodes; whether done, and whether the next
    pass is the first (`fresh`: no step yet, the first path is evaluated)."""

    z: Array
    merit: Scalar
    step: Array
    slope: Scalar
    usable: BoolScalar
    small: BoolScalar
    state: Multipliers
    rho0: Scalar
    inner: Array
    outer: Array
    newton: Array
    violation: Scalar
    done: BoolScalar
    fresh: BoolScalar


#: The line search's trial lengths: `α = 2^-k`, `k = 0, ..., 33`, down to ~1e-10.
_TRIALS = 34


def _line_search(metric, constraints, s, mask, g: _Progress) -> tuple[Scalar, Scalar]:
    """Backtracking (Armijo) along `g.step` on the merit alone: `(α, merit at z + α
    step)`, the longest of `α = 1, 1/2, ..., 2^-33` whose decrease is enough (or the
    last), all tried at once (one vmapped merit: no loop nested in the solver's). A
    direction below `tol` is Newton's own answer: `α = 1`, taken whatever the merit
    shows."""
    alphas = 0.5 ** jnp.arange(_TRIALS, dtype=g.z.dtype)

    def merit(alpha):
        return _merit(metric, constraints, g.z + alpha * g.step, s, mask, g.state)

    merits = jax.vmap(merit)(alphas)
    enough = merits <= g.merit + 1e-4 * alphas * g.slope
    k = jnp.where(g.small, 0, jnp.where(jnp.any(enough), jnp.argmax(enough), _TRIALS - 1))
    return alphas[k], merits[k]


def _iteration(method, metric, constraints, free, s, g: _Progress) -> _Progress:
    """One Newton iteration on the merit at fixed multipliers: the line search
    (`_line_search`, the merit alone), then one evaluation of the path where it ends
    (`_evaluate`), which serves the outer update when this outer iteration's Newton
    ends and the next direction. The first pass (`fresh`) only evaluates the first
    path, sets `ρ₀` from it and the first direction.

    The merit is once, not twice, differentiable where a constraint turns on, so its
    Newton model does not see a constraint that a full step would break (a sole corner
    not yet touching the floor); the search cuts the step at such a kink, and the next
    iteration's model has the constraint. (Levenberg–Marquardt damping instead turned
    the direction and crawled: 50 iterations without converging on the Talos sole.)"""
    mask = free[:, 0]
    dtype = g.z.dtype
    alpha, e_trial = _line_search(metric, constraints, s, mask, g)
    armijo = e_trial <= g.merit + 1e-4 * alpha * g.slope
    take = g.fresh | (g.usable & jnp.isfinite(e_trial) & (armijo | g.small))
    stepped = jnp.invert(g.fresh)  # a Newton iteration ends: taken, or failed
    converged_inner = stepped & take & g.small
    z = jnp.where(take & stepped, g.z + alpha * g.step, g.z)
    ev = _evaluate(method, metric, constraints, z, free, s)
    rho0 = jnp.where(g.fresh, _initial_penalty(ev), g.rho0)
    state = Multipliers(g.state.lam, g.state.offset, jnp.where(g.fresh, rho0, g.state.rho))
    inner = g.inner + stepped.astype(g.inner.dtype)
    end = stepped & (converged_inner | jnp.invert(take) | (inner >= method.max_steps))
    new_state, violation, converged = _outer_update(
        method, ev, mask, state, g.violation, rho0, converged_inner
    )
    state = _select(end, new_state, state)
    e = _merit_at(ev, mask, state)
    # Converged when the step is below `tol`, or when the merit can no longer see it: a
    # Newton decrement `−gᵀd` at rounding level of the merit itself, below which the
    # line search has nothing to measure (near a stiff penalty the step rounding allows
    # is ~`sqrt(eps / curvature)`, above `tol`).
    step, grad, ok = _direction(ev, free, state)
    slope = jnp.sum(grad * step)
    usable = ok & jnp.all(jnp.isfinite(step))
    flat = -slope <= 16.0 * jnp.finfo(dtype).eps * (1.0 + jnp.abs(e))
    small = usable & ((jnp.max(jnp.abs(step)) <= method.tolerance(dtype)) | flat)
    return _Progress(
        z=z,
        merit=e,
        step=step,
        slope=slope,
        usable=usable,
        small=small,
        state=state,
        rho0=rho0,
        inner=jnp.where(end, 0, inner),
        outer=g.outer + end.astype(g.outer.dtype),
        newton=g.newton + stepped.astype(g.newton.dtype),
        violation=jnp.where(end, violation, g.violation),
        done=end & converged,
        fresh=jnp.zeros_like(g.fresh),
    )


def _select(pred, new, old):
    return jtu.tree_map(lambda a, b: jnp.where(pred, a, b), new, old)


def _augmented_lagrangian(method, metric, constraints, z0, free, s, active) -> ALResult:
    """Newton on the merit at fixed multipliers, then the multiplier, penalty and
    tightening updates, until KKT holds to `constraint_tol` at the nodes and the
    samples between them are inside.

    One loop, not an outer loop around an inner one: each pass is one Newton iteration
    (`_iteration`), and an element whose Newton has converged (or run `max_steps`)
    does its outer update in the same pass. Under `vmap` a loop runs until its slowest
    element is done, and nested loops pay that at every level: each outer iteration as
    long as the longest inner solve of the batch. A single loop costs the batch its
    slowest element's total Newton steps instead. The metric, its derivatives and the
    constraints are traced twice in the loop, not once per place that reads them: the
    line search's merit, and one evaluation of everything else where it ends (a G1
    plan of six swings: 37,064 traced operations before, 19,356 after; DESIGN.md says why
    the line search keeps a merit of its own)."""
    p = eqx.filter_eval_shape(constraint_values, constraints, z0[0], s[0]).shape[-1]
    zeros = jnp.zeros((z0.shape[0], p), z0.dtype)
    scalar = jnp.zeros((), z0.dtype)
    false, zero = jnp.asarray(False), jnp.array(0)
    init = _Progress(
        z=z0,
        merit=scalar,
        step=jnp.zeros_like(z0),
        slope=scalar,
        usable=false,
        small=false,
        state=Multipliers(zeros, zeros, jnp.ones((), z0.dtype)),
        rho0=jnp.ones((), z0.dtype),
        inner=zero,
        outer=zero,
        newton=zero,
        violation=jnp.asarray(jnp.inf, z0.dtype),
        done=false,
        fresh=jnp.asarray(True),
    )

    def cond(g: _Progress):
        return active & jnp.invert(g.done) & (g.outer < method.outer_steps)

    def body(g: _Progress):
        return _iteration(method, metric, constraints, free, s, g)

    g = jax.lax.while_loop(cond, body, init)
    return ALResult(g.z, g.state, g.outer, g.newton, g.done)


def _rising(method, metric, constraints, z0, free, s, active, qa, qb) -> ALResult:
    """`_augmented_lagrangian` over the stages `t = 1/K, 2/K, ..., 1` of a continuation
    (`K = method.rise`): the constraints at each stage are `c.rising(t, qa, qb)`
    (obstacles rising from the floor), each stage starts from the path the one before
    ended on, and the last is the problem itself. One `scan`, so the loop is traced
    once; the Newton iterations are the stages' sum."""
    stages = jnp.arange(1, method.rise + 1, dtype=z0.dtype) / method.rise

    def stage(carry, t):
        z, newton = carry
        staged = tuple(c.rising(t, qa, qb) for c in constraints)
        found = _augmented_lagrangian(method, metric, staged, z, free, s, active)
        return (found.z, newton + found.newton), found

    (_, newton), found = jax.lax.scan(stage, (z0, jnp.array(0)), stages)
    last = jtu.tree_map(lambda x: x[-1], found)
    return ALResult(last.z, last.state, last.outer, newton, last.converged)


# -- the implicit function theorem on the KKT point -------------------------------------


@eqx.filter_custom_jvp
def _kkt_point(method, metric, constraints, z, free, s, state: Multipliers):
    """`z`, promised to be the KKT point of the constrained energy with multipliers
    `state.lam`, with its derivative."""
    del method, metric, constraints, free, s, state
    return z


@_kkt_point.def_jvp
def _kkt_point_jvp(primals, tangents):
    """`dz = t_pin − H⁻¹ ∂G/∂(θ, c, z_pin) · (dθ, dc, t_pin)`, `G` the gradient of the
    Lagrangian with the active constraints held by a stiff penalty (their `λ` fixed),
    `H` its Hessian in the block-tridiagonal layout: one JVP and one block solve,
    linear in the tangents (JAX transposes it for `grad`)."""
    count_trace("constrained_jvp")
    method, metric, constraints, z, free, s, state = primals
    _, t_metric, t_cons, t_z, _, _, _ = tangents
    mask = free[:, 0]
    t_pin = jnp.zeros_like(z) if t_z is None else t_z * (1.0 - free)
    # The constraints that hold the path (λ > 0) as equalities through the point itself
    # (so that their weight is exactly λ there); the others out of the problem.
    c = jax.lax.stop_gradient(_values(constraints, z, s))
    held = Multipliers(state.lam, jnp.where(state.lam > 0, c, -1e30), state.rho * _STIFF)
    _, diag, upper = _blocks(metric, z, free, "midpoint", "exact")
    _, h_c = _constraint_blocks(constraints, z, s, mask, held)
    diag = diag + h_c

    def gradient(m, cons, zz):
        return jax.grad(lambda x: _merit(m, cons, x, s, mask, held))(zz) * free

    t_metric = jtu.tree_map(lambda _: None, metric) if t_metric is None else t_metric
    t_cons = jtu.tree_map(lambda _: None, constraints) if t_cons is None else t_cons
    _, dg = eqx.filter_jvp(gradient, (metric, constraints, z), (t_metric, t_cons, t_pin))
    schur, _ = block_tridiagonal_factor(diag, upper)
    step = block_tridiagonal_apply(schur, upper, -dg)
    return z, t_pin + step * free


def _onto_limits(metric: Metric, z: Array, ctol: float) -> Array:
    """The nodes with what the constraint tolerance lets past a joint limit (a
    `JointLimits` constraint holds to `constraint_tol`) put back on the limit, so that
    a path that keeps its limits is not reported as leaving them; a node further out
    is left where it is, and reported."""
    if metric.limits is None:
        return z
    lower, upper = (jnp.asarray(x, z.dtype) for x in metric.limits)
    near = (z >= lower - ctol) & (z <= upper + ctol)
    return jnp.where(near, jnp.clip(z, lower, upper), z)


def _first_path(qa: Config, qb: Config, s: Array, guess: Array | None) -> Array:
    """The path Newton starts from: piecewise linear from `qa` through the rows of
    `guess` (at equally spaced `s` inside `(0, 1)`) to `qb`, at the nodes `s`."""
    if guess is None:
        return qa + s[:, None] * (qb - qa)
    if guess.shape[-1] != qa.shape[-1]:
        raise ValueError(
            f"ConstrainedEnergy(guess=...): configurations of {guess.shape[-1]} joints for a "
            f"model of {qa.shape[-1]}."
        )
    knots = jnp.concatenate([qa[None], guess.astype(qa.dtype), qb[None]])
    at = jnp.linspace(0.0, 1.0, knots.shape[0], dtype=s.dtype)
    return jax.vmap(lambda column: jnp.interp(s, at, column), in_axes=1, out_axes=1)(knots)


# -- the method -------------------------------------------------------------------------


class ConstrainedEnergy(AbstractGeodesicSolver):
    """The shortest path of the metric that keeps `constraints` (margins `g(q, s) >= 0`).

    The energy method's path (midpoint rule on `nodes` nodes, from the straight line)
    with the constraints kept by an augmented Lagrangian around its structured Newton
    (module notes). The constraints are any [`gaitgeo.AbstractConstraint`][]s:
    [`gaitgeo.Clearance`][] (a swing foot above the ground, with a mid-swing height),
    [`gaitgeo.Avoid`][] (links kept out of boxes, spheres, capsules, uneven ground),
    [`gaitgeo.JointLimits`][], or a [`gaitgeo.Constraint`][] of your own.

    The result's `clearance` is the least margin over a dense resampling of the path
    (`samples` points per segment), `clearance_s` where it is, and `active` which
    nodes the constraints hold (a multiplier above zero): the path touches the
    boundary there. `RESULTS.constraint_infeasible` when a key state violates a
    constraint or the constraints cannot be met (an obstacle the leg cannot pass), and
    the energy method's codes otherwise. Success requires every node to be inside to
    `constraint_tol` and every sample to `sample_tol`.

    **Arguments:**

    - `constraints`: one constraint or a sequence of them.
    - `nodes`: nodes of the path, ends included (at least 5). Default 33.
    - `tol`: Newton's step tolerance. Default `1e-10` (float64) / `1e-5` (float32).
    - `constraint_tol`: how far (in the constraints' units) a margin may be negative at
        a node, and the KKT tolerance. Default `1e-8` / `1e-4`.
    - `sample_tol`: how far a margin may be negative between the nodes. Default ten
        times `constraint_tol` (1e-7 m for a clearance: chasing 1e-8 between the
        nodes took a G1 swing past 30 outer iterations, the last twenty each closing
        the dip by a fifth).
    - `max_steps`: Newton iterations per outer iteration at most. Default 50.
    - `outer_steps`: multiplier updates at most. Default 30.
    - `samples`: samples per segment of the continuous check (at least 2). Default 32
        (with 8, 1,000 samples of a G1 sole's path found dips of 7e-6 m between them).
    - `refine`: whether to tighten the nodes until the samples hold (default). With
        `False` the constraints hold at the nodes only (the samples are still
        reported in `clearance`), and the path is a smooth function of the problem's
        parameters, as the implicit-function-theorem derivative assumes: the
        tightening is an adaptation, like a step-size controller, whose offsets
        move in jumps (finite differences of a refined path are not derivatives).
    - `hessian`: the energy's Hessian blocks, as for [`gaitgeo.EnergyMinimisation`][].
    - `guess`: configurations `(k, n)` the first path passes through, at equally spaced
        `s` inside `(0, 1)` (one row: at mid-swing), piecewise linear between them and
        the key states; default the straight line. Give one when the straight line
        runs through an obstacle that the path must pass over: inside a solid the
        signed distance pushes towards the nearest face, which for a sole straddling
        a low box is sideways, and from there the path cannot climb out (a G1 sole's
        edges over a 5 cm box: `constraint_infeasible`; through a lifted mid-swing
        state, solved; `rise` is the other way out). A traced array: vmapped and
        swept over like the constraints.
    - `rise`: stages of a continuation in which the obstacles rise from the floor
        (`AbstractConstraint.rising`; default 0, none). Each stage solves with the
        obstacles lowered by `1 − k/rise` of their height and starts from the path the
        one before ended on; the last solves the problem itself. A path that starts
        through a low box is then lifted by its top face as it rises, instead of
        pushed sideways by the nearest face from inside (the Talos sole's outline
        points over a 10 cm box: 919 Newton iterations with `rise=4`, 4,647 without).
        Each stage may take `outer_steps` outer iterations.

    `v_guess` is not used.
    """

    constraints: tuple[AbstractConstraint, ...]
    nodes: int = eqx.field(static=True, default=33)
    tol: float | None = eqx.field(static=True, default=None)
    constraint_tol: float | None = eqx.field(static=True, default=None)
    sample_tol: float | None = eqx.field(static=True, default=None)
    max_steps: int = eqx.field(static=True, default=50)
    outer_steps: int = eqx.field(static=True, default=30)
    samples: int = eqx.field(static=True, default=32)
    refine: bool = eqx.field(static=True, default=True)
    hessian: str = eqx.field(static=True, default="exact")
    rise: int = eqx.field(static=True, default=0)
    guess: Array | None = None

    def __init__(
        self,
        constraints: AbstractConstraint | Sequence[AbstractConstraint],
        nodes: int = 33,
        *,
        tol: float | None = None,
        constraint_tol: float | None = None,
        sample_tol: float | None = None,
        max_steps: int = 50,
        outer_steps: int = 30,
        samples: int = 32,
        refine: bool = True,
        hessian: str = "exact",
        rise: int = 0,
        guess=None,
    ):
        constraints = as_constraints(constraints, "ConstrainedEnergy")
        if guess is not None:
            guess = jnp.asarray(guess)
            guess = guess[None] if guess.ndim == 1 else guess
            if guess.ndim != 2:
                raise ValueError(
                    f"ConstrainedEnergy(guess=...) must be configurations (k, n); got shape "
                    f"{guess.shape}."
                )
        if nodes < 5:
            raise ValueError(f"ConstrainedEnergy(nodes=...) needs at least 5, got {nodes}.")
        if samples < 2:
            raise ValueError(f"ConstrainedEnergy(samples=...) needs at least 2, got {samples}.")
        if hessian not in HESSIANS:
            raise ValueError(f"ConstrainedEnergy(hessian=...) must be one of {HESSIANS}.")
        if max_steps < 1 or outer_steps < 1:
            raise ValueError("ConstrainedEnergy(max_steps, outer_steps) must be positive.")
        if rise < 0:
            raise ValueError(f"ConstrainedEnergy(rise=...) must be 0 (none) or more; got {rise}.")
        self.constraints = constraints
        self.nodes = int(nodes)
        self.tol = tol
        self.constraint_tol = constraint_tol
        self.sample_tol = sample_tol
        self.max_steps = int(max_steps)
        self.outer_steps = int(outer_steps)
        self.samples = int(samples)
        self.refine = bool(refine)
        self.hessian = hessian
        self.rise = int(rise)
        self.guess = guess

    def tolerance(self, dtype) -> float:
        return default_tolerance(dtype, 1e-10, 1e-5) if self.tol is None else self.tol

    def sample_tolerance(self, dtype) -> float:
        if self.sample_tol is None:
            return 10.0 * self.constraint_tolerance(dtype)
        return self.sample_tol

    def constraint_tolerance(self, dtype) -> float:
        if self.constraint_tol is None:
            return default_tolerance(dtype, 1e-8, 1e-4)
        return self.constraint_tol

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
        n_nodes = self.nodes
        s = jnp.linspace(0.0, 1.0, n_nodes, dtype=dtype)
        z0 = _first_path(qa, qb, s, self.guess)
        free = jnp.ones_like(z0).at[0].set(0.0).at[-1].set(0.0)
        ctol = self.constraint_tolerance(dtype)
        ends = _values(self.constraints, jnp.stack([qa, qb]), jnp.stack([s[0], s[-1]]))
        ends_ok = jnp.all(ends >= -ctol)

        fixed = no_gradient((metric, self.constraints, z0, qa, qb))
        if self.rise:
            found = _rising(self, *fixed[:3], free, s, active & ends_ok, *fixed[3:])
        else:
            found = _augmented_lagrangian(self, *fixed[:3], free, s, active & ends_ok)
        state = no_gradient(found.state)
        pinned = jax.lax.stop_gradient(found.z) * free + z0 * (1.0 - free)
        z = _kkt_point(self, metric, self.constraints, pinned, free, s, state)

        q = _onto_limits(metric, z, ctol)
        h = 1.0 / (n_nodes - 1)
        v, a = _node_derivatives(q, h)
        pts, s_mid = _between_nodes(jax.lax.stop_gradient(q), self.samples)
        dense_q = jnp.concatenate([pts.reshape(-1, q.shape[1]), q])
        dense_s = jnp.concatenate([s_mid.reshape(-1), s])
        margins = jnp.min(_values(self.constraints, dense_q, dense_s), axis=-1)  # nodes last
        k = jnp.argmin(margins)
        clearance, clearance_s = margins[k], dense_s[k]

        result = RESULTS.where(
            found.converged, RESULTS.successful, RESULTS.nonlinear_max_steps_reached
        )
        node_margin = jnp.min(margins[-n_nodes:])
        least = clearance if self.refine else node_margin
        stol = self.sample_tolerance(dtype) if self.refine else ctol
        infeasible = jnp.invert(ends_ok) | (found.converged & (least < -stol))
        infeasible = infeasible | (jnp.invert(found.converged) & (clearance < -1e3 * ctol))
        result = RESULTS.where(infeasible, RESULTS.constraint_infeasible, result)
        energy, length = path_energy_and_length(metric, z, "midpoint")
        finite = jnp.all(jnp.isfinite(z)) & jnp.isfinite(energy)
        result = RESULTS.where(finite, result, RESULTS.nonfinite)
        result = metric.admissibility(jnp.concatenate([q, 0.5 * (q[1:] + q[:-1])]), result)
        return Geodesic(
            s=s,
            q=q,
            v=v,
            a=a,
            v0=v[0],
            length=length,
            energy=energy,
            endpoint_error=jnp.zeros((), dtype),
            error_estimate=jnp.zeros((), dtype),
            iterations=jnp.asarray(found.newton, dtype=jnp.int32),
            evaluations=jnp.zeros((), jnp.int32),
            result=result,
            success=result == RESULTS.successful,
            clearance=clearance,
            clearance_s=clearance_s,
            active=jnp.any(state.lam > 0, axis=-1),
        )
