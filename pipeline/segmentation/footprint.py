"""The point-cloud size of one rock: its footprint rectangle on the local ground, its height, its volume centroid.

Place in the flow: images -> reconstruction -> segmentation -> measurement -> TIndex -> reports. `cloud_size` is
the point-cloud half of the measurement stage: `pipeline.measurement.targets.measure_targets` sizes every rock
with it, and `pipeline.measurement` re-exports it. It lives in segmentation/ because the size floor of
`segment_rocks` judges each cluster on the footprint its target will report, and segmentation may not import
measurement. The choices, what else was measured and the figures: docs/notes/sizing.md.

What is sized is the rock's exposed part (above the ground): the outline of its vertical projection on the local
ground (the ground model's tangent plane under the rock), that outline's minimum-area rectangle (length >= width;
length x width is the paper's "bounding area"), its height and its volume centroid; metres, in the ground model's
frame (the arm frame, or the left-camera frame when the dataset has no [arm]).

A stereo camera sees only the front and the top of a rock: the visible points alone give a footprint that is short
along the viewing direction and a centroid that sits too high and too close to the camera. `cloud_size` completes
the hidden side, in one way for the centroid and in another for the footprint (each the one that measured best
for it):

1. **Hidden side for the centroid: symmetry, carved by free space.** Per slice along the (horizontal) viewing
   direction, the points on the camera's side of the slice's highest point (its ridge; for an ellipsoid of any
   orientation the midpoint of every such chord) are reflected through it, height kept (`_mirror_about_ridge`).
   With a free-space test (`seen_through_test`, from the dense depth map), a reflected point the camera sees past
   is dropped: the rock's back stays under the rays that graze its top.
2. **Footprint.** `cv2.minAreaRect` of the outline points on the local ground: the points whose disparity was
   measured (a filled pixel beside a rock, an occlusion, takes the rock's depth and widens it), plus one foot of
   the hidden back flank per slice (`_hidden_back`: the circle tangent to the grazing ray, exact for a sphere).
   The points are pixel centres, so both sides then grow by one pixel's footprint at the rock's range (z / f).
3. **Height**: the 99th percentile of the height above the local ground (robust to a stray point).
4. **Centroid**: the volume centroid of the exposed solid taken as a height field: the points (completed) are
   binned on a ground grid (cell ~ 1/50 of the rock, >= 3 mm), each cell holds the highest point over it, holes
   inside the footprint take the nearest cell's height, and the solid between the ground and that surface is
   integrated (horizontal centroid weighted by column height, vertical centroid = sum(h^2/2) / sum(h)).

On a multi-view set each slice's run is the mean of that circle's and the tangent mirror's (`_mirror_run`: the
front profile mirrored to touch the grazing ray; docs/notes/multiview-tail.md), and the other views' depth maps carve
the feet and move them out to the hidden side they saw (`views_free`, `views_seen`; hidden_views.py). Without a
camera position (`camera_arm_m=None`) nothing is completed.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from pipeline.segmentation.ground import GroundModel
from pipeline.segmentation.hidden_views import carve_runs, extend_feet, pixels_of


@dataclass
class CloudSize:
    """The point-cloud size of one rock (`cloud_size`): metres, in the ground model's frame.

    length_m >= width_m are the sides of the footprint's minimum-area rectangle on the local ground (each grown by
    one pixel's footprint), footprint_area_m2 = length_m x width_m, height_m the 99th percentile of the height
    above the local ground.
    """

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


def _slices_along_view(ab: np.ndarray, view: np.ndarray, slices: int):
    """Ground coordinates along (s) and across (t) the unit viewing direction, the across unit vector, and each
    point's slice: `slices` equal bands across the view, so each slice runs along it."""
    across = np.array([-view[1], view[0]])
    s, t = ab @ view, ab @ across
    width = max(float(np.ptp(t)) / slices, 1e-3)
    # the point(s) at the far edge (t = t.max) belong to the last slice, not to a slice of their own
    return s, t, across, np.minimum(np.floor((t - t.min()) / width).astype(int), slices - 1)


def _running_median3(values: np.ndarray) -> np.ndarray:
    """The median of each slice's value and its two neighbours' (the ends repeated; NaN ignored): what
    wanders from one slice to the next is noise."""
    import warnings

    padded = np.r_[values[:1], values, values[-1:]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a run of three empty slices stays NaN, as it should
        return np.nanmedian(np.stack([padded[:-2], padded[1:-1], padded[2:]]), axis=0)


def _mirror_about_ridge(ab: np.ndarray, view: np.ndarray, h: np.ndarray, slices: int = 24):
    """Per slice along the viewing direction, reflect the near-side points about the slice's highest point."""
    s, t, across, index = _slices_along_view(ab, view, slices)
    count = index.max() + 1
    ridge = np.full(count, np.nan)
    for k in range(count):
        members = np.flatnonzero(index == k)
        if len(members):
            top = members[h[members] >= h[members].max() - 0.002]
            ridge[k] = s[top].mean()
    centre_s = _running_median3(ridge)[index]
    near = s < centre_s
    mirrored_s = 2 * centre_s[near] - s[near]
    return (mirrored_s[:, None] * view + t[near][:, None] * across), h[near]


def _circle_run(top: float, s_t: float, h_t: float, theta: float) -> float:
    """The grazing circle's run (metres, along the view, may be < 0) beyond the grazing point T = (s_t, h_t): the
    circle tangent to the ray (depression theta, radians) at T whose top is level with the slice's top (`top`,
    metres above the ground), ended where it turns vertical or meets the ground (`_hidden_back`)."""
    rho = max(top - h_t, 0.0) / (1.0 - math.cos(theta))
    centre_s, centre_h = s_t - rho * math.sin(theta), h_t - rho * math.cos(theta)
    if centre_h >= 0:
        return centre_s + rho - s_t
    return centre_s + math.sqrt(max(rho**2 - centre_h**2, 0.0)) - s_t


def _mirror_run(s: np.ndarray, h: np.ndarray, s_t: float, h_t: float, theta: float) -> float:
    """The tangent mirror's run (metres along the view) beyond the grazing point T = (s_t, h_t) of one slice.

    s, h: (N,) the slice's visible points, along the view and above the ground (metres); theta: the grazing ray's
    depression (radians). The slice's profile is mirrored about the vertical line s0 farthest along the view at
    which the mirror image stays under the grazing ray (the line through T at slope theta: no view of the
    reference sees rock above it) and so touches it: s0 = min_i (s_t + s_i + (h_t - h_i) / tan theta) / 2. The
    back's foot is then the mirror of the front-most point, 2 s0 - min s. Exact for any ellipsoid with a vertical
    axis, buried or not, flat or tall: each vertical section is an ellipse symmetric about a vertical line,
    tangent to the ray at T. Unlike the circle it does not read T's place along the ray, which noise moves
    (a slide of e along the ray moves a sphere's circle foot by 2.7-3.5 e at 30-25 degrees); it reads the
    front, which faces the camera, and the ray's line. Wrong where the back is not the front's mirror (cut or tilted
    rocks): `_hidden_back` averages it with the circle on multi-view sets."""
    s0 = float(np.min(s_t + s + (h_t - h) / math.tan(theta))) / 2.0
    return 2.0 * s0 - float(np.min(s)) - s_t


def _hidden_back(ab: np.ndarray, h: np.ndarray, camera_ab: np.ndarray, camera_h: float, view: np.ndarray,
                 slices: int = 16, min_points: int = 5, carve=None, mirror: bool = False) -> np.ndarray:
    """The foot of the hidden back flank: one point (2,) in the local ground plane's coordinates per slice along
    the viewing direction; (K, 2), empty (0, 2) when nothing can be said.

    `ab`, `h`: the points' ground coordinates (N, 2) and heights above the ground (N,), metres; `camera_ab`,
    `camera_h`: the camera's; `view`: the unit viewing direction in the ground plane. A slice needs `min_points`.

    In each slice the farthest visible point T is where the camera's ray grazes the rock. The hidden flank beyond
    T is taken as the circle tangent to that ray at T (slope = the ray's depression angle theta) whose top is
    level with the slice's highest point H: radius rho = (H - h_T) / (1 - cos theta), the curvature the visible
    profile has between its top and T. The flank ends where that circle turns vertical (rho (1 - sin theta)
    beyond T) or meets the ground, whichever comes first, and never beyond the point where the grazing ray meets
    the ground (the camera sees the ground there). A running median over three slices of that run keeps one
    slice's noise out of the rectangle, which takes the farthest slice. Exact for a sphere, buried or not; short
    for a dome flatter than a sphere, whose top is curved less than its flank (docs/notes/sizing.md). `carve`
    (multi-view sets): (feet (K, 2) of T as (s, t), runs (K,), view, across, heights of T (K,)) -> runs (K,),
    shortened where other views see free space (`hidden_views.carve_runs`); None: the runs as completed.
    `mirror` (multi-view sets): each run is the mean of the circle's and the tangent mirror's (`_mirror_run`),
    each clipped at 0 first, then capped the same way; False: the circle alone (stereo pairs).
    """
    s, t, across, index = _slices_along_view(ab, view, slices)
    camera_s, camera_t = float(camera_ab @ view), float(camera_ab @ across)
    feet, runs, heights_t = [], [], []
    for k in range(index.max() + 1):
        members = np.flatnonzero(index == k)
        if len(members) < min_points:
            continue
        last = members[np.argmax(s[members])]
        s_t = s[last]
        h_t = float(h[last])
        top = float(h[members].max())
        theta = math.atan2(camera_h - h_t, math.hypot(s_t - camera_s, t[last] - camera_t))
        if theta < math.radians(2.0):  # a camera level with the rock sees nothing of its back
            continue
        run = _circle_run(top, s_t, h_t, theta)
        if mirror:  # each run is a distance beyond T, where the rock still is: neither may count below 0
            run = 0.5 * (max(run, 0.0) + max(_mirror_run(s[members], h[members], s_t, h_t, theta), 0.0))
        run = min(max(run, 0.0), h_t / math.tan(theta))
        feet.append((s_t, t[last]))
        runs.append(run)
        heights_t.append(h_t)
    if not feet:
        return np.zeros((0, 2))
    runs = _running_median3(np.asarray(runs))
    feet = np.asarray(feet)
    if carve is not None:
        runs = carve(feet, runs, view, across, np.asarray(heights_t))
    return (feet[:, 0] + runs)[:, None] * view + feet[:, 1][:, None] * across


def _back_feet(ab, h, camera_ab, camera_h, view, plane, views_free, views_seen) -> np.ndarray:
    """`_hidden_back`'s feet (K, 2), carved by `views_free` and moved out to `views_seen` when they are given
    (multi-view sets, hidden_views.py; their runs also average in the tangent mirror). plane: (origin (3,),
    frame (2, 3), normal (3,)) of the local ground, so ground coordinates and heights can be lifted back to the
    points' frame for the other views' tests."""
    if views_free is None and views_seen is None:
        return _hidden_back(ab, h, camera_ab, camera_h, view)
    origin, frame, _ = plane
    lift = functools.partial(lift_to_points, plane)
    carve = None
    if views_free is not None:
        def carve(feet, runs, along, across, heights_t):
            """`_hidden_back`'s carve hook: hidden_views.carve_runs with this rock's plane and views."""
            return carve_runs(feet, runs, along, across, lift, views_free, heights_t)
    feet = _hidden_back(ab, h, camera_ab, camera_h, view, carve=carve, mirror=True)
    if views_seen is not None and len(views_seen) and len(feet):
        seen_ab = (np.asarray(views_seen, dtype=np.float64).reshape(-1, 3) - origin) @ frame.T
        feet = extend_feet(feet, view, seen_ab, ab)
    return feet


def pixel_size_at(depths: np.ndarray, fx: float) -> float:
    """A pixel's footprint (metres) at a rock's range: z / f, z the median of the finite `depths` (0: none)."""
    depths = np.asarray(depths, dtype=np.float64)
    depths = depths[np.isfinite(depths)]
    return float(np.median(depths)) / fx if len(depths) else 0.0


def lift_to_points(plane: tuple, ground_ab: np.ndarray, heights: np.ndarray) -> np.ndarray:
    """(M, 2) local-ground coordinates and (M,) heights -> (M, 3) points; plane = (origin (3,), frame (2, 3),
    normal (3,)) of the local ground, in the points' frame (metres)."""
    origin, frame, normal = plane
    return origin + ground_ab @ frame + np.multiply.outer(heights, normal)


def seen_through_test(points_camera: np.ndarray, T_arm_from_camera: np.ndarray, intrinsics,
                      tolerance_m: float = 0.01):
    """A callable for `cloud_size(seen_through=...)`: for arm-frame points (N, 3), True where the left camera
    sees past the point (its pixel's measured depth is more than `tolerance_m` beyond it), i.e. the point is in
    free space. Points outside the image, behind the camera or on pixels without depth are not free (unknown)."""
    T_camera_from_arm = np.linalg.inv(np.asarray(T_arm_from_camera, dtype=np.float64))
    depth = points_camera[..., 2]
    height, width = depth.shape

    def seen_through(points_arm: np.ndarray) -> np.ndarray:
        q = np.asarray(points_arm, dtype=np.float64) @ T_camera_from_arm[:3, :3].T + T_camera_from_arm[:3, 3]
        free = np.zeros(len(q), dtype=bool)
        u, v, inside = pixels_of(q, intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, (height, width))
        measured = depth[v[inside], u[inside]]
        free[inside] = np.isfinite(measured) & (measured > q[inside, 2] + tolerance_m)
        return free

    return seen_through


def cloud_size(points_arm, ground: GroundModel, *, camera_arm_m=None, complete_hidden: bool = True,
               pixel_size_m: float = 0.0, seen_through=None, measured=None, views_free=None,
               views_seen=None) -> CloudSize:
    """Size one rock from its points: footprint rectangle on the local ground, height, volume centroid.

    The hidden side is completed as the module docstring says (choices and figures: docs/notes/sizing.md).

    points_arm: (N, 3) metres in the ground model's frame (the arm frame, +Z up; the left-camera frame without
    [arm]); rows with a non-finite coordinate are dropped. ground: the segmentation's GroundModel; heights are
    taken above it, the footprint drawn on its tangent plane under the points' median.
    camera_arm_m: (3,) the left camera's centre in that frame (which side is hidden); None: nothing completed.
    complete_hidden: False sizes the visible points alone (short along the view).
    pixel_size_m: one pixel's footprint at the rock's range (z / f, `pixel_size_at`), added to both sides of
    the rectangle; 0: none.
    seen_through: a free-space test (`seen_through_test`): (M, 3) points -> (M,) bool, True where the camera
    sees past the point; it carves the side completed for the centroid. None: no carving.
    measured: (N,) bool, True where the disparity was measured (not filled); the outline then uses only those,
    when there are >= 20 and >= 30 % of the finite points.
    views_free, views_seen: multi-view sets (hidden_views.py): `OtherViews.free_count` and
    `OtherViews.hidden_points` (M, 3), same frame; the back's feet are carved and moved out by them. None (a
    stereo pair): the reference's completion only.

    Returns a CloudSize: length_m >= width_m, footprint_area_m2, height_m (99th percentile above the local
    ground), centroid_arm_m (3,) (the exposed part's volume centroid), rectangle_arm_m (4, 3) (corners on the
    local ground), all in the frame of `points_arm`; completed (True when the hidden side was completed).
    Raises ValueError for fewer than 3 finite points.
    """
    import cv2
    from scipy.ndimage import binary_fill_holes, distance_transform_edt

    points = np.asarray(points_arm, dtype=np.float64).reshape(-1, 3)
    finite = np.isfinite(points).all(axis=1)
    points = points[finite]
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

    use = np.ones(len(points), dtype=bool)
    if measured is not None:
        flags = np.asarray(measured, dtype=bool).reshape(-1)[finite]
        if flags.sum() >= max(20, 0.3 * len(flags)):
            use = flags
    outline_points = ab[use]

    completed = False
    if complete_hidden and camera_arm_m is not None and h.max() > 0:
        camera = np.asarray(camera_arm_m, dtype=np.float64)
        camera_ab = (camera - origin) @ frame.T
        camera_h = float((camera - origin) @ normal)
        view = ab[use].mean(axis=0) - camera_ab
        if np.linalg.norm(view) > 1e-9:
            view = view / np.linalg.norm(view)
            outline_points = np.r_[outline_points, _back_feet(ab[use], h[use], camera_ab, camera_h, view,
                                                              (origin, frame, normal), views_free, views_seen)]
            hidden_ab, hidden_h = _mirror_about_ridge(ab, view, h)
            if seen_through is not None and len(hidden_ab):
                # Free-space carving: a completed point the camera sees past (its view ray passes the point at
                # its height and ends farther away, on the ground behind the rock) is not rock. Tested at the
                # point itself: its foot on the ground is almost never seen past (the ray to the foot ends at
                # the foot), so testing the feet carves next to nothing (see docs/notes/sizing.md).
                lifted = lift_to_points((origin, frame, normal), hidden_ab, hidden_h)
                keep = ~np.asarray(seen_through(lifted), dtype=bool)
                hidden_ab, hidden_h = hidden_ab[keep], hidden_h[keep]
            ab, h = np.r_[ab, hidden_ab], np.r_[h, hidden_h]
            completed = True

    rect = cv2.minAreaRect(outline_points.astype(np.float32))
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
