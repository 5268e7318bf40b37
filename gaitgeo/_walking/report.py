"""What `gaitgeo walk` writes: the motion as columns, the effort per step and per metre,
and the full-dynamics checks, as tables (`summary.csv`, `summary.md`)."""

import os

import numpy as np

from .._io import atomic_savez, atomic_write
from .._motion.columns import write_columns_csv
from .check import FRICTION, LANDING_TOL, LEG_RADIUS, SLIP_TOL, WalkCheck
from .effort import EFFORTS
from .planner import WalkingMotion
from .robot import Walker

#: The per-step and whole-walk measures: `name: (unit, description)`.
WALK_MEASURES = {
    "torque_sq": ("N² m² s", "∫ τᵀτ dt over the 12 leg joints"),
    "copper_loss": ("J", "∫ Σ R iᵢ² dt through the motor model"),
    "work": ("J", "∫ Σ |τᵢ q̇ᵢ| dt, mechanical work without regeneration"),
    "peak_torque": ("N m", "max |τᵢ|"),
    "torque_ratio": ("–", "max |τᵢ| / the URDF's effort limit"),
    "speed_ratio": ("–", "max |q̇ᵢ| / the URDF's velocity limit"),
    "zmp_margin": ("m", "least zero-moment point distance inside the support polygon"),
    "clearance": ("m", "the swing sole's least height above the floor"),
    "mid_swing": ("m", "the swing sole's least corner height at mid-swing"),
    "landing": ("m", "the swing's landing error"),
}


def _integral(t: np.ndarray, y: np.ndarray) -> float:
    return float(np.trapezoid(y, t)) if len(t) > 1 else 0.0


def _measures(walker: Walker, motion: WalkingMotion, check: WalkCheck, rows: slice) -> dict:
    t = np.asarray(motion.t)[rows]
    tau = check.torque[rows]
    qd = np.asarray(motion.qd)[rows]
    current = np.asarray(walker.motor.current(tau))
    resistance = np.broadcast_to(np.asarray(walker.motor.resistance), tau.shape[1:])
    limits = np.asarray(walker.body.legs.effort_limit)
    speeds = np.asarray(walker.body.legs.velocity_limit)
    return {
        "torque_sq": _integral(t, np.sum(tau**2, axis=1)),
        "copper_loss": _integral(t, np.sum(resistance * current**2, axis=1)),
        "work": _integral(t, np.sum(np.abs(tau * qd), axis=1)),
        "peak_torque": float(np.abs(tau).max()),
        "torque_ratio": float((np.abs(tau) / limits).max()),
        "speed_ratio": float((np.abs(qd) / speeds).max()),
        "zmp_margin": float(check.zmp_margin[rows].min()),
    }


def walk_table(walker: Walker, motion: WalkingMotion, check: WalkCheck) -> list[dict]:
    """One row per step (from its double support to the next step's) and one for the
    whole walk: the `WALK_MEASURES`, each effort also per metre walked (the COM's
    advance)."""
    steps = motion.footsteps
    t = np.asarray(motion.t)
    com_x = np.asarray(motion.com)[:, 0]
    table = []
    for k in range(steps.steps):
        a = motion.sample(steps.step_start(k))
        b = motion.sample(steps.step_start(k + 1)) + 1
        row = {"step": str(k + 1), "foot": "left" if steps.left[k + 2] else "right"}
        row["start"], row["end"] = float(t[a]), float(t[b - 1])
        row["advance"] = float(com_x[b - 1] - com_x[a])
        row.update(_measures(walker, motion, check, slice(a, b)))
        row["clearance"] = float(check.clearance[k])
        row["mid_swing"] = float(check.mid_swing[k])
        row["landing"] = float(check.landing[k])
        table.append(row)
    whole = {"step": "walk", "foot": "", "start": 0.0, "end": float(motion.t[-1])}
    whole["advance"] = float(motion.distance)
    whole.update(_measures(walker, motion, check, slice(None)))
    whole["clearance"] = float(check.clearance.min())
    whole["mid_swing"] = float(check.mid_swing.min())
    whole["landing"] = float(check.landing.max())
    table.append(whole)
    for row in table:
        for name in EFFORTS:
            row[f"{name}_per_m"] = row[name] / row["advance"] if row["advance"] > 1e-9 else np.nan
    return table


def walk_summary(walker: Walker, motion: WalkingMotion, check: WalkCheck) -> dict:
    """The whole walk's measures per metre, its checks' margins and what it breaks,
    as one flat row of plain numbers (what the benchmarks record)."""
    whole = walk_table(walker, motion, check)[-1]
    return dict(
        copper_loss_per_m=whole["copper_loss_per_m"],
        torque_sq_per_m=whole["torque_sq_per_m"],
        work_per_m=whole["work_per_m"],
        peak_torque=whole["peak_torque"],
        torque_ratio=whole["torque_ratio"],
        zmp_margin=float(check.zmp_margin.min()),
        mid_swing=float(check.mid_swing.min()),
        least_sole_height=float(check.clearance.min()),
        failures=check.failures(),
    )


def motion_columns(walker: Walker, motion: WalkingMotion) -> list[tuple[str, str, np.ndarray]]:
    """The motion as `(name, unit, values)` columns: time, base, joints, torques,
    currents, feet, COM and ZMP."""
    cols = [("t", "s", motion.t)]
    for j, axis in enumerate("xyz"):
        cols.append((f"base_{axis}", "m", motion.base_position[:, j]))
    names = walker.body.joint_names
    for prefix, unit, values in (
        ("q", "rad", motion.q),
        ("qd", "rad/s", motion.qd),
        ("qdd", "rad/s²", motion.qdd),
        ("tau", "N m", motion.torque),
        ("current", "A", motion.current),
    ):
        cols += [(f"{prefix}_{n}", unit, values[:, j]) for j, n in enumerate(names)]
    for s, side in enumerate(("left", "right")):
        for j, axis in enumerate("xyz"):
            cols.append((f"{side}_foot_{axis}", "m", motion.feet[:, s, j]))
        cols.append((f"{side}_contact", "", np.asarray(motion.contact[:, s], float)))
    for j, axis in enumerate("xyz"):
        cols.append((f"com_{axis}", "m", motion.com[:, j]))
    for j, axis in enumerate("xy"):
        cols.append((f"zmp_{axis}", "m", motion.zmp[:, j]))
        cols.append((f"zmp_reference_{axis}", "m", motion.zmp_reference[:, j]))
    return cols


def write_motion(out: str, walker: Walker, motion: WalkingMotion, check: WalkCheck) -> None:
    """`walk.csv` and `walk.npz` (every column, and Pinocchio's torques and ZMP)."""
    cols = motion_columns(walker, motion)
    write_columns_csv(os.path.join(out, "walk.csv"), cols)
    arrays = {name: np.asarray(v) for name, _, v in cols}
    arrays.update(
        joint_names=np.asarray(walker.body.joint_names),
        q=np.asarray(motion.q),
        torque=np.asarray(motion.torque),
        pinocchio_torque=check.torque,
        pinocchio_zmp=check.zmp,
        zmp_margin=check.zmp_margin,
        footsteps=np.asarray(motion.footsteps.positions),
    )
    atomic_savez(os.path.join(out, "walk.npz"), arrays)


_COLUMNS = ("step", "foot", "start", "end", "advance", *WALK_MEASURES) + tuple(
    f"{m}_per_m" for m in EFFORTS
)


def write_summary(
    out: str, walker: Walker, motion: WalkingMotion, check: WalkCheck, failures: list[str]
) -> list[dict]:
    """`summary.csv` (the table) and `summary.md` (the table, the checks and what the
    walk breaks)."""
    table = walk_table(walker, motion, check)

    def csv(tmp):
        with open(tmp, "w") as f:
            f.write(",".join(_COLUMNS) + "\n")
            for row in table:
                f.write(",".join(_cell(row[c]) for c in _COLUMNS) + "\n")

    atomic_write(os.path.join(out, "summary.csv"), csv)
    md = _markdown(walker, motion, check, table, failures)
    atomic_write(os.path.join(out, "summary.md"), lambda tmp: open(tmp, "w").write(md))
    return table


def _cell(x) -> str:
    return repr(float(x)) if isinstance(x, (float, np.floating)) else str(x)


def _cart_stray(motion: WalkingMotion) -> float:
    """How far the COM plan's cart-table ZMP strays from the footsteps' reference (m)."""
    gap = np.asarray(motion.cart_zmp) - np.asarray(motion.zmp_reference)
    return float(np.linalg.norm(gap, axis=1).max())


def _markdown(walker, motion, check, table, failures) -> str:
    steps = motion.footsteps
    whole = table[-1]
    lines = [
        f"# {walker.name}: {steps.steps} steps, {whole['advance']:.3f} m, "
        f"{steps.step_duration * float(motion.time_scale):g} s per step",
        "",
        f"Swing planner: **{motion.swing}**; COM: **{motion.com_plan}** "
        f"(height {float(motion.com[0, 2]):.3f} m); sampled every "
        f"{float(motion.t[1] - motion.t[0]):g} s. The COM plan's cart-table zero-moment "
        f"point strays {100 * _cart_stray(motion):.2f} cm at most from the footsteps' "
        "reference; the full dynamics' margin is below.",
        "",
        "**Verdict: "
        + ("passes every check.**" if not failures else "FAILS:** " + "; ".join(failures)),
        "",
        "## Per step and per metre",
        "",
        "| step | foot | ∫τᵀτ dt (N² m² s) | per m | copper loss (J) | per m | work (J) | per m "
        "| peak τ (N m) | τ/limit | q̇/limit | ZMP margin (cm) | least sole height (mm) "
        "| mid-swing height (cm) |",
        "|---" * 14 + "|",
    ]
    for r in table:
        lines.append(
            f"| {r['step']} | {r['foot']} | {r['torque_sq']:.0f} | {r['torque_sq_per_m']:.0f} "
            f"| {r['copper_loss']:.1f} | {r['copper_loss_per_m']:.1f} | {r['work']:.1f} "
            f"| {r['work_per_m']:.1f} | {r['peak_torque']:.1f} | {r['torque_ratio']:.2f} "
            f"| {r['speed_ratio']:.2f} | {100 * r['zmp_margin']:.2f} "
            f"| {1000 * r['clearance']:.2f} | {100 * r['mid_swing']:.2f} |"
        )
    lines += [
        "",
        "## Checked by Pinocchio's full dynamics",
        "",
        "| check | value | bound |",
        "|---|---|---|",
        f"| least ZMP margin inside the support polygon | {100 * check.zmp_margin.min():.2f} cm "
        "| ≥ 1 cm |",
        f"| stance foot motion | {check.slip:.1e} m | ≤ {SLIP_TOL:g} m |",
        f"| landing error | {check.landing.max():.1e} m | ≤ {LANDING_TOL:g} m |",
        f"| least sole height in swing | {1000 * check.clearance.min():.3f} mm | ≥ 0 |",
        f"| least mid-swing sole height | {100 * check.mid_swing.min():.2f} cm | |",
        f"| least distance to a position limit | {check.position_margin.min():.3f} rad | ≥ 0 |",
        f"| peak speed / limit | {check.velocity_ratio.max():.2f} | ≤ 1 |",
        f"| peak torque / limit | {check.torque_ratio.max():.2f} | ≤ 1 |",
        f"| least distance between the legs' links | {100 * check.leg_distance:.1f} cm "
        f"| ≥ {200 * LEG_RADIUS:g} cm (capsules of {100 * LEG_RADIUS:g} cm) |",
        f"| least centre-of-pressure margin inside each sole (left, right) "
        f"| {100 * check.cop_margin[:, 0].min():.2f}, {100 * check.cop_margin[:, 1].min():.2f} cm "
        "| ≥ 0 |",
        f"| friction coefficient needed | {check.friction.max():.3f} | ≤ {FRICTION:g} |",
        f"| least normal force of a foot down | {check.normal_force:.1f} N | > 0 |",
        f"| ZMP: Pinocchio against gaitgeo | {check.zmp_agreement:.1e} m | |",
        f"| torques: Pinocchio against gaitgeo | {check.torque_agreement:.1e} N m | |",
        f"| base wrench left to the contacts | {check.base_wrench:.1e} | 0 |",
        f"| inverse kinematics residual | {float(np.max(motion.ik_residual)):.1e} | |",
        "",
    ]
    return "\n".join(lines)
