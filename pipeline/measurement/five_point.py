"""The paper's five-point method (Gui & Shang, Figure 2): size and centroid of a rock from five stereo matches.

Place in the flow: images -> reconstruction -> segmentation -> measurement -> TIndex -> reports. It is one of the
two sizings `pipeline.measurement.targets.measure_targets` gives every rock (the other is the point cloud's,
`pipeline.segmentation.footprint`). It reads ONLY the rock's mask, the two rectified images and the camera
(intrinsics, baseline, doffs); never the dense disparity or point map (tests/test_rocks_five_point.py proves it
with a guard object). The choices and the figures: docs/notes/five-point.md.

Points (pixel centres of the left image, u right, v down):
- P1 uppermost, P2 bottommost, P3 leftmost, P4 rightmost pixel of the mask. Where the extreme row (column)
  holds several mask pixels, the middle one of them is taken (always a pixel of the mask).
- ABCD is the rectangle through them, sides parallel to the image axes: A = (u3, v1) top-left, B = (u4, v1)
  top-right, C = (u4, v2) bottom-right, D = (u3, v2) bottom-left; so each side passes through one extreme point.
- E, F, G, H are the midpoints of AB, BC, CD and AD; C0 = EG x HF, the meet of the two mid-lines (a cross
  product of homogeneous lines: the rectangle's centre).

Matching: each point along its epipolar line (the same row of the rectified right image) by zero-mean normalised
cross-correlation (`cv2.matchTemplate`, TM_CCOEFF_NORMED) of a 9 x 9 patch, both images smoothed by a Gaussian of
1 px first (fine texture decorrelates at sub-pixel offsets), refined by a parabola through the peak. A match is
NaN below a peak of 0.8, at the edge of the range, on a textureless patch, or when the right patch does not match
back to the same left pixel within 1 px (which rejects matches into a strip the right camera cannot see). C0 is
matched first, over the dense stereo's range for the pair (from the cameras alone); P1..P4 then within +-35 % of
C0's depth, which is faster and less ambiguous. Exactly five matches per rock.

P1..P4 lie on the silhouette, where a centred window straddles the background. Each is matched at an *inset*
pixel, moved towards C0 by the larger of window//2 + 1 px and 20 % of the way (40 % for P3), at most 40 % of the
way, and stepped back towards P_i until it lies in the mask; the disparity found there is given to P_i itself.
P3 goes deeper because the right camera, to the right of the left one, sees a rock's left flank foreshortened or
not at all.

Triangulation (rectified pinhole): z = fx B / (d + doffs), x = (u - cx) z / fx, y = (v - cy) z / fy.

Size: the rectangle ABCD measured at the rock: length = |P4 - P3| (the left-right extent, sides AB and CD),
width = |P1 - P2| (the top-bottom extent, sides AD and BC), size = length x width in cm^2, the paper's
"bounding area" from the four triangulated extreme points. Seen obliquely, |P1 - P2| mixes the rock's depth and
its height, one reason this size differs from the footprint truth (`pipeline.measurement.study` measures how
much). The centroid is the triangulated C0, a point on the rock's visible surface, as in the paper.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.reconstruction.stereo import MIN_ZNCC_SCORE


@dataclass
class FivePoints:
    pixels: np.ndarray
    """(5, 2) float (u, v): P1, P2, P3, P4, C0."""
    rectangle: np.ndarray
    """(4, 2) A, B, C, D."""
    midpoints: np.ndarray
    """(4, 2) E, F, G, H."""


@dataclass
class FivePointSize:
    points_px: np.ndarray
    """(5, 2) P1, P2, P3, P4, C0 in the left image."""
    points_camera: np.ndarray
    """(5, 3) triangulated, left-camera frame, metres (NaN where the match failed)."""
    size_cm2: float
    centroid_camera_m: np.ndarray
    length_cm: float
    width_cm: float
    disparities: np.ndarray | None = None
    """(5,) the matched disparities (px)."""
    matched_px: np.ndarray | None = None
    """(5, 2) the pixels actually matched (P1..P4 inset towards C0)."""
    five_points: FivePoints | None = None


def _middle_of_run(indices: np.ndarray) -> float:
    """The middle one of the extreme row's (column's) mask pixels: always a pixel of the mask."""
    return float(indices[len(indices) // 2])


def _cross(a, b) -> tuple[float, float, float]:
    """Cross product of two 3-vectors (homogeneous points -> the line through them, lines -> their meet)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def rock_disparity_window(d0: float, doffs: float, fraction: float, margin_px: float = 2.0) -> tuple[float, float]:
    """The disparities (lo, hi) of the points within +-`fraction` of the depth of a point at disparity d0:
    depth goes as 1 / (d + doffs), so the fraction applies to the total disparity d0 + doffs (to d0 itself only
    when doffs = 0), plus `margin_px` each side for the match's own uncertainty."""
    total = d0 + doffs
    return (1 - fraction) * total - doffs - margin_px, (1 + fraction) * total - doffs + margin_px


def select_five_points(mask: np.ndarray) -> FivePoints:
    """P1..P4 and C0 of Figure 2 from a boolean mask (H, W)."""
    import cv2

    mask = np.ascontiguousarray(mask, dtype=bool)
    x, y, w, h = cv2.boundingRect(mask.view(np.uint8))  # C speed: the mask is a whole image
    if w == 0 or h == 0:
        raise ValueError("select_five_points: the mask is empty")
    v1, v2, u3, u4 = y, y + h - 1, x, x + w - 1
    p1 = (u3 + _middle_of_run(np.flatnonzero(mask[v1, u3:u4 + 1])), float(v1))
    p2 = (u3 + _middle_of_run(np.flatnonzero(mask[v2, u3:u4 + 1])), float(v2))
    p3 = (float(u3), v1 + _middle_of_run(np.flatnonzero(mask[v1:v2 + 1, u3])))
    p4 = (float(u4), v1 + _middle_of_run(np.flatnonzero(mask[v1:v2 + 1, u4])))
    A, B, C, D = (np.array(p, dtype=np.float64) for p in ((u3, v1), (u4, v1), (u4, v2), (u3, v2)))
    E, F, G, H = (A + B) / 2, (B + C) / 2, (C + D) / 2, (A + D) / 2
    line_eg = _cross((E[0], E[1], 1.0), (G[0], G[1], 1.0))
    line_hf = _cross((H[0], H[1], 1.0), (F[0], F[1], 1.0))
    x = _cross(line_eg, line_hf)
    # A mask one row high (or one column wide) has E = G (or H = F): no line through them, and the rectangle's
    # centre, which the two mid-lines meet in otherwise, is taken directly.
    c0 = (x[0] / x[2], x[1] / x[2]) if abs(x[2]) > 1e-12 else tuple((A + C) / 2)
    return FivePoints(pixels=np.array([p1, p2, p3, p4, c0]), rectangle=np.stack([A, B, C, D]),
                      midpoints=np.stack([E, F, G, H]))


def match_along_epipolar(left_gray, right_gray, pixels, min_d: float, max_d: float, *, window: int = 9,
                         min_score: float = MIN_ZNCC_SCORE, check_left_right: bool = True) -> np.ndarray:
    """Disparity of each left pixel (N, 2) by ZNCC along its row of the rectified right image, sub-pixel.

    Disparity d means the match sits at u - d in the right image. NaN where there is no reliable match.
    """
    import math

    import cv2

    left = np.asarray(left_gray, dtype=np.float32)
    right = np.asarray(right_gray, dtype=np.float32)
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    r = window // 2
    h, w = left.shape
    right_w = right.shape[1]
    out = np.full(len(pixels), np.nan)
    for i, (u, v) in enumerate(pixels.tolist()):
        if not (math.isfinite(u) and math.isfinite(v)):
            continue
        u, v = int(round(u)), int(round(v))
        if v - r < 0 or v + r >= h or u - r < 0 or u + r >= w:
            continue
        template = left[v - r:v + r + 1, u - r:u + r + 1]
        if cv2.meanStdDev(template)[1][0, 0] < 1e-3:
            continue
        d_hi = int(min(math.floor(max_d), u - r))  # the strip must stay inside the right image
        d_lo = int(max(math.ceil(min_d), u + r - (right_w - 1)))
        if d_hi - d_lo < 2:
            continue
        strip = right[v - r:v + r + 1, u - d_hi - r:u - d_lo + r + 1]
        scores = cv2.matchTemplate(strip, template, cv2.TM_CCOEFF_NORMED)[0]
        j = int(scores.argmax())
        if scores[j] < min_score or j == 0 or j == len(scores) - 1:
            continue
        if check_left_right:
            # The right patch found must match back to the same left pixel (within 1 px): rejects matches into
            # a region the right camera cannot see (a flank it views edge-on, an occluded strip).
            x = u - (d_hi - j)
            back_lo = x + math.ceil(min_d) - r
            back_hi = min(w - 1, x + math.floor(max_d) + r)
            if x - r < 0 or x + r >= right_w or back_hi - back_lo < 2 * r + 2 or back_lo < 0:
                continue
            back = cv2.matchTemplate(left[v - r:v + r + 1, back_lo:back_hi + 1],
                                     right[v - r:v + r + 1, x - r:x + r + 1], cv2.TM_CCOEFF_NORMED)[0]
            if abs(back_lo + r + int(back.argmax()) - u) > 1:
                continue
        s_minus, s_0, s_plus = float(scores[j - 1]), float(scores[j]), float(scores[j + 1])
        curvature = s_minus - 2 * s_0 + s_plus
        delta = 0.5 * (s_minus - s_plus) / curvature if curvature < 0 else 0.0
        out[i] = d_hi - (j + min(0.5, max(-0.5, delta)))
    return out


def search_range(rec) -> tuple[float, float]:
    """The disparity search range for the five matches: the one the dense stereo uses for this pair
    (`pipeline.reconstruction.stereo.disparity_range`: the dataset's [stereo] override, else from the camera geometry).
    It is computed from the cameras alone, not from the dense disparity."""
    from pipeline.reconstruction.stereo import disparity_range

    height, width = rec.left.shape[:2]
    low, count, _ = disparity_range(rec.dataset, intrinsics=rec.intrinsics, baseline_m=rec.baseline_m,
                                    T_arm_from_camera=rec.T_arm_from_camera, image_size=(width, height))
    return float(low), float(low + count)


def _inset(points: FivePoints, mask: np.ndarray, distance: float, fractions=(0.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    """(5, 2) the pixels to match: P1..P4 moved towards C0 (see the module docstring), C0 as it is."""
    centre = points.pixels[4]
    matched = points.pixels.copy()
    h, w = mask.shape
    for i in range(4):
        p = points.pixels[i]
        towards = centre - p
        length = np.linalg.norm(towards)
        if length < 1e-9:
            continue
        step = min(max(distance, fractions[i] * length), 0.4 * length) / length
        for fraction in (step, 0.8 * step, 0.6 * step, 0.4 * step, 0.2 * step, 0.0):  # back towards P_i if outside
            q = p + fraction * towards
            u, v = int(round(q[0])), int(round(q[1]))
            if 0 <= v < h and 0 <= u < w and mask[v, u]:
                matched[i] = q
                break
    return matched


def _gray_patch(image: np.ndarray, v: int, r: int, u0: int, u1: int, blur_sigma: float) -> np.ndarray:
    """Rows v-r..v+r, columns u0..u1-1 as float32 gray, smoothed by a Gaussian of `blur_sigma` px (read with a
    margin so the smoothing sees real neighbours); only what the match needs is converted."""
    import cv2

    m = int(np.ceil(2 * blur_sigma)) if blur_sigma > 0 else 0
    height, width = image.shape[:2]
    top, bottom = max(0, v - r - m), min(height, v + r + 1 + m)
    left, right = max(0, u0 - m), min(width, max(0, u1) + m)
    patch = image[top:bottom, left:right]
    if patch.ndim == 3:
        patch = cv2.cvtColor(np.ascontiguousarray(patch), cv2.COLOR_RGB2GRAY)
    patch = patch.astype(np.float32)
    if m:
        patch = cv2.GaussianBlur(patch, (2 * m + 1, 2 * m + 1), blur_sigma, borderType=cv2.BORDER_REFLECT)
    rows = slice(max(0, v - r) - top, max(0, v - r) - top + min(height, v + r + 1) - max(0, v - r))
    cols = slice(max(0, u0) - left, max(0, u0) - left + min(width, max(0, u1)) - max(0, u0))
    return patch[rows, cols]


def five_point_size(mask: np.ndarray, rec, *, window: int = 9, min_score: float = MIN_ZNCC_SCORE,
                    inset_fraction=(0.2, 0.2, 0.4, 0.2), blur_sigma: float = 1.0,
                    rock_depth_fraction: float = 0.35,
                    disparity_search: tuple[float, float] | None = None,
                    bbox: tuple[int, int, int, int] | None = None) -> FivePointSize:
    """The five-point size and centroid of one rock (the module docstring gives the method).

    mask: (H, W) bool, the rock's pixels in the rectified left image `rec.left`. rec: a Reconstruction, of
    which `left`, `right`, `intrinsics`, `baseline_m`, `doffs` are read, and for the default search range
    `dataset` and `T_arm_from_camera`; never `disparity` nor `points_camera`.

    Keywords: `window`, the side (px) of the square ZNCC patch. `min_score`, the lowest ZNCC peak taken as a
    match (`MIN_ZNCC_SCORE`, 0.8, shared with the re-match under the rock tops,
    `pipeline.segmentation.silhouette`). `inset_fraction` (one float or four, for P1..P4), the fraction of the
    way towards C0 that the matched pixel is moved in (at least window//2 + 1 px, at most 40 % of the way).
    `blur_sigma`, the Gaussian (px) both images are smoothed with before matching (0: none).
    `rock_depth_fraction`: P1..P4 are searched within +- this fraction of C0's depth
    (`rock_disparity_window`), since a rock is much shallower than its range. `disparity_search`, the range
    (lo, hi) px C0 is searched over (None: `search_range(rec)`). `bbox`, (row0, row1, col0, col1) known to hold
    the whole mask, so only that box is scanned (a speed-up; the same result).

    Returns a FivePointSize: points_px (5, 2), P1, P2, P3, P4, C0 (u, v) in the left image; points_camera
    (5, 3), triangulated in the left-camera frame (x right, y down, z ahead), metres, NaN where the match
    failed; length_cm = |P4 - P3|, width_cm = |P1 - P2|, size_cm2 = length_cm x width_cm (NaN when one of
    P1..P4 failed); centroid_camera_m, the triangulated C0; disparities (5,), px; matched_px (5, 2), the pixels
    matched (P1..P4 inset); five_points, the Figure 2 construction. Raises ValueError when `rec` has no right
    image or baseline, or the mask is empty.
    """
    if rec.right is None or not rec.baseline_m:
        raise ValueError("the five-point method needs a rectified stereo pair (right image and baseline)")
    mask = np.asarray(mask, dtype=bool)
    y0, x0 = (bbox[0], bbox[2]) if bbox is not None else (0, 0)
    local = mask[bbox[0]:bbox[1], bbox[2]:bbox[3]] if bbox is not None else mask
    points = select_five_points(local)
    fractions = np.broadcast_to(np.asarray(inset_fraction, dtype=np.float64), (4,))
    matched = _inset(points, local, window // 2 + 1, fractions) + [x0, y0]
    if bbox is not None:
        offset = np.array([x0, y0], dtype=np.float64)
        points = FivePoints(pixels=points.pixels + offset, rectangle=points.rectangle + offset,
                            midpoints=points.midpoints + offset)
    left_image, right_image = rec.left, rec.right
    lo, hi = disparity_search if disparity_search is not None else search_range(rec)
    r = window // 2
    disparities = np.full(5, np.nan)
    for i in (4, 0, 1, 2, 3):  # C0 first: its disparity narrows the search for the four extreme points
        u_int, v_int = int(round(matched[i][0])), int(round(matched[i][1]))
        lo_i, hi_i = lo, hi
        if i != 4 and np.isfinite(disparities[4]):
            near, far = rock_disparity_window(disparities[4], rec.doffs, rock_depth_fraction)
            lo_i, hi_i = max(lo, near), min(hi, far)
        if not hi_i > lo_i:
            continue  # no disparity left to search (NaN)
        top = max(0, v_int - r)
        # The left patch and the right strip it can match along the epipolar line (the same rows); the left
        # patch reaches far enough right for the left-right check.
        start = max(0, u_int - int(np.floor(hi_i)) - r)
        end = u_int + int(np.ceil(hi_i - lo_i)) + r + 2
        left_patch = _gray_patch(left_image, v_int, r, start, end, blur_sigma)
        right_strip = _gray_patch(right_image, v_int, r, start, u_int + r + 1, blur_sigma)
        disparities[i] = match_along_epipolar(left_patch, right_strip, [[u_int - start, v_int - top]], lo_i, hi_i,
                                              window=window, min_score=min_score)[0]
        if disparities[i] + rec.doffs <= 0:
            disparities[i] = np.nan  # a point at or beyond infinity: a false match (it would not triangulate)
    K = rec.intrinsics
    u, v = points.pixels.T
    with np.errstate(divide="ignore", invalid="ignore"):
        z = K.fx * rec.baseline_m / (disparities + rec.doffs)
    z = np.where(z > 0, z, np.nan)
    xyz = np.stack([(u - K.cx) * z / K.fx, (v - K.cy) * z / K.fy, z], axis=-1)
    length_cm = 100 * float(np.linalg.norm(xyz[3] - xyz[2]))
    width_cm = 100 * float(np.linalg.norm(xyz[0] - xyz[1]))
    return FivePointSize(points_px=points.pixels, points_camera=xyz, size_cm2=length_cm * width_cm,
                         centroid_camera_m=xyz[4], length_cm=length_cm, width_cm=width_cm,
                         disparities=disparities, matched_px=matched, five_points=points)
