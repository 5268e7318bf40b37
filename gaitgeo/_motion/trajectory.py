"""Joint trajectories in time: timed geodesics and the spline / minimum-jerk baselines.

Every trajectory is an equinox Module with a `duration` and a `position(t)` for a
scalar time; velocities, accelerations and jerks come from nested JVPs of
`position`, so they are exact (no finite differences) and everything stays
differentiable with respect to the boundary states and the geodesic.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp

from .._checks import check_duration
from .._custom_types import Array, Config, Scalar, Velocity
from .._solution import Geodesic, monomials
from .._trace import count_trace

TIMINGS = ("uniform", "rest-to-rest")


def derivatives3(f, x: Scalar):
    """`(f, f′, f″, f‴)` of a function of one scalar at `x`, by nested JVPs (exact)."""

    def d1(x):
        return jax.jvp(f, (x,), (jnp.ones_like(x),))

    def d2(x):
        (y, dy), (_, ddy) = jax.jvp(d1, (x,), (jnp.ones_like(x),))
        return (y, dy), ddy

    ((y, dy), ddy), (_, dddy) = jax.jvp(d2, (x,), (jnp.ones_like(x),))
    return y, dy, ddy, dddy


class TrajectorySamples(eqx.Module):
    """A trajectory sampled at times `t`, shape `(samples,)`: `q`, `qd`, `qdd`, `qddd`
    of shape `(samples, n)` (rad or m, and their first three time derivatives)."""

    t: Array
    q: Array
    qd: Array
    qdd: Array
    qddd: Array


class AbstractTrajectory(eqx.Module):
    """A motion `q(t)`, `t ∈ [0, duration]`."""

    duration: eqx.AbstractVar[Scalar]

    @abc.abstractmethod
    def position(self, t: Scalar) -> Config:
        """`q(t)` at a scalar time `t` (s)."""

    def derivatives(self, t: Scalar) -> tuple[Config, Velocity, Velocity, Velocity]:
        """`(q, q̇, q̈, q⃛)` at a scalar time `t`, by nested forward-mode autodiff."""
        return derivatives3(self.position, jnp.asarray(t, dtype=jnp.result_type(self.duration)))

    def sample(self, samples: int = 401) -> TrajectorySamples:
        """Sample `samples` equally spaced times from 0 to `duration` (ends included)."""
        if samples < 3:
            raise ValueError(f"sample() needs at least 3 samples, got {samples}.")
        return _sample(self, samples)


@eqx.filter_jit
def _sample(trajectory: AbstractTrajectory, samples: int) -> TrajectorySamples:
    count_trace("sample")
    t = jnp.linspace(0.0, 1.0, samples, dtype=jnp.result_type(trajectory.duration))
    t = t * trajectory.duration
    q, qd, qdd, qddd = jax.vmap(trajectory.derivatives)(t)
    return TrajectorySamples(t, q, qd, qdd, qddd)


def time_law(timing: str, tau: Scalar) -> Scalar:
    """The path parameter `s` at the fraction `τ = t / T` of the time, by `timing`."""
    if timing == "uniform":
        return tau
    # Quintic smoothstep: s(0) = 0, s(1) = 1, zero velocity and acceleration at both ends.
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


class GeodesicTrajectory(AbstractTrajectory):
    """A geodesic `q(s)` traversed in time: `q(t) = q(s(t/T))`.

    **Arguments:**

    - `geodesic`: a [`gaitgeo.Geodesic`][] (one, not a batch).
    - `duration`: `T` in seconds.
    - `timing`: `"uniform"` (default): `s = t/T`, constant speed, so the kinetic
        energy is the constant `E / (2T²)` and the inertial torques `M q̈ + C q̇`
        vanish (the geodesic equation); `"rest-to-rest"`: `s = 10τ³ − 15τ⁴ + 6τ⁵`,
        `τ = t/T`, the same path starting and ending at rest (zero velocity and
        acceleration), for comparisons with rest-to-rest baselines.
    """

    geodesic: Geodesic
    duration: Scalar
    timing: str = eqx.field(static=True)

    def __init__(self, geodesic: Geodesic, duration, timing: str = "uniform"):
        if timing not in TIMINGS:
            raise ValueError(f"timing must be one of {TIMINGS}, got {timing!r}.")
        if geodesic.q.ndim != 2:
            raise ValueError(
                "GeodesicTrajectory takes one geodesic, not a batch: index it first (geodesics[i])."
            )
        self.geodesic = geodesic
        self.duration = check_duration(duration)
        self.timing = timing

    def path_parameter(self, t: Scalar) -> Scalar:
        """`s(t)`, the geodesic's parameter at time `t`."""
        return time_law(self.timing, t / self.duration)

    def position(self, t):
        s = self.path_parameter(t)
        # No clipping: `clip` has a half derivative at its bounds, which would halve
        # the end velocities; `s(t)` is in [0, 1] for t in [0, T] anyway.
        return self.geodesic._evaluate_one(s)


class CubicSpline(AbstractTrajectory):
    """Third-order (cubic) spline interpolation in joint space through knots at given times.

    The baseline of the paper (its ref. [15], Huang et al. 2001): a C² cubic spline
    through the key states, clamped to the end velocities `v_start`, `v_end`
    (zero by default: rest-to-rest). With two knots it is the single cubic with
    those end velocities.

    **Arguments:**

    - `times`: knot times, shape `(K,)`, strictly increasing, starting at 0 (s).
    - `knots`: joint values at the knots, shape `(K, n)`.
    - `v_start`, `v_end`: joint velocities at the first and last knot (per second),
        shape `(n,)`; `None` means zero.
    """

    times: Array
    knots: Array
    velocities: Array
    duration: Scalar

    def __init__(self, times, knots, v_start=None, v_end=None):
        times = jnp.asarray(times)
        knots = jnp.asarray(knots)
        if not jnp.issubdtype(knots.dtype, jnp.inexact):
            knots = knots.astype(jnp.result_type(float))
        times = times.astype(knots.dtype)
        if times.ndim != 1 or knots.ndim != 2 or knots.shape[0] != times.shape[0]:
            raise ValueError(
                f"CubicSpline needs times of shape (K,) and knots of shape (K, n); got "
                f"{times.shape} and {knots.shape}."
            )
        if times.shape[0] < 2:
            raise ValueError("CubicSpline needs at least two knots.")
        n = knots.shape[1]
        zero = jnp.zeros(n, knots.dtype)
        v_start = zero if v_start is None else jnp.broadcast_to(jnp.asarray(v_start), (n,))
        v_end = zero if v_end is None else jnp.broadcast_to(jnp.asarray(v_end), (n,))
        self.times = times
        self.knots = knots
        self.velocities = _clamped_spline_velocities(times, knots, v_start, v_end)
        self.duration = times[-1] - times[0]

    @classmethod
    def between(cls, qa, qb, duration, va=None, vb=None) -> "CubicSpline":
        """The cubic from `qa` at `t = 0` to `qb` at `t = duration`, with end velocities
        `va`, `vb` (rest-to-rest when omitted)."""
        duration = check_duration(duration)
        qa, qb = jnp.asarray(qa), jnp.asarray(qb)
        return cls(jnp.stack([jnp.zeros_like(duration), duration]), jnp.stack([qa, qb]), va, vb)

    def position(self, t):
        times = self.times
        k = jnp.clip(jnp.searchsorted(times, t, side="right") - 1, 0, times.shape[0] - 2)
        h = times[k + 1] - times[k]
        u = (t - times[k]) / h
        h00 = 2 * u**3 - 3 * u**2 + 1
        h10 = u**3 - 2 * u**2 + u
        h01 = -2 * u**3 + 3 * u**2
        h11 = u**3 - u**2
        return (
            h00 * self.knots[k]
            + h10 * h * self.velocities[k]
            + h01 * self.knots[k + 1]
            + h11 * h * self.velocities[k + 1]
        )


def _clamped_spline_velocities(times, knots, v_start, v_end):
    """Knot velocities of the C² cubic spline with clamped end velocities."""
    K = times.shape[0]
    if K == 2:
        return jnp.stack([v_start, v_end])
    h = jnp.diff(times)
    # Continuity of the second derivative at interior knots i = 1..K-2:
    # h_i v_{i-1} + 2 (h_{i-1} + h_i) v_i + h_{i-1} v_{i+1}
    #   = 3 [h_i (y_i − y_{i−1}) / h_{i−1} + h_{i−1} (y_{i+1} − y_i) / h_i]
    rows = []
    rhs = []
    for i in range(1, K - 1):  # K is static and small (a handful of key states)
        row = jnp.zeros(K, knots.dtype)
        row = row.at[i - 1].set(h[i]).at[i].set(2 * (h[i - 1] + h[i])).at[i + 1].set(h[i - 1])
        rows.append(row)
        rhs.append(
            3
            * (
                h[i] * (knots[i] - knots[i - 1]) / h[i - 1]
                + h[i - 1] * (knots[i + 1] - knots[i]) / h[i]
            )
        )
    first = jnp.zeros(K, knots.dtype).at[0].set(1.0)
    last = jnp.zeros(K, knots.dtype).at[-1].set(1.0)
    A = jnp.stack([first, *rows, last])
    b = jnp.stack([v_start, *rhs, v_end])
    return jnp.linalg.solve(A, b)


class MinimumJerk(AbstractTrajectory):
    """The quintic polynomial in joint space with given end velocities and accelerations.

    With the defaults (zero end velocities and accelerations) it is the minimum-jerk
    rest-to-rest motion `q = qa + (qb − qa)(10τ³ − 15τ⁴ + 6τ⁵)`; in general the
    unique quintic meeting all six boundary conditions per joint (which minimises
    `∫|q⃛|² dt` among motions with those conditions).
    """

    coefficients: Array  # (6, n): q(τ) = Σ c_k τ^k, τ = t/T
    duration: Scalar

    def __init__(self, qa, qb, duration, va=None, vb=None, aa=None, ab=None):
        duration = check_duration(duration)
        qa = jnp.asarray(qa)
        if not jnp.issubdtype(qa.dtype, jnp.inexact):
            qa = qa.astype(jnp.result_type(float))
        qb = jnp.asarray(qb, dtype=qa.dtype)
        if qa.ndim != 1 or qb.shape != qa.shape:
            raise ValueError(
                f"MinimumJerk needs qa and qb of the same shape (n,); got {qa.shape}, {qb.shape}."
            )
        zero = jnp.zeros_like(qa)
        T = duration.astype(qa.dtype)
        # Boundary conditions in the scaled time τ: derivatives pick up powers of T.
        va = zero if va is None else jnp.asarray(va, qa.dtype) * T
        vb = zero if vb is None else jnp.asarray(vb, qa.dtype) * T
        aa = zero if aa is None else jnp.asarray(aa, qa.dtype) * T**2
        ab = zero if ab is None else jnp.asarray(ab, qa.dtype) * T**2
        c0, c1, c2 = qa, va, aa / 2
        d = qb - c0 - c1 - c2
        dv = vb - c1 - 2 * c2
        da = ab - 2 * c2
        c3 = 10 * d - 4 * dv + da / 2
        c4 = -15 * d + 7 * dv - da
        c5 = 6 * d - 3 * dv + da / 2
        self.coefficients = jnp.stack([c0, c1, c2, c3, c4, c5])
        self.duration = duration

    def position(self, t):
        tau = t / self.duration
        powers = monomials(tau, 6)
        return powers @ self.coefficients


class MinimumJerkVia(AbstractTrajectory):
    """The minimum-jerk rest-to-rest motion through a via point `qm` at mid-time: the
    baseline that gait generators use to lift a swing foot (Flash & Hogan 1985).

    Two quintics of duration `T/2`, from `qa` at rest to `qm` and from `qm` to `qb` at
    rest, whose velocity and acceleration at the via point are those that minimise
    `∫|q⃛|² dt`: the ones that make the jerk and the snap continuous there (the
    optimality conditions of a via point at a fixed time), solved as one linear system.
    """

    first: MinimumJerk
    second: MinimumJerk
    duration: Scalar

    def __init__(self, qa, qm, qb, duration):
        duration = check_duration(duration)
        qa = jnp.asarray(qa)
        if not jnp.issubdtype(qa.dtype, jnp.inexact):
            qa = qa.astype(jnp.result_type(float))
        qm, qb = jnp.asarray(qm, qa.dtype), jnp.asarray(qb, qa.dtype)
        if qa.ndim != 1 or qm.shape != qa.shape or qb.shape != qa.shape:
            raise ValueError(
                f"MinimumJerkVia needs qa, qm and qb of one shape (n,); got {qa.shape}, "
                f"{qm.shape}, {qb.shape}."
            )
        half = 0.5 * duration.astype(qa.dtype)
        n = qa.shape[0]

        def segments(x):
            vm, am = x[:n], x[n:]
            return (
                MinimumJerk(qa, qm, half, vb=vm, ab=am),
                MinimumJerk(qm, qb, half, va=vm, aa=am),
            )

        def mismatch(x):  # jerk and snap at the via point, in the segments' own τ
            a, b = segments(x)
            ca, cb = a.coefficients, b.coefficients
            jerk = 6 * ca[3] + 24 * ca[4] + 60 * ca[5] - 6 * cb[3]
            snap = 24 * ca[4] + 120 * ca[5] - 24 * cb[4]
            return jnp.concatenate([jerk, snap])

        zero = jnp.zeros(2 * n, qa.dtype)
        x = jnp.linalg.solve(jax.jacfwd(mismatch)(zero), -mismatch(zero))  # affine in x
        self.first, self.second = segments(x)
        self.duration = duration

    def position(self, t):
        half = 0.5 * self.duration
        return jnp.where(t < half, self.first.position(t), self.second.position(t - half))
