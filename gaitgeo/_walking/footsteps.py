"""Footstep plans and the zero-moment-point reference they imply."""

import equinox as eqx
import jax.numpy as jnp

from .._custom_types import Array, Scalar


class Footsteps(eqx.Module):
    """Where the feet stand, in order: `positions` `(k, 2)` (m, the soles' centres on
    the floor, world x and y), `left` `(k,)` whether each is the left foot. The first
    two are the initial stance, both feet down; each later one is a step, the foot it
    names lifted from its previous place and put down there.

    Timing: each step takes `step_duration` (s), its first `double_support` (s) with
    both feet down (the weight moving to the stance foot), then single support while
    the other foot swings. The walk begins and ends with `standing` (s) on both feet,
    the zero-moment point midway between them: a preview controller needs about a
    second of it to start the centre of mass moving (with 0.2 s, its zero-moment point
    swung 0.9 m outside the feet at the start).
    """

    positions: Array
    left: tuple[bool, ...] = eqx.field(static=True)
    step_duration: float = eqx.field(static=True)
    double_support: float = eqx.field(static=True)
    standing: float = eqx.field(static=True)

    def __init__(
        self,
        positions,
        left,
        step_duration: float = 0.8,
        double_support: float = 0.2,
        standing: float = 1.0,
    ):
        positions = jnp.asarray(positions, jnp.result_type(float))
        left = tuple(bool(x) for x in left)
        if positions.ndim != 2 or positions.shape[1] != 2 or positions.shape[0] < 3:
            raise ValueError(
                f"Footsteps: positions must be (k, 2) with k >= 3 (two stance feet and a "
                f"step); got shape {positions.shape}."
            )
        if len(left) != positions.shape[0]:
            raise ValueError(f"Footsteps: {len(left)} sides for {positions.shape[0]} positions.")
        if left[0] == left[1]:
            raise ValueError("Footsteps: the first two positions are the two stance feet.")
        if not 0.0 < double_support < step_duration:
            raise ValueError(
                f"Footsteps: need 0 < double_support < step_duration; got {double_support} "
                f"and {step_duration}."
            )
        self.positions = positions
        self.left = left
        if standing < 0:
            raise ValueError(f"Footsteps: standing must be >= 0, got {standing}.")
        self.step_duration = float(step_duration)
        self.double_support = float(double_support)
        self.standing = float(standing)

    @classmethod
    def straight(
        cls,
        steps: int,
        length,
        width,
        *,
        first_left: bool = True,
        step_duration: float = 0.8,
        double_support: float = 0.2,
        standing: float = 1.0,
    ) -> "Footsteps":
        """A straight walk along +x from standing at `x = 0`, feet `width` apart (m)
        about `y = 0`: `steps` steps (at least 2), each putting the moving foot
        `length` (m) ahead of the other, except the last, which brings it beside the
        other (so the walk covers `(steps − 1) · length`). The left foot moves first
        when `first_left`. `length` and `width` may be traced (a batch of walks)."""
        if steps < 2:
            raise ValueError(f"Footsteps.straight: steps must be at least 2, got {steps}.")
        length = jnp.asarray(length, jnp.result_type(float))
        width = jnp.asarray(width, length.dtype)
        zero = 0.0 * length
        lefts = [first_left, not first_left]
        rows = [jnp.stack([zero, _y(side, width)]) for side in lefts]
        x = {True: zero, False: zero}
        for i in range(steps):
            mover = lefts[i % 2]
            x[mover] = x[not mover] + (0.0 if i == steps - 1 else length)
            rows.append(jnp.stack([x[mover], _y(mover, width)]))
            lefts.append(mover)
        return cls(jnp.stack(rows), lefts, step_duration, double_support, standing)

    @property
    def steps(self) -> int:
        return self.positions.shape[-2] - 2

    @property
    def duration(self) -> float:
        """The whole walk (s): the steps, and standing at each end."""
        return self.steps * self.step_duration + 2 * self.standing

    def step_start(self, i: int) -> float:
        """When step `i` begins (s): its double support, then its swing."""
        return self.standing + i * self.step_duration

    def zmp_reference(self, t: Array) -> Array:
        """The zero-moment point the plan asks for at times `t` (s) `(N,)` -> `(N, 2)`:
        at the stance foot's centre in single support, moving linearly from the last
        stance foot to the next in double support, and midway between the feet while
        standing at the ends."""
        k, ds = self.steps, self.double_support
        # The stance (support) point before step i and during its single support.
        stance = [0.5 * (self.positions[0] + self.positions[1])]
        for i in range(k):
            stance.append(self.stance_during(i))
        stance.append(0.5 * (self.positions[-1] + self.positions[-2]))
        stance = jnp.stack(stance)  # (k + 2, 2)
        # Knots: the double support of step i moves from stance[i] to stance[i + 1].
        times, points = [0.0], [stance[0]]
        for i in range(k):
            start = self.step_start(i)
            times += [start, start + ds]
            points += [stance[i], stance[i + 1]]
        end = self.step_start(k)
        times += [end, end + ds, self.duration]
        points += [stance[k], stance[k + 1], stance[k + 1]]
        times = jnp.asarray(times, self.positions.dtype)
        points = jnp.stack(points)
        return jnp.stack([jnp.interp(t, times, points[:, j]) for j in range(2)], axis=-1)

    def stance_during(self, i: int) -> Array:
        """The standing foot while step `i`'s foot swings: the latest placement of the
        other side before step `i`."""
        mover = self.left[i + 2]
        for j in range(i + 1, -1, -1):
            if self.left[j] != mover:
                return self.positions[j]
        raise AssertionError("unreachable: the first two positions are both sides")


def _y(left: bool, width) -> Scalar:
    return 0.5 * width if left else -0.5 * width
