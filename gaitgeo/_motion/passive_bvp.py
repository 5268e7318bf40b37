"""Passive motions of a fixed duration, by multiple shooting on the natural flow.

`passive_bvp(model, qa, qb, duration)` looks for the zero-torque motions
`M(q)q̈ + C(q, q̇)q̇ + G(q) = 0` that leave `qa` and reach `qb` in exactly `duration`
seconds: a two-point boundary value problem of the full dynamics, gravity included.

The Jacobi-metric search ([`gaitgeo.passive_motion`][]) follows one branch, the shortest
path of the Jacobi metric, and finds only the durations that branch takes (on the
paper's leg between its states 0 and 1, about 0.08 s). A passive motion of another
duration swings the leg through other paths (a free pendulum between two angles has a
motion for every duration): this finds them.

**Method.** Multiple shooting: the duration is cut into `segments` equal segments, each
integrated by `substeps` classical Runge–Kutta steps of the forward dynamics
([`gaitgeo.AbstractRobotModel.forward_dynamics`][]) from its own initial state; the
unknowns are the initial velocity and the states at the segments' joins, the equations
the continuity of the state across each join and the end at `qb` (a square system),
solved by Levenberg–Marquardt (`optimistix.least_squares`). Shooting across segments
keeps the Newton system well conditioned where one shot over the whole duration would
not be (the flow of a multi-link leg is sensitive to its initial state over a second).
Several starts, vmapped (`starts`: the straight line, or a `guess`, then that path
bent by seeded half-sine bumps of `spread` rad), reach different branches; every
start's motion is returned, converged or not, and the one reported is the converged
one of least mean kinetic energy within the model's limits.

The result's code is `successful` when some start converged (every join and the end
to `tol`, the integrator's own error within `accuracy`) within the model's position
and velocity limits, `discretisation_error` when every converged motion's integration
error is above `accuracy`, `joint_limits_exceeded` or `effort_limits_exceeded` when
every accurate motion leaves the limits (positions, speeds),
and `no_passive_motion` when no start converged: that is evidence, not proof, that
none exists (more starts, a wider `spread` or a `guess` may find one). Not
differentiated (use [`gaitgeo.optimal.minimum_effort`][] with free end velocities for
a differentiable neighbour: its optimum is zero exactly where a passive motion
exists).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._checks import check_duration
from .._custom_types import Array, Scalar
from .._solution import RESULTS
from .._trace import count_trace
from ..models._base import AbstractRobotModel
from .trajectory import AbstractTrajectory

__all__ = ["FlowTrajectory", "PassiveBVP", "passive_bvp"]


# -- a motion held by its states on a uniform grid ----------------------------------------


def _quintic_hermite(u: Scalar) -> Array:
    """The six quintic Hermite basis polynomials at `u ∈ [0, 1]`, in the order
    `(p0, v0, a0, a1, v1, p1)`: the values, first and second derivatives at both ends."""
    u2, u3 = u * u, u * u * u
    u4, u5 = u3 * u, u3 * u2
    return jnp.stack(
        [
            1 - 10 * u3 + 15 * u4 - 6 * u5,
            u - 6 * u3 + 8 * u4 - 3 * u5,
            0.5 * (u2 - 3 * u3 + 3 * u4 - u5),
            0.5 * (u3 - 2 * u4 + u5),
            -4 * u3 + 7 * u4 - 3 * u5,
            10 * u3 - 15 * u4 + 6 * u5,
        ]
    )


class FlowTrajectory(AbstractTrajectory):
    """A motion held by its states `(q, q̇, q̈)` on a uniform grid of `points` times
    from 0 to `duration` (each `(points, n)`), and between them by the quintic Hermite
    interpolant of those states: exact positions, velocities and accelerations at the
    grid points, sixth-order positions between them (the accelerations to fourth
    order). What [`passive_bvp`][] returns its motions as."""

    q: Array
    qd: Array
    qdd: Array
    duration: Scalar

    def position(self, t):
        segments = self.q.shape[0] - 1
        h = self.duration / segments
        s = t / h
        k = jnp.clip(jnp.floor(s), 0, segments - 1)
        i = k.astype(jnp.int32)
        basis = _quintic_hermite(s - k)
        ends = jnp.stack(
            [
                self.q[i],
                h * self.qd[i],
                h**2 * self.qdd[i],
                h**2 * self.qdd[i + 1],
                h * self.qd[i + 1],
                self.q[i + 1],
            ]
        )
        return basis @ ends


# -- the shooting problem ---------------------------------------------------------------------


def _rk4_step(model, q, v, h):
    """One classical Runge–Kutta step of `q̈ = FD(q, q̇, τ = 0)`."""

    def field(q, v):
        return v, model.forward_dynamics(q, v)

    k1q, k1v = field(q, v)
    k2q, k2v = field(q + 0.5 * h * k1q, v + 0.5 * h * k1v)
    k3q, k3v = field(q + 0.5 * h * k2q, v + 0.5 * h * k2v)
    k4q, k4v = field(q + h * k3q, v + h * k3v)
    q = q + (h / 6) * (k1q + 2 * k2q + 2 * k3q + k4q)
    v = v + (h / 6) * (k1v + 2 * k2v + 2 * k3v + k4v)
    return q, v


def _segment(model, q, v, h, substeps: int):
    """The states after each of `substeps` steps of length `h` from `(q, v)`:
    `(substeps, n)` positions and velocities."""

    def body(carry, _):
        carry = _rk4_step(model, *carry, h)
        return carry, carry

    _, (qs, vs) = jax.lax.scan(body, (q, v), None, length=substeps)
    return qs, vs


class _Shots(eqx.Module):
    """The unknowns: the positions at the interior joins `(segments − 1, n)` and the
    velocities at every segment's start `(segments, n)`."""

    q: Array
    v: Array


class _Boundary(eqx.Module):
    """What the shooting residual reads: the model, the ends, and the step."""

    model: AbstractRobotModel
    qa: Array
    qb: Array
    duration: Array
    substeps: int = eqx.field(static=True)

    def step(self, segments: int) -> Array:
        return self.duration / (segments * self.substeps)

    def starts(self, shots: _Shots) -> Array:
        return jnp.concatenate([self.qa[None], shots.q])


def _shoot(boundary: _Boundary, q, v, segments: int):
    """One segment's end state `(q, v)` from its start."""
    qs, vs = _segment(boundary.model, q, v, boundary.step(segments), boundary.substeps)
    return qs[-1], vs[-1]


@eqx.filter_custom_jvp
def _ends(q, v, boundary: _Boundary):
    """Every segment's end state from its start (`q`, `v` `(segments, n)`).

    Its derivative is block diagonal: each end depends on its own segment's start
    only. The custom JVP forms each block once (`2n` tangents through one segment)
    and contracts it with the tangents, so the solver's Jacobian (one tangent per
    unknown, `(2 segments − 1) n` of them) costs `2n` tangents per segment instead of
    every unknown's tangent through every segment: 16 times fewer at 16 segments."""
    segments = q.shape[0]
    return jax.vmap(lambda q, v: _shoot(boundary, q, v, segments))(q, v)


@_ends.def_jvp
def _ends_jvp(primals, tangents):
    q, v, boundary = primals
    dq, dv, dboundary = tangents
    if jax.tree_util.tree_leaves(dboundary):
        raise NotImplementedError(
            "passive_bvp is not differentiated with respect to the model, the ends or the duration."
        )
    segments, n = q.shape

    def block(q, v):
        def flow(x):
            end = jnp.concatenate(_shoot(boundary, x[:n], x[n:], segments))
            return end, end

        return jax.jacfwd(flow, has_aux=True)(jnp.concatenate([q, v]))

    jac, end = jax.vmap(block)(q, v)  # (segments, 2n, 2n), (segments, 2n)
    zero = jnp.zeros_like(q)
    dx = jnp.concatenate([zero if dq is None else dq, zero if dv is None else dv], axis=1)
    dend = jnp.einsum("sij,sj->si", jac, dx)
    return (end[:, :n], end[:, n:]), (dend[:, :n], dend[:, n:])


def _residual(shots: _Shots, boundary: _Boundary):
    """The misses at every join (positions in rad; velocities times the segment's
    duration, in rad too) and at the end: zero exactly on a passive motion."""
    q_end, v_end = _ends(boundary.starts(shots), shots.v, boundary)
    return _joins(shots, boundary, q_end, v_end)


def _joins(shots: _Shots, boundary: _Boundary, q_end, v_end):
    """`_residual` from the segments' end states `(segments, n)`."""
    span = boundary.duration / shots.v.shape[0]
    return (q_end[:-1] - shots.q, span * (v_end[:-1] - shots.v[1:]), q_end[-1] - boundary.qb)


def _miss(residual) -> Scalar:
    return jnp.max(jnp.stack([jnp.max(jnp.abs(r), initial=0.0) for r in residual]))


class PassiveBVP(eqx.Module):
    """The motions [`passive_bvp`][] found, one per start.

    - `t`: the grid's times (s), `(points,)`; `q`, `qd`, `qdd`: every start's states
      there, `(starts, points, n)` (converged or not).
    - `miss`: each start's largest miss at a join or at the end (rad), `(starts,)`;
      `converged`: whether it is within the tolerance; `error`: the integrator's error
      at the segments' ends, estimated by halving its step (rad); `within_limits`:
      whether it is converged, accurate (`error <= accuracy`) and stays within the
      model's position and velocity limits; `iterations`: its Levenberg–Marquardt
      steps.
    - `index`: the start reported (converged, within the limits, least mean kinetic
      energy); `result` a [`gaitgeo.RESULTS`][] code and `success` whether it is
      `successful`.
    - `trajectory(k)`: start `k`'s motion (the reported one by default) as a
      [`FlowTrajectory`][]; `distinct()` the converged starts that are different motions.
    """

    t: Array
    q: Array
    qd: Array
    qdd: Array
    miss: Array
    error: Array
    converged: Array
    within_limits: Array
    iterations: Array
    index: Array
    result: RESULTS

    @property
    def duration(self) -> Scalar:
        return self.t[..., -1]

    @property
    def success(self):
        return self.result == RESULTS.successful

    def trajectory(self, start=None) -> FlowTrajectory:
        k = self.index if start is None else start
        return FlowTrajectory(self.q[k], self.qd[k], self.qdd[k], self.duration)

    def distinct(self, tol: float = 1e-6) -> list[int]:
        """The converged starts whose motions differ from every earlier one's by more
        than `tol` rad somewhere on the grid (host-side: not for use under `jit`)."""
        keep: list[int] = []
        q = np.asarray(self.q)
        for k in np.flatnonzero(np.asarray(self.converged)):
            if all(np.max(np.abs(q[k] - q[j])) > tol for j in keep):
                keep.append(int(k))
        return keep


def _bumps(n: int, starts: int, spread: float, seed: int) -> np.ndarray:
    """Each start's half-sine bump amplitude `(starts, n)` (rad): none for the first,
    then seeded normal draws of scale `spread`, in pairs of opposite sign."""
    rng = np.random.default_rng(seed)
    draws = spread * rng.normal(size=(starts // 2, n))  # ⌈(starts − 1) / 2⌉ pairs
    signed = np.stack([draws, -draws], axis=1).reshape(-1, n)[: starts - 1]
    return np.concatenate([np.zeros((1, n)), signed])


class _Base(eqx.Module):
    """The path every start bends: its positions and velocities at the joins
    `(segments + 1, n)`."""

    q: Array
    v: Array


def _straight(qa, qb, duration, segments: int) -> _Base:
    s = jnp.linspace(0.0, 1.0, segments + 1, dtype=qa.dtype)[:, None]
    return _Base(
        qa + s * (qb - qa), jnp.broadcast_to((qb - qa) / duration, (segments + 1,) + qa.shape)
    )


@eqx.filter_jit
def _stretched(guess: AbstractTrajectory, qa, qb, duration, segments: int) -> _Base:
    """`guess` run over `duration` instead of its own, sampled at the joins, and moved
    (linearly in time) onto the ends `qa`, `qb` where it does not start and end there."""
    s = jnp.linspace(0.0, 1.0, segments + 1, dtype=qa.dtype)
    q, qd = jax.vmap(lambda t: guess.derivatives(t)[:2])(s * guess.duration)
    shift_a, shift_b = qa - q[0], qb - q[-1]
    s = s[:, None]
    q = q + (1 - s) * shift_a + s * shift_b
    v = qd * (guess.duration / duration) + (shift_b - shift_a) / duration
    return _Base(q, v)


def _guess(base: _Base, duration, bump, segments: int) -> _Shots:
    """The base path bent by `bump · sin(π t / T)`, sampled at the joins."""
    s = jnp.linspace(0.0, 1.0, segments + 1, dtype=bump.dtype)[:, None]
    q = base.q + jnp.sin(jnp.pi * s) * bump
    v = base.v + (jnp.pi / duration) * jnp.cos(jnp.pi * s) * bump
    return _Shots(q[1:-1], v[:-1])


def passive_bvp(
    model: AbstractRobotModel,
    qa,
    qb,
    duration,
    *,
    starts: int = 8,
    spread: float = 1.0,
    segments: int = 32,
    substeps: int = 32,
    tol: float = 1e-9,
    accuracy: float = 1e-6,
    max_steps: int = 300,
    seed: int = 0,
    guess: AbstractTrajectory | None = None,
) -> PassiveBVP:
    """The zero-torque motions from `qa` to `qb` that take exactly `duration` seconds
    (see the module notes): multiple shooting on the full dynamics from `starts`
    starts, `segments` segments of `substeps` RK4 steps each, converged when every join
    and the end meet to `tol` rad, at most `max_steps` Levenberg–Marquardt steps. A
    converged motion counts only if the integrator's error at the segments' ends
    (estimated by halving its step) is at most `accuracy` rad: a discrete flow far from
    the exact one is not a passive motion (`RESULTS.discretisation_error`: more
    `substeps`).

    `guess`: a motion to start from instead of the straight line (any trajectory, run
    over `duration` and moved onto the ends), the first start as it is and the others
    bent from it: a passive motion of a nearby duration continues its branch
    (`passive_bvp(..., guess=previous.trajectory())`).

    One compiled program per model structure, step count and number of starts: new
    ends, durations, seeds and guesses run it again.
    """
    if not isinstance(model, AbstractRobotModel):
        raise TypeError(
            "passive_bvp needs a robot model with dynamics (gaitgeo.AbstractRobotModel), "
            f"got {type(model).__name__}."
        )
    duration = check_duration(duration)
    for name, value, least in (
        ("starts", starts, 1),
        ("segments", segments, 1),
        ("substeps", substeps, 1),
        ("max_steps", max_steps, 1),
    ):
        if int(value) != value or value < least:
            raise ValueError(f"{name} must be an integer >= {least}, got {value!r}.")
    if not (tol > 0 and accuracy > 0 and spread >= 0):
        raise ValueError(
            f"tol and accuracy must be positive and spread non-negative, got {tol}, "
            f"{accuracy}, {spread}."
        )
    n = model.n_joints
    qa, qb = (jnp.asarray(x, duration.dtype) for x in (qa, qb))
    for name, x in (("qa", qa), ("qb", qb)):
        if x.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},) for this model, got {x.shape}.")
    bumps = jnp.asarray(_bumps(n, int(starts), float(spread), int(seed)), duration.dtype)
    if guess is None:
        base = _straight(qa, qb, duration, int(segments))
    elif isinstance(guess, AbstractTrajectory):
        base = _stretched(guess, qa, qb, duration, int(segments))
    else:
        raise TypeError(f"guess must be a trajectory, got {type(guess).__name__}.")
    return _passive_bvp(
        _Boundary(model, qa, qb, duration, int(substeps)),
        base,
        bumps,
        int(segments),
        jnp.asarray(tol, duration.dtype),
        jnp.asarray(accuracy, duration.dtype),
        int(max_steps),
    )


@eqx.filter_jit
def _passive_bvp(
    boundary: _Boundary, base: _Base, bumps, segments, tol, accuracy, max_steps
) -> PassiveBVP:
    count_trace("passive_bvp")
    model, T = boundary.model, boundary.duration
    # The solver's own tolerances sit below `tol`, which is checked on the residual.
    solver = optx.LevenbergMarquardt(rtol=1e-13, atol=1e-13)

    def solve(bump):
        guess = _guess(base, T, bump, segments)
        sol = optx.least_squares(
            _residual, solver, guess, args=boundary, max_steps=max_steps, throw=False
        )
        return sol.value, sol.stats["num_steps"]

    shots, iterations = jax.vmap(solve)(bumps)
    q, qd = jax.vmap(lambda s: _path(boundary, s))(shots)
    # The segments' end states are every `substeps`-th point of the grid.
    q_end, v_end = (x[:, boundary.substeps :: boundary.substeps] for x in (q, qd))
    miss = jax.vmap(lambda s, qe, ve: _miss(_joins(s, boundary, qe, ve)))(shots, q_end, v_end)
    converged = jnp.isfinite(miss) & (miss <= tol)
    error = jax.vmap(lambda s, qe, ve: _integration_error(boundary, s, qe, ve))(shots, q_end, v_end)
    accurate = converged & (error <= accuracy)
    qdd = jax.vmap(jax.vmap(model.forward_dynamics))(q, qd)
    placed = jax.vmap(lambda q: jax.vmap(model.within_limits)(q).all())(q)
    speeds = jnp.all(jnp.abs(qd) <= model.velocity_limits.astype(qd.dtype), axis=(1, 2))
    usable = accurate & placed & speeds
    kinetic = jax.vmap(jax.vmap(model.kinetic_energy))(q, qd).mean(axis=1)
    # The least kinetic energy among the usable starts, else among the converged ones.
    index = jnp.argmin(jnp.where(usable, kinetic, jnp.where(converged, 1e300, jnp.inf)))
    result = RESULTS.where(jnp.any(converged), RESULTS.successful, RESULTS.no_passive_motion)
    result = RESULTS.where(
        jnp.any(converged) & ~jnp.any(accurate), RESULTS.discretisation_error, result
    )
    result = RESULTS.where(
        jnp.any(accurate) & ~jnp.any(accurate & placed), RESULTS.joint_limits_exceeded, result
    )
    result = RESULTS.where(
        jnp.any(accurate & placed) & ~jnp.any(usable), RESULTS.effort_limits_exceeded, result
    )
    t = jnp.linspace(0.0, 1.0, q.shape[1], dtype=T.dtype) * T
    return PassiveBVP(t, q, qd, qdd, miss, error, converged, usable, iterations, index, result)


def _integration_error(boundary: _Boundary, shots: _Shots, q_end, v_end) -> Scalar:
    """The integrator's error at the segments' ends (`q_end`, `v_end`: the grid's),
    estimated by integrating each segment again at half the step from the same start
    (rad; velocities times the segment's duration): the distance of the discrete
    passive motion from the exact flow's, which the misses do not see."""
    segments = shots.v.shape[0]
    fine = _Boundary(
        boundary.model, boundary.qa, boundary.qb, boundary.duration, 2 * boundary.substeps
    )
    starts = boundary.starts(shots)
    halved = jax.vmap(lambda q, v: _shoot(fine, q, v, segments))(starts, shots.v)
    span = boundary.duration / segments
    gaps = (q_end - halved[0], span * (v_end - halved[1]))
    return jnp.max(jnp.stack([jnp.max(jnp.abs(g)) for g in gaps]))


def _path(boundary: _Boundary, shots: _Shots):
    """The whole grid `(segments · substeps + 1, n)`: the start, then every step of
    every segment from that segment's own start."""
    segments = shots.v.shape[0]
    h = boundary.step(segments)
    qs, vs = jax.vmap(lambda q, v: _segment(boundary.model, q, v, h, boundary.substeps))(
        boundary.starts(shots), shots.v
    )
    n = shots.v.shape[1]
    q = jnp.concatenate([boundary.qa[None], qs.reshape(-1, n)])
    v = jnp.concatenate([shots.v[:1], vs.reshape(-1, n)])
    return q, v
