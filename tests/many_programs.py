"""Compile `count` distinct programs of ~60 kernels each and keep them all, as a long
session does (run by tests/test_dependability.py in a subprocess, with the mapping guard
set low through GAITGEO_MAP_FRACTION). Prints one line per program: its index, this
process's memory mappings, how often the guard freed the caches, and the result."""

import sys

import jax
import jax.numpy as jnp

import gaitgeo._resources as resources


def program(k):
    def f(x):  # 60 cumulative sums: loops that XLA compiles as kernels of their own
        return jnp.stack([jnp.cumsum(x * (i + k), axis=0)[::2].sum() for i in range(60)])

    return jax.jit(f)


def main(count: int) -> None:
    keep = []
    for k in range(count):
        f = program(k)
        value = float(f(jnp.ones((4, 4)))[3])
        keep.append(f)
        print(k, resources.mapping_count(), resources.GUARD.freed, value, flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]))
