"""Minimum-effort solves (issue 12): `gaitgeo.optimal.minimum_effort` batched with
`jax.vmap`, beside CasADi + IPOPT looped in Python on the same problems, in one run.

Problems: the paper's swing leg, rest to rest, `qa = state 0 + 0.1 N(0, 1)`, `qb = state
1 + 0.1 N(0, 1)` rad, durations uniform in [0.4, 1.0] s (seeded), minimising ∫τᵀτ dt.

- JAX: `optimal.minimum_effort_batch` (`--layouts planner`, the default: each device
  solves its rows one after another, each stopping on its own) and/or
  `jax.jit(jax.vmap(minimum_effort))` (`vmap`: every row runs as long as the slowest),
  at each batch size and node count (points = 2 x nodes), over every CPU device
  (below): first call (compile + run), the best of `--repeats` runs, BVP/s, Newton
  steps (mean, max), and the count of successful rows.
- IPOPT: `tests/casadi_reference.py` (the same transcription, its own dynamics in
  CasADi symbols, lifted so that IPOPT sees a sparse Hessian; IPOPT at its defaults),
  built once per node count and solved in a Python loop over the first `--ipopt-rows`
  problems: per-problem time, iterations, and agreement of the optimal cost with JAX's
  on each problem (to 1e-6 relative; where both succeed and differ, the two solvers
  found different local minima, which is counted separately).

Every CPU device: the rows are split over them by a `NamedSharding`, after
`gaitgeo.use_cpu_devices()`; each batch also runs on one device in the same run, for the
scaling ratio. (Before `use_cpu_devices` sized XLA's intra-op pool, the two-device solve
hung: docs/DESIGN.md, "Dependability".)

Results: `benchmarks/results/optimal_control.json`.
"""

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import jax

import gaitgeo

gaitgeo.use_cpu_devices()  # one CPU device per core: the benchmark owns its process
jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax.sharding import Mesh, NamedSharding  # noqa: E402
from jax.sharding import PartitionSpec as P  # noqa: E402

from gaitgeo import RESULTS, optimal  # noqa: E402
from gaitgeo.models import SWING_LEG_STATE_0, SWING_LEG_STATE_1, swing_leg  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from _floor import three_link_floor  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent.parent / "tests"))
RESULTS_PATH = Path(__file__).parent / "results" / "optimal_control.json"


def problems(k, seed=0):
    rng = np.random.default_rng(seed)
    qa = SWING_LEG_STATE_0 + 0.1 * rng.normal(size=(k, 3))
    qb = SWING_LEG_STATE_1 + 0.1 * rng.normal(size=(k, 3))
    return qa, qb, rng.uniform(0.4, 1.0, size=k)


def _on_devices(arrays, devices):
    """The rows split over `devices` (padded by repeating the last row to a multiple)."""
    rows = len(arrays[0])
    padded = -(-rows // len(devices)) * len(devices)
    arrays = tuple(np.concatenate([x, np.repeat(x[-1:], padded - rows, axis=0)]) for x in arrays)
    if len(devices) == 1:
        return jax.device_put(arrays, devices[0])
    return jax.device_put(arrays, NamedSharding(Mesh(np.array(devices), ("rows",)), P("rows")))


def _solver(leg, nodes, layout, devices):
    """`(f, args_of)`: the batch solve of one layout and how its inputs are placed."""
    zero = jnp.zeros(3)
    if layout == "planner":  # gaitgeo's batch planner: each device maps over its rows

        def planner(a, b, t):
            return optimal.minimum_effort_batch(
                leg, a, b, t, va=zero, vb=zero, nodes=nodes, devices=devices
            )

        return planner, lambda arrays: arrays

    def one(a, b, t):
        return optimal.minimum_effort(leg, a, b, t, va=zero, vb=zero, nodes=nodes)

    return jax.jit(jax.vmap(one)), lambda arrays: _on_devices(arrays, devices)


def jax_batch(leg, nodes, qa, qb, T, repeats, devices, layout="planner"):
    f, place = _solver(leg, nodes, layout, devices)
    args = place((qa, qb, T))
    t0 = time.perf_counter()
    out = jax.block_until_ready(f(*args))
    first = time.perf_counter() - t0
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(f(*args))
        best = min(best, time.perf_counter() - t0)
    rows = len(T)
    ok = np.asarray(out.result == RESULTS.successful)[:rows]
    it = np.asarray(out.iterations)[:rows]
    return {
        "layout": layout,
        "batch": int(rows),
        "devices": len(devices),
        "first_call_s": first,
        "run_s": best,
        "compile_s_estimate": first - best,
        "bvp_per_s": len(T) / best,
        "iterations_mean": float(it.mean()),
        "iterations_max": int(it.max()),
        "successful": int(ok.sum()),
        "cost": np.asarray(out.cost)[:rows].tolist(),
    }


def ipopt_loop(leg, nodes, qa, qb, T, jax_cost):
    from casadi_reference import IpoptMinimumEffort

    t0 = time.perf_counter()
    ref = IpoptMinimumEffort(leg, nodes, 2 * nodes)
    build = time.perf_counter() - t0
    times, iters, agree, other, failed = [], [], 0, 0, 0
    for i in range(len(T)):
        t0 = time.perf_counter()
        cost, _, stats = ref.solve(qa[i], qb[i], float(T[i]))
        times.append(time.perf_counter() - t0)
        iters.append(stats["iter_count"])
        if stats["return_status"] != "Solve_Succeeded":
            failed += 1
        elif abs(cost - jax_cost[i]) <= 1e-6 * abs(cost):
            agree += 1
        else:
            other += 1
    return {
        "rows": len(T),
        "build_s": build,
        "per_problem_s": float(np.mean(times)),
        "bvp_per_s": 1.0 / float(np.mean(times)),
        "iterations_mean": float(np.mean(iters)),
        "cost_agrees_1e-6": agree,
        "different_local_minimum": other,
        "ipopt_failed": failed,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, nargs="+", default=[16, 32, 64])
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024])
    ap.add_argument(
        "--max-rows-64",
        type=int,
        default=64,
        help="largest batch run at 64 nodes (1024 rows there take ~10 min on 2 cores)",
    )
    ap.add_argument(
        "--layouts",
        nargs="+",
        choices=["planner", "vmap"],
        default=["planner"],
        help="planner: optimal.minimum_effort_batch (a lax.map per device); vmap: "
        "jax.jit(jax.vmap(minimum_effort)), every row as long as the slowest",
    )
    ap.add_argument("--ipopt-rows", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default=str(RESULTS_PATH))
    args = ap.parse_args(argv)
    leg = swing_leg()
    qa, qb, T = problems(max(args.batches))
    devices = jax.devices()
    floor = three_link_floor()
    print(f"3-link floor (one batched 8-step integration, batch 4096): {floor:.0f}/s", flush=True)
    report = {"device": str(devices[0]), "n_devices": len(devices), "floor_per_s": floor}
    report["rows"] = []
    for nodes in args.nodes:
        runs = []
        for layout, b in itertools.product(args.layouts, args.batches):
            if nodes >= 64 and b > args.max_rows_64:
                print(f"nodes {nodes}, batch {b}: skipped (--max-rows-64)", flush=True)
                continue
            one = None
            rows = (qa[:b], qb[:b], T[:b])
            if len(devices) > 1 and b > 1:
                one = jax_batch(leg, nodes, *rows, args.repeats, devices[:1], layout)
                one.pop("cost")
            r = jax_batch(leg, nodes, *rows, args.repeats, devices, layout)
            r["one_device"] = one
            runs.append(r)
            scaling = (
                ""
                if one is None
                else (
                    f"; one device {one['bvp_per_s']:.1f} BVP/s, "
                    f"{r['bvp_per_s'] / one['bvp_per_s']:.2f}x over {len(devices)} devices"
                )
            )
            print(
                f"nodes {nodes:3d} {layout:7s} batch {b:5d}: {r['bvp_per_s']:8.1f} BVP/s, "
                f"first call "
                f"{r['first_call_s']:.1f} s, steps {r['iterations_mean']:.1f} (max "
                f"{r['iterations_max']}), {r['successful']}/{b} solved{scaling}",
                flush=True,
            )
        k = min(args.ipopt_rows, max(r["batch"] for r in runs))
        biggest = max(runs, key=lambda r: (r["batch"], r["bvp_per_s"]))
        ip = ipopt_loop(leg, nodes, qa[:k], qb[:k], T[:k], biggest["cost"])
        print(
            f"nodes {nodes:3d} IPOPT: {ip['bvp_per_s']:.2f} BVP/s ({ip['per_problem_s'] * 1e3:.1f} "
            f"ms per problem, {ip['iterations_mean']:.1f} iterations), cost agrees on "
            f"{ip['cost_agrees_1e-6']}/{k}, different local minimum "
            f"{ip['different_local_minimum']}, "
            f"IPOPT failed {ip['ipopt_failed']}",
            flush=True,
        )
        for r in runs:
            r.pop("cost")
        report["rows"].append(
            {
                "nodes": nodes,
                "jax": runs,
                "ipopt": ip,
                "speedup_at_largest_batch": biggest["bvp_per_s"] / ip["bvp_per_s"],
            }
        )
        print(
            f"nodes {nodes:3d}: JAX ({biggest['layout']}) at batch {biggest['batch']} / "
            f"IPOPT loop = "
            f"{biggest['bvp_per_s'] / ip['bvp_per_s']:.2f}x per problem",
            flush=True,
        )
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        with open(args.out, "w") as f:  # after every node count: a long run keeps its rows
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
