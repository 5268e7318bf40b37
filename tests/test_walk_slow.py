"""The walk's slow properties (`make test-slow`; each compiles a walk program of its
own, minutes each on two cores, so `make test` leaves them out): the design
gradient through a whole walk against finite differences, a symmetric gait's mirror
symmetry, batches walked alone, and a walk with least-effort swings.

Both plan with cubic swings: the geodesic swing's derivatives and symmetry are the
swing solver's own tests' (`test_constraints.py`); what is tested here is the walk
around it (COM plan, key states, whole-body inverse kinematics, dynamics)."""

import dataclasses
import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import simpson

from gaitgeo import Footsteps
from gaitgeo.design import load_spec, run_spec, walk_design
from gaitgeo.design._walk import walk_study
from gaitgeo.gait import check_walk, walk, walk_batch, walker

pytestmark = pytest.mark.slow


def test_copper_loss_per_metre_differentiates_in_the_gait():
    # The design objective's forward-mode gradient through the whole walk, in the step
    # length, the COM height and the step duration (the walk's traced time scale).
    design = walk_design(walker("g1"), steps=3)
    params = {
        "step_length": jnp.asarray(0.2),
        "com_height": jnp.asarray(0.62),
        "step_duration": jnp.asarray(0.7),
    }
    value, grad = design.value_and_grad(params)
    assert float(value) == pytest.approx(float(design.value(params)), rel=1e-12)
    h = 1e-5
    fd = {}
    for name in params:
        up = {**params, name: params[name] + h}
        down = {**params, name: params[name] - h}
        fd[name] = float((design.value(up) - design.value(down)) / (2 * h))
        assert float(grad[name]) == pytest.approx(fd[name], rel=1e-6)
        assert abs(float(grad[name])) > 1e3  # J/m per m or per s: each matters
    # At a given speed the step lasts step_length / speed: the same walk, and the
    # objective's slope along the step length is the chain rule's.
    speed = 0.2 / 0.7
    paced = walk_design(walker("g1"), steps=3, speed=speed)
    fixed = {"step_length": params["step_length"], "com_height": params["com_height"]}
    assert float(paced.value(fixed)) == pytest.approx(float(value), rel=1e-12)
    up, down = ({**fixed, "step_length": fixed["step_length"] + d} for d in (h, -h))
    along = float((paced.value(up) - paced.value(down)) / (2 * h))
    chain = float(grad["step_length"]) + float(grad["step_duration"]) / speed
    assert along == pytest.approx(chain, rel=1e-6)
    with pytest.raises(ValueError, match="step_length / speed"):
        paced.value(params)


def _mirror_symmetric(w):
    """The walker made exactly mirror-symmetric: its lumped torso and arms, and the
    right leg's link inertias the left's reflected (the URDFs' are not quite: the G1's
    base COM is 0.14 mm off the sagittal plane and its legs' products of inertia
    differ by up to 9e-5 kg m² from each other's mirror image)."""
    inertia = w.body.base_inertia
    for i, j in ((0, 1), (1, 0), (1, 2), (2, 1)):
        inertia = inertia.at[i, j].set(0.0)
    legs = w.body.legs
    n = w.n_joints // 2
    mirror = jnp.diag(jnp.asarray([1.0, -1.0, 1.0]))
    links = legs.inertias.at[n:].set(mirror @ legs.inertias[:n] @ mirror)
    body = eqx.tree_at(
        lambda b: (b.base_com, b.base_inertia, b.legs.inertias),
        w.body,
        (w.body.base_com.at[1].set(0.0), inertia, links),
    )
    return eqx.tree_at(lambda w: w.body, w, body)


def test_a_symmetric_gait_gives_mirror_symmetric_joint_trajectories():
    g1 = _mirror_symmetric(walker("g1"))
    motions = [
        walk(g1, Footsteps.straight(3, 0.2, g1.straight_width(), first_left=left), swing="cubic")
        for left in (True, False)
    ]
    a, b = motions
    # Reflected in the sagittal plane: roll and yaw joints (about x and z) change sign,
    # pitch joints (about y) do not; the legs swap.
    axes = g1.chains.tree.axes
    sign = np.asarray([1.0 if axis == (0.0, 1.0, 0.0) else -1.0 for axis in axes])
    n = len(sign)
    swapped = np.concatenate([np.asarray(b.q)[:, n:], np.asarray(b.q)[:, :n]], axis=1)
    np.testing.assert_allclose(np.asarray(a.q), swapped * np.tile(sign, 2), atol=1e-9)
    np.testing.assert_allclose(a.base_position[:, 0], b.base_position[:, 0], atol=1e-9)
    np.testing.assert_allclose(a.base_position[:, 1], -b.base_position[:, 1], atol=1e-9)
    np.testing.assert_allclose(a.zmp[:, 1], -b.zmp[:, 1], atol=1e-9)
    assert float(jnp.max(jnp.abs(a.q[:, 1]))) > 1e-3  # the hips do roll


def test_walk_spec_runs_to_a_report_checked_by_pinocchio(tmp_path):
    # `gaitgeo design walk_g1`'s run, shortened (3 steps, 2 optimiser steps): the
    # before/after table holds the walk's own rows, each design checked by Pinocchio.
    spec = dataclasses.replace(
        load_spec("walk_g1"), study=walk_study("g1", steps=3, speed=0.25), steps=2
    )
    result, table = run_spec(spec, str(tmp_path), progress=False)
    rows = {r["measure"]: r for r in table}
    assert set(rows) >= {
        "copper_loss per metre",
        "least ZMP margin",
        "largest torque / limit",
        "legs reach the plan",
        "step duration",
        "objective (as optimised)",
    }
    # At the spec's 0.25 m/s each step lasts its length over the speed.
    assert rows["step duration"]["initial"] == pytest.approx(0.2 / 0.25, rel=1e-12)
    assert rows["legs reach the plan"]["initial"] == rows["legs reach the plan"]["optimised"] == 1
    assert (
        rows["objective (as optimised)"]["optimised"] <= rows["objective (as optimised)"]["initial"]
    )
    # With no torque over its limit, the objective is the copper loss per metre.
    if rows["largest torque / limit"]["initial"] < 1:
        assert rows["copper_loss per metre"]["initial"] == pytest.approx(
            rows["objective (as optimised)"]["initial"], rel=1e-9
        )
    assert np.isfinite(rows["least ZMP margin"]["optimised"])
    best = json.loads((tmp_path / "best.json").read_text())
    assert best["study"] == "walk" and set(best["params"]) == {"step_length", "com_height"}
    optimised = best["params"]["step_length"] / 0.25
    assert rows["step duration"]["optimised"] == pytest.approx(optimised, rel=1e-9)
    assert "checked by Pinocchio" in (tmp_path / "before_after.md").read_text()


@pytest.mark.parametrize("swing", ["cubic", "geodesic"])
def test_a_batch_of_walks_is_its_rows_walked_alone(swing):
    # Spline swings are vmapped over the rows; geodesic ones are walked one after
    # another on each device (`map_rows`): either way each row is the walk alone. (A
    # least-effort row differs from its walk alone by up to 5.7e-5 rad: its Gauss–Newton
    # tolerance, 1e-8 on the cost, leaves the swing's positions that loose.) The
    # second row's steps last 1 s, not the grid's 0.8 s: it is the walk alone with
    # every duration and the sampling step 1.25 times longer.
    g1 = walker("g1")
    lengths, heights, durations = [0.15, 0.22], [0.62, 0.6], [0.8, 1.0]
    batch = walk_batch(g1, lengths, heights, durations, steps=3, swing=swing)
    assert batch.q.shape[0] == 2 and batch.swing_result.shape == (2, 3)
    np.testing.assert_allclose(batch.time_scale, [1.0, 1.25], rtol=1e-12)
    width = g1.straight_width()
    for i, scale in enumerate([1.0, 1.25]):
        steps = Footsteps.straight(
            3,
            lengths[i],
            width,
            step_duration=0.8 * scale,
            double_support=0.2 * scale,
            standing=1.0 * scale,
        )
        one = walk(g1, steps, com_height=heights[i], swing=swing, dt=0.01 * scale)
        np.testing.assert_allclose(batch.t[i], one.t, rtol=1e-12)
        np.testing.assert_allclose(batch.q[i], one.q, atol=1e-8)
        np.testing.assert_allclose(batch.qdd[i], one.qdd, atol=1e-6)
        np.testing.assert_allclose(batch.com[i], one.com, atol=1e-10)
        np.testing.assert_allclose(batch.torque[i], one.torque, atol=1e-5, rtol=1e-7)
        np.testing.assert_array_equal(batch.swing_result[i], one.swing_result)
    assert not np.allclose(batch.q[0], batch.q[1])  # the rows are different walks


def _swing_efforts(g1, motion):
    """Each swing's `∫ τᵀτ dt` on its leg's fixed-base chain, from the walk's own joint
    samples (Simpson's rule over the swing's samples)."""
    out = []
    for side, joints in enumerate(g1.leg_joints):
        chain = g1.chain(side)
        swinging = ~np.asarray(motion.contact[:, side])
        edges = np.flatnonzero(np.diff(np.concatenate([[0], swinging.astype(int), [0]])))
        for lo, hi in zip(edges[::2], edges[1::2]):
            k = slice(lo - 1, hi + 1)  # lift-off and touch-down included
            q, qd, qdd = (np.asarray(a[k][:, joints]) for a in (motion.q, motion.qd, motion.qdd))
            tau = np.asarray(jax.vmap(chain.inverse_dynamics)(q, qd, qdd))
            out.append((lo, simpson(np.sum(tau**2, axis=1), x=np.asarray(motion.t[k]))))
    return [e for _, e in sorted(out)]


def test_least_effort_swings_walk_checked_and_cost_their_legs_less():
    # A G1 walk with least-effort swings passes Pinocchio's check (the soles above the
    # floor, the joints inside their limits, the ZMP inside the support), and each
    # swing costs its leg's chain less ∫τᵀτ dt than the geodesic swing of the same walk.
    g1 = walker("g1")
    least = walk(g1, steps=3, swing="least-effort")
    geodesic = walk(g1, steps=3, swing="geodesic")
    np.testing.assert_array_equal(least.swing_result, 0)
    check = check_walk(g1, least)
    assert check.failures() == [], check.failures()
    assert float(np.min(check.clearance)) >= 0.0
    mine, theirs = _swing_efforts(g1, least), _swing_efforts(g1, geodesic)
    assert len(mine) == 3
    assert all(a < b for a, b in zip(mine, theirs)), (mine, theirs)
