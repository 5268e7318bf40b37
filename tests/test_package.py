"""The package's public surface: what a bare `import gaitgeo` gives."""

import importlib.metadata
import os
import subprocess
import sys

import gaitgeo
from gaitgeo import _sweep, _xla_flags


def test_a_bare_import_loads_the_documented_subpackages():
    # In a fresh interpreter: here, other tests may have imported them already.
    code = (
        "import gaitgeo; "
        "print(gaitgeo.optimal.minimum_effort.__name__, gaitgeo.paper.write_reproduction.__name__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["minimum_effort", "write_reproduction"]


def test_version_comes_from_the_package_metadata():
    assert gaitgeo.__version__ == importlib.metadata.version("gaitgeo")


def test_sweep_checkpoint_error_has_a_public_name():
    assert gaitgeo.SweepCheckpointError is _sweep.SweepCheckpointError
    assert issubclass(gaitgeo.SweepCheckpointError, RuntimeError)


def _xla_flags_after_import(user_flags):
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    if user_flags is not None:
        env["XLA_FLAGS"] = user_flags
    code = "import os, gaitgeo; print(os.environ.get('XLA_FLAGS', ''))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env
    )
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_import_turns_off_the_new_cpu_fusion_emitters_unless_the_user_chose():
    # See gaitgeo/_xla_flags.py for the measured reason.
    if _xla_flags.jaxlib_version() not in _xla_flags.KNOWN:
        assert _xla_flags_after_import(None) == ""
        return
    assert _xla_flags_after_import(None) == "--xla_cpu_use_fusion_emitters=false"
    kept = "--xla_force_host_platform_device_count=2"
    assert _xla_flags_after_import(kept) == f"{kept} --xla_cpu_use_fusion_emitters=false"
    chosen = "--xla_cpu_use_fusion_emitters=true"
    assert _xla_flags_after_import(chosen) == chosen
