"""Input checks and small numerical helpers shared by every solver."""

import collections

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import numpy as np
import optimistix as optx

from ._custom_types import Array, BoolScalar, Config
from ._linalg import _UNROLL_MAX, spd_solve
from ._metric import Metric
from ._solution import RESULTS


def default_tolerance(dtype, float64: float, float32: float) -> float:
    """Pick a tolerance by the floating-point precision in use."""
    return float64 if jnp.finfo(dtype).bits >= 64 else float32


def safe_sqrt(x: Array) -> Array:
    """`sqrt(x)` with a finite (zero) derivative at `x = 0`."""
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def inputs_finite(metric: Metric, *arrays: Array) -> BoolScalar:
    """True if every array and every floating-point metric parameter is finite (joint
    limits may be ±inf, for an unlimited joint, but not NaN)."""
    ok = jnp.array(True)

    def floating(leaf):
        return isinstance(leaf, float) or (
            eqx.is_array(leaf) and jnp.issubdtype(leaf.dtype, jnp.inexact)
        )

    for leaf in jtu.tree_leaves((metric.params, arrays)):
        if floating(leaf):
            ok = ok & jnp.all(jnp.isfinite(leaf))
    for leaf in jtu.tree_leaves(metric.limits):
        if floating(leaf):
            ok = ok & jnp.invert(jnp.any(jnp.isnan(leaf)))
    return ok


def check_config(name: str, x, n: int | None = None) -> Array:
    """Convert to a floating array and check it is one configuration of `n` joints."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.inexact):
        x = x.astype(jnp.result_type(float))
    if x.ndim != 1:
        raise ValueError(
            f"`{name}` must be a 1-D array of joint values, got shape {x.shape}. "
            "For batches of problems use jax.vmap (or gaitgeo.sweep)."
        )
    if n is not None and x.shape != (n,):
        raise ValueError(f"`{name}` has shape {x.shape}, but the metric is {n} x {n}.")
    return x


def check_pair(metric: Metric, names: tuple[str, str], a, b) -> tuple[Array, Array]:
    """Check that `a` is a configuration of the metric's dimension and `b` matches it;
    convert both to their common floating dtype."""
    a = check_config(names[0], a)
    n = metric.dimension(a)
    b = check_config(names[1], b, n)
    dtype = jnp.result_type(a, b)
    return a.astype(dtype), b.astype(dtype)


def screen_inputs(metric: Metric, q: Config, other: Array, *, other_is_config: bool):
    """Screen one problem's inputs before any work is done on them.

    Returns `(q, other, finite, verdict)`: NaN/inf inputs (or metric parameters)
    are replaced by zeros so that the element can run harmlessly under `vmap`;
    `verdict` (a `RESULTS`) is `successful` where `q` (and `other`, if it is a
    configuration too) lies where the metric is positive definite, inside its
    domain and within its joint limits, and names the failure otherwise.
    """
    finite = inputs_finite(metric, q, other)
    q = jnp.where(finite, q, 0.0)
    other = jnp.where(finite, other, 0.0)
    verdict = metric.admissibility(jnp.stack([q, other]) if other_is_config else q)
    return q, other, finite, verdict


def screened_result(result: RESULTS, finite: BoolScalar, verdict: RESULTS) -> RESULTS:
    """Override a solver's result for inputs that [`screen_inputs`][] rejected."""
    result = RESULTS.where(verdict == RESULTS.successful, result, verdict)
    return RESULTS.where(finite, result, RESULTS.nonfinite)


def default_float_norm(x) -> Array:
    """`optimistix.max_norm` in the default float dtype.

    optimistix starts FixedPointIteration's error at `jnp.array(inf)`, in the default
    float dtype; keeping the norm in that dtype lets float32 solves run with x64 on.
    """
    return optx.max_norm(x).astype(jnp.result_type(float))


def small_inverse(m: Array) -> Array:
    """The inverse of a small square matrix (a Newton Jacobian of a few joints).

    For `n <= 8` as `(mᵀm)⁻¹ mᵀ` by the written-out Cholesky factorisation of
    [`gaitgeo._linalg`][]: it fuses into a few vectorised loops under `vmap`, where
    LAPACK's pivoted LU runs one call per matrix. It squares the condition number, which
    is harmless for the well-conditioned shooting Jacobians it serves; a singular `m`
    gives non-finite entries, which callers check.
    """
    if m.shape[-1] > _UNROLL_MAX:
        return jnp.linalg.inv(m)
    return spd_solve(m.T @ m, m.T)


def raise_if_failed(out, what: str = "solve"):
    """`throw=True` for anything with `result` and `success` fields (a `Geodesic`, ...).

    Called eagerly, the check runs on the host after the compiled program, so the
    program carries no host callback (and can be cached, also persistently). Under a
    transformation (`jit`, `vmap`) it becomes `equinox`'s `error_if`.
    """
    success = out.success
    if isinstance(success, jax.core.Tracer) or isinstance(out.result._value, jax.core.Tracer):
        return out.result.error_if(out, jnp.invert(success))
    ok = np.asarray(success).reshape(-1)
    if not ok.all():
        codes = np.asarray(out.result._value).reshape(-1)
        bad = np.flatnonzero(~ok)
        first = RESULTS._index_to_message[int(codes[bad[0]])]
        where = (
            "" if ok.size == 1 else f" ({bad.size} of {ok.size} elements failed, first at {bad[0]})"
        )
        raise eqx.EquinoxRuntimeError(
            f"gaitgeo {what} failed{where}: {first}\nPass throw=False to get a result code "
            "per element instead."
        )
    return out


#: How many times each compiled entry point has been traced in this process (tests
#: read it: a repeated call with new values must not re-trace).
TRACES: collections.Counter = collections.Counter()


def count_trace(name: str) -> None:
    """Record one trace of the compiled entry point `name` (runs at trace time only)."""
    TRACES[name] += 1


def strong_types(tree):
    """The same arrays without weak types. A weakly typed leaf (from a Python number)
    and a strongly typed one are two signatures of a compiled program, so entry points
    that take user values normalise them here (one compilation, not two)."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=jnp.asarray(x).dtype), tree)
