"""`gaitgeo plan`'s constraint options: a swing foot's clearance above the ground
(`--clearance`, `--margin`, `--ground`, `--sole`) and obstacles its sole keeps clear of
(`--obstacle box:...`), turned into `gaitgeo.Clearance`, `gaitgeo.Avoid` and the
model's `gaitgeo.JointLimits`, with every malformed or impossible item named."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import gaitgeo

from .._constraints.base import constraint_values
from .._constraints.clearance import _world_points
from .common import UsageError, parse_number

#: `--obstacle KIND:values`: the values each kind takes, and how they build it.
OBSTACLE_FORMS = {
    "box": ("x,y,z,sx,sy,sz (centre and full sizes, m)", 6),
    "sphere": ("x,y,z,r (centre and radius, m)", 4),
    "capsule": ("x1,y1,z1,x2,y2,z2,r (axis ends and radius, m)", 7),
}


def add_constraint_options(parser) -> None:
    group = parser.add_argument_group(
        "constraints (URDF robots: the --foot link's sole kept above the ground and clear "
        "of obstacles, the joint limits kept)"
    )
    group.add_argument(
        "--clearance",
        type=float,
        metavar="H",
        help="the sole at least H m above the ground at mid-swing (a bump profile "
        "4s(1-s) H; 0.05-0.10 is typical of humanoids)",
    )
    group.add_argument(
        "--margin",
        type=float,
        default=0.0,
        metavar="M",
        help="the sole at least M m above the ground all along (default 0; the key states "
        "must keep it)",
    )
    group.add_argument(
        "--ground",
        type=float,
        metavar="Z",
        help="the floor's height in the base frame (m; default: the sole's lowest point "
        "over the two key states, which stand on it)",
    )
    group.add_argument(
        "--sole",
        metavar="L,W[,X,Y,Z]",
        help="the sole as a rectangle in the foot frame: length, width, centre x, y and "
        "height z (m; default: the preset's sole, or the foot frame's origin)",
    )
    group.add_argument(
        "--obstacle",
        action="append",
        metavar="KIND:VALUES",
        help="an obstacle the sole keeps clear of (repeatable): "
        + "; ".join(f"{k}:{v}" for k, (v, _) in OBSTACLE_FORMS.items()),
    )


def constraint_options_given(args) -> bool:
    """Whether any of `--clearance`, `--obstacle`, `--sole` is given."""
    return args.clearance is not None or bool(args.obstacle) or args.sole is not None


def wants_constraints(args, model) -> bool:
    """Whether the constraint options are given; a UsageError if they are, for a model
    without named frames."""
    if not constraint_options_given(args):
        return False
    if not isinstance(model, gaitgeo.models.URDFModel):
        raise UsageError(
            f"--clearance/--obstacle/--sole need a URDF robot's frames; model {args.model!r} "
            "has none."
        )
    return True


def parse_obstacle(text: str, index: int, ground: float):
    """One `--obstacle` item as a gaitgeo obstacle (a box that reaches the ground
    standing on it: `Box.on_ground`)."""
    where = f"--obstacle {index + 1} ({text!r})"
    kind, sep, values = text.partition(":")
    kind = kind.strip().lower()
    if not sep or kind not in OBSTACLE_FORMS:
        forms = "; ".join(f"{k}:{v}" for k, (v, _) in OBSTACLE_FORMS.items())
        raise UsageError(f"{where}: expected KIND:VALUES, one of {forms}.")
    parts = [p.strip() for p in values.split(",") if p.strip()]
    form, count = OBSTACLE_FORMS[kind]
    if len(parts) != count:
        raise UsageError(f"{where}: a {kind} takes {count} values, {form}; got {len(parts)}.")
    v = [parse_number(p, where) for p in parts]
    if kind == "box":
        if min(v[3:]) <= 0:
            raise UsageError(f"{where}: a box's sizes must be positive.")
        top = v[2] + 0.5 * v[5]
        if v[2] - 0.5 * v[5] <= ground + 1e-3 < top:  # standing on the floor
            return gaitgeo.Box.on_ground(v[0], v[1], (v[3], v[4], top - ground), ground)
        return gaitgeo.Box(v[:3], [0.5 * x for x in v[3:]])
    if v[-1] <= 0:
        raise UsageError(f"{where}: a {kind}'s radius must be positive.")
    if kind == "sphere":
        return gaitgeo.Sphere(v[:3], v[3])
    return gaitgeo.Capsule(v[:3], v[3:6], v[6])


def sole_size(text: str | None, preset) -> tuple | None:
    """The sole's `(length, width, x, y, z)` in the foot frame (m), from `--sole` or the
    preset; None for neither (the foot frame's origin stands for the foot)."""
    if text is None:
        return None if preset is None or preset.sole is None else tuple(preset.sole)
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if len(parts) not in (2, 5):
        raise UsageError(f"--sole: expected L,W or L,W,X,Y,Z (m), got {text!r}.")
    v = [parse_number(p, "--sole") for p in parts]
    if min(v[:2]) <= 0:
        raise UsageError(f"--sole: the length and width must be positive, got {text!r}.")
    return tuple(v)


class PlanConstraints(NamedTuple):
    """What the constraint options build: the constraints the solver keeps, and the
    ones the plan is checked on (the sole's exact edges in place of the points along
    them, at the user's margin)."""

    constraints: list
    checked: list

    def method(self, nodes: int = 33, obstacles: bool = False):
        """The constrained solver of these constraints: over obstacles a continuation
        in which they rise from the floor (`RISE` stages)."""
        return gaitgeo.ConstrainedEnergy(
            self.constraints, nodes=nodes, **({"rise": RISE} if obstacles else {})
        )


#: Most distance (m) between the points along the sole's outline that the solver keeps
#: out of obstacles (`sole_outline`): an obstacle narrower than this could pass
#: between them.
OUTLINE_SPACING = 0.02
#: What (m) the outline's points keep beyond `--margin`, so that the exact edges
#: between them keep it (a Talos sole's edge dipped 0.17 mm between points 3.5 cm apart).
OUTLINE_SAG = 1e-3


#: Stages of the continuation over obstacles (`ConstrainedEnergy(rise=...)`): a Talos
#: sole over a 10 cm box took 919 Newton iterations in 4 stages, 4,647 without.
RISE = 4


def _state_name(which: str, row: int, rows: int) -> str:
    return f"the {which} state" if rows == 1 else f"row {row}'s {which} state"


def build_constraints(args, model, frame: str, preset, qa, qb) -> PlanConstraints:
    """The constraints the options ask for, checked against the key states (each one
    they break is named: a UsageError, exit status 2). `qa`, `qb` are one pair `(n,)`
    (`gaitgeo plan`) or rows of pairs `(B, n)` (`gaitgeo sweep`); the default ground is
    the sole's lowest point over all of them."""
    qa, qb = jnp.atleast_2d(jnp.asarray(qa)), jnp.atleast_2d(jnp.asarray(qb))
    rows = qa.shape[0]
    states = [(w, i, q) for i in range(rows) for w, q in (("start", qa[i]), ("end", qb[i]))]
    sole = sole_size(args.sole, preset)
    # The corners keep a flat foot above the ground; its outline keeps it out of an
    # obstacle narrower than the sole, which could pass between the corners: points
    # along it for the solver, its edges for the check.
    points = jnp.zeros((1, 3)) if sole is None else gaitgeo.sole_corners(*sole)
    outline = points if sole is None else gaitgeo.sole_outline(*sole, spacing=OUTLINE_SPACING)
    sag = 0.0 if sole is None else OUTLINE_SAG
    edges = points if sole is None else gaitgeo.sole_edges(*sole)
    ends = jnp.concatenate([qa, qb])
    heights = jax.vmap(lambda q: _world_points(model, frame, points, q)[:, 2])(ends)
    ground = float(jnp.min(heights)) if args.ground is None else args.ground
    clearance = gaitgeo.Clearance(
        model,
        frame,
        points,
        ground=ground,
        margin=args.margin,
        height=0.0 if args.clearance is None else args.clearance,
    )
    constraints, checked = [clearance], [clearance]
    low = float(jnp.min(heights)) - ground - args.margin
    if low < -1e-6:
        raise UsageError(
            f"--ground/--margin: a key state's sole is {-low:.4g} m below the ground plus the "
            f"margin (ground {ground:.4g} m in the base frame)."
        )
    for i, text in enumerate(args.obstacle or []):
        obstacle = parse_obstacle(text, i, ground)
        avoid = gaitgeo.Avoid(model, [obstacle], [(frame, outline, 0.0)], margin=args.margin + sag)
        check = gaitgeo.Avoid(model, [obstacle], [(frame, edges, 0.0)], margin=args.margin)
        inside = sample_margins([check], ends, jnp.zeros(ends.shape[0]))
        if inside.min() < 0:
            k = int(np.argmin(inside))
            which, row = ("start", k) if k < rows else ("end", k - rows)
            raise UsageError(
                f"--obstacle {i + 1} ({text!r}): {_state_name(which, row, rows)}'s sole is "
                f"inside it ({-inside[k]:.4g} m deep, margin included)."
            )
        constraints.append(avoid)
        checked.append(check)
    if model.position_limits is not None:
        limits = gaitgeo.JointLimits(model)
        for which, row, q in states:
            out = np.flatnonzero(np.asarray(limits(q, jnp.zeros(()))) < 0) % q.shape[0]
            if out.size:
                joints = ", ".join(model.joint_names[j] for j in sorted(set(out)))
                raise UsageError(
                    f"{_state_name(which, row, rows)} is outside the joint limits of {joints}."
                )
        constraints.append(limits)
        checked.append(limits)
    return PlanConstraints(constraints, checked)


def sample_margins(constraints, q, s):
    """The least margin (m or rad) of the constraints at each sample `q` `(S, n)`, `s`."""
    return np.asarray(jax.vmap(lambda x, t: jnp.min(constraint_values(constraints, x, t)))(q, s))
