"""The panoramic descriptors fs, gist and hog: heading-invariant vectors and the heading they recover."""

import numpy as np
import pytest

from loopgraph.frontend.datasets.synthetic import SyntheticConfig, render_panorama, route_poses
from loopgraph.frontend.descriptors.column_shift import shift_heading
from loopgraph.frontend.descriptors.global_appearance import DESCRIPTORS, make_descriptor
from loopgraph.frontend.geometry import wrap_angle

CONFIG = SyntheticConfig(seed=0, panorama_width=256, panorama_height=64)


@pytest.mark.parametrize("name", DESCRIPTORS)
def test_heading_of_a_rotated_panorama_is_recovered(name):
    # the robot turns on the spot: the render at heading theta + turn is the same place rotated
    d = make_descriptor(name)
    rng = np.random.default_rng(3)
    route = route_poses(CONFIG)
    for k, turn in zip([40, 200, 420], rng.uniform(-np.pi, np.pi, 3), strict=True):
        pose = route[k]
        before = d.describe(render_panorama(CONFIG, pose))
        step_away = d.describe(render_panorama(CONFIG, route[k + 2]))  # 0.7 m on
        after = d.describe(render_panorama(CONFIG, (pose[0], pose[1], pose[2] + turn)))
        dtheta, sharpness = d.relative_heading(after, before)
        assert abs(float(wrap_angle(dtheta - turn))) < np.radians(2.0), (name, turn, dtheta)
        assert sharpness > 0.5
        # the turned view is the same place to the heading-invariant vector: closer than 0.7 m away
        assert np.linalg.norm(after.vector - before.vector) < np.linalg.norm(step_away.vector - before.vector)


@pytest.mark.parametrize("name", DESCRIPTORS)
def test_vector_is_exactly_invariant_to_a_whole_column_shift(name):
    # 38 columns: a whole number of columns also after gist's 2x area resize
    d = make_descriptor(name)
    image = render_panorama(CONFIG, route_poses(CONFIG)[100])
    a, b = d.describe(image), d.describe(np.roll(image, 38, axis=1))
    np.testing.assert_allclose(a.vector, b.vector, atol=1e-9)
    assert np.linalg.norm(a.vector) == pytest.approx(1.0)
    dtheta, _ = d.relative_heading(b, a)
    assert dtheta == pytest.approx(2 * np.pi * 38 / 256, abs=np.radians(1.5))


@pytest.mark.parametrize(
    ("name", "components", "size"), [("fs", 8, 64 * 8), ("gist", 2, 32 * 2), ("hog", 4, 8 * 4)]
)
def test_components_set_the_vector_size(name, components, size):
    image = render_panorama(CONFIG, route_poses(CONFIG)[0])
    assert make_descriptor(name, components).describe(image).vector.shape == (size,)


def test_shift_heading_of_a_profile_shifted_by_whole_cells():
    rng = np.random.default_rng(0)
    profile = rng.random((5, 64))
    dtheta, sharpness = shift_heading(np.roll(profile, 10, axis=1), profile)
    assert dtheta == pytest.approx(2 * np.pi * 10 / 64, abs=1e-9)
    assert sharpness == pytest.approx(1.0)


def test_unknown_descriptor_and_bad_components_are_errors():
    with pytest.raises(ValueError, match="unknown descriptor"):
        make_descriptor("sift")
    with pytest.raises(ValueError, match="components"):
        make_descriptor("hog", 0)
