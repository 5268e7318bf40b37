"""Robots from URDF against Pinocchio (CRBA, generalized gravity, RNEA), the paper's leg
written as URDF, malformed files, and gradients with respect to a link's mass."""

import os
import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gaitgeo
from gaitgeo.models import URDFError, from_urdf

pin = pytest.importorskip("pinocchio")
ROBOTS = gaitgeo.models.example_robots_dir()


@jax.jit
def _dynamics(model, q, qd, qdd):
    def one(q, qd, qdd):
        return (
            model.mass_matrix(q),
            model.gravity_torques(q),
            model.inverse_dynamics(q, qd, qdd),
            model.potential_energy(q),
        )

    return jax.vmap(one)(q, qd, qdd)


def _pinocchio_reference(xml_or_path, joints, q, qd, qdd, g=9.80665):
    full = (
        pin.buildModelFromXML(xml_or_path)
        if xml_or_path.lstrip().startswith("<")
        else pin.buildModelFromUrdf(xml_or_path)
    )
    lock = [j for j in range(1, full.njoints) if full.names[j] not in joints]
    red = pin.buildReducedModel(full, lock, pin.neutral(full))
    red.gravity.linear = np.array([0.0, 0.0, -g])
    data = red.createData()
    jids = [red.getJointId(j) for j in joints]
    out = []
    for qi, vi, ai in zip(q, qd, qdd):
        qp, vp, ap = pin.neutral(red), np.zeros(red.nv), np.zeros(red.nv)
        for k, jid in enumerate(jids):
            jm = red.joints[jid]
            if jm.nq == 2:  # continuous: (cos, sin)
                qp[jm.idx_q : jm.idx_q + 2] = [np.cos(qi[k]), np.sin(qi[k])]
            else:
                qp[jm.idx_q] = qi[k]
            vp[jm.idx_v], ap[jm.idx_v] = vi[k], ai[k]
        iv = [red.joints[j].idx_v for j in jids]
        M = pin.crba(red, data, qp)
        M = np.triu(M) + np.triu(M, 1).T
        G = pin.computeGeneralizedGravity(red, data, qp)
        tau = pin.rnea(red, data, qp, vp, ap)
        out.append((M[np.ix_(iv, iv)], G[iv], tau[iv]))
    return [np.stack(x) for x in zip(*out)]


def _random_states(model, k=6, seed=0):
    rng = np.random.default_rng(seed)
    lo = np.maximum(np.asarray(model.lower), -2.5)
    hi = np.minimum(np.asarray(model.upper), 2.5)
    q = rng.uniform(lo, hi, size=(k, model.n_joints))
    return q, rng.normal(size=q.shape), rng.normal(size=q.shape)


@pytest.mark.parametrize(
    "preset",
    ["talos-left-leg", "g1-legs", "solo12-front-left-leg"],  # humanoid leg, biped, quadruped
)
def test_shipped_robots_match_pinocchio(preset):
    model = gaitgeo.models.robot_preset(preset)
    path, joints = gaitgeo.models.ROBOT_PRESETS[preset]
    q, qd, qdd = _random_states(model)
    M, G, tau, _ = _dynamics(model, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
    M_ref, G_ref, tau_ref = _pinocchio_reference(os.path.join(ROBOTS, path), joints, q, qd, qdd)
    np.testing.assert_allclose(M, M_ref, atol=1e-10, rtol=0)
    np.testing.assert_allclose(G, G_ref, atol=1e-10, rtol=0)
    np.testing.assert_allclose(tau, tau_ref, atol=1e-10, rtol=0)
    assert np.all(np.linalg.eigvalsh(np.asarray(M)) > 0)


_UNUSUAL = """<robot name="odd">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.01 0.02 -0.1" rpy="0.1 0.2 0.3"/>
    <mass value="1.3"/>
    <inertia ixx="0.02" ixy="0.001" ixz="-0.002" iyy="0.03" iyz="0.003" izz="0.01"/>
  </inertial></link>
  <link name="a_cover"><inertial><origin xyz="0 0.05 0"/><mass value="0.4"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="b"><inertial><origin xyz="0.0 0.0 -0.12"/><mass value="0.9"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.004"/></inertial></link>
  <link name="c"><inertial><origin xyz="0.03 0 0"/><mass value="0.5"/>
    <inertia ixx="0.002" ixy="0.0002" ixz="0" iyy="0.003" iyz="0" izz="0.002"/>
  </inertial></link><!-- c -->
  <link name="d"><inertial><origin xyz="0 0 -0.05"/><mass value="0.3"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.0005"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0.1 -0.05 0.2" rpy="0.3 -0.4 0.5"/><axis xyz="0.48 0.6 0.64"/>
    <limit lower="-2" upper="2" effort="50" velocity="5"/></joint>
  <joint name="cover" type="fixed"><parent link="a"/><child link="a_cover"/>
    <origin xyz="0 0 -0.05" rpy="0 0 1.0"/></joint>
  <joint name="j2" type="prismatic"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 -0.3" rpy="0 0.2 0"/><axis xyz="0 0.6 -0.8"/>
    <limit lower="-0.1" upper="0.1" effort="100" velocity="1"/></joint>
  <joint name="j3" type="continuous"><parent link="b"/><child link="c"/>
    <origin xyz="0.05 0 -0.25" rpy="-0.2 0 0.1"/><axis xyz="1 0 0"/></joint>
  <joint name="j4" type="revolute"><parent link="c"/><child link="d"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="3"/></joint>
</robot>"""


def test_unusual_axes_origins_and_joint_kinds_match_pinocchio():
    # Unaligned axes, rpy origins, a prismatic and a continuous joint, a fixed link
    # merged into its parent, and j4 locked at 0.3 rad (its body merged into j3's).
    joints = ["j1", "j2", "j3"]
    model = from_urdf(_UNUSUAL, joints, lock={"j4": 0.3})
    assert model.kinds == ("revolute", "prismatic", "revolute")
    q, qd, qdd = _random_states(model, seed=1)
    M, G, tau, _ = _dynamics(model, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
    # Pinocchio's own reduction with j4 at 0.3 rad, for the reference.
    full = pin.buildModelFromXML(_UNUSUAL)
    q_ref = pin.neutral(full)
    q_ref[full.joints[full.getJointId("j4")].idx_q] = 0.3
    red = pin.buildReducedModel(full, [full.getJointId("j4")], q_ref)
    red.gravity.linear = np.array([0.0, 0.0, -9.80665])
    data = red.createData()
    for k in range(q.shape[0]):
        qp = np.array([q[k, 0], q[k, 1], np.cos(q[k, 2]), np.sin(q[k, 2])])
        Mr = pin.crba(red, data, qp)
        Mr = np.triu(Mr) + np.triu(Mr, 1).T
        np.testing.assert_allclose(M[k], Mr, atol=1e-10, rtol=0)
        np.testing.assert_allclose(G[k], pin.computeGeneralizedGravity(red, data, qp), atol=1e-10)
        np.testing.assert_allclose(tau[k], pin.rnea(red, data, qp, qd[k], qdd[k]), atol=1e-10)


def _paper_leg_urdf():
    """The paper's 3-link leg: joints about +y, links along −z, point masses."""
    lengths, coms, masses = (0.2, 0.2, 0.105), (0.1, 0.1, 0.07), (4.0, 4.0, 4.0)
    links = ['<link name="hip_base"/>']
    joints = []
    parent = "hip_base"
    offset = 0.0
    for i, (name, length, com, mass) in enumerate(
        zip(("hip", "knee", "ankle"), lengths, coms, masses)
    ):
        link = f"link{i + 1}"
        links.append(
            f'<link name="{link}"><inertial><origin xyz="0 0 {-com}"/><mass value="{mass}"/>'
            '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>'
        )
        joints.append(
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{link}"/>'
            f'<origin xyz="0 0 {-offset}"/><axis xyz="0 1 0"/>'
            '<limit lower="-3" upper="3" effort="100" velocity="10"/></joint>'
        )
        parent, offset = link, length
    return '<robot name="paper_leg">' + "".join(links + joints) + "</robot>"


def test_the_papers_leg_as_urdf_is_swing_leg():
    model = from_urdf(_paper_leg_urdf(), ["hip", "knee", "ankle"])
    leg = gaitgeo.models.swing_leg()
    q, qd, qdd = _random_states(model, seed=2)
    M, G, tau, V = _dynamics(model, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
    for k in range(q.shape[0]):
        qk = jnp.asarray(q[k])
        np.testing.assert_allclose(M[k], leg.mass_matrix(qk), atol=1e-13)
        np.testing.assert_allclose(V[k], leg.potential_energy(qk), atol=1e-13)
        np.testing.assert_allclose(G[k], leg.gravity_torques(qk), atol=1e-12)
        np.testing.assert_allclose(
            tau[k], leg.inverse_dynamics(qk, jnp.asarray(qd[k]), jnp.asarray(qdd[k])), atol=1e-12
        )


def _edit(old, new):
    assert old in _UNUSUAL
    return _UNUSUAL.replace(old, new)


@pytest.mark.parametrize(
    "xml, joints, match",
    [
        (
            _edit('name="j2" type="prismatic"', 'name="j2" type="screw"'),
            ["j1"],
            "joint 'j2' has unknown type 'screw'",
        ),
        (_UNUSUAL, ["j1", "knee"], "'knee' not in the file"),
        (
            re.sub(r'<link name="c">.*?<!-- c -->', '<link name="c"/>', _UNUSUAL, flags=re.S),
            ["j1", "j2", "j3"],
            "link 'c' moves with the selected joints but has no <inertial>",
        ),
        (
            _edit(
                "</robot>",
                '<joint name="loop" type="fixed"><parent link="a"/><child link="d"/>'
                "</joint></robot>",
            ),
            ["j1"],
            "link 'd' is the child of two joints",
        ),
        (_UNUSUAL, ["cover"], "joint 'cover' is of type 'fixed'"),
        ("<robot><link", ["j1"], "not valid XML"),
        ("/nonexistent/robot.urdf", ["j1"], "no such URDF file"),
    ],
)
def test_malformed_or_unsupported_urdf_names_the_element(xml, joints, match):
    with pytest.raises(URDFError, match=match):
        from_urdf(xml, joints)


def test_gradient_with_respect_to_a_link_mass_matches_finite_differences():
    model = from_urdf(_UNUSUAL, ["j1", "j2", "j3"], lock={"j4": 0.3})
    traj = gaitgeo.CubicSpline.between(
        jnp.array([0.2, -0.05, 0.3]), jnp.array([-0.4, 0.05, 1.2]), 0.6
    )

    @jax.jit
    def cost(masses):
        m = eqx.tree_at(lambda m: m.masses, model, masses)
        return gaitgeo.effort(m, traj, samples=101).torque_sq

    masses = model.masses
    grad = jax.grad(cost)(masses)
    for i in range(masses.shape[0]):
        h = 1e-5
        e = jnp.zeros_like(masses).at[i].set(h)
        fd = (cost(masses + e) - cost(masses - e)) / (2 * h)
        assert float(grad[i]) == pytest.approx(float(fd), rel=1e-7)
