"""The fused controller tick: the per-tick functions of systems/math and systems/multibody
in one compiled call, in the order the modular diagram runs them:

    tree_kinematics_packed       J, Jdot qdot, M, c, contact poses (eqs. 5, 16), unless
                                 the kinematics come in (kinematics: drake)
    estimate_grasp               object pose and twist (19)
    estimate_external_wrench     F (18), or with an object-state filter (estimator: ekf)
    object_filter_step           the filter's pose, twist and F in place of (19), (18)
    squeeze_command              f_ij, a_rel (15)
    internal_wrench_command      + the internal-wrench PI (when enabled)
    impedance_control            tau (20)-(22)

and with an F/T fault monitor, first monitor_classify / monitor_action /
monitor_checked_wrench on the received wrenches (the estimators, the PI and the law use
the checked ones) and monitor_commands before the law (math.sensor_monitor: the same
functions SensorFaultMonitor runs; its state update, monitor_update, runs in the
system's discrete update).

Why one call: a numba call checks every argument's type (about 0.1 us an array), and the
modular diagram spends more in port callbacks than in the math. The parameters therefore
travel as two packed arrays whose layouts (TICK_FLOATS, TICK_INTS, FLAGS) are declared here
once; every index the compiled code uses is derived from them by name (`Layout.indices`),
and TickModel.pack (systems/control_stack.py) fills them by name from the same parameter
objects the modular systems use (CompiledTreeKinematics, SqueezeParams, ControlParams).
The measured hand wrenches are an input: the F/T sensor is the robot's (the world side of
the boundary), not the controller's.
"""

from __future__ import annotations

import numba
import numpy as np

from systems.math import layout as L
from systems.math.estimation import estimate_external_wrench, estimate_grasp
from systems.math.impedance import impedance_control
from systems.math.object_filter import FILTER_STATE, object_filter_step
from systems.math.sensor_monitor import (
    MONITOR_STATE,
    monitor_action,
    monitor_checked_wrench,
    monitor_classify,
    monitor_commands,
)
from systems.math.squeeze import (integral_next, internal_wrench_command,
                                  squeeze_command)
from systems.math.status import NOT_FINITE, OK, SENSOR_FAULT_STOP
from systems.multibody.tree_kinematics import tree_kinematics_packed

TICK_FLOATS = L.Layout("tick parameters (float)", [
    ("tree_mf", ("tree_mf",)), ("p_OC", ("n", 3)), ("R_OC", ("n", 3, 3)), ("mass", (1,)),
    ("p_OG", (3,)), ("gravity", (3,)), ("k_P", (1,)), ("k_I", (1,)), ("target", ("pairs",)),
    ("row_P", ("m",)), ("row_I", ("m",)), ("other_target", ("other",)),
    ("M_o_inv", (6, 6)), ("F_star", (6,)), ("B_o", (6, 6)), ("K_o", (6, 6)), ("SpS", (6, 6)),
    ("S_perp", (6, "k")), ("B_j", ("nv", "nv")), ("K_j", ("nv", "nv")),
    ("M_j_inv", ("nv", "nv")), ("limit", ("nv",)), ("lambda2", (1,)),
    ("jump_limit", ("monitored",)), ("filter", ("filter",)), ("integral_period", (1,)),
    ("integral_limit", (1,))])
(F_TREE_MF, F_P_OC, F_R_OC, F_MASS, F_P_OG, F_GRAVITY, F_KP, F_KI, F_TARGET, F_ROW_P,
 F_ROW_I, F_OTHER, F_MOINV, F_FSTAR, F_BO, F_KO, F_SPS, F_SPERP, F_BJ, F_KJ, F_MJINV,
 F_LIMIT, F_LAMBDA2, F_JUMP, F_FILTER, F_IPERIOD, F_ILIMIT) = TICK_FLOATS.indices(
    "tree_mf", "p_OC", "R_OC", "mass", "p_OG", "gravity", "k_P", "k_I", "target", "row_P",
    "row_I", "other_target", "M_o_inv", "F_star", "B_o", "K_o", "SpS", "S_perp", "B_j", "K_j",
    "M_j_inv", "limit", "lambda2", "jump_limit", "filter", "integral_period",
    "integral_limit")

# The integer switches of one stack, one entry each (kin_given: the kinematics come in;
# monitor: an F/T fault monitor, with its policy and hold_ticks; ekf: the object-state
# filter in place of (19), (18)).
FLAGS = L.Layout("tick flags", [(name, (1,)) for name in (
    "nv", "k", "internal", "projector_only", "has_M_j", "has_limit", "mode", "weighted",
    "priority_limits", "kin_given", "monitor", "policy", "hold_ticks", "ekf")])
(FL_NV, FL_K, FL_INTERNAL, FL_PROJ, FL_HAS_MJ, FL_HAS_LIMIT, FL_MODE, FL_WEIGHTED,
 FL_PRIORITY, FL_KIN_GIVEN, FL_MONITOR, FL_POLICY, FL_HOLD_TICKS, FL_EKF) = FLAGS.indices(
    "nv", "k", "internal", "projector_only", "has_M_j", "has_limit", "mode", "weighted",
    "priority_limits", "kin_given", "monitor", "policy", "hold_ticks", "ekf")

TICK_INTS = L.Layout("tick parameters (int)", [
    ("tree_mi", ("tree_mi",)), ("hand", ("n",)), ("flags", (len(FLAGS.names),)),
    ("kin_offsets", (2 * len(L.ARM_KINEMATICS.names),)),
    ("est_offsets", (2 * len(L.GRASP_ESTIMATE.names),)),
    ("ctrl_offsets", (2 * len(L.CONTROL_OUTPUT.names),)),
    ("squeeze_offsets", (2 * len(L.SQUEEZE_COMMAND.names),)),
    ("monitor_rows", ("monitored", "n", 2)),
    ("monitor_offsets", ("monitored", 2 * len(MONITOR_STATE.names))),
    ("filter_offsets", ("filtered", "filter_offsets")),
    ("filter_state_offsets", ("filtered", 2 * len(FILTER_STATE.names)))])
I_TREE_MI, I_HAND, I_FLAGS, I_KIN, I_EST, I_CTRL, I_SQ, I_MON_ROWS, I_MON, I_FILTER, \
    I_FILTER_STATE = TICK_INTS.indices(
        "tree_mi", "hand", "flags", "kin_offsets", "est_offsets", "ctrl_offsets",
        "squeeze_offsets", "monitor_rows", "monitor_offsets", "filter_offsets",
        "filter_state_offsets")

# f_in: the wrenches received (the caller puts them there); f: those the estimators, the
# PI and the law use (checked by the monitor, else f_in). With a monitor (monitored = 1):
# its FAULT_* per sensor, ACTION_*, stop code, and the commands the law used. With the
# object-state filter (filtered = 1): its state for the next tick (FILTER_STATE). z_next:
# the PI integral (15) for the next tick (a C++ ZeroOrderHold holds it between ticks).
TICK_OUTPUT = L.Layout("tick output", [
    ("kin", ("kin",)), ("est", ("est",)), ("F", (6,)), ("squeeze", ("squeeze",)),
    ("ctrl", ("ctrl",)), ("f_in", ("m",)), ("f", ("m",)), ("status", ("monitored", "n")),
    ("action", ("monitored",)), ("stop", ("monitored", 2)), ("y_cmd", ("monitored", 7)),
    ("q_cmd", ("monitored", "nv")), ("a_cmd", ("monitored", "n", 3)),
    ("alpha_cmd", ("monitored", "n", 3)), ("filter_next", ("filter_state",)),
    ("z_next", ("z",))])
(O_KIN, O_EST, O_F, O_SQ, O_CTRL, O_WRENCH_IN, O_WRENCH, O_STATUS, O_ACTION, O_STOP, O_Y_CMD,
 O_Q_CMD, O_A_CMD, O_ALPHA_CMD, O_FILTER_NEXT, O_Z_NEXT) = TICK_OUTPUT.indices(
    "kin", "est", "F", "squeeze", "ctrl", "f_in", "f", "status", "action", "stop", "y_cmd",
    "q_cmd", "a_cmd", "alpha_cmd", "filter_next", "z_next")


@numba.njit(cache=True)
def _monitor_check(f_in, fresh, xm, P_f, fo, P_i, io, out, oo, n):
    """The monitor's check of the received sample into out (status, action, stop, f):
    True when the run stops."""
    fl = L.field(P_i, io, I_FLAGS)
    xmo = L.field(P_i, io, I_MON)
    rows = L.field(P_i, io, I_MON_ROWS).reshape((n, 2))
    status = np.empty(n, np.int64)
    monitor_classify(f_in, fresh, xm, xmo, rows, L.field(P_f, fo, F_JUMP)[0], status)
    stop = np.empty(2, np.int64)
    action = monitor_action(status, xm, xmo, fl[FL_POLICY], fl[FL_HOLD_TICKS], stop)
    L.field(out, oo, O_STATUS)[:] = status
    L.field(out, oo, O_ACTION)[0] = action
    L.field(out, oo, O_STOP)[:] = stop
    if stop[0] >= 0:
        return True
    monitor_checked_wrench(f_in, status, xm, xmo, rows, L.field(out, oo, O_WRENCH))
    return False


@numba.njit(cache=True)
def controller_tick(x_arm, fresh, pose_des, q_des, z, xm, xf, P_f, fo, P_i, io, out, oo):
    """One tick into `out` (TICK_OUTPUT, offsets oo); P_f, P_i the packed parameters
    (TICK_FLOATS, TICK_INTS, offsets fo, io). The received wrenches are in out's f_in field
    (the caller puts them there), and so are the kinematics when flags.kin_given; fresh and
    xm (the monitor's state, MONITOR_STATE) are read only with a monitor, xf (the object
    filter's state, FILTER_STATE) only with the filter. Returns a status (OK,
    SENSOR_FAULT_STOP, FILTER_DIVERGED, NOT_FINITE for a torque that is not finite, or the
    first function's refusal, which the caller turns into its error)."""
    fl = L.field(P_i, io, I_FLAGS)
    n = L.field(P_i, io, I_HAND).shape[0]
    hand = L.field(P_i, io, I_HAND) != 0
    nv, k = fl[FL_NV], fl[FL_K]
    monitor = fl[FL_MONITOR] != 0
    f = L.field(out, oo, O_WRENCH)
    if monitor:
        if _monitor_check(L.field(out, oo, O_WRENCH_IN), fresh, xm, P_f, fo, P_i, io, out,
                          oo, n):
            return SENSOR_FAULT_STOP
    else:
        f[:] = L.field(out, oo, O_WRENCH_IN)
    kin, ko = L.field(out, oo, O_KIN), L.field(P_i, io, I_KIN)
    est, eo = L.field(out, oo, O_EST), L.field(P_i, io, I_EST)
    if fl[FL_KIN_GIVEN] == 0:
        # dynamics on, as a runtime bool (a literal True is a numba specialization of its own)
        tree_kinematics_packed(x_arm, L.field(P_i, io, I_TREE_MI),
                               L.field(P_f, fo, F_TREE_MF), kin, nv > 0)
    estimate_grasp(kin, ko, est, eo, hand, nv,
                   L.field(P_f, fo, F_P_OC).reshape((n, 3)),
                   L.field(P_f, fo, F_R_OC).reshape((n, 3, 3)))
    F = L.field(out, oo, O_F)
    if fl[FL_EKF] != 0:
        code = object_filter_step(
            xf, L.field(P_i, io, I_FILTER_STATE), kin, ko, est, eo, f, hand, nv,
            L.field(P_f, fo, F_P_OC).reshape((n, 3)),
            L.field(P_f, fo, F_R_OC).reshape((n, 3, 3)), L.field(P_f, fo, F_FILTER),
            L.field(P_i, io, I_FILTER), L.field(out, oo, O_FILTER_NEXT), F)
        if code != OK:
            return code
    else:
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
    integral_next(z, L.field(sq, so, L.SQ_F), L.field(sq, so, L.SQ_C),
                  L.field(P_f, fo, F_TARGET), L.field(P_f, fo, F_OTHER), fl[FL_PROJ] != 0,
                  L.field(P_f, fo, F_IPERIOD)[0], L.field(P_f, fo, F_ILIMIT)[0],
                  L.field(out, oo, O_Z_NEXT))
    a_rel, alpha_rel = L.field(sq, so, L.SQ_A), L.field(sq, so, L.SQ_ALPHA)
    if monitor:
        # safe hold: the references and the squeeze command the monitor holds
        y_cmd, q_cmd = L.field(out, oo, O_Y_CMD), L.field(out, oo, O_Q_CMD)
        a_cmd, alpha_cmd = L.field(out, oo, O_A_CMD), L.field(out, oo, O_ALPHA_CMD)
        # [p_NO; quaternion], side by side in the estimate: the pose safe hold latches
        y_est = est[eo[2 * L.EST_P]:eo[2 * L.EST_QUAT + 1]]
        monitor_commands(xm, L.field(P_i, io, I_MON),
                         int(L.field(out, oo, O_ACTION)[0]), pose_des, q_des, a_rel,
                         alpha_rel, y_est, x_arm[:nv], y_cmd, q_cmd, a_cmd, alpha_cmd)
        pose_des, q_des, a_rel, alpha_rel = y_cmd, q_cmd, a_cmd, alpha_cmd
    code = impedance_control(
        kin, ko, est, eo, hand, nv, F, f, a_rel.reshape((n, 3)),
        alpha_rel.reshape((n, 3)), pose_des, q_des,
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
    if code == OK and not all_finite(L.field(L.field(out, oo, O_CTRL), L.field(P_i, io, I_CTRL),
                                             0)):
        return NOT_FINITE  # the torque: the caller names the input that carried a NaN
    return code


@numba.njit(cache=True)
def all_finite(a):
    """Whether every entry of the 1-d array `a` is finite (checked here, in the compiled
    step, rather than by a numpy call a tick in the caller)."""
    for i in range(a.shape[0]):
        if not np.isfinite(a[i]):
            return False
    return True
