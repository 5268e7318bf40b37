"""Pieces shared by the `gaitgeo` subcommands: parsing numbers and options, and building
the model and the method they name."""

import math

import numpy as np

from .._solution import RESULTS
from .._solver import EnergyMinimisation, Shooting, WarmStartShooting
from ..models import MODELS, ROBOT_PRESETS, resolve_model


class UsageError(Exception):
    """Bad input from the user: reported on stderr with exit status 2."""


def parse_number(text, where):
    """A finite float from a command-line or file value; `where` names its place."""
    try:
        x = float(text)
    except ValueError:
        raise UsageError(f"{where}: {text!r} is not a number.") from None
    if not math.isfinite(x):
        raise UsageError(f"{where}: {text!r} is not a finite number.")
    return x


def parse_grid(items):
    """`--param` values: `{name: [values]}`."""
    grid = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UsageError(f"--param expects NAME=VALUE[,VALUE...], got {item!r}.")
        vals = []
        for v in value.split(","):
            vals.append(parse_number(v.strip(), f"--param {name}"))
        if name in grid:
            raise UsageError(f"--param {name} given twice.")
        grid[name] = vals
    return grid


def parse_params(items) -> dict[str, float]:
    """`--param NAME=VALUE` options of a single solve: one value each."""
    params = {}
    for name, values in parse_grid(items).items():
        if len(values) != 1:
            raise UsageError(f"--param {name}: one value expected here, got {len(values)}.")
        params[name] = values[0]
    return params


def parse_lock(text) -> dict[str, float]:
    """`--lock name=value,name=value` (rad or m) for the unselected joints of a URDF."""
    out = {}
    for item in (text or "").split(","):
        if not item.strip():
            continue
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UsageError(f"--lock expects NAME=VALUE[,NAME=VALUE...], got {item!r}.")
        if name in out:
            raise UsageError(f"--lock {name} given twice.")
        out[name] = parse_number(value.strip(), f"--lock {name}")
    return out


def add_urdf_options(parser) -> None:
    """`--joints` and `--lock`, for `--model urdf:PATH` and the robot presets."""
    parser.add_argument(
        "--joints",
        help="URDF robots: the joints to plan for, comma-separated, parents first (default "
        "for a preset: its joints)",
    )
    parser.add_argument(
        "--lock",
        help="URDF robots: values of other joints, NAME=VALUE,... (rad or m; default 0)",
    )


def model_choices() -> str:
    """The `--model` values, for help texts."""

    return (
        f"{', '.join(MODELS)}; the shipped robots {', '.join(ROBOT_PRESETS)}; or urdf:PATH "
        "with --joints"
    )


def build_model(name: str, params: dict[str, float], joints=None, lock=None):
    """A model from the command line ([`gaitgeo.models.resolve_model`][]): `--model`,
    `--param` overrides, `--joints a,b,c` and `--lock name=value,...`."""
    joint_list = [j.strip() for j in (joints or "").split(",") if j.strip()] or None
    try:
        return resolve_model(name, params=params, joints=joint_list, lock=parse_lock(lock))
    except (ValueError, ImportError) as e:  # URDFError is a ValueError
        message = str(e)
        for argument, option in _OPTIONS.items():
            message = message.replace(argument, option)
        raise UsageError(message) from None


#: `resolve_model`'s arguments, as its messages name them, and their options.
_OPTIONS = {"`params`": "--param", "`joints`": "--joints", "`lock`": "--lock"}


METHODS = ("default", "shooting", "energy")


def make_method(name: str, nodes: int | None = None):
    kw = {} if nodes is None else {"nodes": nodes}
    builders = {
        "default": lambda: WarmStartShooting(shooting=Shooting(**kw)),
        "shooting": lambda: Shooting(**kw),
        "energy": lambda: EnergyMinimisation(**kw),
    }
    if name not in builders:
        raise UsageError(f"Unknown method {name!r}; valid: {', '.join(METHODS)}.")
    try:
        return builders[name]()
    except ValueError as e:  # e.g. an even --nodes for the energy method's estimate
        raise UsageError(str(e)) from None


def print_geodesic(geo) -> None:
    """A geodesic's initial velocity, length, energy, endpoint error, iterations, status."""
    status = "success" if bool(geo.success) else RESULTS[geo.result]
    print(f"  v0 = dq/ds(0) {np.array2string(np.asarray(geo.v0), precision=10)}")
    print(f"  length L      {float(geo.length):.10f}")
    print(f"  energy E      {float(geo.energy):.10f}   (E = L^2 on a geodesic)")
    print(f"  endpoint err  {float(geo.endpoint_error):.2e}")
    print(f"  iterations    {int(geo.iterations)}")
    print(f"  status        {status}")
