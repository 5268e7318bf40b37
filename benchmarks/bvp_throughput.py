"""Throughput of batched swing-leg BVPs: gaitgeo methods against scipy.integrate.solve_bvp.

Run with `make bench` (or `python benchmarks/bvp_throughput.py --help`). Problems: the
paper's swing-leg states 0 and 1 (NOTES.md) with every joint perturbed by
N(0, 0.05 rad). Per method and batch size it reports the first call (compile + run),
the steady-state time, solves per second, success rate, path error against a
tight-tolerance shooting reference, and peak RSS. In the same run it times one batched
forward integration of the solved geodesics (the floor of any shooting method) and
scipy's `solve_bvp` (vectorised right-hand side, tol 1e-8) on a subset, one problem at
a time, as a SciPy user would. Results go to `benchmarks/results/bvp_throughput.json`.
"""

import argparse
import json
import os
import platform
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import gaitgeo  # noqa: E402

RESULTS_DIR = Path(__file__).parent / "results"


def peak_rss_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM"):
                return int(line.split()[1]) / 1024
    return float("nan")


def reset_peak_rss():
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def problems(n, seed=0):
    rng = np.random.default_rng(seed)
    qa = gaitgeo.models.SWING_LEG_STATE_0 + 0.05 * rng.normal(size=(n, 3))
    qb = gaitgeo.models.SWING_LEG_STATE_1 + 0.05 * rng.normal(size=(n, 3))
    return jnp.asarray(qa), jnp.asarray(qb)


def timed(fn, *args, repeats=2):
    reset_peak_rss()
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return out, first, float(np.median(times)), peak_rss_mib()


def scipy_rate(metric, qa, qb):
    from scipy.integrate import solve_bvp

    acc = jax.jit(jax.vmap(lambda q, v: gaitgeo.geodesic_acceleration(metric, q, v)))

    def rhs(s, y):
        q, v = y[:3].T, y[3:].T
        return np.concatenate([v.T, np.asarray(acc(q, v)).T])

    s = np.linspace(0, 1, 11)
    acc(jnp.zeros((11, 3)), jnp.zeros((11, 3)))  # compile outside the timing
    ok, t0 = 0, time.perf_counter()
    sols = []
    for a, b in zip(np.asarray(qa), np.asarray(qb)):
        guess = np.concatenate(
            [a[:, None] + s * (b - a)[:, None], np.repeat((b - a)[:, None], 11, 1)]
        )

        def bc(ya, yb, a=a, b=b):
            return np.concatenate([ya[:3] - a, yb[:3] - b])

        sol = solve_bvp(rhs, bc, s, guess, tol=1e-8, max_nodes=10000)
        ok += int(sol.success)
        sols.append(sol)
    dt = time.perf_counter() - t0
    return len(sols) / dt, ok / len(sols), sols


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 4096, 16384])
    parser.add_argument("--methods", nargs="+", default=["shooting", "default", "energy"])
    parser.add_argument("--energy-max-batch", type=int, default=4096)
    parser.add_argument("--scipy-rows", type=int, default=64)
    parser.add_argument("--model", choices=["paper", "chain"], default="paper")
    parser.add_argument("--out", default=str(RESULTS_DIR / "bvp_throughput.json"))
    args = parser.parse_args()

    metric = (
        gaitgeo.models.paper_swing_leg_metric()
        if args.model == "paper"
        else gaitgeo.models.swing_leg().metric
    )
    methods = {
        "shooting": gaitgeo.Shooting(),
        "default": gaitgeo.WarmStartShooting(),
        "energy": gaitgeo.EnergyMinimisation(nodes=33),
    }
    reference = gaitgeo.Shooting(rtol=1e-13, atol=1e-13, tol=1e-12, max_steps=12)
    ref_fn = jax.jit(
        jax.vmap(lambda a, b: gaitgeo.solve_geodesic(metric, a, b, reference, throw=False))
    )
    floor_fn = jax.jit(jax.vmap(lambda a, v: gaitgeo.exp_map(metric, a, v, throw=False)))

    rows = []
    qa_all, qb_all = problems(max(args.sizes))
    ref_all = ref_fn(qa_all, qb_all)
    print(f"reference solved: {float(ref_all.success.mean()):.4f} of {qa_all.shape[0]}")
    for name in args.methods:
        method = methods[name]
        fn = jax.jit(
            jax.vmap(lambda a, b, m=method: gaitgeo.solve_geodesic(metric, a, b, m, throw=False))
        )
        for n in args.sizes:
            if name == "energy" and n > args.energy_max_batch:
                continue
            qa, qb = qa_all[:n], qb_all[:n]
            geo, first, dt, rss = timed(fn, qa, qb)
            ref_q = ref_all.q[:n]
            if geo.q.shape[1] == ref_q.shape[1]:
                err = float(jnp.max(jnp.abs(geo.q - ref_q)))
            else:
                err = float(
                    jnp.max(
                        jnp.abs(
                            jax.vmap(lambda g, s: g.evaluate(s))(
                                ref_all[:n] if n > 1 else ref_all[:1], geo.s
                            )
                            - geo.q
                        )
                    )
                )
            row = dict(
                method=name,
                batch=n,
                first_call_s=first,
                time_s=dt,
                solves_per_s=n / dt,
                success_rate=float(geo.success.mean()),
                path_error_max=err,
                iterations_max=int(geo.iterations.max()),
                peak_rss_mib=rss,
            )
            if name == "shooting":
                _, _, floor_dt, _ = timed(floor_fn, qa, geo.v0)
                row["floor_time_s"] = floor_dt
                row["bvp_over_floor"] = dt / floor_dt
            rows.append(row)
            print(json.dumps(row))
    rate, ok, _ = scipy_rate(metric, qa_all[: args.scipy_rows], qb_all[: args.scipy_rows])
    scipy_row = dict(
        method="scipy.solve_bvp", batch=args.scipy_rows, solves_per_s=rate, success_rate=ok
    )
    print(json.dumps(scipy_row))
    out = dict(
        machine=dict(
            platform=platform.platform(),
            processor=platform.processor(),
            cpus=os.cpu_count(),
            jax=jax.__version__,
            device=str(jax.devices()[0]),
        ),
        model=args.model,
        rows=rows,
        scipy=scipy_row,
    )
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2))
    header = (
        "method", "batch", "first call (s)", "time (s)", "solves/s", "success",
        "path err", "BVP / floor", "peak RSS (MiB)",
    )  # fmt: skip
    print("\n| " + " | ".join(header) + " |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ratio = f"{r['bvp_over_floor']:.2f}" if "bvp_over_floor" in r else ""
        print(
            f"| {r['method']} | {r['batch']} | {r['first_call_s']:.1f} | {r['time_s']:.3f} | "
            f"{r['solves_per_s']:.0f} | {r['success_rate']:.4f} | "
            f"{r['path_error_max']:.1e} | {ratio} | {r['peak_rss_mib']:.0f} |"
        )
    print(f"| scipy.solve_bvp | {args.scipy_rows} (loop) | | | {rate:.1f} | {ok:.4f} | | | |")


if __name__ == "__main__":
    main()
