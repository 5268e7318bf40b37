"""How low is the least effort? The paper's swing leg, states 0 → 1 rest to rest, at
0.3, 0.5 and 1 s (issue 23): Crocoddyl's FDDP on a fine RK4 grid (its own environment,
`make crocoddyl-env`; benchmarks/crocoddyl_reference.py) beside gaitgeo's collocation
at 32 to 128 nodes, from its default start and from Crocoddyl's motion.

A collocation optimum is the least effort among polynomials of degree `nodes − 1` (an
upper bound on the least effort of all motions, up to its quadrature), and a local
one; Crocoddyl's is another transcription's, checked by integrating its torques again
at 64 RK4 steps per interval (`resimulated_end_error`).

Results: `benchmarks/results/least_effort_resolution.json`.
"""

import argparse
import json
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.interpolate import CubicHermiteSpline  # noqa: E402

from gaitgeo import optimal  # noqa: E402
from gaitgeo.models import SWING_LEG_STATE_0, SWING_LEG_STATE_1, swing_leg  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from _crocoddyl import crocoddyl_solves  # noqa: E402
from _floor import three_link_floor  # noqa: E402

RESULTS_PATH = Path(__file__).parent / "results" / "least_effort_resolution.json"


def from_states(states, duration, nodes):
    """Crocoddyl's knots as a collocation guess: the cubic Hermite interpolant of its
    states at the LGL nodes, as a polynomial trajectory."""
    states = np.asarray(states)
    n = states.shape[1] // 2
    t = np.linspace(0.0, duration, len(states))
    spline = CubicHermiteSpline(t, states[:, :n], states[:, n:])
    x = optimal.lgl_nodes(nodes)[0]
    vinv = np.linalg.inv(np.polynomial.legendre.legvander(x, nodes - 1))
    values = spline((x + 1) * duration / 2)
    return optimal.CollocationTrajectory(jnp.asarray(vinv @ values), jnp.asarray(duration))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--crocoddyl-python", required=True)
    ap.add_argument("--durations", type=float, nargs="+", default=[0.3, 0.5, 1.0])
    ap.add_argument("--intervals", type=int, default=1024)
    ap.add_argument("--nodes", type=int, nargs="+", default=[32, 64, 96, 128])
    ap.add_argument("--out", default=str(RESULTS_PATH))
    args = ap.parse_args(argv)
    leg = swing_leg()
    zero = jnp.zeros(3)
    floor = three_link_floor()
    print(f"3-link floor (one batched 8-step integration, batch 4096): {floor:.0f}/s", flush=True)
    ends = (SWING_LEG_STATE_0, SWING_LEG_STATE_1)
    croc = crocoddyl_solves(
        args.crocoddyl_python, leg, args.intervals, [(*ends, d) for d in args.durations]
    )
    report = {"floor_per_s": floor, "intervals": args.intervals, "rows": []}
    for duration, c in zip(args.durations, croc):
        states = np.asarray(c.pop("states"))
        row = {"duration": duration, "crocoddyl": c, "collocation": []}
        print(
            f"{duration} s: Crocoddyl {c['cost']:.6g} (converged {c['converged']}, "
            f"{c['iterations']} iterations, re-simulated end error "
            f"{c['resimulated_end_error']:.1e}); joint range {states[:, :3].min(0).round(2)} "
            f"to {states[:, :3].max(0).round(2)} rad, speeds up to "
            f"{np.abs(states[:, 3:]).max(0).round(1)} rad/s",
            flush=True,
        )
        for nodes in args.nodes:
            kw = dict(va=zero, vb=zero, nodes=nodes, max_steps=500)
            qa, qb = SWING_LEG_STATE_0, SWING_LEG_STATE_1
            default = optimal.minimum_effort(leg, qa, qb, duration, **kw)
            guess = from_states(states, duration, nodes)
            warm = optimal.minimum_effort(leg, qa, qb, duration, guess=guess, **kw)
            entry = {
                "nodes": nodes,
                "default_start": float(default.cost),
                "default_success": bool(default.success),
                "from_crocoddyl": float(warm.cost),
                "from_crocoddyl_success": bool(warm.success),
            }
            row["collocation"].append(entry)
            print(
                f"  {nodes:3d} nodes: default start {entry['default_start']:.6g}, from "
                f"Crocoddyl's motion {entry['from_crocoddyl']:.6g}",
                flush=True,
            )
        report["rows"].append(row)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
