"""Clearance: how far the arm's links and the instrument's approach stay from the scene's points.

Place in the flow: images -> reconstruction -> segmentation -> measurement -> TIndex -> reports; the placement
step (`pipeline.measurement.placement`) checks each inverse-kinematics solution with `pose_clearance`.

The scene: the reconstruction's points in the arm frame (metres) within the arm's reach + 0.5 m of the
shoulder, one per 1 cm voxel, in a scipy cKDTree; the nearest point's owner is a rock id (the rock whose own
points lie within 1 cm of it) or 0, the ground. The arm: capsules (segment + radius), the upper arm, the
forearm, the turret (wrist -> turret centre), and the instrument's approach cylinder along the patch normal
(from a standoff above the contact to the turret centre; the patch's own points under the plate do not
count: `placement.py`). A capsule's clearance is the least distance from a point to its segment minus its
radius: the segment is sampled every max(`step`, radius); a point within D of the segment is within
sqrt(D^2 + step^2/4) of a sample, so the balls of radius (least sample distance + step / 2) around the samples
hold the nearest point. Clearance < 0 is a collision; one beyond FAR_M (50 cm) is reported as FAR_M. The
rover's body is not in the cloud and is not checked.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GROUND = 0
FAR_M = 0.5
"""Clearances beyond this are reported as this (a KD-tree search far from every point is the slow kind)."""
VOXEL_M = 0.01
"""The scene cloud keeps one point per 1 cm cube: clearance to the centimetre, and a far smaller tree."""


def thin_to_voxels(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """One point per voxel_m cube of points (N, 3) metres: the first in their order (deterministic), (K, 3)."""
    cells = np.floor(points / voxel_m).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    _, first = np.unique((cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2], return_index=True)
    return points[np.sort(first)]


@dataclass
class SceneCloud:
    """The points the arm may hit: (N, 3) arm frame metres and their KD-tree; the rocks' own points and ids
    (a KD-tree over all of them) to name what a point belongs to."""

    points: np.ndarray
    tree: object
    rock_tree: object = None
    rock_ids: np.ndarray | None = None

    @classmethod
    def build(cls, points_arm: np.ndarray, rocks: list[tuple[int, np.ndarray]], radius_m: float,
              voxel_m: float = VOXEL_M) -> "SceneCloud":
        """points_arm (N, 3); rocks [(id, (M, 3) its points)]; keep points within radius_m of the origin, one
        per voxel_m cube."""
        from scipy.spatial import cKDTree

        points = np.asarray(points_arm, dtype=np.float64).reshape(-1, 3)
        points = points[np.isfinite(points).all(axis=1)]
        points = points[np.einsum("ij,ij->i", points, points) <= radius_m * radius_m]
        if voxel_m > 0 and len(points):
            points = thin_to_voxels(points, voxel_m)
        rock_points = [np.asarray(p, dtype=np.float64).reshape(-1, 3) for _, p in rocks]
        rock_tree = rock_ids = None
        if sum(len(p) for p in rock_points):
            rock_ids = np.concatenate([np.full(len(p), rock_id) for (rock_id, _), p in zip(rocks, rock_points)])
            rock_tree = cKDTree(np.concatenate(rock_points))
        return cls(points=points, tree=cKDTree(points) if len(points) else None, rock_tree=rock_tree,
                   rock_ids=rock_ids)

    def owner(self, index: int) -> int:
        """The rock id of point `index` (a rock's own point within 1 cm), else 0 (the ground)."""
        if self.rock_tree is None:
            return GROUND
        distance, nearest = self.rock_tree.query(self.points[index], distance_upper_bound=0.01)
        return int(self.rock_ids[nearest]) if np.isfinite(distance) else GROUND


@dataclass(frozen=True)
class Clearance:
    """The least clearance (m; < 0: collision), which part of the arm and what it comes closest to."""

    clearance_m: float
    part: str
    obstacle: int | None
    """Rock id, 0 for the ground, None when the scene holds no point."""


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    length2 = float(ab @ ab)
    s = np.clip(((points - a) @ ab) / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(points))
    return np.linalg.norm(points - (a + s[:, None] * ab), axis=1)


def capsule_clearance(scene: SceneCloud, a, b, radius: float, step: float = 0.02, exact_within_m: float = 0.05,
                      ignore=None) -> tuple[float, int | None]:
    """(least distance of a scene point to the segment a-b (3,) minus radius, m; that point's index or None).

    Exact when the nearest point lies within exact_within_m of the segment (the balls of the module docstring,
    around the samples that can hold it); beyond, the least sample-to-point distance, at most step / 2 more
    than the exact one (a far link's clearance needs no millimetres, and its balls would hold most points).
    ignore: a function of points (K, 3) -> (K,) bool, True for points that do not count (the contact patch
    under the instrument); then only points within radius + exact_within_m are searched, and a capsule with
    none there gets that bound less step / 2 (index None)."""
    if scene.tree is None:
        return float("inf"), None
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    step = max(step, radius)   # a thick link's samples may lie further apart: the balls grow with them
    count = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
    samples = a + np.linspace(0.0, 1.0, count)[:, None] * (b - a)
    spacing = np.linalg.norm(b - a) / (count - 1)
    if ignore is not None:
        near = scene.tree.query_ball_point(samples, radius + exact_within_m)
        found = np.unique(np.concatenate([np.asarray(n, dtype=np.int64) for n in near]))
        found = found[~ignore(scene.points[found])] if len(found) else found
        if not len(found):
            return exact_within_m - spacing / 2, None
        distance = _segment_distance(scene.points[found], a, b)
        best = int(np.argmin(distance))
        return float(distance[best]) - radius, int(found[best])
    nearest, index = scene.tree.query(samples, distance_upper_bound=FAR_M + radius)
    least = int(np.argmin(nearest))
    if not np.isfinite(nearest[least]):
        return FAR_M, None
    if nearest[least] > exact_within_m:
        return float(nearest[least]) - radius, int(index[least])
    bound = float(nearest[least]) + spacing / 2 + 1e-9
    holders = samples[nearest <= bound]
    near = scene.tree.query_ball_point(holders, bound)
    found = np.unique(np.concatenate([np.asarray(n, dtype=np.int64) for n in near]))
    distance = _segment_distance(scene.points[found], a, b)
    best = int(np.argmin(distance))
    return float(distance[best]) - radius, int(found[best])


def pose_clearance(scene: SceneCloud, capsules: list[tuple], ignore=None, cache: dict | None = None) -> Clearance:
    """The least clearance over capsules [(part name, a (3,), b (3,), radius m)]; `ignore` (capsule_clearance)
    applies to the last one (the instrument's approach). cache: a dict kept across the poses of one placement
    (same scene and `ignore`): a capsule met before, the same part with the same ends and radius, is not
    searched again (the instrument's approach is the same in every inverse-kinematics solution)."""
    best, part_name, point = float("inf"), "", None
    for number, (part, a, b, radius) in enumerate(capsules):
        key = None if cache is None else (part, np.asarray(a, dtype=np.float64).tobytes(),
                                          np.asarray(b, dtype=np.float64).tobytes(), radius)
        if key is not None and key in cache:
            value, index = cache[key]
        else:
            value, index = capsule_clearance(scene, a, b, radius,
                                             ignore=ignore if number == len(capsules) - 1 else None)
            if key is not None:
                cache[key] = value, index
        if value < best:
            best, part_name, point = value, part, index
    return Clearance(best, part_name, scene.owner(point) if point is not None else None)
