"""Constrained geodesics (`ConstrainedEnergy`): a closed-form case (a flat plane around
a disc: tangent lines and an arc), KKT at the nodes, the constraint on a dense
resampling, implicit gradients against finite differences, no recompilation for new
obstacles, an inactive constraint giving the free geodesic, a swing foot kept above
the floor on a URDF leg, and bad input."""

import csv
import math
import tempfile

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import simpson

import gaitgeo
from gaitgeo import cli
from gaitgeo._constraints.clearance import _world_points as _world
from gaitgeo._motion.measures import compiled_effort
from gaitgeo._trace import TRACES
from gaitgeo._walking.swing import KeyState, plan_swing
from gaitgeo.models import MotorModel


def _flat(q, params):
    del params
    return jnp.eye(2, dtype=q.dtype)


def _outside_disc(q, s, p):
    del s
    return jnp.sqrt(jnp.sum((q - p["c"]) ** 2)) - p["r"]


PLANE = gaitgeo.Metric(_flat, None)
QA, QB = jnp.array([-2.0, 0.05]), jnp.array([2.0, 0.05])


def _disc(r=1.0, c=(0.0, 0.0)):
    return gaitgeo.Constraint(_outside_disc, {"c": jnp.asarray(c), "r": jnp.asarray(r)})


def _around_disc(a, b, r):
    """The shortest path's length from `a` to `b` around the disc of radius `r` at the
    origin, over its top: the two tangents and the arc between their feet."""
    da, db = math.hypot(*a), math.hypot(*b)
    between = (math.atan2(a[1], a[0]) - math.atan2(b[1], b[0])) % (2 * math.pi)  # over the top
    arc = between - math.acos(r / da) - math.acos(r / db)
    return math.sqrt(da**2 - r**2) + math.sqrt(db**2 - r**2) + r * arc


def _solve(method, qa=QA, qb=QB):
    return gaitgeo.solve_geodesic(PLANE, qa, qb, method, throw=False)


def test_path_around_a_disc_is_tangents_and_an_arc_with_kkt_at_the_nodes():
    method = gaitgeo.ConstrainedEnergy(_disc(), nodes=65)
    geo = _solve(method)
    assert bool(geo.success), gaitgeo.RESULTS[geo.result]
    want = _around_disc((-2.0, 0.05), (2.0, 0.05), 1.0)
    assert float(geo.length) == pytest.approx(want, rel=1e-4)  # 2.7e-5 measured
    # Constant speed: a geodesic wherever free, and along the arc.
    assert float(geo.energy) == pytest.approx(float(geo.length) ** 2, rel=1e-5)

    # The constraint holds on a dense resampling of the continuous path.
    s = jnp.linspace(0.0, 1.0, 1001)
    margins = jax.vmap(lambda q: _outside_disc(q, 0.0, {"c": jnp.zeros(2), "r": 1.0}))(
        geo.evaluate(s)
    )
    assert float(margins.min()) >= -1e-7
    assert float(geo.clearance) == pytest.approx(float(margins.min()), abs=1e-6)

    # KKT at the interior nodes: ∇E = λ ∇g with λ >= 0 where the path touches the disc
    # (the active nodes), ∇E = 0 (the discrete geodesic equation) elsewhere.
    q = geo.q
    grad = jax.grad(lambda x: gaitgeo.discrete_energy(PLANE, x))(q)[1:-1]
    normal = q[1:-1] / jnp.linalg.norm(q[1:-1], axis=1, keepdims=True)  # ∇g, unit
    lam = jnp.sum(grad * normal, axis=1)
    residual = grad - lam[:, None] * normal
    scale = float(jnp.max(jnp.abs(grad)))
    active = np.asarray(geo.active[1:-1])
    assert 3 <= active.sum() < active.size - 10  # the arc, and free tangents beside it
    assert float(jnp.max(jnp.abs(residual))) <= 1e-6 * scale
    assert bool(jnp.all(lam[active] >= -1e-9 * scale))
    assert float(jnp.max(jnp.abs(grad[~active]))) <= 1e-6 * scale
    # The free nodes are off the disc; the active ones on the circle, raised by the
    # tightening that keeps the samples between them outside (twice the dip beside a
    # node, four times on a second raise): 2.8e-4 at the arc's two ends (where the
    # curvature jumps from 0 to 1/r), 2.6e-5 four nodes in, 6.5e-6 in its middle.
    r = jnp.linalg.norm(q[1:-1], axis=1) - 1.0
    assert bool(jnp.all(r[~active] > 0.0))
    assert float(jnp.max(r[active])) < 5e-4 and float(jnp.min(r[active])) > -1e-8
    middle = np.flatnonzero(active)[4:-4]
    assert float(jnp.max(r[middle])) < 4e-5
    assert float(jnp.min(r[middle])) < 1e-5


def test_a_first_path_through_a_guess_picks_the_way_round_the_disc():
    # The straight line passes above the disc's centre, so the path goes over its top; a
    # first path through a state below it gives the shortest path round the bottom (the
    # mirror image's closed form), and a malformed guess is refused.
    under = gaitgeo.ConstrainedEnergy(_disc(), nodes=33, guess=jnp.array([0.0, -1.5]))
    geo = _solve(under)
    assert bool(geo.success), gaitgeo.RESULTS[geo.result]
    assert float(jnp.min(geo.q[:, 1])) < -0.99
    want = _around_disc((-2.0, -0.05), (2.0, -0.05), 1.0)
    assert float(geo.length) == pytest.approx(want, rel=1e-3)
    over = _solve(gaitgeo.ConstrainedEnergy(_disc(), nodes=33))
    assert float(jnp.max(over.q[:, 1])) > 0.99
    assert float(over.length) < float(geo.length)  # the top is the shorter way
    with pytest.raises(ValueError, match="guess"):
        _solve(gaitgeo.ConstrainedEnergy(_disc(), guess=jnp.zeros(3)))
    with pytest.raises(ValueError, match="guess"):
        gaitgeo.ConstrainedEnergy(_disc(), guess=jnp.zeros((1, 1, 2)))


def test_gradients_through_the_constrained_path_match_finite_differences():
    # The energy of the path around the disc with respect to its radius and centre and
    # to a key state: the implicit function theorem at the KKT point.
    # - Against central differences of the path held at the nodes (`refine=False`: a
    #   smooth function of the parameters; the refined path's tightening moves in
    #   jumps, and differences of it are not derivatives).
    # - The refined path's against the closed form dE/dr = d(L²)/dr (second order in
    #   the node spacing: 0.25 % at 33 nodes, 0.06 % at 65).
    # New obstacles reuse the compiled program.
    def energy_fn(refine, nodes):
        @jax.jit
        def energy(r, c, qa):
            method = gaitgeo.ConstrainedEnergy(_disc(r, c), nodes=nodes, refine=refine)
            return gaitgeo.solve_geodesic(PLANE, qa, QB, method, throw=False).energy

        return energy

    energy = energy_fn(False, 33)
    r, c, qa = jnp.asarray(1.0), jnp.array([0.1, -0.05]), QA
    g_r, g_c, g_qa = jax.grad(energy, argnums=(0, 1, 2))(r, c, qa)
    traces = TRACES["solve_geodesic"]

    def fd(f, h=1e-4):
        return (f(h) - f(-h)) / (2 * h)

    e1 = jnp.array([0.0, 1.0])
    assert float(g_r) == pytest.approx(float(fd(lambda t: energy(r + t, c, qa))), rel=1e-5)
    assert float(g_c[1]) == pytest.approx(float(fd(lambda t: energy(r, c + t * e1, qa))), rel=1e-5)
    assert float(g_qa[1]) == pytest.approx(float(fd(lambda t: energy(r, c, qa + t * e1))), rel=1e-5)
    assert TRACES["solve_geodesic"] == traces  # new radii and centres: no new program

    refined = energy_fn(True, 65)
    zero = jnp.zeros(2)
    exact = fd(lambda t: _around_disc((-2.0, 0.05), (2.0, 0.05), 1.0 + t) ** 2, 1e-6)
    assert float(jax.grad(refined)(r, zero, QA)) == pytest.approx(exact, rel=1e-3)


def test_an_inactive_constraint_gives_the_free_geodesic():
    far = gaitgeo.ConstrainedEnergy(_disc(0.5, (0.0, 3.0)), nodes=33)
    free = gaitgeo.EnergyMinimisation(nodes=33, error_estimate=False)
    curved = gaitgeo.models.paper_swing_leg_metric()
    qa, qb = jnp.array([-0.5, 1.03, -0.49]), jnp.array([-0.8, 1.24, -0.41])
    never = gaitgeo.Constraint(_outside_disc, {"c": jnp.full(3, 10.0), "r": jnp.asarray(1.0)})
    for metric, a, b, method in ((PLANE, QA, QB, far), (curved, qa, qb, None)):
        method = gaitgeo.ConstrainedEnergy(never, nodes=33) if method is None else method
        geo = gaitgeo.solve_geodesic(metric, a, b, method)
        ref = gaitgeo.solve_geodesic(metric, a, b, free)
        np.testing.assert_allclose(geo.q, ref.q, atol=1e-9)
        assert not bool(jnp.any(geo.active))


def test_vmapped_over_obstacles_and_boundary_states():
    # One program for a batch of discs and start states, each path its own closed form.
    radii = jnp.array([0.6, 0.8, 1.0, 1.2])
    starts = jnp.array([[-2.0, 0.05], [-2.5, 0.1], [-1.8, 0.2], [-2.2, 0.3]])

    @jax.jit
    def lengths(r, qa):
        def one(r, qa):
            return gaitgeo.solve_geodesic(PLANE, qa, QB, constraints=_disc(r), throw=False)

        geo = jax.vmap(one)(r, qa)
        return geo.length, geo.success

    length, ok = lengths(radii, starts)
    assert bool(jnp.all(ok))
    for i in range(4):
        want = _around_disc(tuple(map(float, starts[i])), (2.0, 0.05), float(radii[i]))
        assert float(length[i]) == pytest.approx(want, rel=3e-4)


def test_bad_constrained_problems_get_a_code_or_a_clear_error():
    inside = _solve(gaitgeo.ConstrainedEnergy(_disc(), nodes=17), qa=jnp.array([0.2, 0.1]))
    assert int(gaitgeo._solution.result_code(inside.result)) == int(
        gaitgeo._solution.result_code(gaitgeo.RESULTS.constraint_infeasible)
    )
    assert float(inside.clearance) < 0
    with pytest.raises(ValueError, match="either as `constraints=`"):
        gaitgeo.solve_geodesic(PLANE, QA, QB, gaitgeo.Shooting(), constraints=_disc())
    with pytest.raises(ValueError, match="at least one constraint"):
        gaitgeo.ConstrainedEnergy([])
    with pytest.raises(TypeError, match="constraint 0 must be"):
        gaitgeo.ConstrainedEnergy([lambda q, s: q])
    with pytest.raises(ValueError, match="half_size"):
        gaitgeo.Box([0.0, 0.0, 0.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="profile must be one of"):
        gaitgeo.Clearance(
            gaitgeo.models.robot_preset("solo12-front-left-leg"), "FL_FOOT", profile="x"
        )
    with pytest.raises(TypeError, match="named frames"):
        gaitgeo.Clearance(gaitgeo.models.swing_leg(), "foot")


def test_signed_distances_of_the_primitives():
    p = jnp.array([2.0, 0.0, 0.0])
    assert float(gaitgeo.Sphere([0.0, 0.0, 0.0], 0.5).signed_distance(p)) == pytest.approx(1.5)
    box = gaitgeo.Box([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    assert float(box.signed_distance(p)) == pytest.approx(1.0)
    assert float(box.signed_distance(jnp.array([2.0, 2.0, 0.0]))) == pytest.approx(math.sqrt(2))
    assert float(box.signed_distance(jnp.array([0.5, 0.0, 0.0]))) == pytest.approx(-0.5)
    cap = gaitgeo.Capsule([0.0, 0.0, 0.0], [0.0, 0.0, 2.0], 0.1)
    assert float(cap.signed_distance(jnp.array([1.0, 0.0, 1.0]))) == pytest.approx(0.9)
    assert float(cap.signed_distance(jnp.array([0.0, 0.0, 3.0]))) == pytest.approx(0.9)
    # A box standing on the floor: inside, low down, nearest its top (the plain box of the
    # same visible extent: its bottom face); differentiable in its height.
    low = jnp.array([0.0, 0.0, 0.02])
    step = gaitgeo.Box.on_ground(0.0, 0.0, (0.2, 0.2, 0.1))
    assert float(step.signed_distance(low)) == pytest.approx(-0.08)
    assert float(gaitgeo.Box([0.0, 0.0, 0.05], [0.1, 0.1, 0.05]).signed_distance(low)) == (
        pytest.approx(-0.02)
    )
    above = jnp.array([0.0, 0.0, 0.3])
    tall = jax.grad(
        lambda h: gaitgeo.Box.on_ground(0.0, 0.0, jnp.stack([0.2, 0.2, h])).signed_distance(above)
    )
    assert float(tall(jnp.asarray(0.1))) == pytest.approx(-1.0)
    ground = gaitgeo.HeightField(jnp.array([[0.0, 0.0], [1.0, 1.0]]), spacing=(2.0, 1.0))
    assert float(ground.signed_distance(jnp.array([1.0, 0.5, 1.0]))) == pytest.approx(0.5)
    # Their highest points.
    assert float(box.top) == 1.0 and float(step.top) == pytest.approx(0.1)
    assert float(cap.top) == pytest.approx(2.1) and float(ground.top) == 1.0
    assert float(gaitgeo.Sphere([0.0, 0.0, 0.3], 0.5).top) == pytest.approx(0.8)


def test_segment_distance_is_the_least_along_the_segment_with_its_derivatives():
    # Against a dense scan of each primitive along random segments (a scan can only
    # overestimate the least distance), then the gradient and Hessian of a sole edge's
    # distance to a box, the edge passing over its top, against finite differences.
    box = gaitgeo.Box([0.0, 0.0, 0.05], [0.03, 0.2, 0.05])
    ball = gaitgeo.Sphere([0.0, 0.1, 0.2], 0.05)
    bar = gaitgeo.Capsule([0.0, -0.3, 0.1], [0.0, 0.3, 0.1], 0.02)
    ends = jnp.asarray(np.random.default_rng(0).uniform(-0.3, 0.3, (24, 2, 3)))
    t = jnp.linspace(0.0, 1.0, 2001)
    for o in (box, ball, bar):
        got = jax.vmap(o.segment_distance)(ends[:, 0], ends[:, 1])
        line = ends[:, :1] + t[None, :, None] * (ends[:, 1:] - ends[:, :1])
        scan = jnp.min(jax.vmap(jax.vmap(o.signed_distance))(line), axis=1)
        assert float(jnp.max(got - scan)) <= 1e-12, type(o).__name__
        assert float(jnp.max(scan - got)) < 5e-4, type(o).__name__  # half the scan's spacing
    # Finite derivatives of a segment that ends inside a box (`sqrt(s + 1e-300)` outside
    # overflowed in the third derivative there: NaN gradients in the constrained Newton).
    outside, inside = jnp.array([0.2, 0.0, 0.05]), jnp.array([0.01, 0.0, 0.02])
    by_start = jax.grad(lambda a: box.segment_distance(a, inside))(outside)
    by_end = jax.grad(lambda b: box.segment_distance(outside, b))(inside)
    assert bool(jnp.all(jnp.isfinite(by_start)) & jnp.all(jnp.isfinite(by_end)))
    # A segment whose nearest point is an end: that end's distance.
    a, b = jnp.array([0.0, 0.0, 0.2]), jnp.array([0.0, 0.0, 0.5])
    assert float(box.segment_distance(a, b)) == pytest.approx(0.1, abs=1e-12)

    @jax.jit
    def edge(th):
        return box.segment_distance(jnp.stack([-0.2, 0.0, th[0]]), jnp.stack([0.2, th[1], th[2]]))

    grad = jax.jit(jax.grad(edge))
    th = jnp.array([0.12, 0.05, 0.15])
    h = 1e-6
    unit = jnp.eye(3)
    fd = jnp.stack([(edge(th + h * e) - edge(th - h * e)) / (2 * h) for e in unit])
    np.testing.assert_allclose(grad(th), fd, atol=1e-8)
    fd2 = jnp.stack([(grad(th + h * e) - grad(th - h * e)) / (2 * h) for e in unit])
    np.testing.assert_allclose(jax.hessian(edge)(th), fd2, atol=1e-7)


def test_clearance_keeps_a_swing_foot_above_the_floor_with_a_mid_swing_height():
    # Solo12's front-left leg (3 joints): between two footholds 0.16 m apart, the free
    # geodesic puts the foot below the floor; with the clearance the foot stays above
    # it on 1,001 samples and reaches 4 cm at mid-swing.
    leg = gaitgeo.models.robot_preset("solo12-front-left-leg")
    bent = jnp.array([0.0, 0.8, -1.6])
    _, p = leg.frame_pose(bent, "FL_FOOT")
    floor = float(p[2])
    qa = leg.inverse_kinematics("FL_FOOT", p + jnp.array([-0.08, 0.0, 0.0]), q0=bent)
    qb = leg.inverse_kinematics("FL_FOOT", p + jnp.array([0.08, 0.0, 0.0]), q0=bent)
    s = jnp.linspace(0.0, 1.0, 1001)

    def foot_height(geo):
        return jax.vmap(lambda q: leg.frame_pose(q, "FL_FOOT")[1][2])(geo.evaluate(s)) - floor

    # The constraints as the command line builds them (the same compiled program as the
    # command-line test's): the clearance, a box (here a metre away) and the limits.
    far = gaitgeo.Box.on_ground(float(p[0]) + 1.0, float(p[1]), (0.03, 0.1, 0.04), floor)
    avoid = gaitgeo.Avoid(leg, [far], [("FL_FOOT", None, 0.0)])
    limits = gaitgeo.JointLimits(leg)

    def constraints(ground, height):
        return [gaitgeo.Clearance(leg, "FL_FOOT", ground=ground, height=height), avoid, limits]

    # The free geodesic: the same program with the floor a metre lower (never active;
    # an inactive constraint gives the free geodesic, tested above).
    free = gaitgeo.solve_geodesic(leg, qa, qb, constraints=constraints(floor - 1.0, 0.0))
    assert not bool(jnp.any(free.active))
    assert float(foot_height(free).min()) < -1e-3  # 4.6 mm below the floor

    traces = TRACES["solve_geodesic"]
    geo = gaitgeo.solve_geodesic(leg, qa, qb, constraints=constraints(floor, 0.04))
    z = foot_height(geo)
    assert float(jnp.min(z - 0.04 * 4 * s * (1 - s))) >= -1e-6
    assert float(z[500]) == pytest.approx(0.04, abs=1e-4)
    assert float(geo.energy) > float(free.energy)  # clearance costs energy
    # New footholds, a new floor and a new height: the same compiled program.
    higher = constraints(floor - 0.01, 0.05)
    step = gaitgeo.solve_geodesic(leg, qa, qb + jnp.array([0.0, -0.05, 0.0]), constraints=higher)
    assert bool(step.success)
    assert TRACES["solve_geodesic"] == traces


def _swing_effort(leg, swing, T, samples=2001):
    """`∫ τᵀτ dt` of a swing on its fixed-base chain: its derivatives at `samples`
    times through the inverse dynamics, Simpson's rule (independent of the planners'
    own quadratures)."""
    t = jnp.linspace(0.0, T, samples)
    q, qd, qdd = jax.vmap(swing.derivatives)(t)
    tau = jax.vmap(leg.inverse_dynamics)(q, qd, qdd)
    return simpson(np.sum(np.asarray(tau) ** 2, axis=1), x=np.asarray(t))


@pytest.mark.slow  # 30 s: one least-effort swing program (`make test-slow`)
def test_least_effort_swing_clears_the_worlds_floor_and_costs_less_than_a_spline():
    # A walk's least-effort swing (`gait.walk(..., swing="least-effort")`) on Solo12's
    # front-left leg, its base sinking 1 cm/s towards the floor (as a walking pelvis's
    # height changes), from a foothold at rest in the world (so rising in the leg's
    # frame) to one 0.16 m on:
    # the sole clears the floor on 2,001 samples by the profile's 4 cm at mid-swing,
    # meets both key states to second order, and costs less ∫τᵀτ dt than the
    # minimum-jerk swing through the mid-swing pose.
    leg = gaitgeo.models.robot_preset("solo12-front-left-leg")
    bent = jnp.array([0.0, 0.8, -1.6])
    _, p = leg.frame_pose(bent, "FL_FOOT")
    T, rise, clearance = 0.4, 0.01, 0.04
    qa = leg.inverse_kinematics("FL_FOOT", p + jnp.array([-0.08, 0.0, 0.0]), q0=bent)
    qb = leg.inverse_kinematics("FL_FOOT", p + jnp.array([0.08, 0.0, rise * T]), q0=bent)
    # The foot at rest in the world while the base sinks: in the leg's frame it rises
    # at `rise`, by the joints' velocity J⁺ v.
    up = jnp.array([0.0, 0.0, rise])

    def foot(x):
        return leg.frame_pose(x, "FL_FOOT")[1]

    def key(q):
        # q̇ = J⁺ v, and q̈ = J⁺(0 − J̇q̇): the foot at rest in the world to second order
        # (with q̈ = 0 its J̇q̇ alone would take it into the floor at lift-off).
        jac = jax.jacfwd(foot)(q)
        qd = jnp.linalg.lstsq(jac, up)[0]
        bias = jax.jvp(lambda x: jax.jvp(foot, (x,), (qd,))[1], (q,), (qd,))[1]
        return KeyState(q, qd, jnp.linalg.lstsq(jac, -bias)[0])

    lift, land = key(qa), key(qb)
    height = -float(p[2])  # the base above the floor at lift-off
    pelvis = jnp.array([height, -rise, 0.0, height - rise * T / 2, height - rise * T, -rise, 0.0])
    via = 0.5 * (qa + qb)
    args = (leg, "FL_FOOT", None, lift, land, via, T)
    swing = plan_swing("least-effort", *args, 0.0, 0.0, 0.0, pelvis, clearance)
    assert int(swing.result) == 0
    for t, k in ((0.0, lift), (T, land)):
        for got, want in zip(swing.derivatives(jnp.asarray(t)), (k.q, k.qd, k.qdd)):
            np.testing.assert_allclose(got, want, atol=1e-9)
    tau = jnp.linspace(0.0, 1.0, 2001)
    q = jax.vmap(lambda x: swing.derivatives(x * T)[0])(tau)
    above = jax.vmap(lambda x: leg.frame_pose(x, "FL_FOOT")[1][2])(q) + height - rise * T * tau
    sigma = tau**3 * (10 - 15 * tau + 6 * tau**2)  # the geodesic's rest-to-rest timing
    assert float(jnp.min(above - clearance * 4 * sigma * (1 - sigma))) >= -1e-6
    # Against the walk's minimum-jerk swing through the mid-swing pose (the sole
    # `clearance` up, midway, by inverse kinematics): the planners' own effort,
    # integrated here. (The geodesic swing, compiled too, costs the suite 20 s more:
    # `test_walk_slow.py` compares the two on a G1 walk.)
    mid = 0.5 * (p + jnp.array([-0.08, 0.0, 0.0]) + p + jnp.array([0.08, 0.0, rise * T]))
    via = leg.inverse_kinematics("FL_FOOT", mid + jnp.array([0.0, 0.0, clearance]), q0=bent)
    jerk = plan_swing("minimum-jerk", leg, "FL_FOOT", None, lift, land, via, T, 0.0, 0.0, 0.0)
    least, spline = _swing_effort(leg, swing, T), _swing_effort(leg, jerk, T)
    assert least < 0.9 * spline, (least, spline)
    with pytest.raises(ValueError, match="needs `pelvis` and `clearance`"):
        plan_swing("least-effort", *args, 0.0, 0.0, 0.0)


def _cli(capsys, *argv):
    rc = cli.main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_shifted_obstacles_and_their_rise_from_the_floor():
    # Each primitive translated: its signed distance at p + offset is the original's at p.
    offset = jnp.array([0.1, -0.2, 0.3])
    points = jax.random.normal(jax.random.PRNGKey(3), (20, 3))
    for o in (
        gaitgeo.Sphere([0.0, 0.1, 0.2], 0.3),
        gaitgeo.Box([0.1, 0.0, -0.1], [0.2, 0.3, 0.1]),
        gaitgeo.Capsule([0.0, 0.0, 0.0], [0.3, 0.1, 0.2], 0.05),
        gaitgeo.HeightField(jnp.array([[0.0, 0.1], [0.3, 0.2]]), spacing=(0.5, 0.5)),
    ):
        moved = o.shifted(offset)
        np.testing.assert_allclose(
            jax.vmap(moved.signed_distance)(points + offset),
            jax.vmap(o.signed_distance)(points),
            atol=1e-12,
        )
        assert float(moved.top) == pytest.approx(float(o.top) + 0.3, abs=1e-12)

    # Avoid.rising: the obstacles lowered by (1 - t) of their height above the links'
    # lowest point over the key states; itself at t = 1; other constraints unchanged.
    leg = gaitgeo.models.robot_preset("solo12-front-left-leg")
    qa, qb = jnp.array([0.0, 0.9, -1.6]), jnp.array([0.0, 0.5, -1.4])
    floor = min(float(leg.frame_pose(q, "FL_FOOT")[1][2]) for q in (qa, qb))
    box = gaitgeo.Box.on_ground(0.0, 0.0, (0.03, 0.1, 0.04), floor - 0.01)
    ball = gaitgeo.Sphere([0.1, 0.0, floor + 0.1], 0.02)
    avoid = gaitgeo.Avoid(leg, [box, ball], [("FL_FOOT", None, 0.01)])
    half = avoid.rising(jnp.asarray(0.5), qa, qb)
    lowest = floor - 0.01  # the foot's point, less its radius
    assert float(avoid.lowest(qa)) == pytest.approx(
        float(leg.frame_pose(qa, "FL_FOOT")[1][2]) - 0.01
    )
    for before, after in zip(avoid.obstacles, half.obstacles):
        assert float(after.top) == pytest.approx(
            float(before.top) - 0.5 * (float(before.top) - lowest), abs=1e-12
        )
    assert float(avoid.rising(jnp.asarray(0.0), qa, qb).obstacles[1].top) == pytest.approx(lowest)
    q = jnp.array([0.1, 0.7, -1.5])
    whole = avoid.rising(jnp.asarray(1.0), qa, qb)
    assert bool(jnp.all(whole(q, 0.3) == avoid(q, 0.3)))
    limits = gaitgeo.JointLimits(leg)
    assert limits.rising(jnp.asarray(0.5), qa, qb) is limits


def test_sole_outline_points_go_round_the_sole_at_most_spacing_apart():
    length, width, x, y, z = 0.21, 0.138, -0.005, 0.01, 0.02
    pts = np.asarray(gaitgeo.sole_outline(length, width, x, y, z, spacing=0.03))
    # ceil(0.21 / 0.03) = 7 pieces along each long edge, ceil(0.138 / 0.03) = 5 across.
    assert pts.shape == (2 * 7 + 2 * 5, 3)
    np.testing.assert_allclose(pts[:, 2], z)
    u, v = np.abs(pts[:, 0] - x) / (length / 2), np.abs(pts[:, 1] - y) / (width / 2)
    assert np.all(np.isclose(np.maximum(u, v), 1.0))  # on the rectangle's boundary
    corners = np.asarray(gaitgeo.sole_corners(length, width, x, y, z))
    for c in corners:
        assert np.min(np.linalg.norm(pts - c, axis=1)) < 1e-12
    gaps = np.linalg.norm(pts - np.roll(pts, -1, axis=0), axis=1)  # round the outline
    assert gaps.max() <= 0.03 + 1e-12
    with pytest.raises(ValueError, match="sole_outline"):
        gaitgeo.sole_outline(0.2, 0.1, spacing=0.0)


# Slow (`make test-slow`): 90-110 s on two cores, which `make test`'s ten minutes cannot
# spare; the cheaper sweep test below covers the constrained command line over a box.
@pytest.mark.slow
def test_command_line_steps_a_talos_sole_over_a_box():
    # The docs' example: the Talos left sole from 0.2 m behind the hip to 0.2 m ahead, flat,
    # 5 cm clearance, over a 10 cm box 6 cm deep across its path. Checked independently of
    # the solver's margins: the sole's four edges, 101 points each, against the box's
    # closed-form distance, on every sample of the written plan.
    z0 = -0.9
    box = (0.0, 0.085, z0 + 0.05, 0.06, 0.3, 0.1)
    out = tempfile.mkdtemp()
    path = f"{out}/over.csv"
    argv = ["plan", "talos-left-leg", f"--start-pose=-0.2,0.085,{z0},0,0,0"]
    argv += [f"--end-pose=0.2,0.085,{z0},0,0,0", "--clearance", "0.05", "--nodes", "17"]
    argv += ["--obstacle", "box:" + ",".join(map(str, box)), "--out", path, "--samples", "401"]
    assert cli.main(argv) == 0
    with open(path) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 401
    assert {"leg_left_4_joint_torque [N m]", "leg_left_6_joint_current [A]"} <= set(rows[0])
    leg = gaitgeo.models.robot_preset("talos-left-leg")
    preset = gaitgeo.models.ROBOT_PRESETS["talos-left-leg"]
    assert float(np.min([float(r["clearance [m]"]) for r in rows])) >= -1e-6
    q = jnp.array([[float(r[f"{n} [rad]"]) for n in leg.joint_names] for r in rows])
    edges = gaitgeo.sole_edges(*preset.sole)
    t = jnp.linspace(0.0, 1.0, 101)[:, None]
    local = jnp.concatenate([e[0] + t * (e[1] - e[0]) for e in edges])  # (404, 3)
    world = np.asarray(jax.vmap(lambda x: _world(leg, preset.foot, local, x))(q))
    centre, half = np.array(box[:3]), 0.5 * np.array(box[3:])
    d = np.abs(world - centre) - half
    outside = np.linalg.norm(np.maximum(d, 0.0), axis=-1)
    distance = np.where(d.max(-1) > 0, outside, d.max(-1))
    assert distance.min() >= -1e-6, distance.min()
    # Over the top: the sole is higher than the box while above it.
    over = (np.abs(world[..., 0] - box[0]) < half[0]).any(-1)
    assert over.any() and world[over][..., 2].max() > z0 + 0.1


def test_command_line_names_bad_constraints(tmp_path, capsys):
    # `gaitgeo plan` with constraints that cannot be built exits with status 2, names the
    # item and writes nothing (Solo12's front-left foot between footholds 0.16 m apart
    # about a 4 cm box). The plans that solve are the Talos sole over a box
    # (`test_command_line_steps_a_talos_sole_over_a_box`) and Solo12's foot over one on
    # every row of a sweep (`test_command_line_sweep_keeps_a_foot_over_a_box_on_every_row`).
    leg = gaitgeo.models.robot_preset("solo12-front-left-leg")
    bent = jnp.array([0.0, 0.8, -1.6])
    _, p = leg.frame_pose(bent, "FL_FOOT")
    qa = leg.inverse_kinematics("FL_FOOT", p + jnp.array([-0.08, 0.0, 0.0]), q0=bent)
    qb = leg.inverse_kinematics("FL_FOOT", p + jnp.array([0.08, 0.0, 0.0]), q0=bent)
    floor = float(p[2])
    states = ["--start", ",".join(f"{x:.12f}" for x in qa)]
    states += ["--end", ",".join(f"{x:.12f}" for x in qb)]
    box = f"box:{float(p[0])},{float(p[1])},{floor + 0.02},0.03,0.1,0.04"

    # Bad input: exit status 2 with the item named, nothing written.
    foot = [float(x) for x in leg.frame_pose(qa, "FL_FOOT")[1]]
    bad = [
        (["--obstacle", "box:1,2"], "--obstacle 1 ('box:1,2'): a box takes 6 values"),
        (["--obstacle", "cone:0,0,0,1"], "expected KIND:VALUES"),
        (
            ["--obstacle", box, "--obstacle", f"sphere:{foot[0]},{foot[1]},{foot[2]},0.02"],
            "--obstacle 2",
        ),
        (["--clearance", "0.05", "--foot", "FL_SHOULDER_X"], "not a link"),
        (["--clearance", "0.05", "--ground", str(floor + 0.01)], "below the ground"),
        (["--sole", "0.1"], "--sole: expected"),
    ]
    for extra, match in bad:
        target = tmp_path / "bad.csv"
        rc, _, err = _cli(
            capsys, "plan", "solo12-front-left-leg", *states, *extra, "--out", str(target)
        )
        assert rc == 2, (extra, err)
        assert match in err, (extra, err)
        assert not target.exists()
    rc, _, err = _cli(
        capsys,
        "plan",
        "swing-leg",
        "--start",
        "0,0,0",
        "--end",
        "0.1,0.1,0.1",
        "--clearance",
        "0.05",
    )
    assert rc == 2 and "URDF robot" in err


def _knee_above(q, s, p):
    """The swing leg's second joint kept above its straight line plus a bump `p["h"]`."""
    return q[1] - (1.03 + 0.21 * s + p["h"] * 4.0 * s * (1.0 - s))


_QA, _QB = jnp.array([-0.50, 1.03, -0.49]), jnp.array([-0.80, 1.24, -0.41])


def _two_bumps(p):
    """Two scenarios of the same swing, each its own bump height (batched constraints)."""
    model = gaitgeo.models.swing_leg(masses=(3.0, 2.0, p["m3"]))
    bumps = jax.vmap(lambda h: gaitgeo.Constraint(_knee_above, {"h": h}))(jnp.array([0.05, 0.1]))
    scen = gaitgeo.design.Scenarios(
        jnp.stack([_QA, _QA]), jnp.stack([_QB, _QB]), 0.5, constraints=bumps, batched=True
    )
    return model, scen


def test_design_objective_keeps_each_scenarios_constraints_and_differentiates():
    # gait_effort with a constraint per scenario: each scenario's effort is that of its
    # own constrained geodesic (solved directly here), and the gradient with respect to
    # a mass matches central differences (the path held at the nodes, `refine=False`:
    # a smooth function of the parameters).
    method = gaitgeo.ConstrainedEnergy(_disc(), refine=False)  # its constraints replaced
    objective = gaitgeo.design.gait_effort(_two_bumps, measure="torque_sq", method=method)
    params = {"m3": jnp.asarray(1.0)}
    value, grad = objective.value_and_grad(params)
    model, _ = _two_bumps(params)
    ev = objective.evaluate(params)
    assert bool(jnp.all(ev.success))
    for k, h in enumerate((0.05, 0.1)):  # each scenario from its own bump
        bump = gaitgeo.Constraint(_knee_above, {"h": jnp.asarray(h)})
        geo = gaitgeo.solve_geodesic(model, _QA, _QB, gaitgeo.ConstrainedEnergy(bump, refine=False))
        assert bool(jnp.any(geo.active))  # the bump holds the path
        traj = gaitgeo.GeodesicTrajectory(geo, 0.5)
        own = compiled_effort(model, traj, 101, MotorModel()).torque_sq
        assert float(ev.measures["torque_sq"][k]) == pytest.approx(float(own), rel=1e-9)
    assert float(ev.measures["torque_sq"][1]) > float(ev.measures["torque_sq"][0])
    assert float(value) == pytest.approx(float(jnp.mean(ev.measures["torque_sq"])), rel=1e-12)
    h = 1e-5
    traces = TRACES["design_value_and_grad"]
    up = objective.value_and_grad({"m3": jnp.asarray(1.0 + h)})[0]
    down = objective.value_and_grad({"m3": jnp.asarray(1.0 - h)})[0]
    fd = (float(up) - float(down)) / (2 * h)
    assert float(grad["m3"]) == pytest.approx(fd, rel=1e-5)
    assert TRACES["design_value_and_grad"] == traces  # new values: the same program
    with pytest.raises(ValueError, match="ConstrainedEnergy"):
        gaitgeo.design.gait_effort(_two_bumps, method=gaitgeo.EnergyMinimisation())(params)
    with pytest.raises(ValueError, match="leading axis"):
        gaitgeo.design.Scenarios(_QA, _QB, 0.5, constraints=_disc(), batched=True)


def test_sweep_keeps_the_constraints_and_reports_the_least_margin():
    qa = np.array([[-2.0, 0.05], [-2.0, 0.3], [-2.0, 1.5]])
    qb = np.array([[2.0, 0.05], [2.0, 0.2], [2.0, 1.5]])
    res = gaitgeo.sweep(PLANE, qa, qb, constraints=_disc(), progress=False)
    assert bool(np.all(res.success))
    assert float(np.min(res["clearance"])) >= -1e-7
    assert np.all((res["clearance_s"] >= 0) & (res["clearance_s"] <= 1))
    # The third row's straight line misses the disc: free, its length that of the line.
    assert float(res["length"][2]) == pytest.approx(4.0, rel=1e-9)
    assert float(res["clearance"][2]) > 0.1
    traces = TRACES["sweep_chunk"]
    smaller = gaitgeo.sweep(PLANE, qa, qb, constraints=_disc(r=0.9), progress=False)
    assert TRACES["sweep_chunk"] == traces  # a new obstacle: the same chunk program
    assert float(smaller["length"][0]) < float(res["length"][0])
    with pytest.raises(ValueError, match="not both"):
        gaitgeo.sweep(PLANE, qa, qb, method=gaitgeo.Shooting(), constraints=_disc())


def test_command_line_sweep_keeps_a_foot_over_a_box_on_every_row(tmp_path, capsys):
    # `gaitgeo sweep --clearance --obstacle`: Solo12's front-left foot, three pairs of
    # footholds about a 4 cm box; every row solved with its clearance column holding,
    # checked against the box's closed-form distance at the written path nodes.
    leg = gaitgeo.models.robot_preset("solo12-front-left-leg")
    bent = jnp.array([0.0, 0.8, -1.6])
    _, p = leg.frame_pose(bent, "FL_FOOT")
    rows = []
    for dx in (0.07, 0.08, 0.09):
        qa = leg.inverse_kinematics("FL_FOOT", p + jnp.array([-dx, 0.0, 0.0]), q0=bent)
        qb = leg.inverse_kinematics("FL_FOOT", p + jnp.array([dx, 0.0, 0.0]), q0=bent)
        rows.append([*map(float, qa), *map(float, qb)])
    names = leg.joint_names
    src = tmp_path / "pairs.csv"
    with open(src, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([f"start_{j}" for j in names] + [f"end_{j}" for j in names])
        w.writerows(rows)
    floor = float(p[2])
    box = (float(p[0]), float(p[1]), floor + 0.02, 0.03, 0.1, 0.04)
    out = tmp_path / "swept.npz"
    argv = ["sweep", str(src), "--model", "solo12-front-left-leg", "--out", str(out)]
    argv += ["--clearance", "0.01", "--obstacle", "box:" + ",".join(map(str, box))]
    assert cli.main([*argv, "--path-nodes", "65", "--no-progress"]) == 0
    res = np.load(out)
    assert bool(np.all(res["success"]))
    assert float(res["clearance"].min()) >= -1e-6
    foot = np.asarray(
        jax.vmap(jax.vmap(lambda q: leg.frame_pose(q, "FL_FOOT")[1]))(jnp.asarray(res["path"]))
    )
    d = np.abs(foot - np.array(box[:3])) - 0.5 * np.array(box[3:])
    distance = np.where(d.max(-1) > 0, np.linalg.norm(np.maximum(d, 0.0), axis=-1), d.max(-1))
    assert distance.min() >= -1e-6
    # A row whose key state is inside the box is named.
    inside = [float(x) for x in leg.inverse_kinematics("FL_FOOT", jnp.array(box[:3]), q0=bent)]
    bad = tmp_path / "bad.csv"
    with open(bad, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([f"start_{j}" for j in names] + [f"end_{j}" for j in names])
        w.writerows([rows[0], rows[1][:3] + inside])
    capsys.readouterr()
    again = [
        "sweep",
        str(bad),
        "--model",
        "solo12-front-left-leg",
        "--out",
        str(tmp_path / "b.npz"),
    ]
    assert cli.main([*again, *argv[6:]]) == 2
    assert "row 1's end state" in capsys.readouterr().err
    assert not (tmp_path / "b.npz").exists()
