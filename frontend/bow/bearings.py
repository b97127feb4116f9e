"""Image points to unit bearing vectors in the robot body frame, per camera model.

Body frame: x forward, y left, z up (the project's SE(2) convention, headings counter-clockwise).
Image points are OpenCV keypoint coordinates: pixel ``(u, v)`` has its centre at integer ``u, v``,
``u`` along the columns, ``v`` down the rows.

- ``equirectangular``: the synthetic world's panoramas (``frontend.datasets.synthetic``): column
  ``u`` looks along azimuth ``-2 pi u / W`` (clockwise from forward), rows are linear in elevation
  with the same angular pitch as the columns (``2 pi / W`` per pixel) and the horizon between the
  two middle rows, i.e. row ``v`` is at elevation ``(H / 2 - v - 1/2) 2 pi / W``. Exact.
- ``pinhole``: optical axis forward, principal point at the image centre, square pixels, focal
  length from the horizontal field of view ``fov_deg`` (datasets without intrinsics, Lip6 Outdoor).
- ``catadioptric``: the unified sphere model (Geyer; Barreto) with mirror parameter ``xi`` and
  intrinsics ``fx, fy, cx, cy``; camera axis up (body z), image x to body -y, image y to body x. Needs a
  calibration, which no dataset here provides.
"""

from __future__ import annotations

import numpy as np

__all__ = ["equirectangular_bearings", "pinhole_bearings", "unified_sphere_bearings", "image_bearings"]


def _spherical(azimuth: np.ndarray, elevation: np.ndarray) -> np.ndarray:
    c = np.cos(elevation)
    return np.stack([c * np.cos(azimuth), c * np.sin(azimuth), np.sin(elevation)], axis=-1)


def equirectangular_bearings(points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Bearings of panorama points, shape (N, 3), unit norm.

    Parameters
    ----------
    points : ndarray, shape (N, 2)
        ``(u, v)`` pixel coordinates [pixels].
    width, height : int
        Panorama size [pixels]; the width spans 360 degrees.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    pitch = 2.0 * np.pi / width  # rad per pixel, both axes
    return _spherical(-pitch * p[:, 0], pitch * (height / 2.0 - p[:, 1] - 0.5))


def pinhole_bearings(points: np.ndarray, width: int, height: int, fov_deg: float) -> np.ndarray:
    """Bearings of pinhole image points, shape (N, 3), unit norm.

    Parameters
    ----------
    points : ndarray, shape (N, 2)
        ``(u, v)`` pixel coordinates [pixels].
    width, height : int
        Image size [pixels].
    fov_deg : float
        Horizontal field of view [deg], in (0, 180).
    """
    if not 0.0 < fov_deg < 180.0:
        raise ValueError(f"fov_deg must be in (0, 180), got {fov_deg}")
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    f = (width / 2.0) / np.tan(np.radians(fov_deg) / 2.0)  # focal length [pixels]
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    rays = np.stack([np.full(len(p), f), -(p[:, 0] - cx), -(p[:, 1] - cy)], axis=-1)
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def unified_sphere_bearings(
    points: np.ndarray, xi: float, fx: float, fy: float, cx: float, cy: float
) -> np.ndarray:
    """Bearings of catadioptric image points by the unified sphere model, shape (N, 3), unit norm.

    The lifting of a normalised point ``m = ((u - cx) / fx, (v - cy) / fy)`` onto the sphere:
    ``eta = (xi + sqrt(1 + (1 - xi^2) |m|^2)) / (|m|^2 + 1)``, camera-frame ray
    ``(eta m, eta - xi)``, then camera z to body z (up) and image x to body -y.

    Parameters
    ----------
    points : ndarray, shape (N, 2)
        ``(u, v)`` pixel coordinates [pixels].
    xi : float
        Mirror parameter, in [0, 1] (0: pinhole, 1: parabolic mirror).
    fx, fy, cx, cy : float
        Generalised focal lengths and principal point [pixels].
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    mx, my = (p[:, 0] - cx) / fx, (p[:, 1] - cy) / fy
    r2 = mx**2 + my**2
    eta = (xi + np.sqrt(np.maximum(1.0 + (1.0 - xi**2) * r2, 0.0))) / (r2 + 1.0)
    ray = np.stack([eta * my, -eta * mx, eta - xi], axis=-1)  # camera (x, y, z) -> body (y, -x, z)
    return ray / np.linalg.norm(ray, axis=1, keepdims=True)


def image_bearings(
    points: np.ndarray, shape: tuple[int, ...], camera: str, fov_deg: float, calibration=None
) -> np.ndarray:
    """Bearings of image points for a frame's camera model, shape (N, 3), unit norm.

    Parameters
    ----------
    points : ndarray, shape (N, 2)
        ``(u, v)`` pixel coordinates [pixels].
    shape : tuple
        The image's shape ``(H, W, ...)``.
    camera : str
        ``"equirectangular"``, ``"pinhole"`` or ``"catadioptric"``.
    fov_deg : float
        Horizontal field of view of a pinhole camera [deg].
    calibration : tuple or None
        ``(xi, fx, fy, cx, cy)`` of a catadioptric camera.
    """
    height, width = int(shape[0]), int(shape[1])
    if camera == "equirectangular":
        return equirectangular_bearings(points, width, height)
    if camera == "pinhole":
        return pinhole_bearings(points, width, height, fov_deg)
    if camera == "catadioptric":
        if calibration is None:
            raise ValueError("catadioptric frames need a unified-sphere calibration (xi, fx, fy, cx, cy)")
        return unified_sphere_bearings(points, *calibration)
    raise ValueError(f"unknown camera model {camera!r}")
