"""Soak: many distinct compiled programs in one long process, as a notebook session or a
long design study makes them.

It imports what the test suite imports (Pinocchio, MuJoCo, CasADi, example-robot-data),
then compiles gaitgeo's programs one after another: every model (the paper's chains,
the LIPM, each URDF preset, a motorised model, a Jacobi metric), every method,
`exp_map`, `effort`, `sweep`, a design objective and its gradient, `minimum_effort` at
several node counts, and each at several batch shapes, so that every program is new to
XLA. For each program it prints the running count, its compile-and-run time and the
process's resident memory; at the end, the RSS growth per program.

    python benchmarks/soak.py --programs 300 [--devices 2] [--cache DIR]

A crash here is a crash of a user's long session: run it under `gdb -batch -ex run -ex
"thread apply all bt" --args python benchmarks/soak.py` to get the native backtrace
(docs/DESIGN.md, "Dependability", has the one found this way and its fix).

Results: `benchmarks/results/soak.json`.
"""

import argparse
import ctypes
import gc
import itertools
import json
import os
import sys
import time
from pathlib import Path

import casadi  # noqa: F401  (loaded as in the tests: an independent check's native libs)
import jax
import mujoco  # noqa: F401
import pinocchio  # noqa: F401

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import gaitgeo  # noqa: E402
from gaitgeo import design, models, optimal  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from _rss import peak_rss_mib  # noqa: E402

RESULTS_PATH = Path(__file__).parent / "results" / "soak.json"
_COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"


class CompileCounter:
    """Counts XLA backend compilations (each one a distinct program) and their time,
    through `jax.monitoring`: a call that hits a cache compiles nothing."""

    def __init__(self):
        self.count, self.seconds = 0, 0.0
        jax.monitoring.register_event_duration_secs_listener(self._record)

    def _record(self, event, duration, **_):
        if event == _COMPILE_EVENT:
            self.count += 1
            self.seconds += duration


def rss_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _rss_after_trim() -> float:
    """The RSS once Python's garbage and the C allocator's free pages are returned
    (`malloc_trim(0)`, glibc): the memory the process still uses, not what it held."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        return float("nan")
    return rss_mib()


def _rows(model, batch, seed):
    """`batch` boundary pairs near the model's middle configuration."""
    rng = np.random.default_rng(seed)
    n = len(model.joint_names)
    if isinstance(model, models.LIPM2D):
        qa = np.column_stack([np.full(batch, 0.9), rng.uniform(1.2, 1.3, batch)])
        qb = np.column_stack([np.full(batch, 0.9), rng.uniform(1.8, 1.9, batch)])
        return qa, qb
    if isinstance(model, models.PlanarChain) or (
        isinstance(model, models.ActuatedModel) and n == 3
    ):
        base_a, base_b = models.SWING_LEG_STATE_0, models.SWING_LEG_STATE_1
    else:
        lo, hi = (np.asarray(x) for x in model.metric.limits)
        mid = np.where(np.isfinite(lo + hi), 0.5 * (lo + hi), 0.0)
        base_a, base_b = mid - 0.1, mid + 0.1
    qa = base_a + 0.02 * rng.normal(size=(batch, n))
    qb = base_b + 0.02 * rng.normal(size=(batch, n))
    return qa, qb


def chain_models():
    leg = models.swing_leg()
    return {
        "swing-leg": leg,
        "swing-leg-rods": models.swing_leg("rod"),
        "lipm": models.lipm2d(),
        "swing-leg-motors": models.with_motors(leg),
        "jacobi": gaitgeo.jacobi_metric(leg, 60.0),
    }


def urdf_models():
    return {name: models.robot_preset(name) for name in models.ROBOT_PRESETS}


def _states_model(model):
    """The model whose key states a metric's problems use (a Jacobi metric: its leg's)."""
    return models.swing_leg() if isinstance(model, gaitgeo.Metric) else model


def geodesic_programs(name, model, methods, batches):
    metric = gaitgeo.as_metric(model)
    for (mname, method), batch in itertools.product(methods.items(), batches):
        qa, qb = _rows(_states_model(model), batch, batch)

        def run(qa=qa, qb=qb, method=method):
            return gaitgeo.solve_batch(metric, qa, qb, method)

        yield f"solve_batch {name} {mname} batch={batch}", run


def exp_map_programs(name, model, node_counts):
    metric = gaitgeo.as_metric(model)
    qa, qb = _rows(_states_model(model), 1, 0)
    v0 = jnp.asarray(qb[0] - qa[0])
    for nodes in node_counts:
        yield (
            f"exp_map {name} nodes={nodes}",
            lambda nodes=nodes: gaitgeo.exp_map(metric, qa[0], v0, nodes=nodes, throw=False),
        )


def effort_programs(name, model, sample_counts):
    qa, qb = _rows(model, 1, 0)
    for samples in sample_counts:
        traj = gaitgeo.MinimumJerk(jnp.asarray(qa[0]), jnp.asarray(qb[0]), 0.6)
        yield (
            f"effort {name} samples={samples}",
            lambda traj=traj, samples=samples: gaitgeo.effort(model, traj, samples=samples),
        )


def sweep_programs(model, sizes):
    for size in sizes:
        qa, qb = _rows(model, size, size)
        yield (
            f"sweep swing-leg rows={size}",
            lambda qa=qa, qb=qb, size=size: gaitgeo.sweep(
                model, qa, qb, progress=False, chunk_size=size
            ),
        )


def design_programs(step_counts):
    study = design.SwingLegDesign(step_lengths=(0.1, 0.2), durations=(0.5,))
    for steps in step_counts:
        objective = design.gait_effort(
            study, timing="rest-to-rest", method=gaitgeo.Shooting(steps=steps)
        )
        params = {"l1": study.defaults["l1"], "m2": study.defaults["m2"]}
        yield f"gait_effort value {steps} steps", lambda o=objective, p=params: o(p)
        yield (
            f"gait_effort value_and_grad {steps} steps",
            lambda o=objective, p=params: o.value_and_grad(p),
        )


def minimum_effort_programs(node_counts):
    leg = models.swing_leg()
    qa, qb = models.SWING_LEG_STATE_0, models.SWING_LEG_STATE_1
    zero = jnp.zeros(3)
    for nodes in node_counts:
        yield (
            f"minimum_effort nodes={nodes}",
            lambda nodes=nodes: optimal.minimum_effort(
                leg, qa, qb, 0.6, va=zero, vb=zero, nodes=nodes
            ),
        )


def programs(quick: bool):
    """Every program, interleaved by family so that a crash anywhere shows early."""
    chains = chain_models()
    urdf = urdf_models()
    methods = {
        "default": gaitgeo.WarmStartShooting(),
        "shooting": gaitgeo.Shooting(),
        "shooting-16": gaitgeo.Shooting(steps=16),
        "energy": gaitgeo.EnergyMinimisation(),
    }
    batches = (1, 3, 8) if quick else (1, 2, 3, 4, 5, 6, 8, 10, 13, 16)
    families = []
    for name, model in chains.items():
        families.append(geodesic_programs(name, model, methods, batches))
        families.append(exp_map_programs(name, model, (9, 17, 33)))
        if not isinstance(model, gaitgeo.Metric):
            families.append(effort_programs(name, model, (101, 201, 401)))
    for name, model in urdf.items():
        families.append(geodesic_programs(name, model, {"shooting": methods["shooting"]}, (1, 4)))
        families.append(exp_map_programs(name, model, (17,)))
        families.append(effort_programs(name, model, (101,)))
    families.append(sweep_programs(chains["swing-leg"], (7, 11, 17)))
    families.append(design_programs((8, 12)))
    families.append(minimum_effort_programs((8, 10, 12, 16, 20, 24)))
    for group in itertools.zip_longest(*families):
        yield from (p for p in group if p is not None)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--programs", type=int, default=300)
    parser.add_argument("--devices", type=int, default=2)
    parser.add_argument("--quick", action="store_true", help="fewer batch shapes")
    parser.add_argument("--cache", default="", help="persistent compilation cache folder")
    parser.add_argument("--out", type=Path, default=RESULTS_PATH)
    args = parser.parse_args(argv)
    if args.cache:
        jax.config.update("jax_compilation_cache_dir", args.cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    gaitgeo.use_cpu_devices(args.devices)
    print(f"jax {jax.__version__}, devices {jax.devices()}, pid {os.getpid()}", flush=True)
    compiled = CompileCounter()
    rss0 = rss_mib()
    rows = []
    t_start = time.perf_counter()
    for label, fn in programs(args.quick):
        if compiled.count >= args.programs:
            break
        before, t0 = compiled.count, time.perf_counter()
        jax.block_until_ready(fn())
        dt = time.perf_counter() - t0
        rss = rss_mib()
        rows.append(
            {"call": label, "programs": compiled.count - before, "seconds": dt, "rss_mib": rss}
        )
        print(
            f"{compiled.count:4d} programs (+{compiled.count - before:2d}) {dt:7.2f} s  "
            f"rss {rss:7.0f} MiB  {label}",
            flush=True,
        )
    total = time.perf_counter() - t_start
    rss_held = rss_mib()
    rss_trimmed = _rss_after_trim()
    n = compiled.count
    first = next((r for r in rows if r["programs"] > 0), rows[0])
    growth = (rows[-1]["rss_mib"] - first["rss_mib"]) / max(1, n - first["programs"])
    summary = {
        "programs": n,
        "calls": len(rows),
        "compile_seconds": compiled.seconds,
        "seconds": total,
        "rss_start_mib": rss0,
        "rss_end_mib": rows[-1]["rss_mib"],
        "peak_rss_mib": peak_rss_mib(),
        # What the allocator keeps after the compiler freed it, against what is live:
        # the RSS after `gc.collect()` and glibc's `malloc_trim(0)`.
        "rss_after_trim_mib": rss_trimmed,
        "rss_growth_mib_per_program": growth,
        "jax": jax.__version__,
        "devices": args.devices,
        "rows": rows,
    }
    print(
        f"{n} programs compiled in {len(rows)} calls, {total:.0f} s ({compiled.seconds:.0f} s "
        f"in XLA's compiler); RSS {rss0:.0f} -> {rows[-1]['rss_mib']:.0f} MiB, {growth:.2f} MiB "
        f"per program after the first call; peak {summary['peak_rss_mib']:.0f} MiB; "
        f"{rss_held:.0f} -> {rss_trimmed:.0f} MiB after gc and malloc_trim"
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
