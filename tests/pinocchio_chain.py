"""A gaitgeo planar chain as a Pinocchio model (the tests' and benchmarks' reference)."""

import numpy as np
import pinocchio as pin


def pinocchio_chain(chain):
    """The same planar chain in Pinocchio: revolute joints about y, links along −z."""
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, 0.0, -float(chain.gravity), 0.0, 0.0, 0.0]))
    parent = 0
    lengths = np.asarray(chain.lengths)
    for i in range(chain.n_joints):
        offset = np.zeros(3) if i == 0 else np.array([0.0, 0.0, -lengths[i - 1]])
        jid = model.addJoint(parent, pin.JointModelRY(), pin.SE3(np.eye(3), offset), f"j{i}")
        iyy = float(chain.inertias[i])
        inertia = pin.Inertia(
            float(chain.masses[i]),
            np.array([0.0, 0.0, -float(chain.com_offsets[i])]),
            np.diag([iyy, iyy, 1e-3]),
        )
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        parent = jid
    return model, model.createData()
