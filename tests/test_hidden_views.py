"""The hidden back carved by the other views of a multi-view set (pipeline/segmentation/hidden_views.py)."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.reconstruction.types import ViewDepth
from pipeline.segmentation import GroundModel, cloud_size
from pipeline.segmentation.hidden_views import OtherViews

GROUND_Z = -0.6
FLAT = GroundModel.plane([0, 0, 1.0], -GROUND_Z)
CAMERA = np.array([0.0, 0.0, GROUND_Z + 1.2])
CENTRE = np.array([0.1, 1.4, GROUND_Z])  # a hemisphere of radius R on the ground
R = 0.1
VIEW = (CENTRE - CAMERA)[:2] / np.linalg.norm((CENTRE - CAMERA)[:2])
CUT = 0.07  # the rock ends in a vertical face CUT beyond its centre along the view (past the grazing point)


def _visible_points(n=40000, seed=0):
    """The hemisphere's points the reference camera sees (facing it, above the ground): those of the cut rock
    too, since its face lies beyond the grazing point (about R sin(40 deg) = 0.065 m past the centre)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    points = CENTRE + R * u
    facing = ((CAMERA - points) * u).sum(axis=1) > 0
    keep = facing & (points[:, 2] > GROUND_Z) & ((points - CENTRE)[:, :2] @ VIEW <= CUT)
    return points[keep]


def _depth_map(camera, cut, f=600.0, size=(320, 240)):
    """A ViewDepth of a camera at `camera` looking at the rock, by ray casting: the ground, the hemisphere and,
    when `cut` is not None, its vertical face `cut` beyond the centre (the rock ends there). The frame of the
    Reconstruction's camera is taken as the arm frame (T_arm_from_camera = identity)."""
    width, height = size
    forward = CENTRE + np.array([0, 0, 0.05]) - camera
    z = forward / np.linalg.norm(forward)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    rotation = np.stack([x, np.cross(z, x), z])  # rows: the camera's axes in the arm frame (x right, y down)
    K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])
    u, v = np.meshgrid(np.arange(width), np.arange(height))
    rays = np.stack([(u - K[0, 2]) / f, (v - K[1, 2]) / f, np.ones_like(u, dtype=float)], axis=-1) @ rotation
    best = np.full((height, width), np.inf)

    def take(t, on_rock=True):
        nonlocal best
        t = np.where(np.isfinite(t), t, np.inf)
        points = camera + np.where(np.isfinite(t), t, 0.0)[..., None] * rays
        ok = np.isfinite(t) & (t > 0) & (points[..., 2] >= GROUND_Z - 1e-9)
        if cut is not None and on_rock:  # the sphere ends at the face
            ok &= (points - CENTRE)[..., :2] @ VIEW <= cut + 1e-9
        best = np.where(ok & (t < best), t, best)

    take((GROUND_Z - camera[2]) / rays[..., 2], on_rock=False)
    oc = camera - CENTRE
    b, c = (rays * oc).sum(-1), (oc @ oc) - R**2
    a = (rays * rays).sum(-1)
    disc = b**2 - a * c
    root = np.sqrt(np.where(disc > 0, disc, np.nan))
    for sign in (-1, 1):
        with np.errstate(invalid="ignore"):
            take(np.where(disc > 0, (-b + sign * root) / a, np.inf))
    if cut is not None:  # the vertical face, inside the sphere
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (cut - oc[:2] @ VIEW) / (rays[..., :2] @ VIEW)
        points = camera + t[..., None] * rays
        face = np.linalg.norm(points - CENTRE, axis=-1) <= R
        take(np.where(face, t, np.inf), on_rock=False)
    depth = np.where(np.isfinite(best), best, np.nan).astype(np.float32)  # rays are z = 1: t is the depth
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rotation, -rotation @ camera
    return ViewDepth("behind", K, T, depth, 1.0)


def _behind(offset):
    """A camera 1.4 m behind the rock, 1.2 m up, `offset` m to the side."""
    side = np.array([-VIEW[1], VIEW[0], 0.0])
    return CENTRE + 1.4 * np.r_[VIEW, 0.0] + offset * side + np.array([0, 0, 1.2])


def test_views_behind_carve_the_over_completed_back_to_the_true_extent():
    """The reference completes the cut rock's back as a sphere (0.2 m along the view, 0.17 m true); two views
    from behind see the ground past the face, so the feet are carved back to within 1.5 cm of the face (the
    margin: the view must see the ground at least margin past the test point)."""
    points = _visible_points()
    completed = cloud_size(points, FLAT, camera_arm_m=CAMERA)
    views = [_depth_map(_behind(offset), CUT) for offset in (-0.15, 0.15)]
    carved = cloud_size(points, FLAT, camera_arm_m=CAMERA, views_free=OtherViews(views, np.eye(4)).free_count)
    true_along = R + CUT
    assert completed.width_m == pytest.approx(2 * R, abs=0.006)  # over-completed: the sphere
    assert carved.width_m == pytest.approx(true_along, abs=0.015)
    assert carved.width_m < completed.width_m - 0.012
    assert carved.length_m == pytest.approx(completed.length_m, abs=0.005)  # across the view: unchanged


def test_views_that_see_the_whole_rock_or_nothing_change_nothing():
    """Views of the uncut hemisphere (its back is really there), or one view alone (MIN_VIEWS = 2), or views
    that measured nothing, leave the completed footprint as it is: a multi-view set's completion (the circle
    and the tangent mirror averaged) where no view sees past anything."""
    points = _visible_points()
    completed = cloud_size(points, FLAT, camera_arm_m=CAMERA, views_free=lambda q: np.zeros(len(q), dtype=int))
    whole = [_depth_map(_behind(offset), None) for offset in (-0.15, 0.15)]
    lone = [_depth_map(_behind(0.0), CUT)]
    blank = [ViewDepth("blank", v.K, v.T_view_from_camera, np.full_like(v.depth, np.nan), 1.0) for v in whole]
    for views in (whole, lone, blank):
        again = cloud_size(points, FLAT, camera_arm_m=CAMERA, views_free=OtherViews(views, np.eye(4)).free_count)
        assert again.footprint_area_m2 == pytest.approx(completed.footprint_area_m2, rel=0.01)


def test_free_test_counts_views_that_see_past_a_point():
    """A point in the air in front of the rock's face is seen past by a view from behind; a point inside the
    rock and one under the ground are not."""
    view = _depth_map(_behind(0.0), CUT)
    count = OtherViews([view, view], np.eye(4)).free_count
    air = CENTRE + np.r_[VIEW * (CUT + 0.05), 0.03]
    rock = CENTRE + np.array([0, 0, 0.03])
    under = CENTRE + np.r_[VIEW * (CUT + 0.05), -0.03]
    assert list(count(np.stack([air, rock, under]))) == [2, 0, 0]


def test_feet_move_out_to_the_hidden_side_other_views_saw_and_not_for_a_few_points():
    """A foot moves out along the view to the 90th percentile of the seen points in its slice; a slice with
    fewer than EXTEND_MIN_POINTS seen points, or seen points short of the foot, keeps its foot."""
    from pipeline.segmentation.hidden_views import EXTEND_MIN_POINTS, extend_feet

    view = np.array([0.0, 1.0])  # s = y, t = -x
    visible = np.stack([np.linspace(-0.08, 0.08, 161), np.zeros(161)], axis=1)  # slices 1 cm wide
    feet = np.array([[-0.05, 0.06], [0.0, 0.06], [0.05, 0.06]])
    rng = np.random.default_rng(1)
    beyond = np.stack([rng.uniform(-0.051, -0.049, 40), rng.uniform(0.06, 0.10, 40)], axis=1)  # slice 1: far
    few = np.stack([np.full(EXTEND_MIN_POINTS - 1, 0.0), np.full(EXTEND_MIN_POINTS - 1, 0.12)], axis=1)
    short = np.stack([np.full(20, 0.05), np.linspace(0.0, 0.05, 20)], axis=1)
    moved = extend_feet(feet, view, np.r_[beyond, few, short], visible)
    assert moved[0, 1] == pytest.approx(np.percentile(beyond[:, 1], 90))
    assert moved[0, 0] == pytest.approx(-0.05)
    assert np.array_equal(moved[1:], feet[1:])
