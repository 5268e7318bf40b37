"""Motors behind gearboxes: currents and copper loss, and the rotor inertia they add.

Convention (documented in `MotorModel` and docs/DESIGN.md): joint `i` is driven by a
motor of rotor inertia `J_m,i` (kg m², about its own axis) through a gearbox of ratio
`N_i` (motor turns per joint turn). The rotor spins at `N_i q̇_i`, so its kinetic
energy `½ N_i² J_m,i q̇_i²` adds the *reflected inertia* `N_i² J_m,i` to the diagonal
of the joint-space mass matrix. This is the usual reduced model of geared robots
(Spong 1987): the rotor's own gyroscopic coupling with the rotation of the link it
sits on, of order `N J_m` rather than `N² J_m`, is neglected. The joint torque `τ`
that a model with motors attached needs (its inverse dynamics) therefore already
contains the torque that accelerates the rotors, and the motor current is
`i = τ / (k_t N η)`.
"""

import equinox as eqx
import jax.numpy as jnp

from .._custom_types import Array, Config, Scalar
from .._geometry.metric import Metric
from ._base import AbstractRobotModel, as_metric


class MotorModel(eqx.Module):
    """A DC motor behind a gearbox at every joint: `i = τ / (k_t · N · η)`, loss `R i²`.

    The paper reports motor currents without stating its motors. The defaults are
    illustrative, of the class used in adult-size humanoids, and are not the
    RoboErectus's: a Maxon RE 40 (24 V) brushed motor, torque constant
    `k_t = 0.0302 N m/A`, terminal resistance `R = 0.299 Ω`, rotor inertia
    `J_m = 1.42e-5 kg m²` (142 g cm²), behind a 100:1 gearbox of efficiency `η = 1`
    (ideal). Currents scale as `1/(k_t N η)`, so comparisons between trajectories do
    not depend on these numbers; absolute currents do.

    **Arguments:** `torque_constant` (N m/A), `gear_ratio` (–), `resistance` (Ω),
    `efficiency` (0–1], `rotor_inertia` (kg m², motor side); scalars or one per
    joint, all differentiable (design studies size gearboxes through them).

    The rotor inertia enters the dynamics only when the motors are attached to a
    model with [`gaitgeo.models.with_motors`][]: its reflected inertia `N² J_m` is
    added to the diagonal of `M(q)`, and so to the metric and its geodesics. Used
    only as the `motor=` argument of [`gaitgeo.effort`][], a motor model converts
    torques to currents and `rotor_inertia` is not used.
    """

    torque_constant: float | Array = 0.0302
    gear_ratio: float | Array = 100.0
    resistance: float | Array = 0.299
    efficiency: float | Array = 1.0
    rotor_inertia: float | Array = 1.42e-5

    def current(self, torque: Array) -> Array:
        """Motor current (A) for a joint torque (N m)."""
        return torque / (self.torque_constant * self.gear_ratio * self.efficiency)

    def reflected_inertia(self, n: int) -> Array:
        """`N² J_m` per joint (kg m², joint side), shape `(n,)`."""
        n2j = jnp.asarray(self.gear_ratio) ** 2 * jnp.asarray(self.rotor_inertia)
        if n2j.ndim > 1 or (n2j.ndim == 1 and n2j.shape[0] not in (1, n)):
            raise ValueError(
                f"MotorModel: gear_ratio and rotor_inertia must be scalars or have one "
                f"value per joint ({n}); got shape {n2j.shape}."
            )
        return jnp.broadcast_to(n2j, (n,))


def _armature_metric(q, params):
    inner, armature = params
    return inner(q) + jnp.diag(armature.astype(q.dtype))


def _armature_domain(q, params):
    inner, _ = params
    return inner.domain(q, inner.params)


def _armature_coriolis(q, v, params):
    inner, _ = params  # a constant armature adds no Coriolis terms
    return inner.coriolis(q, v, inner.params)


def _armature_acceleration(q, v, params, armature):
    inner, own = params
    total = own if armature is None else own + armature
    return inner.acceleration(q, v, inner.params, total.astype(q.dtype))


class ActuatedModel(AbstractRobotModel):
    """A robot model with a motor behind every joint (see [`with_motors`][]).

    Behaves like the model it wraps (`joint_names`, `potential_energy`, limits,
    kinematics through `.model`), with the rotors' reflected inertia `N² J_m` on the
    diagonal of its mass matrix (so its inverse dynamics include the torque that
    accelerates the rotors), and carries the motors, which [`gaitgeo.effort`][] uses
    for the currents and the copper loss.
    """

    model: AbstractRobotModel
    motor: MotorModel

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.model.joint_names

    @property
    def joint_units(self) -> tuple[str, ...]:
        return self.model.joint_units

    @property
    def position_limits(self):
        return self.model.position_limits

    @property
    def velocity_limits(self) -> Array:
        return self.model.velocity_limits

    @property
    def effort_limits(self) -> Array:
        return self.model.effort_limits

    @property
    def metric(self) -> Metric:
        inner = as_metric(self.model)
        armature = self.motor.reflected_inertia(self.n_joints)
        return Metric(
            _armature_metric,
            (inner, armature),
            domain=None if inner.domain is None else _armature_domain,
            limits=inner.limits,
            coriolis=None if inner.coriolis is None else _armature_coriolis,
            acceleration=None if inner.acceleration is None else _armature_acceleration,
        )

    def mass_matrix(self, q: Config) -> Array:
        """`M(q) + diag(N² J_m)` (kg m²)."""
        return self.metric(q)

    def potential_energy(self, q: Config) -> Scalar:
        return self.model.potential_energy(q)


def with_motors(model, motor: MotorModel | None = None) -> ActuatedModel:
    """Attach a motor and gearbox to every joint of `model`.

    The result's mass matrix is `M(q) + diag(N_i² J_m,i)`: the rotor of joint `i`
    turns at `N_i q̇_i`. Its geodesics, torques and currents all account for the
    rotors; `effort(with_motors(leg, motor), ...)` uses `motor` for the currents.
    `gear_ratio` and `rotor_inertia` are differentiable design variables.
    """
    if isinstance(model, ActuatedModel):
        raise ValueError("This model already has motors attached; attach them once.")
    if not isinstance(model, AbstractRobotModel):
        raise TypeError(
            f"with_motors needs a robot model (gaitgeo.AbstractRobotModel), got "
            f"{type(model).__name__}."
        )
    motor = MotorModel() if motor is None else motor
    motor.reflected_inertia(len(model.joint_names))  # shape check, with a clear error
    return ActuatedModel(model, motor)
