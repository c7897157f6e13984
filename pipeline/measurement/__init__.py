"""Measurement: each rock's size (two ways), distance, orientation and science value (stage 3 of the flow).

Place in the flow: images -> reconstruction -> segmentation -> measurement -> TIndex -> reports.
`measure_targets` (`targets.py`) turns a Segmentation into Targets: the paper's five-point size
(`five_point.py`, Figure 2), the point cloud's footprint (`pipeline.segmentation.footprint`, re-exported here:
the segmentation's size floor needs it first), the arm geometry (`geometry.py`) and the SV of each rock's
[[science]] entry (`science.py`) and, last, the placement check (`placement.py`: the contact patch of
`contact.py`, the arm model and its kinematics of `arm.py`, the clearance of `clearance.py`). `study.py`
compares the sizing methods with the truth. Records: docs/notes/five-point.md, docs/notes/sizing.md and
docs/notes/placement.md.
"""
from pipeline.measurement.arm import ArmModel, ArmPose, IkResult, arm_model, forward, inverse, read_arm_model
from pipeline.measurement.clearance import Clearance, SceneCloud, pose_clearance
from pipeline.measurement.contact import Patch, best_patch, candidate_patches, fit_plane
from pipeline.measurement.five_point import (FivePoints, FivePointSize, five_point_size, match_along_epipolar,
                                             select_five_points)
from pipeline.measurement.geometry import distance_cm, in_rigid_workspace, orientation_deg
from pipeline.measurement.placement import Placement, place, place_targets
from pipeline.measurement.science import assign_science
from pipeline.measurement.study import (evaluate_multiview, evaluate_rendered, evaluate_scene, match_by_centroid,
                                        match_by_labels, rendered_stereo_scenes, sizing_study, target_row)
from pipeline.measurement.targets import Target, TargetList, measure_targets
from pipeline.segmentation.footprint import CloudSize, cloud_size

__all__ = [
    "measure_targets", "Target", "TargetList", "FivePoints", "FivePointSize", "five_point_size",
    "select_five_points", "match_along_epipolar", "distance_cm", "orientation_deg", "in_rigid_workspace",
    "assign_science", "sizing_study", "target_row", "match_by_labels", "match_by_centroid", "evaluate_scene",
    "evaluate_rendered", "evaluate_multiview", "rendered_stereo_scenes", "CloudSize", "cloud_size",
    "ArmModel", "ArmPose", "IkResult", "arm_model", "read_arm_model", "forward", "inverse", "Patch", "fit_plane",
    "candidate_patches", "best_patch", "SceneCloud", "Clearance", "pose_clearance", "Placement", "place",
    "place_targets",
]
