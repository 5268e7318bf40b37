"""The paper's question on a real robot (issue 22, notebook 07): Talos and G1 walking six
0.2 m steps at 0.8 s per step,

1. with each swing planner (geodesic, cubic spline, minimum jerk) at equal clearance:
   copper loss and ∫τᵀτ dt per metre, peak torque, ZMP margin;
2. with the paper's LIPM-geodesic COM against preview control's: the ZMP margin by
   Pinocchio's full dynamics at 0.2 m (geodesic swings) and over step lengths (cubic);
3. a design study on the G1: the step length and COM height that minimise the steady
   steps' copper loss per metre at a given speed (0.25 m/s: each step lasts its length
   over the speed), by gradient through the whole walk
   (`gaitgeo.design.optimise` on `WalkDesign`, optax's L-BFGS), the grid around it
   beside, the optimum checked by Pinocchio.

Every walk is checked by `check_walk` (Pinocchio). Writes
`results/walking_study.npz` (what notebook 07 plots) and `results/walking_study.json`.

    python benchmarks/walking_study.py [--robots talos,g1] [--design-steps 30]
        [--parts planners,com,design]   (some parts: the others' results are kept)
"""

import argparse
import json
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _floor import three_link_floor  # noqa: E402

from gaitgeo._walking.report import walk_summary  # noqa: E402
from gaitgeo.design import optimise, walk_design  # noqa: E402
from gaitgeo.gait import COM_PLANS, SWINGS, check_walk, walk, walk_effort, walker  # noqa: E402

HERE = os.path.dirname(__file__)
#: Step lengths of the COM plans' comparison (m), at 0.8 s per step, cubic swings.
COM_LENGTHS = (0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4)
#: The design study's bounds: step length (m) and COM height (m) of the G1.
DESIGN_BOUNDS = ((0.1, 0.4), (0.56, 0.67))
#: Its walking speed (m/s): the G1 defaults' 0.2 m steps at 0.8 s each.
DESIGN_SPEED = 0.25


def _record(data: dict, key: str, w, motion, check) -> dict:
    """The walk's table row and its series for the figures, under `key/` in `data`."""
    for name, value in (
        ("t", motion.t),
        ("com", motion.com),
        ("zmp", check.zmp),
        ("zmp_margin", check.zmp_margin),
        ("feet", motion.feet),
        ("torque", check.torque),
        ("contact", motion.contact),
    ):
        data[f"{key}/{name}"] = np.asarray(value)
    return walk_summary(w, motion, check)


def planners(robot: str, data: dict) -> dict:
    """Part 1: each swing planner, the preview COM."""
    w = walker(robot)
    rows = {}
    for swing in SWINGS:
        motion = walk(w, swing=swing)
        rows[swing] = _record(data, f"{robot}/{swing}", w, motion, check_walk(w, motion))
        print(robot, swing, json.dumps(rows[swing]), flush=True)
    return rows


def com_plans(robot: str, data: dict) -> dict:
    """Part 2: the paper's COM against preview control's."""
    w = walker(robot)
    rows = {}
    for com in COM_PLANS:
        motion = walk(w, com=com)  # geodesic swings, 0.2 m
        row = _record(data, f"{robot}/com/{com}", w, motion, check_walk(w, motion))
        gap = np.asarray(motion.cart_zmp - motion.zmp_reference)
        row["cart_zmp_stray"] = float(np.linalg.norm(gap, axis=1).max())
        margins, residuals = [], []
        for length in COM_LENGTHS:
            m = walk(w, swing="cubic", com=com, step_length=length)
            margins.append(float(check_walk(w, m).zmp_margin.min()))
            residuals.append(float(jnp.max(m.ik_residual)))
        row["cubic_zmp_margins"] = margins
        row["cubic_ik_residuals"] = residuals  # above REACH_TOL: out of the legs' reach
        data[f"{robot}/com/{com}/margins"] = np.asarray(margins)
        data[f"{robot}/com/{com}/ik_residuals"] = np.asarray(residuals)
        rows[com] = row
        print(robot, com, json.dumps(row), flush=True)
    data["com_lengths"] = np.asarray(COM_LENGTHS)
    return rows


def design(steps: int, data: dict) -> dict:
    """Part 3: the design study (G1, cubic swings): `gaitgeo.design.optimise`
    (projected L-BFGS with a line search) on `WalkDesign` at `DESIGN_SPEED`, the steady
    steps' copper loss per metre with torques over their limits penalised, in the box
    `DESIGN_BOUNDS`, from the G1's defaults; a grid of the same objective for the
    figure; start and optimum checked by Pinocchio."""
    w = walker("g1")
    objective = walk_design(w, swing="cubic", speed=DESIGN_SPEED)
    start = {"step_length": jnp.asarray(0.2), "com_height": jnp.asarray(w.com_height)}
    names = ("step_length", "com_height")
    lower = {n: b[0] for n, b in zip(names, DESIGN_BOUNDS)}
    upper = {n: b[1] for n, b in zip(names, DESIGN_BOUNDS)}
    t = time.perf_counter()
    result = optimise(objective, start, lower=lower, upper=upper, steps=steps, tol=1e-6)
    took = time.perf_counter() - t
    best = {n: float(result.params[n]) for n in names}
    rows = {}
    for name, params in (("start", start), ("best", result.params)):
        motion = objective.motion(params)
        rows[name] = _record(data, f"g1/design/{name}", w, motion, check_walk(w, motion))
        steady = walk_effort(w, motion, steady=True)
        rows[name]["steady_copper_loss_per_m"] = float(steady.per_metre("copper_loss"))
        rows[name].update({n: float(params[n]) for n in names})
        rows[name]["step_duration"] = float(params["step_length"]) / DESIGN_SPEED
    lengths, heights = np.linspace(*DESIGN_BOUNDS[0], 7), np.linspace(*DESIGN_BOUNDS[1], 5)
    grid = np.full((len(lengths), len(heights)), np.nan)
    residual = np.full_like(grid, np.nan)
    for i, length in enumerate(lengths):
        for j, height in enumerate(heights):
            motion = objective.motion({"step_length": length, "com_height": height})
            residual[i, j] = float(jnp.max(motion.ik_residual))
            grid[i, j] = float(walk_effort(w, motion, steady=True).per_metre("copper_loss"))
    # Per iteration: the value, then the variables flat in the order JAX flattens a dict
    # (sorted names: com_height, step_length).
    history = np.column_stack([result.history["value"], np.asarray(result.history["x"])])
    data.update(
        {
            "g1/design/history": history,
            "g1/design/grid": grid,
            "g1/design/grid_ik_residual": residual,
            "g1/design/grid_lengths": lengths,
            "g1/design/grid_heights": heights,
        }
    )
    return dict(
        speed=DESIGN_SPEED,
        start=rows["start"],
        best=rows["best"],
        optimum=best,
        iterations=int(result.iterations),
        converged=bool(result.converged),
        message=result.message,
        seconds=took,
    )


PARTS = ("planners", "com", "design")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--robots", default="talos,g1")
    p.add_argument("--design-steps", type=int, default=30)
    p.add_argument("--parts", default=",".join(PARTS), help="run these; keep the others")
    p.add_argument("--out", default=os.path.join(HERE, "results", "walking_study"))
    args = p.parse_args()
    floor = three_link_floor()
    print(f"3-link floor: {floor:,.0f} integrations/s (one device)", flush=True)
    parts = args.parts.split(",")
    data: dict = {}
    result: dict = {"planners": {}, "com": {}}
    if os.path.exists(args.out + ".json") and set(parts) != set(PARTS):
        with open(args.out + ".json") as f:
            result = json.load(f)
        data = dict(np.load(args.out + ".npz"))
    result.setdefault("floors", {}).update({part: floor for part in parts})
    for robot in args.robots.split(","):
        if "planners" in parts:
            result["planners"][robot] = planners(robot, data)
        if "com" in parts:
            result["com"][robot] = com_plans(robot, data)
    if "design" in parts:
        result["design"] = design(args.design_steps, data)
    np.savez_compressed(args.out + ".npz", **data)
    with open(args.out + ".json", "w") as f:
        json.dump(result, f, indent=1)
    print(f"wrote {args.out}.npz and .json")


if __name__ == "__main__":
    main()
