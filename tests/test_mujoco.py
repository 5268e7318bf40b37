"""An independent simulator (issue 12, part 3): gaitgeo's planned torques, played open
loop in MuJoCo on the same chain written as MJCF, reproduce the planned motion."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import gaitgeo
from gaitgeo.models import SWING_LEG_STATE_0, SWING_LEG_STATE_1, swing_leg

pytest.importorskip("mujoco")

QA, QB = jnp.asarray(SWING_LEG_STATE_0), jnp.asarray(SWING_LEG_STATE_1)


def _drift(chain, trajectory, **kw):
    _, q_sim, q_plan = gaitgeo.simulate_mujoco(chain, trajectory, **kw)
    return float(np.max(np.abs(q_sim - q_plan)))


def test_planned_torques_reproduce_the_swing_in_mujoco():
    # The issue asks for 1e-3 rad over a 0.5 s swing; the measured drift is ~5e-9.
    leg = swing_leg()
    geo = gaitgeo.solve_geodesic(leg, QA, QB)
    assert _drift(leg, gaitgeo.GeodesicTrajectory(geo, 0.5)) < 1e-6
    rod = swing_leg("rod")  # link inertias too
    assert _drift(rod, gaitgeo.CubicSpline.between(QA, QB, 0.5)) < 1e-6
    # A negative control: torques computed for 5 % heavier links drift visibly.
    spline = gaitgeo.CubicSpline.between(QA, QB, 0.5)
    heavy = eqx.tree_at(lambda m: m.masses, leg, leg.masses * 1.05)

    def wrong(t):
        return gaitgeo.inverse_dynamics(heavy, *spline.derivatives(t)[:3])

    assert _drift(leg, spline, torque=wrong) > 1e-2


def test_mujoco_released_from_a_passive_motions_state_follows_it():
    leg = swing_leg()
    qb = QA + jnp.array([0.25, -0.15, 0.1])
    H = max(float(leg.potential_energy(QA)), float(leg.potential_energy(qb))) + 3.0
    geo = gaitgeo.solve_passive(leg, QA, qb, H, gaitgeo.Shooting(nodes=129, steps=32))
    traj = gaitgeo.JacobiTrajectory(geo, leg, H)
    assert _drift(leg, traj, torque=lambda t: jnp.zeros(3)) < 1e-6


def test_mjcf_is_refused_for_models_it_cannot_write():
    with pytest.raises(TypeError, match="PlanarChain"):
        gaitgeo.chain_mjcf(gaitgeo.models.lipm2d())
