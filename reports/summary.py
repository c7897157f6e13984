"""The batch summary: summary.csv (every target of every dataset) and summary.pdf.

summary.pdf pages: (1) every dataset, its status and counts, failures named with their error; (2) the first page
of the sizing study (reports/study, `touchability study`): three sentences of findings over each method's
sizes against the truth, or against each other where no dataset has truth; (3) the paper's Tables 1/3 and 4
scored by our fuzzy system beside the published TIndex; (4) the real scenes (every dataset that is not
rendered) with their disparity and ranked map; (5) the failures.

The last step of the flow (images -> reconstruction -> segmentation -> measurement -> TIndex -> reports) for a batch
of datasets (`reports/batch.py`); see docs/notes/end-to-end.md.
"""
from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from reports.atomic import atomic_path, write_text
from reports.uncertainty import CSV_COLUMNS as UNCERTAINTY_CSV_COLUMNS
from reports.uncertainty import csv_fields as uncertainty_csv_fields

CSV_COLUMNS = (
    "dataset", "status", "error", "approximate", "id", "rank", "tindex", "touchable", "in_rigid_workspace", "reason",
    "size_cm2", "size_method", "size_five_point_cm2", "size_cloud_cm2", "length_cm", "width_cm", "height_cm",
    "distance_cm", "orientation_deg", "distance_five_point_cm", "orientation_five_point_deg", "sv",
    "x_m", "y_m", "z_m", "u", "v", "pixel_count", "touches_border",
    "truth_id", "truth_area_cm2", "truth_length_cm", "truth_width_cm", "truth_height_cm", "truth_distance_cm",
    "truth_orientation_deg",
) + UNCERTAINTY_CSV_COLUMNS
PAPER_TABLES = {"table1.csv": ("Table 1 / Table 3 (simulation)", 230.0), "table4.csv": ("Table 4 (Schunk arm)", 100.0)}
_ROOT = Path(__file__).resolve().parents[1]


def load_results(out_root: Path, outcomes: Sequence) -> list[tuple[object, dict | None]]:
    """(outcome, results.json dict or None) for each outcome: None for a failed dataset."""
    loaded = []
    for outcome in outcomes:
        results = None
        if outcome.status != "failed":
            results = json.loads((Path(out_root) / outcome.name / "results.json").read_text())
        loaded.append((outcome, results))
    return loaded


def target_rows(loaded) -> list[dict]:
    """One flat row per target of every dataset (and one row per failed dataset, naming its error)."""
    rows = []
    for outcome, results in loaded:
        if results is None:
            rows.append({"dataset": outcome.name, "status": "failed", "error": outcome.error})
            continue
        for target in results["targets"]:
            truth = target.get("truth") or {}
            x, y, z = target["centroid_arm_m"]
            u, v = target["pixel"]
            row = {"dataset": results["dataset"], "status": outcome.status, "error": None,
                   "approximate": results["approximate"], "x_m": x, "y_m": y, "z_m": z, "u": u, "v": v,
                   **{k: target.get(k) for k in CSV_COLUMNS if k in target},
                   **{f"truth_{k}": truth.get(k) for k in ("id", "area_cm2", "length_cm", "width_cm", "height_cm",
                                                            "distance_cm", "orientation_deg")},
                   **uncertainty_csv_fields(target)}
            rows.append(row)
    return rows


def write_csv(destination: Path, rows: list[dict]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in CSV_COLUMNS})
    write_text(destination, buffer.getvalue())


def score_paper_tables(paper_dir: Path | None = None, threshold: float = 80.0) -> list[dict]:
    """The paper's tables scored by our system: [{"title", "reach_cm", "rows": [{id, ..., paper_tindex, tindex,
    paper_rank, rank}]}]."""
    from reports.run import score_targets

    paper_dir = paper_dir or _ROOT / "datasets" / "paper"
    tables = []
    for name, (title, reach_cm) in PAPER_TABLES.items():
        path = paper_dir / name
        if not path.is_file():
            continue
        with open(path, newline="") as handle:
            rows = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]
        for row in rows:
            row["id"] = int(row["id"])
        scores = score_targets(rows, reach_cm=reach_cm, threshold=threshold)
        order = sorted(rows, key=lambda r: -r["paper_tindex"])
        for row, (tindex, rank, touchable, _) in zip(rows, scores):
            row.update(tindex=tindex, rank=rank, touchable=touchable, paper_rank=order.index(row) + 1,
                       paper_touchable=row["paper_tindex"] > threshold)
        tables.append({"title": title, "reach_cm": reach_cm, "rows": rows})
    return tables


def write_summary(out_root: str | Path, outcomes: Sequence, *, paper_dir: Path | None = None) -> None:
    """Write out_root/summary.csv and out_root/summary.pdf for the outcomes of a batch."""
    from matplotlib.backends.backend_pdf import PdfPages

    out_root = Path(out_root)
    loaded = load_results(out_root, outcomes)
    rows = target_rows(loaded)
    write_csv(out_root / "summary.csv", rows)
    with atomic_path(out_root / "summary.pdf") as temporary:
        with PdfPages(temporary, metadata={"CreationDate": None, "Title": "touchability batch summary"}) as pdf:
            for draw in (lambda: _overview_page(loaded), lambda: _study_page(out_root, outcomes),
                         lambda: _paper_page(paper_dir)):
                pdf.savefig(draw())
            for outcome, results in loaded:
                if results is not None and "/rendered/" not in Path(outcome.path).as_posix() + "/":
                    pdf.savefig(_scene_page(out_root / outcome.name, results, outcome.path))
            pdf.savefig(_failures_page(loaded))


def _text_page(title: str, lines: list[str]):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 8.5))
    fig.suptitle(title, fontsize=13)
    fig.text(0.04, 0.92, "\n".join(lines) or "(none)", va="top", family="monospace", fontsize=8)
    return fig


def _overview_page(loaded):
    lines = [f"{'dataset':<40} {'status':<8} {'rocks':>5} {'targets':>7} {'touchable':>9}  approx  seconds"]
    for outcome, results in loaded:
        if results is None:
            lines.append(f"{outcome.name:<40} {'FAILED':<8} {outcome.error}")
            continue
        targets = results["targets"]
        lines.append(f"{results['dataset']:<40} {outcome.status:<8} {len(results['segments']):>5} "
                     f"{len(targets) if results['scored'] else '-':>7} "
                     f"{sum(t['touchable'] for t in targets) if results['scored'] else '-':>9}  "
                     f"{'yes' if results['approximate'] else 'no':<6}  {outcome.seconds:7.1f}")
    failed = sum(r is None for _, r in loaded)
    title = f"touchability batch: {len(loaded)} datasets, {failed} failed"
    return _text_page(title, lines)


def _study_page(out_root: Path, outcomes):
    """The sizing study's first page (reports/study: three sentences of findings over the estimate-vs-truth
    figure) for the datasets of this batch: `touchability study` on the same outputs gives the whole study."""
    from reports.study import draw_findings, study_from_outcomes

    study, rows = study_from_outcomes(out_root, outcomes)
    return draw_findings(study, rows)


def _paper_page(paper_dir):
    from matplotlib.figure import Figure

    tables = score_paper_tables(paper_dir)
    fig = Figure(figsize=(11, 8.5))
    fig.suptitle("The paper's tables scored by our fuzzy system, beside the published TIndex", fontsize=13)
    for index, table in enumerate(tables):
        ax = fig.add_subplot(len(tables), 1, index + 1)
        ax.set_axis_off()
        same_order = [r["rank"] for r in table["rows"]] == [r["paper_rank"] for r in table["rows"]]
        agree = sum(r["touchable"] == r["paper_touchable"] for r in table["rows"])
        ax.set_title(f"{table['title']}, reach {table['reach_cm']:g} cm: rank order "
                     f"{'matches' if same_order else 'differs from'} the paper's; touchable agrees on {agree} of "
                     f"{len(table['rows'])}", fontsize=10)
        cells = [[r["id"], f"{r['size_cm2']:g}", f"{r['orientation_deg']:g}", f"{r['distance_cm']:g}", f"{r['sv']:g}",
                  f"{r['paper_tindex']:g}", f"{r['tindex']:.1f}", r["paper_rank"], r["rank"],
                  "yes" if r["paper_touchable"] else "no", "yes" if r["touchable"] else "no"] for r in table["rows"]]
        tab = ax.table(cellText=cells, loc="upper center", cellLoc="center",
                       colLabels=["rock", "size\ncm\u00b2", "orientation\n\u00b0", "distance\ncm", "SV",
                                  "paper\nTIndex %", "our\nTIndex %", "paper\nrank", "our\nrank", "paper\ntouchable",
                                  "our\ntouchable"])
        tab.auto_set_font_size(False)
        tab.set_fontsize(8)
        for (row, _), cell in tab.get_celld().items():
            if row == 0:
                cell.set_height(cell.get_height() * 2)
    return fig


def _scene_page(out_dir: Path, results: dict, dataset_path: str | None = None):
    """A real scene: its left image, the disparity we computed, the ranked map and the stages' notes."""
    import textwrap

    import matplotlib.image
    from matplotlib.figure import Figure

    from datasets import load, read_image, read_pfm

    fig = Figure(figsize=(11, 8.5), layout="constrained")
    fig.suptitle(f"{results['dataset']}: {len(results['segments'])} rocks segmented, "
                 f"{len(results['targets']) if results['scored'] else 'none'} scored"
                 + (" (approximate geometry)" if results["approximate"] else ""), fontsize=12)
    (image_ax, disparity_ax), (map_ax, notes_ax) = fig.subplots(2, 2)
    image_ax.set_axis_off()
    try:
        dataset = load(dataset_path) if dataset_path else None
        left = dataset.left if dataset is not None and dataset.kind == "stereo" else (
            dataset.reference_image if dataset is not None else None)
        if left is not None:
            image_ax.imshow(read_image(left))
            image_ax.set_title(f"left image ({Path(left).name})", fontsize=9)
    except Exception as error:  # the summary still shows the rest of the scene
        image_ax.set_title(f"left image unavailable: {error}", fontsize=8)
    disparity = read_pfm(out_dir / "disparity.pfm")
    image = disparity_ax.imshow(disparity, cmap="magma")
    fig.colorbar(image, ax=disparity_ax, shrink=0.8, label="disparity (px)")
    disparity_ax.set_title(f"our disparity ({np.isfinite(disparity).mean() * 100:.0f}% of pixels)", fontsize=9)
    disparity_ax.set_axis_off()
    map_ax.imshow(matplotlib.image.imread(out_dir / "ranked_map.png"))
    map_ax.set_axis_off()
    notes = ([f"not scored: {results['reason']}"] if not results["scored"] else []) + list(results["notes"])
    notes_ax.set_axis_off()
    notes_ax.text(0, 1, "\n".join(textwrap.fill(f"- {n}", 70) for n in notes[:14]), va="top", fontsize=7)
    return fig


def _failures_page(loaded):
    lines = []
    for outcome, results in loaded:
        if results is None:
            lines += [f"{outcome.name}  ({outcome.path})", f"    {outcome.error}", ""]
    return _text_page(f"Failed datasets: {sum(r is None for _, r in loaded)}", lines)
