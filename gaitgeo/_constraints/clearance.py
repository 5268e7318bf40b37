"""Task-space constraints of a robot's links: a swing foot's clearance above the
ground (`Clearance`), and points of its links kept out of obstacles (`Avoid`)."""

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp

from .._custom_types import Array, Config, Scalar
from .base import AbstractConstraint
from .obstacles import AbstractObstacle, HeightField

PROFILES = ("bump", "flat")


def _kinematic_model(model, where: str):
    """The model whose `frame_pose` places the points (a URDF model, possibly inside
    the motors attached to it)."""
    inner = getattr(model, "model", model)
    if not hasattr(inner, "frame_pose"):
        raise TypeError(
            f"{where} needs a model with named frames (a URDF model: gaitgeo.models.from_urdf "
            f"or robot_preset); got {type(model).__name__}."
        )
    return inner


def _points(points, where: str, dtype) -> Array:
    pts = jnp.zeros((1, 3), dtype) if points is None else jnp.asarray(points, dtype)
    pts = pts[None] if pts.ndim == 1 else pts
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 1:
        raise ValueError(f"{where}: points must be (k, 3) in the frame (m); got {pts.shape}.")
    return pts


def _geometry(geometry, where: str, dtype) -> Array:
    """A link's points `(k, 3)` or segments `(k, 2, 3)` (m, in its frame)."""
    if geometry is None:
        return jnp.zeros((1, 3), dtype)
    g = jnp.asarray(geometry, dtype)
    if g.ndim == 3:
        if g.shape[1:] != (2, 3) or g.shape[0] < 1:
            raise ValueError(
                f"{where}: segments must be (k, 2, 3) in the frame (m); got {g.shape}."
            )
        return g
    return _points(g, where, dtype)


def _world_points(model, frame: str, points: Array, q: Config) -> Array:
    """`points` (..., 3) of `frame` in the base frame at `q`."""
    rot, pos = model.frame_pose(q, frame)
    return pos + points @ rot.T


def sole_corners(length: float, width: float, x: float = 0.0, y: float = 0.0, z: float = 0.0):
    """The four corners (m) of a `length × width` sole centred at `(x, y)` in its frame,
    at height `z`: the `points` of a [`Clearance`][] for a flat foot."""
    a, b = 0.5 * length, 0.5 * width
    return jnp.asarray([[x + a, y + b, z], [x + a, y - b, z], [x - a, y + b, z], [x - a, y - b, z]])


class Clearance(AbstractConstraint):
    """The swing foot's clearance: its points stay at least `margin` above the ground
    everywhere, and `height` above it at mid-swing.

    **Arguments:**

    - `model`: a URDF model (or one with motors attached), `frame`: the foot's frame
        (a sole link), `points`: points fixed in that frame (m, `(k, 3)`; default its
        origin; [`sole_corners`][] for a flat foot's four corners).
    - `ground`: the ground, as a height (m, in the model's base frame: a flat floor
        `z = ground`) or any obstacle whose signed distance is the clearance (a
        [`HeightField`][] for uneven ground: TOWR's `z ≥ terrain`).
    - `margin` (m): the clearance kept along the whole swing, the key states
        included (they must satisfy it).
    - `height` (m) and `profile`: the least clearance at `s` is
        `margin + height · p(s)`: `"bump"` is `p(s) = 4 s (1 − s)` (`height` at
        mid-swing, 0 at the ends: a minimum-height arc), `"flat"` is 0; an array of
        `m >= 2` values is a piecewise-linear `p` at equally spaced `s` (a user's own
        profile, differentiable).

    Margins are one per point, in m.
    """

    model: object
    frame: str = eqx.field(static=True)
    points: Array
    ground: object
    margin: Array
    height: Array
    profile: Array | None
    profile_name: str = eqx.field(static=True)

    def __init__(
        self, model, frame: str, points=None, *, ground=0.0, margin=0.0, height=0.0, profile="bump"
    ):
        inner = _kinematic_model(model, "Clearance")
        inner._frame_index(frame)  # a clear error for an unknown frame
        f = inner.masses.dtype
        self.model = inner
        self.frame = frame
        self.points = _points(points, "Clearance", f)
        if isinstance(ground, AbstractObstacle):
            self.ground = ground
        else:
            g = jnp.asarray(ground, f)
            if g.ndim != 0:
                raise ValueError(
                    "Clearance: `ground` must be a height (m) or an obstacle (a HeightField "
                    f"for uneven ground); got shape {g.shape}."
                )
            self.ground = HeightField(jnp.full((2, 2), g), origin=(0.0, 0.0), spacing=(1.0, 1.0))
        self.margin = jnp.asarray(margin, f)
        self.height = jnp.asarray(height, f)
        if isinstance(profile, str):
            if profile not in PROFILES:
                raise ValueError(
                    f"Clearance: profile must be one of {PROFILES} or an array of heights; "
                    f"got {profile!r}."
                )
            self.profile, self.profile_name = None, profile
        else:
            p = jnp.asarray(profile, f)
            if p.ndim != 1 or p.shape[0] < 2:
                raise ValueError(
                    f"Clearance: a profile array needs at least 2 values; got shape {p.shape}."
                )
            self.profile, self.profile_name = p, "array"

    def required(self, s: Scalar) -> Scalar:
        """The least clearance (m) at path parameter `s`."""
        if self.profile is None:
            p = 4.0 * s * (1.0 - s) if self.profile_name == "bump" else jnp.zeros_like(s)
        else:
            m = self.profile.shape[0]
            p = jnp.interp(s, jnp.linspace(0.0, 1.0, m, dtype=self.profile.dtype), self.profile)
        return self.margin + self.height * p

    def __call__(self, q: Config, s: Scalar) -> Array:
        world = _world_points(self.model, self.frame, self.points.astype(q.dtype), q)
        gap = jax.vmap(self.ground.signed_distance)(world)
        return gap - self.required(s)


def sole_edges(length: float, width: float, x: float = 0.0, y: float = 0.0, z: float = 0.0):
    """The four edges (m, `(4, 2, 3)`) of a `length × width` sole centred at `(x, y)`
    in its frame, at height `z`: the segments of an [`Avoid`][] that keep a flat
    foot's outline out of an obstacle narrower than the sole (a 6 cm box passes
    between the corners of a 20 cm sole; it cannot pass its edges). Exact, so the
    check of a plan; to plan with, give the solver [`sole_outline`][]'s points (an
    edge's margin has kinks that stall the augmented Lagrangian)."""
    c = sole_corners(length, width, x, y, z)  # front-left, front-right, back-left, back-right
    return jnp.stack(
        [c[jnp.array([0, 1])], c[jnp.array([1, 3])], c[jnp.array([3, 2])], c[jnp.array([2, 0])]]
    )


def sole_outline(
    length: float,
    width: float,
    x: float = 0.0,
    y: float = 0.0,
    z: float = 0.0,
    *,
    spacing: float = 0.03,
):
    """Points (m, `(k, 3)`) around the outline of a `length × width` sole centred at
    `(x, y)` in its frame, at height `z`: its four corners and points along each edge
    at most `spacing` apart. The `points` of an [`Avoid`][] that keeps a flat foot out
    of obstacles wider than `spacing`.

    Points, not the edges themselves ([`sole_edges`][]), are what the constrained
    solver should be given: a point's margin is a smooth function of the joints,
    while an edge's (the least along it) has kinks wherever its nearest point jumps
    along it, and the augmented Lagrangian stalls on them (a Talos sole over a 10 cm
    box in four rising stages: no stage after the first converged in 300 outer
    iterations on the edges; with 7 points an edge each took 11-17). Between two
    points an edge can dip into an obstacle (0.17 mm at 3.5 cm spacing, measured on
    the exact edges): keep a margin, and check the result on the edges."""
    if length <= 0 or width <= 0 or spacing <= 0:
        raise ValueError(
            f"sole_outline: length, width and spacing must be positive; got {length}, {width}, "
            f"{spacing}."
        )
    corners = sole_corners(length, width, x, y, z)
    # front-left, front-right, back-right, back-left: round the outline
    ring = corners[jnp.array([0, 1, 3, 2])]
    points = []
    for k in range(4):
        a, b = ring[k], ring[(k + 1) % 4]
        pieces = max(1, int(-(-float(jnp.linalg.norm(b - a)) // spacing)))
        t = jnp.arange(pieces)[:, None] / pieces
        points.append(a + t * (b - a))
    return jnp.concatenate(points)


def capsule_points(a, b, count: int = 5):
    """`count` points evenly along the segment from `a` to `b` (m, in one frame): with a
    radius, the spheres of an [`Avoid`][] that cover a capsule of that radius around
    the segment (a shank, a foot): between two neighbouring spheres the covered
    radius dips to `sqrt(radius² − (|b − a| / (2 (count − 1)))²)`."""
    t = jnp.linspace(0.0, 1.0, count)[:, None]
    a, b = jnp.asarray(a), jnp.asarray(b)
    return a + t * (b - a)


class Avoid(AbstractConstraint):
    """Points of the robot's links kept out of obstacles.

    **Arguments:**

    - `model`: a URDF model (or one with motors attached).
    - `obstacles`: a sequence of [`AbstractObstacle`][]s ([`Box`][], [`Sphere`][],
        [`Capsule`][], [`HeightField`][]).
    - `links`: a sequence of `(frame, geometry, radius)`, fixed in `frame` (m):
        `geometry` either points `(k, 3)`, each the centre of a sphere of `radius`
        on the robot, or segments `(k, 2, 3)`, each the axis of a capsule of
        `radius` (a shank; a sole's outline, [`sole_edges`][], with radius 0).
    - `margin` (m): the clearance kept from every obstacle.

    Margins: for each obstacle, for each link's points or segments, `signed distance
    − radius − margin` (m), a segment's the least along it
    ([`AbstractObstacle.segment_distance`][]: exact for a box, sphere or capsule).
    A thin obstacle can still pass between the segments (a post through the middle
    of a sole): give the geometry that bounds what must stay clear.
    """

    model: object
    obstacles: tuple
    frames: tuple[str, ...] = eqx.field(static=True)
    points: tuple
    radii: tuple
    margin: Array

    def __init__(self, model, obstacles: Sequence[AbstractObstacle], links, *, margin=0.0):
        inner = _kinematic_model(model, "Avoid")
        f = inner.masses.dtype
        obstacles = tuple(obstacles)
        for i, o in enumerate(obstacles):
            if not isinstance(o, AbstractObstacle):
                raise TypeError(
                    f"Avoid: obstacle {i} must be a gaitgeo obstacle (Box, Sphere, Capsule, "
                    f"HeightField), got {type(o).__name__}."
                )
        if not obstacles:
            raise ValueError("Avoid: give at least one obstacle.")
        frames, points, radii = [], [], []
        for i, link in enumerate(links):
            if len(link) != 3:
                raise ValueError(f"Avoid: link {i} must be (frame, points, radius), got {link!r}.")
            frame, pts, radius = link
            inner._frame_index(frame)
            frames.append(frame)
            points.append(_geometry(pts, f"Avoid (link {i}, {frame!r})", f))
            radii.append(jnp.asarray(radius, f))
        if not frames:
            raise ValueError("Avoid: give at least one link (frame, points, radius).")
        self.model = inner
        self.obstacles = obstacles
        self.frames = tuple(frames)
        self.points = tuple(points)
        self.radii = tuple(radii)
        self.margin = jnp.asarray(margin, f)

    def lowest(self, q: Config) -> Scalar:
        """The height (m, base frame) of the lowest point of the links' geometry at `q`
        (a segment's lower end, less its radius)."""
        low = []
        for frame, pts, radius in zip(self.frames, self.points, self.radii):
            world = _world_points(self.model, frame, pts.astype(q.dtype), q)
            low.append(jnp.min(world[..., 2]) - radius)
        return jnp.min(jnp.stack(low))

    def rising(self, t: Scalar, qa: Config, qb: Config) -> "Avoid":
        """The obstacles lowered by `(1 − t)` of their height above the floor, the links'
        lowest point over the two key states (which stand on it): at `t = 0` each
        top is on the floor, and as `t` grows the obstacles rise into place under a
        path that passes over them. From a path through an obstacle, its signed
        distance pushes a sole towards the nearest face, sideways for a low box; a
        rising obstacle meets the path at its top and lifts it."""
        floor = jnp.minimum(self.lowest(qa), self.lowest(qb))
        down = [(1.0 - t) * jnp.maximum(o.top - floor, 0.0) for o in self.obstacles]
        moved = tuple(
            o.shifted(jnp.stack([0.0 * d, 0.0 * d, -d])) for o, d in zip(self.obstacles, down)
        )
        return eqx.tree_at(lambda a: a.obstacles, self, moved)

    def __call__(self, q: Config, s: Scalar) -> Array:
        del s
        out = []
        for frame, pts, radius in zip(self.frames, self.points, self.radii):
            world = _world_points(self.model, frame, pts.astype(q.dtype), q)
            for o in self.obstacles:
                if world.ndim == 3:  # segments
                    d = jax.vmap(o.segment_distance)(world[:, 0], world[:, 1])
                else:
                    d = jax.vmap(o.signed_distance)(world)
                out.append(d - radius - self.margin)
        return jnp.concatenate(out)
