"""Task-space and joint-space constraints along a path, `g(q, s) >= 0` (one file per
family): the swing foot's clearance above the ground, obstacles as signed-distance
primitives, and joint limits. Each is a JAX function of the configuration and the
path parameter, with every array it holds (obstacle sizes, heights, the robot's own
parameters) differentiable. [`gaitgeo.ConstrainedEnergy`][] keeps a path inside them."""

from .base import AbstractConstraint as AbstractConstraint
from .base import Constraint as Constraint
from .base import constraint_values as constraint_values
from .clearance import Avoid as Avoid
from .clearance import Clearance as Clearance
from .clearance import capsule_points as capsule_points
from .clearance import sole_corners as sole_corners
from .clearance import sole_edges as sole_edges
from .clearance import sole_outline as sole_outline
from .limits import JointLimits as JointLimits
from .obstacles import AbstractObstacle as AbstractObstacle
from .obstacles import Box as Box
from .obstacles import Capsule as Capsule
from .obstacles import HeightField as HeightField
from .obstacles import Sphere as Sphere
