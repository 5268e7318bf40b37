"""Walking plans: footsteps, their zero-moment-point reference, and the centre of mass
that preview control gives (the cart-table model's closed forms and symmetries)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gaitgeo
from gaitgeo._walking.planner import SPLIT_MARGIN, _contact_share, _split
from gaitgeo._walking.preview import _gains, _system, preview_rollout
from gaitgeo.models.floating import zmp_of

DT = 0.005


def _walk(length=0.2, first_left=True, extra=0.0):
    steps = gaitgeo.Footsteps.straight(6, length, 0.2, first_left=first_left)
    t = jnp.arange(0.0, steps.duration + extra, DT)
    return steps, t, steps.zmp_reference(t)


def test_footsteps_and_their_zero_moment_point_reference():
    steps, t, ref = _walk()
    # Standing feet, then six steps alternating from the left, the last closing the feet.
    np.testing.assert_allclose(steps.positions[:, 0], [0, 0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.0])
    np.testing.assert_allclose(np.abs(steps.positions[:, 1]), 0.1)
    assert steps.left == (True, False) * 4
    assert steps.duration == pytest.approx(6 * 0.8 + 2 * 1.0)
    # Midway while standing; on the stance foot in single support (step 0 swings the
    # left foot, so the right one stands); moving linearly in double support.
    at = jnp.array([0.5, 1.5, 1.1, 2.3, steps.duration - 0.1])
    want = [[0, 0], [0, -0.1], [0, -0.05], [0.2, 0.1], [1.0, 0.0]]
    np.testing.assert_allclose(steps.zmp_reference(at), want, atol=1e-12)
    for bad, match in [
        (dict(positions=jnp.zeros((2, 2)), left=(True, False)), "k >= 3"),
        (dict(positions=jnp.zeros((3, 2)), left=(True, True, False)), "two stance feet"),
        (dict(positions=jnp.zeros((3, 2)), left=(True, False)), "3 positions"),
        (dict(positions=jnp.zeros((3, 2)), left=(True, False, True), double_support=0.9), "<"),
    ]:
        with pytest.raises(ValueError, match=match):
            gaitgeo.Footsteps(**bad)
    with pytest.raises(ValueError, match="at least 2"):
        gaitgeo.Footsteps.straight(1, 0.2, 0.2)


def test_preview_control_tracks_the_reference_with_cart_table_dynamics():
    steps, t, ref = _walk(extra=1.0)  # a second more of standing, to settle
    com = gaitgeo.preview_com(ref, DT, 0.7)
    # The realised zero-moment point is the cart table's, and tracks the reference
    # (Kajita 2003's settings: mm-level, a start-up swing inside the feet).
    np.testing.assert_allclose(
        com.zmp, com.com - 0.7 / gaitgeo.models.GRAVITY * com.com_acceleration, atol=1e-12
    )
    err = jnp.abs(com.zmp - ref)
    assert float(jnp.max(err[t > 0.1])) < 5e-3
    assert float(jnp.max(jnp.sqrt(jnp.mean(err**2, axis=0)))) < 3e-3
    assert float(jnp.max(err)) < 0.05  # the start: 4.3 mm ... 43 mm, the feet 0.2 m apart
    np.testing.assert_allclose(com.com[-1], [1.0, 0.0], atol=1e-4)  # standing again
    # The velocity and acceleration are the derivatives of the position (jerk input).
    # (Past the start, where the controller's first jerks are large.)
    central = (com.com[2:] - com.com[:-2]) / (2 * DT)
    np.testing.assert_allclose(central[10:], com.com_velocity[11:-1], atol=1e-4)
    # The gains are the Riccati fixed point's.
    A, B, C = _system(DT, jnp.asarray(0.7), jnp.asarray(gaitgeo.models.GRAVITY), ref.dtype)
    _, _, _, P = _gains(A, B, C, 1.0, 1e-6, 320)
    At = jnp.block([[jnp.ones((1, 1)), C @ A], [jnp.zeros((3, 1)), A]])
    Bt = jnp.concatenate([C @ B, B])
    S = 1e-6 + (Bt.T @ P @ Bt)[0, 0]
    Q = jnp.zeros((4, 4)).at[0, 0].set(1.0)
    residual = Q + At.T @ P @ At - At.T @ P @ Bt @ (Bt.T @ P @ At) / S - P
    assert float(jnp.max(jnp.abs(residual))) < 1e-9 * float(jnp.max(jnp.abs(P)))


def test_walking_in_place_and_mirror_symmetry():
    # Zero step length: the COM never moves forward; it sways between the feet.
    _, _, ref = _walk(length=0.0)
    com = gaitgeo.preview_com(ref, DT, 0.7)
    assert float(jnp.max(jnp.abs(com.com[:, 0]))) < 1e-12
    assert 0.02 < float(jnp.max(jnp.abs(com.com[:, 1]))) < 0.1
    # Starting with the other foot mirrors the walk in y.
    _, _, left = _walk()
    _, _, right = _walk(first_left=False)
    a, b = gaitgeo.preview_com(left, DT, 0.7), gaitgeo.preview_com(right, DT, 0.7)
    np.testing.assert_allclose(a.com[:, 0], b.com[:, 0], atol=1e-9)
    np.testing.assert_allclose(a.com[:, 1], -b.com[:, 1], atol=1e-9)


def test_the_centre_of_mass_is_differentiable_in_the_height_and_step_length():
    def sway(height, length):
        steps = gaitgeo.Footsteps.straight(4, length, 0.2)
        t = jnp.arange(0.0, steps.duration, DT)
        com = gaitgeo.preview_com(steps.zmp_reference(t), DT, height)
        return jnp.mean(com.com[:, 1] ** 2) + jnp.mean(com.com_velocity[:, 0] ** 2)

    x = (0.7, 0.2)
    grad = jax.grad(sway, argnums=(0, 1))(*x)
    h = 1e-5
    for i in range(2):
        up = [*x]
        down = [*x]
        up[i] += h
        down[i] -= h
        fd = (sway(*up) - sway(*down)) / (2 * h)
        assert float(grad[i]) == pytest.approx(float(fd), rel=1e-6)


def test_the_centre_of_mass_is_smooth_in_the_sampling_step():
    # A traced sampling step (a walk's time scale): where the horizon `preview / dt`
    # crosses a half sample (137.5 here) a hard cut-off of the gains would jump; the
    # smooth end weight keeps the plan continuously differentiable there.
    _, _, ref = _walk()
    f = ref.dtype
    args = [jnp.asarray(x, f) for x in (0.7, gaitgeo.models.GRAVITY, 1.0, 1e-6)]

    def sway(dt):
        com = preview_rollout(ref, ref[0], *args, dt, jnp.asarray(1.6, f), window=161)
        return jnp.mean(com.com[:, 1] ** 2) + jnp.mean(com.com[:, 0])

    at = 1.6 / 137.5
    h = 1e-9
    # No jump: the change over 2h is h's order (a hard cut-off jumps by ~1e-5 here).
    assert abs(float(sway(at + h) - sway(at - h))) < 1e-6
    slope = jax.jvp(sway, (jnp.asarray(at, f),), (jnp.ones((), f),))[1]
    h = 1e-7
    fd = (sway(at + h) - sway(at - h)) / (2 * h)
    assert float(slope) == pytest.approx(float(fd), rel=1e-5)


def test_a_new_height_or_footstep_plan_reuses_the_compiled_rollout():
    _, _, ref = _walk()
    _, _, wider = _walk(length=0.25)
    gaitgeo.preview_com(ref, DT, 0.7)
    compiled = preview_rollout._cache_size()
    for r, height in ((ref, 0.65), (wider, 0.8)):
        gaitgeo.preview_com(r, DT, height)
    assert preview_rollout._cache_size() == compiled


def test_the_papers_com_is_the_lipm_geodesic_over_each_stance_foot():
    """Sagittally the paper's COM moves at one speed, step length over step duration,
    over each stance foot at mid-stance; it starts and stops at rest, its velocity and
    acceleration are its position's derivatives (blended changes of speed: C²)."""
    steps = gaitgeo.Footsteps.straight(6, 0.2, 0.2)
    t = jnp.arange(0.0, steps.duration + DT / 2, DT)
    x, xd, xdd = gaitgeo.lipm_geodesic_sagittal(steps, t)
    T, ds = steps.step_duration, steps.double_support
    mid = np.array([steps.step_start(i) + ds + (T - ds) / 2 for i in range(6)])
    # Outside the blends (one step about the first and the last mid-stance) the speed is
    # exactly 0.2 / 0.8 m/s and the COM passes over steps 1 to 4's stance feet.
    cruise = (t > mid[0] + T / 2) & (t < mid[-1] - T / 2)
    np.testing.assert_allclose(xd[cruise], 0.25, atol=1e-12)
    np.testing.assert_allclose(xdd[cruise], 0.0, atol=1e-12)
    stance = np.array([steps.stance_during(i)[0] for i in range(1, 5)])
    np.testing.assert_allclose(jnp.interp(mid[1:5], t, x), stance, atol=1e-12)
    ends = (t < mid[0] - T / 2) | (t > mid[-1] + T / 2)
    np.testing.assert_allclose(xd[ends], 0.0, atol=1e-12)
    np.testing.assert_allclose(x[-1], steps.positions[-1, 0], atol=1e-12)
    np.testing.assert_allclose(np.gradient(x, DT), xd, atol=2e-4)
    np.testing.assert_allclose(np.gradient(xd, DT), xdd, atol=2e-3)
    # No jump in acceleration: a sample's change is at most the blend's peak jerk
    # times dt (the smooth step's second derivative peaks at 10/√3).
    jerk = 0.25 * (10 / np.sqrt(3)) / T**2
    assert float(jnp.max(jnp.abs(jnp.diff(xdd)))) <= 1.001 * jerk * DT
    # The whole plan: lateral sway from preview control, the cart-table ZMP of both.
    ref = steps.zmp_reference(t)
    preview = gaitgeo.preview_com(ref, DT, 0.7)
    paper = gaitgeo.lipm_geodesic_com(steps, preview, t, 0.7)
    np.testing.assert_array_equal(paper.com[:, 1], preview.com[:, 1])
    cart = paper.com - 0.7 / gaitgeo.models.GRAVITY * paper.com_acceleration
    np.testing.assert_allclose(paper.zmp, cart)


def test_walk_names_an_unknown_com_plan():
    with pytest.raises(ValueError, match="com must be one of .*lipm-geodesic"):
        gaitgeo.gait.walk("talos", com="zmp")


def test_the_ground_wrench_is_split_with_each_centre_of_pressure_in_its_sole():
    # Double support, G1-like soles (0.20 x 0.08 m, level, facing +x), the left one a
    # step ahead: a ZMP inside the soles' hull but 6 cm off the line between their
    # centres, outside both soles. The split's centres of pressure are each 1 cm
    # (SPLIT_MARGIN) inside their own sole, and the two wrenches sum to the total.
    centres = [jnp.array([0.1, 0.06]), jnp.array([-0.1, -0.06])]
    half = jnp.array([0.1, 0.04])
    total = gaitgeo.models.floating.Wrench(
        jnp.array([3.0, -2.0, 300.0]), jnp.array([0.0, 0.0, 0.5])
    )
    for zmp in (jnp.array([-0.02, 0.06]), jnp.array([0.05, 0.0]), jnp.array([-0.12, -0.05])):
        # The total wrench with its zero-moment point at `zmp` and a free yaw moment.
        p = jnp.concatenate([zmp, jnp.zeros(1)])
        wrench = gaitgeo.models.floating.Wrench(
            total.force, jnp.cross(p, total.force) + total.torque
        )
        np.testing.assert_allclose(zmp_of(wrench), zmp, atol=1e-12)
        share = _contact_share(centres, zmp, jnp.array([True, True]), half)
        parts = _split(wrench, zmp, centres, share)
        np.testing.assert_allclose(sum(f for f, _ in parts), wrench.force, atol=1e-12)
        np.testing.assert_allclose(sum(m for _, m in parts), wrench.torque, atol=1e-12)
        for (force, moment), centre in zip(parts, centres):
            if float(force[2]) == 0.0:  # unloaded (the ZMP inside the other sole)
                continue
            cop = zmp_of(gaitgeo.models.floating.Wrench(force, moment))
            # Inside by SPLIT_MARGIN (each of these ZMPs is that far inside the hull).
            inside = np.asarray(half) - np.abs(np.asarray(cop - centre))
            assert inside.min() >= SPLIT_MARGIN - 1e-12, (zmp, cop)
    # Single support: the standing foot carries it all, its centre of pressure the ZMP.
    assert float(_contact_share(centres, zmp, jnp.array([False, True]), half)) == 0.0
    # There, the projection's share alone would put both centres of pressure 5.3 cm to
    # the side of their soles' centres, outside the 4 cm half-width.
    zmp = jnp.array([-0.02, 0.06])
    d = centres[0] - centres[1]
    between = jnp.dot(zmp - centres[1], d) / jnp.dot(d, d)
    offset = zmp - (centres[1] + between * d)
    assert float(offset[1]) > 0.05
