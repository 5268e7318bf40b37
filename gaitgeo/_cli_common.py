"""Pieces shared by the `gaitgeo` subcommands (kept apart so `python -m gaitgeo.cli` works)."""


class UsageError(Exception):
    """Bad input from the user: reported on stderr with exit status 2."""


def parse_params(items) -> dict[str, float]:
    params = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise UsageError(f"--param expects name=value, got {item!r}.")
        try:
            params[name.strip()] = float(value)
        except ValueError:
            raise UsageError(f"--param {name}: {value!r} is not a number.") from None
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
    if name == "default":
        return gaitgeo.WarmStartShooting(shooting=gaitgeo.Shooting(**kw))
    if name == "shooting":
        return gaitgeo.Shooting(**kw)
    if name == "energy":
        return gaitgeo.EnergyMinimisation(**kw)
    raise UsageError(f"Unknown method {name!r}; valid: {', '.join(METHODS)}.")
