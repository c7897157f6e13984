"""Sizing a rock from its whole point cloud: footprint on the local ground, min-area rectangle, height, centroid.

The truth we aim at is the rock's *exposed part* (above the ground): its footprint (the outline of its vertical
projection on the local ground), the minimum-area rectangle of that footprint (length >= width, size =
length x width, the paper's "bounding area"), its height, and its volume centroid.

A single stereo camera sees only the front and the top of a rock. Projecting the visible points onto the ground
gives a footprint that is short along the viewing direction (the back flank is hidden), and the mean of the
visible surface points sits too high and too close to the camera. `cloud_size` corrects both, on the assumption
that a rock's footprint is roughly centrally symmetric about its summit (true for the ellipsoid-like shapes of
loose rocks; the summit is found by fitting a paraboloid to the upper 40 % of the points):

1. **Hidden side by symmetry.** The visible points on the camera's side of the summit are reflected through the
   summit's footprint position (point reflection in the ground plane, height kept); the reflected points stand
   in for the hidden back flank. Points beyond the summit that the camera does see are kept as they are.
   Without a camera position (`camera_arm_m=None`) nothing is completed.
2. **Footprint.** `cv2.minAreaRect` of all (visible + completed) points projected on the local ground plane
   (the ground model's tangent plane under the rock). Each point is a pixel centre, so the outline lies half a
   pixel further out on every side: both sides grow by `pixel_size_m` (the pixel's footprint at the rock's
   range, z / f; 0 to skip).
3. **Height** = 99th percentile of the height above the local ground (robust to a stray point).
4. **Centroid** = volume centroid of the exposed solid, taken as a height field: the points are binned on a
   ground grid (cell ~ 1/50 of the rock, >= 3 mm), each cell holds the highest point over it, holes inside the
   footprint take the nearest cell's height, and the solid between ground and that surface is integrated
   (horizontal centroid weighted by column height, vertical centroid = sum(h^2/2) / sum(h)).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.segment import GroundModel


@dataclass
class CloudSize:
    length_m: float
    width_m: float
    footprint_area_m2: float
    height_m: float
    centroid_arm_m: np.ndarray
    """(3,) volume centroid of the exposed part, arm frame (the ground model's frame)."""
    rectangle_arm_m: np.ndarray | None = None
    """(4, 3) corners of the footprint's min-area rectangle on the local ground, for figures."""
    completed: bool = False
    """True when the hidden side was completed by symmetry."""


def _summit(ab: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Footprint position of the rock's summit: the vertex of a paraboloid fitted to its upper points."""
    upper = h >= 0.6 * h.max()
    top = ab[np.argsort(h)[-max(3, len(h) // 10):]].mean(axis=0)
    if upper.sum() >= 12:
        a, b = (ab[upper] - top).T
        A = np.stack([np.ones_like(a), a, b, a * a, a * b, b * b], axis=-1)
        c = np.linalg.lstsq(A, h[upper], rcond=None)[0]
        hessian = np.array([[2 * c[3], c[4]], [c[4], 2 * c[5]]])
        if np.all(np.linalg.eigvalsh(hessian) < 0):
            vertex = np.linalg.solve(hessian, -c[1:3]) + top
            lo, hi = ab[upper].min(axis=0), ab[upper].max(axis=0)
            if np.all(vertex >= lo) and np.all(vertex <= hi):
                return vertex
    return top


def cloud_size(points_arm, ground: GroundModel, *, camera_arm_m=None, complete_hidden: bool = True,
               pixel_size_m: float = 0.0) -> CloudSize:
    """Size one rock from its points (N, 3) in the ground model's frame; see the module docstring."""
    import cv2
    from scipy.ndimage import binary_fill_holes, distance_transform_edt

    points = np.asarray(points_arm, dtype=np.float64).reshape(-1, 3)
    points = points[np.isfinite(points).all(axis=1)]
    if len(points) < 3:
        raise ValueError(f"cloud_size needs at least 3 finite points, got {len(points)}")
    reference = np.median(points, axis=0)
    normal = ground.local_normal(reference)
    origin = reference - float(ground.height(reference)[0]) * normal
    e1 = ground.basis[0] - (ground.basis[0] @ normal) * normal
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    frame = np.stack([e1, e2])
    ab = (points - origin) @ frame.T
    h = np.clip(ground.height(points), 0.0, None)

    completed = False
    if complete_hidden and camera_arm_m is not None and h.max() > 0:
        summit = _summit(ab, h)
        camera_ab = (np.asarray(camera_arm_m, dtype=np.float64) - origin) @ frame.T
        towards_camera = camera_ab - summit
        if np.linalg.norm(towards_camera) > 1e-9:
            near = (ab - summit) @ towards_camera > 0
            ab = np.r_[ab, 2 * summit - ab[near]]
            h = np.r_[h, h[near]]
            completed = True

    rect = cv2.minAreaRect(ab.astype(np.float32))
    sides = sorted(rect[1], reverse=True)
    # The points are pixel centres: the outermost ones lie half a pixel inside the outline on each side.
    length, width = float(sides[0]) + pixel_size_m, float(sides[1]) + pixel_size_m
    corners = cv2.boxPoints(rect).astype(np.float64)
    rectangle = origin + corners @ frame

    extent = max(float(np.ptp(ab, axis=0).max()), 1e-3)
    cell = max(0.003, extent / 50)
    lo = ab.min(axis=0)
    ij = np.floor((ab - lo) / cell).astype(int)
    shape = tuple(ij.max(axis=0) + 1)
    column = np.full(shape, -1.0)
    np.maximum.at(column, (ij[:, 0], ij[:, 1]), h)
    occupied = column >= 0
    footprint = binary_fill_holes(occupied)
    if (footprint & ~occupied).any():
        _, (ni, nj) = distance_transform_edt(~occupied, return_indices=True)
        column = np.where(occupied, column, column[ni, nj])
    column = np.where(footprint, np.clip(column, 0.0, None), 0.0)
    total = column.sum()
    ci, cj = np.nonzero(footprint)
    if total > 0:
        weights = column[ci, cj]
        centre_ab = lo + (np.c_[ci, cj] + 0.5) @ np.eye(2) * cell
        centre_ab = (centre_ab * weights[:, None]).sum(axis=0) / total
        centre_h = float((weights**2 / 2).sum() / total)
    else:
        centre_ab, centre_h = ab.mean(axis=0), 0.0
    centroid = origin + centre_ab @ frame + centre_h * normal
    return CloudSize(length_m=length, width_m=width, footprint_area_m2=length * width,
                     height_m=float(np.percentile(h, 99)), centroid_arm_m=centroid, rectangle_arm_m=rectangle,
                     completed=completed)
