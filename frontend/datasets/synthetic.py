"""The embedded default dataset: a seeded synthetic indoor run that needs no files.

A wheeled robot drives a smooth route through a building of corridors and rooms (about
40 m x 30 m, ``synthetic_plan.floor_plan``; rendered by ``frontend.datasets.synthetic_render``) in which two
places exist twice, with the same geometry and textures, and records, per frame:

- an equirectangular RGB panorama (column ``c`` looks along ``-2 pi c / W``, clockwise from
  the robot's forward axis, so it reads left to right like a photograph; row 0 at the top,
  elevations -45 .. +45 deg, camera 1.0 m above the floor, walls 2.5 m high);
- a 360 deg laser scan of ``beams`` beams at ``-pi + 2 pi k / (beams - 1)``: 1 deg apart with the
  default 361, beam ``(beams - 1) / 2`` straight ahead, and the first and last beams *coincide*
  (both look backwards); beams without a wall within ``max_range`` read ``max_range``;
- wheel odometry ``T_odom_body`` (identity at frame 0) integrated from the true increments with
  the odometry motion model noise and a systematic heading bias;
- the ground-truth pose ``T_world_body``; stamps are ``FRAME_PERIOD`` = 0.5 s apart.

The route (``synthetic_plan.ROUTE``, 242 m, 692 frames at the default 0.35 m step) leaves room C, laps the
west loop counter-clockwise, drives its west and south corridors again 0.4 m to the side, visits
twin room B and the east loop, laps the west loop clockwise 0.4 m off the centre lines and ends
back in the door of room C. It enters copy room A twice and its twin B once and drives both
copied corridor stretches, so most revisits are of the same place and a few frames see a twin
place instead (``self_similar_pairs``).
Every random draw is seeded from ``config.seed`` and the frame index, so frame k renders the
same whatever was rendered before. Frames render lazily, on access.
"""

from __future__ import annotations

import dataclasses
import functools
import numbers
import zlib
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from loopgraph.frontend.datasets import synthetic_render as render
from loopgraph.frontend.datasets.lazy import LazyFrames
from loopgraph.frontend.datasets.loop_truth import loop_truth_from_poses
from loopgraph.frontend.datasets.odometry_noise import OdometryNoise, sample_motion_model
from loopgraph.frontend.datasets.synthetic_plan import floor_plan, route_capacity, route_laps
from loopgraph.frontend.geometry import se2, se2_params, wrap_angle
from loopgraph.frontend.types import Frame, LaserScan, Sequence

__all__ = [
    "FRAME_PERIOD",
    "MAX_FRAMES",
    "GENERATOR",
    "SyntheticConfig",
    "SyntheticFrames",
    "beam_angles",
    "config_from_provenance",
    "generate",
    "ground_truth_poses",
    "illumination",
    "occluder_states",
    "odometry_poses",
    "render_frame",
    "render_panorama",
    "render_scan",
    "route_poses",
    "self_similar_pairs",
    "synthetic_world",
]

GENERATOR = "loopgraph.synthetic"
FRAME_PERIOD = 0.5  # s between frames
MAX_FRAMES = 200_000  # 289 laps of the route; the poses and loop truth are computed whole
_OCCLUDER_TRACKS = (  # corridor centre lines the pillars walk along, world [m]
    ((5.4, 6.0), (34.6, 6.0)),
    ((20.0, 5.4), (20.0, 24.6)),
    ((5.4, 24.0), (34.6, 24.0)),
    ((6.0, 5.4), (6.0, 24.6)),
    ((34.0, 5.4), (34.0, 24.6)),
)

def _whole(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _real(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and np.isfinite(value)


@dataclass(frozen=True)
class SyntheticConfig:
    """Settings of the synthetic run; validated on construction (``ValueError``).

    Attributes
    ----------
    seed : int
        Seed of every texture and noise draw (>= 0).
    frames : int
        Number of frames (>= 1, at most ``MAX_FRAMES``). One lap of the route holds
        ``route_capacity(step)`` frames (692 at the default step); a longer run drives it again,
        lap after lap, alternately backwards and forwards (``synthetic_plan.route_laps``), with
        fresh odometry, image and scan noise and the same loop-truth rule.
    panorama_width, panorama_height : int
        Panorama size [pixels].
    beams : int
        Laser beams over 360 deg (end beams coincide).
    max_range : float
        Laser maximum range [m].
    range_noise : float
        Laser range noise std [m].
    odometry_translation_noise : float
        Std of the translation error as a fraction of the distance driven.
    odometry_rotation_noise : float
        Std of the rotation error [rad per rad turned]; a per-metre term of a tenth of it
        [rad per m] is added, so 0 turns the random rotation error off entirely.
    heading_bias : float
        Systematic heading error [rad per m driven].
    loop_radius : float
        Two frames show the same place when their true positions are this close [m].
    loop_min_gap : int
        Frames closer in time than this never count as a loop.
    illumination_change : float
        Amplitude in [0, 1) of the slow gain and gamma change over the run (0: off).
    occluders : int
        Number of people-like pillars walking the corridors.
    step : float
        Distance driven between frames [m].
    image_noise : float
        Std of the per-pixel camera noise [grey levels].
    """

    seed: int = 0
    frames: int = 692
    panorama_width: int = 512
    panorama_height: int = 128
    beams: int = 361
    max_range: float = 15.0
    range_noise: float = 0.02
    odometry_translation_noise: float = 0.02
    odometry_rotation_noise: float = 0.02
    heading_bias: float = 0.0025
    loop_radius: float = 1.5
    loop_min_gap: int = 40
    illumination_change: float = 0.0
    occluders: int = 0
    step: float = 0.35
    image_noise: float = 2.0

    def __post_init__(self) -> None:
        checks = (
            (_whole(self.seed) and self.seed >= 0, "seed must be an integer >= 0"),
            (_whole(self.panorama_width) and self.panorama_width >= 8,
             "panorama_width must be an integer >= 8"),
            (_whole(self.panorama_height) and self.panorama_height >= 4,
             "panorama_height must be an integer >= 4"),
            (_whole(self.beams) and self.beams >= 3, "beams must be an integer >= 3"),
            (_real(self.max_range) and self.max_range > 0, "max_range must be > 0 [m]"),
            (_real(self.range_noise) and self.range_noise >= 0, "range_noise must be >= 0 [m]"),
            (_real(self.odometry_translation_noise) and self.odometry_translation_noise >= 0,
             "odometry_translation_noise must be >= 0"),
            (_real(self.odometry_rotation_noise) and self.odometry_rotation_noise >= 0,
             "odometry_rotation_noise must be >= 0 [rad/rad]"),
            (_real(self.heading_bias), "heading_bias must be a finite number [rad/m]"),
            (_real(self.loop_radius) and self.loop_radius > 0, "loop_radius must be > 0 [m]"),
            (_whole(self.loop_min_gap) and self.loop_min_gap >= 1, "loop_min_gap must be an integer >= 1"),
            (_real(self.illumination_change) and 0 <= self.illumination_change < 1,
             "illumination_change must be in [0, 1)"),
            (_whole(self.occluders) and 0 <= self.occluders <= 64, "occluders must be an integer in [0, 64]"),
            (_real(self.step) and 0.05 <= self.step <= 2.0, "step must be in [0.05, 2.0] m"),
            (_real(self.image_noise) and self.image_noise >= 0, "image_noise must be >= 0"),
        )
        for ok, message in checks:
            if not ok:
                raise ValueError(f"SyntheticConfig: {message}")
        if not (_whole(self.frames) and 1 <= self.frames <= MAX_FRAMES):
            raise ValueError(
                f"SyntheticConfig: frames must be an integer in [1, {MAX_FRAMES}], got {self.frames!r}"
            )


def _rng(seed: int, *key) -> np.random.Generator:
    """Generator for one purpose (and frame) of one seed, independent of every other draw."""
    return np.random.default_rng([int(seed)] + [zlib.crc32(str(k).encode()) for k in key])


@functools.lru_cache(maxsize=2)
def synthetic_world(seed: int) -> render.World:
    """The building with the textures of ``seed`` (built once per seed and cached)."""
    return render.build_world(int(seed), *floor_plan())


def route_poses(config: SyntheticConfig) -> np.ndarray:
    """True ``(x, y, theta)`` of each frame [m, m, rad], shape (N, 3)."""
    return np.array(route_laps(float(config.step), int(config.frames)))


def ground_truth_poses(config: SyntheticConfig = SyntheticConfig()) -> np.ndarray:
    """``T_world_body`` of every frame, shape (N, 3, 3); cheap (no rendering)."""
    x, y, theta = route_poses(config).T
    return se2(x, y, theta)


@functools.lru_cache(maxsize=8)
def _odometry(seed: int, step: float, trans: float, rot: float, bias: float, frames: int) -> np.ndarray:
    """Odometry ``(x, y, theta)`` over at least one whole lap of the route, shape (M, 3), read-only.

    Computed over ``max(frames, one lap)`` frames: the draws are one seeded stream in frame
    order, so the first lap's odometry is the same however long the run.
    """
    truth = route_laps(step, max(int(frames), route_capacity(step)))
    dx, dy = np.diff(truth[:, 0]), np.diff(truth[:, 1])
    c, s = np.cos(truth[:-1, 2]), np.sin(truth[:-1, 2])
    fwd, side = c * dx + s * dy, -s * dx + c * dy  # increments in the previous body frame
    dtheta = wrap_angle(np.diff(truth[:, 2]))
    # the odometry motion model, unfolded rotations and the whole heading bias after the translation
    model = OdometryNoise(alpha1=rot, alpha2=0.1 * rot, alpha3=trans, alpha4=0.0, heading_bias=bias,
                          scale_bias=0.0, min_translation=1e-12)  # fmt: skip
    rot1, dist_n, rot2 = sample_motion_model(fwd, side, dtheta, model, _rng(seed, "odometry"),
                                             fold_rotations=False, bias_before=0.0)  # fmt: skip
    out = np.zeros_like(truth)
    theta = 0.0
    for k in range(len(dist_n)):  # sequential: each step starts from the drifted heading
        heading = theta + rot1[k]
        out[k + 1, 0] = out[k, 0] + dist_n[k] * np.cos(heading)
        out[k + 1, 1] = out[k, 1] + dist_n[k] * np.sin(heading)
        theta = heading + rot2[k]
        out[k + 1, 2] = theta
    out[:, 2] = wrap_angle(out[:, 2])
    out.setflags(write=False)
    return out


def odometry_poses(config: SyntheticConfig = SyntheticConfig()) -> np.ndarray:
    """Wheel odometry ``T_odom_body`` of every frame, identity at frame 0, shape (N, 3, 3); cheap."""
    odo = _odometry_of(config)[: config.frames]
    return se2(odo[:, 0], odo[:, 1], odo[:, 2])


def _odometry_of(config: SyntheticConfig) -> np.ndarray:
    return _odometry(config.seed, float(config.step), float(config.odometry_translation_noise),
                     float(config.odometry_rotation_noise), float(config.heading_bias),
                     int(config.frames))  # fmt: skip


def config_from_provenance(provenance: Mapping) -> SyntheticConfig:
    """The config a synthetic sequence was made with, from its provenance (missing fields default)."""
    if provenance.get("generator") != GENERATOR:
        raise ValueError(f"provenance is not from {GENERATOR}: generator {provenance.get('generator')!r}")
    names = [f.name for f in dataclasses.fields(SyntheticConfig)]
    return SyntheticConfig(**{k: provenance[k] for k in names if k in provenance})


def self_similar_pairs(source: SyntheticConfig | Sequence) -> np.ndarray:
    """Frame pairs at corresponding positions of two *different* copies of a self-similar place.

    These look alike but are not loops (``loop_truth`` is False for them). A pair ``(i, j)``
    has frame i in one copy and frame j in another, ``j <= i - loop_min_gap``, and the two
    positions within ``loop_radius`` once mapped into the place's template coordinates.

    Parameters
    ----------
    source : SyntheticConfig or Sequence
        The config, or a sequence made by ``generate`` (its provenance names the config).

    Returns
    -------
    ndarray, shape (K, 2), int
        ``(query, match)`` pairs sorted by query then match.
    """
    config = source if isinstance(source, SyntheticConfig) else config_from_provenance(source.provenance)
    world = synthetic_world(config.seed)
    pos = route_poses(config)[:, :2]
    zone = render.zone_index(world, pos)
    names = [z.name for z in world.zones]
    pairs = []
    for place in world.copies:
        copy = -np.ones(len(pos), dtype=int)
        offsets = np.zeros((len(place.instances), 2))
        for k, members in enumerate(place.instances):
            ids = [names.index(name) for name in members]
            copy[np.isin(zone, ids)] = k
            offsets[k] = world.zones[ids[0]].offset
        frames = np.flatnonzero(copy >= 0)
        local = pos[frames] - offsets[copy[frames]]
        close = np.linalg.norm(local[:, None] - local[None, :], axis=-1) <= config.loop_radius
        other = copy[frames][:, None] != copy[frames][None, :]
        late = frames[:, None] - frames[None, :] >= config.loop_min_gap
        qi, mi = np.nonzero(close & other & late)
        pairs.append(np.stack([frames[qi], frames[mi]], 1))
    out = np.unique(np.concatenate(pairs, 0).reshape(-1, 2), axis=0)
    return out.astype(int)


def occluder_states(config: SyntheticConfig, stamp: float) -> np.ndarray:
    """Pillars at time ``stamp`` [s] as ``(x, y, texture index)`` rows, shape (occluders, 3).

    Each pillar walks back and forth along a corridor centre line (with its own lateral offset,
    speed and phase), a deterministic function of time.
    """
    k = np.arange(config.occluders)
    rng = _rng(config.seed, "occluders")
    params = rng.uniform([-0.6, 0.6, 0.0], [0.6, 1.2, 1.0], (64, 3))[: config.occluders]
    tracks = np.asarray(_OCCLUDER_TRACKS, dtype=float)[k % len(_OCCLUDER_TRACKS)]
    length = np.linalg.norm(tracks[:, 1] - tracks[:, 0], axis=1)
    unit = (tracks[:, 1] - tracks[:, 0]) / length[:, None]
    travel = (params[:, 2] * 2 * length + params[:, 1] * stamp) % (2 * length)
    along = length - np.abs(length - travel)  # back and forth
    xy = tracks[:, 0] + along[:, None] * unit + params[:, :1] * np.stack([-unit[:, 1], unit[:, 0]], 1)
    return np.column_stack([xy, k % 8]).astype(float)


def illumination(config: SyntheticConfig, index: int) -> tuple[float, float]:
    """``(gain, gamma)`` of frame ``index``: slow waves, so revisits see other light than before."""
    a = config.illumination_change
    phase = _rng(config.seed, "illumination").uniform(0, 2 * np.pi, 2)
    gain = 1.0 + a * np.sin(2 * np.pi * index / 97.0 + phase[0])
    gamma = float(np.exp(0.8 * a * np.sin(2 * np.pi * index / 151.0 + phase[1])))
    return float(gain), gamma


def _as_params(pose) -> np.ndarray:
    pose = np.asarray(pose, dtype=float)
    return se2_params(pose) if pose.shape == (3, 3) else pose.reshape(3)


def _visible_occluders(config: SyntheticConfig, xy: np.ndarray, stamp: float | None) -> np.ndarray | None:
    """Pillars at ``stamp``, without those standing on the robot (the camera would be inside)."""
    if stamp is None or config.occluders == 0:
        return None
    states = occluder_states(config, stamp)
    return states[np.linalg.norm(states[:, :2] - xy, axis=1) > render.OCCLUDER_RADIUS + 0.4]


def render_panorama(config: SyntheticConfig, pose, stamp: float | None = None) -> np.ndarray:
    """Noise-free panorama at any pose (no illumination change, no camera noise).

    Parameters
    ----------
    pose : ndarray, shape (3, 3) or (3,)
        ``T_world_body`` or ``(x, y, theta)`` [m, m, rad].
    stamp : float, optional
        Time [s] that places the moving occluders; None leaves them out.

    Returns
    -------
    ndarray, shape (panorama_height, panorama_width, 3), uint8, RGB
    """
    p = _as_params(pose)
    occ = _visible_occluders(config, p[:2], stamp)
    return render.render_view(synthetic_world(config.seed), p, config.panorama_width,
                              config.panorama_height, occ)


def beam_angles(beams: int) -> np.ndarray:
    """Laser beam angles ``-pi + 2 pi k / (beams - 1)`` [rad], shape (beams,); the ends coincide."""
    return -np.pi + 2.0 * np.pi * np.arange(beams) / (beams - 1)


def render_scan(config: SyntheticConfig, pose, stamp: float | None = None) -> LaserScan:
    """Noise-free laser scan at any pose (``pose`` and ``stamp`` as for ``render_panorama``)."""
    p = _as_params(pose)
    angles = beam_angles(config.beams)
    occluders = _visible_occluders(config, p[:2], stamp)
    ranges = render.scan_ranges(synthetic_world(config.seed), p, angles, occluders)
    return LaserScan(np.where(ranges < config.max_range, ranges, config.max_range), angles, config.max_range)


def render_frame(config: SyntheticConfig, index: int) -> Frame:
    """Frame ``index`` with its noisy panorama and scan, odometry and ground truth."""
    if not 0 <= index < config.frames:
        raise IndexError(f"frame {index} out of range for {config.frames} frames")
    truth = route_laps(float(config.step), int(config.frames))[index]
    stamp = index * FRAME_PERIOD
    image = render_panorama(config, truth, stamp).astype(np.float32)
    gain, gamma = illumination(config, index)
    if config.illumination_change > 0:
        image = 255.0 * gain * (image / 255.0) ** gamma
    if config.image_noise > 0:
        image += _rng(config.seed, "image", index).normal(0.0, config.image_noise, image.shape)
    clean = render_scan(config, truth, stamp)
    noisy = clean.ranges + _rng(config.seed, "scan", index).normal(0.0, config.range_noise, config.beams)
    returned = clean.ranges < config.max_range
    ranges = np.where(returned, np.clip(noisy, 0.0, config.max_range), config.max_range)
    odo = _odometry_of(config)[index]
    return Frame(
        index=index,
        stamp=stamp,
        image=np.clip(np.rint(image), 0, 255).astype(np.uint8),
        camera="equirectangular",
        scan=LaserScan(ranges, clean.angles, config.max_range),
        odometry=se2(*odo),
        ground_truth=se2(*truth),
    )


class SyntheticFrames(LazyFrames):
    """Read-only lazy frames of a synthetic run: frame k is rendered when accessed.

    ``len()`` and the poses (``ground_truth_poses``, ``odometry_poses``) need no rendering;
    indexing takes an int (negative counts from the end) or a slice (a list of frames).
    """

    def __init__(self, config: SyntheticConfig) -> None:
        self._config = config

    @property
    def config(self) -> SyntheticConfig:
        """The config the frames are rendered from."""
        return self._config

    def __len__(self) -> int:
        return self._config.frames

    def _frame(self, index: int) -> Frame:
        return render_frame(self._config, index)

    def __repr__(self) -> str:
        return f"SyntheticFrames({len(self)} frames, seed {self._config.seed})"


def generate(config: SyntheticConfig = SyntheticConfig()) -> Sequence:
    """The synthetic run of ``config`` as a ``Sequence`` with lazy frames and its loop truth."""
    truth = loop_truth_from_poses(route_poses(config)[:, :2], config.loop_radius, config.loop_min_gap)
    return Sequence(
        name=f"synthetic-seed{config.seed}",
        frames=SyntheticFrames(config),
        sensors=("image", "scan", "odometry", "ground_truth"),
        loop_truth=truth,
        provenance={"generator": GENERATOR, "world_version": 1, **dataclasses.asdict(config)},
    )
