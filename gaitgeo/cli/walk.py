"""`gaitgeo walk`: a humanoid's whole-body walk with geodesic (least-effort, spline)
swings, checked by Pinocchio's full dynamics, written as tables, figures and an
animation."""

import os
import sys
import time

import numpy as np

from .._solution import RESULTS
from .._walking import COM_PLANS, SWINGS, WALKERS, check_walk, walk, walker
from .._walking.figures import write_figures
from .._walking.ik import REACH_TOL
from .._walking.report import write_motion, write_summary
from .common import UsageError


def add_parser(sub) -> None:
    p = sub.add_parser(
        "walk",
        help="plan a humanoid's walk (Talos, G1): whole body, geodesic swings, checked",
        description="Plan a straight walk of a humanoid's legs: a COM plan (preview control, "
        "or the paper's LIPM geodesic), "
        "whole-body inverse kinematics for the pelvis and stance leg, and the swing leg "
        "on its kinetic-energy geodesic (or a spline) between lift-off and touch-down; "
        "then check it by Pinocchio's full floating-base dynamics. Exit status 0: the "
        "walk passes every check; 1: it breaks one (written, and reported); 2: bad input.",
        epilog="example: gaitgeo walk talos --steps 6 --step-length 0.2 --step-duration 0.8 "
        "--out walk/",
    )
    p.add_argument("robot", help=f"robot: {', '.join(WALKERS)}")
    p.add_argument(
        "--steps", type=int, default=6, help="steps (default 6; the last closes the feet)"
    )
    p.add_argument("--step-length", type=float, default=0.2, help="m (default 0.2)")
    p.add_argument(
        "--step-width", type=float, help="feet apart, m (default: the straight-legged stance)"
    )
    p.add_argument("--step-duration", type=float, default=0.8, help="s per step (default 0.8)")
    p.add_argument(
        "--double-support", type=float, default=0.2, help="s of each step on both feet (0.2)"
    )
    p.add_argument("--com-height", type=float, help="m (default: the robot's)")
    p.add_argument(
        "--clearance", type=float, default=0.05, help="sole height at mid-swing, m (0.05)"
    )
    p.add_argument("--swing", choices=SWINGS, default="geodesic", help="swing planner")
    p.add_argument(
        "--com",
        choices=COM_PLANS,
        default="preview",
        help="COM plan: preview control (default) or the paper's LIPM geodesic",
    )
    p.add_argument("--dt", type=float, default=0.01, help="sampling step, s (default 0.01)")
    p.add_argument("--zmp-margin", type=float, default=0.01, help="required ZMP margin, m (0.01)")
    p.add_argument("--out", default="walk", help="output folder (default walk/)")
    p.add_argument("--no-gif", action="store_true", help="skip the animated GIF")
    p.set_defaults(func=run)


def _check_args(args) -> None:
    if args.robot not in WALKERS:
        raise UsageError(f"unknown robot {args.robot!r}; valid: {', '.join(WALKERS)}.")
    if args.steps < 2:
        raise UsageError(f"--steps must be at least 2, got {args.steps}.")
    for name in ("step_duration", "double_support", "dt"):
        if not getattr(args, name) > 0:
            raise UsageError(f"--{name.replace('_', '-')} must be positive.")
    if args.double_support >= args.step_duration:
        raise UsageError("--double-support must be shorter than --step-duration.")
    if args.clearance < 0:
        raise UsageError(f"--clearance must be >= 0, got {args.clearance}.")
    if args.step_length < 0:
        raise UsageError(
            f"--step-length must be >= 0 (a straight walk forward), got {args.step_length}."
        )


def _reached(motion, clearance: float) -> None:
    """Bad input that only the plan reveals: legs that cannot reach, or swings the
    clearance cannot be met on."""
    residual = np.asarray(motion.ik_residual)
    if not np.all(np.isfinite(residual)) or residual.max() > REACH_TOL:
        bad = int(np.argmax(~np.isfinite(residual) | (residual > REACH_TOL)))
        raise UsageError(
            f"the legs cannot reach the plan at t = {float(motion.t[bad]):.2f} s (inverse "
            f"kinematics residual {residual[bad]:.1e}): a step too long or a COM too high "
            f"for the legs (--step-length, --com-height)."
        )
    codes = np.asarray(motion.swing_result)
    if codes.any():
        k = int(np.flatnonzero(codes)[0])
        raise UsageError(
            f"swing {k + 1}: {RESULTS[int(codes[k])]} (--clearance {clearance:g} m may be "
            "more than the leg can lift)."
        )


def run(args) -> int:
    _check_args(args)
    robot = walker(args.robot)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    try:
        motion = walk(
            robot,
            steps=args.steps,
            step_length=args.step_length,
            step_width=args.step_width,
            step_duration=args.step_duration,
            double_support=args.double_support,
            com_height=args.com_height,
            clearance=args.clearance,
            swing=args.swing,
            com=args.com,
            dt=args.dt,
        )
        motion.t.block_until_ready()
    except ValueError as e:
        raise UsageError(str(e)) from None
    planned = time.perf_counter() - t0
    _reached(motion, args.clearance)
    check = check_walk(robot, motion)
    failures = check.failures(args.zmp_margin)
    write_motion(args.out, robot, motion, check)
    table = write_summary(args.out, robot, motion, check, failures)
    write_figures(args.out, robot, motion, check, gif=not args.no_gif)
    whole = table[-1]
    took = float(motion.t[-1])
    print(
        f"{args.robot}: {args.steps} steps, {whole['advance']:.3f} m in {took:.2f} s, "
        f"{args.swing} swings, {args.com} COM, planned in {planned:.1f} s"
    )
    print(
        f"  copper loss {whole['copper_loss_per_m']:.1f} J/m, ∫τᵀτ dt "
        f"{whole['torque_sq_per_m']:.0f} N² m² s/m, least ZMP margin "
        f"{100 * check.zmp_margin.min():.2f} cm, least mid-swing sole height "
        f"{100 * check.mid_swing.min():.2f} cm"
    )
    print(f"  wrote {args.out}/: walk.csv, walk.npz, summary.md, summary.csv, figures")
    if failures:
        print("  the walk FAILS: " + "; ".join(failures), file=sys.stderr)
        return 1
    print("  passes every check (summary.md)")
    return 0
