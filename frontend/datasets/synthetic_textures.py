"""Procedural textures of the synthetic world: wall strips, floor and ceiling patches, pillars.

Every texture is drawn from a generator seeded by ``key_seed`` (the world seed and a key naming
its purpose), so zones that share a template get the same paint, and ``mip_stack`` prepares the
blur levels ``frontend.datasets.synthetic_render`` samples by distance.
"""

from __future__ import annotations

import colorsys
import zlib

import cv2
import numpy as np

__all__ = [
    "WALL_PPM",
    "FLOOR_PPM",
    "MIP_SIGMAS",
    "key_seed",
    "wall_strip",
    "surface_patch",
    "occluder_texture",
    "mip_stack",
]

WALL_PPM = 40.0  # wall texels per metre
FLOOR_PPM = 25.0  # floor and ceiling texels per metre
MIP_SIGMAS = (0.0, 1.0, 2.0, 4.0)  # blur of each texture level [texels]; level l for 2**l texels/pixel
_GLYPHS = "ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-+#"


def key_seed(seed: int, *parts) -> list[int]:
    """Stable generator entropy from the seed and a key (str hash() is salted per process)."""
    return [int(seed)] + [zlib.crc32(str(p).encode()) for p in parts]


def _colour(rng, sat=(0.1, 0.5), val=(0.5, 0.85)) -> np.ndarray:
    rgb = colorsys.hsv_to_rgb(rng.uniform(), rng.uniform(*sat), rng.uniform(*val))
    return np.array(rgb, dtype=np.float32) * 255.0


def _smooth_noise(rng, h: int, w: int, cell: int) -> np.ndarray:
    """Band-limited noise, shape (h, w), roughly unit variance, feature size ``cell`` texels."""
    coarse = rng.standard_normal((h // cell + 3, w // cell + 3)).astype(np.float32)
    big = cv2.resize(coarse, (coarse.shape[1] * cell, coarse.shape[0] * cell), interpolation=cv2.INTER_CUBIC)
    return big[cell : cell + h, cell : cell + w]


def _text(rng, n: int) -> str:
    return "".join(rng.choice(list(_GLYPHS), n))


def _wall_base(style_rng, h: int, w: int) -> np.ndarray:
    """Paint and pattern of one zone's walls, float32 (h, w, 3); the style follows ``style_rng``."""
    base, other = _colour(style_rng), _colour(style_rng, (0.2, 0.7), (0.3, 0.8))
    img = np.empty((h, w, 3), np.float32)
    img[:] = base
    yy, xx = np.mgrid[0:h, 0:w]
    pattern = style_rng.choice(["plain", "brick", "stripes", "tiles", "panels", "dado"])
    if pattern == "brick":
        bw, bh = int(style_rng.integers(14, 22)), int(style_rng.integers(6, 9))
        row = yy // bh
        shifted = xx + (row % 2) * (bw // 2)
        jitter = style_rng.normal(1.0, 0.12, 4096).astype(np.float32)
        img *= jitter[(row * 977 + shifted // bw * 131) % 4096][..., None]
        img[(yy % bh == 0) | (shifted % bw == 0)] = other * 0.5 + 110
    elif pattern == "stripes":
        period = int(style_rng.integers(6, 18))
        img[(xx % period) < period // 2] = 0.7 * base + 0.3 * other
    elif pattern == "tiles":
        size = int(style_rng.integers(10, 16))
        jitter = style_rng.normal(1.0, 0.08, 4096).astype(np.float32)
        img *= jitter[(yy // size * 613 + xx // size * 37) % 4096][..., None]
        img[(yy % size == 0) | (xx % size == 0)] *= 0.6
    elif pattern == "panels":
        width = int(style_rng.integers(18, 30))
        grain = cv2.resize(style_rng.standard_normal((h // 12 + 1, w)).astype(np.float32), (w, h))
        img *= (1.0 + 0.1 * grain)[..., None]
        img[xx % width == 0] *= 0.5
    elif pattern == "dado":
        rail = int(style_rng.integers(50, 64))
        img[yy > rail] = other
        img[(yy >= rail - 2) & (yy <= rail + 1)] = 0.5 * base
    img *= (1.0 + 0.1 * _smooth_noise(style_rng, h, w, 24))[..., None]
    return img


def _decorate(rng, img: np.ndarray) -> None:
    """Draw posters, notice boards, doors, signs and paint blobs along a strip (in place, uint8)."""
    h, w = img.shape[:2]
    ppm = WALL_PPM
    x = int(rng.uniform(0.1, 1.0) * ppm)
    colour = lambda *a: tuple(float(c) for c in _colour(rng, *a))  # noqa: E731
    while x < w - int(0.3 * ppm):
        kind = rng.choice(["poster", "board", "door", "sign", "blobs", "poster"])
        ew = int(rng.uniform(0.4, 1.1) * ppm) if kind != "sign" else int(0.35 * ppm)
        ew = min(ew, w - x - 2)
        if kind == "door":
            ew, top = int(0.9 * ppm), h - int(2.05 * ppm)
            cv2.rectangle(img, (x, top), (x + ew, h - 1), colour((0.2, 0.6), (0.25, 0.5)), -1)
            cv2.rectangle(img, (x, top), (x + ew, h - 1), colour((0, 0.2), (0.7, 0.9)), 2)
            cv2.circle(img, (x + ew - 6, h - int(1.0 * ppm)), 2, (230, 230, 200), -1)
            cv2.putText(img, _text(rng, 3), (x + 8, top + 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (240,) * 3, 1)
        elif kind == "blobs":
            for _ in range(int(rng.integers(3, 8))):
                centre = (int(x + rng.uniform(0, ew)), int(rng.uniform(0.3, 0.8) * h))
                axes = (int(rng.uniform(3, 14)), int(rng.uniform(3, 14)))
                cv2.ellipse(img, centre, axes, rng.uniform(0, 180), 0, 360, colour((0.4, 1), (0.3, 1)), -1)
        else:
            eh = int(rng.uniform(0.4, 0.9) * ppm) if kind != "sign" else int(0.2 * ppm)
            bottom = h - int(rng.uniform(0.9, 1.4) * ppm)
            top = max(bottom - eh, 2)
            back = (colour((0.1, 0.4), (0.4, 0.6)) if kind == "board" else colour((0.3, 1.0), (0.4, 1.0)))
            cv2.rectangle(img, (x, top), (x + ew, bottom), back, -1)
            cv2.rectangle(img, (x, top), (x + ew, bottom), colour((0, 0.3), (0.1, 0.4)), 2)
            items = int(rng.integers(4, 10)) if kind == "board" else int(rng.integers(2, 6))
            for _ in range(items if kind != "sign" else 0):
                px = int(x + rng.uniform(2, max(ew - 10, 3)))
                py = int(rng.uniform(top + 2, max(bottom - 8, top + 3)))
                sw, sh = int(rng.uniform(4, 14)), int(rng.uniform(4, 12))
                if kind == "board":  # papers pinned on a board
                    cv2.rectangle(img, (px, py), (px + sw, py + sh), (235, 232, 220), -1)
                    cv2.line(img, (px + 1, py + 3), (px + sw - 1, py + 3), (40, 40, 60), 1)
                elif rng.uniform() < 0.5:
                    cv2.circle(img, (px, py), sw // 2 + 1, colour((0.5, 1), (0.2, 1)), -1)
                else:
                    cv2.rectangle(img, (px, py), (px + sw, py + sh), colour((0.5, 1), (0.2, 1)), -1)
            for line in range(int(rng.integers(1, 3))):
                scale = rng.uniform(0.3, 0.5)
                org = (x + 3, min(top + 12 + 12 * line, bottom - 3))
                cv2.putText(img, _text(rng, max(ew // 9, 2)), org, cv2.FONT_HERSHEY_SIMPLEX, scale,
                            colour((0, 0.6), (0, 0.3)), 1, cv2.LINE_AA)
        x += ew + int(rng.uniform(0.2, 1.6) * ppm)


def wall_strip(seed: int, template: str, key, rows: int, length_px: int) -> np.ndarray:
    """Texture of one wall face line, uint8 (rows, length_px, 3), row 0 at the top.

    The paint and pattern follow the zone ``template``, the decorations the face ``key``.
    """
    h = rows
    img = _wall_base(np.random.default_rng(key_seed(seed, "style", template)), h, length_px)
    img = np.clip(img, 0, 255).astype(np.uint8)
    _decorate(np.random.default_rng(key_seed(seed, "decor", *key)), img)
    shade = np.ones(h, np.float32)
    shade[-4:] = 0.35  # skirting board
    shade[:6] = np.linspace(0.7, 1.0, 6)  # shadow under the ceiling
    return np.clip(img * shade[:, None, None], 0, 255).astype(np.uint8)


def surface_patch(rng, h: int, w: int, ceiling: bool, room: bool) -> np.ndarray:
    """Floor or ceiling of one zone, uint8 (h, w, 3), in zone coordinates (row = y)."""
    yy, xx = np.mgrid[0:h, 0:w]
    tile = 15  # 0.6 m at 25 texels per metre
    if ceiling:
        img = np.full((h, w, 3), rng.uniform(185, 215), np.float32)
        lit = ((xx // tile) % int(rng.integers(3, 5)) == 1) & ((yy // tile) % int(rng.integers(2, 4)) == 1)
        img[lit] = 255.0
        img[(yy % tile == 0) | (xx % tile == 0)] *= 0.7
    elif room:  # planks 0.2 m wide, random joints
        img = np.empty((h, w, 3), np.float32)
        img[:] = _colour(rng, (0.3, 0.6), (0.35, 0.6))
        row = yy // 5
        joint = (xx + (rng.integers(0, 40, 4096)[row % 4096])) // int(rng.integers(25, 45))
        img *= rng.normal(1.0, 0.1, 4096).astype(np.float32)[(row * 53 + joint * 11) % 4096][..., None]
        img[yy % 5 == 0] *= 0.75
    else:  # two-tone floor tiles
        img = np.empty((h, w, 3), np.float32)
        first, second = _colour(rng, (0.0, 0.3), (0.4, 0.7)), _colour(rng, (0.0, 0.3), (0.4, 0.7))
        checker = ((yy // tile + xx // tile) % 2 == 0)[..., None]
        img[:] = np.where(checker, first, second)
        img[(yy % tile == 0) | (xx % tile == 0)] *= 0.6
    img *= (1.0 + 0.05 * rng.standard_normal((h, w)).astype(np.float32))[..., None]
    img = np.clip(img, 0, 255).astype(np.uint8)
    if ceiling:  # ventilation grilles
        for _ in range(int(h * w / 4000)):
            cx, cy = int(rng.uniform(0, w)), int(rng.uniform(0, h))
            cv2.rectangle(img, (cx, cy), (cx + 8, cy + 8), (120, 120, 125), -1)
            for k in range(1, 8, 2):
                cv2.line(img, (cx + 1, cy + k), (cx + 7, cy + k), (60, 60, 60), 1)
    else:  # scuffs and stains
        for _ in range(int(h * w / 1500)):
            centre = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
            axes = (int(rng.uniform(1, 5)), int(rng.uniform(1, 3)))
            stain = tuple(float(c) for c in _colour(rng, (0.0, 0.4), (0.15, 0.6)))
            cv2.ellipse(img, centre, axes, rng.uniform(0, 180), 0, 360, stain, -1)
    return img


def occluder_texture(rng, height: float, radius: float) -> np.ndarray:
    """A people-like pillar of ``height`` and ``radius`` [m]: trousers, shirt, skin and hair, uint8
    (R_o, A_o, 3), row 0 at the top."""
    h, w = int(height * WALL_PPM), int(np.ceil(2 * np.pi * radius * WALL_PPM))
    z = height - (np.arange(h) + 0.5) / WALL_PPM
    img = np.empty((h, w, 3), np.float32)
    img[z < 0.85] = _colour(rng, (0.2, 0.7), (0.15, 0.5))
    img[(z >= 0.85) & (z < 1.45)] = _colour(rng, (0.4, 1.0), (0.4, 1.0))
    img[z >= 1.45] = (205, 160, 130)
    img[(z >= 1.62)] = _colour(rng, (0.3, 0.7), (0.05, 0.3))
    img[(z >= 0.95) & (z < 1.35) & (np.arange(h) % 6 < 3)] *= 0.7  # shirt stripes
    img *= (1.0 + 0.08 * _smooth_noise(rng, h, w, 4))[..., None]
    return np.clip(img, 0, 255).astype(np.uint8)


def mip_stack(image: np.ndarray) -> np.ndarray:
    """Blur levels of an image for distance-dependent sampling, flattened to (L * rows * cols, 3)."""
    levels = [image if s == 0 else cv2.GaussianBlur(image, (0, 0), s) for s in MIP_SIGMAS]
    return np.ascontiguousarray(np.stack(levels).reshape(-1, 3))
