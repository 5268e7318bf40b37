"""The energy method's solvers and discretisations, side by side (issue 9).

Problems: the swing-leg states 0 and 1 with every joint perturbed by N(0, 0.05 rad),
seed 0, float64, one jitted `vmap` per configuration on one CPU device (the optimistix
solvers' dense linear algebra partitions badly over several devices: see
`benchmarks/README.md`).
Solvers: the structured Newton (block-tridiagonal Hessian, the default), GEORCE
(closed-form LQ step, on its own left-node rule and on the midpoint rule),
`optimistix.BFGS`, and dense Newton (`optimistix.Newton` on the gradient), at 32, 64
and 128 segments (33/65/129 nodes). Length error is against a tight adaptive shooting
reference (rtol = atol = 1e-13). Each configuration's first call (compile + run) and
best-of-2 steady time are measured in this one process; peak RSS is the process
high-water mark, reset before each row. Results: `benchmarks/results/energy_methods.json`.
"""

import argparse
import json
import os
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optimistix as optx  # noqa: E402
from _rss import peak_rss_mib, reset_peak_rss  # noqa: E402

import gaitgeo  # noqa: E402

RESULTS_DIR = Path(__file__).parent / "results"


def problems(n, seed=0):
    rng = np.random.default_rng(seed)
    qa = gaitgeo.models.SWING_LEG_STATE_0 + 0.05 * rng.normal(size=(n, 3))
    qb = gaitgeo.models.SWING_LEG_STATE_1 + 0.05 * rng.normal(size=(n, 3))
    return jnp.asarray(qa), jnp.asarray(qb)


def batched(model, method):
    return jax.jit(jax.vmap(lambda a, b: gaitgeo.solve_geodesic(model, a, b, method, throw=False)))


def configurations(segments):
    nodes = segments + 1
    E = gaitgeo.EnergyMinimisation
    return {
        "structured Newton, midpoint": E(nodes=nodes),
        "structured Newton, midpoint, no error estimate": E(nodes=nodes, error_estimate=False),
        "structured Newton, hermite (4th order)": E(nodes=nodes, discretisation="hermite"),
        "GEORCE, left rule (as published)": E(
            nodes=nodes, discretisation="left", solver="georce", error_estimate=False
        ),
        "GEORCE step, midpoint rule": E(nodes=nodes, solver="georce", error_estimate=False),
        "BFGS, midpoint": E(
            nodes=nodes, solver=optx.BFGS(rtol=1e-11, atol=1e-11), error_estimate=False
        ),
        "dense Newton, midpoint": E(
            nodes=nodes, solver=optx.Newton(rtol=1e-11, atol=1e-11), error_estimate=False
        ),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--segments", type=int, nargs="+", default=[32, 64, 128])
    parser.add_argument("--batches", type=int, nargs="+", default=[256, 4096])
    parser.add_argument(
        "--slow-max-batch",
        type=int,
        default=256,
        help="BFGS and dense Newton only up to this batch (at 4096 they run for tens of "
        "minutes: see benchmarks/README.md)",
    )
    parser.add_argument("--only", nargs="+", default=None, help="solver names to run")
    parser.add_argument("--out", default=str(RESULTS_DIR / "energy_methods.json"))
    args = parser.parse_args()

    leg = gaitgeo.models.swing_leg()
    qa_all, qb_all = problems(max(args.batches))
    tight = gaitgeo.Shooting(steps=None, rtol=1e-13, atol=1e-13, tol=1e-12, max_steps=12)
    ref = batched(leg, tight)(qa_all, qb_all)
    print(f"reference solved: {float(ref.success.mean()):.4f}", flush=True)
    rows = []
    for segments in args.segments:
        for name, method in configurations(segments).items():
            if args.only and name not in args.only:
                continue
            slow = name.startswith(("BFGS", "dense"))
            for batch in args.batches:
                if slow and batch > args.slow_max_batch:
                    continue
                qa, qb = qa_all[:batch], qb_all[:batch]
                solve = batched(leg, method)
                reset_peak_rss()
                t0 = time.perf_counter()
                geo = jax.block_until_ready(solve(qa, qb))
                first = time.perf_counter() - t0
                t0 = time.perf_counter()
                geo = jax.block_until_ready(solve(qa, qb))
                steady = time.perf_counter() - t0
                row = dict(
                    solver=name,
                    segments=segments,
                    batch=batch,
                    first_call_s=first,
                    compile_s_approx=first - steady,
                    time_s=steady,
                    bvp_per_s=batch / steady,
                    success_rate=float(geo.success.mean()),
                    iterations_max=int(geo.iterations.max()),
                    iterations_mean=float(geo.iterations.mean()),
                    length_error_max=float(jnp.max(jnp.abs(geo.length - ref.length[:batch]))),
                    error_estimate_max=float(jnp.max(geo.error_estimate)),
                    peak_rss_mib=peak_rss_mib(),
                )
                rows.append(row)
                print(json.dumps(row), flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(
        json.dumps({"cpus": os.cpu_count(), "jax": jax.__version__, "rows": rows}, indent=2)
    )
    head = (
        "solver", "segments", "batch", "BVP/s", "success", "iters max (mean)",
        "length err", "error est.", "compile ≈ (s)", "peak RSS (MiB)",
    )  # fmt: skip
    print("\n| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for r in rows:
        print(
            f"| {r['solver']} | {r['segments']} | {r['batch']} | {r['bvp_per_s']:.0f} | "
            f"{r['success_rate']:.4f} | {r['iterations_max']} ({r['iterations_mean']:.1f}) | "
            f"{r['length_error_max']:.1e} | {r['error_estimate_max']:.1e} | "
            f"{r['compile_s_approx']:.1f} | {r['peak_rss_mib']:.0f} |"
        )


if __name__ == "__main__":
    main()
