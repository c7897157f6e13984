"""Rectify a kind "pds" pair from its two camera models (CAHV / CAHVOR / CAHVORE): epipolar rows from the
models, no feature matching.

The rectified pair is two CAHV cameras at the models' own centres C_L, C_R sharing one rotation: x along the
baseline C_R - C_L, z the mean of the two linearised axes (datasets.camera_models.linearise) made
perpendicular to x, y = z x x (down); one focal length f and one row centre cy, and a principal point column
each, cx_L and cx_R (`covering_cameras`: the smallest f at which each rectified image sees only what its own
raw image saw, no blank border). A point then lands on the same row in both images and at disparity
d = f * |C_R - C_L| / z - doffs, doffs = cx_R - cx_L (`disparity_offset`; Middlebury's convention, carried as
`Rectified.doffs`). A right camera toed in is a horizontal shift, which its own cx absorbs; with one cx for
both the pair had to be magnified instead (f 1056 against 1030 px for the rendered CAHVOR pair). Each raw
image is resampled into its rectified camera through `remap_maps` (the lens model inverted per pixel), with
`RESAMPLING` (Lanczos, since 2026-12-25: bilinear blurs by how far each map falls between raw pixels).

In the flow images -> reconstruction -> segmentation -> measurement -> TIndex -> reports this is the
rectification step of a kind "pds" pair; reconstruct.py matches what it returns. Record: docs/notes/stereo.md.
"""
from __future__ import annotations

import cv2
import numpy as np

from datasets.camera_models import CameraModel, linearise, pinhole, remap_maps, unproject
from datasets.model import Intrinsics
from pipeline.errors import PipelineError
from pipeline.reconstruction.rectify import Rectified


RESAMPLING = cv2.INTER_LANCZOS4
"""The rectification's interpolation. Bilinear weights a sample's neighbours by its fractional position p: at
p = 0 it copies a pixel, at p = 0.5 it averages two, which halves the contrast of a 3 px period (and, half a
pixel off in both axes, the noise). A lens model and a turned camera make p vary over the image, and
differently in the two images at a match, so the matcher saw a blur that changed across the image and between
the pair. On the pds bench's tuning half (docs/notes/stereo-pds.md, 2026-12-25, a later stop) a pds pair with
no lens at all, rectified 1.75 % magnified, went from 7.5 to 11.1 % median area error (one draw); Lanczos
(8 x 8 taps) brought the CAHVOR / CAHVORE versions' p90 from x 1.36 / 1.33 of the grey pinhole pair's to
x 1.22 / 1.19. It keeps 0.99-1.03 of a 3-6 px period's contrast at every p (bilinear 0.51-1)."""


def resample(image: np.ndarray, maps: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """`image` resampled through cv2.remap's `maps` with `RESAMPLING`. The maps lie inside the image (no blank
    border, `covering_cameras`), so the taps past its edge repeat the edge pixel rather than read black."""
    return cv2.remap(image, *maps, RESAMPLING, borderMode=cv2.BORDER_REPLICATE)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _border(width: int, height: int) -> dict[str, np.ndarray]:
    """The raw image's border pixels by side: 'left' (u = 0), 'right', 'top' (v = 0), 'bottom'; (N, 2) each."""
    u, v = np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64)
    return {"left": np.stack([np.zeros_like(v), v], 1), "right": np.stack([np.full_like(v, width - 1), v], 1),
            "top": np.stack([u, np.zeros_like(u)], 1), "bottom": np.stack([u, np.full_like(u, height - 1)], 1)}


def _rectified_normalised(model: CameraModel, pixels: np.ndarray, R_rect: np.ndarray,
                          range_m: float) -> np.ndarray:
    """(M, 2) rectified normalised coordinates (a, b) = (x / z, y / z) of the rays of `pixels` (N, 2) of the raw
    camera `model`, followed to `range_m` (CAHVORE's pupil moves), about the model's centre C in the rotation
    `R_rect`; rays behind the rectified camera (z <= 0: in no rectified pixel) are left out."""
    origins, rays = unproject(model, pixels)
    q = (origins + range_m * rays - model.C) @ R_rect.T
    q = q[q[:, 2] > 1e-9]
    return q[:, :2] / q[:, 2:]


def covering_focal(models: tuple[CameraModel, ...], R_rect: np.ndarray, image_size: tuple[int, int],
                   range_m: float = 2.0, principal_points: list[tuple[float, float]] | None = None) -> float:
    """The smallest focal length (px) at which a camera of rotation `R_rect` (rows x y z in the models' frame),
    image_size = (width, height) and principal point `principal_points[k]` (cx, cy px; default the image
    centre) sees, through each of `models`, only rays its raw image saw (followed to `range_m`).

    Every raw border pixel's ray (rectified normalised a = x / z, b = y / z) must not fall strictly inside the
    rectified image: f >= min(cx / -a or (w - 1 - cx) / a, the same in b) for each, f the largest of these.
    The check of `covering_cameras` (tests), and with the centre for both the rule before per-camera
    principal points (2026-12-25: f 1056 px for the rendered CAHVOR pair, docs/notes/stereo.md decision 13).
    """
    width, height = image_size
    border = np.concatenate(list(_border(width, height).values()))
    centres = principal_points or [((width - 1) / 2.0, (height - 1) / 2.0)] * len(models)
    focal = 0.0
    for model, (cx, cy) in zip(models, centres):
        a, b = _rectified_normalised(model, border, R_rect, range_m).T
        with np.errstate(divide="ignore", invalid="ignore"):
            need_a = np.where(a < 0, cx / -a, (width - 1 - cx) / a)
            need_b = np.where(b < 0, cy / -b, (height - 1 - cy) / b)
        focal = max(focal, float(np.nanmax(np.minimum(need_a, need_b))))
    return focal


def covering_cameras(models: tuple[CameraModel, ...], R_rect: np.ndarray, image_size: tuple[int, int],
                     range_m: float = 2.0) -> tuple[float, list[float], float]:
    """(f, [cx of each model's rectified camera], cy shared), px: the smallest focal length at which each
    rectified image, with its own principal point column, sees only what its own raw image saw.

    Rule (geometry, no figure): in rectified normalised coordinates (a, b) about each model's centre, its raw
    image's left border lies at a <= a_lo (the most inward of its rays), its right at a >= a_hi, its top at
    b <= b_lo, its bottom at b >= b_hi. Rectified pixel u spans a = (u - cx) / f, so the image fits
    horizontally when (w - 1) / f <= a_hi - a_lo, for each camera alone (cx is its own), and vertically when
    (h - 1) / f <= min b_hi - max b_lo over both (rows, hence cy, are shared: epipolar lines stay rows). f is
    the smallest that meets all of these; each cx, and cy, centre the image in what is left of its interval.
    A right camera's toe-in is then a shift of its cx (a disparity offset doffs = cx_right - cx_left,
    z = f b / (d + doffs)) rather than a magnification of both images. Sufficient, not always the least f:
    it keeps each whole border side out, where `covering_focal` asks only that each ray be out of the image.
    """
    width, height = image_size
    sides = _border(width, height)
    extent = []
    for model in models:
        coords = {side: _rectified_normalised(model, pixels, R_rect, range_m) for side, pixels in sides.items()}
        extent.append((coords["left"][:, 0].max(), coords["right"][:, 0].min(),
                       coords["top"][:, 1].max(), coords["bottom"][:, 1].min()))
    b_lo, b_hi = max(e[2] for e in extent), min(e[3] for e in extent)
    if b_hi <= b_lo or any(e[1] <= e[0] for e in extent):
        raise PipelineError("the two cameras' raw images share no rectified field to resample")
    focal = max([(height - 1) / (b_hi - b_lo)] + [(width - 1) / (a_hi - a_lo) for a_lo, a_hi, _, _ in extent])
    cxs = [-focal * (a_lo + a_hi - (width - 1) / focal) / 2.0 for a_lo, a_hi, _, _ in extent]
    return focal, cxs, -focal * (b_lo + b_hi - (height - 1) / focal) / 2.0


def rectified_models(left: CameraModel, right: CameraModel,
                     image_size: tuple[int, int]) -> tuple[CameraModel, CameraModel, np.ndarray]:
    """(left CAHV, right CAHV, R_rect (3x3, rows x y z in the models' frame)) of the rectified pair: one
    focal length and row centre cy, a principal point column cx each (`covering_cameras`); the pair's
    disparity offset is `pinhole(right).cx - pinhole(left).cx` (`disparity_offset`)."""
    linear_left, linear_right = linearise(left, image_size), linearise(right, image_size)
    baseline = right.C - left.C
    if np.linalg.norm(baseline) < 1e-6:
        raise PipelineError("the two camera models share one centre: no baseline to rectify on")
    x = _unit(baseline)
    axis = linear_left.A + linear_right.A
    z = _unit(axis - (axis @ x) * x)
    y = np.cross(z, x)
    R_rect = np.stack([x, y, z])
    focal, (cx_left, cx_right), cy = covering_cameras((left, right), R_rect, image_size)

    def cahv(model: CameraModel, cx: float) -> CameraModel:
        return CameraModel(kind="CAHV", C=model.C.copy(), A=z, H=focal * x + cx * z, V=focal * y + cy * z,
                           frame=model.frame)

    return cahv(left, cx_left), cahv(right, cx_right), R_rect


def disparity_offset(rect_left: CameraModel, rect_right: CameraModel) -> float:
    """The rectified pair's disparity offset (px): cx_right - cx_left, so that a point at depth z (m, along
    the shared axis) has disparity d = u_left - u_right = f b / z - doffs, i.e. z = f b / (d + doffs)
    (Middlebury's convention, pipeline/reconstruction/cloud.py)."""
    return float(pinhole(rect_right).cx - pinhole(rect_left).cx)


def rectify_from_models(left_image: np.ndarray, right_image: np.ndarray, left: CameraModel, right: CameraModel,
                        range_m: float = 2.0) -> Rectified:
    """Resample a raw pair into its rectified cameras (see the module docstring).

    `left_image` / `right_image`: (H, W) or (H, W, 3) uint8 as the products hold them. Returns a `Rectified`
    whose `R_rect_from_left` takes the left model's own pinhole frame (datasets.camera_models.pinhole of the
    label's model: the frame datasets.pds_dataset gives the arm pose in) to the rectified camera, whose
    `intrinsics` are the rectified left camera's, whose `doffs` (px) is cx_R - cx_L (`disparity_offset`: depth
    z = f b / (d + doffs)), and whose `H_left` is the homography that best fits the raw-to-rectified pixel map
    (exact only without distortion).
    """
    if left_image.shape[:2] != right_image.shape[:2]:
        raise PipelineError(f"the left product is {left_image.shape[1]}x{left_image.shape[0]}, the right "
                            f"{right_image.shape[1]}x{right_image.shape[0]}: a pair must have one size")
    height, width = left_image.shape[:2]
    rect_left, rect_right, R_rect = rectified_models(left, right, (width, height))
    maps_left = remap_maps(left, rect_left, (width, height), range_m)
    maps_right = remap_maps(right, rect_right, (width, height), range_m)
    out_left, out_right = resample(left_image, maps_left), resample(right_image, maps_right)
    rect = pinhole(rect_left)
    # Raw left pixel -> rectified pixel, fitted over a grid of the exact map (least squares).
    v, u = np.mgrid[0:height:16, 0:width:16]
    raw = np.stack([maps_left[0][v, u].ravel(), maps_left[1][v, u].ravel()], axis=1)
    keep = (raw >= 0).all(axis=1)
    target = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)[keep]
    H, _ = cv2.findHomography(raw[keep].astype(np.float64), target, 0)
    fit = cv2.perspectiveTransform(raw[keep].reshape(-1, 1, 2).astype(np.float64), H).reshape(-1, 2)
    baseline = float(np.linalg.norm(right.C - left.C))
    doffs = disparity_offset(rect_left, rect_right)
    notes = [f"rectified from the two {left.kind} / {right.kind} camera models in {left.frame or 'their frame'} "
             f"(no feature matching): f {rect.fx:.1f} px, baseline {baseline:.4f} m, doffs "
             f"{doffs:.2f} px; the raw-to-rectified "
             f"homography used for dataset pixels fits the exact map within {np.abs(fit - target).max():.2f} px"]
    R_rect_from_left = R_rect @ pinhole(left).R.T
    intrinsics = Intrinsics(rect.fx, rect.fy, rect.cx, rect.cy)
    return Rectified(out_left, out_right, intrinsics, baseline, H / H[2, 2], R_rect_from_left, False, notes,
                     doffs=doffs)
