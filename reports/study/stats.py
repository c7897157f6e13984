"""The study's statistics: errors against the truth, bootstrap intervals, paired tests, Bland-Altman, classes.

Everything in percent where it is a relative size error (100 (estimate / truth - 1)); the confidence intervals
are scipy.stats.bootstrap percentile intervals of the median with a fixed seed (the same rocks give the same
numbers); the paired comparison is over the rocks both methods sized: the median of |error five-point| -
|error cloud| with its bootstrap interval and scipy.stats.wilcoxon (two-sided signed-rank test). Classes (of the
true rock): size and range as pipeline.measurement.study's; burial from truth.json's
buried_fraction_of_volume; visibility by the rock's visible pixels (the renderer records no occluded
fraction); family is not in our renderer's truth (one family of procedural rocks), so it is reported unknown.
"""
from __future__ import annotations

import math

import numpy as np

from pipeline.measurement.study import RANGE_CLASSES, SIZE_CLASSES

CONFIDENCE = 0.95
# name -> (title, unit, the truth field, bins (label, lo, hi) or None when the truth has no such field)
CLASSES = {
    "size": ("true size", "cm\u00b2", "area_cm2", SIZE_CLASSES),
    "range": ("true distance", "cm", "distance_cm", RANGE_CLASSES),
    "burial": ("buried fraction of volume", "%", "buried_pct",
               (("resting", 0.0, 20.0), ("partly buried", 20.0, 40.0), ("half buried", 40.0, math.inf))),
    "visibility": ("visible pixels", "px", "visible_px",
                   (("few", 0.0, 1000.0), ("some", 1000.0, 4000.0), ("many", 4000.0, math.inf))),
    "family": ("rock family", "", "family", None),
}
UNKNOWN_WHY = {"family": "not in truth.json: our renderer draws one family of procedural rocks"}


def interval_of(values, statistic, resamples: int, seed: int) -> list[float] | None:
    """[lo, hi]: the CONFIDENCE bootstrap percentile interval of `statistic` (a function of an array and an
    `axis`, e.g. np.median) over the finite `values`, resampled with a generator seeded by `seed`; None for
    fewer than 3 finite values, all equal, or no resamples."""
    from scipy.stats import bootstrap

    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    if len(values) < 3 or np.ptp(values) == 0 or resamples <= 0:
        return None
    interval = bootstrap((values,), statistic, n_resamples=resamples, confidence_level=CONFIDENCE,
                         method="percentile", rng=np.random.default_rng(seed)).confidence_interval
    return [float(interval.low), float(interval.high)]


def median_ci(values, resamples: int, seed: int) -> dict:
    """{"n", "median", "ci95": [lo, hi] or None}: the median and its bootstrap percentile interval (None for
    fewer than 3 values or all equal)."""
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    return {"n": int(len(values)), "median": float(np.median(values)) if len(values) else None,
            "ci95": interval_of(values, np.median, resamples, seed)}


def verdict(interval: dict | None, limit: float) -> str:
    """A target "figure <= limit" read from the figure's interval {"low", "high"}: "met" when all of it is
    <= limit, "not met" when all of it is above, "unresolved" when it straddles the limit or is None."""
    if interval is None or interval["low"] <= limit < interval["high"]:
        return "unresolved"
    return "met" if interval["high"] <= limit else "not met"


def bland_altman(a, b) -> dict:
    """Agreement of a with b: the percent difference 200 (a - b) / (a + b) against the mean (a + b) / 2.

    Returns {"n", "mean_cm2": [...], "difference_pct": [...], "bias_pct", "sd_pct", "loa_pct": [lo, hi]}
    (limits of agreement = bias -+ 1.96 sd; None with fewer than 2 pairs)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    ok = np.isfinite(a) & np.isfinite(b) & (a + b > 0)
    a, b = a[ok], b[ok]
    difference = 200.0 * (a - b) / (a + b)
    result = {"n": int(ok.sum()), "mean_cm2": ((a + b) / 2).tolist(), "difference_pct": difference.tolist(),
              "bias_pct": None, "sd_pct": None, "loa_pct": None}
    if len(a) >= 2:
        bias, sd = float(difference.mean()), float(difference.std(ddof=1))
        result.update(bias_pct=bias, sd_pct=sd, loa_pct=[bias - 1.96 * sd, bias + 1.96 * sd])
    return result


def paired(first, second, resamples: int, seed: int) -> dict:
    """first - second over the pairs where both are finite: the median difference with its interval and the
    Wilcoxon signed-rank test (two-sided; None when every difference is zero or there are fewer than 2)."""
    from scipy.stats import wilcoxon

    first, second = np.asarray(first, dtype=np.float64), np.asarray(second, dtype=np.float64)
    ok = np.isfinite(first) & np.isfinite(second)
    difference = first[ok] - second[ok]
    result = {**median_ci(difference, resamples, seed), "wilcoxon_statistic": None, "wilcoxon_p": None}
    if len(difference) >= 2 and np.any(difference != 0):
        test = wilcoxon(difference)
        result.update(wilcoxon_statistic=float(test.statistic), wilcoxon_p=float(test.pvalue))
    return result


def error_pct(rocks: list[dict], method: str) -> tuple[np.ndarray, np.ndarray]:
    """(signed, absolute) size error of `method` against the truth, percent, one per rock (NaN: no estimate)."""
    estimate = np.array([r["estimate"][method]["area_cm2"] for r in rocks], dtype=np.float64)
    truth = np.array([r["truth"]["area_cm2"] for r in rocks], dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        signed = 100.0 * (estimate / truth - 1.0)
    return signed, np.abs(signed)


def class_value(rock: dict, name: str):
    """The truth's value that `name`'s classes split on (None where unknown)."""
    truth = rock["truth"]
    field = CLASSES[name][2]
    if field == "buried_pct":
        fraction = truth.get("buried_fraction")
        return None if fraction is None else 100.0 * fraction
    return truth.get(field)


def class_label(rock: dict, name: str) -> str | None:
    """The rock's class under `name`, or None where the truth does not say."""
    bins = CLASSES[name][3]
    value = class_value(rock, name)
    if bins is None or value is None or not np.isfinite(value):
        return None
    return next((label for label, lo, hi in bins if lo <= value < hi), None)


def class_bins(name: str) -> list[dict] | None:
    bins = CLASSES[name][3]
    if bins is None:
        return None
    return [{"label": label, "from": lo, "to": None if math.isinf(hi) else hi} for label, lo, hi in bins]
