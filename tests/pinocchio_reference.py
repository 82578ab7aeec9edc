"""An independent model of a planar chain in Pinocchio (test-only reference).

The chain lives in Pinocchio's x-z plane: our y (up) is Pinocchio's z, so
gravity (Pinocchio: -z) points the same way. A rotation by ``phi`` about +y
maps the z axis to ``(sin phi, 0, cos phi)``: exactly our link direction
``e = (sin phi, cos phi)``, with clockwise-positive angles. Each joint is a
revolute joint about y placed at the previous link's end.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def build(params):
    model = pin.Model()
    parent = 0
    offset = 0.0
    for i, link in enumerate(params.links):
        placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, offset]))
        jid = model.addJoint(parent, pin.JointModelRY(), placement, f"joint{i + 1}")
        # inertia about the COM: the y entry is the planar one; x, z only need to be valid
        I = params.links[i].inertia
        inertia = pin.Inertia(link.mass, np.array([0.0, 0.0, link.com]),
                              np.diag([I + 1e-3, I, 1e-3]))
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        parent = jid
        offset = link.length
    model.gravity = pin.Motion(np.array([0.0, 0.0, -params.gravity, 0.0, 0.0, 0.0]))
    return model, model.createData()


def dynamics(model, data, theta, dtheta):
    """D, C dtheta and G in chain coordinates."""
    D = pin.crba(model, data, theta).copy()
    D = np.triu(D) + np.triu(D, 1).T
    G = pin.computeGeneralizedGravity(model, data, theta).copy()
    Cdq = pin.rnea(model, data, theta, dtheta, np.zeros_like(theta)) - G
    return D, Cdq, G
