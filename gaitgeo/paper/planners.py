"""The planners the paper reproduction compares: their names, and their trajectories
between two states in a given time (shared by the comparison, the optimality study and
the figures)."""

from .._motion.trajectory import CubicSpline, GeodesicTrajectory, MinimumJerk
from .._solution import Geodesic

GEODESIC = "geodesic (uniform)"
GEODESIC_R2R = "geodesic (rest-to-rest timing)"
CUBIC_R2R = "cubic spline (rest-to-rest)"
CUBIC_MATCHED = "cubic spline (velocity-matched)"
MIN_JERK = "minimum jerk (rest-to-rest)"
JACOBI = "Jacobi geodesic (passive)"


def planned_trajectories(qa, qb, duration, geo: Geodesic) -> dict:
    """The geodesic `geo` (from `qa` to `qb`) timed uniformly and rest to rest, and the
    baselines in the same `duration`: the cubic spline of the paper's ref. [15] rest to
    rest and with end velocities matched to the uniform geodesic's, and the minimum-jerk
    quintic. Keyed by the names above."""
    T = duration
    return {
        GEODESIC: GeodesicTrajectory(geo, T),
        GEODESIC_R2R: GeodesicTrajectory(geo, T, timing="rest-to-rest"),
        CUBIC_R2R: CubicSpline.between(qa, qb, T),
        CUBIC_MATCHED: CubicSpline.between(qa, qb, T, geo.v[0] / T, geo.v[-1] / T),
        MIN_JERK: MinimumJerk(qa, qb, T),
    }
