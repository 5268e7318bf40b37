"""Walking: footstep plans, their zero-moment-point references, a dynamically
consistent centre of mass (the cart-table model under preview control), whole-body
inverse kinematics, swing legs between lift-off and touch-down, and `walk`, which puts
them together and is checked by Pinocchio's full dynamics (`check_walk`)."""

from .check import WalkCheck as WalkCheck
from .check import check_walk as check_walk
from .com import COMPlan as COMPlan
from .com import lipm_geodesic_com as lipm_geodesic_com
from .com import lipm_geodesic_sagittal as lipm_geodesic_sagittal
from .effort import WalkEffort as WalkEffort
from .effort import walk_effort as walk_effort
from .footsteps import Footsteps as Footsteps
from .planner import COM_PLANS as COM_PLANS
from .planner import WalkingMotion as WalkingMotion
from .planner import walk as walk
from .planner import walk_batch as walk_batch
from .preview import preview_com as preview_com
from .robot import WALKERS as WALKERS
from .robot import Walker as Walker
from .robot import walker as walker
from .swing import SWINGS as SWINGS
