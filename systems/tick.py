"""The fused controller tick: the per-tick functions of systems/math and systems/multibody
in one compiled call, in the order the modular diagram runs them:

    bushing_wrenches_kernel      f, the measured contact wrenches (noiseless, unfiltered
                                 sensor only; else f is an input)
    tree_kinematics_packed       J, Jdot qdot, M, c, contact poses (eqs. 5, 16)
    estimate_grasp               object pose and twist (19)
    estimate_external_wrench     F (18)
    squeeze_command              f_ij, a_rel (15)
    internal_wrench_command      + the internal-wrench PI (when enabled)
    impedance_control            tau (20)-(22)

Why one call: a numba call checks every argument's type (about 0.1 us an array), and the
modular diagram spends more in port callbacks than in the math. The parameters therefore
travel as two packed arrays whose layouts (TICK_FLOATS, TICK_INTS) are declared here once;
TickModel.pack builds them from the same parameter objects the modular systems use
(CompiledTreeKinematics, SqueezeParams, ControlParams, CompiledBushingLaw).
"""

from __future__ import annotations

import numba

from systems.math import layout as L
from systems.math.estimation import estimate_external_wrench, estimate_grasp
from systems.math.impedance import impedance_control
from systems.math.squeeze import internal_wrench_command, squeeze_command
from systems.math.status import OK
from systems.multibody.bushing_law import bushing_wrenches_kernel
from systems.multibody.tree_kinematics import tree_kinematics_packed

TICK_FLOATS = L.Layout("tick parameters (float)", [
    ("tree_mf", ("tree_mf",)), ("p_OC", ("n", 3)), ("R_OC", ("n", 3, 3)), ("mass", (1,)),
    ("p_OG", (3,)), ("gravity", (3,)), ("k_P", (1,)), ("k_I", (1,)), ("target", ("pairs",)),
    ("row_P", ("m",)), ("row_I", ("m",)), ("other_target", ("other",)),
    ("M_o_inv", (6, 6)), ("F_star", (6,)), ("B_o", (6, 6)), ("K_o", (6, 6)), ("SpS", (6, 6)),
    ("S_perp", (6, "k")), ("B_j", ("nv", "nv")), ("K_j", ("nv", "nv")),
    ("M_j_inv", ("nv", "nv")), ("limit", ("nv",)), ("lambda2", (1,)),
    ("law_mf", ("law_mf",)), ("law_p_OC", ("law_n", 3)), ("law_R_OC", ("law_n", 3, 3)),
    ("law_constants", ("law_n", 12))])
(F_TREE_MF, F_P_OC, F_R_OC, F_MASS, F_P_OG, F_GRAVITY, F_KP, F_KI, F_TARGET, F_ROW_P,
 F_ROW_I, F_OTHER, F_MOINV, F_FSTAR, F_BO, F_KO, F_SPS, F_SPERP, F_BJ, F_KJ, F_MJINV,
 F_LIMIT, F_LAMBDA2, F_LAW_MF, F_LAW_POC, F_LAW_ROC, F_LAW_K) = range(27)

FLAGS = ("nv", "k", "internal", "projector_only", "has_M_j", "has_limit", "mode", "weighted",
         "priority_limits", "sensed", "obj_q", "obj_v")
TICK_INTS = L.Layout("tick parameters (int)", [
    ("tree_mi", ("tree_mi",)), ("hand", ("n",)), ("flags", (len(FLAGS),)),
    ("kin_offsets", (2 * len(L.ARM_KINEMATICS.names),)),
    ("est_offsets", (2 * len(L.GRASP_ESTIMATE.names),)),
    ("ctrl_offsets", (2 * len(L.CONTROL_OUTPUT.names),)),
    ("squeeze_offsets", (2 * len(L.SQUEEZE_COMMAND.names),)),
    ("law_robot_idx", ("law_x",)), ("law_mi", ("law_mi",)),
    ("law_hand", ("law_n",))])
(I_TREE_MI, I_HAND, I_FLAGS, I_KIN, I_EST, I_CTRL, I_SQ, I_LAW_IDX, I_LAW_MI,
 I_LAW_HAND) = range(10)
(FL_NV, FL_K, FL_INTERNAL, FL_PROJ, FL_HAS_MJ, FL_HAS_LIMIT, FL_MODE, FL_WEIGHTED,
 FL_PRIORITY, FL_SENSED, FL_OBJ_Q, FL_OBJ_V) = range(len(FLAGS))

TICK_OUTPUT = L.Layout("tick output", [
    ("kin", ("kin",)), ("est", ("est",)), ("F", (6,)), ("squeeze", ("squeeze",)),
    ("ctrl", ("ctrl",)), ("f", ("m",)), ("law_kin", ("law_kin",))])
O_KIN, O_EST, O_F, O_SQ, O_CTRL, O_WRENCH, O_LAW_KIN = range(7)


@numba.njit(cache=True)
def controller_tick(x_plant, x_arm, pose_des, q_des, z, P_f, fo, P_i, io, out, oo):
    """One tick into `out` (TICK_OUTPUT, offsets oo); P_f, P_i the packed parameters
    (TICK_FLOATS, TICK_INTS, offsets fo, io). f is measured from x_plant by the bushing
    law when flags.sensed, else read from out's f field. Returns a status (OK, or the first
    function's refusal, which the caller turns into its error)."""
    fl = L.field(P_i, io, I_FLAGS)
    n = L.field(P_i, io, I_HAND).shape[0]
    hand = L.field(P_i, io, I_HAND) != 0
    nv, k = fl[FL_NV], fl[FL_K]
    f = L.field(out, oo, O_WRENCH)
    if fl[FL_SENSED] != 0:
        ln = L.field(P_i, io, I_LAW_HAND).shape[0]
        code = bushing_wrenches_kernel(
            x_plant, L.field(P_i, io, I_LAW_IDX), L.field(P_i, io, I_LAW_MI),
            L.field(P_f, fo, F_LAW_MF), fl[FL_OBJ_Q], fl[FL_OBJ_V],
            L.field(P_f, fo, F_LAW_POC).reshape((ln, 3)),
            L.field(P_f, fo, F_LAW_ROC).reshape((ln, 3, 3)),
            L.field(P_f, fo, F_LAW_K).reshape((ln, 12)),
            L.field(P_i, io, I_LAW_HAND) != 0, L.field(out, oo, O_LAW_KIN), f)
        if code != OK:
            return code
    kin, ko = L.field(out, oo, O_KIN), L.field(P_i, io, I_KIN)
    est, eo = L.field(out, oo, O_EST), L.field(P_i, io, I_EST)
    # dynamics on, as a runtime bool (a literal True is a numba specialization of its own)
    tree_kinematics_packed(x_arm, L.field(P_i, io, I_TREE_MI),
                           L.field(P_f, fo, F_TREE_MF), kin, nv > 0)
    estimate_grasp(kin, ko, est, eo, hand, nv,
                   L.field(P_f, fo, F_P_OC).reshape((n, 3)),
                   L.field(P_f, fo, F_R_OC).reshape((n, 3, 3)))
    F = L.field(out, oo, O_F)
    estimate_external_wrench(est, eo, f, L.field(P_f, fo, F_MASS)[0],
                             L.field(P_f, fo, F_P_OG), L.field(P_f, fo, F_GRAVITY), F)
    sq, so = L.field(out, oo, O_SQ), L.field(P_i, io, I_SQ)
    code = squeeze_command(f, est, eo, hand, L.field(P_f, fo, F_KP)[0],
                           L.field(P_f, fo, F_KI)[0], L.field(P_f, fo, F_TARGET), z, sq, so)
    if code == OK and fl[FL_INTERNAL] != 0:
        code = internal_wrench_command(
            f, est, eo, hand, L.field(P_f, fo, F_ROW_P), L.field(P_f, fo, F_ROW_I),
            L.field(P_f, fo, F_OTHER), z, fl[FL_PROJ] != 0, sq, so)
    if code != OK:
        return code
    return impedance_control(
        kin, ko, est, eo, hand, nv, F, f, L.field(sq, so, L.SQ_A).reshape((n, 3)),
        L.field(sq, so, L.SQ_ALPHA).reshape((n, 3)), pose_des, q_des,
        L.field(P_f, fo, F_MOINV).reshape((6, 6)), L.field(P_f, fo, F_FSTAR),
        L.field(P_f, fo, F_BO).reshape((6, 6)),
        L.field(P_f, fo, F_KO).reshape((6, 6)),
        L.field(P_f, fo, F_SPS).reshape((6, 6)),
        L.field(P_f, fo, F_SPERP).reshape((6, k)),
        L.field(P_f, fo, F_BJ).reshape((nv, nv)),
        L.field(P_f, fo, F_KJ).reshape((nv, nv)),
        L.field(P_f, fo, F_MJINV).reshape((nv, nv)), fl[FL_HAS_MJ] != 0,
        L.field(P_f, fo, F_LIMIT), fl[FL_HAS_LIMIT] != 0,
        L.field(P_f, fo, F_LAMBDA2)[0], fl[FL_MODE], fl[FL_WEIGHTED] != 0,
        L.field(out, oo, O_CTRL), L.field(P_i, io, I_CTRL), fl[FL_PRIORITY] != 0)
