"""`AbstractRobotModel`: the interface every robot model implements, and what every
caller needs from a model: [`as_metric`][] and the inverse-dynamics dispatch.

In the style of `diffrax.AbstractSolver`: an abstract equinox Module whose abstract
variables (`AbstractVar`) and methods a concrete model must supply, with the rest
derived from them once, here. gaitgeo's solvers, dynamics, effort measures, sweeps and
command line accept any subclass, and test `isinstance(model, AbstractRobotModel)`
rather than probing attributes.
"""

import abc
import functools
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp

from .._custom_types import Array, BoolScalar, Config, Matrix, Scalar, Velocity
from .._geometry.lagrangian import lagrangian_inverse_dynamics
from .._geometry.linalg import spd_solve
from .._geometry.metric import Metric
from .._trace import count_trace

GRAVITY = 9.80665  # m/s², standard gravity (also gaitgeo.models.GRAVITY)


#: An effort integrand `φ(τ, q̇)` of one instant (a `gaitgeo.optimal.AbstractCost`).
Integrand = Callable[[Array, Array], Scalar]


class TorqueDerivatives(eqx.Module):
    """The inverse dynamics at many states `x = (q, q̇, q̈)` and its first derivatives
    there (what Pinocchio's `computeRNEADerivatives` gives), and, where asked for, its
    second derivatives contracted with weights.

    - `torque`: `τ`, `(points, n)`.
    - `jacobian`: `∂τᵢ/∂x`, `(points, n, 3, n)` (the middle axis is `q, q̇, q̈`).
    - `curvature`: a function of weights `c` `(points, n)` giving `Σᵢ cᵢ ∇²τᵢ`,
      `(points, 3, n, 3, n)`, or `None`.
    """

    torque: Array
    jacobian: Array
    curvature: Callable[[Array], Array] | None = None


class IntegrandDerivatives(eqx.Module):
    """An integrand `φ(τ(x), q̇)` at many states `x = (q, q̇, q̈)`, with its gradient
    and Hessian in `x`: `value` `(points,)`, `gradient` `(points, 3, n)`, `hessian`
    `(points, 3, n, 3, n)`."""

    value: Array
    gradient: Array
    hessian: Array


def _value_grad_hessian(f, x):
    """`f(x)`, `∇f(x)` and `∇²f(x)` by forward over reverse, the value and gradient
    riding along as the primal."""

    def grad_twice(z):
        value, grad = jax.value_and_grad(f)(z)
        return grad, (value, grad)

    hess, (value, grad) = jax.jacfwd(grad_twice, has_aux=True)(x)
    return value, grad, hess


def autodiff_torque_derivatives(model, states: Array) -> TorqueDerivatives:
    """`τ` and `∂τ/∂x` at `states` `(points, 3, n)` by forward-mode autodiff of the
    model's `inverse_dynamics` (`3n` tangents), and `Σᵢ cᵢ ∇²τᵢ` by forward over
    reverse."""

    def torque(x):
        return model.inverse_dynamics(x[0], x[1], x[2])

    def one(x):
        jac, tau = jax.jacfwd(lambda x: (torque(x), torque(x)), has_aux=True)(x)
        return tau, jac

    def curvature(c):
        return jax.vmap(lambda x, ck: jax.hessian(lambda x: jnp.dot(ck, torque(x)))(x))(states, c)

    tau, jac = jax.vmap(one)(states)
    return TorqueDerivatives(tau, jac, curvature)


def through_integrand(
    integrand: Integrand, states: Array, torque: TorqueDerivatives, curvature: bool = True
) -> IntegrandDerivatives:
    """The chain rule from `τ`'s derivatives to `φ(τ, q̇)`'s: with `s = (τ, q̇)`,
    `∇φ = Sᵀ∇ₛφ` and `∇²φ = Sᵀ∇ₛ²φ S + Σᵢ (∂φ/∂τᵢ) ∇²τᵢ`, `S = ∂s/∂x`; the last term
    only with `curvature` (without it, for `φ = Σ aᵢτᵢ²`, the Gauss–Newton matrix
    `Jᵀ 2a J`). `φ`'s own derivatives in `s` (`2n` variables) by autodiff."""
    v = states[:, 1]

    def phi(s):
        return integrand(s[0], s[1])

    value, g, h = jax.vmap(functools.partial(_value_grad_hessian, phi))(
        jnp.stack([torque.torque, v], axis=1)
    )  # (P,), (P,2,n), (P,2,n,2,n)
    jac = torque.jacobian
    gradient = jnp.einsum("pi,pikj->pkj", g[:, 0], jac).at[:, 1].add(g[:, 1])
    # ∇ₛ²φ S, row by row: the τ rows (∂²φ/∂τ² J, with ∂²φ/∂τ∂q̇ in the q̇ columns) and the
    # q̇ rows; then Sᵀ of it, the q̇ rows added where S selects q̇.
    tau_rows = jnp.einsum("pil,plmo->pimo", h[:, 0, :, 0], jac).at[:, :, 1].add(h[:, 0, :, 1])
    v_rows = jnp.einsum("pil,plmo->pimo", h[:, 1, :, 0], jac).at[:, :, 1].add(h[:, 1, :, 1])
    hessian = jnp.einsum("pikj,pimo->pkjmo", jac, tau_rows).at[:, 1].add(v_rows)
    if curvature:
        if torque.curvature is None:
            raise ValueError(
                "through_integrand(..., curvature=True) needs the torques' curvature: "
                "a TorqueDerivatives with its `curvature` function."
            )
        hessian = hessian + torque.curvature(g[:, 0])
    return IntegrandDerivatives(value, gradient, hessian)


def _model_mass_matrix(q, model):
    return model.mass_matrix(q)


class AbstractRobotModel(eqx.Module):
    """A robot: configuration space, kinetic-energy metric, gravity and joint limits.

    Concrete models: [`gaitgeo.models.PlanarChain`][] (the paper's swing leg),
    [`gaitgeo.models.LIPM2D`][] (its inverted pendulum), [`gaitgeo.models.URDFModel`][]
    (any fixed-base URDF tree) and [`gaitgeo.models.ActuatedModel`][] (any of them
    with motors).

    **Subclasses supply:**

    - `joint_names`, `joint_units`: tuples of strings, as static fields
        (`eqx.field(static=True)`) or properties, so that they are not pytree leaves.
    - `mass_matrix(q)`: `M(q)`, `(n, n)`.
    - `potential_energy(q)`: `V(q)` in J (gravity).

    and may override `metric` (a cheaper closed form, a domain, limits, a
    model-supplied `C(q, q̇)q̇`), `inverse_dynamics`, and the limits, which default
    to none (±inf).

    **Derived here:** `n_joints`, `metric` (`M` with the position limits),
    `kinetic_energy`, `lagrangian`, `gravity_torques` (`∂V/∂q`), `inverse_dynamics`
    (autodiff of the Lagrangian), `coriolis_torques`, and the derivatives that
    `gaitgeo.optimal` needs, `torque_derivatives` and `integrand_derivatives` (by
    autodiff; a model with closed forms overrides them, as `PlanarChain` does).
    """

    joint_names: eqx.AbstractVar[tuple[str, ...]]
    joint_units: eqx.AbstractVar[tuple[str, ...]]

    def __check_init__(self):
        strings = [x for x in jax.tree.leaves(self) if isinstance(x, str)]
        if strings:
            raise TypeError(
                f"{type(self).__name__} has strings among its pytree leaves ({strings[:3]}): "
                "declare joint_names and joint_units as static fields, "
                "`joint_names: tuple[str, ...] = eqx.field(static=True)`, or as properties."
            )

    @abc.abstractmethod
    def mass_matrix(self, q: Config) -> Matrix:
        """`M(q)`, the mass matrix (the kinetic-energy metric), shape `(n, n)`."""

    @abc.abstractmethod
    def potential_energy(self, q: Config) -> Scalar:
        """`V(q)`, the gravitational potential energy (J)."""

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    # -- limits (none by default) ---------------------------------------------------
    @property
    def position_limits(self) -> tuple[Array, Array] | None:
        """`(lower, upper)` joint position limits (rad or m), or `None` for none."""
        return None

    @property
    def velocity_limits(self) -> Array:
        """Joint speed limits `|q̇_i| ≤ v_i` (rad/s or m/s); inf where none."""
        return jnp.full(self.n_joints, jnp.inf)

    @property
    def effort_limits(self) -> Array:
        """Joint effort limits `|τ_i| ≤ τ_i` (N m or N); inf where none."""
        return jnp.full(self.n_joints, jnp.inf)

    # -- derived ----------------------------------------------------------------------
    @property
    def metric(self) -> Metric:
        """The kinetic-energy metric `M(q)`, with the model's position limits."""
        return Metric(_model_mass_matrix, self, limits=self.position_limits)

    def within_limits(self, q: Config) -> BoolScalar:
        """True where `q` is within the position limits (always, without limits)."""
        return self.metric.within_limits(q)

    def kinetic_energy(self, q: Config, qd: Velocity) -> Scalar:
        """`T = ½ q̇ᵀ M(q) q̇` (J)."""
        return self.metric.kinetic_energy(q, qd)

    def lagrangian(self, q: Config, qd: Velocity) -> Scalar:
        """`L = T − V` (J)."""
        return self.kinetic_energy(q, qd) - self.potential_energy(q)

    def gravity_torques(self, q: Config) -> Array:
        """`G(q) = ∂V/∂q`: the joint torques (or forces) that hold the robot still at `q`."""
        return jax.grad(self.potential_energy)(q)

    def inverse_dynamics(
        self, q: Config, qd: Velocity, qdd: Velocity, *, gravity: bool = True
    ) -> Array:
        """Joint torques `τ = M(q)q̈ + C(q, q̇)q̇ + G(q)`; with `gravity=False` the
        inertial part alone. By autodiff of the Lagrangian (see
        [`gaitgeo.inverse_dynamics`][]), or as `M q̈ + C q̇ + G` where the metric
        carries the model's own `coriolis`."""
        metric = self.metric
        if metric.coriolis is None:
            return lagrangian_inverse_dynamics(metric, self.potential_energy, q, qd, qdd, gravity)
        # The model's own C(q, q̇)q̇ (a Newton–Euler recursion): M q̈ + C q̇ (+ G).
        tau = metric(q) @ qdd + metric.coriolis(q, qd, metric.params)
        return tau + self.gravity_torques(q) if gravity else tau

    def torque_derivatives(self, states: Array) -> TorqueDerivatives:
        """The inverse dynamics and its derivatives at `states` `(points, 3, n)` of
        `(q, q̇, q̈)` ([`TorqueDerivatives`][gaitgeo.models.TorqueDerivatives]): by
        autodiff here; models with closed forms override it."""
        return autodiff_torque_derivatives(self, states)

    def integrand_derivatives(
        self, states: Array, integrand: Integrand, *, curvature: bool = True
    ) -> IntegrandDerivatives:
        """An effort integrand `φ(τ, q̇)` at `states` `(points, 3, n)` of `(q, q̇, q̈)`,
        with its gradient and Hessian there: a least-effort Newton step's per-point
        terms (`gaitgeo.optimal.minimum_effort`). `curvature=False` leaves out
        `Σᵢ (∂φ/∂τᵢ) ∇²τᵢ` (the Gauss–Newton matrix for a torque-squared `φ`).

        Here by forward over reverse through `inverse_dynamics` (one autodiff program
        for the whole Hessian); a model whose `torque_derivatives` is a closed form
        overrides it with [`through_integrand`][gaitgeo.models.through_integrand] on
        them."""
        if not curvature:
            return through_integrand(integrand, states, self.torque_derivatives(states), False)

        def cost(x):
            return integrand(self.inverse_dynamics(x[0], x[1], x[2]), x[1])

        return IntegrandDerivatives(*jax.vmap(functools.partial(_value_grad_hessian, cost))(states))

    def coriolis_torques(self, q: Config, qd: Velocity) -> Array:
        """`C(q, q̇) q̇`, the Coriolis and centrifugal torques."""
        return self.inverse_dynamics(q, qd, jnp.zeros_like(qd), gravity=False)

    def forward_dynamics(
        self, q: Config, qd: Velocity, tau: Array | None = None, *, gravity: bool = True
    ) -> Array:
        """`q̈ = M(q)⁻¹ (τ − C(q, q̇)q̇ − G(q))`, by the inverse dynamics at `q̈ = 0` and
        a solve with `M` (`spd_solve`: `L D Lᵀ` written out for small `n`, no LAPACK
        kernel, which under `vmap` could deadlock XLA's CPU pool when two run at once:
        docs/DESIGN.md, "The two-device hang"); `tau=None` is zero torque (the passive
        motion). Models with a faster recursion (a URDF tree's articulated-body
        algorithm) override it."""
        bias = self.inverse_dynamics(q, qd, jnp.zeros_like(qd), gravity=gravity)
        rhs = -bias if tau is None else tau - bias
        return spd_solve(self.mass_matrix(q), rhs)


def inverse_dynamics(
    model: Any, q: Config, qd: Velocity, qdd: Velocity, *, gravity: bool = True
) -> Array:
    """Joint torques `τ = M(q)q̈ + C(q, q̇)q̇ + G(q)` for any model or metric.

    **Arguments:**

    - `model`: a robot model ([`gaitgeo.AbstractRobotModel`][]: its own
        `inverse_dynamics`, by default autodiff of its Lagrangian) or a bare
        [`gaitgeo.Metric`][] (no gravity).
    - `q`, `qd`, `qdd`: configuration, velocity and acceleration, shape `(n,)`.
    - `gravity`: include the gravity torques `G(q)`. Ignored (treated as `False`) for a
        bare metric.

    `jax.vmap` it over samples of a trajectory; it is differentiable in every
    argument and in the model's parameters.
    """
    return _inverse_dynamics(model, q, qd, qdd, gravity)


@eqx.filter_jit
def _inverse_dynamics(model, q, qd, qdd, gravity):
    count_trace("inverse_dynamics")
    if isinstance(model, AbstractRobotModel):
        return model.inverse_dynamics(q, qd, qdd, gravity=gravity)
    return lagrangian_inverse_dynamics(as_metric(model), None, q, qd, qdd, False)


def coriolis_torques(model: Any, q: Config, qd: Velocity) -> Array:
    """`C(q, q̇) q̇`, the Coriolis and centrifugal torques (inverse dynamics at `q̈ = 0`)."""
    return inverse_dynamics(model, q, qd, jnp.zeros_like(qd), gravity=False)


def as_metric(obj: Any) -> Metric:
    """Return `obj` if it is a [`gaitgeo.Metric`][], or `obj.metric` for a robot model
    (a [`gaitgeo.AbstractRobotModel`][]).

    Raises `TypeError` for anything else.
    """
    if isinstance(obj, Metric):
        return obj
    if isinstance(obj, AbstractRobotModel):
        return obj.metric
    raise TypeError(
        f"Expected a gaitgeo.Metric or a robot model (gaitgeo.AbstractRobotModel), got "
        f"{type(obj).__name__}."
    )
