"""Design-study costs (issue 10): objective and gradient through the geodesic solves.

1. Steady time of one objective evaluation and of one value-and-gradient evaluation
   for 1, 16, 64 and 256 scenarios, and their ratio. The configuration is the one the
   issue measured by hand: the paper's swing leg with motors attached, mean copper
   loss of uniformly timed `Shooting()` geodesics (101 samples each), gradient with
   respect to the three link masses; the scenarios are a grid of step lengths
   0.1-0.3 m x durations 0.4-0.8 s. Median of 7 calls, each at new masses. One jitted
   program per entry point, on one CPU device (a `vmap` over the scenarios).
2. First calls (trace + compile + run) of the objective and of the value-and-gradient
   at 64 scenarios, each in a fresh process with the persistent compilation cache off.
3. Study (a) to convergence, `gaitgeo design swing_leg` in a fresh process with an
   empty cache: wall time including compilation, the tight re-solve and the report.

Results: `benchmarks/results/design_study.json`; `--quick` for a smoke run.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS_DIR = Path(__file__).parent / "results"
ROOT = Path(__file__).parent.parent

_FIRST_CALL = """
import os, time
t0 = time.perf_counter()
import jax
jax.config.update("jax_enable_x64", True)
if os.environ.get("BENCH_CACHE"):
    jax.config.update("jax_compilation_cache_dir", os.environ["BENCH_CACHE"])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
import jax.numpy as jnp, numpy as np
import gaitgeo
from gaitgeo import design
study = design.SwingLegDesign(np.linspace(0.1, 0.3, 8), np.linspace(0.4, 0.8, 8))
obj = design.gait_effort(study, measure="copper_loss", method=gaitgeo.Shooting())
p = {k: study.defaults[k] for k in ("m1", "m2", "m3")}
t1 = time.perf_counter()
out = obj(p) if "{what}" == "value" else obj.value_and_grad(p)
jax.block_until_ready(out)
print("FIRST", time.perf_counter() - t1, t1 - t0)
"""


def steady(sizes, repeats):
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    import gaitgeo
    from gaitgeo import design

    rows = []
    for b in sizes:
        k = int(round(np.sqrt(b)))
        assert k * k == b, "scenario counts must be squares (a grid)"
        study = design.SwingLegDesign(np.linspace(0.1, 0.3, k), np.linspace(0.4, 0.8, k))
        obj = design.gait_effort(study, measure="copper_loss", method=gaitgeo.Shooting())
        p0 = {m: study.defaults[m] for m in ("m1", "m2", "m3")}
        ev = obj.evaluate(p0)
        assert bool(jnp.all(ev.success)), "every scenario must solve"
        row = {"scenarios": b}
        for name, fn in (("value", obj), ("value_and_grad", obj.value_and_grad)):
            jax.block_until_ready(fn(p0))  # compile
            times = []
            for i in range(repeats):
                p = {m: v * (1 + 1e-3 * (i + 1)) for m, v in p0.items()}
                t = time.perf_counter()
                jax.block_until_ready(fn(p))
                times.append(time.perf_counter() - t)
            row[f"{name}_ms"] = 1e3 * float(np.median(times))
        row["ratio"] = row["value_and_grad_ms"] / row["value_ms"]
        rows.append(row)
        print(
            f"{b:4d} scenarios: value {row['value_ms']:8.1f} ms, value+grad "
            f"{row['value_and_grad_ms']:8.1f} ms, ratio {row['ratio']:.2f}",
            flush=True,
        )
    return rows


def first_call(what):
    """The first call in a fresh process: no persistent cache, then an empty one
    (filled by that run), then the same cache again (a later notebook session)."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        for label, env_cache in (("no_cache", ""), ("cold_cache", cache), ("warm_cache", cache)):
            env = {**os.environ, "BENCH_CACHE": env_cache}
            code = _FIRST_CALL.replace("{what}", what)
            text = subprocess.run(
                [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
            ).stdout
            line = next(x for x in text.splitlines() if x.startswith("FIRST"))
            call, imports = map(float, line.split()[1:])
            print(f"first {what} call, {label}: {call:.2f} s (imports {imports:.2f} s)", flush=True)
            out[label] = {"seconds": call, "import_seconds": imports}
    return out


def study_a():
    env = {**os.environ, "GAITGEO_CACHE_DIR": ""}
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "a")
        t = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "gaitgeo", "design", "swing_leg", "--out", out, "--no-progress"],
            capture_output=True,
            text=True,
            env=env,
            cwd=ROOT,
        )
        wall = time.perf_counter() - t
        best = json.loads(Path(out, "best.json").read_text())
        table = Path(out, "before_after.md").read_text()
    print(proc.stdout)
    print(f"study (a): {wall:.1f} s wall, exit {proc.returncode}", flush=True)
    return {
        "wall_seconds": wall,
        "exit": proc.returncode,
        "converged": best["converged"],
        "iterations": best["iterations"],
        "objective": best["objective"],
        "params": best["params"],
        "before_after_md": table,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64, 256])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--quick", action="store_true", help="sizes 1 16, no study")
    ap.add_argument("--out", default=str(RESULTS_DIR / "design_study.json"))
    args = ap.parse_args()
    if args.quick:
        args.sizes, args.repeats = [1, 16], 3
    results = {
        "machine": f"{os.cpu_count()} CPU cores, no GPU",
        "steady": steady(args.sizes, args.repeats),
        "first_value_64": first_call("value"),
        "first_value_and_grad_64": first_call("value_and_grad"),
    }
    if not args.quick:
        results["study_a"] = study_a()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
