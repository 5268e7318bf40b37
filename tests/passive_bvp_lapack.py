"""The one-device passive-BVP hang, as a script (nineteenth session; the native stacks
are docs/backtraces/passive_bvp_hang.txt).

`passive_bvp` vmaps Levenberg–Marquardt over its starts, and its residual integrates
the forward dynamics, whose solve with `M(q)` was LAPACK's Cholesky (`cho_factor`,
`cho_solve`). With 32 starts the batched triangular solves pass jaxlib 0.10's chunking
threshold, and after the solve the program's independent evaluations of the path
(the misses, the grid, its accelerations) ran two such kernels at once on one device:
both workers of XLA's two-thread intra-op pool sat in `BlockingCounter::Wait ←
ParallelBatchMap ← TriMatrixEquationSolver ← lapack_dtrsm_ffi`, with no worker left to
run their chunks. The forward dynamics now solve with `spd_solve` (`L D Lᵀ` written
out, no LAPACK); `tests/test_jacobi.py` checks that its program holds no LAPACK call.

    python tests/passive_bvp_lapack.py      # prints one line per duration; hung before
"""

import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

import gaitgeo  # noqa: E402
from gaitgeo.models import SWING_LEG_STATE_0, SWING_LEG_STATE_1, swing_leg  # noqa: E402

leg = swing_leg()
qa, qb = jnp.asarray(SWING_LEG_STATE_0), jnp.asarray(SWING_LEG_STATE_1)
for duration in (0.3, 0.5, 1.0):
    t = time.perf_counter()
    found = gaitgeo.passive_bvp(leg, qa, qb, duration, starts=32, spread=2.0, max_steps=100)
    jax.block_until_ready(found.q)
    print(
        f"{duration} s: {int(found.converged.sum())} of 32 starts converged "
        f"({time.perf_counter() - t:.1f} s)",
        flush=True,
    )
