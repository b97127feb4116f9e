"""Does the synthetic world's geometry support metric loop poses? Triangulation and loop pose errors.

Usage: ``python scripts/measure_metric_loops.py [--seed N] [--frames N] [--json PATH]``.

Runs ``sphere-tsidf`` (defaults: metric constraints on) over the synthetic world and measures

- **triangulated points** against the truth: each cached place point's horizontal range against
  the range the renderer's geometry gives along the same bearing from the place's true pose (the
  nearest of the walls, ray cast, and the floor / ceiling planes at the point's elevation);
- **loop constraints** against the reference poses (``eval.loop_metrics.loop_pose_errors``), for
  the accepted hypotheses and for every verified candidate, metric and zero-translation apart, the
  true revisits only (true positions within the world's loop radius; twin places are counted):
  translation and heading errors and the normalised squared error ``e^T Omega e`` (a 3-dof
  chi-square if the information matrix is right: median 2.37, 99 % under 11.3).

Figures go to stdout (a markdown table) and, with ``--json``, to a file.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np


def _true_ranges(world, pose: np.ndarray, bearings: np.ndarray) -> np.ndarray:
    """Horizontal range [m] to the surface each body bearing (K, 3) meets from ``pose`` (x, y, theta)."""
    from loopgraph.frontend.datasets.synthetic_render import CAMERA_HEIGHT, WALL_HEIGHT, cast_rays

    azimuth = pose[2] + np.arctan2(bearings[:, 1], bearings[:, 0])
    wall, _, _ = cast_rays(world, pose[:2], np.stack([np.cos(azimuth), np.sin(azimuth)], 1))
    tan_e = bearings[:, 2] / np.hypot(bearings[:, 0], bearings[:, 1])
    with np.errstate(divide="ignore"):
        plane = np.where(tan_e < 0, -CAMERA_HEIGHT / tan_e, (WALL_HEIGHT - CAMERA_HEIGHT) / tan_e)
    return np.minimum(wall, np.where(np.isfinite(plane) & (plane > 0), plane, np.inf))


def _loop_rows(hypotheses, truth: np.ndarray, radius: float) -> dict:
    """Error figures of hypotheses against reference poses: metric / zero translation, true / false.

    A hypothesis is a true revisit when its two true positions are within ``radius`` [m] (the
    world's loop truth); the false ones (twin places) are counted, not measured.
    """
    from loopgraph.eval.loop_metrics import loop_pose_errors
    from loopgraph.frontend.geometry import relative, se2_log

    out = {}
    for label, metric in (("metric", 1.0), ("zero translation", 0.0)):
        hs = [h for h in hypotheses if h.evidence.get("metric", 0.0) == metric]
        if not hs:
            out[label] = {"count": 0}
            continue
        pairs = np.array([(h.query, h.match) for h in hs])
        T = np.stack([h.T_match_query for h in hs])
        ref = relative(truth[pairs[:, 1]], truth[pairs[:, 0]])
        distance = np.hypot(ref[:, 0, 2], ref[:, 1, 2])
        true = distance <= radius
        out[label] = {"count": len(hs), "false revisits": int((~true).sum())}
        if not true.any():
            continue
        err = loop_pose_errors(pairs[true], T[true], truth)
        e = se2_log(relative(ref[true], T[true]))
        information = np.stack([h.information for h, ok in zip(hs, true, strict=True) if ok])
        nees = np.einsum("ki,kij,kj->k", e, information, e)
        sigma = np.sqrt(np.stack([np.diag(np.linalg.inv(i)) for i in information]))
        out[label] |= {
            "distance_median": float(np.median(distance[true])),
            "translation_median": float(np.median(err[:, 0])),
            "translation_p90": float(np.percentile(err[:, 0], 90)),
            "translation_max": float(err[:, 0].max()),
            "heading_median_deg": float(np.degrees(np.median(err[:, 1]))),
            "heading_p90_deg": float(np.degrees(np.percentile(err[:, 1], 90))),
            "sigma_translation_median": float(np.median(sigma[:, 0])),
            "sigma_heading_median_deg": float(np.degrees(np.median(sigma[:, 2]))),
            "nees_median": float(np.median(nees)),
            "nees_over_gate": float(np.mean(nees > 11.34)),
            "nees_p99": float(np.percentile(nees, 99)),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--frames", type=int, default=692)
    parser.add_argument("--json", default="")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import cv2

    cv2.setNumThreads(1)
    from loopgraph.frontend.datasets.synthetic import SyntheticConfig, generate, synthetic_world
    from loopgraph.frontend.geometry import se2_params
    from loopgraph.frontend.methods import make_method

    config = SyntheticConfig(seed=args.seed, frames=args.frames)
    sequence = generate(config)
    truth = np.stack([f.ground_truth for f in sequence.frames])
    method = make_method("sphere-tsidf")
    accepted, verified = [], []
    for frame in sequence.frames:
        detection = method.observe(frame)
        accepted += detection.accepted
        verified += [h for h in detection.candidates if h.evidence["inliers"] >= method.config.min_inliers]
    world = synthetic_world(args.seed)
    errors, relative_errors, counts = [], [], []
    geometry = method._geometry
    for place, points in geometry.triangulated().items():
        ok = np.isfinite(points[:, 0])
        counts.append(int(ok.sum()))
        if not ok.any():
            continue
        bearings = geometry.bearings[place][ok]
        true = _true_ranges(world, se2_params(truth[method._frame_indices[place]]), bearings)
        measured = np.hypot(points[ok, 0], points[ok, 1])
        errors.append(measured - true)
        relative_errors.append((measured - true) / true)
    err, rel = np.abs(np.concatenate(errors)), np.abs(np.concatenate(relative_errors))
    figures = {
        "seed": args.seed, "frames": args.frames, "places_triangulated": len(counts),
        "points_per_place_median": float(np.median(counts)),
        "range_error_median": float(np.median(err)), "range_error_p90": float(np.percentile(err, 90)),
        "relative_range_error_median": float(np.median(rel)),
        "relative_range_error_p90": float(np.percentile(rel, 90)),
        "accepted": _loop_rows(accepted, truth, config.loop_radius),
        "verified candidates": _loop_rows(verified, truth, config.loop_radius),
    }  # fmt: skip
    print(json.dumps(figures, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f, indent=1)


if __name__ == "__main__":
    main()
