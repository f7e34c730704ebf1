"""A robot built from a URDF and its YAML sidecar (:mod:`robots.sidecar`).

:class:`UrdfRobot` gives the Pinocchio model (the URDF read by Pinocchio, other movable joints
locked, the sidecar's frames and bodies added, armature and torque limits set) and a MuJoCo
``MjSpec`` (MuJoCo's own URDF import, the same additions, plus a motor per joint and the F/T
force/torque sensors at ``ft_sensor``). Frame names are the Pinocchio frame names and the
MuJoCo site names: ``flange``, ``ft_sensor``, ``tcp``.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from robots.description import rpy_to_matrix
from robots.mujoco_conventions import quat_from_matrix_wxyz
from robots.sidecar import FRAMES, Sidecar, SidecarError
from robots.urdf import indy7_urdf, with_mujoco_compiler

Array = NDArray[np.float64]

GENERATED = {"indy7": indy7_urdf}
"""URDFs written by this package, by robot name."""
EXAMPLE_ROBOT_DATA = "example-robot-data"
ROBOTS_EXTRA = "pip install 'screwrail[robots]'"
GRAVITY = (0.0, 0.0, -9.81)  # [m/s^2] base frame
ARM_CONTYPE = 1  # as robots.indy7: arm geoms collide with conaffinity-1 geoms, not each other
ARM_CONAFFINITY = 0


class MissingRobotDataError(RuntimeError):
    """The package that ships a robot's URDF is not installed."""


def example_robot_data_root() -> Path:
    """The folder ``robots/`` of the installed ``example-robot-data`` package."""
    try:
        dist = importlib.metadata.distribution(EXAMPLE_ROBOT_DATA)
    except importlib.metadata.PackageNotFoundError as e:
        raise MissingRobotDataError(
            f"the package {EXAMPLE_ROBOT_DATA!r} is not installed ({ROBOTS_EXTRA})") from e
    root = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data")))
    if not (root / "robots").is_dir():
        raise MissingRobotDataError(
            f"{EXAMPLE_ROBOT_DATA} is installed but {root}/robots is missing")
    return root


def _se3(xyz: tuple[float, float, float], rpy: tuple[float, float, float]) -> pin.SE3:
    return pin.SE3(rpy_to_matrix(rpy), np.array(xyz, dtype=float))


@dataclass(frozen=True)
class UrdfRobot:
    """A URDF (``urdf_text``) and its sidecar; ``package_root`` resolves ``package://`` paths
    of meshes (the folder that holds the package's own folder)."""

    sidecar: Sidecar
    urdf_text: str
    package_root: Path | None = None

    @property
    def name(self) -> str:
        return self.sidecar.name

    @property
    def n_joints(self) -> int:
        return self.sidecar.n_joints

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.sidecar.joints

    def array(self, key: str) -> Array:
        """A ruled value of the sidecar as an array (``torque_limits``, ``home_q``, ...)."""
        return np.array(self.sidecar.value(key), dtype=float)

    # -- frames ---------------------------------------------------------------------------
    def frame_in_link(self, frame: str) -> tuple[str, pin.SE3]:
        """The URDF link a sidecar frame is fixed to, and its placement in that link."""
        specs = {f.name: f for f in self.sidecar.frames}
        chain = pin.SE3.Identity()
        name, seen = frame, set()
        while name in specs and name not in seen:
            seen.add(name)
            spec = specs[name]
            if spec.link is not None:
                return spec.link, chain
            chain = _se3(spec.xyz, spec.rpy) * chain
            assert spec.parent is not None
            name = spec.parent
        if name in seen:
            raise SidecarError(f"{self.name}: frames form a cycle through {name!r}")
        return name, chain

    # -- Pinocchio -------------------------------------------------------------------------
    @cached_property
    def _full_model(self) -> pin.Model:
        return pin.buildModelFromXML(self.urdf_text)

    def pinocchio_model(self) -> pin.Model:
        """The nominal Pinocchio model: actuated joints in the sidecar's order, the other movable
        joints locked, frames ``flange``/``ft_sensor``/``tcp`` (OP_FRAME unless a URDF link is
        named so), the sidecar's bodies, armature, effort limits = torque limits, gravity."""
        full = self._full_model
        names = [full.names[i] for i in range(1, full.njoints)]
        unknown = [j for j in (*self.joint_names, *self.sidecar.locked) if j not in names]
        if unknown:
            raise SidecarError(f"{self.name}: joints {unknown} not in the URDF; it has {names}")
        free = [j for j in names if j not in self.joint_names and j not in self.sidecar.locked
                and full.joints[full.getJointId(j)].nq > 0]
        if free:
            raise SidecarError(f"{self.name}: URDF joints {free} are neither actuated nor locked")
        q_ref = pin.neutral(full)
        for j, v in self.sidecar.locked.items():
            q_ref[full.joints[full.getJointId(j)].idx_q] = v
        lock = [full.getJointId(j) for j in self.sidecar.locked]
        model = pin.buildReducedModel(full, lock, q_ref) if lock else full.copy()
        order = [model.names[i] for i in range(1, model.njoints)]
        if tuple(order) != self.joint_names or model.nq != self.n_joints:
            raise SidecarError(f"{self.name}: URDF joint order {order} differs from the sidecar's"
                               f" {list(self.joint_names)}, or a joint is not 1-DoF")
        model.name = self.name
        for spec in self.sidecar.frames:
            if spec.link is not None:
                if not model.existFrame(spec.link):
                    raise SidecarError(f"{self.name}: frame {spec.name!r}: no link {spec.link!r}")
                if spec.link != spec.name:
                    f = model.frames[model.getFrameId(spec.link)]
                    model.addFrame(pin.Frame(spec.name, f.parentJoint, model.getFrameId(
                        spec.link), f.placement, pin.FrameType.OP_FRAME))
                continue
            link, local = self.frame_in_link(spec.name)
            if not model.existFrame(link):
                raise SidecarError(f"{self.name}: frame {spec.name!r}: no link {link!r}")
            f = model.frames[model.getFrameId(link)]
            model.addFrame(pin.Frame(spec.name, f.parentJoint, model.getFrameId(link),
                                     f.placement * local, pin.FrameType.OP_FRAME))
        for body in self.sidecar.bodies:
            f = model.frames[model.getFrameId(body.frame)]
            inertia = pin.Inertia(body.mass, np.array(body.com), np.array(body.inertia))
            model.appendBodyToJoint(f.parentJoint, inertia, f.placement)
        model.armature = self.array("armature")
        model.effortLimit = self.array("torque_limits")
        model.gravity = pin.Motion(np.array(GRAVITY), np.zeros(3))
        return model

    # -- MuJoCo ----------------------------------------------------------------------------
    def _mujoco_urdf(self) -> str:
        text = self.urdf_text
        if self.package_root is not None:
            text = text.replace("package://", self.package_root.as_posix() + "/")
        return with_mujoco_compiler(text)

    def mujoco_spec(self) -> mujoco.MjSpec:
        """MuJoCo's import of the URDF (every link a body of its name), the locked joints
        removed (they must be locked at 0), the sidecar's bodies, sites ``flange``,
        ``ft_sensor``, ``tcp``, armature and range, motors ``motor0..`` (gear 1, unclamped) and
        the sensors ``ft_force``/``ft_torque`` on ``ft_sensor``."""
        spec = mujoco.MjSpec.from_string(self._mujoco_urdf())
        spec.modelname = self.name
        spec.option.timestep = 0.001
        spec.option.gravity = list(GRAVITY)
        joints = {j.name: j for j in spec.joints}
        for eq in list(spec.equalities):  # a mimic joint's coupling to a locked joint goes too
            if eq.name1 in self.sidecar.locked or eq.name2 in self.sidecar.locked:
                spec.delete(eq)
        for name, value in self.sidecar.locked.items():
            if value != 0.0:
                raise SidecarError(f"{self.name}: MuJoCo needs locked joint {name!r} at 0")
            spec.delete(joints.pop(name))
        if tuple(joints) != self.joint_names:
            raise SidecarError(f"{self.name}: MuJoCo joints {list(joints)} differ from the "
                               f"sidecar's {list(self.joint_names)}")
        for geom in spec.geoms:  # the arm collides with fixtures and the floor, not itself
            geom.contype, geom.conaffinity = ARM_CONTYPE, ARM_CONAFFINITY
        armature = self.array("armature")
        for k, name in enumerate(self.joint_names):
            joints[name].armature = float(armature[k])
        bodies = {b.name: b for b in spec.bodies}
        for body in self.sidecar.bodies:
            link, local = self.frame_in_link(body.frame)
            b = bodies[link].add_body(name=body.name, pos=list(local.translation),
                                      quat=list(quat_from_matrix_wxyz(local.rotation)))
            b.explicitinertial = True
            b.mass = body.mass
            b.ipos = list(body.com)
            b.iquat = [1.0, 0.0, 0.0, 0.0]
            b.fullinertia = [body.inertia[0][0], body.inertia[1][1], body.inertia[2][2],
                             0.0, 0.0, 0.0]
        for frame in FRAMES:
            link, local = self.frame_in_link(frame)
            if link not in bodies:
                raise SidecarError(f"{self.name}: frame {frame!r}: no MuJoCo body {link!r}")
            bodies[link].add_site(name=frame, pos=list(local.translation),
                                  quat=list(quat_from_matrix_wxyz(local.rotation)),
                                  size=[0.006, 0.0, 0.0])
        for kind, sensor in (("ft_force", mujoco.mjtSensor.mjSENS_FORCE),
                             ("ft_torque", mujoco.mjtSensor.mjSENS_TORQUE)):
            spec.add_sensor(name=kind, type=sensor, objtype=mujoco.mjtObj.mjOBJ_SITE,
                            objname="ft_sensor")
        for k, name in enumerate(self.joint_names):
            act = spec.add_actuator(name=f"motor{k}", target=name)
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.gainprm[0] = 1.0
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        return spec


def urdf_text_for(sidecar: Sidecar) -> tuple[str, Path | None]:
    """The URDF text a sidecar names, and the root its ``package://`` paths resolve in."""
    if sidecar.urdf_source == "generated":
        if sidecar.name not in GENERATED:
            raise SidecarError(f"{sidecar.name}: no generated URDF; have {sorted(GENERATED)}")
        return GENERATED[sidecar.name](), None
    root = example_robot_data_root()
    path = root / "robots" / sidecar.urdf_path
    if not path.is_file():
        raise MissingRobotDataError(f"{EXAMPLE_ROBOT_DATA} has no {sidecar.urdf_path}")
    return path.read_text(), root.parent


def build_robot(sidecar: Sidecar) -> UrdfRobot:
    """The robot a sidecar describes (its URDF found as the sidecar says)."""
    text, root = urdf_text_for(sidecar)
    return UrdfRobot(sidecar, text, root)
