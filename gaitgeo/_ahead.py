"""Compilation ahead of time, on a background thread, while the caller does other work.

A long job (`gaitgeo paper`, a notebook's study) knows which programs it will need
before it needs them. Each of gaitgeo's entry points is normalisation followed by one
compiled driver; a [`gaitgeo.Program`][] is that driver with its normalised arguments.
[`gaitgeo.CompileAhead`][] compiles a list of them on one background thread, into the
same caches that a call uses, so that the call later finds its program compiled.

Only compilation runs on the thread (`lower(...).compile()`), never a program: no two
programs execute on a device at once (docs/DESIGN.md, "at most one LAPACK kernel in
flight per device"). XLA's compiler releases the GIL, so on two cores a compile ahead
overlaps the caller's own compiling, running and plotting.
"""

import contextlib
import threading
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor

import equinox as eqx
import jax

#: JAX's settings that a caller may set for its own thread only (`with
#: jax.numpy_dtype_promotion("strict"):`) and that key JAX's caches: the thread compiles
#: under the caller's values, or the call would find nothing compiled for it.
_THREAD_LOCAL_SETTINGS = (
    jax.numpy_dtype_promotion,
    jax.numpy_rank_promotion,
    jax.default_matmul_precision,
    jax.default_device,
    jax.enable_x64,
)


class Program(eqx.Module):
    """One compiled driver (an `equinox.filter_jit` function) and its arguments.

    `program()` runs it (what the entry point that made it returns);
    `program.compile()` compiles it without running it."""

    fn: Callable = eqx.field(static=True)
    args: tuple

    def __call__(self):
        return self.fn(*self.args)

    def compile(self) -> None:
        self.fn.lower(*self.args).compile()


class CompileAhead:
    """Compile programs on a background thread, in order.

    **Arguments:**

    - `makers`: callables that each return a [`gaitgeo.Program`][] (building one
      normalises its inputs, which is work too, so it is done on the thread), e.g.
      `functools.partial(gaitgeo.optimal.minimum_effort_program, model, qa, qb, 1.0)`.

    `wait()` returns when every program is compiled, `wait(k)` when the first `k`
    are. Call it before the first call that needs them: a call that comes first
    compiles its program a second time, beside the thread. A maker or compile that
    raises is recorded in `errors` and skipped: the call that needs that program
    raises the same error where it is made, with its context. When the main thread
    ends (an interrupted caller's process exiting), the thread finishes the program
    it is compiling and starts no other. The thread compiles under the
    caller's thread-local JAX settings at creation (dtype and rank promotion, matmul
    precision, default device, x64), which key JAX's caches.

    !!! example

        ```python
        ahead = gaitgeo.CompileAhead([
            functools.partial(gaitgeo.passive_motion_program, leg, qa, qb, 1.0),
        ])
        ...  # other work, on the main thread
        ahead.wait()
        gaitgeo.passive_motion(leg, qa, qb, 1.0)  # compiled already
        ```
    """

    def __init__(self, makers: Iterable[Callable[[], Program]]):
        self.errors: list[BaseException] = []
        self.compiled = 0
        self._makers = list(makers)
        self._done = [threading.Event() for _ in self._makers]
        self._settings = [(setting, setting.value) for setting in _THREAD_LOCAL_SETTINGS]
        # Not a daemon: at the interpreter's exit a daemon thread is torn down wherever
        # it is, inside XLA's compiler too; this one finishes the program it compiles.
        self._thread = threading.Thread(target=self._run, name="gaitgeo-compile", daemon=False)
        self._thread.start()

    def _run(self) -> None:
        with contextlib.ExitStack() as stack:
            for setting, value in self._settings:
                stack.enter_context(setting(value))
            self._compile_all()

    def _compile_all(self) -> None:
        for make, done in zip(self._makers, self._done):
            if not threading.main_thread().is_alive():  # the process is exiting
                done.set()
                continue
            try:
                make().compile()
                self.compiled += 1
            except Exception as e:  # raised again by the call that needs the program
                self.errors.append(e)
            finally:
                done.set()

    def wait(self, count: int | None = None) -> "CompileAhead":
        """Block until the first `count` programs (default: all) are compiled."""
        for done in self._done[:count]:
            done.wait()
        return self


def _placeholder(x: jax.ShapeDtypeStruct):
    """A zero array of `x`'s shape, dtype and weak type, or `None` if none can be made."""
    if not x.weak_type:
        return jax.numpy.zeros(x.shape, x.dtype)
    zero = jax.numpy.asarray(x.dtype.type(0).item())  # a Python scalar: weakly typed
    return jax.numpy.broadcast_to(zero, x.shape) if zero.dtype == x.dtype else None


def _placeholders(shapes):
    """Zero arrays for the `jax.ShapeDtypeStruct`s of `eqx.filter_eval_shape`'s answer
    (its other leaves kept): arguments that lower a program as its real inputs will
    call it. `None` if one cannot be made."""
    out = jax.tree.map(
        lambda x: _placeholder(x) if isinstance(x, jax.ShapeDtypeStruct) else x, shapes
    )
    made = all(y is not None for y in jax.tree.leaves(out, is_leaf=lambda y: y is None))
    return out if made else None


#: The pipelines `compile_pipeline` has compiled, by their callers' keys: lowering
#: again only to find each program in the cache costs a walk a third of its run.
_COMPILED_PIPELINES: set = set()


def signature(tree):
    """A hashable key of `tree` as `equinox.filter_jit` sees it: its structure, its
    arrays' shapes and dtypes, and its other leaves; `None` if those are not hashable."""
    arrays, static = eqx.partition(tree, eqx.is_array)
    leaves, structure = jax.tree.flatten(arrays)
    key = (structure, tuple((x.shape, x.dtype, x.weak_type) for x in leaves), static)
    try:
        hash(key)
    except TypeError:
        return None
    return key


def compile_pipeline(*stages: tuple[Callable, Callable[..., tuple]], key=None) -> None:
    """Compile a chain of `equinox.filter_jit` programs that feed each other, ahead of
    running them: each stage is `(fn, args_of)`, `args_of(*outputs)` its arguments from
    the outputs of the stages before it (as zero placeholders of their shapes). Each is
    lowered in turn on this thread and compiled on a thread of its own as soon as it is
    lowered: XLA's compiler releases the GIL, so on two cores a long compile runs beside
    the next stage's lowering (tracing holds the GIL) and compiling. The programs land
    in the caches a call uses; a compile that raises is left for that call to raise
    again, with its context, and a stage whose output shapes cannot be placed stops the
    pipeline there (its successors compile when called). With a `key` (a
    [`signature`][] of everything the stages depend on), a pipeline already compiled
    is not lowered again."""
    if key is not None and key in _COMPILED_PIPELINES:
        return
    outputs: list = []
    with ThreadPoolExecutor(max_workers=len(stages), thread_name_prefix="gaitgeo-compile") as pool:
        for fn, args_of in stages:
            args = args_of(*outputs)
            pool.submit(fn.lower(*args).compile)
            shapes = _placeholders(eqx.filter_eval_shape(fn, *args))
            if shapes is None:
                return
            outputs.append(shapes)
    if key is not None:
        _COMPILED_PIPELINES.add(key)
