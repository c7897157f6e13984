"""Dense disparity for a rectified stereo pair: OpenCV SGBM, then what plain SGBM leaves undone.

In the flow images -> reconstruction -> segmentation -> measurement -> TIndex -> reports, this is the matching
step of reconstruction: `rectify.py` hands it a rectified pair, `cloud.py` turns its disparity (px of the left
image, NaN where there is no estimate) into points. Why each step is there, what else was measured and the
figures: docs/notes/stereo.md.

Plain SGBM (`plain_sgbm`, the baseline of `make bench`) leaves three kinds of hole: pixels it rejects
(uniqueness, its own left-right check, speckles), occlusions, and the left border, where a left pixel's
match would lie left of the right image and SGBM gives up on `num_disparities` columns. `compute_disparity`:

1. matches on colour (SGBM's cost sums the channels: more evidence than grey), on one channel when the
   pair is grey stored as RGB;
2. pads both images left and right by the search range, so every column of the original image gets the
   full search range; a match that falls off the right image lands on replicated border pixels, which the
   left-right check then rejects instead of SGBM silently dropping the columns;
3. keeps SGBM's parabola for the sub-pixel part by default; `subpixel="equiangular"` re-estimates it by the
   equiangular fit (`equiangular_subpixel`), nearer the true disparity but worse for the rocks' footprints;
4. keeps a measured disparity only where the left and the right matcher agree within `lr_tolerance` px
   and removes speckles (small islands that disagree with their surroundings by more than 2 px);
5. fills rejected pixels from the edge-aware weighted-least-squares filter of cv2.ximgproc (guided by the
   left image, with its confidence from the left-right disagreement), so holes take the disparity of the
   surface they most resemble; but only holes that evidence surrounds (a hole of at most 1 % of the image,
   or within 3 % of the image width of a measurement): deep inside sky or a blank wall, or far into the
   left border, the filter would only extrapolate, and those pixels stay without an estimate;
6. for a wide search range (more than 128 levels: a range derived from the geometry covers the nearest rock
   top the camera could see, and is mostly empty) first matches the whole range at half resolution, which
   tells where the scene's disparities lie, then matches that range only (8 px of margin each side) at full
   resolution: at half resolution the band the left-right check rejects along a rock's top, where the ray
   grazes it, is twice as wide, and those points tell how far back the rock reaches. Only when the scene
   itself spans more than 256 levels is the near field taken from the half-resolution search and only the
   far field (the first 64 disparities), which needs every pixel of precision, matched at full resolution.

The other settings (3-way aggregation, a 3 x 3 block, P2 = 32 x the block area, SGBM's uniqueness check off,
the WLS output in the holes only) are chosen for the rocks' footprints; the note gives the alternatives.
`MIN_ZNCC_SCORE`, the floor of the later stages' sparse ZNCC re-matches, lives here too.

All steps are whole-array OpenCV / NumPy operations: no Python loop over pixels.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.errors import PipelineError

MIN_ZNCC_SCORE = 0.8
"""A ZNCC peak below this is not a match: the floor of every sparse re-match (the five-point method, the
silhouette re-match)."""

# Above this many disparity levels, a half-resolution pass first narrows the search (module docstring, step 6).
FULL_RESOLUTION_LEVELS = 128
# ... to the scene's measured range plus this margin on each side (px; the half-resolution pass is good to 2 px).
NARROWED_RANGE_MARGIN_PX = 8
# ... which is matched at full resolution when it is at most this many levels wide: up to this width the
# full-resolution match and the half-resolution pass together stay within the 1 s per pair target (see
# docs/notes/stereo.md); otherwise only the far field is.
NARROWED_MAX_LEVELS = 256
# ... and then only the first this many disparities (the far field) are searched at full resolution: as good
# for depth as a wider fine search, for less time (see docs/notes/stereo.md).
FULL_RESOLUTION_LEVELS_FINE = 64


@dataclass
class StereoResult:
    """A disparity map with what is known about each pixel of it."""

    disparity: np.ndarray
    """float32 (H, W) in px of the left image; NaN where there is no estimate."""
    confidence: np.ndarray
    """float32 (H, W) in 0..1: > 0.5 measured (left and right agree), <= 0.5 filled (WLS confidence)."""
    measured: np.ndarray
    """bool (H, W): the disparity was measured (left-right consistent), not filled."""
    notes: list[str]


def _round16(n: int) -> int:
    return max(16, int(math.ceil(n / 16.0)) * 16)


def _check_pair(left: np.ndarray, right: np.ndarray) -> None:
    if left is None or right is None:
        raise PipelineError("stereo pair: an image is missing")
    if left.shape != right.shape:
        raise PipelineError(
            f"stereo pair: the left image is {left.shape[1]}x{left.shape[0]} and the right "
            f"{right.shape[1]}x{right.shape[0]}; a rectified pair must have the same size")
    if left.ndim not in (2, 3) or left.shape[0] < 8 or left.shape[1] < 8:
        raise PipelineError(f"stereo pair: images of shape {left.shape} are too small or not images")


def _gray(image: np.ndarray) -> np.ndarray:
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def plain_sgbm(left: np.ndarray, right: np.ndarray, min_disparity: int = 0, num_disparities: int = 64) -> np.ndarray:
    """The baseline: OpenCV SGBM exactly as configured in issue 4, on grey images; NaN where it gives nothing.

    Mode SGBM_3WAY, block 5, P1 = 8*25, P2 = 32*25, uniqueness 10, speckle window 100 and range 2,
    disp12MaxDiff 1; `num_disparities` rounded up to a multiple of 16.
    """
    _check_pair(left, right)
    matcher = cv2.StereoSGBM_create(
        minDisparity=int(min_disparity), numDisparities=_round16(int(num_disparities)), blockSize=5,
        P1=8 * 25, P2=32 * 25, disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    raw = matcher.compute(_gray(left), _gray(right))
    disparity = raw.astype(np.float32) / 16.0
    disparity[raw < (int(min_disparity) * 16)] = np.nan  # SGBM writes (minDisparity - 1) * 16 where invalid
    return disparity


def _matching_images(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Contiguous copies to match on; a grey pair stored as RGB is matched on one channel, which carries all
    its evidence for less time (see docs/notes/stereo.md)."""
    if left.ndim == 3 and left.shape[2] >= 3:
        grey = all(np.array_equal(image[..., 0], image[..., c]) for image in (left, right) for c in (1, 2))
        if grey:
            return np.ascontiguousarray(left[..., 0]), np.ascontiguousarray(right[..., 0])
    return np.ascontiguousarray(left), np.ascontiguousarray(right)


def equiangular_subpixel(disparity16: np.ndarray) -> np.ndarray:
    """SGBM's disparities (int16, 1/16 px) with the sub-pixel part re-estimated by the equiangular fit.

    SGBM places the minimum of a parabola through the costs at d-1, d, d+1. Its costs are sums of absolute
    differences (Birchfield-Tomasi), V-shaped around the minimum, and for such a cost the parabola pulls the
    estimate towards whole pixels ("pixel locking"); the equiangular (V) fit does not (Shimizu & Okutomi,
    "Precise sub-pixel estimation on area-based matching", ICCV 2001). With a = c(d-1) - c(d) and
    b = c(d+1) - c(d), the parabola's offset is p = (a - b) / (2 (a + b)) and the V fit's is
    (a - b) / (2 max(a, b)) = 2 p / (1 + 2 |p|): a function of p alone, so it is computed exactly from SGBM's
    output. Whole disparities (SGBM's invalid codes, matches at the end of the range) are left as they are.
    """
    disparity = disparity16.astype(np.float32) / 16.0
    whole = np.rint(disparity)
    offset = disparity - whole
    refined = whole + 2.0 * offset / (1.0 + 2.0 * np.abs(offset))
    return np.rint(refined * 16.0).astype(np.int16)


def _left_right_consistent(disp_left16: np.ndarray, disp_right16: np.ndarray, min_disparity: int,
                           tolerance: float) -> np.ndarray:
    """Left disparity (float px) where the right map, sampled at the matched column, agrees; NaN elsewhere."""
    left = disp_left16.astype(np.float32) / 16.0
    right = -disp_right16.astype(np.float32) / 16.0  # the right matcher reports negative disparities
    height, width = left.shape
    valid = disp_left16 >= min_disparity * 16
    columns = np.arange(width, dtype=np.int32)[None, :] - np.rint(left).astype(np.int32)
    inside = (columns >= 0) & (columns < width)
    back = np.take_along_axis(right, np.clip(columns, 0, width - 1), axis=1)
    ok = valid & inside & (np.abs(back - left) <= tolerance)
    return np.where(ok, left, np.nan).astype(np.float32)


def _remove_speckles(disparity: np.ndarray, max_speckle_size: int, max_difference_px: float) -> np.ndarray:
    if max_speckle_size <= 0:
        return disparity
    scaled = np.where(np.isfinite(disparity), np.rint(disparity * 16.0), -16).astype(np.int16)
    cv2.filterSpeckles(scaled, -16, max_speckle_size, int(round(max_difference_px * 16)))
    return np.where(scaled == -16, np.nan, disparity).astype(np.float32)


def _fillable_holes(measured: np.ndarray, max_hole_fraction: float, max_fill_px: float) -> np.ndarray:
    """bool (H, W): unmeasured pixels in a hole of at most max_hole_fraction of the image, or near evidence."""
    holes = (~measured).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(holes, connectivity=4)
    small = stats[:, cv2.CC_STAT_AREA] <= max_hole_fraction * measured.size
    small[0] = False  # label 0 = the measured pixels
    distance = cv2.distanceTransform(holes, cv2.DIST_L2, 3)
    return (~measured) & (small[labels] | (distance <= max_fill_px))


def _single_scale(left: np.ndarray, right: np.ndarray, min_disparity: int, num_disparities: int,
                  **options) -> StereoResult:
    """One SGBM pass over min_disparity..min_disparity + num_disparities (`_match_from_zero`'s options).

    The right image is shifted by min_disparity and searched over 0..num: the same costs, but the padding then
    only needs the width of the range, not its far end (a narrow range far from 0 is common)."""
    if min_disparity == 0:
        return _match_from_zero(left, right, num_disparities, **options)
    width = left.shape[1]
    if min_disparity > 0:
        shifted = cv2.copyMakeBorder(right, 0, 0, min_disparity, 0, cv2.BORDER_REPLICATE)[:, :width]
    else:
        shifted = cv2.copyMakeBorder(right, 0, 0, 0, -min_disparity, cv2.BORDER_REPLICATE)[:, -min_disparity:]
    result = _match_from_zero(left, np.ascontiguousarray(shifted), num_disparities, **options)
    result.disparity += np.float32(min_disparity)
    return result


def _match_from_zero(left: np.ndarray, right: np.ndarray, num_disparities: int, *,
                     block_size: int, lr_tolerance: float, wls_lambda: float, wls_sigma: float,
                     speckle_fraction: float, fill: bool, max_hole_fraction: float,
                     max_fill_px: float, uniqueness: int = 0, min_texture: float = 0.0,
                     subpixel: str = "parabola") -> StereoResult:
    """SGBM over disparities 0..num_disparities, our left-right check, speckle filter and WLS fill."""
    import cv2.ximgproc as ximgproc

    height, width = left.shape[:2]
    channels = 1 if left.ndim == 2 else left.shape[2]
    num_disparities = _round16(num_disparities)
    pad = num_disparities + block_size
    padded_left = cv2.copyMakeBorder(left, 0, 0, pad, pad, cv2.BORDER_REPLICATE)
    padded_right = cv2.copyMakeBorder(right, 0, 0, pad, pad, cv2.BORDER_REPLICATE)
    area = block_size * block_size * channels
    # Our own left-right check and speckle filter replace SGBM's, which would punch holes before the fill.
    matcher = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=num_disparities, blockSize=block_size,
        P1=8 * area, P2=32 * area, disp12MaxDiff=-1, uniquenessRatio=int(uniqueness), speckleWindowSize=0,
        preFilterCap=63, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    right_matcher = ximgproc.createRightMatcher(matcher)
    disp_left = matcher.compute(padded_left, padded_right)
    disp_right = right_matcher.compute(padded_right, padded_left)
    if subpixel == "equiangular":
        disp_left, disp_right = equiangular_subpixel(disp_left), equiangular_subpixel(disp_right)

    measured = _left_right_consistent(disp_left, disp_right, 0, lr_tolerance)[:, pad:pad + width]
    if min_texture > 0:
        # A blank patch (a black backdrop, a saturated sky) matches anywhere: no measurement there.
        gray = _gray(left).astype(np.float32)
        mean = cv2.blur(gray, (block_size + 2, block_size + 2))
        variance = cv2.blur(gray * gray, (block_size + 2, block_size + 2)) - mean * mean
        measured[np.sqrt(np.maximum(variance, 0)) < min_texture] = np.nan
    speckle = int(round(speckle_fraction * height * width))
    measured = _remove_speckles(measured, speckle, 2.0)
    is_measured = np.isfinite(measured)
    notes: list[str] = []
    if not fill:
        confidence = is_measured.astype(np.float32)
        return StereoResult(measured, confidence, is_measured, notes)

    wls = ximgproc.createDisparityWLSFilter(matcher)
    wls.setLambda(float(wls_lambda))
    wls.setSigmaColor(float(wls_sigma))
    filtered = wls.filter(disp_left, padded_left, disparity_map_right=disp_right, right_view=padded_right)
    filled = filtered[:, pad:pad + width].astype(np.float32) / 16.0
    confidence = wls.getConfidenceMap()[:, pad:pad + width].astype(np.float32) / 255.0
    # The filter smooths what was measured; keep the measurements, take the filter only in the holes,
    # and only in holes that evidence surrounds: a small hole, or a rim of a large one (sky, a blank
    # wall, the left border) within `max_fill_px` of a measurement. Deep inside a large hole the filter
    # only extrapolates, so those pixels stay without an estimate.
    fillable = _fillable_holes(is_measured, max_hole_fraction, max_fill_px)
    in_range = (filled >= -0.5) & (filled <= num_disparities)
    disparity = np.where(is_measured, measured, np.where(fillable & in_range, filled, np.nan)).astype(np.float32)
    confidence = np.where(is_measured, np.maximum(confidence, 0.5), np.minimum(confidence, 0.5)).astype(np.float32)
    filled_fraction = float(np.mean(~is_measured & np.isfinite(disparity)))
    notes.append(f"{100 * filled_fraction:.1f} % of pixels filled by the WLS filter (no consistent match), "
                 f"{100 * float(np.mean(np.isnan(disparity))):.1f} % left without an estimate")
    return StereoResult(disparity, confidence, is_measured, notes)


def compute_disparity_detailed(left: np.ndarray, right: np.ndarray, min_disparity: int = 0,
                               num_disparities: int = 64, *, block_size: int = 3, lr_tolerance: float = 1.0,
                               wls_lambda: float = 8000.0, wls_sigma: float = 1.5,
                               speckle_fraction: float = 100 / 350_000, fill: bool = True,
                               max_hole_fraction: float = 0.01, max_fill_fraction: float = 0.03,
                               uniqueness: int = 0, min_texture: float = 0.0,
                               full_resolution_levels: int = FULL_RESOLUTION_LEVELS,
                               subpixel: str = "parabola") -> StereoResult:
    """Dense disparity of a rectified pair, with its confidence and which pixels were measured.

    The whole method of this module (steps 1-6 of the module docstring); `compute_disparity` returns the
    disparity alone. left, right: a rectified pair of one size, uint8 RGB (H, W, 3) or grey (H, W): a point at
    pixel (u, v) of `left` lies at (u - d, v) of `right`, d its disparity. The search range is d in
    min_disparity .. min_disparity + num_disparities (px; num_disparities > 0, rounded up to a multiple of 16).

    Keywords: `block_size`, SGBM's block side (px, odd; P1, P2 = 8, 32 x block area x channels).
    `lr_tolerance`, the largest left-right disagreement (px) of a measured disparity. `wls_lambda`,
    `wls_sigma`: lambda and sigmaColor of cv2.ximgproc's WLS filter, which fills holes. `speckle_fraction`: the
    largest island removed as a speckle, as a share of the image's pixels. `fill`: fill the holes evidence
    surrounds from the WLS filter (False: measurements only); a hole of at most `max_hole_fraction` of the
    pixels is filled whole, a larger one only within `max_fill_fraction` x the image width of a measurement.
    `uniqueness`: SGBM's uniquenessRatio, percent (0: off). `min_texture`: no measurement where the grey
    level's standard deviation (0..255) over a (block_size + 2)^2 window is below it (0: off).
    `full_resolution_levels`: a wider range is first searched at half resolution, then at full resolution
    over the disparities found (step 6); where those span more than NARROWED_MAX_LEVELS, the near field keeps
    the half-resolution match and only the first FULL_RESOLUTION_LEVELS_FINE disparities are matched at full
    resolution (images under 64 px a side: one scale). `subpixel`: "parabola" (SGBM's own, the default) or
    "equiangular" (`equiangular_subpixel`; step 3 says why it is not the default).

    Returns a StereoResult: `disparity` float32 (H, W), px of the left image, NaN where there is no estimate;
    `confidence` float32 (H, W) in 0..1, > 0.5 measured, <= 0.5 filled; `measured` bool (H, W), left-right
    consistent; `notes`, the share filled and any narrowing of the search (for results.json). Raises
    PipelineError when an image is missing, the two differ in shape or are under 8 x 8 px, `num_disparities`
    is not positive, or `subpixel` is neither value.

    >>> result = compute_disparity_detailed(left, right, 0, 128)
    >>> depth_m = fx * baseline_m / (result.disparity + doffs)   # rectified here: Rectified.doffs
    """
    _check_pair(left, right)
    if subpixel not in ("equiangular", "parabola"):
        raise PipelineError(f"stereo: subpixel must be 'equiangular' or 'parabola', got {subpixel!r}")
    if num_disparities <= 0:
        raise PipelineError(f"stereo: num_disparities must be positive, got {num_disparities}")
    left, right = _matching_images(left, right)
    options = dict(block_size=block_size, lr_tolerance=lr_tolerance, wls_lambda=wls_lambda, wls_sigma=wls_sigma,
                   speckle_fraction=speckle_fraction, fill=fill, max_hole_fraction=max_hole_fraction,
                   max_fill_px=max_fill_fraction * left.shape[1], uniqueness=uniqueness, min_texture=min_texture,
                   subpixel=subpixel)
    num_disparities = _round16(num_disparities)
    if num_disparities <= full_resolution_levels or min(left.shape[:2]) < 64:
        return _single_scale(left, right, min_disparity, num_disparities, **options)

    height, width = left.shape[:2]
    half = (width // 2, height // 2)
    small_left = cv2.resize(left, half, interpolation=cv2.INTER_AREA)
    small_right = cv2.resize(right, half, interpolation=cv2.INTER_AREA)
    coarse_min = int(math.floor(min_disparity / 2))
    coarse_options = {**options, "max_fill_px": options["max_fill_px"] / 2}
    coarse_levels = _round16(int(math.ceil((min_disparity + num_disparities) / 2)) - coarse_min + 1)
    # Only the measured extremes are needed to narrow the search: no hole filling yet.
    coarse = _single_scale(small_left, small_right, coarse_min, coarse_levels, **{**coarse_options, "fill": False})
    seen = 2.0 * coarse.disparity[coarse.measured]
    if seen.size:
        low = max(int(min_disparity), int(math.floor(seen.min())) - NARROWED_RANGE_MARGIN_PX)
        high = min(int(min_disparity) + num_disparities, int(math.ceil(seen.max())) + NARROWED_RANGE_MARGIN_PX)
        if high - low <= NARROWED_MAX_LEVELS:
            narrowed = _single_scale(left, right, low, _round16(high - low), **options)
            narrowed.notes.insert(0, f"search narrowed from {min_disparity}..{min_disparity + num_disparities} "
                                     f"to {low}..{low + _round16(high - low)} px by a half-resolution pass, "
                                     "then matched at full resolution")
            return narrowed
    if options["fill"]:
        coarse = _single_scale(small_left, small_right, coarse_min, coarse_levels, **coarse_options)
    upsampled = cv2.resize(coarse.disparity * 2.0, (width, height), interpolation=cv2.INTER_NEAREST)
    coarse_conf = cv2.resize(coarse.confidence, (width, height), interpolation=cv2.INTER_NEAREST)
    coarse_measured = cv2.resize(coarse.measured.astype(np.uint8), (width, height),
                                 interpolation=cv2.INTER_NEAREST).astype(bool)
    fine_levels = _round16(min(FULL_RESOLUTION_LEVELS_FINE, full_resolution_levels))
    fine = _single_scale(left, right, min_disparity, fine_levels, **options)
    # The fine search only reaches min + fine_levels; trust it where the coarse map says the surface lies
    # comfortably inside that range.
    limit = min_disparity + fine_levels - 4
    # A fine match stands only where the coarse search, which saw the whole range, agrees with it (within
    # its own precision, 2 px at full scale, plus one): a surface beyond the fine range can still find a
    # false but left-right consistent minimum inside it.
    use_fine = np.isfinite(fine.disparity) & (fine.disparity < limit) & (upsampled < limit)
    use_fine &= np.abs(fine.disparity - upsampled) <= 3.0
    disparity = np.where(use_fine, fine.disparity, upsampled).astype(np.float32)
    confidence = np.where(use_fine, fine.confidence, coarse_conf).astype(np.float32)
    measured = np.where(use_fine, fine.measured, coarse_measured)
    from_coarse = float(np.mean(~use_fine & np.isfinite(upsampled)))
    notes = [f"coarse-to-fine: {100 * from_coarse:.1f} % of pixels from the half-resolution "
             f"search (disparity >= {limit} px)"] + fine.notes
    return StereoResult(disparity, confidence, measured, notes)


def compute_disparity(left: np.ndarray, right: np.ndarray, min_disparity: int = 0, num_disparities: int = 64,
                      **options) -> np.ndarray:
    """float32 (H, W) disparity of the left image of a rectified pair, NaN where there is no estimate.

    With the default `fill=True` holes that evidence surrounds are filled by the WLS filter; `fill=False`
    leaves only the left-right consistent, speckle-free measurements.
    """
    return compute_disparity_detailed(left, right, min_disparity, num_disparities, **options).disparity


def disparity_from_depth(depth_m: float, fx: float, baseline_m: float, doffs: float = 0.0) -> float:
    """d = fx * baseline / z - doffs."""
    return fx * baseline_m / depth_m - doffs


def _ground_z_arm(dataset) -> float:
    """Arm-frame Z of the ground: [arm] ground_z_m, else [terrain] ground_z_arm_m, else -[render]
    arm_shoulder_height_m, else 0."""
    if dataset.arm is not None and dataset.arm.ground_z_m is not None:
        return float(dataset.arm.ground_z_m)
    extra = dataset.extra if isinstance(dataset.extra, dict) else {}
    terrain, render = extra.get("terrain"), extra.get("render")
    if isinstance(terrain, dict) and "ground_z_arm_m" in terrain:
        return float(terrain["ground_z_arm_m"])
    if isinstance(render, dict) and "arm_shoulder_height_m" in render:
        return -float(render["arm_shoulder_height_m"])
    return 0.0


def disparity_range(dataset, *, intrinsics=None, baseline_m: float | None = None,
                    T_arm_from_camera: np.ndarray | None = None, image_size: tuple[int, int] | None = None,
                    max_rock_height_m: float = 0.3, margin: float = 1.15,
                    doffs: float | None = None) -> tuple[int, int, str]:
    """(min_disparity, num_disparities, why): the dataset's [stereo] override, else from the geometry.

    The camera arguments default to the dataset's; pass those of the rectified pair when rectified here.
    Geometry: the nearest thing the camera sees is where the rays of the bottom image corners meet a plane
    `max_rock_height_m` above the ground (rock tops); its disparity times `margin` tops the range. The
    ground is at arm-frame Z = [arm] ground_z_m, or `ground_z_arm_m` of the dataset's [terrain] table, or minus the
    `arm_shoulder_height_m` of its [render] table, else at the shoulder's height (Z = 0), which overstates
    how near the ground is: a wider search, never a lost rock. Without an arm the range is a quarter of the image width.
    A negative disparity offset `doffs` (px; default the dataset's; a pds pair's per-camera principal points)
    starts the geometric search at -doffs, the disparity of a point at infinity (none seen is smaller).
    """
    width, height = image_size or dataset.image_size
    if dataset.num_disparities:
        low = int(dataset.min_disparity or 0)
        return low, _round16(int(dataset.num_disparities)), "from the dataset's [stereo] section"
    intrinsics = intrinsics or dataset.intrinsics
    baseline = baseline_m or dataset.baseline_m
    doffs = float(dataset.doffs or 0.0) if doffs is None else float(doffs)
    T = T_arm_from_camera if T_arm_from_camera is not None else (
        dataset.arm.T_arm_from_camera if dataset.arm is not None else None)
    if intrinsics is not None and baseline and T is not None:
        T = np.asarray(T, dtype=np.float64)
        ground_z = _ground_z_arm(dataset)
        plane_z = ground_z + max_rock_height_m
        origin = T[:3, 3]
        if origin[2] > plane_z + 0.05:
            u = np.array([0.0, width - 1.0, width / 2.0])
            v = np.full(3, height - 1.0)
            rays_cam = np.stack([(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy,
                                 np.ones_like(u)], axis=1)
            rays_arm = rays_cam @ T[:3, :3].T
            down = rays_arm[:, 2] < -1e-6
            if down.any():
                nearest_z = float(np.min((plane_z - origin[2]) / rays_arm[down, 2]))  # camera z of the hit
                top = disparity_from_depth(nearest_z, intrinsics.fx, baseline, doffs) * margin
                top = float(np.clip(top, 16, width * 0.9))
                low = max(0, int(math.floor(-doffs)))
                return low, _round16(int(math.ceil(top)) - low), (
                    f"from the geometry: nearest surface at depth {nearest_z:.2f} m (ground at arm z = "
                    f"{ground_z:.2f} m, rocks up to {max_rock_height_m} m), fx {intrinsics.fx:.0f} px, "
                    f"baseline {baseline:.3f} m")
    return 0, _round16(width // 4), "a quarter of the image width (no arm geometry to derive it from)"
