"""Constrained swings (issue 21): the G1 left leg's swing foot kept above a flat floor.

Rows: footholds 0.1-0.4 m apart on the floor (uniform), the sole's four corners (the
preset's sole: an assumed 0.20 x 0.08 m sole, 3 cm below the ankle-roll frame, since
the URDF's collision spheres are not read) at least `height` = 0.05-0.10 m above it
at mid-swing (the bump profile), key states by the leg's foot-pose inverse kinematics. For each row:

- the unconstrained geodesic (`EnergyMinimisation`, the same 33 nodes): whether the
  sole goes below the floor (on 1,000 samples), and how far;
- the constrained path (`ConstrainedEnergy`, each row its own height, the leg's joint
  limits kept too, as a user would: without them 19 of 64 rows left them): BVP/s with the
  rows split over every CPU device (second call), its result codes, the least margin
  on 1,000 samples of every solved path, and its length and energy against the free
  geodesic's.

Results: `benchmarks/results/clearance.json`. `--rows` sets the batch (default 256; the
issue's 4,096 rows take ~10 minutes at today's rate).
"""

import argparse
import json
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import gaitgeo  # noqa: E402
from gaitgeo._sharding import row_sharding  # noqa: E402
from gaitgeo._solution import RESULT_NAMES, result_code  # noqa: E402

gaitgeo.use_cpu_devices()

sys.path.insert(0, str(Path(__file__).parent))
from _floor import three_link_floor  # noqa: E402
from _rss import peak_rss_mib  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "clearance.json"
FOOT = "left_ankle_roll_link"
SOLE = gaitgeo.sole_corners(*gaitgeo.models.ROBOT_PRESETS["g1-left-leg"].sole)


def problems(leg, rows: int, seed: int = 0):
    """Key states and clearance heights of `rows` random swings."""
    rng = np.random.default_rng(seed)
    rot0, p0 = leg.frame_pose(jnp.zeros(6), FOOT)
    # The key states' foot frame 6 cm above its straight-leg height, its sole on the floor.
    floor = float(p0[2]) + 0.06 + float(SOLE[0, 2])
    step = rng.uniform(0.1, 0.4, rows)
    height = rng.uniform(0.05, 0.10, rows)
    start = jnp.array([-0.3, 0.0, 0.0, 0.6, -0.3, 0.0])

    def key(dx):
        target = p0 + jnp.array([dx, 0.0, 0.06])
        return leg.inverse_kinematics(FOOT, target, rot0, q0=start, check=False)

    qa = jax.vmap(key)(jnp.asarray(-step / 2))
    qb = jax.vmap(key)(jnp.asarray(step / 2))
    return floor, qa, qb, jnp.asarray(height)


def sole_margin(leg, floor, geo, height, samples: int = 1000):
    """The least margin of the sole's corners on `samples` points: their height above
    the floor less the clearance required there (`height · 4s(1 − s)`)."""
    s = jnp.linspace(0.0, 1.0, samples)

    def one(g, h):
        q = g.evaluate(s)
        rot, pos = jax.vmap(lambda x: leg.frame_pose(x, FOOT))(q)
        corners = pos[:, None, :] + jnp.einsum("sij,kj->ski", rot, SOLE)
        return jnp.min(corners[..., 2] - floor - (h * 4 * s * (1 - s))[:, None])

    return jax.jit(jax.vmap(one))(geo, height)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=256)
    args = ap.parse_args()
    floor_rate = three_link_floor()
    print(f"3-link floor (one batched 8-step integration, batch 4096): {floor_rate:.0f}/s")
    leg = gaitgeo.models.robot_preset("g1-left-leg")
    floor, qa, qb, height = problems(leg, args.rows)
    ok_keys = np.asarray(jnp.all(jnp.isfinite(qa), 1) & jnp.all(jnp.isfinite(qb), 1))
    print(f"{ok_keys.sum()} of {args.rows} key-state pairs in reach")
    qa, qb, height = qa[ok_keys], qb[ok_keys], height[ok_keys]

    free = gaitgeo.solve_batch(leg, qa, qb, gaitgeo.EnergyMinimisation(nodes=33))
    free_margin = np.asarray(sole_margin(leg, floor, free, jnp.zeros_like(height)))
    print(
        f"free geodesic: {np.mean(free_margin < 0):.3f} of the paths put the sole below the "
        f"floor (lowest {free_margin.min() * 1e3:.1f} mm)",
        flush=True,
    )

    def constraints(h):
        return [gaitgeo.Clearance(leg, FOOT, SOLE, ground=floor, height=h), limits]

    limits = gaitgeo.JointLimits(leg)

    @jax.jit
    def plan(qa, qb, height):
        return jax.vmap(
            lambda a, b, h: gaitgeo.solve_geodesic(
                leg, a, b, constraints=constraints(h), throw=False
            )
        )(qa, qb, height)

    # Rows split over the CPU devices (XLA partitions the vmap).
    devices = jax.local_devices()
    keep = (qa.shape[0] // len(devices)) * len(devices)
    qa, qb, height = (x[:keep] for x in (qa, qb, height))
    free = free[:keep]
    free_margin = free_margin[:keep]
    qa, qb, height = jax.device_put((qa, qb, height), row_sharding(devices, axis=0))
    t = time.perf_counter()
    geo = jax.block_until_ready(plan(qa, qb, height))
    first = time.perf_counter() - t
    t = time.perf_counter()
    geo = jax.block_until_ready(plan(qa, qb, height))
    steady = time.perf_counter() - t
    rows = int(qa.shape[0])
    codes, counts = np.unique(np.asarray(result_code(geo.result)), return_counts=True)
    ok = np.asarray(geo.success)
    margin = np.asarray(sole_margin(leg, floor, geo, height))
    out = {
        "machine": f"2 CPU devices, floor {floor_rate:.0f}/s",
        "rows": rows,
        "first_call_s": first,
        "bvp_per_s": rows / steady,
        "codes": {RESULT_NAMES[int(c)]: int(k) for c, k in zip(codes, counts)},
        "free_below_floor_share": float(np.mean(free_margin < 0)),
        "free_lowest_mm": float(free_margin.min() * 1e3),
        "constrained_least_margin_m": float(margin[ok].min()) if ok.any() else None,
        "newton_iterations": {
            "mean": float(np.mean(np.asarray(geo.iterations))),
            "p90": float(np.percentile(np.asarray(geo.iterations), 90)),
            "max": int(np.max(np.asarray(geo.iterations))),
        },
        "length_ratio_mean": float(np.mean(np.asarray(geo.length / free.length)[ok])),
        "energy_ratio_mean": float(np.mean(np.asarray(geo.energy / free.energy)[ok])),
        "peak_rss_mib": peak_rss_mib(),
    }
    print(json.dumps(out, indent=2))
    RESULTS.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
