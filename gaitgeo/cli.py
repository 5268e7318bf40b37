"""The `gaitgeo` command line: `demo`, `paper`, `plan`, `sweep` and `design`."""

import argparse
import os
import sys
import time

from ._cli_common import (
    METHODS,
    UsageError,
    add_urdf_options,
    build_model,
    make_method,
    model_choices,
    parse_number,
    parse_params,
)

EXAMPLES = """\
examples:
  gaitgeo paper --out paper-out --duration 0.5
  gaitgeo plan swing-leg --start -0.50,1.03,-0.49 --end -0.80,1.24,-0.41 --out geo.csv
  gaitgeo plan talos-left-leg --start-pose 0,0.085,-0.95,0,0,0 --end-pose 0.2,0.085,-0.9,0,0,0
  gaitgeo sweep pairs.csv --model swing-leg --out results.npz --param m3=3.5
  gaitgeo design swing_leg --out design-leg
"""


def _configure_process():
    """The command line owns its process, so it sets what a library must not: float64,
    one CPU device per core (XLA's CPU backend runs a vmapped batch on one core; the
    sweep and `plan` shard rows over the devices), and a persistent compilation cache
    under the user's cache directory (`GAITGEO_CACHE_DIR`, or `$XDG_CACHE_HOME/gaitgeo`,
    or `~/.cache/gaitgeo`; `GAITGEO_CACHE_DIR=""` turns it off), so that a second run
    of the same command loads its programs instead of compiling them. Must run before
    anything creates an array."""
    import jax

    from ._devices import use_cpu_devices

    jax.config.update("jax_enable_x64", True)
    if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        try:
            use_cpu_devices(int(os.environ.get("GAITGEO_CPU_DEVICES") or 0) or None)
        except RuntimeError:  # a backend already exists (cli.main called in-process)
            pass
    cache = os.environ.get("GAITGEO_CACHE_DIR")
    if cache is None:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        cache = os.path.join(base, "gaitgeo", "jax")
    if cache:
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


def _demo(args) -> int:
    import jax.numpy as jnp
    import numpy as np

    import gaitgeo

    leg = gaitgeo.models.swing_leg()
    qa = jnp.asarray(gaitgeo.models.SWING_LEG_STATE_0)
    qb = jnp.asarray(gaitgeo.models.SWING_LEG_STATE_1)
    print("Swing leg of the RoboErectus AdultSize robot (Zhang & Zhou §4), state 0 -> 1")
    print(f"  joints        {', '.join(leg.joint_names)} (rad)")
    print(f"  state 0       {np.array2string(np.asarray(qa), precision=4)}")
    print(f"  state 1       {np.array2string(np.asarray(qb), precision=4)}")
    rows = []
    for name, method in [
        ("default (energy warm start + shooting)", gaitgeo.WarmStartShooting()),
        ("shooting", gaitgeo.Shooting()),
        ("energy minimisation, 33 nodes", gaitgeo.EnergyMinimisation(nodes=33)),
    ]:
        geo = gaitgeo.solve_geodesic(leg, qa, qb, method, throw=False)
        rows.append((name, geo))
    for name, geo in rows:
        print(f"\n{name}:")
        _print_geodesic(geo)
    ok = all(bool(g.success) for _, g in rows)
    return 0 if ok else 1


def _print_geodesic(geo):
    import numpy as np

    import gaitgeo

    status = "success" if bool(geo.success) else gaitgeo.RESULTS[geo.result]
    print(f"  v0 = dq/ds(0) {np.array2string(np.asarray(geo.v0), precision=10)}")
    print(f"  length L      {float(geo.length):.10f}")
    print(f"  energy E      {float(geo.energy):.10f}   (E = L^2 on a geodesic)")
    print(f"  endpoint err  {float(geo.endpoint_error):.2e}")
    print(f"  iterations    {int(geo.iterations)}")
    print(f"  status        {status}")


def _paper(args) -> int:
    from gaitgeo import paper

    if not args.duration > 0:
        raise UsageError(f"--duration must be positive, got {args.duration}.")
    if not args.step_duration > 0:
        raise UsageError(f"--step-duration must be positive, got {args.step_duration}.")
    start = time.perf_counter()
    print(f"Reproducing Zhang & Zhou as simulations into {args.out}/ ...", flush=True)
    made = paper.write_reproduction(
        args.out,
        args.duration,
        step_duration=args.step_duration,
        optimality=not args.no_optimality,
        progress=True,
    )
    cycle, cmp, study = made.cycle, made.comparison, made.study
    seg = cycle.segments
    print("LIPM walking cycle (paper §3.4): segments 0->1, 2->3, 4->5")
    for k in range(3):
        print(
            f"  segment {k}: length {float(seg.length[k]):.6f} m, "
            f"duration {float(cycle.durations[k]):.4f} s, success {bool(seg.success[k])}"
        )
    print(
        f"Swing leg, state 0 -> 1 in {args.duration:g} s: geodesic length "
        f"{float(cmp.geodesic.length):.10f}"
    )
    print()
    print(paper.comparison_markdown(cmp))
    if study is not None:
        print(paper.optimality_markdown(study))
    print("Files:")
    for f in made.files:
        print(f"  {f}")
    print(made.summary)
    print(f"Done in {time.perf_counter() - start:.1f} s.")
    return 0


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
    import jax.numpy as jnp

    position, rpy = _parse_pose(text, option)
    try:
        return model.inverse_kinematics(frame, jnp.asarray(position), rpy, q0=q0)
    except ValueError as e:
        raise UsageError(f"{option}: {e}") from None


def _plan_states(args, model):
    """`(qa, qb)` from `--start/--end` joint values, or from `--start-pose/--end-pose`
    foot poses by the model's inverse kinematics (URDF robots)."""
    import gaitgeo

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
        frame = args.foot
        if frame is None:
            preset = gaitgeo.models.ROBOT_PRESETS.get(args.model)
            frame = preset.foot if preset else None
        if frame is None:
            raise UsageError("name the frame to place with --foot LINK.")
        if frame not in model.frame_names:
            raise UsageError(f"--foot {frame!r}: not a link of the model.")
        qa = _foot_state(model, frame, args.start_pose, "--start-pose", None)
        qb = _foot_state(model, frame, args.end_pose, "--end-pose", qa)
        return [float(x) for x in qa], [float(x) for x in qb]
    if args.start is None or args.end is None:
        raise UsageError("give the start and end states: --start and --end (joint values).")
    return (
        _parse_state(args.start, "--start", names, units),
        _parse_state(args.end, "--end", names, units),
    )


def _plan(args) -> int:
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np

    import gaitgeo
    from gaitgeo._io import atomic_savez
    from gaitgeo.paper import trajectory_columns, write_columns_csv

    model = build_model(args.model, parse_params(args.param), args.joints, args.lock)
    names, units = model.joint_names, model.joint_units
    qa, qb = _plan_states(args, model)
    if args.nodes < 3:
        raise UsageError(f"--nodes must be at least 3, got {args.nodes}.")
    if not args.duration > 0:
        raise UsageError(f"--duration must be positive, got {args.duration}.")
    ext = os.path.splitext(args.out)[1].lower() if args.out else ""
    if args.out and ext not in (".csv", ".npz"):
        raise UsageError(f"--out must end in .csv or .npz, got {args.out!r}.")
    method = make_method(args.method, args.nodes)
    qa, qb = jnp.asarray(qa), jnp.asarray(qb)
    passive = args.timing == "passive"
    if args.energy is not None and not passive:
        raise UsageError("--energy is the total energy of a passive motion: add --timing passive.")
    total = None
    if passive and args.energy is not None:  # the passive motion at a given energy
        total = args.energy
        geo = gaitgeo.solve_passive(model, qa, qb, total, method)
    elif passive:  # the passive motion that takes --duration
        motion = gaitgeo.passive_motion(model, qa, qb, args.duration, method=method)
        geo = eqx.tree_at(
            lambda g: (g.result, g.success), motion.geodesic, (motion.result, motion.success)
        )
        total = float(motion.energy)
    else:
        geo = gaitgeo.solve_geodesic(model, qa, qb, method, throw=False)
    print(f"{args.model}: {', '.join(names)}")
    print(f"  start         {', '.join(f'{x:.6g}' for x in qa)}")
    print(f"  end           {', '.join(f'{x:.6g}' for x in qb)}")
    _print_geodesic(geo)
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
        samples = traj.sample(args.samples)
        eff = gaitgeo.effort(model, samples)
        for line in eff.limit_violations(names):
            print(f"  limit exceeded: {line}")
        cols = trajectory_columns(names, units, samples, eff)
        cols.insert(1, ("s", "", np.asarray(jax.vmap(traj.path_parameter)(samples.t))))
        if ext == ".csv":
            write_columns_csv(args.out, cols)
        else:
            atomic_savez(
                args.out,
                {
                    **{n: v for n, _, v in cols},
                    "units": np.array([f"{n}:{u}" for n, u, _ in cols]),
                    "length": float(geo.length),
                    "energy": float(geo.energy),
                    "success": bool(geo.success),
                    "result": str(gaitgeo.RESULTS[geo.result]),
                    **({} if total is None else {"total_energy": float(total)}),
                },
            )
        print(
            f"wrote {args.out} ({args.samples} samples, {args.timing} timing over "
            f"{float(traj.duration):.6g} s)"
        )
    return 0 if bool(geo.success) else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gaitgeo",
        description="Plan smooth, energy-saving robot gaits as geodesics of the "
        "kinetic-energy metric (after Zhang & Zhou).",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser(
        "demo", help="solve the paper's swing-leg geodesic and print v0, length, energy"
    )
    demo.set_defaults(func=_demo)

    from gaitgeo.paper import DEFAULT_DURATION

    paper = sub.add_parser(
        "paper",
        help="reproduce the paper's figures and experiment as simulations",
        description="Write Figs. 3-6 (LIPM walking cycle), Fig. 9 (swing-leg geodesic), "
        "the analogue of Figs. 10-15 (currents per joint, spline beside geodesic), the "
        "effort comparison table (Markdown, CSV) and every trajectory (CSV, NPZ).",
        epilog="example: gaitgeo paper --out paper-out --duration 0.5",
    )
    paper.add_argument("--out", default="paper-out", help="output folder (default: paper-out)")
    paper.add_argument(
        "--duration",
        type=float,
        default=DEFAULT_DURATION,
        help=f"swing duration in s for the comparison (default {DEFAULT_DURATION}; the "
        "paper does not state its own)",
    )
    paper.add_argument(
        "--step-duration",
        type=float,
        default=0.8,
        help="duration of the LIPM full step 2->3 in s (default 0.8)",
    )
    paper.add_argument(
        "--no-optimality",
        action="store_true",
        help="skip the comparison with the minimum-effort optimum over 0.3-2 s (about a "
        "minute on 2 cores)",
    )
    paper.set_defaults(func=_paper)

    from gaitgeo.models import MODELS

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
    plan.set_defaults(func=_plan)

    try:
        from gaitgeo import _sweep_cli
    except ImportError:  # pragma: no cover
        _sweep_cli = None
    if _sweep_cli is not None:
        _sweep_cli.add_parser(sub)
    from gaitgeo import _design_cli

    _design_cli.add_parser(sub)
    return parser


_VALUE_OPTIONS = ("--start", "--end", "--start-pose", "--end-pose")


def _join_negative_values(argv):
    """Let `--start -0.5,1.0,-0.4` through: argparse would read `-0.5,...` as an option."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] in _VALUE_OPTIONS and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def main(argv=None) -> int:
    _configure_process()  # before anything creates an array
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(_join_negative_values(argv))
    try:
        return args.func(args)
    except UsageError as e:
        print(f"gaitgeo {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gaitgeo {args.command}: interrupted.", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
