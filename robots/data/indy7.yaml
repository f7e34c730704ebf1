# Indy7-class arm: what its URDF lacks. The URDF is generated from the in-code description
# (robots/description.py, `screwrail robot urdf indy7 FILE`); it already holds the wrist stack
# (F/T housing, tool) and the frames, so this file only names them.
# Every value carries the rule that derived it, stated before any run with the robot.
name: indy7
summary: "Indy7-class 6-joint arm (0.8 m reach), a wrist F/T sensor and a 0.6 kg tool"
urdf:
  source: generated
  rule: >-
    written by robots.urdf from robots/data/indy7.json plus the documented choices of
    robots/description.py (COM at the middle of each link's geometry, the wrist stack)
joints: [joint0, joint1, joint2, joint3, joint4, joint5]
frames:
  flange:
    link: flange
    rule: "the public description's 'tcp' entry: link6 + 60 mm on z"
  ft_sensor:
    link: ft_sensor
    rule: "the sensing plane: flange + the 35 mm F/T housing, axes parallel to the flange"
  tcp:
    link: tcp
    rule: "the tool's point: 130 mm beyond the sensing plane on the tool axis"
ft_offset:
  value: [0.0, 0.0, -0.13]
  rule: >-
    the F/T sensing origin in the TCP frame: minus the TCP's offset beyond the sensing plane
    (sensor axes parallel to the TCP's)
torque_limits:
  value: [250.0, 250.0, 120.0, 40.0, 40.0, 40.0]
  rule: >-
    max |g(q)| over 20 000 uniform configurations within the position limits with the tool
    and a 3 kg payload at the TCP is about (0, 120, 51, 21, 17, 0) Nm; the limits keep at
    least 1.9x on every joint that carries gravity and room for the protective limit's
    100 N at 0.8 m (80 Nm) on the shoulder
bound_c:
  value: [10.0, 10.0, 8.0, 6.0, 5.0, 3.0]
  indy7_roles: [0, 1, 2, 3, 4, 5]  # its own joints
  rule: "the paper's section IV values for this arm, c = (10, 10, 8, 6, 5, 3) Nm"
nric_bandwidth:
  value: 50.0
  rule: >-
    a critically damped inner loop with K_gamma dt / m_ii = 2 omega dt = 0.1 at the 1 kHz
    control period (discrete margin 0.1 << 2)
nominal_inertia:
  value: [2.39, 3.30, 1.07, 0.31, 0.20, 0.08]
  rule: "diag M(home), armature included, on a 0.01 kg m^2 grid (within 0.01 of it)"
armature:
  value: [0.40, 0.40, 0.20, 0.08, 0.08, 0.08]
  rule: >-
    reflected rotor inertia of a harmonic-drive arm of this size (order 0.1-1 kg m^2),
    halving from the shoulder to the elbow and again to the wrist
home_q:
  value: [0.382245, -0.261486, -1.427291, 0.0, -1.452816, 0.382245]
  rule: >-
    IK of the TCP to (0.50, 0.00, 0.30) m in the base frame, tool pointing down (tcp z = -z,
    tcp x = -x), elbow up, to 1e-6 rad: the TCP within 0.1 mm and 1 mrad of the target
fixture_side:
  value: [0.0, 1.0, 0.0]
  rule: >-
    fixtures are placed so that the arm at home holds the handle (the handle's grasp frame is
    the TCP pose at home); rotational axes pass at distance r from the handle toward this
    base-frame direction (the robot's left)
