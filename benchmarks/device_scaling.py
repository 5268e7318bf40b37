"""Why `minimum_effort` gains less than 2x from two CPU devices (issue 18): the cores
one device already uses.

The same vmapped `minimum_effort` (the paper's leg, rest to rest, ∫τᵀτ dt, the problems
of `optimal_control.py`) on one CPU device and split over two by a `NamedSharding`, in
one process. For each call: wall time, the process's CPU time (user + system, from
`resource.getrusage`), and their ratio, the cores busy on average. If one device keeps
more than one core busy (XLA's intra-op pool runs LAPACK's batched kernels and large
dots on several threads), two devices can gain at most the share of the work that ran
on one core.

    python benchmarks/device_scaling.py --nodes 16 --batches 64 1024

Results: `benchmarks/results/device_scaling.json`.
"""

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import jax

import gaitgeo

gaitgeo.use_cpu_devices()
jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
from jax.sharding import Mesh, NamedSharding  # noqa: E402
from jax.sharding import PartitionSpec as P  # noqa: E402

from gaitgeo import optimal  # noqa: E402
from gaitgeo.models import swing_leg  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from _floor import three_link_floor  # noqa: E402
from optimal_control import problems  # noqa: E402

RESULTS_PATH = Path(__file__).parent / "results" / "device_scaling.json"


def _cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _solver(nodes: int):
    leg = swing_leg()

    def one(qa, qb, T):
        zero = jax.numpy.zeros(3)
        out = optimal.minimum_effort(leg, qa, qb, T, va=zero, vb=zero, nodes=nodes)
        return out.cost, out.iterations, out.success

    return jax.jit(jax.vmap(one))


def _timed(fn, args, repeats: int):
    jax.block_until_ready(fn(*args))  # compile and warm
    best = None
    for _ in range(repeats):
        c0, t0 = _cpu_seconds(), time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        wall, cpu = time.perf_counter() - t0, _cpu_seconds() - c0
        if best is None or wall < best[0]:
            best = (wall, cpu, out)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=16)
    ap.add_argument("--batches", type=int, nargs="+", default=[64, 1024])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default=str(RESULTS_PATH))
    args = ap.parse_args()
    devices = jax.devices()
    floor = three_link_floor()
    print(f"3-link floor (one batched 8-step integration, batch 4096): {floor:.0f}/s")
    fn = _solver(args.nodes)
    rows = []
    for batch in args.batches:
        qa, qb, T = problems(batch)
        row = {"batch": batch, "nodes": args.nodes}
        for label, devs in (("one_device", devices[:1]), ("all_devices", devices)):
            spec = NamedSharding(Mesh(np.asarray(devs), ("rows",)), P("rows"))
            placed = jax.device_put((qa, qb, T), spec)
            wall, cpu, (cost, steps, ok) = _timed(fn, placed, args.repeats)
            row[label] = {
                "devices": len(devs),
                "seconds": wall,
                "bvp_per_s": batch / wall,
                "cpu_seconds": cpu,
                "cores_busy": cpu / wall,
                "steps_mean": float(np.mean(steps)),
                "steps_max": int(np.max(steps)),
                "solved": int(np.sum(ok)),
            }
            print(batch, label, json.dumps(row[label]), flush=True)
        row["ratio"] = row["all_devices"]["bvp_per_s"] / row["one_device"]["bvp_per_s"]
        rows.append(row)
        print(f"batch {batch}: {row['ratio']:.2f}x with {len(devices)} devices", flush=True)
    Path(args.out).write_text(
        json.dumps({"floor_per_s": floor, "cores": len(devices), "rows": rows}, indent=1)
    )


if __name__ == "__main__":
    main()
