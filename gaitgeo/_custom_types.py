"""Shape-annotated array aliases used across gaitgeo (after diffrax's `_custom_types.py`)."""

from typing import Any

from jaxtyping import Array, ArrayLike, Bool, Float, Int, PyTree

#: A configuration: one angle or length per joint, shape `(n,)`.
Config = Float[Array, " n"]
#: A velocity `dq/ds` or `dq/dt`, shape `(n,)`.
Velocity = Float[Array, " n"]
#: A metric (mass) matrix, shape `(n, n)`.
Matrix = Float[Array, "n n"]
#: Christoffel symbols `Γ[i, j, k] = Γ^i_jk`, shape `(n, n, n)`.
Christoffel = Float[Array, "n n n"]
Scalar = Float[Array, ""]
BoolScalar = Bool[Array, ""]
IntScalar = Int[Array, ""]
Params = PyTree[Any]

__all__ = [
    "Array",
    "ArrayLike",
    "BoolScalar",
    "Christoffel",
    "Config",
    "IntScalar",
    "Matrix",
    "Params",
    "Scalar",
    "Velocity",
]
