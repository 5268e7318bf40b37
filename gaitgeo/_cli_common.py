"""Pieces shared by the `gaitgeo` subcommands (kept apart so `python -m gaitgeo.cli` works)."""

import math
import os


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
    from gaitgeo.models import MODELS, ROBOT_PRESETS

    return (
        f"{', '.join(MODELS)}; the shipped robots {', '.join(ROBOT_PRESETS)}; or urdf:PATH "
        "with --joints"
    )


def build_model(name: str, params: dict[str, float], joints=None, lock=None):
    """A model from the command line: a named model (`swing-leg`, `lipm`, ...) with
    `--param` overrides, a shipped robot preset (`g1-left-leg`, ...), or `urdf:PATH`
    with `--joints a,b,c` and `--lock name=value,...`."""
    import gaitgeo

    presets = gaitgeo.models.ROBOT_PRESETS
    urdf = name.startswith("urdf:") or name in presets
    if not urdf:
        if joints or lock:
            raise UsageError(
                f"--joints and --lock select the joints of a URDF robot; model {name!r} is "
                "not one (use --model urdf:PATH or a preset)."
            )
        try:
            return gaitgeo.models.get_model(name, **params)
        except ValueError as e:
            raise UsageError(f"{e} Robots from URDF: {', '.join(presets)} or urdf:PATH.") from None
    if params:
        raise UsageError(
            f"--param does not apply to URDF robots (model {name!r}): their parameters come "
            "from the file."
        )
    joint_list = [j.strip() for j in (joints or "").split(",") if j.strip()] or None
    lock_values = parse_lock(lock)
    try:
        if name.startswith("urdf:"):
            path = name[len("urdf:") :]
            if not joint_list:
                raise UsageError(
                    f"--model {name}: name the joints to plan for with --joints a,b,c."
                )
            return gaitgeo.models.from_urdf(path, joint_list, lock=lock_values)
        if joint_list:
            path = os.path.join(gaitgeo.models.example_robots_dir(), presets[name].path)
            return gaitgeo.models.from_urdf(path, joint_list, lock=lock_values)
        return gaitgeo.models.robot_preset(name, lock=lock_values)
    except (gaitgeo.models.URDFError, ImportError) as e:
        raise UsageError(str(e)) from None


METHODS = ("default", "shooting", "energy")


def make_method(name: str, nodes: int | None = None):
    import gaitgeo

    kw = {} if nodes is None else {"nodes": nodes}
    builders = {
        "default": lambda: gaitgeo.WarmStartShooting(shooting=gaitgeo.Shooting(**kw)),
        "shooting": lambda: gaitgeo.Shooting(**kw),
        "energy": lambda: gaitgeo.EnergyMinimisation(**kw),
    }
    if name not in builders:
        raise UsageError(f"Unknown method {name!r}; valid: {', '.join(METHODS)}.")
    try:
        return builders[name]()
    except ValueError as e:  # e.g. an even --nodes for the energy method's estimate
        raise UsageError(str(e)) from None
