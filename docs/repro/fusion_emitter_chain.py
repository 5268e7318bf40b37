"""XLA:CPU's new fusion emitters: time exponential in the depth of a kinematic chain.

Recursive Newton–Euler (`gaitgeo.models._tree.inverse_dynamics`: elementwise code on
per-component arrays, no dots) over a chain of 1 to 6 revolute joints with alternating
axes, vmapped over 1024 states. Compare the time per state as the chain grows:

    XLA_FLAGS=--xla_cpu_use_fusion_emitters=true python docs/repro/fusion_emitter_chain.py
    XLA_FLAGS=--xla_cpu_use_fusion_emitters=false python docs/repro/fusion_emitter_chain.py

(`import gaitgeo` sets the second unless `XLA_FLAGS` names the flag; see
`gaitgeo/_xla_flags.py`.) With `--hlo DIR` it writes each depth's optimised HLO, for an
upstream report: the program's HLO grows linearly with the depth (~190 multiplies per
joint), and its run time with the new emitters grows 2-5x per joint.

jaxlib 0.10.2, 2-core x86-64 (fourth session), ns per state, new / legacy emitters:
depth 2: 203 / 203, 3: 1,174 / 412, 4: 2,668 / 575, 5: 6,281 / 669, 6: 12,034 / 1,329.
"""

import argparse
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

from gaitgeo.models import _tree  # noqa: E402

AXES = ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))


def chain(depth: int):
    tree = _tree.Tree(
        parents=tuple(range(-1, depth - 1)),
        revolute=(True,) * depth,
        axes=tuple(AXES[k % 3] for k in range(depth)),
        placements=(_tree.IDENTITY,) * depth,
    )
    rng = np.random.default_rng(0)
    a = rng.normal(size=(depth, 3, 3))
    bodies = _tree.Bodies(
        translations=jnp.asarray(np.tile([0.0, 0.05, -0.3], (depth, 1))),
        masses=jnp.asarray(rng.uniform(0.5, 2.0, depth)),
        coms=jnp.asarray(rng.normal(scale=0.05, size=(depth, 3))),
        inertias=jnp.asarray(0.01 * (a @ np.swapaxes(a, 1, 2) + np.eye(3))),
    )
    return tree, bodies


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hlo", type=pathlib.Path, help="write each depth's optimised HLO here")
    args = ap.parse_args()
    rows = 1024
    for depth in range(1, 7):
        tree, bodies = chain(depth)
        rng = np.random.default_rng(1)
        q = jnp.asarray(rng.normal(scale=0.3, size=(rows, depth)))
        v = jnp.asarray(rng.normal(size=(rows, depth)))
        f = jax.jit(jax.vmap(lambda q, v: _tree.inverse_dynamics(tree, bodies, q, v, None, None)))
        compiled = f.lower(q, v).compile()
        if args.hlo:
            args.hlo.mkdir(parents=True, exist_ok=True)
            (args.hlo / f"rnea_depth{depth}.txt").write_text(compiled.as_text())
        jax.block_until_ready(compiled(q, v))
        best = np.inf
        for _ in range(5):
            t = time.perf_counter()
            jax.block_until_ready(compiled(q, v))
            best = min(best, time.perf_counter() - t)
        print(f"depth {depth}: {best / rows * 1e9:10.1f} ns per state", flush=True)


if __name__ == "__main__":
    main()
