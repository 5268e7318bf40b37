"""`gaitgeo plan`: one geodesic between two states (joint values, or foot poses by IK)
of a named model, a shipped robot or a URDF file, timed and written to CSV or NPZ."""

import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

import gaitgeo

from .. import optimal
from .._io import atomic_savez
from .._motion.columns import trajectory_columns, write_columns_csv
from ..models import MODELS
from .common import (
    METHODS,
    UsageError,
    add_urdf_options,
    build_model,
    make_method,
    model_choices,
    parse_number,
    parse_params,
    print_geodesic,
)
from .constraints import (
    PlanConstraints,
    add_constraint_options,
    build_constraints,
    sample_margins,
    wants_constraints,
)

#: Options whose value may start with a minus sign (`--start -0.5,1.0,-0.4`).
VALUE_OPTIONS = ("--start", "--end", "--start-pose", "--end-pose", "--ground", "--sole")


def add_parser(sub) -> None:
    models_help = "; ".join(f"{k}: {v.description}" for k, v in MODELS.items())
    plan = sub.add_parser(
        "plan",
        help="plan one geodesic between two states of a named model",
        description=f"Plan one geodesic. Models: {models_help}.",
        epilog="example: gaitgeo plan swing-leg --start -0.50,1.03,-0.49 "
        "--end -0.80,1.24,-0.41 --out geo.csv --duration 0.5",
    )
    plan.add_argument("model", help=f"model: {model_choices()}")
    plan.add_argument("--start", help="start state, comma-separated joint values")
    plan.add_argument("--end", help="end state, comma-separated joint values")
    add_urdf_options(plan)
    plan.add_argument(
        "--start-pose",
        help="start as a foot pose x,y,z[,roll,pitch,yaw] (m, rad; base frame), by IK",
    )
    plan.add_argument("--end-pose", help="end as a foot pose, like --start-pose")
    plan.add_argument(
        "--foot", help="the link placed by --start-pose/--end-pose (default: the preset's foot)"
    )
    plan.add_argument("--out", help="write the timed trajectory to a .csv or .npz file")
    plan.add_argument(
        "--planner",
        choices=("geodesic", "least-effort"),
        default="geodesic",
        help="geodesic (default), or least-effort: the rest-to-rest motion of least --cost "
        "under the full dynamics (gaitgeo.optimal.minimum_effort, --nodes LGL nodes)",
    )
    plan.add_argument(
        "--cost",
        choices=tuple(optimal.COSTS),
        default="torque_sq",
        help="with --planner least-effort: the effort minimised (default torque_sq)",
    )
    plan.add_argument("--method", choices=METHODS, default="default", help="solver")
    plan.add_argument("--nodes", type=int, default=33, help="nodes of the solution (default 33)")
    plan.add_argument("--duration", type=float, default=1.0, help="duration T in s (default 1)")
    plan.add_argument(
        "--timing",
        choices=("uniform", "rest-to-rest", "passive"),
        default="uniform",
        help="time law; passive: the zero-torque motion (a Jacobi-metric geodesic) that "
        "takes --duration, or has total energy --energy",
    )
    plan.add_argument("--energy", type=float, help="with --timing passive: the total energy H (J)")
    plan.add_argument("--samples", type=int, default=201, help="samples written (default 201)")
    plan.add_argument(
        "--param", action="append", metavar="NAME=VALUE", help="override a model parameter"
    )
    add_constraint_options(plan)
    plan.set_defaults(func=run)


def _parse_state(text: str, option: str, names, units) -> list[float]:
    parts = [p.strip() for p in text.replace(";", ",").split(",") if p.strip()]
    if len(parts) != len(names):
        raise UsageError(
            f"{option}: expected {len(names)} comma-separated values "
            f"({', '.join(f'{n} [{u}]' for n, u in zip(names, units))}), got {len(parts)}: "
            f"{text!r}."
        )
    out = []
    for name, p in zip(names, parts):
        try:
            x = float(p)
        except ValueError:
            raise UsageError(
                f"{option}: value for joint {name!r} is not a number: {p!r}."
            ) from None
        if x != x or x in (float("inf"), float("-inf")):
            raise UsageError(f"{option}: value for joint {name!r} is not finite: {p!r}.")
        out.append(x)
    return out


def _parse_pose(text: str, option: str) -> tuple[list[float], list[float] | None]:
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if len(parts) not in (3, 6):
        raise UsageError(
            f"{option}: expected x,y,z (m) or x,y,z,roll,pitch,yaw (m, rad), got {text!r}."
        )
    values = [parse_number(p, option) for p in parts]
    return values[:3], (values[3:] if len(values) == 6 else None)


def _foot_state(model, frame, text, option, q0):

    position, rpy = _parse_pose(text, option)
    try:
        return model.inverse_kinematics(frame, jnp.asarray(position), rpy, q0=q0)
    except ValueError as e:
        raise UsageError(f"{option}: {e}") from None


def _foot_frame(args, model) -> str:
    """The link `--foot` names, or the preset's foot."""
    frame = args.foot
    if frame is None:
        preset = gaitgeo.models.ROBOT_PRESETS.get(args.model)
        frame = preset.foot if preset else None
    if frame is None:
        raise UsageError("name the frame to place with --foot LINK.")
    if frame not in model.frame_names:
        raise UsageError(f"--foot {frame!r}: not a link of the model.")
    return frame


def _constraints(args, model, qa, qb):
    """The constraints of `--clearance`/`--obstacle`/`--sole`, or `None`."""
    if not wants_constraints(args, model):
        return None
    if args.planner != "geodesic" or args.timing == "passive":
        raise UsageError(
            "--clearance/--obstacle plan constrained geodesics: drop --planner "
            "least-effort and --timing passive."
        )
    if args.method not in ("default", "energy"):
        raise UsageError("--clearance/--obstacle use the constrained energy method; drop --method.")
    frame = _foot_frame(args, model)
    preset = gaitgeo.models.ROBOT_PRESETS.get(args.model)
    return build_constraints(args, model, frame, preset, qa, qb)


def _plan_states(args, model):
    """`(qa, qb)` from `--start/--end` joint values, or from `--start-pose/--end-pose`
    foot poses by the model's inverse kinematics (URDF robots)."""
    names, units = model.joint_names, model.joint_units
    poses = args.start_pose is not None or args.end_pose is not None
    if poses:
        if args.start is not None or args.end is not None:
            raise UsageError("give the states as --start/--end or as --start-pose/--end-pose.")
        if args.start_pose is None or args.end_pose is None:
            raise UsageError("--start-pose and --end-pose go together.")
        if not isinstance(model, gaitgeo.models.URDFModel):
            raise UsageError(
                f"--start-pose/--end-pose need a URDF robot's inverse kinematics; model "
                f"{args.model!r} takes joint values (--start/--end)."
            )
        frame = _foot_frame(args, model)
        preset = gaitgeo.models.ROBOT_PRESETS.get(args.model)
        bent = None if preset is None or preset.bent is None else jnp.asarray(preset.bent)
        qa = _foot_state(model, frame, args.start_pose, "--start-pose", bent)
        qb = _foot_state(model, frame, args.end_pose, "--end-pose", qa)
        return [float(x) for x in qa], [float(x) for x in qb]
    if args.start is None or args.end is None:
        raise UsageError("give the start and end states: --start and --end (joint values).")
    return (
        _parse_state(args.start, "--start", names, units),
        _parse_state(args.end, "--end", names, units),
    )


def run(args) -> int:
    model = build_model(args.model, parse_params(args.param), args.joints, args.lock)
    qa, qb = _plan_states(args, model)
    if args.nodes < 3:
        raise UsageError(f"--nodes must be at least 3, got {args.nodes}.")
    if not args.duration > 0:
        raise UsageError(f"--duration must be positive, got {args.duration}.")
    ext = os.path.splitext(args.out)[1].lower() if args.out else ""
    if args.out and ext not in (".csv", ".npz"):
        raise UsageError(f"--out must end in .csv or .npz, got {args.out!r}.")
    qa, qb = jnp.asarray(qa), jnp.asarray(qb)
    constraints = _constraints(args, model, qa, qb)
    if args.planner == "least-effort":
        return _run_least_effort(args, model, qa, qb, ext)
    if constraints is not None:
        return _run_constrained(args, model, qa, qb, ext, constraints)
    method = make_method(args.method, args.nodes)
    passive = args.timing == "passive"
    if args.energy is not None and not passive:
        raise UsageError("--energy is the total energy of a passive motion: add --timing passive.")
    total = None
    if passive and args.energy is not None:  # the passive motion at a given energy
        total = args.energy
        geo = gaitgeo.solve_passive(model, qa, qb, total, method)
    elif passive:  # the passive motion that takes --duration
        motion = gaitgeo.passive_motion(model, qa, qb, args.duration, method=method)
        geo = motion.as_geodesic()
        total = float(motion.energy)
    else:
        geo = gaitgeo.solve_geodesic(model, qa, qb, method, throw=False)
    _print_states(args, model, qa, qb)
    print_geodesic(geo)
    traj = None
    if passive:
        print(f"  total energy  {total:.10g} J (passive motion: zero joint torque)")
        if bool(geo.success):
            traj = gaitgeo.JacobiTrajectory(geo, model, total)
            print(f"  duration      {float(traj.duration):.10g} s")
    if args.out and passive and traj is None:
        print(f"no passive motion to write to {args.out}", file=sys.stderr)
    elif args.out:
        if traj is None:
            traj = gaitgeo.GeodesicTrajectory(geo, args.duration, timing=args.timing)
        extra = {
            "length": float(geo.length),
            "energy": float(geo.energy),
            "success": bool(geo.success),
            "result": str(gaitgeo.RESULTS[geo.result]),
            **({} if total is None else {"total_energy": float(total)}),
        }
        _write(args, ext, model, traj, extra, path_parameter=True)
        print(
            f"wrote {args.out} ({args.samples} samples, {args.timing} timing over "
            f"{float(traj.duration):.6g} s)"
        )
    return 0 if bool(geo.success) else 1


def _run_constrained(args, model, qa, qb, ext, built: PlanConstraints) -> int:
    """`--clearance`/`--obstacle`: the constrained geodesic, its least margin, and the
    trajectory with a `clearance` column (the least margin at each sample).

    Over obstacles the solve is a continuation (`PlanConstraints.method`): the
    obstacles rise from the floor under the path. The plan is then checked on
    `CHECK_SAMPLES` samples against the sole's exact edges at the user's margin
    (`PlanConstraints.checked`): its least margin is that check's, and it fails
    (exit status 1) below `-CHECK_TOL`."""
    try:
        method = built.method(args.nodes, bool(args.obstacle))
    except ValueError as e:  # e.g. --nodes below the method's 5
        raise UsageError(str(e)) from None
    geo = gaitgeo.solve_geodesic(model, qa, qb, method, throw=False)
    s = jnp.linspace(0.0, 1.0, CHECK_SAMPLES, dtype=qa.dtype)
    margins = sample_margins(built.checked, geo.evaluate(s), s)
    least = int(np.argmin(margins))
    held = bool(margins[least] >= -CHECK_TOL)
    _print_states(args, model, qa, qb)
    print_geodesic(geo)
    print(
        f"  least margin  {float(margins[least]):.4g} m at s = {float(s[least]):.4g} "
        f"({CHECK_SAMPLES} samples; the solver's own {float(geo.clearance):.4g} m)"
    )
    touching = np.flatnonzero(np.asarray(geo.active))
    print(f"  touching      {touching.size} of {args.nodes} nodes")
    if not held:
        print(f"  check failed  the plan is {-float(margins[least]):.4g} m inside a constraint")
    if args.out:
        traj = gaitgeo.GeodesicTrajectory(geo, args.duration, timing=args.timing)
        extra = {
            "length": float(geo.length),
            "energy": float(geo.energy),
            "least_margin": float(margins[least]),
            "success": bool(geo.success) and held,
            "result": str(gaitgeo.RESULTS[geo.result]),
        }
        _write(args, ext, model, traj, extra, path_parameter=True, constraints=built.checked)
        print(f"wrote {args.out} ({args.samples} samples, with the clearance column)")
    return 0 if bool(geo.success) and held else 1


#: Samples of the plan checked against the exact constraints, and how far (m or rad)
#: a margin may be negative there.
CHECK_SAMPLES = 1001
CHECK_TOL = 1e-6


def _run_least_effort(args, model, qa, qb, ext) -> int:
    """`--planner least-effort`: the rest-to-rest motion of least `--cost`."""
    if not isinstance(model, gaitgeo.AbstractRobotModel):
        raise UsageError(
            f"--planner least-effort needs a robot model with dynamics; {args.model!r} is "
            "a metric only."
        )
    rest = jnp.zeros_like(qa)
    opt = optimal.minimum_effort(
        model, qa, qb, args.duration, va=rest, vb=rest, cost=args.cost, nodes=args.nodes
    )
    _print_states(args, model, qa, qb)
    print(f"  least {args.cost}  {float(opt.cost):.10g} (rest to rest in {args.duration:g} s)")
    print(f"  Newton steps  {int(opt.iterations)}, |grad| {float(opt.gradient_norm):.3g}")
    status = "success" if bool(opt.success) else gaitgeo.RESULTS[opt.result]
    print(f"  result        {status}")
    if args.out:
        extra = {
            "cost": float(opt.cost),
            "cost_name": args.cost,
            "success": bool(opt.success),
            "result": status,
        }
        _write(args, ext, model, opt.trajectory, extra, path_parameter=False)
        print(f"wrote {args.out} ({args.samples} samples of the least-effort motion)")
    return 0 if bool(opt.success) else 1


def _print_states(args, model, qa, qb) -> None:
    print(f"{args.model}: {', '.join(model.joint_names)}")
    print(f"  start         {', '.join(f'{x:.6g}' for x in qa)}")
    print(f"  end           {', '.join(f'{x:.6g}' for x in qb)}")


def _write(args, ext, model, traj, extra: dict, *, path_parameter: bool, constraints=None) -> None:
    """The sampled motion, its torques and effort to `--out` (CSV, or NPZ with `extra`),
    with a `clearance` column (m: the least margin of `constraints` at each sample)
    where constraints were kept."""
    names, units = model.joint_names, model.joint_units
    samples = traj.sample(args.samples)
    eff = gaitgeo.effort(model, samples)
    for line in eff.limit_violations(names):
        print(f"  limit exceeded: {line}")
    cols = trajectory_columns(names, units, samples, eff)
    s = jax.vmap(traj.path_parameter)(samples.t) if path_parameter else None
    if path_parameter:
        cols.insert(1, ("s", "", np.asarray(s)))
    if constraints is not None:
        cols.append(("clearance", "m", sample_margins(constraints, samples.q, s)))
    if ext == ".csv":
        write_columns_csv(args.out, cols)
    else:
        arrays = {n: v for n, _, v in cols}
        units_col = np.array([f"{n}:{u}" for n, u, _ in cols])
        atomic_savez(args.out, {**arrays, "units": units_col, **extra})
