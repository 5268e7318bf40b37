"""Names of the trajectories the paper reproduction compares (shared by `paper` and
`_plots`)."""

GEODESIC = "geodesic (uniform)"
GEODESIC_R2R = "geodesic (rest-to-rest timing)"
CUBIC_R2R = "cubic spline (rest-to-rest)"
CUBIC_MATCHED = "cubic spline (velocity-matched)"
MIN_JERK = "minimum jerk (rest-to-rest)"
JACOBI = "Jacobi geodesic (passive)"
