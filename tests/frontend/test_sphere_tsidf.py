"""Methods sphere-tsidf and bovw-tfidf beyond the shared conformance tests."""

import numpy as np
import pytest

from loopgraph.frontend.datasets.synthetic import SyntheticConfig, render_panorama, route_poses
from loopgraph.frontend.geometry import se2_params
from loopgraph.frontend.methods import make_method
from loopgraph.frontend.types import Frame


def _noise(index: int) -> Frame:
    rng = np.random.default_rng(500 + index)
    image = rng.integers(0, 256, size=(64, 256, 3), dtype=np.uint8)
    return Frame(index=index, stamp=float(index), image=image, camera="equirectangular")


@pytest.mark.parametrize("name", ["sphere-tsidf", "bovw-tfidf"])
def test_a_turned_revisit_gives_its_heading_and_a_normalised_posterior(name):
    config = SyntheticConfig()
    x, y, theta = route_poses(config)[0]
    turn = 0.5  # the revisit is 0.3 m further on and turned 0.5 rad counter-clockwise
    first = render_panorama(config, (x, y, theta))
    again = render_panorama(config, (x + 0.3 * np.cos(theta), y + 0.3 * np.sin(theta), theta + turn))
    method = make_method(name, {"exclusion_window": 5})
    frames = [Frame(0, 0.0, first, "equirectangular")] + [_noise(k) for k in range(1, 16)]
    for frame in frames:
        method.observe(frame)
    detection = method.observe(Frame(16, 16.0, again, "equirectangular"))
    assert detection.accepted and detection.accepted[0].match == 0
    best = detection.accepted[0]
    assert se2_params(best.T_match_query)[2] == pytest.approx(turn, abs=0.03)
    assert best.evidence["inliers"] >= method.config.min_inliers
    posterior = detection.distributions["posterior"]
    assert len(posterior) == 1 + 12 and posterior.sum() == pytest.approx(1.0)  # no loop + places 0..11
    assert np.argmax(posterior[1:]) == 0  # one observation: "no loop" may keep most of the mass


def test_pinhole_frames_and_bad_options():
    rng = np.random.default_rng(0)
    method = make_method("sphere-tsidf", {"fov_deg": 50.0})
    image = rng.integers(0, 256, size=(96, 120), dtype=np.uint8)
    assert method.observe(Frame(0, 0.0, image, "pinhole")).candidates == ()
    with pytest.raises(ValueError, match="scoring"):
        make_method("sphere-tsidf", {"scoring": "bm25"})
    with pytest.raises(ValueError, match="fov_deg"):
        make_method("bovw-tfidf", {"fov_deg": 0.0})
    with pytest.raises(ValueError, match="calibration"):
        make_method("sphere-tsidf").observe(Frame(0, 0.0, image, "catadioptric"))
