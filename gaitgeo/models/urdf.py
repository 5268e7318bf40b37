"""Robots from URDF: a JAX kinematic tree with the kinetic-energy metric, gravity and
inverse and forward dynamics, parsed by Pinocchio.

Parsing, merging of fixed joints and locking of unselected joints are Pinocchio's
(`buildModelFromUrdf`/`buildModelFromXML`, `buildReducedModel`): a maintained parser
that the robotics community uses on exactly these files, so gaitgeo does not carry a
URDF parser of its own. Before Pinocchio sees the file, the XML is checked here for
what Pinocchio would accept silently or report vaguely (a joint type that is not
revolute, continuous, prismatic or fixed on the selected chain, a moving link without
`<inertial>`, a link with two parents, a selected joint that is not in the file),
with errors that name the element. The dynamics are then gaitgeo's own, in JAX
(`_tree.py`): the composite-rigid-body algorithm for `M(q)`, recursive Newton–Euler for
`τ` and `G(q)`, and the articulated-body algorithm for `q̈`, unrolled over the static
tree on per-component arrays; the tests compare them with Pinocchio's CRBA, RNEA,
generalized gravity and ABA.
"""

import math
import os
import xml.etree.ElementTree as ET
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._custom_types import Array, Config, Scalar, Velocity
from .._geometry.metric import Metric
from . import _tree
from ._base import GRAVITY, AbstractRobotModel

_MOVING = ("revolute", "continuous", "prismatic")
_KNOWN = (*_MOVING, "fixed", "floating", "planar")


class URDFError(ValueError):
    """A URDF that gaitgeo cannot model: the message names the element and the reason."""


def _import_pinocchio():
    try:
        import pinocchio
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "gaitgeo.models.from_urdf parses URDF with Pinocchio: pip install 'gaitgeo[urdf]' "
            "(or the `pin` package)."
        ) from e
    return pinocchio


def _rodrigues(axis: Array, angle) -> Array:
    """Rotation by `angle` about the unit vector `axis`."""
    x, y, z = axis[0], axis[1], axis[2]
    c, s = jnp.cos(angle), jnp.sin(angle)
    C = 1.0 - c
    return jnp.stack(
        [
            jnp.stack([c + x * x * C, x * y * C - z * s, x * z * C + y * s]),
            jnp.stack([y * x * C + z * s, c + y * y * C, y * z * C - x * s]),
            jnp.stack([z * x * C - y * s, z * y * C + x * s, c + z * z * C]),
        ]
    )


def _urdf_metric(q, model):
    return model.mass_matrix(q)


def _urdf_coriolis(q, v, model):
    return model.coriolis_torques(q, v)


def _urdf_acceleration(q, v, model, armature):
    return model.forward_dynamics(q, v, armature=armature, gravity=False)


class URDFModel(AbstractRobotModel):
    """A fixed-base kinematic tree of revolute and prismatic joints (from [`from_urdf`][]).

    Joint `i` sits on body `parents[i]` (−1: the base) at the placement
    `(placement_rotation[i], placement_translation[i])` in that body's joint frame, and
    moves along or about its unit `axes[i]` (in its own frame). Body `i` (with every
    fixed or locked link below it merged in) has mass `masses[i]`, centre of mass
    `coms[i]` and rotational inertia about it `inertias[i]` (3 x 3), in joint `i`'s
    frame. The tree, the axes and the placement rotations are static (Python
    constants, so that the dynamics are unrolled over the tree with their zeros folded
    away; see `gaitgeo/models/_tree.py`); every array (masses, centres of mass,
    inertias, placement translations, gravity) is differentiable, for design studies
    through a real robot. Configurations are joint positions in rad or m, in
    `joint_names` order.

    The dynamics are Featherstone's recursions in the world frame: `M(q)` by the
    composite-rigid-body algorithm, `τ` by recursive Newton–Euler and `q̈` by the
    articulated-body algorithm ([`forward_dynamics`][]), which is also the geodesic
    right-hand side.

    Every link of the file that the model carries (a foot, a sole frame) is a named
    frame: `frame_names[k]` is fixed on body `frame_parents[k]` (−1: the base) at
    `(frame_rotation[k], frame_translation[k])`; [`frame_pose`][] gives its pose and
    [`inverse_kinematics`][] the joint values that put it at a given pose.
    """

    placement_translation: Array
    masses: Array
    coms: Array
    inertias: Array
    gravity_vector: Array
    lower: Array
    upper: Array
    velocity_limit: Array
    effort_limit: Array
    frame_rotation: Array
    frame_translation: Array
    placement_rotation: tuple[tuple[tuple[float, ...], ...], ...] = eqx.field(static=True)
    axes: tuple[tuple[float, ...], ...] = eqx.field(static=True)
    parents: tuple[int, ...] = eqx.field(static=True)
    kinds: tuple[str, ...] = eqx.field(static=True)
    joint_names: tuple[str, ...] = eqx.field(static=True)
    frame_names: tuple[str, ...] = eqx.field(static=True, default=())
    frame_parents: tuple[int, ...] = eqx.field(static=True, default=())

    @property
    def joint_units(self) -> tuple[str, ...]:
        return tuple("m" if k == "prismatic" else "rad" for k in self.kinds)

    @property
    def gravity(self) -> Array:
        return jnp.linalg.norm(self.gravity_vector)

    @property
    def tree(self) -> _tree.Tree:
        """The static tree: parents, joint kinds, axes and placement rotations."""
        return _tree.Tree(
            self.parents,
            tuple(k == "revolute" for k in self.kinds),
            self.axes,
            self.placement_rotation,
        )

    @property
    def bodies(self) -> _tree.Bodies:
        """The traced inertial parameters and placement translations."""
        return _tree.Bodies(self.placement_translation, self.masses, self.coms, self.inertias)

    def kinematics(self, q: Config) -> tuple[Array, Array]:
        """World (base-frame) rotation `(n, 3, 3)` and origin `(n, 3)` of every joint
        frame after its motion."""
        return _tree.frame_arrays(_tree.kinematics(self.tree, self.bodies, q), q.dtype)

    def com_positions(self, q: Config) -> Array:
        """Centre of mass of every body in the base frame (m), shape `(n, 3)`."""
        return self._coms_on(*self.kinematics(q))

    def _coms_on(self, R: Array, P: Array) -> Array:
        return P + jnp.einsum("bij,bj->bi", R, self.coms)

    def mass_matrix(self, q: Config) -> Array:
        """`M(q)` by the composite-rigid-body algorithm."""
        return _tree.mass_matrix(self.tree, self.bodies, q)

    def coriolis_torques(self, q: Config, qd: Velocity) -> Array:
        """`C(q, q̇) q̇` by recursive Newton–Euler at `q̈ = 0`, without gravity."""
        return _tree.inverse_dynamics(self.tree, self.bodies, q, qd, None, None)

    def gravity_torques(self, q: Config) -> Array:
        """`G(q)` by recursive Newton–Euler at rest."""
        return _tree.inverse_dynamics(self.tree, self.bodies, q, None, None, self.gravity_vector)

    def inverse_dynamics(
        self, q: Config, qd: Velocity, qdd: Velocity, *, gravity: bool = True
    ) -> Array:
        """`τ = M(q)q̈ + C(q, q̇)q̇ + G(q)` by recursive Newton–Euler (without `G` for
        `gravity=False`)."""
        g = self.gravity_vector if gravity else None
        return _tree.inverse_dynamics(self.tree, self.bodies, q, qd, qdd, g)

    def forward_dynamics(
        self,
        q: Config,
        qd: Velocity,
        tau: Array | None = None,
        *,
        gravity: bool = True,
        armature: Array | None = None,
    ) -> Array:
        """`q̈ = (M(q) + diag(armature))⁻¹ (τ − C(q, q̇)q̇ − G(q))` by the
        articulated-body algorithm, without forming `M`. `tau=None` is zero torque;
        with `gravity=False` and no torque it is the geodesic acceleration."""
        g = self.gravity_vector if gravity else None
        return _tree.forward_dynamics(self.tree, self.bodies, q, qd, tau, g, armature)

    @property
    def metric(self) -> Metric:
        """The kinetic-energy metric `M(q)` with the URDF's position limits, the tree's
        own `C(q, q̇)q̇` for the inverse dynamics, and its articulated-body algorithm for
        the geodesic acceleration. Its parameters are the
        model without its limits (which may be ±inf, and which solvers screen for
        non-finite values as they do every parameter): the limits travel as the
        metric's `limits`."""
        dynamics = eqx.tree_at(
            lambda m: (m.lower, m.upper, m.velocity_limit, m.effort_limit),
            self,
            replace=(None, None, None, None),
        )
        return Metric(
            _urdf_metric,
            dynamics,
            limits=(self.lower, self.upper),
            coriolis=_urdf_coriolis,
            acceleration=_urdf_acceleration,
        )

    @property
    def position_limits(self) -> tuple[Array, Array]:
        return self.lower, self.upper

    @property
    def velocity_limits(self) -> Array:
        return self.velocity_limit

    @property
    def effort_limits(self) -> Array:
        return self.effort_limit

    def potential_energy(self, q: Config) -> Scalar:
        """`V(q) = −Σ_b m_b ⟨g, c_b(q)⟩` (J)."""
        return -jnp.sum(self.masses * (self.com_positions(q) @ self.gravity_vector))

    def subtree(self, joints, *, names=None, frames=None) -> "URDFModel":
        """The fixed-base model of some of the joints (names, in the new order) with
        the others removed, not locked: one leg of a two-legged model, its own links
        only. Every chosen joint's parent body must be chosen too (or be the base).

        The frames on the chosen bodies and on the base are kept, or only `frames`,
        a `{new name: frame}` mapping; `names` renames the joints. (Two legs renamed
        alike have one structure: their models stack into one batch, vmapped over.)"""
        idx = [self.joint_names.index(j) if j in self.joint_names else None for j in joints]
        if None in idx:
            unknown = [j for j, i in zip(joints, idx) if i is None]
            raise ValueError(f"subtree: no joint(s) {unknown}; joints: {self.joint_names}.")
        new = {old: k for k, old in enumerate(idx)}
        for old in idx:
            parent = self.parents[old]
            if parent >= 0 and parent not in new:
                raise ValueError(
                    f"subtree: {self.joint_names[old]!r} hangs on "
                    f"{self.joint_names[parent]!r}, which is not chosen."
                )
        if frames is None:
            kept = [k for k, b in enumerate(self.frame_parents) if b < 0 or b in new]
            frame_names = [self.frame_names[k] for k in kept]
        else:
            kept = [self._frame_index(f) for f in frames.values()]
            frame_names = list(frames)
            off = [f for f, k in zip(frames.values(), kept) if self.frame_parents[k] not in new]
            if any(self.frame_parents[self._frame_index(f)] >= 0 for f in off):
                raise ValueError(f"subtree: frame(s) {off} are not on the chosen joints' bodies.")
        joint_names = list(self.joint_names[i] for i in idx) if names is None else list(names)
        if len(joint_names) != len(idx):
            raise ValueError(f"subtree: {len(joint_names)} names for {len(idx)} joints.")
        frames = kept
        pick = jnp.asarray(idx)
        fpick = jnp.asarray(frames, int)
        return URDFModel(
            placement_translation=self.placement_translation[pick],
            masses=self.masses[pick],
            coms=self.coms[pick],
            inertias=self.inertias[pick],
            gravity_vector=self.gravity_vector,
            lower=self.lower[pick],
            upper=self.upper[pick],
            velocity_limit=self.velocity_limit[pick],
            effort_limit=self.effort_limit[pick],
            frame_rotation=self.frame_rotation[fpick],
            frame_translation=self.frame_translation[fpick],
            placement_rotation=tuple(self.placement_rotation[i] for i in idx),
            axes=tuple(self.axes[i] for i in idx),
            parents=tuple(new.get(self.parents[i], -1) for i in idx),
            kinds=tuple(self.kinds[i] for i in idx),
            joint_names=tuple(joint_names),
            frame_names=tuple(frame_names),
            frame_parents=tuple(new.get(self.frame_parents[k], -1) for k in frames),
        )

    # -- frames and inverse kinematics ------------------------------------------
    def _frame_index(self, frame: str) -> int:
        if frame not in self.frame_names:
            raise ValueError(
                f"No frame {frame!r} on this model; its frames are {', '.join(self.frame_names)}."
            )
        return self.frame_names.index(frame)

    def frame_pose(self, q: Config, frame: str) -> tuple[Array, Array]:
        """World (base-frame) rotation `(3, 3)` and position `(3,)` (m) of a named link
        frame (a foot, a sole) at configuration `q`."""
        return self._pose_on(*self.kinematics(q), frame)

    def frames_and_coms(self, q: Config, frames) -> tuple[tuple, Array]:
        """The poses of several frames and every body's centre of mass (as
        [`frame_pose`][] and [`com_positions`][]), from one forward kinematics."""
        R, P = self.kinematics(q)
        return tuple(self._pose_on(R, P, f) for f in frames), self._coms_on(R, P)

    def _pose_on(self, R: Array, P: Array, frame: str) -> tuple[Array, Array]:
        k = self._frame_index(frame)
        b = self.frame_parents[k]
        if b < 0:
            return self.frame_rotation[k], self.frame_translation[k]
        return R[b] @ self.frame_rotation[k], P[b] + R[b] @ self.frame_translation[k]

    def inverse_kinematics(
        self,
        frame: str,
        position,
        rotation=None,
        *,
        q0=None,
        tol: float = 1e-10,
        max_steps: int = 200,
        check: bool = True,
    ) -> Config:
        """Joint values that put `frame` at `position` (m, base frame) and, if given,
        `rotation` (a `(3, 3)` matrix, or roll, pitch, yaw in rad in the URDF's
        convention `R = R_z(yaw) R_y(pitch) R_x(roll)`).

        Numerical: Levenberg–Marquardt (`optimistix`) on the position error and the
        rotation error `½ vee(R*ᵀR − RᵀR*)` (m and rad, equally weighted), from `q0`
        (default: the middle of every joint's range, which picks the knee-forward
        branch of a leg; 0 for an unlimited joint). A 6-joint leg has as many unknowns as
        the pose; with fewer joints, or without `rotation`, it is a least-squares fit.
        Differentiable and usable under `jit`/`vmap`.

        The solution is checked: a pose that is not reached to `1e4·tol` (out of reach,
        or a local minimum from a poor `q0`), or a solution outside the position limits,
        raises a `ValueError` naming the errors with concrete inputs; with
        `check=False` the result is NaN instead (for optimisers).
        """
        self._frame_index(frame)  # a clear error for an unknown frame
        dtype = self.masses.dtype
        target_p = jnp.asarray(position, dtype)
        if target_p.shape != (3,):
            raise ValueError(f"`position` must be (x, y, z), got shape {target_p.shape}.")
        target_r = None if rotation is None else _as_rotation(rotation, dtype)
        if q0 is None:  # the middle of each joint's range: a knee bent the right way
            finite = jnp.isfinite(self.lower) & jnp.isfinite(self.upper)
            q0 = jnp.where(finite, 0.5 * (self.lower + self.upper), 0.0)
        q0 = jnp.asarray(q0, dtype)
        if q0.shape != (self.n_joints,):
            raise ValueError(f"`q0` must have shape ({self.n_joints},), got {q0.shape}.")

        q, ok, reached, inside, pos_err, rot_err = _solve_ik(
            self, frame, target_p, target_r, q0, tol, max_steps
        )
        if check:
            _check_ik(ok, reached, inside, pos_err, rot_err, q, frame, self)
        return jnp.where(ok, q, jnp.nan)


@eqx.filter_jit
def _solve_ik(model, frame, target_p, target_r, q0, tol, max_steps):

    def residual(q, args):
        del args
        R, p = model.frame_pose(q, frame)
        err = [p - target_p]
        if target_r is not None:
            d = target_r.T @ R
            err.append(0.5 * jnp.stack([d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]]))
        return jnp.concatenate(err)

    solver = optx.LevenbergMarquardt(rtol=tol, atol=tol)
    sol = optx.least_squares(residual, solver, q0, max_steps=max_steps, throw=False)
    q = sol.value
    R, p = model.frame_pose(q, frame)
    pos_err = jnp.max(jnp.abs(p - target_p))
    rot_err = jnp.zeros((), q.dtype)
    if target_r is not None:
        rot_err = jnp.max(jnp.abs(target_r.T @ R - jnp.eye(3, dtype=q.dtype)))
    reached = (pos_err <= 1e4 * tol) & (rot_err <= 1e4 * tol)
    inside = model.within_limits(q)
    return q, reached & inside, reached, inside, pos_err, rot_err


def _as_rotation(rotation, dtype) -> Array:
    r = jnp.asarray(rotation, dtype)
    if r.shape == (3, 3):
        return r
    if r.shape != (3,):
        raise ValueError(f"`rotation` must be a 3x3 matrix or (roll, pitch, yaw), got {r.shape}.")
    return rpy_matrix(r)


def rpy_matrix(rpy) -> Array:
    """`R_z(yaw) R_y(pitch) R_x(roll)` for `rpy = (roll, pitch, yaw)` (rad): URDF's convention."""
    rpy = jnp.asarray(rpy)
    ex, ey, ez = (jnp.eye(3, dtype=rpy.dtype)[i] for i in range(3))
    return _rodrigues(ez, rpy[2]) @ _rodrigues(ey, rpy[1]) @ _rodrigues(ex, rpy[0])


def _check_ik(ok, reached, inside, pos_err, rot_err, q, frame, model):
    try:
        good = bool(ok)
    except jax.errors.ConcretizationTypeError:  # traced: the NaN result reports it
        return
    if good:
        return
    if not bool(reached):
        raise ValueError(
            f"inverse_kinematics: the pose of {frame!r} is not reached (position error "
            f"{float(pos_err):.3g} m, rotation error {float(rot_err):.3g}): out of reach, "
            "or give a starting guess `q0` nearer the solution."
        )
    bad = [
        f"{name} = {float(v):.4g} (limits {float(lo):.4g}, {float(hi):.4g})"
        for name, v, lo, hi in zip(model.joint_names, q, model.lower, model.upper)
        if not lo <= float(v) <= hi
    ]
    raise ValueError(
        f"inverse_kinematics: the pose of {frame!r} needs joint values outside the URDF's "
        f"limits: {'; '.join(bad)}."
    )


# -- parsing ---------------------------------------------------------------------------


def _read_xml(path_or_xml: str | os.PathLike) -> tuple[str, str]:
    text = str(path_or_xml)
    if text.lstrip().startswith("<"):
        return text, "<xml>"
    if not os.path.exists(text):
        raise URDFError(f"{text}: no such URDF file.")
    with open(text) as f:
        return f.read(), text


def _check_xml(xml: str, where: str, joints) -> dict:
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as e:
        raise URDFError(f"{where}: not valid XML: {e}.") from None
    if root.tag != "robot":
        raise URDFError(f"{where}: the root element is <{root.tag}>, not <robot>.")
    links = {link.get("name"): link for link in root.findall("link")}
    info, children = {}, {}
    for j in root.findall("joint"):
        name, kind = j.get("name"), j.get("type")
        if kind not in _KNOWN:
            raise URDFError(
                f"{where}: joint {name!r} has unknown type {kind!r}; URDF joint types are "
                f"{', '.join(_KNOWN)}."
            )
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            raise URDFError(f"{where}: joint {name!r} lacks a <parent> or <child> link.")
        child_name = child.get("link")
        if child_name in children:
            raise URDFError(
                f"{where}: link {child_name!r} is the child of two joints "
                f"({children[child_name]!r} and {name!r}): a closed kinematic loop, which "
                "URDF trees cannot express and gaitgeo does not model."
            )
        children[child_name] = name
        info[name] = (kind, parent.get("link"), child_name)
    missing = [j for j in joints if j not in info]
    if missing:
        raise URDFError(
            f"{where}: joint(s) {', '.join(map(repr, missing))} not in the file; its joints "
            f"are {', '.join(info)}."
        )
    for j in joints:
        kind = info[j][0]
        if kind not in _MOVING:
            raise URDFError(
                f"{where}: joint {j!r} is of type {kind!r}; gaitgeo plans revolute, "
                "continuous and prismatic joints."
            )
    # Every link that a selected joint moves needs an inertial (or its dynamics is wrong).
    below = {}
    for _, parent, child in info.values():
        below.setdefault(parent, []).append(child)
    moving = []
    stack = [info[j][2] for j in joints]
    while stack:
        link = stack.pop()
        moving.append(link)
        stack.extend(below.get(link, []))
    for link in moving:
        el = links.get(link)
        if el is None:
            raise URDFError(f"{where}: link {link!r} is used by a joint but not defined.")
        inertial = el.find("inertial")
        if inertial is None or inertial.find("mass") is None or inertial.find("inertia") is None:
            raise URDFError(
                f"{where}: link {link!r} moves with the selected joints but has no <inertial> "
                "(mass and inertia): its dynamics would be wrong. Add one (a massless link: "
                "mass 0 and zero inertia)."
            )
    return info


class Reduced(NamedTuple):
    """A URDF's Pinocchio model with every unselected joint locked and merged: the
    model, the selected joints' ids in configuration order, their names, and the file
    (for messages)."""

    model: object
    order: list
    joints: list
    where: str


def from_urdf(
    path_or_xml: str | os.PathLike,
    joints,
    *,
    base_link: str | None = None,
    lock: dict[str, float] | None = None,
    gravity=GRAVITY,
) -> URDFModel:
    """A robot model from a URDF: the selected joints move, every other joint is locked.

    **Arguments:**

    - `path_or_xml`: a `.urdf` file, or its XML text.
    - `joints`: names of the joints to plan for (for example one leg, hip to ankle), in
        the order of the configuration vector. Revolute, continuous (an angle, not
        `(cos, sin)`) or prismatic.
    - `base_link`: the link fixed in the world (default: the URDF's root link). It must
        be above every selected joint; gravity is given in its frame.
    - `lock`: values (rad or m) of unselected joints; the others are locked at 0 (or
        at the nearest limit if 0 is outside).
    - `gravity`: its magnitude along the base's −z (m/s²), or a 3-vector.

    Fixed joints are merged into their parent bodies, and locked joints (with all they
    carry) too, by Pinocchio. **Raises** [`URDFError`][] naming the joint or link for a
    missing file, a selected joint that is not in the file or not movable, an unknown
    joint type, a moving link without `<inertial>`, or a closed loop.
    """
    r = reduce_urdf(path_or_xml, joints, base_link=base_link, lock=lock)
    return model_from_pinocchio(r.model, r.order, r.joints, gravity, r.where)


def reduce_urdf(path_or_xml, joints, *, base_link=None, lock=None) -> Reduced:
    """The URDF's Pinocchio model with the selected `joints` moving and every other one
    locked (at `lock`'s value, 0, or the nearest limit) and merged into its parent, the
    root link fixed (its merged inertia is `model.inertias[0]`): the checks and
    arguments of [`from_urdf`][]."""
    pin = _import_pinocchio()
    joints = [str(j) for j in joints]
    if not joints:
        raise URDFError("from_urdf: select at least one joint.")
    if len(set(joints)) != len(joints):
        raise URDFError(f"from_urdf: joints listed twice in {joints}.")
    xml, where = _read_xml(path_or_xml)
    info = _check_xml(xml, where, joints)
    lock = dict(lock or {})
    unknown = [j for j in lock if j not in info]
    if unknown:
        raise URDFError(f"{where}: lock names joint(s) not in the file: {', '.join(unknown)}.")
    clash = [j for j in lock if j in joints]
    if clash:
        raise URDFError(f"from_urdf: joint(s) {', '.join(clash)} are both selected and locked.")
    full = pin.buildModelFromXML(xml)
    if base_link is not None:
        parents_of = {child: (name, parent) for name, (_, parent, child) in info.items()}
        links = {p for _, (_, p, c) in info.items()} | set(parents_of)
        if base_link not in links:
            raise URDFError(f"{where}: base_link {base_link!r} is not a link of the file.")
        for j in joints:
            link, ok = info[j][1], False
            while True:
                if link == base_link:
                    ok = True
                    break
                if link not in parents_of:
                    break
                link = parents_of[link][1]
            if not ok:
                raise URDFError(f"{where}: joint {j!r} is not below base_link {base_link!r}.")
    q_ref = pin.neutral(full)
    lock_ids = []
    for jid in range(1, full.njoints):
        name = full.names[jid]
        if name in joints:
            continue
        lock_ids.append(jid)
        jm = full.joints[jid]
        if jm.nq == 1:
            value = float(lock.get(name, 0.0))
            lo, hi = full.lowerPositionLimit[jm.idx_q], full.upperPositionLimit[jm.idx_q]
            if name not in lock and not (lo <= 0.0 <= hi):
                value = float(np.clip(0.0, lo, hi))
            q_ref[jm.idx_q] = value
        elif jm.nq == 2:  # continuous: (cos, sin)
            angle = float(lock.get(name, 0.0))
            q_ref[jm.idx_q : jm.idx_q + 2] = [math.cos(angle), math.sin(angle)]
        elif name in lock:
            raise URDFError(f"{where}: cannot lock joint {name!r} ({jm.shortname()}) at a value.")
    reduced = pin.buildReducedModel(full, lock_ids, q_ref)
    order = [reduced.getJointId(j) for j in joints]
    return Reduced(reduced, order, joints, where)


def _axis_of(joint, where, name):
    short = joint.shortname()
    for suffix, kind in (("RUB", "revolute"), ("R", "revolute"), ("P", "prismatic")):
        for letter, axis in (("X", (1, 0, 0)), ("Y", (0, 1, 0)), ("Z", (0, 0, 1))):
            if short == f"JointModel{suffix}{letter}":
                return kind, np.array(axis, float)
    ext = joint.extract()
    if "Unaligned" in short and hasattr(ext, "axis"):
        kind = "prismatic" if "Prismatic" in short else "revolute"
        return kind, np.asarray(ext.axis, float).reshape(3)
    raise URDFError(f"{where}: joint {name!r} became {short} in Pinocchio; not supported.")


def model_from_pinocchio(model, order, names, gravity, where) -> URDFModel:
    pin = _import_pinocchio()
    n = len(order)
    pos = {jid: k for k, jid in enumerate(order)}
    parents, kinds, axes = [], [], []
    rot, trans, masses, coms, inertias = [], [], [], [], []
    lower, upper, vel, eff = [], [], [], []
    for k, jid in enumerate(order):
        parent = model.parents[jid]
        if parent != 0 and parent not in pos:
            raise URDFError(f"{where}: joint {names[k]!r} hangs from an unselected joint.")
        parents.append(-1 if parent == 0 else pos[parent])
        jm = model.joints[jid]
        kind, axis = _axis_of(jm, where, names[k])
        kinds.append(kind)
        axes.append(axis)
        X = model.jointPlacements[jid]
        rot.append(np.asarray(X.rotation))
        trans.append(np.asarray(X.translation))
        I = model.inertias[jid]
        masses.append(float(I.mass))
        coms.append(np.asarray(I.lever))
        inertias.append(np.asarray(I.inertia))
        if jm.nq == 1:
            lower.append(model.lowerPositionLimit[jm.idx_q])
            upper.append(model.upperPositionLimit[jm.idx_q])
        else:  # continuous
            lower.append(-np.inf)
            upper.append(np.inf)
        # URDF files write velocity="0" / effort="0" for "not given": no limit.
        vel.append(model.velocityLimit[jm.idx_v] if model.velocityLimit[jm.idx_v] > 0 else np.inf)
        eff.append(model.effortLimit[jm.idx_v] if model.effortLimit[jm.idx_v] > 0 else np.inf)
    frame_names, frame_parents, frame_rot, frame_trans = [], [], [], []
    for f in model.frames:
        if f.type != pin.FrameType.BODY:
            continue
        parent = f.parentJoint
        if parent != 0 and parent not in pos:
            continue
        frame_names.append(f.name)
        frame_parents.append(-1 if parent == 0 else pos[parent])
        frame_rot.append(np.asarray(f.placement.rotation))
        frame_trans.append(np.asarray(f.placement.translation))
    if any(parents[k] >= k for k in range(n)):
        raise URDFError(
            f"{where}: list the joints parents first (each joint after the joint it hangs from)."
        )
    g = np.asarray(gravity, float)
    g = np.array([0.0, 0.0, -float(g)]) if g.ndim == 0 else g.reshape(3)
    f = jnp.result_type(float)

    def arr(x):
        return jnp.asarray(np.asarray(x, float), f)

    return URDFModel(
        placement_rotation=tuple(_tree.constant_mat(r) for r in rot),
        placement_translation=arr(trans),
        axes=tuple(tuple(float(x) for x in a) for a in axes),
        masses=arr(masses),
        coms=arr(coms),
        inertias=arr(inertias),
        gravity_vector=arr(g),
        lower=arr(lower),
        upper=arr(upper),
        velocity_limit=arr(vel),
        effort_limit=arr(eff),
        frame_rotation=arr(np.reshape(frame_rot, (-1, 3, 3))),
        frame_translation=arr(np.reshape(frame_trans, (-1, 3))),
        frame_names=tuple(frame_names),
        frame_parents=tuple(frame_parents),
        parents=tuple(parents),
        kinds=tuple(kinds),
        joint_names=tuple(names),
    )
