"""`gait.walk` and `gaitgeo walk`: a humanoid's whole-body walk, checked by Pinocchio.

One G1 walk of three steps with geodesic swings is planned through the command line
(in this process); the library-level tests reuse its compiled program (the step length
is traced), so the suite compiles the walk once. The module's fixtures plan under the
suite's strict dtype promotion, as the tests do: the promotion mode is part of JAX's
cache key (a walk planned outside it compiled again inside, 37 s)."""

import csv
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from PIL import Image
from scipy.integrate import simpson

import gaitgeo
from gaitgeo._trace import TRACES
from gaitgeo._walking.check import FRICTION, pinocchio_free_flyer
from gaitgeo._walking.planner import SPLIT_MARGIN
from gaitgeo._walking.swing import KeyState, plan_swing
from gaitgeo.cli.main import main
from gaitgeo.gait import check_walk, walk, walk_batch, walk_effort, walker

pin = pytest.importorskip("pinocchio")

STEPS = 3
CLEARANCE = 0.05


@pytest.fixture(scope="module")
def g1():
    return walker("g1")


TRACES_BEFORE = dict(TRACES)


@pytest.fixture(scope="module")
def cli_walk(tmp_path_factory):
    out = tmp_path_factory.mktemp("walk")
    with jax.numpy_dtype_promotion("strict"):
        rc = main(["walk", "g1", "--steps", str(STEPS), "--out", str(out)])
    return rc, str(out)


@pytest.fixture(scope="module")
def planned(g1, cli_walk):
    with jax.numpy_dtype_promotion("strict"):
        motion = walk(g1, steps=STEPS, clearance=CLEARANCE)
        return motion, check_walk(g1, motion)


def test_cli_writes_a_checked_walk(cli_walk):
    rc, out = cli_walk
    assert rc == 0
    for name in (
        "walk.csv",
        "walk.npz",
        "summary.md",
        "summary.csv",
        "walk.gif",
        "feet.png",
        "top_view.png",
        "joints.png",
        "torques.png",
        "stick.png",
    ):
        assert os.path.getsize(os.path.join(out, name)) > 0, name
    with open(os.path.join(out, "summary.csv")) as f:
        rows = list(csv.DictReader(f))
    assert [r["step"] for r in rows] == ["1", "2", "3", "walk"]
    whole = rows[-1]
    assert float(whole["advance"]) == pytest.approx(0.2 * (STEPS - 1), abs=1e-9)
    assert float(whole["copper_loss_per_m"]) == pytest.approx(
        float(whole["copper_loss"]) / float(whole["advance"]), rel=1e-12
    )
    assert float(whole["zmp_margin"]) >= 0.01
    assert "passes every check" in open(os.path.join(out, "summary.md")).read()
    data = np.load(os.path.join(out, "walk.npz"))
    assert data["q"].shape == (data["t"].shape[0], 12)
    np.testing.assert_allclose(data["torque"], data["pinocchio_torque"], atol=1e-8)
    with Image.open(os.path.join(out, "walk.gif")) as gif:
        assert gif.n_frames > 20


def test_walk_is_checked_by_pinocchio(planned):
    motion, check = planned
    # gaitgeo's floating-base dynamics against Pinocchio's, on the whole walk.
    assert check.zmp_agreement < 1e-9
    assert check.torque_agreement < 1e-9 * float(np.abs(check.torque).max())
    assert check.com_agreement < 1e-12
    # The contact wrenches carry the motion: nothing is left on the unactuated base.
    weight = float(walker("g1").body.total_mass) * gaitgeo.models.GRAVITY
    assert check.base_wrench < 1e-12 * weight
    # Stance feet fixed, swings landing on their footsteps, soles above the floor and
    # `clearance` up at mid-swing, limits kept, ZMP 1 cm inside its support.
    assert check.slip < 1e-6
    assert check.landing.max() < 1e-4
    assert check.clearance.min() >= 0.0
    assert check.mid_swing.min() >= CLEARANCE - 1e-3
    assert check.failures() == []
    assert np.all(np.asarray(motion.swing_result) == 0)
    assert float(motion.ik_residual.max()) < 1e-12
    # Each foot's centre of pressure (from the walk's split of the ground wrench) is
    # inside its own sole, the feet push and the friction they need is realistic. In
    # single support the stance foot's is the zero-moment point, whose margin inside
    # that sole Pinocchio's check measured; in double support both are inside.
    contact = np.asarray(motion.contact)
    loaded = np.isfinite(check.cop_margin)
    assert not np.any(loaded & ~contact)
    # The ZMP is 1 cm inside its support (no failures), so the split can keep every
    # loaded foot's centre of pressure 1 cm inside its sole too.
    assert check.cop_margin.min() >= SPLIT_MARGIN - 1e-9
    assert check.normal_force >= 0.0
    assert check.friction.max() < FRICTION
    single = contact.sum(axis=1) == 1
    stance = np.where(single, contact[:, 0], False)
    on_left = check.cop_margin[single & stance, 0]
    on_right = check.cop_margin[single & ~stance, 1]
    np.testing.assert_allclose(on_left, check.zmp_margin[single & stance], atol=1e-8)
    np.testing.assert_allclose(on_right, check.zmp_margin[single & ~stance], atol=1e-8)
    assert np.any(loaded.sum(axis=1) == 2)  # double support, both feet loaded, too


def test_velocities_and_accelerations_are_the_motions_derivatives(g1, planned):
    # The implicit-function-theorem derivatives, checked by Pinocchio: with them, the
    # standing soles have zero velocity and acceleration and the whole-body COM has
    # the plan's (to rounding), and central differences of the positions agree to
    # their own error (dt² x⃛ / 6, the jerk jumping at lift-off and touch-down).
    motion, _ = planned
    model = pinocchio_free_flyer("g1-legs")
    data = model.createData()
    ids = [model.joints[model.getJointId(j)] for j in g1.body.joint_names]
    iq, iv = [j.idx_q for j in ids], [j.idx_v for j in ids]
    feet = [model.getFrameId(f) for f in g1.feet]
    frame = pin.LOCAL_WORLD_ALIGNED
    for i in range(0, motion.t.shape[0], 7):
        q, v, a = np.zeros(model.nq), np.zeros(model.nv), np.zeros(model.nv)
        q[:3], q[6], q[iq] = motion.base_position[i], 1.0, motion.q[i]
        v[:3], v[iv] = motion.base_velocity[i], motion.qd[i]
        a[:3], a[iv] = motion.base_acceleration[i], motion.qdd[i]
        pin.centerOfMass(model, data, q, v, a)
        np.testing.assert_allclose(data.vcom[0], motion.com_velocity[i], atol=1e-12)
        np.testing.assert_allclose(data.acom[0], motion.com_acceleration[i], atol=1e-10)
        pin.forwardKinematics(model, data, q, v, a)
        for side in (0, 1):
            if bool(motion.contact[i, side]):
                vel = pin.getFrameVelocity(model, data, feet[side], frame).vector
                acc = pin.getFrameClassicalAcceleration(model, data, feet[side], frame).vector
                np.testing.assert_allclose(vel, 0.0, atol=1e-12)
                np.testing.assert_allclose(acc, 0.0, atol=1e-10)
    dt = float(motion.t[1] - motion.t[0])
    x = np.concatenate([motion.base_position, motion.q], axis=1)
    xd = np.concatenate([motion.base_velocity, motion.qd], axis=1)
    xdd = np.concatenate([motion.base_acceleration, motion.qdd], axis=1)
    jerk = np.abs(np.diff(xdd, axis=0)).max() / dt
    central = (x[2:] - x[:-2]) / (2 * dt)
    np.testing.assert_allclose(central, xd[1:-1], atol=dt**2 * jerk / 6)


def test_a_walk_in_place_keeps_the_com_over_the_feet(g1, planned):
    # Zero step length (the same program: the length is traced): the COM never leaves
    # the feet's line x = 0, and the zero-moment point stays inside the stance sole.
    motion = walk(g1, steps=STEPS, step_length=0.0, clearance=CLEARANCE)
    check = check_walk(g1, motion)
    np.testing.assert_allclose(motion.com[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(check.zmp[:, 0], 0.0, atol=0.02)
    assert check.zmp_margin.min() >= 0.01
    single = np.asarray(motion.contact).sum(axis=1) == 1
    stance = np.asarray(motion.contact)[single].argmax(axis=1)
    feet_y = np.asarray(motion.feet)[single, stance, 1]
    sole_half_width = g1.sole[1] / 2
    assert np.all(np.abs(check.zmp[single, 1] - feet_y) < sole_half_width)
    assert check.failures() == []


def test_the_walk_traced_once(planned, g1):
    # The command line's walk, the library's, the walk in place, a new COM height and
    # clearance, and a slower walk (all traced): one trace of the walk's program in
    # this module.
    with jax.numpy_dtype_promotion("strict"):
        walk(g1, steps=STEPS, com_height=0.64, clearance=0.04).t.block_until_ready()
        slow = walk(g1, steps=STEPS, clearance=CLEARANCE, time_scale=1.25)
    assert TRACES["walk"] - TRACES_BEFORE.get("walk", 0) == 1
    base = planned[0]
    np.testing.assert_allclose(slow.t, 1.25 * base.t, rtol=1e-12)
    assert float(slow.time_scale) == pytest.approx(1.25, rel=1e-12)
    assert np.all(np.asarray(slow.swing_result) == 0)
    # The same footsteps, more slowly: lower joint speeds.
    assert float(jnp.max(jnp.abs(slow.qd))) < float(jnp.max(jnp.abs(base.qd)))
    with pytest.raises(ValueError, match="time_scale must be at least 0.5"):
        walk(g1, steps=STEPS, time_scale=0.4)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["walk", "asimo"], "unknown robot"),
        (["walk", "g1", "--steps", "1"], "at least 2"),
        (["walk", "g1", "--steps", str(STEPS), "--step-length", "1.5"], "cannot reach"),
        (["walk", "g1", "--steps", str(STEPS), "--dt", "0.03"], "multiple of dt"),
    ],
)
def test_cli_rejects_bad_walks(argv, message, cli_walk, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err


def test_spline_swings_join_the_stance_motion_twice_differentiably():
    # Every planner's swing meets the key states' velocities and accelerations at
    # lift-off and touch-down (the foot at rest in the world on a moving pelvis), and
    # passes the via point at mid-swing.
    leg = gaitgeo.models.robot_preset("g1-left-leg")
    rng = np.random.default_rng(1)
    a = KeyState(*(jnp.asarray(rng.normal(size=6)) for _ in range(3)))
    b = KeyState(*(jnp.asarray(rng.normal(size=6)) for _ in range(3)))
    via = jnp.asarray(rng.normal(size=6))
    T = 0.6
    for planner in ("cubic", "minimum-jerk"):
        swing = plan_swing(planner, leg, "left_ankle_roll_link", None, a, b, via, T, 0.0, 0.0, 0.0)
        for t, key in ((0.0, a), (T, b)):
            for got, want in zip(swing.derivatives(jnp.asarray(t)), (key.q, key.qd, key.qdd)):
                np.testing.assert_allclose(got, want, atol=1e-10)
        np.testing.assert_allclose(swing.derivatives(jnp.asarray(T / 2))[0], via, atol=1e-12)
        # Continuous through mid-swing, where the two corrections meet.
        lo, hi = (swing.derivatives(jnp.asarray(T / 2 + e)) for e in (-1e-9, 1e-9))
        for u, v in zip(lo, hi):
            np.testing.assert_allclose(u, v, atol=1e-5)
    with pytest.raises(ValueError, match="Unknown swing planner"):
        plan_swing("spline", leg, "left_ankle_roll_link", None, a, b, via, T, 0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "durations, message",
    [
        ([0.8, -0.1], "row 1 is -0.1 s"),
        ([0.8, 0.8, 0.8], r"a scalar or \(2,\)"),
        (jnp.zeros((2, 1)) + 0.8, r"a scalar or \(2,\)"),
    ],
)
def test_walk_batch_rejects_bad_step_durations(g1, durations, message):
    # Checked before anything is traced (the errors cost no compile).
    with pytest.raises(ValueError, match=message):
        walk_batch(g1, [0.1, 0.2], None, durations, steps=3, swing="cubic")


def test_subtree_is_the_legs_own_chain():
    # One leg cut from both legs is the single-leg preset (the other leg locked into
    # the base, which a fixed-base leg does not feel).
    legs = gaitgeo.models.robot_preset("g1-legs")
    leg = gaitgeo.models.robot_preset("g1-left-leg")
    sub = legs.subtree(leg.joint_names)
    q = jnp.asarray(np.random.default_rng(0).uniform(-0.5, 0.5, 6))
    np.testing.assert_allclose(sub.mass_matrix(q), leg.mass_matrix(q), atol=1e-14)
    np.testing.assert_allclose(sub.gravity_torques(q), leg.gravity_torques(q), atol=1e-12)
    for u, v in zip(
        sub.frame_pose(q, "left_ankle_roll_link"), leg.frame_pose(q, "left_ankle_roll_link")
    ):
        np.testing.assert_allclose(u, v, atol=1e-14)
    with pytest.raises(ValueError, match="not chosen"):
        legs.subtree(leg.joint_names[1:])


def test_walk_effort_integrates_the_walks_own_currents(g1, planned):
    """`walk_effort` (JAX, differentiable) against SciPy's Simpson rule on the walk's
    samples, over the whole walk and over its steady steps."""
    motion, _ = planned
    t = np.asarray(motion.t)
    power = np.sum(np.asarray(g1.motor.resistance) * np.asarray(motion.current) ** 2, axis=1)
    whole = walk_effort(g1, motion)
    assert float(whole.copper_loss) == pytest.approx(simpson(power, x=t), rel=1e-12)
    assert float(whole.distance) == pytest.approx(0.2 * (STEPS - 1), rel=1e-12)
    # Steady: step 1 of 3, from its start to step 2's.
    steps = motion.footsteps
    a, b = (round(steps.step_start(i) / 0.01) for i in (1, 2))
    steady = walk_effort(g1, motion, steady=True)
    assert float(steady.copper_loss) == pytest.approx(
        simpson(power[a : b + 1], x=t[a : b + 1]), rel=1e-12
    )
    com = np.asarray(motion.com)[:, 0]
    assert float(steady.distance) == pytest.approx(com[b] - com[a], rel=1e-12)
    assert float(steady.per_metre("copper_loss")) == pytest.approx(
        float(steady.copper_loss / steady.distance)
    )
    with pytest.raises(ValueError, match="no measure"):
        steady.per_metre("heat")
