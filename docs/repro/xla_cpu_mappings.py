"""Minimal reproducer, plain JAX (no gaitgeo), ready for an XLA report: XLA's CPU runtime
maps each compiled kernel's sections separately (three mappings per kernel) and keeps them
as long as the executable lives; a process that keeps compiling dies once it holds
vm.max_map_count mappings (65,530 by default on Debian), with SIGABRT from
llvm::report_fatal_error in RuntimeDyldImpl::emitSection ("Unable to allocate section
memory") while linking the next kernel (jaxlib 0.10.2, x86-64 Linux).

    python docs/repro/xla_cpu_mappings.py   # prints the count; ~110 programs to the crash

To see it in a minute, lower the limit first: `sysctl -w vm.max_map_count=8000`
(and restore it after). `jax.clear_caches()` returns the mappings.
"""

import time

import jax
import jax.numpy as jnp


def maps() -> int:
    with open("/proc/self/maps") as f:
        return sum(1 for _ in f)


def program(k):
    def f(x):  # 200 cumulative sums: XLA compiles each as a kernel of its own
        return jnp.stack([jnp.cumsum(x * (i + k), axis=0)[::2].sum() for i in range(200)])

    return jax.jit(f)


if __name__ == "__main__":
    limit = int(open("/proc/sys/vm/max_map_count").read())
    keep, t0 = [], time.perf_counter()
    for k in range(100000):
        f = program(k)
        f(jnp.ones((8, 8))).block_until_ready()
        keep.append(f)  # a long session keeps its compiled programs
        print(f"{k + 1} programs, {maps()} mappings of {limit}, {time.perf_counter() - t0:.0f} s")
