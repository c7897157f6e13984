"""Is a region surrounded by the support surface? A rock rests on the ground; a tray's rim or a ledge does not.

Step 7 of `segment_rocks` (what is dropped). A rock on the support has the ground on every side: walking
away from its outline in any direction, one meets ground-level pixels soon, past its shadow, its occlusion
fill or a neighbouring rock. A piece of a tray's rim, or of any edge where the support ends, has the support on
one side only: outward there is the wall, the floor far below, or a strip of rim, and never the ground.

`support_share` casts RAYS directions from the region's centroid and walks each, pixel by pixel, up to
max(MIN_WALK_PX, the region's equivalent diameter) past the region. A ray
- reaches the support at a ground-level pixel (`support` map), unless a drop follows within the pixels a
  vertical face would span from that level down to it (`face_px`): there the ray crossed an edge's outer face;
- fails at a drop (`below` map: measured far under the ground, as the ledge rule reads it) or when it runs out;
- is not judged where it leaves the image or meets a pixel nobody can judge (`unknown`: the band the right camera
  does not see, the rover's hardware): a rock cut there is not judged by what is hidden.
The share is the judged rays that reach the support; `segment_rocks` drops a region whose share is under
`min_support_share` (0.6) with at least MIN_JUDGED rays judged. A region on a straight edge of the support
reaches it on at most 9 of the 16 rays (the 7 pointing inward and the 2 along the edge, 0.56): it must see more.
Figures and the tuning set that was looked at: docs/notes/world.md.
"""
from __future__ import annotations

import numpy as np

RAYS = 16
MIN_WALK_PX = 20
"""The shortest walk past the region (px): a small rock's shadow and occlusion band are a few pixels wide."""
MIN_JUDGED = 4
SUPPORT, BELOW, UNKNOWN, PASS = 1, 2, 3, 0


def support_share(mask: np.ndarray, offset: tuple[int, int], shape: tuple[int, int], classify,
                  face_px=None) -> float | None:
    """Share (0..1) of the judged rays from the region that reach the support; None with < MIN_JUDGED judged.

    mask: (h, w) bool, the region in a window whose top-left pixel is `offset` (row, column) of an image of
    `shape` (H, W). classify(rows, columns) -> (K,) int codes of image pixels (K,): SUPPORT, BELOW, UNKNOWN or
    PASS (anything else: above-ground, filled, without a point: walked through). face_px(rows, columns) -> (K,)
    int, optional: the most pixels a vertical face spans there from ground level down to a drop; a ray whose
    ground-level pixel is followed by a drop within that many pixels met the outer face of an edge (where the
    face crosses the ground's level), not the support, and fails."""
    rows, columns = np.nonzero(mask)
    if not len(rows):
        return None
    diameter = 2.0 * np.sqrt(len(rows) / np.pi)
    walk = max(float(MIN_WALK_PX), diameter)
    centre_r, centre_c = rows.mean() + offset[0], columns.mean() + offset[1]
    angles = np.arange(RAYS) * (2 * np.pi / RAYS)
    steps = np.arange(int(np.ceil(np.ptp(rows) + np.ptp(columns) + 2 + walk)) + 1)   # past the region's far end

    def along(at: np.ndarray, directions: np.ndarray):
        """Pixels `at` (R, S) steps along `directions` (R,) from the centroid, and whether each is in the image."""
        pr = np.rint(centre_r + at * np.sin(directions)[:, None]).astype(np.int64)
        pc = np.rint(centre_c + at * np.cos(directions)[:, None]).astype(np.int64)
        return pr, pc, (pr >= 0) & (pr < shape[0]) & (pc >= 0) & (pc < shape[1])

    r, c, in_image = along(np.broadcast_to(steps, (RAYS, len(steps))), angles)   # (RAYS, S)
    local_r, local_c = r - offset[0], c - offset[1]
    in_window = (local_r >= 0) & (local_r < mask.shape[0]) & (local_c >= 0) & (local_c < mask.shape[1])
    inside = np.zeros(r.shape, dtype=bool)
    inside[in_window] = mask[local_r[in_window], local_c[in_window]]
    codes = np.full(r.shape, UNKNOWN, dtype=np.int64)
    codes[in_image] = classify(r[in_image], c[in_image])
    # steps since the ray last stood on the region (its first step, the centroid, counts as on it)
    last_inside = np.maximum.accumulate(np.where(inside | (steps == 0)[None, :], steps[None, :], 0), axis=1)
    decisive = ~inside & (codes != PASS) & (steps[None, :] - last_inside <= walk)
    first = np.argmax(decisive, axis=1)
    outcome = np.where(decisive.any(axis=1), codes[np.arange(RAYS), first], PASS)   # PASS: it ran out
    rays = np.flatnonzero(outcome == SUPPORT) if face_px is not None else []
    if len(rays):   # the pixels a face would span past each ray's ground-level pixel: a drop there is an edge
        at = first[rays]
        span = face_px(r[rays, at], c[rays, at])
        ahead = at[:, None] + np.arange(1, int(span.max()) + 1)[None, :]                 # (R, longest)
        rr, cc, seen = along(ahead, angles[rays])
        look = seen & (ahead - at[:, None] <= span[:, None])
        ahead_codes = np.full(rr.shape, PASS, dtype=np.int64)
        ahead_codes[look] = classify(rr[look], cc[look])
        outcome[rays[(ahead_codes == BELOW).any(axis=1)]] = BELOW
    judged = outcome != UNKNOWN
    if judged.sum() < MIN_JUDGED:
        return None
    return float((outcome[judged] == SUPPORT).sum() / judged.sum())
