"""Batch planning sweeps: `gaitgeo.sweep`, streamed in fixed-shape chunks, sharded, resumable.

Design:

- **One compiled program.** Every chunk has the same shape (`chunk_size` rows; the
  last one is padded by repeating its final row, and the padding is dropped before
  anything is returned or written), so the solver compiles once per sweep.
- **Devices.** With several devices, each chunk is split across a `Mesh` over them
  (a `NamedSharding` of the row axis); XLA partitions the vmapped solve so every
  device works on its own slice of rows.
- **Hosts.** With `jax.distributed.initialize()`, process `p` of `P` computes chunks
  `k ≡ p (mod P)` on its local devices and writes its own parts.
- **Nothing lost.** With a `checkpoint_dir`, each finished chunk is written as one
  part file by an atomic rename, next to a manifest that fingerprints the inputs and
  options; a later call with the same inputs skips the chunks already there.
"""

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _progress, optimal
from ._geometry.metric import Metric
from ._io import atomic_savez, atomic_write, fingerprint, is_stale_tmp, write_csv
from ._sharding import map_rows, padded_rows, row_sharding
from ._solution import RESULT_NAMES as RESULT_NAMES
from ._solution import result_code
from ._solve import solve_geodesic, with_constraints
from ._trace import count_trace
from .models._base import AbstractRobotModel, as_metric

#: Result code (int) -> name, e.g. 0 -> "successful".

MANIFEST = "manifest.json"
_FORMAT_VERSION = 1


def _joint_names(model, n):
    if isinstance(model, AbstractRobotModel) and model.n_joints == n:
        return tuple(model.joint_names)
    return tuple(f"q{i + 1}" for i in range(n))


@dataclass
class SweepResult:
    """The outcome of a sweep: plain NumPy columns, one row per (pair, parameter set).

    Columns: `row` (output row index), `pair` (input row), `param_set` (index into the
    parameter grid, 0 without one), `v0` `(rows, n)`, `length`, `energy`,
    `endpoint_error`, `iterations`, `result` (the [`gaitgeo.RESULTS`][] code),
    `result_name`, `success`, and `path` `(rows, k, n)` when paths were asked for.
    Rows are in input order: pair-major, then parameter set.
    """

    columns: dict[str, np.ndarray]
    joint_names: tuple[str, ...]
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.columns["row"])

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self.columns:
            return self.columns[name]
        return self.extra[name]

    @property
    def success(self) -> np.ndarray:
        return self.columns["success"]

    def counts(self) -> dict[str, int]:
        """Number of rows per result name."""
        names, counts = np.unique(self.columns["result_name"], return_counts=True)
        return {str(k): int(v) for k, v in zip(names, counts)}

    def flat_columns(self) -> dict[str, np.ndarray]:
        """Every column 1-D (for CSV and tables): extras first, then per-joint columns
        `v0_<joint>` and `path_<joint>_<node>`."""
        out = dict(self.extra)
        for k, v in self.columns.items():
            if k == "v0":
                for j, name in enumerate(self.joint_names):
                    out[f"v0_{name}"] = v[:, j]
            elif k == "path":
                for i in range(v.shape[1]):
                    for j, name in enumerate(self.joint_names):
                        out[f"path_{name}_{i}"] = v[:, i, j]
            else:
                out[k] = v
        return out

    def to_npz(self, path: str) -> None:
        """Write every column (arrays kept in their shapes) to an `.npz` file, atomically."""
        _atomic_savez(path, {**self.extra, **self.columns}, joint_names=self.joint_names)

    def to_csv(self, path: str) -> None:
        """Write a CSV with one row per result, full-precision floats, atomically."""
        write_csv(path, self.flat_columns())

    def to_pandas(self):
        """A `pandas.DataFrame` of [`flat_columns`][] (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.flat_columns())


def _atomic_savez(path, arrays, joint_names=None):
    extra = {} if joint_names is None else {"joint_names": np.asarray(joint_names)}
    atomic_savez(path, {**arrays, **extra})


# -- the compiled chunk solver -------------------------------------------------------


def _stack_param_sets(sets):
    params = [s if _is_params_pytree(s) else as_metric(s).params for s in sets]
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *params)


def _is_params_pytree(x):
    return not isinstance(x, Metric | AbstractRobotModel)


def _grid_size(grid) -> int:
    leaves = [x for x in jax.tree.leaves(grid) if eqx.is_array(x)]
    if not leaves:
        raise ValueError("params_grid has no array leaves to sweep over.")
    sizes = {x.shape[0] if x.ndim else None for x in leaves}
    if None in sizes or len(sizes) != 1:
        raise ValueError(
            "Every array leaf of params_grid needs the same leading axis (one entry per "
            f"parameter set); got leading sizes {sorted(s for s in sizes if s is not None)}"
            f"{' and scalars' if None in sizes else ''}."
        )
    return sizes.pop()


class _ChunkSolver(eqx.Module):
    metric: Metric
    method: object
    path_nodes: int = eqx.field(static=True)
    batched_params: bool = eqx.field(static=True)

    def one(self, params, qa, qb):
        metric = self.metric.with_params(params)
        geo = solve_geodesic(metric, qa, qb, self.method, throw=False)
        out = {
            "v0": geo.v0,
            "length": geo.length,
            "energy": geo.energy,
            "endpoint_error": geo.endpoint_error,
            "iterations": jnp.asarray(geo.iterations, jnp.int32),
            "result": result_code(geo.result),
            "success": geo.success,
        }
        if geo.clearance is not None:  # a constrained solve: its least margin, and where
            out["clearance"] = geo.clearance
            out["clearance_s"] = geo.clearance_s
        if self.path_nodes:
            s = jnp.linspace(0.0, 1.0, self.path_nodes, dtype=qa.dtype)
            out["path"] = geo.evaluate(s)
        return out

    def __call__(self, params, qa, qb):
        in_axes = (0 if self.batched_params else None, 0, 0)
        return jax.vmap(self.one, in_axes=in_axes)(params, qa, qb)


class _EffortChunkSolver(eqx.Module):
    """A chunk of least-effort problems: each row's rest-to-rest motion of least effort
    in its duration ([`gaitgeo.optimal.solve_with`][]), each device's rows one after
    another (`map_rows`: each row's Newton loop stops on its own), the chunk's rows
    split over `devices`."""

    options: optimal.EffortOptions
    path_nodes: int = eqx.field(static=True)
    batched_params: bool = eqx.field(static=True)
    devices: tuple = eqx.field(static=True)

    def one(self, shared, row):
        model, options = shared  # with a grid, the models' non-array part
        row_model, qa, qb, duration = row
        model = eqx.combine(row_model, model) if self.batched_params else model
        zero = jnp.zeros_like(qa)
        opt = optimal.solve_with(model, options, qa, qb, duration, zero, zero)
        out = {
            "duration": duration,
            "cost": opt.cost,
            "iterations": jnp.asarray(opt.iterations, jnp.int32),
            "coarse_iterations": jnp.asarray(opt.coarse_iterations, jnp.int32),
            "gradient_norm": opt.gradient_norm,
            "result": result_code(opt.result),
            "success": opt.success,
        }
        if self.path_nodes:
            t = jnp.linspace(0.0, 1.0, self.path_nodes, dtype=qa.dtype) * duration
            out["path"] = jax.vmap(opt.trajectory.position)(t)
        return out

    def __call__(self, params, qa, qb, duration):
        if self.batched_params:  # each row's model arrays, split over the rows
            arrays, static = eqx.partition(params, eqx.is_array)
            return map_rows(
                self.one, (static, self.options), (arrays, qa, qb, duration), self.devices
            )
        return map_rows(self.one, (params, self.options), (None, qa, qb, duration), self.devices)


@eqx.filter_jit
def _run_chunk(solver: _ChunkSolver | _EffortChunkSolver, params, qa, qb, *extra):
    """The chunk program: one module-level compiled function, so every sweep of the same
    metric function, method and chunk shape reuses it (a `jit` of a lambda built per
    sweep would compile anew each call). With several devices the inputs arrive split
    over a `Mesh` by a `NamedSharding` of the row axis and XLA's SPMD partitioner gives
    each device its slice of the vmapped solve (computation follows the data).
    (`shard_map` would let each device stop on its own rows, but lineax's structure
    checks fail under it in this JAX version.)"""
    count_trace("sweep_chunk")
    return solver(params, qa, qb, *extra)


# -- the sweep -------------------------------------------------------------------------


def _fingerprint(metric, qa, qb, grid, method, chunk_size, path_nodes) -> str:
    fn = f"{metric.fn.__module__}.{getattr(metric.fn, '__qualname__', metric.fn)}"
    options = f"v{_FORMAT_VERSION}|{chunk_size}|{path_nodes}|{qa.dtype}"
    # The method's arrays too: a constrained method's obstacles and heights print alike.
    leaves = jax.tree.leaves((metric.params, grid, eqx.filter(method, eqx.is_array)))
    return fingerprint(options, fn, repr(method), qa, qb, *leaves)


class SweepCheckpointError(RuntimeError):
    """A checkpoint folder belongs to a different sweep (other inputs or options)."""


def _prepare_checkpoint(directory, manifest, resume):
    os.makedirs(directory, exist_ok=True)
    path = os.path.join(directory, MANIFEST)
    if os.path.exists(path):
        with open(path) as f:
            old = json.load(f)
        if old != manifest:
            raise SweepCheckpointError(
                f"The checkpoint folder {directory} was written by a sweep with other "
                "inputs or options (its manifest differs); remove it or use another "
                "output path."
            )
        if not resume:
            raise SweepCheckpointError(
                f"The checkpoint folder {directory} already holds parts of this sweep; "
                "pass resume=True (--resume) to continue it."
            )
    else:
        atomic_write(path, lambda tmp: _dump_json(manifest, tmp))
    for name in os.listdir(directory):  # leftovers of writes that were killed
        if is_stale_tmp(name):
            try:
                os.remove(os.path.join(directory, name))
            except OSError:
                pass


def _dump_json(obj, path):
    with open(path, "w") as f:
        json.dump(obj, f, indent=1)


def part_path(directory, k):
    return os.path.join(directory, f"part-{k:08d}.npz")


def count_parts(directory) -> int:
    """Number of finished part files in a checkpoint folder."""
    if not os.path.isdir(directory):
        return 0
    return sum(
        f.startswith("part-") and f.endswith(".npz") and ".tmp-" not in f
        for f in os.listdir(directory)
    )


def _load_part(path):
    try:
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError):
        return None


#: The planners of `sweep(..., planner=...)`.
PLANNERS = ("geodesic", "least-effort")


def sweep(
    metric_or_model,
    qa,
    qb,
    *,
    planner: str = "geodesic",
    duration=None,
    cost: str | optimal.AbstractCost = "torque_sq",
    nodes: int = 32,
    method=None,
    constraints=None,
    params_grid=None,
    chunk_size: int = 1024,
    devices: Sequence | None = None,
    progress: bool = True,
    path_nodes: int = 0,
    checkpoint_dir: str | None = None,
    resume: bool = False,
    process_index: int | None = None,
    process_count: int | None = None,
) -> SweepResult:
    """Plan many motions between boundary configurations, in fixed-size chunks:
    geodesics of the kinetic-energy metric (default), or the rest-to-rest motions of
    least effort in given durations.

    **Arguments:**

    - `metric_or_model`: a [`gaitgeo.Metric`][] or a model with `.metric` (a robot
        model, [`gaitgeo.AbstractRobotModel`][], for `planner="least-effort"`).
    - `qa`, `qb`: boundary configurations, shape `(rows, n)` each.
    - `planner`: `"geodesic"` (default: the geodesic between each pair, with the
        columns below) or `"least-effort"`: each pair's rest-to-rest motion of least
        `cost` in its `duration`, under the full dynamics
        ([`gaitgeo.optimal.minimum_effort`][] at `nodes`, from its default coarse
        levels; each device's rows one after another, each stopping on its own), with
        columns `duration`, `cost`, `iterations`, `coarse_iterations`,
        `gradient_norm`, `result`, `result_name`, `success` and `path` (positions at
        `path_nodes` equally spaced times). `method` and `constraints` are the
        geodesic planner's; `params_grid` is then a list of robot models of one kind.
    - `duration`: seconds, a scalar or one per pair `(pairs,)`; for
        `planner="least-effort"` only.
    - `cost`, `nodes`: the least-effort planner's integrand and collocation nodes, as
        for [`gaitgeo.optimal.minimum_effort`][].
    - `method`: any gaitgeo solver (default: [`gaitgeo.solve_geodesic`][]'s).
    - `constraints`: constraints every row's path keeps (a swing foot's clearance,
        obstacles, joint limits), as for [`gaitgeo.solve_geodesic`][]: solved by
        [`gaitgeo.ConstrainedEnergy`][], with columns `clearance` (the least margin)
        and `clearance_s` (where it is).
    - `params_grid`: optional parameter sets to cross with every pair: either a list
        of models/metrics of the same kind as `metric_or_model` (e.g.
        `[get_model("swing-leg", m3=m) for m in masses]`), or a pytree like
        `metric.params` whose array leaves carry a leading axis of one entry per set.
        Output rows are pair-major: pair `i`, set `p` is row `i * P + p`.
    - `chunk_size`: rows per compiled call (rounded up to a multiple of the number of
        devices). Memory use is set by it, not by the number of rows.
    - `devices`: devices to shard each chunk over (default: every local device).
    - `progress`: show a progress bar (tqdm) with rows/s and failures so far.
    - `path_nodes`: if > 0, also return each path sampled at this many equally
        spaced `s` (column `path`, shape `(rows, path_nodes, n)`).
    - `checkpoint_dir`: write each finished chunk there (atomic renames, with a
        manifest); with `resume=True`, reuse the chunks already written.
    - `process_index`, `process_count`: multi-host sweeps (default from
        `jax.process_index()` / `jax.process_count()`): this process computes chunks
        `k ≡ process_index (mod process_count)` and returns only their rows.

    Rows that fail do not abort the sweep: each carries its `result` code.
    """
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r}.")
    metric = as_metric(metric_or_model)
    qa, qb = _check_pairs(metric, qa, qb, path_nodes)
    devices = list(jax.local_devices() if devices is None else devices)
    n_pairs = qa.shape[0]
    if planner == "least-effort":
        setup = _effort_setup(
            metric_or_model, qa, qb, duration, cost, nodes, method, constraints, params_grid,
            path_nodes, devices,
        )  # fmt: skip
    else:
        setup = _geodesic_setup(
            metric, qa, qb, duration, method, constraints, params_grid, path_nodes
        )
    solver, params, grid, n_sets, extra, fingerprint_of = setup
    rows = n_pairs * n_sets
    chunk = _chunk_size(chunk_size, rows, len(devices))
    pidx = jax.process_index() if process_index is None else process_index
    pcount = jax.process_count() if process_count is None else process_count
    n_chunks = -(-rows // chunk)
    mine = [k for k in range(n_chunks) if k % pcount == pidx]
    done = {}
    if checkpoint_dir is not None:
        manifest = {
            "format": _FORMAT_VERSION,
            "rows": rows,
            "pairs": n_pairs,
            "param_sets": n_sets,
            "chunk_size": chunk,
            "chunks": n_chunks,
            "fingerprint": fingerprint_of(chunk),
        }
        done = _resume(checkpoint_dir, manifest, resume, mine)
    chunks = _Chunks(
        solver, qa, qb, extra, params, grid, n_sets, chunk, rows, row_sharding(devices)
    )
    bar = _progress.bar(sum(chunks.rows_of(k) for k in mine), "sweep", progress, unit="rows")
    try:
        parts = _run_chunks(chunks, [k for k in mine if k not in done], done, bar, checkpoint_dir)
    finally:
        _progress.close(bar)
    return _assemble([parts[k] for k in sorted(parts)], _joint_names(metric_or_model, qa.shape[1]))


def _geodesic_setup(metric, qa, qb, duration, method, constraints, params_grid, path_nodes):
    """The geodesic planner's `(chunk solver, params, grid, sets, per-pair inputs, the
    checkpoint's fingerprint of the chunk size)`."""
    if duration is not None:
        raise ValueError(
            "duration is for planner='least-effort': a geodesic's timing is chosen after "
            "its path (gaitgeo.time_parametrize)."
        )
    method = with_constraints(method, constraints)
    grid, n_sets = _param_sets(params_grid)
    solver = _ChunkSolver(metric, method, int(path_nodes), grid is not None)

    def fingerprint_of(chunk: int) -> str:
        return _fingerprint(metric, qa, qb, grid, method, chunk, path_nodes)

    return solver, metric.params, grid, n_sets, (), fingerprint_of


def _effort_setup(
    model, qa, qb, duration, cost, nodes, method, constraints, params_grid, path_nodes, devices
):
    """The least-effort planner's `(chunk solver, model, stacked models, sets,
    (durations,), the checkpoint's fingerprint of the chunk size)`, every input checked
    before anything compiles."""
    if not isinstance(model, AbstractRobotModel):
        raise TypeError(
            "planner='least-effort' needs a robot model (gaitgeo.AbstractRobotModel) for "
            f"its dynamics, got {type(model).__name__}."
        )
    if method is not None or constraints is not None:
        raise ValueError(
            "method and constraints are the geodesic planner's; planner='least-effort' "
            "checks the robot's limits on each optimum (its result code) but enforces none."
        )
    if duration is None:
        raise ValueError("planner='least-effort' needs a duration (s): a scalar or one per pair.")
    durations = np.broadcast_to(np.asarray(duration, qa.dtype), (qa.shape[0],)).copy()
    bad = ~(np.isfinite(durations) & (durations > 0))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"duration must be positive and finite; pair {i} has {durations[i]}.")
    if params_grid is not None and not (
        isinstance(params_grid, list | tuple)
        and all(isinstance(m, type(model)) for m in params_grid)
    ):
        raise TypeError(
            f"with planner='least-effort', params_grid is a list of {type(model).__name__} "
            "models (one per parameter set)."
        )
    # The options checked on the first pair, as every row will be prepared.
    zero = np.zeros(qa.shape[1], qa.dtype)
    optimal.minimum_effort_program(
        model, qa[0], qb[0], durations[0], va=zero, vb=zero, cost=cost, nodes=nodes
    )
    options = optimal.EffortOptions(cost, int(nodes), None, "auto", (), 1e-12, 256)
    grid, n_sets = (None, 1) if params_grid is None else _stack_models(params_grid)
    solver = _EffortChunkSolver(options, int(path_nodes), grid is not None, tuple(devices))
    leaves = jax.tree.leaves(eqx.filter((model, grid), eqx.is_array))

    def fingerprint_of(chunk: int) -> str:
        options_text = f"v{_FORMAT_VERSION}|least-effort|{chunk}|{path_nodes}|{qa.dtype}"
        kind = type(model).__qualname__
        return fingerprint(options_text, kind, repr(options), qa, qb, durations, *leaves)

    return solver, model, grid, n_sets, (durations,), fingerprint_of


def _stack_models(models):
    """A list of models of one structure as one model whose array leaves have a leading
    axis of one entry per model, and how many."""
    arrays, static = zip(*(eqx.partition(m, eqx.is_array) for m in models))
    if len({jax.tree.structure(a) for a in arrays}) != 1 or not all(
        eqx.tree_equal(static[0], other) for other in static[1:]
    ):
        raise ValueError(
            "params_grid's models differ in structure or in a non-array field (a Python "
            "float or name): give models of one kind that differ only in array parameters."
        )
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *arrays)
    return eqx.combine(stacked, static[0]), len(models)


def _check_pairs(metric, qa, qb, path_nodes):
    """The boundary pairs as floating NumPy arrays of one shape `(rows, n)`, checked
    against the metric's dimension, before any work."""
    qa = np.asarray(qa)
    qb = np.asarray(qb)
    if not np.issubdtype(qa.dtype, np.floating):
        qa = qa.astype(jnp.result_type(float))
    qb = qb.astype(qa.dtype)
    if qa.ndim != 2 or qb.shape != qa.shape:
        raise ValueError(
            f"sweep needs qa and qb of the same shape (rows, n); got {qa.shape} and {qb.shape}."
        )
    if qa.shape[0] == 0:
        raise ValueError("sweep got no boundary pairs (qa has 0 rows).")
    metric.dimension(jnp.asarray(qa[0]))
    if path_nodes and path_nodes < 2:
        raise ValueError(f"path_nodes must be 0 or at least 2, got {path_nodes}.")
    return qa, qb


def _param_sets(params_grid):
    """`(grid, n_sets)`: the parameter sets stacked along a leading axis (`None` and 1
    without a grid)."""
    if params_grid is None:
        return None, 1
    if isinstance(params_grid, (list, tuple)):
        params_grid = _stack_param_sets(params_grid)
    return params_grid, _grid_size(params_grid)


def _chunk_size(chunk_size, rows: int, n_dev: int) -> int:
    """Rows per compiled call: `chunk_size` rounded up to a multiple of the device count,
    and no more than the rows need."""
    chunk = int(chunk_size)
    if chunk < 1:
        raise ValueError(f"chunk_size must be positive, got {chunk_size}.")
    chunk = -(-chunk // n_dev) * n_dev
    return min(chunk, -(-rows // n_dev) * n_dev)


def _resume(directory, manifest, resume, mine) -> dict:
    """Check (or start) the checkpoint folder; the parts of this process's chunks that
    are already written, by chunk index."""
    _prepare_checkpoint(directory, manifest, resume)
    done = {}
    for k in mine:
        p = part_path(directory, k)
        if os.path.exists(p):
            part = _load_part(p)
            if part is not None:
                done[k] = part
    return done


@dataclass(frozen=True)
class _Chunks:
    """The sweep cut into chunks of `chunk` rows: each chunk's inputs, placed on the
    devices, and its outputs brought back to the host as a part."""

    solver: _ChunkSolver | _EffortChunkSolver
    qa: np.ndarray
    qb: np.ndarray
    extra: tuple  # per-pair inputs besides qa, qb (the least-effort durations)
    params: object
    grid: object
    n_sets: int
    chunk: int
    rows: int
    sharding: object

    def rows_of(self, k: int) -> int:
        return min(self.chunk, self.rows - k * self.chunk)

    def dispatch(self, k: int):
        """Start chunk `k` on the devices (asynchronously); its device outputs."""
        idx = padded_rows(k * self.chunk, self.chunk, self.rows)
        pair, pset = idx // self.n_sets, idx % self.n_sets
        a = jax.device_put(self.qa[pair], self.sharding)
        b = jax.device_put(self.qb[pair], self.sharding)
        p = self.params
        if self.grid is not None:
            p = jax.tree.map(
                lambda x: jax.device_put(x[pset], self.sharding) if eqx.is_array(x) else x,
                self.grid,
            )
        extra = tuple(jax.device_put(x[pair], self.sharding) for x in self.extra)
        return _run_chunk(self.solver, p, a, b, *extra)

    def part(self, k: int, out) -> dict:
        """Chunk `k`'s outputs on the host, without its padding, with row indices."""
        valid = self.rows_of(k)
        part = {key: np.asarray(v)[:valid] for key, v in out.items()}
        row = np.arange(k * self.chunk, k * self.chunk + valid)
        part["row"] = row
        part["pair"] = row // self.n_sets
        part["param_set"] = row % self.n_sets
        return part


def _run_chunks(chunks: _Chunks, todo, done: dict, bar, checkpoint_dir) -> dict:
    """Every chunk in `todo`, each dispatched before the previous one is read back (so
    the devices never wait for the host), each part saved as soon as it is read."""
    parts = dict(done)
    failures = sum(int(np.sum(~part["success"])) for part in done.values())
    _progress.advance(bar, sum(len(part["row"]) for part in done.values()))
    pending = None  # (k, device outputs)
    for i in range(len(todo) + 1):
        nxt = (todo[i], chunks.dispatch(todo[i])) if i < len(todo) else None
        if pending is not None:
            k, out = pending
            part = chunks.part(k, out)
            if checkpoint_dir is not None:
                _atomic_savez(part_path(checkpoint_dir, k), part)
            parts[k] = part
            failures += int(np.sum(~part["success"]))
            _progress.advance(bar, len(part["row"]), failures=failures)
        pending = nxt
    return parts


_ORDER = (
    "row",
    "pair",
    "param_set",
    "v0",
    "length",
    "energy",
    "endpoint_error",
    "duration",
    "cost",
    "iterations",
    "coarse_iterations",
    "gradient_norm",
    "clearance",
    "clearance_s",
    "result",
    "result_name",
    "success",
    "path",
)


def _assemble(parts, joint_names) -> SweepResult:
    cols = {}
    if parts:
        for key in parts[0]:
            cols[key] = np.concatenate([p[key] for p in parts])
    else:
        cols = {
            "row": np.zeros(0, np.int64),
            "result": np.zeros(0, np.int32),
            "success": np.zeros(0, bool),
        }
    cols["result_name"] = np.array([RESULT_NAMES.get(int(c), "unknown") for c in cols["result"]])
    ordered = {k: cols[k] for k in _ORDER if k in cols}
    return SweepResult(ordered, joint_names)
