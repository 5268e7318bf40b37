"""Small dense symmetric positive-definite solves, written for batches of tiny matrices.

The geodesic right-hand side solves one `n x n` SPD system per evaluation, with `n`
the number of joints (2 to ~12). Under `vmap`, XLA on CPU lowers
`jnp.linalg.cholesky` to one LAPACK call per matrix, which for 4096 3x3 systems is
about 30x slower than the same factorisation written out element by element, where
XLA fuses the whole batch into a few vectorised loops. For `n <= _UNROLL_MAX` we
therefore write an `L D Lᵀ` factorisation out; larger systems use LAPACK.
"""

import jax.numpy as jnp
import jax.scipy.linalg as jsl

from .._custom_types import Array, BoolScalar, Matrix

_UNROLL_MAX = 12


def _ldl_unrolled(m: Matrix) -> tuple[list[list[Array]], list[Array], list[Array]]:
    """`m = L D Lᵀ` written out: unit lower `L`, pivots `d` and their reciprocals.

    No square roots and one division per pivot: under `vmap` XLA fuses this into far
    fewer loops than a Cholesky factorisation (whose square roots and divisions each
    feed several consumers, so each gets a loop of its own).
    """
    n = m.shape[-1]
    lower: list[list[Array]] = [[None] * n for _ in range(n)]  # type: ignore[list-item]
    d: list[Array] = [None] * n  # type: ignore[list-item]
    dinv: list[Array] = [None] * n  # type: ignore[list-item]
    for j in range(n):
        dj = m[j, j]
        for k in range(j):
            dj = dj - lower[j][k] * lower[j][k] * d[k]
        d[j] = dj
        dinv[j] = 1.0 / dj
        for i in range(j + 1, n):
            s = m[i, j]
            for k in range(j):
                s = s - lower[i][k] * lower[j][k] * d[k]
            lower[i][j] = s * dinv[j]
    return lower, d, dinv


def spd_solve(m: Matrix, b: Array) -> Array:
    """Solve `m x = b` for a symmetric positive-definite `m` (`b` of shape `(n,)` or
    `(n, k)`), by an `L D Lᵀ` factorisation written out for `n <= 12`, LAPACK above.

    Where `m` is not positive definite the result is meaningless (it may be finite:
    `L D Lᵀ` does not fail on indefinite matrices); callers check
    [`is_positive_definite`][].
    """
    n = m.shape[-1]
    if n > _UNROLL_MAX:
        factor = jsl.cho_factor(m, lower=True)
        return jsl.cho_solve(factor, b)
    lower, _, dinv = _ldl_unrolled(m)
    y: list[Array] = [None] * n  # type: ignore[list-item]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s = s - lower[i][k] * y[k]
        y[i] = s
    x: list[Array] = [None] * n  # type: ignore[list-item]
    for i in reversed(range(n)):
        s = y[i] * dinv[i]
        for k in range(i + 1, n):
            s = s - lower[k][i] * x[k]
        x[i] = s
    return jnp.stack(x)


def small_matvec(a: Matrix, x: Array) -> Array:
    """`a @ x` written out for small `a`: elementwise products XLA fuses with their
    neighbours, where a batched `dot` of 3x3 blocks is a separate, slow kernel."""
    rows, cols = a.shape
    if cols > _UNROLL_MAX:
        return a @ x
    return jnp.stack([sum(a[i, j] * x[j] for j in range(cols)) for i in range(rows)])


def is_positive_definite(m: Matrix) -> BoolScalar:
    """True where every pivot of `m` is finite and strictly positive."""
    n = m.shape[-1]
    if n > _UNROLL_MAX:
        lower = jnp.linalg.cholesky(m)
        diag = jnp.diagonal(lower)
    else:
        _, d, _ = _ldl_unrolled(m)
        diag = jnp.stack(d)
    return jnp.all(jnp.isfinite(diag) & (diag > 0))


def safe_sqrt(x: Array) -> Array:
    """`sqrt(x)` with a finite (zero) derivative at `x = 0`."""
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def small_inverse(m: Array) -> Array:
    """The inverse of a small square matrix (a Newton Jacobian of a few joints).

    For `n <= 8` as `(mᵀm)⁻¹ mᵀ` by [`spd_solve`][]'s written-out Cholesky
    factorisation: it fuses into a few vectorised loops under `vmap`, where
    LAPACK's pivoted LU runs one call per matrix. It squares the condition number, which
    is harmless for the well-conditioned shooting Jacobians it serves; a singular `m`
    gives non-finite entries, which callers check.
    """
    if m.shape[-1] > _UNROLL_MAX:
        return jnp.linalg.inv(m)
    return spd_solve(m.T @ m, m.T)
