"""`solve_geodesic`: the boundary value problem, with validation and error handling."""

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._ahead import Program
from ._checks import check_config, check_pair, raise_if_failed, screen_inputs, screened_result
from ._constraints.base import AbstractConstraint
from ._custom_types import Config, Velocity
from ._geometry.metric import Metric
from ._sharding import RowLayout, padded_rows, row_sharding
from ._solution import RESULTS, Geodesic
from ._solver.base import AbstractGeodesicSolver
from ._solver.constrained import ConstrainedEnergy
from ._solver.warm_start import WarmStartShooting
from ._trace import count_trace, is_traced
from .models._base import as_metric


def solve_geodesic(
    metric: Metric,
    qa: Config,
    qb: Config,
    method: AbstractGeodesicSolver | None = None,
    *,
    v_guess: Velocity | None = None,
    constraints: Sequence[AbstractConstraint] | AbstractConstraint | None = None,
    throw: bool = True,
) -> Geodesic:
    """The geodesic from `qa` (at `s = 0`) to `qb` (at `s = 1`).

    **Arguments:**

    - `metric`: a [`gaitgeo.Metric`][], or a robot model with a `.metric`.
    - `qa`, `qb`: boundary configurations, shape `(n,)` each.
    - `method`: [`gaitgeo.Shooting`][], [`gaitgeo.EnergyMinimisation`][], or
        [`gaitgeo.WarmStartShooting`][] (the default: a coarse energy minimisation
        warm-starts shooting, which is robust for long paths and accurate to the
        shooting tolerance).
    - `v_guess`: optional initial guess for `dq/ds` at `s = 0`.
    - `constraints`: constraints the path must keep ([`gaitgeo.Clearance`][],
        [`gaitgeo.Avoid`][], [`gaitgeo.JointLimits`][], ...): the shortest path that
        keeps them, by [`gaitgeo.ConstrainedEnergy`][] with its defaults (pass that
        as `method` instead to set its options).
    - `throw`: if true, raise when the solve fails (under `vmap`, when any element
        fails). If false, every element carries its own `result` and `success`, and
        a failing element does not change the others' answers.

    **Returns:**

    A [`gaitgeo.Geodesic`][].

    **Raises:**

    `ValueError` at trace time if the shapes of `qa`, `qb` and the metric disagree.
    With `throw=True`, a runtime error carrying the `RESULTS` message if the solve
    fails: NaN/inf input (`nonfinite`), a boundary state or path where the metric is
    not positive definite (`metric_not_positive_definite`), non-convergence.

    !!! example

        ```python
        import jax
        jax.config.update("jax_enable_x64", True)
        import jax.numpy as jnp
        import gaitgeo

        leg = gaitgeo.models.swing_leg()
        geo = gaitgeo.solve_geodesic(leg, jnp.array([-0.50, 1.03, -0.49]),
                                     jnp.array([-0.80, 1.24, -0.41]))
        geo.v0, geo.length, geo.success
        ```
    """
    geo = solve_program(metric, qa, qb, method, v_guess=v_guess, constraints=constraints)()
    return raise_if_failed(geo, "solve_geodesic") if throw else geo


def solve_program(
    metric: Metric,
    qa: Config,
    qb: Config,
    method: AbstractGeodesicSolver | None = None,
    *,
    v_guess: Velocity | None = None,
    constraints: Sequence[AbstractConstraint] | AbstractConstraint | None = None,
) -> Program:
    """The program that [`gaitgeo.solve_geodesic`][] runs for these arguments, not run:
    `.compile()` compiles it ahead (a [`gaitgeo.CompileAhead`][] thread), `()` runs it
    (and returns the `Geodesic` whatever its `result`, as with `throw=False`)."""
    method = with_constraints(method, constraints)
    return Program(compiled_solve, (as_metric(metric), qa, qb, method, v_guess))


def with_constraints(method, constraints) -> AbstractGeodesicSolver | None:
    """The method for `constraints=`: `ConstrainedEnergy(constraints)` when no method is
    given; a clear error when both are (a method of its own would ignore them)."""
    if constraints is None:
        return method
    if method is not None:
        raise ValueError(
            "Give the constraints either as `constraints=` (solved by ConstrainedEnergy "
            "with its defaults) or inside the method, ConstrainedEnergy(constraints, ...), "
            f"not both; got method={type(method).__name__}."
        )
    return ConstrainedEnergy(constraints)


def _method_or_default(method) -> AbstractGeodesicSolver:
    """`method`, `WarmStartShooting()` when it is `None`; a clear error if it is not a
    gaitgeo solver."""
    if method is None:
        return WarmStartShooting()
    if not isinstance(method, AbstractGeodesicSolver):
        raise TypeError(
            f"`method` must be a gaitgeo solver (Shooting, EnergyMinimisation, "
            f"WarmStartShooting), got {type(method).__name__}."
        )
    return method


@eqx.filter_jit
def compiled_solve(metric, qa, qb, method, v_guess) -> Geodesic:
    """The compiled solve: one trace per (metric function, shapes, dtypes, method).

    The interface for callers that compile their own program around solves (the
    design objectives): a metric, not a model, and no `throw`."""
    count_trace("solve_geodesic")

    method = _method_or_default(method)
    qa, qb = check_pair(metric, ("qa", "qb"), qa, qb)
    if v_guess is not None:
        v_guess = check_config("v_guess", v_guess, qa.shape[0])
    qa_safe, qb_safe, finite, verdict = screen_inputs(metric, qa, qb, other_is_config=True)
    active = finite & (verdict == RESULTS.successful)
    geo = method.solve(metric, qa_safe, qb_safe, active, v_guess)
    result = screened_result(geo.result, finite, verdict)
    return eqx.tree_at(lambda g: (g.result, g.success), geo, (result, result == RESULTS.successful))


def solve_batch(
    metric: Metric,
    qa,
    qb,
    method: AbstractGeodesicSolver | None = None,
    *,
    constraints: Sequence[AbstractConstraint] | AbstractConstraint | None = None,
    devices=None,
    chunk_size: int = 256,
    throw: bool = False,
) -> Geodesic:
    """Solve a batch of boundary value problems in one compiled call, its rows split
    over devices and, on each device, solved `chunk_size` rows at a time.

    `qa`, `qb` have shape `(rows, n)`; the result is a batched [`gaitgeo.Geodesic`][]
    (every field with a leading axis of `rows`); `constraints=` as for
    [`gaitgeo.solve_geodesic`][]. The same as
    `jax.vmap(lambda a, b: solve_geodesic(metric, a, b, method, throw=False))`, except
    that:

    - the rows are split over `devices` (default: all local devices), so that every
        device, and on CPU every core, gets a share. XLA's CPU backend otherwise runs a
        vmapped batch of these small operations on one core; to have one CPU device per
        core, start the program with `gaitgeo.use_cpu_devices()` (the `gaitgeo`
        command line does this itself);
    - each device solves its rows in a loop over chunks of `chunk_size` (a vmap inside
        a `lax.map`), so that memory is bounded by the chunk, not the batch: XLA
        sizes the buffers of the default method's gated energy warm start whether it
        runs or not, 397 MiB per 512 rows on the G1's 6-joint leg (second derivatives
        of the tree's mass matrix), and the whole batch of 4,096 rows once held
        14.6 GB;
    - a composite method (the default, [`gaitgeo.WarmStartShooting`][]) runs in two
        passes ([`gaitgeo.AbstractGeodesicSolver.batch_passes`][]): its main shooting
        on every row, then the whole method on the rows that failed (but not on paths
        outside the joint limits, which no method mends), compacted into slabs of 8
        rows per device. Its extras (the energy warm start, the 64-step
        rescue) are gated, and a gate opens for every row of the slab it is in: in
        one pass, one hard row in 4,096 made its whole chunk pay for the rescue. The
        rows are the same method's answers either way, each within its tolerance.
        Under a transformation (`jit`, `grad`), where the failed rows are not known
        on the host, it is one pass of the whole method.

    Rows are padded (by repeating the last row) to a whole number of chunks on every
    device; the padding is dropped before returning. Compiled once per (metric
    function, shapes, method, devices, chunk; the second pass, once per method and
    devices). With the default `throw=False` every
    row carries its own `result`; `throw=True` raises if any row failed.
    """
    metric = as_metric(metric)
    qa, qb = jnp.asarray(qa), jnp.asarray(qb)
    if qa.ndim != 2 or qa.shape != qb.shape:
        raise ValueError(
            f"solve_batch needs qa and qb of the same shape (rows, n); got {qa.shape} and "
            f"{qb.shape}. For one problem use solve_geodesic."
        )
    if not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise ValueError(f"solve_batch(chunk_size=...) must be a positive int; got {chunk_size!r}.")
    devices = list(jax.local_devices() if devices is None else devices)
    method = _method_or_default(with_constraints(method, constraints))
    first, retry = method.batch_passes
    # Under a transformation: one pass of the whole method.
    if is_traced((metric, qa, qb)) or retry is None:
        geo = _solve_laid_out(metric, qa, qb, method, devices, chunk_size)
    else:
        geo = _solve_laid_out(metric, qa, qb, first, devices, chunk_size)
        geo = _retry_failed(metric, qa, qb, retry, geo, devices, chunk_size)
    return raise_if_failed(geo, "solve_batch") if throw else geo


#: Rows per device in each slab of a batch's second pass (one program for every retry).
_RETRY_ROWS_PER_DEVICE = 8


def _solve_laid_out(metric, qa, qb, method, devices, chunk_size) -> Geodesic:
    """Every row of `(qa, qb)` by `method`, in slabs of `devices x chunk` rows."""
    layout = RowLayout.of(qa.shape[0], len(devices), chunk_size)
    qa, qb = layout.stack(qa), layout.stack(qb)
    if len(devices) > 1:
        qa, qb = jax.device_put((qa, qb), row_sharding(devices, axis=1))
    return jax.tree.map(layout.unstack, _solve_rows(metric, qa, qb, method))


def _retry_failed(metric, qa, qb, retry, geo: Geodesic, devices, chunk_size) -> Geodesic:
    """The rows that failed in `geo`, solved again by `retry`, compacted into slabs of
    a fixed width (one compiled program whatever their number), and written back.

    A path outside the joint limits is not retried: it is the geodesic (a finer flow or
    another start finds the same one), and retrying the 49 such rows of 4,096 on the
    G1 leg (with its one other failed row) took longer than the first pass over all
    4,096."""
    retried = jnp.invert(geo.success) & (geo.result != RESULTS.joint_limits_exceeded)
    failed = np.flatnonzero(np.asarray(retried))
    if failed.size == 0:
        return geo
    per_device = min(_RETRY_ROWS_PER_DEVICE, chunk_size)
    width = len(devices) * per_device
    rows = failed[padded_rows(0, -(-failed.size // width) * width, failed.size)]
    slabs = [
        _solve_laid_out(metric, qa[idx], qb[idx], retry, devices, per_device)
        for idx in rows.reshape(-1, width)
    ]
    again = jax.tree.map(lambda *x: jnp.concatenate(x)[: failed.size], *slabs)
    return jax.tree.map(lambda a, b: a.at[failed].set(b), geo, again)


@eqx.filter_jit
def _solve_rows(metric, qa, qb, method) -> Geodesic:
    """One slab at a time (`lax.map`), its rows vmapped: the rows of a slab are split
    over the devices by the caller's sharding, and XLA partitions the vmap."""
    count_trace("solve_batch")

    def slab(pair):
        return jax.vmap(lambda a, b: compiled_solve(metric, a, b, method, None))(*pair)

    return jax.lax.map(slab, (qa, qb))
