"""`optimise`: bounded, constrained minimisation of a design objective with optax.

The optimiser works on *scaled* variables `z = x / s` (`s`: `scale`, by default the
magnitude of the starting point) and the objective `f / |f(x0)|`, so that the
tolerance is on relative sensitivities, whatever the units (a gear ratio of 100 and
a length of 0.2 m are both of order 1).

The feasible set is a box `lower ≤ x ≤ upper` intersected with hyperplanes
`Σ_{i∈G} x_i = c_G` over disjoint groups `G` (fixed total mass, fixed leg length).
It is closed and convex, and its Euclidean projection `P` is exact: a clip for the
box, and for each group a clip shifted by the multiplier `λ` that makes the group
sum right, found by bisection (the sum is monotone in `λ`).

Stationarity is measured by the *projected gradient* `z − P(z − ∇f)`: it vanishes
exactly at the points satisfying the first-order (KKT) conditions, and `converged`
means its largest component is at most `tol`.
"""

import dataclasses
import math
import os
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import numpy as np
import optax

from .. import _io, _progress
from .._trace import count_trace, strong_types
from ._objective import COMPILER_OPTIONS

_BISECTIONS = 80  # halves a bracket of width ~1e3 to below float64 resolution
_MAX_TRIALS = 30  # backtracking halvings of a step before the line search gives up
_ARMIJO = 1e-4


class _Layout(eqx.Module):
    """The flattening of a parameter pytree into one vector (static structure)."""

    treedef: Any = eqx.field(static=True)
    shapes: tuple[tuple[int, ...], ...] = eqx.field(static=True)

    @property
    def size(self) -> int:
        return sum(math.prod(s) for s in self.shapes)

    def ravel(self, tree) -> jax.Array:
        leaves = jtu.tree_leaves(tree)
        return jnp.concatenate([jnp.ravel(jnp.asarray(x)) for x in leaves])

    def unravel(self, x):
        out, i = [], 0
        for s in self.shapes:
            k = math.prod(s)
            out.append(jnp.reshape(x[i : i + k], s))
            i += k
        return jtu.tree_unflatten(self.treedef, out)


def _layout(params) -> _Layout:
    leaves, treedef = jtu.tree_flatten(params)
    if not leaves:
        raise ValueError("optimise: the design has no variables (params0 is empty).")
    shapes = []
    for path, leaf in jtu.tree_flatten_with_path(params)[0]:
        arr = np.asarray(leaf)
        if not np.issubdtype(arr.dtype, np.floating):
            raise TypeError(
                f"optimise: design variable {jtu.keystr(path)} must be a floating-point "
                f"array, got dtype {arr.dtype}."
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"optimise: design variable {jtu.keystr(path)} is not finite.")
        shapes.append(arr.shape)
    return _Layout(treedef, tuple(shapes))


class _Feasible(eqx.Module):
    """Box ∩ fixed sums over disjoint groups, in scaled coordinates."""

    lower: jax.Array
    upper: jax.Array
    groups: jax.Array  # (n_groups, size) membership, 0/1
    targets: jax.Array  # (n_groups,)

    def project(self, y: jax.Array) -> jax.Array:
        box = optax.projections.projection_box(y, self.lower, self.upper)
        if self.groups.shape[0] == 0:
            return box
        member = self.groups  # 0/1
        in_group = jnp.any(member > 0, axis=0)

        def clipped(lam):
            return jnp.clip(y[None, :] - lam[:, None], self.lower, self.upper)

        def group_sum(lam):
            return jnp.sum(member * clipped(lam), axis=1)

        def largest_finite(x):
            return jnp.max(jnp.where(jnp.isfinite(x), jnp.abs(x), 0.0))

        # A bracket of the multiplier: every element clipped to its upper (lam = lo)
        # or its lower bound (lam = hi).
        span = jnp.max(jnp.abs(y)) + largest_finite(self.upper) + largest_finite(self.lower) + 1.0
        lo = jnp.full(self.targets.shape, -2 * span)  # sum(lam = lo) >= target
        hi = jnp.full(self.targets.shape, 2 * span)  # sum(lam = hi) <= target

        def body(_, bracket):
            lo, hi = bracket
            mid = 0.5 * (lo + hi)
            above = group_sum(mid) > self.targets
            return jnp.where(above, mid, lo), jnp.where(above, hi, mid)

        lo, hi = jax.lax.fori_loop(0, _BISECTIONS, body, (lo, hi))
        lam = 0.5 * (lo + hi)
        grouped = jnp.sum(member * clipped(lam), axis=0)
        return jnp.where(in_group, grouped, box)

    def free(self, z: jax.Array, g: jax.Array) -> jax.Array:
        """The variables free to move this step: all but those at a bound that the
        (group-centred) descent direction `−g` would push out (the active set)."""
        tol = 1e-12 * (1.0 + jnp.abs(z))
        at_lo, at_hi = z <= self.lower + tol, z >= self.upper - tol
        blocked = (at_lo & (g > 0)) | (at_hi & (g < 0))
        if self.groups.shape[0] == 0:
            return ~blocked
        member = self.groups > 0
        in_group = jnp.any(member, axis=0)
        for _ in range(3):  # the active set of a group settles in a few passes
            centred = g - self._group_mean(g, ~blocked)
            blocked = jnp.where(
                in_group, (at_lo & (centred > 0)) | (at_hi & (centred < 0)), blocked
            )
        return ~blocked

    def _group_mean(self, x, free):
        """Per variable, the mean of `x` over the free members of its group (0 outside
        groups)."""
        member = (self.groups > 0) & free[None, :]
        count = jnp.maximum(jnp.sum(member, axis=1).astype(x.dtype), 1.0)
        mean = jnp.sum(jnp.where(member, x[None, :], 0.0), axis=1) / count
        return jnp.sum(jnp.where(self.groups > 0, mean[:, None], 0.0), axis=0)

    def restrict(self, x: jax.Array, free: jax.Array) -> jax.Array:
        """`x` in the directions that keep the active set and the group sums: zero on
        the fixed variables, centred over each group's free members."""
        if self.groups.shape[0] > 0:
            x = x - self._group_mean(x, free)
        return jnp.where(free, x, 0.0)

    def projected_gradient(self, z, g):
        return z - self.project(z - g)


class _Problem(eqx.Module):
    objective: Any
    layout: _Layout
    feasible: _Feasible
    scale: jax.Array
    value_scale: jax.Array

    def params(self, z):
        return self.layout.unravel(z * self.scale)

    def value_and_grad(self, z):
        # A GaitEffort is traced into the step program directly (a top-level program
        # carries the compiler options); any other objective through its own method.
        vg = getattr(self.objective, "_value_and_grad_traced", self.objective.value_and_grad)
        value, grad = vg(self.params(z))
        g = self.layout.ravel(grad) * self.scale / self.value_scale
        return value / self.value_scale, g


class DesignResult(eqx.Module):
    """The outcome of [`optimise`][].

    - `params`: the best design found (the last accepted iterate), like `params0`.
    - `value`: the objective there; `grad`: its gradient (like `params0`, in the
        variables' own units).
    - `projected_gradient`: the largest component of the projected gradient in
        scaled units (see [`optimise`][]); `converged` is true only if it is `<= tol`.
    - `iterations`: steps taken; `history`: per iteration (row 0 is the start),
        `value`, `projected_gradient`, `step` (largest scaled change of a variable),
        `trials` (objective evaluations of the step) and `x` (the flat variables).
    - `message`: why it stopped.
    """

    params: Any
    value: float
    grad: Any
    projected_gradient: float
    converged: bool
    iterations: int
    history: dict[str, np.ndarray]
    message: str


class _Iterate(eqx.Module):
    """The optimiser's state between steps: the point `z` (scaled), the scaled value and
    gradient there, the optax state, and the variables that were free at the last step."""

    z: jax.Array
    value: jax.Array
    grad: jax.Array
    opt_state: Any
    free: jax.Array


class _StepResult(eqx.Module):
    """What one [`_step`][] did: the new iterate (the old one if no trial was
    accepted), whether a trial was accepted, the trials made, and the largest component
    of the projected gradient at the new iterate."""

    iterate: _Iterate
    accepted: jax.Array
    trials: jax.Array
    projected_gradient: jax.Array


@eqx.filter_jit(compiler_options=COMPILER_OPTIONS)
def _step(problem: "_Problem", run: "_Run", it: _Iterate, reset, init) -> _StepResult:
    """One iteration: a direction from the optax optimiser, then points `P(z + α u)`,
    `α = 1, ½, ¼, …`, until one is acceptable. The objective is evaluated at one site
    only (the loop's body), so it is compiled once. With `init` the step is zero and
    the first evaluation is accepted: the value and gradient at the start.

    With `quasi_newton` (the default L-BFGS), the optimiser's memory is cleared when
    the active set changes (or on `reset`): curvature pairs from steps that moved
    variables now held at a bound describe the wrong subspace."""
    count_trace("design_step")
    optimiser, line_search, quasi_newton = run.optimiser, run.line_search, run.quasi_newton
    z, value, grad, opt_state, prev_free = it.z, it.value, it.grad, it.opt_state, it.free
    feas = problem.feasible
    free = feas.free(z, grad)
    r = feas.restrict(grad, free)
    if quasi_newton:
        fresh = reset | jnp.any(free != prev_free)
        with jax.numpy_dtype_promotion("standard"):
            blank = strong_types(optimiser.init(z))
        opt_state = jtu.tree_map(lambda a, b: jnp.where(fresh, a, b), blank, opt_state)
    extra = {}
    if isinstance(optimiser, optax.GradientTransformationExtraArgs):

        def value_fn(y):  # straight-through projection: f(P(y)) with ∇f(P(y))
            return problem.value_and_grad(y + jax.lax.stop_gradient(feas.project(y) - y))[0]

        extra = {"value": value, "grad": r, "value_fn": value_fn}
    # optax's L-BFGS mixes int32 and int64 indices: give it the standard promotion
    # rules even when the caller runs with strict ones.
    with jax.numpy_dtype_promotion("standard"):
        updates, new_state = optax.with_extra_args_support(optimiser).update(
            r, opt_state, z, **extra
        )
    u = feas.restrict(updates, free)
    # Not a descent direction (indefinite curvature pairs): fall back to −r.
    u = jnp.where(jnp.vdot(grad, u) < 0, u, -r)
    u = jnp.where(init, 0.0, u)
    new_state = jtu.tree_map(lambda a, b: jnp.where(init, a, b), opt_state, new_state)

    def cond(c):
        k, _, _, _, accepted = c
        return (~accepted) & (k < _MAX_TRIALS)

    def body(c):
        k, _, _, _, _ = c
        alpha = 0.5 ** k.astype(z.dtype)
        trial = feas.project(z + alpha * u)
        v, g = problem.value_and_grad(trial)
        finite = jnp.isfinite(v) & jnp.all(jnp.isfinite(g))
        decrease = v <= value + _ARMIJO * jnp.vdot(grad, trial - z)
        ok = init | (finite & (decrease | (not line_search)))
        return k + 1, trial, v, g, ok

    carry = (jnp.array(0), z, value, grad, jnp.array(False))
    trials, z_new, v_new, g_new, accepted = jax.lax.while_loop(cond, body, carry)
    keep = ~accepted
    z_new = jnp.where(keep, z, z_new)
    v_new = jnp.where(keep, value, v_new)
    g_new = jnp.where(keep, grad, g_new)
    new_state = jtu.tree_map(lambda a, b: jnp.where(keep, a, b), opt_state, new_state)
    pg = jnp.max(jnp.abs(feas.projected_gradient(z_new, g_new)))
    return _StepResult(_Iterate(z_new, v_new, g_new, new_state, free), accepted, trials, pg)


def _bound_vector(name, bound, params0, layout, default) -> jax.Array:
    if bound is None:
        return jnp.full(layout.size, default)
    if isinstance(bound, (int, float)) or (hasattr(bound, "shape") and jnp.ndim(bound) == 0):
        return jnp.full(layout.size, float(bound))  # one bound for every variable
    if isinstance(params0, dict) and isinstance(bound, dict):
        unknown = sorted(set(bound) - set(params0))
        if unknown:
            raise ValueError(
                f"optimise: `{name}` names unknown design variable(s) {', '.join(unknown)}; "
                f"the design has {', '.join(params0)}."
            )
        bound = {k: bound.get(k, default) for k in params0}
    try:
        full = jtu.tree_map(
            lambda p, b: jnp.broadcast_to(jnp.asarray(b, float), jnp.shape(p)), params0, bound
        )
    except ValueError as e:
        raise ValueError(
            f"optimise: `{name}` must have the structure of params0 (or be a dict over "
            f"some of its keys), with values broadcastable to each variable: {e}"
        ) from None
    return layout.ravel(full)


def _groups(fixed_sum, params0, layout) -> list[np.ndarray]:
    ids = layout.unravel(jnp.arange(layout.size))
    groups = []
    for item in fixed_sum or ():
        keys = (item,) if isinstance(item, str) else tuple(item)
        if not isinstance(params0, dict):
            raise ValueError("optimise: `fixed_sum` needs params0 to be a dict of variables.")
        missing = [k for k in keys if k not in params0]
        if missing:
            raise ValueError(
                f"optimise: `fixed_sum` names unknown design variable(s) {', '.join(missing)}; "
                f"the design has {', '.join(params0)}."
            )
        idx = np.concatenate([np.ravel(np.asarray(ids[k])) for k in keys]).astype(int)
        if idx.size < 2:
            raise ValueError(
                f"optimise: fixed_sum {keys} has one element; fix it by leaving it out of "
                "the design variables instead."
            )
        groups.append(idx)
    flat = np.concatenate(groups) if groups else np.zeros(0, int)
    if flat.size != np.unique(flat).size:
        raise ValueError("optimise: `fixed_sum` groups overlap; each variable may be in one.")
    return groups


def _names(params0, layout) -> list[str]:
    names = []
    for (path, _leaf), shape in zip(jtu.tree_flatten_with_path(params0)[0], layout.shapes):
        base = jtu.keystr(path).strip("[]'\"").replace("']['", ".")
        k = math.prod(shape)
        names += [base] if shape == () else [f"{base}[{i}]" for i in range(k)]
    return names


def optimise(
    objective,
    params0,
    *,
    optimiser: optax.GradientTransformation | None = None,
    lower=None,
    upper=None,
    fixed_sum=(),
    scale=None,
    steps: int = 100,
    tol: float = 1e-5,
    line_search: bool | None = None,
    progress: bool = True,
    checkpoint: str | os.PathLike | None = None,
    resume: bool = False,
    callback: Callable[[int, dict], None] | None = None,
) -> DesignResult:
    """Minimise a design objective over bounded, constrained design variables.

    **Arguments:**

    - `objective`: a plain JAX function `params -> scalar` (what optax and optimistix
        take: its value and gradient are traced into the step program, compiled once
        per function object), a [`GaitEffort`][], or any object with
        `value_and_grad(params)` returning a scalar and a gradient like `params`.
    - `params0`: the starting design, a pytree (usually a dict) of float arrays.
    - `optimiser`: an optax `GradientTransformation`; default L-BFGS
        (`optax.lbfgs(learning_rate=1.0, linesearch=None)`) with the projected
        backtracking line search below. Any other transformation is used as it is:
        its update is the step (projected onto the feasible set), with the line
        search only if `line_search=True`.
    - `lower`, `upper`: bounds, like `params0` or a dict over some of its keys (a
        scalar bound applies to every element of a variable), or one number for
        every variable; unbounded by default.
    - `fixed_sum`: variables whose sum stays at its starting value: a name (the sum of
        that array's elements, e.g. `"masses"` for a fixed total mass) or a tuple of
        names (the sum over several scalars). Groups must not overlap.
    - `scale`: the variables' typical magnitudes (like `lower`); default `|params0|`
        (one per group for `fixed_sum` groups, and 1 where the start is 0).
    - `steps`: the iteration budget. `tol`: `converged` when the largest component
        of the projected gradient of `f / |f(x0)|` in the scaled variables is `<= tol`.
    - `line_search`: backtracking (Armijo) along the projection arc `P(z + α u)`;
        default on for the default optimiser, off otherwise. A step to a point where
        the objective is not finite (an infeasible design: a key state out of reach,
        a failed solve) is always halved until it is finite.
    - `progress`: a progress bar with the objective. `callback(k, row)`: called
        with the history row of the start (`k = 0`, not when resuming) and after
        every step `k`.
    - `checkpoint`: a `.npz` path, rewritten atomically after every step with
        everything needed to continue; with `resume=True` an existing checkpoint is
        continued from its last completed step (same history as an uninterrupted run).

    **Returns:** a [`DesignResult`][]. Each step is one call of one compiled program.

    **Raises:** `ValueError` if `params0` is outside the bounds (naming the variable),
    a constraint is malformed, or the objective is not finite at `params0`.
    """
    objective = _as_objective(objective)
    layout = _layout(params0)
    x0 = layout.ravel(jtu.tree_map(lambda a: jnp.asarray(a, float), params0))
    feasible, s = _scaled_feasible_set(params0, layout, x0, lower, upper, fixed_sum, scale)
    if optimiser is None:
        optimiser = _default_optimiser()
        line_search = True if line_search is None else line_search
    run = _Run(optimiser, bool(line_search), optimiser is _DEFAULT)
    z0 = x0 / s
    problem = _Problem(objective, layout, feasible, s, jnp.ones((), z0.dtype))
    problem, it, f0 = _start(run, problem, z0)
    history, start = _History.start(f0, feasible, it, s), 0
    fingerprint = _io.fingerprint(
        "optimise", np.asarray([layout.size, feasible.targets.shape[0]]), x0
    )
    if checkpoint is not None and resume and os.path.exists(checkpoint):
        history, start = _load(checkpoint, fingerprint, it)
    elif callback is not None:
        callback(0, history.row(0))
    loop = _Loop(steps, tol, progress, checkpoint, fingerprint, callback)
    k, message = _iterate(run, problem, history, start, loop)
    return _result(problem, history, k, tol, message)


class _Run(eqx.Module):
    """The optimiser and how it is stepped (static for the step program)."""

    optimiser: Any
    line_search: bool
    quasi_newton: bool


class _FunctionObjective(eqx.Module):
    """A plain function `params -> scalar` as a design objective: its value and gradient
    by `jax.value_and_grad`, traced into the step program (compiled once per function)."""

    fn: Callable

    def value_and_grad(self, params):
        return jax.value_and_grad(self.fn)(params)


def _as_objective(objective):
    if hasattr(objective, "value_and_grad"):
        return objective
    if callable(objective):
        return _FunctionObjective(objective)
    raise TypeError(
        "optimise: `objective` must be a function of the parameters returning a scalar, "
        f"or have a `value_and_grad(params)` method; got {type(objective).__name__}."
    )


def _scaled_feasible_set(params0, layout, x0, lower, upper, fixed_sum, scale):
    """The bounds and fixed sums as a [`_Feasible`][] set in scaled variables, and the
    scale `s`. Raises `ValueError` naming the variable if the start is outside it."""
    names = _names(params0, layout)
    lo = _bound_vector("lower", lower, params0, layout, -jnp.inf)
    hi = _bound_vector("upper", upper, params0, layout, jnp.inf)
    bad = np.flatnonzero(~((np.asarray(lo) <= np.asarray(x0)) & (np.asarray(x0) <= np.asarray(hi))))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"optimise: the start is outside the bounds: {names[i]} = {float(x0[i]):g} is not "
            f"in [{float(lo[i]):g}, {float(hi[i]):g}]."
        )
    groups = _groups(fixed_sum, params0, layout)
    s = np.where(np.asarray(x0) != 0, np.abs(np.asarray(x0)), 1.0)
    if scale is not None:
        s = np.asarray(_bound_vector("scale", scale, params0, layout, 1.0))
        if not np.all(s > 0):
            raise ValueError("optimise: `scale` must be positive.")
    member = np.zeros((len(groups), layout.size))
    for k, idx in enumerate(groups):
        s[idx] = np.max(s[idx])
        member[k, idx] = 1.0
    targets = np.array([float(np.sum(np.asarray(x0)[idx])) for idx in groups]) / np.array(
        [s[idx[0]] for idx in groups]
    )
    s = jnp.asarray(s)
    return _Feasible(lo / s, hi / s, jnp.asarray(member), jnp.asarray(targets)), s


def _start(run: _Run, problem: "_Problem", z0):
    """The first evaluation, made by the step program itself (init mode, `problem` with
    value scale 1) so that the objective is compiled once; returns the problem with its
    value scale `|f(x0)|`, the scaled first iterate and `f(x0)`."""
    dtype = z0.dtype
    # Strong dtypes throughout: a weakly typed scalar here would make the next call
    # a different program (a second compilation of the whole objective).
    with jax.numpy_dtype_promotion("standard"):
        opt_state = strong_types(run.optimiser.init(z0))
    blank = _Iterate(
        z0, jnp.zeros((), dtype), jnp.zeros_like(z0), opt_state, jnp.ones(z0.shape, bool)
    )
    first = _step(problem, run, blank, jnp.asarray(True), jnp.asarray(True)).iterate
    f0 = float(first.value)
    if not (math.isfinite(f0) and bool(jnp.all(jnp.isfinite(first.grad)))):
        raise ValueError(
            f"optimise: the objective is not finite at the start (value {f0}); the "
            "starting design is infeasible (a key state out of reach, or a failed "
            "solve: see objective.evaluate(params0))."
        )
    vscale = abs(f0) if f0 != 0 else 1.0
    problem = eqx.tree_at(lambda p: p.value_scale, problem, jnp.asarray(vscale, dtype))
    first = eqx.tree_at(
        lambda i: (i.value, i.grad), first, (first.value / vscale, first.grad / vscale)
    )
    return problem, first, f0


class _History:
    """Per iteration (row 0 is the start): value, projected gradient, step, trials and
    the flat variables; and the last iterate, for the result."""

    def __init__(self, columns: dict[str, list], last_iterate: "_Iterate"):
        self.columns, self.last_iterate = columns, last_iterate

    @classmethod
    def start(cls, f0, feasible, it, scale) -> "_History":
        pg0 = float(jnp.max(jnp.abs(feasible.projected_gradient(it.z, it.grad))))
        columns = {
            "value": [f0],
            "projected_gradient": [pg0],
            "step": [0.0],
            "trials": [1],
            "x": [np.asarray(it.z * scale)],
        }
        return cls(columns, it)

    def row(self, k: int) -> dict:
        return {key: v[k] for key, v in self.columns.items()}

    def append(self, row: dict, it: "_Iterate") -> None:
        for key, v in row.items():
            self.columns[key].append(v)
        self.last_iterate = it


def _attempt(problem, run: _Run, it: _Iterate) -> _StepResult:
    """One step; if the quasi-Newton direction fails, once more from steepest descent."""
    out = _step(problem, run, it, jnp.asarray(False), jnp.asarray(False))
    if run.quasi_newton and not bool(out.accepted):
        out = _step(problem, run, it, jnp.asarray(True), jnp.asarray(False))
    return out


@dataclasses.dataclass(frozen=True)
class _Loop:
    """When to stop, and what to do after each step."""

    steps: int
    tol: float
    progress: bool
    checkpoint: str | os.PathLike | None
    fingerprint: str
    callback: Callable[[int, dict], None] | None


def _iterate(run: _Run, problem, history: _History, start: int, loop: _Loop):
    """Step from the history's last iterate until the projected gradient is within
    `tol`, the budget is spent or the line search fails; checkpoint, report and show
    progress after every step. Returns the steps taken and why it stopped."""
    steps, tol, checkpoint, callback = loop.steps, loop.tol, loop.checkpoint, loop.callback
    it = history.last_iterate
    bar = _progress.bar(steps, "design", loop.progress, unit="step", initial=start)
    k = start
    vscale = float(problem.value_scale)
    try:
        pg = history.columns["projected_gradient"][-1]
        while True:
            if pg <= tol:
                return k, f"converged: projected gradient {pg:.2e} <= tol {tol:g}"
            if k >= steps:
                return (
                    k,
                    f"budget exhausted after {k} steps: projected gradient {pg:.2e} > tol {tol:g}",
                )
            out = _attempt(problem, run, it)
            if not bool(out.accepted):
                return k, (
                    f"line search failed at step {k + 1}: no point along the step decreased the "
                    f"objective (or had a finite value) in {int(out.trials)} trials"
                )
            step = float(jnp.max(jnp.abs(out.iterate.z - it.z)))
            it, pg, k = out.iterate, float(out.projected_gradient), k + 1
            row = {
                "value": float(it.value) * vscale,
                "projected_gradient": pg,
                "step": step,
                "trials": int(out.trials),
                "x": np.asarray(it.z * problem.scale),
            }
            history.append(row, it)
            if checkpoint is not None:
                _save(checkpoint, loop.fingerprint, it, history, k)
            if callback is not None:
                callback(k, row)
            _progress.advance(bar, objective=f"{row['value']:.6g}", pg=f"{pg:.1e}")
    finally:
        _progress.close(bar)


def _result(problem, history: _History, k: int, tol: float, message: str) -> "DesignResult":
    it = history.last_iterate
    vscale, s, layout = float(problem.value_scale), problem.scale, problem.layout
    pg = history.columns["projected_gradient"][-1]
    return DesignResult(
        params=layout.unravel(it.z * s),
        value=float(it.value) * vscale,
        grad=layout.unravel(it.grad * vscale / s),
        projected_gradient=float(pg),
        converged=bool(pg <= tol),
        iterations=k,
        history={key: np.asarray(v) for key, v in history.columns.items()},
        message=message,
    )


_DEFAULT = None


def _default_optimiser():
    # One object for the process: the step program's cache key includes it.
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = optax.lbfgs(learning_rate=1.0, linesearch=None)
    return _DEFAULT


def _save(path, fingerprint, it: _Iterate, history: _History, k: int) -> None:
    data = {
        "fingerprint": np.asarray(fingerprint),
        "z": np.asarray(it.z),
        "value": np.asarray(it.value),
        "grad": np.asarray(it.grad),
        "k": np.asarray(k),
        "free": np.asarray(it.free),
        **{f"state_{i}": np.asarray(x) for i, x in enumerate(jtu.tree_leaves(it.opt_state))},
        **{f"history_{key}": np.asarray(v) for key, v in history.columns.items()},
    }
    _io.atomic_savez(str(path), data)


def _load(path, fingerprint, template: _Iterate):
    """The iterate, history and step count saved at `path`, checked against the problem
    (`fingerprint`); `template` gives the optax state's structure and dtypes."""
    with np.load(path) as f:
        if str(f["fingerprint"]) != fingerprint:
            raise ValueError(
                f"optimise: the checkpoint {path} belongs to a different design problem "
                "(other variables or starting point); remove it or resume the run it is from."
            )
        leaves, treedef = jtu.tree_flatten(template.opt_state)
        state = jtu.tree_unflatten(
            treedef,
            [
                jnp.asarray(f[f"state_{i}"], dtype=jnp.asarray(x).dtype)
                for i, x in enumerate(leaves)
            ],
        )
        columns = {
            key[len("history_") :]: list(f[key]) for key in f.files if key.startswith("history_")
        }
        it = _Iterate(
            jnp.asarray(f["z"]),
            jnp.asarray(f["value"]),
            jnp.asarray(f["grad"]),
            state,
            jnp.asarray(f["free"]),
        )
        return _History(columns, it), int(f["k"])
