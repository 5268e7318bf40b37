"""The client side of benchmarks/crocoddyl_reference.py, which runs in Crocoddyl's own
environment (`make crocoddyl-env`): a chain and its problems sent as JSON to that
interpreter, its results read back."""

import json
import subprocess
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).parent / "crocoddyl_reference.py"
CHAIN_FIELDS = ("lengths", "com_offsets", "masses", "inertias")


def crocoddyl_solves(python: str, chain, intervals: int, problems) -> list[dict]:
    """Crocoddyl's solve of each `(qa, qb, T)` rest to rest for a gaitgeo planar chain
    (`chain`: its parameters), with `intervals` RK4 intervals; one dict per problem
    (cost, convergence, re-simulated end error, seconds, states at the knots)."""
    request = {
        "chain": {k: np.asarray(getattr(chain, k)).tolist() for k in CHAIN_FIELDS}
        | {"gravity": float(chain.gravity)},
        "intervals": int(intervals),
        "problems": [
            [np.asarray(a).tolist(), np.asarray(b).tolist(), float(t)] for a, b, t in problems
        ],
    }
    run = subprocess.run(
        [python, str(SCRIPT)], input=json.dumps(request), capture_output=True, text=True
    )
    if run.returncode != 0:
        raise RuntimeError(f"{SCRIPT.name} failed in {python}:\n{run.stderr}")
    return json.loads(run.stdout)
