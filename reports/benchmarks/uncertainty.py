"""Benchmark "uncertainty": are the 90 % intervals and p_touchable honest, on scenes they were not tuned on?

Split by seed (docs/notes/uncertainty.md): the TUNING half (the four shipped stereo scenes under
datasets/rendered, held-out seeds 111, 112, 211, 212, 311, 312, 411, 412 and the even seeds of 115-122, 215-222,
315-322, 415-422) set the per-pixel sigma_d table
(`pipeline.reconstruction.disparity_sigma.SIGMA_TABLE`) and the draws' constants
(`pipeline.measurement.uncertainty.UncertaintyModel`): `python -m reports.benchmarks.uncertainty calibrate`
prints them. The CHECKING half (held-out seeds 113, 114, 213, 214, 313, 314, 413, 414 and the odd seeds of the
same four ranges, rendered at bench time as reports/benchmarks/rocks.py renders its held-out scenes: `home_scene`)
is what `run` (the bench) reports:
- the calibration curve: quantiles of |disparity error| / sigma_d over every pixel with an estimate, beside the
  half-normal's (1.0 at 68.27 %, 1.645 at 90 %);
- coverage of each 90 % interval (size by the point cloud and by the five-point method, distance, orientation,
  height; TIndex against the TIndex the fuzzy system gives on the true inputs) and its median width, over the matched
  rocks in reach (true distance <= reach) that are not cut (seen by both cameras, inside the image);
- the Brier score of p_touchable against the true-input decision (true TIndex > 80), beside the 0/1 decision's.
Targets (issue 22): every coverage in 85..95 %, Brier(p_touchable) < Brier(0/1). The same figures also on the 60
scenes of the randomized world's checking half (`world_check`: another generator). The time the step adds to a
run is in the end_to_end bench (stage "uncertainty" of timings.json).
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
_MORE = tuple(s for base in (100, 200, 300, 400) for s in range(base + 15, base + 23))
TUNING_SEEDS = (111, 112, 211, 212, 311, 312, 411, 412, *(s for s in _MORE if s % 2 == 0))
CHECKING_SEEDS = (113, 114, 213, 214, 313, 314, 413, 414, *(s for s in _MORE if s % 2 == 1))
THRESHOLD = 80.0
QUANTITIES = ("size_cloud", "size_five_point", "distance", "orientation", "height")


def home_scene(seed: int):
    """The SceneSpec of a held-out scene of our renderer (reports/benchmarks/rocks.py's `held_out_scene`)."""
    from datasets.render import SceneSpec
    from reports.benchmarks.rocks import held_out_scene

    name, seed, reach_m, rocks = held_out_scene(seed)
    return SceneSpec(name=name, seed=seed, reach_m=reach_m, rocks=rocks)


def held_out_scenes(seeds, root: Path) -> list:
    """Render the held-out scenes (`home_scene`) of these seeds under root; their Datasets."""
    from datasets.render import render_scene
    from pipeline.measurement import rendered_stereo_scenes

    for seed in seeds:
        spec = home_scene(seed)
        render_scene(spec, root / spec.name)
    return rendered_stereo_scenes(root)


def collect(datasets) -> list[dict]:
    """Per scene: its Reconstruction (images dropped), matched (target, truth rock) pairs, reach, truth disparity."""
    from datasets import read_pfm
    from pipeline.measurement import match_by_labels, measure_targets
    from pipeline.measurement.study import _read_labels
    from pipeline.reconstruction.reconstruct import reconstruct
    from pipeline.measurement.uncertainty import ground_context
    from pipeline.segmentation import refine_rock_tops, segment_rocks

    scenes = []
    for dataset in datasets:
        rec = reconstruct(dataset)
        rec, segmentation = refine_rock_tops(rec, segment_rocks(rec))
        targets = measure_targets(rec, segmentation)
        truth = {int(r.id): r for r in dataset.truth}
        matches = match_by_labels([t.mask for t in targets], _read_labels(dataset.labels))
        pairs = [(targets[i], truth[label]) for i, label in sorted(matches.items()) if label in truth]
        true_d = read_pfm(dataset.disparity_true).astype(np.float32)
        true_d[~np.isfinite(true_d) | (true_d <= 0)] = np.nan
        heights, occupied = ground_context(segmentation)
        scenes.append({"name": dataset.name, "rec": rec, "pairs": pairs, "reach_cm": 100 * dataset.arm.reach_m,
                       "true_disparity": true_d, "heights": heights, "occupied": occupied})
    return scenes


def pixel_errors(scenes, step: int = 3) -> tuple[list, list]:
    """(features, errors) per scene over every `step`-th pixel with both an estimate and a true disparity."""
    from pipeline.reconstruction.disparity_sigma import sigma_features

    features, errors = [], []
    for scene in scenes:
        rec = scene["rec"]
        f = sigma_features(rec.left, rec.disparity, rec.measured)
        error = rec.disparity - scene["true_disparity"]
        keep = np.zeros(error.shape, dtype=bool)
        keep[::step, ::step] = True
        keep &= np.isfinite(error)
        features.append(tuple(a[keep] for a in f))
        errors.append(error[keep])
    return features, errors


def rock_rows(scenes, table=None) -> list[dict]:
    """One row per matched rock: its RockInputs (sigma_d from `table`), measured and true values, flags."""
    from pipeline.measurement.geometry import distance_cm, orientation_deg
    from pipeline.measurement.uncertainty import rock_inputs
    from pipeline.reconstruction.disparity_sigma import SIGMA_TABLE, disparity_sigma

    rows = []
    for scene in scenes:
        rec = scene["rec"]
        sigma = disparity_sigma(rec.left, rec.disparity, rec.measured, SIGMA_TABLE if table is None else table)
        for target, truth in scene["pairs"]:
            if not np.isfinite(target.centroid_arm_m).all():
                continue
            c = np.asarray(truth.centroid_arm_m, dtype=float)
            d_error = rec.disparity[target.mask] - scene["true_disparity"][target.mask]
            rows.append({
                "scene": scene["name"], "id": target.id,
                "inputs": rock_inputs(target, rec, sigma, scene["heights"], scene["occupied"]),
                "reach_cm": scene["reach_cm"], "sv": float(target.sv), "truth_sv": float(truth.sv),
                "cut": bool(target.touches_border),
                "measured": {"size_cloud": target.size_cloud_cm2, "size_five_point": target.size_five_point_cm2,
                             "distance": target.distance_cm, "orientation": target.orientation_deg,
                             "height": target.height_cm},
                "truth": {"size_cloud": 1e4 * truth.footprint_area_m2, "size_five_point": 1e4 * truth.footprint_area_m2,
                          "distance": distance_cm(c), "orientation": orientation_deg(c),
                          "height": 100 * truth.height_m},
                "rock_disparity_error_px": float(np.nanmedian(d_error)) if np.isfinite(d_error).any() else np.nan,
            })
    return rows


def evaluated(rows, model=None, n: int = 1000) -> list[dict]:
    """Each row with its 90 % intervals under `model` (default: the shipped constants)."""
    from pipeline.measurement.uncertainty import UncertaintyModel, interval, rock_draws, rock_rng

    model = model or UncertaintyModel()
    out = []
    for row in rows:
        draws = rock_draws(row["inputs"], rock_rng(row["scene"], row["id"]), n, model)
        values = {"size_cloud": draws.size_cloud_cm2, "size_five_point": draws.size_five_point_cm2,
                  "distance": draws.distance_cm, "orientation": draws.orientation_deg, "height": draws.height_cm}
        out.append({**row, "draws": values,
                    "intervals": {k: (interval(v) if v is not None else None) for k, v in values.items()}})
    return out


def in_reach(row) -> bool:
    return not row["cut"] and row["truth"]["distance"] <= row["reach_cm"]


def coverage(rows, quantity: str) -> dict:
    """Share of the rows' 90 % intervals of `quantity` holding the truth, and their median width."""
    hits, widths = [], []
    for row in rows:
        bounds = row["intervals"][quantity]
        truth = row["truth"][quantity]
        if bounds is None or not np.isfinite(truth):
            continue
        hits.append(bounds[0] <= truth <= bounds[1])
        widths.append(bounds[1] - bounds[0])
    return {"n": len(hits), "coverage": round(float(np.mean(hits)), 3) if hits else None,
            "median_width": round(float(np.median(widths)), 3) if widths else None}


def tindex_check(rows, system) -> dict:
    """TIndex interval coverage against the true-input TIndex; Brier of p_touchable and of the 0/1 decision."""
    from pipeline.measurement.uncertainty import tindex_draws

    hits, widths, brier_p, brier_01, solid, truths, decisions = [], [], [], [], [], [], []
    for row in rows:
        reach = row["reach_cm"]
        true = float(system.evaluate(row["truth"]["size_cloud"], row["truth"]["distance"],
                                     row["truth"]["orientation"], row["truth_sv"], reach_cm=reach))
        measured = float(system.evaluate(row["measured"]["size_cloud"], row["measured"]["distance"],
                                         row["measured"]["orientation"], row["sv"], reach_cm=reach))
        d = row["draws"]
        t = tindex_draws(system, d["size_cloud"][None], d["distance"][None], d["orientation"][None],
                         np.array([row["sv"]]), reach)[0]
        low, high = np.quantile(t, [0.05, 0.95])
        hits.append(low - 1e-9 <= true <= high + 1e-9)
        widths.append(high - low)
        outcome = float(true > THRESHOLD)
        p = float(np.mean(t > THRESHOLD))
        brier_p.append((p - outcome) ** 2)
        brier_01.append((float(measured > THRESHOLD) - outcome) ** 2)
        solid.append(not 0.1 < p < 0.9)
        truths.append(outcome)
        decisions.append(measured > THRESHOLD)
    return {"n": len(hits), "coverage": round(float(np.mean(hits)), 3) if hits else None,
            "median_width": round(float(np.median(widths)), 3) if widths else None,
            "brier_p_touchable": round(float(np.mean(brier_p)), 4) if hits else None,
            "brier_0_1_decision": round(float(np.mean(brier_01)), 4) if hits else None,
            "true_touchable": int(sum(truths)), "measured_touchable": int(sum(decisions)),
            "solid_decisions": int(sum(solid))}


def calibrate(rows_scenes, n: int = 1000) -> dict:
    """The tuning half's table and constants (module docstring): sigma table, k_d, then each residual the
    smallest on its grid whose 90 % intervals cover >= 90 % of the tuning rocks in reach."""
    import dataclasses

    from pipeline.measurement.uncertainty import UncertaintyModel
    from pipeline.reconstruction.disparity_sigma import calibrate_sigma_table, calibration_curve

    features, errors = pixel_errors(rows_scenes)
    table = calibrate_sigma_table(features, errors)
    rows = [r for r in rock_rows(rows_scenes, table) if in_reach(r)]
    z = [abs(r["rock_disparity_error_px"]) / r["inputs"].sigma_px for r in rows
         if np.isfinite(r["rock_disparity_error_px"])]
    model = UncertaintyModel(rock_disparity_factor=round(float(np.percentile(z, 68.27)), 3), size_log_sd=0.0,
                             five_point_log_sd=0.0, along_ground=0.0, across_ground=0.0, height_ground=0.0)
    grids = {"size_log_sd": ("size_cloud", np.arange(0, 40, 0.1)),     # per pixel of footprint (/ sqrt(px))
             "five_point_log_sd": ("size_five_point", np.arange(0, 80, 0.2)),
             "along_ground": ("distance", np.arange(0, 30, 0.05)),    # in units of the local ground's spread
             "across_ground": ("orientation", np.arange(0, 30, 0.05)),
             "height_ground": ("height", np.arange(0, 30, 0.02))}     # in units of the local ground's spread
    for field, (quantity, grid) in grids.items():
        for value in grid:
            trial = dataclasses.replace(model, **{field: round(float(value), 3)})
            if coverage(evaluated(rows, trial, n), quantity)["coverage"] >= 0.9:
                model = trial
                break
    sigmas = [np.asarray(table)[f] for f in features]
    return {"sigma_table": np.asarray(table).tolist(), "model": dataclasses.asdict(model), "tuning_rocks": len(rows),
            "calibration_curve_tuning": calibration_curve(np.concatenate(errors), np.concatenate(sigmas))}


WORLD_SEEDS = tuple(range(1, 120, 2))
"""Checking-half seeds of the randomized world (reports/benchmarks/rocks_world.py: odd seeds), another generator."""


def world_check(system) -> dict:
    """Coverage and Brier, as `run` reads them, on WORLD_SEEDS' scenes of the randomized world (rendered into the
    rocks_world cache if missing): scenes from another generator, which calibrated nothing."""
    from datasets import load
    from reports.benchmarks.rocks_world import cached_scenes

    _, folders, _ = cached_scenes(WORLD_SEEDS)
    rows = evaluated([row for s in WORLD_SEEDS for row in rock_rows(collect([load(folders[s])]))])
    checked = [r for r in rows if in_reach(r)]
    figures = {q: coverage(checked, q) for q in QUANTITIES}
    figures["tindex"] = tindex_check(checked, system)
    figures["tindex_all_matched"] = tindex_check(rows, system)
    return {"seeds": [WORLD_SEEDS[0], WORLD_SEEDS[-1]], "rocks_matched": len(rows), "rocks_checked": len(checked),
            "intervals": figures}


def run() -> dict:
    """The checking half's figures (module docstring)."""
    from fuzzy import TouchabilitySystem
    from pipeline.reconstruction.disparity_sigma import HALF_NORMAL_QUANTILES, SIGMA_TABLE, calibration_curve

    features, errors, rows = [], [], []
    with tempfile.TemporaryDirectory(prefix="touchability-uncertainty-") as root:
        for dataset in held_out_scenes(CHECKING_SEEDS, Path(root)):   # one scene's arrays in memory at a time
            scenes = collect([dataset])
            f, e = pixel_errors(scenes)
            features += f
            errors += e
            rows += rock_rows(scenes)
    sigmas = np.concatenate([SIGMA_TABLE[f] for f in features])
    rows = evaluated(rows)
    checked = [r for r in rows if in_reach(r)]
    figures = {q: coverage(checked, q) for q in QUANTITIES}
    system = TouchabilitySystem.default()
    figures["tindex"] = tindex_check(checked, system)
    # beside: every matched rock, cut or beyond the reach too (where a 0/1 decision has more ways to be wrong)
    figures["tindex_all_matched"] = tindex_check(rows, system)
    met = {f"coverage_{q}": figures[q]["coverage"] is not None and 0.85 <= figures[q]["coverage"] <= 0.95
           for q in (*QUANTITIES, "tindex")}
    met["brier_below_0_1"] = figures["tindex"]["brier_p_touchable"] < figures["tindex"]["brier_0_1_decision"]
    world = world_check(system)
    return {"tuning": {"shipped": "datasets/rendered stereo scenes", "held_out_seeds": list(TUNING_SEEDS)},
            "checking_seeds": list(CHECKING_SEEDS), "rocks_matched": len(rows), "rocks_checked": len(checked),
            "world": world,
            "calibration_curve": {"half_normal": {str(k): v for k, v in HALF_NORMAL_QUANTILES.items()},
                                  "checking": {str(k): v for k, v in calibration_curve(np.concatenate(errors),
                                                                                       sigmas).items()},
                                  "pixels": int(len(sigmas))},
            "intervals": figures, "met": met}


if __name__ == "__main__":
    import json

    if sys.argv[1:] != ["calibrate"]:
        sys.exit("usage: python -m reports.benchmarks.uncertainty calibrate   (the bench itself: "
                 "python -m reports.benchmarks --only uncertainty)")
    from pipeline.measurement import rendered_stereo_scenes

    with tempfile.TemporaryDirectory(prefix="touchability-uncertainty-") as root:
        tuning = rendered_stereo_scenes(ROOT / "datasets" / "rendered") + held_out_scenes(TUNING_SEEDS, Path(root))
        print(json.dumps(calibrate(collect(tuning)), indent=1))
