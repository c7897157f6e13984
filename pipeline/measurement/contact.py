"""The contact patch: where on a rock the instrument's contact plate can sit, and how flat that place is.

Place in the flow: images -> reconstruction -> segmentation -> measurement -> TIndex -> reports; the placement
step (`pipeline.measurement.placement`) runs `best_patch` on each target's points before the arm's reach and
clearance. Figures against the rendered truth: docs/notes/placement.md.

Candidates: the rock's points (arm frame, metres) are binned on a grid of the contact radius across the local
vertical (the ground model's normal under the rock); the `max_candidates` cells of the greatest mean height are
the candidates. A candidate's patch is first the points within the contact radius of its cell's mean position,
seen along the vertical (so a noisy point's height moves nothing), with a least-squares plane; the `refine`
best by that fit then take the points within the disc on that plane (and within SLAB_M of it):
- plane: least squares, then iteratively reweighted (Tukey's biweight on the residuals, scale 4.685 x the MAD
  of the residuals, floor 0.5 mm): a mismatched pixel or a step at the rim does not tilt it;
- tilt: the normal's angle from the local vertical (degrees); roughness: RMS and max |residual| of every patch
  point to that plane (mm);
- coverage: the share of the disc (cells of a quarter radius in the plane) that holds a point.
The best patch is covered (coverage >= `min_coverage`), then, first, within both limits (tilt, RMS roughness),
then by the least of tilt / max_tilt + roughness / max_roughness + depth below the rock's top / diameter.
Given the rock's points, `best_patch` then pools that patch with its overlapping covered neighbours within
the limits (`pooled_patch`: normals and centres averaged with weights 1 / the plane fit's normal variance).
Given the pair's depth noise (`StereoNoise`), a patch whose points are noisier than NOISE_FLOOR_MM along its
normal takes its normal from a quadric over a wider disc (`steadied`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from datasets.model import InstrumentConfig


SLAB_M = 0.02
"""A refined patch keeps the points within this distance of the plain fit's plane (and within the disc)."""
MIN_COVERAGE = 0.6
"""A patch is covered when its points fill this share of the disc (cells of a quarter radius). Set on the tuning
half of the placement bench by the least 90th percentile of the normal error over 0.5..0.9 (0.6 since the
normal is `steadied`, by 0.02 deg over 0.5; docs/notes/placement.md)."""
Instrument = InstrumentConfig
"""The instrument's contact plate and its limits ([instrument] of dataset.toml, datasets.InstrumentConfig)."""
NOISE_FLOOR_MM = 3.0
"""Depth noise along the normal (mm, `StereoNoise.along_mm`) above which `steadied` widens the normal's fit.
Set on the tuning half of the placement bench (3.0 of 1..5 mm: the least 90th percentile of the normal error
with the in-reach one no worse than without, then the least median; docs/notes/placement.md)."""
SUPPORT = 1.5
"""`steadied`'s quadric is fitted over this x the contact radius: the least of 1.25 / 1.5 / 1.75 / 2 at which
it was nearer the truth than the pooled plane on a noisy synthetic top (tests/test_placement.py)."""


@dataclass(frozen=True)
class StereoNoise:
    """A stereo pair's depth noise in the arm frame: a point at depth z (along the left camera's optical axis)
    is off along its ray by sigma_z = z^2 sigma_d / (f B) (the segmentation's noise model)."""

    camera_m: np.ndarray
    """(3,) the left camera's centre, arm frame, metres."""
    axis: np.ndarray
    """(3,) unit, its optical axis in the arm frame."""
    focal_baseline: float
    """f (px) x B (m)."""
    sigma_d_px: float = 0.25

    def along_mm(self, points: np.ndarray, normal: np.ndarray) -> float:
        """RMS over `points` (N, 3) of that noise projected on the unit `normal` (3,), in mm."""
        rays = np.asarray(points, dtype=np.float64) - self.camera_m
        depth = rays @ self.axis
        sigma = depth**2 * self.sigma_d_px / self.focal_baseline
        along = sigma * np.abs(rays @ normal) / np.linalg.norm(rays, axis=1)
        return float(1e3 * np.sqrt(np.mean(along**2))) if len(along) else 0.0


@dataclass(frozen=True)
class Patch:
    """One candidate contact patch (arm frame, metres; angles in degrees; roughness in mm)."""

    centre: np.ndarray
    """(3,) the patch points' (weighted) centroid, on the fitted plane: where the plate's centre touches."""
    normal: np.ndarray
    """(3,) unit, pointing away from the rock (the local vertical's side)."""
    tilt_deg: float
    roughness_rms_mm: float
    roughness_max_mm: float
    coverage: float
    """0..1 of the disc holding points."""
    points: int
    depth_m: float
    """How far the centre lies below the rock's highest point, along the local vertical."""
    normal_sigma_deg: float = 0.0
    """The normal's standard error from its own points' least-squares plane (`normal_sigma_deg`)."""

    def within(self, instrument: Instrument) -> bool:
        """Tilt and RMS roughness within the instrument's limits."""
        return instrument.within(self.tilt_deg, self.roughness_rms_mm)


def fit_plane(points: np.ndarray, iterations: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robust plane of points (N >= 3, 3): (centre (3,), unit normal (3,), residuals (N,) m, signed).

    Least squares (the weighted scatter matrix's least eigenvector), then `iterations` rounds of Tukey biweight weights
    on the residuals (see the module docstring); the normal's sign is not fixed here."""
    points = np.asarray(points, dtype=np.float64)
    weights = np.ones(len(points))
    for round_ in range(iterations + 1):
        w = weights / weights.sum()
        centre = w @ points
        centred = points - centre
        _, vectors = np.linalg.eigh((centred * w[:, None]).T @ centred)   # 3x3 weighted scatter
        normal = vectors[:, 0]
        residuals = centred @ normal
        if round_ == iterations:
            break
        next_weights = biweight(residuals)
        if next_weights.sum() < 3:
            break
        weights = next_weights
    return centre, normal, residuals


def biweight(residuals: np.ndarray) -> np.ndarray:
    """Tukey's biweight weights (N,) in 0..1 of residuals (N,) m: scale 4.685 x the MAD (floor 0.5 mm)."""
    scale = max(4.685 * 1.4826 * _median(np.abs(residuals - _median(residuals))), 5e-4)
    r = residuals / scale
    return np.where(np.abs(r) < 1.0, (1.0 - r * r) ** 2, 0.0)


def _median(values: np.ndarray) -> float:
    """np.median of a finite 1-D array, bit for bit (the mean of the two middle values for an even count), by
    one partition: np.median's own checks were a fifth of the patch search's time."""
    n = len(values)
    middle = n // 2
    if n == 0:
        return math.nan
    if n % 2:
        return float(np.partition(values, middle)[middle])
    low, high = np.partition(values, (middle - 1, middle))[middle - 1:middle + 1]
    return float((low + high) / 2.0)


def finite_rows(points) -> np.ndarray:
    """The rows (N, 3) float64 of `points` with no NaN or infinity (the array itself when all are finite)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return points if np.isfinite(points).all() else points[np.isfinite(points).all(axis=1)]


def tilt_deg(normal: np.ndarray, vertical: np.ndarray) -> float:
    """The angle (degrees) of a unit normal (3,) from the unit local vertical (3,)."""
    return float(np.degrees(np.arccos(np.clip(normal @ vertical, -1.0, 1.0))))


def on_disc(offsets: np.ndarray, normal: np.ndarray, radius: float) -> np.ndarray:
    """(N,) bool: which offsets (N, 3) m from a patch centre lie on its disc: within SLAB_M of the plane of the
    unit `normal` and within `radius` across it."""
    height = offsets @ normal
    return (np.abs(height) <= SLAB_M) & (np.einsum("ij,ij->i", offsets, offsets) - height**2 <= radius * radius)


def plane_basis(normal) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,) across a unit normal (3,), orthogonal to it and to each other."""
    n0, n1, n2 = (float(v) for v in normal)
    if abs(n0) < 0.9:   # normal x (1, 0, 0)
        a = (0.0, n2, -n1)
    else:               # normal x (0, 1, 0)
        a = (-n2, 0.0, n0)
    length = (a[0] ** 2 + a[1] ** 2 + a[2] ** 2) ** 0.5
    e1 = (a[0] / length, a[1] / length, a[2] / length)
    e2 = (n1 * e1[2] - n2 * e1[1], n2 * e1[0] - n0 * e1[2], n0 * e1[1] - n1 * e1[0])
    return np.array(e1), np.array(e2)


def normal_sigma_deg(variances, count: int) -> float:
    """The standard error (degrees) of a least-squares plane's normal from `count` points whose covariance
    has the eigenvalues `variances` (ascending, m^2: residual, then the two in-plane spreads).

    The plane-fit covariance: each in-plane direction's slope has variance residual / (N spread), so the
    normal's angle sd is sqrt(residual / N (1 / spread1 + 1 / spread2)). It weights candidates against each
    other (`pooled_patch`); correlated stereo noise makes it too small in absolute terms."""
    residual, spread1, spread2 = (max(float(v), 0.0) for v in variances)
    return math.degrees(math.sqrt(residual / max(count, 1) * (1.0 / max(spread1, 1e-12) + 1.0 / max(spread2, 1e-12))))


_DISC = (np.arange(-4, 4) + 0.5) ** 2
_DISC_CELLS = (_DISC[:, None] + _DISC[None, :]) <= 16.0   # the 8 x 8 cells (quarter radius) inside the disc


def _coverage(offsets: np.ndarray, normal: np.ndarray, radius: float) -> float:
    """Share of the disc (radius, centred at 0, across `normal`) whose cells of radius / 4 hold an offset."""
    e1, e2 = plane_basis(normal)
    ij = np.floor(np.stack([offsets @ e1, offsets @ e2], 1) / (radius / 4.0)).astype(int) + 4
    ij = ij[((ij >= 0) & (ij < 8)).all(axis=1)]
    held = np.zeros((8, 8), dtype=bool)
    held[ij[:, 0], ij[:, 1]] = True
    return float((held & _DISC_CELLS).sum() / _DISC_CELLS.sum())


def candidate_patches(points_arm: np.ndarray, vertical: np.ndarray, instrument: Instrument,
                      max_candidates: int = 32, refine: int = 6, min_coverage: float = MIN_COVERAGE) -> list[Patch]:
    """The candidate patches of one rock (see the module docstring), highest first.

    points_arm (N, 3) metres; vertical (3,) unit, the local up. Every candidate gets a plain least-squares
    plane; the `refine` best of them by `best_patch`'s order are fitted again robustly. Returns [] when the
    rock has fewer than 10 points."""
    points = finite_rows(points_arm)
    if len(points) < 10:
        return []
    vertical = np.asarray(vertical, dtype=np.float64) / np.linalg.norm(vertical)
    radius = instrument.contact_diameter_m / 2.0
    heights = points @ vertical
    top = float(np.percentile(heights, 99.5))   # the rock's top, not its one highest (noisiest) point
    e1, e2 = plane_basis(vertical)
    grid = _cell_grid(np.stack([points @ e1, points @ e2], 1), radius)
    cell, counts = grid.cell, np.diff(grid.bounds)
    cell_ab = np.stack([np.bincount(cell, grid.ab[:, 0]), np.bincount(cell, grid.ab[:, 1])], 1) / counts[:, None]
    cell_height = np.bincount(cell, heights) / counts
    chosen = np.argsort(-cell_height, kind="stable")[:max_candidates]
    near = _disc_members(cell_ab[chosen], radius, grid)
    patches = _plain_patches(points, [n for n in near if len(n) >= 6], vertical, radius, top)
    # the few best by the plain fit's figures: the points within the disc on that plane, fitted robustly (a
    # robust fit of every candidate would cost 5x); a point of the disc on that plane lies within
    # hypot(radius, SLAB_M) of its centre, so across too
    order = sorted(range(len(patches)), key=lambda i: _rank(patches[i], instrument, min_coverage))[:refine]
    across = np.array([[patches[i].centre @ e1, patches[i].centre @ e2] for i in order]).reshape(-1, 2)
    for i, near in zip(order, _disc_members(across, math.hypot(radius, SLAB_M), grid)):
        plain = patches[i]
        inside = on_disc(points[near] - plain.centre, plain.normal, radius)
        if inside.sum() >= 6:
            patches[i] = _patch(points[near[inside]], vertical, radius, top)
    return patches


class _Grid(NamedTuple):
    """Points (N, 2) across the vertical binned on square cells (`_cell_grid`), for `_disc_members`."""

    side: float
    """The cells' side, m."""
    low: np.ndarray
    """(2,) the lowest cell's (row, column); rows and columns below are counted from it."""
    width: int
    """Columns: a cell's key is row * width + column."""
    keys: np.ndarray
    """(C,) the held cells' keys, ascending."""
    cell: np.ndarray
    """(N,) each point's cell (an index into keys)."""
    by_cell: np.ndarray
    """(N,) the points' indices cell by cell (ascending within a cell); cell c's are by_cell[bounds[c]:bounds[c + 1]]."""
    bounds: np.ndarray
    ab: np.ndarray
    """(N, 2) the points, m."""
    a: np.ndarray
    """(N,) ab[by_cell, 0], contiguous: a disc search reads its cells' points without gathering rows."""
    b: np.ndarray
    """(N,) ab[by_cell, 1], contiguous."""


def _cell_grid(ab: np.ndarray, side: float) -> _Grid:
    """The points ab (N, 2) m on cells of `side` m (one stable sort: np.unique's keys, inverse and counts)."""
    ij = np.floor(ab / side).astype(np.int64)
    low = ij.min(axis=0)
    ij -= low
    width = int(ij[:, 1].max()) + 1
    flat = ij[:, 0] * width + ij[:, 1]
    by_cell = np.argsort(flat, kind="stable")
    ordered = flat[by_cell]
    first = np.concatenate([[True], ordered[1:] != ordered[:-1]])
    cell = np.empty(len(flat), dtype=np.int64)
    cell[by_cell] = np.cumsum(first) - 1
    starts = np.flatnonzero(first)
    return _Grid(side, low, width, ordered[starts], cell, by_cell, np.append(starts, len(flat)), ab,
                 np.ascontiguousarray(ab[by_cell, 0]), np.ascontiguousarray(ab[by_cell, 1]))


def _disc_members(centres: np.ndarray, reach: float, grid: _Grid) -> list[np.ndarray]:
    """For each of `centres` (K, 2), the ascending indices of the points within `reach` of it, all in one pass.

    A point within `reach` lies within ceil(reach / side) cells of the centre's own cell, so only those cells'
    points are measured (no KD-tree: a tree over a near rock's 30,000 points took longer to build than all the
    queries)."""
    if not len(centres):
        return []
    home = np.floor(centres / grid.side).astype(np.int64) - grid.low
    span = math.ceil(reach / grid.side)
    steps = np.array([(di, dj) for di in range(-span, span + 1) for dj in range(-span, span + 1)])
    around = home[:, None, :] + steps[None]                                    # (K, steps, 2)
    ok = (around[..., 0] >= 0) & (around[..., 1] >= 0) & (around[..., 1] < grid.width)
    wanted = around[..., 0] * grid.width + around[..., 1]
    slot = np.minimum(np.searchsorted(grid.keys, wanted), len(grid.keys) - 1)
    ok &= grid.keys[slot] == wanted
    owner_of_cell = np.nonzero(ok)[0]
    cells = slot[ok]
    lengths = grid.bounds[cells + 1] - grid.bounds[cells]
    ends = np.cumsum(lengths)
    positions = np.repeat(grid.bounds[cells] - (ends - lengths), lengths) + np.arange(ends[-1] if len(ends) else 0)
    owner = np.repeat(owner_of_cell, lengths)
    da = grid.a[positions] - np.repeat(centres[owner_of_cell, 0], lengths)
    db = grid.b[positions] - np.repeat(centres[owner_of_cell, 1], lengths)
    keep = da * da + db * db <= reach * reach
    n = len(grid.ab)
    key = np.sort(owner[keep] * n + grid.by_cell[positions[keep]])   # by candidate, then ascending index
    owner, members = np.divmod(key, n)
    return np.split(members, np.searchsorted(owner, np.arange(1, len(centres))))


def _plain_patches(points: np.ndarray, members: list[np.ndarray], vertical: np.ndarray, radius: float,
                   top: float) -> list[Patch]:
    """Least-squares patches of many candidates at once (members: each one's point indices): the same figures
    as `_patch(..., iterations=0)` one by one, from sums over all candidates' points (one numpy pass, not
    one per candidate: the per-call overhead was most of a rock's time)."""
    if not members:
        return []
    origin = points.mean(axis=0)   # centred first: the second moments keep their precision
    counts = np.array([len(m) for m in members])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])

    def each(rows):   # a candidate's row for each of its points (np.repeat: a fancy index took 3x as long)
        return np.repeat(rows, counts, axis=0)

    owner = each(np.arange(len(members)))
    P = points[np.concatenate(members)] - origin
    means = np.add.reduceat(P, starts, axis=0) / counts[:, None]
    pairs = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))   # the scatter's six distinct products
    sums = np.add.reduceat(np.stack([P[:, a] * P[:, b] for a, b in pairs], 1), starts, axis=0)
    second = sums[:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(-1, 3, 3) / counts[:, None, None]
    values, vectors = np.linalg.eigh(second - means[:, :, None] * means[:, None, :])
    normals = vectors[:, :, 0] * np.where(vectors[:, :, 0] @ vertical < 0, -1.0, 1.0)[:, None]
    offsets = P - each(means)
    residuals = np.einsum("ij,ij->i", offsets, each(normals))
    largest = np.maximum.reduceat(np.abs(residuals), starts)
    bases = each(np.array([np.concatenate(plane_basis(n)) for n in normals]))
    cell = radius / 4.0
    i = np.floor(np.einsum("ij,ij->i", offsets, bases[:, :3]) / cell).astype(np.int64) + 4
    j = np.floor(np.einsum("ij,ij->i", offsets, bases[:, 3:]) / cell).astype(np.int64) + 4
    inside = (i >= 0) & (i < 8) & (j >= 0) & (j < 8)
    held = np.zeros(len(members) * 64, dtype=bool)
    held[owner[inside] * 64 + i[inside] * 8 + j[inside]] = True
    coverage = (held.reshape(-1, 8, 8) & _DISC_CELLS).sum(axis=(1, 2)) / _DISC_CELLS.sum()
    tilts = np.degrees(np.arccos(np.clip(normals @ vertical, -1.0, 1.0)))
    centres = means + origin
    return [Patch(centre=centres[k], normal=normals[k], tilt_deg=float(tilts[k]),
                  roughness_rms_mm=float(1e3 * np.sqrt(max(values[k, 0], 0.0))),
                  roughness_max_mm=float(1e3 * largest[k]), coverage=float(coverage[k]), points=int(counts[k]),
                  depth_m=top - float(centres[k] @ vertical), normal_sigma_deg=normal_sigma_deg(values[k], counts[k]))
            for k in range(len(members))]


def _patch(patch_points: np.ndarray, vertical: np.ndarray, radius: float, top: float,
           iterations: int = 4) -> Patch:
    centre, normal, residuals = fit_plane(patch_points, iterations=iterations)
    if normal @ vertical < 0:
        normal = -normal
    return Patch(
        centre=centre, normal=normal, tilt_deg=tilt_deg(normal, vertical),
        roughness_rms_mm=float(1e3 * np.sqrt(np.mean(residuals**2))),
        roughness_max_mm=float(1e3 * np.abs(residuals).max()),
        coverage=_coverage(patch_points - centre, normal, radius), points=len(patch_points),
        depth_m=top - float(centre @ vertical),
        normal_sigma_deg=normal_sigma_deg(np.linalg.eigvalsh(np.cov(patch_points.T, bias=True)), len(patch_points)))


def _rank(patch: Patch, instrument: Instrument, min_coverage: float) -> tuple:
    return (patch.coverage < min_coverage, not patch.within(instrument), patch_score(patch, instrument))


def patch_score(patch: Patch, instrument: Instrument) -> float:
    """Lower is better: tilt / max_tilt + RMS roughness / max_roughness + depth below the top / diameter."""
    return (patch.tilt_deg / instrument.max_tilt_deg + patch.roughness_rms_mm / instrument.max_roughness_mm
            + patch.depth_m / instrument.contact_diameter_m)


def best_patch(patches: list[Patch], instrument: Instrument, min_coverage: float = MIN_COVERAGE,
               points_arm: np.ndarray | None = None, vertical: np.ndarray | None = None,
               noise: StereoNoise | None = None) -> Patch | None:
    """The best covered patch (module docstring); None when no patch covers min_coverage of the disc.

    Given the rock's points (N, 3) and the local vertical (3,) the candidates came from, the best one is
    pooled with its overlapping neighbours (`pooled_patch`), then `steadied` by the pair's `noise` if given;
    without the points it is returned as ranked."""
    if not any(p.coverage >= min_coverage for p in patches):
        return None
    best = min(patches, key=lambda p: _rank(p, instrument, min_coverage))
    if points_arm is None or vertical is None:
        return best
    # pooling and steadying read only points within `reach` of the chosen centre (the pooled centre moves by at
    # most a radius; from it the disc reaches hypot(radius, SLAB_M), the quadric hypot(SUPPORT radii, 2 SLAB_M)),
    # in their order: on a near rock a few thousand of 30,000, with the same figures
    points = finite_rows(points_arm)
    radius = instrument.contact_diameter_m / 2.0
    reach = radius + math.hypot(max(SUPPORT, 1.0) * radius, 2 * SLAB_M)
    offsets = points - best.centre
    points = points[np.einsum("ij,ij->i", offsets, offsets) <= reach * reach]
    pooled = pooled_patch(best, patches, points, vertical, instrument, min_coverage)
    return pooled if noise is None else steadied(pooled, points, vertical, instrument, noise)


def pooled_patch(best: Patch, patches: list[Patch], points_arm: np.ndarray, vertical: np.ndarray,
                 instrument: Instrument, min_coverage: float = MIN_COVERAGE) -> Patch:
    """The chosen patch `best` with the normal of its neighbourhood: a Patch (same units as `best`).

    Why: on a far rock a 4.5 cm disc holds 40-130 points with correlated stereo noise, so one candidate's
    normal is off by several degrees; the overlapping candidates (covered, within both limits, centres within
    the contact radius of the chosen one's) see more of the same surface. Their normals are averaged with
    weights 1 / normal_sigma_deg^2 and their centres likewise: on a smooth (locally quadratic) top the mean
    normal belongs at the mean centre, so the patch moves there (keeping the chosen centre with the mean
    normal was biased on the tuning half). Roughness, coverage and points are those of the rock's points in
    the disc at that centre on that plane (within SLAB_M), refitted as in `_patch`: the roughness is about
    their own plane, so the averaged normal's offset from it adds none. Returns `best` unchanged when it
    has no such neighbour or the new disc holds fewer than 6 points. Figures: docs/notes/placement.md."""
    radius = instrument.contact_diameter_m / 2.0
    group = [p for p in patches if p is best or (p.coverage >= min_coverage and p.within(instrument)
                                                 and np.linalg.norm(p.centre - best.centre) <= radius)]
    if len(group) < 2:
        return best
    weights = np.array([1.0 / max(p.normal_sigma_deg, 1e-6) ** 2 for p in group])
    normal = weights @ np.array([p.normal for p in group])
    normal /= np.linalg.norm(normal)
    centre = weights @ np.array([p.centre for p in group]) / weights.sum()
    offsets = finite_rows(points_arm) - centre
    inside = on_disc(offsets, normal, radius)
    if inside.sum() < 6:
        return best
    vertical = np.asarray(vertical, dtype=np.float64) / np.linalg.norm(vertical)
    local = _patch(offsets[inside] + centre, vertical, radius, 0.0)
    return Patch(centre=centre, normal=normal,
                 tilt_deg=tilt_deg(normal, vertical),
                 roughness_rms_mm=local.roughness_rms_mm, roughness_max_mm=local.roughness_max_mm,
                 coverage=local.coverage, points=local.points,
                 depth_m=best.depth_m + float((best.centre - centre) @ vertical),
                 normal_sigma_deg=float(1.0 / math.sqrt(weights.sum())))


def steadied(patch: Patch, points_arm: np.ndarray, vertical: np.ndarray, instrument: Instrument,
             noise: StereoNoise) -> Patch:
    """`patch` with its normal (and tilt) from a wider fit where the stereo noise dominates; else unchanged.

    Why: far away a contact disc holds 40-130 points with several mm of correlated depth noise, and a plane over
    a wider disc would take in the top's curvature. A quadric (z = a + bx + cy + dx^2 + exy + fy^2 across the
    normal, Tukey-reweighted) over SUPPORT x the radius keeps the curvature out of the gradient at the centre
    and averages over more of the noise. It is used where the disc's noise along the normal
    (`StereoNoise.along_mm`) exceeds NOISE_FLOOR_MM: near, where the noise is small, the pooled plane is as
    good and sees less of the rock's shoulders. Centre, roughness and coverage unchanged."""
    radius = instrument.contact_diameter_m / 2.0
    points = finite_rows(points_arm)
    offsets = points - patch.centre
    if noise.along_mm(points[on_disc(offsets, patch.normal, radius)], patch.normal) <= NOISE_FLOOR_MM:
        return patch
    normal = quadric_normal(offsets, patch.normal, SUPPORT * radius)
    if normal is None:
        return patch
    vertical = np.asarray(vertical, dtype=np.float64) / np.linalg.norm(vertical)
    normal = normal if normal @ vertical > 0 else -normal
    return replace(patch, normal=normal, tilt_deg=tilt_deg(normal, vertical))


def quadric_normal(offsets: np.ndarray, normal: np.ndarray, support: float, iterations: int = 4):
    """The normal (3,) at the origin of a quadric height field fitted to `offsets` (N, 3, metres, from the
    patch centre) across `normal`, over the points within `support` (m) across it and 2 SLAB_M along it;
    Tukey's biweight as `fit_plane`. None when fewer than 12 points lie there."""
    e1, e2 = plane_basis(normal)
    x, y, z = offsets @ e1, offsets @ e2, offsets @ normal
    inside = (np.abs(z) <= 2 * SLAB_M) & (x * x + y * y <= support * support)
    if inside.sum() < 12:
        return None
    x, y, z = x[inside], y[inside], z[inside]
    design = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], 1)
    weights = np.ones(len(z))
    for round_ in range(iterations + 1):
        coefficients, *_ = np.linalg.lstsq(design * weights[:, None], z * weights, rcond=None)
        residuals = z - design @ coefficients
        if round_ == iterations:
            break
        weights = np.sqrt(biweight(residuals))   # least squares on rows scaled by sqrt(weight)
    tilted = np.asarray(normal, dtype=np.float64) - coefficients[1] * e1 - coefficients[2] * e2
    return tilted / np.linalg.norm(tilted)
