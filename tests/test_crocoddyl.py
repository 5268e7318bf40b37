"""Crocoddyl's FDDP as a second minimum-effort reference (benchmarks/crocoddyl_reference.py),
in its own environment: set GAITGEO_CROCODDYL_PYTHON to its interpreter (`make
crocoddyl-env` builds .venv-crocoddyl); without it these tests are skipped (CI has no
such environment: crocoddyl's PyPI wheels for gaitgeo's Pinocchio 4 compute wrong
forward dynamics, and the one that works needs Pinocchio 3.8)."""

import os
import sys
from pathlib import Path

import jax.numpy as jnp
import pytest

from gaitgeo import optimal
from gaitgeo.models import SWING_LEG_STATE_0, SWING_LEG_STATE_1, swing_leg

sys.path.insert(0, str(Path(__file__).parent.parent / "benchmarks"))
from _crocoddyl import crocoddyl_solves  # noqa: E402

PYTHON = os.environ.get("GAITGEO_CROCODDYL_PYTHON")
pytestmark = pytest.mark.skipif(
    not PYTHON, reason="no Crocoddyl environment (set GAITGEO_CROCODDYL_PYTHON)"
)


def test_crocoddyl_and_the_collocation_agree_where_both_resolve_the_motion():
    # At 0.3 s the least-effort swing is smooth: Crocoddyl's RK4 motion re-simulates to
    # 1e-4 rad, and the collocation converges onto its cost as the nodes grow (from
    # above: a polynomial's least effort bounds every motion's).
    leg = swing_leg()
    (croc,) = crocoddyl_solves(PYTHON, leg, 256, [(SWING_LEG_STATE_0, SWING_LEG_STATE_1, 0.3)])
    assert croc["dynamics_check"] < 1e-8  # its forward dynamics are Pinocchio's ABA
    assert croc["converged"] and croc["resimulated_end_error"] < 1e-4
    zero = jnp.zeros(3)
    costs = {
        n: float(
            optimal.minimum_effort(
                leg, SWING_LEG_STATE_0, SWING_LEG_STATE_1, 0.3, va=zero, vb=zero, nodes=n
            ).cost
        )
        for n in (32, 64)
    }
    assert costs[64] == pytest.approx(croc["cost"], rel=1e-3)
    assert costs[32] > costs[64] > croc["cost"] * (1 - 1e-4)
