"""`gaitgeo sweep`: batch planning from CSV/NPZ files, resumable, with clear input errors."""

import argparse
import csv
import itertools
import os
import shutil
import sys
import time

import jax
import numpy as np

import gaitgeo

from .. import _sweep
from .._io import atomic_write
from ..models import MODELS
from .common import (
    METHODS,
    UsageError,
    add_urdf_options,
    build_model,
    make_method,
    model_choices,
    parse_grid,
    parse_number,
)
from .constraints import (
    PlanConstraints,
    add_constraint_options,
    build_constraints,
    constraint_options_given,
    wants_constraints,
)

FORMATS = (".csv", ".npz", ".parquet")

HELP = """\
Solve one geodesic boundary value problem per input row, in fixed-size chunks (or, with
--planner least-effort, find each row's rest-to-rest motion of least effort in
--duration seconds).

INPUT is a CSV or NPZ file. CSV columns: start_<joint> and end_<joint> for every joint
of the model (any order); any other column is carried through to the output as a row
identifier. NPZ: arrays start_<joint>/end_<joint> of shape (rows,), or qa and qb of
shape (rows, joints); other arrays of shape (rows,) are carried through.

The output format follows the extension of --out: .csv, .npz, or .parquet (needs
pyarrow). Each finished chunk is saved under OUT.parts/ by an atomic rename; a sweep
that was interrupted (Ctrl-C, kill, crash) continues with --resume and recomputes only
the missing chunks. Every input row gets an output row with its result code.
Bad input exits with status 2 and writes nothing.
"""

EPILOG = """\
examples:
  gaitgeo sweep pairs.csv --model swing-leg --out results.csv
  gaitgeo sweep pairs.csv --model swing-leg --out results.npz --param m3=3.5,4.0,4.5
  gaitgeo sweep pairs.csv --model lipm --out r.parquet --method shooting --chunk-size 2048
  gaitgeo sweep pairs.csv --model swing-leg --out results.csv --resume
  gaitgeo sweep legs.csv --model g1-left-leg --out g1.csv
  gaitgeo sweep legs.csv --model urdf:robot.urdf --joints hip,knee,ankle --out r.csv
  gaitgeo sweep pairs.csv --model swing-leg --out effort.csv --planner least-effort --duration 0.6

pairs.csv for --model swing-leg:
  id,start_hip,start_knee,start_ankle,end_hip,end_knee,end_ankle
  a,-0.50,1.03,-0.49,-0.80,1.24,-0.41
"""


def add_parser(sub):

    p = sub.add_parser(
        "sweep",
        help="solve many geodesics (or least-effort motions) from a CSV/NPZ file (chunked, "
        "sharded, resumable)",
        description=HELP,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("input", metavar="INPUT", help="CSV or NPZ file of boundary pairs")
    p.add_argument(
        "--model",
        required=True,
        help=f"model: {', '.join(f'{k} ({v.description})' for k, v in MODELS.items())}; "
        f"or a URDF robot: {model_choices().split('; ', 1)[1]}",
    )
    add_urdf_options(p)
    p.add_argument("--out", required=True, metavar="PATH", help="output file (.csv/.npz/.parquet)")
    p.add_argument("--method", choices=METHODS, default="default", help="solver (default: default)")
    p.add_argument(
        "--planner",
        choices=_sweep.PLANNERS,
        default="geodesic",
        help="geodesic (default), or least-effort: each pair's rest-to-rest motion of least "
        "--cost in --duration seconds, under the full dynamics (gaitgeo.optimal)",
    )
    p.add_argument("--duration", type=float, metavar="SECONDS", help="with --planner least-effort")
    p.add_argument(
        "--cost",
        choices=("torque_sq", "copper_loss", "work"),
        default="torque_sq",
        help="with --planner least-effort: the effort minimised (default torque_sq)",
    )
    p.add_argument(
        "--nodes", type=int, default=32, help="with --planner least-effort: collocation nodes"
    )
    p.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE[,VALUE...]",
        help="set a model parameter; several comma-separated values make a grid, crossed "
        "with every pair and with the other --param grids (repeatable)",
    )
    p.add_argument(
        "--chunk-size", type=int, default=1024, metavar="N", help="rows per chunk (default 1024)"
    )
    p.add_argument(
        "--path-nodes",
        type=int,
        default=0,
        metavar="K",
        help="also write each path sampled at K nodes (default 0: no paths)",
    )
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--resume", action="store_true", help="continue an interrupted sweep")
    mode.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_constraint_options(p)
    p.add_argument(
        "--shard",
        metavar="I/N",
        help="compute only chunks k with k %% N == I (independent machines sharing a "
        "filesystem); run once more with --resume and no --shard to assemble",
    )
    p.add_argument(
        "--distributed",
        action="store_true",
        help="multi-host: call jax.distributed.initialize(); process p of P computes "
        "chunks k %% P == p. Without the three options below, JAX detects the cluster "
        "(SLURM, Open MPI, ...)",
    )
    p.add_argument("--coordinator", metavar="HOST:PORT", help="with --distributed: coordinator")
    p.add_argument("--num-processes", type=int, metavar="P", help="with --distributed")
    p.add_argument("--process-id", type=int, metavar="p", help="with --distributed")
    p.set_defaults(func=run)
    return p


# -- input ----------------------------------------------------------------------------


def _joint_columns(path, columns, model_name, joints):
    expected = [f"{side}_{j}" for side in ("start", "end") for j in joints]
    dup = sorted({c for c in columns if columns.count(c) > 1})
    if dup:
        raise UsageError(f"{path}: duplicate column(s) {', '.join(dup)}.")
    stray = [
        c for c in columns if (c.startswith("start_") or c.startswith("end_")) and c not in expected
    ]
    if stray:
        raise UsageError(
            f"{path}: column(s) {', '.join(stray)} name no joint of model {model_name!r}, "
            f"which has {len(joints)} joints ({', '.join(joints)}); expected columns "
            f"{', '.join(expected)}."
        )
    missing = [c for c in expected if c not in columns]
    if missing:
        raise UsageError(
            f"{path}: missing column(s) {', '.join(missing)} (found: "
            f"{', '.join(columns) or 'none'}). Model {model_name!r} needs start_<joint> and "
            f"end_<joint> for joints {', '.join(joints)}."
        )
    return expected


def read_csv(path, model_name, joints):
    if os.path.getsize(path) == 0:
        raise UsageError(f"{path}: the file is empty.")
    with open(path, newline="") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise UsageError(f"{path}: the file is empty.") from None
        header = [h.strip() for h in header]
        expected = _joint_columns(path, header, model_name, joints)
        pos = {c: header.index(c) for c in expected}
        carried = [c for c in header if c not in pos]
        cpos = [header.index(c) for c in carried]
        values = {c: [] for c in expected}
        extra = {c: [] for c in carried}
        for line_no, row in enumerate(reader, start=2):
            if not row or all(not x.strip() for x in row):
                continue  # blank line
            if len(row) != len(header):
                raise UsageError(
                    f"{path}, line {line_no}: {len(row)} fields, but the header has {len(header)}."
                )
            for c, i in pos.items():
                values[c].append(parse_number(row[i], f"{path}, line {line_no}, column {c}"))
            for c, i in zip(carried, cpos):
                extra[c].append(row[i])
    if not values[expected[0]]:
        raise UsageError(f"{path}: no data rows after the header.")
    n = len(joints)
    qa = np.array([values[c] for c in expected[:n]]).T
    qb = np.array([values[c] for c in expected[n:]]).T
    return qa, qb, {c: np.array(v) for c, v in extra.items()}


def read_npz(path, model_name, joints):
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as e:
        raise UsageError(f"{path}: not a readable NPZ file ({e}).") from None
    with z:
        arrays = {k: z[k] for k in z.files}
    if not arrays:
        raise UsageError(f"{path}: the file is empty (no arrays).")
    n = len(joints)
    if "qa" in arrays or "qb" in arrays:
        for key in ("qa", "qb"):
            if key not in arrays:
                raise UsageError(f"{path}: has {'qa' if key == 'qb' else 'qb'} but no {key}.")
            a = arrays[key]
            if a.ndim != 2 or a.shape[1] != n:
                raise UsageError(
                    f"{path}: array {key} has shape {a.shape}, but model {model_name!r} has "
                    f"{n} joints ({', '.join(joints)}): expected (rows, {n})."
                )
        qa, qb = arrays.pop("qa"), arrays.pop("qb")
    else:
        expected = _joint_columns(path, list(arrays), model_name, joints)
        cols = [arrays.pop(c) for c in expected]
        for c, a in zip(expected, cols):
            if a.ndim != 1:
                raise UsageError(f"{path}: array {c} has shape {a.shape}; expected (rows,).")
        qa, qb = np.stack(cols[:n], axis=1), np.stack(cols[n:], axis=1)
    if qa.shape != qb.shape:
        raise UsageError(
            f"{path}: start and end states have different shapes {qa.shape}, {qb.shape}."
        )
    if qa.shape[0] == 0:
        raise UsageError(f"{path}: no rows.")
    for name, a in (("start", qa), ("end", qb)):
        if not np.issubdtype(a.dtype, np.number):
            raise UsageError(f"{path}: {name} states are not numbers (dtype {a.dtype}).")
        bad = np.argwhere(~np.isfinite(a.astype(float)))
        if bad.size:
            r, j = bad[0]
            raise UsageError(
                f"{path}, row {r}, column {name}_{joints[j]}: {a[r, j]!r} is not a finite number."
            )
    extra = {}
    for k, a in arrays.items():
        if a.ndim != 1 or a.shape[0] != qa.shape[0]:
            raise UsageError(
                f"{path}: array {k} has shape {a.shape}; carried-through arrays need shape "
                f"({qa.shape[0]},)."
            )
        extra[k] = a
    return qa.astype(float), qb.astype(float), extra


# -- output ---------------------------------------------------------------------------


def write_output(path, result, fmt):
    if fmt == ".csv":
        result.to_csv(path)
    elif fmt == ".npz":
        result.to_npz(path)
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table({k: np.asarray(v) for k, v in result.flat_columns().items()})
        atomic_write(path, lambda tmp: pq.write_table(table, tmp))


def _parse_shard(text):
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise UsageError(f"--shard expects I/N (e.g. 0/4), got {text!r}.") from None
    if not (n >= 1 and 0 <= i < n):
        raise UsageError(f"--shard {text}: need 0 <= I < N.")
    return i, n


def run(args) -> int:

    try:
        return _run(args)
    finally:
        if args.distributed and jax.process_count() > 1:
            jax.distributed.shutdown()  # a barrier: the coordinator waits for every process


def _run(args) -> int:
    fmt = _check_options(args)
    shard = _parse_shard(args.shard) if args.shard else None
    _start_distributed(args)  # before anything touches a JAX backend
    model, swept, fixed = _models(args)
    parts_dir = args.out + ".parts"
    joining = _check_output(args, parts_dir, shard)
    qa, qb, extra = (read_csv if args.input.lower().endswith(".csv") else read_npz)(
        args.input, args.model, model.joint_names
    )
    if args.resume and os.path.exists(args.out) and not os.path.exists(parts_dir):
        print(f"{args.out} is already complete; nothing to do.")
        return 0
    if args.overwrite:
        shutil.rmtree(parts_dir, ignore_errors=True)
        if os.path.exists(args.out):
            os.remove(args.out)
    built = _constraints(args, model, qa, qb)
    method = (
        make_method(args.method) if built is None else built.method(obstacles=bool(args.obstacle))
    )
    planner = dict(planner=args.planner)
    if args.planner == "least-effort":  # its own options; no geodesic method
        planner.update(duration=args.duration, cost=args.cost, nodes=args.nodes)
        method = None
    combos = _combinations(swept)
    params_grid = [build_model(args.model, {**fixed, **c}) for c in combos] or None
    rows = qa.shape[0] * max(len(combos), 1)
    print(
        f"gaitgeo sweep: {qa.shape[0]} pairs x {max(len(combos), 1)} parameter set(s) = "
        f"{rows} rows, model {args.model}, method {args.method}, "
        f"chunk {args.chunk_size}, {len(jax.local_devices())} device(s)",
        file=sys.stderr,
    )
    start = time.perf_counter()
    process_index, process_count = shard if shard else (None, None)
    try:
        result = gaitgeo.sweep(
            model,
            qa,
            qb,
            **planner,
            method=method,
            params_grid=params_grid,
            chunk_size=args.chunk_size,
            progress=not args.no_progress,
            path_nodes=args.path_nodes,
            checkpoint_dir=parts_dir,
            resume=args.resume or joining,
            process_index=process_index,
            process_count=process_count,
        )
    except _sweep.SweepCheckpointError as e:
        raise UsageError(str(e)) from None
    except KeyboardInterrupt:
        saved = _sweep.count_parts(parts_dir)
        print(
            f"\ninterrupted: {saved} chunk(s) are saved in {parts_dir}; continue with --resume.",
            file=sys.stderr,
        )
        return 130
    elapsed = time.perf_counter() - start
    if len(result) != rows:  # a shard of a multi-process sweep
        print(
            f"this process computed {len(result)} of {rows} rows into {parts_dir}; when every "
            "process has finished, run the same command with --resume (without --shard or "
            "--distributed) to assemble the output.",
            file=sys.stderr,
        )
        return 0
    result.extra = _row_columns(result, extra, qa, qb, model.joint_names, swept, combos)
    write_output(args.out, result, fmt)
    shutil.rmtree(parts_dir, ignore_errors=True)
    print(f"wrote {args.out}: {rows} rows in {elapsed:.1f} s ({rows / elapsed:.0f} rows/s)")
    for name, count in sorted(result.counts().items(), key=lambda kv: -kv[1]):
        print(f"  {name:32s} {count}")
    return 0


def _check_options(args) -> str:
    """The input file and every option checked before any work; the output format."""
    if args.planner == "least-effort":
        if args.duration is None or not args.duration > 0:
            raise UsageError("--planner least-effort needs --duration SECONDS (> 0).")
        if args.method != "default" or constraint_options_given(args):
            raise UsageError(
                "--method and the constraint options are the geodesic planner's; "
                "--planner least-effort checks the robot's limits on each optimum but "
                "enforces none."
            )
    elif args.duration is not None:
        raise UsageError("--duration is for --planner least-effort.")
    path = args.input
    if not os.path.isfile(path):
        raise UsageError(f"{path}: no such file.")
    if os.path.splitext(path)[1].lower() not in (".csv", ".npz"):
        raise UsageError(f"{path}: INPUT must be a .csv or .npz file.")
    fmt = os.path.splitext(args.out)[1].lower()
    if fmt not in FORMATS:
        raise UsageError(f"--out {args.out}: the extension must be one of {', '.join(FORMATS)}.")
    if fmt == ".parquet":
        try:
            import pyarrow  # noqa: F401  (optional: only for .parquet output)
        except ImportError:
            raise UsageError("--out .parquet needs pyarrow (pip install pyarrow).") from None
    if args.chunk_size < 1:
        raise UsageError(f"--chunk-size must be positive, got {args.chunk_size}.")
    if args.path_nodes < 0 or args.path_nodes == 1:
        raise UsageError(f"--path-nodes must be 0 or at least 2, got {args.path_nodes}.")
    return fmt


def _constraints(args, model, qa, qb) -> PlanConstraints | None:
    """`--clearance`/`--obstacle`/`--sole`: every row's swing keeps the preset foot's
    sole above the ground and out of the obstacles (as `gaitgeo plan`'s; each row's key
    states checked, the first that breaks one named), or `None`. The output's
    `clearance` column is each row's least margin of the solver's constraints (the
    sole's outline points, `OUTLINE_SAG` beyond `--margin`)."""
    if not wants_constraints(args, model):
        return None
    if args.method != "default":
        raise UsageError(
            "--clearance/--obstacle sweep constrained geodesics (the constrained energy "
            "method); drop --method."
        )
    preset = gaitgeo.models.ROBOT_PRESETS.get(args.model)
    if preset is None or preset.foot is None:
        raise UsageError(
            f"--clearance/--obstacle need a robot preset with one foot (such as g1-left-leg); "
            f"{args.model!r} has none."
        )
    return build_constraints(args, model, preset.foot, preset, qa, qb)


def _start_distributed(args) -> None:
    """`--distributed`: join the multi-host job (`jax.distributed.initialize`)."""
    if args.distributed:
        kw = {
            k: v
            for k, v in (
                ("coordinator_address", args.coordinator),
                ("num_processes", args.num_processes),
                ("process_id", args.process_id),
            )
            if v is not None
        }
        try:
            jax.distributed.initialize(**kw)
        except (RuntimeError, ValueError) as e:
            raise UsageError(f"--distributed: jax.distributed.initialize failed: {e}") from None
    elif args.coordinator or args.num_processes is not None or args.process_id is not None:
        raise UsageError("--coordinator, --num-processes and --process-id need --distributed.")


def _models(args):
    """The model at the fixed `--param` values, and the swept and fixed parameters;
    model and parameter names are checked here (at the first swept values too)."""
    spec_grid = parse_grid(args.param)
    fixed = {k: v[0] for k, v in spec_grid.items() if len(v) == 1}
    swept = {k: v for k, v in spec_grid.items() if len(v) > 1}
    model = build_model(args.model, fixed, args.joints, args.lock)
    if swept:
        build_model(args.model, {**fixed, **{k: v[0] for k, v in swept.items()}})
    return model, swept, fixed


def _check_output(args, parts_dir: str, shard) -> bool:
    """Refuse to overwrite a finished output or an interrupted sweep's parts unless asked;
    returns whether this process joins a sweep shared with others (`--shard`,
    `--distributed`), for which an existing parts folder is expected."""
    if os.path.exists(args.out) and not (args.resume or args.overwrite):
        raise UsageError(
            f"--out {args.out} already exists; pass --overwrite to replace it or --resume "
            "to continue an interrupted sweep."
        )
    joining = shard is not None or args.distributed
    if args.overwrite and joining:
        raise UsageError("--overwrite cannot be combined with --shard or --distributed.")
    if os.path.exists(parts_dir) and not (args.resume or args.overwrite or joining):
        raise UsageError(
            f"{parts_dir} holds the parts of an interrupted sweep; pass --resume to "
            "continue it or --overwrite to start again."
        )
    return joining


def _combinations(swept: dict) -> list[dict]:
    """Every combination of the swept parameters' values (none without a sweep)."""
    if not swept:
        return []
    names = list(swept)
    return [dict(zip(names, vals)) for vals in itertools.product(*swept.values())]


def _row_columns(result, extra, qa, qb, joints, swept, combos) -> dict:
    """What identifies every row: carried input columns, the boundary states and the
    parameter values."""
    pair = result["pair"]
    front = {k: v[pair] for k, v in extra.items()}
    for j, name in enumerate(joints):
        front[f"start_{name}"] = qa[pair, j]
    for j, name in enumerate(joints):
        front[f"end_{name}"] = qb[pair, j]
    if combos:
        pset = result["param_set"]
        for name in swept:
            front[f"param_{name}"] = np.array([c[name] for c in combos])[pset]
    return front
