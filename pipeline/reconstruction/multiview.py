"""Multi-view reconstruction (kind = "colmap"): camera poses from a COLMAP model or from pycolmap's
structure from motion, then dense points from the same dense stereo as a pair, fused in one frame.

In the flow images -> reconstruction -> segmentation -> measurement -> TIndex -> reports, this is
reconstruction for a set of views; `reconstruct.py` calls it. What was chosen and why, the checks and the
open problems: docs/notes/multiview.md.

- Known poses (`model = "sparse/0"`): read with pycolmap; no SfM.
- No model: pycolmap SIFT extraction, exhaustive matching and incremental mapping on the CPU, seeded and on
  one thread (the same images give the same poses); the metric scale comes from the known distance
  `baseline_m` between the reference and baseline images' centres, else from the reference camera's height
  above the ground (`[arm] ground_z_m`, `height_scale`), which also checks the baseline's when both are given.
- The reference view's depth (what segmentation and measurement read): the reference view is paired with
  each of its REFERENCE_PARTNERS nearest views, each pair rectified with it as the left image and matched
  (measured pixels only), and the depths merged where they agree (fusion.py). The reference pair (the
  Reconstruction's `left`, `right`, baseline and frame) is the widest of those pairs to its right.
- The fused cloud: each view with its nearest neighbours (by camera centre) rectified from the two poses
  (cv2.stereoRectify) and matched by pipeline.reconstruction.stereo; the search range comes from SIFT
  matches of the rectified pair that lie on one row; plus the reference view's fused depth. The dense
  matching is this SGBM on the CPU only; pycolmap's patch_match_stereo (CUDA) is not used. Each such pair's
  depth map also goes on in `view_depths` (types.ViewDepth), for measurement's tests of each rock's hidden back
  against the other views (pipeline/segmentation/hidden_views.py).

Import order matters: importing pycolmap before cv2 has crashed cv2.imwrite of PNGs, so cv2 comes first.
"""
from __future__ import annotations

import cv2  # noqa: F401  must precede pycolmap (see above)

import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pycolmap

from datasets import Dataset, Intrinsics, read_image
from pipeline.reconstruction.cloud import points_from_disparity
from pipeline.errors import PipelineError
from pipeline.reconstruction.types import Reconstruction, ViewDepth
from pipeline.reconstruction.rectify import match_features
from pipeline.reconstruction.fusion import MIN_AGREEING, TOLERANCE, depth_in_reference, fuse_depths
from pipeline.reconstruction.stereo import compute_disparity_detailed, disparity_from_depth


# Fused clouds want few, sure points: SGBM's uniqueness test on, no matches on blank patches (grey std, 0..255).
UNIQUENESS = 10
MIN_TEXTURE = 3.0
# The reference view's depth is fused from its pairs with this many nearest views (docs/notes/multiview.md).
REFERENCE_PARTNERS = 6


@dataclass
class View:
    name: str
    image: np.ndarray
    """uint8 RGB."""
    K: np.ndarray
    R: np.ndarray
    """world -> camera rotation."""
    t: np.ndarray
    """world -> camera translation: p_cam = R p_world + t."""

    @property
    def centre(self) -> np.ndarray:
        return -self.R.T @ self.t


@dataclass
class RectifiedPair:
    left: View
    right: View
    left_image: np.ndarray
    right_image: np.ndarray
    intrinsics: Intrinsics
    baseline: float
    R1: np.ndarray
    """`left` camera frame (as posed, unturned) -> rectified left camera frame."""
    H_left: np.ndarray


def _K_from_colmap(camera, dataset: Dataset) -> np.ndarray:
    if dataset.intrinsics is not None:
        return dataset.intrinsics.K
    K = np.asarray(camera.calibration_matrix(), dtype=np.float64)
    K[0, 2] -= 0.5  # COLMAP's first pixel centre is at 0.5, OpenCV's at 0
    K[1, 2] -= 0.5
    return K


def _views_from_reconstruction(reconstruction, images: dict[str, np.ndarray], dataset: Dataset,
                               scale: float = 1.0) -> list[View]:
    """Posed views, named like the keys of `images` (a model's image names may be paths or bare names)."""
    by_basename = {Path(name).name: name for name in images}
    views = []
    for image in reconstruction.images.values():
        name = image.name if image.name in images else by_basename.get(Path(image.name).name)
        if name is None or not image.has_pose:
            continue
        matrix = np.asarray(image.cam_from_world().matrix(), dtype=np.float64)
        views.append(View(name, images[name], _K_from_colmap(image.camera, dataset),
                          matrix[:, :3], matrix[:, 3] * scale))
    return sorted(views, key=lambda view: view.name)


def _relative_name(path: Path, root: Path) -> str:
    path = Path(path)
    try:
        return path.resolve().relative_to(Path(root).resolve()).as_posix()
    except ValueError:
        return path.name


# SfM settings (docs/notes/multiview.md, 2026-12-18): SIFT on the image as it is (COLMAP's default first
# octave -1 doubles it first) and at most SFM_FEATURES features per view, for speed; a fixed seed and
# SFM_THREADS threads, so that the same images give the same poses.
SFM_FEATURES = 4096
SFM_FIRST_OCTAVE = 0
SFM_THREADS = 1
SFM_SEED = 0


def structure_from_motion(image_dir: Path, names: list[str], dataset: Dataset, workdir: Path,
                          say: Callable[[str], None]):
    """pycolmap SfM on the CPU: SIFT, exhaustive matching, incremental mapping.

    image_dir: the folder of the views; names: their file names in it; workdir: a scratch folder (the
    database and models are written there). With the dataset's intrinsics the camera is PINHOLE and neither
    bundle adjustment nor the absolute-pose solver changes them. Seeded (SFM_SEED) and on SFM_THREADS
    threads: pycolmap's RANSAC draws from per-thread generators, so more threads could give other poses.
    Returns the largest reconstruction (pycolmap.Reconstruction); raises PipelineError if it has < 2 views.
    """
    pycolmap.set_random_seed(SFM_SEED)
    database = workdir / "database.db"
    reader = pycolmap.ImageReaderOptions()
    camera_mode = pycolmap.CameraMode.SINGLE
    if dataset.intrinsics is not None:
        i = dataset.intrinsics
        reader.camera_model = "PINHOLE"
        reader.camera_params = f"{i.fx},{i.fy},{i.cx + 0.5},{i.cy + 0.5}"
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.num_threads = SFM_THREADS
    extraction.use_gpu = False
    extraction.sift.max_num_features = SFM_FEATURES
    extraction.sift.first_octave = SFM_FIRST_OCTAVE
    say(f"{dataset.name}: SIFT features of {len(names)} views")
    pycolmap.extract_features(database, image_dir, image_names=names, camera_mode=camera_mode,
                              reader_options=reader, extraction_options=extraction, device=pycolmap.Device.cpu)
    say(f"{dataset.name}: matching")
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = SFM_THREADS
    matching.use_gpu = False
    pycolmap.match_exhaustive(database, matching_options=matching, device=pycolmap.Device.cpu)
    options = pycolmap.IncrementalPipelineOptions()
    options.num_threads = SFM_THREADS
    options.random_seed = SFM_SEED
    options.mapper.num_threads = SFM_THREADS
    options.mapper.random_seed = SFM_SEED
    if dataset.intrinsics is not None:
        options.ba_refine_focal_length = False
        options.ba_refine_principal_point = False
        options.ba_refine_extra_params = False
        options.mapper.abs_pose_refine_focal_length = False
        options.mapper.abs_pose_refine_extra_params = False
    say(f"{dataset.name}: incremental mapping")
    models = pycolmap.incremental_mapping(database, image_dir, workdir / "sparse", options=options)
    if not models:
        raise PipelineError(f"{dataset.root}: structure from motion registered fewer than two views "
                            f"(of {len(names)}); the images may not overlap or lack texture")
    best = max(models.values(), key=lambda model: (model.num_reg_images(), model.num_points3D()))
    if best.num_reg_images() < 2:
        raise PipelineError(f"{dataset.root}: structure from motion registered {best.num_reg_images()} view(s) "
                            f"of {len(names)}; at least two are needed")
    return best


def metric_scale(views: list[View], reference: str, baseline_image: str | None, baseline_m: float | None) -> float:
    """Factor that makes the SfM model metric: known baseline / model distance between the two centres."""
    by_name = {view.name: view for view in views}
    if baseline_image is None or not baseline_m:
        return 1.0
    if reference not in by_name or baseline_image not in by_name:
        missing = [name for name in (reference, baseline_image) if name not in by_name]
        raise PipelineError(f"structure from motion did not register {', '.join(missing)}, "
                            "so the known baseline cannot give the metric scale")
    distance = float(np.linalg.norm(by_name[reference].centre - by_name[baseline_image].centre))
    if distance <= 0:
        raise PipelineError("the reference and baseline images have the same camera centre")
    return baseline_m / distance


def _sfm_scale(dataset: Dataset, views: list[View], sparse: np.ndarray, reference: str, baseline_name: str | None,
               notes: list[str]) -> tuple[float, str]:
    """The SfM model's metric scale and where it came from: the known baseline when given (checked against
    the camera's height above the ground when [arm] gives ground_z_m: a note with the difference), else that
    height, else 1 (the model's own units, said in a note)."""
    arm = dataset.arm
    by_height = None
    if arm is not None and arm.ground_z_m is not None and arm.T_arm_from_camera is not None:
        ref = next((view for view in views if view.name == reference), None)
        try:
            by_height = height_scale(sparse, ref, arm.T_arm_from_camera, arm.ground_z_m) if ref else None
        except PipelineError as error:
            notes.append(f"scale check skipped: {error}")
    if baseline_name is not None and dataset.baseline_m:
        scale = metric_scale(views, reference, baseline_name, dataset.baseline_m)
        if by_height is not None:
            notes.append(f"scale check: the camera's height above the ground ([arm] ground_z_m) gives "
                         f"{by_height[0]:.4g}, {100 * (by_height[0] / scale - 1):+.2f} % from the baseline's")
        return scale, f"the {dataset.baseline_m} m baseline {reference}-{baseline_name}"
    if by_height is not None:
        return by_height[0], (f"the camera's height above the ground ([arm] ground_z_m = {arm.ground_z_m} m; "
                              f"{by_height[1]} model points in the ground's band)")
    notes.append("no metric scale: give [camera] baseline_image and baseline_m, or [arm] ground_z_m; "
                 "distances and sizes are in the model's own units")
    return 1.0, "nothing (no baseline, no ground height)"


def height_scale(points_world: np.ndarray, reference: View, T_arm_from_camera: np.ndarray, ground_z_m: float,
                 band: float = 0.02) -> tuple[float, int]:
    """Factor that makes the SfM model metric from the reference camera's known height above the ground.

    points_world (N, 3): the model's sparse points (model units); reference: the reference view's pose in
    the model; T_arm_from_camera: 4x4 of the reference camera in the arm frame (+z up) and ground_z_m the
    ground's z there ([arm]), so the camera stands T[2, 3] - ground_z_m above the ground. The ground is
    taken level in the arm frame: along the arm's up (in the model's frame: R^T of the camera's up) the
    points below the camera form their densest band (width `band` x their median drop), whose median drop
    is the camera's height in model units. Returns (scale, the band's points). Raises PipelineError when
    the camera is not above the ground or fewer than 20 points lie below it."""
    T = np.asarray(T_arm_from_camera, dtype=np.float64)
    known = float(T[2, 3] - ground_z_m)
    if known <= 0:
        raise PipelineError(f"[arm] ground_z_m = {ground_z_m} puts the ground {-known:.3f} m above the camera")
    up_world = reference.R.T @ (T[:3, :3].T @ np.array([0.0, 0.0, 1.0]))
    drop = np.sort(-((np.asarray(points_world, dtype=np.float64) - reference.centre) @ up_world))
    drop = drop[drop > 0]
    if len(drop) < 20:
        raise PipelineError(f"only {len(drop)} model points lie below the reference camera: "
                            "the camera's height cannot give the metric scale")
    counts = np.searchsorted(drop, drop + band * float(np.median(drop)), side="right") - np.arange(len(drop))
    start = int(np.argmax(counts))
    return known / float(np.median(drop[start:start + counts[start]])), int(counts[start])


_QUARTER_TURN = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def _turned(view: View) -> tuple[View, np.ndarray]:
    """The view with its image turned 90 degrees clockwise (camera x' = -y, y' = x), and the pixel homography."""
    height = view.image.shape[0]
    K = view.K
    K_turned = np.array([[K[1, 1], 0.0, height - 1.0 - K[1, 2]], [0.0, K[0, 0], K[0, 2]], [0.0, 0.0, 1.0]])
    H = np.array([[0.0, -1.0, height - 1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    image = np.ascontiguousarray(cv2.rotate(view.image, cv2.ROTATE_90_CLOCKWISE))
    return View(view.name, image, K_turned, _QUARTER_TURN @ view.R, _QUARTER_TURN @ view.t), H


def _turned_times(view: View, quarter_turns: int) -> tuple[View, np.ndarray, np.ndarray]:
    """The view turned `quarter_turns` x 90 degrees clockwise; its pixel homography and camera rotation."""
    H, turn = np.eye(3), np.eye(3)
    for _ in range(quarter_turns % 4):
        view, step = _turned(view)
        H, turn = step @ H, _QUARTER_TURN @ turn
    return view, H, turn


def _relative(a: View, b: View) -> tuple[np.ndarray, np.ndarray]:
    R_rel = b.R @ a.R.T
    return R_rel, b.t - R_rel @ a.t


def rectify_pair(a: View, b: View, alpha: float = 0.0, first_is_left: bool = False) -> RectifiedPair:
    """Rectify two posed views. Views one above the other (a turntable ring filmed with the camera on its
    side) are turned a quarter so that their baseline runs along the rows.
    alpha: cv2.stereoRectify's, 0 = only valid pixels (zoomed in), 1 = every source pixel kept.
    first_is_left: keep `a` as the left view, turning both images (by 90, 180 or 270 degrees) until `b`
    lies to its right; otherwise the views are swapped when `b` is the left one."""
    original = {a.name: a, b.name: b}
    if first_is_left:
        for quarter_turns in range(4):
            turned_a, H_turn, turn = _turned_times(a, quarter_turns)
            turned_b, _, _ = _turned_times(b, quarter_turns)
            R_rel, T_rel = _relative(turned_a, turned_b)
            if T_rel[0] < 0 and abs(T_rel[0]) >= abs(T_rel[1]):
                break
        a, b = turned_a, turned_b
    else:
        R_rel, T_rel = _relative(a, b)
        quarter_turns = 1 if abs(T_rel[0]) < abs(T_rel[1]) else 0
        a, H_turn, turn = _turned_times(a, quarter_turns)
        b, _, _ = _turned_times(b, quarter_turns)
        R_rel, T_rel = _relative(a, b)
        if T_rel[0] > 0:  # b's centre is to the left of a's: swap so that the left view comes first
            a, b = b, a
            R_rel, T_rel = _relative(a, b)
    height, width = a.image.shape[:2]
    zero = np.zeros(5)
    R1, R2, P1, P2, _Q, _r1, _r2 = cv2.stereoRectify(a.K, zero, b.K, zero, (width, height), R_rel,
                                                      T_rel.reshape(3, 1), flags=cv2.CALIB_ZERO_DISPARITY,
                                                      alpha=alpha)
    map_a = cv2.initUndistortRectifyMap(a.K, zero, R1, P1, (width, height), cv2.CV_32FC1)
    map_b = cv2.initUndistortRectifyMap(b.K, zero, R2, P2, (width, height), cv2.CV_32FC1)
    left = cv2.remap(a.image, *map_a, cv2.INTER_LINEAR)
    right = cv2.remap(b.image, *map_b, cv2.INTER_LINEAR)
    intrinsics = Intrinsics(float(P1[0, 0]), float(P1[1, 1]), float(P1[0, 2]), float(P1[1, 2]))
    H = P1[:3, :3] @ R1 @ np.linalg.inv(a.K) @ H_turn
    return RectifiedPair(original[a.name], original[b.name], left, right, intrinsics,
                         float(np.linalg.norm(T_rel)), R1 @ turn, H / H[2, 2])


def disparity_range_from_features(pair: RectifiedPair, margin_px: float = 8.0) -> tuple[int, int] | None:
    """(min_disparity, num_disparities) of SIFT matches between the rectified images on one row."""
    # Half resolution is plenty for a range, and much faster (see docs/notes/multiview.md).
    gray = [cv2.pyrDown(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)) for image in (pair.left_image, pair.right_image)]
    pts1, pts2 = match_features(*gray, max_features=3000)
    pts1, pts2 = pts1 * 2.0, pts2 * 2.0
    if len(pts1) < 12:
        return None
    on_row = np.abs(pts1[:, 1] - pts2[:, 1]) < 2.5
    disparities = (pts1[:, 0] - pts2[:, 0])[on_row]
    if len(disparities) < 12:
        return None
    low, high = np.percentile(disparities, [2, 98])  # a stray match must not widen the search
    spread = high - low
    low = int(np.floor(low - 0.15 * spread - margin_px))
    count = int(np.ceil(high + 0.15 * spread + margin_px)) - low
    return low, max(16, int(np.ceil(count / 16.0)) * 16)


def neighbour_pairs(views: list[View]) -> list[tuple[int, int]]:
    """Each view with its nearest neighbour by camera centre, as unique (i, j) pairs."""
    centres = np.array([view.centre for view in views])
    distance = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    np.fill_diagonal(distance, np.inf)
    pairs = set()
    for i in range(len(views)):
        j = int(np.argmin(distance[i]))
        pairs.add((min(i, j), max(i, j)))
    order = np.argsort(distance, axis=1)
    for i in range(len(views)):  # and the second nearest: a ring of views gets both neighbours
        if len(views) > 2:
            j = int(order[i, 1])
            pairs.add((min(i, j), max(i, j)))
    return sorted(pairs)


def _pair_points_world(pair: RectifiedPair, low: int, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A neighbour pair's measured points (N, 3) in the world frame, their colours (N, 3) uint8 and the pair's
    depth map z (H, W) float32 metres in its rectified left frame, NaN where nothing was measured."""
    # Single scale up to 256 levels: a pair's range comes from its matches and is narrow; the coarse
    # half-resolution search would only add blur at the object's silhouette.
    result = compute_disparity_detailed(pair.left_image, pair.right_image, low, count, fill=False,
                                        uniqueness=UNIQUENESS, min_texture=MIN_TEXTURE,
                                        full_resolution_levels=256)
    points = points_from_disparity(result.disparity, pair.intrinsics, pair.baseline)
    valid = np.isfinite(points).all(axis=2)
    # Only pixels with a point: MIN_TEXTURE has already left a blank backdrop (a turntable set's black) unmatched.
    points_rect = points[valid].astype(np.float64)
    colors = pair.left_image[valid]
    return _rect_to_world(pair, points_rect), colors, np.where(valid, points[..., 2], np.nan).astype(np.float32)


def reconstruct_multiview(dataset: Dataset, say: Callable[[str], None]) -> Reconstruction:
    """The Reconstruction of a multi-view set (module docstring); `say` receives progress messages.

    `left`, `right`, `intrinsics` and `baseline_m` are those of the reference pair (the reference view
    rectified with its widest partner); `disparity` (px, NaN where the partners gave no agreeing depth) and
    `points_camera` (metres) are the reference view's fused depth (fusion.py) expressed in that pair, in the
    rectified reference camera's frame; `measured` is True wherever there is a disparity (nothing is
    filled). `cloud_points` is the fused cloud of every pair in that frame; `T_world_from_camera` maps it
    to the model's world frame (metric after SfM scaling). Raises PipelineError when fewer than two views
    are given or posed, or the reference view matches none of its partners.
    """
    if len(dataset.images) < 2:
        raise PipelineError(f"{dataset.toml_path}: [camera] images: a multi-view set needs at least two images, "
                            f"found {len(dataset.images)}")
    paths = {_relative_name(Path(p), dataset.root): Path(p) for p in dataset.images}
    say(f"{dataset.name}: reading {len(paths)} views")
    images = {name: read_image(path) for name, path in paths.items()}
    reference = _relative_name(Path(dataset.reference_image), dataset.root) if dataset.reference_image \
        else sorted(paths)[0]
    baseline_name = _relative_name(Path(dataset.baseline_image), dataset.root) if dataset.baseline_image else None
    notes: list[str] = []
    if dataset.model is not None:
        say(f"{dataset.name}: reading the known poses from {dataset.model}")
        model = pycolmap.Reconstruction(str(dataset.model))
        views = _views_from_reconstruction(model, images, dataset)
        model = Path(dataset.model)
        model = model.relative_to(dataset.root) if model.is_relative_to(dataset.root) else model
        notes.append(f"poses from the model {model.as_posix()} ({len(views)} views)")  # no absolute path
    else:
        image_dirs = {p.parent for p in paths.values()}
        if len(image_dirs) != 1:
            raise PipelineError(f"{dataset.toml_path}: [camera] images must lie in one folder for SfM")
        image_dir = image_dirs.pop()
        with tempfile.TemporaryDirectory(prefix="touchability-sfm-") as workdir:
            model = structure_from_motion(image_dir, sorted(p.name for p in paths.values()), dataset,
                                          Path(workdir), say)
            views = _views_from_reconstruction(model, images, dataset)
            residual = float(model.compute_mean_reprojection_error())
            sparse = np.array([point.xyz for point in model.points3D.values()], dtype=np.float64).reshape(-1, 3)
        scale_notes: list[str] = []
        scale, how = _sfm_scale(dataset, views, sparse, reference, baseline_name, scale_notes)
        views = [View(v.name, v.image, v.K, v.R, v.t * scale) for v in views]
        notes.append(f"poses from pycolmap structure from motion: {len(views)} of {len(paths)} views registered, "
                     f"mean reprojection error {residual:.3f} px, metric scale {scale:.4g} from {how}")
        notes += scale_notes
    if len(views) < 2:
        raise PipelineError(f"{dataset.root}: fewer than two views registered ({len(views)}); cannot reconstruct")
    by_name = {view.name: i for i, view in enumerate(views)}
    if reference not in by_name:
        raise PipelineError(f"{dataset.root}: the reference image {reference} has no pose")

    ref_index = by_name[reference]
    pair, disparity, fused_notes = _reference_disparity(views, ref_index, say)
    notes += fused_notes
    # The fused cloud: every neighbour pair (only valid pixels) and the reference view's fused depth.
    all_points, all_colors, pair_depths = [], [], []
    pairs = neighbour_pairs(views)
    for number, (i, j) in enumerate(pairs):
        other = rectify_pair(views[i], views[j])
        span = disparity_range_from_features(other)
        if span is None:
            notes.append(f"pair {views[i].name}-{views[j].name} skipped: too few matches for a disparity range")
            continue
        say(f"{dataset.name}: dense stereo, pair {number + 1} of {len(pairs)}")
        points_world, colors, depth = _pair_points_world(other, *span)
        pair_depths.append((other, depth))
        all_points.append(points_world)
        all_colors.append(colors)
    points_camera = points_from_disparity(disparity, pair.intrinsics, pair.baseline)
    measured = np.isfinite(disparity)
    all_points.append(_rect_to_world(pair, points_camera[measured].astype(np.float64)))
    all_colors.append(pair.left_image[measured])
    # The fused cloud in the frame of the rectified reference view (p_rect = R1 (R p_world + t)).
    fused = np.concatenate(all_points)
    colors = np.concatenate(all_colors)
    fused_rect = (fused @ pair.left.R.T + pair.left.t) @ pair.R1.T
    fused_rect, colors = _clean_cloud(fused_rect, colors)
    notes.append(f"fused {len(fused_rect)} points from {len(all_points) - 1} rectified view pairs and the "
                 "reference view's fused depth")
    T_world_from_rect = np.eye(4)
    T_world_from_rect[:3, :3] = pair.left.R.T @ pair.R1.T
    T_world_from_rect[:3, 3] = -pair.left.R.T @ pair.left.t
    T_arm = None
    if dataset.arm is not None:
        # T_arm_from_world belongs to the model's world frame; an SfM model has a world frame of its own.
        if dataset.arm.T_arm_from_world is not None and dataset.model is not None:
            T_arm = np.asarray(dataset.arm.T_arm_from_world) @ T_world_from_rect
        else:
            T_rect = np.eye(4)
            T_rect[:3, :3] = pair.R1.T
            T_arm = np.asarray(dataset.arm.T_arm_from_camera) @ T_rect
    return Reconstruction(
        dataset=dataset, left=pair.left_image, right=pair.right_image, intrinsics=pair.intrinsics,
        baseline_m=pair.baseline, doffs=0.0, disparity=disparity, points_camera=points_camera,
        T_arm_from_camera=T_arm, approximate=False, notes=notes, left_from_dataset_H=pair.H_left,
        confidence=measured.astype(np.float32), measured=measured, cloud_points=fused_rect.astype(np.float32),
        cloud_colors=colors, T_world_from_camera=T_world_from_rect,
        view_depths=[_view_depth(other, depth, T_world_from_rect) for other, depth in pair_depths])


def _view_depth(pair: RectifiedPair, depth: np.ndarray, T_world_from_rect: np.ndarray) -> ViewDepth:
    """A neighbour pair's depth map as a ViewDepth: its rectified left camera placed relative to the
    Reconstruction's `left` camera (T_world_from_rect: world <- that camera), for the free-space test."""
    T_pair_from_world = np.eye(4)
    T_pair_from_world[:3, :3] = pair.R1 @ pair.left.R  # p_rect = R1 (R p_world + t)
    T_pair_from_world[:3, 3] = pair.R1 @ pair.left.t
    return ViewDepth(f"{pair.left.name}-{pair.right.name}", pair.intrinsics.K, T_pair_from_world @ T_world_from_rect,
                     depth, pair.baseline)


def _rect_to_world(pair: RectifiedPair, points_rect: np.ndarray) -> np.ndarray:
    """(N, 3) points in a pair's rectified left frame -> the model's world frame."""
    points_cam = points_rect @ pair.R1  # R1^T applied to row vectors
    return (points_cam - pair.left.t) @ pair.left.R


def reference_partners(views: list[View], ref_index: int, count: int = REFERENCE_PARTNERS) -> list[int]:
    """The `count` views nearest the reference view by camera centre, nearest first (indices into views)."""
    centre = views[ref_index].centre
    others = [i for i in range(len(views)) if i != ref_index]
    return sorted(others, key=lambda i: (float(np.linalg.norm(views[i].centre - centre)), views[i].name))[:count]


def _reference_disparity(views: list[View], ref_index: int, say: Callable[[str], None]):
    """The reference view's disparity fused from its pairs with its nearest partners (fusion.py).

    The reference pair (whose `left`, `right`, baseline and frame the Reconstruction carries) is the
    reference view with the farthest of those partners to its right (else the farthest): the widest
    baseline, the one the segmentation's depth-noise model is closest to the stereo rig's for. Each partner pair is rectified with the reference
    view as its left image, keeping every pixel (alpha = 1), matched (measured pixels only), and its depth
    brought into the reference pair's frame. Returns (reference RectifiedPair, float32 (H, W) disparity
    px in it, NaN where fewer than MIN_AGREEING pairs agree; notes)."""
    partners = reference_partners(views, ref_index)
    matched = []  # (partner index, its pair, its points in the pair's rectified left frame)
    for number, j in enumerate(partners):
        partner_pair = rectify_pair(views[ref_index], views[j], alpha=1.0, first_is_left=True)
        span = disparity_range_from_features(partner_pair)
        if span is None:
            continue
        say(f"reference view {views[ref_index].name}: dense stereo with partner {number + 1} of {len(partners)}")
        result = compute_disparity_detailed(partner_pair.left_image, partner_pair.right_image, *span, fill=False,
                                            min_texture=MIN_TEXTURE, full_resolution_levels=256)
        matched.append((j, partner_pair,
                        points_from_disparity(result.disparity, partner_pair.intrinsics, partner_pair.baseline)))
    if not matched:
        raise PipelineError(f"the reference view {views[ref_index].name} could not be matched with any of its "
                            f"partners ({', '.join(views[j].name for j in partners)})")
    # The farthest matched partner to the reference view's right (its images need no turning), else the farthest.
    on_right = [m for m in matched if _relative(views[ref_index], views[m[0]])[1][0] < 0]
    widest, pair, _ = (on_right or matched)[-1]
    height, width = pair.left_image.shape[:2]
    depths = [depth_in_reference(pair.intrinsics.K, pair.R1, other.intrinsics.K, other.R1, points, (width, height))
              for _, other, points in matched]
    baselines = [other.baseline for _, other, _ in matched]
    used = [views[j].name for j, _, _ in matched]
    depth, _ = fuse_depths(depths, baselines)
    with np.errstate(all="ignore"):
        disparity = np.where(np.isfinite(depth) & (depth > 0),
                             disparity_from_depth(depth, pair.intrinsics.fx, pair.baseline), np.nan)
    notes = [f"reference view {views[ref_index].name}: depth fused from its pairs with {', '.join(used)} "
             f"(baselines {', '.join(f'{b:.3g}' for b in baselines)} m; a pixel kept where "
             f"{min(MIN_AGREEING, len(depths))} agree within {100 * TOLERANCE:g} %: "
             f"{100 * float(np.isfinite(disparity).mean()):.1f} % of pixels); reference pair "
             f"{views[ref_index].name}-{views[widest].name}, baseline {pair.baseline:.4g} m"]
    return pair, disparity.astype(np.float32), notes


def _clean_cloud(points: np.ndarray, colors: np.ndarray, voxel_fraction: float = 0.002):
    """Voxel-merge the overlapping pairs' points and drop statistical outliers (Open3D)."""
    import open3d as o3d

    if len(points) < 20:
        return points, colors
    cloud = o3d.geometry.PointCloud()
    cloud.points = o3d.utility.Vector3dVector(points.astype(np.float64))
    cloud.colors = o3d.utility.Vector3dVector(colors.astype(np.float64) / 255.0)
    extent = np.percentile(points, 98, axis=0) - np.percentile(points, 2, axis=0)
    voxel = float(np.linalg.norm(extent)) * voxel_fraction
    if voxel > 0:
        cloud = cloud.voxel_down_sample(voxel)
    cloud, _ = cloud.remove_statistical_outlier(nb_neighbors=20, std_ratio=2.0)
    return (np.asarray(cloud.points, dtype=np.float64),
            np.clip(np.asarray(cloud.colors) * 255.0 + 0.5, 0, 255).astype(np.uint8))


__all__ = ["reconstruct_multiview", "structure_from_motion", "rectify_pair", "neighbour_pairs", "metric_scale"]
