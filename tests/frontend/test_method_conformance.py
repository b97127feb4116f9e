"""Every registered loop-closure method obeys the shared interface contract."""

import numpy as np
import pytest

from loopgraph.frontend.geometry import se2
from loopgraph.frontend.methods import REGISTRY, LoopClosureMethod, make_method, method_class
from loopgraph.frontend.types import Frame, LaserScan

METHODS = sorted(REGISTRY)

# The frames below are i.i.d. noise per place: every two have the same global statistics, so a
# global-appearance descriptor puts any two about 0.09 apart (fs, gist and hog alike) and the
# topological-map methods' default Th_min (1 / 0.10-0.12, set for real panoramas) merges them all
# into one node. Here they get a Th_min that separates noise images (identical ones are 0 apart).
OPTIONS = {name: {"min_similarity": 1 / 0.05} for name in ("appearance-map", "gist", "hog")}


def _frame(index: int, place: int) -> Frame:
    """A frame whose image, scan and odometry pose depend only on ``place`` (same place, same data).

    The odometry agrees with the revisits, as real odometry over a short run does, so that a
    method may check a loop against it.
    """
    rng = np.random.default_rng(1000 + place)
    image = rng.integers(0, 256, size=(64, 256, 3), dtype=np.uint8)
    angles = np.linspace(-np.pi, np.pi, 361)
    ranges = 2.0 + rng.random(361) * 5.0
    return Frame(
        index=index,
        stamp=0.1 * index,
        image=image,
        camera="equirectangular",
        scan=LaserScan(ranges, angles, 30.0),
        odometry=se2(0.3 * place, 0.0, 0.0),
    )


def _run(method, places):
    return [method.observe(_frame(i, p)) for i, p in enumerate(places)]


@pytest.fixture(params=METHODS)
def method(request):
    return make_method(request.param, OPTIONS.get(request.param))


def test_registered_classes_satisfy_the_protocol(method):
    assert isinstance(method, LoopClosureMethod)
    assert method_class(method.name) is type(method)


def test_empty_database_gives_nothing(method):
    detection = method.observe(_frame(0, 0))
    assert detection.query == 0 and detection.candidates == () and detection.accepted == ()


def test_identical_revisit_after_the_window_is_ranked_first(method):
    # a revisit of a short stretch (3..8): a method may wait for a sequence to confirm a loop
    window = method.config.exclusion_window
    stretch = list(range(3, 9))
    places = list(range(window + 10)) + stretch
    detections = _run(method, places)
    last = detections[-1]
    assert last.candidates[0].match == stretch[-1]
    assert last.accepted and last.accepted[0].match == stretch[-1]
    revisits = detections[-len(stretch):]
    assert all(h.match == place for d, place in zip(revisits, stretch, strict=True) for h in d.accepted)
    assert method.finish()[-1].match == stretch[-1]


def test_nothing_inside_the_exclusion_window(method):
    window = method.config.exclusion_window
    places = list(range(window - 1)) + [0]  # revisit of frame 0 before the window has passed
    detections = _run(method, places)
    for d in detections:
        assert all(h.match <= d.query - window for h in d.candidates)
    assert not detections[-1].accepted


def test_scores_lie_in_unit_interval_and_run_is_deterministic(method):
    places = [p % 7 for p in range(method.config.exclusion_window + 30)]
    first = _run(method, places)
    method.reset()
    second = _run(method, places)
    for a, b in zip(first, second, strict=True):
        assert [(h.match, h.score) for h in a.candidates] == [(h.match, h.score) for h in b.candidates]
        assert all(0.0 <= h.score <= 1.0 for h in a.candidates)


def test_reset_clears(method):
    _run(method, list(range(method.config.exclusion_window + 5)))
    method.reset()
    assert method.finish() == []
    assert method.observe(_frame(100, 0)).candidates == ()


def test_unknown_method_and_option_are_errors():
    with pytest.raises(ValueError, match="unknown method"):
        make_method("nope")
    with pytest.raises(ValueError, match="unknown key"):
        make_method(METHODS[0], {"no_such_option": 1})
