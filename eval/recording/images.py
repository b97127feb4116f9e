"""JPEG encoding of the frames a recording shows: full panoramas and the loop views' thumbnails.

No rerun here: OpenCV encodes, ``log`` wraps the bytes for rerun.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["encode_image", "thumbnail"]

_JPEG_QUALITY = 85
_THUMBNAIL_WIDTH = 256  # loop views: half a demo panorama, so hundreds of loops stay a few MB


def encode_image(image: np.ndarray, quality: int = _JPEG_QUALITY) -> bytes:
    """JPEG bytes of a grey (H, W) or RGB (H, W, 3) uint8 image."""
    bgr = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, buffer = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError(f"cannot JPEG-encode an image of shape {image.shape}")
    return buffer.tobytes()


def _shrunk(image: np.ndarray, max_width: int) -> np.ndarray:
    """``image`` resized to at most ``max_width`` pixels wide, aspect kept (narrower: unchanged)."""
    if image.shape[1] <= max_width:
        return image
    height = max(1, round(image.shape[0] * max_width / image.shape[1]))
    return cv2.resize(image, (max_width, height), interpolation=cv2.INTER_AREA)


def thumbnail(image: np.ndarray | bytes, max_width: int = _THUMBNAIL_WIDTH) -> bytes:
    """JPEG bytes of an image (array or JPEG bytes) at most ``max_width`` pixels wide.

    Narrower JPEG bytes are returned as they are (not re-encoded).
    """
    if isinstance(image, bytes):
        decoded = cv2.imdecode(np.frombuffer(image, np.uint8), cv2.IMREAD_UNCHANGED)
        if decoded is None:
            raise ValueError("not a JPEG image")
        if decoded.shape[1] <= max_width:
            return image
        # cv2 decodes to BGR: shrink and encode without a colour round trip.
        small = _shrunk(decoded, max_width)
        ok, buffer = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, _JPEG_QUALITY])
        return buffer.tobytes()
    return encode_image(_shrunk(image, max_width))
