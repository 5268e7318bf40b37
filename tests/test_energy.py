"""The energy method: structured Newton, GEORCE, discretisation orders, a curved zoo."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    QA_LEG,
    QB_LEG,
    REF_LENGTH,
    finite_difference,
    sphere_distance,
    sphere_metric,
)

import gaitgeo
from gaitgeo._solver.energy import _blocks, block_tridiagonal_solve

LEG = gaitgeo.models.swing_leg()
LIPM = gaitgeo.models.lipm2d()
QA, QB = jnp.asarray(QA_LEG), jnp.asarray(QB_LEG)
TIGHT = gaitgeo.Shooting(steps=None, rtol=1e-13, atol=1e-13, tol=1e-12, max_steps=12)


def _half_plane(q, params):
    return jnp.eye(2) / q[1] ** 2


def half_plane_metric():
    return gaitgeo.Metric(_half_plane, None, domain=lambda q, p: q[1] > 0)


def half_plane_distance(a, b):
    return np.arccosh(1 + ((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2) / (2 * a[1] * b[1]))


def _conformal(q, params):
    # c(q) M(q): the shape of a gravity-aware (Jacobi) metric; c varies 3.3x on the path
    return jnp.exp(4.0 * (q[0] + 0.65)) * params.mass_matrix(q)


def test_block_tridiagonal_solve_matches_dense():
    rng = np.random.default_rng(0)
    k, m = 6, 3
    block = np.arange(k * m) // m
    tridiagonal = np.abs(block[:, None] - block[None, :]) <= 1
    a = rng.normal(size=(k * m, k * m)) * 0.3
    tri = (a @ a.T) * tridiagonal + 5 * np.eye(k * m)  # SPD (diagonally dominant)
    diag = np.stack([tri[i * m : (i + 1) * m, i * m : (i + 1) * m] for i in range(k)])
    upper = np.stack([tri[i * m : (i + 1) * m, (i + 1) * m : (i + 2) * m] for i in range(k - 1)])
    rhs = rng.normal(size=(k, m))
    x, ok = block_tridiagonal_solve(jnp.asarray(diag), jnp.asarray(upper), jnp.asarray(rhs))
    assert bool(ok)
    np.testing.assert_allclose(np.asarray(x).ravel(), np.linalg.solve(tri, rhs.ravel()), atol=1e-12)
    _, bad = block_tridiagonal_solve(jnp.asarray(-diag), jnp.asarray(upper), jnp.asarray(rhs))
    assert not bool(bad)


def test_newton_converges_quadratically():
    final = gaitgeo.solve_geodesic(LEG, QA, QB, gaitgeo.EnergyMinimisation(nodes=17))
    errors = []
    for k in range(1, 6):
        method = gaitgeo.EnergyMinimisation(nodes=17, max_steps=k, error_estimate=False)
        geo = gaitgeo.solve_geodesic(LEG, QA, QB, method, throw=False)
        errors.append(float(jnp.max(jnp.abs(geo.q - final.q))))
    errors = np.array(errors)
    # e_{k+1} <= C e_k^2 while the error is above round-off
    usable = [(a, b) for a, b in zip(errors[:-1], errors[1:]) if b > 1e-13]
    assert len(usable) >= 2, errors
    for a, b in usable:
        assert b <= 10.0 * a**2, errors
    assert errors[-1] < 1e-12


@pytest.mark.parametrize("rule", ["midpoint", "hermite"])
def test_the_first_derivative_hessian_leaves_out_a_term_of_order_h_squared(rule):
    """`hessian="first-derivatives"`: the same gradient, a Hessian whose relative gap to
    the exact one falls as h² (4x per halving of the spacing), the same optimum."""
    metric = gaitgeo.as_metric(LEG)
    gaps = []
    for nodes in (9, 17):
        method = gaitgeo.EnergyMinimisation(nodes=nodes, discretisation=rule)
        z, free = method._initial(QA, QB, nodes)
        z = z + 0.1 * jnp.sin(jnp.linspace(0.0, np.pi, nodes))[:, None] * free  # curved
        g1, d1, u1 = _blocks(metric, z, free, rule, "first-derivatives")
        g0, d0, u0 = _blocks(metric, z, free, rule, "exact")
        np.testing.assert_allclose(g1, g0, rtol=1e-12, atol=1e-12)
        scale = max(float(jnp.max(jnp.abs(d0))), float(jnp.max(jnp.abs(u0))))
        gaps.append(max(float(jnp.max(jnp.abs(d1 - d0))), float(jnp.max(jnp.abs(u1 - u0)))) / scale)
    assert 0 < gaps[1] < gaps[0] < 1e-2, gaps
    assert 3.0 < gaps[0] / gaps[1] < 5.5, gaps
    exact = gaitgeo.EnergyMinimisation(nodes=17, discretisation=rule, error_estimate=False)
    first = gaitgeo.EnergyMinimisation(
        nodes=17, discretisation=rule, error_estimate=False, hessian="first-derivatives"
    )
    a = gaitgeo.solve_geodesic(LEG, QA, QB, exact)
    b = gaitgeo.solve_geodesic(LEG, QA, QB, first)
    np.testing.assert_allclose(b.q, a.q, atol=1e-9)
    assert int(b.iterations) <= int(a.iterations) + 4, (int(a.iterations), int(b.iterations))
    with pytest.raises(ValueError, match="hessian"):
        gaitgeo.EnergyMinimisation(hessian="gauss-newton")
    with pytest.raises(ValueError, match="structured Newton"):
        gaitgeo.EnergyMinimisation(solver="georce", hessian="first-derivatives")


def _reference(metric, qa, qb):
    return gaitgeo.solve_geodesic(metric, qa, qb, TIGHT)


@pytest.mark.parametrize(
    "discretisation, nodes, slope", [("midpoint", (9, 17, 33), 2.0), ("hermite", (5, 9, 17), 4.0)]
)
def test_discretisation_orders(discretisation, nodes, slope):
    ref = _reference(LEG, QA, QB)
    hs, errors = [], []
    for n in nodes:
        method = gaitgeo.EnergyMinimisation(nodes=n, discretisation=discretisation)
        geo = gaitgeo.solve_geodesic(LEG, QA, QB, method)
        err = float(jnp.max(jnp.abs(geo.q - ref.evaluate(geo.s))))
        errors.append(err)
        hs.append(1.0 / (n - 1))
        # the estimate is an estimate, not a bound, but it must be of the right size
        assert err / 5 <= float(geo.error_estimate) <= 5 * err, (err, float(geo.error_estimate))
    observed = np.polyfit(np.log(hs), np.log(errors), 1)[0]
    assert abs(observed - slope) < 0.4, (observed, errors)


ZOO = [
    ("sphere, distance 2.77", sphere_metric(), (0.5, 0.0), (2.5, 2.5), None),
    ("half-plane, height x10", half_plane_metric(), (0.0, 0.2), (1.5, 2.0), None),
    ("LIPM swing at ±1.4 rad", LIPM.metric, (-1.4, 1.0), (1.4, 1.0), 2 * np.sin(1.4)),
    ("conformal c(q)M(q)", gaitgeo.Metric(_conformal, LEG), tuple(QA_LEG), tuple(QB_LEG), None),
]


@pytest.mark.parametrize("name, metric, qa, qb, exact", ZOO, ids=[z[0] for z in ZOO])
def test_curved_zoo_converges_to_its_discretisation_error(name, metric, qa, qb, exact):
    qa, qb = jnp.asarray(qa), jnp.asarray(qb)
    if name.startswith("sphere"):
        exact = sphere_distance(np.asarray(qa), np.asarray(qb))
    elif name.startswith("half"):
        exact = half_plane_distance(np.asarray(qa), np.asarray(qb))
    elif exact is None:
        exact = float(gaitgeo.solve_geodesic(metric, qa, qb).length)
    # The discrete solution whatever its error (asked for explicitly: the default counts
    # a path whose estimate exceeds 1e-4 as a discretisation error, and some of these do).
    method = gaitgeo.EnergyMinimisation(nodes=33, accuracy=float("inf"))
    geo = gaitgeo.solve_geodesic(metric, qa, qb, method)
    assert bool(geo.success), name
    # length error within the estimated node error (times the path's own scale)
    err = abs(float(geo.length) - exact)
    assert err <= 3 * float(geo.error_estimate) * max(1.0, exact) + 1e-10, (name, err)


def test_default_method_solves_the_hard_lipm_swing_and_differentiates_it():
    qa = jnp.array([-1.4, 1.0])
    geo = gaitgeo.solve_geodesic(LIPM, qa, jnp.array([1.4, 1.0]))
    assert float(geo.length) == pytest.approx(2 * np.sin(1.4), rel=1e-9)
    assert int(geo.iterations) > 2  # the 8-step result was not accurate: rescued

    @jax.jit
    def energy(qb):
        return gaitgeo.solve_geodesic(LIPM, qa, qb).energy

    qb = jnp.array([1.4, 1.0])
    grad = jax.grad(energy)(qb)  # through the rescue's gated Jacobians
    np.testing.assert_allclose(grad, finite_difference(energy, qb), rtol=1e-6)
    np.testing.assert_allclose(grad, 2 * LIPM.metric(qb) @ geo.v[-1], rtol=1e-7)


def test_vmapped_batch_and_failure_isolation():
    rng = np.random.default_rng(3)
    qa = QA_LEG + 0.05 * rng.normal(size=(8, 3))
    qb = QB_LEG + 0.05 * rng.normal(size=(8, 3))
    method = gaitgeo.EnergyMinimisation(nodes=17, discretisation="hermite")
    solve = jax.jit(jax.vmap(lambda a, b: gaitgeo.solve_geodesic(LEG, a, b, method, throw=False)))
    good = solve(jnp.asarray(qa), jnp.asarray(qb))
    assert bool(jnp.all(good.success))
    ref = jax.vmap(lambda a, b: gaitgeo.solve_geodesic(LEG, a, b, TIGHT))(
        jnp.asarray(qa), jnp.asarray(qb)
    )
    np.testing.assert_allclose(good.length, ref.length, atol=1e-9)
    bad_qa = qa.copy()
    bad_qa[3] = np.nan
    mixed = solve(jnp.asarray(bad_qa), jnp.asarray(qb))
    assert mixed[3].result == gaitgeo.RESULTS.nonfinite
    keep = np.arange(8) != 3
    np.testing.assert_array_equal(np.asarray(mixed.q)[keep], np.asarray(good.q)[keep])


def test_non_converged_path_is_reported():
    method = gaitgeo.EnergyMinimisation(nodes=17, max_steps=1, error_estimate=False)
    geo = gaitgeo.solve_geodesic(LEG, QA, QB, method, throw=False)
    assert not bool(geo.success)
    assert geo.result == gaitgeo.RESULTS.nonlinear_max_steps_reached


@pytest.mark.parametrize("discretisation", ["midpoint", "left"])
def test_georce_agrees_with_newton_on_its_discretisation(discretisation):
    # The same discrete problem by two solvers: its solution whatever its error (the
    # first-order left rule's estimate exceeds the default accuracy at 17 nodes).
    rule = {"nodes": 17, "discretisation": discretisation, "accuracy": float("inf")}
    newton = gaitgeo.solve_geodesic(LEG, QA, QB, gaitgeo.EnergyMinimisation(**rule))
    georce = gaitgeo.solve_geodesic(
        LEG, QA, QB, gaitgeo.EnergyMinimisation(**rule, solver="georce")
    )
    np.testing.assert_allclose(georce.q, newton.q, atol=1e-8)
    if discretisation == "left":  # first order: visibly worse than the midpoint rule
        assert abs(float(georce.length) - REF_LENGTH) > 1e-5


@pytest.mark.parametrize("discretisation", ["midpoint", "hermite"])
def test_gradients_first_variation_and_finite_differences(discretisation):
    method = gaitgeo.EnergyMinimisation(nodes=17, discretisation=discretisation)

    @jax.jit
    def energy(qb, masses):
        model = gaitgeo.models.swing_leg(masses=masses)
        return gaitgeo.solve_geodesic(model, QA, qb, method).energy

    masses = jnp.array([4.0, 4.0, 4.0])
    d_qb, d_m = jax.jit(jax.grad(energy, argnums=(0, 1)))(QB, masses)
    ref = _reference(LEG, QA, QB)
    # first variation of the exact energy; the discrete one agrees to its order
    tol = 2e-3 if discretisation == "midpoint" else 1e-6
    np.testing.assert_allclose(d_qb, 2 * LEG.metric(QB) @ ref.v[-1], atol=tol)
    np.testing.assert_allclose(
        d_qb, finite_difference(lambda x: energy(x, masses), QB), rtol=1e-6, atol=1e-9
    )
    fd_m = finite_difference(lambda m: energy(QB, m), masses)
    np.testing.assert_allclose(d_m, fd_m, rtol=1e-6, atol=1e-10)


def test_success_means_within_the_stated_accuracy_by_the_own_estimate():
    # Nine midpoint nodes on the paper's swing: a converged discrete path whose Richardson
    # estimate (~1.8e-5 rad, within 5 % of the true node error) the method knows.
    exact = gaitgeo.solve_geodesic(LEG, QA, QB, gaitgeo.Shooting(nodes=9, tol=1e-11))
    strict = gaitgeo.EnergyMinimisation(nodes=9, accuracy=1e-5)
    geo = gaitgeo.solve_geodesic(LEG, QA, QB, strict, throw=False)
    true_error = float(jnp.max(jnp.abs(geo.q - exact.q)))
    assert 1e-5 < true_error < 1e-4
    assert float(geo.error_estimate) == pytest.approx(true_error, rel=0.1)
    assert geo.result == gaitgeo.RESULTS.discretisation_error and not bool(geo.success)
    with pytest.raises(Exception, match="discretisation error"):
        gaitgeo.solve_geodesic(LEG, QA, QB, strict)
    # The default accuracy (1e-4) accepts it; asking for the discrete solution whatever
    # its error returns the same nodes as a success, the estimate still reported.
    for method in (
        gaitgeo.EnergyMinimisation(nodes=9),
        gaitgeo.EnergyMinimisation(nodes=9, accuracy=float("inf")),
    ):
        ok = gaitgeo.solve_geodesic(LEG, QA, QB, method)
        assert bool(ok.success)
        np.testing.assert_allclose(ok.q, geo.q, atol=1e-12)
        assert float(ok.error_estimate) == pytest.approx(float(geo.error_estimate))
