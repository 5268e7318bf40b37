"""How far from optimal is each planner? (`gaitgeo paper`, notebook 05, issue 12.)

For the paper's swing leg between its states 0 and 1, at each duration, every planner's
∫τᵀτ dt, copper loss and mechanical work (with gravity) as a multiple of the
minimum-effort motion ([`gaitgeo.optimal.minimum_effort`][]) *with the same boundary
conditions*: rest to rest for the rest-to-rest planners, the uniform geodesic's end
velocities for it and the velocity-matched spline, the passive motion's own end
velocities for the Jacobi geodesic.

The optimum is local: the discrete problem is not convex (gravity), and the best of
several starts is kept (the default cubic, and each planner of the group with the same
boundary conditions). A ratio is therefore a lower bound on how far that planner is from
the true optimum, and exact when the global optimum was found.
"""

import csv
import functools
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np

from .. import optimal
from .._ahead import CompileAhead
from .._io import csv_cell
from .._motion.measures import effort
from .._motion.passive import passive_motion, passive_motion_program
from .._motion.passive_bvp import passive_bvp
from .._progress import advance, bar, close, note_on
from .._solution import RESULTS
from .._solve import solve_geodesic, solve_program
from ..models._motor import MotorModel
from ..models.chain import SWING_LEG_STATE_0, SWING_LEG_STATE_1, swing_leg
from .planners import (
    CUBIC_MATCHED,
    CUBIC_R2R,
    GEODESIC,
    GEODESIC_R2R,
    JACOBI,
    MIN_JERK,
    planned_trajectories,
)

#: Durations of the study (s): the issue's range, 0.3 to 2 s.
OPTIMALITY_DURATIONS = (0.3, 0.5, 0.75, 1.0, 1.5, 2.0)
#: Costs minimised, each named as its measure in `gaitgeo.MEASURES`.
OPTIMALITY_COSTS = ("torque_sq", "copper_loss", "work")
PLANNERS = (GEODESIC, GEODESIC_R2R, JACOBI, CUBIC_R2R, CUBIC_MATCHED, MIN_JERK)
_GROUP = {
    GEODESIC: "geodesic ends",
    CUBIC_MATCHED: "geodesic ends",
    GEODESIC_R2R: "rest to rest",
    CUBIC_R2R: "rest to rest",
    MIN_JERK: "rest to rest",
    JACOBI: "passive ends",
}
#: Planners that are the default cubic start of `minimum_effort` for their group's
#: boundary conditions (the Hermite cubic through the end states): not started twice.
_DEFAULT_START = (CUBIC_R2R, CUBIC_MATCHED)
#: A work optimum this close to its hard lower bound `|ΔT + ΔV|` (relative) is the
#: least work to its own accuracy (its last smoothing's): no other start can be lower
#: by more, so none is tried.
_CERTIFIED = 1e-4


@dataclass
class OptimalityStudy:
    """Results of [`optimality_study`][]: `values[planner][measure]` and
    `optimum[planner][measure]` are arrays over `durations` (NaN where the planner has no
    motion, e.g. no passive motion takes that long), `ratio` their quotient, and
    `converged[planner][measure]` whether the optimum's solve succeeded. The work
    (`values[planner]["work"]`, its optimum too) is unsmoothed, and
    `energy_bound[planner]` is its hard lower bound `|ΔT + ΔV|`, so the least work
    lies between the bound and the optimum; `free[measure]` the optimum with free end
    velocities (the passive motion's own value where one was found and is lower: a
    local optimum of the free-end problem can lie above zero where a passive motion
    exists);
    `passive_found[i]` how the passive motion at duration `i` was found (the
    Jacobi-metric search or shooting), `""` where none was, `INACCURATE` where
    shooting converged only to motions its integrator does not resolve."""

    durations: np.ndarray
    nodes: int
    samples: int = 4001
    values: dict = field(default_factory=dict)
    optimum: dict = field(default_factory=dict)
    converged: dict = field(default_factory=dict)
    starts: dict = field(default_factory=dict)
    free: dict = field(default_factory=dict)
    energy_bound: dict = field(default_factory=dict)
    passive_found: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """The study as plain lists and numbers (for JSON; NaN where no value)."""
        return {
            "durations": np.asarray(self.durations).tolist(),
            "nodes": int(self.nodes),
            "samples": int(self.samples),
            **{
                name: _lists(getattr(self, name))
                for name in ("values", "optimum", "converged", "starts", "free")
            },
            "energy_bound": _lists(self.energy_bound),
            "passive_found": list(self.passive_found),
        }

    @classmethod
    def from_dict(cls, data: dict) -> "OptimalityStudy":
        """The study `to_dict` wrote."""
        study = cls(np.asarray(data["durations"], float), int(data["nodes"]), int(data["samples"]))
        for name in ("values", "optimum", "free", "energy_bound"):
            setattr(study, name, _arrays(data[name], float))
        study.converged = _arrays(data["converged"], bool)
        study.starts = {p: dict(by) for p, by in data["starts"].items()}
        study.passive_found = list(data["passive_found"])
        return study

    @property
    def ratio(self) -> dict:
        """`values / optimum`; NaN for the passive motion, whose value and optimum are
        both near zero (the table shows its value instead)."""
        return {
            p: {
                m: self.values[p][m] / self.optimum[p][m]
                if p != JACOBI
                else np.full_like(self.values[p][m], np.nan)
                for m in self.values[p]
            }
            for p in self.values
        }


def _lists(tree):
    """Nested dicts of arrays as nested dicts of lists."""
    if isinstance(tree, dict):
        return {k: _lists(v) for k, v in tree.items()}
    return np.asarray(tree).tolist() if isinstance(tree, np.ndarray) else list(tree)


def _arrays(tree, dtype):
    """`_lists`'s inverse: the leaves (lists) as arrays of `dtype`."""
    if isinstance(tree, dict):
        return {k: _arrays(v, dtype) for k, v in tree.items()}
    return np.asarray(tree, dtype)


def _planners(qa, qb, T, geo, passive):
    out = planned_trajectories(qa, qb, T, geo)
    if passive is not None:
        out[JACOBI] = passive
    return {k: out[k] for k in PLANNERS if k in out}


#: `OptimalityStudy.passive_found` where shooting converged, but not accurately enough.
INACCURATE = "inaccurate"


def _passive(leg, qa, qb, T, guesses, starts: int):
    """A passive motion that takes `T`, and how it was found: the Jacobi-metric search's
    branch if it has one, else the shooting search (`passive_bvp`, `starts` starts)
    from each of `guesses` in turn (`None` is the straight line) until one succeeds.
    `(None, "")` when none finds one (or `starts` is 0: the Jacobi search alone), and
    `(None, INACCURATE)` as soon as a search converged only to motions whose
    integration error is above its accuracy."""
    jacobi = passive_motion(leg, qa, qb, T)
    if jacobi.result == RESULTS.successful:
        return jacobi.trajectory(), "Jacobi-metric search"
    for guess in guesses if starts > 0 else ():
        shot = passive_bvp(leg, qa, qb, T, starts=starts, guess=guess)
        if shot.result == RESULTS.successful:
            return shot.trajectory(), "shooting"
        if shot.result == RESULTS.discretisation_error:
            # Passive motions exist there but outrun the integrator: more starts would
            # find more of them, not resolve them (that needs more substeps).
            return None, INACCURATE
    return None, ""


def _ends(trajectory, samples: int):
    """A trajectory's end velocities, from its samples (ends included): the program
    that `effort` compiled for it, not an uncompiled evaluation."""
    qd = trajectory.sample(samples).qd
    return qd[0], qd[-1]


@dataclass
class _Problem:
    """One duration's boundary conditions and what measures a motion there."""

    leg: object
    qa: jnp.ndarray
    qb: jnp.ndarray
    duration: jnp.ndarray
    nodes: int
    motor: MotorModel
    samples: int


@dataclass
class _Best:
    """The lowest optimum of one problem over its starts: its measured value, the name
    of the start that reached it and the `Optimum` itself (the next duration's warm
    start)."""

    value: float
    start: str
    optimum: optimal.Optimum


def _rescaled(best: _Best | None, duration) -> optimal.CollocationTrajectory | None:
    """The last duration's optimum as a guess for `duration`: the same polynomial in
    normalised time `2t/T − 1` (its end velocities are then projected onto the new
    boundary conditions by `minimum_effort`)."""
    if best is None:
        return None
    return optimal.CollocationTrajectory(best.optimum.trajectory.coefficients, duration)


def _optimum(problem: _Problem, va, vb, m: str, guess):
    """The least measure `m` from `guess`: `minimum_effort` for the torque-squared
    costs, `minimum_work` (smoothing continuation, certified by its bound) for work."""
    args = (problem.leg, problem.qa, problem.qb, problem.duration)
    if m == "work":
        return optimal.minimum_work(*args, va=va, vb=vb, nodes=problem.nodes, guess=guess)
    cost = optimal.CopperLoss(problem.motor) if m == "copper_loss" else optimal.TorqueSquared()
    return optimal.minimum_effort(*args, va=va, vb=vb, cost=cost, nodes=problem.nodes, guess=guess)


def _certified(opt, value: float) -> bool:
    """Whether a work optimum meets its hard lower bound (no start can be lower)."""
    return isinstance(opt, optimal.WorkOptimum) and value <= float(opt.bound) * (1 + _CERTIFIED)


def _best_of(problem: _Problem, va, vb, m: str, starts) -> _Best | None:
    """Minimise measure `m` from each `(name, guess)` start, until one is certified
    least; the successful optimum of lowest measure (on the study's samples, as every
    planner is measured), or `None` when none succeeded."""
    best = None
    for name, guess in starts:
        opt = _optimum(problem, va, vb, m, guess)
        if not bool(opt.success):
            continue
        e = effort(problem.leg, opt.trajectory, samples=problem.samples, motor=problem.motor)
        value = float(getattr(e, m))
        if best is None or value < best.value:
            best = _Best(value, name, opt)
        if _certified(opt, value):
            break
    return best


def _starts(members, planners, previous: _Best | None, duration):
    """Where a group's optimum is started from: each planner of the group, the default
    cubic unless one of them is that cubic, and the last duration's optimum (rescaled)."""
    starts = [(k, planners[k]) for k in members]
    if not any(k in _DEFAULT_START for k in members):
        starts.insert(0, ("cubic", None))
    if previous is not None:
        starts.insert(0, ("last duration", _rescaled(previous, duration)))
    return starts


def _free_starts(previous: _Best | None, duration):
    """Where the free-end optimum is started from: the last duration's optimum
    (rescaled) and the cubic."""
    starts = [("cubic", None)]
    if previous is not None:
        starts.insert(0, ("last duration", _rescaled(previous, duration)))
    return starts


def _empty_study(durations, nodes, samples) -> OptimalityStudy:
    study = OptimalityStudy(durations, nodes, samples)
    nan = np.full(len(durations), np.nan)
    for p in PLANNERS:
        study.values[p] = {m: nan.copy() for m in OPTIMALITY_COSTS}
        study.optimum[p] = {m: nan.copy() for m in OPTIMALITY_COSTS}
        study.converged[p] = {m: np.zeros(len(durations), bool) for m in OPTIMALITY_COSTS}
        study.starts[p] = {m: [""] * len(durations) for m in OPTIMALITY_COSTS}
        study.energy_bound[p] = nan.copy()
    study.free = {m: nan.copy() for m in OPTIMALITY_COSTS}
    study.passive_found = [""] * len(durations)
    return study


def _record(study, i, member, e, m, best):
    """Planner `member`'s measure `m` at duration `i`, against the group's optimum."""
    study.values[member][m][i] = float(getattr(e, m))
    if best is not None:
        study.optimum[member][m][i] = best.value
        study.converged[member][m][i] = True
        study.starts[member][m][i] = best.start


def study_programs(leg, qa, qb, nodes: int) -> list:
    """What [`optimality_study`][] compiles first, as makers for a
    [`gaitgeo.CompileAhead`][]: the geodesic, the passive motion's search and the
    minimum-effort solve (one program for every duration, cost and end condition)."""
    duration = jnp.asarray(1.0, qa.dtype)
    return [
        functools.partial(solve_program, leg, qa, qb),
        functools.partial(passive_motion_program, leg, qa, qb, duration),
        functools.partial(
            optimal.minimum_effort_program, leg, qa, qb, duration, va=0 * qa, vb=0 * qb,
            nodes=nodes,
        ),
    ]  # fmt: skip


def optimality_study(
    durations=OPTIMALITY_DURATIONS,
    *,
    leg=None,
    qa=None,
    qb=None,
    nodes: int = 32,
    motor: MotorModel | None = None,
    samples: int = 4001,
    passive_starts: int = 4,
    progress: bool = False,
) -> OptimalityStudy:
    """Every planner as a multiple of the minimum-effort optimum with the same boundary
    conditions, at each duration (see the module docstring). Defaults: the paper's leg
    and its states 0 and 1, `MotorModel()` for the currents. With `progress`, a tqdm
    bar over the durations says which optimum is being solved.

    Each duration's optima are started from every planner of their group and from the
    last duration's optimum with the same boundary conditions and measure (a warm
    start: the same polynomial in normalised time); the first duration's from the
    default cubic. Ascending durations warm-start best.

    The Jacobi geodesic's row is a passive motion of each duration: the Jacobi-metric
    search's where its branch reaches it, else `passive_bvp` with `passive_starts`
    starts (0: the Jacobi search alone) from the straight line, the free-end optimum
    and the last duration's passive motion, in turn."""
    leg = swing_leg() if leg is None else leg
    motor = MotorModel() if motor is None else motor
    qa = jnp.asarray(SWING_LEG_STATE_0 if qa is None else qa, dtype=float)
    qb = jnp.asarray(SWING_LEG_STATE_1 if qb is None else qb, dtype=float)
    durations = np.asarray(durations, dtype=float)
    if durations.ndim != 1 or not np.all(durations > 0):
        raise ValueError(f"durations must be a 1-D list of positive times, got {durations}.")
    # The minimum-effort program compiles on a thread while this one solves the geodesic
    # and the first passive motion (a no-op when `gaitgeo paper` compiled it ahead).
    ahead = CompileAhead(study_programs(leg, qa, qb, nodes)[2:])
    geo = solve_geodesic(leg, qa, qb)
    study = _empty_study(durations, nodes, samples)
    last: dict = {}  # (group, measure) -> the last duration's _Best
    passive = None  # the last duration's passive motion
    tick = bar(len(durations), "optimality study", progress, unit="duration")
    for i, T in enumerate(durations):
        note = f"{float(T):g} s"
        T = jnp.asarray(T)
        problem = _Problem(leg, qa, qb, T, nodes, motor, samples)
        ahead.wait()
        for m in OPTIMALITY_COSTS:
            note_on(tick, f"{note}: {m}, free ends")
            best = _best_of(problem, None, None, m, _free_starts(last.get(("free", m)), T))
            last[("free", m)] = best
            study.free[m][i] = np.nan if best is None else best.value
        note_on(tick, f"{note}: passive motion")
        # Shooting from the straight line, from the free-end optimum (zero exactly on a
        # passive motion: its nearest), then from the last duration's passive motion
        # (its branch, continued).
        free = last[("free", "torque_sq")]
        guesses = [None] + ([] if free is None else [free.optimum.trajectory])
        if passive is not None:
            guesses.append(passive)
        passive, study.passive_found[i] = _passive(leg, qa, qb, T, guesses, passive_starts)
        planners = _planners(qa, qb, T, geo, passive)
        efforts = {k: effort(leg, tr, samples=samples, motor=motor) for k, tr in planners.items()}
        if passive is not None:  # a free-end motion too: the least effort is at most its own
            for m in OPTIMALITY_COSTS:
                own = float(getattr(efforts[JACOBI], m))
                study.free[m][i] = np.fmin(study.free[m][i], own)
        groups: dict[str, list[str]] = {}
        for k in planners:
            groups.setdefault(_GROUP[k], []).append(k)
        for group, members in groups.items():
            ends = _ends(planners[members[0]], samples)
            # ∫Σ|τᵢq̇ᵢ|dt ≥ |∫τᵀq̇ dt| = |ΔT + ΔV|: a hard lower bound on the work.
            bound = float(optimal.work_bound(leg, qa, qb, *ends))
            for m in OPTIMALITY_COSTS:
                note_on(tick, f"{note}: {m}, {group}")
                best = None
                # A passive motion is its own least work (no torque, no work: its bound,
                # energy being conserved, is zero); solves from it cannot measure their
                # progress against a cost of nearly zero, and ran out of steps.
                if not (m == "work" and JACOBI in members):
                    starts = _starts(members, planners, last.get((group, m)), T)
                    best = _best_of(problem, *ends, m, starts)
                last[(group, m)] = best
                for k in members:
                    study.energy_bound[k][i] = bound
                    _record(study, i, k, efforts[k], m, best)
        advance(tick)
    close(tick)
    return study


def optimality_markdown(study: OptimalityStudy) -> str:
    """The study as Markdown: one table per measure (planners by durations, each a
    multiple of the optimum), the optima themselves, and the verdict."""
    ratio = study.ratio
    heads = " | ".join(f"{T:g} s" for T in study.durations)
    lines = [
        "## How far from optimal? Each planner as a multiple of the minimum-effort motion",
        "",
        "The optimum has the planner's own end positions and velocities and duration, and "
        "minimises that measure under the full dynamics with gravity (`gaitgeo.optimal."
        f"minimum_effort`, {study.nodes} LGL nodes, best of several starts; a local optimum, "
        "so each ratio is a lower bound). Work `∫Σ|τᵢq̇ᵢ|dt` is minimised with its absolute "
        "value smoothed, ε from 0.1 down to 1e-4 W, each solve from the last one's optimum, "
        "on 8 Gauss points per node (`gaitgeo.optimal.minimum_work`), and measured "
        "unsmoothed; its hard lower bound `|ΔT + ΔV|` is listed under it: the least work "
        "lies between the two. Every value is measured the same way, by "
        f"`gaitgeo.effort` on {study.samples} samples (the work's kinks need them: on 401, "
        "Simpson's rule put one optimum's work 5e-4 below its hard lower bound). The "
        "Jacobi geodesic is a passive motion (zero "
        "torque: every passive motion is a geodesic of the Jacobi metric at its energy), "
        "from the Jacobi-metric search's branch or else the shooting search "
        "(`gaitgeo.passive_bvp`, started from the straight line, the free-end optimum and "
        "the last duration's passive motion); its row shows its own value, near zero, its "
        "optimum too (the residual torque of its interpolated grid, largest for the "
        "fastest swings), 'none found' where neither search finds one and 'none accurate' "
        "where shooting converged only to motions its integrator does not resolve. The last row is "
        "the least effort with the end velocities free (the passive motion's own where it "
        "is lower than the free-end optimum found).",
        "",
    ]
    for m in OPTIMALITY_COSTS:
        lines += [f"### {m}", "", f"| planner | {heads} |", "|---|" + "---|" * len(study.durations)]
        for p in PLANNERS:
            if p == JACOBI:
                cells = [_passive_cell(study, m, i) for i in range(len(study.durations))]
            else:
                digits = 4 if m == "work" else 3  # work: every planner within ~1 % of it
                cells = ["n/a" if not np.isfinite(r) else f"{r:.{digits}f}x" for r in ratio[p][m]]
            lines.append(f"| {p} | " + " | ".join(cells) + " |")
        opt_cells = []
        for g, p in (("rest to rest", GEODESIC_R2R), ("geodesic ends", GEODESIC)):
            opt_cells.append((g, study.optimum[p][m]))
        opt_cells.append(("free end velocities", study.free[m]))
        if m == "work":  # the hard lower bound |ΔT + ΔV| (no bar: it would split the cell)
            for g, p in (("rest to rest", GEODESIC_R2R), ("geodesic ends", GEODESIC)):
                opt_cells.append((f"{g}, hard lower bound", study.energy_bound[p]))
        for g, vals in opt_cells:
            head = g if "bound" in g else f"optimum, {g}"
            lines.append(f"| *{head}* | " + " | ".join(f"{v:.6g}" for v in vals) + " |")
        lines.append("")
    lines += ["### Verdict (computed from the tables above)", ""]
    lines += optimality_verdict(study)
    return "\n".join(lines) + "\n"


def _passive_cell(study: OptimalityStudy, m: str, i: int) -> str:
    """The passive motion's own value of measure `m` at duration `i`, and how it was
    found; 'none found' without one."""
    how = study.passive_found[i]
    if how == INACCURATE:
        return "none accurate"
    if not how:
        return "none found"
    return f"{study.values[JACOBI][m][i]:.1g} (passive, {'Jacobi' if 'Jacobi' in how else how})"


def optimality_verdict(study: OptimalityStudy) -> list[str]:
    ratio = study.ratio
    out = []
    for m in OPTIMALITY_COSTS:
        best = []
        for i, T in enumerate(study.durations):
            r = {p: ratio[p][m][i] for p in PLANNERS if np.isfinite(ratio[p][m][i])}
            k = min(r, key=r.get)
            best.append(f"{T:g} s: {k} {r[k]:.2f}x")
        out.append(f"- {m}: the planner closest to optimal at each duration: " + "; ".join(best))
    g = ratio[GEODESIC]["torque_sq"]
    c = ratio[CUBIC_R2R]["torque_sq"]
    out.append(
        f"- The paper's geodesic (uniform timing) needs {np.nanmin(g):.2f}x to {np.nanmax(g):.2f}x "
        f"the least ∫τᵀτ dt for its boundary conditions over {study.durations[0]:g}-"
        f"{study.durations[-1]:g} s; the rest-to-rest cubic spline {np.nanmin(c):.2f}x to "
        f"{np.nanmax(c):.2f}x of its own optimum."
    )
    free = study.free["torque_sq"]
    out.append(
        "- With the end velocities free, the least ∫τᵀτ dt is "
        + ", ".join(f"{v:.3g}" for v in free)
        + f" N² m² s at {', '.join(f'{T:g}' for T in study.durations)} s: it is zero exactly "
        "where a passive motion is the nearest optimum."
    )
    found = {
        how: [f"{T:g}" for T, h in zip(study.durations, study.passive_found) if h == how]
        for how in ("Jacobi-metric search", "shooting")
    }
    missing = {
        what: [f"{T:g}" for T, h in zip(study.durations, study.passive_found) if h == how]
        for what, how in (
            ("none found", ""),
            (
                "shooting converged, but no motion's integration error is within its "
                "accuracy (more substeps),",
                INACCURATE,
            ),
        )
    }
    parts = [f"found by the {how} at {', '.join(ts)} s" for how, ts in found.items() if ts]
    parts += [f"{what} at {', '.join(ts)} s" for what, ts in missing.items() if ts]
    out.append("- Passive motions: " + "; ".join(parts) + ".")
    out.append(_work_verdict(study))
    within = [
        f"{p} at {T:g} s ({ratio[p]['torque_sq'][i]:.3f}x)"
        for p in PLANNERS
        for i, T in enumerate(study.durations)
        if np.isfinite(ratio[p]["torque_sq"][i]) and ratio[p]["torque_sq"][i] <= 1.10
    ]
    out.append(
        "- Within 10 % of optimal in ∫τᵀτ dt: " + ("; ".join(within) if within else "none") + "."
    )
    return out


def _work_verdict(study: OptimalityStudy) -> str:
    """How far the planners' and the optimum's work are from the hard lower bound, and
    whether the optimum is below every planner (a valid reference)."""
    # The passive motion conserves energy: its bound is zero and its work the
    # interpolant's residual, not a planner's.
    planners = [p for p in PLANNERS if p != JACOBI]
    w = np.array([study.values[p]["work"] for p in planners])
    o = np.array([study.optimum[p]["work"] for p in planners])
    b = np.array([study.energy_bound[p] for p in planners])
    ok = np.isfinite(w) & np.isfinite(b) & np.isfinite(o)
    if not ok.any():
        return "- Mechanical work: no planner has a work optimum to be compared with."
    # The least work's own accuracy (its last smoothing): up to 3e-5 relative here.
    below = int(np.sum(w[ok] < o[ok] * (1 - 1e-4)))
    text = (
        f"- Mechanical work (unsmoothed): every planner is within "
        f"{np.max(w[ok] / b[ok]) - 1:.1%} of the hard lower bound |ΔT + ΔV| "
        "(∫Σ|τᵢq̇ᵢ|dt ≥ |∫τᵀq̇ dt|), and the work optimum within "
        f"{np.max(o[ok] / b[ok]) - 1:.2g} (relative) of it: the least work is known to "
        "that accuracy, and the planners' gap is how much they waste. "
    )
    if below:
        return text + (
            f"The optimum is *not* a valid reference everywhere: {below} of {int(ok.sum())} "
            "planners' work is below it (by more than its own accuracy, 1e-4)."
        )
    return text + (
        f"The optimum is at or below every planner's work ({int(ok.sum())} of "
        f"{int(ok.sum())}, to 1e-4: its own accuracy, set by its last smoothing): the "
        "work rows are true ratios to the least work."
    )


def write_optimality(study: OptimalityStudy, out_md: str, out_csv: str) -> None:

    with open(out_md, "w") as f:
        f.write(optimality_markdown(study))
    with open(out_csv, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["planner", "measure", "duration_s", "value", "optimum", "ratio", "start"])
        for p in PLANNERS:
            for m in OPTIMALITY_COSTS:
                for i, T in enumerate(study.durations):
                    v, o = study.values[p][m][i], study.optimum[p][m][i]
                    cells = (T, v, o, v / o)
                    w.writerow([p, m, *map(csv_cell, cells), study.starts[p][m][i]])


__all__ = ["OptimalityStudy", "optimality_study", "optimality_markdown", "write_optimality"]
