"""Benchmark "rocks": detection and sizing on the shipped rendered stereo scenes, and the five-point method's speed.

Accuracy (for rocks with >= 400 visible pixels, against truth.json, pooled over the stereo scenes under
datasets/rendered): detection recall and precision (a rock only the left camera sees, `pipeline.segmentation.left_only`, counts as detected:
`recall_ranged` counts the ranged targets alone); for each sizing method (point cloud, five-point) the
footprint-area relative error (|measured / truth - 1|, median and 90th percentile), the distance error and the
orientation error (medians). Twice: on Reconstructions from the exact disparity (disparity_true.pfm) and on the
dense SGBM reconstruction (`pipeline.reconstruction.reconstruct.reconstruct`). The study by size class and range is included.

Spread under sensor noise: the dense route again on the same scenes rendered with other draws of their sensor
noise (`render_scene(noise_seed=1, 2, 3)`: the same rocks, truth and noise level): the footprint figures of 30
rocks hang on a few of them, and these runs show how far they move with the noise alone.

Held-out scenes: the same figures on sixteen scenes rendered at bench time from seeds the segmentation, sizing
and stereo were not designed on (HELD_OUT_SCENES): what to expect on scenes nobody tuned for. (Some later
choices saw their figures: docs/notes/rendering.md says which.)

Every footprint figure comes twice: over all matched rocks (`cloud`) and over those not flagged as cut by the
image border or the edge of the right camera's view (`cloud_uncut`): a cut rock's size is a lower bound, and
the tool says so; the bounds are read on `cloud`, the stricter count.

Speed, side by side in one run (shared machines are noisy, so read the ratios): per rock, the five-point method
(`five_point_size`, mask -> five matches -> size and centroid), the point-cloud sizing (`cloud_size`), and the
dense route's share (the dense reconstruction of the pair divided by the number of rocks in it). Each is the
median over the rocks of the best of 5 repeats; OpenCV limited to one thread; the 1-minute load average at the
end is recorded to read the wall figures by. Per scene, the segmentation (`segment_rocks`) and the re-match
under the rocks' top silhouettes that follows it (`pipeline.segmentation.silhouette.refine_rock_tops`), best of 3 each, and
their ratio.

Measures the segmentation and measurement stages of the flow (images -> reconstruction -> segmentation ->
measurement -> TIndex -> reports) against the rendered truth. The figures: docs/results.md; how the scenes are made
and what they share: docs/notes/rendering.md.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _summary(result: dict) -> dict:
    methods = result["study"]["methods"]
    return {
        "recall": result["recall"], "recall_ranged": result["recall_ranged"], "recall_stereo": result["recall_stereo"],
        "precision": result["precision"], "rocks_scored": result["study"]["n_rocks"],
        "left_only_found": sum(s["left_only"] for s in result["scenes"]),
        "cloud": methods["cloud"]["all"], "cloud_uncut": methods["cloud"]["uncut"],
        "five_point": methods["five_point"]["all"],
        "by_size": {m: methods[m]["by_size"] for m in methods},
        "by_range": {m: methods[m]["by_range"] for m in methods},
        "scenes": [{k: s[k] for k in ("scene", "recall", "recall_ranged", "recall_stereo", "precision", "missed",
                                      "outside_right", "left_only", "false_targets", "false_left_only")}
                   for s in result["scenes"]],
    }


def _best_of(repeats: int, function) -> float:
    best = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - started)
    return best


def _speed(scenes) -> dict:
    import cv2
    import numpy as np

    from pipeline.measurement.five_point import five_point_size, search_range
    from pipeline.reconstruction import reconstruct
    from pipeline.segmentation import segment_rocks
    from pipeline.segmentation import refine_rock_tops
    from pipeline.segmentation import cloud_size

    cv2.setNumThreads(1)
    five, cloud, dense_share, segment_s, refine_s = [], [], [], [], []
    for dataset in scenes:
        started = time.perf_counter()
        rec = reconstruct(dataset)
        dense_s = time.perf_counter() - started
        segmentation = segment_rocks(rec)
        if not segmentation.rocks:
            continue
        dense_share.append(dense_s / len(segmentation.rocks))
        # what the re-match under the rocks' top silhouettes adds to the segmentation of a scene
        segment_s.append(_best_of(3, lambda: segment_rocks(rec)))
        refine_s.append(_best_of(3, lambda: refine_rock_tops(rec, segmentation)))
        search = search_range(rec)
        camera = rec.T_arm_from_camera[:3, 3]
        for rock in segmentation.rocks:
            five.append(_best_of(5, lambda: five_point_size(rock.mask, rec, disparity_search=search,
                                                            bbox=rock.bbox)))
            cloud.append(_best_of(5, lambda: cloud_size(rock.points_arm, segmentation.ground,
                                                        camera_arm_m=camera)))
    five_ms, cloud_ms, dense_ms = (1e3 * float(np.median(x)) for x in (five, cloud, dense_share))
    return {
        "rocks_timed": len(five),
        "five_point_ms_per_rock_median": round(five_ms, 3),
        "five_point_ms_per_rock_p90": round(1e3 * float(np.percentile(five, 90)), 3),
        "five_point_target_ms": 1.0,
        "cloud_sizing_ms_per_rock_median": round(cloud_ms, 3),
        "dense_reconstruction_ms_per_rock_median": round(dense_ms, 1),
        "ratio_dense_to_five_point": round(dense_ms / five_ms, 1),
        "ratio_cloud_to_five_point": round(cloud_ms / five_ms, 2),
        "segment_s_per_scene_median": round(float(np.median(segment_s)), 3),
        "silhouette_refine_s_per_scene_median": round(float(np.median(refine_s)), 3),
        "ratio_refine_to_segment": round(float(np.median(refine_s)) / float(np.median(segment_s)), 3),
        "opencv_threads": 1,
        "load_average_1min": round(os.getloadavg()[0], 2),
    }


def _other_noise_realisations(scenes, seeds=(1, 2, 3)) -> dict:
    import tempfile

    from datasets.render import SENSOR_NOISE_SIGMA, read_scene_list, render_scene
    from pipeline.measurement import evaluate_rendered, rendered_stereo_scenes

    specs = {spec.name: spec for spec in read_scene_list(ROOT / "datasets" / "scenes.toml")}
    runs = {}
    for seed in seeds:
        with tempfile.TemporaryDirectory(prefix="touchability-noise-") as root:
            for dataset in scenes:
                render_scene(specs[dataset.name], Path(root) / dataset.name, noise_seed=seed)
            result = evaluate_rendered(rendered_stereo_scenes(root), true_disparity=False)
        cloud = result["study"]["methods"]["cloud"]["all"]
        runs[str(seed)] = {"recall": result["recall"], "recall_ranged": result["recall_ranged"],
                           "recall_stereo": result["recall_stereo"],
                           "precision": result["precision"], "rocks_scored": result["study"]["n_rocks"],
                           **{key: cloud[key] for key in ("area_abs_rel_error_median", "area_abs_rel_error_p90",
                                                          "area_rel_error_median_signed")}}
    medians = [r["area_abs_rel_error_median"] for r in runs.values()]
    p90s = [r["area_abs_rel_error_p90"] for r in runs.values()]
    return {"sensor_noise_sigma_grey_levels": SENSOR_NOISE_SIGMA, "noise_seeds": runs,
            "area_error_median_range": [min(medians), max(medians)], "area_error_p90_range": [min(p90s), max(p90s)]}


# Scenes rendered at bench time from seeds the segmentation, sizing and stereo were not designed on; when each
# set was added and which later choices saw its figures: docs/notes/rendering.md. (name, seed, reach_m, rocks).
def held_out_scene(seed: int) -> tuple[str, int, float, int]:
    """(name, seed, reach_m, rocks) of a held-out scene: seeds 1xx and 3xx the rover rig (reach 2.3 m, 9 rocks),
    2xx and 4xx the bench rig (1.0 m, 8 rocks)."""
    rover = (seed // 100) % 2 == 1
    return (f"{'rover' if rover else 'bench'}-held-out-{seed}", seed, 2.3 if rover else 1.0, 9 if rover else 8)


HELD_OUT_SCENES = tuple(held_out_scene(seed) for seed in (*range(111, 115), *range(311, 315), *range(211, 215),
                                                          *range(411, 415)))


def _held_out() -> dict:
    import tempfile

    from datasets.render import SceneSpec, render_scene
    from pipeline.measurement import evaluate_rendered, rendered_stereo_scenes

    with tempfile.TemporaryDirectory(prefix="touchability-held-out-") as root:
        for name, seed, reach_m, rocks in HELD_OUT_SCENES:
            render_scene(SceneSpec(name=name, seed=seed, reach_m=reach_m, rocks=rocks), Path(root) / name)
        scenes = rendered_stereo_scenes(root)
        exact = evaluate_rendered(scenes, true_disparity=True)
        dense = evaluate_rendered(scenes, true_disparity=False)
    return {"scenes": [{"name": name, "seed": seed, "reach_m": reach_m, "rocks": rocks}
                       for name, seed, reach_m, rocks in HELD_OUT_SCENES],
            "true_disparity": _summary(exact), "dense_sgbm": _summary(dense)}


def run() -> dict:
    from pipeline.measurement import evaluate_rendered, rendered_stereo_scenes

    scenes = rendered_stereo_scenes(ROOT / "datasets" / "rendered")
    if not scenes:
        raise RuntimeError("no rendered stereo scenes under datasets/rendered: run `make datasets`")
    exact = evaluate_rendered(scenes, true_disparity=True)
    dense = evaluate_rendered(scenes, true_disparity=False)
    return {
        "scenes": [s.name for s in scenes],
        "min_visible_px": 400,
        "targets": {"recall_min": 0.95, "precision_min": 0.95, "cloud_area_error_median_max": 0.05,
                    "cloud_area_error_p90_max": 0.15, "distance_error_cm_median_max": 2.0,
                    "orientation_error_deg_median_max": 1.0, "five_point_ms_per_rock_max": 1.0},
        "true_disparity": _summary(exact),
        "dense_sgbm": _summary(dense),
        "dense_sgbm_other_noise_realisations": _other_noise_realisations(scenes),
        "held_out_scenes": _held_out(),
        "speed": _speed(scenes),
    }
