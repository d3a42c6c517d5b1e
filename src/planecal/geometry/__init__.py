"""Geometry layer: rotations, poses, frame conventions and plane homographies.

Conventions (stated once, for the whole package; see docs/conventions.md and tests/geometry):

* Pixels ``(u, v)``: u to the right, v downwards; the centre of the top-left pixel is (0, 0).
* Camera frame: x right, y down, z forward; ``X_cam = R X_world + t`` (``cam_from_world``);
  a point is in front of the camera iff ``Z_cam > 0``.
* ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels.
* Poses are named ``a_from_b`` and compose as ``a_from_b @ b_from_c == a_from_c``.
* Photogrammetric frame (Zhang Yong-jun 2003): ``x = u``, ``y = -v``, ``R_cv = diag(1,-1,-1) R_pg^T``.
"""

from .frames import (
    D_FLIP,
    H_pg_from_H_pix,
    R_cv_from_R_pg,
    R_pg_from_R_cv,
    cam_from_world_from_exterior,
    exterior_from_cam_from_world,
    pg_from_pixel,
    pixel_from_pg,
)
from .homography import (
    HomographyFit,
    apply_homography,
    estimate_homographies,
    homography_dlt,
    refine_homographies,
)
from .pose import Pose
from .rotation import (
    R_from_azimuth_tilt_swing,
    R_from_opk,
    R_from_rotvec,
    R_from_rpy,
    Rx,
    Ry,
    Rz,
    hat,
    left_jacobian_inverse,
    nearest_rotation,
    opk_from_R,
    rotation_angle,
    rotvec_from_R,
    rpy_from_R,
    skew,
)

__all__ = [
    "D_FLIP",
    "H_pg_from_H_pix",
    "HomographyFit",
    "Pose",
    "R_cv_from_R_pg",
    "R_from_azimuth_tilt_swing",
    "R_from_opk",
    "R_from_rotvec",
    "R_from_rpy",
    "R_pg_from_R_cv",
    "Rx",
    "Ry",
    "Rz",
    "apply_homography",
    "cam_from_world_from_exterior",
    "estimate_homographies",
    "exterior_from_cam_from_world",
    "homography_dlt",
    "left_jacobian_inverse",
    "nearest_rotation",
    "opk_from_R",
    "pg_from_pixel",
    "pixel_from_pg",
    "refine_homographies",
    "rotation_angle",
    "rotvec_from_R",
    "rpy_from_R",
    "hat",
    "skew",
]
