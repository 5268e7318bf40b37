"""Walking (issue 22): a 6-step walk of Talos and G1 with each swing planner, planned
and checked by Pinocchio; first call (in a fresh process, for the default planner),
time after compiling, and batches of walks over the step length and the step
duration (0.1-0.3 m, 0.6-1.0 s).

    python benchmarks/walking.py [--batch 256] [--geodesic-batch 32] [--robots talos,g1]
        [--out results/walking.json]

Targets (issue 22, 2-core machine, float64): a 6-step walk in <= 10 s after
compilation and <= 30 s on the first call; 256 walks at >= 10 walks/s (the geodesic
batch has 32 rows by default: ~1 walk/s); ZMP margin
>= 1 cm for the preview-control COM at 0.2 m steps and 0.8 s per step."""

import argparse
import json
import os
import subprocess
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
from _floor import three_link_floor  # noqa: E402

import gaitgeo  # noqa: E402
from gaitgeo._walking.report import walk_summary  # noqa: E402
from gaitgeo._walking.swing import SOLVED  # noqa: E402
from gaitgeo.gait import SWINGS, check_walk, walk, walk_batch, walker  # noqa: E402

gaitgeo.use_cpu_devices()  # one CPU device per core: the benchmark owns its process

FIRST_CALL = """
import time, jax
t = time.perf_counter()
jax.config.update("jax_enable_x64", True)
from gaitgeo.gait import walk, walker
m = walk(walker({robot!r}))
m.t.block_until_ready()
print(time.perf_counter() - t)
"""


def first_call(robot: str) -> float:
    """Seconds from `import` to a planned 6-step walk, in a fresh process, without a
    persistent compilation cache."""
    env = {**os.environ, "GAITGEO_CACHE_DIR": ""}
    out = subprocess.run(
        [sys.executable, "-c", FIRST_CALL.format(robot=robot)],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    )
    return float(out.stdout.strip().splitlines()[-1])


def best(fn, repeats=3) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    return min(times)


def planners(robot: str) -> list[dict]:
    w = walker(robot)
    rows = []
    for swing in SWINGS:
        t = time.perf_counter()
        motion = walk(w, swing=swing)
        motion.t.block_until_ready()
        compiled = time.perf_counter() - t
        after = best(lambda swing=swing: walk(w, swing=swing, step_length=0.2 + 1e-9).t)
        t = time.perf_counter()
        check = check_walk(w, motion)
        checking = time.perf_counter() - t
        rows.append(
            dict(
                robot=robot,
                swing=swing,
                first_in_process_s=compiled,
                after_compile_s=after,
                check_s=checking,
                **walk_summary(w, motion, check),
            )
        )
        print(json.dumps(rows[-1]), flush=True)
    return rows


def batch_rows(size: int) -> tuple[np.ndarray, np.ndarray]:
    """`size` walks over step lengths 0.1-0.3 m and step durations 0.6-1.0 s: a grid of
    about √size by √size, the rest of its last row dropped."""
    side = int(np.ceil(np.sqrt(size)))
    lengths, durations = np.meshgrid(np.linspace(0.1, 0.3, side), np.linspace(0.6, 1.0, side))
    return lengths.ravel()[:size], durations.ravel()[:size]


def batch(robot: str, size: int, swing: str) -> dict:
    lengths, durations = batch_rows(size)
    t = time.perf_counter()
    out = walk_batch(robot, lengths, None, durations, swing=swing)
    out.t.block_until_ready()
    first = time.perf_counter() - t
    w = walker(robot)
    again = best(lambda: walk_batch(w, lengths + 1e-9, None, durations, swing=swing).t, repeats=2)
    row = dict(
        robot=robot,
        swing=swing,
        batch=size,
        devices=len(jax.local_devices()),
        first_s=first,
        after_compile_s=again,
        walks_per_s=size / again,
        solved=int(np.sum(np.all(np.asarray(out.swing_result) == 0, axis=1))),
        ik_residual=float(np.max(out.ik_residual)),
    )
    print(json.dumps(row), flush=True)
    return row


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--batch", type=int, default=256, help="rows of the spline batches")
    p.add_argument(
        "--geodesic-batch",
        type=int,
        default=32,
        help="rows of the geodesic and least-effort batches (~1 walk/s)",
    )
    p.add_argument("--robots", default="talos,g1")
    p.add_argument("--batch-swings", default="cubic,geodesic,least-effort")
    p.add_argument(
        "--out", default=os.path.join(os.path.dirname(__file__), "results", "walking.json")
    )
    args = p.parse_args()
    robots = args.robots.split(",")
    floor = three_link_floor()
    print(f"3-link floor: {floor:,.0f} integrations/s (one device)", flush=True)
    result = {"floor": floor, "first_call": {}, "planners": [], "batch": []}
    for robot in robots:
        result["first_call"][robot] = first_call(robot)
        print(f"first call {robot}: {result['first_call'][robot]:.1f} s", flush=True)
    for robot in robots:
        result["planners"] += planners(robot)
    for swing in args.batch_swings.split(","):
        size = args.geodesic_batch if swing in SOLVED else args.batch
        result["batch"].append(batch(robots[-1], size, swing))
    result["floor_after"] = three_link_floor()
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
