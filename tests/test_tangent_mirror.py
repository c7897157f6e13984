"""The tangent mirror of a rock's hidden back (pipeline/segmentation/footprint.py, `_mirror_run`), which multi-view
sets average with the grazing circle (docs/notes/multiview-tail.md)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.segmentation import GroundModel, cloud_size
from pipeline.segmentation.footprint import _circle_run, _mirror_run

GROUND_Z = -0.6
FLAT = GroundModel.plane([0, 0, 1.0], -GROUND_Z)
THETA = math.radians(24.5)  # the grazing ray's depression, a far rock's


def _flat_profile(A=0.16, C=0.07, centre_h=0.05, centre_s=0.16, n=20001):
    """A vertical section of a flat ellipsoid (semi-axes A along the view, C up; its centre centre_h above the
    ground): the visible points (facing a camera whose rays fall at THETA, above the ground) as (s, h), the
    grazing point T (where the ray is tangent) and the true run beyond T to the far end (the equator)."""
    phi = np.linspace(-math.pi, math.pi, n)
    s, h = centre_s + A * np.sin(phi), centre_h + C * np.cos(phi)
    facing = (np.sin(phi) / A) * math.cos(THETA) - (np.cos(phi) / C) * math.sin(THETA) < 0
    keep = facing & (h >= 0)
    phi_t = math.atan(A / C * math.tan(THETA))
    s_t, h_t = centre_s + A * math.sin(phi_t), centre_h + C * math.cos(phi_t)
    return s[keep], h[keep], s_t, h_t, centre_s + A - s_t


def test_the_tangent_mirror_completes_a_flat_ellipsoid_where_the_circle_overshoots():
    """Each vertical section of an ellipsoid with a vertical axis is symmetric about a vertical line and tangent
    to the grazing ray at T: the front mirrored to touch the ray is the hidden back. The grazing circle takes the
    flat top's curvature for the flank's and runs on more than twice as far."""
    s, h, s_t, h_t, true_run = _flat_profile()
    assert _mirror_run(s, h, s_t, h_t, THETA) == pytest.approx(true_run, abs=1e-4)
    assert _circle_run(float(h.max()), s_t, h_t, THETA) > true_run + 0.05


def test_a_grazing_point_slid_along_its_ray_moves_the_circle_and_not_the_mirror():
    """Depth noise at the silhouette moves the farthest point along the grazing ray (it is tangent there). The
    mirror reads only the ray's line and the front, so its foot stays; the circle's foot moves farther than
    the point itself did."""
    s, h, s_t, h_t, _ = _flat_profile()
    slide = 0.005
    s2, h2 = s_t + slide * math.cos(THETA), h_t - slide * math.sin(THETA)
    mirror_foot = s_t + _mirror_run(s, h, s_t, h_t, THETA)
    slid_mirror_foot = s2 + _mirror_run(np.r_[s, s2], np.r_[h, h2], s2, h2, THETA)
    circle_foot = s_t + _circle_run(float(h.max()), s_t, h_t, THETA)
    slid_circle_foot = s2 + _circle_run(float(h.max()), s2, h2, THETA)
    assert slid_mirror_foot == pytest.approx(mirror_foot, abs=1e-6)
    assert slid_circle_foot - circle_foot > 1.4 * slide


def test_a_multi_view_set_halves_the_circles_overshoot_on_a_flat_rock():
    """cloud_size of a flat ellipsoid (20 cm across, 9 cm tall, 2 cm of its centre above the ground) seen from
    2 m at a shallow angle: a stereo pair (no views) completes the back with the circle alone and overshoots by
    more than 2.5 cm along the view; with other views given (here none of them sees anything) each slice takes
    the mean of the circle and the mirror, which is exact here, so half the overshoot is left."""
    camera = np.array([0.0, 0.0, GROUND_Z + 0.9])
    axes = np.array([0.1, 0.1, 0.045])
    centre = np.array([0.1, 2.0, GROUND_Z + 0.02])
    rng = np.random.default_rng(0)
    u = rng.normal(size=(60000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    points = centre + u * axes
    facing = ((camera - points) * (u / axes)).sum(axis=1) > 0  # convex: facing the camera is seen
    points = points[facing & (points[:, 2] > GROUND_Z)]
    stereo = cloud_size(points, FLAT, camera_arm_m=camera)
    multi = cloud_size(points, FLAT, camera_arm_m=camera, views_free=lambda p: np.zeros(len(p), dtype=int),
                       views_seen=np.zeros((0, 3)))
    diameter = 2 * axes[0]
    assert stereo.length_m > diameter + 0.025  # along the view (the longer side here)
    assert multi.length_m - diameter == pytest.approx((stereo.length_m - diameter) / 2, abs=0.004)
    assert multi.width_m == pytest.approx(stereo.width_m, abs=0.002)  # across the view: seen, unchanged


def test_a_negative_mirror_run_does_not_cancel_the_circles():
    """A stray point high above a slice's front moves the mirror's line of symmetry toward the camera, so its
    run comes out negative: the back would end before T, which is seen and is rock. Each run is clipped at 0
    before the mean, so the slice keeps half the circle's run instead of none (the mean of the raw runs here)."""
    from pipeline.segmentation.footprint import _hidden_back

    s, h, s_t, h_t, _ = _flat_profile(n=2001)
    s, h = np.r_[s, s.min() + 0.01], np.r_[h, h.max() + 0.06]
    circle, mirror = _circle_run(float(h.max()), s_t, h_t, THETA), _mirror_run(s, h, s_t, h_t, THETA)
    assert mirror < 0 < circle and circle + mirror < 0
    # the same profile in every one of 16 slices across the view; the camera 10 m back, its ray grazing T at THETA
    t = np.linspace(0.0, 0.2, 16 * len(s))
    ab = np.stack([np.tile(s, 16), t], axis=1)
    camera_ab = np.array([s_t - 10.0, 0.1])
    feet = _hidden_back(ab, np.tile(h, 16), camera_ab, h_t + 10.0 * math.tan(THETA), np.array([1.0, 0.0]),
                        mirror=True)
    assert len(feet) == 16
    assert np.allclose(feet[:, 0], s_t + circle / 2, atol=0.001)
