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

from .._constraints import Clearance
from .._custom_types import Array, Scalar
from .._motion.trajectory import (
    AbstractTrajectory,
    CubicSpline,
    GeodesicTrajectory,
    MinimumJerk,
    MinimumJerkVia,
)
from .._solution import Geodesic
from .._solve import solve_geodesic
from .._solver import ConstrainedEnergy
from ..models.urdf import URDFModel

#: The swing planners of `gait.walk`.
SWINGS = ("geodesic", "cubic", "minimum-jerk")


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
) -> Swing:
    """One swing of `leg` from `lift` to `land` in `duration` (s). The geodesic keeps
    the sole's `corners` (in `frame`) `margin` above the floor at `ground` (m, in the
    pelvis frame) and `margin + height` at mid-swing (a [`Clearance`][gaitgeo.Clearance]);
    the splines pass through the joint values `via` at mid-swing. vmappable."""
    result = jnp.zeros((), jnp.int32)
    if planner == "geodesic":
        method = _geodesic_method(leg, frame, corners, ground, margin, height)
        geo: Geodesic = solve_geodesic(leg, lift.q, land.q, method, throw=False)
        path = GeodesicTrajectory(geo, duration, timing="rest-to-rest")
        result = geo.result._value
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
