"""Robots from URDF: a JAX kinematic tree with the kinetic-energy metric, gravity and
inverse dynamics, parsed by Pinocchio.

Parsing, merging of fixed joints and locking of unselected joints are Pinocchio's
(`buildModelFromUrdf`/`buildModelFromXML`, `buildReducedModel`): a maintained parser
that the robotics community uses on exactly these files, so gaitgeo does not carry a
URDF parser of its own. Before Pinocchio sees the file, the XML is checked here for
what Pinocchio would accept silently or report vaguely (a joint type that is not
revolute, continuous, prismatic or fixed on the selected chain, a moving link without
`<inertial>`, a link with two parents, a selected joint that is not in the file),
with errors that name the element. The dynamics are then gaitgeo's own, in JAX:
forward kinematics over the (static) tree, `M(q) = Σ_b m_b J_vᵀJ_v + J_ωᵀ (R I Rᵀ)
J_ω` with the body Jacobians in closed form, `V(q) = −Σ_b m_b ⟨g, c_b(q)⟩`, and
inverse dynamics by autodiff of the Lagrangian; the tests compare them with
Pinocchio's CRBA, generalized gravity and RNEA.
"""

import math
import os
import xml.etree.ElementTree as ET

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, BoolScalar, Config, Scalar, Velocity
from .._dynamics import inverse_dynamics as _inverse_dynamics
from .._metric import Metric
from .lipm import GRAVITY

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


def _urdf_domain(q, model):
    return jnp.all((q >= model.lower) & (q <= model.upper))


class URDFModel(eqx.Module):
    """A fixed-base kinematic tree of revolute and prismatic joints (from [`from_urdf`][]).

    Joint `i` sits on body `parents[i]` (−1: the base) at the placement
    `(placement_rotation[i], placement_translation[i])` in that body's joint frame, and
    moves along or about its unit `axes[i]` (in its own frame). Body `i` (with every
    fixed or locked link below it merged in) has mass `masses[i]`, centre of mass
    `coms[i]` and rotational inertia about it `inertias[i]` (3 x 3), in joint `i`'s
    frame. Every array is differentiable (design studies through a real robot).
    Configurations are joint positions in rad or m, in `joint_names` order.
    """

    placement_rotation: Array
    placement_translation: Array
    axes: Array
    masses: Array
    coms: Array
    inertias: Array
    gravity_vector: Array
    lower: Array
    upper: Array
    velocity_limit: Array
    effort_limit: Array
    parents: tuple[int, ...] = eqx.field(static=True)
    kinds: tuple[str, ...] = eqx.field(static=True)
    joint_names: tuple[str, ...] = eqx.field(static=True)

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def joint_units(self) -> tuple[str, ...]:
        return tuple("m" if k == "prismatic" else "rad" for k in self.kinds)

    @property
    def gravity(self) -> Array:
        return jnp.linalg.norm(self.gravity_vector)

    def _ancestors(self) -> np.ndarray:
        n = self.n_joints
        anc = np.zeros((n, n), bool)  # anc[b, j]: joint j moves body b
        for b in range(n):
            j = b
            while j >= 0:
                anc[b, j] = True
                j = self.parents[j]
        return anc

    def kinematics(self, q: Config):
        """World (base-frame) rotation `R` (n, 3, 3) and origin `p` (n, 3) of every joint
        frame after its motion, the joint origins before it `o`, the joint axes `a` in
        the world, and the centres of mass `c` (n, 3)."""
        rots, poss, origins, axes = [], [], [], []
        dtype = q.dtype
        for i in range(self.n_joints):  # static tree, topological order
            p = self.parents[i]
            r_par = jnp.eye(3, dtype=dtype) if p < 0 else rots[p]
            p_par = jnp.zeros(3, dtype) if p < 0 else poss[p]
            r0 = r_par @ self.placement_rotation[i]
            o = p_par + r_par @ self.placement_translation[i]
            a = r0 @ self.axes[i]
            if self.kinds[i] == "revolute":
                r, pos = r0 @ _rodrigues(self.axes[i], q[i]), o
            else:
                r, pos = r0, o + a * q[i]
            rots.append(r)
            poss.append(pos)
            origins.append(o)
            axes.append(a)
        R, P = jnp.stack(rots), jnp.stack(poss)
        c = P + jnp.einsum("bij,bj->bi", R, self.coms)
        return R, P, jnp.stack(origins), jnp.stack(axes), c

    def com_positions(self, q: Config) -> Array:
        """Centre of mass of every body in the base frame (m), shape `(n, 3)`."""
        return self.kinematics(q)[4]

    def mass_matrix(self, q: Config) -> Array:
        """`M(q) = Σ_b m_b J_v,bᵀ J_v,b + J_ω,bᵀ R_b I_b R_bᵀ J_ω,b` (closed-form Jacobians:
        a revolute joint `j` above body `b` contributes `a_j × (c_b − o_j)` and `a_j`,
        a prismatic one `a_j` and 0)."""
        R, _, o, a, c = self.kinematics(q)
        anc = jnp.asarray(self._ancestors(), q.dtype)
        rev = jnp.asarray([k == "revolute" for k in self.kinds], q.dtype)
        lever = c[:, None, :] - o[None, :, :]  # (b, j, 3)
        jv = jnp.cross(jnp.broadcast_to(a[None], lever.shape), lever)
        jv = anc[..., None] * (rev[None, :, None] * jv + (1 - rev)[None, :, None] * a[None])
        jw = anc[..., None] * rev[None, :, None] * a[None]  # (b, j, 3)
        world_inertia = jnp.einsum("bik,bkl,bjl->bij", R, self.inertias, R)
        lin = jnp.einsum("b,bki,bli->kl", self.masses, jv, jv)
        rot = jnp.einsum("bki,bij,blj->kl", jw, world_inertia, jw)
        m = lin + rot
        return 0.5 * (m + m.T)

    @property
    def metric(self) -> Metric:
        """The kinetic-energy metric `M(q)`; its domain is the URDF's position limits."""
        return Metric(_urdf_metric, self, domain=_urdf_domain)

    def potential_energy(self, q: Config) -> Scalar:
        """`V(q) = −Σ_b m_b ⟨g, c_b(q)⟩` (J)."""
        return -jnp.sum(self.masses * (self.com_positions(q) @ self.gravity_vector))

    def gravity_torques(self, q: Config) -> Array:
        """`G(q) = ∂V/∂q` (N m or N)."""
        return jax.grad(self.potential_energy)(q)

    def kinetic_energy(self, q: Config, qd: Velocity) -> Scalar:
        return 0.5 * jnp.dot(qd, self.mass_matrix(q) @ qd)

    def inverse_dynamics(
        self, q: Config, qd: Velocity, qdd: Velocity, *, gravity: bool = True
    ) -> Array:
        """`τ = M q̈ + C q̇ + G` by autodiff of the Lagrangian (checked against RNEA)."""
        return _inverse_dynamics(self, q, qd, qdd, gravity=gravity)

    def within_limits(self, q: Config) -> BoolScalar:
        """True where every joint is within its URDF position limits."""
        return _urdf_domain(q, self)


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
    return _from_pinocchio(reduced, order, joints, gravity, where)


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


def _from_pinocchio(model, order, names, gravity, where) -> URDFModel:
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
        vel.append(model.velocityLimit[jm.idx_v])
        eff.append(model.effortLimit[jm.idx_v])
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
        placement_rotation=arr(rot),
        placement_translation=arr(trans),
        axes=arr(axes),
        masses=arr(masses),
        coms=arr(coms),
        inertias=arr(inertias),
        gravity_vector=arr(g),
        lower=arr(lower),
        upper=arr(upper),
        velocity_limit=arr(vel),
        effort_limit=arr(eff),
        parents=tuple(parents),
        kinds=tuple(kinds),
        joint_names=tuple(names),
    )


# -- the robots of `example-robot-data` ------------------------------------------------

#: Named sub-chains of the humanoids, bipeds and quadrupeds that `example-robot-data`
#: ships: `{name: (file under its robots/ folder, joints)}`.
ROBOT_PRESETS = {
    "talos-left-leg": (
        "talos_data/robots/talos_reduced.urdf",
        tuple(f"leg_left_{i}_joint" for i in range(1, 7)),
    ),
    "g1-left-leg": (
        "g1_description/urdf/g1_29dof_rev_1_0.urdf",
        tuple(
            f"left_{j}_joint"
            for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
        ),
    ),
    "g1-legs": (
        "g1_description/urdf/g1_29dof_rev_1_0.urdf",
        tuple(
            f"{side}_{j}_joint"
            for side in ("left", "right")
            for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
        ),
    ),
    "bolt-legs": (
        "bolt_description/robots/bolt.urdf",
        ("FL_HAA", "FL_HFE", "FL_KFE", "FR_HAA", "FR_HFE", "FR_KFE"),
    ),
    "solo12-front-left-leg": (
        "solo_description/robots/solo12.urdf",
        ("FL_HAA", "FL_HFE", "FL_KFE"),
    ),
}


def example_robots_dir() -> str:
    """The `robots/` folder of the installed `example-robot-data` package."""
    from importlib import metadata

    try:
        files = metadata.files("example-robot-data") or []
    except metadata.PackageNotFoundError:
        raise ImportError(
            "The shipped robots come from the `example-robot-data` package: pip install "
            "'gaitgeo[urdf]' (or example-robot-data)."
        ) from None
    for f in files:
        parts = str(f).replace("\\", "/").split("/")
        if "example-robot-data" in parts and "robots" in parts:
            k = parts.index("robots")
            return str(f.locate()).split("/".join(parts[k + 1 :]))[0].rstrip("/")
    raise ImportError("example-robot-data is installed but its robots/ folder was not found.")


def robot_preset(name: str, **kwargs) -> URDFModel:
    """A named sub-chain of a shipped robot (`ROBOT_PRESETS`): `robot_preset("g1-left-leg")`."""
    if name not in ROBOT_PRESETS:
        raise ValueError(f"Unknown robot preset {name!r}; valid: {', '.join(ROBOT_PRESETS)}.")
    path, joints = ROBOT_PRESETS[name]
    return from_urdf(os.path.join(example_robots_dir(), path), joints, **kwargs)
