"""Benchmark "multiview": rendered 13-view sets (1024x768, a mast moving sideways) measured three ways, side by side.

1. known poses: the set's COLMAP model of its true poses (`reconstruct`, the model read);
2. structure from motion: the same images without the model (pycolmap, metric from the known baseline);
3. the stereo route on the reference pair: the reference view and its baseline image, rectified from
   their true poses and matched as one pair with the stereo defaults (holes filled), no other view.

Each is segmented and sized (`pipeline.measurement.study.evaluate_multiview`) against truth.json, over the
rocks with >= 400 px in the reference view: recall, centroid error (3-D, arm frame) median, footprint
|measured / truth - 1| median and 90th percentile. Also the SfM poses against the true ones (camera centres
after a similarity alignment; rotations), the baseline scale against the alignment's, and the seconds of
each route from the images (OpenCV and pycolmap on 2 threads or fewer; the 1-minute load average is kept to
read the wall clock by). SfM runs twice per set: `sfm_repeat_identical` says whether the two gave the same
poses and measurements.

The seeds are CHECKING_SEEDS, never used for tuning; the fusion's settings (401, 403) and the hidden back's
constants (pipeline/segmentation/hidden_views.py; 401, 403, 405, 407; the tangent mirror and MIN_HEIGHT_M also
on 423, 425, 427, 429) were chosen on TUNING_SEEDS (docs/notes/multiview.md). The checking half is twelve sets:
402, 404, 406 (FIRST_CHECKING_SEEDS, the half until 2026-12-25), then 408, 410, 412 (FIRST_SIX_CHECKING_SEEDS,
issue 25's first checking run), then 430, 432, 434, 436, 438, 440 (added to narrow the intervals). "pooled" is
over all checking sets' rocks; "pooled_first_three" and "pooled_first_six" over those of the first three and
first six sets alone, to compare with the earlier records. Each pooled footprint median and p90 has a 95 %
bootstrap interval over the rocks (`bootstrap_interval`), and each of issue 25's footprint limits
(FOOTPRINT_TARGETS) a verdict from it (`verdict`): met, not met or
unresolved. Measures the reconstruction stage of the flow (images -> reconstruction ->
segmentation -> measurement -> TIndex -> reports) for multi-view sets. Figures: docs/results.md.
"""
from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from reports.study.stats import interval_of, verdict

TUNING_SEEDS = (401, 403, 405, 407, 423, 425, 427, 429)  # 423-429 added on 2026-12-25
FIRST_CHECKING_SEEDS = (402, 404, 406)  # the checking half until 2026-12-25
FIRST_SIX_CHECKING_SEEDS = FIRST_CHECKING_SEEDS + (408, 410, 412)  # issue 25's first checking run
# 430-440 even added on 2026-12-25 (issue 25): seeds no other scene uses (414-420 are the rocks and
# uncertainty benches' held-out scenes')
CHECKING_SEEDS = FIRST_SIX_CHECKING_SEEDS + (430, 432, 434, 436, 438, 440)
VIEWS = 13
# issue 25's limits on the footprint |error| in per cent: route -> statistic -> limit
FOOTPRINT_TARGETS = {"known_poses": {"median": 6.0, "p90": 15.0}, "sfm": {"median": 8.0}}
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 25
_STATISTICS = {"median": lambda x, axis=-1: np.median(x, axis=axis),
               "p90": lambda x, axis=-1: np.percentile(x, 90, axis=axis)}


def bootstrap_interval(values, statistic: str, resamples: int = BOOTSTRAP_RESAMPLES,
                       seed: int = BOOTSTRAP_SEED) -> dict | None:
    """The 95 % bootstrap interval of a statistic of per-rock values, resampling the rocks.

    values: one figure per rock (non-finite ones are dropped); statistic: "median" or "p90" (np.percentile's
    linear 90th percentile, as in the figures). `reports.study.stats.interval_of` (scipy.stats.bootstrap,
    percentile method, seeded), so the same values give the same interval. Returns {"low", "high"}; both equal
    the value when every value is the same; None for fewer than 3 values."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if len(values) < 3:
        return None
    if np.ptp(values) == 0:
        return {"low": float(values[0]), "high": float(values[0])}
    low, high = interval_of(values, _STATISTICS[statistic], resamples, seed)
    return {"low": low, "high": high}


def _footprint_errors(rows: list[dict]) -> np.ndarray:
    footprint = np.array([100.0 * abs(r["cloud_area_cm2"] / r["truth_area_cm2"] - 1.0) for r in rows], dtype=float)
    return footprint[np.isfinite(footprint)]


def _route_figures(rows: list[dict]) -> dict:
    centroid = np.array([r["cloud_centroid_error_cm"] for r in rows], dtype=float)
    centroid, footprint = centroid[np.isfinite(centroid)], _footprint_errors(rows)
    return {"rocks_scored": len(rows),
            "centroid_median_cm": float(np.median(centroid)) if len(centroid) else None,
            "footprint_median_pct": float(np.median(footprint)) if len(footprint) else None,
            "footprint_p90_pct": float(np.percentile(footprint, 90)) if len(footprint) else None}


def _pool(results: list[dict], route: str) -> dict:
    required = sum(r["truth_rocks"] for r in results)
    rows = [row for r in results for row in r["rows"]]
    footprint = _footprint_errors(rows)
    pooled = {"recall": sum(r["found"] for r in results) / required if required else None,
              "precision": (sum(r["true_detections"] for r in results)
                            / max(1, sum(r["targets"] + r["left_only"] for r in results))),
              "truth_rocks": required, **_route_figures(rows), "footprint_rocks": len(footprint)}
    for statistic in _STATISTICS:
        pooled[f"footprint_{statistic}_ci95"] = interval = bootstrap_interval(footprint, statistic)
        if statistic in FOOTPRINT_TARGETS.get(route, {}):
            limit = FOOTPRINT_TARGETS[route][statistic]
            pooled[f"footprint_{statistic}_target"] = {"limit_pct": limit, "verdict": verdict(interval, limit)}
    return pooled


def reference_pair_stereo(dataset):
    """The stereo route on the set's reference pair alone (module docstring, 3): a Reconstruction."""
    import cv2  # noqa: F401  before pycolmap

    import pycolmap

    from datasets import read_image
    from pipeline.reconstruction.cloud import points_from_disparity
    from pipeline.reconstruction.multiview import (_relative_name, _views_from_reconstruction,
                                                   disparity_range_from_features, rectify_pair)
    from pipeline.reconstruction.stereo import compute_disparity_detailed
    from pipeline.reconstruction.types import Reconstruction

    images = {_relative_name(Path(p), dataset.root): read_image(p) for p in dataset.images}
    views = {v.name: v for v in _views_from_reconstruction(pycolmap.Reconstruction(str(dataset.model)), images,
                                                            dataset)}
    pair = rectify_pair(views[_relative_name(dataset.reference_image, dataset.root)],
                        views[_relative_name(dataset.baseline_image, dataset.root)], alpha=1.0, first_is_left=True)
    result = compute_disparity_detailed(pair.left_image, pair.right_image, *disparity_range_from_features(pair))
    T_rect = np.eye(4)
    T_rect[:3, :3] = pair.R1.T
    return Reconstruction(
        dataset=dataset, left=pair.left_image, right=pair.right_image, intrinsics=pair.intrinsics,
        baseline_m=pair.baseline, doffs=0.0, disparity=result.disparity,
        points_camera=points_from_disparity(result.disparity, pair.intrinsics, pair.baseline),
        T_arm_from_camera=np.asarray(dataset.arm.T_arm_from_camera) @ T_rect, left_from_dataset_H=pair.H_left,
        confidence=result.confidence, measured=result.measured, notes=["reference pair only"])


def _umeyama(source: np.ndarray, target: np.ndarray):
    """Similarity (s, R, t) with target ~ s R source + t (least squares)."""
    mu_s, mu_t = source.mean(0), target.mean(0)
    a, b = source - mu_s, target - mu_t
    U, S, Vt = np.linalg.svd(b.T @ a / len(source))
    D = np.eye(3)
    if np.linalg.det(U @ Vt) < 0:
        D[2, 2] = -1
    R = U @ D @ Vt
    s = float(np.trace(np.diag(S) @ D) / a.var(0).sum())
    return s, R, mu_t - s * R @ mu_s


def pose_errors(dataset) -> dict:
    """SfM on the set's images against its true model: centre error (mm) after a similarity alignment,
    rotation error (deg), and the known-baseline scale against the alignment's (per cent)."""
    import cv2  # noqa: F401  before pycolmap

    import pycolmap

    from datasets import read_image
    from pipeline.reconstruction.multiview import (_relative_name, _views_from_reconstruction, metric_scale,
                                                   structure_from_motion)

    images = {_relative_name(Path(p), dataset.root): read_image(p) for p in dataset.images}
    truth = {v.name: v for v in _views_from_reconstruction(pycolmap.Reconstruction(str(dataset.model)), images,
                                                            dataset)}
    with tempfile.TemporaryDirectory() as work:
        model = structure_from_motion(Path(dataset.images[0]).parent, sorted(Path(n).name for n in images), dataset,
                                      Path(work), lambda message: None)
        found = _views_from_reconstruction(model, images, dataset)
        reprojection = float(model.compute_mean_reprojection_error())
    found_centres = np.array([v.centre for v in found])
    true_centres = np.array([truth[v.name].centre for v in found])
    s, R, t = _umeyama(found_centres, true_centres)
    centre_error = np.linalg.norm(s * found_centres @ R.T + t - true_centres, axis=1)
    rotation_error = []
    for view in found:
        difference = truth[view.name].R @ (view.R @ R.T).T
        rotation_error.append(np.degrees(np.arccos(np.clip((np.trace(difference) - 1) / 2, -1, 1))))
    scale = metric_scale(found, _relative_name(dataset.reference_image, dataset.root),
                         _relative_name(dataset.baseline_image, dataset.root), dataset.baseline_m)
    return {"registered": len(found), "views": len(images), "centre_error_max_mm": 1000 * float(centre_error.max()),
            "rotation_error_max_deg": float(max(rotation_error)), "scale_error_pct": 100 * (scale / s - 1),
            "mean_reprojection_error_px": reprojection}


def run(checking_seeds=CHECKING_SEEDS) -> dict:
    import cv2

    import datasets
    from datasets.render import render_scene
    from datasets.scene import SceneSpec
    from pipeline.measurement.study import evaluate_multiview
    from pipeline.reconstruction.reconstruct import reconstruct

    cv2.setNumThreads(2)
    figures: dict = {"cpu_count": os.cpu_count(), "load_average_1min_start": os.getloadavg()[0],
                     "views": VIEWS, "tuning_seeds": list(TUNING_SEEDS),
                     "checking_seeds": list(checking_seeds),
                     "first_checking_seeds": list(FIRST_CHECKING_SEEDS),
                     "first_six_checking_seeds": list(FIRST_SIX_CHECKING_SEEDS), "scenes": {}}
    per_route: dict[str, list] = {"known_poses": [], "sfm": [], "reference_pair_stereo": []}
    with tempfile.TemporaryDirectory() as work:
        for seed in checking_seeds:
            folder = render_scene(SceneSpec(name=f"multiview-{seed}", seed=seed, views=VIEWS),
                                  Path(work) / f"multiview-{seed}")
            known = datasets.load(folder)
            entry: dict = {}
            routes = {"known_poses": lambda: reconstruct(known),
                      "sfm": lambda: reconstruct(dataclasses.replace(known, model=None)),
                      "reference_pair_stereo": lambda: reference_pair_stereo(known)}
            for route, make in routes.items():
                started = time.perf_counter()
                rec = make()
                seconds = time.perf_counter() - started
                result = evaluate_multiview(rec)
                per_route[route].append(result)
                entry[route] = {"seconds": seconds, "recall": result["recall"], "missed": result["missed"],
                                **_route_figures(result["rows"])}
                if route == "sfm":  # the same images again: the same disparity, bit for bit
                    again = reconstruct(dataclasses.replace(known, model=None))
                    entry["sfm_repeat_identical"] = bool(np.array_equal(rec.disparity, again.disparity,
                                                                        equal_nan=True))
            entry["sfm_poses"] = pose_errors(known)
            figures["scenes"][f"multiview-{seed}"] = entry
    figures["pooled"] = {route: _pool(results, route) for route, results in per_route.items()}
    for key, earlier in (("pooled_first_three", FIRST_CHECKING_SEEDS), ("pooled_first_six", FIRST_SIX_CHECKING_SEEDS)):
        first = [i for i, seed in enumerate(checking_seeds) if seed in earlier]
        if first and len(first) < len(checking_seeds):
            figures[key] = {route: _pool([results[i] for i in first], route) for route, results in per_route.items()}
    figures["load_average_1min"] = os.getloadavg()[0]
    return figures
