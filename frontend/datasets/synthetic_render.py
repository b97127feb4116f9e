"""The synthetic world's building and its ray casting: walls, panoramas and laser ranges.

A floor plan is a set of axis-aligned rectangular zones (corridors and rooms, on a 0.2 m grid in
a 40 m x 30 m area) plus doors; walls are the zone boundaries, each side of a wall with its own
texture. World coordinates are metres, x east, y north; headings are counter-clockwise from x.
Zones that share a template get the same wall, floor and ceiling textures relative to the zone,
so the copies of a place look the same (``frontend.datasets.synthetic`` holds the plan,
``frontend.datasets.synthetic_textures`` paints the textures).

Camera model (equirectangular panorama, ``W`` x ``H`` pixels): column ``c`` looks along the
bearing ``-2 pi c / W`` in the robot frame, i.e. clockwise from the forward x axis (column 0
straight ahead, column ``W / 4`` to the right), so the panorama reads left to right like a
photograph, not mirrored; row ``r`` looks at the elevation
``VFOV_HALF * (1 - (2 r + 1) / H)`` (row 0 at the top). The camera is ``CAMERA_HEIGHT`` above the
floor, walls are ``WALL_HEIGHT`` high. The default 512 x 128 gives square 0.703 deg pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from loopgraph.frontend.datasets.synthetic_textures import (
    FLOOR_PPM,
    MIP_SIGMAS,
    WALL_PPM,
    key_seed,
    mip_stack,
    occluder_texture,
    surface_patch,
    wall_strip,
)

__all__ = [
    "CAMERA_HEIGHT",
    "WALL_HEIGHT",
    "VFOV_HALF",
    "OCCLUDER_RADIUS",
    "OCCLUDER_HEIGHT",
    "Zone",
    "CopyPlace",
    "World",
    "build_world",
    "cast_rays",
    "render_view",
    "scan_ranges",
    "wall_clearance",
    "zone_index",
]

CAMERA_HEIGHT = 1.0  # m above the floor
WALL_HEIGHT = 2.5  # m, also the ceiling height
VFOV_HALF = np.pi / 4  # rad, the panorama spans elevations -45 .. +45 deg
OCCLUDER_RADIUS = 0.25  # m
OCCLUDER_HEIGHT = 1.75  # m
_GRID = 0.2  # m, every wall and door lies on this grid
_SIZE = (40.0, 30.0)  # m, extent of the plan
_WALL_ROWS = int(round(WALL_HEIGHT * WALL_PPM))
_FOG = 0.025  # brightness loss per metre of distance
_LIGHT = np.array([0.6, 0.8])  # direction the walls are lit from, for per-face shading


@dataclass(frozen=True)
class Zone:
    """A rectangle of free space with one texture template.

    Attributes
    ----------
    name : str
        Unique name.
    template : str
        Texture and geometry template; copies of a place share it (and ``rect``).
    kind : str
        ``"corridor"`` (open to adjacent corridor zones) or ``"room"`` (walled, entered by doors).
    rect : tuple of float
        ``(x0, y0, x1, y1)`` in template coordinates [m].
    offset : tuple of float
        World position of the template origin [m]: world = template + offset.
    """

    name: str
    template: str
    kind: str
    rect: tuple[float, float, float, float]
    offset: tuple[float, float] = (0.0, 0.0)

    @property
    def world_rect(self) -> tuple[float, float, float, float]:
        """``(x0, y0, x1, y1)`` in world coordinates [m]."""
        x0, y0, x1, y1 = self.rect
        return (x0 + self.offset[0], y0 + self.offset[1], x1 + self.offset[0], y1 + self.offset[1])


@dataclass(frozen=True)
class CopyPlace:
    """A self-similar place: ``instances[k]`` names the zones of copy k (all with one offset)."""

    name: str
    instances: tuple[tuple[str, ...], ...]


@dataclass(frozen=True, eq=False)
class World:
    """Everything needed to render the building for one seed (built once, read-only).

    Attributes
    ----------
    zones, copies : tuples of Zone and CopyPlace
    seg_a, seg_e : ndarray, shape (S, 2)
        Wall segment start points and direction vectors [m].
    face_left, face_right : ndarray, shape (S,), int
        Face seen from the left / right of each segment's direction (-1: solid side).
    face_u0, face_du : ndarray, shape (F,)
        Texture coordinate along the wall [m] at the segment start, and its change per unit
        segment parameter.
    face_offset, face_length, face_shade : ndarray, shape (F,)
        Atlas column of the face's texture strip, strip length [texels], brightness factor.
    atlas : ndarray, shape (L * R * A, 3), uint8
        Wall texture levels (L blur levels, R rows, A columns) flattened for gathering.
    atlas_width : int
        A, the atlas columns.
    floor, ceiling : ndarray, shape (L * Y * X, 3), uint8
        Floor and ceiling maps of the whole plan in world coordinates, flattened levels.
    map_shape : tuple of int
        ``(Y, X)``, the rows and columns of a floor or ceiling level.
    occluder_textures : ndarray, shape (K, R_o, A_o, 3), uint8
    zone_grid : ndarray, shape (X_g, Y_g), int
        Zone index of each grid cell (-1: solid).
    """

    zones: tuple[Zone, ...]
    copies: tuple[CopyPlace, ...]
    seg_a: np.ndarray
    seg_e: np.ndarray
    face_left: np.ndarray
    face_right: np.ndarray
    face_u0: np.ndarray
    face_du: np.ndarray
    face_offset: np.ndarray
    face_length: np.ndarray
    face_shade: np.ndarray
    atlas: np.ndarray
    atlas_width: int
    floor: np.ndarray
    ceiling: np.ndarray
    map_shape: tuple[int, int]
    occluder_textures: np.ndarray
    zone_grid: np.ndarray


def _cells(v: float) -> int:
    return int(round(v / _GRID))


def _rasterise(zones: tuple[Zone, ...], doors) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zone grid (-1 solid) and door masks of horizontal (nx, ny+1) and vertical (nx+1, ny) edges."""
    nx, ny = _cells(_SIZE[0]), _cells(_SIZE[1])
    grid = -np.ones((nx, ny), dtype=int)
    for k, zone in enumerate(zones):
        x0, y0, x1, y1 = (_cells(v) for v in zone.world_rect)
        grid[x0:x1, y0:y1] = k
    door_h = np.zeros((nx, ny + 1), dtype=bool)
    door_v = np.zeros((nx + 1, ny), dtype=bool)
    for (xa, ya), (xb, yb) in doors:
        if ya == yb:
            door_h[_cells(min(xa, xb)) : _cells(max(xa, xb)), _cells(ya)] = True
        else:
            door_v[_cells(xa), _cells(min(ya, yb)) : _cells(max(ya, yb))] = True
    return grid, door_h, door_v


def _wall_runs(lo: np.ndarray, hi: np.ndarray, door: np.ndarray, corridor: np.ndarray):
    """Wall edges between cell rows ``lo`` and ``hi`` (zone ids), merged into runs.

    Yields ``(line, start, stop, zone_lo, zone_hi)`` in grid units for every maximal run of wall
    edges with the same zones on both sides.
    """
    both_corridor = (lo >= 0) & (hi >= 0) & corridor[np.maximum(lo, 0)] & corridor[np.maximum(hi, 0)]
    wall = (lo != hi) & ~both_corridor & ~door
    for line in range(wall.shape[1]):
        start, run = 0, None  # run: the zone pair of the open run, None outside walls
        for i in range(wall.shape[0] + 1):
            key = (int(lo[i, line]), int(hi[i, line])) if i < wall.shape[0] and wall[i, line] else None
            if key != run:
                if run is not None:
                    yield line, start, i, run[0], run[1]
                start, run = i, key


def _build_walls(zones, doors):
    """Wall segments and their faces from the rasterised plan."""
    grid, door_h, door_v = _rasterise(zones, doors)
    corridor = np.array([z.kind == "corridor" for z in zones])
    pad = -np.ones((grid.shape[0], 1), dtype=int)
    rows = np.concatenate([pad, grid, pad], 1)  # cells below / above horizontal grid lines
    pad = -np.ones((1, grid.shape[1]), dtype=int)
    cols = np.concatenate([pad, grid, pad], 0)  # cells left / right of vertical grid lines
    segments, faces = [], []  # faces: (zone, normal)

    def face(zone, normal):
        if zone < 0:
            return -1
        faces.append((int(zone), normal))
        return len(faces) - 1

    for line, i0, i1, below, above in _wall_runs(rows[:, :-1], rows[:, 1:], door_h, corridor):
        a, e = (i0 * _GRID, line * _GRID), ((i1 - i0) * _GRID, 0.0)
        segments.append((a, e, face(above, (0, 1)), face(below, (0, -1))))
    vertical = _wall_runs(cols[:-1].T, cols[1:].T, door_v.T, corridor)
    for line, j0, j1, left, right in vertical:
        a, e = (line * _GRID, j0 * _GRID), (0.0, (j1 - j0) * _GRID)
        segments.append((a, e, face(left, (-1, 0)), face(right, (1, 0))))
    seg_a = np.array([s[0] for s in segments], dtype=float)
    seg_e = np.array([s[1] for s in segments], dtype=float)
    return grid, seg_a, seg_e, np.array([s[2] for s in segments]), np.array([s[3] for s in segments]), faces


def build_world(seed: int, zones: tuple[Zone, ...], doors: tuple, copies: tuple[CopyPlace, ...],
                occluder_textures: int = 8) -> World:
    """Build the walls of a floor plan and all its textures for ``seed`` (a fraction of a second).

    Parameters
    ----------
    seed : int
        Seed of every texture.
    zones : tuple of Zone
        Free space; zones sharing a template must share ``rect`` and ``kind``. Every coordinate
        lies on the 0.2 m grid inside the 40 m x 30 m plan.
    doors : tuple of ((x0, y0), (x1, y1))
        Axis-aligned openings in the walls between zones that are not both corridors [m].
    copies : tuple of CopyPlace
        The self-similar places, kept for look-ups.
    occluder_textures : int
        How many pillar textures to draw.
    """
    for zone in zones:  # copies must share their template rectangle exactly
        twins = [z for z in zones if z.template == zone.template]
        if any(z.rect != zone.rect or z.kind != zone.kind for z in twins):
            raise ValueError(f"zones of template {zone.template!r} differ in shape")
    grid, seg_a, seg_e, face_left, face_right, faces = _build_walls(zones, doors)
    strips: dict = {}
    u0, du, offset, length, shade = [], [], [], [], []
    seg_of_face = {f: s for s, pair in enumerate(zip(face_left, face_right, strict=True)) for f in pair}
    for f, (zone_id, normal) in enumerate(faces):
        zone, s = zones[zone_id], seg_of_face[f]
        n = np.array(normal, dtype=float)
        right = np.array([-n[1], n[0]])  # the viewer's right when facing the wall
        x0, y0, x1, y1 = zone.rect
        corners = np.array([[x0, y0], [x1, y1]]) @ right
        line = _cells(float((seg_a[s] - zone.offset) @ np.abs(n)))
        key = (zone.template, int(np.abs(n[1])), line, int(n.sum()))
        if key not in strips:
            width = int(np.ceil(np.ptp(corners) * WALL_PPM)) + 1
            strips[key] = (sum(v.shape[1] + 8 for _, v in strips.values()),
                           wall_strip(seed, zone.template, key, _WALL_ROWS, width))
        u0.append(float((seg_a[s] - zone.offset) @ right - corners.min()))
        du.append(float(seg_e[s] @ right))
        offset.append(strips[key][0])
        length.append(strips[key][1].shape[1])
        shade.append(0.78 + 0.2 * float(n @ _LIGHT))
    gap = np.zeros((_WALL_ROWS, 8, 3), np.uint8)  # margin so blur does not mix neighbouring strips
    atlas = np.concatenate([part for _, img in strips.values() for part in (img, gap)], 1)
    h, w = int(_SIZE[1] * FLOOR_PPM), int(_SIZE[0] * FLOOR_PPM)
    floor, ceiling = np.zeros((h, w, 3), np.uint8), np.zeros((h, w, 3), np.uint8)
    for zone in zones:
        x0, y0, x1, y1 = (int(round(v * FLOOR_PPM)) for v in zone.rect)
        ox, oy = (int(round(v * FLOOR_PPM)) for v in zone.offset)
        for target, is_ceiling in ((floor, False), (ceiling, True)):
            rng = np.random.default_rng(key_seed(seed, "surface", zone.template, int(is_ceiling)))
            target[y0 + oy : y1 + oy, x0 + ox : x1 + ox] = surface_patch(
                rng, y1 - y0, x1 - x0, is_ceiling, zone.kind == "room")
    occluders = np.stack([occluder_texture(np.random.default_rng(key_seed(seed, "occluder", k)),
                                           OCCLUDER_HEIGHT, OCCLUDER_RADIUS)
                          for k in range(occluder_textures)])  # fmt: skip
    arrays = dict(seg_a=seg_a, seg_e=seg_e, face_left=face_left, face_right=face_right,
                  face_u0=np.array(u0), face_du=np.array(du), face_offset=np.array(offset),
                  face_length=np.array(length), face_shade=np.array(shade, np.float32),
                  atlas=mip_stack(atlas), floor=mip_stack(floor), ceiling=mip_stack(ceiling),
                  occluder_textures=occluders, zone_grid=grid)
    for array in arrays.values():
        array.setflags(write=False)
    return World(zones=zones, copies=copies, atlas_width=atlas.shape[1], map_shape=(h, w), **arrays)


def cast_rays(world: World, origin, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest wall hit of rays from one origin.

    Parameters
    ----------
    origin : array-like, shape (2,)
        Ray origin [m].
    directions : ndarray, shape (R, 2)
        Unit ray directions.

    Returns
    -------
    t : ndarray, shape (R,)
        Distance to the hit [m] (inf when nothing is hit).
    segment : ndarray, shape (R,), int
        Index of the wall segment hit.
    s : ndarray, shape (R,)
        Hit position along the segment, in [0, 1].
    """
    w = world.seg_a - np.asarray(origin, dtype=float)  # (S, 2)
    e = world.seg_e
    dx, dy = directions[:, :1], directions[:, 1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = dx * e[:, 1] - dy * e[:, 0]  # cross(d, e), (R, S)
        t = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / denom
        s = (w[:, 0] * dy - w[:, 1] * dx) / denom
        t = np.where((s >= 0.0) & (s <= 1.0) & (t > 1e-9), t, np.inf)
    segment = np.argmin(t, axis=1)
    rows = np.arange(len(directions))
    return t[rows, segment], segment, np.clip(s[rows, segment], 0.0, 1.0)


def _hit_occluders(origin, directions, occluders):
    """Distance (R,), occluder index (R,) and hit bearing around the pillar (R,) of the nearest pillar."""
    rel = np.asarray(origin, dtype=float) - occluders[:, :2]  # (K, 2)
    b = directions @ rel.T  # (R, K)
    disc = b**2 - (np.sum(rel**2, 1) - OCCLUDER_RADIUS**2)
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(disc)
    t = np.where((disc > 0) & (t > 0), t, np.inf)
    k = np.argmin(t, axis=1)
    t = t[np.arange(len(directions)), k]
    point = np.asarray(origin) + directions * np.where(np.isfinite(t), t, 0.0)[:, None] - occluders[k, :2]
    return t, k, np.arctan2(point[:, 1], point[:, 0])


def _levels(footprint: np.ndarray) -> np.ndarray:
    """Texture level for a pixel covering ``footprint`` texels."""
    return np.clip(np.floor(np.log2(np.maximum(footprint, 1e-6) / 0.75)), 0, len(MIP_SIGMAS) - 1).astype(int)


def render_view(
    world: World, pose, width: int, height: int, occluders: np.ndarray | None = None
) -> np.ndarray:
    """Render the equirectangular panorama at a pose (see the module doc for the camera model).

    Parameters
    ----------
    pose : array-like, shape (3,)
        ``(x, y, theta)`` of the robot in the world [m, m, rad].
    width, height : int
        Panorama size [pixels].
    occluders : ndarray, shape (K, 3), optional
        Pillars as ``(x, y, texture index)``.

    Returns
    -------
    ndarray, shape (height, width, 3), uint8, RGB
    """
    x, y, theta = (float(v) for v in pose)
    dphi = 2.0 * np.pi / width
    bearing = theta - dphi * np.arange(width)  # clockwise: columns run left to right
    dirs = np.stack([np.cos(bearing), np.sin(bearing)], 1)
    t, seg, s = cast_rays(world, (x, y), dirs)
    a, e = world.seg_a[seg], world.seg_e[seg]
    left = e[:, 0] * (y - a[:, 1]) - e[:, 1] * (x - a[:, 0]) > 0
    face = np.where(left, world.face_left[seg], world.face_right[seg])
    tan_e = np.tan(VFOV_HALF * (1.0 - (2.0 * np.arange(height) + 1.0) / height))
    z = CAMERA_HEIGHT + t[None, :] * tan_e[:, None]  # (H, W) height of the wall point seen
    u = np.clip(((world.face_u0[face] + s * world.face_du[face]) * WALL_PPM).astype(int), 0,
                world.face_length[face] - 1) + world.face_offset[face]
    v = np.clip(((WALL_HEIGHT - z) * WALL_PPM).astype(int), 0, _WALL_ROWS - 1)
    level = _levels(t * dphi * WALL_PPM)
    rgb = world.atlas[(level * _WALL_ROWS + v) * world.atlas_width + u].astype(np.float32)
    rgb *= (world.face_shade[face] / (1.0 + _FOG * t))[None, :, None]
    mh, mw = world.map_shape
    for rows, surface, rise in ((tan_e < 0, world.floor, -CAMERA_HEIGHT),
                                (tan_e > 0, world.ceiling, WALL_HEIGHT - CAMERA_HEIGHT)):
        dist = rise / tan_e[rows]  # (rows,) horizontal distance of the floor / ceiling point
        px = np.clip(((x + dist[:, None] * dirs[:, 0]) * FLOOR_PPM).astype(int), 0, mw - 1)
        py = np.clip(((y + dist[:, None] * dirs[:, 1]) * FLOOR_PPM).astype(int), 0, mh - 1)
        # Pixel footprint: tangential dist * dphi, radial d(dist)/d(elevation) * pixel height.
        radial = (rise**2 + dist**2) / abs(rise) * (2.0 * VFOV_HALF / height)
        lv = _levels(np.sqrt(dist * dphi * radial) * FLOOR_PPM)
        colour = surface[(lv[:, None] * mh + py) * mw + px].astype(np.float32)
        colour *= (0.95 / (1.0 + 2.0 * _FOG * dist))[:, None, None]
        plane = (z[rows] < 0) if rise < 0 else (z[rows] > WALL_HEIGHT)
        rgb[rows] = np.where(plane[..., None], colour, rgb[rows])
    if occluders is not None and len(occluders):
        t_o, k, angle = _hit_occluders((x, y), dirs, np.asarray(occluders, dtype=float))
        z_o = CAMERA_HEIGHT + np.where(t_o < t, t_o, 0.0)[None, :] * tan_e[:, None]
        hit = (t_o < t)[None, :] & (z_o >= 0) & (z_o <= OCCLUDER_HEIGHT)
        if hit.any():
            textures = world.occluder_textures
            _, rows_o, cols_o, _ = textures.shape
            tex = np.asarray(occluders)[k, 2].astype(int) % len(textures)  # (W,)
            col = ((angle % (2 * np.pi)) / (2 * np.pi) * cols_o).astype(int) % cols_o
            row = np.clip(((OCCLUDER_HEIGHT - z_o) * WALL_PPM).astype(int), 0, rows_o - 1)
            facing = 0.55 + 0.45 * np.abs(np.cos(angle - bearing))
            pix = textures[tex[None, :], row, col[None, :]].astype(np.float32)
            rgb = np.where(hit[..., None], pix * facing[None, :, None], rgb)
    return np.clip(rgb, 0, 255).astype(np.uint8)


def scan_ranges(world: World, pose, angles: np.ndarray, occluders: np.ndarray | None = None) -> np.ndarray:
    """Exact range [m] of each beam (inf: no wall), beam ``angles`` [rad] in the robot frame, shape (B,)."""
    x, y, theta = (float(v) for v in pose)
    bearing = theta + np.asarray(angles, dtype=float)
    dirs = np.stack([np.cos(bearing), np.sin(bearing)], 1)
    t, _, _ = cast_rays(world, (x, y), dirs)
    if occluders is not None and len(occluders):
        t = np.minimum(t, _hit_occluders((x, y), dirs, np.asarray(occluders, dtype=float))[0])
    return t


def wall_clearance(world: World, points: np.ndarray) -> np.ndarray:
    """Distance [m] from each point (N, 2) to the nearest wall segment, shape (N,)."""
    p = np.asarray(points, dtype=float)[:, None, :] - world.seg_a[None]  # (N, S, 2)
    s = np.clip(np.sum(p * world.seg_e, -1) / np.sum(world.seg_e**2, -1), 0.0, 1.0)
    return np.min(np.linalg.norm(p - s[..., None] * world.seg_e, axis=-1), axis=1)


def zone_index(world: World, points: np.ndarray) -> np.ndarray:
    """Index into ``world.zones`` of the zone holding each point (N, 2), -1 in solid space, shape (N,)."""
    cells = np.floor(np.asarray(points, dtype=float) / _GRID).astype(int)
    nx, ny = world.zone_grid.shape
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < nx) & (cells[:, 1] >= 0) & (cells[:, 1] < ny)
    out = -np.ones(len(cells), dtype=int)
    out[inside] = world.zone_grid[cells[inside, 0], cells[inside, 1]]
    return out
