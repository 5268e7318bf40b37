"""Crocoddyl's FDDP on a planar chain: a second, independent minimum-effort reference
beside CasADi + IPOPT (tests/casadi_reference.py), run by `optimal_control.py
--crocoddyl-python`.

**Its own environment.** Run it with the interpreter of a virtual environment made from
`benchmarks/crocoddyl-requirements.txt` (`make crocoddyl-env`): crocoddyl 3.1.0 against
the Pinocchio 3.8 it was built with. The PyPI wheels of crocoddyl 3.2.1 do not pin their
`libpinocchio`, pip pairs them with Pinocchio 4.1, and the pair computes forward
dynamics that are neither Pinocchio's ABA nor a gravity-free variant (seen on
Pinocchio's own sample manipulator); `check_dynamics` refuses such an install. gaitgeo
itself stays on Pinocchio 4 (its URDF robots).

**Transcription**, as Crocoddyl's users write it: the chain as a Pinocchio model
(`tests/pinocchio_chain.py`; forward dynamics by the articulated-body algorithm),
`intervals` steps of RK4 with the torque held over each, the running cost `½ w ‖τ‖²`
(`w = 2`, so that the total `Σ dt ‖τ_k‖²` approximates `∫ τᵀτ dt`), the end state as a
terminal cost of weight `terminal_weight` (FDDP has no hard terminal constraint), from
Crocoddyl's usual start (at rest, the gravity torques: a feasible rollout). Its optimum
differs from gaitgeo's collocation by both transcriptions' discretisation errors and by
the soft end. `resimulate` integrates its torques again at 64 RK4 steps per interval: a
solve whose motion exploits its own integrator's error misses the end state there.

Protocol: a JSON object on stdin, `{"chain": {lengths, com_offsets, masses, inertias,
gravity}, "intervals": N, "problems": [[qa, qb, T], ...]}`; one JSON list on stdout, a
result per problem (with `states`, the `(q, q̇)` at the knots).
"""

import json
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import crocoddyl
import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).parent.parent / "tests"))
from pinocchio_chain import pinocchio_chain  # noqa: E402


def check_dynamics(state, actuation, model) -> float:
    """The largest difference between Crocoddyl's free forward dynamics and Pinocchio's
    ABA at a few random states; raises where they disagree (an inconsistent install)."""
    dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(
        state, actuation, crocoddyl.CostModelSum(state, actuation.nu)
    )
    data, rng, worst = dam.createData(), np.random.default_rng(0), 0.0
    for _ in range(4):
        q, v, u = rng.normal(size=(3, model.nv))
        dam.calc(data, np.concatenate([q, v]), u)
        aba = pin.aba(model, model.createData(), q, v, u)
        worst = max(worst, float(np.max(np.abs(np.asarray(data.xout) - aba))))
    if worst > 1e-8 * (1 + float(np.max(np.abs(aba)))):
        raise RuntimeError(
            f"crocoddyl {crocoddyl.__version__}'s forward dynamics differ from pinocchio "
            f"{pin.__version__}'s ABA by {worst:.3g}: an inconsistent install (use "
            "benchmarks/crocoddyl-requirements.txt)."
        )
    return worst


class CrocoddylMinimumEffort:
    """`solve(qa, qb, T) -> (cost, details)` rest to rest for one chain and grid."""

    def __init__(self, chain, intervals=128, *, terminal_weight=1e8, max_iterations=500):
        self.model, _ = pinocchio_chain(chain)
        self.state = crocoddyl.StateMultibody(self.model)
        self.actuation = crocoddyl.ActuationModelFull(self.state)
        self.dynamics_check = check_dynamics(self.state, self.actuation, self.model)
        self.intervals, self.terminal_weight = intervals, terminal_weight
        self.max_iterations = max_iterations
        self.n = self.model.nq

    def _problem(self, qa, qb, duration):
        state, nu = self.state, self.actuation.nu
        running = crocoddyl.CostModelSum(state, nu)
        control = crocoddyl.ResidualModelControl(state, nu)
        running.addCost("torque", crocoddyl.CostModelResidual(state, control), 2.0)
        terminal = crocoddyl.CostModelSum(state, nu)
        target = np.concatenate([qb, np.zeros(self.n)])
        end = crocoddyl.ResidualModelState(state, target, nu)
        terminal.addCost("end", crocoddyl.CostModelResidual(state, end), self.terminal_weight)
        dt = duration / self.intervals

        def integrated(costs, step):
            dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(state, self.actuation, costs)
            return crocoddyl.IntegratedActionModelRK(dam, crocoddyl.RKType.four, step)

        x0 = np.concatenate([qa, np.zeros(self.n)])
        models = [integrated(running, dt)] * self.intervals
        return crocoddyl.ShootingProblem(x0, models, integrated(terminal, 0.0)), dt

    def resimulate(self, qa, torques, duration, substeps=64):
        """The end state `(q, q̇)` of the torques held over each interval, integrated
        by RK4 with `substeps` steps per interval (Pinocchio's ABA)."""
        data = self.model.createData()
        n, h = self.n, float(duration) / self.intervals / substeps
        x = np.concatenate([np.asarray(qa, float), np.zeros(n)])

        def f(x, u):
            return np.concatenate([x[n:], pin.aba(self.model, data, x[:n], x[n:], u)])

        for u in torques:
            for _ in range(substeps):
                k1 = f(x, u)
                k2 = f(x + h / 2 * k1, u)
                k3 = f(x + h / 2 * k2, u)
                k4 = f(x + h * k3, u)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    def solve(self, qa, qb, duration):
        qa, qb = np.asarray(qa, float), np.asarray(qb, float)
        problem, dt = self._problem(qa, qb, float(duration))
        solver = crocoddyl.SolverFDDP(problem)
        xs = [problem.x0] * (self.intervals + 1)
        us = problem.quasiStatic(xs[:-1])
        t0 = time.perf_counter()
        converged = solver.solve(xs, us, self.max_iterations, False)
        seconds = time.perf_counter() - t0
        us = np.asarray(solver.us)
        target = np.concatenate([qb, np.zeros(self.n)])
        fine = self.resimulate(qa, us, duration)
        return float(dt * np.sum(us**2)), {
            "converged": bool(converged),
            "feasible": bool(solver.isFeasible),
            "iterations": int(solver.iter),
            "seconds": seconds,
            "end_error": float(np.max(np.abs(np.asarray(solver.xs[-1]) - target))),
            "resimulated_end_error": float(np.max(np.abs(fine - target))),
            "states": np.asarray(solver.xs).tolist(),
        }


def main():
    request = json.load(sys.stdin)
    chain = SimpleNamespace(**{k: np.asarray(v, float) for k, v in request["chain"].items()})
    chain.n_joints = len(chain.masses)
    ref = CrocoddylMinimumEffort(chain, int(request["intervals"]))
    out = []
    for qa, qb, duration in request["problems"]:
        cost, details = ref.solve(qa, qb, duration)
        out.append({"cost": cost, "dynamics_check": ref.dynamics_check, **details})
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
