"""Rows over devices: one XLA device per CPU core, with an intra-op thread pool that
cannot deadlock, and the one way gaitgeo lays a batch's rows out over devices
([`row_sharding`][], [`RowLayout`][], [`padded_rows`][]), used by
[`gaitgeo.solve_batch`][] and [`gaitgeo.sweep`][].

XLA's CPU backend runs a vmapped batch of small fused operations on one core; splitting
the host into several CPU devices (`jax_num_cpu_devices`) and the rows over them (a
`NamedSharding`, as [`gaitgeo.solve_batch`][] and [`gaitgeo.sweep`][] do) uses every core.

With more than one CPU device, jaxlib 0.10's LAPACK kernels (`eigh`, Cholesky, LU, the
triangular solve, ...) can deadlock the process. Each device's program runs its thunks on
one shared Eigen intra-op pool, whose size is the core count. A batched LAPACK kernel
whose batch is large enough (`jax::ParallelBatchMap`: more than ~2e5 flops in all) splits
the batch into chunks, schedules them on that same pool and blocks its worker on a
`BlockingCounter` until they finish. When every worker of the pool is blocked that way,
one per device running such a kernel at the same moment, no thread is left to run the
chunks, and the process stops with every thread idle (native stacks: docs/DESIGN.md,
"Dependability"). `--xla_cpu_multi_thread_eigen=false` does not help: it is not the
pool the FFI kernels use. The remedy that costs least is a pool with more workers
than the devices can block at once: [`use_cpu_devices`][] sizes it at twice the device
count, through the `NPROC` variable that XLA reads when it creates its CPU client.

The LAPACK routines themselves run on scipy's OpenBLAS (jaxlib calls it), which starts
its own threads, one per core, for a large enough factorisation. With one device per
core every core is busy already, and each device's OpenBLAS threads then compete for
them: at 64 nodes `optimal.minimum_effort_batch` on two devices ran at 0.62x one
device's speed, and at 1.63x it with OpenBLAS on one thread per call. So
[`use_cpu_devices`][] also sets `OPENBLAS_NUM_THREADS=1` (unless the user set it),
which OpenBLAS reads when it loads: scipy's LAPACK is loaded on the first LAPACK call.
"""

import os
from collections.abc import Sequence

import equinox as eqx
import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from ._custom_types import Array

# The pool's threads per CPU device: one may block in a LAPACK kernel, one runs chunks.
_POOL_THREADS_PER_DEVICE = 2


def use_cpu_devices(count: int | None = None) -> int:
    """Split the host into `count` CPU devices (default: one per core) and size XLA's
    intra-op thread pool so that LAPACK kernels running on every device at once cannot
    deadlock it (see the module docstring). Returns the device count.

    Call it first, before anything creates a JAX array: both settings take effect when
    JAX creates its CPU client. Afterwards it raises `RuntimeError`, unless the client
    already has `count` devices and a pool large enough (then it does nothing). An
    `NPROC` that the user set is kept if it is large enough. With several devices it
    also asks OpenBLAS (the LAPACK behind jaxlib's) for one thread per call
    (`OPENBLAS_NUM_THREADS=1`, where the user has not set it): the devices keep the
    cores busy, and OpenBLAS's own threads on top of them oversubscribe the cores.
    """
    count = int(count or os.cpu_count() or 1)
    if count < 1:
        raise ValueError(f"use_cpu_devices needs a positive device count; got {count}.")
    threads = _POOL_THREADS_PER_DEVICE * count
    user = os.environ.get("NPROC")
    if count > 1 and not (user is not None and user.isdigit() and int(user) >= threads):
        os.environ["NPROC"] = str(threads)  # read when the CPU client is created
    try:
        jax.config.update("jax_num_cpu_devices", count)
    except RuntimeError:  # the CPU client exists already: fine only if it is as asked
        _restore("NPROC", user)
        have, pool = jax.local_device_count("cpu"), _intra_op_threads()
        if have == count and (count == 1 or pool >= threads):
            return count
        raise RuntimeError(
            f"use_cpu_devices({count}) must run before JAX creates its CPU client; this "
            f"process already has {have} CPU device(s) with an intra-op pool of {pool} "
            f"thread(s). Call it at the top of the script or notebook, before any array."
        ) from None
    if count > 1:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # read when OpenBLAS loads
    return count


def _restore(name: str, value: str | None) -> None:
    if value is None:
        os.environ.pop(name, None)
    else:
        os.environ[name] = value


def _intra_op_threads() -> int:
    """The number of XLA intra-op pool workers alive in this process (their thread
    name is `tf_XLAEigen`), or -1 where `/proc` is not there."""
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return -1
    count = 0
    for tid in tasks:
        try:
            with open(f"/proc/self/task/{tid}/comm") as f:
                count += f.read().strip() == "tf_XLAEigen"
        except OSError:
            continue
    return count


def row_sharding(devices: Sequence, axis: int = 0):
    """Where to put arrays whose axis `axis` holds rows: a `NamedSharding` that splits it
    over `devices` (a one-axis `Mesh` named `rows`), or the device itself when there is
    one. XLA's SPMD partitioner then gives each device its slice of a vmapped program
    (computation follows the data)."""
    devices = list(devices)
    if len(devices) == 1:
        return devices[0]
    spec = P(*([None] * axis), "rows")
    return NamedSharding(Mesh(np.asarray(devices), ("rows",)), spec)


def padded_rows(start: int, size: int, rows: int) -> np.ndarray:
    """The row indices of a chunk `[start, start + size)` of a batch of `rows`, padded
    past the end by repeating the last row (so every chunk has one shape: one program)."""
    return np.minimum(np.arange(start, start + size), rows - 1)


class RowLayout(eqx.Module):
    """How a batch of `rows` is laid out: `steps` slabs of `devices x chunk` rows (one
    slab when the rows are few), each slab's rows split over the devices, so that each
    device solves `chunk` rows per step. Padding repeats the last row."""

    rows: int = eqx.field(static=True)
    steps: int = eqx.field(static=True)
    width: int = eqx.field(static=True)  # rows per slab: devices x chunk

    @classmethod
    def of(cls, rows: int, devices: int, chunk_size: int) -> "RowLayout":
        per_device = -(-rows // devices)
        chunk = min(chunk_size, per_device)
        steps = -(-per_device // chunk)
        return cls(rows, steps, devices * chunk)

    def stack(self, x: Array) -> Array:
        """`(rows, ...)` to `(steps, width, ...)`."""
        x = x[padded_rows(0, self.steps * self.width, self.rows)]
        return x.reshape(self.steps, self.width, *x.shape[1:])

    def unstack(self, x: Array) -> Array:
        """`(steps, width, ...)` back to `(rows, ...)`, the padding dropped."""
        return x.reshape(self.steps * self.width, *x.shape[2:])[: self.rows]


def map_rows(fn, shared, batch, devices: Sequence):
    """`fn(shared, row)` for every row of `batch` (its leaves' leading axis), one row
    after another on each device (`lax.map`: each row's loops stop on its own, where a
    vmapped loop runs every row as long as the slowest), the rows split over `devices`
    (`jax.shard_map`: each device maps over its own rows without waiting for the
    others). `shared` is what every row reads (its arrays replicated). Traced inside a
    jitted function, with the rows a multiple of the device count (laid out by
    [`row_sharding`][])."""

    def each(shared, batch):
        return jax.lax.map(lambda row: fn(shared, row), batch)

    devices = list(devices)
    if len(devices) == 1:
        return each(shared, batch)
    # The shared arrays enter as arguments: a shard_map body may not close over traced
    # values.
    arrays, static = eqx.partition(shared, eqx.is_array)

    def local(arrays, batch):
        return each(eqx.combine(arrays, static), batch)

    mesh = Mesh(np.asarray(devices), ("rows",))
    specs = (jax.tree.map(lambda _: P(), arrays), jax.tree.map(lambda _: P("rows"), batch))
    mapped = jax.shard_map(local, mesh=mesh, in_specs=specs, out_specs=P("rows"), check_vma=False)
    return mapped(arrays, batch)
