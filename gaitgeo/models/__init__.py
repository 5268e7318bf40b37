"""Robot models: metrics built from kinematics and inertial parameters.

Every model has a `.metric` ([`gaitgeo.Metric`][]), `joint_names` and `joint_units`,
and can be passed wherever a metric is expected.
"""

from ._base import GRAVITY as GRAVITY
from ._base import AbstractRobotModel as AbstractRobotModel
from ._base import IntegrandDerivatives as IntegrandDerivatives
from ._base import TorqueDerivatives as TorqueDerivatives
from ._base import as_metric as as_metric
from ._base import autodiff_torque_derivatives as autodiff_torque_derivatives
from ._base import coriolis_torques as coriolis_torques
from ._base import inverse_dynamics as inverse_dynamics
from ._base import through_integrand as through_integrand
from ._motor import ActuatedModel as ActuatedModel
from ._motor import MotorModel as MotorModel
from ._motor import with_motors as with_motors
from ._registry import MODELS as MODELS
from ._registry import ModelSpec as ModelSpec
from ._registry import get_model as get_model
from ._registry import model_spec as model_spec
from ._registry import resolve_model as resolve_model
from .chain import SWING_LEG_STATE_0 as SWING_LEG_STATE_0
from .chain import SWING_LEG_STATE_1 as SWING_LEG_STATE_1
from .chain import PlanarChain as PlanarChain
from .chain import paper_swing_leg_metric as paper_swing_leg_metric
from .chain import swing_foot_state as swing_foot_state
from .chain import swing_leg as swing_leg
from .floating import BasePose as BasePose
from .floating import BodyAcceleration as BodyAcceleration
from .floating import BodyState as BodyState
from .floating import Contact as Contact
from .floating import FloatingBaseModel as FloatingBaseModel
from .floating import Wrench as Wrench
from .floating import floating_base_from_urdf as floating_base_from_urdf
from .lipm import LIPM2D as LIPM2D
from .lipm import lipm2d as lipm2d
from .presets import ROBOT_PRESETS as ROBOT_PRESETS
from .presets import RobotPreset as RobotPreset
from .presets import example_robots_dir as example_robots_dir
from .presets import robot_preset as robot_preset
from .urdf import URDFError as URDFError
from .urdf import URDFModel as URDFModel
from .urdf import from_urdf as from_urdf
