"""Figures of the before/after-closure report, written as PNG files.

matplotlib's object API on the Agg canvas (no pyplot, no global backend switch), so this works
without a display and touches no global state. Every figure is rendered to memory and written
with ``frontend.atomic.atomic_write_bytes``: a PNG appears only when complete.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from loopgraph.frontend.atomic import atomic_write_bytes

__all__ = [
    "save_figure", "plot_trajectories", "plot_error_along_path", "plot_segment_drift", "plot_pr_curve",
    "plot_mass_bars",
]  # fmt: skip

_DPI = 110
_COLOURS = {"reference": "0.55", "odometry": "tab:blue", "optimized": "tab:orange"}


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Render ``fig`` to a PNG at ``path`` atomically; return the path."""
    FigureCanvasAgg(fig)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=_DPI, bbox_inches="tight")
    atomic_write_bytes(path, buffer.getvalue())
    return Path(path)


def plot_trajectories(
    path: str | Path,
    title: str,
    trajectories: dict[str, np.ndarray],
    loops: np.ndarray | None = None,
    loop_positions: np.ndarray | None = None,
    rejected: np.ndarray | None = None,
) -> Path:
    """Trajectories overlaid (x, y) with loop edges.

    Parameters
    ----------
    trajectories : dict of str to ndarray, shape (N, 2)
        Positions [m] per label (``reference``, ``odometry``, ``optimized`` get fixed colours).
    loops, rejected : ndarray, shape (L, 2), int, or None
        Accepted and rejected loop pairs ``(query, match)``, drawn between ``loop_positions``.
    loop_positions : ndarray, shape (N, 2)
        Where the loop edges are drawn (the optimised trajectory).
    """
    fig = Figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot()
    for label, xy in trajectories.items():
        ax.plot(xy[:, 0], xy[:, 1], lw=1.2, label=label, color=_COLOURS.get(label))
    if loop_positions is not None:
        styles = ((rejected, "tab:red", "rejected loops", 0.15), (loops, "tab:green", "accepted loops", 0.8))
        for pairs, colour, label, alpha in styles:
            if pairs is None or len(pairs) == 0:
                continue
            segs = loop_positions[np.asarray(pairs)]
            for k, seg in enumerate(segs):
                ax.plot(
                    seg[:, 0], seg[:, 1], color=colour, lw=0.5, alpha=alpha, label=label if k == 0 else None
                )
            # A closed loop has (nearly) zero length at optimised positions: mark its query too.
            ax.scatter(segs[:, 0, 0], segs[:, 0, 1], s=6, color=colour, alpha=alpha, zorder=3)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def plot_error_along_path(
    path: str | Path, title: str, distance: np.ndarray, errors: dict[str, np.ndarray]
) -> Path:
    """Absolute position error against distance travelled.

    Parameters
    ----------
    distance : ndarray, shape (N,)
        Distance along the reference [m].
    errors : dict of str to ndarray, shape (N,)
        Error per pose [m] per label.
    """
    fig = Figure(figsize=(7.0, 3.6))
    ax = fig.add_subplot()
    for label, err in errors.items():
        ax.plot(distance, err, lw=1.0, label=label, color=_COLOURS.get(label))
    ax.set_xlabel("distance travelled [m]")
    ax.set_ylabel("position error [m]")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def plot_segment_drift(
    path: str | Path, title: str, lengths: Sequence[float], drift: dict[str, Sequence[float]]
) -> Path:
    """Translation drift [%] per segment length, one bar group per length.

    Parameters
    ----------
    lengths : sequence of float
        Segment lengths [m].
    drift : dict of str to sequence of float
        Mean translation drift [%] per length, per label (NaN where no segment fits).
    """
    fig = Figure(figsize=(7.0, 3.6))
    ax = fig.add_subplot()
    x = np.arange(len(lengths))
    width = 0.8 / max(len(drift), 1)
    for k, (label, values) in enumerate(drift.items()):
        ax.bar(x + k * width - 0.4 + width / 2, values, width, label=label, color=_COLOURS.get(label))
    ax.set_xticks(x, [f"{v:g}" for v in lengths])
    ax.set_xlabel("segment length [m]")
    ax.set_ylabel("translation drift [%]")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    return save_figure(fig, path)


def plot_pr_curve(
    path: str | Path,
    title: str,
    curves: dict[str, tuple[np.ndarray, np.ndarray]],
    points: dict[str, tuple[float, float]] | None = None,
) -> Path:
    """Precision against recall, one curve per label: ``{label: (recall (T,), precision (T,))}``.

    ``points`` marks single ``(recall, precision)`` points by label (e.g. recall at 100 %
    precision).
    """
    fig = Figure(figsize=(4.8, 4.2))
    ax = fig.add_subplot()
    for label, (recall, precision) in curves.items():
        ax.plot(np.r_[0.0, recall], np.r_[1.0, precision], lw=1.2, label=label, drawstyle="steps-post")
    for label, (recall, precision) in (points or {}).items():
        ax.plot([recall], [precision], "o", ms=6, mfc="none", mew=1.5, label=label)
    ax.set_xlim(0, 1.02)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="lower left")
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


_MASS_COLOURS = (("m(H)", "tab:green"), ("m(notH)", "tab:red"), ("m(Theta)", "0.7"))


def plot_mass_bars(
    path: str | Path,
    title: str,
    before: np.ndarray,
    after: np.ndarray,
    labels: Sequence[str],
    accepted: np.ndarray | None = None,
) -> Path:
    """Dempster-Shafer masses of each hypothesis before (above) and after (below) evidence, as
    stacked bars: the layout of Goedemé et al.'s Fig. 8 (seed 000).

    Parameters
    ----------
    before, after : ndarray, shape (K, 3)
        Masses ``(m(H), m(notH), m(Theta))`` per hypothesis, each row summing to 1.
    labels : sequence of str, length K
        A group name per hypothesis (e.g. ``correct``, ``twin``); the bars are drawn group by
        group in the order the groups first appear, each group named under its span.
    accepted : ndarray, shape (K,), bool, optional
        Hypotheses the method accepted: marked above their bar in the lower panel.
    """
    before, after = np.asarray(before, dtype=float), np.asarray(after, dtype=float)
    if before.ndim != 2 or before.shape[1] != 3 or after.shape != before.shape or len(labels) != len(before):
        raise ValueError(
            f"masses must be (K, 3) before and after with K labels, got {before.shape}, {after.shape} "
            f"and {len(labels)} labels"
        )
    groups = list(dict.fromkeys(labels))
    order = np.array([k for g in groups for k, label in enumerate(labels) if label == g], dtype=int)
    x = np.arange(len(order))
    fig = Figure(figsize=(9.6, 5.2))
    axes = fig.subplots(2, 1, sharex=True)
    for ax, masses, name in ((axes[0], before, "before evidence"), (axes[1], after, "after evidence")):
        bottom = np.zeros(len(order))
        for column, (legend, colour) in enumerate(_MASS_COLOURS):
            ax.bar(x, masses[order, column], bottom=bottom, width=1.0, color=colour, label=legend, lw=0)
            bottom += masses[order, column]
        ax.set_ylim(0, 1.0)
        ax.set_ylabel(f"mass, {name}")
        start = 0
        for g in groups:
            size = sum(1 for label in labels if label == g)
            if start:
                ax.axvline(start - 0.5, color="k", lw=1.0)
            if ax is axes[1]:
                ax.text(start + size / 2 - 0.5, -0.08, f"{g} ({size})", ha="center", va="top",
                        transform=ax.get_xaxis_transform())  # fmt: skip
            start += size
    if accepted is not None:
        chosen = np.flatnonzero(np.asarray(accepted, dtype=bool)[order])
        axes[1].plot(chosen, np.full(len(chosen), 0.985), "v", ms=2.5, color="k", label="accepted")
    axes[0].set_title(title)
    # one legend beside the panels: inside, it would hide bars
    handles, names = axes[1].get_legend_handles_labels()
    fig.legend(handles, names, fontsize=8, loc="center left", bbox_to_anchor=(0.91, 0.5), frameon=False)
    axes[1].set_xlim(-0.5, len(order) - 0.5)
    axes[1].set_xticks([])
    axes[1].set_xlabel("hypothesis", labelpad=18)
    return save_figure(fig, path)
