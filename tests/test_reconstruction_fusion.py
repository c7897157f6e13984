"""The reference view's depth fusion (pipeline/reconstruction/fusion.py): merging, outlier rejection, frames."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.reconstruction.fusion import depth_in_reference, fuse_depths


def test_fusion_rejects_the_pair_that_disagrees_and_weights_by_baseline():
    truth = np.full((4, 5), 2.0)
    near = truth * 1.002          # a short pair, 0.2 % off
    wide = truth * 0.999          # a wide pair, 0.1 % off
    wrong = truth.copy()
    wrong[1, 2] = 2.5             # an outlier (a mismatch) at one pixel
    depth, count = fuse_depths([near, wide, wrong], [0.1, 0.3, 0.2])
    expected = (0.01 * near + 0.09 * wide + 0.04 * truth) / 0.14  # weights baseline^2
    keep = np.ones_like(truth, bool)
    keep[1, 2] = False
    np.testing.assert_allclose(depth[keep], expected[keep], rtol=1e-6)
    # the outlier is left out of its pixel: only the two that agree, by their weights
    assert depth[1, 2] == pytest.approx((0.01 * 2.004 + 0.09 * 1.998) / 0.10, rel=1e-6)
    assert count[1, 2] == 2 and (count[keep] == 3).all()


def test_fusion_needs_two_agreeing_pairs_unless_there_is_only_one():
    a = np.array([[1.0, 1.0, np.nan], [1.0, np.nan, np.nan]])
    b = np.array([[1.5, np.nan, np.nan], [1.0, 2.0, np.nan]])
    depth, count = fuse_depths([a, b], [0.2, 0.2])
    assert np.isnan(depth[0, 0])                  # two pairs, 50 % apart: neither is trusted
    assert np.isnan(depth[0, 1]) and np.isnan(depth[1, 1]) and count[0, 1] == 1  # one pair alone: not enough
    assert depth[1, 0] == 1.0 and count[1, 0] == 2
    assert np.isnan(depth[0, 2]) and count[0, 2] == 0
    single, _ = fuse_depths([a], [0.2])           # a set with one partner: its depth is all there is
    np.testing.assert_array_equal(single, a.astype(np.float32))


def _rotation_y(degrees: float) -> np.ndarray:
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def test_depth_in_reference_carries_a_plane_between_rectified_frames():
    """Two rectified frames of one camera (same centre, other rotation and intrinsics): the plane's depth
    computed in one, moved into the other, equals the plane's depth there."""
    size = (160, 120)
    K_ref = np.array([[150.0, 0, 80], [0, 150.0, 60], [0, 0, 1]])
    K_pair = np.array([[170.0, 0, 75], [0, 170.0, 62], [0, 0, 1]])
    R_ref, R_pair = _rotation_y(2.0), _rotation_y(-3.0)      # camera -> each rectified frame
    normal, offset = np.array([0.1, -0.3, 1.0]), 2.0         # plane n . p = offset in the camera frame

    def plane_points(K, R):
        u, v = np.meshgrid(np.arange(size[0]), np.arange(size[1]))
        rays_rect = np.stack([u, v, np.ones_like(u)], -1).astype(float) @ np.linalg.inv(K).T
        rays_cam = rays_rect @ R                              # R^T applied to row vectors
        distance = offset / (rays_cam @ normal)
        return (rays_rect * distance[..., None]).astype(np.float32)

    points_pair = plane_points(K_pair, R_pair)
    depth = depth_in_reference(K_ref, R_ref, K_pair, R_pair, points_pair, size)
    truth = plane_points(K_ref, R_ref)[..., 2]
    inner = np.isfinite(depth)
    assert inner.mean() > 0.6  # the two fields of view overlap on about 70 % of the reference one
    # nearest-neighbour sampling: within the depth change across one pixel of the plane
    assert np.nanmax(np.abs(depth - truth)[inner]) < 0.03
    assert np.median(np.abs(depth - truth)[inner]) < 0.005
