"""A planar chain's inverse dynamics and its first and second derivatives in closed
form, on arrays of components (`PlanarChain.torque_derivatives`).

With absolute angles `φ = Uᵀq` (`φ_a = θ_1 + … + θ_a`, and `ω`, `α` likewise from `q̇`,
`q̈`), the torques are suffix sums `τ_k = Σ_{a ≥ k} σ_a` of the links' generalised
forces

    σ_a = Σ_b W_ab (α_b cos(φ_a − φ_b) + ω_b² sin(φ_a − φ_b)) + g m_a sin φ_a + I_a α_a,

where `W_ab = Σ_i m_i w_ia w_ib` and `m_a = Σ_i m_i w_ia` are constants of the chain
(`w_ib`: `l_b` for the links between the base and link `i`, `g_i` for link `i`
itself). `σ` is linear in `α`, quadratic in `ω` and trigonometric in `φ`, so its
Jacobian and the curvature `Σ_a C_a ∇²σ_a` (`C_a = Σ_{k ≤ a} c_k`: the suffix sums'
transpose applied to the weights) are a few products of `cos(φ_a − φ_b)`,
`sin(φ_a − φ_b)` and the rates; the change to relative angles is a suffix sum on each
side.

Every quantity is an array `(n, points)` (per link) or `(n, n, points)` (per pair of
links), the points last, so that XLA:CPU sees elementwise code and small reductions
over the points (no tiny batched `dot`s). The sines and
cosines are computed once and stored ([`stored`][]): the legacy loop emitter otherwise
recomputes them inside every consumer fusion, for every element, which made them three
quarters of the time.
"""

import jax.numpy as jnp
import numpy as np

from .._custom_types import Array
from ._base import TorqueDerivatives


def stored(x: Array) -> Array:
    """`x`, in a buffer of its own: a reduction, which XLA:CPU does not fuse into its
    consumers, so that an expensive elementwise producer (a sine) is evaluated once
    rather than once per element of every fusion that reads it. `max(x, x − 1) = x`
    exactly; its derivative is `x`'s."""
    return jnp.max(jnp.stack([x, x - 1]), axis=0)


def _relative(matrix: Array) -> Array:
    """`Σ_{a ≥ k} Σ_{x ≥ j} matrix[a, x]`, `(n, n, points)`: a derivative in absolute
    angles (or rates) on both sides as one in relative ones."""
    n = matrix.shape[0]
    later = jnp.asarray(np.triu(np.ones((n, n))), matrix.dtype)  # later[k, a] = [a ≥ k]
    rows = jnp.sum(later[:, :, None, None] * matrix[None], axis=1)
    return jnp.sum(later[None, :, :, None] * rows[:, None], axis=2)


def _diagonal(v: Array) -> Array:
    """`(n, points)` on the diagonal of `(n, n, points)`."""
    n = v.shape[0]
    return jnp.asarray(np.eye(n), v.dtype)[:, :, None] * v[None]


class _Chain:
    """The trigonometric table and rates of one chain at many states, shared by the
    torques, their Jacobian and their curvature: arrays `(n, points)` for links and
    `(n, n, points)` for pairs of links `(x, y)`."""

    def __init__(self, chain, states: Array):
        n = states.shape[-1]
        x = jnp.moveaxis(states, 0, -1)  # (3, n, points): q, q̇, q̈
        earlier = jnp.asarray(np.tril(np.ones((n, n))), x.dtype)  # [b ≤ a]
        phi, self.om, self.al = jnp.sum(earlier[None, :, :, None] * x[:, None], axis=2)
        trig = stored(jnp.stack([jnp.sin(phi), jnp.cos(phi)]))
        s, c = trig[0], trig[1]
        self.s, self.c = s, c
        self.cos = c[:, None] * c[None] + s[:, None] * s[None]  # cos(φ_x − φ_y)
        self.sin = s[:, None] * c[None] - c[:, None] * s[None]  # sin(φ_x − φ_y)
        idx = np.arange(n)
        i, b = idx[:, None], idx[None, :]
        arm = jnp.where(b < i, chain.lengths[None, :], 0.0) + jnp.where(
            b == i, chain.com_offsets[:, None], 0.0
        )  # w_ib
        W = jnp.einsum("i,ix,iy->xy", chain.masses, arm, arm)
        self.W = W[:, :, None]
        self.mg = (chain.gravity * (chain.masses @ arm))[:, None]
        self.inertias = chain.inertias[:, None]
        self.off = jnp.asarray(1.0 - np.eye(n), x.dtype)[:, :, None]

    def forces(self) -> Array:
        """`σ_a`, `(n, points)` (the torques are their suffix sums)."""
        om2 = self.om**2
        pair = self.W * (self.al[None] * self.cos + om2[None] * self.sin)
        return jnp.sum(pair, axis=1) + self.mg * self.s + self.inertias * self.al

    def jacobian(self) -> Array:
        """`∂τ_k/∂(q, q̇, q̈)_j`, `(n, 3, n, points)`."""
        W, off = self.W, self.off
        om2 = self.om**2
        slope = W * (om2[None] * self.cos - self.al[None] * self.sin)  # ∂σ_x/∂(φ_x − φ_y)
        dphi = _diagonal(jnp.sum(off * slope, axis=1) + self.mg * self.c) - off * slope
        dom = 2 * W * self.om[None] * self.sin
        dal = off * W * self.cos + _diagonal(W[:, :, 0].diagonal()[:, None] + self.inertias)
        return jnp.stack([_relative(dphi), _relative(dom), _relative(dal)], axis=1)

    def curvature(self, weights: Array) -> Array:
        """`Σ_k c_k ∇²τ_k` in `(q, q̇, q̈)`, `(3, n, 3, n, points)`, for weights `c`
        `(n, points)`."""
        n = weights.shape[0]
        earlier = jnp.asarray(np.tril(np.ones((n, n))), weights.dtype)
        C = jnp.sum(earlier[:, :, None] * weights[None], axis=1)  # Σ_k c_k τ_k = Σ_a C_a σ_a
        K = C[:, None] * self.W
        ks, kc = self.off * K * self.sin, self.off * K * self.cos  # x ≠ y
        # (φ_x, α_y), (φ_x, ω_y), (ω_x, ω_y) and (φ_x, φ_y) in absolute coordinates
        pa = _diagonal(jnp.sum(ks, axis=0)) - ks
        pw = 2 * self.om[None] * (kc - _diagonal(jnp.sum(kc, axis=0)))
        ww = _diagonal(2 * jnp.sum(ks, axis=0))
        bend = -K * (self.al[None] * self.cos + (self.om**2)[None] * self.sin)
        pair = self.off * (bend + jnp.swapaxes(bend, 0, 1))
        pp = _diagonal(jnp.sum(pair, axis=1) - C * self.mg * self.s) - pair
        tpp, tpw, tpa, tww = (_relative(m) for m in (pp, pw, pa, ww))
        none = jnp.zeros_like(tpp)
        rows = [
            [tpp, tpw, tpa],
            [jnp.swapaxes(tpw, 0, 1), tww, none],
            [jnp.swapaxes(tpa, 0, 1), none, none],
        ]
        return jnp.stack([jnp.stack(row, axis=1) for row in rows])


def chain_torque_derivatives(chain, states: Array) -> TorqueDerivatives:
    """[`TorqueDerivatives`][gaitgeo.models.TorqueDerivatives] of a
    [`gaitgeo.models.PlanarChain`][] at `states` `(points, 3, n)`, in closed form."""
    terms = _Chain(chain, states)
    later = jnp.asarray(np.triu(np.ones((terms.s.shape[0],) * 2)), states.dtype)
    torque = jnp.sum(later[:, :, None] * terms.forces()[None], axis=1).T
    jacobian = jnp.moveaxis(terms.jacobian(), -1, 0)

    def curvature(weights: Array) -> Array:
        return jnp.moveaxis(terms.curvature(weights.T), -1, 0)

    return TorqueDerivatives(torque, jacobian, curvature)
