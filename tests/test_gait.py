"""Trajectories, baselines, effort measures, the LIPM walking cycle and the paper CLI."""

import csv
import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import QA_LEG, QB_LEG, lipm_line_error

import gaitgeo
from gaitgeo import cli, paper
from gaitgeo._motion.measures import integrate
from gaitgeo.gait import LIPM_CRITICAL_POINTS, lipm_walking_cycle

scipy_interpolate = pytest.importorskip("scipy.interpolate")


def test_cubic_spline_matches_scipy_clamped_spline():
    rng = np.random.default_rng(0)
    times = np.array([0.0, 0.3, 0.7, 1.5])
    knots = rng.normal(size=(4, 2))
    va, vb = np.array([0.5, -1.0]), np.array([0.0, 2.0])
    ours = gaitgeo.CubicSpline(times, knots, va, vb)
    ref = scipy_interpolate.CubicSpline(times, knots, bc_type=((1, va), (1, vb)))
    t = np.linspace(0, 1.5, 37)
    derivs = jax.vmap(ours.derivatives)(jnp.asarray(t))
    for k in range(4):
        np.testing.assert_allclose(derivs[k], ref(t, k), atol=1e-10)
    rest = gaitgeo.CubicSpline.between(QA_LEG, QB_LEG, 0.5)
    q, qd, _, _ = rest.derivatives(jnp.asarray(0.5))
    np.testing.assert_allclose(q, QB_LEG, atol=1e-14)
    np.testing.assert_allclose(qd, 0.0, atol=1e-14)


def test_minimum_jerk_boundary_conditions_and_closed_form_action():
    qa, qb, T = jnp.array([0.0, 1.0]), jnp.array([1.0, -1.0]), 2.0
    va, vb, aa, ab = (jnp.array(x) for x in ([0.3, 0.0], [0.0, -0.2], [1.0, 0.0], [0.0, 0.5]))
    mj = gaitgeo.MinimumJerk(qa, qb, T, va, vb, aa, ab)
    for t, expect in ((0.0, (qa, va, aa)), (T, (qb, vb, ab))):
        for got, want in zip(mj.derivatives(jnp.asarray(t))[:3], expect):
            np.testing.assert_allclose(got, want, atol=1e-12)
    # Rest-to-rest minimum jerk under the identity metric: ∫|q̇|² dt = (10/7)|Δ|²/T.
    identity = gaitgeo.Metric(lambda q, p: jnp.eye(2))
    # (Simpson's rule: the degree-8 integrands carry an O(h⁴) error, ~4e-9 at 401.)
    eff = gaitgeo.effort(identity, gaitgeo.MinimumJerk(qa, qb, T), samples=401)
    delta2 = float(jnp.sum((qb - qa) ** 2))
    assert float(eff.velocity_action) == pytest.approx(10 / 7 * delta2 / T, rel=1e-9)
    # Torques are q̈ (no gravity for a bare metric); ∫q̈² dt = (120/7)|Δ|²/T³.
    assert float(eff.torque_sq) == pytest.approx(120 / 7 * delta2 / T**3, rel=1e-8)
    np.testing.assert_allclose(eff.current, eff.torque / (0.0302 * 100.0), rtol=1e-14)


def test_minimum_jerk_through_a_via_point_is_at_rest_passes_it_and_is_optimal():
    qa, qm, qb, T = jnp.array([0.0, 1.0]), jnp.array([0.8, 1.5]), jnp.array([1.0, -1.0]), 1.2
    via = gaitgeo.MinimumJerkVia(qa, qm, qb, T)
    for t, q in ((0.0, qa), (T / 2, qm), (T, qb)):
        np.testing.assert_allclose(via.position(jnp.asarray(t)), q, atol=1e-12)
    for t in (0.0, T):
        np.testing.assert_allclose(via.derivatives(jnp.asarray(t))[1:3], 0.0, atol=1e-12)
    _, vm, am, _ = via.first.derivatives(jnp.asarray(T / 2))

    # ∫|q⃛|² dt over both halves at via state x, from the quintics' coefficients (the
    # jerk of q = Σ c_k τ^k is (6c₃ + 24c₄τ + 60c₅τ²)/h³ on a half of length h; 3-point
    # Gauss–Legendre is exact for its square).
    nodes, weights = np.polynomial.legendre.leggauss(3)
    tau, w = jnp.asarray(0.5 * (nodes + 1.0)), jnp.asarray(0.5 * weights)

    def jerk_sq(x):
        h = T / 2
        total = 0.0
        for half in (
            gaitgeo.MinimumJerk(qa, qm, h, vb=x[0], ab=x[1]),
            gaitgeo.MinimumJerk(qm, qb, h, va=x[0], aa=x[1]),
        ):
            c = half.coefficients
            j = (6 * c[3] + 24 * c[4] * tau[:, None] + 60 * c[5] * tau[:, None] ** 2) / h**3
            total = total + h * jnp.sum(w[:, None] * j**2)
        return total

    # The via state is the minimiser: the objective's gradient vanishes there, and any
    # other via velocity or acceleration costs more jerk.
    x = jnp.stack([vm, am])
    g = jax.grad(jerk_sq)(x)
    assert float(jnp.max(jnp.abs(g))) <= 1e-10 * float(jerk_sq(x))
    for dx in (jnp.array([[0.1, 0.0], [0.0, 0.0]]), jnp.array([[0.0, 0.0], [0.0, -0.5]])):
        assert float(jerk_sq(x + dx)) > float(jerk_sq(x))


def test_integrate_simpson_and_trapezoid():
    t = jnp.linspace(0.0, 2.0, 11)
    assert float(integrate(t, t**3)) == pytest.approx(4.0, rel=1e-13)
    t = jnp.linspace(0.0, 2.0, 10)  # even: trapezoid, exact for linear functions
    assert float(integrate(t, 3 * t + 1)) == pytest.approx(8.0, rel=1e-13)


@pytest.fixture(scope="module")
def comparison():
    return paper.swing_leg_comparison(0.5)


def test_uniform_geodesic_needs_exactly_the_gravity_torques(comparison):
    """On a uniformly timed geodesic M q̈ + C q̇ = 0 (the geodesic equation), so τ = G(q)."""
    leg, geo = comparison.leg, comparison.geodesic
    traj = gaitgeo.GeodesicTrajectory(geo, 0.5)
    # At the solver's nodes q'' is the geodesic acceleration itself.
    T = 0.5
    tau_nodes = jax.vmap(lambda q, v, a: leg.inverse_dynamics(q, v / T, a / T**2))(
        geo.q, geo.v, geo.a
    )
    gravity = jax.vmap(leg.gravity_torques)(geo.q)
    np.testing.assert_allclose(tau_nodes, gravity, rtol=0, atol=1e-9)
    # Between nodes (quintic Hermite interpolation), against the rest-to-rest spline's
    # inertial torques (~4.7 N m): relative 1e-6.
    eff = comparison.efforts[paper.GEODESIC]
    peak = float(comparison.efforts[paper.CUBIC_R2R].peak_torque_inertial)
    assert float(eff.peak_torque_inertial) < 1e-6 * peak
    samples = traj.sample(401)
    np.testing.assert_allclose(
        eff.torque, jax.vmap(leg.gravity_torques)(samples.q), rtol=0, atol=1e-6 * peak
    )
    # Constant kinetic energy E / (2 T²).
    np.testing.assert_allclose(eff.kinetic_energy, float(geo.energy) / (2 * T**2), rtol=1e-7)


def test_geodesic_minimises_velocity_action_and_baselines_meet_boundaries(comparison):
    e = comparison.efforts
    geodesic_action = float(e[paper.GEODESIC].velocity_action)
    assert geodesic_action == pytest.approx(float(comparison.geodesic.energy) / 0.5, rel=1e-8)
    for name, eff in e.items():
        # The uniform geodesic minimises ∫ q̇ᵀ M q̇ dt over every motion in time T.
        assert geodesic_action <= float(eff.velocity_action) * (1 + 1e-9), name
        tr = comparison.trajectories[name]
        np.testing.assert_allclose(tr.position(jnp.asarray(0.0)), QA_LEG, atol=1e-10)
        np.testing.assert_allclose(tr.position(jnp.asarray(0.5)), QB_LEG, atol=1e-10)
    for name in (paper.CUBIC_R2R, paper.MIN_JERK, paper.GEODESIC_R2R):
        for t in (0.0, 0.5):
            np.testing.assert_allclose(
                comparison.trajectories[name].derivatives(jnp.asarray(t))[1], 0.0, atol=1e-12
            )
    assert float(e[paper.CUBIC_R2R].torque_sq_inertial) > 0.1
    table = comparison.table()
    assert [r["trajectory"] for r in table] == list(e)
    assert set(gaitgeo.MEASURES) <= set(table[0])


def test_lipm_walking_cycle_segments_are_lines_and_height_is_constant():
    cycle = lipm_walking_cycle(step_duration=0.8)
    pts = LIPM_CRITICAL_POINTS
    for k, (a, b) in enumerate(gaitgeo.gait.LIPM_SEGMENTS):
        assert bool(cycle.segments.success[k])
        assert lipm_line_error(cycle.segments[k], pts[a], pts[b]) < 1e-8
    # Segment 2→3 keeps the centre of mass at 0.8 cos(30°) (the paper's 0.5236 rad).
    z = np.asarray(cycle.model.cartesian(cycle.segments[1].q))[:, 1]
    np.testing.assert_allclose(z, 0.8 * np.cos(0.5236), rtol=0, atol=1e-9)
    d = cycle.sample(51)
    np.testing.assert_allclose(d["z"][51:102], 0.8 * np.cos(0.5236), atol=1e-9)
    # Support exchanges are instantaneous: the world-frame COM is continuous.
    for i in (50, 101):
        assert d["t"][i] == pytest.approx(d["t"][i + 1], abs=1e-12)
        assert d["x"][i] == pytest.approx(d["x"][i + 1], abs=1e-9)
        assert d["z"][i] == pytest.approx(d["z"][i + 1], abs=1e-9)
    # One centre-of-mass speed: the full step 2→3 (0.8 m) takes step_duration.
    assert float(cycle.durations[1]) == pytest.approx(0.8)
    speed = np.hypot(np.diff(d["x"]), np.diff(d["z"])) / np.maximum(np.diff(d["t"]), 1e-300)
    moving = np.diff(d["t"]) > 0
    np.testing.assert_allclose(speed[moving], 0.8 * 2 * np.sin(0.5236) / 0.8, rtol=1e-6)
    with pytest.raises(ValueError, match="6 critical points"):
        lipm_walking_cycle(points=np.zeros((5, 2)))


def test_paper_command_writes_every_artefact(tmp_path, capsys):
    out = tmp_path / "paper"
    assert cli.main(["paper", "--out", str(out), "--duration", "0.5", "--no-optimality"]) == 0
    names = set(os.listdir(out))
    for f in (
        "fig03_lipm_segment_01.png",
        "fig04_lipm_segment_23.png",
        "fig05_lipm_segment_45.png",
        "fig06_lipm_walking_cycle.png",
        "fig09_swing_leg_geodesic.png",
        "fig10-15_swing_leg_currents.png",
        "comparison.md",
        "comparison.csv",
        "lipm_walking_cycle.csv",
        "swing_leg_geodesic_uniform.csv",
        "swing_leg_cubic_spline_rest_to_rest.csv",
        "trajectories.npz",
    ):
        assert f in names, f
        assert (out / f).stat().st_size > 100, f
    with open(out / "comparison.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][:3] == ["measure", "unit", paper.GEODESIC]
    assert [r[0] for r in rows[1:]] == list(gaitgeo.MEASURES)
    assert all(float(x) >= 0 for r in rows[1:] for x in r[2:])  # plain numbers
    with open(out / "swing_leg_geodesic_uniform.csv") as f:
        header = next(csv.reader(f))
    assert header[:4] == ["t [s]", "hip [rad]", "knee [rad]", "ankle [rad]"]
    npz = np.load(out / "trajectories.npz")
    np.testing.assert_allclose(npz["geodesic_uniform/hip"][[0, -1]], [QA_LEG[0], QB_LEG[0]])
    captured = capsys.readouterr()
    text = captured.out
    assert "Verdict" in text and "segment 1" in text
    # Progress while it works, and where the time went at the end.
    assert "gaitgeo paper" in captured.err and "swing-leg comparison" in captured.err
    summary = next(line for line in text.splitlines() if line.startswith("Time: "))
    for phase in ("LIPM walking cycle", "swing-leg comparison", "figures", "total"):
        assert phase in summary, summary


def test_plan_command_writes_trajectory_and_rejects_bad_input(tmp_path, capsys):
    out = tmp_path / "geo.csv"
    argv = ["plan", "lipm", "--start", "0.2618,1", "--end", "0.5236,0.8", "--out", str(out)]
    assert cli.main(argv + ["--duration", "2", "--method", "shooting", "--samples", "21"]) == 0
    with open(out) as f:
        rows = list(csv.reader(f))
    assert rows[0][:4] == ["t [s]", "s", "theta [rad]", "h [m]"]
    assert len(rows) == 22
    np.testing.assert_allclose([float(x) for x in rows[-1][:4]], [2.0, 1.0, 0.5236, 0.8])
    capsys.readouterr()
    bad = {
        ("plan", "walker", "--start", "1,1", "--end", "1,1"): "Unknown model 'walker'. Valid",
        ("plan", "lipm", "--start", "1,2,3", "--end", "1,1"): "expected 2 comma-separated",
        ("plan", "lipm", "--start", "1,abc", "--end", "1,1"): "joint 'h' is not a number",
        ("plan", "lipm", "--start", "1,nan", "--end", "1,1"): "not finite",
        ("plan", "lipm", "--start", "1,1", "--end", "1,1", "--param", "mas=2"): "Valid param",
        ("plan", "lipm", "--start", "1,1", "--end", "1,1", "--out", "x.txt"): ".csv or .npz",
    }
    for argv, message in bad.items():
        assert cli.main(list(argv)) == 2, argv
        assert message in capsys.readouterr().err, argv


def test_effort_is_differentiable_in_model_parameters():
    """Design studies: d(copper loss)/d(foot mass) along a fixed spline, against FD."""
    traj = gaitgeo.CubicSpline.between(QA_LEG, QB_LEG, 0.5)

    @eqx.filter_jit
    def loss(m3):
        leg = gaitgeo.models.get_model("swing-leg", m3=m3)
        return gaitgeo.effort(leg, traj, samples=51).copper_loss

    g = jax.grad(loss)(4.0)
    fd = (loss(4.0 + 1e-4) - loss(4.0 - 1e-4)) / 2e-4
    assert float(g) == pytest.approx(float(fd), rel=1e-7)
