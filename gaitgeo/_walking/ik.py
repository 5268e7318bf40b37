"""Whole-body inverse kinematics along a walk: the pelvis and the legs that put each
stance sole flat on its footstep, the swing leg on its planned joint path, and the
whole-body centre of mass on its plan.

The unknowns are `x = (pelvis position (3), joint angles (12))`, the pelvis kept
upright and facing +x (a straight walk). The residual has 15 rows: per leg, the sole
frame's pose error (position, and `½ vee(R − Rᵀ)` against a flat foot) when the foot
stands, or the leg's joints minus their plan when it swings; then the COM minus its
plan. Newton's method on this square system, warm-started along time in a `scan`, gives
`x(t)`; its derivatives follow from the implicit function theorem, `J ẋ = −∂r/∂t` and
`J ẍ = −d²r/dt²|_{ẍ=0}` (one nested `jvp`), so velocities and accelerations are exact
derivatives of the motion, not finite differences."""

import equinox as eqx
import jax
import jax.numpy as jnp

from .._custom_types import Array
from ..models.floating import BasePose
from .robot import Walker

#: The residual (m, rad) above which the legs do not reach a plan (a step too long or a
#: COM too high): the command line's bad input, a design study's infeasible point.
REACH_TOL = 1e-8
#: Newton iterations per sample along the walk, from the previous sample's second-order
#: prediction (the residual is then at rounding level: `WalkingMotion.ik_residual`).
NEWTON_STEPS = 3
#: Newton iterations of a first solve, from a bent-kneed guess.
START_STEPS = 30


class BodyTargets(eqx.Module):
    """What the inverse kinematics follows at one instant (or a batch of them):
    `feet` `(2, 3)`, the sole frames' world positions when standing; `swing` `(2,)`,
    whether each leg swings (then it follows `q` instead); the COM's position,
    velocity and acceleration `(3,)` each; the joints' planned `q`, `qd`, `qdd` `(12,)`
    (read only on a swinging leg)."""

    feet: Array
    swing: Array
    com: Array
    com_velocity: Array
    com_acceleration: Array
    q: Array
    qd: Array
    qdd: Array


class BodyMotion(eqx.Module):
    """The inverse kinematics' answer: `x`, `xd`, `xdd` (pelvis position then the 12
    joints, and their time derivatives), and the residual's norm."""

    x: Array
    xd: Array
    xdd: Array
    residual: Array


def _vee_skew(r: Array) -> Array:
    return 0.5 * jnp.stack([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])


def residual(walker: Walker, x: Array, feet: Array, swing: Array, com: Array, q_ref: Array):
    """The 15 rows: each leg's sole pose error (standing) or joint error (swinging),
    then the COM error."""
    base = BasePose(x[:3], jnp.eye(3, dtype=x.dtype))
    q = x[3:]
    poses, body_com = walker.body.frames_and_com(base, q, walker.feet)
    rows = []
    for side, joints in enumerate(walker.leg_joints):
        rot, pos = poses[side]
        pose = jnp.concatenate([pos - feet[side], _vee_skew(rot)])
        rows.append(jnp.where(swing[side], (q - q_ref)[joints], pose))
    rows.append(body_com - com)
    return jnp.concatenate(rows)


def _newton(walker, x, target: BodyTargets, steps):
    """`steps` Newton iterations (a traced count: the key states' long start and the
    walk's short warm-started solves share one program)."""

    def step(_, x):
        J, r = _jacobian(walker, x, target)
        return x - jnp.linalg.solve(J, r)

    return jax.lax.fori_loop(0, jnp.asarray(steps), step, x)


def _jacobian(walker, x, target: BodyTargets) -> tuple[Array, Array]:
    """The residual's Jacobian in `x` and the residual itself, from one forward pass."""

    def r(x):
        value = residual(walker, x, target.feet, target.swing, target.com, target.q)
        return value, value

    return jax.jacfwd(r, has_aux=True)(x)


def _derivatives(walker, x, target: BodyTargets) -> BodyMotion:
    """`ẋ` and `ẍ` at a solution `x` by the implicit function theorem: the residual's
    Jacobian in `x` and its derivative in time from one forward-mode pass over `(x, t)`,
    then `d²r/dt²` at `ẍ = 0` along `ẋ` (one nested `jvp`)."""
    feet, swing = target.feet, target.swing

    def along(xd):
        def g(xs):  # the residual at x + s ẋ + (x-offset), at time s, xs = (x-offset, s)
            dx, s = xs[:-1], xs[-1]
            return residual(
                walker,
                x + dx + s * xd,
                feet,
                swing,
                target.com + s * target.com_velocity + 0.5 * s * s * target.com_acceleration,
                target.q + s * target.qd + 0.5 * s * s * target.qdd,
            )

        return g

    def with_value(xs):
        value = along(jnp.zeros_like(x))(xs)
        return value, value

    origin = jnp.zeros(x.shape[0] + 1, x.dtype)
    both, r = jax.jacfwd(with_value, has_aux=True)(origin)  # (15, 16): ∂r/∂x, ∂r/∂t
    J, dr = both[:, :-1], both[:, -1]
    xd = -jnp.linalg.solve(J, dr)
    g = along(xd)
    time = jnp.zeros_like(origin).at[-1].set(1.0)
    _, d2r = jax.jvp(lambda u: jax.jvp(g, (u,), (time,))[1], (origin,), (time,))
    xdd = -jnp.linalg.solve(J, d2r)
    return BodyMotion(x, xd, xdd, jnp.linalg.norm(r))


def initial_guess(walker: Walker, target: BodyTargets) -> Array:
    """The bent-kneed legs, the pelvis put where their COM meets the target."""
    base = target.com - walker.body.com_in_base(walker.bent)
    return jnp.concatenate([base, walker.bent])


def solve_pose(walker: Walker, target: BodyTargets, x0: Array | None = None) -> BodyMotion:
    """One instant, from `x0` (default [`initial_guess`][]) by Newton's method: the key
    states of a walk. vmappable over targets."""
    x = initial_guess(walker, target) if x0 is None else x0
    x = _newton(walker, x, target, START_STEPS)
    return _derivatives(walker, x, target)


def follow(walker: Walker, targets: BodyTargets, x0: Array, dt: float) -> BodyMotion:
    """The whole motion: a `scan` over the targets' leading (time) axis from `x0`, each
    sample warm-started by the previous one's second-order prediction (the first by a
    longer solve)."""

    def step(carry, inputs):
        (x, xd, xdd), (k, target) = carry, inputs
        guess = x + dt * xd + 0.5 * dt * dt * xdd
        x = _newton(walker, guess, target, jnp.where(k == 0, START_STEPS, NEWTON_STEPS))
        out = _derivatives(walker, x, target)
        return (out.x, out.xd, out.xdd), out

    zero = jnp.zeros_like(x0)
    count = jax.tree.leaves(targets)[0].shape[0]
    _, motion = jax.lax.scan(step, (x0, zero, zero), (jnp.arange(count), targets))
    return motion
