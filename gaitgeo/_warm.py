"""The default method: a coarse energy minimisation warm-starts shooting."""

from ._base import AbstractGeodesicSolver
from ._custom_types import BoolScalar, Config, Velocity
from ._metric import Metric
from ._shooting import Shooting
from ._solution import Geodesic


class WarmStartShooting(AbstractGeodesicSolver):
    """Shooting started from the initial velocity of a coarse discrete geodesic.

    Newton-type shooting converges fast from a good guess but can miss from a poor
    one (long paths, strongly curved metrics); minimising the discrete path energy
    converges from a straight line in joint space but only to second order in the
    node spacing. Used in series they give both: the energy method's `v0` (accurate
    to a few per cent with 8 nodes) seeds the shooting predictor, and shooting
    delivers the accurate geodesic and its gradients. This is the default of
    [`gaitgeo.solve_geodesic`][].

    **Arguments:**

    - `warm`: the warm-start method; default `EnergyMinimisation(nodes=8)` with loose
        tolerances.
    - `shooting`: the polishing method; default `Shooting()`.
    """

    warm: AbstractGeodesicSolver | None = None
    shooting: Shooting = Shooting()

    def solve(
        self,
        metric: Metric,
        qa: Config,
        qb: Config,
        active: BoolScalar,
        v_guess: Velocity | None = None,
    ) -> Geodesic:
        from ._energy import EnergyMinimisation

        warm = EnergyMinimisation(nodes=8, tol=1e-6) if self.warm is None else self.warm
        if v_guess is None:
            v_guess = warm.solve(metric, qa, qb, active, None).v0
        return self.shooting.solve(metric, qa, qb, active, v_guess)
