"""Per-rock uncertainty: seeded draws of each rock's size, distance and orientation, and of its TIndex.

Place in the flow: images -> reconstruction -> segmentation -> measurement -> TIndex -> reports. After
`measure_targets` and the scoring, `rock_draws` gives each Target N joint draws of its fuzzy inputs and
`tindex_draws` runs them through the vectorised fuzzy evaluator (all rocks, all draws in one call); the
reports take the central 90 % intervals, p_touchable and p_rank1 from them. Model, calibration and figures:
docs/notes/uncertainty.md.

What one draw moves (all Gaussian, all from one seeded generator per rock):
1. the rock's disparity by delta_d ~ N(0, k_d * sigma), sigma the median of the per-pixel sigma_d
   (`pipeline.reconstruction.disparity_sigma`) over its mask and k_d the share of it that does not average
   out over the rock (the errors are correlated). The rock's depth scales by s = (d + doffs) / (d + doffs +
   delta_d): the centroid moves along its ray from the left camera, the point-cloud size by s^2;
2. the mask boundary by b ~ N(0, boundary_px) px on every side: length and width each grow by 2 b pixels' footprint;
3. what the two above do not cover (the hidden side's completion, the segmentation, the ground model):
   residuals fitted on the tuning scenes, each in the unit of what limits it, so that they carry over to
   another rig (docs/notes/uncertainty.md): the size by a factor exp(N(0, size_log_sd / sqrt(F))), F the
   footprint in pixels (length x width / pixel_cm^2: a boundary error of a few pixels is a share of the
   footprint that falls as 1 / sqrt(F)); the centroid by N(0, along_ground * g) along the left camera's
   horizontal ray and N(0, across_ground * g) across it, g the ground model's residual at the rock
   (`ground_spread_cm`: the robust spread of the heights in a ring around the mask, cm; where there is no
   ring, sigma_z = depth x sigma / disparity, the rock's depth resolution): the footprint is what stands above
   the local ground, so it moves where that ground is poorly modelled.
The height scales with the depth and has its own residual N(0, height_ground * g) cm, drawn last.
The five-point size has its own: each of its five matches' disparity by N(0, its pixel's sigma_d), its four
extreme pixels by N(0, boundary_px) along their axis, and its own residual factor exp(N(0, s)), s the root
of the sum of squares of five_point_log_sd / sqrt(F) and |log(five-point size / point-cloud size)|: the two
methods measure one footprint, and their disagreement is a per-rock estimate of the cruder one's error.
Every constant's provenance is in `UncertaintyModel`; N draws cost microseconds per rock (no re-sizing).
"""
from __future__ import annotations

import warnings
import zlib
from dataclasses import dataclass

import numpy as np

DRAWS = 2000
"""Draws per rock (the issue asks for at least 1,000)."""
SEED = 22
"""Base of every rock's generator: np.random.default_rng([SEED, crc32(dataset name), rock id])."""


@dataclass(frozen=True)
class UncertaintyModel:
    """The constants of the draws (module docstring), fitted on the tuning half (docs/notes/uncertainty.md) by
    `python -m reports.benchmarks.uncertainty calibrate`: k_d and the residuals so that the tuning half's 90 %
    intervals cover 90 % of the truth; boundary_px fixed at one pixel (the issue's +-1 px)."""

    rock_disparity_factor: float = 0.353
    boundary_px: float = 1.0
    size_log_sd: float = 6.7
    """sd of log size for a footprint of one pixel (it is divided by the root of the footprint in pixels)."""
    five_point_log_sd: float = 4.8
    """The same for the five-point size (beside its disagreement with the point-cloud size: `disagreement`)."""
    disagreement: float = 1.0
    """Weight of |log(five-point size / point-cloud size)| in the five-point size's log sd; 1 (not fitted): the
    disagreement of two measurements of one footprint taken as one sd of the cruder one."""
    along_ground: float = 3.0
    """Centroid residual along the camera's horizontal ray, in units of the local ground's spread."""
    across_ground: float = 1.4
    """Across that ray (horizontal), in the same units."""
    height_ground: float = 0.88
    """Height residual (cm), in units of the local ground's spread (`RockInputs.ground_spread`)."""


@dataclass
class RockDraws:
    """N joint draws of one rock's fuzzy inputs (each (N,) float64): sizes cm^2, distance cm, orientation deg,
    and its height cm (not a fuzzy input). size_five_point_cm2 is None where the five-point method failed."""

    size_cloud_cm2: np.ndarray
    size_five_point_cm2: np.ndarray | None
    distance_cm: np.ndarray
    orientation_deg: np.ndarray
    height_cm: np.ndarray | None = None


def rock_rng(dataset_name: str, rock_id) -> np.random.Generator:
    """The rock's own generator: the same dataset name and rock id give the same draws."""
    return np.random.default_rng([SEED, zlib.crc32(str(dataset_name).encode()), zlib.crc32(str(rock_id).encode())])


@dataclass
class RockInputs:
    """What the draws of one rock start from (`rock_inputs`): a few numbers, no images."""

    disparity_px: float
    """Median disparity + doffs over the mask (NaN: none)."""
    sigma_px: float
    """Median of sigma_d over the mask (the rock's disparity is a median too: a few wild pixels move neither)."""
    pixel_cm: float
    """One pixel's footprint at the rock's median depth (cm)."""
    length_cm: float
    width_cm: float
    centroid_arm_m: np.ndarray
    camera_arm_m: np.ndarray
    height_cm: float = float("nan")
    """The point cloud's height (cm; NaN: none)."""
    five_disparities: np.ndarray | None = None
    """(4,) P1..P4 disparity + doffs (px), None where the five-point method failed; with five_sigma_px (4,),
    five_points_px (4, 2) and the camera (fx, fy, cx, cy, baseline_m) in five_camera."""
    five_sigma_px: np.ndarray | None = None
    five_points_px: np.ndarray | None = None
    five_camera: tuple | None = None
    depth_cm: float = float("nan")
    """The rock's median depth in the left camera's frame (cm; NaN: unknown)."""
    ground_cm: float = float("nan")
    """The ground model's residual at the rock (`ground_spread_cm`, cm; NaN: unknown)."""

    def sigma_z_cm(self) -> float:
        """The rock's depth resolution, depth x sigma_px / disparity_px (cm); one pixel's footprint where the
        depth or the disparity is unknown."""
        value = self.depth_cm * self.sigma_px / self.disparity_px
        return float(value) if np.isfinite(value) and value > 0 else float(self.pixel_cm)

    def ground_spread(self) -> float:
        """ground_cm where known, else sigma_z_cm (cm): the scale of the centroid's and the height's residuals."""
        return float(self.ground_cm) if np.isfinite(self.ground_cm) and self.ground_cm > 0 else self.sigma_z_cm()

    def footprint_px(self) -> float:
        """length x width in pixels of the rock's footprint at its depth (at least 1)."""
        return max(self.length_cm * self.width_cm / max(self.pixel_cm, 1e-9) ** 2, 1.0)


def ground_spread_cm(mask: np.ndarray, heights: np.ndarray, occupied: np.ndarray, inner_px: int = 4,
                     outer_px: int = 12) -> float:
    """The ground model's residual at a rock (cm): 1.4826 x the MAD of the heights above the ground model (m,
    the segmentation's (H, W) `heights`) in a ring inner_px..outer_px (city-block) outside the (H, W) `mask`,
    leaving out every rock's pixels (`occupied`, (H, W) bool). NaN with fewer than 10 such pixels. Where the
    ground model fits the ground around a rock badly, the rock's height above it is off by as much."""
    from scipy import ndimage

    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not len(rows):
        return float("nan")
    r0, r1 = max(rows[0] - outer_px, 0), min(rows[-1] + outer_px + 1, mask.shape[0])
    c0, c1 = max(cols[0] - outer_px, 0), min(cols[-1] + outer_px + 1, mask.shape[1])
    window = mask[r0:r1, c0:c1]
    ring = ndimage.binary_dilation(window, iterations=outer_px) & ~ndimage.binary_dilation(window, iterations=inner_px)
    values = heights[r0:r1, c0:c1][ring & ~occupied[r0:r1, c0:c1]]
    values = values[np.isfinite(values)]
    if len(values) < 10:
        return float("nan")
    return float(100.0 * 1.4826 * np.median(np.abs(values - np.median(values))))


def ground_context(segmentation) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(heights, occupied) for `rock_inputs` from a Segmentation: its (H, W) heights map (m) and the union of
    its rocks' masks; (None, None) where it has no heights map."""
    if segmentation is None or segmentation.heights is None:
        return None, None
    occupied = np.zeros(segmentation.heights.shape, dtype=bool)
    for rock in segmentation.rocks:
        occupied |= rock.mask
    return segmentation.heights, occupied


def rock_inputs(target, rec, sigma: np.ndarray, heights: np.ndarray | None = None,
                occupied: np.ndarray | None = None) -> RockInputs:
    """The ingredients of one Target's draws. target: a `pipeline.measurement.Target` with a finite arm-frame
    centroid; rec: its Reconstruction (with an arm frame); sigma: (H, W) px, `disparity_sigma` of rec;
    heights, occupied: the segmentation's heights map and the union of its rocks' masks, for `ground_spread_cm`
    (None: unknown, the residuals then scale with sigma_z)."""
    d = rec.disparity[target.mask]
    s_pix = sigma[target.mask]
    finite = np.isfinite(d) & np.isfinite(s_pix)
    z = rec.points_camera[..., 2][target.mask]
    depth_cm = 100.0 * float(np.nanmedian(z)) if np.isfinite(z).any() else float("nan")
    inputs = RockInputs(
        disparity_px=float(np.median(d[finite])) + rec.doffs if finite.any() else float("nan"),
        sigma_px=float(np.median(s_pix[finite])) if finite.any() else 1.0,
        pixel_cm=depth_cm / rec.intrinsics.fx if np.isfinite(depth_cm) else 0.0, depth_cm=depth_cm,
        length_cm=float(target.length_cm), width_cm=float(target.width_cm), height_cm=float(target.height_cm),
        centroid_arm_m=np.asarray(target.centroid_arm_m, dtype=np.float64),
        camera_arm_m=np.asarray(rec.T_arm_from_camera, dtype=np.float64)[:3, 3],
        ground_cm=float("nan") if heights is None or occupied is None
        else ground_spread_cm(target.mask, heights, occupied))
    five = target.five_point
    if five is not None and five.disparities is not None and np.isfinite(five.disparities[:4]).all():
        height, width = sigma.shape
        at = np.rint(np.asarray(five.matched_px, dtype=np.float64)[:4]).astype(int)
        s = sigma[np.clip(at[:, 1], 0, height - 1), np.clip(at[:, 0], 0, width - 1)]
        K = rec.intrinsics
        inputs.five_disparities = np.asarray(five.disparities[:4], dtype=np.float64) + rec.doffs
        inputs.five_sigma_px = np.where(np.isfinite(s), s, inputs.sigma_px)
        inputs.five_points_px = np.asarray(five.points_px, dtype=np.float64)[:4]
        inputs.five_camera = (K.fx, K.fy, K.cx, K.cy, float(rec.baseline_m))
    return inputs


def rock_draws(inputs: RockInputs, rng: np.random.Generator, n: int = DRAWS,
               model: UncertaintyModel = UncertaintyModel()) -> RockDraws:
    """N joint draws of one rock's inputs (module docstring) from its `rock_inputs`; rng: `rock_rng`."""
    delta = rng.standard_normal(n) * model.rock_disparity_factor * inputs.sigma_px
    d_rock = inputs.disparity_px
    scale = d_rock / np.maximum(d_rock + delta, 1e-3) if np.isfinite(d_rock) else np.ones(n)
    boundary = rng.standard_normal(n) * model.boundary_px * inputs.pixel_cm
    relative = 1.0 / np.sqrt(inputs.footprint_px())
    size = (np.maximum(inputs.length_cm + 2 * boundary, 0.0) * np.maximum(inputs.width_cm + 2 * boundary, 0.0)
            * scale**2 * np.exp(rng.standard_normal(n) * model.size_log_sd * relative))
    centroid, camera = inputs.centroid_arm_m, inputs.camera_arm_m
    points = camera + scale[:, None] * (centroid - camera)   # along the ray from the left camera
    ray = np.array([centroid[0] - camera[0], centroid[1] - camera[1], 0.0])
    ray /= max(np.linalg.norm(ray), 1e-9)
    across = np.array([ray[1], -ray[0], 0.0])
    spread_m = inputs.ground_spread() / 100.0
    points = points + np.outer(rng.standard_normal(n) * model.along_ground * spread_m, ray) \
        + np.outer(rng.standard_normal(n) * model.across_ground * spread_m, across)
    distance = 100.0 * np.linalg.norm(points, axis=1)
    orientation = np.degrees(np.arctan2(points[:, 0], points[:, 1]))
    five = _five_point_draws(inputs, rng, n, model) if inputs.five_disparities is not None else None
    # drawn last, so that adding it left every earlier draw (and the constants fitted on them) as it was
    height = inputs.height_cm * scale + rng.standard_normal(n) * model.height_ground * inputs.ground_spread()
    return RockDraws(size_cloud_cm2=size, size_five_point_cm2=five, distance_cm=distance, orientation_deg=orientation,
                     height_cm=height)


def _five_point_draws(inputs: RockInputs, rng: np.random.Generator, n: int, model: UncertaintyModel) -> np.ndarray:
    """(N,) five-point sizes cm^2 from its four extreme matches' own uncertainty (module docstring)."""
    disparities = inputs.five_disparities[None, :] + rng.standard_normal((n, 4)) * inputs.five_sigma_px[None, :]
    uv = np.broadcast_to(inputs.five_points_px, (n, 4, 2)).copy()
    shift = rng.standard_normal((n, 4)) * model.boundary_px
    uv[:, :2, 1] += shift[:, :2]   # P1, P2: the top and bottom pixels move vertically
    uv[:, 2:, 0] += shift[:, 2:]   # P3, P4: the left and right pixels move horizontally
    sizes = _five_point_sizes(inputs.five_camera, np.concatenate([inputs.five_disparities[None, :], disparities]),
                              np.concatenate([inputs.five_points_px[None], uv]))
    measured, cloud = sizes[0], inputs.length_cm * inputs.width_cm
    disagreement = abs(np.log(measured / cloud)) if measured > 0 and cloud > 0 else 0.0
    sd = np.hypot(model.five_point_log_sd / np.sqrt(inputs.footprint_px()), model.disagreement * disagreement)
    return sizes[1:] * np.exp(rng.standard_normal(n) * sd)


def _five_point_sizes(camera: tuple, disparities: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(M,) five-point sizes cm^2 (length P3-P4 x width P1-P2) from (M, 4) disparities (px, doffs added) and
    (M, 4, 2) pixels, camera = (fx, fy, cx, cy, baseline_m)."""
    fx, fy, cx, cy, baseline = camera
    z = fx * baseline / np.maximum(disparities, 1e-3)
    xyz = np.stack([(uv[..., 0] - cx) * z / fx, (uv[..., 1] - cy) * z / fy, z], axis=-1)
    length = 100 * np.linalg.norm(xyz[:, 3] - xyz[:, 2], axis=1)
    width = 100 * np.linalg.norm(xyz[:, 0] - xyz[:, 1], axis=1)
    return length * width


def tindex_draws(system, sizes: np.ndarray, distances: np.ndarray, orientations: np.ndarray, svs: np.ndarray,
                 reach_cm: float) -> np.ndarray:
    """(R, N) TIndex % of R rocks' N draws in one vectorised call (`fuzzy.TouchabilitySystem.evaluate`).

    sizes, distances, orientations: (R, N) cm^2, cm, deg; svs: (R,). A draw beyond the reach scores 0 (the
    system's hard limit); inputs outside a universe are clipped, silently here (the point estimate's
    scoring already notes it)."""
    from fuzzy import FuzzyInputWarning

    sv = np.broadcast_to(np.asarray(svs, dtype=np.float64)[:, None], np.shape(sizes))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FuzzyInputWarning)
        return np.asarray(system.evaluate(np.maximum(sizes, 0.0), distances, orientations, sv, reach_cm=reach_cm))


def decision_summary(tindex: np.ndarray, threshold: float) -> dict:
    """From (R, N) TIndex draws: per rock `tindex_interval` [5 %, 95 %] quantiles, `p_touchable` (share of
    draws above `threshold`, the paper's rule per draw) and `p_rank1` (share of draws in which the rock has the
    highest TIndex; a tie goes to the earlier rock, as the ranking does). Lists of length R."""
    tindex = np.asarray(tindex, dtype=np.float64)
    first = np.argmax(tindex, axis=0)
    return {"tindex_interval": interval(tindex), "p_touchable": (tindex > threshold).mean(axis=1),
            "p_rank1": np.bincount(first, minlength=len(tindex)) / tindex.shape[1]}


def interval(values: np.ndarray) -> np.ndarray:
    """The central 90 % of draws (N,) or (R, N): [5 %, 95 %] quantiles, (2,) or (R, 2)."""
    return np.moveaxis(np.quantile(np.asarray(values, dtype=np.float64), [0.05, 0.95], axis=-1), 0, -1)
