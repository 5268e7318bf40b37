"""An independent simulator: a planner's torques played open loop in MuJoCo.

The chain is written as MJCF from the `PlanarChain`'s own parameters (hinges about
`+y`, links along `−z` at zero angle, a point mass or a rod inertia at each centre of
mass, no geoms, so no contacts), and MuJoCo integrates it with its own dynamics code
(RK4, a fine fixed step). The torques are gaitgeo's inverse dynamics along the
planned trajectory, held over each step at their value at the step's midpoint. How far
the simulated motion drifts from the plan checks gaitgeo's model and inverse dynamics
against code nobody here wrote.
"""

import jax
import jax.numpy as jnp
import numpy as np

from ..models._base import inverse_dynamics
from ..models.chain import PlanarChain
from .trajectory import AbstractTrajectory


def _import_mujoco():
    try:
        import mujoco
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "gaitgeo.simulate_mujoco needs MuJoCo: pip install 'gaitgeo[sim]' (or `mujoco`)."
        ) from e
    return mujoco


def chain_mjcf(chain, *, timestep: float = 1e-4) -> str:
    """The MJCF text of a [`gaitgeo.models.PlanarChain`][] (RK4 at `timestep` s).

    Joint `i` is a hinge about `+y` at the proximal end of link `i`; at zero angle every
    link points along `−z`, so MuJoCo's joint angles are the chain's relative angles.
    Link `i`'s mass sits at `g_i` along it with moment of inertia `I_i` about `y` (and
    about `x`, which a planar motion never turns, so that the principal moments satisfy
    MuJoCo's triangle inequality); 1e-12 kg m² where the chain has point masses, since
    MuJoCo needs positive inertias.
    """

    if not isinstance(chain, PlanarChain):
        raise TypeError(f"chain_mjcf writes PlanarChain models, got {type(chain).__name__}.")
    lengths, coms, masses, inertias = (
        [float(x) for x in np.asarray(a, float)]  # Python floats: repr() is plain text
        for a in (chain.lengths, chain.com_offsets, chain.masses, chain.inertias)
    )
    g = float(chain.gravity)
    body, close = [], []
    offset = 0.0
    for i, name in enumerate(chain.joint_names):
        iy = max(inertias[i], 1e-12)
        body.append(
            f'<body name="link{i + 1}" pos="0 0 {-offset!r}">'
            f'<joint name="{name}" type="hinge" axis="0 1 0"/>'
            f'<inertial pos="0 0 {-coms[i]!r}" mass="{masses[i]!r}" '
            f'diaginertia="{iy!r} {iy!r} 1e-12"/>'
        )
        close.append("</body>")
        offset = lengths[i]
    motors = "".join(
        f'<motor joint="{name}" gear="1" ctrllimited="false"/>' for name in chain.joint_names
    )
    return (
        '<mujoco model="gaitgeo_chain"><compiler angle="radian" inertiafromgeom="false"/>'
        f'<option timestep="{timestep!r}" gravity="0 0 {-g!r}" integrator="RK4"/>'
        f"<worldbody>{''.join(body)}{''.join(close)}</worldbody>"
        f"<actuator>{motors}</actuator></mujoco>"
    )


def simulate_mujoco(chain, trajectory: AbstractTrajectory, *, torque=None, timestep=1e-4):
    """Play `trajectory`'s torques open loop in MuJoCo, from its initial state.

    **Arguments:**

    - `chain`: a [`gaitgeo.models.PlanarChain`][] (the model the torques are for, and
        the one written as MJCF).
    - `trajectory`: any gaitgeo trajectory (geodesic, Jacobi, spline, ...).
    - `torque`: `torque(t) -> (n,)` to apply instead; default: gaitgeo's inverse
        dynamics (gravity included) along the trajectory.
    - `timestep`: MuJoCo's RK4 step (s).

    **Returns:** `(t, q_sim, q_plan)`, NumPy arrays at every step, so that
    `abs(q_sim − q_plan).max()` is the drift.
    """
    mujoco = _import_mujoco()
    model = mujoco.MjModel.from_xml_string(chain_mjcf(chain, timestep=timestep))
    data = mujoco.MjData(model)
    T = float(trajectory.duration)
    steps = int(round(T / timestep))
    t = np.arange(steps + 1) * timestep
    mid = jnp.asarray((np.arange(steps) + 0.5) * timestep)
    if torque is None:

        def torque_at(s):
            q, qd, qdd, _ = trajectory.derivatives(s)
            return inverse_dynamics(chain, q, qd, qdd)

    else:
        torque_at = torque
    taus = np.asarray(jax.jit(jax.vmap(torque_at))(mid))
    q0, qd0, _, _ = trajectory.derivatives(jnp.zeros((), jnp.result_type(trajectory.duration)))
    data.qpos[:] = np.asarray(q0)
    data.qvel[:] = np.asarray(qd0)
    q_sim = np.empty((steps + 1, chain.n_joints))
    q_sim[0] = data.qpos
    for k in range(steps):
        data.ctrl[:] = taus[k]
        mujoco.mj_step(model, data)
        q_sim[k + 1] = data.qpos
    q_plan = np.asarray(jax.jit(jax.vmap(trajectory.position))(jnp.asarray(t)))
    return t, q_sim, q_plan
