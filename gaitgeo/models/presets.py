"""The robots `example-robot-data` ships, as named sub-chains: `robot_preset(name)`."""

import os
from typing import NamedTuple

from .floating import floating_base_from_urdf
from .urdf import from_urdf


class RobotPreset(NamedTuple):
    """A named sub-chain of a shipped robot: its URDF (under `example-robot-data`'s
    `robots/` folder), the joints, the foot frame for poses (`None`: several feet), and
    the foot's sole as `(length, width, x, y, z)` (m) in that frame (a rectangle centred
    at `(x, y)`, at height `z`: the corners a `Clearance` keeps above the ground;
    `None` where the foot is a point), and a bent leg (joint values, knee forward)
    that foot-pose inverse kinematics starts from (`None`: the middle of the joints'
    ranges). From a straight leg, whose knee is singular, a flat-foot pose is not
    reached (G1) or reached on a twisted branch."""

    path: str
    joints: tuple[str, ...]
    foot: str | None
    sole: tuple[float, float, float, float, float] | None = None
    bent: tuple[float, ...] | None = None


_G1 = "g1_description/urdf/g1_29dof_rev_1_0.urdf"
_TALOS = "talos_data/robots/talos_reduced.urdf"
_G1_LEG = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
#: Bent legs, knee forward, in each preset's joint order (Talos: hip yaw, roll, pitch,
#: knee, ankle pitch, roll; G1: hip pitch, roll, yaw, knee, ankle pitch, roll).
TALOS_BENT_LEG = (0.0, 0.0, -0.35, 0.7, -0.35, 0.0)
G1_BENT_LEG = (-0.35, 0.0, 0.0, 0.7, -0.35, 0.0)

#: Named sub-chains of the humanoids, bipeds and quadrupeds that `example-robot-data`
#: ships: `{name: RobotPreset(path, joints, foot)}`.
ROBOT_PRESETS = {
    "talos-left-leg": RobotPreset(
        _TALOS,
        tuple(f"leg_left_{i}_joint" for i in range(1, 7)),
        "left_sole_link",
        # TSID's and Crocoddyl's Talos contact: 0.10 m ahead of the sole frame, 0.11 behind,
        # 0.069 to each side, in the sole's plane.
        (0.21, 0.138, -0.005, 0.0, 0.0),
        TALOS_BENT_LEG,
    ),
    "g1-left-leg": RobotPreset(
        _G1,
        tuple(f"left_{j}_joint" for j in _G1_LEG),
        "left_ankle_roll_link",
        # Assumed (the URDF's collision spheres are not read): a 0.20 x 0.08 m sole 3 cm
        # below the ankle-roll frame, 3 cm ahead of it.
        (0.20, 0.08, 0.03, 0.0, -0.03),
        G1_BENT_LEG,
    ),
    "g1-legs": RobotPreset(
        _G1, tuple(f"{side}_{j}_joint" for side in ("left", "right") for j in _G1_LEG), None
    ),
    "talos-legs": RobotPreset(
        _TALOS,
        tuple(f"leg_{side}_{i}_joint" for side in ("left", "right") for i in range(1, 7)),
        None,
    ),
    "bolt-legs": RobotPreset(
        "bolt_description/robots/bolt.urdf",
        ("FL_HAA", "FL_HFE", "FL_KFE", "FR_HAA", "FR_HFE", "FR_KFE"),
        None,
    ),
    "solo12-front-left-leg": RobotPreset(
        "solo_description/robots/solo12.urdf", ("FL_HAA", "FL_HFE", "FL_KFE"), "FL_FOOT"
    ),
}


def _two_stage(rotor_inertias, stage_ratios) -> tuple[float, float]:
    """`(J_m, N)` of a two-stage planetary gearbox referred to one motor-side rotor inertia.

    The reflected inertia `J₀ (N₁N₂)² + J₁ N₂² + J₂` (rotor, first and second stage
    carriers: mjlab's `reflected_inertia_from_two_stage_planetary`) divided by `N²`,
    `N = N₁ N₂`, so that `N² J_m` is the same at the robot's own ratio.
    """
    j0, j1, j2 = rotor_inertias
    n1, n2 = stage_ratios
    n = n1 * n2
    return (j0 * n**2 + j1 * n2**2 + j2) / n**2, n


#: Unitree's G1 joint motors (rotor inertias in kg m² and stage ratios, as mjlab's G1
#: constants give them) as `(J_m, N)`: the motor-side rotor inertia and the gear ratio.
#: The reflected inertias `N² J_m` are 0.0102, 0.0251 and 0.0036 kg m², the
#: armatures of MuJoCo Menagerie's G1 model.
G1_MOTORS = {
    "7520-14": _two_stage((0.489e-4, 0.098e-4, 0.533e-4), (4.5, 1 + 48 / 22)),
    "7520-22": _two_stage((0.489e-4, 0.109e-4, 0.738e-4), (4.5, 5.0)),
    "5020": _two_stage((0.139e-4, 0.017e-4, 0.169e-4), (1 + 46 / 18, 1 + 56 / 16)),
}

#: The G1 leg's motor per joint (hip pitch, roll, yaw, knee, ankle pitch, roll). Each
#: ankle joint is modelled as driven by one 5020 (the robot drives its ankle through
#: a parallel linkage from two).
G1_LEG_MOTORS = ("7520-14", "7520-22", "7520-14", "7520-22", "5020", "5020")


def example_robots_dir() -> str:
    """The `robots/` folder of the installed `example-robot-data` package."""
    from importlib import metadata

    try:
        files = metadata.files("example-robot-data") or []
    except metadata.PackageNotFoundError:
        raise ImportError(
            "The shipped robots come from the `example-robot-data` package: pip install "
            "'gaitgeo[urdf]' (or example-robot-data)."
        ) from None
    for f in files:
        parts = str(f).replace("\\", "/").split("/")
        if "example-robot-data" in parts and "robots" in parts:
            k = parts.index("robots")
            return str(f.locate()).split("/".join(parts[k + 1 :]))[0].rstrip("/")
    raise ImportError("example-robot-data is installed but its robots/ folder was not found.")


def robot_preset(name: str, *, floating_base: bool = False, **kwargs):
    """A named sub-chain of a shipped robot (`ROBOT_PRESETS`): `robot_preset("g1-left-leg")`,
    a [`URDFModel`][gaitgeo.models.URDFModel] with its root link fixed; with
    `floating_base=True` (`robot_preset("g1-legs", floating_base=True)`), a
    [`FloatingBaseModel`][gaitgeo.models.FloatingBaseModel]: the same joints on a
    free-flying root link, with everything locked merged into it."""
    if name not in ROBOT_PRESETS:
        raise ValueError(f"Unknown robot preset {name!r}; valid: {', '.join(ROBOT_PRESETS)}.")
    preset = ROBOT_PRESETS[name]
    path = os.path.join(example_robots_dir(), preset.path)
    if floating_base:
        return floating_base_from_urdf(path, preset.joints, **kwargs)
    return from_urdf(path, preset.joints, **kwargs)
