"""Point-cloud sizing: footprint rectangle, height, volume centroid, hidden-side completion and carving."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.segment import GroundModel, segment_rocks
from pipeline.sizing import cloud_size, seen_through_test
from test_rocks_synthetic import GROUND_Z, build, three_rocks

FLAT = GroundModel.plane([0, 0, 1.0], -GROUND_Z)  # the synthetic ground z = -0.6


def test_a_box_seen_whole_gives_its_rectangle_height_and_centroid():
    rng = np.random.default_rng(0)
    angle = np.radians(30)
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    local = rng.uniform([-0.15, -0.05], [0.15, 0.05], size=(4000, 2))
    local = np.r_[local, [[-0.15, -0.05], [0.15, -0.05], [0.15, 0.05], [-0.15, 0.05]]]
    xy = local @ R.T + [0.2, 1.0]
    top = np.c_[xy, np.full(len(xy), GROUND_Z + 0.08)]  # a 30 x 10 x 8 cm box, seen from above
    size = cloud_size(top, FLAT, complete_hidden=False)
    assert size.length_m == pytest.approx(0.30, abs=1e-3) and size.width_m == pytest.approx(0.10, abs=1e-3)
    assert size.footprint_area_m2 == pytest.approx(0.03, rel=0.01)
    assert size.height_m == pytest.approx(0.08, abs=1e-6)
    np.testing.assert_allclose(size.centroid_arm_m, [0.2, 1.0, GROUND_Z + 0.04], atol=3e-3)


def test_the_pixel_footprint_widens_both_sides():
    points = np.array([[0, 1, -0.5], [0.1, 1, -0.5], [0.1, 1.05, -0.5], [0, 1.05, -0.5]])
    a = cloud_size(points, FLAT, complete_hidden=False)
    b = cloud_size(points, FLAT, complete_hidden=False, pixel_size_m=0.004)
    assert b.length_m - a.length_m == pytest.approx(0.004) and b.width_m - a.width_m == pytest.approx(0.004)


@pytest.fixture(scope="module")
def scene():
    rec, truth, labels = build(three_rocks())
    return rec, truth, labels, segment_rocks(rec, disparity_noise_px=0)


def _truth_for(rock, labels, truth):
    k = np.bincount(labels[rock.mask]).argmax()
    return truth[k - 1]


def test_completing_the_hidden_side_fixes_the_short_footprint_and_the_centroid(scene):
    """On ellipsoids (where the ridge symmetry is exact) the completed footprint is right; the default footprint
    (visible points only) is a lower bound; the completed centroid beats the visible points' mean."""
    rec, truth, labels, seg = scene
    camera = rec.T_arm_from_camera[:3, 3]
    free = seen_through_test(rec.points_camera, rec.T_arm_from_camera, rec.intrinsics)
    for rock in seg.rocks:
        t = _truth_for(rock, labels, truth)
        pixel = float(np.median(rec.points_camera[..., 2][rock.mask])) / rec.intrinsics.fx
        raw = cloud_size(rock.points_arm, seg.ground, complete_hidden=False, pixel_size_m=pixel)
        done = cloud_size(rock.points_arm, seg.ground, camera_arm_m=camera, pixel_size_m=pixel, seen_through=free)
        full = cloud_size(rock.points_arm, seg.ground, camera_arm_m=camera, pixel_size_m=pixel, seen_through=free,
                          complete_footprint=True)
        full_error = full.footprint_area_m2 / t["footprint_area_m2"] - 1
        assert done.completed and done.footprint_area_m2 == pytest.approx(raw.footprint_area_m2)
        assert -0.35 < raw.footprint_area_m2 / t["footprint_area_m2"] - 1 < 0.02
        assert abs(full_error) < 0.08
        assert np.linalg.norm(done.centroid_arm_m - t["centroid_arm_m"]) < 0.01
        assert np.linalg.norm(done.centroid_arm_m - t["centroid_arm_m"]) < np.linalg.norm(
            raw.centroid_arm_m - t["centroid_arm_m"])  # better than without completion
        assert done.height_m == pytest.approx(t["height_m"], abs=0.004)


def test_free_space_test_sees_past_points_in_the_air_not_under_the_ground(scene):
    rec, *_ = scene
    free = seen_through_test(rec.points_camera, rec.T_arm_from_camera, rec.intrinsics)
    camera = rec.T_arm_from_camera[:3, 3]
    ground_point = np.array([0.6, 1.6, GROUND_Z])
    midway = camera + 0.5 * (ground_point - camera)  # on the ray to the visible ground: free space
    below = ground_point + [0, 0, -0.05]
    behind_camera = camera - [0, 1.0, 0]
    assert free(np.array([midway, below, behind_camera])).tolist() == [True, False, False]


def test_too_few_points_is_a_clear_error():
    with pytest.raises(ValueError, match="at least 3"):
        cloud_size(np.array([[0, 1, 0], [np.nan, 0, 0]]), FLAT)
