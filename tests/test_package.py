"""The package's public surface: what a bare `import gaitgeo` gives."""

import importlib.metadata
import subprocess
import sys

import gaitgeo
from gaitgeo import _sweep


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
