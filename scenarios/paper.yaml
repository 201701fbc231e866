# Scenarios of the paper's Section VII and the checks of its Discussion.
# Every field not given takes the Scenario dataclass default (diagrams/scenario.py), which is
# the paper's experiment: Table II gains, q1 -> 30 deg, q9 -> -10 deg, f12* = 20 N.
# Maps (joint dictionaries) replace the default map; they do not merge with it.

# The paper's experiment: two-hand grasp, position-only task (Figs. 3-5).
paper_position_only:
  description: "Section VII: two-hand grasp, position-only task, q1 -> 30 deg, q9 -> -10 deg, f12* = 20 N"

# The paper's comparison: the same step with full-pose control.
# The paper reports q1 = 1, q9 = -6 deg (stalled) here, on its own arms, whose kinematics
# (its Fig. 2) it does not show; our reconstruction reaches 30 / -10 under full pose too:
# docs/robots.md "The robot (Fig. 2 is missing from the paper)" and "Faithful where it can be".
paper_full_pose:
  description: "Section VII comparison: the same step with full-pose control"
  task: full_pose

# The paper's plain projector N_j = I - J^+ J (the default uses the inertia-weighted one;
# see docs/reproduction.md "Faithful where it can be").
paper_position_only_plain_projector:
  description: "The paper's experiment with the paper's plain null-space projector"
  projector: plain

# Orientation-only control with the same arms and the same joint step.
orientation_only:
  description: "Two-hand grasp, orientation-only task, same joint step: the position is free"
  task: orientation_only

# A 10 N push along x on the position-only task; q1 and q9 held at their initial angles.
push_position_only:
  description: "10 N step push along x at t = 0.5 s on the position-only task; follows eq. (23) (M_o + m), not eq. (1) (M_o)"
  duration_s: 3.0
  joint_targets_deg: {}
  external_wrench:
    start_time_s: 0.5
    wrench: [10.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    frame: world

# A 5 cm step of the object's reference position along x, full pose; q1, q9 held.
reference_step_full_pose:
  description: "5 cm step of the object reference along x at t = 0.5 s, full-pose task"
  task: full_pose
  duration_s: 3.0
  joint_targets_deg: {}
  object_reference_step:
    time_s: 0.5
    position_offset_m: [0.05, 0.0, 0.0]
    rotation_offset_deg: [0.0, 0.0, 0.0]

# Beyond the paper (docs/reproduction.md "Beyond the paper: regulating the whole internal wrench"):
# the paper's experiment for 60 s, without and with the PI on the whole internal wrench
# (squeeze plus the five shear/twist directions, targets zero).
paper_position_only_60s:
  description: "The paper's experiment for 60 s (only the squeeze regulated, as in the paper)"
  duration_s: 60.0
  output: {replay: false}

paper_position_only_internal_wrench:
  description: "The paper's experiment for 60 s with the whole internal wrench regulated"
  duration_s: 60.0
  internal_wrench: {enabled: true}
  output: {replay: false}

# Torque limits that bind (docs/faults.md "Torque limits that keep the priority"): the paper's
# experiment with every joint limited to 120 N m. The step asks up to 179 N m of q1 (124 of
# q8, 102 of q9) in its first ticks; holding the forearms against gravity needs about
# 28 N m of q4 and q11. (At 100 N m, clipping tears the grasp apart at 8.3 s, at 80 N m
# within 2 s: those runs diverge; keeping the priority holds the grasp down to 50 N m.)
paper_torque_limited_clip:
  description: "The paper's experiment with 120 N m torque limits, each joint clipped on its own"
  torque_limit_N_m: 120.0
  torque_limit_mode: clip

paper_torque_limited_priority:
  description: "The paper's experiment with 120 N m torque limits, the secondary task given up first"
  torque_limit_N_m: 120.0
  torque_limit_mode: priority

# Sensor faults (docs/faults.md "Sensor faults"): the paper's experiment with the right hand's F/T
# sensor failing at 1.0 s, in the middle of the object's turn; the controller holds the
# last good sample (for at most sensor_fault_hold_max_s = 50 ms, then it would stop).
paper_sensor_dropout:
  description: "The paper's experiment, the right hand's F/T driver repeats its last sample for 20 ms at 1.0 s (hold_last)"
  sensor_faults:
    - {sensor: 1, kind: dropout, start_time_s: 1.0, duration_s: 0.02}
  on_sensor_fault: hold_last

paper_sensor_nan:
  description: "The paper's experiment, the right hand's F/T sensor returns NaN for 5 ms at 1.0 s (hold_last)"
  sensor_faults:
    - {sensor: 1, kind: nan, start_time_s: 1.0, duration_s: 0.005}
  on_sensor_fault: hold_last

# The paper's experiment with the object-state filter (estimator: ekf) in place of the
# paper's estimates (19) and (18): docs/estimators.md compares the two.
paper_position_only_ekf:
  description: "The paper's experiment, the object's pose, twist and external wrench from the error-state Kalman filter (estimator: ekf)"
  estimator: ekf
