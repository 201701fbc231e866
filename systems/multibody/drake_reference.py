"""Drake's own calls for the quantities systems/multibody compiles: the "drake" backend of
ArmKinematics and HandWrenchSensor, and the oracle tests/test_multibody.py checks the
compiled forms against. Each takes a plant context already at the state of interest.

Drake returns spatial vectors as [angular; linear]; they are reordered here, once, to the
paper's [linear; angular].
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from systems.math.grasp import contact_rows


def arm_kinematics(plant, plant_context, frames, hand_flags):
    """(p (n, 3), R (n, 3, 3), J (m, nv), Jdot_v (m,), M (nv, nv), c (nv,)) of the contact
    frames, as tree_kinematics computes them: J and Jdot v rows [v; w] for a hand (6),
    v for a finger (3), about each frame's origin, in the world frame (eq. 5); M (eq. 16);
    c = C(q, v) v - tau_g(q) = CalcBiasTerm - CalcGravityGeneralizedForces (Drake writes
    M vdot + C v = tau_g + tau)."""
    world = plant.world_frame()
    zero = np.zeros(3)
    nv = plant.num_velocities()
    m = int(contact_rows(np.array(hand_flags, dtype=np.bool_))[1])
    p, R = np.zeros((len(frames), 3)), np.zeros((len(frames), 3, 3))
    J, Jdv = np.zeros((m, nv)), np.zeros(m)
    row = 0
    for i, (frame, hand) in enumerate(zip(frames, hand_flags)):
        X = frame.CalcPoseInWorld(plant_context)
        p[i], R[i] = X.translation(), X.rotation().matrix()
        J_V = plant.CalcJacobianSpatialVelocity(plant_context, JacobianWrtVariable.kV, frame,
                                                zero, world, world)
        bias = plant.CalcBiasSpatialAcceleration(plant_context, JacobianWrtVariable.kV,
                                                 frame, zero, world, world)
        J[row:row + 3] = J_V[3:]
        Jdv[row:row + 3] = bias.translational()
        if hand:
            J[row + 3:row + 6] = J_V[:3]
            Jdv[row + 3:row + 6] = bias.rotational()
        row += 6 if hand else 3
    M = plant.CalcMassMatrix(plant_context)
    c = plant.CalcBiasTerm(plant_context) - plant.CalcGravityGeneralizedForces(plant_context)
    return p, R, J, Jdv, M, c


def bushing_wrench_on_object(bushing, plant_context):
    """(force, moment about the hand frame origin Ao), both in N / N m in the world frame,
    that the bushing applies on the object.

    The bushing's forces on A and on C act at one point, so the wrench on the object about
    Ao is minus Drake's F_A_A (the wrench on the hand about Ao), rotated to the world: one
    call and no shift. tests/test_systems.py checks it against F_C_C rotated and shifted
    to Ao."""
    F_A_A = bushing.CalcBushingSpatialForceOnFrameA(plant_context)
    R_WA = bushing.frameA().CalcRotationMatrixInWorld(plant_context).matrix()
    return -(R_WA @ F_A_A.translational()), -(R_WA @ F_A_A.rotational())


def bushing_wrenches_on_object(bushings, hand_flags, plant_context) -> np.ndarray:
    """f (paper ordering): [force; moment] per hand bushing, force per finger bushing."""
    rows = []
    for bushing, hand in zip(bushings, hand_flags):
        force, moment = bushing_wrench_on_object(bushing, plant_context)
        rows += [force, moment] if hand else [force]
    return np.concatenate(rows)
