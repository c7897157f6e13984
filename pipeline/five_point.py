"""The paper's five-point method (Gui & Shang, Figure 2): size and centroid of a rock from five stereo matches.

Reads ONLY the rock's mask, the two rectified images and the camera (intrinsics, baseline, doffs); never the
dense disparity or point map (tests/test_rocks_five_point.py proves it with a guard object).

Points (pixel centres of the left image, u right, v down):
- P1 uppermost, P2 bottommost, P3 leftmost, P4 rightmost pixel of the mask. Where the extreme row (column)
  holds a run of several mask pixels, the middle of that run is taken.
- ABCD is the rectangle through them, sides parallel to the image axes: A = (u3, v1) top-left, B = (u4, v1)
  top-right, C = (u4, v2) bottom-right, D = (u3, v2) bottom-left; so each side passes through one extreme point.
- E, F, G, H are the midpoints of AB, BC, CD and AD; C0 = EG x HF, the intersection of the two mid-lines
  (computed as a cross product of homogeneous lines: it is the rectangle's centre).

Matching: each point is matched along its epipolar line (the same row of the rectified right image) by zero-mean
normalised cross-correlation (`cv2.matchTemplate`, TM_CCOEFF_NORMED) of a `window` x `window` patch over the
disparity search range, with sub-pixel refinement by a parabola through the peak and its two neighbours. A match
whose peak is below `min_score`, at the edge of the range, or on a textureless patch is NaN.

P1..P4 lie on the silhouette, so a window centred there straddles the background, whose disparity differs. Each
of them is therefore matched at an *inset* pixel, moved from P_i towards C0 by window//2 + 1 pixels (at most 40 %
of the way, and stepped back towards C0 until it lies inside the mask); the disparity found there is assigned to
P_i itself, which is then triangulated. C0 is matched where it is.

Triangulation (rectified pinhole): z = fx B / (d + doffs), x = (u - cx) z / fx, y = (v - cy) z / fy.

Size: the rectangle ABCD measured at the rock in metres,
    length = |P4 - P3| (the left-right extent, sides AB and CD), width = |P1 - P2| (the top-bottom extent,
    sides AD and BC), size = length x width  [cm^2],
i.e. the paper's "bounding area" from the four triangulated extreme points. Seen obliquely, |P1 - P2| mixes the
rock's depth and its height, which is one reason this size differs from the footprint truth; the comparison study
(pipeline/study.py) measures how much. The centroid is the triangulated C0 (a point on the rock's visible
surface, as in the paper).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
    return float(indices[len(indices) // 2]) if len(indices) % 2 else float(indices[len(indices) // 2 - 1:len(indices) // 2 + 1].mean())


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
    line_eg = np.cross([*E, 1.0], [*G, 1.0])
    line_hf = np.cross([*H, 1.0], [*F, 1.0])
    x = np.cross(line_eg, line_hf)
    c0 = x[:2] / x[2]
    return FivePoints(pixels=np.array([p1, p2, p3, p4, c0]), rectangle=np.stack([A, B, C, D]),
                      midpoints=np.stack([E, F, G, H]))


def match_along_epipolar(left_gray, right_gray, pixels, min_d: float, max_d: float, *, window: int = 9,
                         min_score: float = 0.6) -> np.ndarray:
    """Disparity of each left pixel (N, 2) by ZNCC along its row of the rectified right image, sub-pixel.

    Disparity d means the match sits at u - d in the right image. NaN where there is no reliable match.
    """
    import cv2

    left = np.asarray(left_gray, dtype=np.float32)
    right = np.asarray(right_gray, dtype=np.float32)
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    r = window // 2
    h, w = left.shape
    out = np.full(len(pixels), np.nan)
    for i, (u, v) in enumerate(pixels):
        if not (np.isfinite(u) and np.isfinite(v)):
            continue
        u, v = int(round(u)), int(round(v))
        if v - r < 0 or v + r >= h or u - r < 0 or u + r >= w:
            continue
        template = left[v - r:v + r + 1, u - r:u + r + 1]
        if template.std() < 1e-3:
            continue
        d_hi = int(min(np.floor(max_d), u - r))  # the strip must stay inside the right image
        d_lo = int(max(np.ceil(min_d), u + r - (w - 1)))
        if d_hi - d_lo < 2:
            continue
        strip = right[v - r:v + r + 1, u - d_hi - r:u - d_lo + r + 1]
        scores = cv2.matchTemplate(strip, template, cv2.TM_CCOEFF_NORMED)[0]
        j = int(np.argmax(scores))
        if scores[j] < min_score or j == 0 or j == len(scores) - 1:
            continue
        s_minus, s_0, s_plus = scores[j - 1], scores[j], scores[j + 1]
        curvature = s_minus - 2 * s_0 + s_plus
        delta = 0.5 * (s_minus - s_plus) / curvature if curvature < 0 else 0.0
        out[i] = d_hi - (j + float(np.clip(delta, -0.5, 0.5)))
    return out


def search_range(rec) -> tuple[float, float]:
    """The disparity search range for the five matches: the one the dense stereo uses for this pair
    (`pipeline.stereo.disparity_range`: the dataset's [stereo] override, else from the camera geometry).
    It is computed from the cameras alone, not from the dense disparity."""
    from pipeline.stereo import disparity_range

    height, width = rec.left.shape[:2]
    low, count, _ = disparity_range(rec.dataset, intrinsics=rec.intrinsics, baseline_m=rec.baseline_m,
                                    T_arm_from_camera=rec.T_arm_from_camera, image_size=(width, height))
    return float(low), float(low + count)


def _inset(points: FivePoints, mask: np.ndarray, distance: float) -> np.ndarray:
    centre = points.pixels[4]
    matched = points.pixels.copy()
    h, w = mask.shape
    for i in range(4):
        p = points.pixels[i]
        towards = centre - p
        length = np.linalg.norm(towards)
        if length < 1e-9:
            continue
        step = min(distance, 0.4 * length) / length
        for fraction in (step, 0.8 * step, 0.6 * step, 0.4 * step, 0.2 * step, 0.0):  # back towards P_i if outside
            q = p + fraction * towards
            u, v = int(round(q[0])), int(round(q[1]))
            if 0 <= v < h and 0 <= u < w and mask[v, u]:
                matched[i] = q
                break
    return matched


def _gray_band(image: np.ndarray, v: int, r: int) -> np.ndarray:
    band = image[max(0, v - r):v + r + 1]
    if band.ndim == 3:
        band = band[..., 0] * 0.299 + band[..., 1] * 0.587 + band[..., 2] * 0.114
    return band.astype(np.float32)


def five_point_size(mask: np.ndarray, rec, *, window: int = 9, min_score: float = 0.6,
                    disparity_search: tuple[float, float] | None = None) -> FivePointSize:
    """The five-point size (cm^2) and centroid (left-camera frame) of one rock; see the module docstring."""
    if rec.right is None or not rec.baseline_m:
        raise ValueError("the five-point method needs a rectified stereo pair (right image and baseline)")
    points = select_five_points(mask)
    matched = _inset(points, np.asarray(mask, dtype=bool), window // 2 + 1)
    left_image, right_image = rec.left, rec.right
    lo, hi = disparity_search if disparity_search is not None else search_range(rec)
    r = window // 2
    disparities = np.full(5, np.nan)
    for i, (u, v) in enumerate(matched):
        v_int = int(round(v))
        top = max(0, v_int - r)
        disparities[i] = match_along_epipolar(
            _gray_band(left_image, v_int, r), _gray_band(right_image, v_int, r), [[u, v_int - top]], lo, hi,
            window=window, min_score=min_score)[0]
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
