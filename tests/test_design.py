"""Design studies: objective gradients against finite differences, the optimiser on
known optima (a convex toy with active bounds, two problems solved by hand), bounds
and constraints at every iterate, the command line's specs, errors and resume."""

import json
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gaitgeo
from gaitgeo import cli, design
from gaitgeo._trace import TRACES
from gaitgeo.design import SpecError, WalkDesign, _optimise, load_spec, read_history
from gaitgeo.design._spec import parse_spec

LIPM_SPEC = design.example_specs()["lipm_step"]

# -- gradients -----------------------------------------------------------------------

_LEG_STUDY = design.SwingLegDesign(step_lengths=(0.1, 0.2), durations=(0.5,))


def _leg_with_key_state_offsets(p):
    """The swing-leg study, with the start key states shifted by a design variable."""
    model, scen = _LEG_STUDY({k: v for k, v in p.items() if k != "dqa"})
    return model, design.Scenarios(scen.qa + p["dqa"], scen.qb, scen.duration)


def _fd(objective, params, key, i):
    """Fourth-order central difference (Richardson) of one element of one variable."""
    x = np.asarray(params[key], float)
    flat = x.ravel()
    h = 1e-4 * abs(flat[i]) if flat[i] != 0 else 1e-5

    def at(dx):
        y = flat.copy()
        y[i] += dx
        return float(objective({**params, key: jnp.asarray(y.reshape(x.shape))}))

    return (8 * (at(h / 2) - at(-h / 2)) - (at(h) - at(-h))) / (6 * h)


def test_objective_gradient_matches_finite_differences_for_every_class_of_variable():
    # Masses, lengths, COM offsets, inertias, gear ratio, rotor inertia, the gait's
    # key states (through the IK parameters and directly) and the duration, through
    # rest-to-rest geodesics (shooting, tight) and a weighted mix of two measures.
    objective = design.gait_effort(
        _leg_with_key_state_offsets,
        measure={"copper_loss": 1.0, "torque_sq": 0.01},
        timing="rest-to-rest",
        method=gaitgeo.Shooting(steps=16, tol=1e-11),
    )
    d = _LEG_STUDY.defaults
    keys = ["l1", "g2", "m3", "N2", "Jm3", "hip_height", "clearance0", "foot_angle1"]
    params = {k: d[k] for k in keys}
    params["I1"] = jnp.asarray(0.01)  # weakly typed: the FD inputs below are not
    params["durations"] = d["durations"]
    params["dqa"] = jnp.array([0.01, -0.02, 0.03])
    value, grad = objective.value_and_grad(params)
    assert bool(jnp.all(objective.evaluate(params).success))
    assert float(objective(params)) == pytest.approx(float(value), rel=1e-14)
    traces = dict(TRACES)
    for key in params:
        for i in range(np.asarray(params[key]).size):
            g = float(np.ravel(np.asarray(grad[key]))[i])
            fd = _fd(objective, params, key, i)
            assert abs(g - fd) <= 1e-6 * abs(fd), (key, i, g, fd)
    # Dozens of evaluations at new parameter values reused the one compiled program.
    assert TRACES["design_value"] == traces["design_value"]


def test_least_effort_planner_is_below_the_spline_and_differentiates():
    # The design objective through each scenario's minimum-copper-loss motion: below
    # the rest-to-rest spline's copper loss, its gradient (implicit, through Newton's
    # optimum) against finite differences.
    least = design.gait_effort(_LEG_STUDY, planner="least-effort", nodes=12)
    cubic = design.gait_effort(_LEG_STUDY, planner="cubic")
    d = _LEG_STUDY.defaults
    params = {k: d[k] for k in ("m3", "N2", "hip_height")}
    params["durations"] = d["durations"]
    value, grad = least.value_and_grad(params)  # NaN if a scenario's optimum failed
    assert 0 < float(value) < float(cubic(params))  # 0.922 against 0.993 J
    for key in params:
        fd = _fd(least, params, key, 0)
        assert abs(float(np.ravel(grad[key])[0]) - fd) <= 1e-5 * abs(fd), (key, grad[key], fd)
    with pytest.raises(ValueError, match="least-effort.*own measure"):
        design.gait_effort(_LEG_STUDY, planner="least-effort", measure="peak_torque")


def test_motors_add_reflected_inertia_to_the_metric():
    leg = gaitgeo.models.swing_leg()
    motor = gaitgeo.MotorModel(gear_ratio=jnp.array([50.0, 80.0, 120.0]), rotor_inertia=2e-5)
    actuated = gaitgeo.models.with_motors(leg, motor)
    q = jnp.array([-0.5, 1.03, -0.49])
    want = leg.mass_matrix(q) + jnp.diag(jnp.array([50.0, 80.0, 120.0]) ** 2 * 2e-5)
    np.testing.assert_allclose(actuated.mass_matrix(q), want, rtol=1e-14)
    qd, qdd = jnp.array([0.3, -0.2, 0.1]), jnp.array([1.0, 2.0, -1.0])
    extra = actuated.inverse_dynamics(q, qd, qdd) - leg.inverse_dynamics(q, qd, qdd)
    np.testing.assert_allclose(extra, jnp.array([50.0, 80.0, 120.0]) ** 2 * 2e-5 * qdd, atol=1e-12)
    with pytest.raises(ValueError, match="one value per joint"):
        gaitgeo.models.with_motors(leg, gaitgeo.MotorModel(gear_ratio=jnp.ones(2)))


# -- a real robot: the Unitree G1's leg ---------------------------------------------------


def test_g1_motors_reflect_the_robots_own_armature():
    # N² J_m at the G1's own ratios: the two-stage planetary reflected inertias of its
    # 7520-14, 7520-22 and 5020 motors (the armatures of MuJoCo Menagerie's G1).
    want = {"7520-14": (14.318, 0.010177), "7520-22": (22.5, 0.025102), "5020": (16.0, 0.003610)}
    for name, (ratio, armature) in want.items():
        jm, n = design.G1_MOTORS[name]
        assert n == pytest.approx(ratio, abs=1e-3)
        assert n**2 * jm == pytest.approx(armature, abs=1e-6)
    # The shipped study: 64 swings from the G1's own ratios.
    spec = load_spec("g1_gears")
    _, scenarios = spec.study(spec.params0)
    assert scenarios.size == 64 and bool(jnp.all(jnp.isfinite(scenarios.qb)))
    np.testing.assert_allclose(
        [float(spec.params0[f"N{i}"]) for i in range(1, 7)],
        [14.318, 22.5, 14.318, 22.5, 16, 16],
        atol=1e-3,
    )
    assert spec.units["N1"] == "-"


def test_g1_leg_study_gradients_and_optimum_are_a_constrained_stationary_point():
    # The G1 left leg with its own motors over two swings (key states by foot-pose
    # inverse kinematics), timed as rest-to-rest cubic splines: the shipped geodesic
    # study (`g1_gears`) compiles for minutes and runs in benchmarks/design_study.py.
    study = design.URDFLegDesign(step_lengths=(0.2,), step_heights=(0.0, 0.04), durations=(0.4,))
    for q in (study.qa, study.qb):  # the foot where the scenario puts it, level
        rot, pos = jax.vmap(lambda x: study.leg.frame_pose(x, "left_ankle_roll_link"))(q)
        np.testing.assert_allclose(rot[0], rot[1], atol=1e-9)
    _, pos_a = study.leg.frame_pose(study.qa[1], "left_ankle_roll_link")
    _, pos_b = study.leg.frame_pose(study.qb[1], "left_ankle_roll_link")
    np.testing.assert_allclose(pos_b - pos_a, [0.2, 0.02, 0.04], atol=1e-9)

    objective = design.gait_effort(study, planner="cubic", samples=21)

    def value(p):  # one compiled program for the gradient and the differences
        return objective.value_and_grad(p)[0]

    d = study.defaults
    params = {k: d[k] for k in ("N1", "Jm4", "kt5", "s2")}
    _, grad = objective.value_and_grad(params)
    for key in params:
        fd = _fd(value, params, key, 0)
        assert abs(float(grad[key]) - fd) <= 1e-6 * abs(fd), (key, grad[key], fd)

    gears = {f"N{i}": d[f"N{i}"] for i in range(1, 7)}
    lower, upper = 5.0, 45.0
    res = design.optimise(objective, gears, lower=lower, upper=upper, tol=1e-10, progress=False)
    assert res.converged
    best, grad = objective.value_and_grad(res.params)
    assert float(best) < 0.5 * float(value(gears))  # the G1's ratios are far from it
    at_bound = 0
    for key, x in res.params.items():
        x, g = float(x), float(grad[key])
        if x == upper:
            assert g <= 0, key
            at_bound += 1
        elif x == lower:
            assert g >= 0, key
            at_bound += 1
        else:  # interior: stationary in its own (relative) scale
            assert abs(g) * x <= 1e-5 * float(best), (key, x, g)
        for sign in (1, -1):  # no feasible probe descends
            probe = x * (1 + sign * 1e-3)
            if lower <= probe <= upper:
                fp = float(value({**res.params, key: jnp.asarray(probe)}))
                assert fp >= float(best), (key, x, g, fp - float(best))
    assert 0 < at_bound < 6  # bounds active and inactive both exercised


# -- the optimiser ---------------------------------------------------------------------


class _Quadratic(eqx.Module):
    """Σ w_i (x_i − c_i)² + (y − 2)²: convex, with known constrained minimisers."""

    c: jax.Array

    def value_and_grad(self, p):
        return _quadratic_vg(self, p)


@eqx.filter_jit
def _quadratic_vg(obj, p):
    def f(p):
        w = jnp.arange(1.0, 4.0)
        return jnp.sum(w * (p["x"] - obj.c) ** 2) + (p["y"] - 2.0) ** 2

    return jax.value_and_grad(f)(p)


_START = {"x": jnp.array([0.5, 0.5, 0.5]), "y": jnp.array(1.0)}


def test_convex_toy_with_active_bounds_reaches_its_kkt_point():
    toy = _Quadratic(jnp.array([1.0, -2.0, 3.0]))
    before = TRACES["design_step"]
    res = design.optimise(
        toy, _START, lower={"x": 0.0}, upper={"y": 1.5}, tol=1e-10, progress=False
    )
    assert res.converged and res.projected_gradient <= 1e-10
    np.testing.assert_allclose(res.params["x"], [1.0, 0.0, 3.0], atol=1e-9)
    assert float(res.params["y"]) == 1.5  # on its bound, exactly
    assert res.value == pytest.approx(8.25, rel=1e-12)
    x = res.history["x"]
    assert np.all(x[:, :3] >= 0.0) and np.all(x[:, 3] <= 1.5)  # every iterate feasible
    assert np.all(np.diff(res.history["value"]) <= 1e-12)  # monotone (line search)
    assert TRACES["design_step"] - before <= 1  # one program for every step


def _plain_quadratic(p):
    w = jnp.arange(1.0, 4.0)
    return jnp.sum(w * (p["x"] - jnp.array([1.0, -2.0, 3.0])) ** 2) + (p["y"] - 2.0) ** 2


def test_a_plain_function_is_an_objective_compiled_once():
    # What optax and optimistix users pass: a JAX function of the parameters.
    before = TRACES["design_step"]
    res = design.optimise(
        _plain_quadratic, _START, lower={"x": 0.0}, upper={"y": 1.5}, tol=1e-10, progress=False
    )
    assert res.converged and res.iterations >= 2
    np.testing.assert_allclose(res.params["x"], [1.0, 0.0, 3.0], atol=1e-9)
    assert res.value == pytest.approx(8.25, rel=1e-12)
    assert TRACES["design_step"] - before == 1  # one program for every step
    with pytest.raises(TypeError, match="objective"):
        design.optimise(3.0, _START, progress=False)


def test_fixed_sum_with_bounds_is_kept_at_every_iterate():
    toy = _Quadratic(jnp.array([1.0, -2.0, 3.0]))
    res = design.optimise(toy, _START, lower={"x": 0.0}, fixed_sum=["x"], tol=1e-10, progress=False)
    assert res.converged
    # KKT by hand: with Σx = 1.5, x ≥ 0, all of it goes to x3 (its marginal cost is lowest).
    np.testing.assert_allclose(res.params["x"], [0.0, 0.0, 1.5], atol=1e-12)
    x = res.history["x"][:, :3]
    np.testing.assert_allclose(x.sum(axis=1), 1.5, rtol=1e-13)
    assert np.all(x >= 0.0)


def test_converged_is_false_when_the_budget_runs_out():
    toy = _Quadratic(jnp.array([1.0, -2.0, 3.0]))
    res = design.optimise(toy, _START, steps=2, tol=1e-12, progress=False)
    assert not res.converged and res.iterations == 2
    assert res.projected_gradient > 1e-12 and "budget" in res.message


def test_bad_starts_and_constraints_are_refused_with_the_variable_named():
    toy = _Quadratic(jnp.array([1.0, -2.0, 3.0]))
    with pytest.raises(ValueError, match=r"x\[0\] = 0.5 is not in \[0.6, inf\]"):
        design.optimise(toy, _START, lower={"x": 0.6}, progress=False)
    with pytest.raises(ValueError, match="unknown design variable.*z"):
        design.optimise(toy, _START, upper={"z": 1.0}, progress=False)
    with pytest.raises(ValueError, match="has one element"):
        design.optimise(toy, _START, fixed_sum=["y"], progress=False)
    with pytest.raises(ValueError, match="overlap"):
        design.optimise(toy, _START, fixed_sum=["x", ("x", "y")], progress=False)


def _single_link_on_a_motor(p):
    """A pendulum without gravity, geared to a motor: the design variable is the ratio."""
    link = gaitgeo.models.PlanarChain([0.3], [0.15], [2.0], [0.01], gravity=0.0)
    motor = gaitgeo.MotorModel(gear_ratio=p["N"], rotor_inertia=3e-5)
    model = gaitgeo.models.with_motors(link, motor)
    qa, qb = jnp.array([[0.0], [0.2]]), jnp.array([[1.0], [-0.5]])
    return model, design.Scenarios(qa, qb, jnp.array([0.5, 0.8]))


def test_gear_ratio_optimum_is_inertia_matching():
    # By hand: the motor torque is (J_m N + J_L / N) q̈, so the copper loss ∝ that
    # squared is least at N* = sqrt(J_L / J_m), for any motion (J_L = m g² + I).
    objective = design.gait_effort(_single_link_on_a_motor, planner="cubic")
    res = design.optimise(
        objective, {"N": jnp.array(100.0)}, lower={"N": 1.0}, tol=1e-9, progress=False
    )
    want = math.sqrt((2.0 * 0.15**2 + 0.01) / 3e-5)
    assert res.converged
    assert float(res.params["N"]) == pytest.approx(want, rel=1e-6)


# -- the shipped LIPM study, its optimum by hand, and the command line --------------------


def _lipm_step_length_by_hand(z):
    """argmin_s of s²/12 + (2z/s) atan(s/2z): the torque² per metre of the LIPM step
    (straight line at height z, constant speed) divided by (m g)²/v."""

    def slope(s):
        u = s / (2 * z)
        return s / 6 - (2 * z / s**2) * math.atan(u) + (1 / s) / (1 + u**2)

    lo, hi = 0.3, 3.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if slope(mid) < 0 else (lo, mid)
    return 0.5 * (lo + hi)


def test_lipm_study_finds_the_optimum_derived_by_hand_with_its_active_bound():
    spec = load_spec(LIPM_SPEC)
    objective = spec.objective()
    res = design.optimise(
        objective, spec.params0, lower=spec.lower, upper=spec.upper, tol=spec.tol, progress=False
    )
    assert res.converged
    z_min = spec.lower["com_height"]
    assert float(res.params["com_height"]) == z_min  # the active bound: lower is better
    s_star = _lipm_step_length_by_hand(z_min)
    assert float(res.params["step_length"]) == pytest.approx(s_star, rel=1e-7)
    # A constrained stationary point: finite-difference probes around it do not descend.
    best = float(objective(res.params))
    for key, h in (("step_length", 1e-3), ("com_height", 1e-3)):
        for sign in (1, -1):
            probe = {**res.params, key: res.params[key] + sign * h}
            if key == "com_height" and sign < 0:
                continue  # outside the bounds
            assert float(objective(probe)) >= best


def _design(spec, out, *extra):
    return cli.main(["design", str(spec), "--out", str(out), "--no-progress", *extra])


def test_design_cli_kill_and_resume_gives_the_uninterrupted_history(tmp_path, monkeypatch):
    monkeypatch.setenv("GAITGEO_CACHE_DIR", "")
    ref = tmp_path / "ref"
    assert _design(LIPM_SPEC, ref) == 0
    for name in ("history.csv", "best.json", "before_after.md", "before_after.csv"):
        assert (ref / name).exists(), name
    best = json.loads((ref / "best.json").read_text())
    assert best["converged"]
    table = (ref / "before_after.csv").read_text()
    assert "copper_loss" in table and "objective (tight re-solve)" in table

    # Killed right after the checkpoint of step 3 (what Ctrl-C or a kill leaves).
    save, calls = _optimise._save, []

    def killed(*args):
        save(*args)
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt

    out = tmp_path / "run"
    monkeypatch.setattr(_optimise, "_save", killed)
    assert _design(LIPM_SPEC, out) == 130
    monkeypatch.setattr(_optimise, "_save", save)
    # The kill came after step 3's checkpoint and before its history row was written:
    # history.csv has the start and steps 1-2; the checkpoint has step 3 too.
    assert len(read_history(out / "history.csv")["objective"]) == 3
    assert not (out / "best.json").exists()
    assert _design(LIPM_SPEC, out) == 2  # not without --resume
    assert _design(LIPM_SPEC, out, "--resume") == 0
    a, b = read_history(ref / "history.csv"), read_history(out / "history.csv")
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


_GOOD = """
[study]
name = "swing-leg"
step_lengths = [0.1, 0.2]
durations = [0.5]
[variables]
m1 = { lower = 1.0 }
m2 = { lower = 1.0 }
[constraints]
fixed_sum = [["m1", "m2"]]
[objective]
measure = "copper_loss"
"""


@pytest.mark.parametrize(
    "edit, expect",
    [
        (("[objective]", "[objective]\ncolour = 1"), "unknown key 'colour'"),
        (("m2 = { lower = 1.0 }", "m9 = { lower = 1.0 }"), "variables.m9: unknown design variable"),
        (('measure = "copper_loss"', 'measure = "comfort"'), "unknown effort measure 'comfort'"),
        (("m1 = { lower = 1.0 }", "m1 = { lower = 5.0 }"), "variables.m1: the start"),
        (("durations = [0.5]", "durations = [0.5]\nhip_height = 0.7"), "out of reach"),
        (('name = "swing-leg"', 'name = "hexapod"'), "study.name"),
        (('name = "swing-leg"', 'name = "urdf-leg"\nrobot = "g1-legs"'), "one foot"),
        (('fixed_sum = [["m1", "m2"]]', 'fixed_sum = [["m1", "l2"]]'), "'l2' is not one of"),
    ],
)
def test_bad_specs_exit_2_naming_the_key_and_write_nothing(tmp_path, capsys, edit, expect):
    spec = tmp_path / "spec.toml"
    spec.write_text(_GOOD.replace(*edit))
    out = tmp_path / "out"
    assert _design(spec, out) == 2
    assert expect in capsys.readouterr().err
    assert not out.exists()


def test_walk_spec_builds_the_walk_objective_and_names_bad_keys():
    # The shipped walking study: the G1's step length and COM height at 0.25 m/s, its
    # objective the walk's own WalkDesign (the end-to-end run is in test_walk_slow.py).
    spec = load_spec("walk_g1")
    objective = spec.objective()
    assert isinstance(objective, WalkDesign)
    assert (objective.steps, objective.swing, objective.com) == (6, "cubic", "preview")
    assert objective.measure == "copper_loss"
    assert float(objective.speed) == 0.25
    assert {k: float(v) for k, v in spec.params0.items()} == {
        "step_length": 0.2,
        "com_height": pytest.approx(0.66),
    }
    assert spec.units == {"step_length": "m", "com_height": "m"}
    good = {
        "study": {"name": "walk", "robot": "g1"},
        "variables": {"step_length": {"lower": 0.1}},
    }
    # Without a speed the step duration is a variable of its own.
    free = parse_spec({**good, "variables": {"step_duration": {"lower": 0.6}}})
    assert free.units["step_duration"] == "s" and float(free.params0["step_duration"]) == 0.8
    assert free.objective().speed is None
    paced = {"name": "walk", "robot": "g1", "speed": 0.25}
    for edit, expect in [
        ({"study": {"name": "walk", "robot": "h1"}}, "robot: expected one of talos, g1"),
        ({"study": {"name": "walk", "robot": "g1", "steps": 2}}, "at least 3"),
        ({"study": {"name": "walk", "robot": "g1", "swing": "s"}}, "swing: expected one of"),
        ({"study": {**paced, "speed": -1.0}}, "speed: a walking speed"),
        (
            {"study": paced, "variables": {"step_duration": {"lower": 0.6}}},
            "variables.step_duration: unknown design variable",
        ),
        ({"variables": {"knee": {}}}, "variables.knee: unknown design variable"),
        ({"objective": {"planner": "cubic"}}, "unknown key 'planner'"),
        ({"objective": {"measure": "peak_torque"}}, "minimises one of"),
    ]:
        with pytest.raises(SpecError, match=expect):
            parse_spec({**good, **edit})
