"""A dynamically consistent centre of mass: preview control of the zero-moment point
(Kajita et al. 2003, in Katayama's integral form).

The cart-table model: a centre of mass at constant height `z_c` with horizontal
position `x`, whose zero-moment point is `p = x − (z_c / g) ẍ`. In discrete time (step
`dt`, jerk `u` the input) the state `(x, ẋ, ẍ)` moves by `A` and `B`; the controller
minimises `Σ Q_e e_k² + R u_k²` over an infinite horizon, `e = p − p_ref` summed (the
integral action), and looks `preview` seconds ahead of the reference. Its gains come
from the discrete Riccati equation, iterated to its fixed point in JAX, so the COM is
differentiable in the reference, the height and the weights."""

import functools
import math

import jax
import jax.numpy as jnp

from .._custom_types import Array
from ..models._base import GRAVITY
from .com import COMPlan

#: Riccati iterations: the recursion contracts by the closed loop's spectral radius
#: squared each step (about 0.97 at 5 ms, so 1e-9 after ~700); the test checks the fixed
#: point's residual.
_RICCATI_STEPS = 3000


def _system(dt, height, gravity, dtype):
    """The cart-table model's `A`, `B`, `C` at sampling step `dt` (traced or not)."""
    dt = jnp.asarray(dt, dtype)
    one, zero = jnp.ones((), dtype), jnp.zeros((), dtype)
    A = jnp.stack(
        [
            jnp.stack([one, dt, dt * dt / 2]),
            jnp.stack([zero, one, dt]),
            jnp.stack([zero, zero, one]),
        ]
    )
    B = jnp.stack([dt**3 / 6, dt * dt / 2, dt])[:, None]
    C = jnp.stack([one, zero, -height / gravity])[None, :]
    return A, B, C


def _gains(A, B, C, qe, r, preview_steps: int):
    """Katayama's augmented system, its Riccati fixed point `P`, and the gains: the
    integral `Gi`, the state `Gx` `(3,)`, and the preview `Gd` `(preview_steps,)`."""
    dtype = A.dtype
    At = jnp.block([[jnp.ones((1, 1), dtype), C @ A], [jnp.zeros((3, 1), dtype), A]])
    Bt = jnp.concatenate([C @ B, B])
    It = jnp.zeros((4, 1), dtype).at[0, 0].set(1.0)
    Q = jnp.zeros((4, 4), dtype).at[0, 0].set(qe)

    def riccati(P, _):
        S = r + (Bt.T @ P @ Bt)[0, 0]
        K = (Bt.T @ P @ At) / S
        return Q + At.T @ P @ At - At.T @ P @ Bt @ K, None

    P, _ = jax.lax.scan(riccati, Q, None, length=_RICCATI_STEPS)
    S = r + (Bt.T @ P @ Bt)[0, 0]
    K = ((Bt.T @ P @ At) / S)[0]
    closed = At - Bt @ K[None, :]

    def preview(X, _):
        return closed.T @ X, ((Bt.T @ X) / S)[0, 0]

    _, gd = jax.lax.scan(preview, -closed.T @ P @ It, None, length=preview_steps - 1)
    gd = jnp.concatenate([-K[:1], gd])
    return K[0], K[1:], gd, P


#: Kajita et al.'s (2003) preview horizon (s) and weights.
PREVIEW, QE, R = 1.6, 1.0, 1e-6


def preview_com(
    zmp_reference: Array,
    dt: float,
    height,
    *,
    gravity=GRAVITY,
    preview: float = PREVIEW,
    qe: float = QE,
    r: float = R,
    start: Array | None = None,
) -> COMPlan:
    """The COM whose cart-table zero-moment point tracks `zmp_reference` `(N, 2)`
    (sampled every `dt` s) at COM height `height` (m), by preview control looking
    `preview` s ahead (Kajita 2003: 1.6 s, `Q_e = 1`, `R = 1e-6`). The reference is held
    at its last value beyond its end. Starts at rest at `start` (default: the
    reference's first point). Compiled once per `⌈preview / dt⌉` and reference
    length (a new height, gravity, weight or plan reuses it), jittable, vmappable and
    differentiable in the reference, the height and `qe`, `r`."""
    ref = jnp.asarray(zmp_reference)
    if ref.ndim != 2 or ref.shape[1] != 2:
        raise ValueError(f"preview_com: zmp_reference must be (N, 2); got shape {ref.shape}.")
    if not dt > 0 or not preview > dt:
        raise ValueError(f"preview_com: need dt > 0 and preview > dt; got {dt}, {preview}.")
    dtype = ref.dtype
    x0 = ref[0] if start is None else jnp.asarray(start, dtype)
    numbers = (height, gravity, qe, r, dt, preview)
    height, gravity, qe, r, dt_, preview_ = (jnp.asarray(x, dtype) for x in numbers)
    window = math.ceil(preview / dt - 1e-9)
    return preview_rollout(ref, x0, height, gravity, qe, r, dt_, preview_, window=window)


def _horizon_weights(samples: Array, window: int) -> Array:
    """The preview gains' weights `(window,)` for a horizon of `samples` (traced, not
    necessarily whole) sampling steps: 1 for the first `⌊samples⌋`, 0 beyond, and the
    gain at the fractional end weighted by a smooth step of the fraction (`3u² − 2u³`).
    At a whole number of samples this is the usual horizon; between whole numbers the
    COM is continuously differentiable in `dt` (a hard cut-off would jump where
    `samples` crosses a half, a discontinuity a design optimiser over step durations
    stalls on)."""
    u = jnp.clip(samples - jnp.arange(window, dtype=samples.dtype), 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


@functools.partial(jax.jit, static_argnames=("window",))
def preview_rollout(ref, x0, height, gravity, qe, r, dt, preview, *, window: int) -> COMPlan:
    """The rollout of [`preview_com`][gaitgeo.preview_com], compiled once per
    `window` (the preview gains' samples, at least `preview / dt`) and reference
    length. Everything else is traced, the sampling step `dt` and the horizon
    `preview` (s) too: the gains beyond `preview / dt` samples are zero
    ([`_horizon_weights`][]), so a batch of walks whose rows sample at different steps
    shares the program and each row looks `preview` s ahead, as it would alone."""
    dtype = ref.dtype
    A, B, C = _system(dt, height, gravity, dtype)
    gi, gx, gd, _ = _gains(A, B, C, qe, r, window)
    gd = gd * _horizon_weights(preview / dt, window)
    n = ref.shape[0]
    ahead = jnp.concatenate([ref, jnp.broadcast_to(ref[-1], (window, 2))])
    rows = jax.vmap(lambda k: jax.lax.dynamic_slice_in_dim(ahead, k + 1, window))(jnp.arange(n))
    # Σ_j Gd_j p_ref(k + j), j = 1..window (Gd_1 = −Gi).
    feedforward = jnp.einsum("j,kjd->kd", gd, rows)
    state0 = jnp.stack([x0, jnp.zeros(2, dtype), jnp.zeros(2, dtype)])  # (3, 2): x, ẋ, ẍ

    def step(carry, k):
        state, err = carry
        p = (C @ state)[0]
        err = err + p - ref[k]
        u = -gi * err - gx @ state - feedforward[k]
        return (A @ state + B @ u[None, :], err), (state, p)

    _, (states, zmp) = jax.lax.scan(step, (state0, jnp.zeros(2, dtype)), jnp.arange(n))
    t = dt * jnp.arange(n, dtype=dtype)
    return COMPlan(t, states[:, 0], states[:, 1], states[:, 2], zmp, ref, height)
