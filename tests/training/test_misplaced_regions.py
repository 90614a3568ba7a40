"""Training regions read misplaced, as P̂_s and the pose misplace a label on a photo."""

import numpy as np

from training.material.features import MIN_PART_PX, misplace


def test_a_misplaced_region_stays_on_the_object_and_mostly_on_its_part():
    leg = np.zeros((128, 128), bool)
    leg[40:90, 60:64] = True  # a thin leg, 4 px wide
    body = np.zeros((128, 128), bool)
    body[30:100, 30:100] = True
    rng = np.random.default_rng(0)
    moved = [m for m in (misplace(leg, body, rng) for _ in range(200)) if m is not None]
    assert len(moved) > 20
    for m in moved:
        assert not (m & ~body).any()  # never off the object
        assert (m & leg).sum() >= 0.5 * m.sum() and m.sum() >= MIN_PART_PX
    assert any((m & ~leg).any() for m in moved)  # and it does reach what surrounds the part
    # A part at the object's edge cannot take pixels off the object: widened, it is cut back to it.
    edge = np.zeros((128, 128), bool)
    edge[30:100, 30:34] = True
    for m in (misplace(edge, body, rng) for _ in range(50)):
        assert m is None or not (m & ~body).any()
