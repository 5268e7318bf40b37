"""A sampled motion as named columns (name, unit, values), and its CSV file."""

import numpy as np

from .._io import write_csv
from .measures import Effort


def trajectory_columns(joint_names, joint_units, samples, effort: Effort | None = None):
    """Columns (name, unit, values) of a sampled trajectory, for CSV and NPZ files."""
    cols = [("t", "s", np.asarray(samples.t))]
    for key, suffix, per in (("q", "", ""), ("qd", "_vel", "/s"), ("qdd", "_acc", "/s^2")):
        arr = np.asarray(getattr(samples, key))
        for j, (name, unit) in enumerate(zip(joint_names, joint_units)):
            cols.append((f"{name}{suffix}", f"{unit}{per}", arr[:, j]))
    if effort is not None:
        for key, unit in (("torque", "N m"), ("torque_inertial", "N m"), ("current", "A")):
            arr = np.asarray(getattr(effort, key))
            for j, name in enumerate(joint_names):
                cols.append((f"{name}_{key}", unit, arr[:, j]))
        cols.append(("kinetic_energy", "J", np.asarray(effort.kinetic_energy)))
    return cols


def write_columns_csv(path: str, cols) -> None:
    """CSV with a header row `name [unit]` and full-precision values."""
    write_csv(path, {f"{n} [{u}]" if u else n: np.asarray(v, dtype=float) for n, u, v in cols})
