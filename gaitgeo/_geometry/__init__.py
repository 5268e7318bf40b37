"""The geometry of joint space: the metric `M(q)`, its Christoffel symbols and geodesic
acceleration by autodiff, the Euler–Lagrange equations of a Lagrangian, and the small
dense linear algebra they share. Imports nothing from the rest of gaitgeo but
the type aliases and `_solution`'s result codes."""

from .connection import christoffel as christoffel
from .connection import geodesic_acceleration as geodesic_acceleration
from .lagrangian import euler_lagrange as euler_lagrange
from .lagrangian import lagrangian_inverse_dynamics as lagrangian_inverse_dynamics
from .metric import Metric as Metric
