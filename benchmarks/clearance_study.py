"""The data of notebook 06 (swing feet that clear the ground), on the Talos and G1 left
legs: what clearance costs, and what the via-point baselines do.

For each leg, a swing between two footholds 0.3 m apart on a flat floor (key states by
the leg's foot-pose IK, the sole flat on the floor), in 0.6 s:

- the free geodesic (the same constrained program with the floor a metre lower);
- constrained geodesics (`ConstrainedEnergy`: the preset's sole corners above the
  floor, `height` at mid-swing on a bump profile, the joint limits kept) for heights
  0.05-0.10 m, timed rest to rest;
- the rest-to-rest cubic spline and the minimum-jerk motion through a mid-swing via
  point at the same height (the foot by IK above the middle of the step, as gait
  generators place it), with their own least margin against the same constraint;

copper loss and ∫τᵀτ dt of each, and the sole's height along each swing. On the G1, the
step over a 0.10 m box (`Box.on_ground`) between footholds 0.4 m apart, on both legs. Writes
`benchmarks/results/clearance_study.npz` (notebook 06 reads it) and prints a table.
"""

import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import gaitgeo  # noqa: E402
from gaitgeo._solution import result_code  # noqa: E402
from gaitgeo.cli.constraints import OUTLINE_SAG, OUTLINE_SPACING, RISE  # noqa: E402
from gaitgeo.models import ROBOT_PRESETS  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from _floor import three_link_floor  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "clearance_study.npz"
HEIGHTS = np.linspace(0.05, 0.10, 5)
DURATION = 0.6
SAMPLES = 201
#: Each leg's bent stance to start the IK from, and the foot frame's lift above its
#: straight-leg height for the key states.
LEGS = {
    "talos-left-leg": (jnp.array([0.0, 0.0, -0.4, 0.8, -0.4, 0.0]), 0.08),
    "g1-left-leg": (jnp.array([-0.3, 0.0, 0.0, 0.6, -0.3, 0.0]), 0.06),
}


class Swing:
    """One leg's swing problem: the leg, its foot and sole, the floor, key states."""

    def __init__(self, name: str, step: float):
        self.name = name
        self.leg = gaitgeo.models.robot_preset(name)
        preset = ROBOT_PRESETS[name]
        self.preset = preset
        self.foot = preset.foot
        self.sole = gaitgeo.sole_corners(*preset.sole)
        self.outline = gaitgeo.sole_edges(*preset.sole)
        start, lift = LEGS[name]
        rot0, p0 = self.leg.frame_pose(jnp.zeros(6), self.foot)
        self.rot0, self.start = rot0, start
        self.base = p0 + jnp.array([0.0, 0.0, lift])
        self.floor = float(self.base[2] + self.sole[0, 2])
        self.qa = self.ik(jnp.array([-step / 2, 0.0, 0.0]))
        self.qb = self.ik(jnp.array([step / 2, 0.0, 0.0]))
        self.limits = gaitgeo.JointLimits(self.leg)

    def ik(self, offset):
        return self.leg.inverse_kinematics(self.foot, self.base + offset, self.rot0, q0=self.start)

    def clearance(self, height, ground=None):
        floor = self.floor if ground is None else ground
        return gaitgeo.Clearance(self.leg, self.foot, self.sole, ground=floor, height=height)

    def sole_height(self, q):
        """The sole corners' lowest height above the floor at each configuration (m)."""
        rot, pos = jax.vmap(lambda x: self.leg.frame_pose(x, self.foot))(q)
        corners = pos[:, None, :] + jnp.einsum("sij,kj->ski", rot, self.sole)
        return np.asarray(jnp.min(corners[..., 2], axis=1) - self.floor)

    def sole_xz(self, q):
        """The sole's centre `(x, z)` along the swing (m, z above the floor)."""
        rot, pos = jax.vmap(lambda x: self.leg.frame_pose(x, self.foot))(q)
        centre = pos + jnp.einsum("sij,j->si", rot, jnp.mean(self.sole, axis=0))
        return np.asarray(jnp.stack([centre[:, 0], centre[:, 2] - self.floor], 1))


def plan(swing: Swing, constraints):
    """The constrained geodesic and its rest-to-rest trajectory."""
    leg, qa, qb = swing.leg, swing.qa, swing.qb
    geo = gaitgeo.solve_geodesic(leg, qa, qb, constraints=constraints, throw=False)
    return geo, gaitgeo.GeodesicTrajectory(geo, DURATION, "rest-to-rest")


def measures(swing: Swing, traj, constraint):
    """Copper loss, ∫τᵀτ dt, the sole's height and the least margin of `constraint` on
    `SAMPLES` samples of a trajectory."""
    samples = traj.sample(SAMPLES)
    eff = gaitgeo.effort(swing.leg, samples)
    s = samples.t / DURATION
    if isinstance(traj, gaitgeo.GeodesicTrajectory):
        s = jax.vmap(traj.path_parameter)(samples.t)
    margin = jax.vmap(lambda q, t: jnp.min(constraint(q, t)))(samples.q, s)
    return {
        "s": np.asarray(s),
        "copper_loss": float(eff.copper_loss),
        "torque_sq": float(eff.torque_sq),
        "height": swing.sole_height(samples.q),
        "xz": swing.sole_xz(samples.q),
        "margin": float(jnp.min(margin)),
    }


def study_leg(name: str, out: dict) -> None:
    swing = Swing(name, 0.3)
    t = time.perf_counter()
    free, free_traj = plan(swing, [swing.clearance(0.0, ground=swing.floor - 1.0), swing.limits])
    free_m = measures(swing, free_traj, swing.clearance(0.0))
    out[f"{name}/free_height"], out[f"{name}/free_s"] = free_m["height"], free_m["s"]
    rows = []
    for h in HEIGHTS:
        c = swing.clearance(float(h))
        geo, traj = plan(swing, [c, swing.limits])
        mid = swing.ik(jnp.array([0.0, 0.0, float(h)]))  # the via point: the foot lifted by h
        knots = jnp.stack([swing.qa, mid, swing.qb])
        cubic = gaitgeo.CubicSpline(jnp.array([0.0, DURATION / 2, DURATION]), knots)
        jerk = gaitgeo.MinimumJerkVia(swing.qa, mid, swing.qb, DURATION)
        for planner, tr in (("geodesic", traj), ("cubic-via", cubic), ("min-jerk-via", jerk)):
            m = measures(swing, tr, c)
            key = f"{name}/{planner}/{h:.4f}"
            out[f"{key}/height"], out[f"{key}/xz"], out[f"{key}/s"] = m["height"], m["xz"], m["s"]
            rows.append((planner, h, m["copper_loss"], m["torque_sq"], m["margin"]))
        out[f"{name}/geodesic/{h:.4f}/success"] = bool(geo.success)
        out[f"{name}/geodesic/{h:.4f}/energy"] = float(geo.energy)
    out[f"{name}/free_energy"] = float(free.energy)
    out[f"{name}/table"] = np.array([r[1:] for r in rows], float)
    out[f"{name}/planners"] = np.array([r[0] for r in rows])
    print(f"\n{name} (footholds 0.3 m apart, {DURATION} s; {time.perf_counter() - t:.0f} s):")
    print(f"{'planner':>14} {'height':>7} {'copper J':>9} {'∫τᵀτ':>9} {'margin mm':>10}")
    for planner, h, cu, tq, m in rows:
        print(f"{planner:>14} {h:7.3f} {cu:9.3f} {tq:9.2f} {m * 1e3:10.2f}")


def study_box(name: str, out: dict) -> None:
    """The leg `name` stepping over a 0.10 m box between footholds 0.4 m apart."""
    swing = Swing(name, 0.4)
    x, y = float(swing.base[0]), float(swing.base[1])
    box = gaitgeo.Box.on_ground(x, y, (0.06, 0.4, 0.10), swing.floor)
    # The sole's outline, not its corners: the 6 cm box passes between the corners of the
    # 20 cm sole (with the corners, the solved path cut 3.7 mm into the box between them).
    # Points along it 2 cm apart (`sole_outline`), 1 mm further out than the margin so
    # that the edges between them keep it (checked below): the augmented Lagrangian
    # stalls on the edges' own margins, whose nearest point jumps along them. The solve
    # is a continuation in which the box rises from the floor under the path
    # (`rise`, as `gaitgeo plan --obstacle` does): from the straight line, which runs
    # through the box, its signed distance would push the straddling sole sideways.
    points = gaitgeo.sole_outline(*swing.preset.sole, spacing=OUTLINE_SPACING)
    avoid = gaitgeo.Avoid(swing.leg, [box], [(swing.foot, points, 0.0)], margin=0.01 + OUTLINE_SAG)
    c = swing.clearance(0.02)
    method = gaitgeo.ConstrainedEnergy([c, avoid, swing.limits], rise=RISE)
    geo = gaitgeo.solve_geodesic(swing.leg, swing.qa, swing.qb, method, throw=False)
    traj = gaitgeo.GeodesicTrajectory(geo, DURATION, "rest-to-rest")
    samples = traj.sample(SAMPLES)
    out[f"box/{name}/xz"] = swing.sole_xz(samples.q)
    out[f"box/{name}/height"] = swing.sole_height(samples.q)
    out[f"box/{name}/box"] = np.array([x, 0.06, 0.10])  # centre x, length, height
    rot, pos = jax.vmap(lambda x: swing.leg.frame_pose(x, swing.foot))(samples.q)
    corners = pos[:, None, :] + jnp.einsum("sij,kj->ski", rot, swing.sole)
    out[f"box/{name}/corners_xz"] = np.asarray(corners[..., [0, 2]] - jnp.array([0.0, swing.floor]))
    # An independent check of the outline: 101 points along each sole edge at every sample,
    # their signed distance to the box (the solve's golden-section minimum not used).
    t = jnp.linspace(0.0, 1.0, 101)[:, None]
    along = swing.outline[:, None, 0] + t * (swing.outline[:, None, 1] - swing.outline[:, None, 0])
    edge_pts = pos[:, None, :] + jnp.einsum("sij,kj->ski", rot, along.reshape(-1, 3))
    out[f"box/{name}/edge_distance"] = float(
        jnp.min(jax.vmap(jax.vmap(box.signed_distance))(edge_pts))
    )
    out[f"box/{name}/success"] = bool(geo.success)
    out[f"box/{name}/result"] = str(gaitgeo.RESULTS[geo.result])
    out[f"box/{name}/code"] = int(result_code(geo.result))
    out[f"box/{name}/clearance"] = float(geo.clearance)
    out[f"box/{name}/newton"] = int(geo.iterations)
    print(
        f"\n{name} over a 0.10 m box: {out[f'box/{name}/result'] or 'successful'}, least margin "
        f"{float(geo.clearance) * 1e3:.3f} mm, top of the sole path "
        f"{float(np.max(out[f'box/{name}/height'])) * 1e3:.0f} mm, sole edges at least "
        f"{out[f'box/{name}/edge_distance'] * 1e3:.3f} mm from the box (margin 10 mm), "
        f"{int(geo.iterations)} Newton iterations"
    )


def main():
    """`--box-only` redoes the box and keeps the rest of the saved results."""
    floor = three_link_floor()
    print(f"3-link floor (one batched 8-step integration, batch 4096): {floor:.0f}/s")
    if "--box-only" in sys.argv[1:]:
        with np.load(RESULTS) as saved:
            out = {k: saved[k] for k in saved.files if not k.startswith("box/")}
        out["box_floor_rate"] = floor
    else:
        out = {"heights": HEIGHTS, "duration": DURATION, "floor_rate": floor}
        for name in LEGS:
            study_leg(name, out)
    for name in LEGS:
        study_box(name, out)
    RESULTS.parent.mkdir(exist_ok=True)
    np.savez(RESULTS, **out)
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
