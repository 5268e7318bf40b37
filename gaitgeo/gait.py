"""Walking gaits: the 2-D LIPM cycle of Zhang & Zhou §3.4 assembled from geodesic
segments, and `walk`, a humanoid's whole-body walk with geodesic swings (from
`gaitgeo/_walking/`)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._motion.trajectory import GeodesicTrajectory
from ._solution import Geodesic
from ._solve import solve_geodesic
from ._solver.base import AbstractGeodesicSolver
from ._walking import COM_PLANS as COM_PLANS
from ._walking import SWINGS as SWINGS
from ._walking import WALKERS as WALKERS
from ._walking import WalkCheck as WalkCheck
from ._walking import WalkEffort as WalkEffort
from ._walking import Walker as Walker
from ._walking import WalkingMotion as WalkingMotion
from ._walking import check_walk as check_walk
from ._walking import walk as walk
from ._walking import walk_batch as walk_batch
from ._walking import walk_effort as walk_effort
from ._walking import walker as walker
from .models.lipm import LIPM2D

#: The six critical points of the paper's walking cycle (§3.4): rows (θ, h), rad and m.
LIPM_CRITICAL_POINTS = np.array(
    [
        [0.2618, 1.0],
        [0.5236, 0.8],
        [-0.5236, 0.8],
        [0.5236, 0.8],
        [-0.5236, 0.8],
        [-0.2618, 1.0],
    ]
)
#: Geodesic segments of the cycle, as pairs of critical-point indices; 1→2 and 3→4
#: are instantaneous support exchanges.
LIPM_SEGMENTS = ((0, 1), (2, 3), (4, 5))


class WalkingCycle(eqx.Module):
    """A LIPM walking cycle: geodesic segments joined by instantaneous support exchanges.

    **Fields:**

    - `model`: the [`gaitgeo.models.LIPM2D`][].
    - `points`: the critical points, shape `(6, 2)`.
    - `segments`: the geodesics of segments 0→1, 2→3, 4→5, batched (leading axis 3).
    - `durations`: time spent on each segment (s), shape `(3,)`.
    - `pivots`: horizontal position of the stance foot during each segment (m).

    Timing: each segment is traversed uniformly (constant kinetic energy), and the
    durations are proportional to the segments' lengths, so that the centre of mass
    moves at one constant speed through the whole cycle: `step_duration` is the
    time of the full step 2→3.
    """

    model: LIPM2D
    points: jax.Array
    segments: Geodesic
    durations: jax.Array
    pivots: jax.Array

    @property
    def start_times(self) -> jax.Array:
        """Time at which each segment starts (s)."""
        return jnp.concatenate(
            [jnp.zeros(1, self.durations.dtype), jnp.cumsum(self.durations)[:-1]]
        )

    @property
    def duration(self) -> jax.Array:
        return jnp.sum(self.durations)

    def segment_trajectory(self, k: int) -> GeodesicTrajectory:
        """Segment `k` (0, 1, 2) as a uniformly timed trajectory, `t` from 0."""
        return GeodesicTrajectory(self.segments[k], self.durations[k])

    def sample(self, samples_per_segment: int = 101) -> dict[str, np.ndarray]:
        """The cycle in time, as NumPy arrays: `t`, `segment`, `theta`, `h`, the centre
        of mass `x`, `z` in the world frame (m), and the stance foot position `foot_x`."""
        out = {k: [] for k in ("t", "segment", "theta", "h", "x", "z", "foot_x")}
        starts = np.asarray(self.start_times)
        for k in range(len(LIPM_SEGMENTS)):
            samples = self.segment_trajectory(k).sample(samples_per_segment)
            q = np.asarray(samples.q)
            com = np.asarray(self.model.cartesian(samples.q))
            out["t"].append(np.asarray(samples.t) + starts[k])
            out["segment"].append(np.full(q.shape[0], k))
            out["theta"].append(q[:, 0])
            out["h"].append(q[:, 1])
            out["x"].append(com[:, 0] + float(self.pivots[k]))
            out["z"].append(com[:, 1])
            out["foot_x"].append(np.full(q.shape[0], float(self.pivots[k])))
        return {k: np.concatenate(v) for k, v in out.items()}


def lipm_walking_cycle(
    model: LIPM2D | None = None,
    points=None,
    *,
    step_duration: float = 0.8,
    method: AbstractGeodesicSolver | None = None,
    throw: bool = True,
) -> WalkingCycle:
    """Plan the paper's 2-D LIPM walking cycle from its six critical points (§3.3–3.4).

    **Arguments:**

    - `model`: a [`gaitgeo.models.LIPM2D`][] (default: `m = 1`, as in the paper).
    - `points`: the six critical points `(θ, h)`, shape `(6, 2)`; default
        `LIPM_CRITICAL_POINTS`, the paper's values.
    - `step_duration`: duration of the full step 2→3 (s), default 0.8 s (for the
        paper's points, a 0.8 m step at 1 m/s). The other segments get the same
        centre-of-mass speed.
    - `method`: geodesic solver, default [`gaitgeo.solve_geodesic`][]'s.
    - `throw`: raise if a segment fails (otherwise inspect `cycle.segments.result`).

    The three segments are solved as one batch (`vmap`), so one compilation serves
    the cycle. Support exchange 1→2 (and 3→4) is instantaneous: the centre of mass is
    where it was, and the new stance foot lands at
    `x_com − h₂ sin θ₂`; the world-frame centre of mass is continuous.
    """
    model = LIPM2D() if model is None else model
    pts = jnp.asarray(LIPM_CRITICAL_POINTS if points is None else points)
    if not jnp.issubdtype(pts.dtype, jnp.inexact):
        pts = pts.astype(jnp.result_type(float))
    if pts.shape != (6, 2):
        raise ValueError(
            f"A LIPM walking cycle needs 6 critical points (θ, h): got shape {pts.shape}."
        )
    if not bool(jnp.all(pts[:, 1] > 0)):
        raise ValueError(f"Leg lengths h must be positive; got {np.asarray(pts[:, 1]).tolist()}.")
    if not step_duration > 0:
        raise ValueError(f"step_duration must be positive, got {step_duration}.")
    starts = jnp.stack([pts[a] for a, _ in LIPM_SEGMENTS])
    ends = jnp.stack([pts[b] for _, b in LIPM_SEGMENTS])
    segments = _solve_segments(model, starts, ends, method)
    if throw:
        bad = np.flatnonzero(~np.asarray(segments.success))
        if bad.size:
            names = [f"{LIPM_SEGMENTS[i][0]}->{LIPM_SEGMENTS[i][1]}" for i in bad]
            raise RuntimeError(f"Geodesic segment(s) {', '.join(names)} failed to converge.")
    # One centre-of-mass speed for the whole cycle (the metric is flat: speed = L/T).
    speed = segments.length[1] / step_duration
    durations = segments.length / speed
    cart = model.cartesian(pts)
    # Stance foot positions: the COM is continuous through each support exchange.
    pivot0 = jnp.zeros((), pts.dtype)
    pivot1 = pivot0 + cart[1, 0] - cart[2, 0]
    pivot2 = pivot1 + cart[3, 0] - cart[4, 0]
    return WalkingCycle(model, pts, segments, durations, jnp.stack([pivot0, pivot1, pivot2]))


@eqx.filter_jit
def _solve_segments(model, starts, ends, method):
    return jax.vmap(lambda a, b: solve_geodesic(model, a, b, method, throw=False))(starts, ends)
