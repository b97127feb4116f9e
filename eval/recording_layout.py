"""What a run's rerun recording holds and how it looks: entity paths, timelines, colours, the
similarity image. Pure data and numpy; rerun itself is imported by ``eval.recording`` alone.

Entity paths (all positions are x, y [m] in the odometry frame; ``world`` carries a static
mirror transform so that the 2-D view, which draws y downwards, shows the map with y up):

==========================  ====================================================================
``world/odometry``          odometry trajectory, one segment (previous to current position) per
                            frame (LineStrips2D); the map view shows every segment up to the
                            selected frame, so the path is never re-sent whole
``world/robot``             current odometry position (Points2D), every frame
``world/ground_truth``      ground-truth trajectory (LineStrips2D, static), at the end, if known,
                            moved rigidly so that its first pose is the first odometry pose
``world/candidates``        segments from the query to the method's accepted matches at odometry
                            positions, labelled with the score (LineStrips2D), every detection;
                            hidden in the map view until switched on (hundreds on long runs)
``world/optimized``         optimised trajectory (LineStrips2D), every solve
``world/loops/accepted``    loop constraints kept by the solve, green, labelled
                            ``i-j w=weight s=score`` (the method's score is the constraint's belief)
``world/loops/rejected``    loop constraints rejected by the solve, thin translucent red, same labels
``world/topology``          topological map as GraphNodes + GraphEdges of the traversals (for the
                            graph view): nodes at their optimised x, y, labelled ``id: members``
                            or ``id: members (loops closed inside)``
``world/topology/loop_links`` the loop edges between places (GraphEdges, directed, with unlabelled
                            nodes at the same positions): drawn apart from the traversals
``world/topology/places``   the same places as Points2D (for the 2-D map view)
``world/topology/edges``    the same edges as LineStrips2D, traversals grey and loops green
``camera/panorama``         the frame's image (JPEG-compressed), every ``image_every`` frames
``plots/scores/loop_score`` best candidate score per query (Scalars)
``plots/scores/threshold``  the method's acceptance threshold (Scalars at the first and last
                            detection), when its configuration has one (``THRESHOLD_KEYS``)
``plots/counts/accepted``   number of loops the method accepted so far (Scalars)
``plots/error/odometry``    per-frame position error [m] of the odometry and of the optimised
``plots/error/optimized``   trajectory against the ground truth, after the rigid SE(2) alignment
                            ``metrics.json`` uses (Scalars, every frame, at the solve), if known
``plots/diagnostics/scores/<key>``
                            every finite numeric ``LoopDetection.diagnostics`` entry (Scalars), per
``plots/diagnostics/magnitudes/<key>``
                            detection: a series first seen within [0, 1] (Dempster-Shafer masses,
                            posteriors, scores) under ``scores``, any other (feature and word
                            counts, seconds, indices) under ``magnitudes``, so that neither scale
                            flattens the other (``diagnostic_kind``)
``plots/posterior/<name>``  every ``LoopDetection.distributions`` vector (BarChart), per detection:
                            e.g. laser-bayes' posteriors over submaps and topological nodes
``match/query``             for each loop the solve kept, at its query frame: the query image
``match/matched``           and the matched image (EncodedImage), when the frames have images
``match/scans/query``       for each kept loop with laser scans: the query scan and the matched
``match/scans/matched``     scan moved into the query frame by the loop's measurement (Points2D)
``analysis/similarity``     similarity matrix (Image, grey, row = query, column = match, white =
                            score 1) of every scored candidate, at the end; block-max pooled to at
                            most ``SIMILARITY_MAX_SIDE`` pixels a side
==========================  ====================================================================

Timelines: ``frame`` (sequence: frame index) and ``time`` (duration: frame stamp [s]).
"""

from __future__ import annotations

from collections.abc import Mapping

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
    "TOPOLOGY_LOOP_LINKS",
    "PANORAMA",
    "LOOP_SCORE",
    "ACCEPTED_COUNT",
    "SCORE_THRESHOLD",
    "ERROR_ODOMETRY",
    "ERROR_OPTIMIZED",
    "SCORES",
    "COUNTS",
    "ERRORS",
    "MATCH",
    "MATCH_QUERY",
    "MATCH_MATCHED",
    "MATCH_SCANS",
    "MATCH_SCAN_QUERY",
    "MATCH_SCAN_MATCHED",
    "DIAGNOSTICS",
    "DIAGNOSTIC_MAGNITUDES",
    "DIAGNOSTIC_SCORES",
    "POSTERIORS",
    "SIMILARITY",
    "SIMILARITY_MAX_SIDE",
    "EVIDENCE",
    "EVIDENCE_BEFORE",
    "EVIDENCE_AFTER",
    "EVIDENCE_THRESHOLD",
    "EVIDENCE_TABLE",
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
    "GRAPH_SCALE",
    "THRESHOLD_KEYS",
    "THRESHOLD_COLOUR",
    "QUERY_SCAN_COLOUR",
    "MATCHED_SCAN_COLOUR",
    "similarity_image",
    "place_label",
    "threshold_of",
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
TOPOLOGY_LOOP_LINKS = "world/topology/loop_links"
PANORAMA = "camera/panorama"
SCORES = "plots/scores"
COUNTS = "plots/counts"
ERRORS = "plots/error"
LOOP_SCORE = "plots/scores/loop_score"
SCORE_THRESHOLD = "plots/scores/threshold"
ACCEPTED_COUNT = "plots/counts/accepted"
ERROR_ODOMETRY = "plots/error/odometry"
ERROR_OPTIMIZED = "plots/error/optimized"
MATCH = "match"
MATCH_QUERY = "match/query"
MATCH_MATCHED = "match/matched"
MATCH_SCANS = "match/scans"
MATCH_SCAN_QUERY = "match/scans/query"
MATCH_SCAN_MATCHED = "match/scans/matched"
DIAGNOSTICS = "plots/diagnostics"
DIAGNOSTIC_SCORES = "plots/diagnostics/scores"
DIAGNOSTIC_MAGNITUDES = "plots/diagnostics/magnitudes"
POSTERIORS = "plots/posterior"
SIMILARITY = "analysis/similarity"
SIMILARITY_MAX_SIDE = 2048
# The DS filter stage's masses (``[filter] name = "ds"``): per hypothesis at its query frame, the
# belief its own masses give H before evidence and the support after it, and a table of all masses.
EVIDENCE = "plots/evidence"
EVIDENCE_BEFORE = "plots/evidence/belief_before"
EVIDENCE_AFTER = "plots/evidence/support_after"
EVIDENCE_THRESHOLD = "plots/evidence/threshold"
EVIDENCE_TABLE = "analysis/evidence"

# Fixed paths; the per-key diagnostics below DIAGNOSTICS depend on the method, and the threshold,
# errors and match views on what the run has (a threshold, ground truth, images or scans).
ENTITY_PATHS = (
    WORLD, ODOMETRY, ROBOT, GROUND_TRUTH, CANDIDATES, OPTIMIZED, LOOPS_ACCEPTED, LOOPS_REJECTED,
    TOPOLOGY, TOPOLOGY_PLACES, TOPOLOGY_EDGES, TOPOLOGY_LOOP_LINKS, PANORAMA, LOOP_SCORE, SCORE_THRESHOLD,
    ACCEPTED_COUNT, ERROR_ODOMETRY, ERROR_OPTIMIZED, MATCH_QUERY, MATCH_MATCHED, MATCH_SCAN_QUERY,
    MATCH_SCAN_MATCHED, SIMILARITY,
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
THRESHOLD_COLOUR = (230, 60, 60)
QUERY_SCAN_COLOUR = (80, 140, 230)
MATCHED_SCAN_COLOUR = (240, 160, 40)
# The graph view places nodes in UI points, not metres: without a scale a 30 m map is 30 points wide.
GRAPH_SCALE = 40.0
# Configuration fields that are a method's acceptance threshold on the candidate score, by method.
THRESHOLD_KEYS = ("min_score", "min_posterior")


def diagnostic_kind(values) -> str:
    """The plot a diagnostics series goes to: its entity path below ``DIAGNOSTICS``.

    ``DIAGNOSTIC_SCORES`` when every value lies in [0, 1] (masses, posteriors, scores), else
    ``DIAGNOSTIC_MAGNITUDES`` (counts, seconds, indices). The recorder decides once per key, on
    the first batch it sees, so that a series never moves between plots mid-run.

    Parameters
    ----------
    values : array_like of float, shape (K,)
        The series' first values (finite).
    """
    v = np.asarray(values, dtype=np.float64)
    return DIAGNOSTIC_SCORES if v.size and bool(np.all((v >= 0.0) & (v <= 1.0))) else DIAGNOSTIC_MAGNITUDES


def threshold_of(method_config) -> float | None:
    """The acceptance threshold on the score in a method's configuration (dataclass or mapping).

    The first of ``THRESHOLD_KEYS`` that the configuration has; None when it has none.
    """
    for key in THRESHOLD_KEYS:
        if isinstance(method_config, Mapping):
            value = method_config.get(key)
        else:
            value = getattr(method_config, key, None)
        if isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value):
            return float(value)
    return None


def place_label(place, attributes: dict) -> str:
    """Graph-view label of a place, short so that neighbours stay apart: ``"3: 12"`` (its member
    frames) or ``"3: 12 (2)"`` with the accepted loops that closed inside it."""
    members = len(attributes.get("members", ()))
    loops = int(attributes.get("loops", 0))
    return f"{place}: {members} ({loops})" if loops else f"{place}: {members}"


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
