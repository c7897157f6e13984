"""The uncertainty fields of results.json: each scored target's 90 % intervals, p_touchable and p_rank1.

Place in the flow: images -> reconstruction -> segmentation -> measurement -> TIndex -> reports. `run` calls
`add_uncertainty` after the scoring (its own stage in timings.json, "uncertainty"): the per-pixel sigma_d
(`pipeline.reconstruction.disparity_sigma`), each rock's seeded draws (`pipeline.measurement.uncertainty`) and
one vectorised fuzzy evaluation of all of them. Field formats: reports/results.py; the model and its
calibration: docs/notes/uncertainty.md. `touchable` is not touched: it stays the paper's rule on the TIndex.
"""
from __future__ import annotations

import numpy as np

from reports.results import clean_number

INTERVAL_FIELDS = ("size_cm2_interval", "size_five_point_cm2_interval", "distance_cm_interval",
                   "orientation_deg_interval", "height_cm_interval", "tindex_interval")
UNCERTAINTY_FIELDS = (*INTERVAL_FIELDS, "p_touchable", "p_rank1")
SOLID = (0.1, 0.9)
"""A decision is solid when p_touchable is at most 0.1 or at least 0.9; between, the map draws a dashed ring."""


def _pair(values, digits: int = 3) -> list | None:
    if values is None:
        return None
    low, high = (clean_number(v, digits) for v in values)
    return None if low is None or high is None else [low, high]


def add_uncertainty(results: dict, dataset, reconstruction, targets, settings: dict, system,
                    segmentation=None) -> None:
    """Add UNCERTAINTY_FIELDS to every target record of `results` (the dict of `reports.run.build_results`).

    dataset: its datasets.Dataset (name seeds the draws; [arm] reach); reconstruction: the scene's
    Reconstruction; targets: the measured Targets (matched to the records by id); settings: run's (threshold,
    rules); system: the TouchabilitySystem that scored (`reports.run.scoring_system`); segmentation: the scene's
    Segmentation, whose heights give each rock's local ground residual (None: the residuals scale with the
    depth resolution instead).
    Intervals are [low, high], the 5 % and 95 % quantiles of the draws (cm^2, cm, degrees, %)."""
    from pipeline.measurement.uncertainty import (decision_summary, ground_context, interval, rock_draws,
                                                  rock_inputs, rock_rng, tindex_draws)
    from pipeline.reconstruction.disparity_sigma import disparity_sigma

    records = results.get("targets") or []
    if not records:
        return
    by_id = {str(t.id): t for t in targets}
    sigma = disparity_sigma(reconstruction.left, reconstruction.disparity, reconstruction.measured)
    heights, occupied = ground_context(segmentation)
    draws = [rock_draws(rock_inputs(by_id[str(r["id"])], reconstruction, sigma, heights, occupied),
                        rock_rng(dataset.name, r["id"])) for r in records]
    sizes = np.stack([d.size_five_point_cm2 if r["size_method"] == "five-point" and d.size_five_point_cm2 is not None
                      else d.size_cloud_cm2 for r, d in zip(records, draws)])
    distances = np.stack([d.distance_cm for d in draws])
    orientations = np.stack([d.orientation_deg for d in draws])
    svs = np.array([r["sv"] if r["sv"] is not None else 0.0 for r in records], dtype=float)
    tindex = tindex_draws(system, sizes, distances, orientations, svs, 100.0 * dataset.arm.reach_m)
    summary = decision_summary(tindex, float(settings["threshold"]))
    for i, (record, draw) in enumerate(zip(records, draws)):
        record.update(
            size_cm2_interval=_pair(interval(sizes[i])),
            size_five_point_cm2_interval=_pair(None if draw.size_five_point_cm2 is None
                                               else interval(draw.size_five_point_cm2)),
            distance_cm_interval=_pair(interval(distances[i])),
            orientation_deg_interval=_pair(interval(orientations[i])),
            height_cm_interval=_pair(None if not np.isfinite(draw.height_cm).all() else interval(draw.height_cm)),
            tindex_interval=_pair(summary["tindex_interval"][i]),
            p_touchable=clean_number(summary["p_touchable"][i], 4),
            p_rank1=clean_number(summary["p_rank1"][i], 4))


CSV_COLUMNS = tuple(f"{name[:-len('_interval')]}_{end}" for name in INTERVAL_FIELDS for end in ("low", "high")) \
    + ("p_touchable", "p_rank1")
"""summary.csv's uncertainty columns: each interval as <field>_low, <field>_high (e.g. tindex_low), then the
two probabilities."""


def csv_fields(record: dict) -> dict:
    """A target record's CSV_COLUMNS values (None where the record has no such field)."""
    row = {"p_touchable": record.get("p_touchable"), "p_rank1": record.get("p_rank1")}
    for name in INTERVAL_FIELDS:
        bounds = record.get(name) or (None, None)
        row[f"{name[:-len('_interval')]}_low"], row[f"{name[:-len('_interval')]}_high"] = bounds
    return row


def solid(record: dict) -> bool:
    """True unless the record's p_touchable lies strictly between SOLID's bounds (no p_touchable: solid)."""
    p = record.get("p_touchable")
    return p is None or not SOLID[0] < p < SOLID[1]


def interval_label(record: dict) -> str:
    """The TIndex with its 90 % interval for a label, e.g. "84.7% [78-90]"; "84.7%" without one."""
    tindex = record.get("tindex")
    if tindex is None:
        return ""
    bounds = record.get("tindex_interval")
    if not bounds:
        return f"{tindex:.1f}%"
    return f"{tindex:.1f}% [{bounds[0]:.0f}-{bounds[1]:.0f}]"
