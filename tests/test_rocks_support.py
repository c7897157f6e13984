"""The support test (pipeline/segmentation/support.py): a rock has the ground all round, a rim on one side."""
from __future__ import annotations

import numpy as np

from pipeline.segmentation import segment_rocks
from pipeline.segmentation.support import BELOW, PASS, SUPPORT, UNKNOWN, support_share
from test_rocks_segment import best_label


def _classifier(codes: np.ndarray):
    return lambda rows, columns: codes[rows, columns]


def _disc(shape, centre, radius):
    rows, columns = np.ogrid[:shape[0], :shape[1]]
    return (rows - centre[0]) ** 2 + (columns - centre[1]) ** 2 <= radius**2


def test_a_region_in_the_middle_of_the_ground_has_it_on_every_side():
    codes = np.full((120, 160), SUPPORT)
    mask = _disc(codes.shape, (60, 80), 8)
    assert support_share(mask, (0, 0), codes.shape, _classifier(codes)) == 1.0
    # its shadow and a neighbour beside it are walked through: the ground lies past them
    codes[50:70, 90:110] = PASS
    assert support_share(mask, (0, 0), codes.shape, _classifier(codes)) == 1.0


def test_a_strip_along_the_edge_of_the_support_has_it_on_one_side_only():
    """Ground left of column 100, a drop (or nothing to stand on) right of it: the strip beside the edge sees
    the ground in fewer than half of the directions, whatever lies beyond the edge."""
    for beyond in (BELOW, PASS):
        codes = np.full((120, 200), SUPPORT)
        codes[:, 100:] = beyond
        codes[:, 95:100] = PASS   # the rest of the rim, above the ground
        mask = np.zeros(codes.shape, dtype=bool)
        mask[40:80, 95:100] = True
        share = support_share(mask, (0, 0), codes.shape, _classifier(codes))
        assert share is not None and share < 0.5
        # the same strip well inside the ground
        codes[:, 95:100] = SUPPORT
        inner = np.roll(mask, -50, axis=1)
        assert support_share(inner, (0, 0), codes.shape, _classifier(codes)) == 1.0


def test_a_piece_on_a_straight_edge_of_the_support_is_dropped_whatever_lies_along_the_edge():
    """A short piece on the edge, with the ground past both its ends as well as inward: 9 of 16 rays reach the
    ground (7 inward, 2 along the edge), the most a region on a straight edge can have; the default share
    `segment_rocks` asks for lies above that. The same piece a little way inside the ground has it all round."""
    import inspect

    needed = inspect.signature(segment_rocks).parameters["min_support_share"].default
    for beyond in (BELOW, PASS):
        codes = np.full((120, 200), SUPPORT)
        codes[:, 100:] = beyond
        mask = np.zeros(codes.shape, dtype=bool)
        mask[50:70, 95:100] = True
        share = support_share(mask, (0, 0), codes.shape, _classifier(codes))
        assert share == 9 / 16 and share < needed
        assert support_share(np.roll(mask, -30, axis=1), (0, 0), codes.shape, _classifier(codes)) == 1.0


def test_the_outer_face_of_an_edge_where_it_crosses_the_grounds_level_is_not_the_support():
    """Past the rim the wall's outer face falls to the floor: where it crosses the support's level, a band of
    ground-level pixels, then pixels a little under it, then a drop. A ray reaching that band has met a face,
    not the ground, when the drop follows within the pixels a vertical face spans (`face_px`)."""
    codes = np.full((120, 200), SUPPORT)
    codes[:, 95:100] = PASS          # the rim, above the ground
    codes[:, 100:104] = PASS         # its outer face above the support's level
    codes[:, 104:107] = SUPPORT      # the face crossing ground level
    codes[:, 107:115] = PASS         # a little under it
    codes[:, 115:] = BELOW           # then the drop
    mask = np.zeros(codes.shape, dtype=bool)
    mask[40:80, 95:100] = True
    classify = _classifier(codes)
    assert support_share(mask, (0, 0), codes.shape, classify) > 0.6   # the band read as ground: kept
    face = lambda rows, columns: np.full(len(rows), 20)  # noqa: E731
    share = support_share(mask, (0, 0), codes.shape, classify, face)
    assert share is not None and share < 0.6
    # on the ground itself a drop further away than a face could span changes nothing
    inner = np.roll(mask, -60, axis=1)
    assert support_share(inner, (0, 0), codes.shape, classify, face) == 1.0


def test_what_cannot_be_seen_does_not_judge_a_region():
    """A rock cut by the image border, or beside the band the right camera does not see: those rays are not
    judged; with fewer than four judged the share is None."""
    codes = np.full((100, 100), SUPPORT)
    mask = _disc(codes.shape, (50, 2), 6)   # at the left border
    assert support_share(mask, (0, 0), codes.shape, _classifier(codes)) == 1.0
    codes[:, :30] = UNKNOWN
    codes[:, 30:] = PASS
    assert support_share(mask, (0, 0), codes.shape, _classifier(codes)) is None
    # a window's offset places the mask in the image
    window = mask[40:60, 0:10]
    assert support_share(window, (40, 0), codes.shape, _classifier(codes)) is None


def test_a_rim_with_nothing_measured_beyond_it_is_not_a_rock():
    """The synthetic rim of test_rocks_segment, but beyond the edge, and along it past the piece, the pixels
    have no 3-D point at all (a textureless floor and rim): no drop is measured, so the ledge rule cannot see
    it, but the ground lies on one side of the rim only. The three rocks are kept; with the test off the rim
    is a 'rock'."""
    import dataclasses

    from test_rocks_segment import _moved_to_height, _rim_scene
    from test_rocks_synthetic import GROUND_Z

    rec, labels, columns, edge, _, rim = _rim_scene()
    ground = labels == 0
    rec = _moved_to_height(rec, rim, GROUND_Z + 0.03)
    points = rec.points_camera.copy()
    points[ground & (columns >= edge - 6) & ~rim] = np.nan
    rec = dataclasses.replace(rec, points_camera=points)
    seg = segment_rocks(rec, disparity_noise_px=0)
    assert sorted(best_label(r.mask, labels) for r in seg.rocks) == [1, 2, 3]
    assert not any((r.mask & rim).any() for r in seg.rocks)
    assert any("fewer than 60 % of their sides" in note for note in seg.notes)
    kept = segment_rocks(rec, disparity_noise_px=0, min_support_share=0)
    assert any((r.mask & rim).sum() > 0.5 * r.mask.sum() for r in kept.rocks)
