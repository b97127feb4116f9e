"""The layout every recording is sent with: which views show which entities."""

from __future__ import annotations

import rerun.blueprint as rrb
import rerun.blueprint.archetypes as rrba

from loopgraph.eval.recording_layout import (
    CANDIDATES,
    COUNTS,
    DIAGNOSTIC_MAGNITUDES,
    DIAGNOSTIC_SCORES,
    ERRORS,
    EVIDENCE,
    EVIDENCE_TABLE,
    MATCH_MATCHED,
    MATCH_QUERY,
    MATCH_SCANS,
    ODOMETRY,
    POSTERIORS,
    SCORES,
    TIMELINE_FRAME,
    TIMELINE_TIME,
    TOPOLOGY,
    WORLD,
)


def default_blueprint() -> rrb.Blueprint:
    """The layout sent with every recording.

    The map shows the odometry path up to the selected frame (one segment per frame is logged)
    and hides the raw candidates until the user switches them on. Scores (in [0, 1], with the
    threshold), counts and position errors each get their own plot, fitted to its own data; the topology
    graph keeps the places at their optimised positions (no force layout).
    """
    since_start = {"start": rrb.TimeRangeBoundary.infinite(), "end": rrb.TimeRangeBoundary.cursor_relative()}
    cumulative = rrb.VisibleTimeRange(TIMELINE_FRAME, **since_start)
    cumulative_time = rrb.VisibleTimeRange(TIMELINE_TIME, **since_start)
    world = rrb.Spatial2DView(
        origin=WORLD,
        name="map",
        overrides={
            ODOMETRY: rrb.VisibleTimeRanges([cumulative, cumulative_time]),
            CANDIDATES: rrb.EntityBehavior(visible=False),
        },
    )
    still = {"enabled": False}
    topology = rrb.GraphView(
        origin=TOPOLOGY,
        name="topology",
        force_link=rrba.ForceLink(**still),
        force_many_body=rrba.ForceManyBody(**still),
        force_position=rrba.ForcePosition(**still),
        force_collision_radius=rrba.ForceCollisionRadius(**still),
        force_center=rrba.ForceCenter(**still),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                world, rrb.TimeSeriesView(origin=ERRORS, name="position error [m]"), row_shares=[3, 1]
            ),
            rrb.Vertical(
                rrb.Spatial2DView(origin="camera", name="camera"),
                # No fixed range: fs scores crowd just below 1, laser-bayes posteriors spread over [0, 1].
                rrb.TimeSeriesView(origin=SCORES, name="loop scores"),
                rrb.TimeSeriesView(origin=COUNTS, name="accepted loops"),
                rrb.Tabs(
                    rrb.TimeSeriesView(origin=DIAGNOSTIC_SCORES, name="diagnostics: scores"),
                    rrb.TimeSeriesView(origin=DIAGNOSTIC_MAGNITUDES, name="diagnostics: counts, times"),
                    rrb.BarChartView(origin=POSTERIORS, name="posterior"),
                    rrb.TimeSeriesView(origin=EVIDENCE, name="DS evidence"),
                ),
            ),
            # Query above match: panoramas are wide. One view each, or the two would be drawn on top.
            rrb.Vertical(
                rrb.Spatial2DView(origin=MATCH_QUERY, name="kept loop: query"),
                rrb.Spatial2DView(origin=MATCH_MATCHED, name="kept loop: matched"),
                rrb.Tabs(
                    topology,
                    rrb.Spatial2DView(origin=MATCH_SCANS, name="kept loop: scans"),
                    rrb.Spatial2DView(origin="analysis/similarity", name="similarity"),
                    rrb.TextDocumentView(origin=EVIDENCE_TABLE, name="DS masses"),
                ),
                row_shares=[1, 1, 4],
            ),
            column_shares=[3, 2, 2],
        ),
    )
