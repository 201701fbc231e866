# Beyond the paper (docs/contact.md "Contact with the environment"): the held object meets a table
# (Drake's hydroelastic contact; diagrams/environment.py), on the paper's humanoid.
# The bar (0.4 x 0.05 x 0.05 m, its bottom at z = -0.425 m after the weight preload) is held
# 1 cm above the table top (z = -0.435 m). Object impedance as Table II but for the axis
# the force is regulated on; the joints keep their initial angles (q1, q9 held by K_j).

_table: &table
  contact_model: hydroelastic_with_fallback
  bodies:
    - name: table
      size_m: [0.8, 0.4, 0.05]
      position_m: [0.0, 0.5, -0.46]
      friction: 0.5
      compliance: compliant
      hydroelastic_modulus_Pa: 1.0e7
      dissipation_s_per_m: 5.0

_press: &press
  task: full_pose
  environment: *table
  joint_targets_deg: {}
  duration_s: 4.0
  gains:
    # K_o's z stiffness 0 and F*_z = 10 N: force control on z (eq. 1 at rest: F = F*).
    K_o: [[200, 0, 0, 0, 0, 0], [0, 200, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0],
          [0, 0, 0, 5, 0, 0], [0, 0, 0, 0, 5, 0], [0, 0, 0, 0, 0, 5]]
    F_star: [0.0, 0.0, 10.0, 0.0, 0.0, 0.0]
    K_j: {q1: 600.0, q9: 600.0}

press_force:
  <<: *press
  description: "Full pose, K_o,z = 0, F*_z = 10 N: the bar comes down onto the table and presses with 10 N"

press_stiffness:
  <<: *press
  description: "Full pose, K_o,z = 200 N/m, the reference 5 cm below the table top: presses with K_o,z x 0.05 = 10 N"
  gains:
    K_o: [[200, 0, 0, 0, 0, 0], [0, 200, 0, 0, 0, 0], [0, 0, 200, 0, 0, 0],
          [0, 0, 0, 5, 0, 0], [0, 0, 0, 0, 5, 0], [0, 0, 0, 0, 0, 5]]
    F_star: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    K_j: {q1: 600.0, q9: 600.0}
  # 1 cm down to the table top, 5 cm further (the bar's bottom is at -0.426 m after the
  # preload, the table top at -0.435 m: 0.9 cm).
  object_reference_step:
    time_s: 0.0
    position_offset_m: [0.0, 0.0, -0.059]
    rotation_offset_deg: [0.0, 0.0, 0.0]

slide:
  <<: *press
  description: "Pressing with 10 N, the reference moves 5 cm along x at 2 cm/s: friction appears in F_x, the lag K_x e = friction + B_x v"
  duration_s: 7.0
  object_reference_step:
    time_s: 2.0
    position_offset_m: [0.05, 0.0, 0.0]
    rotation_offset_deg: [0.0, 0.0, 0.0]
    ramp_duration_s: 2.5

press_null_space:
  <<: *press
  description: "Pressing with 10 N while the joint impedance steps q1 -> 30, q9 -> -10 deg: the contact force stays put"
  duration_s: 8.0
  # The paper's step, which the arms' self-motion reaches with the object's full pose held
  # (docs/reproduction.md "Faithful where it can be"), after the press has settled.
  joint_targets_deg: {q1: 30.0, q9: -10.0}
  joint_target_time_s: 1.5
