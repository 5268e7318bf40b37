"""The 2-D (linear) inverted pendulum of Zhang & Zhou §3."""

import equinox as eqx
import jax.numpy as jnp

from .._custom_types import Array, BoolScalar, Config, Scalar
from .._geometry.metric import Metric
from ._base import GRAVITY, AbstractRobotModel


def _lipm_metric(q: Config, params) -> Array:
    theta, h = q
    del theta
    mass = params["mass"]
    one = jnp.ones_like(h)
    return mass * jnp.diag(jnp.stack([h**2, one]))


def _lipm_domain(q: Config, params) -> BoolScalar:
    del params
    return q[1] > 0


class LIPM2D(AbstractRobotModel):
    """A point mass `m` on a massless leg of variable length: coordinates `q = (θ, h)`.

    `θ` is the leg angle from the vertical (clockwise positive, rad) and `h` the leg
    length (m). Kinetic energy `T = ½ m (ḣ² + h² θ̇²)` (paper Eq. 3), so the metric is
    `m · diag(h², 1)` (Eq. 5). It is the flat plane in polar coordinates: its
    geodesics are straight lines in `x = h sin θ`, `z = h cos θ`. The domain is
    `h > 0`.

    Gravity acts on the mass: `V = m g h cos θ`, so the generalised forces of
    [`gaitgeo.inverse_dynamics`][] are the torque about the stance foot (N m) and the
    leg's axial force (N). The geodesics do not depend on it (the paper's metric
    has no gravity).

    **Arguments:**

    - `mass`: the mass `m` in kg (default 1, as in the paper).
    - `gravity`: gravitational acceleration (m/s²).
    """

    mass: float | Array = 1.0
    gravity: float | Array = GRAVITY
    joint_names: tuple[str, ...] = eqx.field(static=True, default=("theta", "h"))
    joint_units: tuple[str, ...] = eqx.field(static=True, default=("rad", "m"))

    @property
    def metric(self) -> Metric:
        """`m · diag(h², 1)` on the domain `h > 0`."""
        return Metric(_lipm_metric, {"mass": self.mass}, domain=_lipm_domain)

    def mass_matrix(self, q: Config) -> Array:
        return _lipm_metric(q, {"mass": self.mass})

    def potential_energy(self, q: Config) -> Scalar:
        """`V = m g h cos θ` (J), the height of the mass above the stance foot."""
        return self.mass * self.gravity * q[1] * jnp.cos(q[0])

    def cartesian(self, q: Config) -> Array:
        """Centre of mass `(x, z)` in m, for the pivot at the origin."""
        theta, h = q[..., 0], q[..., 1]
        return jnp.stack([h * jnp.sin(theta), h * jnp.cos(theta)], axis=-1)

    def from_cartesian(self, p: Array) -> Array:
        """`(θ, h)` from a centre-of-mass position `(x, z)` (the inverse of `cartesian`)."""
        x, z = p[..., 0], p[..., 1]
        return jnp.stack([jnp.arctan2(x, z), jnp.hypot(x, z)], axis=-1)


def lipm2d(mass: float = 1.0, gravity: float = GRAVITY) -> LIPM2D:
    """The paper's 2-D inverted pendulum model, metric `m · diag(h², 1)`; see [`LIPM2D`][]."""
    return LIPM2D(mass=mass, gravity=gravity)
