"""Scaling of `gaitgeo.sweep`: rows/s and peak memory from 10³ to 10⁶ swing-leg BVPs.

Run with `python benchmarks/sweep_scaling.py` (`--sizes` to choose). Every size runs in
a fresh subprocess so its peak RSS (VmHWM) is its own. In each subprocess:

1. the in-memory batch throughput: `gaitgeo.solve_batch` over `--chunk-size` rows,
   steady state (best of 3), on the same devices as the sweep (one CPU device per
   core: the subprocess calls `gaitgeo.use_cpu_devices()`, as the command line does);
2. a warm-up sweep of one chunk (compiles the chunk program);
3. the timed sweep of N rows, streamed in chunks, every chunk written as a part file
   to a checkpoint folder (the path `gaitgeo sweep` takes), no paths.

Problems: the paper's swing-leg states 0 and 1 with every joint perturbed by
N(0, 0.05 rad), the paper's metric (Eq. 9, closed form), method `Shooting`, float64,
the same as `bvp_throughput.py`. Results: `benchmarks/results/sweep_scaling.json`.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _rss import peak_rss_mib  # this folder is on sys.path

RESULTS_DIR = Path(__file__).parent / "results"


def child(n: int, chunk: int) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    import gaitgeo

    gaitgeo.use_cpu_devices()  # every core, as the CLI

    metric = gaitgeo.models.paper_swing_leg_metric()
    method = gaitgeo.Shooting()
    rng = np.random.default_rng(0)
    qa = gaitgeo.models.SWING_LEG_STATE_0 + 0.05 * rng.normal(size=(n, 3))
    qb = gaitgeo.models.SWING_LEG_STATE_1 + 0.05 * rng.normal(size=(n, 3))

    def solve(a, b):  # the in-memory batch, over the same devices as the sweep
        return gaitgeo.solve_batch(metric, a, b, method)

    m = min(chunk, n)
    a, b = jnp.asarray(qa[:m]), jnp.asarray(qb[:m])
    jax.block_until_ready(solve(a, b))
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        jax.block_until_ready(solve(a, b))
        best = min(best, time.perf_counter() - t0)
    in_memory = m / best

    kw = dict(method=method, chunk_size=chunk, progress=False)
    t0 = time.perf_counter()
    gaitgeo.sweep(metric, qa[:m], qb[:m], **kw)
    warmup = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = gaitgeo.sweep(metric, qa, qb, checkpoint_dir=os.path.join(tmp, "parts"), **kw)
        wall = time.perf_counter() - t0
    return {
        "rows": n,
        "chunk_size": chunk,
        "in_memory_rows_per_s": in_memory,
        "warmup_s": warmup,
        "sweep_s": wall,
        "sweep_rows_per_s": n / wall,
        "ratio_to_in_memory": (n / wall) / in_memory,
        "success_rate": float(np.mean(res.success)),
        "peak_rss_mib": peak_rss_mib(),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10_000, 100_000, 1_000_000])
    parser.add_argument("--chunk-size", type=int, default=4096)
    parser.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        print(json.dumps(child(args.child, args.chunk_size)))
        return
    rows = []
    for n in args.sizes:
        out = subprocess.run(
            [sys.executable, __file__, "--child", str(n), "--chunk-size", str(args.chunk_size)],
            capture_output=True,
            text=True,
            check=True,
        )
        row = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append(row)
        print(
            f"{n:>9} rows: sweep {row['sweep_rows_per_s']:8.0f} rows/s, in-memory batch "
            f"{row['in_memory_rows_per_s']:8.0f} rows/s (ratio {row['ratio_to_in_memory']:.3f}), "
            f"success {row['success_rate']:.4f}, peak RSS {row['peak_rss_mib']:.0f} MiB, "
            f"sweep {row['sweep_s']:.1f} s",
            flush=True,
        )
    RESULTS_DIR.mkdir(exist_ok=True)
    meta = {
        "machine": platform.platform(),
        "processor": platform.processor(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
    }
    with open(RESULTS_DIR / "sweep_scaling.json", "w") as f:
        json.dump({"meta": meta, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
