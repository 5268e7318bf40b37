"""Compiled once, cached: repeated calls with new values must not re-trace.

Every public entry point is an `equinox.filter_jit` program; gaitgeo counts the
traces of each (`gaitgeo._trace.TRACES`, incremented only while tracing). These tests
call the entry points eagerly, as a notebook user does, with new endpoints and new
masses each time.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import QA_LEG, QB_LEG

import gaitgeo
from gaitgeo._ahead import compile_pipeline
from gaitgeo._trace import TRACES, count_trace

RNG = np.random.default_rng(1)


@pytest.fixture(autouse=True)
def _fresh_caches():
    """Each test counts traces from empty in-memory caches, whatever ran before it in
    this worker (the run's persistent cache still spares the XLA compilations)."""
    jax.clear_caches()


def _legs(k):
    return [gaitgeo.models.swing_leg(masses=4.0 + RNG.uniform(-1, 1, 3)) for _ in range(k)]


def _pairs(k):
    qa = QA_LEG + 0.05 * RNG.normal(size=(k, 3))
    qb = QB_LEG + 0.05 * RNG.normal(size=(k, 3))
    return jnp.asarray(qa), jnp.asarray(qb)


@pytest.mark.parametrize("method", [None, gaitgeo.Shooting()], ids=["default", "shooting"])
def test_solve_and_its_gradient_trace_once_over_ten_eager_calls(method):
    legs = _legs(10)
    qa, qb = _pairs(10)
    before = dict(TRACES)
    energies = []
    for leg, a, b in zip(legs, qa, qb):
        energies.append(float(gaitgeo.solve_geodesic(leg, a, b, method).energy))
    assert TRACES["solve_geodesic"] - before.get("solve_geodesic", 0) == 1
    assert len(set(energies)) == 10  # new values really were used

    mid = dict(TRACES)
    grads, after_first = [], None
    for leg, a, b in zip(legs, qa, qb):

        def energy(x, leg=leg, a=a):
            return gaitgeo.solve_geodesic(leg, a, x, method).energy

        grads.append(np.asarray(jax.grad(energy)(b)))
        after_first = dict(TRACES) if after_first is None else after_first
    # The gradient reuses the solve's trace; its implicit-function rule (one per shooting
    # stage in the method) is traced during the first gradient only.
    assert TRACES["solve_geodesic"] == mid["solve_geodesic"]
    assert TRACES["shooting_jvp"] > mid.get("shooting_jvp", 0)
    assert TRACES == after_first
    # and it is the right gradient: dE/dqb = 2 M(qb) q'(1)
    geo = gaitgeo.solve_geodesic(legs[-1], qa[-1], qb[-1], method)
    np.testing.assert_allclose(grads[-1], 2 * legs[-1].metric(qb[-1]) @ geo.v[-1], atol=1e-7)


def test_gradient_wrt_masses_traces_once():
    qa, qb = jnp.asarray(QA_LEG), jnp.asarray(QB_LEG)

    def energy(masses):
        return gaitgeo.solve_geodesic(gaitgeo.models.swing_leg(masses=masses), qa, qb).energy

    jax.grad(energy)(jnp.array([4.0, 4.0, 4.0]))  # warm
    before = dict(TRACES)
    for _ in range(3):
        jax.grad(energy)(jnp.asarray(4.0 + RNG.uniform(-1, 1, 3)))
    assert TRACES == before


def test_other_entry_points_trace_once():
    leg = _legs(1)[0]
    qa, qb = _pairs(3)
    geo = gaitgeo.solve_geodesic(leg, qa[0], qb[0])
    spline = gaitgeo.CubicSpline.between(qa[0], qb[0], 0.5)
    gaitgeo.effort(leg, spline, samples=101)
    gaitgeo.exp_map(leg, qa[0], geo.v0)
    gaitgeo.inverse_dynamics(leg, qa[0], geo.v0, geo.a[0])
    gaitgeo.GeodesicTrajectory(geo, 0.5).sample(101)
    before = dict(TRACES)
    for i in (1, 2):
        other = _legs(1)[0]
        g = gaitgeo.solve_geodesic(other, qa[i], qb[i])
        e = gaitgeo.effort(other, gaitgeo.CubicSpline.between(qa[i], qb[i], 0.7), samples=101)
        assert float(e.torque_sq) > 0
        gaitgeo.exp_map(other, qa[i], g.v0)
        gaitgeo.inverse_dynamics(other, qa[i], g.v0, g.a[0])
        gaitgeo.GeodesicTrajectory(g, 0.6).sample(101)
    assert TRACES == before, {k: TRACES[k] - before.get(k, 0) for k in TRACES}
    # Another kind of trajectory is sampled by its own program; the measures are shared.
    uniform = gaitgeo.effort(leg, gaitgeo.GeodesicTrajectory(geo, 0.5), samples=101)
    jerk = gaitgeo.effort(leg, gaitgeo.MinimumJerk(qa[0], qb[0], 0.5), samples=101)
    assert TRACES["effort"] == before["effort"]
    assert TRACES["sample"] == before["sample"] + 1  # the minimum jerk's (the other's is cached)
    assert float(uniform.kinetic_energy_variation) < 1e-9 < float(jerk.kinetic_energy_variation)


def test_solve_batch_matches_vmap_and_caches():
    leg = gaitgeo.models.swing_leg()
    qa, qb = _pairs(5)
    batch = gaitgeo.solve_batch(leg, qa, qb)
    ref = jax.vmap(lambda a, b: gaitgeo.solve_geodesic(leg, a, b, throw=False))(qa, qb)
    assert batch.q.shape == (5, 33, 3)
    np.testing.assert_allclose(batch.q, ref.q, atol=1e-12)
    before = dict(TRACES)
    gaitgeo.solve_batch(gaitgeo.models.swing_leg(masses=[3.0, 4.0, 5.0]), *_pairs(5))
    assert TRACES == before
    with pytest.raises(ValueError, match="same shape"):
        gaitgeo.solve_batch(leg, qa, qb[:3])


class _CoarseThenFine(gaitgeo.Shooting):
    """A composite in the manner of the default: a 3-step shooting for every row, this
    (8-step) shooting for the rows that it fails on."""

    @property
    def batch_passes(self):
        return gaitgeo.Shooting(steps=3), self


def test_solve_batch_solves_the_failed_rows_again_compacted():
    leg = gaitgeo.models.swing_leg()
    rng = np.random.default_rng(5)  # its own draw: the case must be a mix
    qa = jnp.asarray(QA_LEG + 0.01 * rng.normal(size=(12, 3)))
    qb = jnp.asarray(QB_LEG + 0.01 * rng.normal(size=(12, 3)))
    qb = qb.at[::3].add(jnp.array([0.6, -0.5, 0.4]))  # longer paths: 3 steps are too few
    coarse = gaitgeo.solve_batch(leg, qa, qb, gaitgeo.Shooting(steps=3))
    fine = gaitgeo.solve_batch(leg, qa, qb, gaitgeo.Shooting())
    both = gaitgeo.solve_batch(leg, qa, qb, _CoarseThenFine())
    failed = ~np.asarray(coarse.success)
    assert failed.any() and (~failed).any()  # the case is a mix
    assert np.asarray(fine.success).all() and np.asarray(both.success).all()
    # The rows the first pass solved are its answers; the others are the fine method's.
    np.testing.assert_array_equal(np.asarray(both.q)[~failed], np.asarray(coarse.q)[~failed])
    np.testing.assert_allclose(np.asarray(both.q)[failed], np.asarray(fine.q)[failed], atol=1e-12)


@eqx.filter_jit
def _first(x):
    count_trace("pipeline_first")
    return jnp.sin(x), jnp.asarray(2.0)  # weakly typed: its placeholder must be too


@eqx.filter_jit
def _second(pair, n: int):
    count_trace("pipeline_second")
    y, w = pair
    return jnp.cumsum(y * w)[:n]


@eqx.filter_jit
def _third(pair, z):
    count_trace("pipeline_third")
    return pair[0][: z.shape[0]] + z


def test_compile_pipeline_compiles_what_the_chain_then_runs():
    # Three programs that feed each other, compiled ahead from placeholders of the
    # shapes between them; the chain run afterwards traces, lowers and compiles nothing.
    x = jnp.linspace(0.0, 1.0, 7)
    events = []

    def record(event, seconds, **_):
        if event.startswith("/jax/core/compile/"):
            events.append(event)

    before = dict(TRACES)
    compile_pipeline(
        (_first, lambda: (x,)),
        (_second, lambda pair: (pair, 4)),
        (_third, lambda pair, z: (pair, z)),
    )
    for name in ("pipeline_first", "pipeline_second", "pipeline_third"):
        assert TRACES[name] - before.get(name, 0) == 1, name
    jax.monitoring.register_event_duration_secs_listener(record)
    try:
        pair = _first(x)
        out = _third(pair, _second(pair, 4))
    finally:
        jax.monitoring.unregister_event_duration_listener(record)
    assert events == []
    for name in ("pipeline_first", "pipeline_second", "pipeline_third"):
        assert TRACES[name] - before.get(name, 0) == 1, name
    np.testing.assert_allclose(out, np.sin(x[:4]) + np.cumsum(2.0 * np.sin(x))[:4])
