"""One dataset, end to end: load -> reconstruct -> segment -> measure targets -> score -> write DIR/<name>/.

Outputs in DIR/<name>/ (formats: reports/results.py and README.md):
  results.json     every target, scored (byte-identical for the same inputs, settings and code)
  disparity.pfm    the disparity map of the reference image (NaN where there is no estimate), with the rows
                   under each rock's top silhouette matched again (pipeline.segmentation.silhouette)
  cloud.ply        the coloured point cloud (arm frame; camera frame without [arm])
  rocks/<id>.ply   each rock's own points
  ranked_map.png   the ranked map (reports/ranked_map.py)
  report.pdf       the left image with outlines and five points, the map, the table, the membership functions
  timings.json     seconds per stage, and per rock by sizing method (kept out of results.json so that
                   stays deterministic)
  fingerprint.json inputs + settings + code: when it matches, the dataset is skipped (written last, so a killed
                   run is redone)
Every file is written atomically (reports/atomic.py).
"""
from __future__ import annotations

import functools
import hashlib
import json
import re
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from datasets.model import MAX_MEGAPIXELS
from reports.atomic import atomic_path, dumps_json, output_folder, write_json, write_text
from reports.results import SCHEMA, SIZINGS, clean_number, validate
from reports.science_values import file_record as rules_record

OUTPUTS = ("results.json", "disparity.pfm", "cloud.ply", "ranked_map.png", "report.pdf")
FINGERPRINT_FILE = "fingerprint.json"
# The settings that change results (force and workers only change how the work is done).
RESULT_SETTINGS = ("threshold", "default_sv", "sizing")
DEFAULT_SETTINGS = {"threshold": 80.0, "default_sv": 0.0, "sizing": "cloud", "force": False,
                    "max_megapixels": MAX_MEGAPIXELS, "rules": None, "sv_rules": None, "sv_table": None}
FILE_SETTINGS = ("rules", "sv_rules", "sv_table")   # files given by path: their bytes go into the fingerprint
_ROOT = Path(__file__).resolve().parents[1]


def run_dataset(path: str, out_root: str, settings: dict, progress: Callable[[str], None] | None = None) -> dict:
    """The batch job (reports/batch.py): run one dataset folder and write its outputs; return a summary dict."""
    import datasets
    # Imported before the clock starts, so timings.json shows the stages' own work.
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.backends.backend_pdf  # noqa: F401
    import matplotlib.figure  # noqa: F401
    import open3d  # noqa: F401

    import pipeline.reconstruction  # noqa: F401
    import pipeline.segmentation  # noqa: F401

    settings = {**DEFAULT_SETTINGS, **settings}
    if settings["sizing"] not in SIZINGS:
        from pipeline.errors import PipelineError

        raise PipelineError(f"sizing must be one of {', '.join(SIZINGS)}, got {settings['sizing']!r}")
    stage = _Stages(progress)
    stage("load")
    dataset = datasets.load(path, max_megapixels=float(settings["max_megapixels"]))
    try:
        return _run_loaded(dataset, output_folder(out_root, dataset.name, dataset.toml_path), settings, stage)
    except Exception as error:
        error.dataset_name = dataset.name  # lets the batch file the error under the dataset's own name
        raise


def fingerprint(dataset, settings: dict) -> str:
    """sha256 of the dataset's inputs (and truth), the settings that change results and the project's code."""
    truth = hashlib.sha256()
    for path in (dataset.truth_file, dataset.labels):  # the truth matched into results.json
        if path is not None and Path(path).is_file():
            truth.update(Path(path).read_bytes())
    key = {"inputs": dataset.fingerprint(), "truth": truth.hexdigest(),
           "settings": {k: settings[k] for k in RESULT_SETTINGS}, "code": code_fingerprint()}
    for name in FILE_SETTINGS:   # --rules etc.: the file's bytes (absent otherwise, so earlier keys still match)
        if settings.get(name):
            key[name] = rules_record(settings[name])["sha256"]
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


@functools.lru_cache(maxsize=4)
def scoring_system(rules: str | None = None, sha256: str | None = None):
    """The fuzzy system that scores: the shipped one, or the --rules file (cached per path and content)."""
    from fuzzy import TouchabilitySystem

    return TouchabilitySystem.default() if rules is None else TouchabilitySystem.load(rules)


@functools.cache
def code_fingerprint() -> str:
    """sha256 over the source of every stage: a code change reruns datasets whose inputs did not change."""
    digest = hashlib.sha256()
    files = [p for package in ("datasets", "pipeline", "fuzzy") for p in sorted((_ROOT / package).rglob("*.py"))]
    files += sorted((_ROOT / "fuzzy").glob("*.toml"))
    files += sorted((_ROOT / "pipeline" / "measurement" / "arms").glob("*.toml"))   # the placement's arm models
    files += [_ROOT / "reports" / name
              for name in ("run.py", "results.py", "ranked_map.py", "report_pdf.py", "ply.py", "uncertainty.py",
                           "placement.py")]
    for path in files:
        if path.is_file():
            digest.update(path.relative_to(_ROOT).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def is_up_to_date(out_dir: Path, key: str) -> bool:
    try:
        stored = json.loads((out_dir / FINGERPRINT_FILE).read_text())
    except (OSError, ValueError):
        return False
    return stored.get("key") == key and all((out_dir / name).is_file() for name in OUTPUTS)


def _run_loaded(dataset, out_dir: Path, settings: dict, stage: "_Stages") -> dict:
    key = fingerprint(dataset, settings)
    if not settings.get("force") and is_up_to_date(out_dir, key):
        stage.done()
        return {"name": dataset.name, "status": "skipped", "out_dir": str(out_dir), **_counts(out_dir)}

    from pipeline.reconstruction import reconstruct
    from pipeline.segmentation import segment_rocks
    from pipeline.segmentation import refine_rock_tops

    from reports.science_values import apply_rock_table, resolve_science

    dataset, sv_rocks = resolve_science(dataset, settings.get("sv_rules"), settings.get("sv_table"))
    # Deterministic: the segmentation seeds Open3D's RANSAC and OpenCV's RNG (GrabCut) right before each use.
    stage("reconstruct")
    reconstruction = reconstruct(dataset)
    stage("segment")
    segmentation = segment_rocks(reconstruction)
    reconstruction, segmentation = refine_rock_tops(reconstruction, segmentation)
    stage("measure")
    targets = []
    if dataset.arm is not None:
        from pipeline.measurement import measure_targets

        targets = measure_targets(reconstruction, segmentation, default_sv=float(settings["default_sv"]))
        apply_rock_table(targets, sv_rocks)
    stage("score")
    results = build_results(dataset, reconstruction, segmentation, targets, settings)
    stage("uncertainty")
    from reports.uncertainty import add_uncertainty

    rules = settings.get("rules")
    add_uncertainty(results, dataset, reconstruction, targets, settings,
                    scoring_system(rules, rules_record(rules)["sha256"] if rules else None), segmentation)
    validate(results)
    stage("write")
    write_outputs(out_dir, results, reconstruction, segmentation, targets, stage, rules=settings.get("rules"))
    stage.done()
    write_json(out_dir / "timings.json", {"seconds": stage.seconds(), "rocks": rock_seconds(targets)})
    (out_dir / "error.txt").unlink(missing_ok=True)  # the error of an earlier failed run no longer holds
    write_json(out_dir / FINGERPRINT_FILE, {"key": key, "settings": {k: settings[k] for k in RESULT_SETTINGS}})
    return {"name": dataset.name, "status": "done", "out_dir": str(out_dir), **_counts(out_dir)}


def rock_seconds(targets) -> dict:
    """{rock id: {"five-point": s, "cloud": s}}: each rock's sizing time by method (timings.json; None = not run)."""
    return {str(_id(t)): {"five-point": clean_number(getattr(t, "seconds_five_point", None), 6),
                          "cloud": clean_number(getattr(t, "seconds_cloud", None), 6),
                          "placement": clean_number(getattr(t, "seconds_placement", None), 6)} for t in targets}


def build_results(dataset, reconstruction, segmentation, targets, settings: dict) -> dict:
    """The results.json dict (reports/results.py) of one dataset."""
    notes = list(dict.fromkeys([*reconstruction.notes, *segmentation.notes, *getattr(targets, "notes", [])]))
    results = {
        "schema": SCHEMA,
        "dataset": dataset.name,
        "arm_reach_m": clean_number(dataset.arm.reach_m) if dataset.arm is not None else None,
        "scored": dataset.arm is not None,
        "reason": None if dataset.arm is not None else (
            "the dataset has no [arm] section, so there is no arm frame: rocks were reconstructed and segmented "
            "but not measured or scored"),
        "approximate": bool(reconstruction.approximate),
        "notes": notes,
        "settings": {"threshold": float(settings["threshold"]), "default_sv": float(settings["default_sv"]),
                     "sizing": settings["sizing"],
                     **{name: rules_record(settings[name]) for name in FILE_SETTINGS if settings.get(name)}},
        "versions": versions(),
        "segments": [_segment_record(rock, reconstruction) for rock in segmentation.rocks],
        "targets": [],
        "left_only": [_left_only_record(rock, reconstruction, segmentation.frame)
                      for rock in segmentation.left_only],
    }
    if dataset.arm is None or not targets:
        return results
    from reports.placement import add_placement, arm_record

    results["arm_model"] = arm_record(dataset)
    truth = _truth_matcher(dataset, targets)
    pairs = [(_target_record(target, settings["sizing"]), target) for target in targets]
    from reports.science_values import keep_sv_source

    keep_sv_source([record for record, _ in pairs])
    unsizable = [record["id"] for record, _ in pairs if record["size_cm2"] is None]
    if unsizable:
        results["notes"].append(f"rocks {unsizable} could not be sized by either method and are not scored")
    scored = [(record, target) for record, target in pairs if record["size_cm2"] is not None]
    for record, target in scored:
        record["truth"] = truth(target)
    records = [record for record, _ in scored]
    if not records:
        return results
    scores = score_targets(records, reach_cm=100.0 * dataset.arm.reach_m, threshold=float(settings["threshold"]),
                           rules=settings.get("rules"))
    for (record, target), (tindex, rank, touchable, reason) in zip(scored, scores):
        record.update(tindex=clean_number(tindex, 3), rank=int(rank), touchable=bool(touchable), reason=reason)
        add_placement(record, target)
    results["targets"] = sorted(records, key=lambda r: r["rank"])
    if getattr(dataset, "pds", None) is not None:   # kind "pds": the rover's frame as well
        from reports.pds_results import add_rover_frame

        add_rover_frame(results, dataset.pds)
    return results


def score_targets(records: list[dict], reach_cm: float, threshold: float,
                  rules: str | None = None) -> list[tuple[float, int, bool, str | None]]:
    """(tindex %, rank, touchable, reason) per record, from the fuzzy system's `score` (rules: a --rules file)."""
    columns = {name: np.array([r[name] for r in records], dtype=float)
               for name in ("size_cm2", "distance_cm", "orientation_deg", "sv")}
    import warnings

    from fuzzy import FuzzyInputWarning

    system = scoring_system(rules, rules_record(rules)["sha256"] if rules else None)
    with warnings.catch_warnings(record=True) as caught:
        # The fuzzy system warns when it clips an input to its universe: that belongs in the target's notes,
        # not on the terminal over the progress bars.
        warnings.simplefilter("always", FuzzyInputWarning)
        result = system.score(
            columns["size_cm2"], columns["distance_cm"], columns["orientation_deg"], columns["sv"],
            reach_cm=reach_cm, threshold=threshold, ids=[r["id"] for r in records])
    for warning in caught:
        if not issubclass(warning.category, FuzzyInputWarning):
            warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)
            continue
        text = str(warning.message)
        for record in records:
            if re.search(rf"\btarget {re.escape(str(record['id']))}\b", text) and "notes" in record:
                record["notes"].append(text)
    return _unpack_scores(result, len(records))


def _unpack_scores(result, count: int) -> list[tuple[float, int, bool, str | None]]:
    """fuzzy.ScoreResult (columns in input order) -> one tuple per target; "" reasons become None."""
    reasons = list(result.reason) if result.reason is not None else [""] * count
    return [(float(result.tindex[i]), int(result.rank[i]), bool(result.touchable[i]), reasons[i] or None)
            for i in range(count)]


def versions() -> dict:
    """Versions of the libraries that decide the numbers (no timestamps, no host names)."""
    from importlib import metadata

    found = {}
    for package in ("touchability", "numpy", "opencv-contrib-python-headless", "open3d", "scikit-fuzzy", "pycolmap"):
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[package] = None
    return found


def _id(target):
    value = target.id
    return int(value) if isinstance(value, (int, np.integer)) else value


def _target_record(target, sizing: str) -> dict:
    five, cloud = clean_number(target.size_five_point_cm2), clean_number(target.size_cloud_cm2)
    notes = list(getattr(target, "notes", []) or [])
    method = sizing
    size = cloud if sizing == "cloud" else five
    if size is None:  # the chosen method failed for this rock: fall back on the other and say so
        method = "five-point" if sizing == "cloud" else "cloud"
        size = five if sizing == "cloud" else cloud
        if size is not None:
            notes.append(f"{sizing} sizing failed; scored with the {method} size")
    return {
        "id": _id(target),
        "pixel": [clean_number(v, 1) for v in np.asarray(target.pixel, dtype=float).reshape(2)],
        "centroid_arm_m": [clean_number(v, 5) for v in np.asarray(target.centroid_arm_m, dtype=float).reshape(3)],
        "distance_cm": clean_number(target.distance_cm, 3),
        "orientation_deg": clean_number(target.orientation_deg, 3),
        "distance_five_point_cm": clean_number(getattr(target, "distance_five_point_cm", None), 3),
        "orientation_five_point_deg": clean_number(getattr(target, "orientation_five_point_deg", None), 3),
        "pixel_count": int(getattr(target, "pixel_count", 0) or 0),
        "size_cm2": size,
        "size_method": method,
        "size_five_point_cm2": five,
        "size_cloud_cm2": cloud,
        "length_cm": clean_number(target.length_cm, 3),
        "width_cm": clean_number(target.width_cm, 3),
        "height_cm": clean_number(target.height_cm, 3),
        "sv": clean_number(target.sv, 3),
        "sv_source": getattr(target, "sv_source", "default"),   # kept only where it tells (science_values.py)
        "in_rigid_workspace": bool(target.in_rigid_workspace),
        "touches_border": bool(getattr(target, "touches_border", False)),
        "notes": notes,
        "tindex": None, "rank": None, "touchable": None, "reason": None, "truth": None,
    }


def _segment_record(rock, reconstruction) -> dict:
    rows, cols = np.nonzero(rock.mask)
    uv = np.array([[cols.mean(), rows.mean()]]) if len(rows) else np.full((1, 2), np.nan)
    if reconstruction.left_from_dataset_H is not None and np.isfinite(uv).all():
        back = np.c_[uv, np.ones(1)] @ np.linalg.inv(reconstruction.left_from_dataset_H).T
        uv = back[:, :2] / back[:, 2:3]
    return {"id": _id(rock), "pixel": [clean_number(v, 1) for v in uv[0]], "area_px": int(len(rows)),
            "touches_border": bool(rock.touches_border)}


def _left_only_record(rock, reconstruction, frame: str) -> dict:
    """A rock only the left camera sees (pipeline.segmentation.left_only): where it is, roughly; never scored."""
    record = _segment_record(rock, reconstruction)
    record["id"] = f"L{rock.id}"
    arm = frame == "arm"
    record.update(foot_arm_m=[clean_number(v) for v in rock.foot_m] if arm else None,
                  distance_cm=clean_number(rock.distance_cm, 1) if arm else None,
                  width_cm=clean_number(rock.width_cm, 1))
    return record


def _truth_matcher(dataset, targets):
    """target -> its truth rock's figures, or None (no truth, or no truth rock matches it).

    Matching is pipeline.measurement.study's: by overlap with labels.png where the scene has one (and our left image is
    the dataset's, i.e. not re-rectified), else one-to-one nearest centroids.
    """
    if not dataset.truth or not targets:
        return lambda target: None
    from pipeline.measurement import match_by_centroid, match_by_labels, target_row

    truth = list(dataset.truth)
    by_label = {rock.id: rock for rock in truth}
    matches: dict[int, object] = {}
    labels = None
    if dataset.labels is not None:
        import cv2

        labels = cv2.imread(str(dataset.labels), cv2.IMREAD_UNCHANGED)
    masks = [np.asarray(t.mask, dtype=bool) for t in targets]
    if labels is not None and all(m.shape == labels.shape[:2] for m in masks):
        matches = {i: by_label[label] for i, label in match_by_labels(masks, labels).items() if label in by_label}
    else:
        pairs = match_by_centroid([t.centroid_arm_m for t in targets], [r.centroid_arm_m for r in truth])
        matches = {i: truth[j] for i, j in pairs.items()}
    rows = {_id(targets[i]): (rock, target_row(targets[i], rock)) for i, rock in matches.items()}

    def match(target):
        if _id(target) not in rows:
            return None
        rock, row = rows[_id(target)]
        return {"id": int(rock.id), "area_cm2": clean_number(row["truth_area_cm2"], 3),
                "length_cm": clean_number(rock.length_m * 100, 3), "width_cm": clean_number(rock.width_m * 100, 3),
                "height_cm": clean_number(rock.height_m * 100, 3),
                "distance_cm": clean_number(row["truth_distance_cm"], 3),
                "orientation_deg": clean_number(row["truth_orientation_deg"], 3), "sv": clean_number(rock.sv)}

    return match


def write_outputs(out_dir: Path, results: dict, reconstruction, segmentation, targets, stage=None,
                  rules: str | None = None) -> None:
    """Every output of one dataset, each atomically; results.json before the figures drawn from it (rules: the
    --rules file, whose membership functions the report draws)."""
    from datasets import write_pfm
    from reports.ply import write_ply
    from reports.ranked_map import save_ranked_map
    from reports.report_pdf import write_report

    out_dir.mkdir(parents=True, exist_ok=True)
    with atomic_path(out_dir / "disparity.pfm") as temporary:
        write_pfm(temporary, reconstruction.disparity.astype(np.float32))
    write_ply(out_dir / "cloud.ply", *reconstruction.cloud_arrays())
    rocks_dir = out_dir / "rocks"
    if rocks_dir.is_symlink():  # never write through (or delete stale files behind) a link planted here
        rocks_dir.unlink()
    rocks_dir.mkdir(exist_ok=True)
    kept = set()
    for rock in segmentation.rocks:
        colors = rock.colors if rock.colors is not None and len(rock.colors) == len(rock.points_arm) else None
        write_ply(rocks_dir / f"{_id(rock)}.ply", rock.points_arm, colors)
        kept.add(f"{_id(rock)}.ply")
    for stale in rocks_dir.glob("*.ply"):  # rocks of an earlier run that this run did not find
        if stale.name not in kept:
            stale.unlink()
    write_text(out_dir / "results.json", dumps_json(results))
    ranked_map = save_ranked_map(results, out_dir / "ranked_map.png")
    if stage is not None:
        stage("report")
    from reports.report_pdf import membership_figures

    from pipeline.measurement.placement import scene_points
    from reports.placement import placement_figure

    placement_page = None
    if results.get("arm_model") and reconstruction.T_arm_from_camera is not None:
        placement_page = placement_figure(
            results, reconstruction.left, reconstruction.T_arm_from_camera, reconstruction.intrinsics.K,
            scene_points(reconstruction), reconstruction.dataset.instrument.contact_diameter_m)
    write_report(out_dir / "report.pdf", results, reconstruction.left, _overlays(results, segmentation, targets),
                 membership=functools.partial(membership_figures, rules=rules), ranked_map=ranked_map,
                 extra_pages=[placement_page] if placement_page is not None else [])


def _overlays(results: dict, segmentation, targets) -> list[dict]:
    """What the report draws on the left image: each rock's mask, its five points and its rank."""
    rank = {t["id"]: t["rank"] for t in results["targets"]}
    five = {}
    for target in targets:
        points = getattr(target, "five_points", None)
        if points is not None:
            five[_id(target)] = np.asarray(points.pixels, dtype=float)
    return [{"id": _id(rock), "mask": rock.mask, "five_points": five.get(_id(rock)), "rank": rank.get(_id(rock))}
            for rock in segmentation.rocks] + [
        {"id": f"L{rock.id}", "mask": rock.mask, "five_points": None, "rank": None, "label": f"L{rock.id}"}
        for rock in segmentation.left_only]


def _counts(out_dir: Path) -> dict:
    try:
        results = json.loads((out_dir / "results.json").read_text())
    except (OSError, ValueError):
        return {}
    targets = results.get("targets", [])
    return {"targets": len(targets), "touchable": sum(bool(t.get("touchable")) for t in targets),
            "scored": bool(results.get("scored")), "left_only": len(results.get("left_only", []))}


class _Stages:
    """Calls progress(stage) and keeps each stage's seconds (for timings.json)."""

    def __init__(self, progress):
        self._progress = progress
        self._times: dict[str, float] = {}
        self._current = None
        self._started = time.perf_counter()

    def __call__(self, name: str) -> None:
        now = time.perf_counter()
        if self._current is not None:
            self._times[self._current] = round(now - self._started, 4)
        self._current, self._started = name, now
        if self._progress is not None:
            self._progress(name)

    def done(self) -> None:
        if self._current is not None:
            self._times[self._current] = round(time.perf_counter() - self._started, 4)
            self._current = None

    def seconds(self) -> dict:
        return dict(self._times)
