"""report.pdf of one dataset: what a scientist looks at before sending the arm.

Pages: (1) the left image with each rock's outline, its five stereo-matched points P1..P4 and centroid C0 (the
paper's Figure 2) and its rank; (2) the ranked map (reports/ranked_map.py, the paper's Figure 12); (3) the
table of targets, like the paper's Tables 3 and 4; (3b) with an [arm], the placement page (contact patches on
the image, the arm's pose in side views: reports/placement.py); (4) the membership functions of the fuzzy system in use (one page per variable, distance scaled to the
dataset's reach); (5) settings, notes and versions.

The last step of the flow (images -> reconstruction -> segmentation -> measurement -> TIndex -> reports) for one
dataset; see docs/notes/end-to-end.md.
"""
from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence

import numpy as np

TABLE_COLUMNS = (
    ("rank", "rank", "{}"), ("id", "rock", "{}"), ("size_five_point_cm2", "size 5-pt\n(cm\u00b2)", "{:.1f}"),
    ("size_cloud_cm2", "size cloud\n(cm\u00b2)", "{:.1f}"), ("orientation_deg", "orientation\n(\u00b0)", "{:.1f}"),
    ("distance_cm", "distance\n(cm)", "{:.1f}"), ("sv", "SV", "{:g}"), ("tindex", "TIndex\n(%)", "{:.1f}"),
    ("touchable", "touchable", "{}"), ("in_rigid_workspace", "in rigid\nworkspace", "{}"),
)
# The uncertainty columns (reports/uncertainty.py): the TIndex's central 90 %, p_touchable and p_rank1.
UNCERTAINTY_TABLE_COLUMNS = (
    ("tindex_interval", "TIndex 90 %\n(%)", "{:.0f}-{:.0f}"), ("p_touchable", "p\ntouchable", "{:.2f}"),
    ("p_rank1", "p\nrank 1", "{:.2f}"),
)
TABLE_COLUMNS = TABLE_COLUMNS + UNCERTAINTY_TABLE_COLUMNS
ROWS_PER_PAGE = 28
NOTE_LINES_PER_PAGE = 70


def draw_left_image(ax, image: np.ndarray, overlays: Sequence[Mapping]) -> None:
    """The reference image with each rock's outline, five points (P1..P4 dots, C0 a cross) and rank label.

    Each overlay: {"id", "mask" (H, W bool), "five_points" ((5, 2) [P1, P2, P3, P4, C0] or None), "rank" or None,
    optionally "label" (the text shown; default #rank, or r<id> for a rock that was not ranked)}.
    Artists carry gids "outline-<id>", "five-points-<id>", "c0-<id>".
    """
    import contourpy
    from matplotlib.collections import LineCollection

    ax.imshow(image, cmap="gray" if image.ndim == 2 else None, interpolation="none")
    for overlay in overlays:
        mask = np.asarray(overlay["mask"], dtype=bool)
        rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
        if not len(rows):
            continue
        ranked = overlay.get("rank") is not None
        colour = "yellow" if ranked else "deepskyblue"
        # The outline is the 0.5 level of the mask over its box (1 px wider where the image allows), traced by
        # contourpy as matplotlib's contour does, drawn as one path collection: a contour set per rock kept
        # its grid and was slow (docs/notes/end-to-end.md).
        r0, r1 = max(rows[0] - 1, 0), min(rows[-1] + 2, mask.shape[0])
        c0, c1 = max(cols[0] - 1, 0), min(cols[-1] + 2, mask.shape[1])
        box = mask[r0:r1, c0:c1]
        lines = contourpy.contour_generator(np.arange(c0, c1), np.arange(r0, r1), box.astype(np.float64),
                                            name="serial", corner_mask=True,
                                            line_type=contourpy.LineType.Separate).lines(0.5)
        ax.add_collection(LineCollection(lines, colors=[colour], linewidths=1.0, gid=f"outline-{overlay['id']}"),
                          autolim=False)
        points = overlay.get("five_points")
        if points is not None:
            points = np.asarray(points, dtype=float)
            ax.plot(points[:4, 0], points[:4, 1], linestyle="", marker="o", markersize=3, color="red",
                    gid=f"five-points-{overlay['id']}")
            ax.plot(points[4, 0], points[4, 1], linestyle="", marker="x", markersize=6, color="red",
                    markeredgewidth=1.5, gid=f"c0-{overlay['id']}")
            anchor = points[4]
        else:
            rows, cols = np.nonzero(box)
            anchor = np.array([cols.mean() + c0, rows.mean() + r0])
        label = overlay.get("label") or (f"#{overlay['rank']}" if ranked else f"r{overlay['id']}")
        ax.annotate(label, anchor, xytext=(5, -5), textcoords="offset points", fontsize=7, color="black",
                    bbox=dict(boxstyle="round,pad=0.15", facecolor=colour, edgecolor="none", alpha=0.85))
    ax.set_axis_off()


def table_rows(results: Mapping) -> list[list[str]]:
    """The table's cells, one row per target in rank order ("-" where a value could not be measured)."""
    rows = []
    for target in sorted(results.get("targets", []), key=lambda t: t["rank"]):
        row = []
        for key, _, fmt in TABLE_COLUMNS:
            value = target.get(key)
            if isinstance(value, bool):
                row.append("yes" if value else "no")
            elif value is None:
                row.append("-")
            elif isinstance(value, (list, tuple)):   # an interval [low, high]
                row.append(fmt.format(*value))
            else:
                row.append(fmt.format(value))
        rows.append(row)
    return rows


def draw_table(fig, results: Mapping, rows: list[list[str]], title: str) -> None:
    """The table page: a ruled table, each row one monospace text (a text per cell made 160 texts to lay out),
    touchable rows shaded green. Each target's line has gid "table-row-<n>" (n = 1, 2... in `rows` order); the
    header's lines "table-row-0"; the rules are one line collection, gid "table-rules"."""
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_axis_off()
    ax.text(0.5, 0.96, title, ha="center", va="top", fontsize=11, transform=ax.transAxes)
    if not rows:
        ax.text(0.5, 0.6, results.get("reason") or "no rocks were found", ha="center", va="center", wrap=True,
                transform=ax.transAxes)
        return
    gap = 3  # characters between two columns; the rule runs down the middle of the gap
    headers = [label.split("\n") for _, label, _ in TABLE_COLUMNS]
    depth = max(len(header) for header in headers)
    widths = [max([len(part) for part in header] + [len(row[i]) for row in rows]) for i, header in enumerate(headers)]
    lines = [(" " * gap).join((header[k] if k < len(header) else "").center(width)
                              for header, width in zip(headers, widths)) for k in range(depth)]
    lines += [(" " * gap).join(cell.center(width) for cell, width in zip(row, widths)) for row in rows]
    touchable = TABLE_COLUMNS.index(("touchable", "touchable", "{}"))
    step = 14.0 / (72.0 * fig.get_figheight())  # 14 pt a line, in figure fractions
    char = 0.602 * 8.0 / (72.0 * fig.get_figwidth())  # DejaVu Sans Mono's advance (0.602 em) at 8 pt
    left, right = 0.5 - (len(lines[0]) + 2) * char / 2, 0.5 + (len(lines[0]) + 2) * char / 2
    top, header_bottom = 0.88 + 0.5 * step, 0.88 - (depth - 0.5) * step
    bottom = 0.88 - (len(lines) - 0.5) * step
    for number, line in enumerate(lines):
        y = 0.88 - number * step
        target = number - depth + 1
        shade = "0.9" if number < depth else "#d8f5d0" if rows[target - 1][touchable] == "yes" else None
        if shade and number >= depth or number == 0:
            height = step if number >= depth else depth * step
            ax.add_patch(Rectangle((left, y + 0.5 * step - height), right - left, height, facecolor=shade,
                                   edgecolor="none", transform=ax.transAxes))
        ax.text(0.5, y, line, ha="center", va="center", family="monospace", fontsize=8, transform=ax.transAxes,
                gid=f"table-row-{max(target, 0)}")
    offsets = np.cumsum([w + gap for w in widths[:-1]]) - gap / 2 + 1  # a rule's place, in characters from left
    rules = [[(left + x * char, top), (left + x * char, bottom)] for x in offsets]
    rules += [[(left, y), (right, y)] for y in (top, header_bottom, bottom)]
    rules += [[(left, 0.88 - (n - 0.5) * step), (right, 0.88 - (n - 0.5) * step)] for n in range(depth + 1, len(lines))]
    rules += [[(left, top), (left, bottom)], [(right, top), (right, bottom)]]
    ax.add_collection(LineCollection(rules, colors="0.35", linewidths=0.6, transform=ax.transAxes, gid="table-rules"))


MEMBERSHIP_VARIABLES = ("size", "distance", "orientation", "sv", "tindex")


def membership_figures(results: Mapping, rules: str | None = None) -> list:
    """The membership functions of the fuzzy system in use (the shipped one, or the `rules` file; distance scaled
    to this dataset's reach), as one page: each variable drawn by reports/figures_fuzzy.py's plotting function."""
    from matplotlib.figure import Figure

    reach_cm = 100.0 * (results.get("arm_reach_m") or 2.3)
    fig = Figure(figsize=(11, 8.5))
    fig.suptitle(f"Membership functions of the fuzzy system (distance for a reach of {reach_cm:g} cm)", fontsize=12)
    # a fixed grid, not the constrained layout: the panels are pictures with no labels of their own
    axes = fig.subplots(3, 2, gridspec_kw=dict(left=0.02, right=0.98, bottom=0.02, top=0.93, wspace=0.04,
                                               hspace=0.06)).ravel()
    for ax, (variable, pixels) in zip(axes, _membership_pixels(reach_cm, rules)):
        ax.imshow(pixels, interpolation="none")  # vector output embeds it as is: no resampling per report
        ax.set_axis_off()
        ax.set_gid(f"membership-{variable}")
    for ax in axes[len(MEMBERSHIP_VARIABLES):]:
        ax.set_axis_off()
    return [fig]


@functools.lru_cache(maxsize=8)
def _membership_pixels(reach_cm: float, rules: str | None = None) -> tuple:
    """Each variable's plot rendered once per process, reach and rule file (vector pages cost a second each)."""
    import matplotlib.pyplot as plt
    from PIL import Image

    from fuzzy import TouchabilitySystem
    from reports.figures_fuzzy import membership_figure

    system = TouchabilitySystem.default() if rules is None else TouchabilitySystem.load(rules)
    rendered = []
    for variable in MEMBERSHIP_VARIABLES:
        figure = membership_figure(system, variable, reach_cm=reach_cm)
        figure.set_dpi(110)
        figure.canvas.draw()
        # RGB, not RGBA: an opaque picture is one image in the PDF instead of an image and its alpha mask; at
        # most 256 colours, so the PDF stores it indexed: one byte a pixel to compress, not three.
        rgb = Image.fromarray(np.asarray(figure.canvas.buffer_rgba())[..., :3].copy())
        rgb = rgb.quantize(256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).convert("RGB")
        rendered.append((variable, np.asarray(rgb)))
        plt.close(figure)
    return tuple(rendered)


def write_report(destination, results: Mapping, image: np.ndarray | None, overlays: Sequence[Mapping],
                 membership=membership_figures, ranked_map=None, extra_pages: Sequence = ()) -> None:
    """Write report.pdf atomically. `membership(results)` returns the membership-function figures (a list);
    `ranked_map`: the map's figure already drawn for ranked_map.png (`save_ranked_map`), else drawn here;
    `extra_pages`: figures put after the table (the placement page, reports/placement.py)."""
    from matplotlib.backends.backend_pdf import PdfPages
    from matplotlib.figure import Figure  # not pyplot: no global state, safe in threads (Dask workers)

    from reports.atomic import atomic_path
    from reports.ranked_map import draw_ranked_map

    name = results.get("dataset", "")
    with atomic_path(destination) as temporary:
        # No creation date in the metadata: the same run gives the same bytes.
        with PdfPages(temporary, metadata={"CreationDate": None, "Title": f"touchability: {name}"}) as pdf:
            if image is not None:
                height, width = image.shape[:2]
                # The picture fills the page's width under a 0.45 in band for the title: a fixed layout, where the
                # constrained one measured every outline and label first.
                fig = Figure(figsize=(11, 11 * height / width + 0.5))
                ax = fig.add_axes((0.005, 0.0, 0.99, 1.0 - 0.45 / fig.get_figheight()))
                draw_left_image(ax, image, overlays)
                ax.set_title(f"{name}: rocks, their five points (P1-P4 dots, C0 cross) and rank", fontsize=11)
                _save(pdf, fig)
            _save(pdf, ranked_map if ranked_map is not None else draw_ranked_map(results))
            rows = table_rows(results)
            pages = [rows[i:i + ROWS_PER_PAGE] for i in range(0, len(rows), ROWS_PER_PAGE)] or [[]]
            for number, page in enumerate(pages, 1):
                fig = Figure(figsize=(11, 8.5))
                suffix = f" ({number}/{len(pages)})" if len(pages) > 1 else ""
                settings = results.get("settings", {})
                draw_table(fig, results, page, f"{name}: targets, sized by {settings.get('sizing', '?')}, "
                                               f"touchable above {settings.get('threshold', 80):g}%{suffix}")
                _save(pdf, fig)
            for page in extra_pages:
                _save(pdf, page)
            figures = list(membership(results)) if membership is not None else []
            for figure in figures:
                _save(pdf, figure)
            import textwrap

            lines = [part for line in _notes_text(results).splitlines()
                     for part in textwrap.wrap(line, 160, subsequent_indent="      ") or [""]]
            if not figures:
                lines.append("(the membership-function page is missing: no plotting function in this build)")
            pages = [lines[i:i + NOTE_LINES_PER_PAGE] for i in range(0, len(lines), NOTE_LINES_PER_PAGE)]
            for page in pages:
                fig = Figure(figsize=(11, 8.5))
                fig.text(0.04, 0.96, "\n".join(page), va="top", family="monospace", fontsize=7.5)
                _save(pdf, fig)


def _notes_text(results: Mapping) -> str:
    lines = [f"dataset: {results.get('dataset')}", f"scored: {results.get('scored')}"]
    if results.get("reason"):
        lines.append(f"why not scored: {results['reason']}")
    lines.append(f"approximate geometry: {results.get('approximate')}")
    lines.append(f"arm reach: {results.get('arm_reach_m')} m")
    lines.append(f"settings: {dict(results.get('settings', {}))}")
    lines.append(f"rocks segmented: {len(results.get('segments', []))}, scored: {len(results.get('targets', []))}")
    lines.append("notes:")
    lines += [f"  - {note}" for note in results.get("notes", [])] or ["  (none)"]
    for target in sorted(results.get("targets", []), key=lambda t: t["rank"]):
        notes = list(target.get("notes", []))
        if target.get("reason") and not any(n.startswith(target["reason"]) for n in notes):
            notes.append(target["reason"])
        for note in notes:
            lines.append(f"  - rank {target['rank']} (rock {target['id']}): {note}")
    lines.insert(6, "versions: " + ", ".join(f"{k} {v}" for k, v in results.get("versions", {}).items()))
    return "\n".join(lines)


def _save(pdf, fig) -> None:
    pdf.savefig(fig)
    if fig.canvas.manager is not None:  # a pyplot figure (the membership plot may be one): release it
        import matplotlib.pyplot as plt

        plt.close(fig)
