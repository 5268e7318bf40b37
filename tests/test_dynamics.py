"""Robot models: mass matrix, inverse dynamics (against Pinocchio), inverse kinematics."""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import QA_LEG, finite_difference

import gaitgeo
from gaitgeo._geometry.lagrangian import lagrangian_inverse_dynamics
from gaitgeo.models import (
    AbstractRobotModel,
    PlanarChain,
    autodiff_torque_derivatives,
    paper_swing_leg_metric,
    swing_foot_state,
    swing_leg,
    through_integrand,
)
from gaitgeo.optimal import _integrand

pin = pytest.importorskip("pinocchio")
from pinocchio_chain import pinocchio_chain  # noqa: E402


def random_chain(rng, n, inertia=True):
    return PlanarChain(
        rng.uniform(0.1, 0.5, n),
        rng.uniform(0.02, 0.3, n),
        rng.uniform(0.5, 5.0, n),
        rng.uniform(0.001, 0.05, n) if inertia else None,
        gravity=9.81,
    )


@pytest.mark.parametrize("n", [3, 5])
def test_mass_matrix_and_inverse_dynamics_match_pinocchio(n):
    rng = np.random.default_rng(n)
    chain = random_chain(rng, n)
    model, data = pinocchio_chain(chain)
    mass = jax.jit(lambda q: chain.mass_matrix(q))
    tau = jax.jit(lambda q, v, a: chain.inverse_dynamics(q, v, a))
    for _ in range(10):
        q, v, a = (rng.uniform(-2, 2, n) for _ in range(3))
        m_pin = pin.crba(model, data, q)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        np.testing.assert_allclose(mass(jnp.asarray(q)), m_pin, rtol=0, atol=1e-10)
        t_pin = pin.rnea(model, data, q, v, a)
        np.testing.assert_allclose(tau(q, v, a), t_pin, rtol=0, atol=1e-10)
        g_pin = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(chain.gravity_torques(jnp.asarray(q)), g_pin, atol=1e-10)


@pytest.mark.parametrize("n", [3, 5])
def test_closed_form_torque_derivatives_match_pinocchio_and_autodiff(n):
    """PlanarChain.torque_derivatives (closed form on arrays of components): τ and
    ∂τ/∂(q, q̇, q̈) against Pinocchio's computeRNEADerivatives, and the curvature
    Σ cᵢ∇²τᵢ against forward over reverse through inverse_dynamics; the effort
    integrand's derivatives (a smoothed-work term included) against the base class's
    autodiff, with and without the curvature."""
    rng = np.random.default_rng(10 + n)
    chain = random_chain(rng, n)
    model, data = pinocchio_chain(chain)
    states = jnp.asarray(rng.uniform(-2, 2, (6, 3, n)))
    weights = jnp.asarray(rng.normal(size=(6, n)))

    @jax.jit
    def torques(chain, states, weights):
        closed, reference = (
            chain.torque_derivatives(states),
            autodiff_torque_derivatives(chain, states),
        )
        return (
            closed.torque,
            closed.jacobian,
            closed.curvature(weights),
            reference.curvature(weights),
        )

    @functools.partial(jax.jit, static_argnames="curvature")
    def integrand(chain, states, cost, curvature):
        ours = chain.integrand_derivatives(states, cost, curvature=curvature)
        if curvature:
            return ours, AbstractRobotModel.integrand_derivatives(chain, states, cost)
        return ours, through_integrand(
            cost, states, autodiff_torque_derivatives(chain, states), False
        )

    tau, jac, curvature, expected_curvature = torques(chain, states, weights)
    for k in range(states.shape[0]):
        q, v, a = np.asarray(states[k])
        pin.computeRNEADerivatives(model, data, q, v, a)
        expected = np.stack([data.dtau_dq, data.dtau_dv, data.M], axis=1)
        expected[:, 2] = np.triu(data.M) + np.triu(data.M, 1).T
        np.testing.assert_allclose(tau[k], data.tau, rtol=0, atol=1e-10)
        np.testing.assert_allclose(jac[k], expected, rtol=0, atol=1e-10)
    np.testing.assert_allclose(curvature, expected_curvature, rtol=1e-12, atol=1e-11)
    for cost in (
        _integrand(rng.uniform(0.5, 2, n), 0.0, 1.0, n, jnp.float64),
        _integrand(rng.uniform(0.5, 2, n), rng.uniform(0.1, 1, n), 0.1, n, jnp.float64),
    ):
        for curvature in (True, False):
            ours, base = integrand(chain, states, cost, curvature)
            for x, y in zip(jax.tree.leaves(ours), jax.tree.leaves(base)):
                np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-10 * np.abs(y).max())


def test_closed_form_derivatives_evaluate_each_sine_once():
    """The compiled per-point derivatives hold one sine and one cosine instruction
    (`_chain_derivatives.stored`): without it XLA:CPU's loop emitter recomputed them in
    every consumer fusion, three quarters of the time."""
    chain = swing_leg()
    cost = _integrand(1.0, 0.0, 1.0, 3, jnp.float64)
    text = (
        jax.jit(lambda x: chain.integrand_derivatives(x, cost))
        .lower(jnp.ones((64, 3, 3)))
        .compile()
        .as_text()
    )
    assert (text.count(" sine("), text.count(" cosine(")) == (1, 1)


def test_swing_leg_metric_equals_paper_closed_form_and_autodiff():
    leg = swing_leg()
    paper = paper_swing_leg_metric()
    rng = np.random.default_rng(0)
    for q in [QA_LEG, *rng.uniform(-2, 2, (20, 3))]:
        q = jnp.asarray(q)
        np.testing.assert_allclose(leg.mass_matrix(q), paper(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            leg.mass_matrix(q), leg.mass_matrix(q, autodiff=True), rtol=0, atol=1e-12
        )
    assert leg.joint_names == ("hip", "knee", "ankle")
    # The paper's printed m12 (l1 g3 c3 instead of l1 g3 c23) is off by 1.4e-3 at state 0.
    q = jnp.asarray(QA_LEG)
    printed = 4.0 * 0.2 * 0.07 * (np.cos(q[2]) - np.cos(q[1] + q[2]))
    assert abs(printed) == pytest.approx(1.4e-3, abs=1e-4)


def test_inverse_dynamics_is_manipulator_equation():
    """τ = M q̈ + M Γ(q̇, q̇) + G, with Γ from `christoffel`: an independent formula."""
    leg = swing_leg(inertia="rod")
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, v, a = (jnp.asarray(rng.uniform(-1.5, 1.5, 3)) for _ in range(3))
        gamma = gaitgeo.christoffel(leg.metric, q)
        m = leg.mass_matrix(q)
        expected = m @ a + m @ jnp.einsum("ijk,j,k->i", gamma, v, v) + leg.gravity_torques(q)
        np.testing.assert_allclose(leg.inverse_dynamics(q, v, a), expected, atol=1e-12)
        cor = gaitgeo.coriolis_torques(leg, q, v)
        np.testing.assert_allclose(cor, m @ jnp.einsum("ijk,j,k->i", gamma, v, v), atol=1e-12)
        # A bare metric has no potential energy: no gravity. (The chain's closed form
        # against the Lagrangian's autodiff, the base class's way, with and without.)
        np.testing.assert_allclose(
            gaitgeo.inverse_dynamics(leg.metric, q, v, a),
            leg.inverse_dynamics(q, v, a, gravity=False),
            atol=1e-12,
        )
        lagrangian = lagrangian_inverse_dynamics(leg.metric, leg.potential_energy, q, v, a, True)
        np.testing.assert_allclose(leg.inverse_dynamics(q, v, a), lagrangian, atol=1e-12)


def test_inverse_dynamics_grad_wrt_parameters_and_vmap():
    q, v, a = jnp.asarray(QA_LEG), jnp.array([0.3, -0.2, 0.5]), jnp.array([1.0, 2.0, -1.0])

    def hip_torque(masses):
        chain = PlanarChain((0.2, 0.2, 0.105), (0.1, 0.1, 0.07), masses, gravity=9.81)
        return chain.inverse_dynamics(q, v, a)[0]

    m0 = jnp.array([4.0, 4.0, 4.0])
    g = jax.grad(hip_torque)(m0)
    np.testing.assert_allclose(g, finite_difference(hip_torque, m0), rtol=1e-7, atol=1e-9)
    # Torques are linear in the masses.
    np.testing.assert_allclose(hip_torque(m0), g @ m0, rtol=1e-12)
    leg = swing_leg()
    batch = jax.vmap(lambda q: leg.inverse_dynamics(q, v, a))(jnp.stack([q, q + 0.1]))
    np.testing.assert_allclose(batch[1], leg.inverse_dynamics(q + 0.1, v, a), atol=1e-13)


def test_inverse_kinematics_round_trip_and_gradient():
    leg = swing_leg()
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = jnp.asarray([rng.uniform(-1, 1), rng.uniform(0.05, 2.5), rng.uniform(-1, 1)])
        end, phi = leg.end_position(q), leg.absolute_angles(q)[-1]
        np.testing.assert_allclose(leg.inverse_kinematics(end, phi), q, atol=1e-10)
        mirror = leg.inverse_kinematics(end, phi, knee=-1)
        np.testing.assert_allclose(leg.end_position(mirror), end, atol=1e-12)
        assert mirror[1] <= 0
    # Differentiable: the Jacobian of IK inverts that of FK (with the foot angle).
    q = jnp.asarray(QA_LEG)

    def fk(q):
        return jnp.concatenate([leg.end_position(q), leg.absolute_angles(q)[-1:]])

    def ik(x):
        return leg.inverse_kinematics(x[:2], x[2])

    jac_ik = jax.jacfwd(ik)(fk(q))
    np.testing.assert_allclose(jac_ik @ jax.jacfwd(fk)(q), np.eye(3), atol=1e-10)
    np.testing.assert_allclose(
        jax.grad(lambda x: ik(x)[1])(fk(q)), finite_difference(lambda x: ik(x)[1], fk(q)), atol=1e-7
    )
    # In the gait's own terms (hip height, clearance, forward distance).
    end = leg.end_position(q)
    state = swing_foot_state(leg, 0.6, 0.6 + float(end[1]), float(end[0]), float(fk(q)[2]))
    np.testing.assert_allclose(state, q, atol=1e-10)


def test_inverse_kinematics_out_of_reach_is_a_clear_error():
    leg = swing_leg()
    with pytest.raises(ValueError, match=r"out of reach.*0\.4950 m.*\[0\.0000, 0\.4000\]"):
        leg.inverse_kinematics(jnp.array([0.0, -0.6]))
    with pytest.raises(ValueError, match="out of reach"):
        swing_foot_state(leg, hip_height=0.64, clearance=0.017)  # the paper's numbers
    ik = jax.jit(lambda e: leg.inverse_kinematics(e))
    assert np.all(np.isfinite(ik(jnp.array([0.05, -0.4]))))
    with pytest.raises(Exception, match="out of reach"):
        jax.block_until_ready(ik(jnp.array([0.0, -0.6])))
    with pytest.raises(ValueError, match="2- or 3-link"):
        PlanarChain([1.0] * 4, [0.5] * 4, [1.0] * 4).inverse_kinematics(jnp.zeros(2))


class _Pendulum(gaitgeo.AbstractRobotModel):
    """A user's own model: a point mass on a rod of length `r` swinging about a pivot
    (angle from the downward vertical) and turning about the vertical axis."""

    mass: float
    r: float
    joint_names: tuple[str, ...] = eqx.field(static=True, default=("swing", "turn"))
    joint_units: tuple[str, ...] = eqx.field(static=True, default=("rad", "rad"))

    def mass_matrix(self, q):
        s = jnp.sin(q[0])
        return self.mass * self.r**2 * jnp.diag(jnp.stack([jnp.ones_like(s), s**2 + 0.1]))

    def potential_energy(self, q):
        return -self.mass * 9.81 * self.r * jnp.cos(q[0])


def test_a_user_defined_robot_model_works_everywhere():
    model = _Pendulum(mass=2.0, r=0.5)
    q, qd, qdd = jnp.array([0.4, 0.1]), jnp.array([0.3, -0.2]), jnp.array([0.5, 0.7])
    # Derived pieces: gravity by autodiff, the manipulator equation by Euler–Lagrange.
    assert float(model.gravity_torques(q)[0]) == pytest.approx(2 * 9.81 * 0.5 * np.sin(0.4))
    tau = gaitgeo.inverse_dynamics(model, q, qd, qdd)
    M = model.mass_matrix(q)
    c = gaitgeo.coriolis_torques(model, q, qd)
    np.testing.assert_allclose(tau, M @ qdd + c + model.gravity_torques(q), atol=1e-12)
    # d/dt(M q̇)_turn = m r² (2 s cos q0 q̇0 q̇1) at q̈ = 0; ∂T/∂q0 = m r² s cos q0 q̇1².
    m_r2, s, co = 2.0 * 0.25, np.sin(0.4), np.cos(0.4)
    expected = [-m_r2 * s * co * 0.04, m_r2 * 2 * s * co * 0.3 * -0.2]
    np.testing.assert_allclose(c, expected, atol=1e-12)
    geo = gaitgeo.solve_geodesic(model, q, q + 0.2, gaitgeo.Shooting())
    assert geo.success
    eff = gaitgeo.effort(model, gaitgeo.CubicSpline.between(q, q + 0.2, 1.0), samples=21)
    assert bool(eff.within_limits) and float(eff.velocity_ratio.max()) == 0.0
    assert gaitgeo.sweep(model, q[None], (q + 0.2)[None]).joint_names == ("swing", "turn")


def test_every_model_is_a_robot_model_and_others_are_rejected():
    models = [swing_leg(), gaitgeo.models.lipm2d(), gaitgeo.models.with_motors(swing_leg())]
    assert all(isinstance(m, gaitgeo.AbstractRobotModel) for m in models)
    with pytest.raises(TypeError, match="abstract"):
        gaitgeo.AbstractRobotModel()  # abstract: mass_matrix, potential_energy, names
    with pytest.raises(TypeError, match="robot model"):
        gaitgeo.inverse_dynamics(object(), jnp.zeros(2), jnp.zeros(2), jnp.zeros(2))
    with pytest.raises(TypeError, match="robot model"):
        gaitgeo.models.with_motors(gaitgeo.models.swing_leg().metric)

    class Careless(_Pendulum):
        joint_names: tuple[str, ...] = ("a", "b")  # a pytree leaf: would break jit

    with pytest.raises(TypeError, match="static fields"):
        Careless(mass=1.0, r=1.0)
