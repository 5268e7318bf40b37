"""`gaitgeo demo` (the paper's swing-leg geodesic by every method) and `gaitgeo paper`
(the reproduction of Zhang & Zhou's experiments as simulations)."""

import time

import jax.numpy as jnp
import numpy as np

import gaitgeo

from .. import paper
from ..paper import DEFAULT_DURATION
from .common import UsageError, print_geodesic


def add_parsers(sub) -> None:
    demo = sub.add_parser(
        "demo", help="solve the paper's swing-leg geodesic and print v0, length, energy"
    )
    demo.set_defaults(func=run_demo)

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
        help="skip the comparison with the minimum-effort optimum over 0.3-2 s (about "
        "10 s on 2 cores)",
    )
    paper.set_defaults(func=run_paper)


def run_demo(args) -> int:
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
        print_geodesic(geo)
    ok = all(bool(g.success) for _, g in rows)
    return 0 if ok else 1


def run_paper(args) -> int:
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
