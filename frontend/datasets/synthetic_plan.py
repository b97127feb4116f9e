"""The synthetic world's fixed plan: the building's zones, doors and copied places, and the route.

``floor_plan`` is rendered by ``frontend.datasets.synthetic_render``; the route (``ROUTE``,
waypoints whose corners are rounded by arcs) is sampled at a constant step by ``route_at_step``.
Neither depends on the seed.
"""

from __future__ import annotations

import functools

import numpy as np

from loopgraph.frontend.datasets import synthetic_render as render
from loopgraph.frontend.geometry import wrap_angle

__all__ = ["ROUTE", "floor_plan", "route_at_step", "route_capacity", "route_laps"]

_TURN_RADIUS = 0.9  # m, largest radius of the arcs that round the route's corners

# Waypoints [m] of the route; corners are rounded by arcs, the robot drives at a constant step.
_ROOM_A_CCW = ((11.6, 3.6), (13.2, 2.8), (12.6, 1.2), (10.4, 1.2), (9.8, 2.8), (11.6, 3.6))
_ROOM_A_CW = ((11.6, 3.6), (9.9, 3.0), (10.6, 1.3), (12.4, 1.3), (13.1, 3.0), (11.6, 3.6))
_ROOM_B_CCW = tuple((x + 17.0, y) for x, y in _ROOM_A_CCW)  # the same template path in twin room B
ROUTE = (
    # lap 1: out of room C (never revisited, so the run starts nowhere a later pass approaches
    # from behind), west loop counter-clockwise on the centre lines, through room A
    (12.6, 27.8), (12.6, 24.0), (6.0, 24.0), (6.0, 6.0), (11.6, 6.0), *_ROOM_A_CCW, (11.6, 6.0),
    (20.0, 6.0), (20.0, 24.0), (6.0, 24.0),
    # lap 2: west corridor and south corridor again, shifted 0.4 m, twin room B, east loop
    (6.0, 13.0), (6.4, 9.5), (6.4, 6.4), (28.6, 6.4), *_ROOM_B_CCW, (28.6, 6.0), (34.0, 6.0),
    (34.0, 23.6), (20.4, 23.6),
    # lap 3: west loop clockwise, 0.4 m off the centre lines, room A the other way round, and
    # back through the door of room C where the run began
    (20.4, 5.6), (11.6, 5.6), *_ROOM_A_CW, (11.6, 5.6), (5.6, 5.6), (5.6, 24.4), (12.6, 24.4),
    (12.6, 26.6),
)


def _zone(name, rect, kind="corridor", template=None, offset=(0.0, 0.0)) -> render.Zone:
    return render.Zone(name, template or name, kind, rect, offset)


def floor_plan() -> tuple[tuple[render.Zone, ...], tuple, tuple[render.CopyPlace, ...]]:
    """The fixed building: zones, doors and self-similar places.

    A ring corridor (centre lines x = 6, x = 34, y = 6, y = 24, 2.4 m wide) split by a middle
    corridor (x = 20) into two loops; rooms A and B (south) are copies, each with the corridor
    stretch in front of it; the west and east corridor stretches y = 10 .. 20 are copies.

    Returns
    -------
    zones : tuple of synthetic_render.Zone
    doors : tuple of ((x0, y0), (x1, y1))
        Openings in room walls, world coordinates [m].
    copies : tuple of synthetic_render.CopyPlace
    """
    zones = (
        _zone("corridor-south-west", (4.8, 4.8, 8.0, 7.2)),
        _zone("front-a", (0.0, 4.8, 7.0, 7.2), template="front", offset=(8.0, 0.0)),
        _zone("corridor-south", (15.0, 4.8, 25.0, 7.2)),
        _zone("front-b", (0.0, 4.8, 7.0, 7.2), template="front", offset=(25.0, 0.0)),
        _zone("corridor-south-east", (32.0, 4.8, 35.2, 7.2)),
        _zone("corridor-west-south", (4.8, 7.2, 7.2, 10.0)),
        _zone("side-a", (0.0, 10.0, 2.4, 20.0), template="side", offset=(4.8, 0.0)),
        _zone("corridor-west-north", (4.8, 20.0, 7.2, 22.8)),
        _zone("corridor-east-south", (32.8, 7.2, 35.2, 10.0)),
        _zone("side-b", (0.0, 10.0, 2.4, 20.0), template="side", offset=(32.8, 0.0)),
        _zone("corridor-east-north", (32.8, 20.0, 35.2, 22.8)),
        _zone("corridor-middle-south", (18.8, 7.2, 21.2, 15.0)),
        _zone("corridor-middle-north", (18.8, 15.0, 21.2, 22.8)),
        _zone("corridor-north-west", (4.8, 22.8, 13.0, 25.2)),
        _zone("corridor-north", (13.0, 22.8, 27.0, 25.2)),
        _zone("corridor-north-east", (27.0, 22.8, 35.2, 25.2)),
        _zone("room-a", (1.0, 0.4, 6.0, 4.8), "room", template="room", offset=(8.0, 0.0)),
        _zone("room-b", (1.0, 0.4, 6.0, 4.8), "room", template="room", offset=(25.0, 0.0)),
        _zone("room-c", (11.0, 25.2, 19.0, 29.6), "room"),
        _zone("room-d", (10.8, 12.0, 18.8, 18.4), "room"),
        _zone("room-e", (21.2, 12.0, 30.0, 20.0), "room"),
    )
    doors = (
        ((11.0, 4.8), (12.2, 4.8)),  # room A; room B's door sits at the same template position
        ((28.0, 4.8), (29.2, 4.8)),
        ((12.0, 25.2), (13.2, 25.2)),
        ((16.8, 25.2), (18.0, 25.2)),
        ((18.8, 16.8), (18.8, 18.0)),
        ((21.2, 12.6), (21.2, 13.8)),
    )
    copies = (
        render.CopyPlace("room-and-front", (("room-a", "front-a"), ("room-b", "front-b"))),
        render.CopyPlace("side-corridor", (("side-a",), ("side-b",))),
    )
    return zones, doors, copies


def _route_pieces(points: np.ndarray, radius: float) -> list[tuple]:
    """Straight lines and corner arcs of the waypoint polyline.

    Returns ``("line", start, direction, length)`` and ``("arc", centre, radius, heading0, turn)``
    pieces, the arc radius shrunk where the legs are too short for ``radius``.
    """
    legs = np.diff(points, axis=0)
    lengths = np.linalg.norm(legs, axis=1)
    units = legs / lengths[:, None]
    pieces, current = [], points[0]
    for i in range(1, len(points) - 1):
        u1, u2 = units[i - 1], units[i]
        turn = float(np.arctan2(u1[0] * u2[1] - u1[1] * u2[0], u1 @ u2))
        if abs(turn) < 1e-9:
            continue
        half = np.tan(abs(turn) / 2.0)
        cut = min(radius * half, 0.45 * lengths[i - 1], 0.45 * lengths[i])
        start, r = points[i] - u1 * cut, cut / half
        pieces.append(("line", current, u1, float(np.linalg.norm(start - current))))
        sign = np.sign(turn)
        centre = start + sign * r * np.array([-u1[1], u1[0]])
        pieces.append(("arc", centre, r, float(np.arctan2(u1[1], u1[0])), turn))
        current = points[i] + u2 * cut
    pieces.append(("line", current, units[-1], float(np.linalg.norm(points[-1] - current))))
    return pieces


@functools.lru_cache(maxsize=8)
def route_at_step(step: float) -> np.ndarray:
    """``(x, y, theta)`` of every frame the route holds at ``step`` [m], shape (M, 3), read-only."""
    pieces = _route_pieces(np.asarray(ROUTE, dtype=float), _TURN_RADIUS)
    lengths = np.array([p[3] if p[0] == "line" else p[2] * abs(p[4]) for p in pieces])
    ends = np.cumsum(lengths)
    s = np.arange(int(np.floor(ends[-1] / step + 1e-9)) + 1) * step
    index = np.minimum(np.searchsorted(ends, s, side="right"), len(pieces) - 1)
    local = s - (ends[index] - lengths[index])
    out = np.empty((len(s), 3))
    for k, piece in enumerate(pieces):
        sel = index == k
        if piece[0] == "line":
            _, start, direction, _ = piece
            out[sel, :2] = start + local[sel, None] * direction
            out[sel, 2] = np.arctan2(direction[1], direction[0])
        else:
            _, centre, r, heading0, turn = piece
            sign = np.sign(turn)
            heading = heading0 + sign * local[sel] / r
            out[sel, 0] = centre[0] + sign * r * np.sin(heading)
            out[sel, 1] = centre[1] - sign * r * np.cos(heading)
            out[sel, 2] = heading
    out[:, 2] = wrap_angle(out[:, 2])
    out.setflags(write=False)
    return out


def route_capacity(step: float) -> int:
    """How many frames one lap of the route holds at ``step`` [m] between frames."""
    return len(route_at_step(float(step)))


@functools.lru_cache(maxsize=8)
def route_laps(step: float, frames: int) -> np.ndarray:
    """``(x, y, theta)`` of ``frames`` frames driving the route lap after lap, shape (frames, 3).

    The first lap is ``route_at_step(step)``; every odd lap drives it backwards (from its end
    to its start, headings turned by pi), every even lap forwards again, so the run is
    continuous and revisits every place in both directions. Each further lap drops its first
    pose (the previous lap's last). Read-only.
    """
    lap = route_at_step(float(step))
    if frames <= len(lap):
        return lap[:frames]
    backwards = lap[::-1].copy()
    backwards[:, 2] = wrap_angle(backwards[:, 2] + np.pi)
    pieces, total, k = [lap], len(lap), 1
    while total < frames:
        piece = (backwards if k % 2 else lap)[1:]
        pieces.append(piece)
        total += len(piece)
        k += 1
    out = np.concatenate(pieces)[:frames]
    out.setflags(write=False)
    return out
