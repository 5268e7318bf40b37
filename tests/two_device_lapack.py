"""The two-device hang, as a script (run by tests/test_dependability.py in a subprocess
with a timeout, so that a hang fails the test instead of stalling the suite).

`minimum_effort` vmapped over rows split over two CPU devices calls LAPACK inside its
Newton loop. jaxlib 0.10's LAPACK kernels split a batch whose cost passes ~2e5 flops
into chunks queued on XLA's intra-op pool and block a pool worker until they are done.
- With a pool of one thread per core, one such kernel per device blocked every worker
  (the trust-region step's `eigh`, 16 rows at 16 nodes): `gaitgeo.use_cpu_devices(2)`
  sizes the pool at two workers per device.
- With two independent Cholesky factorisations per step (the sixth session's damped
  Newton, before they were one batched call), 64 rows at 16 nodes (32 matrices of
  42 x 42 per device) blocked all four workers.

It then solves the same problems with `optimal.minimum_effort_batch` (a `lax.map` per
device under `jax.shard_map`), which must give the same costs.

    python tests/two_device_lapack.py [rows] [nodes]   # prints "solved K of N" twice
"""

import sys

import jax

import gaitgeo

gaitgeo.use_cpu_devices(2)
jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax.sharding import Mesh, NamedSharding  # noqa: E402
from jax.sharding import PartitionSpec as P  # noqa: E402

from gaitgeo import RESULTS, optimal  # noqa: E402
from gaitgeo.models import SWING_LEG_STATE_0, SWING_LEG_STATE_1, swing_leg  # noqa: E402


def main(rows: int = 64, nodes: int = 16) -> None:
    leg = swing_leg()
    rng = np.random.default_rng(0)
    qa = SWING_LEG_STATE_0 + 0.1 * rng.normal(size=(rows, 3))
    qb = SWING_LEG_STATE_1 + 0.1 * rng.normal(size=(rows, 3))
    duration = rng.uniform(0.4, 1.0, size=rows)
    zero = jnp.zeros(3)

    def one(a, b, t):
        return optimal.minimum_effort(leg, a, b, t, va=zero, vb=zero, nodes=nodes)

    sharding = NamedSharding(Mesh(np.array(jax.devices()), ("rows",)), P("rows"))
    args = jax.device_put(tuple(jnp.asarray(x) for x in (qa, qb, duration)), sharding)
    out = jax.block_until_ready(jax.jit(jax.vmap(one))(*args))
    solved = int(np.sum(np.asarray(out.result == RESULTS.successful)))
    print(f"devices {len(jax.devices())}: solved {solved} of {rows}")
    # The batch planner on the same problems: each device maps over its own rows.
    batch = optimal.minimum_effort_batch(leg, qa, qb, duration, va=zero, vb=zero, nodes=nodes)
    same = np.allclose(np.asarray(batch.cost), np.asarray(out.cost), rtol=1e-9, atol=0)
    solved = int(np.sum(np.asarray(batch.result == RESULTS.successful)))
    print(f"batch planner: solved {solved} of {rows}, the vmapped costs: {same}")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
