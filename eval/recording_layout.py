"""What a run's rerun recording holds and how it looks: entity paths, timelines, colours, the
similarity image. Pure data and numpy; rerun itself is imported by ``eval.recording`` alone.

Entity paths (all positions are x, y [m] in the odometry frame; ``world`` carries a static
mirror transform so that the 2-D view, which draws y downwards, shows the map with y up):

==========================  ====================================================================
``world/odometry``          odometry trajectory so far (LineStrips2D), every frame
``world/robot``             current odometry position (Points2D), every frame
``world/ground_truth``      ground-truth trajectory (LineStrips2D, static), at the end, if known,
                            moved rigidly so that its first pose is the first odometry pose
``world/candidates``        segments from the query to its accepted matches at odometry positions,
                            labelled with the score (LineStrips2D), every detection
``world/optimized``         optimised trajectory (LineStrips2D), every solve
``world/loops/accepted``    loop constraints kept by the solve, green, labelled
                            ``i-j w=weight s=score`` (the method's score is the constraint's belief)
``world/loops/rejected``    loop constraints rejected by the solve, thin translucent red, same labels
``world/topology``          topological map as GraphNodes + GraphEdges (for the graph view)
``world/topology/places``   the same places as Points2D (for the 2-D map view)
``world/topology/edges``    the same edges as LineStrips2D, traversals grey and loops green
``camera/panorama``         the frame's image (JPEG-compressed), every ``image_every`` frames
``plots/loop_score``        best candidate score per query (Scalars)
``plots/accepted``          number of loops accepted so far (Scalars)
``plots/diagnostics/<key>`` every finite numeric ``LoopDetection.diagnostics`` entry (Scalars), per
                            detection: Dempster-Shafer masses, posteriors, best distances ...
``plots/posterior/<name>``  every ``LoopDetection.distributions`` vector (BarChart), per detection:
                            e.g. laser-bayes' posteriors over submaps and topological nodes
``analysis/similarity``     similarity matrix (Image, grey, row = query, column = match, white =
                            score 1) of every scored candidate, at the end; block-max pooled to at
                            most ``SIMILARITY_MAX_SIDE`` pixels a side
==========================  ====================================================================

Timelines: ``frame`` (sequence: frame index) and ``time`` (duration: frame stamp [s]).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "TIMELINE_FRAME",
    "TIMELINE_TIME",
    "WORLD",
    "ODOMETRY",
    "ROBOT",
    "GROUND_TRUTH",
    "CANDIDATES",
    "OPTIMIZED",
    "LOOPS_ACCEPTED",
    "LOOPS_REJECTED",
    "TOPOLOGY",
    "TOPOLOGY_PLACES",
    "TOPOLOGY_EDGES",
    "PANORAMA",
    "LOOP_SCORE",
    "ACCEPTED_COUNT",
    "DIAGNOSTICS",
    "POSTERIORS",
    "SIMILARITY",
    "SIMILARITY_MAX_SIDE",
    "ENTITY_PATHS",
    "ODOMETRY_COLOUR",
    "GROUND_TRUTH_COLOUR",
    "OPTIMIZED_COLOUR",
    "CANDIDATE_COLOUR",
    "ACCEPTED_COLOUR",
    "REJECTED_COLOUR",
    "TRAVERSAL_COLOUR",
    "PLACE_COLOUR",
    "LOOP_RADII",
    "similarity_image",
]

TIMELINE_FRAME = "frame"
TIMELINE_TIME = "time"

WORLD = "world"
ODOMETRY = "world/odometry"
ROBOT = "world/robot"
GROUND_TRUTH = "world/ground_truth"
CANDIDATES = "world/candidates"
OPTIMIZED = "world/optimized"
LOOPS_ACCEPTED = "world/loops/accepted"
LOOPS_REJECTED = "world/loops/rejected"
TOPOLOGY = "world/topology"
TOPOLOGY_PLACES = "world/topology/places"
TOPOLOGY_EDGES = "world/topology/edges"
PANORAMA = "camera/panorama"
LOOP_SCORE = "plots/loop_score"
ACCEPTED_COUNT = "plots/accepted"
DIAGNOSTICS = "plots/diagnostics"
POSTERIORS = "plots/posterior"
SIMILARITY = "analysis/similarity"
SIMILARITY_MAX_SIDE = 2048

# Fixed paths; the per-key diagnostics below DIAGNOSTICS depend on the method.
ENTITY_PATHS = (
    WORLD, ODOMETRY, ROBOT, GROUND_TRUTH, CANDIDATES, OPTIMIZED, LOOPS_ACCEPTED, LOOPS_REJECTED,
    TOPOLOGY, TOPOLOGY_PLACES, TOPOLOGY_EDGES, PANORAMA, LOOP_SCORE, ACCEPTED_COUNT, SIMILARITY,
)

ODOMETRY_COLOUR = (80, 140, 230)
GROUND_TRUTH_COLOUR = (160, 160, 160)
OPTIMIZED_COLOUR = (240, 160, 40)
CANDIDATE_COLOUR = (230, 200, 40)
ACCEPTED_COLOUR = (40, 190, 70)
REJECTED_COLOUR = (220, 50, 50, 70)  # translucent: rejected candidates can be hundreds
TRAVERSAL_COLOUR = (150, 150, 150)
PLACE_COLOUR = (170, 80, 200)
LOOP_RADII = {True: 0.05, False: 0.015}  # line half-widths [m] of accepted / rejected loops


def similarity_image(scores: dict[tuple[int, int], float], n: int) -> np.ndarray:
    """Grey image (S, S) uint8 of candidate scores in [0, 1]: row query, column match.

    Pixels cover ``ceil(n / SIMILARITY_MAX_SIDE)`` frames a side and show the highest score in
    their block (so a long run stays a bounded image); S = ``ceil(n / block)``.
    """
    block = max(1, -(-n // SIMILARITY_MAX_SIDE))
    side = -(-n // block)
    image = np.zeros((side, side), dtype=np.float64)
    if scores:
        keys = np.array(list(scores), dtype=np.int64)
        values = np.clip(np.fromiter(scores.values(), dtype=np.float64, count=len(scores)), 0.0, 1.0)
        np.maximum.at(image, (keys[:, 0] // block, keys[:, 1] // block), values)
    return np.round(255.0 * image).astype(np.uint8)
