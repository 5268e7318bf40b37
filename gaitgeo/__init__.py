"""gaitgeo: smooth, energy-saving robot gaits as geodesics of the kinetic-energy metric."""

import importlib.metadata

from . import (
    _resources,  # noqa: F401  (installs the memory-mapping guard)
    _xla_flags,  # noqa: F401  (sets XLA flags; no import here compiles anything)
)
from . import design as design
from . import gait as gait
from . import models as models

# Loaded with the package, so that `gaitgeo.optimal.minimum_effort` and
# `gaitgeo.paper.write_reproduction` work after a bare `import gaitgeo`, as the docs write.
from . import optimal as optimal
from . import paper as paper
from ._ahead import CompileAhead as CompileAhead
from ._ahead import Program as Program
from ._constraints import AbstractConstraint as AbstractConstraint
from ._constraints import AbstractObstacle as AbstractObstacle
from ._constraints import Avoid as Avoid
from ._constraints import Box as Box
from ._constraints import Capsule as Capsule
from ._constraints import Clearance as Clearance
from ._constraints import Constraint as Constraint
from ._constraints import HeightField as HeightField
from ._constraints import JointLimits as JointLimits
from ._constraints import Sphere as Sphere
from ._constraints import capsule_points as capsule_points
from ._constraints import sole_corners as sole_corners
from ._constraints import sole_edges as sole_edges
from ._constraints import sole_outline as sole_outline
from ._flow import exp_map as exp_map
from ._geometry import Metric as Metric
from ._geometry import christoffel as christoffel
from ._geometry import euler_lagrange as euler_lagrange
from ._geometry import geodesic_acceleration as geodesic_acceleration
from ._motion import MEASURES as MEASURES
from ._motion import AbstractTrajectory as AbstractTrajectory
from ._motion import CubicSpline as CubicSpline
from ._motion import Effort as Effort
from ._motion import FlowTrajectory as FlowTrajectory
from ._motion import GeodesicTrajectory as GeodesicTrajectory
from ._motion import JacobiTrajectory as JacobiTrajectory
from ._motion import MinimumJerk as MinimumJerk
from ._motion import MinimumJerkVia as MinimumJerkVia
from ._motion import PassiveBVP as PassiveBVP
from ._motion import PassiveMotion as PassiveMotion
from ._motion import TrajectorySamples as TrajectorySamples
from ._motion import chain_mjcf as chain_mjcf
from ._motion import effort as effort
from ._motion import jacobi_metric as jacobi_metric
from ._motion import passive_bvp as passive_bvp
from ._motion import passive_motion as passive_motion
from ._motion import passive_motion_program as passive_motion_program
from ._motion import simulate_mujoco as simulate_mujoco
from ._motion import solve_passive as solve_passive
from ._sharding import use_cpu_devices as use_cpu_devices
from ._solution import RESULTS as RESULTS
from ._solution import Geodesic as Geodesic
from ._solve import solve_batch as solve_batch
from ._solve import solve_geodesic as solve_geodesic
from ._solve import solve_program as solve_program
from ._solver import AbstractGeodesicSolver as AbstractGeodesicSolver
from ._solver import ConstrainedEnergy as ConstrainedEnergy
from ._solver import EnergyMinimisation as EnergyMinimisation
from ._solver import Shooting as Shooting
from ._solver import WarmStartShooting as WarmStartShooting
from ._solver import discrete_energy as discrete_energy
from ._solver import discrete_length as discrete_length
from ._solver import midpoint_guess as midpoint_guess
from ._sweep import SweepCheckpointError as SweepCheckpointError
from ._sweep import SweepResult as SweepResult
from ._sweep import sweep as sweep
from ._walking import COMPlan as COMPlan
from ._walking import Footsteps as Footsteps
from ._walking import lipm_geodesic_com as lipm_geodesic_com
from ._walking import lipm_geodesic_sagittal as lipm_geodesic_sagittal
from ._walking import preview_com as preview_com
from .models import AbstractRobotModel as AbstractRobotModel
from .models import MotorModel as MotorModel
from .models import as_metric as as_metric
from .models import coriolis_torques as coriolis_torques
from .models import inverse_dynamics as inverse_dynamics

__version__ = importlib.metadata.version("gaitgeo")
