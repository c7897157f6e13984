"""Benchmark "rocks_world": today's pipeline on the randomized world (datasets/world.py), by half, family, range
and visibility, for the exact and the dense (SGBM) disparity, point-cloud and five-point sizing.

Scenes: world seeds 0..119 (`TOUCHABILITY_WORLD_SCENES=N`: seeds 0..N-1, a quick subset), rendered once into
build/world-cache/v<version>-<generator hash>/world-SEED (a rerun renders only what is missing, so it costs the
pipeline alone; a change to the generator's sources makes a new folder). Split by seed: even seeds are the
tuning half, odd seeds the checking half. Nothing here was chosen on either half: the classes below are
definitions, fixed before any figure was seen; docs/notes/world.md says which later choices saw which half.

Per half and route (`true_disparity`: exact points from disparity_true.pfm; `dense_sgbm`: the default
`reconstruct`), through `pipeline.measurement.evaluate_rendered` (segment_rocks, refine_rock_tops,
measure_targets, label-overlap matching): precision and recall pooled and by scene kind (tray, wheel, arm, deck,
horizon, plain); and for the rocks with >= 400 visible px, by group (pooled; per family; in reach / beyond by the
truth's `within_reach`; both cameras (`right_visible_fraction` >= 0.95) / left only (the rest); and the issue's
target groups, in reach / beyond, both cameras, not flagged cut): recall with the left-only search and without
it (`recall_ranged`), and for cloud and five-point over all matched rocks and over the uncut ones: footprint
|error| median and p90, signed median, distance and orientation error medians, centroid error median (cm).

Measures the segmentation and measurement stages of the flow (images -> reconstruction -> segmentation ->
measurement -> TIndex -> reports) on scenes nobody tuned for. `markdown(figures)` is the short table the bench
writes beside the JSON (rocks_world.md).
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CACHE = ROOT / "build" / "world-cache"
SCENES = 120
BOTH_CAMERAS_MIN_FRACTION = 0.95
MIN_VISIBLE_PX = 400


def world_seeds() -> list[int]:
    """Seeds 0..N-1: N = TOUCHABILITY_WORLD_SCENES (default 120)."""
    text = os.environ.get("TOUCHABILITY_WORLD_SCENES", str(SCENES))
    if not text.isdigit() or int(text) < 2:
        raise ValueError(f"TOUCHABILITY_WORLD_SCENES must be an integer >= 2, got {text!r}")
    return list(range(int(text)))


def half_of(seed: int) -> str:
    return "tuning" if seed % 2 == 0 else "checking"


def cached_scenes(seeds, cache: Path = CACHE) -> tuple[Path, dict[int, Path], list[float]]:
    """Render the seeds missing from the cache; returns the cache folder, {seed: scene folder}, render seconds."""
    from datasets.world import WORLD_VERSION, WorldSpec
    from datasets.world_render import generator_hash, render_world

    folder = cache / f"v{WORLD_VERSION}-{generator_hash()}"
    scenes, seconds = {}, []
    for seed in seeds:
        path = folder / f"world-{seed:04d}"
        if not (path / "dataset.toml").exists():
            started = time.perf_counter()
            render_world(WorldSpec(name=path.name, seed=seed), path)
            seconds.append(time.perf_counter() - started)
        scenes[seed] = path
    return folder, scenes, seconds


def _truth_extras(dataset) -> tuple[dict[int, dict], dict]:
    document = json.loads(Path(dataset.truth_file).read_text())
    return {int(r["id"]): r for r in document["rocks"]}, document["world"]


def scene_kind(world: dict) -> str:
    if world["support"] == "tray":
        return "tray"
    kinds = [k for k in ("wheel", "arm", "deck") if k in world["clutter"]]
    if kinds:
        return "+".join(kinds)
    return "horizon" if world["horizon"] else "plain"


def _group(rocks: list[dict]) -> dict:
    """Recall and sizing over truth rocks (each: found, found_ranged, row or None)."""
    from pipeline.measurement import sizing_study

    rows = [r["row"] for r in rocks if r["row"] is not None]
    study = sizing_study(rows)["methods"]
    figures = {"truth_rocks": len(rocks),
               "recall": sum(r["found"] for r in rocks) / len(rocks) if rocks else None,
               "recall_ranged": sum(r["found_ranged"] for r in rocks) / len(rocks) if rocks else None}
    for method in ("cloud", "five_point"):
        figures[method] = study[method]["all"]
        figures[f"{method}_uncut"] = study[method]["uncut"]
        errors = np.array([r[f"{method}_centroid_error_cm"] for r in rows], dtype=np.float64)
        errors = errors[np.isfinite(errors)]
        figures[method]["centroid_error_cm_median"] = float(np.median(errors)) if len(errors) else None
    return figures


def _groups(rocks: list[dict]) -> dict:
    from datasets.world import FAMILIES

    def where(test):
        return _group([r for r in rocks if test(r)])

    # every group but the last is within the analysed range (segment_rocks' max_range_m: 2 x the reach); the
    # rocks past it are never looked at, by design, and are counted apart
    rocks, past = [r for r in rocks if not r["past_range"]], [r for r in rocks if r["past_range"]]
    groups = {"pooled": where(lambda r: True)}
    for family in FAMILIES:
        groups[f"family:{family}"] = where(lambda r, f=family: r["family"] == f)
    groups["range:in_reach"] = where(lambda r: r["in_reach"])
    groups["range:beyond"] = where(lambda r: not r["in_reach"])
    groups["visibility:both"] = where(lambda r: r["both"])
    groups["visibility:left_only"] = where(lambda r: not r["both"])
    # the target groups: seen by both cameras; their sizing figures are read on the uncut rows
    groups["target:in_reach_both"] = where(lambda r: r["in_reach"] and r["both"])
    groups["target:beyond_both"] = where(lambda r: not r["in_reach"] and r["both"])
    for family in FAMILIES:  # the "no family's median above 8 %" is read in the in-reach target group
        groups[f"target:in_reach_both:{family}"] = where(lambda r, f=family: r["in_reach"] and r["both"]
                                                         and r["family"] == f)
    groups["range:past_analysed_range"] = _group(past)
    return groups


def evaluate_half(datasets, *, true_disparity: bool) -> dict:
    from pipeline.measurement import evaluate_rendered
    from pipeline.segmentation.segment import MAX_RANGE_X_REACH

    result = evaluate_rendered(datasets, true_disparity=true_disparity, min_visible_px=MIN_VISIBLE_PX)
    rows = {(r["scene"], r["truth_id"]): r for r in result["rows"]}
    rocks, kinds = [], {}
    for dataset, scene in zip(datasets, result["scenes"]):
        extras, world = _truth_extras(dataset)
        kind = kinds.setdefault(scene_kind(world), {"scenes": 0, "truth_rocks": 0, "found": 0, "targets": 0,
                                                    "left_only": 0, "true_detections": 0})
        for key in ("truth_rocks", "found", "targets", "left_only", "true_detections"):
            kind[key] += scene[key]
        kind["scenes"] += 1
        missed = set(scene["missed"])
        for rock_id, rock in extras.items():
            if rock["visible_pixels"] < MIN_VISIBLE_PX:
                continue
            row = rows.get((dataset.name, rock_id))
            past = rock["distance_from_arm_cm"] > MAX_RANGE_X_REACH * 100 * dataset.arm.reach_m
            rocks.append({"family": rock["family"], "in_reach": bool(rock["within_reach"]), "past_range": past,
                          "both": rock["right_visible_fraction"] >= BOTH_CAMERAS_MIN_FRACTION,
                          "found": rock_id not in missed, "found_ranged": row is not None, "row": row})
    for kind in kinds.values():
        detections = kind["targets"] + kind["left_only"]
        kind["recall"] = kind["found"] / kind["truth_rocks"] if kind["truth_rocks"] else None
        kind["precision"] = kind["true_detections"] / detections if detections else None
    return {"scenes": len(datasets), "recall": result["recall"], "recall_ranged": result["recall_ranged"],
            "recall_stereo": result["recall_stereo"], "precision": result["precision"],
            "targets": result["rocks"], "seconds": {k: round(v, 2) for k, v in result["seconds"].items()},
            "by_scene_kind": kinds, "groups": _groups(rocks)}


def run() -> dict:
    from datasets import load

    seeds = world_seeds()
    started = time.perf_counter()
    folder, scenes, render_seconds = cached_scenes(seeds)
    render_wall = time.perf_counter() - started
    figures: dict = {
        "world_cache": str(folder.relative_to(ROOT)) if folder.is_relative_to(ROOT) else str(folder),
        "seeds": [seeds[0], seeds[-1]], "split": "tuning = even seeds, checking = odd seeds",
        "min_visible_px": MIN_VISIBLE_PX, "both_cameras_min_right_visible_fraction": BOTH_CAMERAS_MIN_FRACTION,
        "rendered_now": len(render_seconds),
        "render_s_per_scene_median": round(float(np.median(render_seconds)), 2) if render_seconds else None,
        "render_wall_s": round(render_wall, 1),
        "targets_checking_half_dense": {
            "in_reach_both_uncut": {"area_abs_rel_error_median_max": 0.05, "area_abs_rel_error_p90_max": 0.15,
                                    "area_rel_error_median_signed_abs_max": 0.02, "family_median_max": 0.08,
                                    "recall_min": 0.97, "precision_min": 0.97},
            "beyond_both_uncut": {"area_abs_rel_error_median_max": 0.10, "area_abs_rel_error_p90_max": 0.30},
            "distance_error_cm_median_max": 1.0, "orientation_error_deg_median_max": 0.5,
            "centroid_error_cm_median_max": 1.5},
        "halves": {},
    }
    for half in ("tuning", "checking"):
        datasets = [load(scenes[s]) for s in seeds if half_of(s) == half]
        entry = {}
        for route, exact in (("true_disparity", True), ("dense_sgbm", False)):
            route_started = time.perf_counter()
            entry[route] = evaluate_half(datasets, true_disparity=exact)
            entry[route]["pipeline_s_per_scene"] = round((time.perf_counter() - route_started) / len(datasets), 2)
        figures["halves"][half] = entry
    figures["load_average_1min"] = round(os.getloadavg()[0], 2)
    return figures


def _pct(value) -> str:
    return "-" if value is None else f"{100 * value:.1f} %"


def _cm(value) -> str:
    return "-" if value is None else f"{value:.2f}"


def markdown(figures: dict) -> str:
    """The short table: per half, dense and exact, the target groups, pooled, per family."""
    lines = [f"# rocks_world: seeds {figures['seeds'][0]}..{figures['seeds'][1]} ({figures['split']})", ""]
    for half, entry in figures["halves"].items():
        for route, result in entry.items():
            lines += [f"## {half} half, {route}: {result['scenes']} scenes, recall {_pct(result['recall'])} "
                      f"(without the left-only search {_pct(result['recall_ranged'])}), precision "
                      f"{_pct(result['precision'])}", "",
                      "| group | n | recall | ranged | cloud uncut: n, median, p90, signed | distance cm | "
                      "orientation deg | centroid cm | five-point uncut: median, p90 |",
                      "|---|---|---|---|---|---|---|---|---|"]
            for name, group in result["groups"].items():
                cloud, five = group["cloud_uncut"], group["five_point_uncut"]
                lines.append(
                    f"| {name} | {group['truth_rocks']} | {_pct(group['recall'])} | {_pct(group['recall_ranged'])} | "
                    f"{cloud['n_area']}, {_pct(cloud['area_abs_rel_error_median'])}, "
                    f"{_pct(cloud['area_abs_rel_error_p90'])}, {_pct(cloud['area_rel_error_median_signed'])} | "
                    f"{_cm(cloud['distance_error_cm_median'])} | {_cm(cloud['orientation_error_deg_median'])} | "
                    f"{_cm(group['cloud']['centroid_error_cm_median'])} | "
                    f"{_pct(five['area_abs_rel_error_median'])}, {_pct(five['area_abs_rel_error_p90'])} |")
            lines += ["", "| scene kind | scenes | recall | precision |", "|---|---|---|---|"]
            for kind, k in sorted(result["by_scene_kind"].items()):
                lines.append(f"| {kind} | {k['scenes']} | {_pct(k['recall'])} | {_pct(k['precision'])} |")
            lines.append("")
    return "\n".join(lines) + "\n"
