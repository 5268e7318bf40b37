"""The `gaitgeo` command line."""

import argparse
import sys


def _enable_x64():
    import jax

    jax.config.update("jax_enable_x64", True)


def _demo(args) -> int:
    import jax
    import jax.numpy as jnp
    import numpy as np

    import gaitgeo

    leg = gaitgeo.models.swing_leg()
    qa = jnp.asarray(gaitgeo.models.SWING_LEG_STATE_0)
    qb = jnp.asarray(gaitgeo.models.SWING_LEG_STATE_1)
    print("Swing leg of the RoboErectus AdultSize robot (Zhang & Zhou §4), state 0 -> 1")
    print(f"  joints        {', '.join(leg.joint_names)} (rad)")
    print(f"  state 0       {np.array2string(np.asarray(qa), precision=4)}")
    print(f"  state 1       {np.array2string(np.asarray(qb), precision=4)}")
    rows = []
    for name, method in [
        ("default (energy warm start + shooting)", gaitgeo.WarmStartShooting()),
        ("shooting", gaitgeo.Shooting()),
        ("energy minimisation, 33 nodes", gaitgeo.EnergyMinimisation(nodes=33)),
    ]:
        solve = jax.jit(lambda a, b, m=method: gaitgeo.solve_geodesic(leg, a, b, m, throw=False))
        geo = solve(qa, qb)
        rows.append((name, geo))
    for name, geo in rows:
        status = "success" if bool(geo.success) else gaitgeo.RESULTS[geo.result]
        print(f"\n{name}:")
        print(f"  v0 = dq/ds(0) {np.array2string(np.asarray(geo.v0), precision=10)}")
        print(f"  length L      {float(geo.length):.10f}")
        print(f"  energy E      {float(geo.energy):.10f}   (E = L^2 on a geodesic)")
        print(f"  endpoint err  {float(geo.endpoint_error):.2e}")
        print(f"  iterations    {int(geo.iterations)}")
        print(f"  status        {status}")
    ok = all(bool(g.success) for _, g in rows)
    return 0 if ok else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gaitgeo",
        description="Plan smooth, energy-saving robot gaits as geodesics of the "
        "kinetic-energy metric (after Zhang & Zhou).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser(
        "demo", help="solve the paper's swing-leg geodesic and print v0, length, energy"
    )
    demo.set_defaults(func=_demo)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _enable_x64()
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
