"""Frames, poses, intrinsics and quaternions: the one place where conventions live.

- World: Habitat's, Y up, metres; an agent with yaw 0 faces -Z; positive yaw turns left (about +Y).
- Camera: OpenCV, x right, y down, z forward. Poses are 4x4 float64 camera-to-world (``c2w``);
  rasterizers take world-to-camera ``viewmats``. Intrinsics are 3x3 ``K``.
- Quaternions: episodes use Habitat's [x, y, z, w]; Gaussians use gsplat's [w, x, y, z].
- Top-down maps index cells by (row, col) = (z, x) from the map origin.
"""

from __future__ import annotations

import math

import numpy as np

#: OpenCV camera axes -> OpenGL camera axes (x right, y up, z backward).
CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def intrinsics_from_hfov(width: int, height: int, hfov_deg: float) -> np.ndarray:
    """Pinhole K with square pixels and the principal point at the image centre."""
    if width <= 0 or height <= 0 or not 0.0 < hfov_deg < 180.0:
        raise ValueError(f"bad camera: width={width}, height={height}, hfov_deg={hfov_deg}")
    f = 0.5 * width / math.tan(math.radians(hfov_deg) / 2.0)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def hfov_from_intrinsics(K: np.ndarray, width: int) -> float:
    """Horizontal field of view in radians of a pinhole K for an image ``width`` pixels wide."""
    return 2.0 * math.atan(0.5 * width / K[0, 0])


def yaw_forward(yaw: float) -> np.ndarray:
    """Unit forward vector (world) of an agent with heading ``yaw`` (radians; 0 faces -Z)."""
    return np.array([-math.sin(yaw), 0.0, -math.cos(yaw)])


def quat_xyzw_from_yaw(yaw: float) -> list[float]:
    """Habitat rotation [x, y, z, w] for a rotation of ``yaw`` radians about +Y."""
    return [0.0, math.sin(yaw / 2.0), 0.0, math.cos(yaw / 2.0)]


def yaw_from_pose(pose_c2w: np.ndarray) -> float:
    """Heading (radians, 0 faces -Z, as ``yaw_forward``) of an OpenCV camera-to-world pose (4, 4)."""
    f = np.asarray(pose_c2w)[:3, 2]
    return math.atan2(-f[0], -f[2])


def yaw_from_quat_xyzw(q) -> float:
    """Heading (radians) of a Habitat [x, y, z, w] rotation, by where it sends the forward axis -Z."""
    R = rotmat_from_quat_xyzw(q)
    fwd = R @ np.array([0.0, 0.0, -1.0])
    return math.atan2(-fwd[0], -fwd[2])


def rotmat_from_quat_xyzw(q) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    return rotmat_from_quat_wxyz([w, x, y, z])


def rotmat_from_quat_wxyz(q) -> np.ndarray:
    """3x3 rotation of a (not necessarily unit) quaternion [w, x, y, z]."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_xyzw_from_rotmat(R: np.ndarray) -> list[float]:
    """Habitat [x, y, z, w] of a 3x3 rotation (Shepperd's method)."""
    m = np.asarray(R, dtype=np.float64)
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x, y, z = (m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x, y, z = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x, y, z = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s
    return [x, y, z, w]


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """OpenCV camera-to-world pose at ``eye`` with its optical axis (+z) through ``target``."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    n = np.linalg.norm(z)
    if n < 1e-9:
        raise ValueError("look_at: eye and target coincide")
    z /= n
    up = np.asarray(up, dtype=np.float64)
    x = np.cross(z, up)  # camera x (right) = forward x up; camera y (down) = forward x right
    if np.linalg.norm(x) < 1e-6:  # looking straight up/down: pick any right vector
        x = np.cross(z, np.array([0.0, 0.0, 1.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c2w = np.eye(4)
    c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = x, y, z, eye
    return c2w


def camera_pose(position, yaw: float, height: float, pitch: float = 0.0) -> np.ndarray:
    """OpenCV c2w of a camera ``height`` m above the agent's floor ``position`` with heading ``yaw``.

    ``pitch`` (radians) tilts the optical axis up when positive.
    """
    p = np.asarray(position, dtype=np.float64)
    eye = p + np.array([0.0, height, 0.0])
    fwd = yaw_forward(yaw) * math.cos(pitch) + np.array([0.0, math.sin(pitch), 0.0])
    return look_at(eye, eye + fwd)


def invert_pose(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4, dtype=np.float64)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def project(points_w: np.ndarray, c2w: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 3) -> pixel coordinates (N, 2) (pixel centres at +0.5) and camera depth z (N,)."""
    w2c = invert_pose(c2w)
    pc = points_w @ w2c[:3, :3].T + w2c[:3, 3]
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (pc[:, :2] / z[:, None]) * np.array([K[0, 0], K[1, 1]]) + np.array([K[0, 2], K[1, 2]])
    return uv, z


def backproject(depth: np.ndarray, K: np.ndarray, c2w: np.ndarray, pixels: np.ndarray | None = None) -> np.ndarray:
    """The paper's mapping P: pixels (N, 2) as (u, v) of a z-depth image -> world points (N, 3).

    Without ``pixels``, every pixel centre is back-projected and the result is (H, W, 3).
    """
    if pixels is None:
        h, w = depth.shape
        v, u = np.mgrid[0:h, 0:w]
        uv = np.stack([u.ravel() + 0.5, v.ravel() + 0.5], axis=1)
        z = depth.ravel().astype(np.float64)
    else:
        uv = np.asarray(pixels, dtype=np.float64) + 0.5
        z = depth[pixels[:, 1].astype(int), pixels[:, 0].astype(int)].astype(np.float64)
    x = (uv[:, 0] - K[0, 2]) / K[0, 0] * z
    y = (uv[:, 1] - K[1, 2]) / K[1, 1] * z
    pc = np.stack([x, y, z], axis=1)
    pw = pc @ c2w[:3, :3].T + c2w[:3, 3]
    return pw.reshape(*depth.shape, 3) if pixels is None else pw


def gl_projection(K: np.ndarray, width: int, height: int, near: float, far: float) -> np.ndarray:
    """OpenGL clip matrix equivalent to OpenCV intrinsics K (for a GL camera looking down -z).

    Rows are flipped on read-back, so image row 0 is the top, as in OpenCV.
    """
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    return np.array([
        [2 * fx / width, 0.0, 1.0 - 2 * cx / width, 0.0],
        [0.0, 2 * fy / height, 2 * cy / height - 1.0, 0.0],
        [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
        [0.0, 0.0, -1.0, 0.0],
    ])


def wrap_angle(a: float) -> float:
    """Angle in radians wrapped to (-pi, pi]."""
    return (a + math.pi) % (2 * math.pi) - math.pi if a != math.pi else a


def habitat_camera_to_c2w(position, rotation_xyzw) -> np.ndarray:
    """OpenCV c2w of a Habitat camera (position, [x, y, z, w] rotation of its -Z-forward, Y-up frame)."""
    c2w = np.eye(4)
    c2w[:3, :3] = rotmat_from_quat_xyzw(rotation_xyzw) @ CV_TO_GL[:3, :3]
    c2w[:3, 3] = np.asarray(position, dtype=np.float64)
    return c2w


def c2w_to_habitat_camera(c2w: np.ndarray) -> tuple[list[float], list[float]]:
    """Inverse of :func:`habitat_camera_to_c2w`: (position, rotation [x, y, z, w])."""
    R_gl = np.asarray(c2w)[:3, :3] @ CV_TO_GL[:3, :3]
    return [float(v) for v in np.asarray(c2w)[:3, 3]], quat_xyzw_from_rotmat(R_gl)
