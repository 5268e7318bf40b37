"""Motions and what they cost: trajectories (geodesic, cubic, minimum jerk), effort
measures by inverse dynamics, passive motions (Jacobi metric), MuJoCo playback, and a
sampled motion as named columns."""

from .measures import MEASURES as MEASURES
from .measures import Effort as Effort
from .measures import effort as effort
from .mujoco import chain_mjcf as chain_mjcf
from .mujoco import simulate_mujoco as simulate_mujoco
from .passive import JacobiTrajectory as JacobiTrajectory
from .passive import PassiveMotion as PassiveMotion
from .passive import jacobi_metric as jacobi_metric
from .passive import passive_motion as passive_motion
from .passive import passive_motion_program as passive_motion_program
from .passive import solve_passive as solve_passive
from .passive_bvp import FlowTrajectory as FlowTrajectory
from .passive_bvp import PassiveBVP as PassiveBVP
from .passive_bvp import passive_bvp as passive_bvp
from .trajectory import AbstractTrajectory as AbstractTrajectory
from .trajectory import CubicSpline as CubicSpline
from .trajectory import GeodesicTrajectory as GeodesicTrajectory
from .trajectory import MinimumJerk as MinimumJerk
from .trajectory import MinimumJerkVia as MinimumJerkVia
from .trajectory import TrajectorySamples as TrajectorySamples
