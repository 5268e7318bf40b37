"""The 3-link floor, printed beside every figure: machine speed here varies up to 4x
between sessions, so absolute targets are judged against it."""

import time

import jax
import jax.numpy as jnp
import numpy as np

import gaitgeo
from gaitgeo._flow.fixed_step import GeodesicField, rk_flow, tableau_of


def three_link_floor(batch: int = 4096, repeats: int = 5) -> float:
    """Integrations per second of one batched 8-step Dopri8 integration (one corrector
    iteration) of the paper's 3-link swing-leg geodesic, at `batch` rows on one device."""
    metric = gaitgeo.models.paper_swing_leg_metric()
    rng = np.random.default_rng(0)
    qa = jnp.asarray(gaitgeo.models.SWING_LEG_STATE_0 + 0.05 * rng.normal(size=(batch, 3)))
    v0 = jnp.asarray(0.3 * rng.normal(size=(batch, 3)))
    tab = tableau_of(gaitgeo.Shooting().solver)
    fn = jax.jit(
        jax.vmap(lambda a, v: rk_flow(GeodesicField(metric, True), a, v, 8, tab, save=True)[0])
    )
    return batch / best_seconds(fn, (qa, v0), repeats)


def best_seconds(fn, args, repeats: int) -> float:
    """The best of `repeats` timed calls of `fn(*args)`, after one untimed (compiling)."""
    jax.block_until_ready(fn(*args))
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return best
