"""Reproduction of Zhang & Zhou's experiments as simulations (`gaitgeo paper`).

`swing_leg_comparison` is the experiment of §4–5: the swing leg moved from state 0
to state 1 along the geodesic and along the baselines, at one duration, with every
effort measure. `write_reproduction` writes the figures, the comparison table and the
trajectories to a folder. Both use only gaitgeo's public API.
"""

import csv
import os
from dataclasses import dataclass

import jax.numpy as jnp

from .._ahead import CompileAhead
from .._io import atomic_savez, csv_cell
from .._motion.columns import trajectory_columns, write_columns_csv
from .._motion.measures import MEASURES, Effort, effort
from .._motion.trajectory import AbstractTrajectory
from .._progress import Phases
from .._solve import solve_geodesic
from ..gait import LIPM_SEGMENTS, WalkingCycle, lipm_walking_cycle
from ..models import MotorModel
from ..models.chain import SWING_LEG_STATE_0, SWING_LEG_STATE_1, swing_leg
from . import plots
from .optimality import (
    OptimalityStudy,
    optimality_study,
    study_programs,
    write_optimality,
)
from .planners import (
    CUBIC_R2R,
    GEODESIC,
    planned_trajectories,
)

#: Swing duration used when none is given (s). The paper does not state its own; 0.5 s
#: is a typical single-support phase of an adult-size humanoid at about 1 step/s.
DEFAULT_DURATION = 0.5


@dataclass
class Comparison:
    """The swing-leg experiment: trajectories and their efforts, by name."""

    leg: object
    duration: float
    geodesic: object
    trajectories: dict[str, AbstractTrajectory]
    efforts: dict[str, Effort]

    def table(self) -> list[dict[str, object]]:
        """One row per trajectory: `{"trajectory": name, measure: value, ...}`."""
        return [{"trajectory": k, **e.measures()} for k, e in self.efforts.items()]

    def best(self, measure: str) -> str:
        """The trajectory with the smallest value of `measure` (ties: first in order)."""
        values = {k: float(getattr(e, measure)) for k, e in self.efforts.items()}
        return min(values, key=values.get)


def swing_leg_comparison(
    duration: float = DEFAULT_DURATION,
    *,
    leg=None,
    qa=None,
    qb=None,
    samples: int = 401,
    motor: MotorModel | None = None,
    method=None,
) -> Comparison:
    """Geodesic against the baselines between two swing-leg states, at one duration.

    Trajectories, all from `qa` to `qb` in `duration` seconds:

    - the geodesic, timed uniformly (constant kinetic energy, non-zero end velocities);
    - the same geodesic path with rest-to-rest timing;
    - the cubic spline of the paper's ref. [15], rest-to-rest;
    - the cubic spline with end velocities matched to the uniform geodesic's;
    - the minimum-jerk quintic, rest-to-rest.

    Defaults: the paper's leg and its states 0 and 1.
    """
    if not duration > 0:
        raise ValueError(f"duration must be positive, got {duration}.")
    leg = swing_leg() if leg is None else leg
    qa = jnp.asarray(SWING_LEG_STATE_0 if qa is None else qa, dtype=float)
    qb = jnp.asarray(SWING_LEG_STATE_1 if qb is None else qb, dtype=float)
    geo = solve_geodesic(leg, qa, qb, method)
    T = jnp.asarray(duration, dtype=qa.dtype)
    trajectories = planned_trajectories(qa, qb, T, geo)
    efforts = {k: effort(leg, tr, samples=samples, motor=motor) for k, tr in trajectories.items()}
    return Comparison(leg, float(duration), geo, trajectories, efforts)


# -- writing -----------------------------------------------------------------------


def _fmt(x: float) -> str:
    return f"{x:.4g}" if abs(x) >= 1e-12 else "0"


def comparison_markdown(cmp: Comparison) -> str:
    """The comparison table as Markdown, the smallest value of each measure in bold."""
    names = list(cmp.efforts)
    lines = [
        f"Swing leg, state 0 -> state 1, duration {cmp.duration:g} s "
        f"({len(cmp.efforts[names[0]].t)} samples, Simpson's rule).",
        "",
        "| measure | unit | " + " | ".join(names) + " |",
        "|---|---|" + "---|" * len(names),
    ]
    for m, (unit, _) in MEASURES.items():
        best = cmp.best(m)
        cells = []
        for k in names:
            s = _fmt(float(getattr(cmp.efforts[k], m)))
            cells.append(f"**{s}**" if k == best else s)
        lines.append(f"| {m} | {unit} | " + " | ".join(cells) + " |")
    lines += ["", "Measures:", ""]
    lines += [f"- `{m}` ({u}): {d}" for m, (u, d) in MEASURES.items()]
    lines += ["", "## Verdict (computed from the table above)", ""]
    lines += _verdict(cmp)
    return "\n".join(lines) + "\n"


def _verdict(cmp: Comparison) -> list[str]:
    e = cmp.efforts
    g, c = e[GEODESIC], e[CUBIC_R2R]

    def ratio(m, a=g, b=c):
        return float(getattr(a, m)) / max(float(getattr(b, m)), 1e-300)

    out = [
        f"- Kinetic energy: the uniform geodesic keeps T constant (variation "
        f"{float(g.kinetic_energy_variation):.2g} J) and has the least ∫q̇ᵀMq̇ dt of all "
        f"motions between the states in {cmp.duration:g} s "
        f"({ratio('velocity_action'):.3f}x the rest-to-rest spline's). This is the "
        "paper's energy claim, and it holds by construction.",
        f"- Inertial torques: zero along the uniform geodesic (it solves the geodesic "
        f"equation); the rest-to-rest spline needs up to "
        f"{float(c.peak_torque_inertial):.3g} N m.",
        f"- With gravity counted, the torques are dominated by gravity: ∫τᵀτ dt is "
        f"{ratio('torque_sq'):.3f}x the rest-to-rest spline's, mechanical work "
        f"{ratio('work'):.3f}x, peak torque {ratio('peak_torque'):.3f}x, copper loss "
        f"{ratio('copper_loss'):.3f}x.",
        f"- Smoothness of the currents (∫|τ̇|² dt with gravity): "
        f"{ratio('torque_rate_sq'):.3f}x the rest-to-rest spline's.",
        "- Lowest value of each measure: "
        + "; ".join(f"{m}: {cmp.best(m)}" for m in MEASURES)
        + ".",
    ]
    return out


def write_comparison_csv(cmp: Comparison, path: str) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["measure", "unit", *cmp.efforts])
        for m, (unit, _) in MEASURES.items():
            w.writerow([m, unit, *(csv_cell(float(getattr(e, m))) for e in cmp.efforts.values())])


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_").replace("__", "_")


@dataclass
class Reproduction:
    """What [`write_reproduction`][] made: the LIPM cycle, the swing-leg comparison, the
    optimality study (`None` if skipped), the files written, and the seconds each phase
    took (`summary` says it in one line)."""

    cycle: WalkingCycle
    comparison: Comparison
    study: OptimalityStudy | None
    files: list[str]
    seconds: dict[str, float]
    summary: str


def write_reproduction(
    out: str,
    duration: float = DEFAULT_DURATION,
    *,
    step_duration=0.8,
    optimality: bool = True,
    optimality_nodes: int = 32,
    progress: bool = False,
) -> Reproduction:
    """Write every figure, table and trajectory of the reproduction into folder `out`;
    with `optimality`, also the comparison with the minimum-effort optimum over 0.3-2 s
    (`optimality.md`, `optimality.csv`, `fig_optimality.png`; see
    [`gaitgeo.paper.optimality_study`][]). With `progress`, tqdm bars say which phase
    is running (and, in the optimality study, which solve)."""
    os.makedirs(out, exist_ok=True)
    phases = Phases(5 if optimality else 4, progress=progress, desc="gaitgeo paper")
    # The comparison's and the study's largest programs compile on a thread while this
    # one runs the LIPM cycle, the comparison and the figures (on two cores, ~10 s).
    ahead = CompileAhead(_programs(optimality, optimality_nodes))
    files: list[str] = []

    def path(name):
        files.append(os.path.join(out, name))
        return files[-1]

    with phases.phase("LIPM walking cycle"):
        cycle = lipm_walking_cycle(step_duration=step_duration)
    ahead.wait(1)  # the comparison's geodesic
    with phases.phase("swing-leg comparison"):
        cmp = swing_leg_comparison(duration)
    with phases.phase("figures"):
        _write_figures(cycle, cmp, path)
    with phases.phase("tables and trajectories"):
        _write_tables(cycle, cmp, path)
    study = None
    if optimality:
        with phases.phase("optimality study"):
            ahead.wait()
            study = optimality_study(nodes=optimality_nodes, progress=progress)
            write_optimality(study, path("optimality.md"), path("optimality.csv"))
            plots.optimality(study, path("fig_optimality.png"))
    phases.close()
    return Reproduction(cycle, cmp, study, files, dict(phases.seconds), phases.summary())


def _programs(optimality: bool, nodes: int) -> list:
    """The reproduction's largest programs, for a `CompileAhead`: the comparison's
    geodesic first (it is the study's too), then the study's."""
    leg = swing_leg()
    qa = jnp.asarray(SWING_LEG_STATE_0, dtype=float)
    qb = jnp.asarray(SWING_LEG_STATE_1, dtype=float)
    programs = study_programs(leg, qa, qb, nodes)
    return programs if optimality else programs[:1]


def _write_figures(cycle: WalkingCycle, cmp: Comparison, path) -> None:
    plots.lipm_segments(
        cycle,
        [path(f"fig0{3 + k}_lipm_segment_{a}{b}.png") for k, (a, b) in enumerate(LIPM_SEGMENTS)],
    )
    plots.lipm_cycle(cycle, path("fig06_lipm_walking_cycle.png"))
    plots.swing_leg_geodesic(cmp, path("fig09_swing_leg_geodesic.png"))
    plots.swing_leg_currents(cmp, path("fig10-15_swing_leg_currents.png"))
    plots.swing_leg_torques(cmp, path("fig10-15_swing_leg_inertial_torques.png"))


def _write_tables(cycle: WalkingCycle, cmp: Comparison, path) -> None:
    with open(path("comparison.md"), "w") as f:
        f.write(comparison_markdown(cmp))
    write_comparison_csv(cmp, path("comparison.csv"))
    cyc = cycle.sample(101)
    cols = [
        ("t", "s", cyc["t"]),
        ("segment", "", cyc["segment"].astype(float)),
        ("theta", "rad", cyc["theta"]),
        ("h", "m", cyc["h"]),
        ("com_x", "m", cyc["x"]),
        ("com_z", "m", cyc["z"]),
        ("foot_x", "m", cyc["foot_x"]),
    ]
    write_columns_csv(path("lipm_walking_cycle.csv"), cols)
    arrays = {f"lipm_{n}": v for n, _, v in cols}
    leg = cmp.leg
    for name, tr in cmp.trajectories.items():
        eff = cmp.efforts[name]
        samples = tr.sample(len(eff.t))
        tcols = trajectory_columns(leg.joint_names, leg.joint_units, samples, eff)
        write_columns_csv(path(f"swing_leg_{_slug(name)}.csv"), tcols)
        arrays.update({f"{_slug(name)}/{n}": v for n, _, v in tcols})
    atomic_savez(path("trajectories.npz"), arrays)
