"""Every entity path and timeline of a screwrail recording, in one place (docs/telemetry.md).

3-D positions are in the robot base frame [m] (Z up); scalars carry their unit in the name.
"""

from __future__ import annotations

SIM_TIME = "sim_time"
"""Timeline from the message stamps [s] (simulated time in lock-step runs)."""
RECEIVE_TIME = "receive_time"
"""Timeline from the caller's receive time [s], relative to the first message handled."""

# robot (simulator / driver and controller)
ARM = "robot/arm"  # robot/arm/<frame>: Transform3D per joint state; static primitives below
TCP_ACTUAL = "robot/tcp/actual"  # Points3D, one per decimated TcpState: the trail
TCP_FRAME = "robot/tcp/frame"  # Transform3D + axes: latest TCP orientation
TCP_SPEED = "robot/tcp/speed_m_s"  # Scalars |v|
JOINT_Q = "robot/joints/q_rad"  # Scalars x6
JOINT_TAU_MEASURED = "robot/joints/tau_measured_Nm"  # Scalars x6
JOINT_TAU_COMMAND = "robot/joints/tau_command_Nm"  # Scalars x6
ROBOT_STATUS = "robot/status"  # TextLog, on change
WRENCH_FORCE = "robot/wrench/force"  # Scalars |f| [N], peak over the decimation window
WRENCH_TORQUE = "robot/wrench/torque"  # Scalars |n| [Nm], peak over the decimation window
FORCE_HAPTIC = "robot/wrench/force_haptic_N"  # Scalars: the haptic-warning threshold on |f|
FORCE_STOP = "robot/wrench/force_stop_N"  # Scalars: the protective-stop limit on |f|
MOMENT_HAPTIC = "robot/wrench/torque_haptic_Nm"  # Scalars: the haptic-warning threshold on |n|
MOMENT_STOP = "robot/wrench/torque_stop_Nm"  # Scalars: the protective-stop limit on |n|

# operator and reshaper
OPERATOR_COMMAND = "operator/command"  # Points3D (green = enabled and fresh, grey otherwise)
OPERATOR_BUTTONS = "operator/buttons"  # Scalars x4 (0/1): enable, clutch, identify, constrained
OPERATOR_HAPTIC = "operator/haptic"  # TextLog
SETPOINT = "reshaper/setpoint"  # Points3D (orange = constrained, grey = passed through)
SETPOINT_ALPHA = "reshaper/alpha"  # Scalars, path parameter of constrained setpoints

# constraint (identifier)
CONSTRAINT_AXIS = "constraint/axis"  # Arrows3D: screw axis S from q (T0 origin if prismatic)
CONSTRAINT_PATH = "constraint/path"  # LineStrips3D: pose_at(alpha) positions (eq. 16)
CONSTRAINT_INFO = "constraint/info"  # TextLog: kind, r, h, MED, N
IDENT_MED = "metrics/identification/med"  # Scalars (eq. 13, weighted metric)
IDENT_SV_RATIO = "metrics/identification/sv_ratio"  # Scalars sigma2/sigma1
# the estimate over time (one point per estimate: refits while identifying, then the final)
IDENT_RADIUS_CM = "metrics/identification/radius_cm"  # Scalars r
IDENT_RADIUS_95_CM = "metrics/identification/radius_95_cm"  # Scalars x2: r -/+ 95 % half-width
IDENT_PITCH = "metrics/identification/pitch_mm_per_rad"  # Scalars h
IDENT_PITCH_95 = "metrics/identification/pitch_95_mm_per_rad"  # Scalars x2: h -/+ 95 %
IDENT_AXIS = "metrics/identification/axis"  # Scalars x3: S (x, y, z), base frame
IDENT_AXIS_95_DEG = "metrics/identification/axis_95_deg"  # Scalars: 95 % bound on the angle
IDENT_SAMPLES = "metrics/identification/samples"  # Scalars: N samples in the fit

# metrics
DEVIATION_MM = "metrics/deviation_mm"  # Scalars: TCP distance to the identified path [mm]
DEVIATION_REFERENCE_MM = "metrics/deviation_reference_mm"  # same, to a reference (true) path
LATENCY_TORQUE_MS = "metrics/latency/torque_answer_ms"  # JointState n -> TorqueCommand(n)
LATENCY_TCP_MS = "metrics/latency/tcp_answer_ms"  # JointState n -> TcpState(n)
LATENCY_SETPOINT_MS = "metrics/latency/setpoint_answer_ms"  # OperatorCommand n -> Setpoint(n)

# supervision
MODE = "controller/mode"  # TextLog
SAFETY = "events/safety"  # TextLog, level by kind
STATS = "stats"  # stats/<service>/<counter>: Scalars from NodeStats
TELEMETRY = "telemetry"  # telemetry/<counter>: this recording's own and its bus's counters

# simulation ground truth (evaluation only)
SIM_TCP = "sim/tcp"  # Points3D, decimated
SIM_FIXTURE = "sim/fixture"  # sim/fixture/<joint>: Scalars [m or rad]
SIM_PITCH = "sim/realised_pitch_m_per_rad"  # Scalars

WORLD = "/"  # ViewCoordinates (right-handed, Z up), static
