# Panda-class 7-joint arm: the URDF shipped by the package example-robot-data (panda.urdf,
# with the Franka hand), plus what it lacks: the frames and the values below. The hand is the
# tool; its fingers are held closed. Every value carries the rule that derived it, stated
# before any run with the robot.
name: panda
summary: "Panda-class 7-joint arm (0.855 m reach) with its hand as the tool"
urdf:
  source: example-robot-data
  path: panda_description/urdf/panda.urdf
  rule: "the package's Panda description as shipped (base frame: its root link panda_link0)"
joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6,
         panda_joint7]
locked_joints:
  value: {panda_finger_joint1: 0.0, panda_finger_joint2: 0.0}
  rule: "the fingers closed (0 m): a rigid grasp, the hand is a rigid tool"
frames:
  flange:
    link: panda_link8
    rule: "the URDF's panda_link8: the flange, 107 mm beyond joint 7, z out of the flange"
  ft_sensor:
    parent: panda_hand
    rule: >-
      the sensing plane at the flange with the hand's axes: the arm estimates the external
      wrench from its joint-torque sensors and reports it at the flange; no sensor housing
  tcp:
    link: panda_hand_tcp
    rule: "the URDF's panda_hand_tcp: between the fingertips, 103.4 mm beyond the flange"
ft_offset:
  value: [0.0, 0.0, -0.1034]
  rule: >-
    the F/T sensing origin in the TCP frame: minus the TCP's offset beyond the sensing plane
    (sensor axes parallel to the TCP's)
torque_limits:
  value: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
  rule: "the URDF's effort limits (the arm's rated joint torques)"
bound_c:
  value: [3.5, 3.5, 5.8, 5.8, 1.8, 1.5, 0.9]
  indy7_roles: [0, 1, 2, 2, 3, 4, 5]  # the indy7 joint whose role each joint has
  rule: >-
    indy7's c for the joint of the same role (base, shoulder, upper-arm roll as the elbow,
    elbow, wrist 1-3), times this arm's torque limit over indy7's, at most indy7's c; to 0.1 Nm
nric_bandwidth:
  value: 50.0
  rule: >-
    a critically damped inner loop with K_gamma dt / m_ii = 2 omega dt = 0.1 at the 1 kHz
    control period (discrete margin 0.1 << 2), as indy7's
nominal_inertia:
  value: [1.68, 0.95, 1.40, 1.18, 0.12, 0.14, 0.09]
  rule: "diag M(home), armature included, rounded to 0.01 kg m^2"
armature:
  value: [0.20, 0.20, 0.20, 0.20, 0.08, 0.08, 0.08]
  rule: >-
    indy7's values by torque class: a torque limit of 200 Nm or more 0.40, 60 to 200 Nm 0.20,
    below 60 Nm 0.08 kg m^2
home_q:
  value: [1.605128, -0.966213, -1.328411, -2.195193, -0.945492, 1.743747, -1.677575]
  rule: >-
    IK of the TCP to (0.50, 0.00, 0.30) m in the base frame, tool pointing down (tcp z = -z,
    tcp x = -x), from the arm's ready pose (0, -0.785, 0, -2.356, 0, 1.571, 0.785) by
    minimum-norm steps plus half the step toward the ready pose in the null space, rounded
    to 1e-6 rad
fixture_side:
  value: [0.0, 1.0, 0.0]
  rule: >-
    as indy7's: the handle's grasp frame is the TCP pose at home; rotational axes pass at
    distance r from the handle toward this base-frame direction
