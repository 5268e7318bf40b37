"""Batch sweeps: the Python API, the CLI's input errors, kill-and-resume, several devices."""

import csv
import os
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gaitgeo
from gaitgeo import _sweep, cli, optimal
from gaitgeo._io import tmp_suffix
from gaitgeo._trace import TRACES
from gaitgeo.models import SWING_LEG_STATE_0, SWING_LEG_STATE_1, get_model, swing_leg

LIPM = gaitgeo.models.lipm2d()
METHOD = gaitgeo.Shooting()


def lipm_pairs(n, seed=0):
    rng = np.random.default_rng(seed)
    qa = np.stack([rng.uniform(-0.5, 0.5, n), rng.uniform(0.7, 1.1, n)], axis=1)
    qb = np.stack([rng.uniform(-0.5, 0.5, n), rng.uniform(0.7, 1.1, n)], axis=1)
    return qa, qb


def chord(qa, qb):
    xa = np.stack([qa[:, 1] * np.sin(qa[:, 0]), qa[:, 1] * np.cos(qa[:, 0])], axis=1)
    xb = np.stack([qb[:, 1] * np.sin(qb[:, 0]), qb[:, 1] * np.cos(qb[:, 0])], axis=1)
    return np.linalg.norm(xb - xa, axis=1)


def test_sweep_rows_padding_failures_and_a_single_compilation(monkeypatch):
    qa, qb = lipm_pairs(11)
    qa[3, 1] = np.nan  # not a number
    qb[7, 1] = -0.5  # outside the model's domain h > 0
    traces = []
    original = _sweep.solve_geodesic

    def counting(*args, **kwargs):
        traces.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(_sweep, "solve_geodesic", counting)
    res = gaitgeo.sweep(LIPM, qa, qb, method=METHOD, chunk_size=4, progress=False, path_nodes=5)
    assert len(traces) == 1  # three chunks (the last one padded), one trace
    again = gaitgeo.sweep(LIPM, qa, qb, method=METHOD, chunk_size=4, progress=False, path_nodes=5)
    assert len(traces) == 1  # a second sweep reuses the compiled chunk program
    np.testing.assert_array_equal(again["result"], res["result"])
    assert len(res) == 11
    np.testing.assert_array_equal(res["row"], np.arange(11))
    np.testing.assert_array_equal(res["pair"], np.arange(11))
    ok = np.ones(11, bool)
    ok[[3, 7]] = False
    np.testing.assert_array_equal(res.success, ok)
    assert res["result_name"][3] == "nonfinite"
    assert res["result_name"][7] == "metric_not_positive_definite"
    assert res.counts() == {"successful": 9, "nonfinite": 1, "metric_not_positive_definite": 1}
    # Lengths are Cartesian chord lengths (the metric is flat), row by row.
    np.testing.assert_allclose(res["length"][ok], chord(qa, qb)[ok], rtol=1e-9)
    # Against direct solves of the same rows.
    direct = jax.jit(
        jax.vmap(lambda a, b: gaitgeo.solve_geodesic(LIPM, a, b, METHOD, throw=False))
    )(jnp.asarray(qa), jnp.asarray(qb))
    np.testing.assert_allclose(res["v0"][ok], np.asarray(direct.v0)[ok], atol=1e-11)
    np.testing.assert_array_equal(res["result"], np.asarray(direct.result._value))
    assert res["path"].shape == (11, 5, 2)
    np.testing.assert_allclose(res["path"][ok, 0], qa[ok], atol=1e-12)
    np.testing.assert_allclose(res["path"][ok, -1], qb[ok], atol=1e-8)


def test_least_effort_sweep_equals_the_batch_planner_row_by_row(tmp_path):
    leg = swing_leg()
    rng = np.random.default_rng(3)
    qa = SWING_LEG_STATE_0 + 0.05 * rng.normal(size=(5, 3))
    qb = SWING_LEG_STATE_1 + 0.05 * rng.normal(size=(5, 3))
    T = rng.uniform(0.4, 0.8, 5)
    kw = dict(planner="least-effort", nodes=12, chunk_size=2, progress=False)
    before = TRACES["sweep_chunk"]
    res = gaitgeo.sweep(leg, qa, qb, duration=T, path_nodes=4, checkpoint_dir=tmp_path, **kw)
    zero = np.zeros(3)
    ref = optimal.minimum_effort_batch(leg, qa, qb, T, va=zero, vb=zero, nodes=12)
    np.testing.assert_allclose(res["cost"], np.asarray(ref.cost), rtol=1e-12)
    np.testing.assert_array_equal(res["iterations"], np.asarray(ref.iterations))
    assert res.success.all() and res.counts() == {"successful": 5}
    np.testing.assert_array_equal(res["duration"], T)
    assert res["path"].shape == (5, 4, 3)
    np.testing.assert_allclose(res["path"][:, 0], qa, atol=1e-12)
    np.testing.assert_allclose(res["path"][:, -1], qb, atol=1e-12)
    # Other durations, and a resume of the finished sweep: the same compiled program.
    gaitgeo.sweep(leg, qa, qb, duration=0.5 * T + 0.2, path_nodes=4, **kw)
    again = gaitgeo.sweep(
        leg, qa, qb, duration=T, path_nodes=4, checkpoint_dir=tmp_path, resume=True, **kw
    )
    np.testing.assert_array_equal(again["cost"], res["cost"])
    assert TRACES["sweep_chunk"] - before == 1
    # A grid of models: pair-major rows, each row the solve of its own model.
    legs = [get_model("swing-leg", m3=m) for m in (3.0, 5.0)]
    grid = gaitgeo.sweep(leg, qa[:2], qb[:2], duration=0.6, params_grid=legs, **kw)
    np.testing.assert_array_equal(grid["param_set"], [0, 1, 0, 1])
    one = optimal.minimum_effort(legs[1], qa[1], qb[1], 0.6, va=zero, vb=zero, nodes=12)
    assert grid["cost"][3] == pytest.approx(float(one.cost), rel=1e-12)


def test_least_effort_sweep_refuses_what_it_cannot_plan():
    leg = swing_leg()
    qa, qb = SWING_LEG_STATE_0[None], SWING_LEG_STATE_1[None]
    kw = dict(planner="least-effort", progress=False)
    with pytest.raises(TypeError, match="robot model"):
        gaitgeo.sweep(leg.metric, qa, qb, duration=0.5, **kw)
    with pytest.raises(ValueError, match="needs a duration"):
        gaitgeo.sweep(leg, qa, qb, **kw)
    with pytest.raises(ValueError, match="pair 1 has -0.5"):
        gaitgeo.sweep(leg, np.repeat(qa, 2, 0), np.repeat(qb, 2, 0), duration=[0.5, -0.5], **kw)
    with pytest.raises(ValueError, match="geodesic planner's"):
        gaitgeo.sweep(leg, qa, qb, duration=0.5, method=gaitgeo.Shooting(), **kw)
    with pytest.raises(ValueError, match="planner='least-effort'"):
        gaitgeo.sweep(leg, qa, qb, duration=0.5, progress=False)
    with pytest.raises(ValueError, match="planner must be one of"):
        gaitgeo.sweep(leg, qa, qb, planner="fastest", progress=False)
    with pytest.raises(TypeError, match="list of PlanarChain"):
        gaitgeo.sweep(leg, qa, qb, duration=0.5, params_grid={"masses": np.ones((2, 3))}, **kw)


def test_cli_least_effort_sweep(tmp_path, capsys):
    rng = np.random.default_rng(4)
    qa = SWING_LEG_STATE_0 + 0.05 * rng.normal(size=(3, 3))
    qb = SWING_LEG_STATE_1 + 0.05 * rng.normal(size=(3, 3))
    src, out = tmp_path / "pairs.csv", tmp_path / "effort.csv"
    write_pairs_csv(src, qa, qb, joints=("hip", "knee", "ankle"))
    args = ["sweep", str(src), "--model", "swing-leg", "--out", str(out), "--no-progress"]
    effort = ["--planner", "least-effort", "--nodes", "12"]
    assert cli.main([*args, *effort, "--duration", "0.5"]) == 0
    with open(out) as f:
        rows = list(csv.DictReader(f))
    zero = np.zeros(3)
    ref = optimal.minimum_effort_batch(swing_leg(), qa, qb, 0.5, va=zero, vb=zero, nodes=12)
    np.testing.assert_allclose([float(r["cost"]) for r in rows], np.asarray(ref.cost), rtol=1e-12)
    assert [r["id"] for r in rows] == ["p0", "p1", "p2"]
    capsys.readouterr()
    cases = {
        (*effort,): "needs --duration SECONDS",
        (*effort, "--duration", "0.5", "--method", "shooting"): "the geodesic planner's",
        ("--duration", "0.5"): "--duration is for --planner least-effort",
    }
    for extra, message in cases.items():
        assert cli.main([*args, "--overwrite", *extra]) == 2
        assert message in capsys.readouterr().err, extra


def test_params_grid_crosses_pairs_with_parameter_sets():
    qa, qb = lipm_pairs(5, seed=1)
    masses = [1.0, 4.0]
    res = gaitgeo.sweep(
        LIPM,
        qa,
        qb,
        method=METHOD,
        params_grid=[gaitgeo.models.lipm2d(m) for m in masses],
        chunk_size=4,
        progress=False,
    )
    assert len(res) == 10
    np.testing.assert_array_equal(res["pair"], np.repeat(np.arange(5), 2))
    np.testing.assert_array_equal(res["param_set"], np.tile([0, 1], 5))
    # Length scales with √m: mass 4 doubles it.
    np.testing.assert_allclose(res["length"][1::2], 2 * res["length"][0::2], rtol=1e-9)
    np.testing.assert_allclose(res["length"][0::2], chord(qa, qb), rtol=1e-9)
    # The same grid as a params pytree with a leading axis.
    res2 = gaitgeo.sweep(
        LIPM,
        qa,
        qb,
        method=METHOD,
        params_grid={"mass": jnp.asarray(masses)},
        chunk_size=4,
        progress=False,
    )
    np.testing.assert_array_equal(res2["length"], res["length"])
    with pytest.raises(ValueError, match="same leading axis"):
        gaitgeo.sweep(LIPM, qa, qb, params_grid={"mass": jnp.ones(())}, progress=False)
    with pytest.raises(ValueError, match=r"\(rows, n\)"):
        gaitgeo.sweep(LIPM, qa, qb[:3], progress=False)


def test_checkpoint_resume_recomputes_only_missing_chunks(tmp_path, monkeypatch):
    qa, qb = lipm_pairs(11, seed=2)
    ckpt = str(tmp_path / "parts")
    kw = dict(method=METHOD, chunk_size=4, progress=False, checkpoint_dir=ckpt)
    first = gaitgeo.sweep(LIPM, qa, qb, **kw)
    parts = sorted(f for f in os.listdir(ckpt) if f.startswith("part-"))
    assert parts == ["part-00000000.npz", "part-00000001.npz", "part-00000002.npz"]
    os.remove(os.path.join(ckpt, parts[1]))
    # Leftovers of killed writers on this host are removed; writes in flight are not.
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    ).stdout.strip()
    host = __import__("socket").gethostname()
    stale = os.path.join(ckpt, f"part-00000001.npz.tmp-{host}-{dead}.npz")
    live = os.path.join(ckpt, f"part-00000009.npz{tmp_suffix()}.npz")
    for f in (stale, live):
        open(f, "w").close()
    written = []
    original = _sweep._atomic_savez
    monkeypatch.setattr(
        _sweep, "_atomic_savez", lambda p, *a, **k: (written.append(p), original(p, *a, **k))
    )
    again = gaitgeo.sweep(LIPM, qa, qb, resume=True, **kw)
    assert [os.path.basename(p) for p in written] == [parts[1]]
    assert not os.path.exists(stale) and os.path.exists(live)
    os.remove(live)
    for key in first.columns:
        np.testing.assert_array_equal(again[key], first[key])
    with pytest.raises(_sweep.SweepCheckpointError, match="resume"):
        gaitgeo.sweep(LIPM, qa, qb, **kw)
    with pytest.raises(_sweep.SweepCheckpointError, match="other inputs"):
        gaitgeo.sweep(LIPM, qa + 0.01, qb, resume=True, **kw)


def test_result_exports(tmp_path):
    qa, qb = lipm_pairs(3, seed=3)
    res = gaitgeo.sweep(LIPM, qa, qb, method=METHOD, chunk_size=4, progress=False)
    res.to_csv(str(tmp_path / "r.csv"))
    with open(tmp_path / "r.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 and rows[0]["result_name"] == "successful"
    assert float(rows[2]["length"]) == res["length"][2]  # full precision
    assert float(rows[1]["v0_h"]) == res["v0"][1, 1]
    res.to_npz(str(tmp_path / "r.npz"))
    with np.load(tmp_path / "r.npz") as z:
        np.testing.assert_array_equal(z["v0"], res["v0"])
        assert list(z["joint_names"]) == ["theta", "h"]
    pd = pytest.importorskip("pandas")
    assert isinstance(res.to_pandas(), pd.DataFrame)


# -- the command line -----------------------------------------------------------------


def write_pairs_csv(path, qa, qb, joints=("theta", "h"), ids=True):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            (["id"] if ids else []) + [f"start_{j}" for j in joints] + [f"end_{j}" for j in joints]
        )
        for i, (a, b) in enumerate(zip(qa, qb)):
            w.writerow(([f"p{i}"] if ids else []) + [repr(float(x)) for x in (*a, *b)])


BAD_INPUTS = {
    "missing column": (
        "id,start_theta,end_theta,end_h\nx,0.1,0.2,0.9\n",
        "missing column(s) start_h",
    ),
    "misnamed column": (
        "start_theta,start_hh,end_theta,end_h\n0.1,0.9,0.2,0.9\n",
        "start_hh name no joint of model 'lipm', which has 2 joints (theta, h)",
    ),
    "wrong joint count": (
        "start_hip,start_knee,start_ankle,end_hip,end_knee,end_ankle\n0,1,0,0,1,0\n",
        "name no joint of model 'lipm'",
    ),
    "not a number": (
        "start_theta,start_h,end_theta,end_h\n0.1,0.9,0.2,0.9\n0.1,abc,0.2,0.9\n",
        "line 3, column start_h: 'abc' is not a number",
    ),
    "empty cell": (
        "start_theta,start_h,end_theta,end_h\n0.1,0.9,,0.9\n",
        "line 2, column end_theta: '' is not a number",
    ),
    "not finite": (
        "start_theta,start_h,end_theta,end_h\n0.1,inf,0.2,0.9\n",
        "line 2, column start_h: 'inf' is not a finite number",
    ),
    "ragged row": (
        "start_theta,start_h,end_theta,end_h\n0.1,0.9,0.2\n",
        "line 2: 3 fields, but the header has 4",
    ),
    "empty file": ("", "the file is empty"),
    "header only": ("start_theta,start_h,end_theta,end_h\n", "no data rows"),
}


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_cli_bad_input_exits_2_naming_file_row_and_column(case, tmp_path, capsys):
    text, message = BAD_INPUTS[case]
    src = tmp_path / "pairs.csv"
    src.write_text(text)
    out = tmp_path / "out.csv"
    assert cli.main(["sweep", str(src), "--model", "lipm", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(src) in err, err
    assert not out.exists() and not os.path.exists(str(out) + ".parts")


def test_cli_bad_options_exit_2(tmp_path, capsys):
    qa, qb = lipm_pairs(2)
    src = tmp_path / "pairs.csv"
    write_pairs_csv(src, qa, qb)
    out = tmp_path / "out.csv"
    cases = {
        ("--model", "walker"): "Unknown model 'walker'. Valid models: lipm, swing-leg",
        ("--model", "lipm", "--param", "masss=2"): "Valid parameters: mass (kg)",
        ("--model", "lipm", "--param", "mass=x"): "--param mass: 'x' is not a number",
        ("--model", "lipm", "--chunk-size", "0"): "--chunk-size must be positive",
    }
    for extra, message in cases.items():
        assert cli.main(["sweep", str(src), "--out", str(out), *extra]) == 2
        assert message in capsys.readouterr().err, extra
    assert (
        cli.main(["sweep", str(tmp_path / "nope.csv"), "--model", "lipm", "--out", str(out)]) == 2
    )
    assert "no such file" in capsys.readouterr().err
    assert cli.main(["sweep", str(src), "--model", "lipm", "--out", str(tmp_path / "o.txt")]) == 2
    assert ".csv, .npz, .parquet" in capsys.readouterr().err
    npz = tmp_path / "pairs.npz"
    np.savez(npz, qa=np.zeros((4, 3)), qb=np.zeros((4, 3)))
    assert cli.main(["sweep", str(npz), "--model", "lipm", "--out", str(out)]) == 2
    assert "array qa has shape (4, 3), but model 'lipm' has 2 joints" in capsys.readouterr().err
    out.write_text("finished,output\n")
    assert cli.main(["sweep", str(src), "--model", "lipm", "--out", str(out)]) == 2
    assert "already exists; pass --overwrite" in capsys.readouterr().err
    assert out.read_text() == "finished,output\n"  # untouched


def test_cli_sweep_with_grid_carries_identifiers(tmp_path, capsys):
    qa, qb = lipm_pairs(3, seed=4)
    src = tmp_path / "pairs.csv"
    write_pairs_csv(src, qa, qb)
    out = tmp_path / "out.npz"
    argv = ["sweep", str(src), "--model", "lipm", "--out", str(out), "--method", "shooting"]
    assert cli.main(argv + ["--param", "mass=1,4", "--chunk-size", "4", "--no-progress"]) == 0
    with np.load(out) as z:
        assert list(z["id"]) == ["p0", "p0", "p1", "p1", "p2", "p2"]
        np.testing.assert_array_equal(z["param_mass"], [1, 4, 1, 4, 1, 4])
        np.testing.assert_allclose(z["length"][0::2], chord(qa, qb), rtol=1e-9)
        np.testing.assert_array_equal(z["start_h"][::2], qa[:, 1])
    assert "successful" in capsys.readouterr().out
    assert not os.path.exists(str(out) + ".parts")  # cleaned up once complete
    pq = pytest.importorskip("pyarrow.parquet")
    pout = tmp_path / "out.parquet"
    argv = ["sweep", str(src), "--model", "lipm", "--out", str(pout), "--method", "shooting"]
    assert cli.main(argv + ["--param", "mass=1,4", "--chunk-size", "4", "--no-progress"]) == 0
    table = pq.read_table(pout).to_pydict()
    with np.load(out) as z:
        np.testing.assert_array_equal(table["length"], z["length"])
        assert table["id"] == list(z["id"])


def reference_sweep(tmp_path, rows, seed, chunk):
    """A pairs CSV, the CLI options for it, and the output of an uninterrupted run."""
    qa, qb = lipm_pairs(rows, seed=seed)
    src = tmp_path / "pairs.csv"
    write_pairs_csv(src, qa, qb)
    args = ["--model", "lipm", "--method", "shooting", "--chunk-size", str(chunk), "--no-progress"]
    ref = tmp_path / "ref.csv"
    assert cli.main(["sweep", str(src), "--out", str(ref), *args]) == 0
    return src, args, ref


def test_cli_shards_write_their_parts_and_resume_assembles(tmp_path, capsys):
    src, args, ref = reference_sweep(tmp_path, rows=20, seed=7, chunk=4)
    out = tmp_path / "out.csv"
    parts = str(out) + ".parts"
    assert cli.main(["sweep", str(src), "--out", str(out), "--shard", "1/2", *args]) == 0
    assert sorted(os.listdir(parts))[:2] == ["manifest.json", "part-00000001.npz"]
    assert _sweep.count_parts(parts) == 2 and not out.exists()  # chunks 1 and 3 of 5
    assert "--resume" in capsys.readouterr().err
    assert cli.main(["sweep", str(src), "--out", str(out), "--shard", "0/2", *args]) == 0
    assert _sweep.count_parts(parts) == 5 and not out.exists()
    assert cli.main(["sweep", str(src), "--out", str(out), "--resume", *args]) == 0
    assert out.read_bytes() == ref.read_bytes()
    assert cli.main(["sweep", str(src), "--out", str(out), "--shard", "2/2", *args]) == 2
    assert "0 <= I < N" in capsys.readouterr().err


def test_cli_two_jax_processes_with_distributed_initialize(tmp_path):
    """Two real JAX processes (jax.distributed, localhost coordinator) split the chunks."""
    import socket

    src, args, ref = reference_sweep(tmp_path, rows=12, seed=8, chunk=4)
    with socket.socket() as s:
        s.bind(("localhost", 0))
        port = s.getsockname()[1]
    out = tmp_path / "out.csv"
    dist = ["--distributed", "--coordinator", f"localhost:{port}", "--num-processes", "2"]
    procs = [
        _run_cli(["sweep", str(src), "--out", str(out), *args, *dist, "--process-id", str(i)])
        for i in (0, 1)
    ]
    for proc in procs:
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        assert "this process computed" in err
    assert _sweep.count_parts(str(out) + ".parts") == 3
    assert cli.main(["sweep", str(src), "--out", str(out), "--resume", *args]) == 0
    assert out.read_bytes() == ref.read_bytes()


def _cli_env(**extra):
    """The environment of a command-line subprocess: the test run's compilation cache as
    the command line's own, so that the processes of one test compile their programs
    once (see conftest.py)."""
    return {**os.environ, "GAITGEO_CACHE_DIR": os.environ["GAITGEO_TEST_RUN_CACHE"], **extra}


# `python -m gaitgeo`, with Ctrl-C (SIGINT) raising KeyboardInterrupt even where this
# test run was started with SIGINT ignored (a background job of a non-interactive
# shell: Python then leaves it ignored, and the sweep would run to its end).
_INTERRUPTIBLE = (
    "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "from gaitgeo.cli.main import main; sys.exit(main())"
)


def _run_cli(args, env=None, **kw):
    return subprocess.Popen(
        [sys.executable, "-c", _INTERRUPTIBLE, *args],
        env=_cli_env(**(env or {})),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _wait_for_parts(parts_dir, count, proc, timeout=120):
    start = time.time()
    while time.time() - start < timeout:
        if _sweep.count_parts(parts_dir) >= count:
            return
        if proc.poll() is not None:
            raise AssertionError(f"sweep ended before it could be killed: {proc.stderr.read()}")
        time.sleep(0.02)
    raise AssertionError("no parts appeared")


def test_cli_killed_sweep_resumes_to_identical_output(tmp_path):
    src, args, ref = reference_sweep(tmp_path, rows=3000, seed=5, chunk=8)
    out = tmp_path / "out.csv"
    parts = str(out) + ".parts"
    # 1. Ctrl-C: the sweep stops cleanly and says how to continue.
    proc = _run_cli(["sweep", str(src), "--out", str(out), *args])
    _wait_for_parts(parts, 3, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err and not out.exists()
    n_after_sigint = _sweep.count_parts(parts)
    # 2. Without --resume, an interrupted sweep is not silently restarted.
    proc = _run_cli(["sweep", str(src), "--out", str(out), *args])
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "--resume" in err
    # 3. SIGKILL in the middle of the resumed run: no chance to clean up.
    proc = _run_cli(["sweep", str(src), "--out", str(out), "--resume", *args])
    _wait_for_parts(parts, n_after_sigint + 3, proc)
    proc.kill()
    proc.wait(timeout=60)
    assert not out.exists()
    n_after_kill = _sweep.count_parts(parts)
    assert n_after_kill < 375  # 3000 rows / 8: the sweep really was interrupted
    # 4. Resume to the end: only the missing chunks are computed.
    proc = _run_cli(["sweep", str(src), "--out", str(out), "--resume", *args])
    stdout, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert out.read_bytes() == ref.read_bytes()
    assert not os.path.exists(parts)


def test_cli_sweep_on_four_devices_equals_single_device(tmp_path):
    qa, qb = lipm_pairs(50, seed=6)
    qa[10, 1] = -1.0  # a failing row travels with the others
    src = tmp_path / "pairs.npz"
    np.savez(src, qa=qa, qb=qb, tag=np.arange(50))
    args = ["--model", "lipm", "--method", "shooting", "--no-progress"]
    one = tmp_path / "one.npz"
    assert cli.main(["sweep", str(src), "--out", str(one), "--chunk-size", "16", *args]) == 0
    four = tmp_path / "four.npz"
    code = (
        "import jax, sys; from gaitgeo import cli; "
        "assert len(jax.devices()) == 4, jax.devices(); sys.exit(cli.main(sys.argv[1:]))"
    )
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            code,
            "sweep",
            str(src),
            "--out",
            str(four),
            "--chunk-size",
            "16",
            *args,
        ],
        env=_cli_env(XLA_FLAGS="--xla_force_host_platform_device_count=4"),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "4 device(s)" in proc.stderr
    with np.load(one) as a, np.load(four) as b:
        assert a.files == b.files
        for k in a.files:
            if a[k].dtype.kind == "f":
                np.testing.assert_allclose(b[k], a[k], rtol=0, atol=1e-12, err_msg=k)
            else:
                np.testing.assert_array_equal(b[k], a[k], err_msg=k)
        assert a["result_name"][10] == "metric_not_positive_definite"
        np.testing.assert_array_equal(a["tag"], np.arange(50))
