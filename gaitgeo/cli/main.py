"""The `gaitgeo` command line: `demo`, `paper`, `plan`, `sweep`, `design` and `walk`, one
module each (`paper.py` holds `demo` and `paper`); `main` owns the process."""

import argparse
import os
import sys

import jax

from .._sharding import use_cpu_devices
from . import design, paper, plan, sweep, walk
from .common import UsageError

EXAMPLES = """\
examples:
  gaitgeo paper --out paper-out --duration 0.5
  gaitgeo plan swing-leg --start -0.50,1.03,-0.49 --end -0.80,1.24,-0.41 --out geo.csv
  gaitgeo plan talos-left-leg --start-pose 0,0.085,-0.95,0,0,0 --end-pose 0.2,0.085,-0.9,0,0,0
  gaitgeo sweep pairs.csv --model swing-leg --out results.npz --param m3=3.5
  gaitgeo design swing_leg --out design-leg
  gaitgeo walk talos --steps 6 --step-length 0.2 --step-duration 0.8 --out walk/
"""


def _configure_process():
    """The command line owns its process, so it sets what a library must not: float64,
    one CPU device per core (XLA's CPU backend runs a vmapped batch on one core; the
    sweep and `plan` shard rows over the devices), and a persistent compilation cache
    under the user's cache directory (`GAITGEO_CACHE_DIR`, or `$XDG_CACHE_HOME/gaitgeo`,
    or `~/.cache/gaitgeo`; `GAITGEO_CACHE_DIR=""` turns it off), so that a second run
    of the same command loads its programs instead of compiling them. Must run before
    anything creates an array."""

    jax.config.update("jax_enable_x64", True)
    if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        try:
            use_cpu_devices(int(os.environ.get("GAITGEO_CPU_DEVICES") or 0) or None)
        except RuntimeError:  # a backend already exists (cli.main called in-process)
            pass
    cache = os.environ.get("GAITGEO_CACHE_DIR")
    if cache is None:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        cache = os.path.join(base, "gaitgeo", "jax")
    if cache:
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gaitgeo",
        description="Plan smooth, energy-saving robot gaits as geodesics of the "
        "kinetic-energy metric (after Zhang & Zhou).",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)
    paper.add_parsers(sub)
    plan.add_parser(sub)
    sweep.add_parser(sub)
    design.add_parser(sub)
    walk.add_parser(sub)
    return parser


def _join_negative_values(argv):
    """Let `--start -0.5,1.0,-0.4` through: argparse would read `-0.5,...` as an option."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] in plan.VALUE_OPTIONS and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def main(argv=None) -> int:
    _configure_process()  # before anything creates an array
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(_join_negative_values(argv))
    try:
        return args.func(args)
    except UsageError as e:
        print(f"gaitgeo {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gaitgeo {args.command}: interrupted.", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
