"""`run_spec`: a design study from its spec to its report, resumable."""

import os

import numpy as np

from ._optimise import optimise
from ._report import before_after, flat_names, write_history, write_report
from ._spec import DesignSpec


def run_spec(spec: DesignSpec, out: str, *, resume: bool = False, progress: bool = True):
    """Run a spec into the folder `out`.

    Writes `history.csv` after every step (and a checkpoint, so that `resume=True`
    continues a killed run from its last completed step), then, when the optimiser
    stops: `best.json`, `before_after.md` and `.csv` (every effort measure of the
    initial and the optimised design, re-solved at tight tolerance) and
    `convergence.png` (if matplotlib is installed). Returns the
    [`DesignResult`][] and the before/after table.
    """
    os.makedirs(out, exist_ok=True)
    checkpoint = os.path.join(out, "checkpoint.npz")
    history_csv = os.path.join(out, "history.csv")
    names = flat_names(spec.params0)
    objective = spec.objective()

    def on_step(k, row):
        hist["value"].append(row["value"])
        for key in ("projected_gradient", "step", "trials", "x"):
            hist[key].append(row[key])
        write_history(history_csv, hist, names)

    hist = {"value": [], "projected_gradient": [], "step": [], "trials": [], "x": []}
    if resume and os.path.exists(checkpoint):
        with np.load(checkpoint) as f:
            for key in hist:
                hist[key] = list(f[f"history_{key}"])
    result = optimise(
        objective,
        spec.params0,
        optimiser=spec.optimiser(),
        lower=spec.lower or None,
        upper=spec.upper or None,
        fixed_sum=spec.fixed_sum,
        steps=spec.steps,
        tol=spec.tol,
        line_search=spec.line_search,
        progress=progress,
        checkpoint=checkpoint,
        resume=resume,
        callback=on_step,
    )
    write_history(history_csv, result.history, names)
    table = before_after(
        spec, spec.params0, result.params, values=(result.history["value"][0], result.value)
    )
    write_report(out, spec, result, table, names)
    return result, table
