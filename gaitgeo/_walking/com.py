"""Centre-of-mass plans for a walk, at a constant height: the plan's container `COMPlan`,
and the paper's, `lipm_geodesic_com` (the dynamically consistent one is preview control,
`preview.py`).

Zhang & Zhou plan the sagittal centre of mass on the 2-D inverted pendulum's metric
`m · diag(h², 1)` (their §3). That metric is the flat plane in polar coordinates, so a
geodesic at constant height is a straight line at constant speed, pivoting about the
stance foot: the paper's critical points are symmetric about it (θ₂ = −θ₃), so the COM
passes over the stance foot at mid-stance. Its cycle starts and stops at that speed,
a step in velocity; a walk whose joints need accelerations cannot follow that, so
`lipm_geodesic_com` blends each change of speed over one step (a quintic smooth step in
velocity, centred on the change, which leaves the line itself untouched outside it).
"""

import equinox as eqx
import jax.numpy as jnp

from .._custom_types import Array
from ..models._base import GRAVITY
from .footsteps import Footsteps


class COMPlan(eqx.Module):
    """A centre-of-mass plan: `t` `(N,)`, `com` `(N, 2)` (m, x and y), `com_velocity`,
    `com_acceleration`, and `zmp` `(N, 2)`, the cart-table zero-moment point
    `com − (z_c/g) com_acceleration` the COM realises, beside `zmp_reference`, at COM
    height `height` (m)."""

    t: Array
    com: Array
    com_velocity: Array
    com_acceleration: Array
    zmp: Array
    zmp_reference: Array
    height: Array


def _smooth_step(u: Array) -> tuple[Array, Array, Array]:
    """`s(u) = 10u³ − 15u⁴ + 6u⁵` on `[0, 1]` (0 before, 1 after), its integral from 0
    and its derivative: a velocity ramp with zero acceleration at both ends."""
    c = jnp.clip(u, 0.0, 1.0)
    s = c**3 * (10.0 - 15.0 * c + 6.0 * c**2)
    integral = jnp.where(u > 1.0, u - 0.5, c**4 * (2.5 - 3.0 * c + c**2))
    ds = 30.0 * c**2 * (1.0 - c) ** 2
    return s, integral, ds


def _sagittal_knots(steps: Footsteps) -> tuple[Array, Array]:
    """The geodesic's knots `(times, x)`: the feet's midpoint in the middle of the
    first standing, the stance foot at each step's mid-stance, and the feet's midpoint
    in the middle of the last standing."""
    ds, T = steps.double_support, steps.step_duration
    times = [0.5 * steps.standing]
    xs = [0.5 * (steps.positions[0, 0] + steps.positions[1, 0])]
    for i in range(steps.steps):
        times.append(steps.step_start(i) + ds + 0.5 * (T - ds))
        xs.append(steps.stance_during(i)[0])
    times.append(steps.duration - 0.5 * steps.standing)
    xs.append(0.5 * (steps.positions[-1, 0] + steps.positions[-2, 0]))
    return jnp.asarray(times, steps.positions.dtype), jnp.stack(xs)


def lipm_geodesic_sagittal(steps: Footsteps, t: Array) -> tuple[Array, Array, Array]:
    """The paper's sagittal COM at times `t` `(N,)`: position, velocity and
    acceleration `(N,)` each. Between knots (`_sagittal_knots`) the COM moves on the
    LIPM geodesic, a straight line at constant speed; each change of speed is blended
    over one step duration centred on its knot."""
    times, xs = _sagittal_knots(steps)
    speeds = jnp.diff(xs) / jnp.diff(times)
    zero = jnp.zeros(1, xs.dtype)
    jumps = jnp.diff(jnp.concatenate([zero, speeds, zero]))  # at each knot
    w = steps.step_duration
    u = (t[:, None] - times[None, :]) / w + 0.5
    s, integral, ds = _smooth_step(u)
    x = xs[0] + jnp.sum(jumps * w * integral, axis=1)
    return x, jnp.sum(jumps * s, axis=1), jnp.sum(jumps * ds, axis=1) / w


def lipm_geodesic_com(
    steps: Footsteps, lateral: COMPlan, t: Array, height, gravity=GRAVITY, *, time_scale=1.0
) -> COMPlan:
    """The paper's COM plan: sagittal on the LIPM geodesic
    (`lipm_geodesic_sagittal`), lateral from `lateral` (the paper plans the sagittal
    plane only, so the lateral sway is the dynamically consistent plan's, and the two
    plans differ in the sagittal plane alone). Its `zmp` is the cart-table model's at
    `height`. `time_scale` (may be traced) runs the footsteps' timing that many times
    slower: their durations are in units of `time_scale` s, `t` in seconds."""
    x, xd, xdd = lipm_geodesic_sagittal(steps, t / time_scale)
    com = jnp.stack([x, lateral.com[:, 1]], axis=1)
    vel = jnp.stack([xd / time_scale, lateral.com_velocity[:, 1]], axis=1)
    acc = jnp.stack([xdd / time_scale**2, lateral.com_acceleration[:, 1]], axis=1)
    zmp = com - (height / gravity) * acc
    return COMPlan(t, com, vel, acc, zmp, lateral.zmp_reference, lateral.height)
