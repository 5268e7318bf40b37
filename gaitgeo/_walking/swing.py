"""The swing leg's joint motion between lift-off and touch-down.

Each planner gives a rest-to-rest path between the two key states on the leg's
fixed-base chain (its pelvis held): the geodesic of the leg's kinetic-energy metric
(timed by the quintic smoothstep, `GeodesicTrajectory(..., "rest-to-rest")`), a cubic
spline or a minimum-jerk motion through a mid-swing via point. The pelvis moves, so at
lift-off and touch-down a foot at rest in the world has joint velocities and
accelerations of its own (the inverse kinematics' `ẋ`, `ẍ` with both feet down). The
same correction is added to every planner: on each half of the swing, the quintic `h(t)`
that is zero with zero velocity and acceleration at mid-swing and makes up the key
state's velocity and acceleration at its end, so the leg's motion is twice continuously
differentiable across lift-off and touch-down, its mid-swing pose is the planner's, and
the planners differ only in their paths."""

import equinox as eqx
import jax
import jax.numpy as jnp

from .._constraints import AbstractConstraint, Clearance, JointLimits
from .._custom_types import Array, Scalar
from .._motion.trajectory import (
    AbstractTrajectory,
    CubicSpline,
    GeodesicTrajectory,
    MinimumJerk,
    MinimumJerkVia,
    time_law,
)
from .._solution import QUINTIC_HERMITE, Geodesic, monomials, result_code
from .._solve import solve_geodesic
from .._solver import ConstrainedEnergy
from ..models.urdf import URDFModel
from ..optimal import minimum_effort

#: The swing planners of `gait.walk`, and those that solve for their path (iteratively:
#: a batch of walks runs them row after row, not vmapped).
SWINGS = ("geodesic", "least-effort", "cubic", "minimum-jerk")
SOLVED = ("geodesic", "least-effort")

#: The least-effort swing's collocation nodes (a polynomial of degree 15 per joint),
#: and its Newton tolerance: with Gauss–Newton steps (the inverse dynamics' and the
#: constraints' first derivatives only) a G1 swing costs 0.6 s and its optimum is the
#: exact Hessian's to 3e-7 (at 1e-9, 8–10 s: the URDF leg's second derivatives cost
#: 9 ms a step, the sole's 8 ms more).
EFFORT_NODES = 16
EFFORT_RTOL = 1e-8
#: The least-effort swing's cap on multiplier updates: the default 50 left 11 of 192
#: swings of a batch of 32 G1 walks up to 8e-7 m under the floor between the points
#: (the tightening there converges slowly); 200 met them. Each swing stops on its own
#: (a walk's swings and a batch's rows run one after another).
EFFORT_OUTER_STEPS = 200

#: How far (rad) inside its URDF limits the least-effort swing keeps each joint: on
#: the limit itself, the constraint's tolerance let a G1 ankle 1e-8 rad past it, which
#: the walk's check reports.
LIMIT_MARGIN = 1e-5


class KeyState(eqx.Module):
    """A swing leg's joints at lift-off or touch-down: `q`, `qd`, `qdd` `(6,)`."""

    q: Array
    qd: Array
    qdd: Array


class Swing(eqx.Module):
    """One swing (or a batch): the rest-to-rest `path` (an `AbstractTrajectory` over
    `[0, duration]`) plus the boundary corrections of its two halves (each a
    [`MinimumJerk`][gaitgeo.MinimumJerk] from 0 to 0: the key state's velocity and
    acceleration at its outer end, rest at mid-swing), and the geodesic solve's
    `result` (0 for the splines)."""

    path: AbstractTrajectory
    lift: MinimumJerk
    land: MinimumJerk
    result: Array

    def derivatives(self, t: Scalar) -> tuple[Array, Array, Array]:
        """`q`, `q̇`, `q̈` at time `t` since lift-off."""
        a = self.path.derivatives(t)
        half = 0.5 * self.path.duration
        first, second = self.lift.derivatives(t), self.land.derivatives(t - half)
        b = [jnp.where(t < half, u, v) for u, v in zip(first, second)]
        return a[0] + b[0], a[1] + b[1], a[2] + b[2]


def _geodesic_method(leg: URDFModel, frame: str, corners: Array, ground, margin, height):
    clearance = Clearance(leg, frame, corners, ground=ground, margin=margin, height=height)
    # First-derivative Hessian blocks: the same path, compiled in half the time (35 s
    # against 70 s for a Talos leg).
    return ConstrainedEnergy([clearance], hessian="first-derivatives")


class _SwingFloor(AbstractConstraint):
    """A swing foot's clearance above the world's floor at time `τ = t / T`, with the
    geodesic's profile as the geodesic timed rest to rest meets it.

    `clearance` is a [`Clearance`][gaitgeo.Clearance] on a floor through the pelvis,
    evaluated at `s = 10τ³ − 15τ⁴ + 6τ⁵` (its bump profile then rises as `τ³` from
    lift-off, as a foot leaving the floor can: linearly in `τ` it cannot). The floor is
    `z(τ)` below the pelvis: the quintic through the pelvis's height, vertical
    velocity and acceleration at lift-off and touch-down (`pelvis[:3]`, `pelvis[4:]`),
    plus `64 τ³(1 − τ)³` times what it takes to pass through its height at mid-swing
    (`pelvis[3]`), which leaves the ends' derivatives alone. Matching the pelvis to
    second order at the ends is what lets a foot at rest in the world start and end on
    this floor. (The geodesic's floor, the pelvis's higher key height below it, is
    one that a path hugging it, as the least effort's does, goes below in the world
    by the pelvis's dip: 0.6–2.6 mm on a G1 walk.)"""

    clearance: Clearance
    pelvis: Array
    duration: Scalar

    def __call__(self, q, s):
        za, va, aa, zm, zb, vb, ab = self.pelvis
        T = self.duration
        ends = jnp.stack([za, T * va, T**2 * aa, zb, T * vb, T**2 * ab])
        basis = jnp.asarray(QUINTIC_HERMITE, q.dtype) @ monomials(s, 6)
        bump = 64.0 * (s * (1.0 - s)) ** 3
        middle = jnp.asarray(QUINTIC_HERMITE, q.dtype) @ monomials(0.5 * jnp.ones_like(s), 6)
        height = ends @ basis + (zm - ends @ middle) * bump
        return self.clearance(q, time_law("rest-to-rest", s)) + height


class _Correction(AbstractTrajectory):
    """The boundary correction of a path at rest at both ends, as a trajectory: on each
    half the quintic from the key state's velocity and acceleration to rest at
    mid-swing (`Swing`'s `lift` and `land`)."""

    lift: MinimumJerk
    land: MinimumJerk
    duration: Scalar

    def position(self, t):
        half = 0.5 * self.duration
        return jnp.where(t < half, self.lift.position(t), self.land.position(t - half))


def _least_effort(leg, frame, corners, lift, land, via, duration, pelvis, clearance):
    """The swing of least `∫ τᵀτ dt` on the leg's fixed-base chain from the lift-off
    state to the touch-down state: a polynomial at rest at both ends with no
    acceleration plus the boundary correction every planner gets (`offset=`), so
    that the effort and the constraints are the whole swing's, keeping the sole
    `clearance` above the world's floor at mid-swing (`_SwingFloor`) and the joints
    inside their limits (the unconstrained optimum of a G1 swing leaves them), started
    from the minimum-jerk motion through `via`. Its own end derivatives are the key
    states', so `plan_swing`'s correction of it is zero."""
    floor = Clearance(leg, frame, corners, ground=0.0, margin=0.0, height=clearance)
    guess = MinimumJerkVia(lift.q, via, land.q, duration)
    rest, half = jnp.zeros_like(lift.q), 0.5 * duration
    offset = _Correction(
        MinimumJerk(rest, rest, half, va=lift.qd, aa=lift.qdd),
        MinimumJerk(rest, rest, half, vb=land.qd, ab=land.qdd),
        duration,
    )
    return minimum_effort(
        leg, lift.q, land.q, duration, va=rest, vb=rest, aa=rest, ab=rest, guess=guess,
        constraints=(_SwingFloor(floor, pelvis, duration), JointLimits(leg, margin=LIMIT_MARGIN)),
        nodes=EFFORT_NODES, hessian="gauss-newton", rtol=EFFORT_RTOL, offset=offset,
        outer_steps=EFFORT_OUTER_STEPS,
    )  # fmt: skip


def plan_swing(
    planner: str,
    leg: URDFModel,
    frame: str,
    corners: Array,
    lift: KeyState,
    land: KeyState,
    via: Array,
    duration: Scalar,
    ground: Scalar,
    margin: Scalar,
    height: Scalar,
    pelvis: Array | None = None,
    clearance: Scalar | None = None,
) -> Swing:
    """One swing of `leg` from `lift` to `land` in `duration` (s). The geodesic keeps
    the sole's `corners` (in `frame`) `margin` above the floor at `ground` (m, in the
    pelvis frame) and `margin + height` at mid-swing (a [`Clearance`][gaitgeo.Clearance]);
    the least effort keeps them above the world's floor, `clearance` above it at
    mid-swing, from the pelvis's vertical motion `pelvis` `(7,)`: height, velocity and
    acceleration at lift-off, height at mid-swing, and height, velocity and
    acceleration at touch-down (`_SwingFloor`); the splines pass through the joint
    values `via` at mid-swing. vmappable."""
    result = jnp.zeros((), jnp.int32)
    if planner == "geodesic":
        method = _geodesic_method(leg, frame, corners, ground, margin, height)
        geo: Geodesic = solve_geodesic(leg, lift.q, land.q, method, throw=False)
        path = GeodesicTrajectory(geo, duration, timing="rest-to-rest")
        result = geo.result._value
    elif planner == "least-effort":
        if pelvis is None or clearance is None:
            raise ValueError("plan_swing: a least-effort swing needs `pelvis` and `clearance`.")
        optimum = _least_effort(leg, frame, corners, lift, land, via, duration, pelvis, clearance)
        path = optimum.trajectory
        result = result_code(optimum.result)
    elif planner == "cubic":
        times = jnp.stack([0.0 * duration, 0.5 * duration, duration])
        zero = jnp.zeros_like(lift.q)
        path = CubicSpline(times, jnp.stack([lift.q, via, land.q]), zero, zero)
    elif planner == "minimum-jerk":
        path = MinimumJerkVia(lift.q, via, land.q, duration)
    else:
        raise ValueError(f"Unknown swing planner {planner!r}; valid: {', '.join(SWINGS)}.")
    # What the path leaves to the correction at each end (a cubic spline ends at rest
    # with an acceleration of its own; the others end with none).
    _, v0, a0, _ = path.derivatives(0.0 * duration)
    _, v1, a1, _ = path.derivatives(duration)
    zero, half = jnp.zeros_like(lift.q), 0.5 * duration
    first = MinimumJerk(zero, zero, half, va=lift.qd - v0, aa=lift.qdd - a0)
    second = MinimumJerk(zero, zero, half, vb=land.qd - v1, ab=land.qdd - a1)
    return Swing(path, first, second, result)


def swing_samples(swing: Swing, t: Array) -> tuple[Array, Array, Array]:
    """`q`, `q̇`, `q̈` of a swing at times `t` `(m,)` since lift-off (clipped to it)."""
    t = jnp.clip(t, 0.0, swing.path.duration)
    return jax.vmap(swing.derivatives)(t)
