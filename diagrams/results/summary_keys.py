"""The keys of a run's summary.json, each declared once with what it means (units in the
text; null where a number does not exist). `diagrams.results.metrics.summarize` and the
run (diagrams/apps/run.py, live.py) write them; docs/reference/log-keys.md's summary table
is generated from this dict (docs/gen_reference.py), and tests/test_experiment.py checks
that every shipped scenario's summary holds only declared keys. Interaction-force values
are lists, one entry per contact pair; joint values are dicts by joint name."""

SUMMARY_KEYS = {
    "scenario": "the scenario's name",
    "description": "the scenario's description",
    "task": "the primary task (position_only, orientation_only, full_pose, custom)",
    "grasp": "the grasp (two_hands, three_fingers, or the robot description's name)",
    "projector": "the null-space projector (plain, inertia_weighted)",
    "annihilator": "the annihilator E's form (explicit, numerical)",
    "controller_rate_hz": "the controller's rate (Hz)",
    "plant_time_step_s": "the plant's discrete step (s)",
    "sim_time_s": "simulated time at the end of the run (s): duration_s for a complete run",
    "wall_time_s": "wall time of Simulator.AdvanceTo (s; build and compilation excluded)",
    "realtime_factor": "sim_time_s / wall_time_s",
    "joint_names": "the robot's driven joints, in the order of every joint vector",
    "contact_types": "hand or finger per contact, in the contact order",
    "joints_final_deg": "every joint's final angle (deg; m for a prismatic joint)",
    "joint_targets_deg": "the joints with stiffness K_j: their targets q* (deg)",
    "joint_errors_final_deg": "those joints' final errors q - q* (deg)",
    "joint_range_deg": "the model's limits [lower, upper] of the joints that have them (deg)",
    "joint_limit_margin_min_deg": "per joint, the smallest distance to a limit over the run (deg)",
    "joints_at_limit": "the joints that came within 0.01 deg of a limit",
    "joints_out_of_range": "the joints that passed a limit by more than that",
    "object_position_drift_max_m": "max over the run of |p(t) - p(0)| of the true object (m)",
    "object_position_drift_final_m": "|p(T) - p(0)| of the true object (m)",
    "object_rotation_final_deg": "the angle of R(0)^T R(T) of the true object (deg)",
    "interaction_force_final_N": "f_ij (eq. 15) at the end (N), per pair",
    "interaction_force_target_N": "f_ij* (N), per pair",
    "interaction_force_settling_s": "the first time after which |f_ij - f_ij*| stays within 2 % "
                                    "of f_ij* (s; null: never), per pair",
    "interaction_force_peak_N": "the largest f_ij over the run (N), per pair",
    "interaction_force_error_max_after_0_5_s_N": "the largest |f_ij - f_ij*| after 0.5 s (N), "
                                                 "per pair (runs with torque limits)",
    "internal_force_other_max_N": "the largest per-contact force or torque component of the "
                                  "internal wrench other than the squeeze over the run (N or N m)",
    "internal_force_other_max_after_1s_N": "the same after 1 s (N or N m)",
    "internal_force_other_final_N": "the same at the end (N or N m)",
    "torque_saturated_ticks": "ticks on which a torque limit bound",
    "torque_saturated_last_s": "the last time a torque limit bound (s; null: never)",
    "torque_limit_ticks": "with torque_limit_mode priority: ticks per saturation kind "
                          "(secondary scaled, primary scaled, bias clipped)",
    "response": "push and reference-step runs, per excited DOF: peak_m (signed), final_m, "
                "eq1_peak_m, eq23_peak_m, rms_vs_eq1_m, rms_vs_eq23_m, the closed forms' "
                "parameters (start_time_s, duration_s (null: a step), M_o_kg, B_o_N_s_per_m, "
                "K_o_N_per_m, eq23_added_mass_kg), eq1_final_m, eq23_final_m and the peaks' "
                "times",
    "diverged": "true when the run stopped early (non-finite or exploding state, a refusal "
                "of the controller, a sensor fault stop)",
    "diverged_reason": "why, in one line ('' when it did not)",
    "sensor_faults_injected": "with sensor_faults: the injected faults (sensor, kind, window, "
                              "value)",
    "on_sensor_fault": "with sensor_faults: the policy (stop, hold_last, safe_hold)",
    "sensor_fault_ticks": "with sensor_faults: per sensor, the ticks the monitor found it faulty",
    "sensor_fault_actions": "with sensor_faults: each action the monitor took, as an interval "
                            "with its faults",
    "sensor_fault_stop": "when the policy stopped the run: the sensor, the fault and the time",
    "contact_normal": "with an environment: the contact normal (world frame)",
    "contact_force_final_N": "with an environment: the true contact force on the object at the "
                             "end (N, world frame; Drake's ContactResults)",
    "contact_force_estimated_final_N": "the estimate (18) of it (N)",
    "contact_force_target_N": "F* + K_o e at the final estimate (N)",
    "contact_normal_force_final_N": "the true contact force along the normal at the end (N)",
    "contact_normal_force_estimated_final_N": "the estimate (18) along the normal (N)",
    "contact_normal_force_target_N": "the target along the normal (N)",
    "contact_normal_force_peak_N": "the largest true normal force over the run (N)",
    "contact_normal_force_settling_s": "the first time after which the normal force stays "
                                       "within 2 % of its target (s; null: never)",
    "contact_normal_force_range_after_settling_N": "the normal force's range after settling (N)",
    "contact_tangential_force_final_N": "the true contact force across the normal at the end (N)",
    "object_height_final_m": "the true object's height along the normal at the end (m)",
    "object_lateral_drift_max_m": "the true object's largest motion across the normal (m)",
    "robot_contact_force_max_N": "the largest contact force on the robot (N; 0: it touched "
                                 "nothing)",
    "slide": "for a ramped reference with contact: lag_m, lag_closed_form_m, friction_force_N, "
             "normal_force_N, friction_coefficient, the window, K, B and the speed v",
    "controller": "with controller qp or admittance: which (absent for the paper's law)",
    "torque_limit_violation_ticks": "with controller qp or admittance: ticks on which a "
                                    "joint torque exceeded its limit by more than 1e-9 "
                                    "(the commanded torque; with admittance the servo's, "
                                    "joint_torque_applied)",
    "torque_limit_active_ticks": "with controller admittance: ticks on which the servo's "
                                 "torque (joint_torque_applied) was at a limit (its clip "
                                 "acted)",
    "qp_ticks": "with controller qp: ticks per QP outcome (a torque bound active, joint-limit "
                "bounds relaxed, the secondary QP failed, the fallback to the paper's law, "
                "the force distribution failed; math.task_priority_qp QP_*)",
    "friction_cone_violation_ticks": "with friction_coefficient and point contacts: ticks on "
                                     "which a measured contact force left its friction cone "
                                     "by more than 1e-6 N",
    "friction_cone_excess_max_N": "the largest |f_t| - mu f_n over the run (N; <= 0: inside)",
    "live": "a live-view run: controller_stack, target_realtime_rate, realtime_factor, "
            "stopped_by, log_period_s, final_slider_values",
}


def undeclared(summary: dict) -> list:
    """The keys of `summary` that SUMMARY_KEYS does not declare."""
    return sorted(k for k in summary if k not in SUMMARY_KEYS)
