"""gaitgeo: smooth, energy-saving robot gaits as geodesics of the kinetic-energy metric."""

import importlib.metadata

from . import _resources  # noqa: F401  (installs the memory-mapping guard)
from . import design as design
from . import gait as gait
from . import models as models

# Loaded with the package, so that `gaitgeo.optimal.minimum_effort` and
# `gaitgeo.paper.write_reproduction` work after a bare `import gaitgeo`, as the docs write.
from . import optimal as optimal
from . import paper as paper
from ._base import AbstractGeodesicSolver as AbstractGeodesicSolver
from ._devices import use_cpu_devices as use_cpu_devices
from ._dynamics import coriolis_torques as coriolis_torques
from ._dynamics import euler_lagrange as euler_lagrange
from ._dynamics import inverse_dynamics as inverse_dynamics
from ._effort import MEASURES as MEASURES
from ._effort import Effort as Effort
from ._effort import effort as effort
from ._energy import EnergyMinimisation as EnergyMinimisation
from ._energy import discrete_energy as discrete_energy
from ._energy import discrete_length as discrete_length
from ._geometry import christoffel as christoffel
from ._geometry import geodesic_acceleration as geodesic_acceleration
from ._ivp import exp_map as exp_map
from ._jacobi import JacobiTrajectory as JacobiTrajectory
from ._jacobi import PassiveMotion as PassiveMotion
from ._jacobi import jacobi_metric as jacobi_metric
from ._jacobi import passive_motion as passive_motion
from ._jacobi import solve_passive as solve_passive
from ._metric import Metric as Metric
from ._metric import as_metric as as_metric
from ._model import AbstractRobotModel as AbstractRobotModel
from ._motor import MotorModel as MotorModel
from ._mujoco import chain_mjcf as chain_mjcf
from ._mujoco import simulate_mujoco as simulate_mujoco
from ._shooting import Shooting as Shooting
from ._shooting import midpoint_guess as midpoint_guess
from ._solution import RESULTS as RESULTS
from ._solution import Geodesic as Geodesic
from ._solve import solve_batch as solve_batch
from ._solve import solve_geodesic as solve_geodesic
from ._sweep import SweepCheckpointError as SweepCheckpointError
from ._sweep import SweepResult as SweepResult
from ._sweep import sweep as sweep
from ._trajectory import AbstractTrajectory as AbstractTrajectory
from ._trajectory import CubicSpline as CubicSpline
from ._trajectory import GeodesicTrajectory as GeodesicTrajectory
from ._trajectory import MinimumJerk as MinimumJerk
from ._trajectory import TrajectorySamples as TrajectorySamples
from ._warm import WarmStartShooting as WarmStartShooting

__version__ = importlib.metadata.version("gaitgeo")
