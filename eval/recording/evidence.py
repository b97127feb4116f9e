"""``log_evidence``: the DS filter stage's masses of every hypothesis, before and after evidence.

Two views of one decision (``frontend.evidence.ds_filter``): a plot over the frame timeline with,
at each hypothesis's query frame, the belief its own masses give H (``m(H)`` before evidence) and
its support after the neighbours and the odometry were combined, against the filter's threshold;
and a table of every hypothesis's six masses, support and outcome, as the paper's Fig. 8 lists
them (``analysis/evidence``, one markdown document).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from loopgraph.eval.recording_layout import (
    ACCEPTED_COLOUR,
    CANDIDATE_COLOUR,
    EVIDENCE_AFTER,
    EVIDENCE_BEFORE,
    EVIDENCE_TABLE,
    EVIDENCE_THRESHOLD,
    THRESHOLD_COLOUR,
    TIMELINE_FRAME,
)
from loopgraph.eval.recording_layout import ODOMETRY_COLOUR as BEFORE_COLOUR
from loopgraph.frontend.evidence.ds_filter import MASS_KEYS, mass_columns
from loopgraph.frontend.evidence.neighbours import Evidence
from loopgraph.frontend.types import LoopHypothesis

__all__ = ["evidence_table", "log_evidence"]

_HEADER = ("query", "match", "score", *MASS_KEYS, "kept")


def evidence_table(hypotheses: Sequence[LoopHypothesis], evidence: Sequence[Evidence], passed) -> str:
    """A markdown table, one row per hypothesis in query order: its masses before and after
    evidence (``MASS_KEYS``), support, plausibility and whether the filter kept it."""
    rows = ["| " + " | ".join(_HEADER) + " |", "|" + "---|" * len(_HEADER)]
    order = sorted(range(len(hypotheses)), key=lambda k: (hypotheses[k].query, hypotheses[k].match))
    for k in order:
        h, masses = hypotheses[k], mass_columns(evidence[k])
        cells = [str(h.query), str(h.match), f"{h.score:.4f}", *(f"{masses[key]:.3f}" for key in MASS_KEYS)]
        rows.append("| " + " | ".join([*cells, "yes" if passed[k] else "no"]) + " |")
    return "\n".join(rows) + "\n"


def log_evidence(
    stream: rr.RecordingStream,
    hypotheses: Sequence[LoopHypothesis],
    evidence: Sequence[Evidence],
    passed: np.ndarray,
    threshold: float,
) -> None:
    """Log the filter's decision on ``hypotheses`` (see the module docstring).

    Parameters
    ----------
    stream : rerun.RecordingStream
    hypotheses : sequence of LoopHypothesis, length K
        What the method proposed, in the filter's order.
    evidence : sequence of Evidence, length K
        ``DsFilterResult.evidence``: masses before and after, support, plausibility.
    passed : ndarray, shape (K,), bool
        ``DsFilterResult.passed``.
    threshold : float
        The support a hypothesis needed (``DsFilterConfig.threshold``).
    """
    if len(hypotheses) != len(evidence) or len(passed) != len(hypotheses):
        raise ValueError(
            f"{len(hypotheses)} hypotheses, {len(evidence)} evidence rows and {len(passed)} decisions"
        )
    passed = np.asarray(passed, dtype=bool)
    if len(hypotheses):
        frames = np.array([h.query for h in hypotheses], dtype=np.int64)
        order = np.argsort(frames, kind="stable")
        index = [rr.TimeColumn(TIMELINE_FRAME, sequence=frames[order])]
        masses = [mass_columns(evidence[k]) for k in order]
        kept = passed[order]
        # after evidence: green where the filter kept the hypothesis, yellow where it did not
        after_colours = np.where(kept[:, None], ACCEPTED_COLOUR, CANDIDATE_COLOUR).astype(np.uint8)
        series = (
            (
                EVIDENCE_BEFORE,
                "m(H) before evidence",
                "ds_before_h",
                np.tile(np.uint8(BEFORE_COLOUR), (len(order), 1)),
            ),
            (EVIDENCE_AFTER, "support after evidence", "ds_support", after_colours),
        )
        for entity, name, key, colours in series:
            stream.log(entity, rr.SeriesPoints(names=[name], marker_sizes=[2.0]), static=True, strict=True)
            values = np.array([m[key] for m in masses], dtype=np.float64)
            columns = [*rr.Scalars.columns(scalars=values), *rr.SeriesPoints.columns(colors=colours)]
            stream.send_columns(entity, indexes=index, columns=columns, strict=True)
        span = np.array(sorted({int(frames.min()), int(frames.max())}), dtype=np.int64)
        style = rr.SeriesLines(colors=[THRESHOLD_COLOUR], names=["threshold"])
        stream.log(EVIDENCE_THRESHOLD, style, static=True, strict=True)
        stream.send_columns(
            EVIDENCE_THRESHOLD,
            indexes=[rr.TimeColumn(TIMELINE_FRAME, sequence=span)],
            columns=rr.Scalars.columns(scalars=np.full(len(span), float(threshold))),
            strict=True,
        )
    table = evidence_table(hypotheses, evidence, passed)
    stream.log(
        EVIDENCE_TABLE, rr.TextDocument(table, media_type=rr.MediaType.MARKDOWN), static=True, strict=True
    )
