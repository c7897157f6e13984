"""Rocks that only the left camera sees: found by their colour, reported without a range or a size.

Place in the flow: images -> reconstruction -> **segmentation** (the last step of `segment_rocks`) ->
measurement -> TIndex -> reports. A rock found here is not measured, ranked or scored: results.json lists it
under `left_only`, the ranked map draws it as a dotted circle, and the scene's notes name it.

A rectified pair leaves a band on the left of the left image that the right camera does not see: every pixel
whose match u - d would lie left of the right image's first column (`stereo_band`, from
`pipeline.reconstruction.cloud.match_inside_right`). Stereo measures nothing there, so `segment_rocks` finds no
rock there, yet a rock in that band is in the left image. This stage learns what rock and ground look like from
the same image, where stereo has already told them apart, and looks for rock-coloured blobs in the band:

1. **Colour models**: two Gaussian mixtures of CIE L*a*b* colour (`cv2.ml.EM`), one fitted to the kept rocks'
   pixels (eroded, so no ground pixel at their edge is taken), one to the pixels measured as ground away from
   any rock, each on half of its samples.
2. **The gate**: each model is checked on the other half, the pixels it was not trained on; unless they tell
   rock from ground at least `min_separation` of the time each way, nothing is looked for and a note says so.
   The cue is used only where the image shows that it works (a rock of the soil's colour shuts it off).
3. **Candidates**: pixels in the band, and above-ground pixels no kept rock holds (a piece of a rock cut by
   the band that the size floor dropped), whose log-likelihood ratio exceeds `min_log_ratio`; opened, split
   into 8-connected components, holes filled.
4. **Kept** when big enough and mostly in the band (a blob mostly inside the stereo view was measured and
   dropped for a reason), touching no kept rock (that would be a cut target's own part in the band), with a
   foot on the ground within range, and at least the size floor wide.
5. **Reported** (`LeftOnlyRock`): the mask, its centroid, the ground point under its lowest pixel, an
   approximate distance to it and the width across the view. Nothing else: no height, footprint or TIndex.

The thresholds, what else was measured (waiving the size floor, more mixture components, the band's first
version) and the figures on the shipped, held-out and real scenes: docs/notes/left-only.md.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.segmentation.pixels import hardware_pixels

_BOUNDARY_RUN = 9
"""The band ends, on each row, where a run of this many columns starts most of which match inside the right
image: a lone pixel that happens to match inside does not end it. The band's edge is then median-filtered over
as many rows."""


@dataclass
class LeftOnlyRock:
    id: int
    """1..n in raster order of the mask's first pixel (shown as L1, L2... beside the ranked targets)."""
    mask: np.ndarray
    """(H, W) bool in Reconstruction.left."""
    pixel: tuple[float, float]
    """(u, v) of the mask's centroid in Reconstruction.left."""
    pixel_count: int
    foot_m: np.ndarray
    """(3,) the ground point under the mask's lowest pixel, in the segmentation's frame (arm, or camera)."""
    distance_cm: float
    """|O foot| in cm, the arm's origin to that ground point: the rock's centroid lies a little beyond it (NaN
    without an [arm])."""
    width_cm: float
    """Across the view: the mask's column span at the depth of the foot point (a slight underestimate)."""
    touches_border: bool


def stereo_band(disparity: np.ndarray) -> np.ndarray:
    """bool (H, W): the band on the left of each row whose matches lie outside the right image
    (`match_inside_right`). On each row it ends at the first column that matches inside and starts a run of
    `_BOUNDARY_RUN` columns most of which do; a row with no such column (sky, no estimate) has no band."""
    from scipy.ndimage import median_filter, uniform_filter1d

    from pipeline.reconstruction.cloud import match_inside_right

    inside = match_inside_right(disparity).astype(np.float32)
    h, w = inside.shape
    # mean over the run starting at each column (uniform_filter1d centres its window: shift by half a run)
    run = uniform_filter1d(inside, _BOUNDARY_RUN, axis=1, mode="constant", origin=-(_BOUNDARY_RUN // 2))
    starts = (inside > 0) & (run > 0.5)
    boundary = np.where(starts.any(axis=1), starts.argmax(axis=1), 0)
    # one row whose boundary jumps alone (a row of spurious matches) is not the band's edge
    boundary = median_filter(boundary, size=_BOUNDARY_RUN, mode="nearest")
    return np.arange(w)[None, :] < boundary[:, None]


def _lab(image: np.ndarray) -> np.ndarray:
    """(H * W, 3) uint8 CIE L*a*b* (OpenCV's 8-bit scaling) of an RGB or grey image."""
    import cv2

    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    return cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2LAB).reshape(-1, 3)


def _pack(lab: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 -> (N,) int32 codes, one per colour."""
    lab = lab.astype(np.int32)
    return (lab[:, 0] << 16) | (lab[:, 1] << 8) | lab[:, 2]


def _unpack(codes: np.ndarray) -> np.ndarray:
    return np.stack([codes >> 16, (codes >> 8) & 255, codes & 255], axis=1).astype(np.float64)


class _Mixture:
    """A Gaussian mixture fitted by cv2.ml.EM; `log_density` evaluates it for many samples at once (EM's own
    predict2 takes one sample per call). One unit of L*a*b* variance is added to each component: a grey image's
    a* and b* are constant, which makes a covariance singular."""

    def __init__(self, samples: np.ndarray, components: int = 3):
        import cv2

        em = cv2.ml.EM_create()
        em.setClustersNumber(min(components, len(samples)))
        em.setCovarianceMatrixType(cv2.ml.EM_COV_MAT_GENERIC)
        em.setTermCriteria((cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 30, 1e-3))
        em.trainEM(samples)
        self.means = em.getMeans()
        covs = [c + np.eye(3) for c in em.getCovs()]
        self.inverses = np.array([np.linalg.inv(c) for c in covs])
        weights = np.clip(em.getWeights().ravel(), 1e-12, None)
        self.log_norms = np.log(weights) - 0.5 * np.array([np.linalg.slogdet(c)[1] for c in covs]) \
            - 1.5 * np.log(2 * np.pi)

    def log_density(self, x: np.ndarray) -> np.ndarray:
        per_component = np.empty((len(self.means), len(x)))
        for k, (mean, inverse) in enumerate(zip(self.means, self.inverses)):
            d = x - mean
            per_component[k] = self.log_norms[k] - 0.5 * ((d @ inverse) * d).sum(axis=1)
        top = per_component.max(axis=0)
        return top + np.log(np.exp(per_component - top).sum(axis=0))


def _ray_to_ground(rec, ground, u: float, v: float, camera_frame: bool) -> tuple[np.ndarray, float] | None:
    """(point, depth): where the ray through left pixel (u, v) meets the local ground, and that point's depth in
    the left camera (the ray's parameter, its camera-frame direction having z = 1); None if it meets none ahead."""
    k = rec.intrinsics
    direction = np.array([(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0])
    origin = np.zeros(3)
    if not camera_frame:
        rotation, origin = rec.T_arm_from_camera[:3, :3], rec.T_arm_from_camera[:3, 3].astype(np.float64)
        direction = rotation @ direction
    if float(ground.normal @ direction) >= 0:  # the ray climbs (or runs level): it meets no ground ahead
        return None
    s = ground.line_parameter(origin, direction)
    return (origin + s * direction, s) if s is not None and s > 0 else None


def find_left_only_rocks(rec, ground, rock_masks: list[np.ndarray], heights: np.ndarray, *, camera_frame: bool,
                         low_threshold_m: float = 0.004, min_pixels: int = 40, min_size_m: float = 0.05,
                         max_range_m: float | None = None, min_separation: float = 0.95,
                         min_log_ratio: float = 1.0, max_samples: int = 2000, seed: int = 0,
                         notes: list[str] | None = None, hardware: np.ndarray | None = None) -> list[LeftOnlyRock]:
    """Find the rocks in the band the right camera does not see, by colour (the steps: module docstring).

    rec: a Reconstruction with `left`, `right` and `disparity` (a matcher's: an exact disparity has no band),
    `intrinsics` and, unless `camera_frame`, `T_arm_from_camera` for the ray to the ground. ground: the
    GroundModel of `segment_rocks`, in the segmentation's frame, extended into the band for the foot point.
    rock_masks: the (H, W) bool masks `segment_rocks` kept (none: no colour model, returns []). heights: (H, W)
    float, m above the ground, NaN where none was measured. camera_frame: the segmentation is in the camera
    frame (no arm); `distance_cm` is then NaN.

    Keywords: `low_threshold_m`, `min_pixels`, `min_size_m`, `max_range_m` are `segment_rocks`'s own (a pixel
    at most `low_threshold_m` high is ground; a blob needs `min_pixels` pixels, a width of `min_size_m` m and a
    foot within `max_range_m` m of the arm's origin horizontally, or |foot| in the camera frame; None: no
    limit). `min_separation`: the gate, the share of held-back rock and of ground pixels each model pair must
    tell right. `min_log_ratio`: a pixel is rock-like where log p(rock) - log p(ground) exceeds it.
    `max_samples`: colour samples per class, half to fit and half for the gate. `seed`: seeds the sampling and
    OpenCV's RNG (EM starts from k-means), so results repeat. `notes`: appended to (the gate's refusal with its
    figures, or how many rocks were found). `hardware`: (H, W) bool, the rover's own pixels, never searched
    (`pixels.hardware_pixels`; None: read from `rec`'s dataset).

    Returns the LeftOnlyRocks, numbered 1..n in raster order of their masks' first pixels; [] when nothing is
    looked for or found.
    """
    import cv2
    from scipy.ndimage import binary_fill_holes

    notes = notes if notes is not None else []
    if rec.disparity is None or rec.right is None or not rock_masks:
        return []
    band = stereo_band(rec.disparity)
    hardware = hardware_pixels(rec) if hardware is None else hardware
    if hardware is not None:
        band &= ~hardware
    if not band.any():
        return []
    h, w = band.shape
    rocks = np.zeros((h, w), dtype=bool)
    for mask in rock_masks:
        rocks |= mask
    disc = lambda n: cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * n + 1, 2 * n + 1))  # noqa: E731
    rock_core = cv2.erode(rocks.astype(np.uint8), disc(2)).astype(bool)
    near_rock = cv2.dilate(rocks.astype(np.uint8), disc(5)).astype(bool)
    with np.errstate(invalid="ignore"):
        on_ground = np.isfinite(heights) & (heights <= low_threshold_m) & ~near_rock
        raised = np.isfinite(heights) & (heights > low_threshold_m) & ~rocks
    colours = _lab(rec.left)
    rng = np.random.default_rng(seed)

    def halves(where):
        index = np.flatnonzero(where.ravel())
        if len(index) > max_samples:
            index = np.sort(rng.choice(index, max_samples, replace=False))
        samples = colours[index].astype(np.float64)
        return samples[0::2], samples[1::2]

    (rock_fit, rock_check), (ground_fit, ground_check) = halves(rock_core), halves(on_ground)
    if min(len(rock_fit), len(rock_check), len(ground_fit), len(ground_check)) < 100:
        return []
    cv2.setRNGSeed(seed)  # EM starts from k-means on OpenCV's global RNG
    rock_model, ground_model = _Mixture(rock_fit), _Mixture(ground_fit)

    def log_ratio(x):
        return rock_model.log_density(x) - ground_model.log_density(x)

    rock_right = float(np.mean(log_ratio(rock_check) > 0))
    ground_right = float(np.mean(log_ratio(ground_check) < 0))
    if min(rock_right, ground_right) < min_separation:
        notes.append(f"rocks only the left camera sees are not looked for: the colours of the rocks and the ground "
                     f"found by stereo do not tell them apart (rock {100 * rock_right:.0f} %, ground "
                     f"{100 * ground_right:.0f} % told right, {100 * min_separation:.0f} % needed)")
        return []

    candidates = (band | raised) & ~rocks
    # An 8-bit image has far fewer distinct colours than pixels: score each colour once.
    where = np.flatnonzero(candidates.ravel())
    distinct, which = np.unique(_pack(colours[where]), return_inverse=True)
    rock_like = np.zeros((h, w), dtype=np.uint8)
    rock_like.ravel()[where] = (log_ratio(_unpack(distinct)) > min_log_ratio)[which]
    rock_like = cv2.morphologyEx(rock_like, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    count, components, stats, _ = cv2.connectedComponentsWithStats(rock_like, connectivity=8)
    touching_rock = cv2.dilate(rocks.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    found = []
    for c in range(1, count):
        if stats[c, cv2.CC_STAT_AREA] < min_pixels:
            continue
        x0, y0, bw, bh = (int(stats[c, i]) for i in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH,
                                                    cv2.CC_STAT_HEIGHT))
        window = (slice(y0, y0 + bh), slice(x0, x0 + bw))
        mask = binary_fill_holes(components[window] == c) & candidates[window]
        if band[window][mask].mean() < 0.5 or touching_rock[window][mask].any():
            continue
        rows, cols = np.nonzero(mask)
        lowest = rows.max()
        hit = _ray_to_ground(rec, ground, x0 + float(np.median(cols[rows == lowest])), y0 + float(lowest),
                             camera_frame)
        if hit is None:
            continue
        foot, depth = hit
        horizontal = float(np.linalg.norm(foot)) if camera_frame else float(np.hypot(foot[0], foot[1]))
        if max_range_m is not None and horizontal > max_range_m:
            continue
        width_m = bw * depth / rec.intrinsics.fx
        if width_m < min_size_m:
            continue
        full = np.zeros((h, w), dtype=bool)
        full[window] = mask
        found.append(LeftOnlyRock(
            id=0, mask=full, pixel=(x0 + float(cols.mean()), y0 + float(rows.mean())), pixel_count=int(mask.sum()),
            foot_m=foot, distance_cm=float("nan") if camera_frame else 100.0 * float(np.linalg.norm(foot)),
            width_cm=100.0 * width_m,
            touches_border=bool(x0 == 0 or y0 == 0 or x0 + bw == w or y0 + bh == h)))
    found.sort(key=lambda r: int(np.flatnonzero(r.mask.ravel())[0]))
    for number, rock in enumerate(found, start=1):
        rock.id = number
    if found:
        notes.append(f"{len(found)} rock(s) only the left camera sees (the band outside the right camera's view), "
                     "found by colour: not ranged, sized or ranked (move the rover or the mast to measure them)")
    return found
