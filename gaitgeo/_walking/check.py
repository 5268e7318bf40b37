"""Every planned walk checked by the robot's full dynamics, independently: Pinocchio's
free-flyer model of the same URDF (not gaitgeo's recursions) recomputes the feet, the
zero-moment point and the joint torques from the walk's joint motion, and the checks
of `gaitgeo walk`'s summary are read from those.

Pinocchio is an optional dependency (`gaitgeo[urdf]`): it is imported when a check is
first asked for."""

import os

import equinox as eqx
import numpy as np

from ..models.presets import ROBOT_PRESETS, example_robots_dir
from ..models.urdf import GRAVITY, _import_pinocchio
from .planner import WalkingMotion
from .robot import WALKERS, Walker

#: The stance foot may move this far (m) and still count as fixed.
SLIP_TOL = 1e-6
#: A swing must land this close (m) to its footstep.
LANDING_TOL = 1e-4
#: The legs' links as capsules of this radius (m) for their least distance.
LEG_RADIUS = 0.05
#: The friction coefficient the soles may use: rubber on a hard floor is 0.7-1.0, and
#: the lower end is what a walk should not need more than.
FRICTION = 0.7


class WalkCheck(eqx.Module):
    """The full-dynamics check of a walk (NumPy arrays; `N` samples, `k` steps):

    - `zmp` `(N, 2)`: the zero-moment point from Pinocchio's `rnea` of the whole
      floating-base motion; `zmp_margin` `(N,)`: its signed distance inside the
      support polygon (the stance sole, or both soles' convex hull in double
      support; m, negative outside); `zmp_agreement`: the largest difference from the
      walk's own zero-moment point (m);
    - `torque` `(N, 12)`: Pinocchio's joint torques under the walk's contact wrenches,
      `base_wrench`: the largest residual wrench on the base (N or N m: the contacts
      carry the motion when it is at rounding level), `torque_agreement`: the largest
      difference from the walk's torques (N m);
    - `com_agreement` (m): Pinocchio's `centerOfMass` against the walk's plan;
    - `slip` (m): how far a standing sole moves from its footstep; `landing` `(k,)`:
      each swing's landing error (m); `clearance` `(k,)`: each swing's least sole
      height above the floor (m, the sole's corners, in the world: 0 at lift-off,
      negative if the sole goes below the floor), `mid_swing` `(k,)`: the least
      corner's height at mid-swing (m);
    - `position_margin` `(12,)`: per joint, the least distance to its URDF position
      limits over the walk (rad, negative: a limit broken); `velocity_ratio`,
      `torque_ratio` `(12,)`: the largest speed and torque over the URDF's limits;
    - `leg_distance` (m): the least distance between the two legs' links (segments
      hip–knee–ankle–sole), and `leg_clearance` = that minus two `LEG_RADIUS`
      capsule radii;
    - per foot, from the walk's contact wrenches (its split of the ground's wrench
      between the feet): `cop_margin` `(N, 2)`, the centre of pressure's distance
      inside its sole (m; `inf` where the foot carries nothing: up, or down and
      unloaded), `friction` `(N, 2)`, the friction coefficient it needs
      (`|f_t| / f_n`; 0 where it carries nothing), and `normal_force` (N), the least
      normal force of a foot that is down (a foot cannot pull; 0 is unloaded).
    """

    zmp: np.ndarray
    zmp_margin: np.ndarray
    zmp_agreement: float
    torque: np.ndarray
    base_wrench: float
    torque_agreement: float
    com_agreement: float
    slip: float
    landing: np.ndarray
    clearance: np.ndarray
    mid_swing: np.ndarray
    position_margin: np.ndarray
    velocity_ratio: np.ndarray
    torque_ratio: np.ndarray
    leg_distance: float
    leg_clearance: float
    cop_margin: np.ndarray
    friction: np.ndarray
    normal_force: float

    def failures(self, zmp_margin: float = 0.01) -> list[str]:
        """What the walk breaks, in words (empty when it passes): a zero-moment point
        less than `zmp_margin` (m) inside its support, a slipping or mislanded foot, a
        sole touching the floor mid-swing, a joint limit, legs that collide."""
        out = []
        least = float(self.zmp_margin.min())
        if least < zmp_margin:
            cm = zmp_margin * 100
            out.append(f"zero-moment point {least * 100:.1f} cm inside its support (< {cm:g})")
        if self.slip > SLIP_TOL:
            out.append(f"stance foot moves {self.slip:.2e} m (> {SLIP_TOL:g})")
        if self.landing.max() > LANDING_TOL:
            out.append(f"a swing lands {self.landing.max():.2e} m off its footstep")
        if self.clearance.min() < 0:
            out.append(f"a sole goes {-self.clearance.min() * 1000:.1f} mm below the floor")
        if self.position_margin.min() < 0:
            j = int(self.position_margin.argmin())
            out.append(f"joint {j} {-self.position_margin[j]:.3f} rad past its position limit")
        for name, ratio in (
            ("speed", self.velocity_ratio),
            ("torque", self.torque_ratio),
        ):
            if ratio.max() > 1:
                out.append(f"joint {int(ratio.argmax())} at {ratio.max():.2f}× its {name} limit")
        if self.leg_clearance < 0:
            out.append(f"the legs' links come {self.leg_distance * 100:.1f} cm apart")
        for side, name in enumerate(("left", "right")):
            cop = float(self.cop_margin[:, side].min())
            if cop < -1e-9:  # on its edge, to rounding, is inside
                out.append(f"the {name} sole's centre of pressure {-cop * 100:.1f} cm outside it")
        if self.normal_force < -1e-6:
            out.append(f"a foot pulls on the floor ({self.normal_force:.1f} N)")
        if self.friction.max() > FRICTION:
            out.append(f"a foot needs a friction coefficient of {self.friction.max():.2f}")
        return out


def pinocchio_free_flyer(preset: str, gravity: float = GRAVITY):
    """Pinocchio's model of a preset's URDF on a free-flyer root, every joint but the
    preset's locked at zero (what [`robot_preset`][gaitgeo.models.robot_preset] with
    `floating_base=True` models), with gravity `gravity` down."""
    pin = _import_pinocchio()
    spec = ROBOT_PRESETS[preset]
    path = os.path.join(example_robots_dir(), spec.path)
    full = pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer())
    locked = [j for j in range(2, full.njoints) if full.names[j] not in spec.joints]
    model = pin.buildReducedModel(full, locked, pin.neutral(full))
    model.gravity.linear = np.array([0.0, 0.0, -gravity])
    return model


class _Pinocchio(eqx.Module):
    """The reference model and where the walk's joints sit in its `q` and `v`."""

    model: object
    iq: np.ndarray
    iv: np.ndarray
    feet: tuple[int, int]
    legs: tuple[tuple[int, ...], tuple[int, ...]]


def _reference(walker: Walker) -> _Pinocchio:
    model = pinocchio_free_flyer(WALKERS[walker.name].preset, float(walker.body.legs.gravity))
    joints = [model.joints[model.getJointId(j)] for j in walker.body.joint_names]
    feet = tuple(model.getFrameId(f) for f in walker.feet)
    n = len(joints) // 2
    ids = [model.getJointId(j) for j in walker.body.joint_names]
    return _Pinocchio(
        model,
        np.array([j.idx_q for j in joints]),
        np.array([j.idx_v for j in joints]),
        feet,
        (tuple(ids[:n]), tuple(ids[n:])),
    )


def _configuration(ref: _Pinocchio, motion: WalkingMotion, i: int):
    m = ref.model
    q, v, a = np.zeros(m.nq), np.zeros(m.nv), np.zeros(m.nv)
    q[:3], q[6] = np.asarray(motion.base_position[i]), 1.0  # upright: quaternion (0, 0, 0, 1)
    q[ref.iq] = np.asarray(motion.q[i])
    v[:3], v[ref.iv] = np.asarray(motion.base_velocity[i]), np.asarray(motion.qd[i])
    a[:3], a[ref.iv] = np.asarray(motion.base_acceleration[i]), np.asarray(motion.qdd[i])
    return q, v, a


def _hull(points: np.ndarray) -> np.ndarray:
    """The convex hull `(h, 2)`, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(map(tuple, points))

    def turn(o, a, b) -> float:  # the z of (a − o) × (b − o)
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(seq):
        out = []
        for p in seq:
            while len(out) >= 2 and turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])


def polygon_margin(polygon: np.ndarray, point: np.ndarray) -> float:
    """The signed distance (m) of `point` inside a convex counter-clockwise `polygon`:
    the least distance to its edges' lines, negative outside."""
    edges = np.roll(polygon, -1, axis=0) - polygon
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return float(np.min(np.einsum("ij,ij->i", point - polygon, normals)))


def _segment_distance(p1, q1, p2, q2) -> float:
    """The least distance between segments `p1q1` and `p2q2` (Ericson, *Real-Time
    Collision Detection*, 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    c, b = d1 @ r, d1 @ d2
    denom = a * e - b * b
    s = np.clip((b * f - c * e) / denom, 0.0, 1.0) if denom > 1e-15 else 0.0
    t = (b * s + f) / e
    if t < 0:
        t, s = 0.0, np.clip(-c / a, 0.0, 1.0)
    elif t > 1:
        t, s = 1.0, np.clip((b - c) / a, 0.0, 1.0)
    return float(np.linalg.norm(p1 + s * d1 - (p2 + t * d2)))


def _leg_points(ref: _Pinocchio, data, side: int) -> list[np.ndarray]:
    """Hip, knee and ankle joint origins and the sole frame: the leg's link segments."""
    legs = ref.legs[side]
    ids = (legs[0], legs[3], legs[4])  # hip, knee, ankle (the first of each group)
    points = [data.oMi[j].translation.copy() for j in ids]
    return points + [data.oMf[ref.feet[side]].translation.copy()]


def _standing_targets(steps, contact: np.ndarray, placed: np.ndarray) -> np.ndarray:
    """Where each sole frame should be at every sample `(N, 2, 3)`: its footstep from the
    plan, moved on at each landing."""
    order = {0: [], 1: []}
    for j, left in enumerate(steps.left):
        order[0 if left else 1].append(placed[j])
    out = np.zeros(contact.shape + (3,))
    for s in (0, 1):
        landed = np.concatenate([[0], np.cumsum(contact[1:, s] & ~contact[:-1, s])])
        out[:, s] = np.asarray(order[s])[landed]
    return out


def check_walk(walker: Walker, motion: WalkingMotion) -> WalkCheck:
    """Check a walk by Pinocchio's full dynamics (see [`WalkCheck`][]); the walk must be
    one walk (not a batch) of `walker`."""
    pin = _import_pinocchio()
    if np.ndim(motion.t) != 1:
        raise ValueError("check_walk checks one walk, not a batch: index it first.")
    ref = _reference(walker)
    model, data = ref.model, ref.model.createData()
    n = motion.t.shape[0]
    contact = np.asarray(motion.contact)
    wrenches = np.asarray(motion.contact_wrenches)
    steps = motion.footsteps
    placed = np.asarray([walker.frame_target(p) for p in np.asarray(steps.positions)])
    targets = _standing_targets(steps, contact, placed)
    zmp = np.zeros((n, 2))
    margin = np.zeros(n)
    torque = np.zeros((n, len(ref.iv)))
    base_wrench = com_err = 0.0
    soles = np.zeros((n, 2, 4, 3))
    frames = np.zeros((n, 2, 3))
    leg_distance = np.inf
    local = walker.sole_corners
    for i in range(n):
        q, v, a = _configuration(ref, motion, i)
        free = pin.rnea(model, data, q, v, a)  # the base wrench the ground must supply
        force, moment = free[:3], free[3:6] + np.cross(q[:3], free[:3])
        zmp[i] = [-moment[1] / force[2], moment[0] / force[2]]
        pin.framesForwardKinematics(model, data, q)
        for side in (0, 1):
            oMf = data.oMf[ref.feet[side]]
            frames[i, side] = oMf.translation
            soles[i, side] = oMf.translation + local @ oMf.rotation.T
        down = [s for s in (0, 1) if contact[i, s]]
        polygon = _hull(soles[i, down, :, :2].reshape(-1, 2))
        margin[i] = polygon_margin(polygon, zmp[i])
        fext = pin.StdVec_Force()
        for _ in range(model.njoints):
            fext.append(pin.Force.Zero())
        for side in (0, 1):
            frame = model.frames[ref.feet[side]]
            w = wrenches[i, side]
            fext[frame.parentJoint] += frame.placement.act(pin.Force(w[:3], w[3:]))
        full = pin.rnea(model, data, q, v, a, fext)
        torque[i] = full[ref.iv]
        base_wrench = max(base_wrench, float(np.abs(full[:6]).max()))
        com_err = max(
            com_err,
            float(np.abs(pin.centerOfMass(model, data, q) - np.asarray(motion.com[i])).max()),
        )
        legs = [_leg_points(ref, data, s) for s in (0, 1)]
        for p1, q1 in zip(legs[0][:-1], legs[0][1:]):
            for p2, q2 in zip(legs[1][:-1], legs[1][1:]):
                leg_distance = min(leg_distance, _segment_distance(p1, q1, p2, q2))
    slip = float(np.max(np.where(contact[..., None], np.abs(frames - targets), 0.0)))
    landing, clearance, mid_swing = [], [], []
    side_of = [0 if left else 1 for left in steps.left]
    for k in range(steps.steps):
        s = side_of[k + 2]
        air = np.flatnonzero(~contact[:, s])
        # This step's swing: the k-th run of airborne samples of its leg.
        runs = np.split(air, np.flatnonzero(np.diff(air) > 1) + 1)
        mine = sum(1 for j in range(k) if side_of[j + 2] == s)
        run = runs[mine]
        touch = run[-1] + 1
        landing.append(float(np.linalg.norm(frames[touch, s] - placed[k + 2])))
        clearance.append(float(soles[run, s, :, 2].min()))
        mid_swing.append(float(soles[run[len(run) // 2], s, :, 2].min()))
    cop_margin, friction, normal = _foot_pressure(walker, wrenches, contact)
    lower = model.lowerPositionLimit[ref.iq]
    upper = model.upperPositionLimit[ref.iq]
    qs = np.asarray(motion.q)
    position_margin = np.min(np.minimum(qs - lower, upper - qs), axis=0)
    velocity_ratio = np.max(np.abs(np.asarray(motion.qd)), axis=0) / model.velocityLimit[ref.iv]
    torque_ratio = np.max(np.abs(torque), axis=0) / model.effortLimit[ref.iv]
    return WalkCheck(
        zmp=zmp,
        zmp_margin=margin,
        zmp_agreement=float(np.abs(zmp - np.asarray(motion.zmp)).max()),
        torque=torque,
        base_wrench=base_wrench,
        torque_agreement=float(np.abs(torque - np.asarray(motion.torque)).max()),
        com_agreement=com_err,
        slip=slip,
        landing=np.asarray(landing),
        clearance=np.asarray(clearance),
        mid_swing=np.asarray(mid_swing),
        position_margin=position_margin,
        velocity_ratio=velocity_ratio,
        torque_ratio=torque_ratio,
        leg_distance=float(leg_distance),
        leg_clearance=float(leg_distance - 2 * LEG_RADIUS),
        cop_margin=cop_margin,
        friction=friction,
        normal_force=normal,
    )


def _foot_pressure(walker: Walker, wrenches: np.ndarray, contact: np.ndarray):
    """Each foot's centre-of-pressure margin inside its sole `(N, 2)` (m), the friction
    coefficient it needs `(N, 2)`, and the least normal force of a foot that is down
    (N), from the ground's wrenches on the soles `(N, 2, 6)` (force then torque, in the
    sole frame about its origin). The centre of pressure is where that wrench's
    moment about the sole's plane `z = z0` has no horizontal part:
    `p = ((z0 f_x − τ_y) / f_z, (τ_x + z0 f_y) / f_z)`."""
    length, width, cx, cy, z0 = walker.sole
    f, tau = wrenches[..., :3], wrenches[..., 3:]
    # A foot down but unloaded (the other carries the whole wrench: at lift-off and
    # touch-down, or a zero-moment point past a sole's centre) has no centre of
    # pressure and needs no friction.
    scale = np.max(np.abs(f[..., 2]))
    loaded = contact & (f[..., 2] > 1e-9 * scale)
    fz = np.where(loaded, f[..., 2], 1.0)
    px = (z0 * f[..., 0] - tau[..., 1]) / fz
    py = (tau[..., 0] + z0 * f[..., 1]) / fz
    inside = np.minimum(0.5 * length - np.abs(px - cx), 0.5 * width - np.abs(py - cy))
    cop_margin = np.where(loaded, inside, np.inf)
    friction = np.where(loaded, np.hypot(f[..., 0], f[..., 1]) / fz, 0.0)
    normal = float(np.min(np.where(contact, f[..., 2], np.inf)))
    return cop_margin, friction, normal
