"""Geometry: rotations (w, x, y, z), the 6D representation, rigid transforms, cameras."""

from gamma.geometry.camera import (
    OPENGL_TO_OPENCV,
    ROI_RADIUS,
    depth_to_camera_points,
    depth_to_world_points,
    extract_roi,
    intrinsics_from_fov,
    look_at,
    pixel_rays,
    roi_mask,
)
from gamma.geometry.conventions import (
    from_scipy,
    graspnet_rotation_to_quat,
    quat_to_graspnet_rotation,
    to_scipy,
    wxyz_to_xyzw,
    xyzw_to_wxyz,
)
from gamma.geometry.rot6d import matrix_to_rot6d, quat_to_rot6d, rot6d_to_matrix, rot6d_to_quat
from gamma.geometry.rotations import (
    matrix_to_quat,
    quat_angle,
    quat_apply,
    quat_canonical,
    quat_conjugate,
    quat_from_axis_angle,
    quat_multiply,
    quat_norm,
    quat_normalize,
    quat_to_matrix,
    random_quaternions,
    slerp,
)
from gamma.geometry.transforms import (
    check_pose,
    check_rotation,
    invert_pose,
    make_pose,
    pose_to_quat_pos,
    transform_points,
)

__all__ = [
    "OPENGL_TO_OPENCV", "ROI_RADIUS", "check_pose", "check_rotation", "depth_to_camera_points",
    "depth_to_world_points", "extract_roi", "from_scipy", "graspnet_rotation_to_quat",
    "intrinsics_from_fov", "invert_pose", "look_at", "make_pose", "matrix_to_quat",
    "matrix_to_rot6d",
    "pixel_rays", "pose_to_quat_pos", "quat_angle", "quat_apply", "quat_canonical",
    "quat_conjugate", "quat_from_axis_angle", "quat_multiply", "quat_norm",
    "quat_normalize",
    "quat_to_graspnet_rotation", "quat_to_matrix", "quat_to_rot6d", "random_quaternions",
    "roi_mask", "rot6d_to_matrix", "rot6d_to_quat", "slerp", "to_scipy", "transform_points",
    "wxyz_to_xyzw", "xyzw_to_wxyz",
]
