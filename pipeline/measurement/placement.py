"""Placement: can the instrument be put on the target? Contact patch, then the arm's reach, then clearance.

Place in the flow: images -> reconstruction -> segmentation -> measurement -> TIndex -> reports; `measure_targets`
calls `place_targets` last, and reports/ writes each target's `placement` (reports/results.py) and `placeable`
(touchable and feasible). Figures and what was tried: docs/notes/placement.md.

Per target, in order, stopping at the first failure (that is the `reason`):
1. the best contact patch on the rock's points (`contact.best_patch`, its normal steadied by the pair's depth
   noise, `stereo_noise`): "no patch" (none covers the disc), "too tilted", "too rough" (`[instrument]` limits);
2. inverse kinematics of the dataset's arm model (`arm.inverse`) for the instrument's face at the patch centre
   pointing against the patch normal: "out of reach", "joint limit";
3. the clearance of each solution (`clearance.pose_clearance`); the one with the most is kept: "collision"
   when even that one is below 0.
The arm model: dataset.toml `[arm] model = NAME` (a shipped arms/NAME.toml); without one, "msl_like" for an arm
reach of 1.6 m or more, else "generic_5dof" (the rigs the rendered scenes use); results.json's `arm_model`
says which and how it was chosen.
The local vertical is the ground model's normal under the rock (+Z when the ground found is tilted).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pipeline.measurement.arm import ArmModel, ArmPose, arm_model, forward, inverse
from pipeline.measurement.clearance import SceneCloud, pose_clearance
from pipeline.measurement.contact import Instrument, Patch, StereoNoise, best_patch, candidate_patches

STANDOFF_M = 0.02
"""The approach cylinder stops this far above the contact plane, and the points under the plate (within its
radius, below this height: the patch, up to its max residual above its plane) are not obstacles."""
REASONS = ("no patch", "too tilted", "too rough", "out of reach", "joint limit", "collision")


@dataclass
class Placement:
    """The placement check of one target (arm frame, metres, radians; see the module docstring)."""

    feasible: bool
    reason: str | None
    """None when feasible, else one of REASONS."""
    patch: Patch | None = None
    joints_rad: np.ndarray | None = None
    """(5,) the solution kept (the most clearance); None before inverse kinematics succeeded."""
    pose: ArmPose | None = None
    solutions: int = 0
    """Inverse-kinematics solutions within the joint limits."""
    clearance_m: float | None = None
    obstacle: int | None = None
    """What the least clearance is to: a rock id, 0 the ground."""
    part: str | None = None
    """Which capsule: "upper arm", "forearm", "turret", "instrument"."""


def model_for(dataset) -> tuple[ArmModel, str | None]:
    """The dataset's arm model ([arm] model, else chosen by reach) and a note when chosen; DatasetError naming
    dataset.toml's arm.model when no shipped model has that name."""
    from datasets.errors import DatasetError

    arm = dataset.arm
    name = getattr(arm, "model", None)
    note = None
    if name is None:
        name = "msl_like" if arm.reach_m >= 1.6 else "generic_5dof"
        note = f"placement: no [arm] model given; the approximate {name!r} arm model was used (by reach)"
    try:
        return arm_model(name), note
    except KeyError as error:
        raise DatasetError(dataset.toml_path, "arm.model", str(error.args[0])) from None


def capsules(model: ArmModel, pose: ArmPose, contact: np.ndarray, normal: np.ndarray,
             instrument: Instrument) -> list[tuple[str, np.ndarray, np.ndarray, float]]:
    """The arm's capsules in a pose: [(part, a (3,), b (3,), radius m)], the approach cylinder last."""
    radius = instrument.contact_diameter_m / 2 + model.instrument_margin_m
    start = contact + (STANDOFF_M + radius) * normal
    end = contact + max(model.tool_length_m, STANDOFF_M + radius) * normal
    upper, fore, turret = model.radii_m
    return [("upper arm", pose.shoulder, pose.elbow, upper), ("forearm", pose.elbow, pose.wrist, fore),
            ("turret", pose.wrist, pose.turret, turret), ("instrument", start, end, radius)]


def place(points_arm: np.ndarray, vertical: np.ndarray, model: ArmModel, instrument: Instrument,
          scene: "SceneCloud | callable", noise: StereoNoise | None = None) -> Placement:
    """The placement check of one rock's points (N, 3) arm frame with the local vertical (3,).

    scene: a SceneCloud or a function returning one (built only when a target gets as far as clearance);
    noise: the pair's depth noise (`stereo_noise`), None to leave the patch's normal as pooled."""
    patch = best_patch(candidate_patches(points_arm, vertical, instrument), instrument, points_arm=points_arm,
                       vertical=vertical, noise=noise)
    if patch is None:
        return Placement(False, "no patch")
    if patch.tilt_deg > instrument.max_tilt_deg:
        return Placement(False, "too tilted", patch)
    if patch.roughness_rms_mm > instrument.max_roughness_mm:
        return Placement(False, "too rough", patch)
    ik = inverse(model, patch.centre, -patch.normal)
    if ik.reason is not None:
        return Placement(False, ik.reason, patch)
    cloud = scene() if callable(scene) else scene
    plate = instrument.contact_diameter_m / 2 + model.instrument_margin_m

    def under_the_plate(points: np.ndarray) -> np.ndarray:   # the patch itself: the plate sits on it
        offsets = points - patch.centre
        height = offsets @ patch.normal
        across = np.linalg.norm(offsets - height[:, None] * patch.normal, axis=1)
        return (height < STANDOFF_M) & (across <= plate)

    best, measured = None, {}
    for joints in ik.solutions:
        pose = forward(model, joints)
        clearance = pose_clearance(cloud, capsules(model, pose, patch.centre, patch.normal, instrument),
                                   ignore=under_the_plate, cache=measured)
        if best is None or clearance.clearance_m > best[0].clearance_m:
            best = (clearance, joints, pose)
    clearance, joints, pose = best
    feasible = clearance.clearance_m >= 0.0
    return Placement(feasible, None if feasible else "collision", patch, joints_rad=joints, pose=pose,
                     solutions=len(ik.solutions), clearance_m=clearance.clearance_m, obstacle=clearance.obstacle,
                     part=clearance.part)


def scene_points(rec) -> np.ndarray:
    """(N, 3) arm-frame points of the scene for clearance: a pair's every other pixel row and column (their
    spacing stays under the 1 cm voxels of `SceneCloud` out to the rendered scenes' ~4 m), a multi-view set's
    fused cloud."""
    if rec.cloud_points is not None:
        return rec.cloud_arrays()[0]
    from pipeline.reconstruction.types import transform_points

    points = transform_points(rec.T_arm_from_camera, np.ascontiguousarray(rec.points_camera[::2, ::2]))
    return points.reshape(-1, 3).astype(np.float64)


def stereo_noise(rec) -> StereoNoise | None:
    """The depth-noise model of a Reconstruction's pair in its arm frame (`contact.StereoNoise`); None without
    an arm frame or a baseline."""
    T = getattr(rec, "T_arm_from_camera", None)
    baseline = getattr(rec, "baseline_m", None)
    if T is None or not baseline:
        return None
    T = np.asarray(T, dtype=np.float64)
    return StereoNoise(camera_m=T[:3, 3].copy(), axis=T[:3, 2] / np.linalg.norm(T[:3, 2]),
                       focal_baseline=float(rec.intrinsics.fx) * float(baseline))


def place_targets(rec, segmentation, targets) -> list[str]:
    """Set `placement` and `seconds_placement` on each Target (pipeline.measurement.targets) from the
    segmentation's rock of the same id; returns notes for the scene (none so far: `model_for` says how the
    model was chosen). rec: the Reconstruction (its cloud and the dataset's [arm], [instrument])."""
    dataset = rec.dataset
    model, _ = model_for(dataset)
    instrument = getattr(dataset, "instrument", None) or Instrument()
    rocks = {rock.id: rock for rock in segmentation.rocks}
    ground = segmentation.ground
    built: list[SceneCloud] = []
    noise = stereo_noise(rec)

    def scene() -> SceneCloud:
        if not built:
            points = scene_points(rec)
            built.append(SceneCloud.build(points, [(r.id, r.points_arm) for r in segmentation.rocks],
                                          radius_m=model.reach_m + 0.5))
        return built[0]

    for target in targets:
        rock = rocks.get(target.id)
        if rock is None:
            continue
        points = np.asarray(rock.points_arm, dtype=np.float64)
        centre = np.nanmean(points, axis=0) if len(points) else np.zeros(3)
        vertical = np.array([0.0, 0.0, 1.0]) if ground.tilted else ground.local_normal(centre)
        started = time.perf_counter()
        target.placement = place(points, vertical, model, instrument, scene, noise)
        target.seconds_placement = time.perf_counter() - started
    return []
