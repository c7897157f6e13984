"""The patch search's cheaper variants on the placement bench's tuning half, side by side (docs/notes/placement.md).

`python -m reports.benchmarks.placement_variants` prints, per variant, the normal error against the true patch
(median, 90th percentile, degrees) and the patch search's time per target (best of 3; median, 90th percentile)
with the 1-minute load average. Variants: the shipped search (`candidate_patches` defaults, the chosen patch
pooled with its neighbours), the same unpooled (as before 2026-12-24), 48 candidate cells, and the rock's points
thinned to one per 2 mm voxel first. Not a bench topic: it only recorded a choice.
"""
from __future__ import annotations

import math
import os
import time

import numpy as np


def main() -> None:
    """Print each variant's figures (the module docstring)."""
    import cv2

    from datasets import load
    from datasets.render import SceneSpec
    from datasets.scene import build_scene
    from pipeline.measurement import match_by_labels, measure_targets
    from pipeline.measurement.clearance import thin_to_voxels
    from pipeline.measurement.contact import best_patch, candidate_patches, fit_plane
    from pipeline.reconstruction import reconstruct
    from pipeline.segmentation import refine_rock_tops, segment_rocks
    from reports.benchmarks.placement import ROOT, TUNING, _angle_deg, _true_patch

    cv2.setNumThreads(1)
    variants = {
        "shipped": lambda p, v, i: best_patch(candidate_patches(p, v, i), i, points_arm=p, vertical=v),
        "unpooled": lambda p, v, i: best_patch(candidate_patches(p, v, i), i),
        "candidates48": lambda p, v, i: best_patch(candidate_patches(p, v, i, max_candidates=48), i, points_arm=p,
                                                   vertical=v),
        "voxel2mm": lambda p, v, i: best_patch(candidate_patches(thin_to_voxels(p, 0.002), v, i), i,
                                               points_arm=thin_to_voxels(p, 0.002), vertical=v),
    }
    errors = {k: [] for k in variants}
    seconds = {k: [] for k in variants}
    for name, seed, reach_m, count in TUNING:
        dataset = load(ROOT / "datasets" / "rendered" / name)
        rec = reconstruct(dataset)
        seg = segment_rocks(rec)
        rec, seg = refine_rock_tops(rec, seg)
        targets = measure_targets(rec, seg, placement=False)
        scene = build_scene(SceneSpec(name=name, seed=seed, reach_m=reach_m, rocks=count))
        rocks = {r.id: r for r in scene.rocks}
        labels = cv2.imread(str(dataset.labels), cv2.IMREAD_UNCHANGED)
        matches = match_by_labels([t.mask for t in targets], labels)
        by_id = {r.id: r for r in seg.rocks}
        for index, target in enumerate(targets):
            if index not in matches or matches[index] not in rocks:
                continue
            points = by_id[target.id].points_arm
            vertical = seg.ground.local_normal(points.mean(axis=0))
            for key, search in variants.items():
                best = math.inf
                for _ in range(3):
                    started = time.perf_counter()
                    patch = search(points, vertical, dataset.instrument)
                    best = min(best, time.perf_counter() - started)
                seconds[key].append(best)
                if patch is None:
                    continue
                true_points = _true_patch(rocks[matches[index]], patch.centre + scene.arm_base, patch.normal,
                                          dataset.instrument.contact_diameter_m / 2)
                if len(true_points) >= 20:
                    errors[key].append(_angle_deg(patch.normal, fit_plane(true_points)[1]))
    for key in variants:
        e, s = np.array(errors[key]), 1e3 * np.array(seconds[key])
        print(f"{key}: n {len(e)}, normal error median {np.median(e):.2f} p90 {np.percentile(e, 90):.2f} deg; "
              f"patch search median {np.median(s):.1f} p90 {np.percentile(s, 90):.1f} ms")
    print(f"load average (1 min): {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
