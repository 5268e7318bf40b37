"""Trace-time bookkeeping: the trace counter, and dtype and weak-type helpers.

It imports nothing from gaitgeo, so every module may import it.
"""

import collections

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from ._custom_types import Array


def default_tolerance(dtype, float64: float, float32: float) -> float:
    """Pick a tolerance by the floating-point precision in use."""
    return float64 if jnp.finfo(dtype).bits >= 64 else float32


def default_float_norm(x) -> Array:
    """`optimistix.max_norm` in the default float dtype.

    optimistix starts FixedPointIteration's error at `jnp.array(inf)`, in the default
    float dtype; keeping the norm in that dtype lets float32 solves run with x64 on.
    """
    return optx.max_norm(x).astype(jnp.result_type(float))


#: How many times each compiled entry point has been traced in this process (tests
#: read it: a repeated call with new values must not re-trace).
TRACES: collections.Counter = collections.Counter()


def is_traced(tree) -> bool:
    """Whether any leaf of `tree` is a tracer: the call is inside a transformation
    (`jit`, `vmap`, `grad`), where host-side work (a check, a compile, a retry of the
    failed rows) cannot see values."""
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(tree))


def count_trace(name: str) -> None:
    """Record one trace of the compiled entry point `name` (runs at trace time only)."""
    TRACES[name] += 1


def strong_types(tree):
    """The same arrays without weak types. A weakly typed leaf (from a Python number)
    and a strongly typed one are two signatures of a compiled program, so entry points
    that take user values normalise them here (one compilation, not two)."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=jnp.asarray(x).dtype), tree)


def no_gradient(tree):
    """`stop_gradient` on every array of a pytree (its other leaves kept)."""
    return jax.tree_util.tree_map(
        lambda x: jax.lax.stop_gradient(x) if eqx.is_array(x) else x, tree
    )
