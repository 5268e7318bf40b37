"""`Geodesic`, the result of every solve, and the `RESULTS` enumeration."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._custom_types import Array, BoolScalar, Config, IntScalar, Scalar
from ._trace import count_trace


class RESULTS(dfx.RESULTS):  # pyright: ignore[reportGeneralTypeIssues]
    """Result codes of gaitgeo solves, one per problem (so one per row under `vmap`).

    Extends `diffrax.RESULTS` (and through it `optimistix.RESULTS` and
    `lineax.RESULTS`), so codes from the ODE and nonlinear solvers are kept as they
    are. Compare only with members of this enumeration:
    `geodesic.result == gaitgeo.RESULTS.successful`.
    """

    metric_not_positive_definite = (
        "The metric is not positive definite somewhere along the path, or the path "
        "left the model's domain (for the inverted pendulum: leg length h <= 0). "
        "Check the boundary states, or the joint limits of the model."
    )
    joint_limits_exceeded = (
        "The path (or a boundary state) leaves the robot's joint position limits (the "
        "URDF's <limit lower upper>). The geodesic of the unconstrained metric between "
        "these states is not feasible for this robot: move the states away from the "
        "limits, or plan with a method that respects them."
    )
    energy_boundary_reached = (
        "The Jacobi-metric path (a passive motion at total energy H) reaches, or a boundary "
        "state lies at, V(q) >= H, where the robot cannot be with that energy. Raise the "
        "energy, or choose states below it."
    )
    no_passive_motion = (
        "No passive (zero-torque) motion between these states that takes the requested "
        "time was found: the Jacobi-metric search (passive_motion) found none on its branch "
        "within the searched energy range (widen energy_range), or no start of the "
        "shooting search (passive_bvp) converged (more starts, a wider spread). Or plan "
        "with torques."
    )
    effort_limits_exceeded = (
        "The minimum-effort motion needs joint speeds or torques beyond the robot's velocity "
        "or effort limits. Limits are checked on the optimum, not enforced: no motion with "
        "these boundary conditions that respects them is this cheap. Lengthen the duration, "
        "or relax the boundary velocities."
    )
    discretisation_error = (
        "The path's estimated discretisation error (see `Geodesic.error_estimate`) "
        "exceeds the tolerance. For shooting, use more steps (Shooting(steps=...)) or "
        "adaptive stepping (Shooting(steps=None)); for the energy method, more nodes or "
        "discretisation='hermite' (or accuracy=float('inf') for the discrete solution "
        "whatever its error)."
    )
    endpoint_mismatch = (
        "The solver stopped, but the path misses the target configuration `qb` by more "
        "than the tolerance (see `Geodesic.endpoint_error`). Try a better initial "
        "guess, a tighter ODE tolerance, or more iterations."
    )
    # New codes go last: sweep files store the integer codes.
    constraint_infeasible = (
        "The path's constraints cannot be met: a boundary state already violates one "
        "(a foot below the ground or inside an obstacle, a joint past its limit), or no "
        "path between the states keeps them (an obstacle the leg cannot pass). See "
        "`Geodesic.clearance` for the least margin and where it is."
    )


#: The quintic Hermite basis (from q, q', q'' at both ends of a unit interval), shared
#: by `Geodesic.evaluate` and the constrained method's samples between nodes.
QUINTIC_HERMITE = np.array(  # NumPy: importing gaitgeo must not start a JAX backend
    [
        # coefficients of t^0..t^5 for the six quintic Hermite basis functions
        [1.0, 0.0, 0.0, -10.0, 15.0, -6.0],
        [0.0, 1.0, 0.0, -6.0, 8.0, -3.0],
        [0.0, 0.0, 0.5, -1.5, 1.5, -0.5],
        [0.0, 0.0, 0.0, 10.0, -15.0, 6.0],
        [0.0, 0.0, 0.0, -4.0, 7.0, -3.0],
        [0.0, 0.0, 0.0, 0.5, -1.0, 0.5],
    ]
)


def result_code(result: RESULTS) -> Array:
    """The integer code of a `RESULTS` value, per element (what sweep files store): the
    one leaf of its pytree."""
    (code,) = jax.tree_util.tree_leaves(result)
    return jnp.asarray(code, jnp.int32)


#: The name of each integer code. equinox has no public way to list an enumeration's
#: members; this is gaitgeo's one use of its `_name_to_item`.
#: (NumPy, not JAX: importing gaitgeo must not start a JAX backend, see `use_cpu_devices`.)
RESULT_NAMES = {
    int(np.asarray(jax.tree_util.tree_leaves(item)[0])): name
    for name, item in RESULTS._name_to_item.items()
}


def monomials(t, k: int):
    # Integer powers (`lax.integer_pow`): differentiable at t = 0, unlike `t ** arange`.
    return jnp.stack([jnp.ones_like(t)] + [t**i for i in range(1, k)])


class Geodesic(eqx.Module):
    """A path `q(s)`, `s ∈ [0, 1]`, between two configurations, with diagnostics.

    Every solve in gaitgeo returns one. It is a pytree: it comes out of `jax.jit` and
    `jax.vmap` (then every field has a leading batch axis), and `jax.grad` flows
    through `length`, `energy`, `q`, `v` and `v0`.

    **Fields:**

    - `s`: the nodes, shape `(nodes,)`, from 0 to 1.
    - `q`: configurations at the nodes, shape `(nodes, n)`.
    - `v`: velocities `dq/ds` at the nodes, shape `(nodes, n)`.
    - `a`: accelerations `d²q/ds²` at the nodes, shape `(nodes, n)` (these make
        [`gaitgeo.Geodesic.evaluate`][] fifth-order accurate between nodes).
    - `v0`: the initial velocity `dq/ds` at `s = 0`, shape `(n,)`.
    - `length`: `L = ∫ √(q'ᵀ M q') ds`.
    - `energy`: `E = ∫ q'ᵀ M q' ds` (the paper's `ds²`, without the ½). On a geodesic
        the speed is constant and `E = L²`. For a motion timed uniformly over a
        duration `T`, the kinetic energy is the constant `E / (2 T²)`.
    - `endpoint_error`: max-norm distance between the path's end `q(1)` and the target
        `qb`, measured on the returned path (zero by construction for the energy
        method, whose end nodes are clamped; zero for [`gaitgeo.exp_map`][]).
    - `error_estimate`: an estimate of the max-norm error of the nodes `q` against the
        exact geodesic, from the method's own discretisation (step halving for
        fixed-step shooting; zero where the flow is adaptive and controlled by its
        tolerances instead).
    - `iterations`: outer iterations of the method (for shooting, the number of
        accurate integrations in the corrector; for the energy method, optimiser
        steps; 0 for `exp_map`).
    - `evaluations`: evaluations of the geodesic equation's right-hand side this
        element took, counted by fixed-step shooting (predictor, Jacobians and
        corrector; the default method's rescue added); 0 where not counted (the energy
        method, adaptive flows, `exp_map`). Under `vmap` a batch does the work of its
        most demanding element in each loop.
    - `result`: a [`gaitgeo.RESULTS`][] code.
    - `success`: `result == RESULTS.successful`: the path joins `qa` to `qb` to the
        method's stated tolerance and stays where the metric is positive definite.
    - `clearance`, `clearance_s`, `active`: for a path planned with constraints
        ([`gaitgeo.ConstrainedEnergy`][]), the least margin over a dense resampling
        (in the constraints' units, m for a clearance), the `s` where it occurs, and
        which nodes the constraints hold (`(nodes,)`, true where the path touches the
        boundary); `None` for the unconstrained methods.
    """

    s: Array
    q: Array
    v: Array
    a: Array
    v0: Config
    length: Scalar
    energy: Scalar
    endpoint_error: Scalar
    error_estimate: Scalar
    iterations: IntScalar
    evaluations: IntScalar
    result: RESULTS
    success: BoolScalar
    clearance: Scalar | None = None
    clearance_s: Scalar | None = None
    active: Array | None = None

    def __getitem__(self, index) -> "Geodesic":
        """Index a batch of geodesics (from `vmap`): `geodesics[i]` is the i-th one."""
        if self.q.ndim < 3:
            raise IndexError("This Geodesic is not batched; there is nothing to index.")
        return jax.tree.map(lambda x: x[index], self)

    def evaluate(self, s: Array) -> Array:
        """The configuration `q(s)` at any `s ∈ [0, 1]` (scalar or array of any shape).

        Quintic Hermite interpolation of `q`, `v` and `a` between the two nearest
        nodes: the interpolation error is `O(h⁶)` for node spacing `h`, far below
        the solver tolerances at the default number of nodes. Returns shape
        `s.shape + (n,)`. Works on a single geodesic; for a batch, `jax.vmap` it.
        """
        s = jnp.asarray(s, dtype=self.s.dtype)
        if self.q.ndim != 2:
            raise ValueError(
                "Geodesic.evaluate works on one geodesic; for a batch use "
                "jax.vmap(lambda g: g.evaluate(s))(geodesics)."
            )
        out = _evaluate(self, s.reshape(-1))
        return out.reshape(s.shape + (self.q.shape[-1],))

    def _evaluate_one(self, s: Scalar) -> Config:
        nodes = self.s
        k = jnp.clip(jnp.searchsorted(nodes, s, side="right") - 1, 0, nodes.shape[0] - 2)
        h = nodes[k + 1] - nodes[k]
        t = (s - nodes[k]) / h
        powers = monomials(t, 6)
        basis = jnp.asarray(QUINTIC_HERMITE, dtype=t.dtype) @ powers
        return (
            basis[0] * self.q[k]
            + basis[1] * h * self.v[k]
            + basis[2] * h**2 * self.a[k]
            + basis[3] * self.q[k + 1]
            + basis[4] * h * self.v[k + 1]
            + basis[5] * h**2 * self.a[k + 1]
        )


@eqx.filter_jit
def _evaluate(geodesic: Geodesic, s: Array) -> Array:
    """[`Geodesic.evaluate`][gaitgeo.Geodesic.evaluate] at a flat array of `s`, compiled
    (one small program per number of nodes and of points; uncompiled, a plot's 201
    points took ~0.35 s op by op)."""
    count_trace("geodesic_evaluate")
    return jax.vmap(geodesic._evaluate_one)(s)
