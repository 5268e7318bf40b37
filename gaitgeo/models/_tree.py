"""A kinematic tree's dynamics on per-component arrays: forward kinematics, the
composite-rigid-body algorithm (`M`), recursive Newton–Euler (`τ`) and the
articulated-body algorithm (`q̈`), all in the world (base) frame, after Featherstone
(*Rigid Body Dynamics Algorithms*, 2008, ch. 5–7) and Pinocchio's world-frame variants.

**Layout.** Every 3-vector is a tuple of three scalars, every 3 x 3 matrix a tuple of
three row tuples, every spatial vector two 3-vectors, and every symmetric 6 x 6
(articulated) inertia its three 3 x 3 blocks. Under `jax.vmap` each scalar becomes one
array over the batch, so every operation is elementwise across the batch, which XLA's
CPU backend fuses into vectorised loops; the same algebra written with batched
`einsum`s of 3 x 3 and 6 x 6 blocks lowers to many tiny `dot` kernels, several times
slower. (With XLA:CPU's legacy fusion emitters, which `import gaitgeo` selects: the
new ones make these recursions exponential in the tree's depth; see
`gaitgeo/_xla_flags.py`.)

**Unrolled at trace time.** The tree (parents, joint kinds), the joint axes and the
joints' placement rotations are Python constants: the recursions are unrolled over the
joints, and every product with an exact `0.0` or `1.0` of a constant (an axis-aligned
joint, an un-rotated placement) is dropped while tracing, so an axis-aligned revolute
joint costs what its sparsity costs. Masses, centres of mass, inertias and placement
translations stay traced, hence differentiable.

**Outputs computed once.** Each recursion's output is stacked by `stack_once`, not a
plain `jnp.stack`: XLA's CPU fusion would fuse the whole recursion into a small stack,
re-evaluating it per output element without vectorising (see `selected`; 3-5x on the
6-joint leg).

A "scalar" below is a JAX array of shape `()` (a batch under `vmap`) or a Python
`float` constant; the helpers fold the constants.
"""

from collections.abc import Sequence
from typing import NamedTuple, TypeAlias

import jax.numpy as jnp
import numpy as np

Scalar: TypeAlias = object  # a JAX scalar array or a Python float constant
Vec: TypeAlias = tuple  # (x, y, z) scalars
Mat: TypeAlias = tuple  # three row Vecs


# -- scalars, folding exact constants --------------------------------------------------


def _const(x, value: float) -> bool:
    return isinstance(x, (int, float)) and x == value


def mul(a, b):
    if _const(a, 0.0) or _const(b, 0.0):
        return 0.0
    if _const(a, 1.0):
        return b
    if _const(b, 1.0):
        return a
    if _const(a, -1.0):
        return neg(b)
    if _const(b, -1.0):
        return neg(a)
    return a * b


def add(a, b):
    if _const(a, 0.0):
        return b
    if _const(b, 0.0):
        return a
    return a + b


def sub(a, b):
    if _const(b, 0.0):
        return a
    if _const(a, 0.0):
        return neg(b)
    return a - b


def neg(a):
    return -a


def total(terms) -> Scalar:
    out = 0.0
    for t in terms:
        out = add(out, t)
    return out


# -- 3-vectors and 3 x 3 matrices --------------------------------------------------------


def vadd(a: Vec, b: Vec) -> Vec:
    return tuple(add(x, y) for x, y in zip(a, b))


def vscale(a: Vec, s) -> Vec:
    return tuple(mul(x, s) for x in a)


def dot(a: Vec, b: Vec) -> Scalar:
    return total(mul(x, y) for x, y in zip(a, b))


def cross(a: Vec, b: Vec) -> Vec:
    return (
        sub(mul(a[1], b[2]), mul(a[2], b[1])),
        sub(mul(a[2], b[0]), mul(a[0], b[2])),
        sub(mul(a[0], b[1]), mul(a[1], b[0])),
    )


def matvec(m: Mat, v: Vec) -> Vec:
    return tuple(dot(row, v) for row in m)


def tmatvec(m: Mat, v: Vec) -> Vec:
    """`mᵀ v`."""
    return tuple(total(mul(m[k][i], v[k]) for k in range(3)) for i in range(3))


def matmul(a: Mat, b: Mat) -> Mat:
    return tuple(
        tuple(total(mul(a[i][k], b[k][j]) for k in range(3)) for j in range(3)) for i in range(3)
    )


def congruence(r: Mat, s: Mat) -> Mat:
    """`r s rᵀ` for a symmetric `s` (its upper triangle computed, mirrored)."""
    rs = matmul(r, s)
    out = [[None] * 3 for _ in range(3)]
    for i in range(3):
        for j in range(i, 3):
            out[i][j] = out[j][i] = dot(rs[i], r[j])
    return tuple(tuple(row) for row in out)


IDENTITY: Mat = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
ZERO: Vec = (0.0, 0.0, 0.0)


def constant_mat(m) -> Mat:
    """A numpy 3 x 3 matrix as Python float constants (exact 0 and 1 kept exact)."""
    return tuple(tuple(float(m[i][j]) for j in range(3)) for i in range(3))


def rotation_about(axis: Vec, c, s) -> Mat:
    """Rodrigues' rotation by the angle of cosine `c` and sine `s` about the constant
    unit `axis` (Python floats): the axis's products are folded while tracing, so an
    axis-aligned joint's rotation is its four non-trivial entries."""
    x, y, z = axis
    C = 1.0 - c

    def entry(diag, sym, skew):  # diag*c + sym*C + skew*s, sym and skew constants
        return add(add(mul(diag, c), mul(sym, C)), mul(skew, s))

    return (
        (
            entry(1.0, x * x, 0.0) if x * x != 1.0 else 1.0,
            entry(0.0, x * y, -z),
            entry(0.0, x * z, y),
        ),
        (
            entry(0.0, y * x, z),
            entry(1.0, y * y, 0.0) if y * y != 1.0 else 1.0,
            entry(0.0, y * z, -x),
        ),
        (
            entry(0.0, z * x, -y),
            entry(0.0, z * y, x),
            entry(1.0, z * z, 0.0) if z * z != 1.0 else 1.0,
        ),
    )


# -- spatial vectors (angular part first, about the world origin) -----------------------


class Motion(NamedTuple):
    """A spatial motion `(ω, v_O)`: angular velocity and the velocity of the body point
    at the world origin."""

    w: Vec
    v: Vec

    def __add__(self, other):
        return Motion(vadd(self.w, other.w), vadd(self.v, other.v))

    def scale(self, s) -> "Motion":
        return Motion(vscale(self.w, s), vscale(self.v, s))

    def cross(self, other: "Motion") -> "Motion":
        """`self ×ₘ other`."""
        return Motion(cross(self.w, other.w), vadd(cross(self.w, other.v), cross(self.v, other.w)))

    def cross_force(self, f: "Force") -> "Force":
        """`self ×* f`."""
        return Force(vadd(cross(self.w, f.n), cross(self.v, f.f)), cross(self.w, f.f))


class Force(NamedTuple):
    """A spatial force `(n_O, f)`: moment about the world origin and force."""

    n: Vec
    f: Vec

    def __add__(self, other):
        return Force(vadd(self.n, other.n), vadd(self.f, other.f))

    def scale(self, s) -> "Force":
        return Force(vscale(self.n, s), vscale(self.f, s))

    def apply(self, m: Motion) -> Scalar:
        """`fᵀ m`, the power of this force on a motion (a motion subspace's `Sᵀ f`)."""
        return add(dot(self.n, m.w), dot(self.f, m.v))


class Inertia(NamedTuple):
    """A symmetric spatial (or articulated) inertia `[[A, B], [Bᵀ, C]]` acting on
    `(ω, v_O)`: `n = A ω + B v`, `f = Bᵀ ω + C v`."""

    A: Mat
    B: Mat
    C: Mat

    def __matmul__(self, m: Motion) -> Force:
        return Force(
            vadd(matvec(self.A, m.w), matvec(self.B, m.v)),
            vadd(tmatvec(self.B, m.w), matvec(self.C, m.v)),
        )

    def __add__(self, other):
        return Inertia(*(_madd(a, b) for a, b in zip(self, other)))

    def minus_outer(self, u: Force, s) -> "Inertia":
        """`self − s u uᵀ` (the articulated-body update, `s = 1/D`)."""
        n, f = u.n, u.f
        return Inertia(
            _sym_minus(self.A, n, n, s),
            tuple(
                tuple(sub(self.B[i][j], mul(mul(n[i], f[j]), s)) for j in range(3))
                for i in range(3)
            ),
            _sym_minus(self.C, f, f, s),
        )


def _madd(a: Mat, b: Mat) -> Mat:
    return tuple(tuple(add(x, y) for x, y in zip(ra, rb)) for ra, rb in zip(a, b))


def _sym_minus(m: Mat, a: Vec, b: Vec, s) -> Mat:
    out = [[None] * 3 for _ in range(3)]
    for i in range(3):
        for j in range(i, 3):
            out[i][j] = out[j][i] = sub(m[i][j], mul(mul(a[i], b[j]), s))
    return tuple(tuple(row) for row in out)


def _skew(h: Vec) -> Mat:
    x, y, z = h
    return ((0.0, neg(z), y), (z, 0.0, neg(x)), (neg(y), x, 0.0))


def body_inertia(mass, com: Vec, inertia_com: Mat) -> Inertia:
    """The spatial inertia about the world origin of a body of `mass` with centre of
    mass `com` and rotational inertia `inertia_com` about it (both in the world)."""
    h = vscale(com, mass)
    cc = dot(com, com)
    io = tuple(
        tuple(
            add(inertia_com[i][j], mul(mass, sub(cc if i == j else 0.0, mul(com[i], com[j]))))
            for j in range(3)
        )
        for i in range(3)
    )
    m = mass
    return Inertia(io, _skew(h), ((m, 0.0, 0.0), (0.0, m, 0.0), (0.0, 0.0, m)))


# -- the tree ------------------------------------------------------------------------------


class Tree(NamedTuple):
    """The static part of a kinematic tree: Python constants, hashed with the model.

    Joint `i` hangs from joint `parents[i]` (−1: the base), is `revolute[i]` (else
    prismatic) along or about the unit `axes[i]` (its own frame), placed at
    `placements[i]` (a rotation) in its parent's frame.
    """

    parents: tuple[int, ...]
    revolute: tuple[bool, ...]
    axes: tuple[Vec, ...]
    placements: tuple[Mat, ...]


class Bodies(NamedTuple):
    """The traced part: placement translations `(n, 3)`, masses `(n,)`, centres of
    mass `(n, 3)` and rotational inertias about them `(n, 3, 3)`, in each joint's frame."""

    translations: object
    masses: object
    coms: object
    inertias: object


class Kinematics(NamedTuple):
    """Per joint, in the world: rotation of its frame after the motion, its origin, and
    its motion subspace `S` (a `Motion`: `(a, o × a)` for a revolute joint of world axis
    `a` through `o`, `(0, a)` for a prismatic one)."""

    rotations: list
    origins: list
    subspaces: list


def _vec(x) -> Vec:
    return (x[0], x[1], x[2])


def _mat(x) -> Mat:
    return tuple((x[i, 0], x[i, 1], x[i, 2]) for i in range(3))


def _trig(q):
    """`cos q` and `sin q`, each joint's once: through a product with the identity,
    which XLA does not fuse into (and so recompute in) each of their consumers."""
    n = q.shape[0]
    trig = jnp.concatenate([jnp.cos(q), jnp.sin(q)])
    both = jnp.matmul(trig, jnp.eye(2 * n, dtype=q.dtype), precision="highest")
    return both[:n], both[n:]


def kinematics(tree: Tree, bodies: Bodies, q) -> Kinematics:
    """Forward kinematics over the tree, parents first."""
    rotations, origins, subspaces = [], [], []
    cos, sin = _trig(q)
    for i, parent in enumerate(tree.parents):
        r_par = IDENTITY if parent < 0 else rotations[parent]
        p_par = ZERO if parent < 0 else origins[parent]
        r0 = matmul(r_par, tree.placements[i])
        o = vadd(p_par, matvec(r_par, _vec(bodies.translations[i])))
        a = matvec(r0, tree.axes[i])
        if tree.revolute[i]:
            r, s = matmul(r0, rotation_about(tree.axes[i], cos[i], sin[i])), Motion(a, cross(o, a))
        else:
            r, o, s = r0, vadd(o, vscale(a, q[i])), Motion(ZERO, a)
        rotations.append(r)
        origins.append(o)
        subspaces.append(s)
    return Kinematics(rotations, origins, subspaces)


def frame_arrays(kin: Kinematics, dtype) -> tuple:
    """The joint frames' rotations `(n, 3, 3)` and origins `(n, 3)` as arrays."""
    rot = jnp.stack([as_array(r, dtype) for r in kin.rotations])
    pos = jnp.stack([as_array(p, dtype) for p in kin.origins])
    return rot, pos


def world_inertias(kin: Kinematics, bodies: Bodies) -> list[Inertia]:
    out = []
    for i, (r, o) in enumerate(zip(kin.rotations, kin.origins)):
        com = vadd(o, matvec(r, _vec(bodies.coms[i])))
        out.append(body_inertia(bodies.masses[i], com, congruence(r, _mat(bodies.inertias[i]))))
    return out


def _ancestors(parents: Sequence[int], i: int) -> list[int]:
    out = []
    j = parents[i]
    while j >= 0:
        out.append(j)
        j = parents[j]
    return out


def _velocities(
    tree: Tree, kin: Kinematics, qd, base: Motion | None = None
) -> tuple[list[Motion], list[Motion]]:
    """Body velocities `v_i = v_parent + S_i q̇_i` (the base moving at `base`, or fixed)
    and the bias accelerations `c_i = v_i ×ₘ S_i q̇_i` (`Ṡ_i q̇_i`: `S_i` is fixed in
    body `i`)."""
    vel, bias = [], []
    for i, parent in enumerate(tree.parents):
        sq = kin.subspaces[i].scale(qd[i])
        if parent >= 0:
            v = vel[parent] + sq
        else:
            v = sq if base is None else base + sq
        vel.append(v)
        bias.append(v.cross(sq))
    return vel, bias


def _base_acceleration(gravity) -> Motion:
    """Gravity as an upward acceleration of the base (Featherstone's trick), or none."""
    if gravity is None:
        return Motion(ZERO, ZERO)
    return Motion(ZERO, tuple(neg(g) for g in _vec(gravity)))


def mass_matrix(tree: Tree, bodies: Bodies, q):
    """`M(q)` by the composite-rigid-body algorithm, `(n, n)`."""
    kin = kinematics(tree, bodies, q)
    composite = world_inertias(kin, bodies)
    n = len(tree.parents)
    for i in reversed(range(n)):
        p = tree.parents[i]
        if p >= 0:
            composite[p] = composite[p] + composite[i]
    entries = [[0.0] * n for _ in range(n)]  # zero between unrelated branches
    for i in range(n):
        f = composite[i] @ kin.subspaces[i]
        entries[i][i] = f.apply(kin.subspaces[i])
        for j in _ancestors(tree.parents, i):
            entries[i][j] = entries[j][i] = f.apply(kin.subspaces[j])
    return stack_once([x for row in entries for x in row], q.dtype).reshape(n, n)


def inverse_dynamics(tree: Tree, bodies: Bodies, q, qd, qdd, gravity):
    """`τ = M q̈ + C q̇ + G` by recursive Newton–Euler, `(n,)`. `qd` and `qdd` may be
    `None` (zero, folded away: `inverse_dynamics(..., None, None, g)` is `G(q)`), and
    `gravity` the world gravity vector or `None`."""
    kin = kinematics(tree, bodies, q)
    tau, _ = _newton_euler(
        tree, kin, world_inertias(kin, bodies), qd, qdd, None, _base_acceleration(gravity), {}
    )
    return stack_once(tau, q.dtype)


def _newton_euler(tree: Tree, kin: Kinematics, inertias, qd, qdd, v0, a0: Motion, external):
    """The recursive Newton–Euler passes: joint torques (a list) and the force the
    bodies hanging from the base exert on it (about the origin), for a base moving at
    `v0` (`None`: fixed) with acceleration `a0` (gravity folded in), and `external`
    forces `{body: Force}` acting on the bodies."""
    n = len(tree.parents)
    qd = [0.0] * n if qd is None else qd
    qdd = [0.0] * n if qdd is None else qdd
    vel, bias = _velocities(tree, kin, qd, v0)
    acc, forces = [], []
    for i, parent in enumerate(tree.parents):
        a = (a0 if parent < 0 else acc[parent]) + bias[i] + kin.subspaces[i].scale(qdd[i])
        acc.append(a)
        f = (inertias[i] @ a) + vel[i].cross_force(inertias[i] @ vel[i])
        forces.append(f + external[i].scale(-1.0) if i in external else f)
    tau = [None] * n
    on_base = Force(ZERO, ZERO)
    for i in reversed(range(n)):
        tau[i] = forces[i].apply(kin.subspaces[i])
        p = tree.parents[i]
        if p >= 0:
            forces[p] = forces[p] + forces[i]
        else:
            on_base = on_base + forces[i]
    return tau, on_base


def floating_inverse_dynamics(
    tree: Tree, bodies: Bodies, base: Inertia, kin: Kinematics, qd, qdd, v0: Motion, a0: Motion
):
    """Floating-base recursive Newton–Euler in the base's own frame at this instant, on
    the kinematics `kin` of the joint angles: the base (spatial inertia `base`) moves at
    `v0` with spatial acceleration `a0` (gravity folded in: `a0 − g`), no external force
    acts. `(base wrench, τ)`: the wrench the base needs (`Force`, about its origin) and
    the joint torques (a list). Forces on the bodies enter through
    [`external_torques`][], as the passes are linear in them."""
    tau, on_base = _newton_euler(tree, kin, world_inertias(kin, bodies), qd, qdd, v0, a0, {})
    wrench = (base @ a0) + v0.cross_force(base @ v0) + on_base
    return wrench, tau


def external_torques(tree: Tree, kin: Kinematics, external) -> tuple[list, Force]:
    """What forces `external` `{body: Force}` (base frame, about its origin) acting on
    the bodies take off the recursive Newton–Euler's answer: the joint torques
    `S_iᵀ Σ_{j ⪰ i} f_j` over each joint's subtree (a list; `0.0` where none acts) and
    their sum, the force the base no longer has to supply."""
    n = len(tree.parents)
    below = [external.get(i) for i in range(n)]
    tau = [0.0] * n
    on_base = Force(ZERO, ZERO)
    for i in reversed(range(n)):
        f = below[i]
        if f is None:
            continue
        tau[i] = f.apply(kin.subspaces[i])
        p = tree.parents[i]
        if p >= 0:
            below[p] = f if below[p] is None else below[p] + f
        else:
            on_base = on_base + f
    return tau, on_base


def forward_dynamics(tree: Tree, bodies: Bodies, q, qd, tau, gravity, armature=None):
    """`q̈ = M⁻¹ (τ − C q̇ − G)` by the articulated-body algorithm, `(n,)`, without
    forming `M`. `tau` may be `None` (zero), `gravity` `None` (off) and `armature` a
    per-joint `(n,)` array added to the diagonal of `M` (rotors behind gearboxes)."""
    kin = kinematics(tree, bodies, q)
    articulated = world_inertias(kin, bodies)
    n = len(tree.parents)
    vel, bias = _velocities(tree, kin, qd)
    bias_force = [vel[i].cross_force(articulated[i] @ vel[i]) for i in range(n)]
    U, D_inv, u = [None] * n, [None] * n, [None] * n
    for i in reversed(range(n)):
        s = kin.subspaces[i]
        U[i] = articulated[i] @ s
        d = U[i].apply(s)
        if armature is not None:
            d = add(d, armature[i])
        D_inv[i] = 1.0 / d
        u[i] = sub(0.0 if tau is None else tau[i], bias_force[i].apply(s))
        p = tree.parents[i]
        if p >= 0:
            ia = articulated[i].minus_outer(U[i], D_inv[i])
            pa = bias_force[i] + (ia @ bias[i]) + U[i].scale(mul(u[i], D_inv[i]))
            articulated[p] = articulated[p] + ia
            bias_force[p] = bias_force[p] + pa
    base = _base_acceleration(gravity)
    acc, qdd = [None] * n, [None] * n
    for i, parent in enumerate(tree.parents):
        a = (base if parent < 0 else acc[parent]) + bias[i]
        qdd[i] = mul(sub(u[i], U[i].apply(a)), D_inv[i])
        acc[i] = a + kin.subspaces[i].scale(qdd[i])
    return stack_once(qdd, q.dtype)


_CONCAT_UNFUSED = 9  # XLA:CPU fuses no concatenation of more than 8 operands
# Beyond this many values a plain stack (unfused, more than eight operands) is cheaper
# than the selection's product, whose cost grows as its square: measured on the G1
# legs, 12 accelerations are faster selected (1.44 against 1.61 us per state, and their
# JVP 3.4 against 4.2 us), the 144 entries of M plainly stacked (0.67 against 1.9 us).
_SELECTED_MAX = 16


def _selection(k: int, width: int, dtype):
    sel = np.zeros((width, k))
    sel[:k, :k] = np.eye(k)
    return jnp.asarray(sel, dtype)


def selected(arrs):
    """`jnp.stack(arrs)` (scalar arrays of one dtype), each computed once and in its
    own vectorised loop.

    XLA's CPU fusion fuses the producers of a concatenation of at most eight operands
    into it, and that fusion evaluates, for each output element, its operand's whole
    expression in a branch, unvectorised: the 6-joint articulated-body algorithm spent
    over half its time in the one fusion that stacked its six accelerations. Of more
    than eight operands it fuses neither the producers nor the concatenation itself.
    The stack is therefore padded to nine operands (repeats of the first) and the
    padding dropped by a product with a constant selection matrix (~40 ns per row);
    a slice would not do, the simplifier turns it back into the operands. Inside a
    loop body the simplifier does split the product (a dot of a concatenation), and
    the values are fused again into each consumer: in the Runge–Kutta stage loop the
    6-joint right-hand side costs 2-3x its standalone time (`benchmarks/README.md`,
    eighth session)."""
    k = len(arrs)
    width = max(k, _CONCAT_UNFUSED)
    padded = jnp.stack(list(arrs) + [arrs[0]] * (width - k))
    # Exact in any precision, so a GPU's reduced-precision float32 products are ruled out.
    return jnp.matmul(padded, _selection(k, width, padded.dtype), precision="highest")


def stack_once(values, dtype):
    """The output `jnp.stack(values)` of a recursion (scalars or constants), each
    value computed once (`selected`)."""
    arrs = [jnp.asarray(x, dtype) for x in values]
    if len(arrs) > _SELECTED_MAX:
        return jnp.stack(arrs)
    return selected(arrs)


def as_array(x, dtype):
    """A `Vec` `(3,)` or `Mat` `(3, 3)` of scalars as one array."""
    if isinstance(x[0], tuple):
        return jnp.stack([as_array(row, dtype) for row in x])
    return jnp.stack([jnp.asarray(c, dtype) for c in x])
