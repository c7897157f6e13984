"""The results.json format that `touchability run` writes for each dataset, and its checker.

The format is `FORMAT` below (its fields, units, frames and what null means); `validate` holds a file to it.
What the reports stage of the flow (images -> reconstruction -> segmentation -> measurement -> TIndex ->
reports) writes for each dataset; see docs/notes/end-to-end.md.
"""
from __future__ import annotations

import math
from collections.abc import Mapping

SCHEMA = "touchability.results/1"

FORMAT = """```
{"schema": "touchability.results/1",
 "dataset": NAME, "arm_reach_m": R | null,
 "scored": bool, "reason": null | "why nothing was scored (no [arm] section...)",
 "approximate": bool,              # geometry rests on nominal parameters (raw pair rectified from features)
 "notes": [str],                   # what the stages had to say (holes, rocks cut by the image border, ...)
 "settings": {"threshold": 80.0, "default_sv": 0.0, "sizing": "cloud" | "five-point",
              "rules": {"file", "sha256"}},  # rules: only with `run --rules FILE` (the rule file scored with)
 "versions": {"touchability": ..., "numpy": ..., ...},
 "segments": [{"id", "pixel": [u, v], "area_px", "touches_border"}],   # every rock segmented
 "left_only": [{"id": "L1", "pixel", "area_px", "touches_border",      # optional: rocks only the left camera
                "foot_arm_m": [x, y, z] | null, "distance_cm", "width_cm"}],  # sees (pipeline.segmentation.left_only);
                                                   # never ranked or scored: no range, only the ground point
                                                   # under the mask's lowest pixel and the width across the view
 "targets": [{"id", "pixel": [u, v], "centroid_arm_m": [x, y, z], "distance_cm", "orientation_deg",
              "size_cm2", "size_five_point_cm2", "size_cloud_cm2", "length_cm", "width_cm", "height_cm",
              "sv", "tindex", "rank", "touchable", "in_rigid_workspace",
              "size_method": "cloud" | "five-point",   # the sizing that fed size_cm2 (settings.sizing unless
                                                       # it failed for this rock: then the other, with a note)
              "reason": null | "beyond reach" | ..., "touches_border": bool, "notes": [str],
              "distance_five_point_cm", "orientation_five_point_deg",  # from the five-point C0 (null if unmatched)
              "pixel_count",                                          # the rock's pixels in the left image
              "sv_source": "sv" | "descriptors" | "sv table" | "default",  # only in a dataset where descriptors
                                                  # (--sv-rules) or --sv-table gave some SV (reports/science_values.py)
              "size_cm2_interval", "size_five_point_cm2_interval", "distance_cm_interval",  # [low, high] | null:
              "orientation_deg_interval", "height_cm_interval", "tindex_interval",  # 5 %, 95 % quantiles of draws
              "p_touchable", "p_rank1",        # share of the draws with tindex > threshold / with the top tindex
              "truth": null | {"id", "area_cm2", "length_cm", "width_cm", "height_cm", "distance_cm",
                               "orientation_deg", "sv"},          # rendered scenes: the matched truth rock
              "placement": null | {"feasible": bool, "reason": null | "no patch" | "too tilted" |
                 "too rough" | "out of reach" | "joint limit" | "collision",   # the first check that failed
                 "contact_arm_m": [x, y, z], "normal_arm": [nx, ny, nz],    # the contact patch (null: none)
                 "tilt_deg", "roughness_mm", "roughness_max_mm", "coverage",  # RMS and max residual; 0..1 of disc
                 "clearance_cm", "obstacle": rock id | "ground" | null, "arm_part",  # least clearance, to what
                 "joints_deg": [5] | null, "solutions"},  # the pose kept; inverse-kinematics solutions in limits
              "placeable": bool}],                        # touchable and placement feasible
 "arm_model": {"name", "approximate", "chosen_by": "dataset.toml" | "reach"}}  # with [arm] and targets
```
`placement` is pipeline/measurement/placement.py's check (reports/placement.py writes it): the patch's fields
are filled once a patch was found, `clearance_cm` and `joints_deg` once the arm reaches it.
Units: cm, cm^2, degrees, percent (tindex), metres for `centroid_arm_m` and `arm_reach_m`. Frames: the arm
frame of datasets/README.md. `size_cm2` is the size the fuzzy system was given (`settings.sizing`). rank 1 is the
most touchable; touchable means tindex > settings.threshold (the paper's rule, on the point estimate; p_touchable
says how solid that is). A value that could not be measured is null.
No timestamps: the same inputs and settings give a byte-identical file (run times go to timings.json).
"""
"""results.json, field by field (the docs of the format; `validate` checks it)."""

TARGET_FIELDS: tuple[str, ...] = (
    "id", "pixel", "centroid_arm_m", "distance_cm", "orientation_deg", "size_cm2", "size_five_point_cm2",
    "size_cloud_cm2", "length_cm", "width_cm", "height_cm", "sv", "tindex", "rank", "touchable",
    "in_rigid_workspace",
)
TOP_FIELDS: tuple[str, ...] = ("schema", "dataset", "arm_reach_m", "scored", "reason", "approximate", "notes",
                               "settings", "versions", "segments", "targets")
SIZINGS = ("cloud", "five-point")


class ResultsSchemaError(ValueError):
    """A results.json that breaks the format above; the message lists every problem found."""


def clean_number(value, digits: int = 4):
    """A float rounded for the file (stable text, no spurious 1e-17 noise), or None where it is NaN/inf/None."""
    if value is None:
        return None
    value = float(value)
    if not math.isfinite(value):
        return None
    rounded = round(value, digits)
    return 0.0 if rounded == 0 else rounded  # no "-0.0"


def validate(results: Mapping) -> None:
    """Raise ResultsSchemaError unless `results` follows the format of this module's docstring."""
    problems: list[str] = []
    missing = [name for name in TOP_FIELDS if name not in results]
    if missing:
        problems.append(f"missing top-level fields {missing}")
    if results.get("schema") not in (None, SCHEMA) and "schema" in results:
        problems.append(f"schema is {results.get('schema')!r}, expected {SCHEMA!r}")
    if not isinstance(results.get("dataset"), str) or not results.get("dataset"):
        problems.append("dataset must be a non-empty string")
    settings = results.get("settings") or {}
    threshold = settings.get("threshold")
    if settings.get("sizing") not in SIZINGS:
        problems.append(f"settings.sizing must be one of {SIZINGS}")
    if not isinstance(threshold, (int, float)):
        problems.append("settings.threshold must be a number")
    targets = results.get("targets")
    if not isinstance(targets, list):
        problems.append("targets must be a list")
        targets = []
    if targets and not results.get("scored"):
        problems.append("targets listed but scored is false")
    if not results.get("scored") and not results.get("reason"):
        problems.append("scored is false but no reason is given")
    if results.get("scored") and not _positive(results.get("arm_reach_m")):
        problems.append("arm_reach_m must be a positive number when scored")
    ids = []
    for index, target in enumerate(targets):
        where = f"targets[{index}]"
        absent = [name for name in TARGET_FIELDS if name not in target]
        if absent:
            problems.append(f"{where}: missing {absent}")
            continue
        ids.append(target["id"])
        if not (isinstance(target["pixel"], list) and len(target["pixel"]) == 2):
            problems.append(f"{where}.pixel must be [u, v]")
        centroid = target["centroid_arm_m"]
        if not (isinstance(centroid, list) and len(centroid) == 3 and all(_finite(c) for c in centroid)):
            problems.append(f"{where}.centroid_arm_m must be three finite numbers")
        for name in ("distance_cm", "orientation_deg", "size_cm2", "sv", "tindex"):
            if not _finite(target[name]):
                problems.append(f"{where}.{name} must be a finite number (it was scored)")
        for name in ("size_five_point_cm2", "size_cloud_cm2", "length_cm", "width_cm", "height_cm"):
            if target[name] is not None and not _finite(target[name]):
                problems.append(f"{where}.{name} must be a number or null")
        if _finite(target["tindex"]) and not 0.0 <= target["tindex"] <= 100.0:
            problems.append(f"{where}.tindex {target['tindex']} is outside 0..100 %")
        if not isinstance(target["touchable"], bool) or not isinstance(target["in_rigid_workspace"], bool):
            problems.append(f"{where}: touchable and in_rigid_workspace must be true/false")
        elif _finite(target["tindex"]) and isinstance(threshold, (int, float)):
            # tindex is rounded for the file; touchable was decided on the unrounded value.
            if target["touchable"] != (target["tindex"] > threshold) and abs(target["tindex"] - threshold) > 0.01:
                problems.append(f"{where}.touchable disagrees with tindex {target['tindex']} > {threshold}")
        _check_uncertainty(target, where, problems)
        if _finite(target["size_cm2"]):
            method = target.get("size_method", settings.get("sizing"))
            chosen = target["size_cloud_cm2"] if method == "cloud" else target["size_five_point_cm2"]
            if chosen is None or abs(chosen - target["size_cm2"]) > 1e-6:
                problems.append(f"{where}.size_cm2 is not the {method} size")
    for index, target in enumerate(targets):
        problems += _placement_problems(target, f"targets[{index}]")
    left_only = results.get("left_only", [])
    if not isinstance(left_only, list):
        problems.append("left_only must be a list")
    else:
        for index, rock in enumerate(left_only):
            absent = [name for name in ("id", "pixel", "area_px", "distance_cm", "width_cm") if name not in rock]
            if absent:
                problems.append(f"left_only[{index}]: missing {absent}")
    if len(set(map(str, ids))) != len(ids):
        problems.append("target ids repeat")
    ranks = sorted(t.get("rank") for t in targets if isinstance(t.get("rank"), int))
    if len(ranks) != len(targets) or ranks != list(range(1, len(targets) + 1)):
        problems.append(f"ranks must be 1..{len(targets)} each once, got {ranks}")
    else:
        by_rank = sorted(targets, key=lambda t: t["rank"])
        tindex = [t.get("tindex") for t in by_rank]
        if all(_finite(v) for v in tindex) and any(a < b - 1e-9 for a, b in zip(tindex, tindex[1:])):
            problems.append("rank order does not follow tindex (rank 1 must have the highest)")
    if problems:
        raise ResultsSchemaError(f"{results.get('dataset', '?')}: results.json: " + "; ".join(problems))


def _check_uncertainty(target: Mapping, where: str, problems: list[str]) -> None:
    """The optional uncertainty fields: intervals [low <= high] or null, probabilities in 0..1."""
    for name in ("size_cm2_interval", "size_five_point_cm2_interval", "distance_cm_interval",
                 "orientation_deg_interval", "height_cm_interval", "tindex_interval"):
        bounds = target.get(name)
        if bounds is not None and not (isinstance(bounds, list) and len(bounds) == 2 and all(map(_finite, bounds))
                                       and bounds[0] <= bounds[1]):
            problems.append(f"{where}.{name} must be [low, high] with low <= high, or null")
    for name in ("p_touchable", "p_rank1"):
        value = target.get(name)
        if value is not None and not (_finite(value) and 0.0 <= value <= 1.0):
            problems.append(f"{where}.{name} must be a probability in 0..1, or null")


def _placement_problems(target: Mapping, where: str) -> list[str]:
    """What is wrong with a target's optional `placement` and `placeable` (the format above)."""
    if "placement" not in target:
        return []
    from pipeline.measurement.placement import REASONS

    placement, problems = target["placement"], []
    if placement is None:
        return [] if not target.get("placeable") else [f"{where}.placeable is true without a placement"]
    if not isinstance(placement, Mapping) or not isinstance(placement.get("feasible"), bool):
        return [f"{where}.placement must be an object with feasible true/false"]
    reason = placement.get("reason")
    if placement["feasible"] != (reason is None) or (reason is not None and reason not in REASONS):
        problems.append(f"{where}.placement.reason {reason!r} disagrees with feasible or is not one of "
                        f"{REASONS}")
    if placement["feasible"] and not (_finite(placement.get("clearance_cm")) and placement["clearance_cm"] >= 0):
        problems.append(f"{where}.placement is feasible without a clearance >= 0")
    if target.get("placeable") != (bool(target.get("touchable")) and placement["feasible"]):
        problems.append(f"{where}.placeable must be touchable and placement.feasible")
    return problems


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _positive(value) -> bool:
    return _finite(value) and value > 0
