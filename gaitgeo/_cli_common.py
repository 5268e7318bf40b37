"""Pieces shared by the `gaitgeo` subcommands (kept apart so `python -m gaitgeo.cli` works)."""

import math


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


def build_model(name: str, params: dict[str, float]):
    import gaitgeo

    try:
        return gaitgeo.models.get_model(name, **params)
    except ValueError as e:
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
