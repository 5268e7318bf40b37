"""A zoo of metrics with known geodesics, and small numerical helpers."""

import jax.numpy as jnp
import numpy as np

import gaitgeo

QA_LEG = np.array([-0.50, 1.03, -0.49])
QB_LEG = np.array([-0.80, 1.24, -0.41])
# Reference values from ../shared/paper/NOTES.md (two independent solvers, 1e-11).
REF_V0 = np.array([-0.3128468187, 0.3057369265, -0.1085659512])
REF_MID = np.array([-0.6530107973, 1.1583019492, -0.4964550609])
REF_V1 = np.array([-0.2873513420, 0.1156185965, 0.2706975626])
REF_LENGTH = 0.1990327950
REF_ENERGY = 0.0396140535


def _flat(q, params):
    return params["A"]


def flat_metric(a):
    """A constant SPD metric: geodesics are straight lines, E = Δᵀ A Δ."""
    return gaitgeo.Metric(_flat, {"A": jnp.asarray(a)})


def _sphere(q, params):
    theta, phi = q
    r = params["radius"]
    return r**2 * jnp.diag(jnp.stack([jnp.ones_like(theta), jnp.sin(theta) ** 2]))


def sphere_metric(radius=1.0):
    """Round sphere in (colatitude θ, longitude φ): great-circle distances in closed form."""
    return gaitgeo.Metric(
        _sphere, {"radius": jnp.asarray(radius)}, domain=lambda q, p: jnp.sin(q[0]) > 0
    )


def sphere_distance(qa, qb, radius=1.0):
    def unit(q):
        t, p = q
        return np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])

    return radius * np.arccos(np.clip(unit(qa) @ unit(qb), -1.0, 1.0))


def lipm_line_error(geo, qa, qb):
    """Max distance between the geodesic's nodes and the Cartesian chord, parametrised."""
    model = gaitgeo.models.lipm2d()
    xa, xb = model.cartesian(jnp.asarray(qa)), model.cartesian(jnp.asarray(qb))
    exact = xa + geo.s[:, None] * (xb - xa)
    return float(jnp.max(jnp.abs(model.cartesian(geo.q) - exact)))


def finite_difference(f, x, eps=1e-6):
    """Central finite-difference gradient of a scalar function."""
    x = np.asarray(x, dtype=float)
    g = np.zeros_like(x)
    for i in np.ndindex(x.shape):
        e = np.zeros_like(x)
        e[i] = eps
        g[i] = (float(f(jnp.asarray(x + e))) - float(f(jnp.asarray(x - e)))) / (2 * eps)
    return g
