"""Gradient-based design studies through the geodesic solves.

- [`gait_effort`][]: a scalar objective (an effort measure of planned gaits, averaged
  over a batch of scenarios), jitted, vmapped over scenarios, and differentiable with
  respect to every design variable.
- [`optimise`][]: bounded, constrained minimisation with an optax optimiser
  (L-BFGS with a line search by default), one compiled program per step, with
  checkpoints that a killed run resumes from.
- [`SwingLegDesign`][], [`LIPMStepDesign`][]: the paper's two models as design
  parametrisations; [`URDFLegDesign`][]: a URDF robot's leg (the Unitree G1's by
  default) with its motors.
- [`WalkDesign`][] ([`walk_design`][]): the effort per metre of a humanoid's whole
  walk, in its step length and COM height, differentiated in forward mode through
  `gait.walk`.
"""

from ..models.presets import G1_LEG_MOTORS as G1_LEG_MOTORS
from ..models.presets import G1_MOTORS as G1_MOTORS
from ._objective import PLANNERS as PLANNERS
from ._objective import Evaluation as Evaluation
from ._objective import GaitEffort as GaitEffort
from ._objective import Scenarios as Scenarios
from ._objective import gait_effort as gait_effort
from ._optimise import DesignResult as DesignResult
from ._optimise import optimise as optimise
from ._report import before_after as before_after
from ._report import read_history as read_history
from ._run import run_spec as run_spec
from ._spec import SpecError as SpecError
from ._spec import example_specs as example_specs
from ._spec import load_spec as load_spec
from ._studies import LIPMStepDesign as LIPMStepDesign
from ._studies import SwingLegDesign as SwingLegDesign
from ._studies import URDFLegDesign as URDFLegDesign
from ._walk import WALK_VARIABLES as WALK_VARIABLES
from ._walk import WalkDesign as WalkDesign
from ._walk import walk_design as walk_design
