import jax
import pytest

# Tests run in float64 (the library itself never changes global config).
jax.config.update("jax_enable_x64", True)


@pytest.fixture(autouse=True)
def _strict_promotion():
    with jax.numpy_dtype_promotion("strict"):
        yield
