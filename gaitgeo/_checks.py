"""Input checks shared by every entry point: shapes and dtypes at trace time, finite
and admissible inputs per element, and `throw=True` once, after the program."""

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import numpy as np

from ._custom_types import Array, BoolScalar, Config
from ._geometry.metric import Metric
from ._solution import RESULTS
from ._trace import is_traced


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


def raise_if_failed(out, what: str = "solve"):
    """`throw=True` for anything with `result` and `success` fields (a `Geodesic`, ...).

    Called eagerly, the check runs on the host after the compiled program, so the
    program carries no host callback (and can be cached, also persistently). Under a
    transformation (`jit`, `vmap`) it becomes `equinox`'s `error_if`.
    """
    if is_traced(out):
        return out.result.error_if(out, jnp.invert(out.success))
    ok = np.asarray(out.success).reshape(-1)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        first = RESULTS[jtu.tree_map(lambda code: jnp.reshape(code, -1)[bad[0]], out.result)]
        where = (
            "" if ok.size == 1 else f" ({bad.size} of {ok.size} elements failed, first at {bad[0]})"
        )
        raise eqx.EquinoxRuntimeError(
            f"gaitgeo {what} failed{where}: {first}\nPass throw=False to get a result code "
            "per element instead."
        )
    return out


def check_duration(duration) -> Array:
    """Convert to a floating scalar and check it is a positive duration (s); a traced
    value is checked for its shape only."""
    duration = jnp.asarray(duration)
    if not jnp.issubdtype(duration.dtype, jnp.inexact):
        duration = duration.astype(jnp.result_type(float))
    if duration.ndim != 0:
        raise ValueError(f"A duration must be a scalar (s), got shape {duration.shape}.")
    try:
        bad = not bool(duration > 0)
    except jax.errors.ConcretizationTypeError:
        bad = False
    if bad:
        raise ValueError(f"A duration must be positive, got {float(duration)} s.")
    return duration
