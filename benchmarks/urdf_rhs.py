"""URDF robots (issue 11): the geodesic right-hand side and shooting
throughput for the paper's 3-link leg, a 6-joint humanoid leg (Unitree G1, left) and a
12-joint lower body (G1, both legs), beside Pinocchio's own per-state evaluation.

- JAX: `gaitgeo.geodesic_acceleration(model.metric, q, v)` (for a URDF model the tree's
  articulated-body algorithm; beside it the tree's CRBA + Newton–Euler + `L D Lᵀ`, and
  autodiff of `M`) jitted and vmapped over 4096 random states, ns per state (best of 5).
- Pinocchio: what a user of Pinocchio alone would write, a loop over states of `aba(q,
  v, 0)` (gravity off: the geodesic acceleration), ns per state; and, beside it,
  `crba` + `rnea(q, v, 0)` + `numpy.linalg.solve`.
- Shooting: `gaitgeo.solve_batch(model, qa, qb, Shooting())` on every CPU device,
  boundary states 0.15 rad around the middle of the joint ranges (see `states`),
  BVP/s (second call), with the count of each result code; `--default-method` adds
  the default method on the same rows, in `solve_batch`'s two passes (shooting on every
  row, then the whole method on the failed rows) and in one pass (the whole method on
  every row, with `--one-pass`), for the ratio of each to shooting's throughput; and
  the right-hand-side evaluations per solved problem (`Geodesic.evaluations`).

Results: `benchmarks/results/urdf_rhs.json`.
"""

import argparse
import json
import os
import pickle
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import jax.scipy.linalg as jsl  # noqa: E402
import numpy as np  # noqa: E402

import gaitgeo  # noqa: E402
from gaitgeo._solution import RESULT_NAMES, result_code  # noqa: E402

gaitgeo.use_cpu_devices()  # one CPU device per core: the benchmark owns its process

import sys  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from _floor import best_seconds, three_link_floor  # noqa: E402
from _rss import peak_rss_mib, reset_peak_rss  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "urdf_rhs.json"


def models(saved: str | None = None):
    """`{name: (model, preset)}`; from a file of `save_models` where Pinocchio is absent
    (a GPU machine: `benchmarks/gpu.sh`)."""
    if saved is not None:
        with open(saved, "rb") as f:
            return {k: (jax.tree.map(jnp.asarray, m), p) for k, (m, p) in pickle.load(f).items()}
    return {
        "paper 3-link leg (PlanarChain)": (gaitgeo.models.swing_leg(), None),
        "G1 left leg (6 joints)": (gaitgeo.models.robot_preset("g1-left-leg"), "g1-left-leg"),
        "G1 legs (12 joints)": (gaitgeo.models.robot_preset("g1-legs"), "g1-legs"),
    }


def save_models(path: str) -> None:
    """The models, parsed here (by Pinocchio), as a pickle of NumPy arrays."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        pickle.dump({k: (jax.tree.map(np.asarray, m), p) for k, (m, p) in models().items()}, f)
    print(f"wrote {path}")


def have_pinocchio() -> bool:
    try:
        import pinocchio  # noqa: F401
    except ImportError:
        return False
    return True


def states(model, k, seed=0):
    """Configurations 0.15 rad (standard deviation) around the middle of each joint's
    range, kept 0.05 rad inside the limits; for the paper's leg (no limits), around
    its swing state 0. Velocities standard normal."""
    rng = np.random.default_rng(seed)
    n = model.n_joints
    limits = model.position_limits
    if limits is None:
        mid = np.asarray(gaitgeo.models.SWING_LEG_STATE_0)
        lo, hi = mid - 1.0, mid + 1.0
    else:
        lo = np.maximum(np.asarray(limits[0]), -2.0) + 0.05
        hi = np.minimum(np.asarray(limits[1]), 2.0) - 0.05
        mid = 0.5 * (lo + hi)
    return np.clip(mid + 0.15 * rng.normal(size=(k, n)), lo, hi), rng.normal(size=(k, n))


def jax_rhs(metric, q, v):
    f = jax.jit(jax.vmap(lambda q, v: gaitgeo.geodesic_acceleration(metric, q, v)))
    jax.block_until_ready(f(q, v))
    best = np.inf
    for _ in range(5):
        t = time.perf_counter()
        jax.block_until_ready(f(q, v))
        best = min(best, time.perf_counter() - t)
    return best / q.shape[0] * 1e9


def pinocchio_rhs(preset, q, v, rows=512):
    import pinocchio as pin

    path, joints = gaitgeo.models.ROBOT_PRESETS[preset][:2]
    full = pin.buildModelFromUrdf(os.path.join(gaitgeo.models.example_robots_dir(), path))
    lock = [j for j in range(1, full.njoints) if full.names[j] not in joints]
    red = pin.buildReducedModel(full, lock, pin.neutral(full))
    red.gravity.linear = np.zeros(3)
    data = red.createData()
    idx = [red.joints[red.getJointId(j)].idx_q for j in joints]
    zero = np.zeros(red.nv)
    rows = min(rows, len(q))
    qp, vp = np.tile(pin.neutral(red), (rows, 1)), np.zeros((rows, red.nv))
    qp[:, idx], vp[:, idx] = q[:rows], v[:rows]
    t = time.perf_counter()
    for i in range(rows):
        M = pin.crba(red, data, qp[i])
        M = np.triu(M) + np.triu(M, 1).T
        np.linalg.solve(M, -pin.rnea(red, data, qp[i], vp[i], zero))
    crba = (time.perf_counter() - t) / rows * 1e9
    # What a Pinocchio user would write for q̈ = −M⁻¹C(q, v)v: the articulated-body
    # algorithm at zero torque with gravity off, O(n), no matrix formed.
    t = time.perf_counter()
    for i in range(rows):
        pin.aba(red, data, qp[i], vp[i], zero)
    return crba, (time.perf_counter() - t) / rows * 1e9


def spd_solve_ns(n: int, batch: int = 4096, repeats: int = 20) -> dict:
    """ns per solve of a batch of `n x n` SPD systems on one device: the written-out
    `L D Lᵀ` of `gaitgeo._geometry.linalg.spd_solve` against LAPACK's Cholesky (`cho_factor`,
    `cho_solve`), the choice `spd_solve` makes for `n <= 12`."""
    from gaitgeo._geometry.linalg import spd_solve

    rng = np.random.default_rng(0)
    a = rng.normal(size=(batch, n, n))
    m = jnp.asarray(a @ np.swapaxes(a, 1, 2) + n * np.eye(n))
    b = jnp.asarray(rng.normal(size=(batch, n)))
    lapack = jax.jit(jax.vmap(lambda m, b: jsl.cho_solve(jsl.cho_factor(m, lower=True), b)))
    out = {}
    for label, fn in (("unrolled_ldl", jax.jit(jax.vmap(spd_solve))), ("lapack_cholesky", lapack)):
        out[label] = best_seconds(fn, (m, b), repeats) / batch * 1e9
    return out


def shooting(model, batch, method):
    qa, _ = states(model, batch, seed=1)
    qb, _ = states(model, batch, seed=2)
    qa, qb = jnp.asarray(qa), jnp.asarray(qb)
    reset_peak_rss()
    t = time.perf_counter()
    geo = gaitgeo.solve_batch(model, qa, qb, method)
    jax.block_until_ready(geo)
    first = time.perf_counter() - t
    t = time.perf_counter()
    geo = gaitgeo.solve_batch(model, qa, qb, method)
    jax.block_until_ready(geo)
    steady = time.perf_counter() - t
    codes, counts = np.unique(np.asarray(result_code(geo.result)), return_counts=True)
    ok = np.asarray(geo.success)
    return {
        "batch": batch,
        "first_s": first,
        "bvp_per_s": batch / steady,
        "peak_rss_mib": peak_rss_mib(),
        "solved": int(np.sum(np.asarray(geo.success))),
        "results": {RESULT_NAMES[int(c)]: int(k) for c, k in zip(codes, counts)},
        # Right-hand-side evaluations per solved problem (Geodesic.evaluations), and the
        # most any row took (under vmap a slab's loops run to their slowest row).
        "evaluations_mean_solved": float(np.mean(np.asarray(geo.evaluations)[ok])),
        "evaluations_max": int(np.max(np.asarray(geo.evaluations))),
    }


class OnePassDefault(gaitgeo.WarmStartShooting):
    """The default method as `solve_batch` ran it before its two passes: the whole
    method on every row, its gated extras opening for every slab with a row in need."""

    @property
    def batch_passes(self):
        return self, None


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=4096)
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--only", nargs="*", help="model names to run (default: all)")
    ap.add_argument(
        "--default-method",
        action="store_true",
        help="also time the default method (energy warm start + shooting) at the same batch",
    )
    ap.add_argument(
        "--one-pass",
        action="store_true",
        help="with --default-method, also the default method in one pass (every row)",
    )
    ap.add_argument("--models", help="load the models from a file of --save-models")
    ap.add_argument("--save-models", help="write the models to this file and stop")
    ap.add_argument("--results", default=str(RESULTS), help="the JSON file to write")
    args = ap.parse_args()
    if args.save_models:
        return save_models(args.save_models)
    results = Path(args.results)
    # Rows of earlier runs (of other --only selections) are kept; this run's replace theirs.
    out = json.loads(results.read_text()) if args.only and results.exists() else {}
    pinocchio = have_pinocchio()
    out.update(
        machine=f"{os.cpu_count()} CPU cores, {jax.devices()[0].device_kind}",
        devices=len(jax.devices()),
        floor_per_s=three_link_floor(),
    )
    print(f"3-link floor (one batched 8-step integration, batch 4096): {out['floor_per_s']:.0f}/s")
    out["spd_solve_ns"] = {n: spd_solve_ns(n) for n in (3, 6, 12)}
    print("SPD solves, ns each at batch 4096:", json.dumps(out["spd_solve_ns"]), flush=True)
    for name, (model, preset) in models(args.models).items():
        if args.only and not any(o in name for o in args.only):
            continue
        q, v = states(model, args.states)
        row = {"jax_rhs_ns_per_state": jax_rhs(model.metric, jnp.asarray(q), jnp.asarray(v))}
        if preset is not None:
            # The metric's right-hand side is the tree's articulated-body algorithm;
            # beside it, the same tree's CRBA + Newton–Euler C(q, v)v + L D Lᵀ solve,
            # and autodiff of its M (Euler–Lagrange).
            m = model.metric
            crba = gaitgeo.Metric(m.fn, m.params, limits=m.limits, coriolis=m.coriolis)
            row["jax_crba_rnea_rhs_ns_per_state"] = jax_rhs(crba, jnp.asarray(q), jnp.asarray(v))
            plain = gaitgeo.Metric(gaitgeo.models.urdf._urdf_metric, model)
            row["jax_autodiff_rhs_ns_per_state"] = jax_rhs(plain, jnp.asarray(q), jnp.asarray(v))
            if pinocchio:
                crba, aba = pinocchio_rhs(preset, q, v)
                row["pinocchio_rhs_ns_per_state"] = crba
                row["pinocchio_aba_ns_per_state"] = aba
        row["shooting"] = shooting(model, args.batch, gaitgeo.Shooting())
        print(name, "shooting", json.dumps(row["shooting"]), flush=True)
        if args.default_method:
            row["default"] = shooting(model, args.batch, gaitgeo.WarmStartShooting())
            row["default_over_shooting"] = (
                row["default"]["bvp_per_s"] / row["shooting"]["bvp_per_s"]
            )
            print(name, "default", json.dumps(row["default"]), flush=True)
        if args.default_method and args.one_pass:
            row["default_one_pass"] = shooting(model, args.batch, OnePassDefault())
            row["default_one_pass_over_shooting"] = (
                row["default_one_pass"]["bvp_per_s"] / row["shooting"]["bvp_per_s"]
            )
            print(name, "default, one pass", json.dumps(row["default_one_pass"]), flush=True)
        out[name] = row
        print(name, json.dumps(row), flush=True)
        results.write_text(json.dumps(out, indent=2) + "\n")  # after every row
    print(f"wrote {results}")


if __name__ == "__main__":
    main()
