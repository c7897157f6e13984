"""The ranked map, after the paper's Figure 12: a top-down view of the arm frame with every target ranked.

The arm base O is the centre; +Y (the rover heading) points up and +X right, in centimetres. Drawn: the
reach circle; the six orientation sectors of Figure 7 (very good within +-15 deg of the heading, then good,
soso, very soso, bad, very bad in 15-degree steps out to +-90 deg, in the paper's colours); the MSL rigid
workspace (an upright cylinder seen from above: a circle); and each rock as a circle whose diameter is the
rock's equal-area diameter (sqrt(4 size / pi), true scale, never drawn under 2 % of the view so small rocks
stay visible), filled with its science value's colour from Table 2's bins, labelled with rank and TIndex
(a label that would cover a better-ranked one moves to a free place around its circle). The touchable ones
(TIndex above the threshold) get a ring. With the uncertainty fields (reports/uncertainty.py) a label also
gives the TIndex's 90 % interval ("84.7% [78-90]") and a decision that is not solid (0.1 < p_touchable < 0.9)
gets a dashed crimson ring. With the placement check, each contact point is an x and a feasible placement a
star, filled when the target is also touchable (reports/placement.py).

Input is the results.json dict (reports/results.py), so a map can be redrawn from a finished run. Part of the
reports stage of the flow (images -> reconstruction -> segmentation -> measurement -> TIndex -> reports); see
docs/notes/end-to-end.md, and docs/notes/fuzzy-design.md for the TIndex it shows.
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from reports.placement import draw_placement_marks
from reports.uncertainty import interval_label, solid

# Table 2's science value bins. The paper writes "100-119" and ">120"; 120 itself goes to the top bin.
SV_EDGES = (20, 40, 60, 80, 100, 120)
SV_LABELS = ("<20", "20-39", "40-59", "60-79", "80-99", "100-119", "\u2265120")
# The paper's Table 2 colours did not survive in the text we have; a perceptually ordered map keeps the order
# of the bins readable (and in grey print).
SV_COLORMAP = "viridis"

# Figure 7: sector outer angle (deg either side of +Y), name, the paper's colour.
SECTORS = (
    (15, "very good", "red"),
    (30, "good", "turquoise"),
    (45, "soso", "gold"),
    (60, "very soso", "green"),
    (75, "bad", "orange"),
    (90, "very bad", "hotpink"),
)
TOUCHABLE_RING = "black"
UNCERTAIN_RING = "crimson"
MIN_DIAMETER_FRACTION = 0.02
LEADING_RANKS = 10
MAP_AXES = (0.07, 0.09, 0.74, 0.82)  # left, bottom, width, height (figure fractions) of a map's own figure


def sv_bin(sv: float) -> int:
    """Index 0..6 of Table 2's bin for science value `sv`."""
    return int(np.digitize([float(sv)], SV_EDGES)[0])


def sv_colors() -> list:
    import matplotlib

    cmap = matplotlib.colormaps[SV_COLORMAP].resampled(len(SV_LABELS))
    return [cmap(i) for i in range(len(SV_LABELS))]


def workspace_circle() -> tuple[float, float, float]:
    """(centre X cm, centre Y cm, radius cm) of the rigid workspace seen from above, from fuzzy's cylinder."""
    from fuzzy import WorkspaceCylinder

    cylinder = WorkspaceCylinder()
    centre = _cylinder_centre_m(cylinder)
    return 100.0 * centre[0], 100.0 * centre[1], 100.0 * _cylinder_radius_m(cylinder)


def equal_area_diameter_cm(size_cm2: float) -> float:
    return 2.0 * math.sqrt(max(float(size_cm2), 0.0) / math.pi)


def draw_ranked_map(results: Mapping, ax=None, *, workspace: tuple[float, float, float] | None = None):
    """Draw the ranked map of one results.json dict into `ax` (a new figure if None); return the figure.

    Artists carry gids for checking: "target-<id>" (the rock's circle), "touchable-<id>" (its ring),
    "label-<id>", "left-only-L<n>" (a rock only the left camera sees: dotted, unranked), "sector-<name>-<side>",
    "reach", "rigid-workspace".
    """
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch, Wedge

    own_figure = ax is None
    if own_figure:  # a bare Figure, not pyplot: no global state, safe in threads (Dask workers)
        # A fixed layout, the legends in the right margin: the constrained layout cost a full draw before each
        # save and before the labels could be placed (docs/notes/end-to-end.md).
        ax = Figure(figsize=(10, 7.5)).add_axes(MAP_AXES)
    fig = ax.figure
    reach_m = results.get("arm_reach_m")
    reach_cm = 100.0 * reach_m if reach_m else None
    threshold = (results.get("settings") or {}).get("threshold", 80.0)
    targets = list(results.get("targets") or [])
    workspace = workspace if workspace is not None else workspace_circle()

    extent = max([reach_cm or 0.0, workspace[1] + workspace[2]]
                 + [max(abs(100 * t["centroid_arm_m"][0]), abs(100 * t["centroid_arm_m"][1]))
                    + equal_area_diameter_cm(t["size_cm2"]) for t in targets]
                 + [max(abs(100 * r["foot_arm_m"][0]), abs(100 * r["foot_arm_m"][1])) + (r.get("width_cm") or 0.0)
                    for r in results.get("left_only") or [] if r.get("foot_arm_m") is not None]) * 1.08
    extent = extent or 100.0
    sector_radius = reach_cm or extent / 1.08

    sector_handles = []
    inner = 0.0
    for outer, name, colour in SECTORS:
        for side, sign in (("right", 1), ("left", -1)):
            # Orientation theta is measured from +Y towards +X; matplotlib's angles run anticlockwise from +X.
            a, b = sorted((90.0 - sign * inner, 90.0 - sign * outer))
            ax.add_patch(Wedge((0, 0), sector_radius, a, b, facecolor=colour, alpha=0.13, edgecolor=colour,
                               linewidth=0.6, gid=f"sector-{name.replace(' ', '-')}-{side}"))
        sector_handles.append(Patch(facecolor=colour, alpha=0.35, label=f"{name} ({inner:g}\u2013{outer:g}\u00b0)"))
        inner = outer
    if reach_cm:
        ax.add_patch(Circle((0, 0), reach_cm, fill=False, linestyle="--", linewidth=1.2, edgecolor="0.2",
                            gid="reach"))
    ax.add_patch(Circle(workspace[:2], workspace[2], fill=False, linewidth=1.5, edgecolor="tab:blue",
                        linestyle="-.", gid="rigid-workspace"))
    ax.plot([0], [0], marker="P", markersize=11, color="k", zorder=5)
    ax.annotate("arm base O", (0, 0), xytext=(6, -14), textcoords="offset points", fontsize=8)
    # The heading as a small compass in the lower left, clear of the targets.
    ax.annotate("", xy=(-0.9 * extent, -0.1 * extent), xytext=(-0.9 * extent, -0.3 * extent),
                arrowprops=dict(arrowstyle="->", color="k", linewidth=1.2))
    ax.text(-0.88 * extent, -0.12 * extent, "+Y: rover heading", fontsize=8, va="top")
    colours = sv_colors()
    min_diameter = MIN_DIAMETER_FRACTION * 2 * extent
    labels = []
    for target in sorted(targets, key=lambda t: -t["size_cm2"]):  # big ones first, small ones drawn on top
        x, y = 100.0 * target["centroid_arm_m"][0], 100.0 * target["centroid_arm_m"][1]
        radius = max(equal_area_diameter_cm(target["size_cm2"]), min_diameter) / 2
        ax.add_patch(Circle((x, y), radius, facecolor=colours[sv_bin(target["sv"])], edgecolor="k",
                            linewidth=0.8, zorder=6, gid=f"target-{target['id']}"))
        if target["touchable"]:
            ax.add_patch(Circle((x, y), radius * 1.45 + 0.004 * extent, fill=False, edgecolor=TOUCHABLE_RING,
                                linewidth=2.2, zorder=6, gid=f"touchable-{target['id']}"))
        if not solid(target):   # p_touchable between 0.1 and 0.9: a knife-edge decision
            ax.add_patch(Circle((x, y), radius * 1.8 + 0.008 * extent, fill=False, edgecolor=UNCERTAIN_RING,
                                linestyle="--", linewidth=1.4, zorder=6, gid=f"uncertain-{target['id']}"))
        text = f"#{target['rank']}  {interval_label(target)}"
        leading = target["rank"] <= LEADING_RANKS  # crowded scenes: the leaders' labels stand out
        label = ax.text(x + radius * 1.5 + 0.01 * extent, y + radius * 0.3, text, fontsize=8 if leading else 6,
                        zorder=8 if leading else 7, gid=f"label-{target['id']}", color="k" if leading else "0.25",
                        fontweight="bold" if target["touchable"] else "normal",
                        bbox=dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor="none", alpha=0.7)
                        if leading else None)
        labels.append((target["rank"], x, y, radius + 0.01 * extent, label))

    for rock in results.get("left_only") or []:
        # Where the rock stands is known only roughly (the ground under its lowest pixel) and its size not at
        # all: a dashed outline as wide as it is across the view, no fill, no rank.
        if rock.get("foot_arm_m") is None or rock.get("width_cm") is None:
            continue
        x, y = 100.0 * rock["foot_arm_m"][0], 100.0 * rock["foot_arm_m"][1]
        radius = max(rock["width_cm"], min_diameter) / 2
        ax.add_patch(Circle((x, y), radius, fill=False, edgecolor="0.35", linestyle=":", linewidth=1.2, zorder=6,
                            gid=f"left-only-{rock['id']}"))
        ax.text(x + radius * 1.3 + 0.01 * extent, y, f"{rock['id']} (left camera only)", fontsize=6, color="0.3",
                zorder=7, gid=f"label-{rock['id']}")
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-0.35 * extent, extent)
    ax.set_aspect("equal")
    ax.set_xlabel("X (cm, right)")
    ax.set_ylabel("Y (cm, rover heading)")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    touchable = sum(bool(t["touchable"]) for t in targets)
    title = f"{results.get('dataset', '')}: {len(targets)} targets, {touchable} touchable (TIndex > {threshold:g}%)"
    if results.get("left_only"):
        title += f"; {len(results['left_only'])} left camera only (unranked)"
    if not results.get("scored", True):
        title = f"{results.get('dataset', '')}: not scored"
        ax.text(0, 0.5 * extent, results.get("reason") or "", ha="center", va="center", wrap=True, fontsize=10)
    ax.set_title(title, fontsize=11)

    sv_handles = [Patch(facecolor=c, edgecolor="k", label=f"SV {label}") for c, label in zip(colours, SV_LABELS)]
    marks = [Line2D([], [], marker="o", linestyle="", markerfacecolor="none", markeredgecolor=TOUCHABLE_RING,
                    markeredgewidth=2.2, markersize=12, label=f"touchable (> {threshold:g}%)"),
             Patch(facecolor="none", edgecolor=UNCERTAIN_RING, linestyle="--", linewidth=1.4,
                   label="not solid (0.1 < p_touchable < 0.9)"),
             Line2D([], [], color="0.2", linestyle="--", label=f"reach {reach_cm:g} cm" if reach_cm else "reach"),
             Line2D([], [], color="tab:blue", linestyle="-.", label="rigid workspace (MSL)")]
    marks += draw_placement_marks(ax, results)   # contact points and feasible placements (reports/placement.py)
    legends = dict(fontsize=8, title_fontsize=8, frameon=False)
    if own_figure:  # figure legends in the margin right of the axes
        fig.legend(handles=sv_handles + marks, loc="upper right", bbox_to_anchor=(0.995, 0.995),
                   title="science value (Table 2)", **legends)
        fig.legend(handles=sector_handles, loc="lower right", bbox_to_anchor=(0.995, 0.005),
                   title="orientation (Fig. 7)", **legends)
    else:
        first = ax.legend(handles=sv_handles + marks, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                          title="science value (Table 2)", **legends)
        ax.add_artist(first)
        ax.legend(handles=sector_handles, loc="lower left", bbox_to_anchor=(1.01, 0.0), title="orientation (Fig. 7)",
                  **legends)
    ax.text(0.0, -0.3 * extent, "circle diameter: equal-area diameter of the rock, true scale", fontsize=7,
            ha="center", color="0.3")
    _separate_labels(fig, ax, labels, extent, laid_out=own_figure)
    return fig


def _separate_labels(fig, ax, labels, extent: float, laid_out: bool = True) -> None:
    """Move a label that would cover a better-ranked one to the first free place around its circle (right,
    left, below, above, then further out), so that neighbouring rocks (a small one leaning on a big one) keep
    both labels readable. Needs the final layout: `laid_out` (the map's own fixed layout) needs only the axes'
    aspect applied; else the figure is laid out once here (without rendering). Only when two labels start near
    enough to meet: a label is about 0.16 x `extent` wide and 0.04 high."""
    anchors = np.array([label.get_position() for *_, label in labels], dtype=float).reshape(-1, 2)
    apart = np.abs(anchors[:, None, :] - anchors[None, :, :])
    near = (apart[..., 0] < 0.25 * extent) & (apart[..., 1] < 0.06 * extent)
    if not near[~np.eye(len(anchors), dtype=bool)].any():
        return
    from matplotlib.transforms import Bbox

    if laid_out:
        ax.apply_aspect()
    else:
        fig.draw_without_rendering()
    to_data = ax.transData.inverted()
    placed = []
    for _, x, y, clearance, label in sorted(labels, key=lambda item: item[0]):
        box = label.get_window_extent()
        if any(box.overlaps(other) for other in placed):
            width, height = box.width, box.height
            cx, cy = ax.transData.transform((x, y))
            gap = ax.transData.transform((x + clearance, y))[0] - cx
            for step in (1.0, 2.0, 3.0):
                spots = [(cx + gap * step, cy - height / 2), (cx - gap * step - width, cy - height / 2),
                         (cx - width / 2, cy - gap * step - height), (cx - width / 2, cy + gap * step)]
                free = [spot for spot in spots
                        if not any(Bbox.from_bounds(*spot, width, height).overlaps(other) for other in placed)]
                if free:
                    # a text's position is its anchor (left, baseline): shift it by what moves its box there
                    dx, dy = free[0][0] - box.x0, free[0][1] - box.y0
                    anchor = ax.transData.transform(label.get_position())
                    label.set_position(to_data.transform((anchor[0] + dx, anchor[1] + dy)))
                    box = label.get_window_extent()
                    break
        placed.append(box)


def save_ranked_map(results: Mapping, destination, dpi: int = 110):
    """Draw and write the map as PNG atomically; return the figure, for report.pdf to reuse rather than draw
    the map a second time (docs/notes/end-to-end.md)."""
    from reports.atomic import atomic_path

    fig = draw_ranked_map(results)
    with atomic_path(destination) as temporary:
        # zlib level 1: a third of the time of the default 6 for a file about 1.3 x larger
        fig.savefig(temporary, dpi=dpi, metadata={"Software": None}, pil_kwargs={"compress_level": 1})
    return fig


def _cylinder_centre_m(cylinder) -> tuple[float, float]:
    """fuzzy.WorkspaceCylinder's centre on the ground plane: (centre_right_m (+X), centre_ahead_m (+Y))."""
    return float(cylinder.centre_right_m), float(cylinder.centre_ahead_m)


def _cylinder_radius_m(cylinder) -> float:
    return float(cylinder.diameter_m) / 2
