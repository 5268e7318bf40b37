import os

import jax
import pytest

from gaitgeo._resources import GUARD, mapping_count

# The command line (called in-process by the CLI tests) turns on JAX's persistent
# compilation cache under the user's cache folder; the tests leave it off, so that
# they neither write to a user's cache nor depend on what an earlier run left there.
os.environ["GAITGEO_CACHE_DIR"] = ""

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
