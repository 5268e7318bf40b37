"""Legs on a free-flying base: the whole body's centre of mass, centroidal momentum and
floating-base inverse dynamics under contact wrenches, in JAX.

The base is a rigid body (the pelvis, with the torso and arms locked and merged into it)
whose pose `BasePose(position, rotation)` is given in the world, and whose velocity and
acceleration are Pinocchio's free-flyer ones: the twist `(v, ω)` in the base's own
frame, `v` the base origin's velocity, and its derivative in that frame (the spatial
acceleration). The legs are the fixed-base tree of a [`URDFModel`][gaitgeo.models.URDFModel]
rooted at the base, so every recursion below runs in the base frame at this instant and
is turned into the world by the base pose."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, Config, Velocity
from . import _tree
from .urdf import GRAVITY, URDFModel, model_from_pinocchio, reduce_urdf


class BasePose(eqx.Module):
    """The base's pose in the world: its origin `position` (m, `(3,)`) and `rotation`
    (`(3, 3)`, base axes in world coordinates)."""

    position: Array
    rotation: Array

    def to_world(self, rotation: Array, position: Array) -> tuple[Array, Array]:
        """A frame's `(rotation, position)` in the base frame, in the world."""
        return self.rotation @ rotation, self.position + self.rotation @ position


class BodyState(eqx.Module):
    """The whole body's configuration and velocity: the `base` pose, the joint angles
    `q` `(n,)`, the base `twist` `(v, ω)` in its own frame `(6,)` (Pinocchio's
    free-flyer velocity) and the joint velocities `qd` `(n,)`."""

    base: BasePose
    q: Config
    twist: Array
    qd: Velocity


class BodyAcceleration(eqx.Module):
    """The base's spatial acceleration `(a, α)` `(6,)` (the derivative of its twist in
    its own frame: Pinocchio's free-flyer acceleration) and the joint accelerations
    `qdd` `(n,)`."""

    base: Array
    qdd: Velocity


class Wrench(eqx.Module):
    """A wrench: `force` (N) and `torque` (N m) about a stated point, each `(3,)`."""

    force: Array
    torque: Array

    def as_array(self) -> Array:
        """`(force, torque)`, `(6,)`: Pinocchio's order."""
        return jnp.concatenate([self.force, self.torque])


class Contact(eqx.Module):
    """A contact wrench on a link: `wrench` in the `frame`'s own axes, about its origin
    (what the ground exerts on a stance sole)."""

    frame: str = eqx.field(static=True)
    wrench: Wrench


class FloatingBaseModel(eqx.Module):
    """A humanoid's legs on a free-flying base.

    **Fields:** `legs`, the fixed-base tree of the leg joints (a
    [`URDFModel`][gaitgeo.models.URDFModel] whose base is the robot's root link), and
    the base body's `base_mass` (kg), `base_com` (m, in the base frame) and
    `base_inertia` (kg m², about its centre of mass, base axes): the root link with
    every locked joint (torso, arms) merged in. All are arrays, differentiable."""

    legs: URDFModel
    base_mass: Array
    base_com: Array
    base_inertia: Array

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.legs.joint_names

    @property
    def total_mass(self) -> Array:
        return self.base_mass + jnp.sum(self.legs.masses)

    def _base_body(self) -> _tree.Inertia:
        return _tree.body_inertia(
            self.base_mass, _tree._vec(self.base_com), _tree._mat(self.base_inertia)
        )

    def com_in_base(self, q: Config) -> Array:
        """The whole body's centre of mass (m) in the base frame."""
        return self._com_of(self.legs.com_positions(q))

    def _com_of(self, coms: Array) -> Array:
        weighted = self.base_mass * self.base_com + self.legs.masses @ coms
        return weighted / self.total_mass

    def com(self, base: BasePose, q: Config) -> Array:
        """The whole body's centre of mass (m) in the world (Pinocchio's `centerOfMass`)."""
        return base.position + base.rotation @ self.com_in_base(q)

    def frame_pose(self, base: BasePose, q: Config, frame: str) -> tuple[Array, Array]:
        """A link's rotation and origin in the world."""
        return base.to_world(*self.legs.frame_pose(q, frame))

    def frames_and_com(self, base: BasePose, q: Config, frames) -> tuple[tuple, Array]:
        """Several links' world `(rotation, position)` and the whole body's centre of
        mass in the world, from one forward kinematics (what inverse kinematics
        evaluates)."""
        poses, coms = self.legs.frames_and_coms(q, frames)
        world = tuple(base.to_world(r, p) for r, p in poses)
        return world, base.position + base.rotation @ self._com_of(coms)

    def _momentum_in_base(self, state: BodyState) -> _tree.Force:
        """The whole body's spatial momentum about the base origin, base axes."""
        tree, bodies = self.legs.tree, self.legs.bodies
        kin = _tree.kinematics(tree, bodies, state.q)
        inertias = _tree.world_inertias(kin, bodies)
        v0 = _motion(state.twist)
        vel, _ = _tree._velocities(tree, kin, state.qd, v0)
        h = self._base_body() @ v0
        for inertia, v in zip(inertias, vel):
            h = h + inertia @ v
        return h

    def centroidal_momentum(self, state: BodyState) -> Wrench:
        """The centroidal momentum in the world: linear momentum (kg m/s) and angular
        momentum about the centre of mass (kg m²/s), as a `Wrench`'s `force` and
        `torque` (Pinocchio's `computeCentroidalMomentum`)."""
        h = self._momentum_in_base(state)
        dtype, rot = state.q.dtype, state.base.rotation
        linear = _tree.as_array(h.f, dtype)
        angular = _tree.as_array(h.n, dtype) - jnp.cross(self.com_in_base(state.q), linear)
        return Wrench(rot @ linear, rot @ angular)

    def motion_terms(
        self, state: BodyState, accel: BodyAcceleration, frames: tuple[str, ...] = ()
    ) -> "MotionTerms":
        """One forward kinematics and one recursive Newton–Euler pass for this motion,
        no contact acting: what [`inverse_dynamics`][] and [`contact_wrench`][] read,
        and the world poses of `frames`, so that a caller who splits the ground wrench
        between the feet ([`gaitgeo.gait.walk`][]) runs the tree once per instant."""
        tree, bodies, dtype = self.legs.tree, self.legs.bodies, state.q.dtype
        kin = _tree.kinematics(tree, bodies, state.q)
        gravity = state.base.rotation.T @ self.legs.gravity_vector
        a0 = _motion(accel.base) + _tree.Motion(_tree.ZERO, _tree._vec(-gravity))
        v0 = _motion(state.twist)
        wrench, tau = _tree.floating_inverse_dynamics(
            tree, bodies, self._base_body(), kin, state.qd, accel.qdd, v0, a0
        )
        R, P = _tree.frame_arrays(kin, dtype)
        world = tuple(state.base.to_world(*self.legs._pose_on(R, P, f)) for f in frames)
        return MotionTerms(kin, R, P, wrench, tau, world)

    def inverse_dynamics(
        self, state: BodyState, accel: BodyAcceleration, contacts: tuple[Contact, ...] = ()
    ) -> tuple[Wrench, Array]:
        """Floating-base inverse dynamics (Pinocchio's `rnea` with external forces):
        the wrench on the base, in its own frame about its origin, and the joint
        torques `(n,)` that give the accelerations `accel`, with gravity and the
        `contacts`' wrenches acting. A motion the contacts can carry has a zero base
        wrench."""
        return self.with_contacts(self.motion_terms(state, accel), contacts)

    def with_contacts(self, terms: "MotionTerms", contacts: tuple[Contact, ...]):
        """[`inverse_dynamics`][] from the [`motion_terms`][] of the motion: `(base
        wrench, τ)` with the `contacts`' wrenches acting (the passes are linear in
        them, so they only take their share off)."""
        dtype = terms.R.dtype
        external = {}
        for c in contacts:
            body, force = self._contact_force(terms, c)
            external[body] = force if body not in external else external[body] + force
        on_bodies = {b: f for b, f in external.items() if b >= 0}
        tau_ext, on_base = _tree.external_torques(self.legs.tree, terms.kin, on_bodies)
        wrench = terms.wrench + on_base.scale(-1.0)
        if -1 in external:  # a contact on the base itself
            wrench = wrench + external[-1].scale(-1.0)
        tau = _tree.stack_once([t - e for t, e in zip(terms.torque, tau_ext)], dtype)
        return Wrench(_tree.as_array(wrench.f, dtype), _tree.as_array(wrench.n, dtype)), tau

    def contact_wrench(self, state: BodyState, accel: BodyAcceleration) -> Wrench:
        """The net wrench the ground must exert for this motion, in the world, about the
        world origin: the base wrench of [`inverse_dynamics`][] without contacts (what
        an unactuated base must receive through the feet)."""
        return self.motion_terms(state, accel).ground_wrench(state.base)

    def zmp(self, state: BodyState, accel: BodyAcceleration, ground=0.0) -> Array:
        """The zero-moment point `(x, y)` (m) on the floor `z = ground` (world): where the
        net contact wrench ([`contact_wrench`][]) has no horizontal moment. A motion
        the feet can carry has it inside the support polygon."""
        return zmp_of(self.contact_wrench(state, accel), ground)

    def _contact_force(self, terms: "MotionTerms", contact: Contact) -> tuple[int, _tree.Force]:
        """The body a contact acts on (−1: the base) and its wrench as a spatial force
        about the base origin, base axes."""
        legs = self.legs
        k = legs._frame_index(contact.frame)
        rot, pos = legs._pose_on(terms.R, terms.P, contact.frame)
        f = rot @ contact.wrench.force
        n = rot @ contact.wrench.torque + jnp.cross(pos, f)
        return legs.frame_parents[k], _tree.Force(_tree._vec(n), _tree._vec(f))


class MotionTerms(eqx.Module):
    """One kinematics and Newton–Euler pass of a floating body's motion, no contact
    acting ([`FloatingBaseModel.motion_terms`][]): the tree's kinematics `kin` and its
    joint frames' base-frame rotations `R` `(n, 3, 3)` and origins `P` `(n, 3)`; the
    base `wrench` the motion needs (a `Force` about the base origin, base axes) and the
    joint torques `torque` (a list), both without contacts; and the requested frames'
    world `(rotation, position)` poses."""

    kin: _tree.Kinematics
    R: Array
    P: Array
    wrench: _tree.Force
    torque: list
    frames: tuple

    def ground_wrench(self, base: BasePose) -> Wrench:
        """The net wrench the ground must exert, in the world about its origin."""
        dtype = self.R.dtype
        rot, origin = base.rotation, base.position
        force = rot @ _tree.as_array(self.wrench.f, dtype)
        torque = rot @ _tree.as_array(self.wrench.n, dtype)
        return Wrench(force, torque + jnp.cross(origin, force))


def zmp_of(wrench: Wrench, ground=0.0) -> Array:
    """The zero-moment point `(x, y)` on the floor `z = ground` of a contact wrench
    (world axes, about the world origin)."""
    (fx, fy, fz), (nx, ny, _) = wrench.force, wrench.torque
    return jnp.stack([(ground * fx - ny) / fz, (nx + ground * fy) / fz])


def _motion(twist: Array) -> _tree.Motion:
    """`(v, ω)` (Pinocchio's order) as a spatial motion `(ω, v_O)`."""
    return _tree.Motion(_tree._vec(twist[3:]), _tree._vec(twist[:3]))


def floating_base_from_urdf(
    path_or_xml, joints, *, lock: dict[str, float] | None = None, gravity=GRAVITY
) -> FloatingBaseModel:
    """The selected `joints` of a URDF on its root link, free-flying: the root with every
    locked joint merged in is the base body ([`from_urdf`][gaitgeo.models.from_urdf]'s
    arguments and checks)."""
    r = reduce_urdf(path_or_xml, joints, lock=lock)
    legs = model_from_pinocchio(r.model, r.order, r.joints, gravity, r.where)
    root = r.model.inertias[0]
    f = legs.masses.dtype
    return FloatingBaseModel(
        legs,
        jnp.asarray(float(root.mass), f),
        jnp.asarray(np.asarray(root.lever, float), f),
        jnp.asarray(np.asarray(root.inertia, float), f),
    )
