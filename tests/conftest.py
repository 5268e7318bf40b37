import os
import shutil
import tempfile

# The tests compile at LLVM's lowest optimisation level: they check behaviour, and
# compilation is most of their time (four test files took 138 s instead of 221 s on
# two workers). XLA's fast math is off at every level, so results differ from the
# default level's by rounding only (another order of operations: 4e-13 relative on a
# swing leg's torques, 1e-15 on its geodesic); the benchmarks, the demo and users
# compile at the default. Set before anything compiles, inherited by the pytest-xdist
# workers, the notebook kernel and the command-line subprocesses; a contributor's own
# setting in XLA_FLAGS is kept.
_OPT_LEVEL = "--xla_backend_optimization_level"
if _OPT_LEVEL not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_OPT_LEVEL}=0".strip()

import jax  # noqa: E402
import pytest  # noqa: E402

from gaitgeo._resources import GUARD, mapping_count  # noqa: E402

# The command line (called in-process by the CLI tests) turns on JAX's persistent
# compilation cache under the user's cache folder; the tests leave that off, so that
# they neither write to a user's cache nor depend on what an earlier run left there.
os.environ["GAITGEO_CACHE_DIR"] = ""
_RUN_CACHE = "GAITGEO_TEST_RUN_CACHE"


def pytest_configure(config):
    """One persistent compilation cache for this run only, shared by the pytest-xdist
    workers (they inherit the folder from the controller's environment): a program
    compiled by one worker, or before `jax.clear_caches()`, loads instead of compiling
    again. Made empty for every run, removed at its end."""
    if _RUN_CACHE not in os.environ:
        os.environ[_RUN_CACHE] = tempfile.mkdtemp(prefix="gaitgeo-test-jax-cache-")
        config._gaitgeo_owns_cache = True
    jax.config.update("jax_compilation_cache_dir", os.environ[_RUN_CACHE])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)


def pytest_unconfigure(config):
    if getattr(config, "_gaitgeo_owns_cache", False):
        shutil.rmtree(os.environ.pop(_RUN_CACHE), ignore_errors=True)


# Tests run in float64 (the library itself never changes global config).
jax.config.update("jax_enable_x64", True)


@pytest.fixture(autouse=True)
def _strict_promotion():
    with jax.numpy_dtype_promotion("strict"):
        yield


@pytest.fixture(autouse=True, scope="module")
def _free_programs_between_modules():
    """After a test module, free JAX's compiled programs if the process holds a fair
    share of the kernel's memory-mapping limit (see `gaitgeo._resources`), so that the
    library's guard never has to free them in the middle of a test that counts its
    traces. Programs shared by the tests of one module stay compiled for all of them."""
    yield
    if mapping_count() > GUARD.threshold // 2:
        jax.clear_caches()


def pytest_collection_modifyitems(config, items):
    """The two longest files first, the notebooks' test and the walk's: the two
    pytest-xdist workers start one each at once and share the rest, instead of one of
    them starting last and running alone (the walk's file, last in name order, ran its
    two minutes alone at the end)."""
    first = ("tests/test_notebooks.py", "tests/test_walk.py")

    def order(item):
        name = item.nodeid.split("::")[0]
        return first.index(name) if name in first else len(first)

    items.sort(key=order)
