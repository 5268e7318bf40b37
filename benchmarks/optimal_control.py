"""Minimum-effort solves (issues 12, 23): `gaitgeo.optimal.minimum_effort_batch` beside
CasADi + IPOPT looped in Python on the same problems, in one run.

Problems: the paper's swing leg, rest to rest, `qa = state 0 + 0.1 N(0, 1)`, `qb = state
1 + 0.1 N(0, 1)` rad, durations uniform in [0.4, 1.0] s (seeded), minimising ∫τᵀτ dt.

- JAX layouts (`--layouts`), at each batch size and node count (points = 2 x nodes),
  over every CPU device: `nested` (the default planner: `minimum_effort_batch`, each
  device solving its rows one after another, each from coarse levels halving down to 8
  nodes), `direct` (the same at `coarse=()`), `multistart` (`nested`, the
  `optimal.restart_ladders` solves and the `optimal.DURATION_CONTINUATION` starts, the
  lowest kept) and `vmap`
  (`jax.jit(jax.vmap(minimum_effort))` at `coarse=()`: every row as long as the
  slowest). First call (compile + run), the best of `--repeats` runs, BVP/s, Newton
  steps at `nodes` (mean, max) and on coarse levels (mean), successful rows. The
  `--one-device` layouts also run on one device in the same run, for the scaling.
- IPOPT: `tests/casadi_reference.py` (the same transcription, its own dynamics in
  CasADi symbols, lifted so that IPOPT sees a sparse Hessian; IPOPT at its defaults),
  built once per node count, solved in a Python loop over the first `--ipopt-rows`
  problems from the cubic (gaitgeo's default start): per-problem time and iterations.
- Quality (`--quality-nodes`): on those problems, and on two held-out sets of as many
  (other seeds: the restart ladders and the continuation's factors were chosen looking
  at the first set and the seed-1 set; the seed-2 set was not looked at), IPOPT also
  from the minimum-jerk quintic and through the same coarse ladders as `multistart`
  (its own coarse optima prolonged, as gaitgeo's); each JAX layout's optimum against
  IPOPT's from the cubic and against IPOPT's best of all those starts: lower, equal (to
  1e-6 relative) or higher.
- Crocoddyl (`--crocoddyl-python`, in its own environment: `make crocoddyl-env`): FDDP
  on the same problems in its own transcription (benchmarks/crocoddyl_reference.py),
  per-problem time, and where its motion re-simulates (it can exploit its RK4's error
  on the leg's fast passive dynamics) each layout's optimum against its cost.

Every CPU device: the rows are split over them by a `NamedSharding`, after
`gaitgeo.use_cpu_devices()`. (Before `use_cpu_devices` sized XLA's intra-op pool, the
two-device solve hung: docs/DESIGN.md, "Dependability".)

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
from gaitgeo.optimal import _prolongation, lgl_nodes  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from _crocoddyl import crocoddyl_solves  # noqa: E402
from _floor import three_link_floor  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent.parent / "tests"))
RESULTS_PATH = Path(__file__).parent / "results" / "optimal_control.json"
# Held-out problem sets: seed 1 was looked at to choose the restart ladders and the
# duration continuation's factors; seed 2 was not (twenty-third session).
HELD_OUT = {1: "quality_held_out", 2: "quality_held_out_seed2"}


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


LAYOUTS = ("nested", "direct", "multistart", "vmap")


def _solver(leg, nodes, layout, devices):
    """`(f, args_of)`: the batch solve of one layout and how its inputs are placed."""
    zero = jnp.zeros(3)
    if layout != "vmap":  # gaitgeo's batch planner: each device maps over its rows
        coarse = () if layout == "direct" else "auto"
        restarts = optimal.restart_ladders(nodes) if layout == "multistart" else ()
        continuation = optimal.DURATION_CONTINUATION if layout == "multistart" else ()

        def planner(a, b, t):
            return optimal.minimum_effort_batch(
                leg, a, b, t, va=zero, vb=zero, nodes=nodes, coarse=coarse,
                restarts=restarts, continuation=continuation, devices=devices,
            )  # fmt: skip

        return planner, lambda arrays: arrays

    def one(a, b, t):
        return optimal.minimum_effort(leg, a, b, t, va=zero, vb=zero, nodes=nodes, coarse=())

    return jax.jit(jax.vmap(one)), lambda arrays: _on_devices(arrays, devices)


def jax_batch(leg, nodes, qa, qb, T, repeats, devices, layout="nested"):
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
    coarse_it = np.asarray(out.coarse_iterations)[:rows]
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
        "coarse_iterations_mean": float(coarse_it.mean()),
        "successful": int(ok.sum()),
        "cost": np.asarray(out.cost)[:rows].tolist(),
    }


def ipopt_loop(leg, nodes, qa, qb, T):
    """IPOPT from the cubic on each problem, in a Python loop: per-problem time,
    iterations and each problem's optimal cost (inf where IPOPT did not succeed)."""
    from casadi_reference import IpoptMinimumEffort

    t0 = time.perf_counter()
    ref = IpoptMinimumEffort(leg, nodes, 2 * nodes)
    build = time.perf_counter() - t0
    times, iters, costs = [], [], []
    for i in range(len(T)):
        t0 = time.perf_counter()
        cost, _, stats = ref.solve(qa[i], qb[i], float(T[i]))
        times.append(time.perf_counter() - t0)
        iters.append(stats["iter_count"])
        costs.append(cost if stats["return_status"] == "Solve_Succeeded" else np.inf)
    return {
        "rows": len(T),
        "build_s": build,
        "per_problem_s": float(np.mean(times)),
        "bvp_per_s": 1.0 / float(np.mean(times)),
        "iterations_mean": float(np.mean(iters)),
        "ipopt_failed": int(np.sum(~np.isfinite(costs))),
        "cost": [float(c) for c in costs],
    }


def ipopt_starts(leg, nodes, qa, qb, T):
    """IPOPT's optimum of each problem from each start besides the cubic: the
    minimum-jerk quintic, through every coarse ladder of the `multistart` layout
    (each coarse optimum prolonged to the next level, as gaitgeo's nested iteration
    does) and by its duration continuation (the optimum in `k T`, from the cubic,
    started at `T`). `{start: [cost per problem]}` (inf where IPOPT did not succeed)."""
    from casadi_reference import IpoptMinimumEffort

    ladders = (optimal.halving(nodes), *optimal.restart_ladders(nodes))
    sizes = sorted({c for ladder in ladders for c in ladder} | {nodes})
    refs = {c: IpoptMinimumEffort(leg, c, 2 * c) for c in sizes}

    def solve(c, i, q0, duration=None):
        duration = float(T[i] if duration is None else duration)
        cost, Q, stats = refs[c].solve(qa[i], qb[i], duration, q0=q0)
        return (cost if stats["return_status"] == "Solve_Succeeded" else np.inf), Q

    def through(ladder, i, duration):
        """The optimum at `nodes` through a coarse ladder from the cubic."""
        q0 = refs[(*ladder, nodes)[0]].guess(qa[i], qb[i], duration, np.zeros(3), np.zeros(3))
        for c, finer in zip(ladder, (*ladder[1:], nodes)):
            _, Q = solve(c, i, q0, duration)
            q0 = _prolongation(c, finer) @ Q
        return solve(nodes, i, q0, duration)

    def quintic(i, c):
        x = jnp.asarray((lgl_nodes(c)[0] + 1) * T[i] / 2)
        return np.asarray(jax.vmap(gaitgeo.MinimumJerk(qa[i], qb[i], T[i]).position)(x))

    rows = range(len(T))
    out = {"minimum_jerk": [solve(nodes, i, quintic(i, nodes))[0] for i in rows]}
    for ladder in ladders:
        if ladder:
            name = "nested " + "-".join(map(str, ladder))
            out[name] = [through(ladder, i, T[i])[0] for i in rows]
    for k in optimal.DURATION_CONTINUATION:
        # As gaitgeo's: the optimum in k T through the default ladder, its nodal values
        # (the same polynomial in normalised time) the start at T.
        out[f"continuation x{k:g}"] = [
            solve(nodes, i, through(ladders[0], i, k * T[i])[1])[0] for i in rows
        ]
    return out


def compare(costs, reference) -> dict:
    """How many of `costs` are lower than, equal to (1e-6 relative) or higher than
    `reference`, problem by problem (a failed solve's inf is higher)."""
    c, r = np.asarray(costs, float), np.asarray(reference, float)
    equal = np.isfinite(c) & (np.abs(c - r) <= 1e-6 * np.abs(r))
    lower = ~equal & (c < r)
    return {
        "lower": int(lower.sum()),
        "equal": int(equal.sum()),
        "higher": int((~lower & ~equal).sum()),
        "at_least_as_low": int((lower | equal).sum()),
    }


def quality(leg, nodes, qa, qb, T, layouts, ipopt_cubic):
    """Each layout's optimum against IPOPT's from the cubic and IPOPT's best of every
    start, on these problems (`layouts`: `{layout: [cost per problem]}`)."""
    starts = ipopt_starts(leg, nodes, qa, qb, T)
    starts["cubic"] = ipopt_cubic
    best = np.min(np.array(list(starts.values())), axis=0)
    report = {"ipopt": starts, "ipopt_best": best.tolist(), "jax": {}}
    for layout, costs in layouts.items():
        report["jax"][layout] = {
            "cost": list(costs),
            "vs_ipopt_cubic": compare(costs, ipopt_cubic),
            "vs_ipopt_best": compare(costs, best),
        }
        v = report["jax"][layout]["vs_ipopt_best"]
        print(
            f"nodes {nodes:3d} {layout:10s} vs IPOPT's best of {len(starts)} starts: "
            f"lower {v['lower']}, equal {v['equal']}, higher {v['higher']} "
            f"(vs IPOPT from the cubic: {report['jax'][layout]['vs_ipopt_cubic']})",
            flush=True,
        )
    return report


def held_out_costs(leg, nodes, qa, qb, T, layouts, devices):
    """Each layout's optima on another problem set (one solve per layout)."""
    out = {}
    for layout in layouts:
        f, place = _solver(leg, nodes, layout, devices)
        out[layout] = np.asarray(f(*place((qa, qb, T))).cost)[: len(T)].tolist()
    return out


def crocoddyl_report(croc: list[dict], layouts: dict, tolerance: float = 1e-3) -> dict:
    """Crocoddyl's solves and, where its motion re-simulates to `tolerance` (its
    optimum is then a motion of the robot, not of its integrator's error), each
    layout's optimum against its cost: lower, within 1 % or higher."""
    applies = [r["converged"] and r["resimulated_end_error"] <= tolerance for r in croc]
    report = {
        "per_problem_s": float(np.mean([r["seconds"] for r in croc])),
        "iterations_mean": float(np.mean([r["iterations"] for r in croc])),
        "converged": int(sum(r["converged"] for r in croc)),
        "applies": int(sum(applies)),
        "resimulated_end_error": [r["resimulated_end_error"] for r in croc],
        "cost": [r["cost"] for r in croc],
        "jax": {},
    }
    for layout, costs in layouts.items():
        c = np.asarray(costs)[applies]
        r = np.asarray(report["cost"])[applies]
        report["jax"][layout] = {
            "lower": int(np.sum(c < 0.99 * r)),
            "within_1_percent": int(np.sum(np.abs(c - r) <= 0.01 * r)),
            "higher": int(np.sum(c > 1.01 * r)),
        }
    return report


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, nargs="+", default=[16, 32, 64])
    ap.add_argument("--batches", type=int, nargs="+", default=[64, 1024])
    ap.add_argument(
        "--max-rows-64",
        type=int,
        default=64,
        help="largest batch run at 64 nodes (1024 rows there take ~10 min on 2 cores)",
    )
    ap.add_argument("--layouts", nargs="+", choices=LAYOUTS, default=list(LAYOUTS[:3]))
    ap.add_argument("--max-rows-multistart", type=int, default=64)
    ap.add_argument("--one-device", nargs="*", choices=LAYOUTS, default=["nested"])
    ap.add_argument("--ipopt-rows", type=int, default=16)
    ap.add_argument("--quality-nodes", type=int, nargs="*", default=[16, 32])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument(
        "--crocoddyl-python",
        default=None,
        help="the interpreter of Crocoddyl's own environment (make crocoddyl-env); "
        "without it the Crocoddyl reference is skipped",
    )
    ap.add_argument("--crocoddyl-intervals", type=int, default=256)
    ap.add_argument("--out", default=str(RESULTS_PATH))
    args = ap.parse_args(argv)
    leg = swing_leg()
    qa, qb, T = problems(max(args.batches))
    devices = jax.devices()
    floor = three_link_floor()
    print(f"3-link floor (one batched 8-step integration, batch 4096): {floor:.0f}/s", flush=True)
    report = {"device": str(devices[0]), "n_devices": len(devices), "floor_per_s": floor}
    report["rows"] = []
    croc = None
    for nodes in args.nodes:
        row = {"nodes": nodes, **speed(leg, nodes, qa, qb, T, args, devices)}
        k = min(args.ipopt_rows, max(r["batch"] for r in row["jax"]))
        ip = ipopt_loop(leg, nodes, qa[:k], qb[:k], T[:k])
        row["ipopt"] = ip
        print(
            f"nodes {nodes:3d} IPOPT: {ip['bvp_per_s']:.2f} BVP/s ({ip['per_problem_s'] * 1e3:.1f} "
            f"ms per problem, {ip['iterations_mean']:.1f} iterations), failed "
            f"{ip['ipopt_failed']}",
            flush=True,
        )
        for r in row["jax"]:
            r["x_ipopt"] = r["bvp_per_s"] / ip["bvp_per_s"]
            print(
                f"nodes {nodes:3d} {r['layout']:10s} batch {r['batch']:5d}: "
                f"{r['x_ipopt']:.1f}x IPOPT per problem",
                flush=True,
            )
        if nodes in args.quality_nodes:
            costs = {r["layout"]: r.pop("cost")[:k] for r in row["jax"] if r["batch"] >= k}
            row["quality"] = quality(leg, nodes, qa[:k], qb[:k], T[:k], costs, ip["cost"])
            if args.crocoddyl_python and croc is None:  # the same problems at every node count
                croc = crocoddyl_solves(
                    args.crocoddyl_python, leg, args.crocoddyl_intervals, zip(qa[:k], qb[:k], T[:k])
                )
            if croc is not None:
                row["crocoddyl"] = crocoddyl_report(croc, costs)
                c = row["crocoddyl"]
                print(
                    f"nodes {nodes:3d} Crocoddyl FDDP ({args.crocoddyl_intervals} RK4 "
                    f"intervals): {c['per_problem_s'] * 1e3:.0f} ms per problem, "
                    f"{c['iterations_mean']:.0f} iterations, converged {c['converged']}/{k}, "
                    f"re-simulates to 1e-3 on {c['applies']}; there, gaitgeo vs Crocoddyl: "
                    f"{c['jax']}",
                    flush=True,
                )
            for seed, key in HELD_OUT.items():
                held = problems(k, seed=seed)
                jax_held = held_out_costs(leg, nodes, *held, list(costs), devices)
                cubic_held = ipopt_loop(leg, nodes, *held)["cost"]
                print(f"nodes {nodes:3d} held-out problems (seed {seed}):", flush=True)
                row[key] = quality(leg, nodes, *held, jax_held, cubic_held)
        for r in row["jax"]:
            r.pop("cost", None)
        report["rows"].append(row)
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        with open(args.out, "w") as f:  # after every node count: a long run keeps its rows
            json.dump(report, f, indent=1)


def speed(leg, nodes, qa, qb, T, args, devices) -> dict:
    """Every layout at every batch size (and on one device for `--one-device`)."""
    runs = []
    for layout, b in itertools.product(args.layouts, args.batches):
        if nodes >= 64 and b > args.max_rows_64:
            print(f"nodes {nodes}, batch {b}: skipped (--max-rows-64)", flush=True)
            continue
        if layout == "multistart" and b > args.max_rows_multistart:
            continue  # four solves a problem: the quality rows, not the largest batch
        rows = (qa[:b], qb[:b], T[:b])
        one = None
        if len(devices) > 1 and layout in args.one_device:
            one = jax_batch(leg, nodes, *rows, args.repeats, devices[:1], layout)
            one.pop("cost")
        r = jax_batch(leg, nodes, *rows, args.repeats, devices, layout)
        r["one_device"] = one
        runs.append(r)
        scaling = (
            ""
            if one is None
            else f"; one device {one['bvp_per_s']:.1f} BVP/s, "
            f"{r['bvp_per_s'] / one['bvp_per_s']:.2f}x over {len(devices)} devices"
        )
        print(
            f"nodes {nodes:3d} {layout:10s} batch {b:5d}: {r['bvp_per_s']:8.1f} BVP/s, first "
            f"call {r['first_call_s']:.1f} s, steps {r['iterations_mean']:.1f} (max "
            f"{r['iterations_max']}) + coarse {r['coarse_iterations_mean']:.1f}, "
            f"{r['successful']}/{b} solved{scaling}",
            flush=True,
        )
    return {"jax": runs}


if __name__ == "__main__":
    main()
