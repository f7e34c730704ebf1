# UR5-class arm: the URDF shipped by the package example-robot-data (ur5_robot.urdf, the
# ROS-Industrial description), plus what it lacks: the same wrist stack as indy7's (a 35 mm,
# 0.30 kg F/T housing and a 140 mm, 0.60 kg tool on the flange), the frames and the values
# below. Every value carries the rule that derived it, stated before any run with the robot.
name: ur5
summary: "UR5-class 6-joint arm (0.85 m reach), indy7's wrist F/T sensor and tool"
urdf:
  source: example-robot-data
  path: ur_description/urdf/ur5_robot.urdf
  rule: "the package's UR5 description as shipped (base frame: its root link 'world')"
joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint,
         wrist_3_joint]
frames:
  flange:
    link: tool0
    rule: "the URDF's tool0: the tool flange, z out of the flange"
  ft_sensor:
    parent: flange
    xyz: [0.0, 0.0, 0.035]
    rule: "indy7's wrist stack: the sensing plane 35 mm beyond the flange, axes parallel to it"
  tcp:
    parent: ft_sensor
    xyz: [0.0, 0.0, 0.13]
    rule: "indy7's tool: the TCP 130 mm beyond the sensing plane on the tool axis"
bodies:
  - name: ft_housing
    frame: ft_sensor
    solid_cylinder: {mass: 0.30, radius: 0.040, length: 0.035, start: [0.0, 0.0, -0.035]}
    rule: "indy7's F/T sensor housing: between the flange and the sensing plane"
  - name: tool
    frame: ft_sensor
    solid_cylinder: {mass: 0.60, radius: 0.035, length: 0.14, start: [0.0, 0.0, 0.0]}
    rule: "indy7's tool: from the sensing plane, 140 mm long"
ft_offset:
  value: [0.0, 0.0, -0.13]
  rule: >-
    the F/T sensing origin in the TCP frame: minus the TCP's offset beyond the sensing plane
    (sensor axes parallel to the TCP's)
torque_limits:
  value: [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
  rule: "the URDF's effort limits (the arm's rated joint torques)"
bound_c:
  value: [6.0, 6.0, 8.0, 4.2, 3.5, 2.1]
  indy7_roles: [0, 1, 2, 3, 4, 5]  # the indy7 joint whose role each joint has
  rule: >-
    indy7's c for the joint of the same role (base, shoulder, elbow, wrist 1-3), times this
    arm's torque limit over indy7's, at most indy7's c; to 0.1 Nm
nric_bandwidth:
  value: 50.0
  rule: >-
    a critically damped inner loop with K_gamma dt / m_ii = 2 omega dt = 0.1 at the 1 kHz
    control period (discrete margin 0.1 << 2), as indy7's
nominal_inertia:
  value: [1.47, 3.26, 1.30, 0.37, 0.34, 0.10]
  rule: "diag M(home), armature included, rounded to 0.01 kg m^2"
armature:
  value: [0.20, 0.20, 0.20, 0.08, 0.08, 0.08]
  rule: >-
    indy7's values by torque class: a torque limit of 200 Nm or more 0.40, 60 to 200 Nm 0.20,
    below 60 Nm 0.08 kg m^2
home_q:
  value: [-0.220072, -1.565046, 1.480437, -1.486188, -1.570796, 1.350724]
  rule: >-
    IK of the TCP to (0.50, 0.00, 0.30) m in the base frame, tool pointing down (tcp z = -z,
    tcp x = -x), Newton steps from (0, -1.57, 1.57, -1.57, -1.57, 0) (elbow up), rounded to
    1e-6 rad
fixture_side:
  value: [0.0, 1.0, 0.0]
  rule: >-
    as indy7's: the handle's grasp frame is the TCP pose at home; rotational axes pass at
    distance r from the handle toward this base-frame direction
