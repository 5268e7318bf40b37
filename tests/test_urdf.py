"""Robots from URDF against Pinocchio (CRBA, generalized gravity, RNEA, ABA), the paper's
leg written as URDF, malformed files, and gradients with respect to a link's mass."""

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
        return {
            "M": model.mass_matrix(q),
            "G": model.gravity_torques(q),
            "tau": model.inverse_dynamics(q, qd, qdd),
            "aba": model.forward_dynamics(q, qd, qdd),  # qdd read as a torque
            "dV": jax.grad(model.potential_energy)(q),
            "V": model.potential_energy(q),
        }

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
        acc = pin.aba(red, data, qp, vp, ap)  # ap read as a torque
        out.append((M[np.ix_(iv, iv)], G[iv], tau[iv], acc[iv]))
    return [np.stack(x) for x in zip(*out)]


def _random_states(model, k=6, seed=0):
    rng = np.random.default_rng(seed)
    lower, upper = model.position_limits
    lo = np.maximum(np.asarray(lower), -2.5)
    hi = np.minimum(np.asarray(upper), 2.5)
    q = rng.uniform(lo, hi, size=(k, model.n_joints))
    return q, rng.normal(size=q.shape), rng.normal(size=q.shape)


@pytest.mark.parametrize(
    "preset",
    ["talos-left-leg", "g1-legs", "solo12-front-left-leg"],  # humanoid leg, biped, quadruped
)
def test_shipped_robots_match_pinocchio(preset):
    model = gaitgeo.models.robot_preset(preset)
    path, joints = gaitgeo.models.ROBOT_PRESETS[preset][:2]
    q, qd, qdd = _random_states(model)
    out = _dynamics(model, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
    M, G, tau, acc = out["M"], out["G"], out["tau"], out["aba"]
    np.testing.assert_allclose(out["dV"], G, atol=1e-10, rtol=0)  # G by Newton–Euler is ∂V/∂q
    refs = _pinocchio_reference(os.path.join(ROBOTS, path), joints, q, qd, qdd)
    M_ref, G_ref, tau_ref, acc_ref = refs
    np.testing.assert_allclose(M, M_ref, atol=1e-10, rtol=0)
    np.testing.assert_allclose(G, G_ref, atol=1e-10, rtol=0)
    np.testing.assert_allclose(tau, tau_ref, atol=1e-10, rtol=0)
    # The articulated-body algorithm: accelerations of a few rad/s² to ~1e4 for the
    # light distal links of a quadruped; relative to their scale.
    np.testing.assert_allclose(acc, acc_ref, atol=1e-10 * (1 + np.abs(acc_ref).max()), rtol=0)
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
    out = _dynamics(model, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
    M, G, tau, acc = out["M"], out["G"], out["tau"], out["aba"]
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
        acc_ref = pin.aba(red, data, qp, qd[k], qdd[k])
        np.testing.assert_allclose(acc[k], acc_ref, atol=1e-10 * (1 + np.abs(acc_ref).max()))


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
    out = _dynamics(model, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
    M, G, tau, V = out["M"], out["G"], out["tau"], out["V"]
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


def _autodiff_metric(model):
    """The same metric without the tree's own dynamics: autodiff of `M`."""
    return gaitgeo.Metric(gaitgeo.models.urdf._urdf_metric, model)


@pytest.mark.parametrize("which", ["unusual with motors", "bolt-legs"])
def test_articulated_body_geodesic_matches_autodiff_of_the_mass_matrix(which):
    # Two derivations of the geodesic acceleration: the tree's articulated-body
    # algorithm against autodiff of M (Euler–Lagrange), and their tangents, which
    # shooting's Newton iteration uses. With motors, the rotors' armature enters the
    # articulated-body algorithm's pivots and the autodiff metric's diagonal. Bolt's
    # legs: a tree of two branches (the G1's 12 joints take 4 min to compile here;
    # their values are checked against Pinocchio above).
    if which == "unusual with motors":
        model = gaitgeo.models.with_motors(
            from_urdf(_UNUSUAL, ["j1", "j2", "j3"], lock={"j4": 0.3}),
            gaitgeo.models.MotorModel(gear_ratio=jnp.array([50.0, 20.0, 80.0])),
        )
    else:
        model = gaitgeo.models.robot_preset(which)
    assert model.metric.acceleration is not None
    q, v, t = (jnp.asarray(x) for x in _random_states(model, seed=3))

    def both(metric):
        def one(q, v, t):
            return jax.jvp(lambda q, v: gaitgeo.geodesic_acceleration(metric, q, v), (q, v), (t, t))

        return jax.jit(jax.vmap(one))(q, v, t)

    (a, da), (a_ref, da_ref) = both(model.metric), both(_autodiff_metric(model))
    np.testing.assert_allclose(a, a_ref, atol=1e-10, rtol=1e-10)
    np.testing.assert_allclose(da, da_ref, atol=1e-9, rtol=1e-9)


def _limited_paper_leg(ankle_lower):
    model = from_urdf(_paper_leg_urdf(), ["hip", "knee", "ankle"])
    return eqx.tree_at(lambda m: m.lower, model, model.lower.at[2].set(ankle_lower))


def test_a_geodesic_that_leaves_the_joint_limits_gets_its_own_result():
    # Between the paper's swing states the geodesic's ankle dips to -0.5051 rad, below
    # both end values (-0.49, -0.41): with the ankle's lower limit at -0.5 the states
    # are within the limits and the geodesic is not.
    qa = jnp.asarray(gaitgeo.models.SWING_LEG_STATE_0)
    qb = jnp.asarray(gaitgeo.models.SWING_LEG_STATE_1)
    free = gaitgeo.solve_geodesic(_limited_paper_leg(-3.0), qa, qb, gaitgeo.Shooting())
    assert free.success and float(jnp.min(free.q[:, 2])) < -0.503
    model = _limited_paper_leg(-0.5)
    R = gaitgeo.RESULTS
    for method in (gaitgeo.Shooting(), gaitgeo.EnergyMinimisation(nodes=33)):
        geo = gaitgeo.solve_geodesic(model, qa, qb, method, throw=False)
        assert geo.result == R.joint_limits_exceeded, method
        assert not geo.success
    # exp_map stops where the path crosses the limit, with the same result.
    ivp = gaitgeo.exp_map(model, qa, free.v0, throw=False)
    assert ivp.result == R.joint_limits_exceeded
    # A boundary state outside the limits is rejected as such, before any work.
    below = qa.at[2].set(-0.6)
    assert gaitgeo.solve_geodesic(model, below, qb, throw=False).result == R.joint_limits_exceeded
    # The sweep reports it per row; a pair whose geodesic stays inside succeeds.
    pairs = jnp.stack([qa, qa + 0.02]), jnp.stack([qb, qa + 0.05])
    res = gaitgeo.sweep(model, *pairs, method=gaitgeo.Shooting())
    assert list(res["result_name"]) == ["joint_limits_exceeded", "successful"]


def test_effort_reports_velocity_and_effort_limits():
    model = from_urdf(_UNUSUAL, ["j1", "j2", "j3"], lock={"j4": 0.3})
    qa, qb = jnp.array([0.2, -0.05, 0.3]), jnp.array([-0.4, 0.05, 1.2])
    slow = gaitgeo.effort(model, gaitgeo.CubicSpline.between(qa, qb, 3.0), samples=101)
    assert bool(slow.within_limits) and slow.limit_violations(model.joint_names) == []
    # j1's speed limit is 5 rad/s; a 0.1 s swing of 0.6 rad peaks at 9 rad/s.
    spline = gaitgeo.CubicSpline.between(qa, qb, 0.1)
    fast = gaitgeo.effort(model, spline, samples=101)
    np.testing.assert_allclose(fast.peak_velocity, jnp.max(jnp.abs(spline.sample(101).qd), 0))
    np.testing.assert_allclose(fast.velocity_ratio, fast.peak_velocity / model.velocity_limit)
    np.testing.assert_allclose(fast.torque_ratio[0], jnp.max(jnp.abs(fast.torque[:, 0])) / 50.0)
    assert float(fast.velocity_ratio[0]) == pytest.approx(1.5 * 0.6 / 0.1 / 5.0, rel=1e-3)
    lines = fast.limit_violations(model.joint_names)
    assert any(line.startswith("j1: peak speed") for line in lines)
    assert not bool(fast.within_limits)
    # j3 is continuous, with no <limit> in the file: no limit, ratio 0.
    assert float(fast.velocity_ratio[2]) == 0.0 and float(fast.torque_ratio[2]) == 0.0
    outside = gaitgeo.CubicSpline.between(qa, qa.at[1].set(0.2), 1.0)  # prismatic j2 > 0.1 m
    assert not bool(gaitgeo.effort(model, outside, samples=51).within_position_limits)


def test_foot_pose_inverse_kinematics_on_a_six_joint_leg():
    leg = gaitgeo.models.robot_preset("talos-left-leg")
    foot = gaitgeo.models.ROBOT_PRESETS["talos-left-leg"].foot
    rng = np.random.default_rng(4)
    lo, hi = np.asarray(leg.lower), np.asarray(leg.upper)
    q_true = jnp.asarray(lo + (hi - lo) * rng.uniform(0.3, 0.7, 6))
    R, p = leg.frame_pose(q_true, foot)
    q = leg.inverse_kinematics(foot, p, R, q0=q_true + 0.1)
    R2, p2 = leg.frame_pose(q, foot)
    assert float(jnp.max(jnp.abs(p2 - p))) < 1e-9 and float(jnp.max(jnp.abs(R2 - R))) < 1e-9
    # Roll, pitch, yaw in URDF's convention give the same rotation matrix.
    rpy = jnp.array([0.1, -0.2, 0.3])
    Rz = gaitgeo.models.urdf.rpy_matrix(rpy)
    ref = pin.rpy.rpyToMatrix(0.1, -0.2, 0.3)
    np.testing.assert_allclose(Rz, ref, atol=1e-14)
    # A pose out of reach: a clear error, or NaN with check=False.
    with pytest.raises(ValueError, match="not reached"):
        leg.inverse_kinematics(foot, p + jnp.array([0.0, 0.0, -1.0]), R)
    far = leg.inverse_kinematics(foot, p + jnp.array([0.0, 0.0, -1.0]), R, check=False)
    assert bool(jnp.all(jnp.isnan(far)))
    # A pose that only a configuration outside the limits reaches: the error names it.
    q_out = q_true.at[3].set(leg.upper[3] + 0.3)
    R3, p3 = leg.frame_pose(q_out, foot)
    with pytest.raises(ValueError, match="leg_left_4_joint = .* outside|outside the URDF"):
        leg.inverse_kinematics(foot, p3, R3, q0=q_out)
    with pytest.raises(ValueError, match="No frame 'toe'"):
        leg.frame_pose(q, "toe")


def _gaitgeo(capsys, *argv):
    """Run the command line (in this process: its programs are shared with the tests)."""
    from gaitgeo import cli

    capsys.readouterr()
    code = cli.main(list(argv))
    captured = capsys.readouterr()
    assert code == 0, captured.err[-2000:]
    return captured.out


def test_command_line_plans_and_sweeps_a_urdf_robot(tmp_path, capsys):
    from gaitgeo import cli

    # (A shipped preset planned from foot poses by IK, its torques and currents written:
    # tests/test_constraints.py::test_command_line_steps_a_talos_sole_over_a_box, slow.)
    # A URDF file with --joints and --lock; its sweep reports the limits per row.
    path = tmp_path / "odd.urdf"
    path.write_text(_UNUSUAL)
    src = tmp_path / "pairs.csv"
    src.write_text(
        "id,start_j1,start_j2,start_j3,end_j1,end_j2,end_j3\n"
        "a,0.1,0.0,0.2,0.3,0.02,0.4\nb,0.1,0.0,0.2,0.3,0.5,0.4\n"
    )
    res = tmp_path / "r.csv"
    model = ["--model", f"urdf:{path}", "--joints", "j1,j2,j3", "--lock", "j4=0.3"]
    _gaitgeo(capsys, "sweep", str(src), *model, "--out", str(res), "--method", "shooting")
    rows = res.read_text().splitlines()
    names = rows[0].split(",")
    col = names.index("result_name")
    assert [r.split(",")[col] for r in rows[1:]] == ["successful", "joint_limits_exceeded"]
    capsys.readouterr()
    # Bad input: exit 2 with the element named, nothing written.
    bad = [
        (["--model", f"urdf:{path}", "--joints", "j1,knee"], "'knee' not in the file"),
        (["--model", f"urdf:{path}"], "--joints"),
        (["--model", "g1-left-leg", "--param", "m1=2"], "--param does not apply"),
        (["--model", "swing-leg", "--joints", "hip"], "not one"),
        (["--model", f"urdf:{path}", "--joints", "j1", "--lock", "j4"], "--lock expects"),
    ]
    for extra, match in bad:
        target = tmp_path / "bad.csv"
        assert cli.main(["sweep", str(src), *extra, "--out", str(target)]) == 2, extra
        assert match in capsys.readouterr().err, extra
        assert not target.exists()
