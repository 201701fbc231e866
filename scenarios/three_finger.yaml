# Beyond the paper (docs/robots.md "Beyond the paper: three fingers"): a three-finger point-contact
# grasp of a 0.3 kg sphere, for all three task types. Each finger is a yaw joint and three
# flexion joints (models/, README).
# The secondary task commands finger 1's yaw f1_q1 -> 10 deg: with its fingertip held in
# place the finger cannot yaw, so the command is reachable only through object DOFs the
# primary task leaves free (rotation about z for position only, translation for orientation
# only) and stops short under full pose.
_three_finger: &three_finger
  grasp: three_fingers
  duration_s: 6.0
  initial_state:
    joint_positions_deg: {f1_q3: -30.0, f1_q4: 30.0, f2_q3: -30.0, f2_q4: 30.0,
                          f3_q3: -30.0, f3_q4: 30.0}
    object_position_m: [0.0, 0.0, 0.11464101615137755]
    object_rpy_deg: [0.0, 0.0, 0.0]
    preload_weight: true
  # Point contacts: force stiffness and damping only (torque terms are zeroed for fingers).
  # Sized for fingertips of about 0.03 kg effective mass at the 0.5 ms step (explicit
  # bushing forces: d h / m < 2).
  bushing:
    force_stiffness_N_per_m: [2000.0, 2000.0, 2000.0]
    force_damping_N_s_per_m: [20.0, 20.0, 20.0]
  gains:
    # Object impedance as Table II; joint gains scaled to finger inertias (~1e-5 kg m^2):
    # with M_j = M the null-space rates are K/I and B/I.
    B_j_all: 0.002
    K_j: {f1_q1: 0.005}
    k_P: 2.0
  joint_targets_deg: {f1_q1: 10.0}
  interaction_force_target_N: [5.0, 5.0, 5.0]

three_finger_position_only:
  <<: *three_finger
  description: "Three-finger grasp, position-only task: the sphere turns so finger 1 can yaw"
  task: position_only

three_finger_orientation_only:
  <<: *three_finger
  description: "Three-finger grasp, orientation-only task: the sphere moves so finger 1 can yaw"
  task: orientation_only
  # With the position free, the sphere's weight loads the joint impedance (2) through
  # tau_f: without joint stiffness the fingers fold under it. The flexion joints get a
  # stiffness toward their initial angles (the yaw joints carry no weight and stay free),
  # finger 1's yaw a stronger one toward 10 deg; the minimum-error balance of the secondary
  # task then stops a little short of 10 deg (see README).
  gains:
    B_j_all: 0.002
    K_j: {f1_q1: 1.0, f1_q2: 0.3, f1_q3: 0.3, f1_q4: 0.3, f2_q2: 0.3, f2_q3: 0.3,
          f2_q4: 0.3, f3_q2: 0.3, f3_q3: 0.3, f3_q4: 0.3}
    k_P: 2.0

three_finger_full_pose:
  <<: *three_finger
  description: "Three-finger grasp, full pose: finger 1's yaw stops short"
  task: full_pose
