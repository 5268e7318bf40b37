"""Named models for the command line and sweeps: `get_model("swing-leg", m3=3.5)`, and
[`resolve_model`][], which turns any model name a user types (a named model, a
shipped robot, `urdf:PATH`) into a model."""

import os
from collections.abc import Callable
from dataclasses import dataclass

import jax.numpy as jnp

from ._base import GRAVITY
from .chain import SWING_LEG_COM_OFFSETS, SWING_LEG_LENGTHS, SWING_LEG_MASSES, swing_leg
from .lipm import LIPM2D
from .presets import ROBOT_PRESETS, example_robots_dir, robot_preset
from .urdf import from_urdf


@dataclass(frozen=True)
class ModelSpec:
    """A named model: a factory of scalar physical parameters, with their defaults."""

    name: str
    description: str
    defaults: dict[str, float]
    units: dict[str, str]
    build: Callable[..., object]


def _leg(inertia: str):
    def build(l1, l2, l3, g1, g2, g3, m1, m2, m3, gravity):
        def vec(*xs):
            return jnp.stack([jnp.asarray(x, float) for x in xs])

        return swing_leg(
            inertia,
            lengths=vec(l1, l2, l3),
            com_offsets=vec(g1, g2, g3),
            masses=vec(m1, m2, m3),
            gravity=gravity,
        )

    return build


_LEG_DEFAULTS = {
    **{f"l{i + 1}": v for i, v in enumerate(SWING_LEG_LENGTHS)},
    **{f"g{i + 1}": v for i, v in enumerate(SWING_LEG_COM_OFFSETS)},
    **{f"m{i + 1}": v for i, v in enumerate(SWING_LEG_MASSES)},
    "gravity": GRAVITY,
}
_LEG_UNITS = {
    **{f"l{i}": "m" for i in (1, 2, 3)},
    **{f"g{i}": "m" for i in (1, 2, 3)},
    **{f"m{i}": "kg" for i in (1, 2, 3)},
    "gravity": "m/s^2",
}

MODELS: dict[str, ModelSpec] = {
    spec.name: spec
    for spec in [
        ModelSpec(
            "swing-leg",
            "RoboErectus AdultSize swing leg (paper §4), point masses: hip, knee, ankle",
            _LEG_DEFAULTS,
            _LEG_UNITS,
            _leg("point"),
        ),
        ModelSpec(
            "swing-leg-rod",
            "the swing leg with uniform-rod link inertias m l^2 / 12",
            _LEG_DEFAULTS,
            _LEG_UNITS,
            _leg("rod"),
        ),
        ModelSpec(
            "lipm",
            "2-D inverted pendulum (paper §3): theta (rad), h (m)",
            {"mass": 1.0},
            {"mass": "kg"},
            lambda mass: LIPM2D(mass=jnp.asarray(mass, float)),
        ),
    ]
}


def model_spec(name: str) -> ModelSpec:
    """The [`ModelSpec`][] of a named model; `ValueError` listing the valid names."""
    try:
        return MODELS[name]
    except KeyError:
        raise ValueError(
            f"Unknown model {name!r}. Valid models: {', '.join(sorted(MODELS))}."
        ) from None


def get_model(name: str, **params: float):
    """Build a named model, overriding any of its physical parameters.

    `get_model("swing-leg", m3=3.5)`; unknown names or parameters raise `ValueError`
    listing the valid ones.
    """
    spec = model_spec(name)
    unknown = sorted(set(params) - set(spec.defaults))
    if unknown:
        raise ValueError(
            f"Unknown parameter(s) {', '.join(unknown)} for model {name!r}. Valid "
            f"parameters: {', '.join(f'{k} ({spec.units[k]})' for k in spec.defaults)}."
        )
    return spec.build(**{**spec.defaults, **params})


def resolve_model(
    name: str,
    *,
    params: dict[str, float] | None = None,
    joints: list[str] | None = None,
    lock: dict[str, float] | None = None,
):
    """The model a user names: a named model (`swing-leg`, `lipm`, ...: see
    [`MODELS`][]) with `params` overriding its physical parameters; a shipped robot
    (`g1-left-leg`, ...: [`ROBOT_PRESETS`][]), optionally on other `joints`; or
    `urdf:PATH` with `joints` (parents first). `lock` sets a URDF robot's other joints
    (rad or m; default 0).

    Raises `ValueError` saying what does not fit (naming the argument in backticks, which
    the command line replaces by its option): an unknown name or parameter,
    `params` for a URDF robot (its parameters come from the file), `joints` or `lock`
    for a model that is not one, `urdf:PATH` without `joints`; and
    [`URDFError`][] (a `ValueError`) for a file that cannot be read as a tree.
    """
    params, lock = dict(params or {}), dict(lock or {})
    if not (name.startswith("urdf:") or name in ROBOT_PRESETS):
        if joints or lock:
            raise ValueError(
                f"`joints` and `lock` select the joints of a URDF robot; model {name!r} is "
                "not one (use urdf:PATH or a preset)."
            )
        try:
            return get_model(name, **params)
        except ValueError as e:
            raise ValueError(
                f"{e} Robots from URDF: {', '.join(ROBOT_PRESETS)} or urdf:PATH."
            ) from None
    if params:
        raise ValueError(
            f"`params` does not apply to URDF robots (model {name!r}): their parameters "
            "come from the file."
        )
    if name.startswith("urdf:"):
        if not joints:
            raise ValueError(f"model {name}: name the joints to plan for with `joints`.")
        return from_urdf(name[len("urdf:") :], list(joints), lock=lock)
    if joints:
        path = os.path.join(example_robots_dir(), ROBOT_PRESETS[name].path)
        return from_urdf(path, list(joints), lock=lock)
    return robot_preset(name, lock=lock)
