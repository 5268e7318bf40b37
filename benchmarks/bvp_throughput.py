"""Interactive speed and throughput of the geodesic BVP solvers (issue 8).

Run with `make bench` (or `python benchmarks/bvp_throughput.py --help`). Problems: the
paper's swing-leg states 0 and 1 (NOTES.md) with every joint perturbed by
N(0, 0.05 rad), seed 0, float64. It reports, in one run:

- **first calls in fresh processes**: `solve_geodesic` (default method and shooting),
  `jax.grad` of its energy, `exp_map`, `effort`, each timed in its own subprocess
  (imports excluded), and the eager time of the 2nd..10th call with new endpoints;
- **`gaitgeo plan` wall time**, cold process, with an empty and with a warm
  persistent compilation cache;
- **throughput** per method and batch: one device against the same program with the
  rows split over one CPU device per core (`gaitgeo.solve_batch`), success rate, path
  error against a tight adaptive shooting reference (rtol = atol = 1e-13), and the
  gradient of the batch's summed energy against the forward time;
- **the floor**: one batched fixed-step integration (what one corrector iteration
  costs) and one adaptive diffrax integration, the right-hand side in ns per state;
- **SciPy**: `scipy.integrate.solve_bvp` with a vectorised NumPy right-hand side
  (closed-form `M(q)` and `∂M/∂q`, as a SciPy user would write it), tol 1e-8, one
  problem at a time, in the same process.

Results go to `benchmarks/results/bvp_throughput.json`.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import gaitgeo  # noqa: E402

gaitgeo.use_cpu_devices()  # one CPU device per core: the benchmark owns its process

RESULTS_DIR = Path(__file__).parent / "results"
ROOT = Path(__file__).parent.parent


def problems(n, seed=0):
    rng = np.random.default_rng(seed)
    qa = gaitgeo.models.SWING_LEG_STATE_0 + 0.05 * rng.normal(size=(n, 3))
    qb = gaitgeo.models.SWING_LEG_STATE_1 + 0.05 * rng.normal(size=(n, 3))
    return jnp.asarray(qa), jnp.asarray(qb)


def best_time(fn, *args, repeats=3):
    out = jax.block_until_ready(fn(*args))  # compile / warm
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return out, min(times)


# -- first calls, each in a fresh process ---------------------------------------------

FIRST_CALL = r"""
import json, sys, time
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, numpy as np
import gaitgeo
leg = gaitgeo.models.swing_leg()
qa = jnp.asarray(gaitgeo.models.SWING_LEG_STATE_0)
qb = jnp.asarray(gaitgeo.models.SWING_LEG_STATE_1)
what = sys.argv[1]
method = {"default": None, "shooting": gaitgeo.Shooting()}.get(sys.argv[2])
rng = np.random.default_rng(0)
later = [(jnp.asarray(qa + 0.02 * rng.normal(size=3)), jnp.asarray(qb + 0.02 * rng.normal(size=3)))
         for _ in range(10)]
def call(a, b):
    if what == "solve":
        return gaitgeo.solve_geodesic(leg, a, b, method).q
    if what == "grad":
        return jax.grad(lambda x: gaitgeo.solve_geodesic(leg, a, x, method).energy)(b)
    if what == "exp_map":
        return gaitgeo.exp_map(leg, a, b - a).q
    if what == "effort":
        return gaitgeo.effort(leg, gaitgeo.CubicSpline.between(a, b, 0.5)).torque_sq
t0 = time.perf_counter(); jax.block_until_ready(call(qa, qb)); first = time.perf_counter() - t0
times = []
for a, b in later[1:]:
    t0 = time.perf_counter(); jax.block_until_ready(call(a, b))
    times.append(time.perf_counter() - t0)
print(json.dumps({"first_s": first, "repeat_median_s": float(np.median(times))}))
"""


def first_calls():
    rows = []
    for what, method in [
        ("solve", "default"),
        ("solve", "shooting"),
        ("grad", "default"),
        ("grad", "shooting"),
        ("exp_map", ""),
        ("effort", ""),
    ]:
        out = subprocess.run(
            [sys.executable, "-c", FIRST_CALL, what, method],
            capture_output=True,
            text=True,
            check=True,
        )
        row = {"entry": what, "method": method, **json.loads(out.stdout.strip().splitlines()[-1])}
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def plan_wall_times():
    cmd = [
        sys.executable, "-m", "gaitgeo", "plan", "swing-leg",
        "--start", "-0.50,1.03,-0.49", "--end", "-0.80,1.24,-0.41",
    ]  # fmt: skip
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "GAITGEO_CACHE_DIR": cache}
        for label in ("empty cache", "warm cache"):
            t0 = time.perf_counter()
            subprocess.run(cmd, env=env, capture_output=True, check=True)
            out[label] = time.perf_counter() - t0
    env = {**os.environ, "GAITGEO_CACHE_DIR": ""}
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, capture_output=True, check=True)
    out["no cache"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import gaitgeo"], capture_output=True, check=True)
    out["python -c 'import gaitgeo'"] = time.perf_counter() - t0
    print(json.dumps({"plan_wall_s": out}), flush=True)
    return out


# -- SciPy, as a SciPy user would write it --------------------------------------------


def numpy_geodesic_rhs(leg):
    """The swing leg's geodesic equation in vectorised NumPy: `M = D + Σ_p C_p cos φ_p`
    with `φ = (q2, q2 + q3, q3)` (the closed form of Eq. 9), `∂M/∂q` by formula, and a
    batched `np.linalg.solve`."""
    d, c = (np.asarray(x) for x in leg._mass_matrix_coefficients(3))
    dphi = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])  # ∂φ_p/∂q_k

    def rhs(s, y):
        q, v = y[:3].T, y[3:].T  # (m, 3)
        phi = np.stack([q[:, 1], q[:, 1] + q[:, 2], q[:, 2]], axis=1)
        m = d + np.einsum("mp,pij->mij", np.cos(phi), c)
        dm = -np.einsum("mp,pij,pk->mijk", np.sin(phi), c, dphi)  # ∂M_ij/∂q_k
        dm_v = np.einsum("mijk,mk->mij", dm, v)
        grad = np.einsum("mi,mijk,mj->mk", v, dm, v)
        rhs_a = 0.5 * grad - np.einsum("mij,mj->mi", dm_v, v)
        a = np.linalg.solve(m, rhs_a[..., None])[..., 0]
        return np.concatenate([v.T, a.T])

    return rhs


def scipy_rate(leg, qa, qb, reference=None):
    from scipy.integrate import solve_bvp

    rhs = numpy_geodesic_rhs(leg)
    s = np.linspace(0, 1, 11)
    ok, errs, t0 = 0, [], time.perf_counter()
    for i, (a, b) in enumerate(zip(np.asarray(qa), np.asarray(qb))):
        guess = np.concatenate(
            [a[:, None] + s * (b - a)[:, None], np.repeat((b - a)[:, None], 11, 1)]
        )

        def bc(ya, yb, a=a, b=b):
            return np.concatenate([ya[:3] - a, yb[:3] - b])

        sol = solve_bvp(rhs, bc, s, guess, tol=1e-8, max_nodes=10000)
        ok += int(sol.success)
        if reference is not None:
            errs.append(np.max(np.abs(sol.sol(np.asarray(reference.s[i]))[:3].T - reference.q[i])))
    dt = time.perf_counter() - t0
    return len(qa) / dt, ok / len(qa), (float(np.max(errs)) if errs else float("nan"))


# -- throughput ------------------------------------------------------------------------


def throughput(args, metric, reference, qa_all, qb_all):
    methods = {
        "shooting": gaitgeo.Shooting(),
        "shooting (stages unrolled)": gaitgeo.Shooting(unroll_stages=True),
        "default": gaitgeo.WarmStartShooting(),
    }
    devices = jax.local_devices()
    rows = []
    for name, method in methods.items():
        if name not in args.methods:
            continue
        one = jax.jit(
            jax.vmap(lambda a, b, m=method: gaitgeo.solve_geodesic(metric, a, b, m, throw=False))
        )

        def summed_energy(a, b, m=method):
            return jnp.sum(gaitgeo.solve_batch(metric, a, b, m, devices=devices).energy)

        grad_all = jax.jit(jax.grad(summed_energy, argnums=1))
        for n in args.sizes:
            qa, qb = qa_all[:n], qb_all[:n]
            t0 = time.perf_counter()
            geo, t_one = best_time(one, qa, qb)
            first_one = time.perf_counter() - t0 - 4 * t_one
            geo_all, t_all = best_time(
                lambda a, b, m=method: gaitgeo.solve_batch(metric, a, b, m, devices=devices),
                qa,
                qb,
            )
            ref_q = reference.q[:n]
            row = dict(
                method=name,
                batch=n,
                first_call_s=first_one,
                one_device_s=t_one,
                one_device_bvp_s=n / t_one,
                all_cores_s=t_all,
                all_cores_bvp_s=n / t_all,
                devices=len(devices),
                success_rate=float(geo_all.success.mean()),
                path_error_max=float(jnp.max(jnp.abs(geo_all.q - ref_q))),
                error_estimate_max=float(jnp.max(geo_all.error_estimate)),
                iterations_max=int(geo_all.iterations.max()),
                same_on_one_and_all=float(jnp.max(jnp.abs(geo.q - geo_all.q))),
            )
            if n in args.grad_sizes:
                _, t_grad = best_time(grad_all, qa, qb)
                row["grad_all_cores_s"] = t_grad
                row["grad_over_forward"] = t_grad / t_all
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def floor(metric, reference, n):
    from gaitgeo._flow.fixed_step import GeodesicField, rk_flow, tableau_of

    qa, v0 = reference.q[:n, 0], reference.v0[:n]
    tab = tableau_of(gaitgeo.Shooting().solver)
    fixed = jax.jit(
        jax.vmap(lambda a, v: rk_flow(GeodesicField(metric, True), a, v, 8, tab, save=True)[0])
    )
    unrolled = jax.jit(
        jax.vmap(
            lambda a, v: rk_flow(GeodesicField(metric, True), a, v, 8, tab, save=True, unroll=True)[
                0
            ]
        )
    )
    adaptive = jax.jit(jax.vmap(lambda a, v: gaitgeo.exp_map(metric, a, v, throw=False).q))
    rhs = jax.jit(jax.vmap(lambda q, v: gaitgeo.geodesic_acceleration(metric, q, v)))
    out = {}
    for label, fn in [
        ("fixed 8 x Dopri8 (one corrector iteration)", fixed),
        ("fixed 8 x Dopri8, stages unrolled", unrolled),
        ("diffrax adaptive Dopri8, rtol 1e-10 (exp_map)", adaptive),
    ]:
        _, t = best_time(fn, qa, v0)
        out[label] = {"s": t, "per_s": n / t}
    _, t = best_time(rhs, qa, v0, repeats=20)
    out["rhs_ns_per_state"] = t / n * 1e9
    print(json.dumps({"floor": out}), flush=True)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 4096, 16384])
    parser.add_argument("--grad-sizes", type=int, nargs="+", default=[64, 4096])
    parser.add_argument(
        "--methods", nargs="+", default=["shooting", "shooting (stages unrolled)", "default"]
    )
    parser.add_argument("--scipy-rows", type=int, default=32)
    parser.add_argument("--skip-subprocess", action="store_true")
    parser.add_argument("--out", default=str(RESULTS_DIR / "bvp_throughput.json"))
    args = parser.parse_args()

    leg = gaitgeo.models.swing_leg()
    metric = leg.metric
    qa_all, qb_all = problems(max(args.sizes))
    tight = gaitgeo.Shooting(steps=None, rtol=1e-13, atol=1e-13, tol=1e-12, max_steps=12)
    reference = gaitgeo.solve_batch(metric, qa_all, qb_all, tight)
    print(f"reference solved: {float(reference.success.mean()):.4f} of {qa_all.shape[0]}")

    result = dict(
        machine=dict(
            platform=platform.platform(),
            processor=platform.processor(),
            cpus=os.cpu_count(),
            jax=jax.__version__,
            devices=[str(d) for d in jax.local_devices()],
        )
    )
    if not args.skip_subprocess:
        result["first_calls"] = first_calls()
        result["plan_wall_s"] = plan_wall_times()
    result["rows"] = throughput(args, metric, reference, qa_all, qb_all)
    result["floor"] = floor(metric, reference, 4096 if 4096 <= qa_all.shape[0] else qa_all.shape[0])
    rate, ok, err = scipy_rate(
        leg, qa_all[: args.scipy_rows], qb_all[: args.scipy_rows], reference[: args.scipy_rows]
    )
    best = max(
        (r["all_cores_bvp_s"] for r in result["rows"] if r["method"] == "shooting"), default=None
    )
    result["scipy"] = dict(
        method="scipy.integrate.solve_bvp, vectorised NumPy RHS, tol 1e-8",
        problems=args.scipy_rows,
        bvp_per_s=rate,
        success_rate=ok,
        path_error_max=err,
        shooting_best_bvp_s=best,
        ratio=(best / rate) if best else None,
    )
    print(json.dumps(result["scipy"]), flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2))
    print_tables(result)


def print_tables(result):
    if "first_calls" in result:
        print("\n| entry point | method | first call (s) | later calls, median (s) |")
        print("|---|---|---|---|")
        for r in result["first_calls"]:
            print(
                f"| {r['entry']} | {r['method']} | {r['first_s']:.2f} | "
                f"{r['repeat_median_s']:.4f} |"
            )
        print("\n| `gaitgeo plan` | wall (s) |\n|---|---|")
        for k, v in result["plan_wall_s"].items():
            print(f"| {k} | {v:.2f} |")
    head = (
        "method", "batch", "1 device BVP/s", "all cores BVP/s", "speed-up", "success",
        "path err", "error est.", "grad / fwd", "first call (s)",
    )  # fmt: skip
    print("\n| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in result["rows"]:
        grad = f"{r['grad_over_forward']:.2f}" if "grad_over_forward" in r else ""
        print(
            f"| {r['method']} | {r['batch']} | {r['one_device_bvp_s']:.0f} | "
            f"{r['all_cores_bvp_s']:.0f} | {r['one_device_s'] / r['all_cores_s']:.2f} | "
            f"{r['success_rate']:.4f} | {r['path_error_max']:.1e} | "
            f"{r['error_estimate_max']:.1e} | {grad} | {r['first_call_s']:.1f} |"
        )
    print("\n| floor (batch 4096) | s | per s |\n|---|---|---|")
    for k, v in result["floor"].items():
        if isinstance(v, dict):
            print(f"| {k} | {v['s']:.4f} | {v['per_s']:.0f} |")
    print(f"| right-hand side | {result['floor']['rhs_ns_per_state']:.0f} ns per state | |")
    sc = result["scipy"]
    print(
        f"\nscipy.solve_bvp (NumPy RHS): {sc['bvp_per_s']:.2f} BVP/s, success "
        f"{sc['success_rate']:.2f}, path err {sc['path_error_max']:.1e}; shooting "
        f"{sc['shooting_best_bvp_s']:.0f} BVP/s: ratio {sc['ratio']:.0f}x"
    )


if __name__ == "__main__":
    main()
