"""Floating-base legs (`robot_preset(..., floating_base=True)`): the whole body's centre
of mass, centroidal momentum and inverse dynamics under a contact wrench, against
Pinocchio's free-flyer model of the same URDF with the same joints locked."""

import os

import jax.numpy as jnp
import numpy as np
import pytest

import gaitgeo
from gaitgeo.models import (
    ROBOT_PRESETS,
    BasePose,
    BodyAcceleration,
    BodyState,
    Contact,
    Wrench,
    example_robots_dir,
)

pin = pytest.importorskip("pinocchio")

FEET = {
    "g1-legs": ("left_ankle_roll_link", "right_ankle_roll_link"),
    "talos-legs": ("left_sole_link", "right_sole_link"),
}


def _pinocchio_free_flyer(name):
    preset = ROBOT_PRESETS[name]
    path = os.path.join(example_robots_dir(), preset.path)
    full = pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer())
    locked = [j for j in range(2, full.njoints) if full.names[j] not in preset.joints]
    model = pin.buildReducedModel(full, locked, pin.neutral(full))
    model.gravity.linear = np.array([0.0, 0.0, -gaitgeo.models.GRAVITY])
    return model


@pytest.mark.parametrize("name", sorted(FEET))
def test_floating_base_dynamics_match_pinocchio(name):
    robot = gaitgeo.models.robot_preset(name, floating_base=True)
    model = _pinocchio_free_flyer(name)
    data = model.createData()
    assert float(robot.total_mass) == pytest.approx(pin.computeTotalMass(model), rel=1e-12)
    ids = [model.joints[model.getJointId(j)] for j in robot.joint_names]
    iq, iv = [j.idx_q for j in ids], [j.idx_v for j in ids]
    n = len(ids)
    rng = np.random.default_rng(0)
    for _ in range(3):
        qj, vj, aj = rng.uniform(-0.5, 0.5, n), rng.normal(size=n), rng.normal(size=n)
        p, quat = rng.normal(size=3), rng.normal(size=4)
        quat /= np.linalg.norm(quat)  # (x, y, z, w), Pinocchio's configuration order
        rot = pin.Quaternion(quat[3], *quat[:3]).toRotationMatrix()
        twist, accel = rng.normal(size=6), rng.normal(size=6)
        q = np.zeros(model.nq)
        q[:3], q[3:7], q[iq] = p, quat, qj
        v, a = np.zeros(model.nv), np.zeros(model.nv)
        v[:6], v[iv], a[:6], a[iv] = twist, vj, accel, aj
        base = BasePose(jnp.asarray(p), jnp.asarray(rot))
        jq = jnp.asarray(qj)
        state = BodyState(base, jq, jnp.asarray(twist), jnp.asarray(vj))
        accels = BodyAcceleration(jnp.asarray(accel), jnp.asarray(aj))

        com = robot.com(base, jq)
        np.testing.assert_allclose(com, pin.centerOfMass(model, data, q), atol=1e-12)

        h = robot.centroidal_momentum(state)
        pin.computeCentroidalMomentum(model, data, q, v)
        want = np.concatenate([data.hg.linear, data.hg.angular])
        np.testing.assert_allclose(h.as_array(), want, atol=1e-9)

        # A stance wrench on each foot, in the foot's frame (the ground on the sole).
        wrenches = rng.normal(size=(2, 6)) * np.array([50, 50, 300, 20, 20, 5])
        contacts = tuple(
            Contact(f, Wrench(jnp.asarray(w[:3]), jnp.asarray(w[3:])))
            for f, w in zip(FEET[name], wrenches)
        )
        wrench, tau = robot.inverse_dynamics(state, accels, contacts)
        fext = pin.StdVec_Force()
        for _ in range(model.njoints):
            fext.append(pin.Force.Zero())
        for f, w in zip(FEET[name], wrenches):
            frame = model.frames[model.getFrameId(f)]
            fext[frame.parentJoint] += frame.placement.act(pin.Force(w[:3], w[3:]))
        want = pin.rnea(model, data, q, v, a, fext)
        scale = float(np.max(np.abs(want)))
        np.testing.assert_allclose(wrench.as_array(), want[:6], atol=1e-9 * scale)
        np.testing.assert_allclose(tau, want[iv], atol=1e-9 * scale)

        # The zero-moment point on a floor 0.8 m below the world origin, from
        # Pinocchio's base wrench without contacts (in the base frame, about its origin).
        free = pin.rnea(model, data, q, v, a)
        force = rot @ free[:3]
        torque = rot @ free[3:6] + np.cross(p, force)
        h = -0.8
        want = [(h * force[0] - torque[1]) / force[2], (torque[0] + h * force[1]) / force[2]]
        np.testing.assert_allclose(robot.zmp(state, accels, ground=h), want, atol=1e-9)


def test_at_rest_the_base_wrench_is_the_weight_through_the_centre_of_mass():
    # Closed form: a robot held still by its base needs the base to carry its weight,
    # `m g` up, with the moment of that force at the centre of mass.
    robot = gaitgeo.models.robot_preset("g1-legs", floating_base=True)
    q = jnp.zeros(12)
    base = BasePose(jnp.zeros(3), jnp.eye(3))
    rest = BodyState(base, q, jnp.zeros(6), jnp.zeros(12))
    still = BodyAcceleration(jnp.zeros(6), jnp.zeros(12))
    weight = float(robot.total_mass) * gaitgeo.models.GRAVITY
    wrench, _ = robot.inverse_dynamics(rest, still)
    np.testing.assert_allclose(wrench.force, [0.0, 0.0, weight], rtol=1e-12)
    com = robot.com(base, q)
    np.testing.assert_allclose(wrench.torque, np.cross(com, [0.0, 0.0, weight]), atol=1e-9)
    # Standing still, the zero-moment point is under the centre of mass, on any floor.
    for ground in (0.0, -0.7):
        np.testing.assert_allclose(robot.zmp(rest, still, ground=ground), com[:2], atol=1e-12)
