# Beyond the paper (docs/robots.md "Your own robot: two Franka Panda arms"): the paper's experiment
# on two Franka Panda arms (example-robot-data's panda_description, the `robots` extra)
# holding a 0.1 x 0.3 x 0.1 m, 1.5 kg box (models/object_box.sdf) between their hands.
# Bases 0.7 m apart along y, both facing +x; the box centre at (0.55, 0, 0.30) m.
# Joint names are scoped by the model they belong to: right::panda_joint4.

_panda_robot: &panda_robot
  name: panda_pair
  models:
    - {file: "package://example-robot-data/robots/panda_description/urdf/panda.urdf",
       name: right, base_frame: panda_link0, base_position_m: [0.0, -0.35, 0.0]}
    - {file: "package://example-robot-data/robots/panda_description/urdf/panda.urdf",
       name: left, base_frame: panda_link0, base_position_m: [0.0, 0.35, 0.0]}
  # The seven arm joints of each arm; the fingers are locked, open 4 cm each, and the
  # URDF's finger <mimic> (a coupler constraint between the two locked fingers) dropped.
  driven_joints: [right::panda_joint1, right::panda_joint2, right::panda_joint3,
                  right::panda_joint4, right::panda_joint5, right::panda_joint6,
                  right::panda_joint7, left::panda_joint1, left::panda_joint2,
                  left::panda_joint3, left::panda_joint4, left::panda_joint5,
                  left::panda_joint6, left::panda_joint7]
  locked_joints: {right::panda_finger_joint1: 0.04, right::panda_finger_joint2: 0.04,
                  left::panda_finger_joint1: 0.04, left::panda_finger_joint2: 0.04}
  constraints: remove
  # 6-D hand contacts at the URDF's tool centre point (between the fingertips, z along
  # the approach), on the end faces of the box.
  contacts:
    - {frame: right::panda_hand_tcp, type: hand, object_frame: contact_1}
    - {frame: left::panda_hand_tcp, type: hand, object_frame: contact_2}
  object: {file: object_box.sdf, body: object}
  visual_meshes: decimated

_panda: &panda
  robot: *panda_robot
  duration_s: 10.0
  # Mirror-symmetric posture from inverse kinematics (README): elbows up, every joint at
  # least 55 deg inside its limits, smallest singular value of each hand's 6 x 7 Jacobian
  # 0.22. The left arm is the mirror of the right: q_left = diag(-1, 1, -1, 1, -1, 1, -1)
  # q_right + [0, 0, 0, 0, 0, 0, 90] deg (the hand is mounted at -45 deg).
  initial_state:
    joint_positions_deg:
      right::panda_joint1: -7.9373
      right::panda_joint2: 19.0852
      right::panda_joint3: 7.2882
      right::panda_joint4: -120.5255
      right::panda_joint5: 87.6599
      right::panda_joint6: 91.1265
      right::panda_joint7: -4.4228
      left::panda_joint1: 7.9373
      left::panda_joint2: 19.0852
      left::panda_joint3: -7.2882
      left::panda_joint4: -120.5255
      left::panda_joint5: -87.6599
      left::panda_joint6: 91.1265
      left::panda_joint7: 94.4228
    object_position_m: [0.55, 0.0, 0.30]
    object_rpy_deg: [0.0, 0.0, 0.0]
    preload_weight: true
  # The step, as the paper's q1 -> +30 / q9 -> -10: the right elbow (joint 4) opens by
  # 30 deg, the left shoulder (joint 2) comes back by 10 deg. With the box's full pose
  # held, each arm keeps one self-motion DOF along which right joint 4 cannot pass
  # -120.5 deg and left joint 2 not 18.95 deg; with its orientation free the box turns
  # about 22 deg and both targets are reachable (docs/robots.md "Your own robot: two
  # Franka Panda arms", Choosing the step).
  joint_targets_deg: {right::panda_joint4: -90.5255, left::panda_joint2: 9.0852}
  gains:
    # Scaled to the Panda (docs/robots.md "Your own robot: two Franka Panda arms",
    # Gains): K_j as the paper's, on the two stepped joints; B_j 60 N m s/rad on
    # joints 1-4 (inertias 1-2 kg m^2, damping ratio about 1 with K_j = 600) and 10
    # on the wrist (joint 7: 0.0067 kg m^2, so B h / I = 0.75 at the 0.5 ms step).
    K_j: {right::panda_joint4: 600.0, left::panda_joint2: 600.0}
    B_j_all: 10.0
    B_j: {right::panda_joint1: 60.0, right::panda_joint2: 60.0, right::panda_joint3: 60.0,
          right::panda_joint4: 60.0, left::panda_joint1: 60.0, left::panda_joint2: 60.0,
          left::panda_joint3: 60.0, left::panda_joint4: 60.0}
  interaction_force_target_N: [20.0]
  # The PI on the whole internal wrench (docs/reproduction.md "Beyond the paper: regulating the whole
  # internal wrench"), not only the squeeze: without it the internal moments the joint
  # impedance leaves twist the box in the hands (1.2 deg under full pose in 10 s, growing)
  # and hold the 12 N m wrists at their limits (docs/robots.md "Your own robot").
  internal_wrench: {enabled: true}
  # The Panda's effort limits (its URDF: 87 N m on joints 1-4, 12 N m on 5-7).
  torque_limits_N_m: {right::panda_joint1: 87.0, right::panda_joint2: 87.0,
                      right::panda_joint3: 87.0, right::panda_joint4: 87.0,
                      right::panda_joint5: 12.0, right::panda_joint6: 12.0,
                      right::panda_joint7: 12.0, left::panda_joint1: 87.0,
                      left::panda_joint2: 87.0, left::panda_joint3: 87.0,
                      left::panda_joint4: 87.0, left::panda_joint5: 12.0,
                      left::panda_joint6: 12.0, left::panda_joint7: 12.0}

panda_position_only:
  <<: *panda
  description: "Two Pandas, position-only task: right joint 4 +30 deg, left joint 2 -10 deg; the box turns"
  task: position_only

panda_full_pose:
  <<: *panda
  description: "Two Pandas, full-pose task, the same step: the self-motion alone cannot reach it"
  task: full_pose

panda_push:
  <<: *panda
  description: "Two Pandas, position-only task: a 10 N push along x at t = 0.5 s; eq. (23), not eq. (1)"
  task: position_only
  duration_s: 3.0
  joint_targets_deg: {}
  external_wrench:
    start_time_s: 0.5
    wrench: [10.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    frame: world

# Contact with the environment (docs/contact.md "Contact with the environment"), on the Panda pair:
# a table top (0.3 x 0.2 m, narrower than the box so the hands clear it) 1 cm below the
# box, the box pressed onto it with 10 N by force control on z (K_o,z = 0, F*_z = 10 N).
_panda_table: &panda_table
  contact_model: hydroelastic_with_fallback
  bodies:
    - name: table
      size_m: [0.3, 0.2, 0.05]
      position_m: [0.55, 0.0, 0.215]
      friction: 0.5
      compliance: compliant
      hydroelastic_modulus_Pa: 1.0e7
      dissipation_s_per_m: 5.0

_panda_press: &panda_press
  <<: *panda
  task: full_pose
  environment: *panda_table
  duration_s: 4.0
  joint_targets_deg: {}
  gains:
    K_o: [[200, 0, 0, 0, 0, 0], [0, 200, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0],
          [0, 0, 0, 5, 0, 0], [0, 0, 0, 0, 5, 0], [0, 0, 0, 0, 0, 5]]
    F_star: [0.0, 0.0, 10.0, 0.0, 0.0, 0.0]
    K_j: {right::panda_joint4: 600.0, left::panda_joint2: 600.0}
    B_j_all: 10.0
    B_j: {right::panda_joint1: 60.0, right::panda_joint2: 60.0, right::panda_joint3: 60.0,
          right::panda_joint4: 60.0, left::panda_joint1: 60.0, left::panda_joint2: 60.0,
          left::panda_joint3: 60.0, left::panda_joint4: 60.0}

panda_press_force:
  <<: *panda_press
  description: "Two Pandas, full pose, K_o,z = 0, F*_z = 10 N: the box comes down onto the table and presses with 10 N"

panda_slide:
  <<: *panda_press
  description: "Two Pandas pressing with 10 N, the reference moves 5 cm along x at 2 cm/s: friction and the lag K_x e = friction + B_x v"
  duration_s: 7.0
  object_reference_step:
    time_s: 2.0
    position_offset_m: [0.05, 0.0, 0.0]
    rotation_offset_deg: [0.0, 0.0, 0.0]
    ramp_duration_s: 2.5

panda_press_stiffness:
  <<: *panda_press
  description: "Two Pandas, full pose, K_o,z = 200 N/m, the reference 5 cm below the table top: presses with K_o,z x 0.05 = 10 N"
  gains:
    K_o: [[200, 0, 0, 0, 0, 0], [0, 200, 0, 0, 0, 0], [0, 0, 200, 0, 0, 0],
          [0, 0, 0, 5, 0, 0], [0, 0, 0, 0, 5, 0], [0, 0, 0, 0, 0, 5]]
    F_star: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    K_j: {right::panda_joint4: 600.0, left::panda_joint2: 600.0}
    B_j_all: 10.0
    B_j: {right::panda_joint1: 60.0, right::panda_joint2: 60.0, right::panda_joint3: 60.0,
          right::panda_joint4: 60.0, left::panda_joint1: 60.0, left::panda_joint2: 60.0,
          left::panda_joint3: 60.0, left::panda_joint4: 60.0}
  # The box's bottom 1 cm above the table top (less the weight's sag), then 5 cm further.
  object_reference_step:
    time_s: 0.0
    position_offset_m: [0.0, 0.0, -0.059]
    rotation_offset_deg: [0.0, 0.0, 0.0]

panda_press_null_space:
  <<: *panda_press
  description: "Two Pandas pressing with 10 N while the joint impedance turns both upper arms (joint 3) by 10 deg: the contact force stays put"
  duration_s: 6.0
  # Joint 3 of each arm by 10 deg, mirrored: the arm's self-motion absorbs it with the
  # box's full pose held (joints 4 and 2, the position-only step, are at the end of the
  # self-motion; joint 1 by 10 deg is past its reach: the wrists saturate and the box is
  # pushed 19 cm sideways, docs/contact.md "Contact with the environment").
  joint_targets_deg: {right::panda_joint3: 17.2882, left::panda_joint3: -17.2882}
  joint_target_time_s: 1.0
  gains:
    K_o: [[200, 0, 0, 0, 0, 0], [0, 200, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0],
          [0, 0, 0, 5, 0, 0], [0, 0, 0, 0, 5, 0], [0, 0, 0, 0, 0, 5]]
    F_star: [0.0, 0.0, 10.0, 0.0, 0.0, 0.0]
    # 200, not 600: at 600 the step's first ticks ask about 105 N m of joint 3 (limit
    # 87), the per-joint clipping breaks the task priority and the box lifts off the
    # table for 5 ms (normal force down to 0.04 N); at 200 it stays within 9.997-10.000 N.
    K_j: {right::panda_joint3: 200.0, left::panda_joint3: 200.0}
    B_j_all: 10.0
    B_j: {right::panda_joint1: 60.0, right::panda_joint2: 60.0, right::panda_joint3: 60.0,
          right::panda_joint4: 60.0, left::panda_joint1: 60.0, left::panda_joint2: 60.0,
          left::panda_joint3: 60.0, left::panda_joint4: 60.0}
