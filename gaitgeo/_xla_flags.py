"""XLA flags that gaitgeo sets when it is imported (nothing that `import gaitgeo` runs
compiles a program, so they are in place for the first compilation), each for a
measured reason.

**XLA:CPU's new fusion emitters are turned off** (`--xla_cpu_use_fusion_emitters=false`,
jaxlib 0.10). With them, the run time of a deep elementwise DAG inside one loop fusion
grows exponentially with its depth (as if a shared sub-expression were evaluated once
per path that reaches it; the HLO itself grows linearly). A kinematic tree's
recursions are such DAGs, each joint's terms feeding every joint below it: on the G1
6-joint leg, recursive Newton–Euler ran at 60–94 µs per state with them and 2.6 µs
without, and the articulated-body algorithm at 5–6.5 ms per state against 6 µs, the
time growing 2-30x per joint added to the chain (`docs/repro/fusion_emitter_chain.py`
reproduces it). The legacy emitters also compile gaitgeo's programs faster: four of
the slowest tests took 144 s with the new emitters and 85 s without. MuJoCo MJX met a
regression of the same kind on kinematic chains (jax-ml/jax#33761).

The flag is set through `XLA_FLAGS`, which XLA reads when the first program is
compiled, so it applies only if `gaitgeo` is imported before anything is compiled,
and only on the jaxlib versions where it is known (XLA aborts the process on an unknown
flag). A user's own `--xla_cpu_use_fusion_emitters` setting in `XLA_FLAGS` is kept.
"""

import os
from importlib.metadata import version

_FLAG = "--xla_cpu_use_fusion_emitters"
# jaxlib (major, minor) versions whose XLA knows the flag: tested on 0.10.
KNOWN = ((0, 10),)


def jaxlib_version() -> tuple[int, int] | None:
    try:
        major, minor = version("jaxlib").split(".")[:2]
        return int(major), int(minor)
    except Exception:  # not installed as a distribution, or an unusual version string
        return None


def apply() -> bool:
    """Add gaitgeo's XLA flags to `XLA_FLAGS` unless the user set them; True if added."""
    flags = os.environ.get("XLA_FLAGS", "")
    if _FLAG in flags or jaxlib_version() not in KNOWN:
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {_FLAG}=false".strip()
    return True


APPLIED = apply()
