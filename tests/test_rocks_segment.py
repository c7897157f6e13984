"""Segmentation on analytic scenes (tests/test_rocks_synthetic.py): ground, rocks, and the awkward cases."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.segmentation import GroundModel, segment_rocks
from test_rocks_synthetic import Ellipsoid, Scene, Shadow, build, three_rocks


def iou(a, b):
    return (a & b).sum() / max(1, (a | b).sum())


def best_label(mask, labels):
    counts = np.bincount(labels[mask], minlength=labels.max() + 1)
    counts[0] = 0
    return int(np.argmax(counts))


@pytest.fixture(scope="module")
def three():
    rec, truth, labels = build(three_rocks(shadows=[Shadow((0.3, 1.35), 0.1), Shadow((-0.2, 0.75), 0.06)]))
    return rec, truth, labels, segment_rocks(rec, disparity_noise_px=0)


def test_finds_each_rock_once_with_its_mask(three):
    rec, _, labels, seg = three
    assert len(seg.rocks) == 3
    found = sorted(best_label(r.mask, labels) for r in seg.rocks)
    assert found == [1, 2, 3]
    for rock in seg.rocks:
        k = best_label(rock.mask, labels)
        # 0.8: the lowest rim of these sunk domes (under the 4 mm low threshold) is ground by height, and
        # GrabCut may not add measured ground (measured: 0.83, 0.85, 0.92 at 320 x 240)
        assert iou(rock.mask, labels == k) > 0.8
        with_depth = np.isfinite(rec.points_camera[rock.mask]).all(axis=1).sum()
        assert 0.98 * with_depth <= len(rock.points_arm) <= with_depth  # the main 3-D cluster of the mask
        assert rock.colors.shape == rock.points_arm.shape and 0 <= rock.colors.min() <= rock.colors.max() <= 1
        assert not rock.touches_border


def test_ids_are_in_raster_order_of_the_first_mask_pixel(three):
    *_, seg = three
    firsts = [int(np.argmax(r.mask.ravel())) for r in seg.rocks]
    assert [r.id for r in seg.rocks] == [1, 2, 3] and firsts == sorted(firsts)


def test_the_ground_model_fits_the_flat_ground(three):
    rec, _, labels, seg = three
    ground_points = rec.points_arm()[(labels == 0) & np.isfinite(rec.points_camera).all(axis=2)]
    assert np.abs(seg.ground.height(ground_points)).max() < 0.005
    assert seg.ground.normal @ [0, 0, 1] > 0.999


def test_the_ground_note_checks_the_camera_pose_against_the_ground(three):
    """The result's note gives the ground's tilt from the arm frame's up and its height: 0.0 deg at -0.6 m for
    the true pose; the same pair with its camera pose turned 3 deg about the arm's x axis reads 3.0 deg."""
    import dataclasses

    rec, *_, seg = three
    assert "ground: the largest plane in view, tilted 0.0 deg from the arm frame's up, at z = -0.600 m" in seg.notes
    turn = np.eye(4)
    c, s = np.cos(np.radians(3.0)), np.sin(np.radians(3.0))
    turn[1:3, 1:3] = [[c, -s], [s, c]]
    turned = segment_rocks(dataclasses.replace(rec, T_arm_from_camera=turn @ rec.T_arm_from_camera),
                           disparity_noise_px=0)
    notes = [note for note in turned.notes if note.startswith("ground:")]
    assert notes == ["ground: the largest plane in view, tilted 3.0 deg from the arm frame's up, at z = -0.600 m"]


def test_a_shadow_is_ground_not_a_rock(three):
    """Shadows painted on the ground are dark but flat: no rock mask may cover them."""
    rec, _, labels, seg = three
    gray = rec.left[..., 0]
    dark_ground = (labels == 0) & (gray < 60) & np.isfinite(rec.points_camera).all(axis=2)
    assert dark_ground.sum() > 200  # the shadows really are in view
    for rock in seg.rocks:
        assert (rock.mask & dark_ground).sum() == 0


def test_tiny_rocks_are_dropped_with_a_note():
    scene = three_rocks()
    scene.rocks.append(Ellipsoid((-0.1, 0.62), (0.018, 0.018, 0.05)))  # 3.6 cm across: below 5 cm
    rec, _, labels = build(scene)
    seg = segment_rocks(rec, disparity_noise_px=0)
    assert (labels == 4).sum() > 40  # big enough in pixels; dropped for its physical size
    assert len(seg.rocks) == 3 and all(best_label(r.mask, labels) != 4 for r in seg.rocks)
    assert any("tiny" in note for note in seg.notes)


def test_the_size_floor_is_judged_on_the_footprint_the_target_reports():
    """A rock long along the view shows less than 5 cm of itself (its back is hidden) but is 6.7 cm long: the floor
    is judged on the footprint with the hidden back completed, as `pipeline.measurement.targets` reports it."""
    from pipeline.measurement import measure_targets

    scene = three_rocks()
    scene.rocks.append(Ellipsoid((-0.1, 0.62), (0.018, 0.035, 0.04)))  # 3.6 cm across, 7 cm along the view
    rec, truth, labels = build(scene)
    seg = segment_rocks(rec, disparity_noise_px=0)
    long_one = [r for r in seg.rocks if best_label(r.mask, labels) == 4]
    assert len(long_one) == 1 and len(seg.rocks) == 4
    visible_extent = np.ptp(seg.ground.in_plane(long_one[0].points_arm), axis=0).max()
    assert visible_extent < 0.05 < truth[3]["length_m"]  # what is seen of it alone is under the floor
    reported = {t.id: t for t in measure_targets(rec, seg)}[long_one[0].id]
    assert 5.0 <= reported.length_cm <= 100 * truth[3]["length_m"]


def test_a_rock_under_the_size_floor_is_kept_when_seen_with_many_pixels():
    """A 3.4 cm pebble 2.5 cm high, close to the camera: under the 5 cm floor, but its cluster holds over
    `small_rock_pixels` (400) pixels, so it is a rock; the same pebble is dropped when the pixel waiver is higher
    than its cluster, and the note then says why."""
    scene = three_rocks(width=960, height=720, focal_px=900.0)
    scene.rocks.append(Ellipsoid((0.15, 0.45), (0.018, 0.018, 0.035)))
    rec, truth, labels = build(scene)
    assert truth[3]["length_m"] < 0.05 and (labels == 4).sum() > 400
    kept = segment_rocks(rec, disparity_noise_px=0)
    pebble = [r for r in kept.rocks if best_label(r.mask, labels) == 4]
    assert len(kept.rocks) == 4 and len(pebble) == 1 and len(pebble[0].points_arm) >= 400
    dropped = segment_rocks(rec, disparity_noise_px=0, small_rock_pixels=len(pebble[0].points_arm) + 1)
    assert sorted(best_label(r.mask, labels) for r in dropped.rocks) == [1, 2, 3]
    assert any("tiny above-ground clusters dropped" in note and "cm across with <" in note for note in dropped.notes)


def test_a_raised_region_without_measured_disparities_is_dropped_with_a_note():
    """A region whose disparities were all filled (an occlusion beside a rock takes the rock's depth) has no
    stereo evidence of standing above the ground; rocks that were measured stay."""
    rec, _, labels = build(three_rocks())
    rec.measured = labels != 2  # rock 2's pixels: only the WLS fill, no left-right consistent match
    seg = segment_rocks(rec, disparity_noise_px=0)
    assert sorted(best_label(r.mask, labels) for r in seg.rocks) == [1, 3]
    assert all(r.measured is not None and r.measured.mean() > 0.9 for r in seg.rocks)
    assert any("disparities measured" in note for note in seg.notes)


def test_a_rock_cut_by_the_border_is_kept_and_flagged():
    scene = Scene(rocks=[Ellipsoid((0.9, 1.2), (0.15, 0.1, 0.08))])
    rec, _, labels = build(scene)
    assert (labels[:, -1] == 1).any()  # the scene really cuts it
    seg = segment_rocks(rec, disparity_noise_px=0)
    assert len(seg.rocks) == 1 and seg.rocks[0].touches_border
    assert any("border" in note for note in seg.notes)


def test_a_rock_reaching_into_the_band_the_right_camera_cannot_see_is_flagged_cut():
    """Left-image pixels whose match would lie left of the right image are not measured; a rock reaching into
    that band (here about its 22 px disparity wide) is measured only in part, so it is cut as at the border."""
    inside, cut = (build(Scene(rocks=[Ellipsoid((x, 1.0), (0.1, 0.08, 0.07))]))[0] for x in (-0.6, -0.7))
    rock = segment_rocks(inside, disparity_noise_px=0).rocks
    assert len(rock) == 1 and not rock[0].touches_border and not rock[0].cut_by_stereo_view
    seg = segment_rocks(cut, disparity_noise_px=0)
    assert len(seg.rocks) == 1 and seg.rocks[0].touches_border and seg.rocks[0].cut_by_stereo_view
    assert any("right camera's view" in note for note in seg.notes)
    from pipeline.measurement import measure_targets

    (target,) = measure_targets(cut, seg)
    assert target.touches_border and any("right camera's view" in note for note in target.notes)
    # With an exact disparity those pixels are kept (ignore_outside_right=False): nothing is cut.
    assert not segment_rocks(cut, disparity_noise_px=0, ignore_outside_right=False).rocks[0].touches_border


def test_touching_rocks_side_by_side_are_split():
    scene = Scene(rocks=[Ellipsoid((-0.11, 1.1), (0.12, 0.09, 0.09), sink=0.1),
                         Ellipsoid((0.11, 1.1), (0.12, 0.09, 0.09), sink=0.1)])
    rec, _, labels = build(scene)
    seg = segment_rocks(rec, disparity_noise_px=0)
    assert len(seg.rocks) == 2
    assert sorted(best_label(r.mask, labels) for r in seg.rocks) == [1, 2]
    for rock in seg.rocks:
        assert iou(rock.mask, labels == best_label(rock.mask, labels)) > 0.8


def test_a_rock_in_front_of_another_is_cut_along_the_depth_jump():
    scene = Scene(rocks=[Ellipsoid((0.0, 0.95), (0.10, 0.08, 0.12), sink=0.0),
                         Ellipsoid((0.02, 1.17), (0.16, 0.10, 0.10), sink=0.0)])
    rec, _, labels = build(scene)
    seg = segment_rocks(rec, disparity_noise_px=0)
    assert sorted(best_label(r.mask, labels) for r in seg.rocks) == [1, 2]


def test_distant_terrain_and_sky_are_ignored():
    # a rock 5 m away (beyond 2 x the 2.3 m reach) and sky above the horizon: no rocks, a note
    scene = Scene(rocks=[Ellipsoid((0.0, 5.0), (0.3, 0.3, 0.3))], pitch_deg=12)
    rec, _, labels = build(scene)
    assert (labels == 1).sum() > 40 and np.isnan(rec.points_camera).any()
    seg = segment_rocks(rec, disparity_noise_px=0)
    assert seg.rocks == []
    assert any("distant terrain" in note for note in seg.notes)


def test_undulating_terrain_gives_no_false_rocks():
    scene = three_rocks(undulation_m=0.03)
    rec, _, labels = build(scene)
    seg = segment_rocks(rec, disparity_noise_px=0)
    assert sorted(best_label(r.mask, labels) for r in seg.rocks) == [1, 2, 3]
    ground = rec.points_arm()[(labels == 0) & np.isfinite(rec.points_camera).all(axis=2)]
    residual = seg.ground.height(ground)
    plane_only = GroundModel.plane(seg.ground.normal, seg.ground.offset).height(ground)
    assert np.percentile(np.abs(residual), 95) < 0.5 * np.percentile(np.abs(plane_only), 95)


def test_noisy_disparity_still_finds_the_rocks():
    rec, _, labels = build(three_rocks(), disparity_noise_px=0.1, seed=3)
    seg = segment_rocks(rec, disparity_noise_px=0.1)
    assert sorted(best_label(r.mask, labels) for r in seg.rocks) == [1, 2, 3]


def test_no_rocks_and_no_points_give_valid_output_with_notes():
    rec, _, _ = build(Scene(rocks=[]))
    seg = segment_rocks(rec, disparity_noise_px=0)
    assert seg.rocks == [] and any("no rocks" in note for note in seg.notes)
    rec.points_camera[:] = np.nan
    seg = segment_rocks(rec)
    assert seg.rocks == [] and any("no ground" in note for note in seg.notes)


def test_ground_model_height_is_distance_along_the_normal():
    model = GroundModel.plane([0, 0, 2.0], 1.0)  # z = -0.5
    np.testing.assert_allclose(model.height(np.array([[3.0, -1.0, 0.25], [0, 0, -0.5]])), [0.75, 0.0])
    np.testing.assert_allclose(model.local_normal([0, 0, 0]), [0, 0, 1])


def test_pixels_whose_match_falls_outside_the_right_image_are_ignored():
    scene = Scene(rocks=[Ellipsoid((-0.9, 1.2), (0.15, 0.1, 0.08))])  # cut by the left border
    rec, _, labels = build(scene)
    seg = segment_rocks(rec, disparity_noise_px=0)
    u = np.arange(rec.left.shape[1])[None, :]
    unseen = u - rec.disparity < 0
    assert unseen.any() and all(not (r.mask & unseen).any() for r in seg.rocks)
    assert any("outside the right image" in note for note in seg.notes)
    kept = segment_rocks(rec, disparity_noise_px=0, ignore_outside_right=False)
    assert len(kept.rocks) == 1 and kept.rocks[0].touches_border


def test_each_rock_bbox_holds_its_whole_mask(three):
    *_, seg = three
    for rock in seg.rocks:
        r0, r1, c0, c1 = rock.bbox
        assert rock.mask[r0:r1, c0:c1].sum() == rock.mask.sum()
        assert rock.mask[r0].any() and rock.mask[r1 - 1].any() and rock.mask[:, c0].any() and rock.mask[:, c1 - 1].any()


@pytest.mark.parametrize("seed", range(6))
def test_growing_piece_by_piece_equals_growing_over_the_whole_image(seed):
    """The per-piece growth (each connected piece in its own bounding box) is an exact shortcut."""
    from pipeline.segmentation.growth import grow, grow_by_piece

    rng = np.random.default_rng(seed)
    h, w = 40, 50
    allowed = rng.random((h, w)) < 0.6
    labels = np.where(allowed & (rng.random((h, w)) < 0.03), rng.integers(1, 5, (h, w)), 0).astype(np.int32)
    cut_right = rng.random((h, w - 1)) < 0.1
    cut_down = rng.random((h - 1, w)) < 0.1
    for iterations in (1, 3, 25):
        expected = grow(labels, allowed, cut_right, cut_down, iterations)
        assert np.array_equal(grow_by_piece(labels, allowed, cut_right, cut_down, iterations), expected)
    assert (expected > 0).sum() > (labels > 0).sum()  # the case is not trivial: something grew


def test_ground_fit_restores_open3d_threads():
    """RANSAC runs on one thread (determinism); the caller's Open3D thread setting is left as it was."""
    import open3d as o3d

    before = o3d.utility.get_max_threads()
    rec, *_ = build(three_rocks())
    segment_rocks(rec, disparity_noise_px=0)
    assert o3d.utility.get_max_threads() == before


def test_max_range_is_the_horizontal_distance_from_the_arm_origin():
    """The rock is 1.25 m from the arm origin horizontally but 1.8 m from the camera on its mast."""
    rec, truth, _ = build(Scene(rocks=[Ellipsoid((0.05, 1.25), (0.14, 0.09, 0.08))]))
    centre = truth[0]["centroid_arm_m"]
    assert np.linalg.norm(centre - rec.T_arm_from_camera[:3, 3]) > 1.7 > 1.6 > np.hypot(centre[0], centre[1])
    assert len(segment_rocks(rec, disparity_noise_px=0, max_range_m=1.6).rocks) == 1
    assert segment_rocks(rec, disparity_noise_px=0, max_range_m=1.0).rocks == []


def test_without_an_arm_a_pitched_camera_still_gets_the_local_ground_model():
    """In the camera frame 'up' is the camera's -y, and this camera looks down by more than 30 deg: the dominant
    plane is still the ground, refined for the undulating terrain, and every rock is found."""
    import dataclasses

    rec, _, labels = build(three_rocks(undulation_m=0.03))
    no_arm = dataclasses.replace(rec, T_arm_from_camera=None, dataset=dataclasses.replace(rec.dataset, arm=None))
    seg = segment_rocks(no_arm, disparity_noise_px=0)
    assert seg.frame == "camera"
    assert np.degrees(np.arccos(seg.ground.normal @ [0, -1, 0])) > 30  # the pitch this test is about
    assert not seg.ground.tilted and seg.ground.degree == 2 and seg.ground.grid is not None
    assert sorted(best_label(r.mask, labels) for r in seg.rocks) == [1, 2, 3]
    assert not any("not the ground" in note for note in seg.notes)


def test_grabcut_leaves_a_mask_that_fills_its_whole_crop_alone():
    from pipeline.segmentation.growth import snap_to_image_edges

    image = np.random.default_rng(0).integers(0, 255, (30, 30, 3), dtype=np.uint8)
    mask = np.ones((30, 30), dtype=bool)
    assert np.array_equal(snap_to_image_edges(mask, image, np.ones_like(mask)), mask)


def test_the_ground_grid_stays_bounded_when_the_points_reach_the_horizon():
    """Without an arm there is no range limit, and exact disparity keeps points kilometres away: the 15 cm
    grid is coarsened to MAX_GROUND_CELLS instead of growing to billions of cells."""
    import dataclasses

    from pipeline.segmentation.ground import MAX_GROUND_CELLS

    rec, _, _ = build(three_rocks(pitch_deg=20, width=160, height=120, focal_px=150.0))
    rec = dataclasses.replace(rec, T_arm_from_camera=None, dataset=dataclasses.replace(rec.dataset, arm=None))
    assert np.nanmax(rec.points_camera[..., 2]) > 1000  # the far points this test is about
    seg = segment_rocks(rec, disparity_noise_px=0)
    assert seg.ground.grid is not None and seg.ground.grid.size <= (np.sqrt(MAX_GROUND_CELLS) + 2) ** 2


def test_no_pixel_belongs_to_two_rocks():
    """A pile of five rocks found by fuzzing (the numbers as drawn): GrabCut of two neighbouring rocks both took
    the same pixels without an estimate (3 px shared); the first rock keeps them now."""
    scene = Scene(rocks=[
        Ellipsoid((-0.0742703529082589, 1.136040738764659), (0.12160119788524223, 0.09594965941798118,
                  0.1025589143813847), yaw_deg=-147.68276308239285, sink=0.4955166036987442,
                  albedo=0.5948496255120794),
        Ellipsoid((-0.20993882055350113, 0.993954276408919), (0.09763708410315111, 0.0700195675579385,
                  0.09695138846530686), yaw_deg=-111.75235434228385, sink=0.5170769957799924,
                  albedo=0.7509793497655473),
        Ellipsoid((-0.18888820701017428, 1.0255059143567142), (0.07054937394734048, 0.040984859213094554,
                  0.04372451492844549), yaw_deg=-148.98441707772486, sink=0.4385459018179425,
                  albedo=0.9990994451031824),
        Ellipsoid((0.12259578302014898, 1.0941093057198639), (0.13417876680399843, 0.11648191979850922,
                  0.05558093743774734), yaw_deg=-95.9957441023295, sink=0.5522177077101157,
                  albedo=0.666961692408981),
        Ellipsoid((-0.10674971969055869, 1.1476788750689209), (0.11197760231358153, 0.09715705019009269,
                  0.05790301019402764), yaw_deg=2.0362554774821717, sink=0.3101317650921296,
                  albedo=0.8034369234626151)],
        focal_px=297.3672253187955, pitch_deg=25.651834106219)
    rec, _, _ = build(scene, disparity_noise_px=0.1, seed=55)
    seg = segment_rocks(rec, disparity_noise_px=0.1)
    assert len(seg.rocks) >= 2
    assert np.sum([r.mask for r in seg.rocks], axis=0).max() == 1


def test_touching_rocks_merge_only_where_they_come_apart_within_the_depth_noise():
    """Two labelled pieces side by side, their tops 2.0 and 1.6 cm high, 3 sigma_z = 0.9 cm everywhere."""
    from pipeline.segmentation.touching import merge_within_noise

    labels = np.zeros((5, 8), dtype=np.int32)
    labels[:, :4], labels[:, 4:] = 1, 2
    heights = np.full((5, 8), 0.010)
    heights[2, 1], heights[2, 6] = 0.020, 0.016
    sigma_z = np.full((5, 8), 0.003)
    no_cut_right, no_cut_down = np.zeros((5, 7), dtype=bool), np.zeros((4, 8), dtype=bool)

    heights[:, 3:5] = 0.015  # the pass: the lower piece stands 0.1 cm above it, within the noise
    merged = merge_within_noise(labels, heights, sigma_z, no_cut_right, no_cut_down, 3.0)[labels]
    assert np.array_equal(merged, np.ones_like(labels))
    # a depth jump all along their common edge: they never touch, whatever the heights
    jump = no_cut_right.copy()
    jump[:, 3] = True
    assert np.array_equal(merge_within_noise(labels, heights, sigma_z, jump, no_cut_down, 3.0), [0, 1, 2])
    # no depth noise (exact disparity): nothing can have come apart by noise
    assert np.array_equal(merge_within_noise(labels, heights, 0 * sigma_z, no_cut_right, no_cut_down, 3.0),
                          [0, 1, 2])

    heights[:, 3:5] = 0.005  # a low pass: the lower piece stands 1.1 cm above it, more than 3 sigma_z
    assert np.array_equal(merge_within_noise(labels, heights, sigma_z, no_cut_right, no_cut_down, 3.0), [0, 1, 2])


def test_three_pieces_in_a_row_merge_into_the_lowest_label():
    from pipeline.segmentation.touching import merge_within_noise

    labels = np.repeat(np.repeat(np.array([[1, 2, 3]], dtype=np.int32), 3, axis=1), 3, axis=0)
    heights = np.full(labels.shape, 0.016)
    sigma_z = np.full(labels.shape, 0.003)
    roots = merge_within_noise(labels, heights, sigma_z, np.zeros((3, 8), bool), np.zeros((2, 9), bool), 3.0)
    assert np.array_equal(roots, [0, 1, 1, 1])


def test_a_low_rock_in_depth_noise_is_one_target():
    """A rock whose top (1.7-2.0 cm) is barely over the 1.5 cm core threshold, seen through 0.25 px of disparity
    noise: its core breaks into islands, which come apart by less than the noise and are merged back into one.
    Measured over these 12 draws: exactly one target in 11 with the merge (the twelfth also keeps a 43 px
    fragment), in 4 without it (`noise_merge_sigmas=0`: none, or two or three pieces)."""
    one, extra = 0, 0
    for top_semi_axis in (0.024, 0.026, 0.028):
        for seed in range(4):
            scene = Scene(rocks=[Ellipsoid((0.0, 1.0), (0.07, 0.05, top_semi_axis), yaw_deg=10)],
                          width=640, height=480, focal_px=600.0)
            rec, _, labels = build(scene, disparity_noise_px=0.25, seed=seed)
            rocks = segment_rocks(rec).rocks
            on_the_rock = [r for r in rocks if (r.mask & (labels == 1)).sum() > 0.5 * r.mask.sum()]
            one += len(on_the_rock) == 1
            extra += len(rocks) - min(len(on_the_rock), 1)
    assert one >= 11 and extra <= 1


def test_a_split_that_the_noise_merge_undoes_is_not_reported():
    """Two touching domes 8.4 cm high, whose saddle lies more than the sweep's 2 cm under their tops, are split
    by the height sweep. With 0.4 px of disparity noise assumed, 3 sigma_z is more than that depth: the merge joins
    them again, and then no note may say that the region was split by height. (Their outline still pinches where
    they meet, and the cut at its notches then makes them two rocks again, with its own note.)"""
    scene = Scene(rocks=[Ellipsoid((-0.055, 1.0), (0.08, 0.08, 0.12)), Ellipsoid((0.055, 1.0), (0.08, 0.08, 0.12))],
                  width=640, height=480, focal_px=600.0)
    rec, _, labels = build(scene)
    split = segment_rocks(rec, disparity_noise_px=0.4, noise_merge_sigmas=0, split_at_notches=False)
    assert len(split.rocks) == 2 and any("split into 2 rocks" in note for note in split.notes)
    merged = segment_rocks(rec, disparity_noise_px=0.4, split_at_notches=False)
    assert len(merged.rocks) == 1 and not any("touching rocks" in note for note in merged.notes)
    cut = segment_rocks(rec, disparity_noise_px=0.4)
    assert sorted(best_label(r.mask, labels) for r in cut.rocks) == [1, 2]
    assert [note for note in cut.notes if "touching rocks" in note] == [
        "touching rocks: 1 rock mask(s) cut in two where the outline pinches (two notches facing each other, two "
        "convex parts)"]


def test_remeasuring_keeps_the_masks_and_takes_the_points_from_the_new_disparity():
    import dataclasses

    from pipeline.reconstruction import points_from_disparity
    from pipeline.segmentation import remeasure_rocks

    rec, _, _ = build(three_rocks())
    seg = segment_rocks(rec, disparity_noise_px=0)
    disparity = rec.disparity.copy()
    rock = seg.rocks[1]
    rows, cols = np.nonzero(rock.mask)
    top = rows == rows.min()
    disparity[rows[top], cols[top]] += 0.5  # a refined top row: nearer, still on the rock
    stray = (rows[len(rows) // 2], cols[len(rows) // 2])
    disparity[stray] *= 3  # a pixel whose new point lies far in front of the rock
    moved = dataclasses.replace(rec, disparity=disparity, points_camera=points_from_disparity(
        disparity, rec.intrinsics, rec.baseline_m))
    again = remeasure_rocks(moved, seg)
    assert [r.id for r in again.rocks] == [r.id for r in seg.rocks]
    assert all((a.mask == b.mask).all() for a, b in zip(again.rocks, seg.rocks))
    new = again.rocks[1].points_arm
    expected = moved.points_arm()[rows[top], cols[top]]
    assert all(np.isclose(new, p, atol=1e-6).all(axis=1).any() for p in expected)  # the moved top row is in
    assert not np.isclose(new, moved.points_arm()[stray], atol=1e-6).all(axis=1).any()  # the stray one is not
    assert len(new) == len(seg.rocks[1].points_arm) - 1
    for a, b in ((again.rocks[0], seg.rocks[0]), (again.rocks[2], seg.rocks[2])):  # the others did not move
        assert np.allclose(a.points_arm, b.points_arm)


def _disc(shape, centre, radius):
    rows, cols = np.mgrid[:shape[0], :shape[1]]
    return (rows - centre[0]) ** 2 + (cols - centre[1]) ** 2 <= radius**2


def test_a_mask_pinched_by_two_notches_is_cut_into_its_two_convex_parts():
    from pipeline.segmentation.notches import cut_at_notches

    big, small = _disc((80, 100), (40, 35), 24), _disc((80, 100), (46, 70), 14)
    pieces = cut_at_notches(big | small, min_pixels=40)
    assert len(pieces) == 2
    assert not (pieces[0] & pieces[1]).any() and np.array_equal(pieces[0] | pieces[1], big | small)
    small_piece = min(pieces, key=lambda p: p.sum())
    assert iou(small_piece, small & ~big) > 0.8 and (small_piece & big).sum() < 0.1 * small_piece.sum()


def test_convex_bitten_ragged_or_tiny_masks_are_not_cut():
    from pipeline.segmentation.notches import cut_at_notches

    shape = (80, 100)
    rows, cols = np.mgrid[:shape[0], :shape[1]]
    ellipse = ((rows - 40) / 22.0) ** 2 + ((cols - 50) / 35.0) ** 2 <= 1
    bitten = ellipse & ~_disc(shape, (18, 50), 10)  # one notch: nothing faces it
    cross = (np.abs(rows - 40) < 8) & (np.abs(cols - 50) < 30) | (np.abs(cols - 50) < 8) & (np.abs(rows - 40) < 30)
    # the pinched pair of the test above with ragged (non-convex) outlines: torn fragments, not two rocks
    teeth = (cols // 3) % 2 == 0
    ragged = (_disc(shape, (40, 35), 24) & ~(teeth & (rows < 24))) | _disc(shape, (46, 70), 14) & ~(teeth & (rows > 52))
    tiny = _disc(shape, (40, 50), 3) | _disc(shape, (40, 56), 3)  # under 2 x min_pixels: no two rocks fit
    assert tiny.sum() < 80
    for mask in (ellipse, bitten, cross, ragged, tiny):
        (piece,) = cut_at_notches(mask, min_pixels=40)
        assert piece is mask


def test_a_small_rock_leaning_on_a_big_one_is_cut_off_at_the_notches_of_their_outline():
    """The small rock leans on the big one's flank: the saddle between them lies less than the 2 cm prominence
    under its top, so the height sweep keeps them as one region; their outline in the image pinches where they
    meet (as rover-stereo-b rocks 2 and 3 of the shipped rendered scenes). The cut is the straight chord between
    the notches, where the rocks' true parting line curves: measured, the small rock's piece holds 77 % of its
    pixels and nothing else, the big one's piece 3 % of small-rock pixels."""
    scene = Scene(rocks=[Ellipsoid((0.0, 1.12), (0.13, 0.11, 0.10), yaw_deg=10, sink=0.3),
                         Ellipsoid((0.09, 1.02), (0.05, 0.045, 0.05), sink=0.2)], width=640, height=480, focal_px=600.0)
    for noise in (0.0, 0.1):
        rec, _, labels = build(scene, disparity_noise_px=noise, seed=1)
        whole = segment_rocks(rec, disparity_noise_px=noise, split_at_notches=False)
        assert len(whole.rocks) == 1
        seg = segment_rocks(rec, disparity_noise_px=noise)
        assert sorted(best_label(r.mask, labels) for r in seg.rocks) == [1, 2]
        for rock in seg.rocks:
            k = best_label(rock.mask, labels)
            assert (labels[rock.mask] == k).mean() > 0.9 and (rock.mask & (labels == k)).sum() > 0.7 * (labels == k).sum()
        assert any("cut in two where the outline pinches" in note for note in seg.notes)


def test_a_line_meets_the_ground_where_its_height_is_zero():
    ground = GroundModel.plane([0.0, 0.0, 1.0], 0.6)  # z = -0.6
    s = ground.line_parameter([0.0, 0.0, 0.0], [0.0, 1.0, -0.5])
    assert s == pytest.approx(1.2) and ground.height(np.array([0.0, 1.2, -0.6]))[0] == pytest.approx(0.0)
    assert ground.line_parameter([0.0, 0.0, 0.0], [1.0, 1.0, 0.0]) is None  # level: it never meets the plane


def test_the_rovers_own_hardware_in_the_self_mask_is_never_a_rock(tmp_path):
    """Three rocks; the self mask ([camera] self_mask) covers the middle one as if it were a wheel: it is no
    longer a target, the other two are found as before, and a note counts the masked pixels."""
    import dataclasses

    import cv2

    rec, _, labels = build(three_rocks())
    plain = segment_rocks(rec, disparity_noise_px=0)
    assert sorted(best_label(r.mask, labels) for r in plain.rocks) == [1, 2, 3]
    mask_path = tmp_path / "self_mask.png"
    cv2.imwrite(str(mask_path), (255 * (labels == 2)).astype(np.uint8))
    masked_rec = dataclasses.replace(rec, dataset=dataclasses.replace(rec.dataset, self_mask=mask_path))
    seg = segment_rocks(masked_rec, disparity_noise_px=0)
    assert sorted(best_label(r.mask, labels) for r in seg.rocks) == [1, 3]
    assert not any((r.mask & (labels == 2)).any() for r in seg.rocks)
    assert any("rover's own hardware" in note for note in seg.notes)


def test_a_rock_beside_the_rovers_hardware_is_flagged_cut(tmp_path):
    """The hardware hides part of a rock it stands in front of, as the image border does: the rock's size is a
    lower bound (touches_border)."""
    import dataclasses

    import cv2

    rec, _, labels = build(three_rocks())
    rock = labels == 1
    ys, xs = np.nonzero(rock)
    hardware = np.zeros_like(rock)
    hardware[:, : int(xs.min()) + (int(xs.max()) - int(xs.min())) // 3] = True  # covers the rock's left third
    mask_path = tmp_path / "self_mask.png"
    cv2.imwrite(str(mask_path), (255 * hardware).astype(np.uint8))
    masked_rec = dataclasses.replace(rec, dataset=dataclasses.replace(rec.dataset, self_mask=mask_path))
    seg = segment_rocks(masked_rec, disparity_noise_px=0)
    found = [r for r in seg.rocks if best_label(r.mask, labels) == 1]
    assert len(found) == 1 and found[0].touches_border
    assert not (found[0].mask & hardware).any()


def _moved_to_height(rec, pixels, z):
    """rec with the given ground pixels' points slid along their camera rays to arm-frame height z."""
    import dataclasses

    T = rec.T_arm_from_camera
    centre = T[:3, 3]
    arm = rec.points_arm().astype(np.float64)
    t = (z - centre[2]) / (arm[pixels][:, 2] - centre[2])
    arm[pixels] = centre + t[:, None] * (arm[pixels] - centre)
    camera = (arm - T[:3, 3]) @ T[:3, :3]  # R^T (p - t), row-wise
    points = rec.points_camera.copy()
    points[pixels] = camera[pixels].astype(points.dtype)
    return dataclasses.replace(rec, points_camera=points)


def _rim_scene():
    """The three rocks with a tray's edge at 85 % of the width: (rec, labels, columns (H, W) int, edge column,
    drop (H, W) bool: the ground beyond the edge, rim (H, W) bool: a 12 cm piece of the 6 px strip before it; a
    long low strip would be a terrain swell). Nothing is moved yet."""
    rec, _, labels = build(three_rocks())
    h, w = labels.shape
    columns = np.arange(w)[None, :].repeat(h, axis=0)
    edge = int(0.85 * w)
    ground = labels == 0
    drop = ground & (columns >= edge)
    strip = ground & (columns >= edge - 6) & (columns < edge)
    y = rec.points_arm()[..., 1]
    rim = strip & (np.abs(y - float(np.median(y[strip]))) < 0.06)
    return rec, labels, columns, edge, drop, rim


def test_a_rim_at_the_edge_of_a_drop_is_not_a_rock():
    """A tray's rim: a strip 3 cm above the ground along the edge where the ground drops 40 cm (the floor
    beside the tray). It stands above the ground like a rock, but it borders the drop: not a rock. The three
    rocks, away from the edge, are all still found."""
    from test_rocks_synthetic import GROUND_Z

    rec, labels, _, edge, drop, rim = _rim_scene()
    assert not (labels[:, edge - 20:] > 0).any()  # the rocks are clear of the edge
    rec = _moved_to_height(_moved_to_height(rec, drop, GROUND_Z - 0.4), rim, GROUND_Z + 0.03)
    seg = segment_rocks(rec, disparity_noise_px=0)
    assert sorted(best_label(r.mask, labels) for r in seg.rocks) == [1, 2, 3]
    assert not any((r.mask & rim).any() for r in seg.rocks)
    assert any("edge of a drop" in note for note in seg.notes)
    # the rule off: the support test alone drops the rim too (its rays outward meet the drop, or the wall's
    # face where it crosses the ground's level); both off, the rim is a 'rock'
    alone = segment_rocks(rec, disparity_noise_px=0, max_ledge_fraction=1.0)
    assert not any((r.mask & rim).sum() > 0.5 * r.mask.sum() for r in alone.rocks)
    kept = segment_rocks(rec, disparity_noise_px=0, max_ledge_fraction=1.0, min_support_share=0)
    assert any((r.mask & rim).sum() > 0.5 * r.mask.sum() for r in kept.rocks)


def test_a_rim_whose_drop_lies_past_the_range_limit_is_not_a_rock():
    """The same rim, but the floor beside it lies past the range limit and its disparities are filled, not
    measured (a tray's far edge, a textureless floor): those pixels are not analysed, yet 40 cm under the
    support they still say the support ends there. Where the ground past the limit stands at the support's own
    level, the rim is kept (a raised strip on a support that goes on), and so are the rocks."""
    import dataclasses

    import cv2
    from test_rocks_synthetic import GROUND_Z

    rec, labels, _, _, drop, rim = _rim_scene()
    ring = cv2.dilate(rim.astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool) & ~rim

    def reach(r):
        arm = r.points_arm()
        return np.hypot(arm[..., 0], arm[..., 1])

    dropped = dataclasses.replace(_moved_to_height(_moved_to_height(rec, drop, GROUND_Z - 0.4), rim,
                                                   GROUND_Z + 0.03), measured=~drop)
    r = reach(dropped)
    limit = float(np.nanmax(r[(labels > 0) | rim | (ring & ~drop)])) + 0.02
    assert limit < float(np.nanmin(r[ring & drop]))   # the floor beside the rim lies past the limit
    seg = segment_rocks(dropped, disparity_noise_px=0, max_range_m=limit)
    assert sorted(best_label(m.mask, labels) for m in seg.rocks) == [1, 2, 3]
    assert not any((m.mask & rim).any() for m in seg.rocks)
    assert any("edge of a drop" in note for note in seg.notes)

    level = dataclasses.replace(_moved_to_height(rec, rim, GROUND_Z + 0.03), measured=~drop)
    r = reach(level)
    limit = float(np.nanmax(r[(labels > 0) | rim])) + 0.005
    assert (r[ring] > limit).mean() > 0.25   # a quarter of the rim's ring past the limit, at the ground's level
    kept = segment_rocks(level, disparity_noise_px=0, max_range_m=limit)
    assert any((m.mask & rim).sum() > 0.5 * m.mask.sum() for m in kept.rocks)
    assert {1, 2, 3} <= {best_label(m.mask, labels) for m in kept.rocks}
