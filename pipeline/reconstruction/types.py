"""What reconstruction hands to the rest of the pipeline: the reference image, its disparity and 3-D points.

In the flow images -> reconstruction -> segmentation -> measurement -> TIndex -> reports, a `Reconstruction`
is what reconstruction (`reconstruct.py`) passes to segmentation and measurement. Records:
docs/notes/stereo.md, docs/notes/multiview.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from datasets.model import Dataset, Intrinsics


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 rigid transform to points of shape (..., 3); NaN stays NaN."""
    points = np.asarray(points)
    return (points @ T[:3, :3].T + T[:3, 3]).astype(points.dtype, copy=False)


@dataclass
class ViewDepth:
    """One more view's measured depth map (multi-view sets): what the measurement's free-space test against the
    other views reads (pipeline/segmentation/hidden_views.py), as plain arrays, so measurement never calls back
    into reconstruction."""

    name: str
    """The view (its image name) and its pair partner, e.g. "005.png-006.png"."""
    K: np.ndarray
    """3x3 pinhole intrinsics (px) of `depth`'s pixels (the pair's rectified left camera)."""
    T_view_from_camera: np.ndarray
    """4x4: the Reconstruction's `left` camera frame -> this view's (rectified) camera frame, metres."""
    depth: np.ndarray
    """float32 (H, W) depth z (metres) along this view's optical axis, NaN where the pair measured nothing."""
    baseline_m: float
    """The baseline of the pair that measured it (its depth resolution: sigma_z = z^2 sigma_d / (f B))."""


@dataclass
class Reconstruction:
    """A reconstructed scene, in the frame of `left` (the reference image the disparity belongs to)."""

    dataset: Dataset
    left: np.ndarray
    """uint8 RGB (H, W, 3): the reference image the disparity is in (rectified, if rectified here)."""
    right: np.ndarray | None
    """uint8 RGB rectified right image (stereo), which the five-point matching reads; None for multi-view."""
    intrinsics: Intrinsics
    """Of `left`, after rectification."""
    baseline_m: float | None
    doffs: float
    disparity: np.ndarray
    """float32 (H, W), NaN where there is no estimate."""
    points_camera: np.ndarray
    """float32 (H, W, 3) in the `left` camera frame (x right, y down, z forward), NaN where no estimate."""
    T_arm_from_camera: np.ndarray | None
    """4x4 of the `left` camera (any rectification rotation folded in); None when the dataset has no [arm]."""
    approximate: bool = False
    """True when the geometry rests on nominal parameters (a raw pair rectified from feature matches)."""
    notes: list[str] = field(default_factory=list)
    left_from_dataset_H: np.ndarray | None = None
    """3x3 homography taking the dataset's left-image pixels to `left` pixels; None means identity."""
    confidence: np.ndarray | None = None
    """float32 (H, W) 0..1 of the disparity: > 0.5 measured (left-right consistent), <= 0.5 filled; None: unknown."""
    measured: np.ndarray | None = None
    """bool (H, W): the disparity was measured (left and right matchers agree), not filled by the WLS filter;
    None: every estimate counts as measured (an exact disparity such as a rendered scene's truth)."""
    cloud_points: np.ndarray | None = None
    """(N, 3) float32 fused multi-view points in the `left` camera frame (multi-view only; None for a pair)."""
    cloud_colors: np.ndarray | None = None
    """(N, 3) uint8 RGB of `cloud_points`."""
    T_world_from_camera: np.ndarray | None = None
    """4x4 (multi-view): the model's world frame <- the `left` camera frame (metric after SfM scaling)."""
    view_depths: list[ViewDepth] | None = None
    """Multi-view: the measured depth of each neighbour pair's left view (not the reference view's own pairs);
    None for a stereo pair. Measurement's free-space test against the other views reads them."""

    def to_left_pixels(self, uv: np.ndarray) -> np.ndarray:
        """Dataset left-image pixels (N, 2) -> pixels of `left` (the identity unless we rectified)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if self.left_from_dataset_H is None:
            return uv
        homogeneous = np.c_[uv, np.ones(len(uv))] @ self.left_from_dataset_H.T
        return homogeneous[:, :2] / homogeneous[:, 2:3]

    def points_arm(self) -> np.ndarray:
        """(H, W, 3) float32 in the arm frame, NaN where there is no estimate."""
        if self.T_arm_from_camera is None:
            raise ValueError(f"{self.dataset.name}: the dataset has no [arm] section, so there is no arm frame")
        return transform_points(self.T_arm_from_camera, self.points_camera)

    def cloud(self):
        """A coloured Open3D point cloud (arm frame; camera frame without [arm]): `cloud_arrays` in Open3D."""
        import open3d as o3d

        points, colors = self.cloud_arrays()
        cloud = o3d.geometry.PointCloud()
        cloud.points = o3d.utility.Vector3dVector(points)
        if colors is not None:
            cloud.colors = o3d.utility.Vector3dVector(colors.astype(np.float64) / 255.0)
        return cloud

    def cloud_arrays(self) -> tuple[np.ndarray, np.ndarray | None]:
        """The coloured cloud as (N, 3) float64 points (arm frame; camera frame without [arm]) and (N, 3) uint8
        RGB colours (None if there are none). A stereo pair: every pixel with an estimate, in raster order. A
        multi-view set: the fused cloud of all view pairs."""
        if self.cloud_points is not None:
            points, colors = self.cloud_points, self.cloud_colors
            if self.T_arm_from_camera is not None:
                points = transform_points(self.T_arm_from_camera, points)
        else:
            points = self.points_arm() if self.T_arm_from_camera is not None else self.points_camera
            colors = self.left
        points = np.asarray(points).reshape(-1, 3)
        valid = np.isfinite(points).all(axis=1)
        if colors is not None:
            colors = np.asarray(colors).reshape(-1, 3)[valid].astype(np.uint8, copy=False)
        return points[valid].astype(np.float64), colors
