"""Small dense symmetric positive-definite solves, written for batches of tiny matrices.

The geodesic right-hand side solves one `n x n` SPD system per evaluation, with `n`
the number of joints (2 to ~12). Under `vmap`, XLA on CPU lowers
`jnp.linalg.cholesky` to one LAPACK call per matrix, which for 4096 3x3 systems is
about 30x slower than the same factorisation written out element by element, where
XLA fuses the whole batch into a few vectorised loops. For `n <= _UNROLL_MAX` we
therefore write the Cholesky factorisation out; larger systems use LAPACK.
"""

import jax.numpy as jnp
import jax.scipy.linalg as jsl

from ._custom_types import Array, BoolScalar, Matrix

_UNROLL_MAX = 8


def _cholesky_unrolled(m: Matrix) -> list[list[Array]]:
    n = m.shape[-1]
    lower: list[list[Array]] = [[None] * n for _ in range(n)]  # type: ignore[list-item]
    for j in range(n):
        d = m[j, j]
        for k in range(j):
            d = d - lower[j][k] ** 2
        lower[j][j] = jnp.sqrt(d)
        for i in range(j + 1, n):
            s = m[i, j]
            for k in range(j):
                s = s - lower[i][k] * lower[j][k]
            lower[i][j] = s / lower[j][j]
    return lower


def spd_solve(m: Matrix, b: Array) -> Array:
    """Solve `m x = b` for a symmetric positive-definite `m` by Cholesky.

    Where `m` is not positive definite the result contains NaN (a square root of a
    negative pivot), which callers detect with [`is_positive_definite`][].
    """
    n = m.shape[-1]
    if n > _UNROLL_MAX:
        factor = jsl.cho_factor(m, lower=True)
        return jsl.cho_solve(factor, b)
    lower = _cholesky_unrolled(m)
    y: list[Array] = [None] * n  # type: ignore[list-item]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s = s - lower[i][k] * y[k]
        y[i] = s / lower[i][i]
    x: list[Array] = [None] * n  # type: ignore[list-item]
    for i in reversed(range(n)):
        s = y[i]
        for k in range(i + 1, n):
            s = s - lower[k][i] * x[k]
        x[i] = s / lower[i][i]
    return jnp.stack(x)


def is_positive_definite(m: Matrix) -> BoolScalar:
    """True where every Cholesky pivot of `m` is finite and strictly positive."""
    n = m.shape[-1]
    if n > _UNROLL_MAX:
        lower = jnp.linalg.cholesky(m)
        diag = jnp.diagonal(lower)
    else:
        lower = _cholesky_unrolled(m)
        diag = jnp.stack([lower[i][i] for i in range(n)])
    return jnp.all(jnp.isfinite(diag) & (diag > 0))
