"""se3: Lie group math for screwrail (SO(3), SE(3), screws, the constraint path).

Conventions (the one place they are stated in code):
- SI units; twists (v, w) linear first; wrenches (f, n) force first.
- Quaternions (x, y, z, w) in our API and on the wire.
- dexp_x = sum_k ad_x^k/(k+1)!; body twist V = dexp_{-lam} lam_dot (eq. 19).
- Screw pitch h [m/rad] = xi.eta/|xi|^2 (standard; not the paper's eq. 12).
"""

from se3.group import Ad, ad, dexp, dexp_dot, dexp_inv, exp, hat, inverse, log, vee
from se3.line import DEFAULT_RHO, ConstraintLine, metric
from se3.pose import (
    UNIT_QUATERNION_TOLERANCE,
    is_rigid_transform,
    pose_from_pq,
    pq_from_pose,
    quat_normalize,
)
from se3.screw import (
    Screw,
    ScrewKind,
    screw_from_line,
    screw_to_base,
    screw_to_frame,
    twist_from_screw,
)
from se3.so3 import (
    matrix_to_quat,
    quat_to_matrix,
    rotation_angle,
    so3_dexp,
    so3_dexp_inv,
    so3_exp,
    so3_hat,
    so3_log,
    so3_vee,
)

__all__ = [
    "DEFAULT_RHO",
    "UNIT_QUATERNION_TOLERANCE",
    "Ad",
    "ConstraintLine",
    "Screw",
    "ScrewKind",
    "ad",
    "dexp",
    "dexp_dot",
    "dexp_inv",
    "exp",
    "hat",
    "inverse",
    "is_rigid_transform",
    "log",
    "matrix_to_quat",
    "metric",
    "pose_from_pq",
    "pq_from_pose",
    "quat_normalize",
    "quat_to_matrix",
    "rotation_angle",
    "screw_from_line",
    "screw_to_base",
    "screw_to_frame",
    "so3_dexp",
    "so3_dexp_inv",
    "so3_exp",
    "so3_hat",
    "so3_log",
    "so3_vee",
    "twist_from_screw",
    "vee",
]
