"""The abstract interface shared by every boundary-value method."""

import abc

import equinox as eqx

from .._custom_types import BoolScalar, Config, Velocity
from .._geometry.metric import Metric
from .._solution import Geodesic


class AbstractGeodesicSolver(eqx.Module):
    """A method for the geodesic boundary value problem `q(0) = qa`, `q(1) = qb`.

    Subclasses implement `solve` only; [`gaitgeo.solve_geodesic`][] validates input,
    checks it for NaN/inf and admissibility, and handles `throw`. Concrete methods:
    [`gaitgeo.Shooting`][], [`gaitgeo.EnergyMinimisation`][] and
    [`gaitgeo.WarmStartShooting`][] (the default).
    """

    @abc.abstractmethod
    def solve(
        self,
        metric: Metric,
        qa: Config,
        qb: Config,
        active: BoolScalar,
        v_guess: Velocity | None,
    ) -> Geodesic:
        """Solve one problem (vmapped from outside for batches).

        **Arguments:**

        - `metric`: the metric.
        - `qa`, `qb`: boundary configurations, already validated and finite.
        - `active`: false for an element whose input was rejected (NaN/inf, outside
            the domain): the method must then do as little work as possible (under
            `vmap` a batch runs as long as its slowest element) and may return any
            values; its result is overwritten.
        - `v_guess`: an optional initial guess for `dq/ds` at `s = 0`.
        """

    @property
    def batch_passes(self) -> "tuple[AbstractGeodesicSolver, AbstractGeodesicSolver | None]":
        """How [`gaitgeo.solve_batch`][] uses this method: `(first, retry)`. Every row
        is solved by `first`; the rows that fail are solved again by `retry`, compacted
        into a few small slabs (`None`: one pass, `first` being the method itself). A
        composite method whose extras run only where an element needs them returns its
        main method first, so that a rare hard row does not make a whole chunk pay for
        the extras."""
        return self, None
