"""An independent minimum-effort solver for planar chains: CasADi + IPOPT.

The chain's dynamics are written here from scratch in CasADi's own symbolic algebra (the
Lagrangian of point masses and rod inertias, differentiated by CasADi, not by JAX), on
the same LGL transcription as `gaitgeo.optimal` (nodal values, end constraints, Gauss
quadrature of the cost), so that both solve the same discrete problem and must agree
to solver tolerance. IPOPT runs at its defaults (tol 1e-8, exact Hessian from CasADi),
as its users run it; the NLP is built once per problem shape, with the boundary states
and duration as parameters, and then solved in a loop.
"""

import casadi as ca
import numpy as np

from gaitgeo.optimal import _transcription


def chain_torque(chain, q, qd, qdd):
    """Inverse dynamics of a `gaitgeo.models.PlanarChain` in CasADi symbols."""
    n = q.shape[0]
    lengths = np.asarray(chain.lengths)
    offsets = np.asarray(chain.com_offsets)
    masses = np.asarray(chain.masses)
    inertias = np.asarray(chain.inertias)
    g = float(chain.gravity)
    phi, x, z = 0, 0, 0
    kinetic, potential = 0, 0
    for i in range(n):
        phi = phi + q[i]
        cx = x - offsets[i] * ca.sin(phi)
        cz = z - offsets[i] * ca.cos(phi)
        vx = ca.jtimes(cx, q, qd)
        vz = ca.jtimes(cz, q, qd)
        w = ca.jtimes(phi, q, qd)
        kinetic += 0.5 * masses[i] * (vx**2 + vz**2) + 0.5 * inertias[i] * w**2
        potential += masses[i] * g * cz
        x = x - lengths[i] * ca.sin(phi)
        z = z - lengths[i] * ca.cos(phi)
    lag = kinetic - potential
    dl_dqd = ca.gradient(lag, qd)
    return ca.jtimes(dl_dqd, q, qd) + ca.jtimes(dl_dqd, qd, qdd) - ca.gradient(lag, q)


class IpoptMinimumEffort:
    """`solve(qa, qb, T, va, vb) -> (cost, Q, stats)` for one chain and problem shape."""

    def __init__(
        self, chain, nodes, points, *, fixed=True, cost="torque_sq", smoothing=1e-2, upper=None
    ):
        """`upper`: `(joint, samples)` to keep that joint below a limit (the solve's
        `limit`) at the polynomial's values at `samples` `(k, nodes)` (a path
        constraint as IPOPT's users write one: an inequality at every sample).
        `cost="work-slack"`: the unsmoothed work `∫ Σ |τᵢ q̇ᵢ| dt` as IPOPT's users
        write it, by slack variables for the positive and negative parts of each
        joint's power at every quadrature point (`p⁺ − p⁻ = τᵢ q̇ᵢ`, `p± ≥ 0`, cost
        `Σ p⁺ + p⁻`): no smoothing, and a smooth problem for the interior point."""
        n = chain.n_joints
        tr = _transcription(nodes, points, fixed, fixed)
        S, w = tr["S"], tr["w"]
        Q = ca.SX.sym("Q", nodes, n)
        par = ca.SX.sym("p", 4 * n + 2)
        qa, qb, va, vb = par[:n], par[n : 2 * n], par[2 * n : 3 * n], par[3 * n : 4 * n]
        T, limit = par[-2], par[-1]
        qs, qds, qdds = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
        tau = chain_torque(chain, qs, qds, qdds)
        if cost == "torque_sq":
            phi = ca.sumsqr(tau)
        elif cost == "work":
            p = tau * qds
            phi = ca.sum1(ca.sqrt(p**2 + smoothing**2) - smoothing)
        elif cost == "work-slack":
            phi = tau * qds  # the powers, held equal to p⁺ − p⁻ below
        else:
            raise ValueError(cost)
        integrand = ca.Function("phi", [qs, qds, qdds], [phi])
        # Lifted, as CasADi users write collocation: the states (q, q̇, q̈) at every
        # quadrature point are variables of their own, tied to the nodal values by linear
        # constraints, so the cost is separable and IPOPT sees a sparse Hessian.
        X = ca.SX.sym("X", points, 3 * n)
        s = 2 / T
        J = 0
        g = []
        slack = ca.SX.sym("P", points, 2 * n) if cost == "work-slack" else ca.SX.sym("P", 0, 0)
        for k in range(points):
            value = integrand(X[k, :n].T, X[k, n : 2 * n].T, X[k, 2 * n :].T)
            if cost == "work-slack":
                g.append(slack[k, :n].T - slack[k, n:].T - value)
                value = ca.sum2(slack[k, :])
            J += (T / 2) * w[k] * value
        D = tr["D"]
        g += [Q[0, :].T - qa, Q[-1, :].T - qb]
        if fixed:
            g += [s * (D[:1] @ Q).T - va, s * (D[-1:] @ Q).T - vb]
        g += [ca.vec(X[:, :n] - S[0] @ Q), ca.vec(X[:, n : 2 * n] - s * (S[1] @ Q))]
        g += [ca.vec(X[:, 2 * n :] - s**2 * (S[2] @ Q))]
        equalities = int(sum(e.shape[0] for e in g))
        if upper is not None:
            joint, samples = upper
            g += [samples @ Q[:, joint] - limit]
        self.bounds = (equalities, int(sum(e.shape[0] for e in g)) - equalities)
        self.slacks = slack.numel()
        x = ca.vertcat(ca.vec(Q), ca.vec(X), ca.vec(slack))
        nlp = {"x": x, "p": par, "f": J, "g": ca.vertcat(*g)}
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}
        self.solver = ca.nlpsol("minimum_effort", "ipopt", nlp, opts)
        self.nodes, self.points, self.n, self.tr, self.fixed = nodes, points, n, tr, fixed

    def guess(self, qa, qb, T, va, vb):
        s = (self.tr["x"] + 1) / 2
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        return np.outer(h00, qa) + np.outer(h10, T * va) + np.outer(h01, qb) + np.outer(h11, T * vb)

    def solve(self, qa, qb, T, va=None, vb=None, q0=None, limit=0.0):
        qa, qb = np.asarray(qa, float), np.asarray(qb, float)
        va = np.zeros(self.n) if va is None else np.asarray(va, float)
        vb = np.zeros(self.n) if vb is None else np.asarray(vb, float)
        if q0 is None:  # gaitgeo's default start: the cubic, a straight line for free ends
            v0, v1 = (va, vb) if self.fixed else ((qb - qa) / T,) * 2
            q0 = self.guess(qa, qb, T, v0, v1)
        p = np.concatenate([qa, qb, va, vb, [T, limit]])
        S, s = self.tr["S"], 2 / T
        x0 = np.concatenate([S[0] @ q0, s * (S[1] @ q0), s**2 * (S[2] @ q0)], axis=1)
        eq, ineq = self.bounds
        lbg = np.concatenate([np.zeros(eq), np.full(ineq, -np.inf)])
        # The slacks start at 1 W (interior; IPOPT restores the equalities).
        x = np.concatenate([q0.T.ravel(), x0.T.ravel(), np.ones(self.slacks)])
        lbx = np.concatenate([np.full(x.size - self.slacks, -np.inf), np.zeros(self.slacks)])
        sol = self.solver(x0=x, p=p, lbg=lbg, ubg=np.zeros(eq + ineq), lbx=lbx)
        stats = self.solver.stats()
        Q = np.asarray(sol["x"])[: self.nodes * self.n].reshape(self.n, self.nodes).T
        return float(sol["f"]), Q, stats
