"""Effort measures of a motion under a model's dynamics: torques by inverse dynamics,
their rates, currents, energy, and the integrals of every measure (`effort`)."""

import equinox as eqx
import jax
import jax.numpy as jnp

from .._custom_types import Array, Scalar
from .._trace import count_trace
from ..models._base import AbstractRobotModel, as_metric, inverse_dynamics
from ..models._motor import ActuatedModel, MotorModel
from .trajectory import AbstractTrajectory, TrajectorySamples

#: Names, units and descriptions of the scalar measures in an [`Effort`][] (table order).
MEASURES = {
    "kinetic_energy_mean": ("J", "mean kinetic energy T = ½ q̇ᵀMq̇"),
    "kinetic_energy_variation": ("J", "max − min of T over the motion (0 for a geodesic)"),
    "velocity_action": ("J s", "∫ q̇ᵀ M q̇ dt (= 2∫T dt; the geodesic minimises it)"),
    "torque_sq_inertial": ("N² m² s", "∫ τᵀτ dt, inertial torques only (no gravity)"),
    "torque_sq": ("N² m² s", "∫ τᵀτ dt with gravity (∝ copper loss, current²)"),
    "work_inertial": ("J", "∫ Σ|τᵢ q̇ᵢ| dt, inertial torques only"),
    "work": ("J", "∫ Σ|τᵢ q̇ᵢ| dt with gravity (mechanical work, no regeneration)"),
    "peak_torque_inertial": ("N m", "max |τᵢ|, inertial torques only"),
    "peak_torque": ("N m", "max |τᵢ| with gravity"),
    "torque_rate_sq_inertial": ("N² m² / s", "∫ |τ̇|² dt, inertial torques (smoothness)"),
    "torque_rate_sq": ("N² m² / s", "∫ |τ̇|² dt with gravity (smoothness of the currents)"),
    "peak_current": ("A", "max |iᵢ| with gravity, through the motor model"),
    "copper_loss": ("J", "∫ Σ R iᵢ² dt with gravity, through the motor model"),
}


class Effort(eqx.Module):
    """Effort measures of one trajectory (see `gaitgeo.MEASURES` for units).

    Scalars are the fields named in `MEASURES`; the time series are `t` (s),
    `kinetic_energy` (J), `torque` and `torque_inertial` (N m, shape `(samples, n)`),
    `torque_rate` (N m/s) and `current` (A).

    Against the model's joint limits ([`gaitgeo.AbstractRobotModel`][]: a URDF's
    `<limit effort velocity lower upper>`): `peak_velocity` and `peak_torque_joint`
    are the per-joint maxima of `|q̇_i|` and `|τ_i|` (with gravity), `velocity_ratio`
    and `torque_ratio` those maxima over the limits (0 for an unlimited joint), and
    `within_position_limits` whether every sample stays within the position limits.
    [`limit_violations`][] lists what is exceeded.
    """

    t: Array
    kinetic_energy: Array
    torque: Array
    torque_inertial: Array
    torque_rate: Array
    current: Array
    kinetic_energy_mean: Scalar
    kinetic_energy_variation: Scalar
    velocity_action: Scalar
    torque_sq_inertial: Scalar
    torque_sq: Scalar
    work_inertial: Scalar
    work: Scalar
    peak_torque_inertial: Scalar
    peak_torque: Scalar
    torque_rate_sq_inertial: Scalar
    torque_rate_sq: Scalar
    peak_current: Scalar
    copper_loss: Scalar
    peak_velocity: Array
    peak_torque_joint: Array
    velocity_ratio: Array
    torque_ratio: Array
    within_position_limits: Array

    @property
    def within_limits(self) -> Array:
        """True where the motion respects every position, velocity and effort limit."""
        return (
            self.within_position_limits
            & jnp.all(self.velocity_ratio <= 1)
            & jnp.all(self.torque_ratio <= 1)
        )

    def limit_violations(self, joint_names=None) -> list[str]:
        """Plain-text lines, one per exceeded limit (empty when none is), e.g.
        `"knee: peak torque 212.0 N m is 1.51x its effort limit"`."""
        n = self.velocity_ratio.shape[-1]
        names = joint_names or [f"q{i + 1}" for i in range(n)]
        lines = []
        if not bool(self.within_position_limits):
            lines.append("the motion leaves the joint position limits")
        for i, name in enumerate(names):
            for what, peak, ratio, unit in (
                ("speed", self.peak_velocity, self.velocity_ratio, "/s"),
                ("torque", self.peak_torque_joint, self.torque_ratio, ""),
            ):
                if float(ratio[i]) > 1:
                    limit = "velocity" if what == "speed" else "effort"
                    lines.append(
                        f"{name}: peak {what} {float(peak[i]):.4g}{unit} is "
                        f"{float(ratio[i]):.3g}x its {limit} limit"
                    )
        return lines

    def measures(self) -> dict[str, float]:
        """The scalar measures as a plain `{name: float}` dict, in table order."""
        return {name: float(getattr(self, name)) for name in MEASURES}


def integrate(t: Array, f: Array) -> Array:
    """`∫ f dt` over samples at equally spaced `t` (axis 0): Simpson's rule for an odd
    number of samples, the trapezoidal rule otherwise."""
    n = t.shape[0]
    h = (t[-1] - t[0]) / (n - 1)
    if n % 2 == 1 and n >= 3:
        w = jnp.ones(n, f.dtype).at[1:-1:2].set(4.0).at[2:-1:2].set(2.0) * (h / 3)
    else:
        w = jnp.full(n, h, f.dtype).at[0].set(h / 2).at[-1].set(h / 2)
    return jnp.tensordot(w, f, axes=(0, 0))


def mechanical_work(t: Array, torque: Array, qd: Array) -> Scalar:
    """`∫ Σ |τᵢ q̇ᵢ| dt` (no regeneration) over samples at equally spaced `t`, from the
    torques and velocities there `(samples, n)`."""
    return integrate(t, jnp.sum(jnp.abs(torque * qd), axis=-1))


def effort(
    model,
    trajectory: AbstractTrajectory | TrajectorySamples,
    *,
    samples: int = 401,
    motor: MotorModel | None = None,
) -> Effort:
    """Every effort measure of a trajectory, under the model's dynamics.

    **Arguments:**

    - `model`: a robot model ([`gaitgeo.AbstractRobotModel`][], e.g.
        [`gaitgeo.models.swing_leg`][] or a URDF robot); a bare metric counts as a
        model without gravity or limits.
    - `trajectory`: a trajectory ([`gaitgeo.GeodesicTrajectory`][],
        [`gaitgeo.CubicSpline`][], [`gaitgeo.MinimumJerk`][]) or its samples.
    - `samples`: number of equally spaced samples (odd: integrals by Simpson's rule).
    - `motor`: a [`gaitgeo.MotorModel`][] for the currents. By default, the motors of
        a model built by [`gaitgeo.models.with_motors`][], otherwise `MotorModel()`.

    Torques come from [`gaitgeo.inverse_dynamics`][] (autodiff of the Lagrangian);
    torque rates `τ̇` are exact, by one more JVP along `(q̇, q̈, q⃛)`. The joint
    limits of the model are checked: see `Effort.limit_violations()`.

    A trajectory is sampled first, in its own small program, so that the measures,
    the costly part (inverse dynamics and its rate), compile once per model and
    number of samples, whatever the kind of trajectory: the five planners of
    [`gaitgeo.paper.swing_leg_comparison`][] share one program.
    """
    if motor is None:
        motor = model.motor if isinstance(model, ActuatedModel) else MotorModel()
    if isinstance(trajectory, AbstractTrajectory):
        trajectory = trajectory.sample(samples)
    return compiled_effort(model, trajectory, samples, motor)


@eqx.filter_jit
def compiled_effort(model, trajectory, samples, motor) -> Effort:
    """The compiled body of [`effort`][]: one trace per (model, trajectory type, shapes);
    [`effort`][] passes samples, so one per (model, shapes).

    The interface for callers that compile their own program around it (the design
    objectives): `motor` is given, not defaulted."""
    count_trace("effort")
    if isinstance(trajectory, AbstractTrajectory):
        trajectory = trajectory.sample(samples)
    tr = trajectory
    metric = as_metric(model)
    robot = isinstance(model, AbstractRobotModel)
    potential = model.potential_energy if robot else None

    def per_sample(q, qd, qdd, qddd):
        # Inertial torques M q̈ + C q̇ and their rate, by one JVP of the inverse
        # dynamics; gravity G(q) and Ġ = (∂G/∂q) q̇ are added, not recomputed.
        inertial, rate_i = jax.jvp(
            lambda *x: inverse_dynamics(model, *x, gravity=False), (q, qd, qdd), (qd, qdd, qddd)
        )
        if potential is None:
            grav, grav_rate = jnp.zeros_like(q), jnp.zeros_like(q)
        else:
            grav, grav_rate = jax.jvp(jax.grad(potential), (q,), (qd,))
        ke = metric.kinetic_energy(q, qd)
        return ke, inertial + grav, rate_i + grav_rate, inertial, rate_i

    ke, torque, rate, inertial, rate_i = jax.vmap(per_sample)(tr.q, tr.qd, tr.qdd, tr.qddd)
    current = motor.current(torque)
    t = tr.t

    n = tr.q.shape[-1]
    inf = jnp.full(n, jnp.inf, t.dtype)
    v_limit = model.velocity_limits.astype(t.dtype) if robot else inf
    tau_limit = model.effort_limits.astype(t.dtype) if robot else inf
    peak_v = jnp.max(jnp.abs(tr.qd), axis=0)
    peak_tau = jnp.max(jnp.abs(torque), axis=0)

    return Effort(
        t=t,
        kinetic_energy=ke,
        torque=torque,
        torque_inertial=inertial,
        torque_rate=rate,
        current=current,
        kinetic_energy_mean=integrate(t, ke) / (t[-1] - t[0]),
        kinetic_energy_variation=jnp.max(ke) - jnp.min(ke),
        velocity_action=integrate(t, 2 * ke),
        torque_sq_inertial=integrate(t, jnp.sum(inertial**2, axis=-1)),
        torque_sq=integrate(t, jnp.sum(torque**2, axis=-1)),
        work_inertial=mechanical_work(t, inertial, tr.qd),
        work=mechanical_work(t, torque, tr.qd),
        peak_torque_inertial=jnp.max(jnp.abs(inertial)),
        peak_torque=jnp.max(jnp.abs(torque)),
        torque_rate_sq_inertial=integrate(t, jnp.sum(rate_i**2, axis=-1)),
        torque_rate_sq=integrate(t, jnp.sum(rate**2, axis=-1)),
        peak_current=jnp.max(jnp.abs(current)),
        copper_loss=integrate(t, jnp.sum(motor.resistance * current**2, axis=-1)),
        peak_velocity=peak_v,
        peak_torque_joint=peak_tau,
        velocity_ratio=jnp.where(jnp.isfinite(v_limit), peak_v / v_limit, 0.0),
        torque_ratio=jnp.where(jnp.isfinite(tau_limit), peak_tau / tau_limit, 0.0),
        within_position_limits=jnp.all(jax.vmap(metric.within_limits)(tr.q)),
    )
