"""Reproduction of Zhang & Zhou's experiments as simulations (`gaitgeo paper`).

`swing_leg_comparison` is the experiment of §4–5; `write_reproduction` writes its
figures, tables and trajectories; `optimality_study` measures how far each planner is
from the least effort possible.
"""

from .._motion.columns import trajectory_columns as trajectory_columns
from .._motion.columns import write_columns_csv as write_columns_csv
from .optimality import OPTIMALITY_DURATIONS as OPTIMALITY_DURATIONS
from .optimality import PLANNERS as PLANNERS
from .optimality import OptimalityStudy as OptimalityStudy
from .optimality import optimality_markdown as optimality_markdown
from .optimality import optimality_study as optimality_study
from .optimality import write_optimality as write_optimality
from .planners import CUBIC_MATCHED as CUBIC_MATCHED
from .planners import CUBIC_R2R as CUBIC_R2R
from .planners import GEODESIC as GEODESIC
from .planners import GEODESIC_R2R as GEODESIC_R2R
from .planners import JACOBI as JACOBI
from .planners import MIN_JERK as MIN_JERK
from .reproduction import DEFAULT_DURATION as DEFAULT_DURATION
from .reproduction import Comparison as Comparison
from .reproduction import Reproduction as Reproduction
from .reproduction import comparison_markdown as comparison_markdown
from .reproduction import swing_leg_comparison as swing_leg_comparison
from .reproduction import write_comparison_csv as write_comparison_csv
from .reproduction import write_reproduction as write_reproduction
