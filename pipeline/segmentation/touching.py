"""Touching rocks: split a region where it falls apart at a higher level, merge pieces parted only by noise.

Step 5 of `segment_rocks` (stage 2 of the flow, segmentation): `split_by_height` on each above-ground core,
and `merge_within_noise` after the growth of step 6. A small rock leaning on a bigger one passes both as one
region; the notch cut (`notches.py`) parts it. Record: docs/notes/segmentation.md.
"""
from __future__ import annotations

import numpy as np

from pipeline.segmentation.pixels import from_nearest


def merge_within_noise(labels: np.ndarray, heights: np.ndarray, sigma_z: np.ndarray, cut_right: np.ndarray,
                        cut_down: np.ndarray, sigmas: float) -> np.ndarray:
    """Merge touching rocks (4-neighbours, no depth jump between them) where the lower one stands less than
    `sigmas` x sigma_z above the highest pass between them: cores that came apart by less than the depth noise.

    `labels` (H, W) int, 0 = no rock; `heights` (H, W) float, metres above the local ground (NaN: unused);
    `sigma_z` (H, W) float, metres; `cut_right` (H, W-1) and `cut_down` (H-1, W) bool from `jump_cuts`. Pairs
    are merged highest pass first, as a watershed would, each into the smaller label number. Returns `roots`,
    (n+1,) int: the merged label of each label 0..n, so the merged labels are `roots[labels]`."""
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


def split_by_height(region: np.ndarray, heights: np.ndarray, cut_right, cut_down, level0: float,
                     min_pixels: int, prominence_m: float, depth: int = 0) -> list[np.ndarray]:
    """Split one connected region into rocks where it falls apart at a higher level (touching rocks).

    `region` (h, w) bool, one core component in its box; `heights` (h, w) float, metres above the local ground
    (NaN as -1); `level0` the height (m) the sweep starts above. Levels rise in 1 cm steps up to `prominence_m`
    under the top; at the first level where two or more parts of at least `min_pixels` each stand
    `prominence_m` above it, the parts are seeds and every other pixel goes to its nearest seed (a stand-in for
    a watershed on height), and each piece is swept again (at most five levels deep). A region under
    2 x `min_pixels` is not swept. `cut_right` and `cut_down` are passed down but not used. Returns the
    pieces, (h, w) bool masks: `[region]` if it does not split."""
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
            labels = np.where(region, from_nearest(labels, labels == 0), 0)
            pieces = []
            for k in range(1, len(seeds) + 1):
                pieces += split_by_height(labels == k, heights, cut_right, cut_down, level, min_pixels,
                                           prominence_m, depth + 1)
            return pieces
    return [region]
