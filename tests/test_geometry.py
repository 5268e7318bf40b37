import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import QA_LEG, flat_metric, sphere_metric

import gaitgeo


def test_metric_call_and_kinetic_energy():
    model = gaitgeo.models.lipm2d(mass=2.0)
    q = jnp.array([0.3, 0.8])
    np.testing.assert_allclose(model.metric(q), 2.0 * np.diag([0.64, 1.0]))
    qdot = jnp.array([1.0, 0.5])
    assert model.metric.kinetic_energy(q, qdot) == pytest.approx(0.5 * 2.0 * (0.64 + 0.25))


def test_metric_is_called_with_params_none():
    seen = []

    def fn(q, params):
        seen.append(params)
        return jnp.eye(2)

    gaitgeo.Metric(fn)(jnp.zeros(2))
    assert seen == [None]


def test_christoffel_lipm_matches_paper():
    # Paper §3.2: Γ^θ_θh = Γ^θ_hθ = 1/h, Γ^h_θθ = −h, all others zero.
    model = gaitgeo.models.lipm2d()
    h = 0.8
    gamma = gaitgeo.christoffel(model.metric, jnp.array([0.4, h]))
    expected = np.zeros((2, 2, 2))
    expected[0, 0, 1] = expected[0, 1, 0] = 1.0 / h
    expected[1, 0, 0] = -h
    np.testing.assert_allclose(gamma, expected, atol=1e-14)


def test_christoffel_sphere_closed_form():
    metric = sphere_metric()
    t = 0.7
    gamma = gaitgeo.christoffel(metric, jnp.array([t, 0.3]))
    expected = np.zeros((2, 2, 2))
    expected[0, 1, 1] = -np.sin(t) * np.cos(t)
    expected[1, 0, 1] = expected[1, 1, 0] = np.cos(t) / np.sin(t)
    np.testing.assert_allclose(gamma, expected, atol=1e-14)


def test_christoffel_flat_is_zero_and_symmetric_for_chain():
    gamma = gaitgeo.christoffel(flat_metric(np.diag([1.0, 2.0, 3.0])), jnp.zeros(3))
    assert np.all(gamma == 0)
    g = gaitgeo.christoffel(gaitgeo.models.swing_leg().metric, jnp.asarray(QA_LEG))
    np.testing.assert_allclose(g, np.swapaxes(g, 1, 2), atol=1e-15)


@pytest.mark.parametrize("inertia", ["point", "rod"])
def test_geodesic_acceleration_agrees_with_christoffel(inertia):
    metric = gaitgeo.models.swing_leg(inertia).metric
    key = jax.random.PRNGKey(0)
    for k in jax.random.split(key, 5):
        q = jnp.asarray(QA_LEG) + 0.3 * jax.random.normal(k, (3,))
        v = jax.random.normal(jax.random.fold_in(k, 1), (3,))
        gamma = gaitgeo.christoffel(metric, q)
        expected = -jnp.einsum("ijk,j,k->i", gamma, v, v)
        got = gaitgeo.geodesic_acceleration(metric, q, v)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


def test_geodesic_acceleration_vmaps_and_large_n_path():
    # n = 10 exercises the LAPACK branch of the SPD solve.
    a = np.random.default_rng(0).normal(size=(10, 10))

    def fn(q, p):
        base = p @ p.T + 10 * jnp.eye(10)
        return base * (1.0 + 0.1 * jnp.sin(q[0]))

    metric = gaitgeo.Metric(fn, jnp.asarray(a))
    q = jnp.linspace(0, 1, 10)
    v = jnp.ones(10)
    gamma = gaitgeo.christoffel(metric, q)
    np.testing.assert_allclose(
        gaitgeo.geodesic_acceleration(metric, q, v),
        -jnp.einsum("ijk,j,k->i", gamma, v, v),
        atol=1e-12,
    )
    qs = jnp.stack([q, q + 0.1])
    out = jax.vmap(gaitgeo.geodesic_acceleration, in_axes=(None, 0, 0))(
        metric, qs, jnp.stack([v, v])
    )
    assert out.shape == (2, 10)


def test_dimension_errors_name_shapes():
    metric = gaitgeo.models.lipm2d().metric
    with pytest.raises(ValueError, match=r"\(3,\)"):
        metric.dimension(jnp.zeros(3))
    with pytest.raises(ValueError, match="1-D"):
        metric.dimension(jnp.zeros((2, 2)))


def test_as_metric_rejects_other_things():
    with pytest.raises(TypeError, match="gaitgeo.Metric"):
        gaitgeo.as_metric(object())
