"""Property-based tests (hypothesis): closed-form geodesics over random boundary states."""

import jax
import jax.numpy as jnp
import numpy as np
from helpers import flat_metric, lipm_line_error
from hypothesis import given, settings
from hypothesis import strategies as st

import gaitgeo

SHOOT = gaitgeo.Shooting()
LIPM = gaitgeo.models.lipm2d()


def _flat_solve(a, qa, qb):
    return gaitgeo.solve_geodesic(flat_metric(a), qa, qb, SHOOT, throw=False)


flat_solve = jax.jit(_flat_solve)
lipm_solve = jax.jit(lambda qa, qb: gaitgeo.solve_geodesic(LIPM, qa, qb, SHOOT, throw=False))

floats = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=15, deadline=None)
@given(
    st.lists(floats, min_size=9, max_size=9),
    st.lists(floats, min_size=3, max_size=3),
    st.lists(floats, min_size=3, max_size=3),
)
def test_constant_spd_metric_gives_straight_lines(b, qa, qb):
    b = np.asarray(b).reshape(3, 3)
    a = b @ b.T + 0.5 * np.eye(3)
    qa, qb = jnp.asarray(qa), jnp.asarray(qb)
    geo = flat_solve(jnp.asarray(a), qa, qb)
    assert bool(geo.success)
    line = qa + geo.s[:, None] * (qb - qa)
    np.testing.assert_allclose(geo.q, line, atol=1e-9)
    delta = np.asarray(qb - qa)
    np.testing.assert_allclose(float(geo.energy), delta @ a @ delta, rtol=1e-9, atol=1e-14)


@settings(max_examples=15, deadline=None)
@given(
    st.floats(-0.6, 0.6),
    st.floats(0.6, 1.2),
    st.floats(-0.6, 0.6),
    st.floats(0.6, 1.2),
)
def test_random_lipm_endpoints_give_cartesian_chords(t0, h0, t1, h1):
    qa, qb = jnp.array([t0, h0]), jnp.array([t1, h1])
    geo = lipm_solve(qa, qb)
    assert bool(geo.success)
    assert lipm_line_error(geo, qa, qb) <= 1e-8
    # The law of cosines in the form without cancellation for nearby endpoints.
    chord = np.sqrt((h0 - h1) ** 2 + 4 * h0 * h1 * np.sin(0.5 * (t1 - t0)) ** 2)
    np.testing.assert_allclose(float(geo.length), chord, rtol=1e-9, atol=1e-12)
