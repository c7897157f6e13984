"""Pixel-grid helpers shared by the segmentation steps (stage 2 of the flow): the nearest-pixel fill, and
the rover's own hardware in view (a dataset's `[camera] self_mask`).

Used by the ground grid (`ground.py`), the height split (`touching.py`), the notch cut (`notches.py`), the
left-only search (`left_only.py`) and `segment_rocks` itself. Record: docs/notes/segmentation.md.
"""
from __future__ import annotations

import numpy as np


def from_nearest(values: np.ndarray, missing: np.ndarray) -> np.ndarray:
    """`values` with every `missing` element replaced by that of the nearest element that is not missing.

    `values` and `missing` (bool) are arrays of one shape, of any dimension (Euclidean distance in index
    units; `scipy.ndimage.distance_transform_edt`). Returns a new array of that shape and `values`' dtype."""
    from scipy.ndimage import distance_transform_edt

    _, nearest = distance_transform_edt(missing, return_indices=True)
    return values[tuple(nearest)]


def hardware_pixels(rec) -> np.ndarray | None:
    """(H, W) bool, True where the dataset's `[camera] self_mask` marks the rover's own hardware (non-zero
    pixels), in `rec.left`'s grid; None without a self mask (or one of another size than `rec.left`, as after
    a rectification here, which the mask's grid no longer matches). A rover knows its wheels and deck, and its
    arm from the joint angles, so it can mask them: those pixels are never ground and never a rock."""
    path = getattr(rec.dataset, "self_mask", None)
    if path is None or rec.left is None:
        return None
    import cv2

    mask = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if mask is None or mask.shape[:2] != rec.left.shape[:2]:
        return None
    mask = (mask.reshape(mask.shape[0], mask.shape[1], -1) != 0).any(axis=2)
    # grown by SELF_MASK_GROW_PX: a matching window that straddles the hardware's outline takes its depth
    return cv2.dilate(mask.astype(np.uint8), np.ones((2 * SELF_MASK_GROW_PX + 1,) * 2, np.uint8)).astype(bool)


SELF_MASK_GROW_PX = 4
"""The self mask is grown this far: the dense stereo's 3 px window and its 5 px texture test, and the WLS
fill beside them, carry the hardware's depth a few pixels onto the ground around it."""
