"""Per-pixel disparity uncertainty: sigma_d (px) of every estimate, calibrated on rendered truth.

Place in the flow: images -> reconstruction -> segmentation -> measurement -> TIndex -> reports. After the dense
stereo (`stereo.py`) this says how far each disparity can be trusted; `pipeline.measurement.uncertainty` turns
it into each rock's intervals. The model, the calibration and its figures: docs/notes/uncertainty.md.

Model: a lookup table over three things the matcher leaves behind, all whole-array operations:
- `measured` (left-right consistent) or filled by the WLS filter (Reconstruction.measured);
- texture: the grey level's standard deviation over a 5 x 5 window of the left image (a blank patch matches
  anywhere along the line);
- roughness: the disparity's standard deviation over a 5 x 5 window (a depth edge, where SGBM's smoothness
  term and the window straddle two surfaces, is where the large errors are).
Each cell's sigma is the 68.27th percentile of |error| of its pixels on the calibration scenes (so that
|error| / sigma is half-normal at one sigma: P(|e| <= sigma) = 0.6827); `calibrate_sigma_table` computes the
table from (estimate, truth) pairs, `calibration_curve` compares |e| / sigma with the half-normal.
`SIGMA_TABLE` was computed on the shipped stereo scenes and half of the held-out seeds (the tuning half;
docs/notes/uncertainty.md names them) with `python -m reports.benchmarks.uncertainty calibrate`.
"""
from __future__ import annotations

import cv2
import numpy as np

TEXTURE_EDGES = (3.0, 8.0)
"""Grey-level std (0..255) bin edges: < 3 blank, 3..8 weak, >= 8 textured."""
ROUGHNESS_EDGES = (0.25, 1.0)
"""Local disparity std (px) bin edges: < 0.25 smooth surface, 0.25..1 slanted or curved, >= 1 a depth edge."""
WINDOW = 5

SIGMA_TABLE = np.array([
    # measured: rows texture (blank, weak, textured), columns roughness (smooth, curved, edge)
    [[0.213, 0.273, 0.466], [0.130, 0.203, 0.519], [0.109, 0.179, 0.625]],
    # filled by the WLS filter (blank and at an edge: the fill of sky and backdrop beside a rock's top)
    [[0.967, 1.089, 102.836], [0.629, 0.717, 4.819], [0.555, 0.628, 2.293]],
], dtype=np.float32)
"""(2, 3, 3) sigma_d in px: [filled][texture bin][roughness bin] (see the module docstring)."""

HALF_NORMAL_QUANTILES = {0.5: 0.6745, 0.6827: 1.0, 0.9: 1.6449, 0.95: 1.96, 0.99: 2.5758}
"""Quantiles of |z| for z ~ N(0, 1): what |error| / sigma should read at each probability."""


def _local_std(image: np.ndarray) -> np.ndarray:
    mean = cv2.blur(image, (WINDOW, WINDOW))
    return np.sqrt(np.maximum(cv2.blur(image * image, (WINDOW, WINDOW)) - mean * mean, 0.0))


def sigma_features(left: np.ndarray, disparity: np.ndarray, measured: np.ndarray | None) -> tuple:
    """(filled, texture_bin, roughness_bin), each (H, W) int: the table's indices for every pixel.

    left: uint8 RGB or grey (H, W[, 3]); disparity: float32 (H, W) px, NaN where no estimate; measured: bool
    (H, W) or None (every estimate measured). A pixel next to a missing estimate reads the roughness of its
    finite neighbours only."""
    grey = left if left.ndim == 2 else cv2.cvtColor(np.ascontiguousarray(left), cv2.COLOR_RGB2GRAY)
    texture = _local_std(grey.astype(np.float32))
    finite = np.isfinite(disparity)
    d = np.where(finite, disparity, 0.0).astype(np.float32)
    weight = cv2.blur(finite.astype(np.float32), (WINDOW, WINDOW))
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = cv2.blur(d, (WINDOW, WINDOW)) / weight
        square = cv2.blur(d * d, (WINDOW, WINDOW)) / weight
    roughness = np.sqrt(np.maximum(np.nan_to_num(square - mean * mean), 0.0))
    filled = np.zeros(disparity.shape, dtype=np.intp) if measured is None else (~measured).astype(np.intp)
    return (filled, np.searchsorted(TEXTURE_EDGES, texture, side="right"),
            np.searchsorted(ROUGHNESS_EDGES, roughness, side="right"))


def disparity_sigma(left: np.ndarray, disparity: np.ndarray, measured: np.ndarray | None = None,
                    table: np.ndarray = SIGMA_TABLE) -> np.ndarray:
    """float32 (H, W): sigma_d in px of each disparity estimate (NaN where there is none).

    Arguments as `sigma_features`; `table` (2, 3, 3) px, default the calibrated SIGMA_TABLE. A Reconstruction:
    `disparity_sigma(rec.left, rec.disparity, rec.measured)` (for a multi-view set, the reference pair's)."""
    filled, texture, roughness = sigma_features(left, disparity, measured)
    sigma = np.asarray(table, dtype=np.float32)[filled, texture, roughness]
    return np.where(np.isfinite(disparity), sigma, np.nan).astype(np.float32)


def calibrate_sigma_table(features: list[tuple], errors: list[np.ndarray]) -> np.ndarray:
    """(2, 3, 3) table from the pixels of several scenes: each cell the 68.27th percentile of |error| (px).

    features: per scene `sigma_features(...)`, each restricted to the same pixels as the matching entry of
    errors (1-D float, estimate - truth, px). A cell without 50 pixels takes the median of its filled-flag's
    other cells."""
    filled = np.concatenate([f[0] for f in features])
    texture = np.concatenate([f[1] for f in features])
    roughness = np.concatenate([f[2] for f in features])
    error = np.abs(np.concatenate(errors))
    table = np.full((2, 3, 3), np.nan)
    for a in range(2):
        for b in range(3):
            for c in range(3):
                cell = error[(filled == a) & (texture == b) & (roughness == c)]
                if len(cell) >= 50:
                    table[a, b, c] = np.percentile(cell, 68.27)
        rest = table[a][np.isfinite(table[a])]
        table[a][~np.isfinite(table[a])] = np.median(rest) if len(rest) else 1.0
    return np.round(table, 3).astype(np.float32)


def calibration_curve(errors: np.ndarray, sigmas: np.ndarray) -> dict:
    """{probability: quantile of |error| / sigma} at HALF_NORMAL_QUANTILES' probabilities (1-D arrays, px):
    read against HALF_NORMAL_QUANTILES (1.0 at 0.6827 and 1.645 at 0.9 for a calibrated sigma)."""
    z = np.abs(np.asarray(errors, dtype=np.float64)) / np.asarray(sigmas, dtype=np.float64)
    z = z[np.isfinite(z)]
    return {p: round(float(np.quantile(z, p)), 3) if len(z) else None for p in HALF_NORMAL_QUANTILES}
