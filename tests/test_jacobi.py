"""Jacobi-metric geodesics are the robot's passive motions (issue 12, part 1): zero
torque under gaitgeo's inverse dynamics, energy conserved, the same motion as an
independent integration of the full dynamics, and the fixed-duration search."""

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gaitgeo
from gaitgeo._trace import TRACES
from gaitgeo.models import SWING_LEG_STATE_0, swing_leg

LEG = swing_leg()
QA = jnp.asarray(SWING_LEG_STATE_0)
QB = QA + jnp.array([0.25, -0.15, 0.1])  # V(qb) is 1.07 J below V(qa)
FINE = gaitgeo.Shooting(nodes=129, steps=32)


def _energy():
    v_max = max(float(LEG.potential_energy(QA)), float(LEG.potential_energy(QB)))
    # 3 J of kinetic energy at the higher end. With less than ~2 J the shortest path
    # of the Jacobi metric runs into V = H (the metric vanishes there, so short paths
    # hug it), and every solver reports energy_boundary_reached: see the last test.
    return v_max + 3.0


@pytest.fixture(scope="module")
def passive():
    H = _energy()
    # Torques come from the path's second derivative: solve it finely (the residual
    # torque is the discretisation error, 1e-4 N m with the default 8 steps and 33 nodes).
    geo = gaitgeo.solve_passive(LEG, QA, QB, H, FINE)
    assert geo.success
    traj = gaitgeo.JacobiTrajectory(geo, LEG, H)
    return H, geo, traj


def test_a_retimed_jacobi_geodesic_needs_no_torque_and_conserves_energy(passive):
    H, geo, traj = passive
    samples = traj.sample(101)
    assert float(samples.t[-1]) == pytest.approx(float(traj.duration))
    np.testing.assert_allclose(samples.q[0], QA, atol=1e-12)
    np.testing.assert_allclose(samples.q[-1], QB, atol=1e-8)
    tau = jax.vmap(lambda q, qd, qdd: gaitgeo.inverse_dynamics(LEG, q, qd, qdd))(
        samples.q, samples.qd, samples.qdd
    )
    gravity = jax.vmap(LEG.gravity_torques)(samples.q)
    # Zero torque to the solve's tolerance, against gravity torques of ~10 N m.
    assert float(jnp.max(jnp.abs(tau))) < 1e-6 * float(jnp.max(jnp.abs(gravity)))
    total = jax.vmap(LEG.kinetic_energy)(samples.q, samples.qd) + jax.vmap(LEG.potential_energy)(
        samples.q
    )
    np.testing.assert_allclose(total, H, rtol=1e-9)
    # effort accepts it: the torque it needs is (numerically) zero, gravity included.
    eff = gaitgeo.effort(LEG, traj, samples=101)
    assert float(eff.peak_torque) < 1e-6 * float(jnp.max(jnp.abs(gravity)))


def _released(traj, points: int = 9):
    """An independent check: `q̈ = −M⁻¹(C q̇ + G)` integrated by diffrax (adaptive
    Dopri8, no code shared with gaitgeo's integrators) from the trajectory's initial
    state; the positions it reaches and the trajectory's, at `points` times."""

    def field(t, y, args):
        q, qd = y
        rhs = -(gaitgeo.coriolis_torques(LEG, q, qd) + LEG.gravity_torques(q))
        return qd, jnp.linalg.solve(LEG.mass_matrix(q), rhs)

    q0, qd0, _, _ = traj.derivatives(jnp.zeros(()))
    ts = jnp.linspace(0.0, traj.duration, points)
    sol = dfx.diffeqsolve(
        dfx.ODETerm(field),
        dfx.Dopri8(),
        0.0,
        traj.duration,
        None,
        (q0, qd0),
        saveat=dfx.SaveAt(ts=ts),
        stepsize_controller=dfx.PIDController(rtol=1e-12, atol=1e-12),
        max_steps=10_000,
    )
    return sol.ys[0], jax.vmap(traj.position)(ts)


def test_the_full_dynamics_released_from_the_same_state_follow_it(passive):
    H, geo, traj = passive
    released, planned = _released(traj)
    np.testing.assert_allclose(released, planned, atol=1e-7)


def test_the_fixed_duration_search_recovers_the_energy(passive):
    H, geo, traj = passive
    T = float(traj.duration)
    motion = gaitgeo.passive_motion(LEG, QA, QB, T, method=FINE, tol=1e-11)
    assert bool(motion.success), gaitgeo.RESULTS[motion.result]
    assert float(motion.duration) == pytest.approx(T, rel=1e-10)
    assert float(motion.energy) == pytest.approx(H, rel=1e-7)
    # Faster swings need more energy. (Slower ones than ~1.05 T have none on this
    # branch: below ~2.5 J the shortest Jacobi path runs into V = H.)
    faster = gaitgeo.passive_motion(LEG, QA, QB, 0.8 * T)
    traces = TRACES["passive_motion"]
    fastest = gaitgeo.passive_motion(LEG, QA, QB, 0.6 * T)
    assert TRACES["passive_motion"] == traces  # a new duration: the same program
    assert faster.success and fastest.success
    assert H < float(faster.energy) < float(fastest.energy)
    assert float(faster.duration) == pytest.approx(0.8 * T, rel=1e-8)


def test_no_passive_motion_and_unreachable_energies_are_reported():
    R = gaitgeo.RESULTS
    # Below V(qa) no motion starts there; at V(qa) + 1 J the shortest Jacobi path
    # runs into V = H.
    for energy in (float(LEG.potential_energy(QA)) - 0.5, _energy() - 2.0):
        geo = gaitgeo.solve_passive(LEG, QA, QB, energy)
        assert geo.result == R.energy_boundary_reached and not geo.success
    # A swing so slow that even the least energy in the range is too fast.
    slow = gaitgeo.passive_motion(LEG, QA, QB, 100.0)
    assert slow.result == R.no_passive_motion and not slow.success
    with pytest.raises(ValueError, match="duration must be positive"):
        gaitgeo.passive_motion(LEG, QA, QB, 0.0)
    with pytest.raises(TypeError, match="robot model"):
        gaitgeo.jacobi_metric(LEG.metric, 1.0)


def test_command_line_plans_a_passive_motion(tmp_path, capsys):
    from gaitgeo import cli

    out = tmp_path / "passive.csv"
    H = _energy()
    argv = ["plan", "swing-leg", "--start", "-0.5,1.03,-0.49", "--end", "-0.25,0.88,-0.39"]
    argv += ["--timing", "passive", "--method", "shooting", "--samples", "21"]
    assert cli.main([*argv, "--energy", repr(H), "--out", str(out)]) == 0
    assert "zero joint torque" in capsys.readouterr().out
    rows = out.read_text().splitlines()
    header = rows[0].split(",")
    torque = [i for i, h in enumerate(header) if h.endswith("_torque [N m]")]
    values = np.array([[float(r.split(",")[i]) for i in torque] for r in rows[1:]])
    assert len(rows) == 22 and np.max(np.abs(values)) < 1e-3  # 8-step discretisation
    # --energy needs --timing passive: exit 2 before any work.
    assert cli.main(argv[:-6] + ["--energy", "1.0"]) == 2
    assert "--timing passive" in capsys.readouterr().err


# -- passive motions of a given duration by shooting (any branch) ------------------------


#: The shooting search's settings in these tests, one compiled program: four starts (bent
#: by 0.2 rad: far-flung starts that do not converge run all 300 steps) and
#: a grid of 32 segments of 8 RK4 steps (256 steps over the Jacobi motion;
#: the defaults' 32 × 32 are for swings of seconds).
SHOOTING = dict(starts=4, spread=0.2, segments=32, substeps=8)


@pytest.fixture(scope="module")
def shot(passive):
    """The shooting search at the Jacobi motion's own duration."""
    H, geo, traj = passive
    return gaitgeo.passive_bvp(LEG, QA, QB, float(traj.duration), **SHOOTING)


def test_shooting_finds_passive_motions_the_full_dynamics_follow(passive, shot):
    H, geo, traj = passive
    assert bool(shot.success), gaitgeo.RESULTS[shot.result]
    assert bool(shot.converged[shot.index]) and float(shot.miss[shot.index]) < 1e-9
    motion = shot.trajectory()
    # Zero torque under the inverse dynamics, between the grid points too (the
    # interpolant's error), against gravity torques of ~10 N m.
    samples = motion.sample(101)
    tau = jax.vmap(lambda q, qd, qdd: gaitgeo.inverse_dynamics(LEG, q, qd, qdd))(
        samples.q, samples.qd, samples.qdd
    )
    assert float(jnp.max(jnp.abs(tau))) < 1e-5
    np.testing.assert_allclose(samples.q[0], QA, atol=1e-14)
    np.testing.assert_allclose(samples.q[-1], QB, atol=1e-9)
    # Every converged start is a passive motion the independent integration follows.
    for k in shot.distinct():
        released, planned = _released(shot.trajectory(k))
        np.testing.assert_allclose(released, planned, atol=1e-7)
    # The Jacobi branch's motion (another method: a geodesic of the Jacobi metric,
    # retimed) is among them.
    ts = jnp.linspace(0.0, traj.duration, 9)
    jacobi = jax.vmap(traj.position)(ts)
    gaps = [
        float(jnp.max(jnp.abs(jax.vmap(shot.trajectory(k).position)(ts) - jacobi)))
        for k in shot.distinct()
    ]
    assert min(gaps) < 1e-6, gaps


def test_shooting_continues_a_branch_in_the_duration_on_one_program(passive, shot):
    H, geo, traj = passive
    T = float(traj.duration)
    # From the motion at T, the branch at 0.95 T, then from that one at 0.9 T: the
    # Jacobi-metric search's motion. (Counted between two calls of the test's own: the
    # module's fixtures trace outside its strict dtype promotion.)
    near = gaitgeo.passive_bvp(LEG, QA, QB, 0.95 * T, guess=shot.trajectory(), **SHOOTING)
    traces = TRACES["passive_bvp"]
    nearer = gaitgeo.passive_bvp(LEG, QA, QB, 0.9 * T, guess=near.trajectory(0), **SHOOTING)
    assert TRACES["passive_bvp"] == traces  # new duration and guess: the same program
    assert bool(near.converged[0]) and bool(nearer.converged[0]) and bool(nearer.success)
    search = gaitgeo.passive_motion(LEG, QA, QB, 0.9 * T, method=FINE, tol=1e-11)
    assert bool(search.success)
    ts = jnp.linspace(0.0, 0.9 * T, 9)
    np.testing.assert_allclose(
        jax.vmap(nearer.trajectory(0).position)(ts),
        jax.vmap(search.trajectory().position)(ts),
        atol=1e-6,
    )


def test_the_passive_flow_calls_no_lapack_kernel():
    # Two batched LAPACK kernels in flight at once deadlocked XLA's two-thread CPU pool
    # in passive_bvp's program (tests/passive_bvp_lapack.py): the forward dynamics
    # solve with M(q) by the written-out L D Lᵀ instead.
    q = jnp.broadcast_to(QA, (64, 3))
    hlo = jax.jit(jax.vmap(LEG.forward_dynamics)).lower(q, q).compile().as_text()
    assert 'custom_call_target="lapack' not in hlo
    np.testing.assert_allclose(
        LEG.forward_dynamics(QA, QB),
        jnp.linalg.solve(
            LEG.mass_matrix(QA), -(gaitgeo.coriolis_torques(LEG, QA, QB) + LEG.gravity_torques(QA))
        ),
        rtol=1e-12,
    )


def test_shooting_reports_no_passive_motion_and_bad_inputs(shot):
    R = gaitgeo.RESULTS
    # 100 s: none of the starts converges (the flow over 100 s is chaotic).
    slow = gaitgeo.passive_bvp(LEG, QA, QB, 100.0, **SHOOTING)
    assert slow.result == R.no_passive_motion and not bool(slow.success)
    # Each start's miss is large or NaN (a start that diverged).
    assert not bool(jnp.any(slow.converged)) and not bool(jnp.any(slow.miss <= 1e-9))
    for kwargs, match in [
        (dict(starts=0), "starts must be an integer"),
        (dict(segments=2.5), "segments must be an integer"),
        (dict(tol=0.0), "tol and accuracy must be positive"),
        (dict(accuracy=-1.0), "tol and accuracy must be positive"),
        (dict(guess="line"), "guess must be a trajectory"),
    ]:
        with pytest.raises((ValueError, TypeError), match=match):
            gaitgeo.passive_bvp(LEG, QA, QB, 0.5, **kwargs)
    with pytest.raises(ValueError, match=r"qb must have shape \(3,\)"):
        gaitgeo.passive_bvp(LEG, QA, QB[:2], 0.5)
    with pytest.raises(ValueError, match="duration must be positive"):
        gaitgeo.passive_bvp(LEG, QA, QB, -1.0)
    with pytest.raises(TypeError, match="robot model"):
        gaitgeo.passive_bvp(LEG.metric, QA, QB, 0.5)
