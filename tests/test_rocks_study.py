"""The sizing comparison study and the matching of measured rocks to truth rocks."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.measurement.study import match_by_centroid, match_by_labels, sizing_study, wrap_deg


def row(truth_area, truth_distance, five_area, cloud_area, cloud_distance=None, five_orientation=0.0):
    return {
        "truth_area_cm2": truth_area, "truth_distance_cm": truth_distance, "truth_orientation_deg": 10.0,
        "five_point_area_cm2": five_area, "five_point_distance_cm": truth_distance + 5.0,
        "five_point_orientation_deg": five_orientation,
        "cloud_area_cm2": cloud_area, "cloud_distance_cm": cloud_distance if cloud_distance is not None
        else truth_distance + 1.0, "cloud_orientation_deg": 10.5,
    }


def test_study_gives_each_methods_errors_by_size_and_range():
    rows = [row(100, 80, 150, 110), row(300, 120, 240, 290), row(700, 200, 700, 630), row(800, 90, 400, 800)]
    study = sizing_study(rows)
    cloud, five = study["methods"]["cloud"], study["methods"]["five_point"]
    assert cloud["all"]["n"] == 4
    # cloud relative errors: +0.10, -0.0333, -0.10, 0.0 -> |.| median = (0.0333 + 0.10) / 2
    assert cloud["all"]["area_abs_rel_error_median"] == pytest.approx((0.1 + 1 / 30) / 2)
    assert five["all"]["area_abs_rel_error_median"] == pytest.approx((0.2 + 0.5) / 2)
    assert cloud["all"]["distance_error_cm_median"] == pytest.approx(1.0)
    assert five["all"]["distance_error_cm_median"] == pytest.approx(5.0)
    assert cloud["all"]["orientation_error_deg_median"] == pytest.approx(0.5)
    assert cloud["by_size"]["small"]["n"] == 1 and cloud["by_size"]["big"]["n"] == 2
    assert cloud["by_size"]["small"]["area_rel_error_median_signed"] == pytest.approx(0.10)
    assert cloud["by_range"]["near"]["n"] == 2 and cloud["by_range"]["far"]["n"] == 1
    assert five["by_size"]["medium"]["area_rel_error_median_signed"] == pytest.approx(-0.2)


def test_uncut_figures_leave_out_the_rocks_flagged_as_cut():
    """A rock cut by the border or the edge of the right camera's view has a lower-bound size: `uncut` is over
    the others, `all` over every row."""
    rows = [row(100, 80, 100, 110), row(200, 80, 200, 180), row(300, 80, 300, 60)]
    rows[2]["cut"] = True
    cloud = sizing_study(rows)["methods"]["cloud"]
    assert cloud["all"]["n"] == 3 and cloud["uncut"]["n"] == 2
    assert cloud["uncut"]["area_abs_rel_error_p90"] == pytest.approx(0.1)
    assert cloud["all"]["area_abs_rel_error_p90"] > 0.6  # the cut rock's -80 % is in `all`
    assert sizing_study(rows[:2])["methods"]["cloud"]["uncut"] == sizing_study(rows[:2])["methods"]["cloud"]["all"]


def test_study_skips_missing_values_and_handles_no_rows():
    rows = [row(100, 80, float("nan"), 110), row(200, 80, 180, 220)]
    study = sizing_study(rows)
    five = study["methods"]["five_point"]["all"]
    assert five["area_abs_rel_error_median"] == pytest.approx(0.1)
    # the median is over the one row with a five-point size, and the counts say so
    assert five["n"] == 2 and five["n_area"] == 1 and five["n_distance"] == 2
    assert study["methods"]["cloud"]["all"]["n_area"] == 2
    empty = sizing_study([])
    assert empty["n_rocks"] == 0 and empty["methods"]["cloud"]["all"]["area_abs_rel_error_median"] is None


def test_orientation_errors_wrap_around():
    np.testing.assert_allclose(wrap_deg([190.0, -190.0, 30.0]), [-170.0, 170.0, 30.0])
    rows = [row(100, 80, 100, 100, five_orientation=-179.0)]
    rows[0]["truth_orientation_deg"] = 179.0
    assert sizing_study(rows)["methods"]["five_point"]["all"]["orientation_error_deg_median"] == pytest.approx(2.0)


def test_match_by_labels_is_one_to_one_by_overlap():
    labels = np.zeros((10, 10), dtype=np.uint16)
    labels[0:5, 0:5] = 1
    labels[5:10, 5:10] = 2
    a = np.zeros_like(labels, dtype=bool)
    a[0:5, 0:6] = True  # mostly rock 1
    b = np.zeros_like(a)
    b[1:4, 1:4] = True  # also rock 1, smaller overlap: loses
    c = np.zeros_like(a)
    c[5:10, 0:4] = True  # ground only
    d = np.zeros_like(a)
    d[6:9, 6:9] = True
    assert match_by_labels([a, b, c, d], labels) == {0: 1, 3: 2}


def test_match_by_centroid_is_one_to_one_within_a_radius():
    truth = np.array([[0, 1, 0], [0.5, 1, 0], [3, 3, 0]], dtype=float)
    measured = np.array([[0.02, 1, 0], [0.48, 1.01, 0], [1, 1, 0]], dtype=float)
    assert match_by_centroid(measured, truth, max_distance_m=0.1) == {0: 0, 1: 1}
    assert match_by_centroid(np.zeros((0, 3)), truth) == {}


def test_match_by_centroid_pairs_beyond_the_radius_do_not_steer_the_assignment():
    truth = np.array([[0.0, 1.0, -0.6], [0.5, 1.0, -0.6]])
    measured = np.array([[-0.09, 1.0, -0.6], [0.01, 1.0, -0.6]])  # 9 cm and 1 cm from truth 0
    # the assignment that minimises the sum of raw distances pairs the 9 cm one (9 + 49 < 1 + 59 cm)
    assert match_by_centroid(measured, truth, max_distance_m=0.1) == {1: 0}


def test_recall_over_rocks_both_cameras_see_leaves_out_what_only_the_left_camera_sees():
    """Rock 1 is found; rock 2 (not found) lies where only the left camera sees: `recall` counts it, the stereo
    recall does not; a target on rock 1 is a true detection either way."""
    from types import SimpleNamespace

    from pipeline.measurement import evaluate_scene

    labels = np.zeros((40, 80), dtype=np.uint16)
    labels[5:30, 40:70] = 1  # 750 px, seen by both cameras
    labels[5:30, 2:22] = 2  # 500 px, in the left image's first columns
    seen_by_right = np.ones(labels.shape, dtype=bool)
    seen_by_right[:, :25] = False
    truth = [SimpleNamespace(id=k, footprint_area_m2=0.01, centroid_arm_m=[0.0, 1.0, -0.5]) for k in (1, 2)]
    target = SimpleNamespace(mask=labels == 1, id=1, size_five_point_cm2=90.0, distance_five_point_cm=112.0,
                             orientation_five_point_deg=0.0, size_cloud_cm2=95.0, distance_cm=111.0,
                             orientation_deg=0.0, pixel_count=750, touches_border=False)
    result = evaluate_scene([target], labels, truth, min_visible_px=400, seen_by_right=seen_by_right)
    assert result["recall"] == 0.5 and result["recall_stereo"] == 1.0
    assert result["outside_right"] == [2] and result["precision"] == 1.0
    without = evaluate_scene([target], labels, truth, min_visible_px=400)
    assert without["recall_stereo"] == without["recall"] == 0.5


def test_a_rock_found_by_the_left_camera_alone_is_a_detection_but_not_a_sized_row():
    """The same scene: rock 2 found outside the right camera's view (pipeline.segmentation.left_only) counts for recall and
    precision, not for `recall_ranged` nor the sizing rows; a left-only blob on the ground is a false detection."""
    from types import SimpleNamespace

    from pipeline.measurement import evaluate_scene

    labels = np.zeros((40, 80), dtype=np.uint16)
    labels[5:30, 40:70] = 1
    labels[5:30, 2:22] = 2
    truth = [SimpleNamespace(id=k, footprint_area_m2=0.01, centroid_arm_m=[0.0, 1.0, -0.5]) for k in (1, 2)]
    target = SimpleNamespace(mask=labels == 1, id=1, size_five_point_cm2=90.0, distance_five_point_cm=112.0,
                             orientation_five_point_deg=0.0, size_cloud_cm2=95.0, distance_cm=111.0,
                             orientation_deg=0.0, pixel_count=750, touches_border=False)
    on_rock = SimpleNamespace(id=1, mask=labels == 2)
    ground = np.zeros(labels.shape, dtype=bool)
    ground[32:38, 2:12] = True
    on_ground = SimpleNamespace(id=2, mask=ground)
    result = evaluate_scene([target], labels, truth, min_visible_px=400, left_only=[on_rock, on_ground])
    assert result["recall"] == 1.0 and result["recall_ranged"] == 0.5
    assert result["precision"] == 2 / 3 and result["false_left_only"] == [2] and result["false_targets"] == []
    assert [row["visible_pixels"] for row in result["rows"]] == [750]  # only the ranged target is sized
    # a second detection of a rock that is already a target is a false one (matched one-to-one)
    twice = evaluate_scene([target], labels, truth, min_visible_px=400,
                           left_only=[SimpleNamespace(id=1, mask=labels == 1)])
    assert twice["precision"] == 0.5 and twice["false_left_only"] == [1]


def test_target_row_gives_each_methods_centroid_error():
    from types import SimpleNamespace

    from pipeline.measurement import target_row

    truth = SimpleNamespace(id=4, footprint_area_m2=0.01, centroid_arm_m=[0.1, 1.0, -0.5])
    target = SimpleNamespace(id=1, size_five_point_cm2=90.0, distance_five_point_cm=112.0,
                             orientation_five_point_deg=0.0, size_cloud_cm2=95.0, distance_cm=111.0,
                             orientation_deg=0.0, pixel_count=750, touches_border=False,
                             centroid_arm_m=np.array([0.1, 1.03, -0.46]), centroid_five_point_arm_m=None)
    row = target_row(target, truth)
    assert row["cloud_centroid_error_cm"] == pytest.approx(5.0)
    assert np.isnan(row["five_point_centroid_error_cm"])
