"""The rock-measurement stage that reports/ calls: every segmented rock -> a Target with the fuzzy inputs.

Place in the flow: images -> reconstruction -> segmentation -> measurement -> TIndex -> reports. `measure_targets`
takes a Reconstruction and its Segmentation and gives the Targets that `fuzzy` scores and `reports` writes.
The two sizings and how they compare with the truth: docs/notes/sizing.md and docs/notes/five-point.md.

For each RockSegment (ids kept from `segment_rocks`: 1..n in raster order of each mask's first pixel):
- size by both methods: the paper's five-point method (`pipeline.measurement.five_point`, from the mask and the
  two images only) and the point cloud (`pipeline.segmentation.footprint`, footprint min-area rectangle with the
  hidden side completed);
- the centroid used for distance and orientation is the point-cloud one (the volume centroid of the exposed
  rock); the five-point centroid (triangulated C0) is kept beside it for the comparison study;
- SV from the [[science]] pixels (`pipeline.measurement.science`), others `default_sv`;
- the rigid-workspace flag from the fuzzy package's cylinder, standing on the ground found under its axis;
- the placement check (`pipeline.measurement.placement`): contact patch, the arm model's reach, clearance.

Nothing here raises for a scene's content: no rocks, a rock filling the view, rocks out of reach, a science
pixel on the ground, a failed five-point match all give valid output and a note (on the Target, or on the
returned list's `.notes` for the scene).
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from pipeline.measurement.five_point import FivePoints, FivePointSize, five_point_size, search_range
from pipeline.measurement.geometry import distance_cm, in_rigid_workspace, orientation_deg
from pipeline.reconstruction.types import Reconstruction, transform_points
from pipeline.measurement.science import assign_science
from pipeline.segmentation.segment import Segmentation
from pipeline.segmentation.footprint import CloudSize, cloud_size, pixel_size_at, seen_through_test
from pipeline.segmentation.hidden_views import OtherViews


@dataclass
class Target:
    id: int
    pixel: tuple[float, float]
    """(u, v) of C0 in the dataset's left image."""
    mask: np.ndarray
    centroid_arm_m: np.ndarray
    distance_cm: float
    orientation_deg: float
    size_five_point_cm2: float
    size_cloud_cm2: float
    length_cm: float
    width_cm: float
    height_cm: float
    sv: float
    in_rigid_workspace: bool | None
    touches_border: bool
    notes: list[str] = field(default_factory=list)
    five_points: FivePoints | None = None
    five_point: FivePointSize | None = None
    cloud: CloudSize | None = None
    centroid_five_point_arm_m: np.ndarray | None = None
    distance_five_point_cm: float = float("nan")
    orientation_five_point_deg: float = float("nan")
    pixel_count: int = 0
    beyond_reach: bool = False
    seconds_five_point: float = float("nan")
    """Wall seconds the five-point sizing of this rock took (NaN without a stereo pair); not in results.json."""
    seconds_cloud: float = float("nan")
    """Wall seconds the point-cloud sizing (`cloud_size`, with its pixel size) of this rock took."""
    sv_source: str = "default"
    """Where sv came from: "sv", "descriptors", "sv table" (pipeline.measurement.science) or "default"."""
    placement: object = None
    """pipeline.measurement.placement.Placement (contact patch, arm pose, clearance); None: not checked."""
    seconds_placement: float = float("nan")
    """Wall seconds of this rock's placement check (not in results.json)."""


class TargetList(list):
    """A list of Target with the scene's notes (`.notes`) and the rocks only the left camera sees (`.left_only`,
    `pipeline.segmentation.left_only.LeftOnlyRock`: not ranged, so not Targets)."""

    def __init__(self, targets=(), notes=None, left_only=None):
        super().__init__(targets)
        self.notes: list[str] = list(notes or [])
        self.left_only: list = list(left_only or [])


def _dataset_pixel(rec: Reconstruction, uv_left: np.ndarray) -> tuple[float, float]:
    if rec.left_from_dataset_H is None:
        return float(uv_left[0]), float(uv_left[1])
    p = np.linalg.inv(rec.left_from_dataset_H) @ np.array([uv_left[0], uv_left[1], 1.0])
    return float(p[0] / p[2]), float(p[1] / p[2])


def _cylinder_on_the_ground(segmentation: Segmentation):
    """The fuzzy package's MSL cylinder (80 cm wide, 100 cm high, 105 cm ahead) standing on the ground the
    segmentation found under its axis, not at a fixed height below the shoulder: the rule is meant for a rover
    on flat terrain, and the arm's height above the ground differs between rigs."""
    from fuzzy import WorkspaceCylinder

    default = WorkspaceCylinder()
    if segmentation.ground.tilted:
        return default
    axis = np.array([default.centre_right_m, default.centre_ahead_m, 0.0])
    z = segmentation.ground.line_parameter(axis, [0.0, 0.0, 1.0])  # the ground's height under the axis
    return dataclasses.replace(default, base_z_m=z if z is not None else 0.0)


def measure_targets(rec: Reconstruction, segmentation: Segmentation, default_sv: float = 0.0,
                    placement: bool = True) -> TargetList:
    """One Target per segmented rock, with both sizes, the arm geometry and the SV (see the module docstring).

    Parameters
    ----------
    rec : Reconstruction
        The scene: the rectified images and camera (for the five-point method), `points_camera` (H, W, 3),
        left-camera frame, metres (pixel size and free-space test), `T_arm_from_camera` (4, 4) and the
        dataset's [arm] reach and [[science]] pixels.
    segmentation : Segmentation
        From `segment_rocks` (and `refine_rock_tops`): the rocks, with their masks (H, W) and points in the
        ground model's frame, the ground model, the frame's name, the scene's notes and the left-only rocks.
    default_sv : float, optional
        The SV of a rock that holds no [[science]] pixel.
    placement : bool, optional
        Run the placement check (`pipeline.measurement.placement.place_targets`) on each target (with [arm]).

    Returns
    -------
    TargetList
        One Target per rock, in the segmentation's order. `pixel`: C0 (u, v) in the dataset's left image
        (the mask's mean pixel without a stereo pair); `centroid_arm_m` (3,): the point cloud's volume centroid,
        arm frame, metres; `distance_cm`, `orientation_deg` (degrees, + to the right of ahead) from it;
        `size_five_point_cm2` and `size_cloud_cm2`, `length_cm`, `width_cm`, `height_cm` (the point cloud's);
        `sv`; `in_rigid_workspace`; the five-point centroid's distance and orientation beside;
        `seconds_five_point`, `seconds_cloud`: the wall time of each rock's two sizings; `placement` and
        `seconds_placement` (None and NaN without an [arm] or with placement=False). Without an
        [arm] the centroid, distance and orientation are NaN and `in_rigid_workspace` None; without a stereo
        pair the five-point size is NaN. `.notes`: the segmentation's notes and this stage's, for the scene;
        `.left_only`: the segmentation's rocks only the left camera sees (not Targets).
    """
    notes = list(segmentation.notes)
    rocks = segmentation.rocks
    if not rocks:
        if not any("no rocks" in n for n in notes):
            notes.append("no rocks found above the ground")
        _, science_notes = assign_science(rec, [], default_sv)
        return TargetList([], notes + science_notes, segmentation.left_only)
    has_arm = rec.T_arm_from_camera is not None and segmentation.frame == "arm"
    if not has_arm:
        notes.append("no [arm]: distance, orientation and the workspace check are not available (NaN)")
    sv_sources: dict = {}
    svs, science_notes = assign_science(rec, rocks, default_sv, sources=sv_sources)
    notes += science_notes
    stereo = rec.right is not None and bool(rec.baseline_m)
    search = search_range(rec) if stereo else None
    if not stereo:
        notes.append("no rectified stereo pair: the five-point method is not available (NaN)")
    camera_arm = rec.T_arm_from_camera[:3, 3] if has_arm else None
    reach_cm = 100 * rec.dataset.arm.reach_m if (has_arm and rec.dataset.arm is not None) else None
    seen_through = seen_through_test(rec.points_camera, rec.T_arm_from_camera, rec.intrinsics) if has_arm else None
    # A multi-view set: the other views' depth maps bound and extend each rock's hidden back (hidden_views.py).
    others = OtherViews(rec.view_depths, rec.T_arm_from_camera) if has_arm and rec.view_depths else None
    cylinder = _cylinder_on_the_ground(segmentation) if has_arm else None

    targets = TargetList(left_only=segmentation.left_only)
    for rock in rocks:
        target_notes: list[str] = []
        five = None
        seconds_five = float("nan")
        if stereo:
            started = time.perf_counter()
            five = five_point_size(rock.mask, rec, disparity_search=search, bbox=rock.bbox)
            seconds_five = time.perf_counter() - started
            if not np.isfinite(five.disparities).all():
                failed = [name for name, d in zip(("P1", "P2", "P3", "P4", "C0"), five.disparities)
                          if not np.isfinite(d)]
                target_notes.append(f"five-point: no reliable match for {', '.join(failed)}")
        started = time.perf_counter()
        pixel_size = pixel_size_at(rec.points_camera[..., 2][rock.mask], rec.intrinsics.fx)
        seen = None if others is None else others.hidden_points(
            rock.mask, rock.points_arm, segmentation.ground, rec.points_camera[..., 2], rec.intrinsics)
        cloud = cloud_size(rock.points_arm, segmentation.ground, camera_arm_m=camera_arm, pixel_size_m=pixel_size,
                           seen_through=seen_through, measured=rock.measured,
                           views_free=None if others is None else others.free_count, views_seen=seen)
        seconds_cloud = time.perf_counter() - started
        if has_arm:
            centroid = cloud.centroid_arm_m
            dist, orient = distance_cm(centroid), orientation_deg(centroid)
            rigid = bool(in_rigid_workspace(centroid, cylinder=cylinder))
        else:
            centroid = np.full(3, np.nan)
            dist = orient = float("nan")
            rigid = None
        five_arm = None
        d5 = o5 = float("nan")
        if five is not None and has_arm and np.isfinite(five.centroid_camera_m).all():
            five_arm = transform_points(rec.T_arm_from_camera, five.centroid_camera_m)
            d5, o5 = distance_cm(five_arm), orientation_deg(five_arm)
        beyond = reach_cm is not None and dist > reach_cm
        if beyond:
            target_notes.append(f"beyond reach: {dist:.0f} cm > {reach_cm:.0f} cm")
        if rock.touches_border:
            where = "the edge of the right camera's view" if rock.cut_by_stereo_view \
                else "the image border"
            target_notes.append(f"cut by {where}: size and centroid are biased (lower bound on size)")
        c0 = five.points_px[4] if five is not None else np.argwhere(rock.mask).mean(axis=0)[::-1]
        targets.append(Target(
            id=rock.id, pixel=_dataset_pixel(rec, c0), mask=rock.mask, centroid_arm_m=centroid,
            distance_cm=dist, orientation_deg=orient,
            size_five_point_cm2=five.size_cm2 if five is not None else float("nan"),
            size_cloud_cm2=1e4 * cloud.footprint_area_m2, length_cm=100 * cloud.length_m,
            width_cm=100 * cloud.width_m, height_cm=100 * cloud.height_m, sv=svs[rock.id],
            in_rigid_workspace=rigid, touches_border=rock.touches_border, notes=target_notes,
            five_points=five.five_points if five is not None else None, five_point=five, cloud=cloud,
            centroid_five_point_arm_m=five_arm, distance_five_point_cm=d5, orientation_five_point_deg=o5,
            pixel_count=rock.pixel_count, beyond_reach=beyond, seconds_five_point=seconds_five,
            seconds_cloud=seconds_cloud, sv_source=sv_sources.get(rock.id, "default"),
        ))
    if reach_cm is not None and targets and all(t.beyond_reach for t in targets):
        notes.append(f"every rock is beyond the arm's reach ({reach_cm:.0f} cm)")
    if placement and has_arm and rec.dataset.arm is not None:
        from pipeline.measurement.placement import place_targets

        notes += place_targets(rec, segmentation, targets)
    targets.notes = notes
    return targets
