"""Dependability in a long process: the two-device LAPACK hang stays fixed,
`use_cpu_devices` says when it is called too late, a process interrupted while it
compiles ahead exits cleanly, and the memory-mapping guard keeps a process that
compiles program after program below the kernel's limit."""

import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

import gaitgeo
from gaitgeo import _resources

HERE = Path(__file__).parent


def test_lapack_in_a_loop_on_two_cpu_devices_does_not_hang():
    # Before each fix this stopped with every thread idle (jaxlib 0.10: every intra-op
    # pool worker blocked in ParallelBatchMap, see the script); the timeout turns a hang
    # into a failure. 64 rows: large enough for LAPACK to split its batch into chunks.
    try:
        out = subprocess.run(
            [sys.executable, str(HERE / "two_device_lapack.py"), "64", "16"],
            capture_output=True,
            text=True,
            timeout=420,
        )
    except subprocess.TimeoutExpired as e:
        pytest.fail(f"the sharded minimum-effort solve hung (no result in {e.timeout} s)")
    assert out.returncode == 0, out.stderr[-3000:]
    assert "devices 2: solved 64 of 64" in out.stdout, out.stdout + out.stderr[-3000:]
    assert "batch planner: solved 64 of 64, the vmapped costs: True" in out.stdout, out.stdout


def test_an_interrupted_process_exits_cleanly_while_compiling_ahead():
    # The thread finishes the program it compiles (a daemon thread would be torn down
    # inside XLA's compiler: none finished) and starts none of the others.
    out = subprocess.run(
        [sys.executable, str(HERE / "compile_ahead_exit.py")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 1 and out.stderr.rstrip().endswith("KeyboardInterrupt"), out.stderr
    compiled = int(out.stdout.split("compiled ")[1].split(" of")[0])
    assert 1 <= compiled < 4, out.stdout


def test_use_cpu_devices_after_the_client_exists():
    jax.numpy.zeros(1).block_until_ready()  # the CPU client exists now
    have = jax.local_device_count("cpu")
    assert gaitgeo.use_cpu_devices(have) == have  # as asked already: nothing to do
    before = os.environ.get("NPROC")
    with pytest.raises(RuntimeError, match="before JAX creates its CPU client"):
        gaitgeo.use_cpu_devices(have + 1)
    assert os.environ.get("NPROC") == before  # a refused call changes nothing
    with pytest.raises(ValueError, match="positive device count"):
        gaitgeo.use_cpu_devices(-1)


def test_use_cpu_devices_gives_openblas_one_thread_per_call_unless_told():
    # Two devices each running OpenBLAS's own threads oversubscribed the cores (64
    # nodes: 0.62x one device's speed); the variable is read when scipy's OpenBLAS loads.
    code = (
        "import os, sys, gaitgeo; gaitgeo.use_cpu_devices(2); "
        "import jax.numpy as jnp; jnp.linalg.cholesky(jnp.eye(2)).block_until_ready(); "
        "print(os.environ['OPENBLAS_NUM_THREADS'], 'scipy.linalg' in sys.modules)"
    )
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert run.stdout.split() == ["1", "True"], run.stderr  # set, then OpenBLAS loaded
    env["OPENBLAS_NUM_THREADS"] = "3"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert run.stdout.split() == ["3", "True"], run.stderr  # the user's choice kept


def test_mapping_guard_frees_compiled_programs_before_the_limit():
    # The guard's threshold set to 1.5% of vm.max_map_count (~1,000 mappings of the
    # default 65,530): 8 programs of ~60 kernels (~180 mappings each) would pass it
    # several times over without the guard.
    env = {**os.environ, "GAITGEO_MAP_FRACTION": "0.015"}
    out = subprocess.run(
        [sys.executable, str(HERE / "many_programs.py"), "8"],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    rows = [line.split() for line in out.stdout.splitlines()]
    assert len(rows) == 8
    limit = int(Path("/proc/sys/vm/max_map_count").read_text())
    mappings = np.array([int(r[1]) for r in rows])
    per_program = np.max(np.diff(mappings))
    assert per_program > 100
    assert int(rows[-1][2]) >= 2  # freed more than once
    # Never more than one program past the threshold (it is checked after each compile).
    assert mappings.max() <= int(0.015 * limit) + per_program
    # Every program still computes its own value, before and after the caches are freed.
    assert [float(r[3]) for r in rows] == [16.0 * (3 + k) for k in range(8)]
    assert "vm.max_map_count" in out.stderr  # the warning says what happened


def test_mapping_guard_checks_every_compilation_after_freeing_near_the_threshold(
    monkeypatch,
):
    # The CI failure this keeps fixed: after a free the guard forgot that the process was
    # still past half its threshold, and the next compilations within its one-second
    # interval went unchecked, so two programs passed the threshold. Counted here with a
    # stand-in count and an interval no run of compilations outlasts.
    counts = iter([600, 1100, 530, 810, 1090, 530])
    monkeypatch.setattr(_resources, "mapping_count", lambda: next(counts))
    monkeypatch.setattr(_resources.jax, "clear_caches", lambda: None)
    guard = _resources.MappingGuard(fraction=0.01, interval=1e9)
    guard.limit = 100_000  # threshold 1,000 mappings; half of it 500
    event = _resources._COMPILE_EVENT
    guard(event, 0.1)  # 600: past half the threshold, so the next one is checked too
    with pytest.warns(RuntimeWarning, match="vm.max_map_count"):
        guard(event, 0.1)  # 1,100: freed, recounted (530), still near
    assert guard.freed == 1
    guard(event, 0.1)  # 810
    guard(event, 0.1)  # 1,090: freed again, within the same interval
    assert guard.freed == 2
    guard("/jax/some/other/event", 0.1)  # other events are not compilations
    assert guard.freed == 2
