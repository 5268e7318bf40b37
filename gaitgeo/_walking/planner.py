"""`walk`: a whole-body walk of a humanoid's legs, from footsteps to joint torques.

The stages, each its own function, in three jitted programs (`_plan_keys`: 1–2,
`_plan_swings`: 3, `_plan_motion`: 4–5), compiled at once by an eager call:

1. the zero-moment-point reference of the footsteps and the COM that realises it
   (preview control, [`preview_com`][gaitgeo.preview_com]), at a constant height;
2. the key states: the whole body at each lift-off and touch-down, both feet down
   (inverse kinematics with velocities and accelerations, `ik.solve_pose`);
3. the swings between them, on each leg's fixed-base chain (`swing.plan_swing`);
4. the whole motion, pelvis and stance leg by inverse kinematics along time
   (`ik.follow`), the swing leg on its plan;
5. the dynamics: the floating-base inverse dynamics under the contact wrenches (the
   net wrench the motion needs, split between the feet in double support), joint
   torques, motor currents and the zero-moment point.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp

from .._ahead import compile_pipeline, signature
from .._custom_types import Array
from .._sharding import map_rows, padded_rows, row_sharding
from .._trace import count_trace, is_traced
from ..models._base import GRAVITY
from ..models.floating import BasePose, BodyAcceleration, BodyState, Contact, Wrench, zmp_of
from .com import lipm_geodesic_com
from .footsteps import Footsteps
from .ik import BodyMotion, BodyTargets, follow, solve_pose
from .preview import PREVIEW, QE, R, preview_rollout
from .robot import Walker, walker
from .swing import SOLVED, SWINGS, KeyState, plan_swing, swing_samples

#: The COM plans: preview control of the zero-moment point (dynamically consistent),
#: and the paper's sagittal LIPM geodesic (`com.lipm_geodesic_com`).
COM_PLANS = ("preview", "lipm-geodesic")


class WalkingMotion(eqx.Module):
    """A planned walk, sampled every `dt` s.

    **Fields** (`N` samples; the pelvis stays upright and faces +x):

    - `t` `(N,)`; `base_position`, `base_velocity`, `base_acceleration` `(N, 3)` (world);
    - `q`, `qd`, `qdd` `(N, 12)`: the joints, left leg first;
    - `feet` `(N, 2, 3)`: the left and right sole frames' world positions; `contact`
      `(N, 2)`: whether each foot is down;
    - `com`, `com_velocity`, `com_acceleration` `(N, 3)` (the plan, which the
      motion's whole-body COM follows), `zmp` `(N, 2)` (from the full floating-base dynamics),
      `zmp_reference` `(N, 2)` (the footsteps'), `cart_zmp` `(N, 2)` (the cart-table
      model's, which the COM plan tracks);
    - `torque`, `current` `(N, 12)`; `contact_wrenches` `(N, 2, 6)`: the ground's
      wrench on each sole (force then torque, in the sole frame about its origin);
    - `ik_residual` `(N,)`: the whole-body inverse kinematics' residual norm;
    - `swing_result` `(steps,)`: each swing planner's `RESULTS` code (0: solved);
    - `footsteps`, and the static `robot`, `swing` planner and `com_plan` names.

    The footsteps' durations are the grid's: a row of [`walk_batch`][] over step
    durations runs them `time_scale` times slower (`t` is in seconds).
    """

    t: Array
    base_position: Array
    base_velocity: Array
    base_acceleration: Array
    q: Array
    qd: Array
    qdd: Array
    feet: Array
    contact: Array
    com: Array
    com_velocity: Array
    com_acceleration: Array
    zmp: Array
    zmp_reference: Array
    cart_zmp: Array
    torque: Array
    current: Array
    contact_wrenches: Array
    ik_residual: Array
    swing_result: Array
    footsteps: Footsteps
    robot: str = eqx.field(static=True)
    swing: str = eqx.field(static=True)
    com_plan: str = eqx.field(static=True)

    @property
    def time_scale(self) -> Array:
        """How many times slower than its footsteps' timing the walk runs (1 for
        [`walk`][]'s)."""
        return (self.t[..., -1] - self.t[..., 0]) / self.footsteps.duration

    def sample(self, time: float) -> int:
        """The sample nearest `time` (s) of the footsteps' timing (static, so
        jittable; the same sample whatever the time scale)."""
        return round(time * (self.t.shape[-1] - 1) / self.footsteps.duration)

    @property
    def distance(self) -> Array:
        """How far the walk goes (m): between the feet's midpoints at its start and end."""
        p = self.footsteps.positions
        return jnp.linalg.norm(0.5 * (p[-1] + p[-2]) - 0.5 * (p[0] + p[1]))


class _Timing(eqx.Module):
    """The grid indices of each step's lift-off and touch-down, and its side."""

    lift: tuple[int, ...] = eqx.field(static=True)
    land: tuple[int, ...] = eqx.field(static=True)
    left: tuple[bool, ...] = eqx.field(static=True)
    samples: int = eqx.field(static=True)


class _Clock(eqx.Module):
    """A walk's sampling: every `dt` s of the footsteps' timing (static: it sets the
    grid), run `scale` times slower (traced: a batch of walks over step durations
    shares one grid, each row's durations and sampling step scaled by its own), and
    `window`, the preview gains' samples (static: enough for `PREVIEW` s at the
    batch's shortest sampling step)."""

    dt: float = eqx.field(static=True)
    scale: Array
    window: int = eqx.field(static=True)

    @staticmethod
    def of(dt: float, scale: Array, slowest: float = 1.0) -> "_Clock":
        """`scale` at least `slowest` (concrete) in every row."""
        return _Clock(dt, scale, math.ceil(PREVIEW / (dt * slowest) - 1e-9))

    @property
    def step(self) -> Array:
        """The sampling step in seconds."""
        return self.dt * self.scale


def _timing(steps: Footsteps, dt: float) -> _Timing:
    """Grid indices of the events; the durations must be multiples of `dt`."""
    for name in ("step_duration", "double_support", "standing"):
        ratio = getattr(steps, name) / dt
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"walk: {name} = {getattr(steps, name)} s is not a multiple of dt = {dt} s."
            )
    per, ds = round(steps.step_duration / dt), round(steps.double_support / dt)
    if (per - ds) % 2:
        raise ValueError(
            f"walk: the swing ({steps.step_duration - steps.double_support:g} s) must be an "
            f"even number of dt = {dt} s steps (its middle is a sample)."
        )
    stand = round(steps.standing / dt)
    lift = tuple(stand + i * per + ds for i in range(steps.steps))
    land = tuple(stand + (i + 1) * per for i in range(steps.steps))
    samples = round(steps.duration / dt) + 1
    return _Timing(lift, land, tuple(steps.left[2:]), samples)


def _placements(steps: Footsteps, timing: _Timing, walker_: Walker):
    """Each sole frame's world target over the grid `(N, 2, 3)` (the latest place its
    foot stood), whether each foot is down `(N, 2)`, and the targets before and after
    each step (`(steps, 2, 3)` each)."""
    k = jnp.arange(timing.samples)
    now = [None, None]
    for j in (0, 1):
        now[0 if steps.left[j] else 1] = walker_.frame_target(steps.positions[j])
    feet = jnp.broadcast_to(jnp.stack(now), (timing.samples, 2, 3))
    contact = jnp.ones((timing.samples, 2), bool)
    before, after = [], []
    for i, (lo, td, left) in enumerate(zip(timing.lift, timing.land, timing.left)):
        s = 0 if left else 1
        before.append(jnp.stack(now))
        now[s] = walker_.frame_target(steps.positions[i + 2])
        after.append(jnp.stack(now))
        feet = feet.at[:, s].set(jnp.where((k >= td)[:, None], now[s], feet[:, s]))
        contact = contact.at[:, s].set(contact[:, s] & ~((k > lo) & (k < td)))
    return feet, contact, jnp.stack(before), jnp.stack(after)


def _com_plan(steps: Footsteps, timing: _Timing, clock: _Clock, height, plan: str):
    k = jnp.arange(timing.samples, dtype=steps.positions.dtype)
    ref = steps.zmp_reference(clock.dt * k)
    t = clock.step * k
    f = ref.dtype
    step, horizon, gravity = (jnp.asarray(x, f) for x in (clock.step, PREVIEW, GRAVITY))
    qe, r = jnp.asarray(QE, f), jnp.asarray(R, f)
    com = preview_rollout(ref, ref[0], height, gravity, qe, r, step, horizon, window=clock.window)
    if plan == "lipm-geodesic":
        com = lipm_geodesic_com(steps, com, t, height, time_scale=clock.scale)
    z = jnp.full((timing.samples, 1), height, ref.dtype)
    zero = jnp.zeros_like(z)
    position = jnp.concatenate([com.com, z], axis=1)
    vel = jnp.concatenate([com.com_velocity, zero], axis=1)
    acc = jnp.concatenate([com.com_acceleration, zero], axis=1)
    return t, ref, com.zmp, position, vel, acc


def _key_targets(walker_, com, vel, acc, index, feet) -> BodyTargets:
    """Both feet down at the grid samples `index` `(m,)`, feet `(m, 2, 3)`."""
    idx = jnp.asarray(index)
    m, n = idx.shape[0], walker_.n_joints
    zeros = jnp.zeros((m, n), com.dtype)
    swing = jnp.zeros((m, 2), bool)
    return BodyTargets(feet, swing, com[idx], vel[idx], acc[idx], zeros, zeros, zeros)


def _sides(timing: _Timing) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The steps of the left leg and of the right."""
    left = tuple(i for i, x in enumerate(timing.left) if x)
    return left, tuple(i for i, x in enumerate(timing.left) if not x)


def _keys(walker_, timing, motion: BodyMotion) -> KeyState:
    """Each step's swing leg at the key instants of `motion` `(steps, ...)`."""
    rows = []
    for i, left in enumerate(timing.left):
        joints = walker_.leg_joints[0 if left else 1]
        rows.append(KeyState(*(a[i, 3:][joints] for a in (motion.x, motion.xd, motion.xdd))))
    return jax.tree.map(lambda *a: jnp.stack(a), *rows)


def _swing(walker_, side, planner: str, keys, bases, pelvis, T, clearance):
    """One step's swing of leg `side` (traced), planned on its chain from its lift-off,
    mid-swing and touch-down states. The geodesic's floor is put at the pelvis's
    higher key height below it (so both key states touch or clear it), and its
    mid-swing height raised by the pelvis's dip at mid-swing (the whole-body COM
    plan lowers the pelvis as the swing leg rises), so that the sole clears the
    world's floor by `clearance` there; the least effort's floor follows the pelvis's
    three key heights (`swing._SwingFloor`)."""
    a, mid, b = keys
    base_a, base_mid, base_b = bases
    top = jnp.maximum(base_a[2], base_b[2])
    height = clearance + (top - base_mid[2])
    corners = jnp.asarray(walker_.sole_corners, a.q.dtype)
    chain = walker_.chain(side)
    return plan_swing(
        planner, chain, "sole", corners, a, b, mid.q, T, -top, 0.0, height, pelvis, clearance
    )


def _swings(walker_, planner, timing, keys: tuple[BodyMotion, ...], clock: _Clock, clearance):
    """Every step's swing, from the whole body at lift-off, mid-swing and touch-down:
    one vmapped batch over the steps, or for least-effort swings one after another
    (`lax.map`: vmapped, each of the method of multipliers' nested loops would run as
    long as the slowest swing's)."""
    T = clock.step * (timing.land[0] - timing.lift[0])
    side = jnp.asarray([0 if left else 1 for left in timing.left])

    def one(side, legs, bases, pelvis):
        return _swing(walker_, side, planner, legs, bases, pelvis, T, clearance)

    legs = tuple(_keys(walker_, timing, k) for k in keys)
    bases = tuple(k.x[:, :3] for k in keys)
    lift, mid, land = keys
    # The pelvis's vertical motion: (z, ż, z̈) at lift-off, z at mid-swing, (z, ż, z̈)
    # at touch-down, `(steps, 7)`.
    pelvis = jnp.stack(
        [lift.x[:, 2], lift.xd[:, 2], lift.xdd[:, 2], mid.x[:, 2]]
        + [land.x[:, 2], land.xd[:, 2], land.xdd[:, 2]],
        axis=1,
    )
    if planner == "least-effort":
        return jax.lax.map(lambda row: one(*row), (side, legs, bases, pelvis))
    return jax.vmap(one)(side, legs, bases, pelvis)


def _mid_feet(timing: _Timing, before: Array, after: Array, clearance) -> Array:
    """The sole frames' targets at mid-swing `(steps, 2, 3)`: the stance foot where it
    stands, the swing foot flat midway between its footsteps, `clearance` up."""
    lift = jnp.stack([jnp.zeros((), before.dtype), jnp.zeros((), before.dtype), clearance])
    rows = []
    for i, left in enumerate(timing.left):
        s = 0 if left else 1
        rows.append(before[i].at[s].set(0.5 * (before[i, s] + after[i, s]) + lift))
    return jnp.stack(rows)


def _joint_plan(walker_, timing, swings, clock: _Clock, dtype):
    """The joints' plan over the grid `(N, 12)` ×3 and which leg swings `(N, 2)`."""
    n, samples = walker_.n_joints, timing.samples
    k = jnp.arange(samples)
    lo, td = jnp.asarray(timing.lift), jnp.asarray(timing.land)
    inside = (k[None] > lo[:, None]) & (k[None] < td[:, None])  # (steps, N)
    t = clock.step * (k[None] - lo[:, None]).astype(dtype)
    values = jax.vmap(swing_samples)(swings, t)  # 3 × (steps, N, 6)
    plan = [jnp.zeros((samples, n), dtype) for _ in range(3)]
    swing = jnp.zeros((samples, 2), bool)
    for side, steps in enumerate(_sides(timing)):
        if not steps:
            continue
        rows = jnp.asarray(steps)
        mask = inside[rows]
        joints = walker_.leg_joints[side]
        for j, v in enumerate(values):
            v = jnp.sum(jnp.where(mask[..., None], v[rows], 0.0), axis=0)
            plan[j] = plan[j].at[:, joints].set(v)
        swing = swing.at[:, side].set(jnp.any(mask, axis=0))
    return (*plan, swing)


def _body_state(x, xd, xdd):
    dtype = x.dtype
    base = BasePose(x[:3], jnp.eye(3, dtype=dtype))
    zero = jnp.zeros(3, dtype)
    state = BodyState(base, x[3:], jnp.concatenate([xd[:3], zero]), xd[3:])
    return state, BodyAcceleration(jnp.concatenate([xdd[:3], zero]), xdd[3:])


#: How far (m) inside its sole the split keeps each foot's centre of pressure in double
#: support where it can (the ZMP 1 cm inside the soles' hull allows it for both).
SPLIT_MARGIN = 0.01


def _share_interval(offset, d, half):
    """The shares `α` in `[0, 1]` with `|offset − α d| ≤ half` on each axis: `(lo, hi)`,
    empty when `lo > hi`."""
    moving = jnp.abs(d) > 1e-12
    safe = jnp.where(moving, d, 1.0)
    ends = jnp.stack([(offset - half) / safe, (offset + half) / safe])
    lo = jnp.where(moving, jnp.min(ends, axis=0), -jnp.inf)
    hi = jnp.where(moving, jnp.max(ends, axis=0), jnp.inf)
    inside = jnp.all(moving | (jnp.abs(offset) <= half))
    lo, hi = jnp.maximum(jnp.max(lo), 0.0), jnp.minimum(jnp.min(hi), 1.0)
    return jnp.where(inside, lo, 1.0), jnp.where(inside, hi, 0.0)


def _contact_share(centres, zmp, contact, half):
    """The left foot's share `α` of the ground wrench: 1 or 0 in single support; in
    double support the zero-moment point's place between the soles' centres, moved
    (least) into the shares for which each foot's centre of pressure (`_split`) is
    `SPLIT_MARGIN` inside its sole, or else just inside it. The soles are level and
    face +x (a straight walk) with half-sizes `half` `(2,)`: the feet's centres of
    pressure are `c + p − ᾱc` with `ᾱc = c_R + α (c_L − c_R)`, inside both soles by `m`
    exactly when `|p − ᾱc| ≤ half − m` on each axis, an interval of `α` per axis. The
    soles' hull is the union over `α` of those boxes, so a ZMP inside the hull by `m`
    has such a share. Where there is none, the projection is kept, and the check
    reports it."""
    d = centres[0] - centres[1]
    between = jnp.clip(jnp.dot(zmp - centres[1], d) / jnp.dot(d, d), 0.0, 1.0)
    offset = zmp - centres[1]
    share = between
    for keep in (0.0, SPLIT_MARGIN):  # the later, stricter interval wins where it exists
        lo, hi = _share_interval(offset, d, jnp.maximum(half - keep, 0.0))
        share = jnp.where(lo <= hi, jnp.clip(between, lo, hi), share)
    both = contact[0] & contact[1]
    return jnp.where(both, share, jnp.where(contact[0], 1.0, 0.0))


def _split(total: Wrench, zmp, centres, share) -> tuple[tuple[Array, Array], ...]:
    """The ground wrench (world, about the origin) split between the feet: each foot
    carries its share `α` of the force (`_contact_share`), with its own centre of
    pressure on the floor `c + (p − ᾱc)`, its sole's centre `c` moved by the
    zero-moment point `p`'s offset from the shares' mean `ᾱc = α c_L + (1 − α) c_R`,
    and its share of the free yaw moment. The feet's centres of pressure
    average to `p`, so the two wrenches sum to the total; in single support the foot's
    is `p`. (Each foot's share of the whole wrench instead would put both feet's
    centres of pressure at `p`, between the soles in double support: outside both.)
    Returns each foot's `(force, torque)` about the world origin."""
    zero = jnp.zeros((1,), zmp.dtype)
    ground = jnp.concatenate([zmp, zero])
    free = (total.torque - jnp.cross(ground, total.force))[2]  # the yaw moment at p
    mean = share * centres[0] + (1.0 - share) * centres[1]
    out = []
    for centre, alpha in zip(centres, (share, 1.0 - share)):
        cop = jnp.concatenate([centre + zmp - mean, zero])
        force = alpha * total.force
        torque = jnp.cross(cop, force) + jnp.stack([0.0 * free, 0.0 * free, alpha * free])
        out.append((force, torque))
    return tuple(out)


def _dynamics(walker_, x, xd, xdd, contact):
    """Torques, currents, contact wrenches and the zero-moment point at one sample, from
    one kinematics and Newton–Euler pass (`motion_terms`) that the split reads too."""
    body = walker_.body
    state, accel = _body_state(x, xd, xdd)
    terms = body.motion_terms(state, accel, walker_.feet)
    total = terms.ground_wrench(state.base)
    zmp = zmp_of(total)
    centres = [walker_.sole_centre(*pose)[:2] for pose in terms.frames]
    length, width = walker_.sole[:2]
    half = jnp.asarray([0.5 * length, 0.5 * width], zmp.dtype)
    share = _contact_share(centres, zmp, contact, half)
    contacts, wrenches, feet = [], [], []
    for f, (force, moment), (rot, pos) in zip(
        walker_.feet, _split(total, zmp, centres, share), terms.frames
    ):
        feet.append(pos)
        local = Wrench(rot.T @ force, rot.T @ (moment - jnp.cross(pos, force)))
        contacts.append(Contact(f, local))
        wrenches.append(local.as_array())
    _, tau = body.with_contacts(terms, tuple(contacts))
    return tau, walker_.motor.current(tau), jnp.stack(wrenches), zmp, jnp.stack(feet)


class _KeyPlan(eqx.Module):
    """The walk before its swings: the grid `t`, the footsteps' zero-moment point
    `ref` and the cart-table model's `cart_zmp`, the COM plan (`com`, `vel`, `acc`),
    the sole targets `feet` and `contact` over the grid, and the whole body at each
    step's lift-off, mid-swing and touch-down, both feet down (`keys`)."""

    t: Array
    ref: Array
    cart_zmp: Array
    com: Array
    vel: Array
    acc: Array
    feet: Array
    contact: Array
    keys: tuple[BodyMotion, BodyMotion, BodyMotion]


@eqx.filter_jit
def _plan_keys(walker_: Walker, steps: Footsteps, height, clearance, plan: str, clock) -> _KeyPlan:
    """The walk's first program: the COM plan and the key states."""
    count_trace("walk")
    timing = _timing(steps, clock.dt)
    t, ref, cart_zmp, com, vel, acc = _com_plan(steps, timing, clock, height, plan)
    feet, contact, before, after = _placements(steps, timing, walker_)
    mid = tuple((a + b) // 2 for a, b in zip(timing.lift, timing.land))
    index = timing.lift + mid + timing.land
    feet_at = jnp.concatenate([before, _mid_feet(timing, before, after, clearance), after])
    targets = _key_targets(walker_, com, vel, acc, index, feet_at)
    solved = jax.vmap(solve_pose, in_axes=(None, 0))(walker_, targets)
    k = len(timing.lift)
    keys = tuple(jax.tree.map(lambda a, j=j: a[j * k : (j + 1) * k], solved) for j in range(3))
    return _KeyPlan(t, ref, cart_zmp, com, vel, acc, feet, contact, keys)


@eqx.filter_jit
def _plan_swings(walker_: Walker, steps: Footsteps, keys: _KeyPlan, clearance, planner, clock):
    """The walk's second program: every step's swing."""
    return _swings(walker_, planner, _timing(steps, clock.dt), keys.keys, clock, clearance)


@eqx.filter_jit
def _plan_motion(walker_: Walker, steps: Footsteps, keys: _KeyPlan, swings, planner, plan, clock):
    """The walk's third program: the whole motion along the grid and its dynamics."""
    timing = _timing(steps, clock.dt)
    q, qd, qdd, swing = _joint_plan(walker_, timing, swings, clock, keys.t.dtype)
    com, vel, acc = keys.com, keys.vel, keys.acc
    targets = BodyTargets(keys.feet, swing, com, vel, acc, q, qd, qdd)
    start = jnp.concatenate([com[0] - walker_.body.com_in_base(walker_.bent), walker_.bent])
    motion = follow(walker_, targets, start, clock.step)
    tau, current, wrenches, zmp, world_feet = jax.vmap(_dynamics, in_axes=(None, 0, 0, 0, 0))(
        walker_, motion.x, motion.xd, motion.xdd, keys.contact
    )
    return WalkingMotion(
        t=keys.t,
        base_position=motion.x[:, :3],
        base_velocity=motion.xd[:, :3],
        base_acceleration=motion.xdd[:, :3],
        q=motion.x[:, 3:],
        qd=motion.xd[:, 3:],
        qdd=motion.xdd[:, 3:],
        feet=world_feet,
        contact=keys.contact,
        com=com,
        com_velocity=vel,
        com_acceleration=acc,
        zmp=zmp,
        zmp_reference=keys.ref,
        cart_zmp=keys.cart_zmp,
        torque=tau,
        current=current,
        contact_wrenches=wrenches,
        ik_residual=motion.residual,
        swing_result=swings.result,
        footsteps=steps,
        robot=walker_.name,
        swing=planner,
        com_plan=plan,
    )


def _walk(walker_: Walker, steps: Footsteps, height, clearance, planner: str, plan: str, clock):
    """The walk's three programs in turn (inlined into one under a transformation)."""
    keys = _plan_keys(walker_, steps, height, clearance, plan, clock)
    swings = _plan_swings(walker_, steps, keys, clearance, planner, clock)
    return _plan_motion(walker_, steps, keys, swings, planner, plan, clock)


def _compile_walk(walker_: Walker, steps: Footsteps, height, clearance, planner, plan, clock):
    """Compile the walk's three programs at once, each on its own thread as soon as
    this one has lowered it (`compile_pipeline`): the swings' compile, the longest,
    runs beside the others' lowering and compiling."""
    key = signature((walker_, steps, height, clearance, planner, plan, clock))
    compile_pipeline(
        (_plan_keys, lambda: (walker_, steps, height, clearance, plan, clock)),
        (_plan_swings, lambda keys: (walker_, steps, keys, clearance, planner, clock)),
        (
            _plan_motion,
            lambda keys, swings: (walker_, steps, keys, swings, planner, plan, clock),
        ),
        key=key,
    )


#: The least time scale a walk takes by default: the preview gains' window holds the
#: preview horizon at sampling steps down to this fraction of `dt`.
MIN_TIME_SCALE = 0.5


def _time_scale(time_scale, dtype) -> Array:
    """`walk`'s time scale as a scalar, checked where it is concrete."""
    scale = jnp.asarray(time_scale, dtype)
    if scale.ndim != 0:
        raise ValueError(f"walk: time_scale must be a scalar; got shape {scale.shape}.")
    if not is_traced(scale) and not bool(scale >= MIN_TIME_SCALE):
        raise ValueError(f"walk: time_scale must be at least {MIN_TIME_SCALE}; got {float(scale)}.")
    return scale


def _check_plans(who: str, swing: str, com: str) -> None:
    """A clear error for an unknown swing planner or COM plan."""
    if swing not in SWINGS:
        raise ValueError(f"{who}: swing must be one of {SWINGS}; got {swing!r}.")
    if com not in COM_PLANS:
        raise ValueError(f"{who}: com must be one of {COM_PLANS}; got {com!r}.")


def walk(
    robot: str | Walker,
    footsteps: Footsteps | None = None,
    *,
    steps: int = 6,
    step_length=0.2,
    step_width=None,
    step_duration: float = 0.8,
    double_support: float = 0.2,
    com_height=None,
    clearance=0.05,
    swing: str = "geodesic",
    com: str = "preview",
    dt: float = 0.01,
    time_scale=1.0,
) -> WalkingMotion:
    """Plan a humanoid's walk.

    **Arguments:**

    - `robot`: `"talos"` or `"g1"` (`WALKERS`), or a [`Walker`][gaitgeo.gait.Walker].
    - `footsteps`: a [`Footsteps`][gaitgeo.Footsteps] plan; by default a straight walk
        of `steps` steps of `step_length` (m), feet `step_width` apart (default: the
        robot's straight-legged stance), `step_duration` (s) each, the first
        `double_support` (s) of each with both feet down.
    - `com_height` (m): the COM's constant height (default: the robot's).
    - `clearance` (m): the sole's least height above the floor at mid-swing.
    - `swing`: `"geodesic"` (the swing leg's kinetic-energy geodesic, keeping the
        sole above the floor and `clearance` above it at mid-swing), `"least-effort"`
        (the swing of least `∫ τᵀτ dt` on the leg's chain with the same clearance
        above the world's floor and the joints inside their limits), `"cubic"` or
        `"minimum-jerk"` (through the sole's mid-swing pose `clearance` up).
    - `com`: `"preview"`, preview control of the zero-moment point (Kajita 2003,
        dynamically consistent), or `"lipm-geodesic"`, the paper's: sagittally the
        2-D inverted pendulum's geodesic, constant speed over each stance foot
        (`gaitgeo.lipm_geodesic_com`), laterally the preview plan's.
    - `dt` (s): the sampling step; the durations must be multiples of it.
    - `time_scale`: run the footsteps' timing and `dt` this many times slower (traced:
        one program serves every step duration, as a design study at a given speed
        needs). At least `MIN_TIME_SCALE` (checked where it is concrete; traced below
        it, the preview control looks less than its 1.6 s ahead).

    Returns a [`WalkingMotion`][gaitgeo.gait.WalkingMotion]. Compiled once per robot,
    planner, step count, timing and `dt`; the footsteps, COM height, clearance and
    time scale are traced (a new step length or step duration reuses the program).
    """
    walker_ = walker(robot) if isinstance(robot, str) else robot
    _check_plans("walk", swing, com)
    if not dt > 0:
        raise ValueError(f"walk: dt must be positive; got {dt}.")
    if footsteps is None:
        width = walker_.straight_width() if step_width is None else step_width
        footsteps = Footsteps.straight(
            steps,
            step_length,
            width,
            step_duration=step_duration,
            double_support=double_support,
        )
    f = walker_.bent.dtype
    height = jnp.asarray(walker_.com_height if com_height is None else com_height, f)
    clearance = jnp.asarray(clearance, f)
    clock = _Clock.of(float(dt), _time_scale(time_scale, f), MIN_TIME_SCALE)
    args = (walker_, footsteps, height, clearance, swing, com, clock)
    if not is_traced(args):
        _compile_walk(*args)  # once per signature
    return _walk(*args)


class _RowsShared(eqx.Module):
    """What every walk of a batch shares: the walker, the feet's width, the clearance,
    `timing`, a `Footsteps` whose step count and durations set the grid (its
    positions are not used), and the preview gains' `window` (`_Clock`)."""

    walker: Walker
    width: Array
    clearance: Array
    timing: Footsteps
    window: int = eqx.field(static=True)


def _straight_walk(shared: _RowsShared, row, planner: str, plan: str, dt: float):
    """One walk of a batch: `row` is its step length, COM height and time scale."""
    length, height, scale = row
    timing = shared.timing
    steps = Footsteps.straight(
        timing.steps,
        length,
        shared.width,
        first_left=timing.left[2],
        step_duration=timing.step_duration,
        double_support=timing.double_support,
        standing=timing.standing,
    )
    clock = _Clock(dt, scale, shared.window)
    return _walk(shared.walker, steps, height, shared.clearance, planner, plan, clock)


@eqx.filter_jit
def _walk_rows(shared: _RowsShared, rows, planner, plan, dt, devices: tuple):
    """A batch of straight walks. With spline swings they are vmapped (every step of
    the plan vectorises across the rows); with geodesic and least-effort swings each
    device walks its rows one after another (`map_rows`), since a vmapped constrained
    solve runs every row's loops as long as the slowest row's."""

    def one(shared, row):
        return _straight_walk(shared, row, planner, plan, dt)

    if planner not in SOLVED:
        return jax.vmap(lambda row: one(shared, row))(rows)
    return map_rows(one, shared, rows, devices)


def _time_scales(durations, step_duration: float, rows: int, dtype) -> Array:
    """Each row's time scale `(rows,)`: its step duration over the grid's."""
    if durations is None:
        return jnp.ones((rows,), dtype)
    durations = jnp.asarray(durations, dtype)
    if durations.ndim > 1 or durations.size not in (1, rows):
        raise ValueError(
            f"walk_batch: step_durations must be a scalar or ({rows},); got shape "
            f"{durations.shape}."
        )
    if is_traced(durations):
        raise ValueError(
            "walk_batch: step_durations must be concrete (the shortest sets the preview "
            "control's window of samples)."
        )
    if not bool(jnp.all(durations > 0)):
        bad = int(jnp.argmin(jnp.ravel(durations) > 0))
        raise ValueError(
            f"walk_batch: step_durations must be positive; row {bad} is "
            f"{float(jnp.ravel(durations)[bad])} s."
        )
    return jnp.broadcast_to(durations / step_duration, (rows,))


def walk_batch(
    robot: str | Walker,
    step_lengths,
    com_heights=None,
    step_durations=None,
    *,
    steps: int = 6,
    step_width=None,
    step_duration: float = 0.8,
    double_support: float = 0.2,
    clearance=0.05,
    swing: str = "geodesic",
    com: str = "preview",
    dt: float = 0.01,
    devices=None,
) -> WalkingMotion:
    """Many straight walks at once: one per step length (m, `(B,)`), COM height
    (`(B,)`, default the robot's) and step duration (s, `(B,)`, default
    `step_duration`), the other arguments as [`walk`][]'s and shared. The step count,
    `step_duration`, `double_support` and `dt` set the sampling grid, so a batch has
    one: a row whose step lasts `c · step_duration` runs that grid `c` times slower
    (its sampling step `c · dt`, its double support and its standing at each end `c`
    times longer; its `t` and all its rates are in seconds, its `time_scale` is `c`, and its
    `footsteps` keep the grid's timing). The rows are split over `devices` (default
    every local device: `use_cpu_devices` makes one per core); one program per batch
    size. Returns a batched `WalkingMotion` (leading axis `B`; `footsteps` batched
    too).

    With spline swings the rows are vmapped on each device (256 G1 walks at 15 walks/s
    on two cores). With geodesic swings each device walks its rows one after another,
    each swing's constrained solve stopping on its own (vmapped, every row ran as many
    iterations as the slowest swing of the batch: 16 G1 walks at 0.15 walks/s; in turn, 32
    at 0.57 walks/s)."""
    walker_ = walker(robot) if isinstance(robot, str) else robot
    _check_plans("walk_batch", swing, com)
    f = walker_.bent.dtype
    lengths = jnp.atleast_1d(jnp.asarray(step_lengths, f))
    if lengths.ndim != 1:
        raise ValueError(f"walk_batch: step_lengths must be (B,); got shape {lengths.shape}.")
    rows = lengths.shape[0]
    h = walker_.com_height if com_heights is None else com_heights
    heights = jnp.broadcast_to(jnp.asarray(h, f), (rows,))
    scales = _time_scales(step_durations, step_duration, rows, f)
    width = jnp.asarray(walker_.straight_width() if step_width is None else step_width, f)
    template = Footsteps.straight(
        steps, 0.0, 1.0, step_duration=step_duration, double_support=double_support
    )
    _timing(template, dt)  # trace-time errors for a grid that does not fit
    devices = jax.local_devices() if devices is None else list(devices)
    devices = devices[: len(devices) if rows >= len(devices) else 1]
    pad = -rows % len(devices)
    index = padded_rows(0, rows + pad, rows)
    where = row_sharding(devices)
    batch = tuple(jax.device_put(a[index], where) for a in (lengths, heights, scales))
    slowest = min(MIN_TIME_SCALE, float(jnp.min(scales)))
    window = _Clock.of(float(dt), scales, slowest).window
    shared = _RowsShared(walker_, width, jnp.asarray(clearance, f), template, window)
    out = _walk_rows(shared, batch, swing, com, float(dt), tuple(devices))
    return jax.tree.map(lambda a: a[:rows], out)
