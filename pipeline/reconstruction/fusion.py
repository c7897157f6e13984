"""Depth fusion for the reference view of a multi-view set: every pair the reference view makes with a
partner gives it a depth map; the maps are brought into one frame and merged where they agree.

In the flow images -> reconstruction -> segmentation -> measurement -> TIndex -> reports, this is the last
step of multi-view reconstruction (`multiview.py` calls it): segmentation and measurement read the reference
view's disparity, so that is where the extra views must help. Each pair is rectified with the reference
view as its left image; all of them share the reference camera's centre, so a pixel of one pair's
rectified reference image maps to another's by a homography (no parallax) and its point by a rotation.

Merging: per pixel, the median of the partners' depths; the depths within `tolerance` (relative) of it
are kept and averaged with weights baseline^2 (depth noise falls as 1/baseline); a pixel needs
`min_agreeing` such depths. Figures and the seeds that set the defaults: docs/notes/multiview.md.
"""
from __future__ import annotations

import cv2
import numpy as np


# Tuned on the tuning half of the rendered 13-view sets (docs/notes/multiview.md, 2026-12-18).
TOLERANCE = 0.01
MIN_AGREEING = 2


def depth_in_reference(reference_K: np.ndarray, reference_R1: np.ndarray, pair_K: np.ndarray,
                       pair_R1: np.ndarray, points_pair: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """One pair's points as depth in the reference pair's rectified left frame.

    reference_K, pair_K: 3x3 rectified intrinsics (px) of the reference pair and of this pair;
    reference_R1, pair_R1: 3x3 rotations from the reference camera (as posed) to each rectified left frame;
    points_pair: float (h, w, 3) metres in this pair's rectified left frame, NaN where none; size: (width,
    height) of the reference pair's images. Returns float32 (height, width) depth z (metres), NaN where none.
    Nearest-neighbour sampling: depths across a rock's edge are not blended.
    """
    width, height = size
    # reference-rectified pixel -> this pair's rectified pixel, a pure rotation about the same centre
    H = pair_K @ pair_R1 @ reference_R1.T @ np.linalg.inv(reference_K)
    warped = cv2.warpPerspective(np.ascontiguousarray(points_pair, dtype=np.float32), H, (width, height),
                                 flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT,
                                 borderValue=(np.nan, np.nan, np.nan))
    rotation = reference_R1 @ pair_R1.T
    return (warped.reshape(-1, 3) @ rotation[2]).reshape(height, width).astype(np.float32)


def fuse_depths(depths: list[np.ndarray], baselines: list[float], tolerance: float = TOLERANCE,
                min_agreeing: int = MIN_AGREEING) -> tuple[np.ndarray, np.ndarray]:
    """Merge depth maps of one view (module docstring).

    depths: float (H, W) metres, NaN where a pair has none; baselines: each pair's baseline, metres.
    min_agreeing is capped at the number of maps. Returns (depth float32 (H, W), NaN where too few agree;
    count int (H, W), how many maps agreed).
    """
    stack = np.stack([np.asarray(d, dtype=np.float64) for d in depths])
    finite = np.isfinite(stack)
    with np.errstate(all="ignore"):
        counts = finite.sum(axis=0)
        # the median of the finite depths only: missing ones sort last as +inf and are skipped
        sorted_stack = np.sort(np.where(finite, stack, np.inf), axis=0)
        low = np.take_along_axis(sorted_stack, np.clip((counts - 1) // 2, 0, None)[None], axis=0)[0]
        high = np.take_along_axis(sorted_stack, np.clip(counts // 2, 0, None)[None], axis=0)[0]
        median = np.where(counts > 0, 0.5 * (low + high), np.nan)
        agree = finite & (np.abs(stack - median) <= tolerance * median)
    weights = np.asarray(baselines, dtype=np.float64)[:, None, None] ** 2 * agree
    total = weights.sum(axis=0)
    count = agree.sum(axis=0)
    # Even a pixel that only one pair measured needs min_agreeing: a lone depth is more often a mismatch at an
    # occlusion than a surface one view alone sees (docs/notes/multiview.md: false targets, tuning seeds).
    need = max(1, min(int(min_agreeing), len(depths)))
    with np.errstate(all="ignore"):
        fused = np.where((count >= need) & (total > 0), (np.where(agree, stack, 0.0) * weights).sum(axis=0) / total,
                         np.nan)
    return fused.astype(np.float32), count.astype(np.int32)


__all__ = ["depth_in_reference", "fuse_depths", "TOLERANCE", "MIN_AGREEING"]
