"""A rock's hidden back as the other views of a multi-view set see it: carving and extending the completed back.

Place in the flow: images -> reconstruction -> segmentation -> measurement -> TIndex -> reports. `cloud_size`
(footprint.py) completes each rock's back from the reference view's grazing ray, one foot per slice along the
view (`_hidden_back`). A multi-view set has more views, each with a measured depth map (the neighbour pairs'
left views, `Reconstruction.view_depths`: plain arrays, nothing here calls reconstruction). `OtherViews` places
them in the arm frame. For a point, view v's pixel depth d against the point's depth z:

- v SEES PAST the point (free space) when d > z + margin; v measured a SURFACE there when |d - z| <= margin;
  margin = MARGIN_M + 3 sigma_z, sigma_z = z^2 SIGMA_D_PX / (f B) of that view's pair. Outside the view,
  behind it or on a pixel without depth: neither (unknown).
- Carving (`carve_runs`): each slice's completed run is walked from the grazing point T to its foot; the first
  point FOOT_HEIGHT_M above the ground that MIN_VIEWS views see past ends the rock there (a point on the ground
  itself is never seen past: the ray ends on it). One pair's wrong depth carves nothing.
- Extending (`OtherViews.hidden_points`, `extend_feet`): the other views' points that lie behind this rock as the
  reference sees it (they project into its mask and the reference's depth there is HIDDEN_M nearer), stand
  MIN_HEIGHT_M above the ground, are measured as surface by at least MIN_VIEWS other pairs (depth consistency
  across pairs) and seen past by none are the rock's hidden side that the views saw. Per slice, the
  EXTEND_PERCENTILE-th of them along the view (EXTEND_MIN_POINTS needed) moves the foot out when it is farther.
  A percentile, not the farthest point: a pair's depth is noisier than the reference's fused depth, and the
  raw union of such points widened every rock (docs/notes/multiview.md).

Without view depths (a stereo pair) nothing here runs and `cloud_size` is unchanged. The constants were set on
the tuning seeds 401, 403, 405, 407 (MIN_HEIGHT_M again with 423, 425, 427, 429); figures and what was tried:
docs/notes/multiview.md (2026-12-24), multiview-tail.md (2026-12-25).
"""
from __future__ import annotations

import numpy as np

MARGIN_M = 0.01
SIGMA_D_PX = 0.25
MIN_VIEWS = 2
FOOT_HEIGHT_M = 0.015
STEPS = 16
HIDDEN_M = 0.02
MIN_HEIGHT_M = 0.025  # 1.5 cm until 2026-12-25: lower points were mostly the pairs' noise at the rock's base
EXTEND_PERCENTILE = 90.0
EXTEND_MIN_POINTS = 10
STRIDE = 2


def pixels_of(q: np.ndarray, fx: float, fy: float, cx: float, cy: float, shape) -> tuple:
    """Camera-frame points q (N, 3), metres (z ahead) -> (u, v, inside): the nearest pixel's column and row
    (N,) int64 and (N,) bool, True where the point is ahead of the camera and its pixel inside an image of
    `shape` (H, W). The projection every free-space test here reads its depth map through."""
    ahead = q[:, 2] > 1e-6
    z = np.where(ahead, q[:, 2], 1.0)
    u = np.rint(fx * q[:, 0] / z + cx).astype(np.int64)
    v = np.rint(fy * q[:, 1] / z + cy).astype(np.int64)
    return u, v, ahead & (u >= 0) & (v >= 0) & (u < shape[1]) & (v < shape[0])


class OtherViews:
    """The other views' depth maps placed in the arm frame, with the free-space and surface tests above."""

    def __init__(self, view_depths, T_arm_from_camera: np.ndarray):
        """view_depths: `ViewDepth` records (K 3x3 px, T_view_from_camera 4x4, depth (H, W) metres, baseline_m);
        T_arm_from_camera: 4x4 of the Reconstruction's `left` camera, which their poses are given from."""
        self.T_camera_from_arm = np.linalg.inv(np.asarray(T_arm_from_camera, dtype=np.float64))
        self.views = [(np.asarray(v.T_view_from_camera, dtype=np.float64) @ self.T_camera_from_arm,
                       np.asarray(v.K, dtype=np.float64), v.depth, float(v.baseline_m)) for v in view_depths]
        self._points = None

    def tests(self, points_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For arm-frame points (N, 3), metres: (free, surface), each (N, V) bool, V the views: view v sees
        past the point / measured a surface at it (module docstring)."""
        points = np.asarray(points_arm, dtype=np.float64).reshape(-1, 3)
        free = np.zeros((len(points), len(self.views)), dtype=bool)
        surface = np.zeros_like(free)
        for column, (T, K, depth, baseline) in enumerate(self.views):
            q = points @ T[:3, :3].T + T[:3, 3]
            u, v, ok = pixels_of(q, K[0, 0], K[1, 1], K[0, 2], K[1, 2], depth.shape)
            inside = np.flatnonzero(ok)
            measured = depth[v[inside], u[inside]].astype(np.float64)
            zi = q[inside, 2]
            margin = MARGIN_M + 3.0 * zi**2 * SIGMA_D_PX / (K[0, 0] * max(baseline, 1e-9))
            with np.errstate(invalid="ignore"):
                free[inside, column] = measured > zi + margin
                surface[inside, column] = np.abs(measured - zi) <= margin
        return free, surface

    def free_count(self, points_arm: np.ndarray) -> np.ndarray:
        """(N,) int: how many views see past each arm-frame point (N, 3) (`cloud_size(views_free=...)`)."""
        return self.tests(points_arm)[0].sum(axis=1)

    def points_arm(self) -> list[np.ndarray]:
        """Each view's measured points, every STRIDE-th pixel, in the arm frame: a list of (N_v, 3) float32."""
        if self._points is None:
            self._points = []
            for T, K, depth, _ in self.views:
                v, u = np.nonzero(np.isfinite(depth[::STRIDE, ::STRIDE]))
                z = depth[v * STRIDE, u * STRIDE].astype(np.float64)
                q = np.stack([(u * STRIDE - K[0, 2]) * z / K[0, 0], (v * STRIDE - K[1, 2]) * z / K[1, 1], z], axis=1)
                back = np.linalg.inv(T)
                self._points.append((q @ back[:3, :3].T + back[:3, 3]).astype(np.float32))
        return self._points

    def hidden_points(self, mask: np.ndarray, rock_points_arm: np.ndarray, ground, reference_depth: np.ndarray,
                      intrinsics, box_margin_m: float = 0.05) -> np.ndarray:
        """The rock's hidden side as the other views measured it: (M, 3) arm-frame points (module docstring).

        mask: the rock's (H, W) bool in the reference view; rock_points_arm (..., 3): its reference points (they
        bound the search box, grown by box_margin_m); ground: the GroundModel; reference_depth: (H, W) metres,
        the reference view's depth (`points_camera[..., 2]`); intrinsics: the reference camera's."""
        own = np.asarray(rock_points_arm, dtype=np.float64).reshape(-1, 3)
        own = own[np.isfinite(own).all(axis=1)]
        if not len(own):
            return np.zeros((0, 3))
        lo, hi = own.min(axis=0) - box_margin_m, own.max(axis=0) + box_margin_m
        T_camera_from_arm = self.T_camera_from_arm
        kept = []
        for index, points in enumerate(self.points_arm()):
            near = (points[:, 0] >= lo[0]) & (points[:, 0] <= hi[0]) & (points[:, 1] >= lo[1]) & (points[:, 1] <= hi[1])
            candidates = points[near].astype(np.float64)
            candidates = candidates[ground.height(candidates) > MIN_HEIGHT_M] if len(candidates) else candidates
            if not len(candidates):
                continue
            q = candidates @ T_camera_from_arm[:3, :3].T + T_camera_from_arm[:3, 3]
            u, v, ok = pixels_of(q, intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, mask.shape)
            ok[ok] = mask[v[ok], u[ok]]
            with np.errstate(invalid="ignore"):
                ok[ok] = reference_depth[v[ok], u[ok]] < q[ok, 2] - HIDDEN_M  # behind the rock's visible face
            candidates = candidates[ok]
            if not len(candidates):
                continue
            free, surface = self.tests(candidates)
            surface[:, index] = False  # its own pair does not confirm it
            kept.append(candidates[(surface.sum(axis=1) >= MIN_VIEWS) & ~free.any(axis=1)])
        return np.concatenate(kept) if kept else np.zeros((0, 3))


def carve_runs(feet: np.ndarray, runs: np.ndarray, view: np.ndarray, across: np.ndarray, lift, count_free,
               heights_t: np.ndarray, min_views: int = MIN_VIEWS) -> np.ndarray:
    """Each slice's completed run, shortened where the other views see free space (module docstring).

    feet: (K, 2) the grazing points T as (s along `view`, t across it), metres in the local ground plane; runs:
    (K,) the completed run beyond T along `view`, metres; view, across: the unit vectors (2,) of s and t in the
    ground plane's coordinates; lift: (M, 2) ground coordinates, (M,) heights -> (M, 3) arm points; count_free:
    `OtherViews.free_count`; heights_t: (K,) the heights of T. A slice whose T is lower than FOOT_HEIGHT_M is
    left alone. Returns (K,) runs, each at most the one given: the first of STEPS points along it, FOOT_HEIGHT_M
    up, that min_views views see past ends the rock there.
    """
    runs = np.asarray(runs, dtype=np.float64).copy()
    fractions = np.arange(1, STEPS + 1) / STEPS
    test = np.flatnonzero((runs > 0) & (np.asarray(heights_t) > FOOT_HEIGHT_M))
    if not len(test):
        return runs
    s = feet[test, 0][:, None] + runs[test][:, None] * fractions[None]  # (k, STEPS)
    t = np.repeat(feet[test, 1][:, None], STEPS, axis=1)
    ab = s.reshape(-1, 1) * view + t.reshape(-1, 1) * across
    free = (count_free(lift(ab, np.full(len(ab), FOOT_HEIGHT_M))) >= min_views).reshape(len(test), STEPS)
    for row, k in enumerate(test):
        hits = np.flatnonzero(free[row])
        if len(hits):
            runs[k] = runs[k] * fractions[hits[0]]
    return runs


def extend_feet(feet: np.ndarray, view: np.ndarray, seen_ab: np.ndarray, visible_ab: np.ndarray,
                slices: int = 16) -> np.ndarray:
    """The completed feet (K, 2) moved out along `view` to where the other views saw the rock's hidden side.

    feet: ground-plane coordinates (metres) of each slice's foot; view: the unit viewing direction (2,);
    seen_ab: (M, 2) ground coordinates of `OtherViews.hidden_points`; visible_ab: (N, 2) of the reference's
    visible points, whose spread across the view / slices is the slice width. Per foot, the seen points within
    half a slice of it across the view give a far end, their EXTEND_PERCENTILE-th along the view (at least
    EXTEND_MIN_POINTS of them); the foot moves there when that is farther. Returns (K, 2).
    """
    across = np.array([-view[1], view[0]])
    half = max(float(np.ptp(visible_ab @ across)) / slices, 1e-3) / 2
    s_seen, t_seen = seen_ab @ view, seen_ab @ across
    out = np.array(feet, dtype=np.float64, copy=True)
    for k, foot in enumerate(out):
        near = np.abs(t_seen - foot @ across) <= half
        if near.sum() >= EXTEND_MIN_POINTS:
            far = float(np.percentile(s_seen[near], EXTEND_PERCENTILE))
            if far > foot @ view:
                out[k] = foot + (far - foot @ view) * view
    return out


__all__ = ["OtherViews", "carve_runs", "extend_feet", "pixels_of", "MIN_VIEWS", "SIGMA_D_PX", "FOOT_HEIGHT_M"]
