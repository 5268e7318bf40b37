"""Jacobi-metric geodesics: the robot's passive (zero-torque) motions at a fixed energy.

Maupertuis' principle: the motions of `L = ½ q̇ᵀM(q)q̇ − V(q)` with total energy `H`
are, as paths, the geodesics of the Jacobi metric `g_H(q) = 2 (H − V(q)) M(q)` on the
region `V(q) < H`, where the robot can be with that energy.

**Convention (time).** gaitgeo's solvers return a geodesic `q(σ)`, `σ ∈ [0, 1]`, of
constant speed `ℓ = Geodesic.length` in `g_H`. Along the physical motion
`½ q̇ᵀMq̇ = H − V`, so the Jacobi arc length is `ds = 2 (H − V) dt`, and the physical
time is `dt = ℓ dσ / (2 (H − V(q(σ))))`. [`JacobiTrajectory`][] applies it.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._ahead import Program
from .._checks import check_duration
from .._custom_types import Array, Config, Scalar
from .._geometry.metric import Metric
from .._solution import RESULTS, Geodesic
from .._solve import solve_geodesic
from .._solver.shooting import Shooting
from .._trace import count_trace
from ..models._base import AbstractRobotModel, as_metric
from .trajectory import AbstractTrajectory, derivatives3

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(8)


def _jacobi_fn(q, params):
    inner, model, energy = params
    return (2.0 * (energy - model.potential_energy(q))) * inner(q)


def _jacobi_domain(q, params):
    inner, model, energy = params
    ok = model.potential_energy(q) < energy
    if inner.domain is not None:
        ok = ok & jnp.asarray(inner.domain(q, inner.params), bool)
    return ok


def jacobi_metric(model: AbstractRobotModel, energy) -> Metric:
    """The Jacobi metric `2 (H − V(q)) M(q)` of `model` at total energy `H = energy` (J).

    Its geodesics are the model's passive motions (zero joint torque, gravity acting)
    with energy `H`; solve them with any gaitgeo method
    (`solve_geodesic(jacobi_metric(leg, H), qa, qb)`) and time them with
    [`JacobiTrajectory`][]. Its domain is `V(q) < H` (and the model's own domain; its
    position limits are kept): a path that reaches `V = H` is reported as
    `RESULTS.metric_not_positive_definite`, never returned as a success.
    Differentiable in `energy` and in the model's parameters.
    """
    if not isinstance(model, AbstractRobotModel):
        raise TypeError(
            f"jacobi_metric needs a robot model with a potential energy "
            f"(gaitgeo.AbstractRobotModel), got {type(model).__name__}."
        )
    inner = as_metric(model)
    energy = jnp.asarray(energy, jnp.result_type(float))
    return Metric(_jacobi_fn, (inner, model, energy), domain=_jacobi_domain, limits=inner.limits)


def _time_density(geodesic: Geodesic, model, energy, s: Scalar) -> Scalar:
    """`dt/dσ = ℓ / (2 (H − V(q(σ))))`."""
    return geodesic.length / (2.0 * (energy - model.potential_energy(geodesic._evaluate_one(s))))


class JacobiTrajectory(AbstractTrajectory):
    """A Jacobi-metric geodesic traversed in physical time: the passive motion.

    `t(σ) = ∫₀^σ ℓ / (2 (H − V(q(u)))) du` (Gauss–Legendre, 8 points between
    consecutive nodes of the geodesic), `duration = t(1)`; `σ(t)` is found by Newton's
    method on `t(σ)` and its time derivatives follow from `dσ/dt = 2 (H − V)/ℓ`, so
    `q̇, q̈, q⃛` are exact and the trajectory is differentiable in the geodesic, the
    model and `H`. Along it `½ q̇ᵀMq̇ + V = H`, and the model's inverse dynamics with
    gravity vanish (to the solve's tolerance): the tests check both.

    **Arguments:**

    - `geodesic`: a geodesic of `jacobi_metric(model, energy)` (one, not a batch).
    - `model`: the robot model.
    - `energy`: its total energy `H` (J).
    """

    geodesic: Geodesic
    model: AbstractRobotModel
    energy: Scalar
    node_times: Array
    duration: Scalar

    def __init__(self, geodesic: Geodesic, model: AbstractRobotModel, energy):
        if geodesic.q.ndim != 2:
            raise ValueError("JacobiTrajectory takes one geodesic, not a batch: index it first.")
        if not isinstance(model, AbstractRobotModel):
            raise TypeError(f"JacobiTrajectory needs a robot model, got {type(model).__name__}.")
        self.geodesic = geodesic
        self.model = model
        self.energy = jnp.asarray(energy, geodesic.q.dtype)
        self.node_times = _node_times(geodesic, model, self.energy)
        self.duration = self.node_times[-1]

    def _segment_time(self, k, s):
        """`t(s)` for `s` in the interval `[s_k, s_{k+1}]` of the geodesic's nodes."""
        s0 = self.geodesic.s[k]
        half = 0.5 * (s - s0)
        x = jnp.asarray(_GAUSS_X, s.dtype)
        w = jnp.asarray(_GAUSS_W, s.dtype)
        f = jax.vmap(lambda u: _time_density(self.geodesic, self.model, self.energy, u))(
            s0 + half * (x + 1.0)
        )
        return self.node_times[k] + half * jnp.dot(w, f)

    def path_parameter(self, t: Scalar) -> Scalar:
        """`σ(t)`, the geodesic's parameter at time `t` (s)."""
        nodes = self.geodesic.s
        k = jnp.clip(jnp.searchsorted(self.node_times, t, side="right") - 1, 0, nodes.shape[0] - 2)
        t0, t1 = self.node_times[k], self.node_times[k + 1]
        guess = nodes[k] + (nodes[k + 1] - nodes[k]) * (t - t0) / (t1 - t0)
        fixed = jax.lax.stop_gradient((self, t, k))

        def newton(_, s):
            traj, tt, kk = fixed
            density = _time_density(traj.geodesic, traj.model, traj.energy, s)
            return s - (traj._segment_time(kk, s) - tt) / density

        s = jax.lax.fori_loop(0, 8, newton, jax.lax.stop_gradient(guess))
        # One differentiable Newton step at the root: exact first derivatives in `t`
        # and every parameter (the implicit function theorem); higher time derivatives
        # come from `derivatives`, not from differentiating this.
        density = _time_density(self.geodesic, self.model, self.energy, s)
        return s - (self._segment_time(k, s) - t) / density

    def position(self, t: Scalar) -> Config:
        return self.geodesic._evaluate_one(self.path_parameter(t))

    def derivatives(self, t: Scalar):
        """`(q, q̇, q̈, q⃛)`: `σ̇ = g(σ) = 2 (H − V(q(σ)))/ℓ`, `σ̈ = g′g`,
        `σ⃛ = g″g² + g′²g`, and the chain rule along the geodesic."""
        t = jnp.asarray(t, self.duration.dtype)
        s = self.path_parameter(t)

        def g(u):
            return 1.0 / _time_density(self.geodesic, self.model, self.energy, u)

        g0, dg, ddg, _ = derivatives3(g, s)
        sd = g0
        sdd = dg * g0
        sddd = ddg * g0**2 + dg**2 * g0
        q, qs, qss, qsss = derivatives3(self.geodesic._evaluate_one, s)
        qd = qs * sd
        qdd = qss * sd**2 + qs * sdd
        qddd = qsss * sd**3 + 3 * qss * sd * sdd + qs * sddd
        return q, qd, qdd, qddd


@eqx.filter_jit
def _node_times(geodesic, model, energy):
    count_trace("jacobi_node_times")
    s = geodesic.s
    x = jnp.asarray(_GAUSS_X, s.dtype)
    w = jnp.asarray(_GAUSS_W, s.dtype)

    def interval(a, b):
        u = 0.5 * (a + b) + 0.5 * (b - a) * x
        f = jax.vmap(lambda v: _time_density(geodesic, model, energy, v))(u)
        return 0.5 * (b - a) * jnp.dot(w, f)

    pieces = jax.vmap(interval)(s[:-1], s[1:])
    return jnp.concatenate([jnp.zeros(1, s.dtype), jnp.cumsum(pieces)])


def solve_passive(model: AbstractRobotModel, qa, qb, energy, method=None) -> Geodesic:
    """The Jacobi-metric geodesic from `qa` to `qb` at total energy `energy` (J): the
    path of the passive motion with that energy (time it with [`JacobiTrajectory`][]).

    Like `solve_geodesic(jacobi_metric(model, energy), qa, qb, method, throw=False)`,
    with the result `energy_boundary_reached` where an end or the path reaches
    `V(q) ≥ H` (no motion with that energy gets there).
    """

    geo = solve_geodesic(jacobi_metric(model, energy), qa, qb, method, throw=False)
    result = passive_result(geo, model, jnp.asarray(energy, geo.q.dtype), qa, qb)
    return eqx.tree_at(lambda g: (g.result, g.success), geo, (result, result == RESULTS.successful))


def passive_result(geodesic: Geodesic, model, energy, qa=None, qb=None) -> RESULTS:
    """`geodesic.result`, with `energy_boundary_reached` where the path (or an end)
    reaches `V(q) ≥ H` (the Jacobi metric degenerates there)."""
    qs = geodesic.q
    if qa is not None:
        qs = jnp.concatenate([qs, jnp.stack([jnp.asarray(qa), jnp.asarray(qb)]).astype(qs.dtype)])
    v = jax.vmap(model.potential_energy)(qs)
    reached = jnp.any(v >= energy) | jnp.any(~jnp.isfinite(v))
    boundary = (geodesic.result == RESULTS.metric_not_positive_definite) & reached
    return RESULTS.where(boundary, RESULTS.energy_boundary_reached, geodesic.result)


class PassiveMotion(eqx.Module):
    """The passive motion between two configurations in a given time: see
    [`passive_motion`][]. `geodesic` is the Jacobi-metric geodesic at `energy` (J),
    `duration` its physical duration (s), `result` a `RESULTS` code and `success`
    whether it is `successful`; `trajectory()` times it."""

    geodesic: Geodesic
    model: AbstractRobotModel
    energy: Scalar
    duration: Scalar
    iterations: Array
    result: RESULTS
    success: Array

    def trajectory(self) -> JacobiTrajectory:
        return JacobiTrajectory(self.geodesic, self.model, self.energy)

    def as_geodesic(self) -> Geodesic:
        """The Jacobi-metric geodesic with the motion's own `result` and `success`: a
        geodesic solved at an energy whose duration misses the one asked for is not a
        passive motion that takes it."""
        return eqx.tree_at(
            lambda g: (g.result, g.success), self.geodesic, (self.result, self.success)
        )


def passive_motion(
    model: AbstractRobotModel,
    qa,
    qb,
    duration,
    *,
    method=None,
    energy_range=(1e-4, 1e4),
    tol: float = 1e-9,
    max_steps: int = 80,
) -> PassiveMotion:
    """The zero-torque motion from `qa` to `qb` in `duration` seconds, if one exists.

    Searches the total energy `H` by bisection on `log(H − V*)`, `V* = max(V(qa),
    V(qb))`, over `V* + energy_range · K`, with `K = Δqᵀ M Δq / (2 T²)` the kinetic
    energy of the straight line at the mean speed: each evaluation solves the
    Jacobi-metric geodesic at `H` (`method`, default `Shooting()`) and times it. A
    higher energy gives a faster motion, so `T(H)` decreases along the branch the
    solver follows; an energy at which the solve fails (the path reaches `V = H`)
    counts as too slow.

    The result's code is `successful` when `|T(H) − duration| ≤ tol · duration`,
    `no_passive_motion` when the range holds no root (the duration is longer than
    the slowest passive motion found, or shorter than the fastest), or the
    geodesic's own failure. `H` is not differentiated (it is found by bisection).
    """

    return passive_motion_program(
        model, qa, qb, duration, method=method, energy_range=energy_range, tol=tol,
        max_steps=max_steps,
    )()  # fmt: skip


def passive_motion_program(
    model: AbstractRobotModel,
    qa,
    qb,
    duration,
    *,
    method=None,
    energy_range=(1e-4, 1e4),
    tol: float = 1e-9,
    max_steps: int = 80,
) -> Program:
    """The program that [`gaitgeo.passive_motion`][] runs for these arguments (the
    same ones, with the same defaults), not run: `.compile()` compiles it ahead (a
    [`gaitgeo.CompileAhead`][] thread), `()` runs it."""
    duration = check_duration(duration)
    lo, hi = (float(x) for x in energy_range)
    if not 0 < lo < hi:
        raise ValueError(f"energy_range must satisfy 0 < low < high, got {energy_range}.")
    method = Shooting() if method is None else method
    qa, qb = jnp.asarray(qa, duration.dtype), jnp.asarray(qb, duration.dtype)
    return Program(_passive_motion, (model, qa, qb, duration, method, lo, hi, tol, max_steps))


class _Bisection(eqx.Module):
    """The energy search's loop state: the bracket `[a, b]` in `log(H − V*)`, the point
    reported (its `energy`, `geo` and duration `t`), the durations at the range's ends
    and the pass `k` (0 and 1 time the ends, then bisection)."""

    a: Array
    b: Array
    energy: Array
    geo: Geodesic
    t: Array
    t_lo: Array
    t_hi: Array
    k: Array


@eqx.filter_jit
def _passive_motion(model, qa, qb, duration, method, lo, hi, tol, max_steps):

    count_trace("passive_motion")
    v_star = jnp.maximum(model.potential_energy(qa), model.potential_energy(qb))
    dq = qb - qa
    scale = jnp.dot(dq, as_metric(model)(0.5 * (qa + qb)) @ dq) / (2.0 * duration**2)
    scale = jnp.maximum(scale, jnp.finfo(duration.dtype).tiny)

    def at(x):
        energy = v_star + scale * jnp.exp(x)
        geo = solve_geodesic(jacobi_metric(model, energy), qa, qb, method, throw=False)
        times = _node_times(geo, model, energy)
        t = jnp.where(geo.success, times[-1], jnp.inf)
        return energy, geo, t

    x_lo, x_hi = jnp.log(jnp.asarray(lo, duration.dtype)), jnp.log(jnp.asarray(hi, duration.dtype))
    # One loop, so that the program holds one copy of the geodesic solve (four copies,
    # one per call site, took 11.5 s of compilation on the paper's leg): its first two
    # passes time the ends of the range, the others bisect. The point reported is the
    # low end until the first bisection, then the last midpoint.
    at_shape = jax.eval_shape(at, x_lo)
    blank = jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), at_shape)

    def bracketed(state):
        return (state.t_lo >= duration) & (state.t_hi <= duration)

    def cond(state):
        ends = state.k < 2
        far = jnp.abs(state.t - duration) > tol * duration
        return ends | (bracketed(state) & (state.k - 2 < max_steps) & far)

    def body(state):
        k = state.k
        x_new = jnp.where(k == 0, x_lo, jnp.where(k == 1, x_hi, 0.5 * (state.a + state.b)))
        energy, geo, t = at(x_new)
        bisecting = k >= 2
        slow = t > duration  # too slow: more energy

        def reported(old, new):  # the high end is timed, not reported
            return jnp.where(k == 1, old, new)

        return _Bisection(
            a=jnp.where(bisecting & slow, x_new, state.a),
            b=jnp.where(bisecting & ~slow, x_new, state.b),
            energy=reported(state.energy, energy),
            geo=jax.tree.map(reported, state.geo, geo),
            t=reported(state.t, t),
            t_lo=jnp.where(k == 0, t, state.t_lo),
            t_hi=jnp.where(k == 1, t, state.t_hi),
            k=k + 1,
        )

    inf = jnp.asarray(jnp.inf, duration.dtype)
    init = _Bisection(x_lo, x_hi, *blank, inf, inf, jnp.array(0))
    state = jax.lax.while_loop(cond, body, init)
    energy, geo, t, iterations = state.energy, state.geo, state.t, state.k - 2
    result = passive_result(geo, model, energy, qa, qb)
    result = RESULTS.where(bracketed(state), result, RESULTS.no_passive_motion)
    converged = jnp.abs(t - duration) <= tol * duration
    result = RESULTS.where(
        (result == RESULTS.successful) & ~converged, RESULTS.no_passive_motion, result
    )
    return PassiveMotion(
        geodesic=geo,
        model=model,
        energy=energy,
        duration=t,
        iterations=iterations,
        result=result,
        success=result == RESULTS.successful,
    )
