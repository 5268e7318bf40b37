"""What a design study reports: the history CSV, the before/after table of every
effort measure, `best.json`, and the convergence figure."""

import csv
import json
import math
import os

import numpy as np

from .._io import atomic_write, csv_cell, write_csv
from .._motion.measures import MEASURES
from ..paper.plots import design_convergence
from ._optimise import DesignResult, _layout, _names
from ._spec import DesignSpec
from ._walk import WalkStudy


def flat_names(params) -> list[str]:
    """Column names of the flat variables, in the optimiser's (pytree) order."""
    return _names(params, _layout(params))


def write_history(path: str, history: dict, names: list[str]) -> None:
    cols = {
        "iteration": np.arange(len(history["value"]), dtype=float),
        "objective": np.asarray(history["value"], float),
        "projected_gradient": np.asarray(history["projected_gradient"], float),
        "step": np.asarray(history["step"], float),
        "trials": np.asarray(history["trials"], float),
    }
    x = np.asarray(history["x"], float).reshape(len(history["value"]), -1)
    for j, n in enumerate(names):
        cols[n] = x[:, j]
    write_csv(path, cols)


def read_history(path: str) -> dict[str, np.ndarray]:
    """`history.csv` as columns (for tests and notebooks)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.asarray([float(r[k]) for r in rows]) for k in rows[0]} if rows else {}


def before_after(spec: DesignSpec, params0, params, values=None) -> list[dict]:
    """Every effort measure (mean over the scenarios, as the objective) for two designs,
    re-solved with an independent tight-tolerance solver and 401 samples, beside the
    objective as the study computed it (`values`: those two numbers if known, e.g.
    from the optimiser's history; computed otherwise). A walk study's rows are its own
    (`WalkStudy.before_after`: Pinocchio's check of both walks)."""
    if isinstance(spec.study, WalkStudy):
        rows = spec.study.before_after(spec.measure, params0, params)
        return rows + [_as_optimised(spec, params0, params, values)]
    tight = spec.objective(tight=True)
    rows = []
    ev0, ev1 = tight.evaluate(params0), tight.evaluate(params)
    for name, (unit, desc) in MEASURES.items():
        a = float(np.mean(np.asarray(ev0.measures[name])))
        b = float(np.mean(np.asarray(ev1.measures[name])))
        rows.append(
            {
                "measure": name,
                "unit": unit,
                "initial": a,
                "optimised": b,
                "ratio": b / a if a != 0 else math.nan,
                "description": desc,
            }
        )
    rows.append(
        {
            "measure": "objective (tight re-solve)",
            "unit": "",
            "initial": float(ev0.value),
            "optimised": float(ev1.value),
            "ratio": float(ev1.value) / float(ev0.value),
            "description": "the study's objective, re-solved at tight tolerance",
        }
    )
    rows.append(_as_optimised(spec, params0, params, values))
    rows.append(
        {
            "measure": "all scenarios solved",
            "unit": "",
            "initial": float(np.all(ev0.success)),
            "optimised": float(np.all(ev1.success)),
            "ratio": math.nan,
            "description": "1 if every scenario's tight re-solve succeeded",
        }
    )
    return rows


def _as_optimised(spec: DesignSpec, params0, params, values) -> dict:
    """The objective of both designs as the study computed it (`values`, or evaluated)."""
    if values is None:
        study_obj = spec.objective()
        values = (study_obj(params0), study_obj(params))
    v0, v1 = float(values[0]), float(values[1])
    return {
        "measure": "objective (as optimised)",
        "unit": "",
        "initial": v0,
        "optimised": v1,
        "ratio": v1 / v0,
        "description": "the objective with the study's own solver",
    }


def write_report(out, spec, result: DesignResult, table, names):
    best = {
        "study": spec.study_name,
        "converged": result.converged,
        "message": result.message,
        "iterations": result.iterations,
        "objective": result.value,
        "projected_gradient": result.projected_gradient,
        "params": {k: np.asarray(v).tolist() for k, v in result.params.items()},
        "start": {k: np.asarray(v).tolist() for k, v in spec.params0.items()},
        "grad": {k: np.asarray(v).tolist() for k, v in result.grad.items()},
        "units": {k: spec.units.get(k, "") for k in result.params},
    }
    atomic_write(
        os.path.join(out, "best.json"),
        lambda tmp: open(tmp, "w").write(json.dumps(best, indent=2) + "\n"),
    )
    cols = ("measure", "unit", "initial", "optimised", "ratio")

    def write_table_csv(tmp):
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for r in table:
                w.writerow([csv_cell(r[c]) for c in cols])

    atomic_write(os.path.join(out, "before_after.csv"), write_table_csv)
    atomic_write(
        os.path.join(out, "before_after.md"),
        lambda tmp: open(tmp, "w").write(before_after_markdown(spec, result, table)),
    )

    try:
        design_convergence(os.path.join(out, "convergence.png"), result.history)
    except ImportError:  # pragma: no cover - matplotlib is optional
        pass


def before_after_markdown(spec, result: DesignResult, table) -> str:
    lines = [
        f"# Design study: {spec.study_name}",
        "",
        f"{'Converged' if result.converged else 'Not converged'} after {result.iterations} "
        f"steps ({result.message}).",
        "",
        "| variable | start | optimised | unit |",
        "|---|---|---|---|",
    ]
    for k, v in result.params.items():
        lines.append(f"| {k} | {_fmt(spec.params0[k])} | {_fmt(v)} | {spec.units.get(k, '')} |")
    lines += [
        "",
        (
            "The steady steps' effort per metre, and both walks checked by Pinocchio's "
            "full dynamics:"
            if isinstance(spec.study, WalkStudy)
            else "Effort measures, mean over the scenarios, re-solved with an independent "
            "tight-tolerance solver (adaptive diffrax shooting, tol 1e-10, 401 samples):"
        ),
        "",
        "| measure | unit | initial | optimised | optimised / initial |",
        "|---|---|---|---|---|",
    ]
    for r in table:
        ratio = "" if math.isnan(r["ratio"]) else f"{r['ratio']:.4f}"
        a, b = f"{r['initial']:.6g}", f"{r['optimised']:.6g}"
        lines.append(f"| {r['measure']} | {r['unit']} | {a} | {b} | {ratio} |")
    return "\n".join(lines) + "\n"


def _fmt(x) -> str:
    x = np.asarray(x)
    if x.ndim == 0:
        return f"{float(x):.6g}"
    return "[" + ", ".join(f"{float(v):.4g}" for v in x.ravel()) + "]"
