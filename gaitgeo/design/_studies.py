"""Ready-made design parametrisations: the paper's swing leg, the LIPM step and a URDF
robot's leg."""

from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .._custom_types import Array
from ..models._base import GRAVITY
from ..models._motor import MotorModel, with_motors
from ..models.chain import (
    SWING_LEG_COM_OFFSETS,
    SWING_LEG_LENGTHS,
    SWING_LEG_MASSES,
    PlanarChain,
    swing_foot_state,
)
from ..models.lipm import LIPM2D
from ..models.presets import G1_LEG_MOTORS, G1_MOTORS, ROBOT_PRESETS, robot_preset
from ..models.urdf import rpy_matrix
from ._objective import Scenarios


def _merge(name: str, defaults: dict, params) -> dict:
    if params is None:
        params = {}
    if not isinstance(params, dict):
        raise TypeError(f"{name}: design parameters must be a dict, got {type(params).__name__}.")
    unknown = sorted(set(params) - set(defaults))
    if unknown:
        raise ValueError(
            f"{name}: unknown design variable(s) {', '.join(unknown)}; valid: "
            f"{', '.join(defaults)}."
        )
    out = dict(defaults)
    for k, v in params.items():
        v = jnp.asarray(v, dtype=jnp.result_type(float))
        if v.shape != jnp.shape(defaults[k]):
            raise ValueError(
                f"{name}: design variable {k!r} must have shape {jnp.shape(defaults[k])}, "
                f"got {v.shape}."
            )
        out[k] = v
    return out


_PAPER_COM_RATIOS = tuple(g / l for g, l in zip(SWING_LEG_COM_OFFSETS, SWING_LEG_LENGTHS))


#: Units of the swing-leg design variables (per joint `i = 1, 2, 3`: hip, knee, ankle).
SWING_LEG_UNITS = {
    **{f"l{i}": "m" for i in (1, 2, 3)},
    **{f"g{i}": "m" for i in (1, 2, 3)},
    **{f"r{i}": "-" for i in (1, 2, 3)},
    **{f"m{i}": "kg" for i in (1, 2, 3)},
    **{f"I{i}": "kg m^2" for i in (1, 2, 3)},
    **{f"N{i}": "-" for i in (1, 2, 3)},
    **{f"Jm{i}": "kg m^2" for i in (1, 2, 3)},
    **{f"kt{i}": "N m/A" for i in (1, 2, 3)},
    **{f"R{i}": "ohm" for i in (1, 2, 3)},
    "hip_height": "m",
    "clearance0": "m",
    "clearance1": "m",
    "foot_angle0": "rad",
    "foot_angle1": "rad",
    "forward_offset": "m",
    "step_lengths": "m",
    "durations": "s",
}


#: Units of the URDF leg's design variables, by family (`N3` is a gear ratio).
URDF_LEG_UNITS = {"N": "-", "Jm": "kg m^2", "kt": "N m/A", "R": "ohm", "s": "-"}


class SwingLegDesign(eqx.Module):
    """The paper's 3-link swing leg with geared motors, over a grid of steps.

    Call it on a dict of design variables (any subset of `variables`; the others
    keep their defaults) for `(model, scenarios)`, as [`gait_effort`][] wants.

    **Variables** (`i = 1, 2, 3`: hip, knee, ankle; defaults: the paper's leg, §4.1,
    and `MotorModel()`; units in `SWING_LEG_UNITS`):

    - `l{i}` link lengths (m), `m{i}` masses (kg), `I{i}` moments of inertia about
        the centres of mass (kg m²; zero: point masses, as the paper);
    - `r{i}` centre-of-mass position as a fraction of the link length (the paper's
        0.5, 0.5, 0.667), so that the centres of mass move with the lengths; or
        `g{i}`, their distance from the proximal joint (m), to set them directly
        instead (not both for one link);
    - `N{i}` gear ratio, `Jm{i}` rotor inertia (kg m², motor side), `kt{i}` torque
        constant (N m/A), `R{i}` winding resistance (Ω);
    - the gait: `hip_height` (m), `clearance0`, `clearance1` (sole height above the
        ground at the start and the end of the swing, m), `foot_angle0`,
        `foot_angle1` (rad), `forward_offset` (mean horizontal position of the sole
        ahead of the hip, m), and the arrays `step_lengths` (m) and `durations` (s),
        whose grid is the scenarios.

    Scenario `(s, T)`: the sole moves from `forward_offset − s/2` to
    `forward_offset + s/2` in `T` seconds, between key states from inverse
    kinematics (knee forward, as in the paper's states). A key state out of reach
    makes the design infeasible: its value is NaN, which the optimiser rejects.
    """

    defaults: dict[str, Array]

    def __init__(
        self,
        step_lengths=(0.1, 0.2, 0.3),
        durations=(0.4, 0.6, 0.8),
        *,
        hip_height: float = 0.48,
        clearance=(0.03, 0.05),
        foot_angle=(0.0, 0.0),
        forward_offset: float = 0.0,
        motor: MotorModel | None = None,
    ):
        motor = MotorModel() if motor is None else motor
        f = jnp.result_type(float)

        def per_joint(prefix, values):
            values = jnp.broadcast_to(jnp.asarray(values, f), (3,))
            return {f"{prefix}{i + 1}": values[i] for i in range(3)}

        self.defaults = {
            **per_joint("l", SWING_LEG_LENGTHS),
            **per_joint("g", SWING_LEG_COM_OFFSETS),
            **per_joint("r", _PAPER_COM_RATIOS),
            **per_joint("m", SWING_LEG_MASSES),
            **per_joint("I", 0.0),
            **per_joint("N", motor.gear_ratio),
            **per_joint("Jm", motor.rotor_inertia),
            **per_joint("kt", motor.torque_constant),
            **per_joint("R", motor.resistance),
            "efficiency": jnp.broadcast_to(jnp.asarray(motor.efficiency, f), (3,)),
            "hip_height": jnp.asarray(hip_height, f),
            "clearance0": jnp.asarray(clearance[0], f),
            "clearance1": jnp.asarray(clearance[1], f),
            "foot_angle0": jnp.asarray(foot_angle[0], f),
            "foot_angle1": jnp.asarray(foot_angle[1], f),
            "forward_offset": jnp.asarray(forward_offset, f),
            "step_lengths": jnp.atleast_1d(jnp.asarray(step_lengths, f)),
            "durations": jnp.atleast_1d(jnp.asarray(durations, f)),
        }

    @property
    def variables(self) -> tuple[str, ...]:
        return tuple(k for k in self.defaults if k != "efficiency")

    def model(self, params=None):
        """The leg with its motors attached, for design variables `params`."""
        p = _merge("SwingLegDesign", self.defaults, params)
        params = {} if params is None else params
        both = [i for i in (1, 2, 3) if f"g{i}" in params and f"r{i}" in params]
        if both:
            raise ValueError(
                f"SwingLegDesign: give the centre of mass of link {both[0]} as "
                f"`g{both[0]}` or as `r{both[0]}`, not both."
            )

        def vec(prefix):
            return jnp.stack([p[f"{prefix}{i}"] for i in (1, 2, 3)])

        lengths = vec("l")
        com = jnp.stack(
            [p[f"g{i}"] if f"g{i}" in params else p[f"r{i}"] * p[f"l{i}"] for i in (1, 2, 3)]
        )
        chain = PlanarChain(lengths, com, vec("m"), vec("I"), joint_names=("hip", "knee", "ankle"))
        motor = MotorModel(
            torque_constant=vec("kt"),
            gear_ratio=vec("N"),
            resistance=vec("R"),
            efficiency=p["efficiency"],
            rotor_inertia=vec("Jm"),
        )
        return with_motors(chain, motor)

    def describe_scenario(self, i: int, params=None) -> str:
        """Scenario `i` in words (for error messages)."""
        p = _merge("SwingLegDesign", self.defaults, params)
        s, t = jnp.meshgrid(p["step_lengths"], p["durations"], indexing="ij")
        return f"step length {float(s.ravel()[i]):g} m, duration {float(t.ravel()[i]):g} s"

    def __call__(self, params=None):
        p = _merge("SwingLegDesign", self.defaults, params)
        model = self.model(params)
        chain = model.model
        s, t = jnp.meshgrid(p["step_lengths"], p["durations"], indexing="ij")
        s, t = s.ravel(), t.ravel()

        def state(forward, k):
            return swing_foot_state(
                chain,
                p["hip_height"],
                p[f"clearance{k}"],
                p["forward_offset"] + forward,
                p[f"foot_angle{k}"],
                check=False,
            )

        qa = jax.vmap(lambda x: state(-x / 2, 0))(s)
        qb = jax.vmap(lambda x: state(x / 2, 1))(s)
        return model, Scenarios(qa, qb, t)


class LIPMStepDesign(eqx.Module):
    """One full step of the paper's LIPM walking cycle (its segment 2→3) at a walking speed.

    The centre of mass moves at height `com_height` from above the point
    `step_length/2` behind the stance foot to `step_length/2` ahead of it, at
    `speed` m/s (so the duration is `step_length / speed`); the key states are the
    leg angle and length there (paper §3.4: critical points 2 and 3 are
    `(∓θ, h)`). Each scenario's effort is divided by the step length: an effort
    per metre walked. The geodesic of the LIPM metric is this straight line.

    **Variables:** `com_height` (m), `step_length` (m), `mass` (kg), `speed`
    (m/s, one per scenario: the scenarios are walking speeds).

    `max_leg_length` (m) is the leg's reach: a key state with a longer leg is out of
    reach (the design is infeasible, value NaN).
    """

    defaults: dict[str, Array]
    max_leg_length: float = eqx.field(static=True)

    def __init__(
        self,
        speeds=(1.0,),
        *,
        com_height: float = 0.8 * 0.8660254037844386,
        step_length: float = 0.8,
        mass: float = 1.0,
        gravity: float = GRAVITY,
        max_leg_length: float = 1.0,
    ):
        f = jnp.result_type(float)
        self.defaults = {
            "com_height": jnp.asarray(com_height, f),
            "step_length": jnp.asarray(step_length, f),
            "mass": jnp.asarray(mass, f),
            "gravity": jnp.asarray(gravity, f),
            "speed": jnp.atleast_1d(jnp.asarray(speeds, f)),
        }
        self.max_leg_length = float(max_leg_length)

    @property
    def variables(self) -> tuple[str, ...]:
        return tuple(self.defaults)

    def describe_scenario(self, i: int, params=None) -> str:
        """Scenario `i` in words (for error messages)."""
        p = _merge("LIPMStepDesign", self.defaults, params)
        return f"speed {float(p['speed'][i]):g} m/s"

    def model(self, params=None) -> LIPM2D:
        p = _merge("LIPMStepDesign", self.defaults, params)
        return LIPM2D(mass=p["mass"], gravity=p["gravity"])

    def __call__(self, params=None):
        p = _merge("LIPMStepDesign", self.defaults, params)
        model = LIPM2D(mass=p["mass"], gravity=p["gravity"])
        z, half = p["com_height"], p["step_length"] / 2
        theta = jnp.arctan2(half, z)
        h = jnp.hypot(half, z)
        h = jnp.where(h <= self.max_leg_length, h, jnp.nan)
        qa = jnp.stack([-theta, h])
        qb = jnp.stack([theta, h])
        n = p["speed"].shape[0]
        qa, qb = jnp.broadcast_to(qa, (n, 2)), jnp.broadcast_to(qb, (n, 2))
        duration = p["step_length"] / p["speed"]
        return model, Scenarios(qa, qb, duration, per=p["step_length"])


# -- a URDF leg: gear ratios, rotor inertias and link masses of a real robot ------------

#: Inverse-kinematics starts per preset: knee bent forward, hip and ankle pitch
#: sharing the bend (the branch of a walking leg).
_IK_STARTS = {
    "g1-left-leg": (-0.3, 0.0, 0.0, 0.6, -0.3, 0.0),
    "talos-left-leg": (0.0, 0.0, -0.3, 0.6, -0.3, 0.0),
}


def _leg_motor(robot: str, n: int) -> dict[str, Array]:
    """Per-joint motor defaults: the G1's own motors, or `MotorModel()` on every joint."""
    f = jnp.result_type(float)
    base = MotorModel()
    if robot.startswith("g1-") and n == len(G1_LEG_MOTORS):
        jm, ratio = zip(*(G1_MOTORS[m] for m in G1_LEG_MOTORS))
    else:
        jm, ratio = (base.rotor_inertia,) * n, (base.gear_ratio,) * n
    return {
        "N": jnp.asarray(ratio, f),
        "Jm": jnp.asarray(jm, f),
        "kt": jnp.full((n,), base.torque_constant, f),
        "R": jnp.full((n,), base.resistance, f),
    }


class URDFLegDesign(eqx.Module):
    """A URDF robot's leg (default: the Unitree G1's left leg) with a motor behind every
    joint, over a grid of swings: its gear ratios, rotor inertias and link masses.

    Call it on a dict of design variables for `(model, scenarios)`, as
    [`gait_effort`][] wants.

    **Variables** (`i = 1 … n` in the model's joint order; for the G1 leg: hip pitch,
    hip roll, hip yaw, knee, ankle pitch, ankle roll):

    - `N{i}` gear ratio, `Jm{i}` rotor inertia (kg m², motor side), `kt{i}` torque
        constant (N m/A), `R{i}` winding resistance (Ω). Defaults for the G1: its own
        motors (`G1_MOTORS`, `G1_LEG_MOTORS`: 14.3:1 and 22.5:1 at the hip and knee,
        16:1 at the ankle); elsewhere `MotorModel()`. The torque constant and the
        resistance default to `MotorModel()`'s (Unitree does not publish them): they
        scale the copper loss of every design alike and do not move the optimum of
        the other variables.
    - `s{i}` link-mass scaling: body `i`'s mass and rotational inertia times `s{i}`
        (its centre of mass stays), default 1.

    **Scenarios**: the grid `step_lengths × step_heights × durations`. In scenario
    `(s, h, T)` the foot frame moves, level, from `forward_offset − s/2` to
    `forward_offset + s/2` (m, along the base's x axis from its straight-leg
    position) in `T` seconds, starting `crouch + clearance[0]` above its straight-leg
    height and ending `crouch + clearance[1] + h` above it (a step up by `h`),
    `lateral[0]` and `lateral[1]` (m) outwards along y, turned by `turn[0]` and
    `turn[1]` (rad) about the vertical (a turning step moves the hip yaw). The key
    states come from the leg's foot-pose inverse kinematics, once, when the study is
    built (they do not depend on the design variables); a key state out of reach
    raises a `ValueError` naming the scenario.
    """

    leg: Any
    defaults: dict[str, Array]
    qa: Array
    qb: Array
    duration: Array
    grid: tuple[tuple[float, float, float], ...] = eqx.field(static=True)

    def __init__(
        self,
        robot: str = "g1-left-leg",
        step_lengths=(0.1, 0.2, 0.3, 0.4),
        step_heights=(0.0, 0.02, 0.04, 0.06),
        durations=(0.3, 0.4, 0.5, 0.6),
        *,
        crouch: float = 0.04,
        clearance=(0.02, 0.02),
        forward_offset: float = 0.0,
        lateral=(0.0, 0.02),
        turn=(0.0, 0.1),
        ik_start=None,
    ):
        if robot not in ROBOT_PRESETS or ROBOT_PRESETS[robot].foot is None:
            legs = [k for k, v in ROBOT_PRESETS.items() if v.foot is not None]
            raise ValueError(
                f"URDFLegDesign: robot must be a preset with one foot ({', '.join(legs)}); "
                f"got {robot!r}."
            )
        f = jnp.result_type(float)
        leg = robot_preset(robot)
        n = leg.n_joints
        motor = _leg_motor(robot, n)
        self.leg = leg
        self.defaults = {
            **{f"{k}{i + 1}": motor[k][i] for k in ("N", "Jm", "kt", "R") for i in range(n)},
            **{f"s{i + 1}": jnp.ones((), f) for i in range(n)},
        }
        grid = [
            (float(s), float(h), float(t))
            for s in step_lengths
            for h in step_heights
            for t in durations
        ]
        if not grid:
            raise ValueError("URDFLegDesign: the scenario grid is empty.")
        if any(t <= 0 for _, _, t in grid):
            raise ValueError("URDFLegDesign: every duration must be positive.")
        start = _IK_STARTS.get(robot) if ik_start is None else ik_start
        gait = _SwingGait(crouch, clearance, forward_offset, lateral, turn)
        qa, qb = _leg_key_states(leg, ROBOT_PRESETS[robot].foot, grid, gait, start)
        self.grid = tuple(grid)
        self.qa, self.qb = qa, qb
        self.duration = jnp.asarray([t for _, _, t in grid], f)

    @property
    def variables(self) -> tuple[str, ...]:
        return tuple(self.defaults)

    def describe_scenario(self, i: int, params=None) -> str:
        """Scenario `i` in words (for error messages)."""
        del params  # the grid does not depend on the design
        s, h, t = self.grid[i]
        return f"step length {s:g} m, step height {h:g} m, duration {t:g} s"

    def model(self, params=None):
        """The leg with its link masses scaled and its motors attached."""
        p = _merge("URDFLegDesign", self.defaults, params)
        n = self.leg.n_joints

        def vec(prefix):
            return jnp.stack([p[f"{prefix}{i + 1}"] for i in range(n)])

        s = vec("s")
        leg = eqx.tree_at(
            lambda m: (m.masses, m.inertias),
            self.leg,
            (self.leg.masses * s, self.leg.inertias * s[:, None, None]),
        )
        motor = MotorModel(
            torque_constant=vec("kt"),
            gear_ratio=vec("N"),
            resistance=vec("R"),
            rotor_inertia=vec("Jm"),
        )
        return with_motors(leg, motor)

    def __call__(self, params=None):
        return self.model(params), Scenarios(self.qa, self.qb, self.duration)


class _SwingGait(NamedTuple):
    """Where the foot starts and ends, relative to its straight-leg pose (see
    [`URDFLegDesign`][]): each pair is (start, end)."""

    crouch: float
    clearance: tuple[float, float]
    forward_offset: float
    lateral: tuple[float, float]
    turn: tuple[float, float]


def _pair(name, x) -> tuple[float, float]:
    x = tuple(float(v) for v in x)
    if len(x) != 2:
        raise ValueError(f"URDFLegDesign: {name} must be (start, end), got {x!r}.")
    return x


def _foot_ik(leg, foot, targets, rotation, start):
    """Joint values putting `foot` at each of `targets` `(B, 3)` with `rotation` (NaN
    where out of reach)."""
    return jax.vmap(lambda x: leg.inverse_kinematics(foot, x, rotation, q0=start, check=False))(
        targets
    )


def _leg_key_states(leg, foot, grid, gait: _SwingGait, start):
    """Start and end configurations of every scenario by foot-pose inverse kinematics,
    with a `ValueError` naming the first scenario out of reach."""
    f = jnp.result_type(float)
    rot0, p0 = leg.frame_pose(jnp.zeros(leg.n_joints, f), foot)
    side = 1.0 if float(p0[1]) >= 0 else -1.0  # outwards: away from the base's x-z plane
    g = jnp.asarray(grid, f)
    clearance = _pair("clearance", gait.clearance)
    lateral = _pair("lateral", gait.lateral)
    turn = _pair("turn", gait.turn)
    ends = []
    for k, sign in ((0, -1.0), (1, 1.0)):
        dx = gait.forward_offset + sign * g[:, 0] / 2
        dz = gait.crouch + clearance[k] + (g[:, 1] if k == 1 else jnp.zeros_like(dx))
        dy = jnp.full_like(dx, side * lateral[k])
        target = p0 + jnp.stack([dx, dy, dz], axis=1)
        rot = rpy_matrix(jnp.asarray([0.0, 0.0, side * turn[k]], f)) @ rot0
        ends.append(_foot_ik(leg, foot, target, rot, start))
    bad = ~(jnp.all(jnp.isfinite(ends[0]), 1) & jnp.all(jnp.isfinite(ends[1]), 1))
    if bool(jnp.any(bad)):
        i = int(jnp.argmax(bad))
        s, h, t = grid[i]
        raise ValueError(
            f"URDFLegDesign: {int(bad.sum())} scenario(s) have a key state out of the leg's "
            f"reach or joint limits; the first is step length {s:g} m, step height {h:g} m "
            f"(duration {t:g} s). Use shorter steps, lower steps, or less crouch."
        )
    return ends[0], ends[1]
