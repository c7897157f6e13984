"""Rock segmentation: from a Reconstruction to one RockSegment (mask + points) per rock.

Stage 2 of the flow (reconstruction -> **segmentation** -> measurement -> TIndex -> reports). `segment_rocks`
follows one recipe, each step in its own module and each choice a keyword:

1. working frame: the arm frame (+Z up), or the left-camera frame ('up' = camera -y) without an [arm];
2. what is never rock: pixels without a 3-D point, pixels whose match lies outside the right image, terrain
   beyond `max_range_m` or where the depth noise is too coarse to tell rock from ground;
3. the ground (`ground.py`): a RANSAC plane, then a polynomial plus a grid of local medians;
4. above-ground cores (`cores.py`), connected only where the depth does not jump; slabs too low for a core,
   by the step at their edge (`slabs.py`);
5. touching rocks (`touching.py`): split where a region falls apart at a higher level;
6. the rock base and outline (`growth.py`): growth into the low rim, a merge of pieces parted only by the depth
   noise (`touching.py`), GrabCut edge snapping, the notch cut (`notches.py`), the main 3-D cluster;
7. what is dropped: tiny clusters (judged on the footprint the target will report, `footprint.py`), low wide
   swells (judged before the split of step 5 too), regions whose disparity is mostly filled, not measured,
   regions at the edge of a drop or with the ground on too few of their sides (`support.py`);
8. flags: a rock cut by the image border or by the band the right camera does not see is `touches_border`;
9. ids 1..n in raster order of each mask's first pixel;
10. rocks only the left camera sees (`left_only.py`), by colour, never ranged.

`remeasure_rocks` takes the rocks' points again, masks kept, from a reconstruction whose disparity was refined
under them (`silhouette.py`). Every keyword is described in `segment_rocks`' docstring; why each step and
threshold is what it is, with the figures: docs/notes/segmentation.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.reconstruction.cloud import match_inside_right
from pipeline.reconstruction.types import Reconstruction
from pipeline.segmentation.cores import components, jump_cuts
from pipeline.segmentation.footprint import cloud_size, pixel_size_at, seen_through_test
from pipeline.segmentation.ground import GroundModel, fit_ground
from pipeline.segmentation.growth import REFINE_RING, grow_by_piece, rock_pixels, snap_to_image_edges
from pipeline.segmentation.left_only import LeftOnlyRock, find_left_only_rocks
from pipeline.segmentation.notches import cut_at_notches
from pipeline.segmentation.pixels import hardware_pixels, from_nearest
from pipeline.segmentation.slabs import slab_cores
from pipeline.segmentation.support import BELOW, SUPPORT, UNKNOWN, support_share
from pipeline.segmentation.touching import merge_within_noise, split_by_height


@dataclass
class RockSegment:
    """One rock: its mask in the left image, its points and colours, and whether it is cut (size a lower bound)."""

    id: int
    mask: np.ndarray
    """(H, W) bool in Reconstruction.left."""
    points_arm: np.ndarray
    """(N, 3) float64, arm frame (camera frame when the dataset has no [arm])."""
    colors: np.ndarray
    """(N, 3) float 0..1, the left image's colours of those points."""
    touches_border: bool
    """The rock is cut: its mask touches the image border or the band the right camera does not see."""
    pixel_count: int = 0
    height_m: float = 0.0
    """Highest point above the local ground."""
    bbox: tuple[int, int, int, int] | None = None
    """(row0, row1, col0, col1): the mask lies in mask[row0:row1, col0:col1]."""
    measured: np.ndarray | None = None
    """(N,) bool: the point's disparity was measured, not filled (Reconstruction.measured); None: all were."""
    cut_by_stereo_view: bool = False
    """The mask reaches the band of the left image whose matches would lie outside the right image."""


@dataclass
class Segmentation:
    """What `segment_rocks` found: the ground model, the rocks (ids 1..n), and notes on what was dropped or cut."""

    ground: GroundModel
    rocks: list[RockSegment]
    notes: list[str] = field(default_factory=list)
    frame: str = "arm"
    """'arm' or 'camera': the frame of the ground model and of every RockSegment.points_arm."""
    heights: np.ndarray | None = None
    """(H, W) float32 height above the local ground of every pixel used (NaN elsewhere), for figures."""
    left_only: list[LeftOnlyRock] = field(default_factory=list)
    """Rocks in the band the right camera does not see, found by colour (`pipeline.segmentation.left_only`):
    not ranged."""


MAX_RANGE_X_REACH = 2.0
"""`segment_rocks`' default range limit, in arm reaches: rocks farther than this are not looked for."""


def _measurable_pixels(rec: Reconstruction, points: np.ndarray, ignore_outside_right: bool,
                       hardware: np.ndarray | None):
    """(depth, valid, unseen), each (H, W): the left camera's depth; the pixels with a finite point in front of
    the camera, less the unseen ones and the rover's own `hardware` ((H, W) bool or None: `hardware_pixels`);
    and `unseen`, the pixels whose match would lie outside the right image (the band the right camera does not
    see; none unless `ignore_outside_right`)."""
    depth = rec.points_camera[..., 2].astype(np.float64)
    valid = np.isfinite(points).all(axis=2) & (depth > 0)
    if hardware is not None:
        valid &= ~hardware
    unseen = np.zeros(valid.shape, dtype=bool)
    if ignore_outside_right and rec.right is not None and rec.disparity is not None \
            and rec.disparity.shape == valid.shape:
        # A left pixel whose match would fall left of the right image's first column cannot have been
        # measured (only padded or extrapolated): not evidence of anything.
        unseen = valid & ~match_inside_right(rec.disparity)
        valid &= ~unseen
    return depth, valid, unseen


def remeasure_rocks(rec: Reconstruction, segmentation: Segmentation, *, ignore_outside_right: bool = True,
                    main_cluster_only: bool = True) -> Segmentation:
    """The same rocks with the same masks, their points taken again from `rec`: a reconstruction of the same
    scene whose disparity was refined under the masks (`pipeline.segmentation.silhouette`). Each rock keeps its
    mask, id and flags; its points (in `segmentation.frame`), colours, measured flags and height, and the
    heights map under its mask, are new; a rock left with under 3 points keeps what it had. The main 3-D
    cluster is taken again (a re-matched pixel can land apart from the rock like any other). The keywords are
    those of `segment_rocks`. Returns a new Segmentation; `segmentation` is not changed."""
    if segmentation.frame == "arm":
        points_all = rec.points_arm().astype(np.float64)
    else:
        points_all = rec.points_camera.astype(np.float64)
    depth, valid, _ = _measurable_pixels(rec, points_all, ignore_outside_right, hardware_pixels(rec))
    heights = None if segmentation.heights is None else segmentation.heights.copy()
    rocks = []
    for rock in segmentation.rocks:
        r0, r1, c0, c1 = rock.bbox if rock.bbox is not None else (0, depth.shape[0], 0, depth.shape[1])
        window = (slice(r0, r1), slice(c0, c1))
        inside = rock_pixels(rock.mask[window], points_all[window], valid[window], depth[window],
                              rec.intrinsics.fx, main_cluster_only)
        rock_points = points_all[window][inside]
        if len(rock_points) < 3:  # nothing left to measure: keep what the rock had
            rocks.append(rock)
            continue
        rock_heights = segmentation.ground.height(rock_points)
        if heights is not None:
            heights[window][inside] = rock_heights
        rocks.append(replace(
            rock, points_arm=rock_points, colors=rec.left[window][inside].astype(np.float64) / 255.0,
            measured=rec.measured[window][inside] if rec.measured is not None else None,
            height_m=float(np.nanmax(rock_heights)) if np.isfinite(rock_heights).any() else 0.0))
    return replace(segmentation, rocks=rocks, heights=heights)


def _footprint_sizer(rec: Reconstruction, ground: GroundModel, camera_frame: bool):
    """A function (points (N, 3), measured (N,) or None, depths (M,) m of the mask's pixels) -> the longer side
    (m) of the footprint rectangle that `pipeline.measurement.targets` will report for that rock:
    `footprint.cloud_size` with the same arguments, the hidden back completed where there is an arm frame."""
    camera = None if camera_frame else rec.T_arm_from_camera[:3, 3]
    seen_through = None if camera_frame else seen_through_test(rec.points_camera, rec.T_arm_from_camera,
                                                                rec.intrinsics)

    def length_m(points: np.ndarray, measured, depths: np.ndarray) -> float:
        return cloud_size(points, ground, camera_arm_m=camera, pixel_size_m=pixel_size_at(depths, rec.intrinsics.fx),
                          seen_through=seen_through, measured=measured).length_m

    return length_m


def _judge_beyond(rows: np.ndarray, columns: np.ndarray, unjudged: np.ndarray, below: np.ndarray,
                  level: np.ndarray, points: np.ndarray, sigma_z: np.ndarray, ground: GroundModel,
                  drop_m: float) -> None:
    """Judge, once, the pixels (rows, columns) still `unjudged` (past the range limit or too coarse; all (H, W)
    maps, set in place): `below` where the point (H, W, 3) lies over drop_m + 3 sigma_z under `ground` (a drop),
    `level` where it lies within that margin of it (the ground's own level)."""
    todo = unjudged[rows, columns]
    if not todo.any():
        return
    rows, columns = rows[todo], columns[todo]
    margin = drop_m + 3 * sigma_z[rows, columns]
    with np.errstate(invalid="ignore"):
        height = ground.height(points[rows, columns])
    below[rows, columns] = height < -margin
    level[rows, columns] = np.abs(height) <= margin
    unjudged[rows, columns] = False


def segment_rocks(
    rec: Reconstruction,
    *,
    height_threshold_m: float = 0.015,
    low_threshold_m: float = 0.004,
    disparity_noise_px: float = 0.25,
    max_height_threshold_m: float = 0.10,
    max_range_m: float | None = None,
    ransac_threshold_m: float = 0.02,
    ground_degree: int = 2,
    ground_cell_m: float = 0.15,
    jump_m: float = 0.03,
    jump_relative: float = 0.03,
    prominence_m: float = 0.02,
    noise_merge_sigmas: float = 3.0,
    min_pixels: int = 40,
    min_size_m: float = 0.05,
    small_rock_pixels: int = 400,
    min_height_ratio: float = 0.12,
    min_measured_fraction: float = 0.5,
    ledge_drop_m: float = 0.05,
    max_ledge_fraction: float = 0.25,
    min_support_share: float = 0.6,
    grow_px: int = 25,
    find_slabs: bool = True,
    ignore_outside_right: bool = True,
    refine_with_image: bool = True,
    split_at_notches: bool = True,
    main_cluster_only: bool = True,
    look_outside_right_view: bool = True,
    seed: int = 0,
) -> Segmentation:
    """Find the ground and every rock standing on it (the recipe: the module docstring). rec: one scene's
    Reconstruction (left image, disparity, a 3-D point per pixel; the arm frame when it has an [arm]). Heights
    are above the local ground (m); each height and jump threshold grows with the pixel's depth noise
    sigma_z = z^2 sigma_d / (f B), sigma_d = `disparity_noise_px` (0: exact disparity, no noise terms, no merge).

    Keywords (metres unless said). A core stands higher than max(`height_threshold_m`, 3 sigma_z) (half of it is the
    ground fit's final trim); a base grows up to `grow_px` px into pixels higher than max(`low_threshold_m`, 1.5
    sigma_z), and GrabCut never adds pixels that low. Ignored: pixels where 3 sigma_z exceeds
    `max_height_threshold_m`, points farther than `max_range_m` horizontally from the arm origin (the camera without
    [arm]; None: 2 x the reach, or no limit), and with `ignore_outside_right` (False for an exact disparity) pixels
    whose match lies outside the right image. Ground: a RANSAC plane of inlier distance `ransac_threshold_m`, a
    polynomial of `ground_degree` over it (0: the plane alone) and a grid of local median heights of `ground_cell_m`
    cells (coarsened beyond `ground.MAX_GROUND_CELLS`; 0: no grid). 4-neighbours whose depths differ by over
    max(`jump_m`, `jump_relative` z, 4 sigma_z) are not connected. The height sweep splits where a region falls
    apart into parts `prominence_m` above the level; touching rocks merge where the lower stands under
    `noise_merge_sigmas` x sigma_z above their highest pass (0: never). `min_pixels`: the smallest mask and part of
    a split or notch cut; `min_size_m`: the smallest rock, the longer side of its target's footprint (0: off),
    unless its main 3-D cluster holds `small_rock_pixels` px or more; `min_height_ratio`: lower than this x its
    extent is a terrain swell; `min_measured_fraction`: with fewer measured (not filled) disparities, an occlusion
    fill; `ledge_drop_m`, `max_ledge_fraction`: over this share of its 7 px ring this far below the ground
    (measured; past the range limit or too coarse, filled too, 3 sigma_z lower), a ledge; `min_support_share`: with
    the ground on fewer of its sides (`support.py`; 0: off), not on the support. `find_slabs`: also take slabs too
    low for a core, by their edge (`slabs.py`). `refine_with_image`: snap masks to colour edges (GrabCut);
    `split_at_notches`: cut at a pinch between two convex parts; `main_cluster_only`: a rock's points are its mask's
    largest DBSCAN cluster; `look_outside_right_view`: look for rocks only the left camera sees (`left_only.py`).
    `seed`: the ground's sample, RANSAC, colour models.

    Returns a Segmentation (ground, rocks with ids 1..n in raster order of their first pixel, notes, heights map,
    left-only rocks); no rocks (a note says why) under 100 usable points or a plane over 30 deg from +Z.
    """
    notes: list[str] = []
    camera_frame = rec.T_arm_from_camera is None
    if camera_frame:
        points = rec.points_camera.astype(np.float64)
        up = np.array([0.0, -1.0, 0.0])
        notes.append("no [arm]: the ground and the rocks are in the left-camera frame ('up' = camera -y)")
    else:
        points = rec.points_arm().astype(np.float64)
        up = np.array([0.0, 0.0, 1.0])
    h, w = points.shape[:2]
    hardware = hardware_pixels(rec)  # decoded once: the pixels, the cut flags and the left-only search use it
    depth, valid, unseen = _measurable_pixels(rec, points, ignore_outside_right, hardware)
    if unseen.any():
        notes.append(f"{int(unseen.sum())} pixels whose match would lie outside the right image ignored")
    if hardware is not None and hardware.any():
        notes.append(f"{int(hardware.sum())} pixels of the rover's own hardware ([camera] self_mask) ignored")
    if rec.baseline_m and rec.intrinsics.fx > 0:
        sigma_z = np.where(valid, depth, 0.0) ** 2 * disparity_noise_px / (rec.intrinsics.fx * rec.baseline_m)
    else:
        sigma_z = np.zeros_like(depth)
    coarse = valid & (3 * sigma_z > max_height_threshold_m)
    if max_range_m is None and not camera_frame and rec.dataset.arm is not None:
        max_range_m = MAX_RANGE_X_REACH * rec.dataset.arm.reach_m
    far = np.zeros_like(valid)
    if max_range_m is not None:
        # the arm's range is horizontal (as its reach is); without an arm, the distance from the camera
        range_m = np.linalg.norm(points, axis=2) if camera_frame else np.hypot(points[..., 0], points[..., 1])
        with np.errstate(invalid="ignore"):
            far = valid & (range_m > max_range_m)
    used = valid & ~coarse & ~far
    if coarse.any() or far.any():
        notes.append(f"{int((coarse | far).sum())} pixels of distant terrain ignored (beyond the range limit or "
                     "where the depth is too coarse to tell rock from ground)")
    if used.sum() < 100:
        notes.append("fewer than 100 usable 3-D points: no ground and no rocks found")
        return Segmentation(ground=GroundModel.plane(up, 0.0), rocks=[], notes=notes,
                            frame="camera" if camera_frame else "arm")

    # Without an arm frame 'up' is only the camera's -y: a camera pitched down by more than 30 deg sees the ground
    # tilted that much, so there the dominant plane is the ground whatever its tilt.
    ground_z = None if camera_frame or rec.dataset.arm is None else rec.dataset.arm.ground_z_m
    ground = fit_ground(points[used], up, ransac_threshold_m, ground_degree, 0.5 * height_threshold_m,
                         ground_cell_m, seed, notes, max_tilt_deg=90.0 if camera_frame else 30.0, ground_z=ground_z,
                         note_pose=not camera_frame)   # the camera's pose ([arm]) checked against the ground
    if ground.tilted and not camera_frame:
        notes.append("no ground in view: no rocks segmented")
        return Segmentation(ground=ground, rocks=[], notes=notes, frame="arm")
    heights = np.full((h, w), np.nan)
    heights[used] = ground.height(points[used])
    threshold = np.maximum(height_threshold_m, 3 * sigma_z)
    low = np.maximum(low_threshold_m, 1.5 * sigma_z)
    with np.errstate(invalid="ignore"):
        strong = used & (heights > threshold)
        weak = used & (heights > low)
        # measured only: the fill of an occlusion beside a tall rock takes the far ground's depth
        below = used & (heights < -ledge_drop_m) & (rec.measured if rec.measured is not None else True)
    # Past the range limit or too coarse, a point far under the support is the floor beyond its edge, measured
    # or filled: the ground behind a rock on the support stands at its level, and the model is held level
    # past the fitted box (GroundModel.bounds_ab); 3 sigma_z more, as these pixels are the noisiest. Judged
    # only where the ledge rule's rings or the support test's rays look (`_judge_beyond`): a horizon's far terrain
    # is most of a view.
    unjudged = valid & (coarse | far)
    level_beyond = np.zeros_like(unjudged)

    cut_right, cut_down = jump_cuts(depth, sigma_z, jump_m, jump_relative)

    import cv2
    from scipy.ndimage import binary_fill_holes, find_objects

    count, cores = components(strong, cut_right, cut_down)
    split_regions: list[range] = []  # the labels of the rocks each split region was cut into
    labels = np.zeros((h, w), dtype=np.int32)
    next_label = 1
    dropped_swells = 0
    for k, core_box in enumerate(find_objects(cores, max_label=count), start=1):
        if core_box is None:
            continue
        (y0, y1), (x0, x1) = (core_box[0].start, core_box[0].stop), (core_box[1].start, core_box[1].stop)
        crop = cores[core_box] == k
        # A low, wide region is a terrain swell as a whole: judge it before any split can cut it into pieces
        # that each look rock-shaped.
        region_points = points[core_box][crop]
        region_extent = np.ptp(ground.in_plane(region_points), axis=0).max()
        if region_extent >= min_size_m and np.nanmax(heights[core_box][crop]) < min_height_ratio * region_extent \
                and crop.sum() >= min_pixels:
            dropped_swells += 1
            continue
        pieces = split_by_height(crop, np.nan_to_num(heights[y0:y1, x0:x1], nan=-1.0),
                                  cut_right[y0:y1, x0:x1 - 1], cut_down[y0:y1 - 1, x0:x1],
                                  float(height_threshold_m), min_pixels, prominence_m)
        if len(pieces) > 1:
            split_regions.append(range(next_label, next_label + len(pieces)))
        for piece in pieces:
            view = labels[y0:y1, x0:x1]
            view[piece] = next_label
            next_label += 1
    slab_labels = []
    if find_slabs:
        for slab in slab_cores(labels, used, heights, sigma_z, cut_right, cut_down,
                                min_core_pixels=min_pixels, measured=rec.measured):
            labels[slab] = next_label
            slab_labels.append(next_label)
            next_label += 1
    labels = grow_by_piece(labels, weak, cut_right, cut_down, grow_px)
    if noise_merge_sigmas > 0:
        roots = merge_within_noise(labels, heights, sigma_z, cut_right, cut_down, noise_merge_sigmas)
        labels = roots[labels]
    else:
        roots = np.arange(next_label)
    slabs = {int(roots[k]) for k in slab_labels}   # a rock a slab merged into keeps its exemption
    for region in split_regions:  # counted after the merge, which may have joined some pieces again
        rocks_made = len({int(roots[k]) for k in region})
        if rocks_made > 1:
            notes.append(f"touching rocks: one above-ground region split into {rocks_made} rocks by height")

    rocks: list[RockSegment] = []
    footprint = None  # built on first use (the free-space test reads the whole depth map once)
    dropped_small = dropped_unmeasured = dropped_ledges = dropped_unsupported = notch_splits = 0
    unknown = unseen | hardware if hardware is not None else unseen

    def classify(rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """`support.support_share`'s codes of image pixels: ground level or a drop, as the ledge rule reads them."""
        _judge_beyond(rows, columns, unjudged, below, level_beyond, points, sigma_z, ground, ledge_drop_m)
        codes = np.zeros(len(rows), dtype=np.int64)
        codes[unknown[rows, columns]] = UNKNOWN
        with np.errstate(invalid="ignore"):
            on_ground = used[rows, columns] & (np.abs(heights[rows, columns]) <= low[rows, columns])
        codes[on_ground | level_beyond[rows, columns]] = SUPPORT
        codes[below[rows, columns]] = BELOW
        return codes

    def face_px(rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """The most pixels a vertical face spans there from ground level (+ low) down to a drop (- ledge_drop_m)."""
        span = (low[rows, columns] + ledge_drop_m) * rec.intrinsics.fx / np.maximum(depth[rows, columns], 1e-3)
        return np.ceil(np.nan_to_num(span, nan=0.0)).astype(np.int64)

    first_pixel = []
    # Pixels without an estimate belong to no region, so the hole filling and GrabCut of two neighbouring rocks
    # could both take one: the first rock (in label order) keeps it.
    claimed = np.zeros((h, w), dtype=bool)
    # Each rock is worked on in a window around it (its box plus GrabCut's band), never on the whole image.
    margin = REFINE_RING + 2
    for k, box in enumerate(find_objects(labels), start=1):
        if box is None:
            continue
        wy0, wy1 = max(0, box[0].start - margin), min(h, box[0].stop + margin)
        wx0, wx1 = max(0, box[1].start - margin), min(w, box[1].stop + margin)
        window = (slice(wy0, wy1), slice(wx0, wx1))
        inner = (slice(box[0].start - wy0, box[0].stop - wy0), slice(box[1].start - wx0, box[1].stop - wx0))
        local_labels = labels[window]
        own = local_labels == k
        mask = np.zeros(own.shape, dtype=bool)
        mask[inner] = binary_fill_holes(own[inner]) & ((local_labels[inner] == 0) | own[inner])
        mask &= ~claimed[window]
        if refine_with_image:
            # GrabCut may move the edge onto pixels with no 3-D estimate, never onto pixels measured as ground
            # (no higher than the low threshold, like the rock base of step 6): a colour edge inside the ground
            # (a rock-coloured patch beside the rock) is not the rock's outline. Without this rule GrabCut
            # widened footprints, and even a 1-2 px allowance for the lowest rim cost footprint accuracy: see
            # docs/notes/segmentation.md.
            on_ground = used[window] & ~weak[window]
            mask = snap_to_image_edges(mask, rec.left[window],
                                      ((local_labels == 0) | own) & ~on_ground & ~claimed[window], ring=REFINE_RING)
        pieces = cut_at_notches(mask, min_pixels) if split_at_notches else [mask]
        if len(pieces) > 1:
            # the region before GrabCut (for the stereo-view test below) goes to the nearer piece
            index = np.zeros(mask.shape, dtype=np.int32)
            for n, piece in enumerate(pieces, start=1):
                index[piece] = n
            nearest = from_nearest(index, index == 0)
        kept_pieces = 0
        for n, piece in enumerate(pieces, start=1):
            region = (own | mask) if len(pieces) == 1 else (own | mask) & (nearest == n)
            pixel_count = int(piece.sum())
            if pixel_count < min_pixels:  # too small whatever its 3-D cluster: skip the clustering
                dropped_small += 1
                continue
            inside = rock_pixels(piece, points[window], valid[window], depth[window], rec.intrinsics.fx,
                                  main_cluster_only)
            rock_points = points[window][inside]
            if len(rock_points) < 3:
                dropped_small += 1
                continue
            rock_measured = rec.measured[window][inside] if rec.measured is not None else None
            if rock_measured is not None and rock_measured.mean() < min_measured_fraction:
                dropped_unmeasured += 1
                continue
            todo_rows, todo_columns = np.nonzero(unjudged[window])
            _judge_beyond(todo_rows + wy0, todo_columns + wx0, unjudged, below, level_beyond, points, sigma_z, ground,
                          ledge_drop_m)
            if below[window].any():
                ring = cv2.dilate(region.astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool) & ~region
                measured_ring = int((ring & valid[window]).sum())   # the ring's pixels with a point
                if measured_ring and (ring & below[window]).sum() > max_ledge_fraction * measured_ring:
                    dropped_ledges += 1
                    continue
            if min_support_share > 0:
                share = support_share(piece, (wy0, wx0), (h, w), classify, face_px)
                if share is not None and share < min_support_share:
                    dropped_unsupported += 1
                    continue
            extent = np.ptp(ground.in_plane(rock_points), axis=0).max()
            if min_size_m > 0 and len(rock_points) < small_rock_pixels:
                if footprint is None:
                    footprint = _footprint_sizer(rec, ground, camera_frame)
                if footprint(rock_points, rock_measured, depth[window][piece]) < min_size_m:
                    dropped_small += 1
                    continue
            rock_heights = heights[window][inside]
            rock_height = float(np.nanmax(rock_heights)) if np.isfinite(rock_heights).any() else 0.0
            if rock_height < min_height_ratio * extent and k not in slabs:
                dropped_swells += 1
                continue
            touches = bool((wy0 == 0 and piece[0].any()) or (wy1 == h and piece[-1].any())
                           or (wx0 == 0 and piece[:, 0].any()) or (wx1 == w and piece[:, -1].any()))
            # Judged on the region before GrabCut, which may stop the edge a few pixels short of the band: the region
            # grew up to the last pixel with an estimate, so it is cut where it borders the band (1 px).
            beside = cv2.dilate(region.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
            cut_by_view = bool((beside & unseen[window]).any())
            # the rover's hardware in front of a rock hides part of it, as the image border does
            touches = touches or bool(hardware is not None and (beside & hardware[window]).any())
            rows, cols = np.flatnonzero(piece.any(axis=1)), np.flatnonzero(piece.any(axis=0))  # after GrabCut
            full = np.zeros((h, w), dtype=bool)
            full[window] = piece
            rocks.append(RockSegment(
                id=0, mask=full, points_arm=rock_points,
                colors=rec.left[window][inside].astype(np.float64) / 255.0,
                touches_border=touches or cut_by_view, cut_by_stereo_view=cut_by_view, pixel_count=pixel_count,
                height_m=rock_height,
                bbox=(wy0 + int(rows[0]), wy0 + int(rows[-1]) + 1, wx0 + int(cols[0]), wx0 + int(cols[-1]) + 1),
                measured=rock_measured,
            ))
            first_pixel.append((wy0 + int(rows[0])) * w + wx0 + int(np.argmax(piece[rows[0]])))
            claimed[window] |= piece
            kept_pieces += 1
        if len(pieces) > 1 and kept_pieces > 1:
            notch_splits += 1
    if notch_splits:
        notes.append(f"touching rocks: {notch_splits} rock mask(s) cut in two where the outline pinches (two notches "
                     "facing each other, two convex parts)")
    if dropped_small:
        notes.append(f"{dropped_small} tiny above-ground clusters dropped (< {min_pixels} px, or < "
                     f"{100 * min_size_m:.0f} cm across with < {small_rock_pixels} px)")
    if dropped_unmeasured:
        notes.append(f"{dropped_unmeasured} above-ground region(s) dropped: less than "
                     f"{100 * min_measured_fraction:.0f} % of their disparities measured (a hole filled from "
                     "its neighbours, such as an occlusion beside a rock, not a rock)")
    if dropped_unsupported:
        notes.append(f"{dropped_unsupported} above-ground region(s) dropped: the ground found on fewer than "
                     f"{100 * min_support_share:.0f} % of their sides (a tray's rim, a ledge's edge), not rocks on it")
    if dropped_ledges:
        notes.append(f"{dropped_ledges} above-ground region(s) dropped: at the edge of a drop of over "
                     f"{100 * ledge_drop_m:.0f} cm below the ground (a tray's rim, a ledge), not rocks on it")
    order = np.argsort(first_pixel, kind="stable")
    rocks = [rocks[i] for i in order]
    for new_id, rock in enumerate(rocks, start=1):
        rock.id = new_id
    if dropped_swells:
        notes.append(f"{dropped_swells} low, wide above-ground regions taken as terrain swells, not rocks "
                     f"(height < {min_height_ratio:g} x extent)")
    if not rocks:
        notes.append("no rocks found above the ground")
    border = sum(r.touches_border for r in rocks)
    if border:
        by_view = sum(r.cut_by_stereo_view for r in rocks)
        where = "the image border" if not by_view else (
            "the edge of the right camera's view" if by_view == border else
            "the image border or the edge of the right camera's view")
        notes.append(f"{border} rock(s) cut by {where}: their size is a lower bound")
    left_only = []
    if look_outside_right_view and ignore_outside_right:
        left_only = find_left_only_rocks(rec, ground, [r.mask for r in rocks], heights, camera_frame=camera_frame,
                                         low_threshold_m=low_threshold_m, min_pixels=min_pixels,
                                         min_size_m=min_size_m, max_range_m=max_range_m, seed=seed, notes=notes,
                                         hardware=hardware)
    return Segmentation(ground=ground, rocks=rocks, notes=notes, frame="camera" if camera_frame else "arm",
                        heights=heights.astype(np.float32), left_only=left_only)
