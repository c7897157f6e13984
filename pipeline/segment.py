"""Ground removal and rock segmentation: from a Reconstruction to one RockSegment (mask + points) per rock.

The recipe (every choice is a keyword of `segment_rocks`):

1. **Working frame.** The arm frame (+Z up) when the dataset has an [arm]; otherwise the left-camera frame,
   with "up" taken as the camera's -y (a note says so, and RockSegment.points_arm then holds camera-frame points).
2. **Sky and distant terrain.** Pixels without a 3-D estimate (NaN: sky, occlusions) are never rocks, nor are
   pixels whose disparity puts their match outside the right image (u - d < 0: nothing was measured there;
   `ignore_outside_right=False` keeps them, for an exact disparity such as a rendered scene's truth). Points
   farther than `max_range_m` from the arm origin, horizontally (without an [arm]: from the camera; default
   2 x the arm's reach, and no limit without an [arm]) are dropped,
   and so are points whose expected depth noise is too coarse to tell a rock from the ground
   (3 sigma_z > `max_height_threshold_m`, with sigma_z = z^2 sigma_d / (f B), sigma_d = `disparity_noise_px`).
3. **Ground.** A RANSAC plane (Open3D `segment_plane`, fixed seed, one thread: with several the plane
   depended on thread timing) on the remaining points, oriented up. With
   an arm frame, a dominant plane tilted more than 30 deg from +Z is not the ground (a rock or a wall filling
   the view): nothing is segmented and a note says so. Without one, the dominant plane is the ground at any
   tilt (the camera's pitch is unknown). Before, a plane tilted over 30 deg from the camera's -y kept no local
   refinement: a rover camera pitched down that far, without an [arm], lost two of three rocks on undulating
   ground (test). On the indoor scenes, whose dominant plane is a wall or a table seen obliquely, the change took
   Middlebury Adirondack from 25 to 42 targets, ArtL from 13 to 18, Motorcycle and Teddy unchanged (19, 9), the
   OpenCV chessboard from 74 to 35 and templeRing from 1 to 2 (none of them has rocks or an arm).
   Then a local refinement for undulating terrain: a polynomial height surface of degree `ground_degree` over
   the plane plus a grid of local median heights (`ground_cell_m` = 15 cm cells, coarser where the points
   would need more than `MAX_GROUND_CELLS`; bilinear; cells without ground take their nearest neighbour's),
   fitted by iterative trimming, loose (5 cm) to tight: in the end only points at most half the height
   threshold above the current surface count (rocks stand above the ground, so the fit is asymmetric).
   `GroundModel.height` is the height above that local surface.
4. **Above-ground cores.** Pixels higher than max(`height_threshold_m` = 1.5 cm, 3 sigma_z(z)) are rock
   cores. Connectivity between 4-neighbours is cut where the depth jumps (more than max(`jump_m`,
   `jump_relative` z, 4 sigma_z)): a rock in front of another one separates from it along its silhouette.
   Not separated: held-out rover-held-out-311 rock 2, which stands behind rock 4 and shows above its top right
   (2.85 m away). On exact disparity their common edge jumps by 9.4 cm (median), but 6 of its 38 pixel pairs
   jump less than 3 % of 2.85 m = 8.6 cm and hold the two together; on dense SGBM the edge is smeared (median
   0.5 cm). With `jump_relative` = 2 % or 1.5 % the rock is found (held-out B recall 95 % to 97 % on dense SGBM,
   97 % to 98 % on exact) and nothing changes on the shipped scenes, but held-out B's dense footprint-area p90
   goes from 24.8 % to 26.2 %. Not changed: the new value would be picked on the held-out scenes, which are
   there to check choices, not to make them, and their p90 got worse.
5. **Touching rocks.** Each core component is swept upwards in 1 cm height levels; if at some level it falls
   apart into two or more parts, each of at least `min_pixels` pixels and standing at least `prominence_m`
   above that level, the parts are seeds and the rest of the component goes to its nearest seed (a watershed
   on height, approximated), recursively.
   Then, after the growth of step 6, two touching rocks (4-neighbours, no depth jump between them) are merged
   where the lower one stands less than `noise_merge_sigmas` (3) x sigma_z above the highest pass between
   them: the same noise scale as the core threshold. Such cores came apart only by the depth noise, as the
   core of a low rock does when it is barely over the 1.5 cm threshold. On `make bench`, rock 4 of
   bench-held-out-414 (1.6 cm high) was two targets on dense SGBM, pieces standing 0.13 cm above their pass
   against 3 sigma_z = 0.9 cm, and is now one. Nothing else moved on the rendered scenes (shipped, three other
   noise draws, sixteen held-out; dense and exact) but that some masks gained 1-54 px of fragments: one
   held-out rock's footprint-area error went from +3.1 % to +0.7 %. Over the sixteen held-out scenes (dense
   SGBM) precision went from 99.2 % to 100 % and the footprint-area |error| from 8.6 % / 23.3 % (median / p90)
   to 8.4 % / 23.3 %; the shipped scenes' figures did not move.
   A low rock 1.7-2.0 cm high in synthetic noise is one target in 11 of 12 draws, against 4 without the merge
   (test). On 300 random synthetic scenes of touching rocks (images 97-320 px wide, 0-0.25 px of disparity
   noise, 562 rocks of at least 100 px), the rocks that are the main part of a target went from 344 to 402, and
   the rocks held in one target with another from 17 to 25. At long range 3 sigma_z exceeds the 2 cm
   prominence, so the merge may join pieces that the sweep split; the note on a split counts the rocks it made
   after the merge (test). Exact disparity has sigma_z = 0, so it never merges. Scenes without an [arm] have
   their depth noise at ranges of metres, and lose many fragments there (targets before → after): Karlsruhe
   46 → 19, Middlebury Adirondack 42 → 21, ArtL 18 → 17, Motorcycle 19 → 15, the OpenCV chessboard 35 → 26;
   Teddy 9, templeRing 2 and Navcam 0 are unchanged. A merge by the 2 cm prominence instead, the rule of the
   sweep, also rejoined that rock. But it merged bench-stereo-a rock 3 (2.3 cm high) into rock 1, which it
   touches: recall on the shipped scenes went from 30 to 29 of 33 (dense SGBM), in every noise draw.
   A small rock leaning on a bigger one. In rover-stereo-b rock 3 leans on rock 2, and the saddle between them
   is only 0.6-0.9 cm under rock 3's top, on exact disparity too (3 sigma_z there is 1.3 cm), so the sweep keeps
   them one region. Height cues do not tell such a pair from one rock. Three cues were measured on every part
   that stands 0.5-2 cm above its saddle (levels of 2.5 mm, dense SGBM, the shipped and sixteen held-out
   scenes: 4 candidate parts between two rocks, 41 within one rock). The
   first was the concavity between planes fitted on either side of the parting line. The depth noise is as
   large as a 7 px patch, so single rocks came out as concave as the pair. The second was the depth of the
   saddle under the straight line between the two tops: 1.3 and 3.2 cm for the two pairs, up to 3.6 cm within
   single rocks. The third was the image gradient along a marker watershed (cv2.watershed) between the two
   tops, over the region's median gradient: 1.1-1.5 for the pairs, up to 2.3 within single rocks (the line
   follows the texture). None of the three separates them. Nor does the footprint seen from above (the rock's
   points binned on the ground plane): the pair's has no notch where the two meet (deepest convexity defect 0,
   solidity 0.83), while single rocks reach defects of up to 0.67 of their width (dense SGBM, shipped and
   sixteen held-out scenes, 156 single rocks). Two more cues, on the parts of at least 40 px that stand
   0.5-2 cm above their saddle in the final masks (with the top rows re-matched, `pipeline.silhouette`; the same
   scenes: 2 parts between two rocks, 26 within one). How far the part stands above a quadratic height field
   fitted to the rest of its rock: -0.4 and +0.8 cm (median) for the pairs, -0.9 to +3.3 cm within single rocks.
   Colour contrast: the median L* of the part against that of a 6 px band around it, over the band's spread:
   0.56 and 0.29 for the pairs, 0.00-1.50 within single rocks (the rendered rocks are grey, a* and b* say
   nothing either). Neither separates them.
   What does is the outline in the image: two convex rocks that touch pinch it with two notches facing each
   other. After GrabCut, `_split_at_notches` looks for the pair of the outline's convexity defects, each at
   least max(3 px, 0.085 sqrt(area)) deep, that pinches most (neck = (depth1 + depth2) / (chord + depth1 +
   depth2) >= 0.3), and cuts the mask along the chord between them if both parts hold at least `min_pixels`
   and a tenth of the mask and both are convex (area over convex hull >= 0.93, counted in pixels); each part
   then goes through the rest of the recipe as a rock of its own (`split_at_notches=False` turns this off).
   Measured on the final masks before the thresholds were set (pairs of defects of at least 3 px that leave
   two parts of a tenth; the shipped scenes, three other noise draws and sixteen held-out scenes, dense SGBM
   and exact): the leaning pair has notches of 0.122-0.138 sqrt(area) and a neck of 0.45-0.57, and so has
   held-out rover-b-314 rock 3 on exact disparity (two rocks of 263 and 243 px: 0.142, 0.47); every mask of a
   single rock (412 masks) at most 0.057 and 0.18. The parts are convex: 0.95-0.97 for the pairs. The convexity
   floor is what keeps the objects of the real scenes whole: their masks are ragged, and without it 51 of them
   would be cut (targets: Karlsruhe 19 -> 27, Middlebury Adirondack 21 -> 29, ArtL 17 -> 26, Motorcycle 15 ->
   21, Teddy 9 -> 12, templeRing 2 -> 4, the OpenCV chessboard 26 -> 41), with parts of 0.36-0.90.
   With the floor nothing changes on the real scenes, nor on sixteen held-out scenes on dense SGBM, and on 300
   random synthetic scenes of touching rocks (the set of the merge above) one more rock is the main part of a
   target (403 of 562) and one fewer is held with another (24), no rock in two targets. On the shipped scenes
   (dense SGBM) recall goes from 30 to 31 of 33 and the footprint-area |error| from 4.6 / 16.3 % to 4.2 /
   14.5 % (median / p90): merged, rock 2 was +25..+31 % in every noise draw; over the three other draws 6.2 /
   22.0, 6.3 / 17.9 and 5.1 / 15.3 % to 6.1 / 20.6, 5.9 / 15.1 and 4.4 / 14.3 %. Every threshold was set
   between the values measured above (the convexity floor between the real scenes' 0.90 and the pairs' 0.95),
   so neither the held-out nor the real scenes check these choices independently. The cut is the straight
   chord, where the parting line curves: in the synthetic test, the small rock's piece holds 77 % of its pixels.
6. **Rock base.** Cores grow (geodesically, never across a depth jump) into neighbouring pixels higher than
   max(`low_threshold_m`, 1.5 sigma_z): the low rim of a rock below the core threshold belongs to the rock,
   which matters for its footprint. Holes in a rock mask (pixels without an estimate) are filled.
   Finally each mask is snapped to the image's colour edges with GrabCut (`refine_with_image`): dense
   disparity bleeds a rock's depth onto the ground around it (foreground fattening), the image edge does not.
   GrabCut may take pixels away and may add pixels without a 3-D estimate, but never pixels measured as ground
   (at most the low threshold high): a rock-coloured patch of ground beside a rock is not part of it. A pixel
   without an estimate that two neighbouring rocks could both take (by hole filling or GrabCut) stays with the
   first of them: no pixel belongs to two rocks.
   A rock's points are the largest 3-D DBSCAN cluster of its mask's points (`main_cluster_only`): mask-edge
   pixels that took the background's depth lie apart from the rock and would stretch its footprint.
7. **Shadows.** A shadow is dark ground: in 3-D it lies on the ground, so the height test removes it (test, on
   exact disparity). Not solved: a shadow that touches a rock, on dense SGBM. The shadow is dark and has little
   texture, so SGBM's smoothness term carries the rock's disparity into it. That is worst in the strip left of
   the rock that the right camera cannot see. The shadow then stands as high as the rock, and GrabCut cannot
   remove it either, because it is as dark as the rock. On the shipped scenes, bench-stereo-b rocks 6, 7, 2
   and 3 took in 491, 409, 173 and 103 ground pixels (254, 310, 167 and 99 of them in that strip, 163, 41, 32
   and 60 of those passing the left-right check); no other rock took in more than 72. On the sixteen held-out
   scenes of `make bench`, 22 of the 130 rocks found took in more than 100. With those points dropped by the true masks,
   the dense footprint-area |error| (median / p90) would go from 6.2 / 15.8 % to 6.0 / 16.2 % on the shipped
   scenes, and from 7.4 / 20.0 % and 9.2 / 24.8 % to 7.2 / 16.4 % and 8.6 / 21.5 % on the two sets of eight
   held-out scenes. Tried, not kept: a photometric test of each pixel within 6 px of a mask's edge, with the
   colour difference of a 3 x 3 window between the left image and the right image shifted by a disparity.
   Shifted by the ground model's disparity against the pixel's own, the ground pixels taken in scored 0.4-1.6
   (median per rock), and the rock's own edge pixels 1.1-2.4 (10th percentile 0.3-1.5). Shifted by its own,
   over the rock interior's median, the ground pixels scored 1.05-17, and the edge pixels 1.1-1.8 (90th
   percentile 2.3-22). Neither separates them.
8. **Tiny clusters.** Dropped when smaller than `min_pixels` pixels or `min_size_m` (5 cm) across, measured as
   the length of the footprint rectangle that the rock's target will report (`pipeline.sizing.cloud_size`, its
   hidden back completed). A note counts what was dropped. The visible points alone fall short along the view
   by the hidden back: judged on their bounding box (as before), rocks of 5.9-6.9 cm were dropped, and the
   reported length of a kept rock could be under the floor. Judged on the footprint, on the sixteen held-out
   scenes of `make bench` (131 rocks >= 400 px) recall went from 94.7 % to 95.4 % (dense SGBM) and from 94.7 %
   to 97.7 % (exact disparity), nothing changed on the shipped scenes or three other noise draws, and one
   more target was a second piece of a rock under the 400 px cut (bench-held-out-414 rock 4, 391 px, split in
   two; one target again since the merge of step 5);
   Middlebury Adirondack gets two more objects of 5.1-5.2 cm (130-136 px, 3.4-3.7 cm high); ArtL loses one
   whose points spanned 5 cm but whose footprint rectangle does not.
   The floor holds for a rock cut by the image border or the edge of the right camera's view as well, though
   what is seen of such a rock is only a lower bound on its size: waiving it for rocks cut by the right
   camera's view found one more rock on the shipped scenes (dense SGBM, bench-stereo-a rock 4: 113 px, 3.4 cm
   across inside that view; recall 30 to 31 of 33, no false target, nothing changed on sixteen held-out
   scenes), but on Middlebury Adirondack it kept six band-edge fragments of 40-120 px (23 to 29 targets; 32
   when waived at the image border too).
   Also dropped: low, wide regions, whose height is under `min_height_ratio` (0.12) of their horizontal
   extent: a terrain swell the ground model did not follow (typically at the image's edges), not a rock (loose
   rocks stand at least ~1/5 as tall as they are wide). This is judged on each above-ground region before the
   touching-rock split, so a swell cannot be cut into rock-shaped pieces.
   And dropped: a region less than `min_measured_fraction` (half) of whose points have a measured disparity
   (`Reconstruction.measured`): all it stands on is the WLS filter's fill, typically of an occlusion beside
   a rock (ground the right camera cannot see), which takes the rock's depth and so looks raised. On the
   shipped rendered scenes every true rock is at least 92 % measured; the one such region found (dense SGBM,
   bench-stereo-b, 245 px, 2 cm "high", left of a rock) was 0 % measured.
9. **Image border.** A rock whose mask touches the image border is kept and flagged `touches_border`: its size
   and centroid are then lower bounds / biased, and the report says so. So is a rock that reaches into the
   band of the left image the right camera does not see (pixels whose match would lie left of the right
   image, step 2): only its part inside the stereo overlap was measured, so it is cut there just as at the
   image border (`cut_by_stereo_view` says which).
10. **Ids** are 1..n in raster order of each mask's first pixel (top to bottom, then left to right).
11. **Rocks only the left camera sees.** In the band of step 2 stereo measures nothing. There
    `pipeline.left_only` looks for rocks by colour, with colour models of the rocks and the ground found above,
    and only where those models tell the two apart (`look_outside_right_view`; only with
    `ignore_outside_right`, since an exact disparity has no such band). They land in `Segmentation.left_only`:
    masks and an approximate place, no size, never ranked.

`remeasure_rocks` takes the rocks' points again, masks kept, from a reconstruction whose disparity was refined
under them (`pipeline.silhouette`, which re-matches the rows under each rock's top silhouette).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.cloud import match_inside_right
from pipeline.left_only import LeftOnlyRock, find_left_only_rocks
from pipeline.reconstruction import Reconstruction


def _dot3(points: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """points (..., 3) . vector, column by column: for a whole image's points this is as fast as a BLAS product
    and, unlike it, never waits on BLAS threads that a busy machine has descheduled (seen: 2 ms -> 250 ms)."""
    return points[..., 0] * vector[0] + points[..., 1] * vector[1] + points[..., 2] * vector[2]


@dataclass
class GroundModel:
    """The ground: a plane n.p + offset = 0 (n up, unit) plus a polynomial height correction over the plane."""

    normal: np.ndarray
    offset: float
    basis: np.ndarray = field(default_factory=lambda: np.eye(3)[:2])
    """(2, 3) in-plane axes e1, e2 (orthonormal, perpendicular to `normal`)."""
    coefficients: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Polynomial height of the local ground above the plane, in normalised in-plane coordinates."""
    degree: int = 0
    centre_ab: np.ndarray = field(default_factory=lambda: np.zeros(2))
    scale_ab: float = 1.0
    bounds_ab: np.ndarray = field(default_factory=lambda: np.array([[-np.inf, -np.inf], [np.inf, np.inf]]))
    """In-plane box of the fitted points; the correction is held constant outside it (no wild extrapolation)."""
    grid: np.ndarray | None = None
    """Residual height of the local ground over the polynomial on a grid of `grid_cell_m` cells (bilinear)."""
    grid_origin: np.ndarray = field(default_factory=lambda: np.zeros(2))
    grid_cell_m: float = 0.25
    tilted: bool = False
    """True when the RANSAC plane was too far from 'up' to be the ground."""

    @classmethod
    def plane(cls, normal, offset: float) -> "GroundModel":
        """The plane normal . p + offset = 0 (normal and offset scaled together to a unit normal)."""
        normal = np.asarray(normal, dtype=np.float64)
        offset = float(offset) / np.linalg.norm(normal)
        normal = normal / np.linalg.norm(normal)
        helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(normal, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(normal, e1)
        return cls(normal=normal, offset=float(offset), basis=np.stack([e1, e2]))

    def plane_height(self, points) -> np.ndarray:
        return _dot3(np.asarray(points, dtype=np.float64), self.normal) + self.offset

    def in_plane(self, points) -> np.ndarray:
        """(N, 2) coordinates of the points along e1, e2."""
        points = np.asarray(points, dtype=np.float64)
        return np.stack([_dot3(points, self.basis[0]), _dot3(points, self.basis[1])], axis=-1)

    def _design(self, ab: np.ndarray) -> np.ndarray:
        ab = np.clip(ab, self.bounds_ab[0], self.bounds_ab[1])
        s, t = ((ab - self.centre_ab) / self.scale_ab).T
        return np.stack([s**i * t**j for i in range(self.degree + 1) for j in range(self.degree + 1 - i)], axis=-1)

    def _polynomial(self, ab: np.ndarray) -> np.ndarray:
        if self.degree == 0 or len(self.coefficients) == 0:
            return np.zeros(len(ab))
        # term by term (the order of _design): no (N, terms) design matrix for a whole image's points
        ab = np.clip(ab, self.bounds_ab[0], self.bounds_ab[1])
        s = (ab[:, 0] - self.centre_ab[0]) / self.scale_ab
        t = (ab[:, 1] - self.centre_ab[1]) / self.scale_ab
        s_powers, t_powers = [None, s], [None, t]
        for _ in range(2, self.degree + 1):
            s_powers.append(s_powers[-1] * s)
            t_powers.append(t_powers[-1] * t)
        out = np.zeros(len(ab))
        k = 0
        for i in range(self.degree + 1):
            for j in range(self.degree + 1 - i):
                c = self.coefficients[k]
                k += 1
                if i == 0 and j == 0:
                    out += c
                elif i == 0:
                    out += c * t_powers[j]
                elif j == 0:
                    out += c * s_powers[i]
                else:
                    out += c * (s_powers[i] * t_powers[j])
        return out

    def _grid(self, ab: np.ndarray) -> np.ndarray:
        if self.grid is None:
            return np.zeros(len(ab))
        from scipy.ndimage import map_coordinates

        coords = ((np.asarray(ab) - self.grid_origin) / self.grid_cell_m - 0.5).T
        return map_coordinates(self.grid, coords, order=1, mode="nearest")

    def correction(self, ab: np.ndarray) -> np.ndarray:
        """Height of the local ground above the plane at in-plane coordinates ab (N, 2)."""
        ab = np.asarray(ab, dtype=np.float64).reshape(-1, 2)
        return self._polynomial(ab) + self._grid(ab)

    def height(self, points) -> np.ndarray:
        """Height (metres) of each point above the local ground, (N,) for (N, 3)."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return self.plane_height(points) - self.correction(self.in_plane(points))

    def line_parameter(self, origin, direction, steps: int = 3) -> float | None:
        """s where the line origin + s direction meets the local ground (height 0): the plane's crossing, then
        Newton steps on the height along the line for the local correction. None where the line runs parallel
        to the ground."""
        origin, direction = np.asarray(origin, dtype=np.float64), np.asarray(direction, dtype=np.float64)
        slope = float(self.normal @ direction)
        if abs(slope) < 1e-9:
            return None
        s = -float(self.plane_height(origin[None])[0]) / slope
        for _ in range(steps):
            point = origin + s * direction
            slope = float(self.local_normal(point) @ direction)
            if abs(slope) < 1e-9:
                return None
            s -= float(self.height(point)[0]) / slope
        return s

    def local_normal(self, point) -> np.ndarray:
        """Unit normal of the local ground surface under `point` (the plane's normal tilted by the correction)."""
        ab = self.in_plane(np.asarray(point, dtype=np.float64).reshape(1, 3))
        step = 1e-3
        ds_da = (self.correction(ab + [step, 0]) - self.correction(ab - [step, 0]))[0] / (2 * step)
        ds_db = (self.correction(ab + [0, step]) - self.correction(ab - [0, step]))[0] / (2 * step)
        normal = self.normal - ds_da * self.basis[0] - ds_db * self.basis[1]
        return normal / np.linalg.norm(normal)


@dataclass
class RockSegment:
    id: int
    mask: np.ndarray
    """(H, W) bool in Reconstruction.left."""
    points_arm: np.ndarray
    """(N, 3) float64, arm frame (camera frame when the dataset has no [arm])."""
    colors: np.ndarray
    """(N, 3) float 0..1, the left image's colours of those points."""
    touches_border: bool
    """The rock is cut: its mask touches the image border or the band the right camera does not see."""
    pixel_count: int = 0
    height_m: float = 0.0
    """Highest point above the local ground."""
    bbox: tuple[int, int, int, int] | None = None
    """(row0, row1, col0, col1): the mask lies in mask[row0:row1, col0:col1]."""
    measured: np.ndarray | None = None
    """(N,) bool: the point's disparity was measured, not filled (Reconstruction.measured); None: all were."""
    cut_by_stereo_view: bool = False
    """The mask reaches the band of the left image whose matches would lie outside the right image."""


@dataclass
class Segmentation:
    ground: GroundModel
    rocks: list[RockSegment]
    notes: list[str] = field(default_factory=list)
    frame: str = "arm"
    """'arm' or 'camera': the frame of the ground model and of every RockSegment.points_arm."""
    heights: np.ndarray | None = None
    """(H, W) float32 height above the local ground of every pixel used (NaN elsewhere), for figures."""
    left_only: list[LeftOnlyRock] = field(default_factory=list)
    """Rocks in the band the right camera does not see, found by colour (`pipeline.left_only`): not ranged."""


MAX_GROUND_CELLS = 250_000
"""The local ground grid's cells are coarsened beyond this many (500 x 500): a 15 cm grid over what a camera
sees to the horizon would not fit in memory."""


def _from_nearest(values: np.ndarray, missing: np.ndarray) -> np.ndarray:
    """`values` with every `missing` element replaced by that of the nearest element that is not missing."""
    from scipy.ndimage import distance_transform_edt

    _, nearest = distance_transform_edt(missing, return_indices=True)
    return values[tuple(nearest)]


def _fit_ground(points: np.ndarray, up: np.ndarray, ransac_threshold_m: float, degree: int, trim_m: float,
                grid_cell_m: float, seed: int, notes: list[str], max_tilt_deg: float = 30.0,
                ground_quantile: float = 0.5) -> GroundModel:
    import open3d as o3d

    rng = np.random.default_rng(seed)
    sample = points if len(points) <= 60000 else points[rng.choice(len(points), 60000, replace=False)]
    o3d.utility.random.seed(seed)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(sample.astype(np.float64)))
    # Open3D's RANSAC runs its trials in parallel and stops early once the best plane is 'probable enough':
    # with several threads the plane then depends on their timing (seen on rover-stereo-a: 0.5 mm of height
    # between two runs). One thread makes the seed decide the plane.
    threads = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(1)
    try:
        (a, b, c, d), inliers = cloud.segment_plane(distance_threshold=ransac_threshold_m, ransac_n=3,
                                                     num_iterations=1000)
    finally:
        o3d.utility.set_max_threads(threads)
    normal = np.array([a, b, c], dtype=np.float64)
    scale = np.linalg.norm(normal)
    normal, d = normal / scale, d / scale
    if normal @ up < 0:
        normal, d = -normal, -d
    tilt = np.degrees(np.arccos(np.clip(normal @ up, -1, 1)))
    model = GroundModel.plane(normal, d)
    if tilt > max_tilt_deg:
        notes.append(f"the dominant plane is tilted {tilt:.0f} deg from 'up': it is not the ground "
                     "(a rock filling the view?)")
        model.tilted = True
        return model
    if degree <= 0 or len(inliers) < 50:
        return model
    ab = model.in_plane(sample)
    r = model.plane_height(sample)
    model.degree = degree
    model.centre_ab = ab.mean(axis=0)
    model.scale_ab = float(max(np.ptp(ab, axis=0).max() / 2, 1e-6))
    model.bounds_ab = np.stack([ab.min(axis=0), ab.max(axis=0)])
    extent = np.maximum(np.ptp(ab, axis=0), 1e-6)
    if grid_cell_m > 0 and np.prod(extent / grid_cell_m) > MAX_GROUND_CELLS:
        # points reaching far towards the horizon (no range limit without an arm, exact disparity): a grid of
        # 15 cm cells over kilometres would not fit in memory, and with more cells than the sample has points
        # (60 000 at most) few of them could hold the 20 points a cell needs anyway
        grid_cell_m = float(np.sqrt(np.prod(extent) / MAX_GROUND_CELLS))
    model.grid_cell_m = grid_cell_m
    model.grid_origin = ab.min(axis=0)
    cells = np.floor((ab - model.grid_origin) / grid_cell_m).astype(int)
    shape = tuple(cells.max(axis=0) + 1)
    flat = np.ravel_multi_index(cells.T, shape)
    design = model._design(ab)  # the sample does not move between trims: build its design matrix once
    keep = np.abs(r) < ransac_threshold_m
    # Coarse to fine: a loose trim first lets the surface follow undulations the plane's inliers missed,
    # the final tight trim drops everything standing above the ground (rocks) from the fit.
    for trim in (0.05, 0.03, 0.02, 0.015, trim_m, trim_m, trim_m):
        if keep.sum() < 3 * (degree + 1) * (degree + 2):
            break
        model.grid = None
        kept_design = design[keep]
        # normal equations: the design is well conditioned (normalised coordinates, low degree), and a 6x6
        # solve costs a fraction of an SVD of the whole sample
        model.coefficients = np.linalg.solve(kept_design.T @ kept_design, kept_design.T @ r[keep])
        polynomial = design @ model.coefficients
        residual = r - polynomial
        if grid_cell_m > 0:
            size = int(np.prod(shape))
            counts = np.bincount(flat[keep], minlength=size)
            filled = counts >= 20
            if filled.any():
                # per-cell lower quantile of the kept residuals: robust to stray stereo points, and biased
                # against the low rims of rocks that the trim still lets in (rocks only ever add height)
                kept_residual = residual[keep]
                low, span = kept_residual.min(), max(float(np.ptp(kept_residual)), 1e-12)
                # one float sort keyed by (cell, residual): the residual, scaled into [0, 0.5], orders
                # within a cell (a third of the cost of np.lexsort on two keys)
                order = np.argsort(flat[keep] + 0.5 * (kept_residual - low) / span)
                starts = np.r_[0, np.cumsum(counts)[:-1]]
                middle = np.where(filled, starts + (counts * ground_quantile).astype(int), 0)
                medians = residual[keep][order][np.minimum(middle, max(int(keep.sum()) - 1, 0))]
                grid = np.where(filled, medians, 0.0).reshape(shape)
                missing = ~filled.reshape(shape)
                if missing.any():
                    grid = _from_nearest(grid, missing)
                model.grid = grid
        residual = r - (polynomial + model._grid(ab))
        spread = 1.4826 * np.median(np.abs(residual[keep]))
        # Anything far below the surface is ground the model has not reached yet (rocks stand above it);
        # only gross outliers (10 spreads, at least 10 cm) are left out.
        keep = (residual < trim) & (residual > -max(10 * spread, 0.10))
    return model


_REFINE_RING = 10
"""Width (px) of the probable-background band GrabCut may move a rock's edge into."""


def _refine_with_image(mask: np.ndarray, image: np.ndarray, allowed: np.ndarray, ring: int = _REFINE_RING,
                       erode: int = 4, iterations: int = 3) -> np.ndarray:
    """Snap a rock mask to the image's colour edges with GrabCut (cv2.grabCut): the eroded mask is sure rock,
    the mask probable rock, a `ring`-pixel band around it probable background, beyond that sure background.
    Dense disparity bleeds a rock's depth a few pixels onto the ground around it (foreground fattening); the
    image edge does not. The result stays within the band and within `allowed`; if GrabCut keeps under half
    of the mask (an image without colour contrast), the mask is returned unchanged."""
    import cv2

    ys, xs = np.nonzero(mask)
    h, w = mask.shape
    y0, y1 = max(0, ys.min() - ring - 2), min(h, ys.max() + ring + 3)
    x0, x1 = max(0, xs.min() - ring - 2), min(w, xs.max() + ring + 3)
    local = mask[y0:y1, x0:x1].astype(np.uint8)
    disc = lambda n: cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * n + 1, 2 * n + 1))  # noqa: E731
    sure = cv2.erode(local, disc(erode))
    if not sure.any():
        return mask
    band = cv2.dilate(local, disc(ring))
    state = np.full(local.shape, cv2.GC_BGD, np.uint8)
    state[band > 0] = cv2.GC_PR_BGD
    state[local > 0] = cv2.GC_PR_FGD
    state[sure > 0] = cv2.GC_FGD
    crop = np.ascontiguousarray(image[y0:y1, x0:x1])
    if crop.ndim == 2:
        crop = np.repeat(crop[..., None], 3, axis=2)
    if not ((state == cv2.GC_BGD) | (state == cv2.GC_PR_BGD)).any():
        return mask  # the rock fills its whole crop: no background to learn a colour model from
    cv2.setRNGSeed(0)  # GrabCut seeds its colour models with k-means on OpenCV's global RNG: fix it
    cv2.grabCut(crop, state, None, np.zeros((1, 65)), np.zeros((1, 65)), iterations, cv2.GC_INIT_WITH_MASK)
    refined = np.zeros_like(mask)
    refined[y0:y1, x0:x1] = ((state == cv2.GC_FGD) | (state == cv2.GC_PR_FGD)) & (band > 0)
    refined &= allowed
    if refined.sum() < 0.5 * mask.sum():
        return mask
    return refined


def _main_cluster(inside: np.ndarray, points: np.ndarray, fx: float, depth: np.ndarray) -> np.ndarray:
    """The pixels of `inside` whose 3-D points form the largest DBSCAN cluster (Open3D cluster_dbscan, eps =
    max(1 cm, 4 pixel footprints at the rock's median range)): pixels on the mask's edge that took the
    background's depth (or a stray match) lie apart from the rock in 3-D and are dropped from its points."""
    import open3d as o3d

    index = np.flatnonzero(inside.ravel())
    if len(index) < 10:
        return inside
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.reshape(-1, 3)[index]))
    eps = max(0.01, 4 * float(np.median(depth.ravel()[index])) / fx)
    labels = np.asarray(cloud.cluster_dbscan(eps=eps, min_points=4))
    if labels.max() < 0:
        return inside
    biggest = np.bincount(labels[labels >= 0]).argmax()
    kept = np.zeros(inside.size, dtype=bool)
    kept[index[labels == biggest]] = True
    return kept.reshape(inside.shape)


def _rock_pixels(mask: np.ndarray, points: np.ndarray, valid: np.ndarray, depth: np.ndarray, fx: float,
                 main_cluster_only: bool) -> np.ndarray:
    """The pixels of a rock's mask whose points are the rock's (its main 3-D cluster, or all valid ones)."""
    inside = mask & valid
    return _main_cluster(inside, points, fx, depth) if main_cluster_only else inside


def _measurable_pixels(rec: Reconstruction, points: np.ndarray, ignore_outside_right: bool):
    """(depth, valid, unseen), each (H, W): the left camera's depth; the pixels with a finite point in front of
    the camera, less the unseen ones; and `unseen`, the pixels whose match would lie outside the right image
    (the band the right camera does not see; none unless `ignore_outside_right`)."""
    depth = rec.points_camera[..., 2].astype(np.float64)
    valid = np.isfinite(points).all(axis=2) & (depth > 0)
    unseen = np.zeros(valid.shape, dtype=bool)
    if ignore_outside_right and rec.right is not None and rec.disparity is not None \
            and rec.disparity.shape == valid.shape:
        # A left pixel whose match would fall left of the right image's first column cannot have been
        # measured (only padded or extrapolated): not evidence of anything.
        unseen = valid & ~match_inside_right(rec.disparity)
        valid &= ~unseen
    return depth, valid, unseen


def remeasure_rocks(rec: Reconstruction, segmentation: Segmentation, *, ignore_outside_right: bool = True,
                    main_cluster_only: bool = True) -> Segmentation:
    """The same rocks with the same masks, their points taken again from `rec`: a reconstruction of the same
    scene whose disparity was refined under the masks (`pipeline.silhouette`). Each rock keeps its mask, id and
    flags; its points, colours, measured flags and height, and the heights map under its mask, are new. The
    main 3-D cluster is taken again (a re-matched pixel can land apart from the rock like any other)."""
    if segmentation.frame == "arm":
        points_all = rec.points_arm().astype(np.float64)
    else:
        points_all = rec.points_camera.astype(np.float64)
    depth, valid, _ = _measurable_pixels(rec, points_all, ignore_outside_right)
    heights = None if segmentation.heights is None else segmentation.heights.copy()
    rocks = []
    for rock in segmentation.rocks:
        r0, r1, c0, c1 = rock.bbox if rock.bbox is not None else (0, depth.shape[0], 0, depth.shape[1])
        window = (slice(r0, r1), slice(c0, c1))
        inside = _rock_pixels(rock.mask[window], points_all[window], valid[window], depth[window],
                              rec.intrinsics.fx, main_cluster_only)
        rock_points = points_all[window][inside]
        if len(rock_points) < 3:  # nothing left to measure: keep what the rock had
            rocks.append(rock)
            continue
        rock_heights = segmentation.ground.height(rock_points)
        if heights is not None:
            heights[window][inside] = rock_heights
        rocks.append(replace(
            rock, points_arm=rock_points, colors=rec.left[window][inside].astype(np.float64) / 255.0,
            measured=rec.measured[window][inside] if rec.measured is not None else None,
            height_m=float(np.nanmax(rock_heights)) if np.isfinite(rock_heights).any() else 0.0))
    return replace(segmentation, rocks=rocks, heights=heights)


def _grow(labels: np.ndarray, allowed: np.ndarray, cut_right: np.ndarray, cut_down: np.ndarray,
          iterations: int) -> np.ndarray:
    """Geodesic growth of labelled regions into `allowed` unlabelled pixels, never across a cut edge."""
    labels = labels.copy()
    for _ in range(iterations):
        free = (labels == 0) & allowed
        if not free.any():
            break
        new = np.zeros_like(labels)
        # from the left neighbour, the right one, the one above and the one below
        new[:, 1:] = np.where(free[:, 1:] & ~cut_right & (labels[:, :-1] > 0), labels[:, :-1], new[:, 1:])
        new[:, :-1] = np.where(free[:, :-1] & ~cut_right & (new[:, :-1] == 0) & (labels[:, 1:] > 0),
                               labels[:, 1:], new[:, :-1])
        new[1:, :] = np.where(free[1:, :] & ~cut_down & (new[1:, :] == 0) & (labels[:-1, :] > 0),
                              labels[:-1, :], new[1:, :])
        new[:-1, :] = np.where(free[:-1, :] & ~cut_down & (new[:-1, :] == 0) & (labels[1:, :] > 0),
                               labels[1:, :], new[:-1, :])
        if not new.any():
            break
        labels = np.where(new > 0, new, labels)
    return labels


def _grow_by_piece(labels: np.ndarray, allowed: np.ndarray, cut_right: np.ndarray, cut_down: np.ndarray,
                   iterations: int) -> np.ndarray:
    """`_grow`, run separately on each 4-connected piece of (allowed or labelled) pixels that holds a label,
    within its bounding box: growth never leaves such a piece, so the result is the same as on the whole image,
    without sweeping the whole image `iterations` times."""
    import cv2

    region = (allowed | (labels > 0)).astype(np.uint8)
    count, pieces, stats, _ = cv2.connectedComponentsWithStats(region, connectivity=4)
    seeded = np.unique(pieces[labels > 0])
    out = labels.copy()
    for piece in seeded[seeded > 0]:
        x0, y0, width, height = stats[piece, :4]
        y1, x1 = y0 + height, x0 + width
        inside = pieces[y0:y1, x0:x1] == piece
        local = np.where(inside, labels[y0:y1, x0:x1], 0)
        grown = _grow(local, allowed[y0:y1, x0:x1] & inside, cut_right[y0:y1, x0:x1 - 1],
                      cut_down[y0:y1 - 1, x0:x1], iterations)
        view = out[y0:y1, x0:x1]
        view[inside] = grown[inside]
    return out


def _merge_within_noise(labels: np.ndarray, heights: np.ndarray, sigma_z: np.ndarray, cut_right: np.ndarray,
                        cut_down: np.ndarray, sigmas: float) -> np.ndarray:
    """Merge touching rocks (4-neighbours, no depth jump between them) where the lower one stands less than
    `sigmas` x sigma_z above the highest pass between them: cores that came apart by less than the depth noise.
    Returns the merged label of each label 0..n, an index array: the merged labels are `roots[labels]`."""
    count = int(labels.max())
    roots = np.arange(count + 1)
    if count < 2:
        return roots
    h = np.nan_to_num(heights, nan=-1.0)
    keys, passes, noise = [], [], []
    for a, b, cut, near, far in ((labels[:, :-1], labels[:, 1:], cut_right, np.s_[:, :-1], np.s_[:, 1:]),
                                 (labels[:-1, :], labels[1:, :], cut_down, np.s_[:-1, :], np.s_[1:, :])):
        touching = (a > 0) & (b > 0) & (a != b) & ~cut
        keys.append(np.minimum(a, b)[touching].astype(np.int64) * (count + 1) + np.maximum(a, b)[touching])
        passes.append(np.minimum(h[near], h[far])[touching])
        noise.append(np.maximum(sigma_z[near], sigma_z[far])[touching])
    keys, passes, noise = np.concatenate(keys), np.concatenate(passes), np.concatenate(noise)
    if not len(keys):
        return roots
    # the highest pass of each pair of rocks, and the depth noise there
    order = np.lexsort((-passes, keys))
    first = np.r_[True, keys[order][1:] != keys[order][:-1]]
    pick = order[first]
    tops = np.full(count + 1, -1.0)
    np.maximum.at(tops, labels.ravel(), h.ravel())
    parent = np.arange(count + 1)

    def root(k: int) -> int:
        while parent[k] != k:
            k = parent[k]
        return k

    for i in pick[np.argsort(-passes[pick], kind="stable")]:  # highest pass first, as a watershed merges
        a, b = root(int(keys[i] // (count + 1))), root(int(keys[i] % (count + 1)))
        if a != b and min(tops[a], tops[b]) - passes[i] < sigmas * noise[i]:
            parent[max(a, b)] = min(a, b)
            tops[min(a, b)] = max(tops[a], tops[b])
    return np.array([root(k) for k in range(count + 1)])


def _components(mask: np.ndarray, cut_right: np.ndarray, cut_down: np.ndarray) -> tuple[int, np.ndarray]:
    """4-connected components of `mask` whose links do not cross cut edges; labels 1..n (0 = outside)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    h, w = mask.shape
    index = np.arange(h * w).reshape(h, w)
    right = mask[:, :-1] & mask[:, 1:] & ~cut_right
    down = mask[:-1, :] & mask[1:, :] & ~cut_down
    rows = np.r_[index[:, :-1][right], index[:-1, :][down]]
    cols = np.r_[index[:, 1:][right], index[1:, :][down]]
    graph = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(h * w, h * w))
    _, comp = connected_components(graph, directed=False)
    comp = comp.reshape(h, w)
    labels = np.zeros((h, w), dtype=np.int32)
    if mask.any():
        _, inverse = np.unique(comp[mask], return_inverse=True)
        labels[mask] = inverse + 1
    return int(labels.max()), labels


def _footprint_sizer(rec: Reconstruction, ground: GroundModel, camera_frame: bool):
    """A function (points, measured, depths of the mask's pixels) -> the longer side (m) of the footprint
    rectangle that `pipeline.targets` will report for that rock: `pipeline.sizing.cloud_size` with the same
    arguments, the hidden back completed where there is an arm frame."""
    from pipeline.sizing import cloud_size, pixel_size_at, seen_through_test  # sizing builds on GroundModel

    camera = None if camera_frame else rec.T_arm_from_camera[:3, 3]
    seen_through = None if camera_frame else seen_through_test(rec.points_camera, rec.T_arm_from_camera,
                                                                rec.intrinsics)

    def length_m(points: np.ndarray, measured, depths: np.ndarray) -> float:
        return cloud_size(points, ground, camera_arm_m=camera, pixel_size_m=pixel_size_at(depths, rec.intrinsics.fx),
                          seen_through=seen_through, measured=measured).length_m

    return length_m


def _split_by_height(region: np.ndarray, heights: np.ndarray, cut_right, cut_down, level0: float,
                     min_pixels: int, prominence_m: float, depth: int = 0) -> list[np.ndarray]:
    """Split one connected region into rocks where it falls apart at a higher level (touching rocks)."""
    import cv2

    if depth > 4 or region.sum() < 2 * min_pixels:
        return [region]
    top = float(np.nanmax(np.where(region, heights, np.nan)))
    for level in np.arange(level0 + 0.01, top - prominence_m, 0.01):
        above = (region & (heights > level)).astype(np.uint8)
        count, parts = cv2.connectedComponents(above, connectivity=4)
        seeds = []
        for k in range(1, count):
            part = parts == k
            if part.sum() >= min_pixels and np.nanmax(heights[part]) - level >= prominence_m:
                seeds.append(part)
        if len(seeds) >= 2:
            labels = np.zeros(region.shape, dtype=np.int32)
            for k, part in enumerate(seeds, start=1):
                labels[part] = k
            # every other pixel of the region goes to its nearest seed (a fast stand-in for geodesic growth
            # within one connected region)
            labels = np.where(region, _from_nearest(labels, labels == 0), 0)
            pieces = []
            for k in range(1, len(seeds) + 1):
                pieces += _split_by_height(labels == k, heights, cut_right, cut_down, level, min_pixels,
                                           prominence_m, depth + 1)
            return pieces
    return [region]


NOTCH_MIN_DEPTH_PX = 3.0
"""A notch of the outline must be at least this deep: shallower ones are the pixel staircase of a convex edge."""
NOTCH_MIN_RELATIVE_DEPTH = 0.085
"""... and at least this fraction of the square root of the mask's area (its scale)."""
NECK_MIN_RATIO = 0.3
"""(depth1 + depth2) / (chord + depth1 + depth2): how far the two notches pinch the outline towards each other."""
NOTCH_PART_MIN_FRACTION = 0.1
"""Each part must hold at least this fraction of the mask (and `min_pixels`)."""
NOTCH_PART_MIN_CONVEXITY = 0.93
"""Each part must be convex: its area over its convex hull's (pixel centres' hull + half its perimeter)."""


def _convexity(part: np.ndarray) -> float:
    """A mask's area over that of its convex hull, counted in pixels (the hull of the pixel centres misses half a
    pixel all round, hence half its perimeter added): 1 for a convex blob, less for a ragged or bent one."""
    import cv2

    contours, _ = cv2.findContours(part.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    hull = cv2.convexHull(max(contours, key=cv2.contourArea))
    return float(part.sum()) / (cv2.contourArea(hull) + 0.5 * cv2.arcLength(hull, True) + 1.0)


def _split_at_notches(mask: np.ndarray, min_pixels: int) -> list[np.ndarray]:
    """Cut a mask in two where its outline pinches: two convex rocks touching in the image (step 5).

    Among the outline's convexity defects (cv2.convexityDefects) at least max(NOTCH_MIN_DEPTH_PX,
    NOTCH_MIN_RELATIVE_DEPTH x sqrt(area)) deep, the pair that pinches most (NECK_MIN_RATIO at least) is cut
    along the straight chord between their deepest points, if that leaves two parts, each at least
    `min_pixels` and NOTCH_PART_MIN_FRACTION of the mask and each convex (NOTCH_PART_MIN_CONVEXITY); the chord's
    pixels go to the nearer part. Otherwise the mask comes back whole, as a list of one."""
    import cv2

    whole = [mask]
    area = int(mask.sum())
    if area < 2 * min_pixels:
        return whole
    image = mask.astype(np.uint8)
    contours, _ = cv2.findContours(image, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return whole
    outline = max(contours, key=cv2.contourArea)
    if len(outline) < 8:
        return whole
    try:
        defects = cv2.convexityDefects(outline, cv2.convexHull(outline, returnPoints=False))
    except cv2.error:  # a self-touching outline (one pixel wide somewhere) has no monotonous hull
        return whole
    if defects is None:
        return whole
    defects = defects.reshape(-1, 4)
    depth = defects[:, 3] / 256.0  # cv2 gives the depth in fixed point, 8 fractional bits
    deep = depth >= max(NOTCH_MIN_DEPTH_PX, NOTCH_MIN_RELATIVE_DEPTH * np.sqrt(area))
    points, depth = outline[defects[deep, 2], 0], depth[deep]
    best = None
    for i in range(len(points)):
        for j in range(i + 1, len(points)):
            chord = float(np.hypot(*(points[i] - points[j]).astype(float)))
            neck = (depth[i] + depth[j]) / (chord + depth[i] + depth[j])
            if neck < NECK_MIN_RATIO or (best is not None and neck <= best[0]):
                continue
            cut = image.copy()
            cv2.line(cut, tuple(int(x) for x in points[i]), tuple(int(x) for x in points[j]), 0, 1)
            count, parts = cv2.connectedComponents(cut, connectivity=4)
            if count < 3:
                continue
            sizes = np.bincount(parts.ravel())[1:]
            two = np.argsort(-sizes)[:2] + 1
            if sizes[two[1] - 1] < max(min_pixels, NOTCH_PART_MIN_FRACTION * area):
                continue
            if min(_convexity(parts == k) for k in two) < NOTCH_PART_MIN_CONVEXITY:
                continue
            best = (neck, parts, two)
    if best is None:
        return whole
    _, parts, two = best
    seeds = np.zeros(mask.shape, dtype=np.int32)
    seeds[parts == two[0]], seeds[parts == two[1]] = 1, 2
    nearest = np.where(mask, _from_nearest(seeds, seeds == 0), 0)
    return [nearest == 1, nearest == 2]


def segment_rocks(
    rec: Reconstruction,
    *,
    height_threshold_m: float = 0.015,
    low_threshold_m: float = 0.004,
    disparity_noise_px: float = 0.25,
    max_height_threshold_m: float = 0.10,
    max_range_m: float | None = None,
    ransac_threshold_m: float = 0.02,
    ground_degree: int = 2,
    ground_cell_m: float = 0.15,
    jump_m: float = 0.03,
    jump_relative: float = 0.03,
    prominence_m: float = 0.02,
    noise_merge_sigmas: float = 3.0,
    min_pixels: int = 40,
    min_size_m: float = 0.05,
    min_height_ratio: float = 0.12,
    min_measured_fraction: float = 0.5,
    grow_px: int = 25,
    ignore_outside_right: bool = True,
    refine_with_image: bool = True,
    split_at_notches: bool = True,
    main_cluster_only: bool = True,
    look_outside_right_view: bool = True,
    seed: int = 0,
) -> Segmentation:
    """Find the ground and every rock standing on it (see the module docstring for each step and keyword)."""
    notes: list[str] = []
    camera_frame = rec.T_arm_from_camera is None
    if camera_frame:
        points = rec.points_camera.astype(np.float64)
        up = np.array([0.0, -1.0, 0.0])
        notes.append("no [arm]: the ground and the rocks are in the left-camera frame ('up' = camera -y)")
    else:
        points = rec.points_arm().astype(np.float64)
        up = np.array([0.0, 0.0, 1.0])
    h, w = points.shape[:2]
    depth, valid, unseen = _measurable_pixels(rec, points, ignore_outside_right)
    if unseen.any():
        notes.append(f"{int(unseen.sum())} pixels whose match would lie outside the right image ignored")
    if rec.baseline_m and rec.intrinsics.fx > 0:
        sigma_z = np.where(valid, depth, 0.0) ** 2 * disparity_noise_px / (rec.intrinsics.fx * rec.baseline_m)
    else:
        sigma_z = np.zeros_like(depth)
    coarse = valid & (3 * sigma_z > max_height_threshold_m)
    if max_range_m is None and not camera_frame and rec.dataset.arm is not None:
        max_range_m = 2 * rec.dataset.arm.reach_m
    far = np.zeros_like(valid)
    if max_range_m is not None:
        # the arm's range is horizontal (as its reach is); without an arm, the distance from the camera
        range_m = np.linalg.norm(points, axis=2) if camera_frame else np.hypot(points[..., 0], points[..., 1])
        with np.errstate(invalid="ignore"):
            far = valid & (range_m > max_range_m)
    used = valid & ~coarse & ~far
    if coarse.any() or far.any():
        notes.append(f"{int((coarse | far).sum())} pixels of distant terrain ignored (beyond the range limit or "
                     "where the depth is too coarse to tell rock from ground)")
    if used.sum() < 100:
        notes.append("fewer than 100 usable 3-D points: no ground and no rocks found")
        return Segmentation(ground=GroundModel.plane(up, 0.0), rocks=[], notes=notes,
                            frame="camera" if camera_frame else "arm")

    # Without an arm frame 'up' is only the camera's -y: a camera pitched down by more than 30 deg sees the ground
    # tilted that much, so there the dominant plane is the ground whatever its tilt.
    ground = _fit_ground(points[used], up, ransac_threshold_m, ground_degree, 0.5 * height_threshold_m,
                         ground_cell_m, seed, notes, max_tilt_deg=90.0 if camera_frame else 30.0)
    if ground.tilted and not camera_frame:
        notes.append("no ground in view: no rocks segmented")
        return Segmentation(ground=ground, rocks=[], notes=notes, frame="arm")
    heights = np.full((h, w), np.nan)
    heights[used] = ground.height(points[used])
    threshold = np.maximum(height_threshold_m, 3 * sigma_z)
    low = np.maximum(low_threshold_m, 1.5 * sigma_z)
    with np.errstate(invalid="ignore"):
        strong = used & (heights > threshold)
        weak = used & (heights > low)

    jump = np.maximum(np.maximum(jump_m, jump_relative * depth), 4 * sigma_z)
    with np.errstate(invalid="ignore"):
        dz_right = np.abs(np.diff(depth, axis=1))
        dz_down = np.abs(np.diff(depth, axis=0))
        cut_right = ~(dz_right <= np.minimum(jump[:, :-1], jump[:, 1:]))  # NaN counts as a cut
        cut_down = ~(dz_down <= np.minimum(jump[:-1, :], jump[1:, :]))

    import cv2
    from scipy.ndimage import binary_fill_holes, find_objects

    count, cores = _components(strong, cut_right, cut_down)
    split_regions: list[range] = []  # the labels of the rocks each split region was cut into
    labels = np.zeros((h, w), dtype=np.int32)
    next_label = 1
    dropped_swells = 0
    for k, core_box in enumerate(find_objects(cores, max_label=count), start=1):
        if core_box is None:
            continue
        (y0, y1), (x0, x1) = (core_box[0].start, core_box[0].stop), (core_box[1].start, core_box[1].stop)
        crop = cores[core_box] == k
        # A low, wide region is a terrain swell as a whole: judge it before any split can cut it into pieces
        # that each look rock-shaped.
        region_points = points[core_box][crop]
        region_extent = np.ptp(ground.in_plane(region_points), axis=0).max()
        if region_extent >= min_size_m and np.nanmax(heights[core_box][crop]) < min_height_ratio * region_extent \
                and crop.sum() >= min_pixels:
            dropped_swells += 1
            continue
        pieces = _split_by_height(crop, np.nan_to_num(heights[y0:y1, x0:x1], nan=-1.0),
                                  cut_right[y0:y1, x0:x1 - 1], cut_down[y0:y1 - 1, x0:x1],
                                  float(height_threshold_m), min_pixels, prominence_m)
        if len(pieces) > 1:
            split_regions.append(range(next_label, next_label + len(pieces)))
        for piece in pieces:
            view = labels[y0:y1, x0:x1]
            view[piece] = next_label
            next_label += 1
    labels = _grow_by_piece(labels, weak, cut_right, cut_down, grow_px)
    if noise_merge_sigmas > 0:
        roots = _merge_within_noise(labels, heights, sigma_z, cut_right, cut_down, noise_merge_sigmas)
        labels = roots[labels]
    else:
        roots = np.arange(next_label)
    for region in split_regions:  # counted after the merge, which may have joined some pieces again
        rocks_made = len({int(roots[k]) for k in region})
        if rocks_made > 1:
            notes.append(f"touching rocks: one above-ground region split into {rocks_made} rocks by height")

    rocks: list[RockSegment] = []
    footprint = None  # built on first use (the free-space test reads the whole depth map once)
    dropped_small = dropped_unmeasured = notch_splits = 0
    first_pixel = []
    # Pixels without an estimate belong to no region, so the hole filling and GrabCut of two neighbouring rocks
    # could both take one: the first rock (in label order) keeps it.
    claimed = np.zeros((h, w), dtype=bool)
    # Each rock is worked on in a window around it (its box plus GrabCut's band), never on the whole image.
    margin = _REFINE_RING + 2
    for k, box in enumerate(find_objects(labels), start=1):
        if box is None:
            continue
        wy0, wy1 = max(0, box[0].start - margin), min(h, box[0].stop + margin)
        wx0, wx1 = max(0, box[1].start - margin), min(w, box[1].stop + margin)
        window = (slice(wy0, wy1), slice(wx0, wx1))
        inner = (slice(box[0].start - wy0, box[0].stop - wy0), slice(box[1].start - wx0, box[1].stop - wx0))
        local_labels = labels[window]
        own = local_labels == k
        mask = np.zeros(own.shape, dtype=bool)
        mask[inner] = binary_fill_holes(own[inner]) & ((local_labels[inner] == 0) | own[inner])
        mask &= ~claimed[window]
        if refine_with_image:
            # GrabCut may move the edge onto pixels with no 3-D estimate, never onto pixels measured as ground
            # (no higher than the low threshold, like the rock base of step 6): a colour edge inside the ground
            # (a rock-coloured patch beside the rock) is not the rock's outline. Measured on the shipped
            # rendered scenes (exact disparity): without this, GrabCut added 130-450 ground pixels to some
            # rocks and widened their footprint by up to 2.7 cm; letting it add measured ground within 1 or 2
            # px of the mask (a rock's lowest rim) cost the dense footprint-area error 2.3-2.6 points (median).
            on_ground = used[window] & ~weak[window]
            mask = _refine_with_image(mask, rec.left[window],
                                      ((local_labels == 0) | own) & ~on_ground & ~claimed[window], ring=_REFINE_RING)
        pieces = _split_at_notches(mask, min_pixels) if split_at_notches else [mask]
        if len(pieces) > 1:
            # the region before GrabCut (for the stereo-view test below) goes to the nearer piece
            index = np.zeros(mask.shape, dtype=np.int32)
            for n, piece in enumerate(pieces, start=1):
                index[piece] = n
            nearest = _from_nearest(index, index == 0)
        kept_pieces = 0
        for n, piece in enumerate(pieces, start=1):
            region = (own | mask) if len(pieces) == 1 else (own | mask) & (nearest == n)
            pixel_count = int(piece.sum())
            if pixel_count < min_pixels:  # too small whatever its 3-D cluster: skip the clustering
                dropped_small += 1
                continue
            inside = _rock_pixels(piece, points[window], valid[window], depth[window], rec.intrinsics.fx,
                                  main_cluster_only)
            rock_points = points[window][inside]
            if len(rock_points) < 3:
                dropped_small += 1
                continue
            rock_measured = rec.measured[window][inside] if rec.measured is not None else None
            if rock_measured is not None and rock_measured.mean() < min_measured_fraction:
                dropped_unmeasured += 1
                continue
            extent = np.ptp(ground.in_plane(rock_points), axis=0).max()
            if min_size_m > 0:
                if footprint is None:
                    footprint = _footprint_sizer(rec, ground, camera_frame)
                if footprint(rock_points, rock_measured, depth[window][piece]) < min_size_m:
                    dropped_small += 1
                    continue
            rock_heights = heights[window][inside]
            rock_height = float(np.nanmax(rock_heights)) if np.isfinite(rock_heights).any() else 0.0
            if rock_height < min_height_ratio * extent:
                dropped_swells += 1
                continue
            touches = bool((wy0 == 0 and piece[0].any()) or (wy1 == h and piece[-1].any())
                           or (wx0 == 0 and piece[:, 0].any()) or (wx1 == w and piece[:, -1].any()))
            # Judged on the region before GrabCut, which may stop the edge a few pixels short of the band: the region
            # grew up to the last pixel with an estimate, so it is cut where it borders the band (1 px).
            cut_by_view = bool(
                (cv2.dilate(region.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & unseen[window]).any())
            rows, cols = np.flatnonzero(piece.any(axis=1)), np.flatnonzero(piece.any(axis=0))  # after GrabCut
            full = np.zeros((h, w), dtype=bool)
            full[window] = piece
            rocks.append(RockSegment(
                id=0, mask=full, points_arm=rock_points,
                colors=rec.left[window][inside].astype(np.float64) / 255.0,
                touches_border=touches or cut_by_view, cut_by_stereo_view=cut_by_view, pixel_count=pixel_count,
                height_m=rock_height,
                bbox=(wy0 + int(rows[0]), wy0 + int(rows[-1]) + 1, wx0 + int(cols[0]), wx0 + int(cols[-1]) + 1),
                measured=rock_measured,
            ))
            first_pixel.append((wy0 + int(rows[0])) * w + wx0 + int(np.argmax(piece[rows[0]])))
            claimed[window] |= piece
            kept_pieces += 1
        if len(pieces) > 1 and kept_pieces > 1:
            notch_splits += 1
    if notch_splits:
        notes.append(f"touching rocks: {notch_splits} rock mask(s) cut in two where the outline pinches (two notches "
                     "facing each other, two convex parts)")
    if dropped_small:
        notes.append(f"{dropped_small} tiny above-ground clusters dropped (< {min_pixels} px or < "
                     f"{100 * min_size_m:.0f} cm across)")
    if dropped_unmeasured:
        notes.append(f"{dropped_unmeasured} above-ground region(s) dropped: less than "
                     f"{100 * min_measured_fraction:.0f} % of their disparities measured (a hole filled from "
                     "its neighbours, such as an occlusion beside a rock, not a rock)")
    order = np.argsort(first_pixel, kind="stable")
    rocks = [rocks[i] for i in order]
    for new_id, rock in enumerate(rocks, start=1):
        rock.id = new_id
    if dropped_swells:
        notes.append(f"{dropped_swells} low, wide above-ground regions taken as terrain swells, not rocks "
                     f"(height < {min_height_ratio:g} x extent)")
    if not rocks:
        notes.append("no rocks found above the ground")
    border = sum(r.touches_border for r in rocks)
    if border:
        by_view = sum(r.cut_by_stereo_view for r in rocks)
        where = "the image border" if not by_view else (
            "the edge of the right camera's view" if by_view == border else
            "the image border or the edge of the right camera's view")
        notes.append(f"{border} rock(s) cut by {where}: their size is a lower bound")
    left_only = []
    if look_outside_right_view and ignore_outside_right:
        left_only = find_left_only_rocks(rec, ground, [r.mask for r in rocks], heights, camera_frame=camera_frame,
                                         low_threshold_m=low_threshold_m, min_pixels=min_pixels,
                                         min_size_m=min_size_m, max_range_m=max_range_m, seed=seed, notes=notes)
    return Segmentation(ground=ground, rocks=rocks, notes=notes, frame="camera" if camera_frame else "arm",
                        heights=heights.astype(np.float32), left_only=left_only)
