"""Boundary-value solvers, one file per method (the layout of `diffrax/_solver/`):
`Shooting`, `EnergyMinimisation`, `ConstrainedEnergy` and the composite
`WarmStartShooting`, all
implementing `AbstractGeodesicSolver`."""

from .base import AbstractGeodesicSolver as AbstractGeodesicSolver
from .constrained import ConstrainedEnergy as ConstrainedEnergy
from .energy import EnergyMinimisation as EnergyMinimisation
from .energy import discrete_energy as discrete_energy
from .energy import discrete_length as discrete_length
from .shooting import Shooting as Shooting
from .shooting import midpoint_guess as midpoint_guess
from .warm_start import WarmStartShooting as WarmStartShooting
