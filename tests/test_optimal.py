"""The minimum-effort reference (`gaitgeo.optimal`): closed forms, an independent
optimal-control solver (CasADi + IPOPT), implicit gradients, batching and bad inputs."""

import csv
import functools
import inspect
import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import QA_LEG, QB_LEG
from scipy.integrate import simpson

import gaitgeo
from gaitgeo import optimal
from gaitgeo._trace import TRACES
from gaitgeo.models import PlanarChain, swing_leg, with_motors

casadi_reference = pytest.importorskip("casadi_reference", reason="needs casadi")

QA, QB = jnp.asarray(QA_LEG), jnp.asarray(QB_LEG)
ZERO = jnp.zeros(3)
NODES = 16


@pytest.fixture(scope="module")
def leg():
    return swing_leg()


def test_lgl_differentiation_is_exact_for_polynomials():
    x, w, D = optimal.lgl_nodes(24)
    assert w.sum() == pytest.approx(2.0, abs=1e-14)
    for k in range(24):
        np.testing.assert_allclose(D @ x**k, k * x ** max(k - 1, 0), atol=1e-11)
    assert np.sum(w * x ** (2 * 24 - 4)) == pytest.approx(2 / (2 * 24 - 3), abs=1e-14)


def test_single_link_rest_to_rest_has_the_closed_form_minimum():
    # τ = I q̈ without gravity: the optimum is the cubic, ∫τ² dt = 12 I² Δ² / T³.
    m, g, i_c, T, qa, qb = 2.0, 0.3, 0.05, 0.7, 0.1, 1.3
    link = PlanarChain([0.5], [g], [m], [i_c], gravity=0.0)
    opt = optimal.minimum_effort(link, [qa], [qb], T, va=[0.0], vb=[0.0], nodes=8)
    inertia = m * g**2 + i_c
    assert bool(opt.success)
    assert float(opt.cost) == pytest.approx(12 * inertia**2 * (qb - qa) ** 2 / T**3, rel=1e-12)
    s = np.linspace(0, 1, 9)
    cubic = qa + (qb - qa) * (3 * s**2 - 2 * s**3)
    q = jax.vmap(opt.trajectory.position)(jnp.asarray(s * T))
    np.testing.assert_allclose(q[:, 0], cubic, atol=1e-12)
    # τ = I q̈ is linear in the motion: the Gauss-Newton Hessian is the exact one, so
    # it takes the same Newton steps to the same optimum.
    gn = optimal.minimum_effort(
        link, [qa], [qb], T, va=[0.0], vb=[0.0], nodes=8, hessian="gauss-newton"
    )
    assert float(gn.cost) == pytest.approx(float(opt.cost), rel=1e-12)
    assert int(gn.iterations) == int(opt.iterations)


def test_free_end_velocities_without_gravity_give_the_uniform_geodesic():
    leg0 = swing_leg(gravity=0.0)
    opt = optimal.minimum_effort(leg0, QA, QB, 0.5, nodes=NODES)
    spline = gaitgeo.effort(leg0, gaitgeo.CubicSpline.between(QA, QB, 0.5)).torque_sq
    assert bool(opt.success)
    assert float(opt.cost) < 1e-20 * float(spline)  # zero inertial torque
    geo = gaitgeo.solve_geodesic(leg0, QA, QB)
    on_geodesic = jax.vmap(gaitgeo.GeodesicTrajectory(geo, 0.5).position)(opt.t)
    np.testing.assert_allclose(opt.q, on_geodesic, atol=1e-9)


@pytest.fixture(scope="module")
def ipopt(leg):
    return casadi_reference.IpoptMinimumEffort(leg, NODES, 2 * NODES)


@pytest.mark.parametrize("duration", [0.3, 0.5, 1.0])
def test_rest_to_rest_optimum_agrees_with_ipopt(leg, ipopt, duration):
    cost, q_ref, stats = ipopt.solve(QA_LEG, QB_LEG, duration)
    assert stats["return_status"] == "Solve_Succeeded"
    opt = optimal.minimum_effort(leg, QA, QB, duration, va=ZERO, vb=ZERO, nodes=NODES)
    assert bool(opt.success)
    assert float(opt.cost) == pytest.approx(cost, rel=1e-6)
    np.testing.assert_allclose(opt.q, q_ref, atol=1e-5)
    # The optimum is a KKT point: the reduced gradient is at rounding level.
    assert float(opt.gradient_norm) < 1e-6 * float(opt.cost)
    # It is far cheaper than the planners (the paper's spline needs 1.6x-11x more).
    spline = gaitgeo.effort(leg, gaitgeo.CubicSpline.between(QA, QB, duration)).torque_sq
    assert float(opt.cost) < float(spline)


def test_local_optima_are_confirmed_by_ipopt_from_either_start(leg, ipopt):
    # At 2 s the problem has several local minima, and the two solvers, from the same
    # cubic, reach different ones. Each accepts the other's as optimal.
    cost_ref, q_ref, _ = ipopt.solve(QA_LEG, QB_LEG, 2.0)
    opt = optimal.minimum_effort(leg, QA, QB, 2.0, va=ZERO, vb=ZERO, nodes=NODES)
    cost_back, _, stats = ipopt.solve(QA_LEG, QB_LEG, 2.0, q0=np.asarray(opt.q))
    assert stats["return_status"] == "Solve_Succeeded"
    assert cost_back == pytest.approx(float(opt.cost), rel=1e-6)
    guess = optimal.CollocationTrajectory(jnp.asarray(ipopt.tr["Vinv"] @ q_ref), jnp.asarray(2.0))
    again = optimal.minimum_effort(leg, QA, QB, 2.0, va=ZERO, vb=ZERO, nodes=NODES, guess=guess)
    assert bool(again.success)
    assert float(again.cost) == pytest.approx(cost_ref, rel=1e-6)


def test_free_end_velocities_and_mechanical_work_agree_with_ipopt(leg):
    ref = casadi_reference.IpoptMinimumEffort(leg, NODES, 2 * NODES, fixed=False)
    cost, _, _ = ref.solve(QA_LEG, QB_LEG, 0.3)
    opt = optimal.minimum_effort(leg, QA, QB, 0.3, nodes=NODES)
    assert bool(opt.success)
    assert float(opt.cost) == pytest.approx(cost, rel=1e-6)
    fixed = optimal.minimum_effort(leg, QA, QB, 0.3, va=ZERO, vb=ZERO, nodes=NODES)
    assert float(opt.cost) < 1e-3 * float(fixed.cost)  # nearly passive, with free ends
    # At 0.7 s the two reach different local minima from the same start; each
    # confirms the other's.
    cost, q_ref, _ = ref.solve(QA_LEG, QB_LEG, 0.7)
    opt = optimal.minimum_effort(leg, QA, QB, 0.7, nodes=NODES)
    back, _, stats = ref.solve(QA_LEG, QB_LEG, 0.7, q0=np.asarray(opt.q))
    assert back == pytest.approx(float(opt.cost), rel=1e-6)
    guess = optimal.CollocationTrajectory(jnp.asarray(ref.tr["Vinv"] @ q_ref), jnp.asarray(0.7))
    again = optimal.minimum_effort(leg, QA, QB, 0.7, nodes=NODES, guess=guess)
    assert float(again.cost) == pytest.approx(cost, rel=1e-6)

    # Smoothed work has many local minima within 1e-5 of each other: from the same
    # cubic the two solvers reach two of them, and each confirms the other's.
    work_ref = casadi_reference.IpoptMinimumEffort(leg, NODES, 2 * NODES, cost="work")
    cost_w, q_w, _ = work_ref.solve(QA_LEG, QB_LEG, 0.5)
    work = optimal.minimum_effort(leg, QA, QB, 0.5, va=ZERO, vb=ZERO, nodes=NODES, cost="work")
    assert bool(work.success)
    assert float(work.cost) == pytest.approx(cost_w, rel=1e-4)
    back, _, stats = work_ref.solve(QA_LEG, QB_LEG, 0.5, q0=np.asarray(work.q))
    assert stats["return_status"] == "Solve_Succeeded"
    assert back == pytest.approx(float(work.cost), rel=1e-6)
    guess = optimal.CollocationTrajectory(jnp.asarray(work_ref.tr["Vinv"] @ q_w), jnp.asarray(0.5))
    again = optimal.minimum_effort(
        leg, QA, QB, 0.5, va=ZERO, vb=ZERO, nodes=NODES, cost="work", guess=guess
    )
    assert float(again.cost) == pytest.approx(cost_w, rel=1e-6)


def test_least_work_meets_its_hard_lower_bound_and_agrees_with_ipopt_slacks(leg):
    # Rest to rest in 0.3 s: the cubic and minimum-jerk swings spend 1.6 % and 11 %
    # more than the work bound |ΔT + ΔV| = ΔV; the least work meets it (gravity brakes
    # the swing), which certifies it as the least possible.
    work = optimal.minimum_work(leg, QA, QB, 0.3, va=ZERO, vb=ZERO, nodes=NODES)
    assert bool(work.success) and bool(jnp.all(work.solved))
    rise = float(leg.potential_energy(QB) - leg.potential_energy(QA))
    assert float(work.bound) == pytest.approx(rise, rel=1e-12)
    assert float(work.work) >= rise * (1 - 1e-6)  # Simpson on 4,001 samples of its kinks
    assert float(work.gap) < 1e-5 * rise
    measured = gaitgeo.effort(leg, work.trajectory, samples=4001).work  # unsmoothed
    assert float(measured) == pytest.approx(float(work.work), rel=1e-6)
    for planner in (gaitgeo.CubicSpline.between(QA, QB, 0.3), gaitgeo.MinimumJerk(QA, QB, 0.3)):
        assert float(gaitgeo.effort(leg, planner, samples=4001).work) > 1.01 * float(work.work)
    # IPOPT on the same collocation, the absolute value exact by slack variables for the
    # power's positive and negative parts at the same quadrature points.
    ref = casadi_reference.IpoptMinimumEffort(leg, NODES, 8 * NODES, cost="work-slack")
    cost, q_ref, stats = ref.solve(QA_LEG, QB_LEG, 0.3)
    assert stats["return_status"] == "Solve_Succeeded"
    ipopt = optimal.CollocationTrajectory(jnp.asarray(ref.tr["Vinv"] @ q_ref), jnp.asarray(0.3))
    ipopt_work = float(gaitgeo.effort(leg, ipopt, samples=4001).work)
    assert ipopt_work >= rise * (1 - 1e-6)
    assert float(work.work) <= ipopt_work * (1 + 1e-6)
    assert cost == pytest.approx(float(work.work), rel=1e-5)
    # A free end velocity: the end's kinetic energy is free, the bound ΔV still holds
    # (from rest), and with both ends free it is zero.
    assert float(optimal.work_bound(leg, QA, QB, ZERO, None)) == pytest.approx(rise, rel=1e-12)
    assert float(optimal.work_bound(leg, QB, QA, None, ZERO)) == pytest.approx(rise, rel=1e-12)
    assert float(optimal.work_bound(leg, QA, QB)) == 0.0
    before = TRACES["minimum_effort"], TRACES["unsmoothed_work"]
    again = optimal.minimum_work(leg, QA, QB, 0.4, va=ZERO, vb=ZERO, nodes=NODES)
    assert (TRACES["minimum_effort"], TRACES["unsmoothed_work"]) == before  # new duration
    assert float(again.work) >= float(again.bound) * (1 - 1e-6)
    with pytest.raises(ValueError, match="smoothing must be positive"):
        optimal.minimum_work(leg, QA, QB, 0.3, smoothing=(1e-2, 0.0))
    with pytest.raises(ValueError, match="samples must be odd"):
        optimal.minimum_work(leg, QA, QB, 0.3, samples=400)


def test_gauss_newton_reaches_the_exact_hessians_optimum(leg):
    # The Gauss-Newton Hessian (first derivatives of the inverse dynamics only)
    # converges to the exact one's optimum. Its decrement understates the distance to
    # the optimum (linear convergence): at the default rtol it stops with a gradient of
    # 1e-5 against the exact Hessian's 2e-10, so it is run tighter. (From the same start
    # the two can reach different local optima: at 0.5 s, 12.64 against 11.23.)
    kwargs = dict(va=ZERO, vb=ZERO, nodes=NODES)
    exact = optimal.minimum_effort(leg, QA, QB, 1.0, **kwargs)
    gn = optimal.minimum_effort(
        leg, QA, QB, 1.0, hessian="gauss-newton", rtol=1e-16, max_steps=512, **kwargs
    )
    assert bool(exact.success) and bool(gn.success), int(gn.iterations)
    assert float(gn.cost) == pytest.approx(float(exact.cost), rel=1e-12)
    np.testing.assert_allclose(gn.q, exact.q, atol=1e-6)
    assert float(gn.gradient_norm) < 1e-6
    with pytest.raises(ValueError, match="hessian must be one of"):
        optimal.minimum_effort(leg, QA, QB, 0.5, hessian="bfgs")
    with pytest.raises(ValueError, match="torque-squared costs"):
        optimal.minimum_effort(leg, QA, QB, 0.5, cost="work", hessian="gauss-newton")


def test_copper_loss_is_the_torque_optimum_scaled():
    # With one motor type on every joint, Σ R i² = R/(k_t N η)² τᵀτ: same minimiser.
    motor = gaitgeo.MotorModel()
    model = with_motors(swing_leg(), motor)
    a = optimal.minimum_effort(model, QA, QB, 0.5, va=ZERO, vb=ZERO, nodes=NODES)
    b = optimal.minimum_effort(
        model, QA, QB, 0.5, va=ZERO, vb=ZERO, nodes=NODES, cost="copper_loss"
    )
    k = motor.resistance / (motor.torque_constant * motor.gear_ratio * motor.efficiency) ** 2
    assert float(b.cost) == pytest.approx(k * float(a.cost), rel=1e-9)
    np.testing.assert_allclose(a.q, b.q, atol=1e-8)
    # The collocation's quadrature and gaitgeo.effort on the interpolant agree.
    e = gaitgeo.effort(model, b.trajectory, samples=801)
    assert float(e.copper_loss) == pytest.approx(float(b.cost), rel=1e-3)


def test_gradients_are_implicit_and_match_finite_differences(leg):
    def cost(duration, masses, qa):
        model = eqx.tree_at(lambda m: m.masses, leg, masses)
        return optimal.minimum_effort(model, qa, QB, duration, va=ZERO, vb=ZERO, nodes=NODES).cost

    g_t, g_m, g_q = jax.grad(cost, argnums=(0, 1, 2))(0.5, leg.masses, QA)
    h = 1e-5
    e0 = jnp.array([1.0, 0.0, 0.0])
    fd_t = (cost(0.5 + h, leg.masses, QA) - cost(0.5 - h, leg.masses, QA)) / (2 * h)
    fd_m = (cost(0.5, leg.masses + h * e0, QA) - cost(0.5, leg.masses - h * e0, QA)) / (2 * h)
    fd_q = (cost(0.5, leg.masses, QA + h * e0) - cost(0.5, leg.masses, QA - h * e0)) / (2 * h)
    assert float(g_t) == pytest.approx(float(fd_t), rel=1e-6)
    assert float(g_m[0]) == pytest.approx(float(fd_m), rel=1e-6)
    assert float(g_q[0]) == pytest.approx(float(fd_q), rel=1e-6)


def test_gradient_with_a_free_end_matches_finite_differences(leg):
    # A free end pins the padded coordinates at zero (`_Problem._pinned`); the implicit
    # adjoint's Jacobian must stay nonsingular for them.
    def cost(duration):
        return optimal.minimum_effort(leg, QA, QB, duration, va=ZERO, nodes=NODES).cost

    h = 1e-5
    fd = (cost(0.5 + h) - cost(0.5 - h)) / (2 * h)
    assert float(jax.grad(cost)(0.5)) == pytest.approx(float(fd), rel=1e-6)


def test_vmap_solves_each_problem_and_compiles_once(leg):
    qa = QA + 0.05 * jax.random.normal(jax.random.PRNGKey(0), (4, 3))
    solve = jax.jit(
        jax.vmap(lambda a: optimal.minimum_effort(leg, a, QB, 0.5, va=ZERO, vb=ZERO, nodes=NODES))
    )
    batch = solve(qa)
    assert np.all(np.asarray(batch.result == gaitgeo.RESULTS.successful))
    one = optimal.minimum_effort(leg, qa[2], QB, 0.5, va=ZERO, vb=ZERO, nodes=NODES)
    assert float(batch.cost[2]) == pytest.approx(float(one.cost), rel=1e-9)
    before = TRACES["minimum_effort"]
    optimal.minimum_effort(leg, qa[3], QB, 0.7, va=ZERO, vb=ZERO, nodes=NODES)
    optimal.minimum_effort(swing_leg("rod"), qa[1], QB, 0.9, va=ZERO, vb=ZERO, nodes=NODES)
    assert TRACES["minimum_effort"] == before  # new states, durations and parameters
    # ∫τᵀτ dt, copper loss (any motor) and smoothed work are one integrand, and the end
    # conditions (fixed or free) are data: one program.
    for motor in (gaitgeo.MotorModel(), gaitgeo.MotorModel(resistance=0.5, gear_ratio=80.0)):
        cost = optimal.CopperLoss(motor)
        optimal.minimum_effort(leg, qa[0], QB, 0.6, va=ZERO, vb=ZERO, nodes=NODES, cost=cost)
    work = optimal.minimum_effort(leg, qa[0], QB, 0.6, va=ZERO, vb=ZERO, nodes=NODES, cost="work")
    rest = optimal.minimum_effort(leg, qa[0], QB, 0.6, va=ZERO, vb=ZERO, nodes=NODES)
    # Freeing an end, started from the optimum with it fixed (feasible there), lowers
    # the cost; the free end's velocity is the optimum's own, not the zero in its place.
    guesses = TRACES["guess_positions"]
    half = optimal.minimum_effort(leg, qa[0], QB, 0.6, va=ZERO, nodes=NODES, guess=rest.trajectory)
    # A given guess skips the coarse levels: one program of its own, traced here unless
    # an earlier test did (the file's order), and shared by every end condition.
    guessed = TRACES["minimum_effort"]
    assert guessed <= before + 1
    free = optimal.minimum_effort(leg, qa[0], QB, 0.6, nodes=NODES, guess=half.trajectory)
    assert TRACES["minimum_effort"] == guessed
    assert TRACES["guess_positions"] <= guesses + 1  # one program per kind of guess
    assert work.success and free.success and half.success
    assert float(free.cost) < float(half.cost) < float(rest.cost)
    assert np.max(np.abs(np.asarray(half.qd[0]))) < 1e-9 < np.max(np.abs(np.asarray(half.qd[-1])))


def test_compile_ahead_compiles_on_a_thread_what_the_call_then_runs():
    # A model that no other test compiles for: its program is new to this process.
    arm = PlanarChain([0.4, 0.3], [0.2, 0.15], [1.5, 1.0], [0.02, 0.01])
    qa, qb, z = jnp.array([0.1, 0.4]), jnp.array([0.7, -0.2]), jnp.zeros(2)
    make = functools.partial(optimal.minimum_effort_program, arm, qa, qb, 0.6, va=z, vb=z, nodes=8)
    bad = functools.partial(optimal.minimum_effort_program, arm, qa[:1], qb, 0.6)
    compiles = []

    def record(event, seconds, **_):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles.append(seconds)

    jax.monitoring.register_event_duration_secs_listener(record)
    try:
        traces = TRACES["minimum_effort"]
        ahead = gaitgeo.CompileAhead([bad, make]).wait()
        assert ahead.compiled == 1 and TRACES["minimum_effort"] == traces + 1
        assert len(ahead.errors) == 1 and "qa" in str(ahead.errors[0])  # recorded, skipped
        compiled_ahead = len(compiles)
        assert compiled_ahead >= 1
        opt = optimal.minimum_effort(arm, qa, qb, 0.6, va=z, vb=z, nodes=8)
        assert len(compiles) == compiled_ahead  # the call compiled nothing
        assert TRACES["minimum_effort"] == traces + 1
    finally:
        jax.monitoring.unregister_event_duration_listener(record)
    assert bool(opt.success)
    # The program, run, is the call.
    again = make()()
    assert float(again.cost) == float(opt.cost)
    with pytest.raises(ValueError, match="qa"):
        optimal.minimum_effort(arm, qa[:1], qb, 0.6)


@pytest.mark.parametrize(
    "call, program",
    [
        (optimal.minimum_effort, optimal.minimum_effort_program),
        (gaitgeo.passive_motion, gaitgeo.passive_motion_program),
        (gaitgeo.solve_geodesic, gaitgeo.solve_program),
    ],
)
def test_each_program_takes_its_entry_points_arguments(call, program):
    params = dict(inspect.signature(call).parameters)
    params.pop("throw", None)  # solve_geodesic's raising is after its program
    assert list(params.values()) == list(inspect.signature(program).parameters.values())


def test_batch_solves_each_problem_on_its_own_and_compiles_once(leg):
    qa = QA + 0.05 * jax.random.normal(jax.random.PRNGKey(1), (3, 3))
    durations = jnp.array([0.5, 0.7, 0.9])
    batch = optimal.minimum_effort_batch(leg, qa, QB, durations, nodes=NODES)  # free ends
    assert batch.q.shape == (3, NODES, 3) and np.all(np.asarray(batch.success))
    for i in range(3):
        one = optimal.minimum_effort(leg, qa[i], QB, durations[i], nodes=NODES)
        assert float(batch.cost[i]) == pytest.approx(float(one.cost), rel=1e-9)
        assert int(batch.iterations[i]) == int(one.iterations)  # its own steps, no more
    # Implicit gradients through the batch, against central differences of its costs.
    grad = jax.grad(lambda T: optimal.minimum_effort_batch(leg, qa, QB, T, nodes=NODES).cost.sum())(
        durations
    )
    h = 1e-6
    up, down = (
        optimal.minimum_effort_batch(leg, qa, QB, durations + s, nodes=NODES).cost for s in (h, -h)
    )
    np.testing.assert_allclose(grad, (up - down) / (2 * h), rtol=1e-5)
    before = TRACES["minimum_effort_batch"]
    again = optimal.minimum_effort_batch(leg, qa[::-1], QB + 0.01, 0.6, nodes=NODES)
    assert TRACES["minimum_effort_batch"] == before  # new states and durations
    assert np.all(np.asarray(again.success))
    with pytest.raises(ValueError, match=r"shape \(rows, n\)"):
        optimal.minimum_effort_batch(leg, QA, QB, 0.5)
    with pytest.raises(ValueError, match="one value"):
        optimal.minimum_effort_batch(leg, qa, qa[:2], 0.5)
    with pytest.raises(ValueError, match="problem 1 has"):
        optimal.minimum_effort_batch(leg, qa, QB, jnp.array([0.5, -1.0, 0.5]))
    fast = jnp.zeros((3, 3)).at[2, 1].set(3.0)
    with pytest.raises(ValueError, match=r"`va` of problem 2 asks joint 'knee'"):
        optimal.minimum_effort_batch(_LimitedLeg(leg, 2.0, 10.0), qa, QB, 0.5, va=fast)


def test_duration_continuation_starts_from_a_longer_motions_optimum(leg):
    """`continuation=(k,)`: each problem also solved in `k T`, and that optimum,
    rescaled to `T`, solved again; the lowest optimum kept, every solve's steps
    counted. Checked against the same two solves made by hand."""
    qa = QA + 0.05 * jax.random.normal(jax.random.PRNGKey(2), (2, 3))
    T = jnp.array([0.45, 0.6])
    plain = optimal.minimum_effort_batch(leg, qa, QB, T, va=ZERO, vb=ZERO, nodes=NODES)
    both = optimal.minimum_effort_batch(
        leg, qa, QB, T, va=ZERO, vb=ZERO, nodes=NODES, continuation=(2.0,)
    )
    for i in range(2):
        longer = optimal.minimum_effort(leg, qa[i], QB, 2 * T[i], va=ZERO, vb=ZERO, nodes=NODES)
        guess = optimal.CollocationTrajectory(longer.trajectory.coefficients, T[i])
        resumed = optimal.minimum_effort(
            leg, qa[i], QB, T[i], va=ZERO, vb=ZERO, nodes=NODES, guess=guess, coarse=()
        )
        assert bool(resumed.success)
        expected = min(float(plain.cost[i]), float(resumed.cost))
        assert float(both.cost[i]) == pytest.approx(expected, rel=1e-10)
        steps = int(plain.iterations[i]) + int(longer.iterations) + int(resumed.iterations)
        assert int(both.iterations[i]) == steps
    # New states and durations: the same compiled program.
    before = TRACES["minimum_effort_batch"]
    again = optimal.minimum_effort_batch(
        leg, qa[::-1], QB, T + 0.05, va=ZERO, vb=ZERO, nodes=NODES, continuation=(2.0,)
    )
    assert TRACES["minimum_effort_batch"] == before
    assert np.all(np.asarray(again.success))
    with pytest.raises(ValueError, match="positive and finite"):
        optimal.minimum_effort_batch(leg, qa, QB, T, nodes=NODES, continuation=(0.0,))
    with pytest.raises(TypeError, match="duration factors"):
        optimal.minimum_effort_batch(leg, qa, QB, T, nodes=NODES, continuation=("long",))


def test_command_line_plans_the_least_effort_motion(leg, tmp_path, capsys):
    from gaitgeo import cli

    out = tmp_path / "least.npz"
    argv = ["plan", "swing-leg", "--start", ",".join(str(float(x)) for x in QA_LEG)]
    argv += ["--end", ",".join(str(float(x)) for x in QB_LEG), "--planner", "least-effort"]
    argv += ["--duration", "0.5", "--nodes", str(NODES), "--samples", "21", "--out", str(out)]
    assert cli.main(argv) == 0
    assert "least torque_sq" in capsys.readouterr().out
    saved = np.load(out)
    opt = optimal.minimum_effort(leg, QA, QB, 0.5, va=ZERO, vb=ZERO, nodes=NODES)
    assert float(saved["cost"]) == float(opt.cost) and bool(saved["success"])
    assert saved["hip"][0] == pytest.approx(QA_LEG[0]) and saved["knee"][-1] == pytest.approx(
        QB_LEG[1]
    )
    assert abs(saved["hip_vel"][0]) < 1e-9 and abs(saved["ankle_vel"][-1]) < 1e-9  # at rest
    with pytest.raises(SystemExit) as exit_:  # not a cost: argparse's usage error
        cli.main([*argv[:-2], "--cost", "jerk"])
    assert exit_.value.code == 2 and "invalid choice: 'jerk'" in capsys.readouterr().err


class _LimitedLeg(gaitgeo.AbstractRobotModel):
    chain: PlanarChain
    speed: float
    torque: float

    @property
    def joint_names(self):
        return self.chain.joint_names

    @property
    def joint_units(self):
        return self.chain.joint_units

    @property
    def velocity_limits(self):
        return jnp.full(3, self.speed)

    @property
    def effort_limits(self):
        return jnp.full(3, self.torque)

    def mass_matrix(self, q):
        return self.chain.mass_matrix(q)

    def potential_energy(self, q):
        return self.chain.potential_energy(q)


def test_bad_inputs_get_clear_errors_or_result_codes(leg):
    with pytest.raises(ValueError, match="duration"):
        optimal.minimum_effort(leg, QA, QB, 0.0)
    with pytest.raises(ValueError, match="duration"):
        optimal.minimum_effort(leg, QA, QB, -1.0)
    with pytest.raises(ValueError, match="nodes=4 is too few"):
        optimal.minimum_effort(leg, QA, QB, 0.5, va=ZERO, vb=ZERO, nodes=4)
    with pytest.raises(ValueError, match="cost must be one of"):
        optimal.minimum_effort(leg, QA, QB, 0.5, cost="jerk")
    with pytest.raises(ValueError, match="must be finite"):
        optimal.minimum_effort(leg, QA, QB, 0.5, va=jnp.array([0.0, jnp.nan, 0.0]))
    with pytest.raises(TypeError, match="robot model"):
        optimal.minimum_effort(leg.metric, QA, QB, 0.5)
    with pytest.raises(ValueError, match=r"guess lasts 0.3 s but the problem lasts 0.5 s"):
        optimal.minimum_effort(leg, QA, QB, 0.5, guess=gaitgeo.MinimumJerk(QA, QB, 0.3))
    limited = _LimitedLeg(leg, speed=2.0, torque=10.0)
    # Infeasible fixed velocities: the knee cannot start at 3 rad/s.
    with pytest.raises(ValueError, match=r"Infeasible.*'knee'.*velocity limit"):
        optimal.minimum_effort(limited, QA, QB, 0.5, va=jnp.array([0.0, 3.0, 0.0]), vb=ZERO)
    # Feasible ends, but the optimum needs more torque than the limits: a result code.
    opt = optimal.minimum_effort(limited, QA, QB, 0.3, va=ZERO, vb=ZERO, nodes=NODES)
    assert float(jnp.max(jnp.abs(opt.torque))) > 10.0
    assert opt.result == gaitgeo.RESULTS.effort_limits_exceeded
    assert not bool(opt.success)
    # Too few Newton steps: reported, not raised.
    short = optimal.minimum_effort(leg, QA, QB, 0.5, va=ZERO, vb=ZERO, nodes=NODES, max_steps=3)
    assert short.result == gaitgeo.RESULTS.nonlinear_max_steps_reached


def test_optimality_study_measures_each_planner_against_its_own_optimum(tmp_path):
    from gaitgeo import paper
    from gaitgeo.paper import plots
    from gaitgeo.paper.optimality import PLANNERS, write_optimality

    bounds = TRACES["work_bound"]
    # The Jacobi-metric search alone (passive_bvp is tests/test_jacobi.py's): no passive
    # motion takes 0.5 s on its branch.
    study = paper.optimality_study((0.5,), nodes=NODES, passive_starts=0)
    # One program for every fixed-end bound (the five planners' and their optima's),
    # one for the free ends'.
    assert TRACES["work_bound"] <= bounds + 2
    ratio = study.ratio
    assert study.passive_found == [""]
    for p in PLANNERS:
        if p == paper.JACOBI:  # none found: no motion, and never a ratio (zero over zero)
            assert np.isnan(ratio[p]["torque_sq"][0]) and np.isnan(study.values[p]["work"][0])
            continue
        assert study.converged[p]["torque_sq"][0]
        assert ratio[p]["torque_sq"][0] >= 1.0  # the optimum was started from the planner
        np.testing.assert_allclose(ratio[p]["copper_loss"], ratio[p]["torque_sq"], rtol=1e-6)
        # ∫Σ|τq̇| ≥ |ΔT + ΔV| exactly, for the planner and the least work alike (Simpson
        # on 4,001 samples of the kinked |τq̇|: ~1e-7), and the least work is below the
        # planner's: the work row is a true ratio.
        bound = study.energy_bound[p][0]
        assert study.values[p]["work"][0] >= bound * (1 - 1e-6)
        assert bound * (1 - 1e-6) <= study.optimum[p]["work"][0] <= study.values[p]["work"][0]
    # Rest-to-rest planners share one optimum, the geodesic-ended ones another.
    assert study.optimum[paper.CUBIC_R2R]["torque_sq"] == study.optimum[paper.MIN_JERK]["torque_sq"]
    md, csv_path, png = tmp_path / "o.md", tmp_path / "o.csv", tmp_path / "o.png"
    write_optimality(study, str(md), str(csv_path))
    plots.optimality(study, str(png))
    text = md.read_text()
    assert "Verdict" in text and "none found" in text and "x |" in text
    # What notebook 05 reads back (benchmarks/results/notebook05_optimality.json).
    again = paper.OptimalityStudy.from_dict(json.loads(json.dumps(study.to_dict())))
    assert paper.optimality_markdown(again) == paper.optimality_markdown(study)
    rows = list(csv.DictReader(csv_path.open()))
    assert len(rows) == len(PLANNERS) * 3
    row = next(r for r in rows if r["planner"] == paper.CUBIC_R2R and r["measure"] == "torque_sq")
    # Plain numbers (numpy 2 writes `np.float64(…)` for a bare repr), to the last digit.
    assert float(row["optimum"]) == study.optimum[paper.CUBIC_R2R]["torque_sq"][0]
    assert float(row["value"]) / float(row["optimum"]) == pytest.approx(float(row["ratio"]))
    assert png.stat().st_size > 1000


def _below(q, s, limit):
    """The hip kept below `limit` (rad): a path constraint of the paper's leg."""
    return limit - q[0]


def test_path_constraints_agree_with_ipopt_and_their_gradient_with_its_differences(leg):
    # The hip's swing peaks at 0.36 rad; held 5 cm below its peak, the least effort
    # rises, and IPOPT, given the same inequality at every one of the check's dense
    # samples (CasADi's own algebra), finds the same optimum: gaitgeo's is at most the
    # slack its last tightening leaves above it (measured 1.5e-5 relative) and never
    # below it, since its samples hold to 1e-7.
    free = optimal.minimum_effort(leg, QA, QB, 0.5, va=ZERO, vb=ZERO, nodes=NODES)
    limit = float(jnp.max(free.q[:, 0])) - 0.05
    tr = optimal._transcription(NODES, 2 * NODES, True, True)
    ref = casadi_reference.IpoptMinimumEffort(leg, NODES, 2 * NODES, upper=(0, tr["dense"]))

    def solve(lim):
        below = gaitgeo.Constraint(_below, jnp.asarray(lim))
        return optimal.minimum_effort(leg, QA, QB, 0.5, va=ZERO, vb=ZERO, nodes=NODES,
                                      constraints=below)  # fmt: skip

    traces = TRACES["minimum_effort"]
    opt = solve(limit)
    assert bool(opt.success)
    c_ref, q_ref, stats = ref.solve(QA, QB, 0.5, limit=limit)
    assert stats["success"]
    assert float(opt.cost) >= c_ref * (1 - 1e-9)
    assert float(opt.cost) == pytest.approx(c_ref, rel=5e-5)
    assert float(opt.cost) > float(free.cost) * (1 + 1e-3)  # the constraint binds
    # Held on 2,001 samples of the motion itself (not the solver's own samples).
    t = jnp.linspace(0.0, 0.5, 2001)
    hip = jax.vmap(opt.trajectory.position)(t)[:, 0]
    assert float(jnp.max(hip)) <= limit + 1e-6
    assert float(opt.clearance) >= -1e-7
    # d cost / d limit: implicit (the active constraints held) against IPOPT's central
    # differences. The derivative holds the active points, not the samples' envelope
    # between them: 0.9 % apart here.
    h = 1e-4
    fd = ref.solve(QA, QB, 0.5, limit=limit + h)[0] - ref.solve(QA, QB, 0.5, limit=limit - h)[0]
    grad = jax.grad(lambda lim: solve(lim).cost)(jnp.asarray(limit))
    assert float(grad) < 0  # a higher ceiling costs less
    assert float(grad) == pytest.approx(fd / (2 * h), rel=0.02)
    # A new limit: the same compiled program.
    solve(limit + 0.01)
    assert TRACES["minimum_effort"] - traces == 1
    # An end state outside the constraint is reported, not solved around.
    below_start = gaitgeo.Constraint(_below, jnp.asarray(float(QA[0]) - 0.01))
    bad = optimal.minimum_effort(leg, QA, QB, 0.5, va=ZERO, vb=ZERO, nodes=NODES,
                                 constraints=below_start)  # fmt: skip
    assert bad.result == gaitgeo.RESULTS.constraint_infeasible


def test_fixed_end_accelerations_and_a_known_offset_motion(leg):
    # `aa`, `ab` fix the polynomial's end accelerations; `offset` adds a known motion,
    # and the reported cost is the sum's effort, integrated here independently (2,001
    # samples of the trajectory through the inverse dynamics, Simpson's rule; the
    # solve's quadrature on 8 points a node, where it is exact to ~1e-9: on the default
    # 2 a node it is the discrete problem's, 2e-4 from the integral on this leg).
    aa, ab = jnp.array([1.0, -2.0, 0.5]), jnp.array([0.0, 3.0, -1.0])
    opt = optimal.minimum_effort(leg, QA, QB, 0.5, va=ZERO, vb=ZERO, aa=aa, ab=ab, nodes=NODES)
    assert bool(opt.success)
    np.testing.assert_allclose(opt.qdd[0], aa, atol=1e-8)
    np.testing.assert_allclose(opt.qdd[-1], ab, atol=1e-8)
    np.testing.assert_allclose(np.asarray(opt.qd)[[0, -1]], 0.0, atol=1e-10)
    offset = gaitgeo.MinimumJerk(ZERO, 0.1 * jnp.ones(3), 0.5, va=jnp.array([0.5, 0.0, -0.5]))
    shifted = optimal.minimum_effort(leg, QA, QB, 0.5, va=ZERO, vb=ZERO, nodes=NODES,
                                     points=8 * NODES, offset=offset)  # fmt: skip
    assert bool(shifted.success)
    t = jnp.linspace(0.0, 0.5, 2001)
    q, qd, qdd, _ = jax.vmap(shifted.trajectory.derivatives)(t)
    np.testing.assert_allclose(q[-1], QB + 0.1, atol=1e-10)
    np.testing.assert_allclose(qd[0], [0.5, 0.0, -0.5], atol=1e-9)
    tau = jax.vmap(leg.inverse_dynamics)(q, qd, qdd)
    effort = simpson(np.sum(np.asarray(tau) ** 2, axis=1), x=np.asarray(t))
    assert float(shifted.cost) == pytest.approx(effort, rel=1e-6)
    with pytest.raises(ValueError, match="needs that end's velocity fixed"):
        optimal.minimum_effort(leg, QA, QB, 0.5, aa=aa)
    with pytest.raises(TypeError, match="offset must be a gaitgeo trajectory"):
        optimal.minimum_effort(leg, QA, QB, 0.5, offset=np.zeros(3))
