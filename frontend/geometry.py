"""SE(2) and SE(3) helpers on homogeneous numpy matrices.

Every function accepts one pose or a stack: ``(3, 3)`` / ``(N, 3, 3)`` for SE(2) and
``(4, 4)`` / ``(N, 4, 4)`` for SE(3). Tangent vectors follow GTSAM's convention:
``(x, y, theta)`` for SE(2) and ``(rx, ry, rz, x, y, z)`` (rotation first) for SE(3).
Angles are in radians, lengths in metres.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "wrap_angle",
    "se2",
    "se2_params",
    "se2_inverse",
    "se2_exp",
    "se2_log",
    "se2_to_se3",
    "se3_to_se2",
    "so3_exp",
    "so3_log",
    "se3",
    "se3_inverse",
    "se3_exp",
    "se3_log",
    "quat_to_rotation",
    "rotation_to_quat",
    "relative",
    "inverse",
]

_SMALL = 1e-10


def wrap_angle(angle):
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


def se2(x, y, theta) -> np.ndarray:
    """Build SE(2) matrices from position [m] and heading [rad].

    Scalars give shape (3, 3); arrays of shape (N,) give (N, 3, 3).
    """
    x, y, theta = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (x, y, theta)))
    c, s = np.cos(theta), np.sin(theta)
    T = np.zeros(x.shape + (3, 3))
    T[..., 0, 0], T[..., 0, 1], T[..., 0, 2] = c, -s, x
    T[..., 1, 0], T[..., 1, 1], T[..., 1, 2] = s, c, y
    T[..., 2, 2] = 1.0
    return T


def se2_params(T: np.ndarray) -> np.ndarray:
    """(x, y, theta) of SE(2) matrices, shape (..., 3)."""
    T = np.asarray(T, dtype=np.float64)
    return np.stack([T[..., 0, 2], T[..., 1, 2], np.arctan2(T[..., 1, 0], T[..., 0, 0])], -1)


def se2_inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of SE(2) matrices (closed form)."""
    T = np.asarray(T, dtype=np.float64)
    R_t = np.swapaxes(T[..., :2, :2], -1, -2)
    out = np.zeros_like(T)
    out[..., :2, :2] = R_t
    out[..., :2, 2] = -np.einsum("...ij,...j->...i", R_t, T[..., :2, 2])
    out[..., 2, 2] = 1.0
    return out


def _se2_v_coefficients(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients a = sin(t)/t and b = (1 - cos(t))/t of the SE(2) V matrix."""
    small = np.abs(theta) < 1e-6
    t = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(t) / t)
    b = np.where(small, theta / 2.0 - theta**3 / 24.0, (1.0 - np.cos(t)) / t)
    return a, b


def se2_exp(xi: np.ndarray) -> np.ndarray:
    """Exponential map from tangent (x, y, theta), shape (..., 3), to SE(2) matrices."""
    xi = np.asarray(xi, dtype=np.float64)
    theta = xi[..., 2]
    a, b = _se2_v_coefficients(theta)
    x = a * xi[..., 0] - b * xi[..., 1]
    y = b * xi[..., 0] + a * xi[..., 1]
    return se2(x, y, theta)


def se2_log(T: np.ndarray) -> np.ndarray:
    """Logarithm map of SE(2) matrices to tangent (x, y, theta), shape (..., 3)."""
    x, y, theta = np.moveaxis(se2_params(T), -1, 0)
    a, b = _se2_v_coefficients(theta)
    det = a * a + b * b
    u = (a * x + b * y) / det
    v = (-b * x + a * y) / det
    return np.stack([u, v, theta], -1)


def se2_to_se3(T: np.ndarray) -> np.ndarray:
    """Lift SE(2) matrices (..., 3, 3) into SE(3) (..., 4, 4) on the z = 0 plane."""
    T = np.asarray(T, dtype=np.float64)
    out = np.zeros(T.shape[:-2] + (4, 4))
    out[..., :2, :2] = T[..., :2, :2]
    out[..., :2, 3] = T[..., :2, 2]
    out[..., 2, 2] = 1.0
    out[..., 3, 3] = 1.0
    return out


def se3_to_se2(T: np.ndarray) -> np.ndarray:
    """Project SE(3) matrices onto the x-y plane: keep x, y and the yaw of the x axis."""
    T = np.asarray(T, dtype=np.float64)
    yaw = np.arctan2(T[..., 1, 0], T[..., 0, 0])
    return se2(T[..., 0, 3], T[..., 1, 3], yaw)


def _hat(w: np.ndarray) -> np.ndarray:
    W = np.zeros(w.shape[:-1] + (3, 3))
    W[..., 0, 1], W[..., 0, 2] = -w[..., 2], w[..., 1]
    W[..., 1, 0], W[..., 1, 2] = w[..., 2], -w[..., 0]
    W[..., 2, 0], W[..., 2, 1] = -w[..., 1], w[..., 0]
    return W


def _so3_coefficients(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A = sin t / t, B = (1 - cos t) / t^2, C = (t - sin t) / t^3 with Taylor series near 0."""
    small = theta < 1e-4
    t = np.where(small, 1.0, theta)
    t2 = theta**2
    A = np.where(small, 1.0 - t2 / 6.0, np.sin(t) / t)
    B = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(t)) / t**2)
    C = np.where(small, 1.0 / 6.0 - t2 / 120.0, (t - np.sin(t)) / t**3)
    return A, B, C


def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from rotation vectors (..., 3) [rad] (Rodrigues)."""
    w = np.asarray(w, dtype=np.float64)
    theta = np.linalg.norm(w, axis=-1)
    A, B, _ = _so3_coefficients(theta)
    W = _hat(w)
    return np.eye(3) + A[..., None, None] * W + B[..., None, None] * (W @ W)


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) [rad] of rotation matrices (..., 3, 3); robust near pi."""
    R = np.asarray(R, dtype=np.float64)
    # Via the quaternion: stable for every angle, including pi.
    q = rotation_to_quat(R)  # (x, y, z, w), w >= 0
    v, w = q[..., :3], q[..., 3]
    n = np.linalg.norm(v, axis=-1)
    theta = 2.0 * np.arctan2(n, w)
    small = n < _SMALL
    scale = np.where(small, 2.0 / np.where(w == 0, 1.0, w), theta / np.where(small, 1.0, n))
    return v * scale[..., None]


def se3(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """SE(3) matrices from rotations (..., 3, 3) and translations (..., 3) [m]."""
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    out = np.zeros(np.broadcast_shapes(R.shape[:-2], t.shape[:-1]) + (4, 4))
    out[..., :3, :3] = R
    out[..., :3, 3] = t
    out[..., 3, 3] = 1.0
    return out


def se3_inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of SE(3) matrices (closed form)."""
    T = np.asarray(T, dtype=np.float64)
    R_t = np.swapaxes(T[..., :3, :3], -1, -2)
    return se3(R_t, -np.einsum("...ij,...j->...i", R_t, T[..., :3, 3]))


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """SE(3) matrices from tangent vectors (rx, ry, rz, x, y, z), shape (..., 6)."""
    xi = np.asarray(xi, dtype=np.float64)
    w, u = xi[..., :3], xi[..., 3:]
    theta = np.linalg.norm(w, axis=-1)
    _, B, C = _so3_coefficients(theta)
    W = _hat(w)
    V = np.eye(3) + B[..., None, None] * W + C[..., None, None] * (W @ W)
    return se3(so3_exp(w), np.einsum("...ij,...j->...i", V, u))


def se3_log(T: np.ndarray) -> np.ndarray:
    """Tangent vectors (rx, ry, rz, x, y, z), shape (..., 6), of SE(3) matrices."""
    T = np.asarray(T, dtype=np.float64)
    w = so3_log(T[..., :3, :3])
    theta = np.linalg.norm(w, axis=-1)
    A, B, _ = _so3_coefficients(theta)
    small = theta < 1e-4
    t = np.where(small, 1.0, theta)
    # V^-1 = I - W/2 + (1/t^2)(1 - A/(2B)) W^2
    D = np.where(small, 1.0 / 12.0 + theta**2 / 720.0, (1.0 - A / (2.0 * B)) / t**2)
    W = _hat(w)
    V_inv = np.eye(3) - 0.5 * W + D[..., None, None] * (W @ W)
    u = np.einsum("...ij,...j->...i", V_inv, T[..., :3, 3])
    return np.concatenate([w, u], -1)


def quat_to_rotation(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from quaternions (qx, qy, qz, qw), shape (..., 4).

    The quaternion is normalised first; a zero quaternion raises ``ValueError``.
    """
    q = np.asarray(q, dtype=np.float64)
    if not np.all(np.isfinite(q)):
        raise ValueError("quaternion contains NaN or inf")
    # Scale by the largest component first, so that the norm of a huge quaternion cannot overflow.
    q = q / np.maximum(np.abs(q).max(axis=-1, keepdims=True), np.finfo(np.float64).tiny)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < _SMALL):
        raise ValueError("quaternion of zero norm")
    x, y, z, w = np.moveaxis(q / n, -1, 0)
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def rotation_to_quat(R: np.ndarray) -> np.ndarray:
    """Quaternions (qx, qy, qz, qw) with qw >= 0 from rotation matrices (..., 3, 3).

    Uses the largest-diagonal branch (Shepperd) for stability.
    """
    R = np.asarray(R, dtype=np.float64)
    batch = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    tr = np.trace(R, axis1=1, axis2=2)
    diag = np.stack([R[:, 0, 0], R[:, 1, 1], R[:, 2, 2], tr], 1)
    k = np.argmax(diag, 1)
    q = np.empty((len(R), 4))
    for i in range(len(R)):
        m = R[i]
        if k[i] == 3:
            s = 2.0 * np.sqrt(1.0 + tr[i])
            q[i] = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
        elif k[i] == 0:
            s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
            q[i] = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
        elif k[i] == 1:
            s = 2.0 * np.sqrt(1.0 - m[0, 0] + m[1, 1] - m[2, 2])
            q[i] = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
        else:
            s = 2.0 * np.sqrt(1.0 - m[0, 0] - m[1, 1] + m[2, 2])
            q[i] = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1.0
    return q.reshape(batch + (4,))


def inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of SE(2) or SE(3) matrices, chosen by the matrix size."""
    T = np.asarray(T, dtype=np.float64)
    return se2_inverse(T) if T.shape[-1] == 3 else se3_inverse(T)


def relative(T_world_a: np.ndarray, T_world_b: np.ndarray) -> np.ndarray:
    """``T_a_b = inv(T_world_a) @ T_world_b`` for SE(2) or SE(3) (stacks broadcast)."""
    return inverse(T_world_a) @ np.asarray(T_world_b, dtype=np.float64)
