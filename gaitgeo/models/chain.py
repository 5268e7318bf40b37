"""Planar serial chains: kinematics, kinetic-energy metric by autodiff, gravity."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, Config, Scalar
from .._geometry.metric import Metric
from ._base import (
    GRAVITY,
    AbstractRobotModel,
    IntegrandDerivatives,
    TorqueDerivatives,
    through_integrand,
)
from ._chain_derivatives import chain_torque_derivatives


def _as_vector(name: str, x, n: int | None) -> Array:
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.inexact):
        x = x.astype(jnp.result_type(float))
    if x.ndim != 1 or (n is not None and x.shape[0] != n):
        want = f"({n},)" if n is not None else "(n,)"
        raise ValueError(f"PlanarChain `{name}` must have shape {want}, got {x.shape}.")
    return x


class PlanarChain(AbstractRobotModel):
    """An n-link planar serial chain hanging from a fixed base (the hip), in the sagittal plane.

    Joint `i` is a revolute joint at the proximal end of link `i`; joint angles are
    relative (link `i` is at absolute angle `φ_i = θ_1 + … + θ_i`) and measured from
    the downward vertical, as in Zhang & Zhou Fig. 7 and Eq. 8: link `i` points along
    `(−sin φ_i, −cos φ_i)` in `(x, z)`, `x` forward and `z` up.

    **Arguments:**

    - `lengths`: link lengths `l_i` (m), shape `(n,)`.
    - `com_offsets`: distance `g_i` of link `i`'s centre of mass from its proximal
        joint, along the link (m).
    - `masses`: link masses `m_i` (kg).
    - `inertias`: link moments of inertia about their centres of mass (kg m²); zeros
        (point masses) by default.
    - `joint_names`: names of the joints, for files and plots.
    - `gravity`: gravitational acceleration (m/s²), acting along `−z`.

    All arrays are differentiable: `jax.grad` with respect to the chain (an equinox
    Module) gives derivatives with respect to every physical parameter.
    """

    lengths: Array
    com_offsets: Array
    masses: Array
    inertias: Array
    gravity: float | Array
    joint_names: tuple[str, ...] = eqx.field(static=True)

    def __init__(
        self,
        lengths,
        com_offsets,
        masses,
        inertias=None,
        joint_names=None,
        gravity: float = GRAVITY,
    ):
        self.lengths = _as_vector("lengths", lengths, None)
        n = self.lengths.shape[0]
        self.com_offsets = _as_vector("com_offsets", com_offsets, n)
        self.masses = _as_vector("masses", masses, n)
        self.inertias = jnp.zeros(n) if inertias is None else _as_vector("inertias", inertias, n)
        if joint_names is None:
            joint_names = tuple(f"q{i + 1}" for i in range(n))
        joint_names = tuple(str(j) for j in joint_names)
        if len(joint_names) != n or len(set(joint_names)) != n:
            raise ValueError(f"PlanarChain needs {n} distinct joint names, got {joint_names}.")
        self.joint_names = joint_names
        self.gravity = gravity

    @property
    def joint_units(self) -> tuple[str, ...]:
        return ("rad",) * self.n_joints

    # -- kinematics ---------------------------------------------------------------
    def absolute_angles(self, q: Config) -> Array:
        """`φ_i = θ_1 + … + θ_i`, the angle of each link from the downward vertical."""
        # A triangular matmul rather than `cumsum`: XLA lowers `cumsum` to a
        # reduce-window that is slow on CPU inside differentiated code.
        n = q.shape[-1]
        return q @ jnp.triu(jnp.ones((n, n), dtype=q.dtype))

    def joint_positions(self, q: Config) -> Array:
        """Positions `(x, z)` of the base, every joint and the chain's end, shape `(n+1, 2)`."""
        phi = self.absolute_angles(q)
        steps = self.lengths[:, None] * jnp.stack([-jnp.sin(phi), -jnp.cos(phi)], axis=-1)
        n = steps.shape[0]
        lower = jnp.tril(jnp.ones((n, n), dtype=steps.dtype))
        return jnp.concatenate([jnp.zeros((1, 2), steps.dtype), lower @ steps])

    def com_positions(self, q: Config) -> Array:
        """Positions `(x, z)` of each link's centre of mass, shape `(n, 2)` (Eq. 8: link 3)."""
        phi = self.absolute_angles(q)
        direction = jnp.stack([-jnp.sin(phi), -jnp.cos(phi)], axis=-1)
        proximal = self.joint_positions(q)[:-1]
        return proximal + self.com_offsets[:, None] * direction

    def end_position(self, q: Config) -> Array:
        """Position `(x, z)` of the end of the last link (the foot)."""
        return self.joint_positions(q)[-1]

    # -- dynamics -----------------------------------------------------------------
    def mass_matrix(self, q: Config, *, autodiff: bool = False) -> Array:
        """`M(q) = Σ_i m_i J_iᵀ J_i + I_i ω_iᵀ ω_i`, the mass matrix (kinetic-energy metric).

        `J_i` is the Jacobian of link `i`'s centre of mass and `ω_i = ∂φ_i/∂q` (a row
        of ones up to joint `i`) that of its angle, so `½ q̇ᵀ M q̇` is the kinetic energy.

        With `autodiff=True`, `J_i` is `jax.jacfwd` of [`com_positions`][]: the
        definition. By default the same sum is formed in closed form from the
        kinematics: the arm from joint `k` to the centre of mass of link `i` is
        `Σ_a w_ika u_a` over link directions `u_a = (−sin φ_a, −cos φ_a)` with
        constant weights (`l_a` for the links in between, `g_i` for link `i`), and
        `u_a · u_b = cos(φ_a − φ_b)`, so `M = D + Σ_{a<b} C_ab cos(θ_{a+1} + … + θ_b)`
        with coefficient matrices `D`, `C_ab` built from the physical parameters
        (differentiable in them). This is how the paper's Eq. 9 is written, for any
        `n`: it needs `n(n−1)/2` cosines of relative angles and one small matrix
        product, and makes the geodesic right-hand side ~7x cheaper on CPU than the
        Jacobian form. The tests check it against the autodiff definition, the
        paper's closed form and Pinocchio's CRBA.
        """
        n = q.shape[0]
        if autodiff:
            mask = jnp.tril(jnp.ones((n, n), dtype=q.dtype))  # mask[i, k] = [k <= i]
            rot = jnp.einsum("i,ik,il->kl", self.inertias, mask, mask)
            jac = jax.jacfwd(self.com_positions)(q)  # (n, 2, n)
            return jnp.einsum("i,iak,ial->kl", self.masses, jac, jac) + rot
        return _closed_form_mass_matrix(q, self._mass_matrix_coefficients(n))

    def _arm_weights(self, n: int) -> Array:
        """`w[i, k, a]`: the weight of link direction `u_a` in the arm from joint `k` to
        link `i`'s centre of mass (`l_a` for the links in between, `g_i` for link `i`),
        so that `∂c_i/∂θ_k = Σ_a w[i, k, a] ∂u_a/∂φ_a`."""
        idx = np.arange(n)
        i, k, a = np.meshgrid(idx, idx, idx, indexing="ij")
        return jnp.where((k <= a) & (a < i), self.lengths[a], 0.0) + jnp.where(
            (a == i) & (k <= i), self.com_offsets[i], 0.0
        )

    def _mass_matrix_coefficients(self, n: int):
        idx = np.arange(n)
        w = self._arm_weights(n)
        coef = jnp.einsum("i,ika,ilb->klab", self.masses, w, w)
        mask = (idx[None, :] <= idx[:, None]).astype(coef.dtype)  # mask[i, k] = [k <= i]
        rot = jnp.einsum("i,ik,il->kl", self.inertias, mask, mask)
        constant = jnp.einsum("klaa->kl", coef) + rot
        pairs = _pairs(n)
        if not pairs:
            return constant, None
        per_pair = jnp.stack([coef[:, :, a, b] + coef[:, :, b, a] for a, b in pairs])
        return constant, per_pair

    def inverse_dynamics(self, q: Config, qd, qdd, *, gravity: bool = True) -> Array:
        """`τ = M(q)q̈ + C(q, q̇)q̇ + G(q)` in closed form, by d'Alembert's principle on
        the links: `τ_k = Σ_i (∂c_i/∂θ_k) · m_i (c̈_i + g ẑ) + Σ_{i ≥ k} I_i φ̈_i`, with
        each centre of mass's acceleration `c̈_i = Σ_a w_{i0a} (φ̈_a u_a′ − φ̇_a² u_a)`
        from the link directions `u_a = (−sin φ_a, −cos φ_a)`.

        Equal to the Lagrangian's autodiff (the base class's way; the tests compare
        them) to rounding, and far cheaper to differentiate: `minimum_effort`'s
        per-point Hessians of `τᵀτ` are then second derivatives of sines and cosines,
        not fourth derivatives of the kinetic energy.
        """
        n = q.shape[0]
        upper = jnp.triu(jnp.ones((n, n), dtype=q.dtype))  # upper[k, i] = [k <= i]
        phi, omega, alpha = q @ upper, qd @ upper, qdd @ upper
        u = jnp.stack([-jnp.sin(phi), -jnp.cos(phi)], axis=-1)  # link directions
        du = jnp.stack([-jnp.cos(phi), jnp.sin(phi)], axis=-1)  # ∂u_a/∂φ_a
        ddu = alpha[:, None] * du - (omega**2)[:, None] * u  # ü_a
        w = self._arm_weights(n)
        acc = jnp.einsum("ia,ad->id", w[:, 0, :], ddu)  # c̈_i
        g = jnp.asarray(self.gravity if gravity else 0.0, acc.dtype)
        up = jnp.stack([jnp.zeros_like(g), g])
        force = self.masses[:, None] * (acc + up)  # m_i (c̈_i + g ẑ)
        tau = jnp.einsum("ika,ad,id->k", w, du, force)
        return tau + upper @ (self.inertias * alpha)

    def torque_derivatives(self, states: Array) -> TorqueDerivatives:
        """`τ`, `∂τ/∂(q, q̇, q̈)` and the curvature `Σᵢ cᵢ∇²τᵢ` at `states` `(points, 3,
        n)`, in closed form on arrays of components (`gaitgeo/models/_chain_derivatives.py`):
        ~5x cheaper than forward over reverse through `inverse_dynamics` for
        `minimum_effort`'s per-point Hessians, and equal to it to rounding (tested,
        and against Pinocchio's `computeRNEADerivatives`)."""
        return chain_torque_derivatives(self, states)

    def integrand_derivatives(
        self, states, integrand, *, curvature: bool = True
    ) -> IntegrandDerivatives:
        """The base class's, from the closed-form
        [`torque_derivatives`][gaitgeo.models.PlanarChain.torque_derivatives] by the
        chain rule ([`gaitgeo.models.through_integrand`][])."""
        return through_integrand(integrand, states, self.torque_derivatives(states), curvature)

    def potential_energy(self, q: Config) -> Scalar:
        """`V(q) = Σ_i m_i g z_i` (J), with `z` measured up from the base."""
        return self.gravity * jnp.dot(self.masses, self.com_positions(q)[:, 1])

    # -- inverse kinematics ---------------------------------------------------------
    def inverse_kinematics(
        self, end: Array, end_angle=0.0, *, knee: int = 1, check: bool = True
    ) -> Config:
        """Joint angles that put the chain's end at `end = (x, z)` (m, relative to the base).

        Closed form for chains of two or three links. For three links, the last link
        (the foot) is held at the absolute angle `end_angle` from the downward
        vertical (rad; 0 = pointing straight down), which removes the redundancy.
        `knee = +1` picks the solution with `θ_2 ≥ 0` (the knee bent as in the paper's
        states), `knee = −1` the mirror one.

        Differentiable in `end`, `end_angle` and the chain's parameters, and usable
        under `jit`/`vmap`. A target out of reach (the wrist point further than
        `l_1 + l_2` from the base, or closer than `|l_1 − l_2|`) raises an error; with
        concrete inputs it is a `ValueError` naming the distance and the reachable
        range. With `check=False` it gives NaN joint angles instead, and no error:
        for design studies, whose optimisers reject such a design and report it.
        """
        n = self.n_joints
        if n not in (2, 3):
            raise ValueError(
                f"inverse_kinematics has a closed form for 2- or 3-link chains; this "
                f"chain has {n} links."
            )
        if knee not in (1, -1):
            raise ValueError(f"knee must be +1 or -1, got {knee!r}.")
        end = jnp.asarray(end, dtype=self.lengths.dtype)
        if end.shape != (2,):
            raise ValueError(f"The target `end` must be a point (x, z), got shape {end.shape}.")
        end_angle = jnp.asarray(end_angle, dtype=end.dtype)
        l1, l2 = self.lengths[0], self.lengths[1]
        wrist = end
        if n == 3:
            wrist = end - self.lengths[2] * jnp.stack([-jnp.sin(end_angle), -jnp.cos(end_angle)])
        dist = jnp.hypot(wrist[0], wrist[1])
        lo, hi = jnp.abs(l1 - l2), l1 + l2
        reachable = (dist <= hi) & (dist >= lo)
        if check:
            dist = _check_reach(reachable, dist, lo, hi, end)
        cos2 = (dist**2 - l1**2 - l2**2) / (2 * l1 * l2)
        theta2 = knee * jnp.arccos(jnp.clip(cos2, -1.0, 1.0))
        alpha = jnp.arctan2(-wrist[0], -wrist[1])
        beta = jnp.arctan2(l2 * jnp.sin(theta2), l1 + l2 * jnp.cos(theta2))
        theta1 = alpha - beta
        q = jnp.stack([theta1, theta2])
        if n == 3:
            q = jnp.stack([theta1, theta2, end_angle - theta1 - theta2])
        return jnp.where(reachable, q, jnp.nan)

    @property
    def metric(self) -> Metric:
        """The kinetic-energy metric `M(q)`.

        Its parameters are the closed form's coefficient matrices, computed here from
        the chain's physical parameters (so derivatives flow back to those), once, not
        at every evaluation of `M` inside a solver's loops.
        """
        return Metric(_coefficient_metric, self._mass_matrix_coefficients(self.n_joints))


def _check_reach(reachable, dist, lo, hi, end):
    try:
        ok = bool(reachable)
    except jax.errors.ConcretizationTypeError:
        # Traced: fail loudly at run time instead (unreachable targets also give NaN).
        return eqx.error_if(dist, jnp.invert(reachable), "inverse_kinematics: target out of reach")
    if not ok:
        raise ValueError(
            f"inverse_kinematics: the target {np.asarray(end).round(4).tolist()} is out of "
            f"reach: its wrist point is {float(dist):.4f} m from the base, but the first "
            f"two links reach only [{float(lo):.4f}, {float(hi):.4f}] m."
        )
    return dist


def swing_foot_state(
    chain: "PlanarChain",
    hip_height,
    clearance,
    forward=0.0,
    foot_angle=0.0,
    *,
    knee: int = 1,
    check: bool = True,
) -> Config:
    """Joint angles of a swing leg from the quantities a gait is specified in.

    **Arguments:**

    - `chain`: the leg, hanging from the hip (e.g. [`gaitgeo.models.swing_leg`][]).
    - `hip_height`: height of the hip above the ground (m).
    - `clearance`: height of the chain's end (the sole) above the ground (m).
    - `forward`: horizontal position of the sole ahead of the hip (m); a swing
        distance is the difference of two of these.
    - `foot_angle`: absolute angle of the last link from the downward vertical (rad).

    Equivalent to `chain.inverse_kinematics((forward, clearance − hip_height),
    foot_angle, check=check)`, with the same out-of-reach error (NaN with
    `check=False`). Note that the paper's stated clearances (0.017 m and 0.04 m at a hip
    height of 0.64 m) cannot be reproduced with its own three-link model, whose full
    length is 0.505 m: its states 0 and 1 put the sole 0.453 m and 0.425 m below the
    hip. The real robot has more joints than the planar model; gaitgeo uses the paper's
    joint angles as given.
    """
    dtype = chain.lengths.dtype
    end = jnp.stack(
        [
            jnp.asarray(forward, dtype),
            jnp.asarray(clearance, dtype) - jnp.asarray(hip_height, dtype),
        ]
    )
    return chain.inverse_kinematics(end, foot_angle, knee=knee, check=check)


def _pairs(n: int) -> tuple[tuple[int, int], ...]:
    return tuple((a, b) for a in range(n) for b in range(a + 1, n))


def _closed_form_mass_matrix(q: Config, coefficients) -> Array:
    """`M(q) = D + Σ_{a<b} C_ab cos(θ_{a+1} + … + θ_b)` from `(D, C, pairs)`.

    Partial sums and the weighted sum are written out: XLA fuses them with the
    cosines, where `jnp.sum` of slices and a `tensordot` would each be a kernel.
    """
    constant, per_pair = coefficients
    out = constant.astype(q.dtype)
    for p, (a, b) in enumerate(_pairs(constant.shape[0])):
        angle = q[a + 1]
        for k in range(a + 2, b + 1):
            angle = angle + q[k]
        out = out + jnp.cos(angle) * per_pair[p]
    return out


def _coefficient_metric(q, coefficients):
    return _closed_form_mass_matrix(q, coefficients)


# RoboErectus AdultSize swing leg (Zhang & Zhou §4.1.2)
SWING_LEG_LENGTHS = (0.2, 0.2, 0.105)
SWING_LEG_COM_OFFSETS = (0.1, 0.1, 0.07)
SWING_LEG_MASSES = (4.0, 4.0, 4.0)
#: The paper's states 0 and 1 (§4.1.3), hip/knee/ankle in rad.
SWING_LEG_STATE_0 = np.array([-0.50, 1.03, -0.49])
SWING_LEG_STATE_1 = np.array([-0.80, 1.24, -0.41])


def swing_leg(
    inertia: str = "point",
    *,
    lengths=SWING_LEG_LENGTHS,
    com_offsets=SWING_LEG_COM_OFFSETS,
    masses=SWING_LEG_MASSES,
    gravity: float = GRAVITY,
) -> PlanarChain:
    """The swing leg of the RoboErectus AdultSize robot (paper §4.1): hip, knee, ankle.

    Link lengths 0.2, 0.2, 0.105 m; centres of mass 0.1, 0.1, 0.07 m from the proximal
    joint; 4 kg each.

    **Arguments:**

    - `inertia`: `"point"` (default) treats each link as a point mass at its centre of
        mass, which is what the paper's printed metric (Eq. 9) does; `"rod"` adds the
        inertia `m l² / 12` of a uniform rod about its centre.
    - `lengths`, `com_offsets`, `masses`, `gravity`: override the paper's values
        (design studies; `gaitgeo.models.get_model("swing-leg", m3=...)` calls this).

    With point masses its metric equals the paper's closed form with the `c23`
    correction described in the project notes: the paper prints `l₁g₃c₃` in `m₁₂`
    where the kinematics give `l₁g₃c₂₃`.
    """
    lengths = jnp.asarray(lengths, dtype=float)
    masses = jnp.asarray(masses, dtype=float)
    if inertia == "point":
        inertias = jnp.zeros(3)
    elif inertia == "rod":
        inertias = masses * lengths**2 / 12.0
    else:
        raise ValueError(f"swing_leg(inertia=...) must be 'point' or 'rod', got {inertia!r}.")
    return PlanarChain(
        lengths,
        jnp.asarray(com_offsets, dtype=float),
        masses,
        inertias,
        joint_names=("hip", "knee", "ankle"),
        gravity=gravity,
    )


def _paper_swing_leg_metric(q: Config, params) -> Array:
    g1, g2, g3 = params["com_offsets"]
    l1, l2 = params["lengths"][0], params["lengths"][1]
    m1, m2, m3 = params["masses"]
    c2, c3, c23 = jnp.cos(q[1]), jnp.cos(q[2]), jnp.cos(q[1] + q[2])
    m11 = (
        m1 * g1**2
        + m2 * (l1**2 + g2**2 + 2 * l1 * g2 * c2)
        + m3 * (l1**2 + l2**2 + g3**2 + 2 * l1 * l2 * c2 + 2 * l1 * g3 * c23 + 2 * l2 * g3 * c3)
    )
    m12 = m2 * (g2**2 + l1 * g2 * c2) + m3 * (
        l2**2 + g3**2 + l1 * l2 * c2 + l1 * g3 * c23 + 2 * l2 * g3 * c3
    )
    m13 = m3 * (g3**2 + l1 * g3 * c23 + l2 * g3 * c3)
    m22 = m2 * g2**2 + m3 * (l2**2 + g3**2 + 2 * l2 * g3 * c3)
    m23 = m3 * (g3**2 + l2 * g3 * c3)
    m33 = m3 * g3**2 * jnp.ones_like(c2)
    return jnp.stack(
        [jnp.stack([m11, m12, m13]), jnp.stack([m12, m22, m23]), jnp.stack([m13, m23, m33])]
    )


def paper_swing_leg_metric() -> Metric:
    """The paper's printed swing-leg metric (Eq. 9) in closed form, with the `c23` correction.

    The same matrix as `swing_leg().metric` (point masses), written out term by term;
    a test checks the two agree to 1e-12. It evaluates about twice as fast as the
    generic chain, so benchmarks use it as "the paper's metric". Parameters
    (`lengths`, `com_offsets`, `masses`) are differentiable like any others.
    """
    return Metric(
        _paper_swing_leg_metric,
        {
            "lengths": jnp.asarray(SWING_LEG_LENGTHS),
            "com_offsets": jnp.asarray(SWING_LEG_COM_OFFSETS),
            "masses": jnp.asarray(SWING_LEG_MASSES),
        },
    )
