"""Ready-made design parametrisations: the paper's swing leg and the LIPM step."""

import equinox as eqx
import jax
import jax.numpy as jnp

from .._custom_types import Array
from .._motor import MotorModel, with_motors
from ..models.chain import (
    SWING_LEG_COM_OFFSETS,
    SWING_LEG_LENGTHS,
    SWING_LEG_MASSES,
    PlanarChain,
    swing_foot_state,
)
from ..models.lipm import GRAVITY, LIPM2D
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


class SwingLegDesign(eqx.Module):
    """The paper's 3-link swing leg with geared motors, over a grid of steps.

    Call it on a dict of design variables (any subset of [`variables`][]; the rest
    keep their defaults) for `(model, scenarios)`, as [`gait_effort`][] wants.

    **Variables** (defaults: the paper's leg, §4.1, and `MotorModel()`):

    - `lengths` (m, `(3,)`), `masses` (kg), `inertias` (kg m² about each link's
        centre of mass; zero: point masses, as the paper), `com_ratios` (centre of
        mass distance from the proximal joint as a fraction of the link length, so
        that the centres of mass move with the lengths; the paper's 0.5, 0.5, 0.667),
        or `com_offsets` (m) to set them directly instead (then they stay where they
        are when the lengths change);
    - `gear_ratio`, `rotor_inertia` (kg m²), `torque_constant` (N m/A),
        `resistance` (Ω): per joint, `(3,)`;
    - the gait: `hip_height` (m), `clearance` (sole height at the start and end of
        the swing, m, `(2,)`), `foot_angle` (rad, `(2,)`), `forward_offset` (mean
        horizontal position of the sole ahead of the hip, m), `step_lengths` (m) and
        `durations` (s), whose grid is the scenarios.

    Scenario `(s, T)`: the sole moves from `forward_offset − s/2` to
    `forward_offset + s/2` in `T` seconds, with the key states from inverse
    kinematics (knee forward, as in the paper's states); a key state out of reach
    makes the design infeasible (value NaN, rejected by the optimiser).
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

        def vec3(x):
            return jnp.broadcast_to(jnp.asarray(x, f), (3,))

        self.defaults = {
            "lengths": jnp.asarray(SWING_LEG_LENGTHS, f),
            "masses": jnp.asarray(SWING_LEG_MASSES, f),
            "inertias": jnp.zeros(3, f),
            "com_ratios": jnp.asarray(_PAPER_COM_RATIOS, f),
            "com_offsets": jnp.asarray(SWING_LEG_COM_OFFSETS, f),
            "gear_ratio": vec3(motor.gear_ratio),
            "rotor_inertia": vec3(motor.rotor_inertia),
            "torque_constant": vec3(motor.torque_constant),
            "resistance": vec3(motor.resistance),
            "efficiency": vec3(motor.efficiency),
            "hip_height": jnp.asarray(hip_height, f),
            "clearance": jnp.broadcast_to(jnp.asarray(clearance, f), (2,)),
            "foot_angle": jnp.broadcast_to(jnp.asarray(foot_angle, f), (2,)),
            "forward_offset": jnp.asarray(forward_offset, f),
            "step_lengths": jnp.atleast_1d(jnp.asarray(step_lengths, f)),
            "durations": jnp.atleast_1d(jnp.asarray(durations, f)),
        }

    @property
    def variables(self) -> tuple[str, ...]:
        return tuple(self.defaults)

    def model(self, params=None):
        """The leg with its motors attached, for design variables `params`."""
        p = _merge("SwingLegDesign", self.defaults, params)
        com = jnp.where(
            jnp.isnan(p["com_offsets"]), p["com_ratios"] * p["lengths"], p["com_offsets"]
        )
        chain = PlanarChain(
            p["lengths"], com, p["masses"], p["inertias"], joint_names=("hip", "knee", "ankle")
        )
        motor = MotorModel(
            torque_constant=p["torque_constant"],
            gear_ratio=p["gear_ratio"],
            resistance=p["resistance"],
            efficiency=p["efficiency"],
            rotor_inertia=p["rotor_inertia"],
        )
        return with_motors(chain, motor)

    def __call__(self, params=None):
        p = _merge("SwingLegDesign", self.defaults, params)
        model = self.model(params)
        chain = model.model
        s, t = jnp.meshgrid(p["step_lengths"], p["durations"], indexing="ij")
        s, t = s.ravel(), t.ravel()

        def state(forward, k):
            fwd = p["forward_offset"] + forward
            return swing_foot_state(
                chain, p["hip_height"], p["clearance"][k], fwd, p["foot_angle"][k], check=False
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
