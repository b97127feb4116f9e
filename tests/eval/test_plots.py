"""The PNG figures of ``eval.plots`` draw what they are given."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from loopgraph.eval.plots import plot_mass_bars


def _green_rows(image: np.ndarray) -> np.ndarray:
    """Rows of a BGR image holding matplotlib's ``tab:green`` (44, 160, 44) in its left half (the
    legend is on the right), shape (H,), bool."""
    left = image[:, : image.shape[1] // 2].astype(int)
    return (np.abs(left - np.array([44, 160, 44])).sum(axis=2) < 30).any(axis=1)


def test_the_mass_bars_show_belief_before_and_ignorance_after(tmp_path):
    # every hypothesis sure before evidence (m(H) = 1), undecided after it (m(Theta) = 1): green
    # bars fill the upper panel and none is drawn in the lower one
    k = 12
    before = np.tile([1.0, 0.0, 0.0], (k, 1))
    after = np.tile([0.0, 0.0, 1.0], (k, 1))
    labels = ["correct"] * 8 + ["twin"] * 4
    path = plot_mass_bars(tmp_path / "masses.png", "test", before, after, labels, np.zeros(k, bool))
    image = cv2.imread(str(path))
    assert image is not None and image.shape[0] > 300
    green = _green_rows(image)
    half = image.shape[0] // 2
    assert green[:half].sum() > 50
    assert green[half:].sum() == 0
    # the same figure with the panels' masses swapped has its green bars below
    swapped = plot_mass_bars(tmp_path / "swapped.png", "test", after, before, labels)
    green = _green_rows(cv2.imread(str(swapped)))
    assert green[:half].sum() == 0 and green[half:].sum() > 50


def test_the_mass_bars_refuse_masses_of_the_wrong_shape(tmp_path):
    with pytest.raises(ValueError, match=r"\(K, 3\)"):
        plot_mass_bars(tmp_path / "bad.png", "t", np.zeros((4, 2)), np.zeros((4, 2)), ["a"] * 4)
    with pytest.raises(ValueError, match="4 labels"):
        plot_mass_bars(tmp_path / "bad.png", "t", np.zeros((5, 3)), np.zeros((5, 3)), ["a"] * 4)
    assert not (tmp_path / "bad.png").exists()
