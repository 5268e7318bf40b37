import os

import jax
import pytest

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
