"""Benchmark "placement": the contact patch's tilt and roughness against the rendered truth, and its speed.

Scenes, split by seed: the tuning half is the four shipped rendered stereo scenes (seeds 101, 103, 201, 202,
datasets/rendered) and 24 rendered at bench time (seeds 115-118 and 127-134, rover rig; 215-218 and 227-234,
bench rig; the 16 of 127-134 and 227-234 added 2026-12-25); the checking half is 24 rendered at bench time
from seeds 111-114 and 119-126 (rover) and 211-214 and 219-226 (bench). The first eight checking seeds
(111-114, 211-214) are also reported alone (`checking_first_eight`). Each goes through the dense SGBM route
(`reconstruct`, `segment_rocks`, `refine_rock_tops`, `measure_targets`); targets are matched to truth rocks by
labels.png.

Truth at the chosen patch. The renderer's rocks are analytic (datasets/scene.py Rock: the surface r(u) u in the
rock's frame), so the scene is rebuilt from its seed (`build_scene`) and, over the patch's disc (the contact
diameter, on the measured plane, a 1.5 mm grid), each line along the measured normal meets the true surface
(`_true_patch`: the first crossing coming down the normal): the true patch's points, fitted with the same
robust plane (`contact.fit_plane`). Figures:
- normal error: the angle between the measured and the true patch plane's normals (degrees); also against the
  true surface normal at the contact point itself (gradient of |q| - r(q/|q|)) and against the rendered mesh's
  patch (the triangles the images were rendered from, by Open3D ray casting: what the cameras saw);
- tilt error: |measured tilt - true tilt| from the same local vertical;
- roughness error: measured RMS residual minus the true patch's RMS residual (mm).
Each over every matched target with a patch, and over those within the arm's reach (`in_reach`: the ones a
placement is checked for).
The tuning half chooses the coverage a patch needs (`min_coverage`, of COVERAGES) by the least 90th percentile
of the normal error; the checking half is reported with that choice (and with the shipped default).

Speed, side by side in one run: per target, `place` (patch, inverse kinematics, clearance) with the scene's
cloud built, best of 3, median and max over targets; the cloud's build once per scene; and the measurement stage
per scene with and without the placement check (best of 3 each) and their ratio. The 1-minute load average at
the end is recorded. Measures the measurement stage of the flow (images -> reconstruction -> segmentation ->
measurement -> TIndex -> reports); figures in docs/notes/placement.md.
"""
from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np

from reports.benchmarks.rocks import held_out_scene

ROOT = Path(__file__).resolve().parents[2]
TUNING = (("rover-stereo-a", 101, 2.3, 10), ("rover-stereo-b", 103, 2.3, 8), ("bench-stereo-a", 201, 1.0, 9),
          ("bench-stereo-b", 202, 1.0, 7))
# rendered at bench time, (name, seed, reach_m, rocks) by the held-out scenes' rig rule (rocks.held_out_scene)
TUNING_RENDERED = tuple(held_out_scene(s) for s in (*range(115, 119), *range(127, 135), *range(215, 219),
                                                   *range(227, 235)))
CHECKING = tuple(held_out_scene(s) for s in (*range(111, 115), *range(119, 127), *range(211, 215), *range(219, 227)))
FIRST_CHECKING = {held_out_scene(s)[0] for s in (*range(111, 115), *range(211, 215))}
COVERAGES = (0.5, 0.6, 0.7, 0.8, 0.9)


def _angle_deg(a, b) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(np.dot(a, b))))))


def _rock_frame(rock, points_world: np.ndarray) -> np.ndarray:
    return (points_world - rock.centre) @ rock.rotation


def _outside(rock, points_world: np.ndarray) -> np.ndarray:
    """|q| - r(q/|q|) (m): > 0 outside the rock's true surface."""
    q = _rock_frame(rock, points_world)
    norm = np.linalg.norm(q, axis=1)
    return norm - rock.radius(q / np.maximum(norm, 1e-12)[:, None])


def _disc(centre_w, normal, radius, step=0.0015) -> np.ndarray:
    """(K, 3) points of a grid of `step` over the disc (centre, across the unit normal, radius)."""
    from pipeline.measurement.contact import plane_basis

    e1, e2 = plane_basis(normal)
    ticks = np.arange(-radius, radius + 1e-9, step)
    gx, gy = np.meshgrid(ticks, ticks)
    inside = gx**2 + gy**2 <= radius**2
    return centre_w + gx[inside][:, None] * e1 + gy[inside][:, None] * e2


def _true_patch(rock, centre_w, normal, radius, reach=0.04, step=0.001):
    """(points (K, 3) world) of the true surface over the disc: per grid line along -normal from `reach` above
    the disc to `reach` below, the first crossing into the rock (what a plate coming down the normal meets),
    bracketed on `step` samples and bisected. Lines that start inside or never enter are left out.

    Until 2026-12-25 each line was bisected between its two ends, and a line was kept only when the one above
    was outside and the one below inside: on thin rocks, at rims and over ridges the line below left the rock
    again, so the truth held only part of the disc (docs/notes/placement.md)."""
    base = _disc(centre_w, normal, radius)
    heights = np.arange(reach, -reach - step / 2, -step)
    outside = np.stack([_outside(rock, base + h * normal) > 0 for h in heights], 1)   # (K, steps)
    entering = outside[:, :-1] & ~outside[:, 1:]
    valid = outside[:, 0] & entering.any(axis=1)
    first = np.argmax(entering, axis=1)
    high, low = heights[first], heights[first + 1]
    for _ in range(30):
        middle = (low + high) / 2
        out = _outside(rock, base + middle[:, None] * normal) > 0
        high = np.where(out, middle, high)
        low = np.where(out, low, middle)
    return (base + ((low + high) / 2)[:, None] * normal)[valid]


def _point_normal(rock, point_w) -> np.ndarray:
    """The true surface's unit normal (world) at the point's radial projection onto the rock."""
    q = _rock_frame(rock, point_w[None])[0]
    u = q / np.linalg.norm(q)
    surface = rock.centre + rock.rotation @ (u * rock.radius(u[None])[0])
    h = 1e-4
    gradient = np.array([(_outside(rock, (surface + h * d)[None]) - _outside(rock, (surface - h * d)[None]))[0]
                         for d in np.eye(3)]) / (2 * h)
    return gradient / np.linalg.norm(gradient)


def _mesh_patch(raycaster, labels, rock_id, centre_w, normal, radius):
    """(points (K, 3) world) of the rendered mesh of rock `rock_id` over the disc, cast along -normal."""
    import open3d as o3d

    origins = _disc(centre_w, normal, radius) + 0.05 * normal
    rays = np.concatenate([origins, np.repeat(-normal[None], len(origins), 0)], 1).astype(np.float32)
    hit = raycaster.cast_rays(o3d.core.Tensor(rays))
    t = hit["t_hit"].numpy()
    primitive = hit["primitive_ids"].numpy()
    ok = np.isfinite(t) & (primitive != o3d.t.geometry.RaycastingScene.INVALID_ID)
    ok[ok] &= labels[primitive[ok]] == rock_id
    return origins[ok] - t[ok][:, None] * normal


def _scene_rows(dataset, spec, half: str) -> tuple[list[dict], dict]:
    import cv2

    from datasets.render import Renderer
    from datasets.scene import build_scene
    from pipeline.measurement import match_by_labels, measure_targets
    from pipeline.measurement.contact import best_patch, candidate_patches, fit_plane
    from pipeline.measurement.placement import model_for, place, scene_points, stereo_noise
    from pipeline.measurement.clearance import SceneCloud
    from pipeline.reconstruction import reconstruct
    from pipeline.segmentation import refine_rock_tops, segment_rocks

    rec = reconstruct(dataset)
    seg = segment_rocks(rec)
    rec, seg = refine_rock_tops(rec, seg)
    timing = {}
    for flag in (False, True):
        best = math.inf
        for _ in range(3):
            started = time.perf_counter()
            targets = measure_targets(rec, seg, placement=flag)
            best = min(best, time.perf_counter() - started)
        timing["measure_with_placement_s" if flag else "measure_s"] = best
    model, _ = model_for(dataset)
    started = time.perf_counter()
    cloud = SceneCloud.build(scene_points(rec), [(r.id, r.points_arm) for r in seg.rocks], model.reach_m + 0.5)
    timing["scene_cloud_s"] = time.perf_counter() - started
    scene = build_scene(spec)
    renderer = Renderer(scene, np.random.default_rng(0))
    arm_base = scene.arm_base
    rocks = {rock.id: rock for rock in scene.rocks}
    labels = cv2.imread(str(dataset.labels), cv2.IMREAD_UNCHANGED)
    matches = match_by_labels([t.mask for t in targets], labels)
    by_id = {r.id: r for r in seg.rocks}
    instrument = dataset.instrument
    radius = instrument.contact_diameter_m / 2
    rows, place_s = [], []
    noise = stereo_noise(rec)
    for index, target in enumerate(targets):
        rock = by_id[target.id]
        vertical = np.array([0.0, 0.0, 1.0]) if seg.ground.tilted else seg.ground.local_normal(rock.points_arm.mean(0))
        best = math.inf
        for _ in range(3):
            started = time.perf_counter()
            place(rock.points_arm, vertical, model, instrument, cloud, noise)
            best = min(best, time.perf_counter() - started)
        place_s.append(best)
        if index not in matches or matches[index] not in rocks:
            continue
        truth = rocks[matches[index]]
        for coverage in COVERAGES:
            patch = best_patch(candidate_patches(rock.points_arm, vertical, instrument, min_coverage=coverage),
                               instrument, min_coverage=coverage, points_arm=rock.points_arm, vertical=vertical,
                               noise=noise)
            if patch is None:
                rows.append({"half": half, "scene": spec.name, "coverage": coverage, "patch": False})
                continue
            centre_w = patch.centre + arm_base
            true_points = _true_patch(truth, centre_w, patch.normal, radius)
            mesh_points = _mesh_patch(renderer.raycaster, renderer.triangle_labels, truth.id, centre_w,
                                      patch.normal, radius)
            row = {"half": half, "scene": spec.name, "coverage": coverage, "patch": True, "target": target.id,
                   "truth": truth.id, "distance_cm": target.distance_cm, "points": patch.points,
                   "in_reach": bool(target.distance_cm <= 100 * dataset.arm.reach_m),
                   "tilt_deg": patch.tilt_deg, "roughness_mm": patch.roughness_rms_mm}
            if len(true_points) >= 20:
                _, true_normal, residuals = fit_plane(true_points)
                true_normal = true_normal if true_normal @ vertical > 0 else -true_normal
                row.update(normal_error_deg=_angle_deg(patch.normal, true_normal),
                           tilt_error_deg=abs(patch.tilt_deg - _angle_deg(true_normal, vertical)),
                           point_normal_error_deg=_angle_deg(patch.normal, _point_normal(truth, centre_w)),
                           roughness_error_mm=patch.roughness_rms_mm - 1e3 * float(np.sqrt(np.mean(residuals**2))),
                           true_coverage=len(true_points))
            if len(mesh_points) >= 20:
                _, mesh_normal, mesh_residuals = fit_plane(mesh_points)
                row.update(mesh_normal_error_deg=_angle_deg(patch.normal, mesh_normal),
                           mesh_roughness_error_mm=patch.roughness_rms_mm
                           - 1e3 * float(np.sqrt(np.mean(mesh_residuals**2))))
            rows.append(row)
    timing.update(targets=len(targets), place_s=place_s)
    return rows, timing


def _stats(rows: list[dict], coverage: float, in_reach: bool = False) -> dict:
    """The figures of the rows at one min_coverage (in_reach: only targets within the arm's reach)."""
    chosen = [r for r in rows if r["coverage"] == coverage and (not in_reach or r.get("in_reach", True))]
    found = [r for r in chosen if r["patch"] and (not in_reach or r["in_reach"])]

    def summary(key, absolute=True):
        values = np.array([abs(r[key]) if absolute else r[key] for r in found if key in r], dtype=float)
        if not len(values):
            return {"n": 0}
        return {"n": int(len(values)), "median": round(float(np.median(values)), 3),
                "p90": round(float(np.percentile(values, 90)), 3), "max": round(float(values.max()), 3)}

    rough = np.array([abs(r["roughness_error_mm"]) for r in found if "roughness_error_mm" in r])
    return {"targets": len(chosen), "with_patch": len(found), "normal_error_deg": summary("normal_error_deg"),
            "tilt_error_deg": summary("tilt_error_deg"), "point_normal_error_deg": summary("point_normal_error_deg"),
            "mesh_normal_error_deg": summary("mesh_normal_error_deg"),
            "roughness_abs_error_mm": summary("roughness_error_mm"),
            "roughness_signed_error_mm": summary("roughness_error_mm", absolute=False),
            "mesh_roughness_abs_error_mm": summary("mesh_roughness_error_mm"),
            "roughness_within_2mm": round(float(np.mean(rough <= 2.0)), 3) if len(rough) else None}


def run() -> dict:
    """The topic's figures (see the module docstring): per half and min_coverage, speed, per scene."""
    import tempfile

    import cv2

    from datasets import load
    from datasets.render import SceneSpec, render_scene
    from pipeline.measurement.contact import MIN_COVERAGE

    cv2.setNumThreads(1)
    rows, timings = [], []
    with tempfile.TemporaryDirectory(prefix="touchability-placement-") as folder:
        for half, scenes in (("tuning", TUNING + TUNING_RENDERED), ("checking", CHECKING)):
            for name, seed, reach_m, count in scenes:
                spec = SceneSpec(name=name, seed=seed, reach_m=reach_m, rocks=count)
                shipped = ROOT / "datasets" / "rendered" / name
                path = shipped if half == "tuning" and (shipped / "dataset.toml").is_file() \
                    else render_scene(spec, Path(folder) / name)
                scene_rows, timing = _scene_rows(load(path), spec, half)
                rows += scene_rows
                timings.append({"scene": name, **timing})
    tuning = [r for r in rows if r["half"] == "tuning"]
    checking = [r for r in rows if r["half"] == "checking"]
    by_coverage = {str(c): _stats(tuning, c) for c in COVERAGES}
    chosen = min(COVERAGES, key=lambda c: (by_coverage[str(c)]["normal_error_deg"].get("p90", math.inf),
                                           by_coverage[str(c)]["normal_error_deg"].get("median", math.inf)))
    place_s = np.array([s for t in timings for s in t["place_s"]])
    return {
        "tuning_by_min_coverage": by_coverage, "chosen_min_coverage": chosen, "shipped_min_coverage": MIN_COVERAGE,
        "checking_at_chosen": _stats(checking, chosen), "checking_at_shipped": _stats(checking, MIN_COVERAGE),
        "checking_in_reach_at_chosen": _stats(checking, chosen, in_reach=True),
        "checking_first_eight": _stats([r for r in checking if r["scene"] in FIRST_CHECKING], chosen),
        "checking_first_eight_in_reach": _stats([r for r in checking if r["scene"] in FIRST_CHECKING], chosen,
                                                in_reach=True),
        "tuning_at_shipped": _stats(tuning, MIN_COVERAGE),
        "tuning_in_reach_at_shipped": _stats(tuning, MIN_COVERAGE, in_reach=True),
        "speed": {
            "place_ms_median": round(1e3 * float(np.median(place_s)), 2),
            "place_ms_p90": round(1e3 * float(np.percentile(place_s, 90)), 2),
            "place_ms_max": round(1e3 * float(place_s.max()), 2), "targets": int(len(place_s)),
            "scene_cloud_ms_median": round(1e3 * float(np.median([t["scene_cloud_s"] for t in timings])), 1),
            "measure_s_median": round(float(np.median([t["measure_s"] for t in timings])), 3),
            "measure_with_placement_s_median": round(float(np.median([t["measure_with_placement_s"]
                                                                      for t in timings])), 3),
            "measure_ratio_median": round(float(np.median([t["measure_with_placement_s"] / t["measure_s"]
                                                           for t in timings])), 2),
            "load_average_1min": round(os.getloadavg()[0], 2),
        },
        "scenes": [{k: (round(v, 4) if isinstance(v, float) else v) for k, v in t.items() if k != "place_s"}
                   for t in timings],
    }
