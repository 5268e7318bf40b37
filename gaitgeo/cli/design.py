"""`gaitgeo design SPEC.toml --out DIR [--resume]`: a design study from a TOML spec."""

import argparse
import os
import time

from ..design import SpecError, load_spec, run_spec
from .common import UsageError

HELP = """\
Run a gradient-based design study: optimise robot and gait parameters through the
geodesic solves, from a TOML spec, or a shipped study by name: swing_leg, lipm_step,
g1_gears (the Unitree G1 leg's gear ratios; ~5 minutes, most of it compiling),
walk_g1 (the G1's step length and COM height through a whole walk; ~10 minutes)
(gaitgeo/design/specs/).

DIR receives history.csv (one row per iteration, rewritten after every step, with a
checkpoint beside it), and when the optimiser stops: best.json (the parameters),
before_after.md and before_after.csv (every effort measure of the initial and the
optimised design, re-solved with an independent tight-tolerance solver; a walk
study's: both walks checked by Pinocchio) and convergence.png. Ctrl-C or a kill keeps
the history; --resume continues from the last completed step. A bad spec exits with
status 2, names the key and the reason, and writes nothing.
"""

EPILOG = """\
examples:
  gaitgeo design swing_leg --out design-leg
  gaitgeo design g1_gears --out design-g1
  gaitgeo design my_study.toml --out design-mine --resume
"""

_FINISHED = ("best.json", "before_after.md", "before_after.csv", "convergence.png")


def add_parser(sub):
    p = sub.add_parser(
        "design",
        help="optimise robot and gait parameters through the geodesic solves (TOML spec)",
        description=HELP,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "spec",
        metavar="SPEC.toml",
        help="the design spec, or swing_leg / lipm_step / g1_gears / walk_g1 (shipped)",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:

    try:
        spec = load_spec(args.spec)
    except SpecError as e:
        raise UsageError(f"{args.spec}: {e}") from None
    checkpoint = os.path.join(args.out, "checkpoint.npz")
    if os.path.exists(checkpoint) and not args.resume:
        raise UsageError(
            f"--out {args.out} holds an unfinished or finished run (checkpoint.npz); pass "
            "--resume to continue it, or choose another folder."
        )
    if args.resume and not os.path.exists(checkpoint):
        raise UsageError(f"--resume: {args.out} has no checkpoint.npz to continue from.")
    for name in _FINISHED:  # a resumed run rewrites its results when it finishes
        path = os.path.join(args.out, name)
        if os.path.exists(path):
            os.remove(path)
    start = time.perf_counter()
    created = not os.path.exists(args.out)
    try:
        result, table = run_spec(spec, args.out, resume=args.resume, progress=not args.no_progress)
    except ValueError as e:  # the start's objective is not finite, or a foreign checkpoint
        if created and os.path.isdir(args.out) and not os.listdir(args.out):
            os.rmdir(args.out)
        raise UsageError(str(e)) from None
    objective = next(r for r in table if r["measure"] == "objective (tight re-solve)")
    print(
        f"{spec.study_name}: {'converged' if result.converged else 'NOT converged'} after "
        f"{result.iterations} steps ({result.message})"
    )
    print(
        f"objective {objective['initial']:.6g} -> {objective['optimised']:.6g} "
        f"(x{objective['ratio']:.4f}, tight re-solve)"
    )
    for k, v in result.params.items():
        print(f"  {k:>16} = {v}")
    print(f"wrote {args.out}/ in {time.perf_counter() - start:.1f} s")
    return 0 if result.converged else 1
