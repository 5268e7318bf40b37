"""Bad input and failures: clear errors at trace time, per-element results under vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import QA_LEG, QB_LEG

import gaitgeo

LEG = gaitgeo.models.swing_leg()
LIPM = gaitgeo.models.lipm2d()
SHOOT = gaitgeo.Shooting()
R = gaitgeo.RESULTS

batched = jax.jit(jax.vmap(lambda a, b: gaitgeo.solve_geodesic(LEG, a, b, SHOOT, throw=False)))


def test_shape_errors_name_the_shapes():
    with pytest.raises(ValueError, match=r"`qb` has shape \(2,\), but the metric is 3 x 3"):
        gaitgeo.solve_geodesic(LEG, jnp.zeros(3), jnp.zeros(2))
    with pytest.raises(ValueError, match=r"shape \(4, 3\)"):
        gaitgeo.solve_geodesic(LEG, jnp.zeros((4, 3)), jnp.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        gaitgeo.solve_geodesic(LEG, jnp.zeros(2), jnp.zeros(2))
    with pytest.raises(ValueError, match="at least 2"):
        gaitgeo.Shooting(nodes=1)
    with pytest.raises(TypeError, match="must be a gaitgeo solver.*got str"):
        gaitgeo.solve_geodesic(LEG, jnp.zeros(3), jnp.zeros(3), method="shooting")
    with pytest.raises(TypeError, match="must be a gaitgeo solver.*got str"):
        gaitgeo.solve_batch(LEG, jnp.zeros((2, 3)), jnp.zeros((2, 3)), method="shooting")


def test_failure_isolation_under_vmap_is_bit_for_bit():
    rng = np.random.default_rng(3)
    qa = QA_LEG + 0.05 * rng.normal(size=(4, 3))
    qb = QB_LEG + 0.05 * rng.normal(size=(4, 3))
    clean = batched(jnp.asarray(qa), jnp.asarray(qb))
    assert bool(jnp.all(clean.success))
    bad_qa = qa.copy()
    bad_qa[1, 0] = np.nan
    bad_qb = qb.copy()
    bad_qb[2, 2] = np.inf
    mixed = batched(jnp.asarray(bad_qa), jnp.asarray(bad_qb))
    assert mixed[1].result == R.nonfinite
    assert mixed[2].result == R.nonfinite
    assert not bool(mixed.success[1]) and not bool(mixed.success[2])
    for i in (0, 3):
        assert bool(mixed.success[i])
        for field in ("q", "v", "v0", "length", "energy", "endpoint_error", "iterations"):
            np.testing.assert_array_equal(getattr(mixed, field)[i], getattr(clean, field)[i])
    # Solved in a batch of one, XLA may vectorise the same arithmetic differently,
    # which moves the last bits; the answer is the same to rounding.
    alone = batched(jnp.asarray(qa[3:4]), jnp.asarray(qb[3:4]))
    np.testing.assert_allclose(alone.v0[0], clean.v0[3], rtol=0, atol=1e-12)


def test_nan_raises_with_throw():
    with pytest.raises(Exception, match="[Nn]onfinite"):
        gaitgeo.solve_geodesic(LEG, jnp.array([np.nan, 1.0, -0.5]), jnp.asarray(QB_LEG), SHOOT)


def test_nan_in_metric_params_is_nonfinite():
    model = gaitgeo.models.PlanarChain(LEG.lengths, LEG.com_offsets, jnp.array([4.0, jnp.nan, 4.0]))
    geo = gaitgeo.solve_geodesic(
        model, jnp.asarray(QA_LEG), jnp.asarray(QB_LEG), SHOOT, throw=False
    )
    assert geo.result == R.nonfinite


def test_lipm_leaving_h_positive_is_flagged():
    # exp_map straight down through the pivot: h(s) = 1 − 2s crosses 0 at s = 1/2
    geo = gaitgeo.exp_map(LIPM, jnp.array([0.0, 1.0]), jnp.array([0.0, -2.0]), throw=False)
    assert geo.result == R.metric_not_positive_definite
    assert not bool(geo.success)
    # a boundary state with h <= 0
    bvp = gaitgeo.solve_geodesic(
        LIPM, jnp.array([0.1, 1.0]), jnp.array([0.2, -0.5]), SHOOT, throw=False
    )
    assert bvp.result == R.metric_not_positive_definite
    with pytest.raises(Exception, match="positive definite"):
        gaitgeo.solve_geodesic(LIPM, jnp.array([0.1, 1.0]), jnp.array([0.2, 0.0]), SHOOT)


def test_non_convergence_reports_code_and_residual():
    # Wide LIPM swing: the chord passes at 0.54 m from the pivot. One corrector step
    # from a single predictor iteration cannot reach the tolerance.
    qa, qb = jnp.array([-1.0, 1.0]), jnp.array([1.0, 1.0])
    tight = gaitgeo.Shooting(max_steps=1, predictor_iterations=1)
    geo = gaitgeo.solve_geodesic(LIPM, qa, qb, tight, throw=False)
    assert not bool(geo.success)
    assert geo.result == R.nonlinear_max_steps_reached
    assert float(geo.endpoint_error) > tight.endpoint_tolerance(jnp.float64)
    good = gaitgeo.solve_geodesic(LIPM, qa, qb)
    assert bool(good.success)
    assert float(good.length) == pytest.approx(2 * np.sin(1.0), rel=1e-9)


def test_result_comparison_only_within_enum():
    geo = gaitgeo.exp_map(LIPM, jnp.array([0.0, 1.0]), jnp.array([0.1, 0.0]))
    with pytest.raises(ValueError):
        geo.result == jnp.array(0)  # noqa: B015


def test_float32_works_with_default_tolerances():
    qa = jnp.asarray(QA_LEG, dtype=jnp.float32)
    qb = jnp.asarray(QB_LEG, dtype=jnp.float32)
    model = gaitgeo.models.PlanarChain(
        LEG.lengths.astype(jnp.float32),
        LEG.com_offsets.astype(jnp.float32),
        LEG.masses.astype(jnp.float32),
        LEG.inertias.astype(jnp.float32),
    )
    geo = gaitgeo.solve_geodesic(model, qa, qb, SHOOT)
    assert geo.q.dtype == jnp.float32
    assert bool(geo.success)
    np.testing.assert_allclose(geo.v0, [-0.3128468187, 0.3057369265, -0.1085659512], atol=1e-4)


def test_method_options_are_checked_and_compose():
    with pytest.raises(ValueError, match="nodes - 1 must be even"):
        gaitgeo.EnergyMinimisation(nodes=8)
    with pytest.raises(ValueError, match="discretisation"):
        gaitgeo.EnergyMinimisation(discretisation="simpson")
    with pytest.raises(ValueError, match="GEORCE works on node positions"):
        gaitgeo.EnergyMinimisation(discretisation="hermite", solver="georce")
    with pytest.raises(ValueError, match="positive number of steps"):
        gaitgeo.Shooting(steps=0)
    with pytest.raises(ValueError, match="fixed-step Shooting"):
        gaitgeo.WarmStartShooting(shooting=gaitgeo.Shooting(steps=None))
    # the default's rescue follows the main method's nodes
    method = gaitgeo.WarmStartShooting(shooting=gaitgeo.Shooting(nodes=17))
    geo = gaitgeo.solve_geodesic(LEG, jnp.asarray(QA_LEG), jnp.asarray(QB_LEG), method)
    assert geo.q.shape == (17, 3)
