"""Fixed-step explicit Runge–Kutta flows of the geodesic equation, as plain `lax.scan`s.

Shooting spends nearly all of its time integrating one short, smooth geodesic per
problem. For that job a fixed number of steps of a high-order method beats adaptive
stepping: on the swing-leg problems eight steps of Dormand–Prince 8(7) give endpoint
errors of ~1e-11 at a quarter of the cost of diffrax's adaptive loop at rtol 1e-10
(`benchmarks/bvp_throughput.py` measures both), and a `scan` of a fixed length is
differentiable in both modes without a custom rule. The accuracy is not assumed: the
solver compares the flow at `steps` with the flow at `steps // 2` (step halving) and
reports the estimate.

The Butcher tableaux are diffrax's own (`diffrax.Dopri8.tableau`, ...), read once at
import as NumPy constants; the classical RK4 tableau, which diffrax does not ship, is
written out here for the cheap predictor flow.
"""

import math

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, Config, Velocity
from .._geometry.connection import geodesic_acceleration
from .._geometry.metric import Metric


class Tableau(eqx.Module):
    """An explicit Runge–Kutta scheme: `a` (rows of the strictly lower Butcher matrix),
    weights `b`, optional embedded error weights `b_error`, order, and whether its last
    stage is evaluated at the step's result (first-same-as-last)."""

    a: tuple[tuple[float, ...], ...] = eqx.field(static=True)
    b: tuple[float, ...] = eqx.field(static=True)
    order: int = eqx.field(static=True)
    b_error: tuple[float, ...] | None = eqx.field(static=True, default=None)
    fsal: bool = eqx.field(static=True, default=False)

    @property
    def stages(self) -> int:
        return len(self.b)

    def matrix(self) -> np.ndarray:
        out = np.zeros((self.stages, self.stages))
        for i, row in enumerate(self.a):
            out[i, : len(row)] = row
        return out


def tableau_of(solver) -> Tableau:
    """The tableau of a diffrax explicit Runge–Kutta solver (`diffrax.Dopri8()`, ...)."""
    if isinstance(solver, Tableau):
        return solver
    if not isinstance(solver, dfx.AbstractERK):
        raise TypeError(
            "A fixed-step flow needs an explicit Runge–Kutta solver from diffrax "
            f"(Dopri8, Tsit5, Dopri5, ...), got {type(solver).__name__}."
        )
    t = solver.tableau

    def floats(x):
        return tuple(float(v) for v in np.asarray(x, dtype=float))

    rows = ((),) + tuple(floats(r) for r in t.a_lower)
    b = floats(t.b_sol)
    # First-same-as-last: the last row of `a` is `b`, so the last stage is the next
    # step's first and need not be evaluated twice.
    fsal = bool(t.fsal) and np.allclose(rows[-1], b[:-1]) and b[-1] == 0.0
    return Tableau(a=rows, b=b, order=solver.order(None), b_error=floats(t.b_error), fsal=fsal)


RK4 = Tableau(a=((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)), b=(1 / 6, 1 / 3, 1 / 3, 1 / 6), order=4)


class GeodesicField(eqx.Module):
    """`(q, v) -> (v, −Γ(q)(v, v))`; an inactive element (bad input) gets the zero field."""

    metric: Metric
    active: Array

    def __call__(self, q: Config, v: Velocity):
        a = geodesic_acceleration(self.metric, q, v)
        return jnp.where(self.active, v, 0.0), jnp.where(self.active, a, 0.0)


def _step(field, q, v, k_first, h, tab: Tableau, unroll: bool):
    """One step by the "accumulating" form of explicit RK: stage `i`'s input `Y_i` starts
    at `y` and receives `h a_ji k_i` as soon as `k_i` is known. As a `lax.scan` over
    stages the step holds one copy of the vector field (small programs, fast compiles);
    `unroll=True` writes the stages out (faster to run, slower to compile).

    Returns `(q1, v1, k_last, err)`: `k_last` the field at `(q1, v1)` when the tableau is
    first-same-as-last (else `k_first` unchanged), `err` the embedded max-norm error
    estimate of `q` over the step (0 without embedded weights).
    """
    s = tab.stages
    a = jnp.asarray(tab.matrix(), q.dtype)
    b = jnp.asarray(tab.b, q.dtype)
    be = jnp.asarray(np.zeros(s) if tab.b_error is None else tab.b_error, q.dtype)
    first = 1 if tab.fsal else 0  # stage 0 comes from the previous step
    yq = jnp.broadcast_to(q, (s,) + q.shape)
    yv = jnp.broadcast_to(v, (s,) + v.shape)
    acc = (q, v, jnp.zeros_like(q))
    if tab.fsal:
        kq, kv = k_first
        yq = yq + h * a[:, 0][:, None] * kq
        yv = yv + h * a[:, 0][:, None] * kv
        acc = (q + h * b[0] * kq, v + h * b[0] * kv, h * be[0] * kq)

    def stage(carry, i):
        yq, yv, (aq, av, ae) = carry
        kq, kv = field(yq[i], yv[i])
        col = a[:, i][:, None]
        yq = yq + h * col * kq
        yv = yv + h * col * kv
        bi, bei = b[i], be[i]
        acc = (aq + h * bi * kq, av + h * bi * kv, ae + h * bei * kq)
        return (yq, yv, acc), (kq, kv)

    carry = (yq, yv, acc)
    if unroll:
        ks = []
        for i in range(first, s):
            carry, k = stage(carry, i)
            ks.append(k)
        last = ks[-1]
    else:
        carry, (kqs, kvs) = jax.lax.scan(stage, carry, jnp.arange(first, s))
        last = (kqs[-1], kvs[-1])
    _, _, (q1, v1, e) = carry
    if tab.fsal:
        # The last stage was evaluated at the step's result: y_{S-1} = y + h Σ b_j k_j.
        return q1, v1, last, jnp.max(jnp.abs(e))
    return q1, v1, k_first, jnp.max(jnp.abs(e))


def rk_flow(
    field,
    q0: Config,
    v0: Velocity,
    steps: int,
    tableau: Tableau,
    *,
    save: bool,
    unroll: bool = False,
):
    """Integrate `steps` equal steps on `s ∈ [0, 1]`.

    Returns `(q1, v1, err)` at `s = 1`, or with `save=True` `(qs, vs, accs, err)` at
    all `steps + 1` step points, shapes `(steps + 1, n)` (`accs` is `q''`, free for a
    first-same-as-last tableau). `err` is the sum over steps of the
    embedded local error estimates of `q` (zero if the tableau has none): for
    Dormand–Prince 8(7) it estimates the error of the embedded seventh-order solution,
    an overestimate of the eighth-order solution's.
    """
    h = 1.0 / steps
    k0 = field(q0, v0) if tableau.fsal else (jnp.zeros_like(q0), jnp.zeros_like(v0))

    def body(carry, _):
        q, v, k, err = carry
        q, v, k, e = _step(field, q, v, k, h, tableau, unroll)
        return (q, v, k, err + e), ((q, v, k[1]) if save else None)

    init = (q0, v0, k0, jnp.zeros((), q0.dtype))
    (q1, v1, _, err), ys = jax.lax.scan(body, init, None, length=steps)
    if not save:
        return q1, v1, err
    qs = jnp.concatenate([q0[None], ys[0]])
    vs = jnp.concatenate([v0[None], ys[1]])
    if tableau.fsal:  # the field at every step point came with the steps
        accs = jnp.concatenate([k0[1][None], ys[2]])
    else:
        accs = jax.vmap(field)(qs, vs)[1]
    return qs, vs, accs, err


def _resample_weights(steps: int, nodes: int) -> np.ndarray:
    """`W[d, j, c, k]`: the `d`-th derivative in `s` (d = 0, 1, 2) at output node `j` of
    the local interpolant is `Σ_{c,k} W[d, j, c, k] · D_c[k]`, with `D_c[k]` the `c`-th
    derivative (c = 0, 1, 2: q, q', q'') at step point `k`.

    On the step `[k, k+1]` holding node `j` the interpolant is the degree-7 polynomial
    matching `q, q', q''` at both ends and `q, q'` at the next step point out (`k − 1`,
    or `k + 2` on the first step): a Hermite–Birkhoff interpolant, error `O(h⁸)`, that
    needs no third derivative. Built in NumPy: the nodes are static, so resampling is
    one constant contraction.
    """
    h = 1.0 / steps
    out = np.zeros((3, nodes, 3, steps + 1))
    for j, s in enumerate(np.linspace(0.0, 1.0, nodes)):
        k = min(int(np.floor(s * steps)), steps - 1)
        t = s * steps - k  # local coordinate: step point k at 0, k + 1 at 1
        # (point offset, derivative order) of the eight conditions
        extra = -1 if k > 0 else 2
        if steps == 1:
            conditions = [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2)]
        else:
            conditions = [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2), (extra, 0), (extra, 1)]
        degree = len(conditions)
        lhs = np.zeros((degree, degree))
        for r, (x, c) in enumerate(conditions):
            for p in range(c, degree):
                lhs[r, p] = math.factorial(p) / math.factorial(p - c) * float(x) ** (p - c)
        inv = np.linalg.inv(lhs)  # polynomial coefficients = inv @ (scaled data)
        for d in range(3):
            powers = (
                np.array(
                    [
                        math.factorial(p) / math.factorial(p - d) * t ** (p - d) if p >= d else 0.0
                        for p in range(degree)
                    ]
                )
                / h**d
            )
            weights = inv.T @ powers
            for (x, c), w in zip(conditions, weights):
                out[d, j, c, k + x] += w * h**c  # data in local units: h^c D_c
    return out


def resample(qs: Array, vs: Array, accs: Array, nodes: int):
    """Resample a path known at equally spaced step points (`q`, `q'`, `q''` there) onto
    `nodes` equally spaced nodes; returns `(q, q', q'')` there (see
    [`_resample_weights`][]: degree-7 Hermite–Birkhoff, error `O(h⁸)`)."""
    steps = qs.shape[0] - 1
    w = jnp.asarray(_resample_weights(steps, nodes), qs.dtype)
    out = jnp.einsum("djck,ckn->djn", w, jnp.stack([qs, vs, accs]))
    return out[0], out[1], out[2]
