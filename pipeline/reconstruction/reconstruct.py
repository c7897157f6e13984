"""The reconstruction stage: a dataset in, a `Reconstruction` (disparity, 3-D points, camera) out.

The first stage of the flow images -> reconstruction -> segmentation -> measurement -> TIndex -> reports.

    from datasets import load
    from pipeline.reconstruction.reconstruct import reconstruct
    rec = reconstruct(load(folder))        # folder: a dataset folder with its dataset.toml
    rec.disparity, rec.points_camera, rec.cloud()

kind = "stereo": rectify (from the calibration file, from feature matches for a raw pair, or not at all),
dense disparity (pipeline.reconstruction.stereo), points (pipeline.reconstruction.cloud).
kind = "pds": rectified from the two products' camera models (rectify_models.py), then as a pair.
kind = "colmap": pipeline.reconstruction.multiview. Records: docs/notes/stereo.md, docs/notes/multiview.md.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from datasets import Dataset, read_image
from pipeline.reconstruction.cloud import points_from_disparity
from pipeline.errors import PipelineError
from pipeline.reconstruction.types import Reconstruction
from pipeline.reconstruction.stereo import compute_disparity_detailed, disparity_range

__all__ = ["Reconstruction", "reconstruct", "reconstruct_stereo"]


def _rigid(R: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    return T


def reconstruct(dataset: Dataset, progress: Callable[[str], None] | None = None) -> Reconstruction:
    """Reconstruct one dataset: its disparity and metric 3-D points in the reference (left) camera.

    dataset: a loaded `datasets.Dataset`. kind "stereo": a left and a right image, rectified already, or with
    a calibration file, or raw (`rectified = false`, nominal fx, cx, cy and baseline_m); kind "pds": two PDS3
    products rectified from their camera models; kind "colmap": two or more views, with a COLMAP model of their
    poses or without (structure from motion). progress: called with a short message as each step starts (None:
    silent). The disparity search range of a pair comes from the dataset's [stereo] section, else from the arm
    geometry (`disparity_range`); depth is z = fx * baseline_m / (d + doffs).

    Returns a Reconstruction. `left`: uint8 RGB (H, W, 3), the reference image as matched (rectified, if
    rectified here; for a multi-view set the reference view rectified with its partner). `disparity`: float32
    (H, W), px, NaN where there is no estimate. `points_camera`: float32 (H, W, 3), metres, in the `left`
    camera frame (x right, y down, z forward). `T_arm_from_camera`: 4x4 from that frame to the arm frame, the
    rectification rotation folded in; None without an [arm] section. `left_from_dataset_H` maps the dataset's
    left-image pixels to `left` pixels. `approximate`: the geometry rests on nominal parameters (a raw pair).
    `notes`: what was done, in words, for results.json.

    Raises PipelineError when the input cannot be reconstructed (an unknown kind, no left or right image named,
    a pair of two sizes, no camera parameters, a calibration made for another image size, too few feature
    matches to rectify a raw pair, views that structure from motion cannot register; the message names the
    file or field), DatasetError when an image file is missing or cannot be decoded.

    >>> rec = reconstruct(datasets.load(folder), progress=print)
    >>> rec.points_arm()[v, u]          # metres in the arm frame at pixel (u, v) of rec.left
    """
    say = progress or (lambda message: None)
    if dataset.kind == "stereo":
        return reconstruct_stereo(dataset, say)
    if dataset.kind == "pds":
        return reconstruct_pds(dataset, say)
    if dataset.kind == "colmap":
        from pipeline.reconstruction.multiview import reconstruct_multiview

        return reconstruct_multiview(dataset, say)
    raise PipelineError(f"{dataset.root}: kind {dataset.kind!r} is neither 'stereo' nor 'colmap'")


def reconstruct_stereo(dataset: Dataset, say: Callable[[str], None]) -> Reconstruction:
    """`reconstruct` for kind "stereo": rectify if needed, dense disparity, points (see `reconstruct`)."""
    if dataset.left is None or dataset.right is None:
        raise PipelineError(f"{dataset.root}: a stereo dataset needs [camera] left and right images")
    say(f"{dataset.name}: reading the pair")
    left = read_image(dataset.left)
    right = read_image(dataset.right)
    if left.shape[:2] != right.shape[:2]:
        raise PipelineError(
            f"{dataset.right}: the right image is {right.shape[1]}x{right.shape[0]} but the left image "
            f"{dataset.left.name} is {left.shape[1]}x{left.shape[0]}; a stereo pair must have one size")
    notes: list[str] = []
    approximate = False
    H = None
    T_arm = None if dataset.arm is None else np.asarray(dataset.arm.T_arm_from_camera, dtype=np.float64)
    intrinsics, baseline, doffs = dataset.intrinsics, dataset.baseline_m, float(dataset.doffs or 0.0)
    if dataset.calibration is not None:
        from pipeline.reconstruction.rectify import read_calibration, rectify_calibrated

        say(f"{dataset.name}: rectifying from {dataset.calibration.name}")
        rect = rectify_calibrated(left, right, read_calibration(dataset.calibration))
    elif not dataset.rectified:
        from pipeline.reconstruction.rectify import rectify_from_features

        if dataset.intrinsics is None or not dataset.baseline_m:
            raise PipelineError(f"{dataset.toml_path}: [camera] a raw pair (rectified = false) without a "
                                "calibration needs nominal fx, cx, cy and baseline_m")
        say(f"{dataset.name}: rectifying the raw pair from feature matches")
        rect = rectify_from_features(left, right, dataset.intrinsics, dataset.baseline_m, name=str(dataset.left))
    else:
        rect = None
    if rect is not None:
        left, right = rect.left, rect.right
        intrinsics, baseline, doffs, H = rect.intrinsics, rect.baseline_m, 0.0, rect.H_left
        approximate = rect.approximate
        notes += rect.notes
        if T_arm is not None:
            # p_left = R^T p_rect: fold the rectification rotation into the camera's pose.
            T_arm = T_arm @ _rigid(rect.R_rect_from_left.T)
    if intrinsics is None or not baseline:
        raise PipelineError(f"{dataset.toml_path}: [camera] needs fx, cx, cy and baseline_m (or a calibration)")
    return _dense_pair(dataset, left, right, intrinsics, float(baseline), doffs, T_arm, H, approximate, notes, say)


MATCH_STRETCH_PERCENT = (0.01, 99.99)
"""The percentiles of a product pair's samples that its 8-bit copy for matching spans (`products_to_uint8`).
Wide, so the dark tail keeps its texture: 0.5 / 99.5 flattened 10 % of a rendered scene's rock pixels (their
shadowed faces) to 0 and raised the rocks' disparity errors (docs/notes/stereo.md, decision 13); 0.01 % still
lets a few hot pixels saturate rather than squeeze the range."""


def products_to_uint8(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """uint8 copies of two single-band products (any integer dtype, one shape) for the matcher: one common
    linear stretch over both (`MATCH_STRETCH_PERCENT`, the products' 0 = missing left out), so that a grey
    level means the same in both images."""
    from datasets.pds import stretch_to_uint8

    both = stretch_to_uint8(np.concatenate([left, right], axis=1), *MATCH_STRETCH_PERCENT)
    return both[:, :left.shape[1]], both[:, left.shape[1]:]


def reconstruct_pds(dataset: Dataset, say: Callable[[str], None]) -> Reconstruction:
    """`reconstruct` for kind "pds": the two products rectified from their camera models, then as a pair.

    Both products get one common stretch to 8 bits (`products_to_uint8`), so that the matcher compares like
    with like. The arm pose (datasets.pds_dataset) is folded through the rectification.
    """
    from datasets.pds import read_product
    from pipeline.reconstruction.rectify_models import rectify_from_models

    if dataset.pds is None or dataset.left is None or dataset.right is None:
        raise PipelineError(f"{dataset.root}: a pds dataset needs [camera] left and right products")
    say(f"{dataset.name}: reading the products")
    raw = [read_product(path, root=dataset.root).image for path in (dataset.left, dataset.right)]
    if raw[0].ndim != 2 or raw[1].ndim != 2:
        raise PipelineError(f"{dataset.left}: only single-band products are matched")
    if raw[0].shape != raw[1].shape:
        raise PipelineError(f"{dataset.right}: the right product is {raw[1].shape[1]}x{raw[1].shape[0]}, the "
                            f"left {raw[0].shape[1]}x{raw[0].shape[0]}: a pair must have one size")
    say(f"{dataset.name}: rectifying from the {dataset.pds.left_model.kind} camera models")
    rect = rectify_from_models(*products_to_uint8(*raw), dataset.pds.left_model, dataset.pds.right_model)
    left, right = (np.repeat(image[:, :, None], 3, axis=2) for image in (rect.left, rect.right))
    notes = list(rect.notes) + [f"arm frame: {dataset.pds.arm_source}"]
    T_arm = None
    if dataset.arm is not None:
        T_arm = np.asarray(dataset.arm.T_arm_from_camera, dtype=np.float64) @ _rigid(rect.R_rect_from_left.T)
    return _dense_pair(dataset, left, right, rect.intrinsics, rect.baseline_m, rect.doffs, T_arm, rect.H_left,
                       dataset.pds.arm_approximate, notes, say)


def _dense_pair(dataset: Dataset, left: np.ndarray, right: np.ndarray, intrinsics, baseline: float, doffs: float,
                T_arm: np.ndarray | None, H: np.ndarray | None, approximate: bool, notes: list[str],
                say: Callable[[str], None]) -> Reconstruction:
    """Dense disparity and points of a rectified pair (uint8 RGB left / right), as `reconstruct` returns them."""
    height, width = left.shape[:2]
    low, count, why = disparity_range(dataset, intrinsics=intrinsics, baseline_m=baseline, doffs=doffs,
                                      T_arm_from_camera=T_arm, image_size=(width, height))
    notes.append(f"disparity search {low}..{low + count} px, {why}")
    say(f"{dataset.name}: dense stereo ({width}x{height}, {count} disparities)")
    result = compute_disparity_detailed(left, right, low, count)
    notes += result.notes
    points = points_from_disparity(result.disparity, intrinsics, baseline, doffs)
    return Reconstruction(
        dataset=dataset, left=left, right=right, intrinsics=intrinsics, baseline_m=float(baseline), doffs=doffs,
        disparity=result.disparity, points_camera=points, T_arm_from_camera=T_arm, approximate=approximate,
        notes=notes, left_from_dataset_H=H, confidence=result.confidence, measured=result.measured)
