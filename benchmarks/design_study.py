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
4. Study (c), the Unitree G1 leg's gear ratios (`gaitgeo design g1_gears`, issue 20),
   the same way; its output folder is kept in `benchmarks/results/design_g1/`, and
   its optimum re-checked in this process: the projected gradient and
   finite-difference probes of every variable within its bounds.

Results: `benchmarks/results/design_study.json`; `--quick` for a smoke run without the
studies, `--g1-only` for study (c) alone (the other rows of the file are kept).
"""

import argparse
import json
import os
import resource
import shutil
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


def floor_per_s() -> float:
    """The 3-link floor (`_floor.three_link_floor`), in this process."""
    import jax

    jax.config.update("jax_enable_x64", True)
    sys.path.insert(0, str(Path(__file__).parent))
    from _floor import three_link_floor

    return three_link_floor()


def run_study(spec_name: str, keep: Path | None = None, cache: str = "") -> dict:
    """`gaitgeo design SPEC` in a fresh process, with the persistent compilation cache
    in `cache` (default: off): its wall time (compilation, the steps, the tight
    re-solve and the report), its peak RSS and its result; the output folder is copied
    to `keep` if given."""
    env = {**os.environ, "GAITGEO_CACHE_DIR": cache}
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "out")
        t = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "gaitgeo", "design", spec_name, "--out", out, "--no-progress"],
            capture_output=True,
            text=True,
            env=env,
            cwd=ROOT,
        )
        wall = time.perf_counter() - t
        rss_mib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        if proc.returncode != 0:
            print(proc.stdout, proc.stderr)
            raise SystemExit(f"gaitgeo design {spec_name} failed (exit {proc.returncode})")
        best = json.loads(Path(out, "best.json").read_text())
        table = Path(out, "before_after.md").read_text()
        if keep is not None:
            shutil.rmtree(keep, ignore_errors=True)
            shutil.copytree(out, keep, ignore=shutil.ignore_patterns("checkpoint.npz"))
    print(proc.stdout)
    print(f"study {spec_name}: {wall:.1f} s wall, exit {proc.returncode}", flush=True)
    return {
        "wall_seconds": wall,
        "peak_rss_mib_children": rss_mib,
        "exit": proc.returncode,
        "converged": best["converged"],
        "iterations": best["iterations"],
        "objective": best["objective"],
        "params": best["params"],
        "before_after_md": table,
    }


def probe_optimum(spec_name: str, params: dict, rel: float = 1e-3) -> dict:
    """The optimum re-checked in this process: the projected gradient of the study's
    own objective, and finite-difference probes `x (1 ± rel)` of every variable that
    stay within its bounds (a constrained stationary point: none descends)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    from gaitgeo.design import load_spec

    spec = load_spec(spec_name)
    objective = spec.objective()
    x = {k: jnp.asarray(v) for k, v in params.items()}
    best, grad = objective.value_and_grad(x)
    best = float(best)
    rows = []
    for k, v in x.items():
        lo, hi = spec.lower.get(k, -np.inf), spec.upper.get(k, np.inf)
        g = float(grad[k])
        v = float(v)
        active = "lower" if v <= lo else "upper" if v >= hi else None
        # the projected gradient's component, relative (variables scaled by their start)
        pg = 0.0 if (active == "lower" and g > 0) or (active == "upper" and g < 0) else g
        pg *= float(spec.params0[k]) / abs(best)
        probes = []
        for sign in (1, -1):
            y = v * (1 + sign * rel)
            if lo <= y <= hi:
                fy = float(objective.value_and_grad({**x, k: jnp.asarray(y)})[0])
                probes.append((fy - best) / abs(best))
        rows.append(
            {
                "variable": k,
                "value": v,
                "active": active,
                "gradient": g,
                "projected_gradient_scaled": pg,
                "probe_increase_rel": probes,
            }
        )
        print(
            f"  {k}: {v:.4g} ({active or 'free'}), projected gradient {pg:.2e}, "
            f"probes {[f'{p:+.2e}' for p in probes]}",
            flush=True,
        )
    return {
        "objective": best,
        "variables": rows,
        "no_probe_descends": all(p >= 0 for r in rows for p in r["probe_increase_rel"]),
        "max_projected_gradient": max(abs(r["projected_gradient_scaled"]) for r in rows),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64, 256])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--quick", action="store_true", help="sizes 1 16, no study")
    ap.add_argument(
        "--g1-only",
        action="store_true",
        help="only study (c), the G1 leg's gear ratios (`gaitgeo design g1_gears`)",
    )
    ap.add_argument("--out", default=str(RESULTS_DIR / "design_study.json"))
    args = ap.parse_args()
    if args.quick:
        args.sizes, args.repeats = [1, 16], 3
    out = Path(args.out)
    results = json.loads(out.read_text()) if args.g1_only and out.exists() else {}
    results["machine"] = f"{os.cpu_count()} CPU cores, no GPU"
    results["floor_per_s"] = floor_per_s()
    print(
        f"3-link floor (one batched 8-step integration, batch 4096): "
        f"{results['floor_per_s']:.0f}/s",
        flush=True,
    )
    if not args.g1_only:
        results["steady"] = steady(args.sizes, args.repeats)
        results["first_value_64"] = first_call("value")
        results["first_value_and_grad_64"] = first_call("value_and_grad")
    if not args.quick and not args.g1_only:
        results["study_a"] = run_study("swing_leg")
    if not args.quick:
        with tempfile.TemporaryDirectory() as cache:
            g1 = run_study("g1_gears", keep=RESULTS_DIR / "design_g1", cache=cache)
            # The same study again: its programs from the persistent cache.
            g1["warm_cache_wall_seconds"] = run_study("g1_gears", cache=cache)["wall_seconds"]
        print(f"study g1_gears with a warm cache: {g1['warm_cache_wall_seconds']:.1f} s")
        g1["check"] = probe_optimum("g1_gears", g1["params"])
        results["study_c_g1"] = g1
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
