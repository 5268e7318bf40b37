"""Obstacles as signed-distance primitives (m): positive outside, negative inside.

Every field is a differentiable array, so an obstacle can be vmapped over (a batch of
boxes) and differentiated (the path's energy with respect to a box's height).

A segment's distance (`segment_distance`) is the least signed distance along it: the
signed distance of a convex solid is convex along a line, so golden-section search
finds the nearest point, and one Newton step from it, differentiated, gives the
minimum's first and second derivatives (module notes of `_nearest_on_segment`)."""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp

from .._custom_types import Array, Scalar


def _norm(x: Array) -> Scalar:
    """`|x|`, with finite derivatives of every order away from `x = 0` and zero ones at
    it (`sqrt(s + tiny)` overflows in its second derivative: `tiny^(−3/2)`)."""
    s = jnp.sum(x * x)
    positive = s > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, s, 1.0)), 0.0)


_GOLDEN = 0.5 * (3.0 - 5.0**0.5)
_SEARCH_STEPS = 48  # the bracket shrinks to 0.618**48 = 1e-10 of the segment


def _nearest_on_segment(f, a: Array, b: Array) -> Scalar:
    """`min over t in [0, 1] of f(a + t (b − a))`, for `f` convex along the segment,
    differentiable twice in `a`, `b` and whatever `f` closes over.

    Golden-section search, under `stop_gradient`, finds `t₀`. The value is then taken
    at `t̃ = t₀ − φ'(t₀)/φ''(t₀)` (`φ(t) = f(a + t (b − a))`), one Newton step that
    moves `t₀` by rounding only but, differentiated, carries the minimiser's own
    derivative `dt/dθ = −φ_tθ/φ_tt`. So the minimum's gradient is the envelope
    theorem's `f_θ` and its Hessian `f_θθ − f_θt f_tθ / f_tt`, as the constrained
    solver's implicit-function-theorem step needs. At an end of the segment (or where
    `φ` is flat, `φ_tt = 0`), `t` is held: its derivative is zero there."""

    def phi(t):
        return f(a + t * (b - a))

    def shrink(_, bracket):
        lo, hi = bracket
        m1 = lo + _GOLDEN * (hi - lo)
        m2 = hi - _GOLDEN * (hi - lo)
        left = phi(m1) <= phi(m2)
        return jnp.where(left, lo, m1), jnp.where(left, m2, hi)

    zero = jnp.zeros((), a.dtype)
    lo, hi = jax.lax.fori_loop(0, _SEARCH_STEPS, shrink, jax.lax.stop_gradient((zero, zero + 1.0)))
    t0 = jax.lax.stop_gradient(0.5 * (lo + hi))
    # The ends themselves (golden section never evaluates them).
    t0 = jnp.where(phi(zero) <= phi(t0), zero, t0)
    t0 = jax.lax.stop_gradient(jnp.where(phi(zero + 1.0) < phi(t0), zero + 1.0, t0))
    d1 = jax.grad(phi)(t0)
    d2 = jax.grad(jax.grad(phi))(t0)
    interior = (t0 > 0.0) & (t0 < 1.0) & (d2 > 1e-12)
    t = jnp.where(interior, t0 - d1 / jnp.where(interior, d2, 1.0), t0)
    return phi(jnp.clip(t, 0.0, 1.0))


class AbstractObstacle(eqx.Module):
    """A solid whose `signed_distance(p)` (m) at a point `p = (x, y, z)` is positive
    outside it, zero on its surface and negative inside."""

    @abc.abstractmethod
    def signed_distance(self, p: Array) -> Scalar:
        """The signed distance (m) from `p` (shape `(3,)`) to the obstacle's surface."""

    @property
    @abc.abstractmethod
    def top(self) -> Scalar:
        """The height (m) of its highest point: how high a foot passing over it goes."""

    @abc.abstractmethod
    def shifted(self, offset: Array) -> "AbstractObstacle":
        """The same solid translated by `offset` (m, `(3,)`; traced or not)."""

    def segment_distance(self, a: Array, b: Array) -> Scalar:
        """The least signed distance (m) along the segment from `a` to `b` (each `(3,)`):
        a capsule's (less its radius), a sole edge's. Exact for a convex solid (a
        box, a sphere, a capsule); for uneven ground, the least of a local search."""
        return _nearest_on_segment(self.signed_distance, a, b)


def _as_vector(x, name: str, where: str) -> Array:
    x = jnp.asarray(x, dtype=jnp.result_type(float))
    if x.shape != (3,):
        raise ValueError(f"{where}: `{name}` must be (x, y, z), got shape {x.shape}.")
    return x


class Sphere(AbstractObstacle):
    """A ball of `radius` (m) about `center` (m)."""

    center: Array
    radius: Array

    def __init__(self, center, radius):
        self.center = _as_vector(center, "center", "Sphere")
        self.radius = jnp.asarray(radius, dtype=self.center.dtype)

    @property
    def top(self) -> Scalar:
        return self.center[2] + self.radius

    def shifted(self, offset: Array) -> "Sphere":
        return eqx.tree_at(lambda o: o.center, self, self.center + offset)

    def signed_distance(self, p: Array) -> Scalar:
        return _norm(p - self.center) - self.radius


class Box(AbstractObstacle):
    """An axis-aligned box: `center` (m) and `half_size` (m, half the extent along
    x, y and z). Its signed distance is exact outside (the distance to the nearest
    face, edge or corner) and inside (minus the distance to the nearest face)."""

    center: Array
    half_size: Array

    def __init__(self, center, half_size):
        self.center = _as_vector(center, "center", "Box")
        self.half_size = _as_vector(half_size, "half_size", "Box")

    @classmethod
    def on_ground(cls, x, y, size, ground=0.0, depth: float = 1.0):
        """A box of full `size` (m, x, y, z) standing on a floor at height `ground`,
        centred at `(x, y)`: a step, a curb, a block to step over.

        Its inside is extended `depth` (m) below the floor, where the floor already
        keeps the foot out, so the free space is the same; but a path that starts
        through the box (the straight line between two footholds) is pushed up or
        sideways out of it, never down into the floor (from a box that ends at the
        floor, the points low inside it are nearest its bottom face). Every argument
        but `depth` may be traced: the box's position, size and the floor are
        differentiable."""
        size = jnp.asarray(size, jnp.result_type(float))
        if size.shape != (3,):
            raise ValueError(f"Box.on_ground: size must be (x, y, z) lengths; got {size.shape}.")
        concrete = not isinstance(size, jax.core.Tracer)
        if depth <= 0 or (concrete and bool(jnp.any(size <= 0))):
            raise ValueError(f"Box.on_ground: sizes and depth must be positive; got {size}.")
        bottom, top = ground - depth, ground + size[2]
        center = jnp.stack([jnp.asarray(x), jnp.asarray(y), 0.5 * (bottom + top)])
        half = jnp.stack([0.5 * size[0], 0.5 * size[1], 0.5 * (top - bottom)])
        return cls(center.astype(size.dtype), half.astype(size.dtype))

    @property
    def top(self) -> Scalar:
        return self.center[2] + self.half_size[2]

    def shifted(self, offset: Array) -> "Box":
        return eqx.tree_at(lambda o: o.center, self, self.center + offset)

    def signed_distance(self, p: Array) -> Scalar:
        d = jnp.abs(p - self.center) - self.half_size
        out = jnp.max(d) > 0
        outside = _norm(jnp.maximum(d, 0.0))
        inside = jnp.minimum(jnp.max(d), 0.0)  # minus the nearest face's distance
        return jnp.where(out, outside, inside)


class Capsule(AbstractObstacle):
    """The points within `radius` (m) of the segment from `a` to `b` (m): a curb, a
    bar, a pipe."""

    a: Array
    b: Array
    radius: Array

    def __init__(self, a, b, radius):
        self.a = _as_vector(a, "a", "Capsule")
        self.b = _as_vector(b, "b", "Capsule")
        self.radius = jnp.asarray(radius, dtype=self.a.dtype)

    @property
    def top(self) -> Scalar:
        return jnp.maximum(self.a[2], self.b[2]) + self.radius

    def shifted(self, offset: Array) -> "Capsule":
        return eqx.tree_at(lambda o: (o.a, o.b), self, (self.a + offset, self.b + offset))

    def signed_distance(self, p: Array) -> Scalar:
        ab = self.b - self.a
        t = jnp.clip(jnp.dot(p - self.a, ab) / jnp.maximum(jnp.dot(ab, ab), 1e-300), 0.0, 1.0)
        return _norm(p - (self.a + t * ab)) - self.radius


class HeightField(AbstractObstacle):
    """Uneven ground: heights `heights[i, j]` (m) at `x = x0 + i dx`, `y = y0 + j dy`,
    bilinear between, constant beyond the edges. Its signed distance is the vertical
    one, `z − height(x, y)` (TOWR's terrain constraint), exact for flat ground and
    within `1/cos(slope)` of the true distance elsewhere."""

    origin: Array
    spacing: Array
    heights: Array

    def __init__(self, heights, origin=(0.0, 0.0), spacing=(1.0, 1.0)):
        f = jnp.result_type(float)
        self.heights = jnp.asarray(heights, f)
        self.origin = jnp.asarray(origin, f)
        self.spacing = jnp.asarray(spacing, f)
        if self.heights.ndim != 2 or min(self.heights.shape) < 2:
            raise ValueError(
                f"HeightField: `heights` must be a grid (nx, ny) with nx, ny >= 2, got "
                f"shape {self.heights.shape}."
            )
        if self.origin.shape != (2,) or self.spacing.shape != (2,):
            raise ValueError("HeightField: `origin` and `spacing` must be (x, y) pairs.")

    @property
    def top(self) -> Scalar:
        return jnp.max(self.heights)

    def shifted(self, offset: Array) -> "HeightField":
        offset = jnp.asarray(offset, self.heights.dtype)
        return eqx.tree_at(
            lambda o: (o.origin, o.heights),
            self,
            (self.origin + offset[:2], self.heights + offset[2]),
        )

    def height(self, x: Scalar, y: Scalar) -> Scalar:
        """The ground's height (m) at `(x, y)`."""
        nx, ny = self.heights.shape
        u = jnp.clip((x - self.origin[0]) / self.spacing[0], 0.0, nx - 1.0)
        v = jnp.clip((y - self.origin[1]) / self.spacing[1], 0.0, ny - 1.0)
        i = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, nx - 2)
        j = jnp.clip(jnp.floor(v).astype(jnp.int32), 0, ny - 2)
        fu, fv = u - i.astype(u.dtype), v - j.astype(v.dtype)
        h = self.heights
        return (
            (1 - fu) * (1 - fv) * h[i, j]
            + fu * (1 - fv) * h[i + 1, j]
            + (1 - fu) * fv * h[i, j + 1]
            + fu * fv * h[i + 1, j + 1]
        )

    def signed_distance(self, p: Array) -> Scalar:
        return p[2] - self.height(p[0], p[1])
