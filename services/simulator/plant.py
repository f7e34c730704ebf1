"""Compose the plant: the arm (with its mismatch) + a scene's fixture + the attachment weld."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from robots import indy7
from robots.description import JOINT_NAMES
from services.simulator.elasticity import ROTOR_JOINT, add_joint_elasticity, rotor_addresses
from services.simulator.fixtures import (
    COUPLING_EQ,
    HANDLE_BODY,
    HINGE_JOINT,
    MOVING_BODY,
    SLIDE_JOINT,
    GraspCompliance,
    add_fixture,
)
from services.simulator.mismatch import ModelMismatch
from services.simulator.scenes import Scene

Array = NDArray[np.float64]

ATTACH_EQ = "attach"
ATTACH_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
TOOL_BODY = "tool"
FT_SITE = "ft_sensor"
TCP_SITE = "tcp"
DT = 0.001  # [s]


@dataclass(frozen=True)
class PlantIndex:
    """Ids and addresses into the compiled plant (all int, fixed after compile)."""

    arm_qpos: Array  # (6,) int qpos addresses of joint0..5
    arm_dof: Array  # (6,) int dof addresses
    fixture_qpos: dict[str, int]  # fixture joint name -> qpos address
    tool_body: int
    handle_body: int
    ft_site: int
    tcp_site: int
    grip_site: int
    force_adr: int  # sensordata address of ft_force (3)
    torque_adr: int  # sensordata address of ft_torque (3)
    attach_eq: int
    coupling_eq: int  # -1 if not helical
    ft_tool_mass: float  # [kg] subtree below the sensor (tool + payload)
    ft_tool_com: Array  # (3,) its COM in the sensor frame [m]
    motor_qpos: Array  # (6,) int qpos addresses of the encoders (= arm_qpos for rigid joints)
    motor_dof: Array  # (6,) int dof addresses the motor torque acts on (= arm_dof if rigid)

    @property
    def elastic(self) -> bool:
        """The joints are two-mass (rotor + flex spline + link)."""
        return not np.array_equal(self.motor_qpos, self.arm_qpos)


def build_plant(scene: Scene, mismatch: ModelMismatch) -> tuple[mujoco.MjModel, PlantIndex]:
    """The compiled MuJoCo plant of ``scene`` with ``mismatch`` applied, and its index."""
    spec = indy7.mjcf_spec(payload=mismatch.payload, link_scale=mismatch.link_scale)
    spec.modelname = f"screwrail_{scene.name}"
    spec.option.timestep = DT if mismatch.physics_substeps == 1 else mismatch.physics_dt
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for k, name in enumerate(JOINT_NAMES):
        joint = spec.joint(name)
        joint.damping = [float(mismatch.joint_damping[k]), 0.0, 0.0]
        joint.frictionloss = float(mismatch.joint_coulomb[k])
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[2.0, 2.0, 0.05],
        rgba=[0.9, 0.9, 0.9, 1.0],
        contype=0,
        conaffinity=1,
    )
    spec.worldbody.add_light(pos=[0.0, 0.0, 3.0], dir=[0.0, 0.0, -1.0])
    grasp = None
    if mismatch.attachment_stiffness is not None:
        grasp = GraspCompliance(mismatch.attachment_stiffness, mismatch.attachment_damping)
    add_fixture(spec, scene.fixture, grasp)
    weld = spec.add_equality(
        name=ATTACH_EQ,
        type=mujoco.mjtEq.mjEQ_WELD,
        name1=TOOL_BODY,
        name2=HANDLE_BODY,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
    )
    weld.active = False
    weld.solref = list(mismatch.attachment_solref)
    weld.solimp = list(ATTACH_SOLIMP)
    for a in (TOOL_BODY, "ft_housing", "link6"):
        for b in (HANDLE_BODY, MOVING_BODY):
            spec.add_exclude(bodyname1=a, bodyname2=b)
    if mismatch.joint_elasticity is not None:  # last: the rotor joints follow every other
        add_joint_elasticity(spec, mismatch.joint_elasticity, mismatch.joint_damping,
                             mismatch.joint_coulomb)
    model = spec.compile()
    return model, _index(model)


def _id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    i = int(mujoco.mj_name2id(model, obj, name))
    if i < 0:
        raise KeyError(f"{obj.name} {name!r} not found in plant {model.names[:64]!r}")
    return i


def _index(model: mujoco.MjModel) -> PlantIndex:
    O = mujoco.mjtObj
    jids = [_id(model, O.mjOBJ_JOINT, n) for n in JOINT_NAMES]
    fixture_qpos = {}
    for name in (SLIDE_JOINT, HINGE_JOINT):
        j = int(mujoco.mj_name2id(model, O.mjOBJ_JOINT, name))
        if j >= 0:
            fixture_qpos[name] = int(model.jnt_qposadr[j])
    tool = _id(model, O.mjOBJ_BODY, TOOL_BODY)
    ft_site = _id(model, O.mjOBJ_SITE, FT_SITE)
    # tool subtree (tool + payload) mass and COM in the sensor frame, at qpos0 (rigid subtree)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    R_ws = data.site_xmat[ft_site].reshape(3, 3)
    com_s = R_ws.T @ (data.subtree_com[tool] - data.site_xpos[ft_site])
    arm_qpos = np.array([model.jnt_qposadr[j] for j in jids])
    arm_dof = np.array([model.jnt_dofadr[j] for j in jids])
    motor_qpos, motor_dof = arm_qpos, arm_dof
    if int(mujoco.mj_name2id(model, O.mjOBJ_JOINT, ROTOR_JOINT.format(0))) >= 0:
        motor_qpos, motor_dof = rotor_addresses(model)
    return PlantIndex(
        arm_qpos=arm_qpos,
        arm_dof=arm_dof,
        fixture_qpos=fixture_qpos,
        tool_body=tool,
        handle_body=_id(model, O.mjOBJ_BODY, HANDLE_BODY),
        ft_site=ft_site,
        tcp_site=_id(model, O.mjOBJ_SITE, TCP_SITE),
        grip_site=_id(model, O.mjOBJ_SITE, "fx_grip"),
        force_adr=int(model.sensor_adr[_id(model, O.mjOBJ_SENSOR, "ft_force")]),
        torque_adr=int(model.sensor_adr[_id(model, O.mjOBJ_SENSOR, "ft_torque")]),
        attach_eq=_id(model, O.mjOBJ_EQUALITY, ATTACH_EQ),
        coupling_eq=int(mujoco.mj_name2id(model, O.mjOBJ_EQUALITY, COUPLING_EQ)),
        ft_tool_mass=float(model.body_subtreemass[tool]),
        ft_tool_com=com_s,
        motor_qpos=motor_qpos,
        motor_dof=motor_dof,
    )


def set_weld_to_current_pose(model: mujoco.MjModel, data: mujoco.MjData, idx: PlantIndex) -> None:
    """Write the weld's relative pose = the tool-handle pose now (so attaching never snaps).

    MuJoCo weld ``eq_data``: anchor (3, in body2), relpos (3, body2's anchor in body1),
    relquat (4, wxyz, body1 -> body2), torquescale (1). body1 = tool, body2 = handle.
    """
    p1, p2 = data.xpos[idx.tool_body], data.xpos[idx.handle_body]
    q1, q2 = data.xquat[idx.tool_body], data.xquat[idx.handle_body]
    R1 = data.xmat[idx.tool_body].reshape(3, 3)
    q1_inv = np.zeros(4)
    mujoco.mju_negQuat(q1_inv, q1)
    rel = np.zeros(4)
    mujoco.mju_mulQuat(rel, q1_inv, q2)
    eq = model.eq_data[idx.attach_eq]
    eq[0:3] = 0.0
    eq[3:6] = R1.T @ (p2 - p1)
    eq[6:10] = rel
    eq[10] = 1.0
