"""Where a minimum-effort Newton step's time goes (issue 23's speed analysis).

    python benchmarks/effort_step_profile.py [--batch 1024] [--nodes 16 32]

One step of `minimum_effort`'s damped Newton on the paper's leg, in its three parts,
each jitted over `--batch` problems on one CPU device, run one after another
(`lax.map`, as `minimum_effort_batch` runs them) and vmapped, per problem: the
per-point derivatives of the integrand at the `2 · nodes` quadrature points (exact
second derivatives, and the Gauss–Newton first derivatives), the assembly of the
Hessian in the free coordinates from them (`_Problem.value_grad_hess`'s two einsums,
`3 · points · free² · n²` multiply-adds and the first contraction), and a Cholesky
factorisation and solve of that Hessian. Random inputs of the solver's shapes: the
parts' costs do not depend on the values. Prints the 3-link floor beside them.
"""

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
from _floor import three_link_floor  # noqa: E402

from gaitgeo.models import swing_leg  # noqa: E402


def per_problem(f, *args, batch: int, layout: str, repeats: int = 5) -> float:
    """Microseconds per problem of `f` over the problems of `args` (their leading axis)
    in one program, `"map"`: one after another (`lax.map`, as `minimum_effort_batch`
    runs them), or `"vmap"` (compiled first, best of `repeats`)."""
    if layout == "map":
        run = jax.jit(lambda *a: jax.lax.map(lambda xs: f(*xs), a))
    else:
        run = jax.jit(jax.vmap(f))
    jax.block_until_ready(run(*args))
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(run(*args))
        best = min(best, time.perf_counter() - t)
    return best / batch * 1e6


def profile(leg, nodes: int, batch: int, layout: str) -> dict:
    n, points, free = leg.n_joints, 2 * nodes, nodes - 2
    key = jax.random.PRNGKey(0)
    states = 0.3 * jax.random.normal(key, (batch, points, 3, n))
    weights = jnp.ones((batch, points))

    def torque(z):
        return leg.inverse_dynamics(z[0], z[1], z[2])

    def exact(z, w):
        def grad_twice(z):
            value, grad = jax.value_and_grad(lambda z: w * jnp.sum(torque(z) ** 2))(z)
            return grad, (value, grad)

        hess, (value, grad) = jax.jacfwd(grad_twice, has_aux=True)(z)
        return value, grad, hess

    def gauss_newton(z, w):
        jt, tau = jax.jacfwd(lambda z: (torque(z), torque(z)), has_aux=True)(z)
        grad = 2 * w * jnp.einsum("i,iab->ab", tau, jt)
        return w * jnp.sum(tau**2), grad, 2 * w * jnp.einsum("iab,icd->abcd", jt, jt)

    L = jax.random.normal(key, (3, points, free))
    blocks = jax.random.normal(key, (batch, points, 3, n, 3, n))

    def assemble(h):
        tmp = jnp.einsum("kparb,rkl->kpalb", h, L)
        return jnp.einsum("pkj,kpalb->jalb", L, tmp).reshape(free * n, free * n)

    a = jax.random.normal(key, (batch, free * n, free * n))
    spd = a @ jnp.swapaxes(a, 1, 2) + free * n * jnp.eye(free * n)

    def cholesky(h):
        return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(h), jnp.ones(h.shape[0]))

    def part(f, *args):
        return per_problem(f, *args, batch=batch, layout=layout)

    return dict(
        nodes=nodes,
        batch=batch,
        layout=layout,
        exact_points_us=part(jax.vmap(exact), states, weights),
        gauss_newton_points_us=part(jax.vmap(gauss_newton), states, weights),
        assembly_us=part(assemble, blocks),
        cholesky_us=part(cholesky, spd),
    )


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--nodes", type=int, nargs="+", default=[16, 32])
    args = p.parse_args()
    print(f"3-link floor: {three_link_floor():,.0f} integrations/s (one device)", flush=True)
    leg = swing_leg()
    for layout in ("map", "vmap"):
        for nodes in args.nodes:
            row = profile(leg, nodes, args.batch, layout)
            print(
                f"{nodes} nodes, batch {row['batch']} ({layout}), µs per problem and step: "
                "exact points "
                f"{row['exact_points_us']:.1f}, Gauss-Newton points "
                f"{row['gauss_newton_points_us']:.1f}, "
                f"assembly {row['assembly_us']:.1f}, Cholesky and solve {row['cholesky_us']:.1f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
