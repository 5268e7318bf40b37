"""The humanoids `gaitgeo walk` plans for: both legs on a floating base, each leg also
as its own fixed-base chain (its swing), the feet, their soles and motors."""

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array
from ..models._motor import MotorModel
from ..models.floating import BasePose, FloatingBaseModel
from ..models.presets import G1_BENT_LEG, G1_LEG_MOTORS, G1_MOTORS, TALOS_BENT_LEG, robot_preset
from ..models.urdf import URDFModel


class WalkerSpec(NamedTuple):
    """A robot `gaitgeo walk` knows: its two-leg preset, the left and right sole frames,
    the sole `(length, width, x, y, z)` in the sole frame (as `RobotPreset.sole`),
    a bent leg (6 joint values, the inverse kinematics' start: knee forward), the
    default COM height (m) and the motors of one leg's joints `(J_m, N)`."""

    preset: str
    feet: tuple[str, str]
    sole: tuple[float, float, float, float, float]
    bent_leg: tuple[float, ...]
    com_height: float
    motors: tuple[tuple[float, float], ...] | None


#: The robots of `gaitgeo walk` and `gait.walk`.
WALKERS = {
    "talos": WalkerSpec(
        "talos-legs",
        ("left_sole_link", "right_sole_link"),
        (0.21, 0.138, -0.005, 0.0, 0.0),
        TALOS_BENT_LEG,
        # 6 cm below the straight-legged 0.93 m: PAL's walking height for Talos.
        0.87,
        None,
    ),
    "g1": WalkerSpec(
        "g1-legs",
        ("left_ankle_roll_link", "right_ankle_roll_link"),
        (0.20, 0.08, 0.03, 0.0, -0.03),
        G1_BENT_LEG,
        # 4 cm below the straight-legged 0.70 m.
        0.66,
        tuple(G1_MOTORS[m] for m in G1_LEG_MOTORS),
    ),
}


class Walker(eqx.Module):
    """A humanoid's legs for walking.

    **Fields:** `name`; `body`, the [`FloatingBaseModel`][gaitgeo.models.FloatingBaseModel]
    of both legs (left leg's six joints first); `legs`, each leg as a fixed-base chain
    on the pelvis (its swing's metric, `URDFModel.subtree`); `feet`, the left and right
    sole frames; `sole`, the sole rectangle `(length, width, x, y, z)` in the sole
    frame; `bent`, the 12 joint values the inverse kinematics starts from; `com_height`
    (m), the default; `motor`, a [`MotorModel`][gaitgeo.MotorModel] per joint (the G1's
    own Unitree motors; `MotorModel()`'s illustrative one on Talos, whose motors PAL
    does not publish); `chains`, the two legs' chains stacked into one batch `(2, ...)`
    under side-neutral names (joints `leg_1`–`leg_6`, the sole frame `sole`), so that
    every swing of a walk is one vmapped solve of one compiled program."""

    name: str = eqx.field(static=True)
    body: FloatingBaseModel
    legs: tuple[URDFModel, URDFModel]
    chains: URDFModel
    feet: tuple[str, str] = eqx.field(static=True)
    sole: tuple[float, float, float, float, float] = eqx.field(static=True)
    bent: Array
    com_height: float = eqx.field(static=True)
    motor: MotorModel

    def chain(self, side) -> URDFModel:
        """Leg `side`'s chain (0 left, 1 right; may be traced) from `chains`."""
        return jax.tree.map(lambda a: a[side], self.chains)

    @property
    def n_joints(self) -> int:
        return len(self.body.joint_names)

    @property
    def leg_joints(self) -> tuple[slice, slice]:
        """The left and right legs' joints in the body's order."""
        n = self.n_joints // 2
        return slice(0, n), slice(n, 2 * n)

    def sole_centre(self, frame_rotation: Array, frame_position: Array) -> Array:
        """The sole's centre in the world for a sole frame's pose."""
        _, _, x, y, z = self.sole
        return frame_position + frame_rotation @ jnp.asarray([x, y, z], frame_position.dtype)

    def frame_target(self, footstep: Array) -> Array:
        """Where a flat foot's sole frame is when its sole's centre stands on `footstep`
        `(x, y)` at `z = 0`."""
        _, _, x, y, z = self.sole
        return jnp.stack([footstep[0] - x, footstep[1] - y, -z + 0.0 * footstep[0]])

    @property
    def sole_corners(self) -> np.ndarray:
        """The sole's four corners `(4, 3)` in the sole frame (m), in order around it."""
        length, width, x, y, z = self.sole
        a, b = 0.5 * length, 0.5 * width
        return np.asarray(
            [[x + a, y + b, z], [x + a, y - b, z], [x - a, y - b, z], [x - a, y + b, z]]
        )

    def sole_corners_world(self, rotation: Array, position: Array) -> Array:
        """The sole's four corners `(4, 3)` in the world."""
        return position + jnp.asarray(self.sole_corners, position.dtype) @ rotation.T

    def feet_poses(self, base: BasePose, q: Array) -> tuple[tuple[Array, Array], ...]:
        """The two sole frames' `(rotation, position)` in the world."""
        return tuple(self.body.frame_pose(base, q, f) for f in self.feet)

    def straight_width(self) -> Array:
        """The feet's lateral distance with straight legs (m): the default step width."""
        zero = jnp.zeros(self.n_joints, self.bent.dtype)
        (_, left), (_, right) = (self.body.legs.frame_pose(zero, f) for f in self.feet)
        return left[1] - right[1]


def walker(name: str, **kwargs) -> Walker:
    """A robot for walking by name (`WALKERS`: `"talos"`, `"g1"`): its legs on a
    floating base from `example-robot-data`'s URDF, torso and arms locked at zero and
    merged into the pelvis (`robot_preset(..., floating_base=True)`'s arguments)."""
    if name not in WALKERS:
        raise ValueError(f"Unknown walking robot {name!r}; valid: {', '.join(WALKERS)}.")
    spec = WALKERS[name]
    body = robot_preset(spec.preset, floating_base=True, **kwargs)
    n = len(body.joint_names) // 2
    names = body.joint_names
    legs = (body.legs.subtree(names[:n]), body.legs.subtree(names[n:]))
    neutral = tuple(f"leg_{i + 1}" for i in range(n))
    chains = [
        leg.subtree(leg.joint_names, names=neutral, frames={"sole": foot})
        for leg, foot in zip(legs, spec.feet)
    ]
    chains = jax.tree.map(lambda a, b: jnp.stack([a, b]), *chains)
    f = body.base_mass.dtype
    if spec.motors is None:
        motor = MotorModel()
    else:
        jm, ratio = zip(*(spec.motors * 2))
        motor = MotorModel(gear_ratio=jnp.asarray(ratio, f), rotor_inertia=jnp.asarray(jm, f))
    bent = jnp.asarray(spec.bent_leg * 2, f)
    return Walker(name, body, legs, chains, spec.feet, spec.sole, bent, spec.com_height, motor)
