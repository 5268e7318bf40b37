"""The augmented-Lagrangian terms of inequality constraints `g >= 0` at a set of
points, shared by the constrained geodesic ([`gaitgeo.ConstrainedEnergy`][]) and the
constrained least effort (`optimal.minimum_effort(..., constraints=...)`): the
multipliers' state, the terms and their derivatives, and the margins with their
Jacobians at many points."""

import equinox as eqx
import jax
import jax.numpy as jnp

from .._custom_types import Array, Scalar
from .base import constraint_values


class Multipliers(eqx.Module):
    """The augmented Lagrangian's state at its points: multipliers `lam` `(N, p)`, the
    tightening `offset` `(N, p)` (in the constraints' units) subtracted from the
    margins, and the penalty `rho` (a scalar; the smooth terms also take one per
    margin, `(p,)`)."""

    lam: Array
    offset: Array
    rho: Scalar


def values(constraints, q: Array, s: Array) -> Array:
    """Margins at many points: `q` `(..., n)`, `s` `(...)` -> `(..., p)`."""
    flat = jax.vmap(lambda x, t: constraint_values(constraints, x, t))(
        q.reshape(-1, q.shape[-1]), s.reshape(-1)
    )
    return flat.reshape(s.shape + flat.shape[-1:])


def penalty(c: Array, lam: Array, rho: Scalar) -> Array:
    """The augmented-Lagrangian term of an inequality `c >= 0`: `−λc + ρc²/2` up to
    `c = λ/ρ`, constant beyond (written with `min`, so no branch is ever non-finite)."""
    cc = jnp.minimum(c, lam / rho)
    return -lam * cc + 0.5 * rho * cc**2


def penalties(margins: Array, mask: Array, state: Multipliers) -> Scalar:
    """The augmented-Lagrangian terms of the margins `(N, p)` at the points that `mask`
    `(N,)` keeps (offsets not taken off)."""
    c = margins - state.offset
    return jnp.sum(mask[:, None] * penalty(c, state.lam, state.rho))


def penalty_blocks(c: Array, jac: Array, mask: Array, state: Multipliers):
    """The gradient `(N, n)` and Gauss–Newton Hessian blocks `(N, n, n)` of the
    augmented-Lagrangian terms at margins `c` `(N, p)` (offsets taken off) with
    Jacobians `jac` `(N, p, n)`: `−w ∇g` and `ρ [g < λ/ρ] ∇g ∇gᵀ`, `w = max(0, λ − ρ g)`;
    also the weights `w`."""
    w = jnp.maximum(0.0, state.lam - state.rho * c)
    on = (c < state.lam / state.rho).astype(c.dtype)
    grad = -jnp.einsum("kp,kpn->kn", w, jac)
    hess = state.rho * jnp.einsum("kpa,kp,kpb->kab", jac, on, jac)
    return grad * mask[:, None], hess * mask[:, None, None], w


def margins_and_jacobians(constraints, z: Array, s: Array) -> tuple[Array, Array]:
    """The margins at the points `z` `(N, n)`, `s` `(N,)`, `(N, p)`, and their
    Jacobians `(N, p, n)`, at once."""

    def point(q, t):
        def margins(x):
            g = constraint_values(constraints, x, t)
            return g, g

        return jax.jacfwd(margins, has_aux=True)(q)

    jac, c = jax.vmap(point)(z, s)
    return c, jac


def multiplier_curvature(constraints, z: Array, s: Array, w: Array) -> Array:
    """`Σ_p w_p ∇²g_p` at each point `(N, n, n)`: the multipliers' curvature, which
    the exact Hessian of the augmented-Lagrangian terms subtracts from the
    Gauss–Newton blocks."""

    def curvature(q, t, wk):
        return jax.hessian(lambda x: jnp.dot(wk, constraint_values(constraints, x, t)))(q)

    return jax.vmap(curvature)(z, s, w)


def tighten(
    raised_before: Array,
    margin: Array,
    near: Array,
    where: Array,
    ctol: float,
    first: float = 2.0,
    later: float = 4.0,
) -> Array:
    """How far to raise each point's constraint (`(N, p)`, zero except `where`) to
    close the dip `near` beside it: from the node's current `margin` above its
    constraint (so that a node with slack moves too), by `first` times the dip the
    first time and `later` times after (the constrained geodesic's defaults: there a
    raise also moves the neighbours' interpolant, and closed only 0.2–0.6 of the dip
    per unit on the G1's sole, 0.5 on the disc; raised twice the dip each time, a sole
    took 20 outer iterations; four times from the start, the disc's arc rose 5x higher
    than needed)."""
    factor = jnp.where(raised_before > 0, later, first)
    return jnp.where(where, jnp.maximum(margin, 0.0) + factor * near + ctol, 0.0)


#: Where the smooth penalty's exponential turns into its quadratic extrapolation.
_KNEE = 10.0


def _phi(t: Array) -> tuple[Array, Array, Array]:
    """`φ(t) = eᵗ − 1` up to `t = _KNEE`, its quadratic extrapolation beyond (twice
    continuously differentiable, convex, `φ(0) = 0`, `φ'(0) = 1`): `(φ, φ', φ'')`."""
    k = jnp.minimum(t, _KNEE)
    e = jnp.exp(k)
    over = t - k
    return e * (1.0 + over + 0.5 * over**2) - 1.0, e * (1.0 + over), e


def smooth_penalty(c: Array, lam: Array, rho: Scalar) -> Array:
    """The smooth multiplier term of an inequality `c >= 0` (the exponential method
    of multipliers, Kort & Bertsekas 1972, with a quadratic extrapolation as in Ben-Tal
    & Zibulevsky's penalty/barrier multipliers, 1997): `(λ/ρ) φ(−ρc)`. Twice
    continuously differentiable everywhere, so Newton's model sees a constraint
    turning on before a step crosses it (the quadratic term of `penalty` has a kink
    there); its slope at `c` is `−λφ'(−ρc)`, the next multiplier."""
    return (lam / rho) * _phi(-rho * c)[0]


def smooth_penalty_blocks(c: Array, jac: Array, state: Multipliers):
    """The gradient `(N, n)` and Gauss–Newton Hessian blocks `(N, n, n)` of the
    smooth terms at margins `c` `(N, p)` (offsets taken off) with Jacobians `jac`
    `(N, p, n)`: `−w ∇g` and `λρφ''(−ρg) ∇g ∇gᵀ`, `w = λφ'(−ρg)`; also `w`."""
    _, d1, d2 = _phi(-state.rho * c)
    w = state.lam * d1  # smooth_weights
    grad = -jnp.einsum("kp,kpn->kn", w, jac)
    hess = jnp.einsum("kpa,kp,kpb->kab", jac, state.lam * state.rho * d2, jac)
    return grad, hess, w


def smooth_multipliers(c: Array, state: Multipliers) -> Array:
    """The next multipliers of the smooth terms at margins `c` (offsets taken off):
    `λφ'(−ρc)`, the terms' slope, kept within `[1e-3 λ, 100 λ]` (Ben-Tal &
    Zibulevsky's safeguard) and at least `1e-8` of the largest: a constraint that is
    inside by far has its multiplier shrink a thousandfold per update, but never below
    that floor, so that it can hold again after a later tightening (one whose
    multiplier had decayed to 1e-20 could not: its violation stalled at 9e-5 m while
    `ρ` grew to 1e11)."""
    lam = jnp.clip(smooth_weights(c, state), 1e-3 * state.lam, 100.0 * state.lam)
    return jnp.maximum(lam, 1e-8 * jnp.max(lam))


def smooth_weights(c: Array, state: Multipliers) -> Array:
    """The smooth terms' slopes `λφ'(−ρc)` at margins `c` (offsets taken off): the
    multipliers for which the solve's point is stationary, before the safeguard of
    `smooth_multipliers` (complementarity is measured on these)."""
    return state.lam * _phi(-state.rho * c)[1]
