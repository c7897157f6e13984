"""Benchmark "pds": rendered scenes as pinhole pairs and rendered through CAHVOR / CAHVORE models (kind "pds",
rectified from the models), run end to end; their figures side by side against the same truth.

Tuning half: rover-stereo-a (seed 101), which the test thresholds in tests/test_pds_pairs.py were set on, and
since 2026-12-25 (a later stop) the four scenes of RENDERED_TUNING, rendered at bench time. Checking half:
rover-stereo-b, bench-stereo-a, bench-stereo-b (the other shipped stereo scenes), and since
2026-12-25 the eight scenes of RENDERED_CHECKING, rendered at bench time. Per scene and lens: rocks matched to
truth, median / p90 footprint area error (the size the fuzzy system gets), median distance error, the largest
TIndex difference from the pinhole pair, whether the truth rocks are ranked in the same order; the
rectification's own check (the raw-to-rectified homography's fit); and the matcher's gross errors
(`gross_errors`: the written disparity against the true disparity of the rectified cameras, on the truth's
ground and rock pixels). The rover products are single band, so the pinhole pair is also run in grey
("grey": the same pair, colour dropped).
`checking_pooled`: each lens's area errors over all the checking scenes' rocks (`pooled`), for the shipped
noise draw; `checking_pooled_draws`: the same for each of NOISE_DRAWS, every version drawn again, the grey
pinhole pair included (datasets.render.render_scene's noise_seed); `checking_pooled_mean`: their means.
`checking_shipped_*`: the same over the three shipped checking scenes alone (the checking half before
2026-12-25, so the record stays comparable). `checking_paired` (and `checking_shipped_paired`): per lens, its
median and p90 area error pooled over rocks and draws over the grey pair's, with a 95 % bootstrap interval
over rocks and a verdict on "within 10 %" (`paired_ratio`). `tuning_pooled_draws` / `_mean` / `_paired`: the
same over the tuning half's rocks (what a choice may be made on).
Record: docs/notes/stereo.md, decision 13, and docs/notes/stereo-pds.md.
"""
from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np

from reports.benchmarks.rocks import held_out_scene

SCENES = {"rover-stereo-a": "tuning", "rover-stereo-b": "checking", "bench-stereo-a": "checking",
          "bench-stereo-b": "checking"}
NOISE_DRAWS = (None, 1, 2)
"""The sensor-noise draws each version is run with (None: the shipped pair's and the products' own). One
draw of the grey pinhole pair moved rover-stereo-a's p90 area error from 18.0 to 29.3 % (docs/notes/stereo.md,
decision 13, 2026-12-25): a lens's figures are compared with the grey pair's over the same number of draws."""
RENDERED_TUNING = tuple(held_out_scene(s) for s in (515, 516, 615, 616))
"""Tuning scenes rendered at bench time (added 2026-12-25, a later stop), by the same rule, from seeds used
nowhere else in the project, chosen before anything ran on them."""
RENDERED_CHECKING = tuple(held_out_scene(s) for s in (*range(511, 515), *range(611, 615)))
"""Checking scenes rendered at bench time, (name, seed, reach_m, rocks) by rocks.held_out_scene's rig rule
(5xx the rover rig, 6xx the bench rig), from seeds used nowhere else in the project (added 2026-12-25)."""
SHIPPED_CHECKING = frozenset(scene for scene, half in SCENES.items() if half == "checking")
WITHIN = 1.10
"""The target: a lens's figure at most 10 % above the grey pinhole pair's (lower is better)."""
BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED = 9999, 28


def _rock_errors(targets: dict) -> dict:
    """{truth id: footprint area error %} of the matched targets `targets` ({truth id: target})."""
    return {k: abs(t["size_cm2"] - t["truth"]["area_cm2"]) / t["truth"]["area_cm2"] * 100 for k, t in targets.items()}


def _area_errors(targets: dict) -> list[float]:
    return list(_rock_errors(targets).values())


def _area_figures(errors: list[float]) -> dict:
    """Median and 90th percentile (%) of area errors, None for none."""
    return {"area_error_median_pct": round(float(np.median(errors)), 2) if errors else None,
            "area_error_p90_pct": round(float(np.percentile(errors, 90)), 2) if errors else None}


def _figures(results: dict) -> tuple[dict, dict]:
    targets = {t["truth"]["id"]: t for t in results["targets"] if t.get("truth")}
    distance = [abs(t["distance_cm"] - t["truth"]["distance_cm"]) for t in targets.values()]
    return {"targets": len(results["targets"]), "matched": len(targets), **_area_figures(_area_errors(targets)),
            "distance_error_median_cm": round(float(np.median(distance)), 2) if distance else None}, targets


def gross_errors(disparity: np.ndarray, true: np.ndarray, labels: np.ndarray) -> dict:
    """% of the finite estimates (measured or filled) more than 0.5 px from the true disparity, on the true
    ground (labels 0) and on the rocks (labels > 0), with the share of each that has an estimate."""
    error = np.abs(disparity.astype(np.float64) - true)
    out = {}
    for name, where in (("ground", labels == 0), ("rocks", labels > 0)):
        known = where & np.isfinite(error)
        out[f"{name}_gross_pct"] = round(100 * float(np.mean(error[known] > 0.5)), 2) if known.any() else None
        out[f"{name}_estimated_pct"] = round(100 * float(known.sum() / max(1, where.sum())), 1)
    return out


def _truth_disparity(source: Path, folder: Path, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """(true disparity px, labels) in the rectified left image the run of `folder` matched in: f b / z - doffs
    for a pds pair (its rectified cameras' own principal point columns, rectify_models.disparity_offset)."""
    import cv2

    import datasets
    from datasets.pfm import read_pfm

    if kind == "grey":
        return read_pfm(source / "disparity_true.pfm"), cv2.imread(str(source / "labels.png"), cv2.IMREAD_UNCHANGED)
    from datasets.camera_models import pinhole
    from datasets.render_pds import seen_by
    from pipeline.reconstruction.rectify_models import disparity_offset, rectified_models

    dataset = datasets.load(folder)
    width, height = dataset.image_size
    left, right, _ = rectified_models(dataset.pds.left_model, dataset.pds.right_model, (width, height))
    depth, labels = seen_by(source, left, width, height)
    return pinhole(left).fx * float(np.linalg.norm(right.C - left.C)) / depth - disparity_offset(left, right), labels


def pooled(errors: dict[str, list[float]]) -> dict:
    """Per lens, the area errors (%) of every matched rock of the checking scenes pooled: n, median, p90, and
    each over the grey pinhole pair's (the products are single band). A p90 over one scene's 7-8 rocks is its
    worst rock or nearly; pooled, it is one figure over the half."""
    out = {}
    for lens, values in errors.items():
        out[lens] = {"n": len(values), **_area_figures(values)} if values else {"n": 0}
    grey = out.get("grey", {})
    for lens, figures in out.items():
        if figures.get("n") and grey.get("n"):
            for key in ("area_error_median_pct", "area_error_p90_pct"):
                figures[key.replace("_pct", "_x_grey")] = round(figures[key] / grey[key], 3)
    return out


def _grey_copy(source: Path, out: Path) -> Path:
    import shutil

    import cv2

    shutil.copytree(source, out)
    for name in ("left.png", "right.png"):
        grey = cv2.cvtColor(cv2.imread(str(out / name)), cv2.COLOR_BGR2GRAY)
        cv2.imwrite(str(out / name), cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR))
    toml = (out / "dataset.toml").read_text()
    (out / "dataset.toml").write_text(toml.replace(f'name = "{source.name}"', f'name = "{out.name}"'))
    return out


def _pinhole_draw(source: Path, out: Path, draw: int) -> Path:
    """The rendered pair `source` drawn again with sensor-noise seed `draw` (same scene, truth and noise level)."""
    from datasets import load
    from datasets.render import render_scene
    from datasets.render_pds import _scene_of

    spec = _scene_of(load(source)).spec
    render_scene(spec, out, noise_seed=draw)
    toml = (out / "dataset.toml").read_text()
    (out / "dataset.toml").write_text(toml.replace(f'name = "{spec.name}"', f'name = "{out.name}"'))
    return out


def _versions(root: Path, scene: str, work: Path, draw: int | None) -> list[Path]:
    """[pinhole colour, grey, CAHVOR, CAHVORE] folders of `scene` for noise draw `draw` (None: the shipped)."""
    from datasets.render_pds import pds_pair_from_rendered

    tag = "" if draw is None else f"-draw{draw}"
    colour = root / scene if draw is None else _pinhole_draw(root / scene, work / f"{scene}{tag}-colour", draw)
    folders = [colour, _grey_copy(colour, work / f"{scene}{tag}-grey")]
    return folders + [pds_pair_from_rendered(root / scene, work / f"{scene}{tag}-{kind.lower()}", kind,
                                             noise_seed=draw) for kind in ("CAHVOR", "CAHVORE")]


def _scene_entry(root: Path, scene: str, folders: list[Path], out: Path) -> tuple[dict, dict]:
    """(per-version figures of one scene and draw, per version {truth id: area error %}) from the runs in
    `out`; `root / scene` is the rendered pinhole pair the versions were made from."""
    from datasets.pfm import read_pfm

    base, base_targets = _figures(json.loads((out / folders[0].name / "results.json").read_text()))
    base.update(gross_errors(read_pfm(out / folders[0].name / "disparity.pfm"),
                             *_truth_disparity(root / scene, folders[1], "grey")))
    entry, errors = {"pinhole": base}, {"pinhole": _rock_errors(base_targets)}
    for folder in folders[1:]:   # grey, cahvor, cahvore
        version = folder.name.rsplit("-", 1)[1]
        results = json.loads((out / folder.name / "results.json").read_text())
        lens, targets = _figures(results)
        common = sorted(set(targets) & set(base_targets))
        lens["tindex_max_difference"] = round(max(abs(targets[k]["tindex"] - base_targets[k]["tindex"])
                                                  for k in common), 3) if common else None
        lens["ranking_identical"] = sorted(common, key=lambda k: targets[k]["rank"]) == \
            sorted(common, key=lambda k: base_targets[k]["rank"])   # the truth rocks' order
        if version != "grey":
            lens["rectification_note"] = results["notes"][0]
        true, labels = _truth_disparity(root / scene, folder, version)
        lens.update(gross_errors(read_pfm(out / folder.name / "disparity.pfm"), true, labels))
        entry[version], errors[version] = lens, _rock_errors(targets)
    return entry, errors


def mean_of_draws(draws: dict) -> dict:
    """Per lens, the mean over draws of `pooled`'s median and p90 (%), and each over the grey pair's mean."""
    out = {}
    for lens in next(iter(draws.values())):
        values = [d[lens] for d in draws.values() if d[lens].get("n")]
        if values:
            out[lens] = {key: round(float(np.mean([v[key] for v in values])), 2)
                         for key in ("area_error_median_pct", "area_error_p90_pct")}
    for lens, figures in out.items():
        if "grey" in out:
            for key in ("area_error_median_pct", "area_error_p90_pct"):
                figures[key.replace("_pct", "_x_grey")] = round(figures[key] / out["grey"][key], 3)
    return out


def _percentile(values: np.ndarray, q: float) -> np.ndarray:
    """np.nanpercentile(values, q, axis=-1) (linear), vectorised over the rows; each row needs a finite value."""
    ordered = np.sort(values, axis=-1)                      # NaN last
    position = np.asarray((np.isfinite(values).sum(axis=-1) - 1) * q / 100.0)[..., None]
    low = np.take_along_axis(ordered, np.floor(position).astype(int), axis=-1)
    high = np.take_along_axis(ordered, np.ceil(position).astype(int), axis=-1)
    return (low + (high - low) * (position - np.floor(position)))[..., 0]


def paired_ratio(grey, lens, *, seed: int = BOOTSTRAP_SEED) -> dict:
    """A lens's pooled median and p90 area error over the grey pair's, each with a 95 % confidence interval.

    grey, lens: (rocks, draws) area errors (%) of the same rocks and noise draws, NaN where that version did
    not match the rock in that draw; a (rock, draw) counts only where both versions have it. Each figure is
    pooled over every counted (rock, draw). The interval: scipy.stats.bootstrap, percentile method,
    BOOTSTRAP_RESAMPLES resamples with a fixed random_state, resampling rocks, each carrying its draws and both
    versions' errors (paired; the draws are the same rocks under other sensor noise, so the rock is the unit).
    Returns {"n_rocks", "n_pairs", "median": ..., "p90": ...}, each figure {"ratio", "ci_low", "ci_high",
    "verdict"}: "met" where the interval lies at or below WITHIN, "not met" where it lies above, else
    "unresolved" (the rocks cannot tell; so too, with no interval, for fewer than two rocks).
    """
    from scipy import stats

    from reports.study.stats import verdict

    grey, lens = (np.asarray(a, dtype=np.float64).reshape(len(a), -1) for a in (grey, lens))
    both = np.isfinite(grey) & np.isfinite(lens)
    keep = both.any(axis=1)
    grey, lens = (np.where(both, a, np.nan)[keep] for a in (grey, lens))
    out: dict = {"n_rocks": int(keep.sum()), "n_pairs": int(both.sum())}
    for name, q in (("median", 50), ("p90", 90)):
        def statistic(rocks, axis=-1, q=q):
            shape = (*rocks.shape[:-1], -1)
            return _percentile(lens[rocks].reshape(shape), q) / _percentile(grey[rocks].reshape(shape), q)

        rocks = np.arange(len(grey))
        ratio = round(float(statistic(rocks)), 3)
        if len(rocks) < 2:
            out[name] = {"ratio": ratio, "ci_low": None, "ci_high": None, "verdict": "unresolved"}
            continue
        interval = stats.bootstrap((rocks,), statistic, vectorized=True, n_resamples=BOOTSTRAP_RESAMPLES,
                                   batch=1000, method="percentile", confidence_level=0.95,
                                   random_state=np.random.default_rng(seed)).confidence_interval
        low, high = float(interval.low), float(interval.high)
        out[name] = {"ratio": ratio, "ci_low": round(low, 3), "ci_high": round(high, 3),
                     "verdict": verdict({"low": low, "high": high}, WITHIN)}
    return out


def paired_figures(errors: dict, scenes=None) -> dict:
    """`paired_ratio` of each version but grey against grey. errors: {draw: {version: {(scene, truth id): area
    error %}}} of the checking rocks; scenes: the scenes to keep (None: all). Returns {version: paired_ratio}."""
    keys = sorted({k for draw in errors.values() for version in draw.values() for k in version
                   if scenes is None or k[0] in scenes})
    if not keys:
        return {}
    table = {version: np.array([[errors[d][version].get(k, np.nan) for d in errors] for k in keys])
             for version in next(iter(errors.values()))}
    return {version: paired_ratio(table["grey"], values) for version, values in table.items() if version != "grey"}


def run() -> dict:
    from datasets.render import SceneSpec, render_scene
    from reports.cli import main

    shipped = Path(__file__).resolve().parents[2] / "datasets" / "rendered"
    figures: dict = {"scenes": {}, "rendered_checking": [dict(zip(("name", "seed", "reach_m", "rocks"), s))
                                                         for s in RENDERED_CHECKING],
                     "rendered_tuning": [dict(zip(("name", "seed", "reach_m", "rocks"), s)) for s in RENDERED_TUNING],
                     "checking_pooled_draws": {}, "checking_shipped_draws": {}, "tuning_pooled_draws": {}}
    errors: dict = {"checking": {}, "tuning": {}}
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        for name, seed, reach_m, rocks in (*RENDERED_TUNING, *RENDERED_CHECKING):
            render_scene(SceneSpec(name=name, seed=seed, reach_m=reach_m, rocks=rocks), work / "rendered" / name)
        scenes = [(shipped, scene, half) for scene, half in SCENES.items()
                  if (shipped / scene / "dataset.toml").is_file()]
        scenes += [(work / "rendered", name, "tuning") for name, *_ in RENDERED_TUNING]
        scenes += [(work / "rendered", name, "checking") for name, *_ in RENDERED_CHECKING]
        for draw in NOISE_DRAWS:
            key = "own" if draw is None else f"draw{draw}"
            halves = {half: {"pinhole": {}, "grey": {}, "cahvor": {}, "cahvore": {}} for half in errors}
            for root, scene, half in scenes:
                folders = _versions(root, scene, work, draw)
                out = work / f"out-{draw}"
                main(["run", *map(str, folders), "--out", str(out), "--no-progress", "--force"])
                entry, rock_errors = _scene_entry(root, scene, folders, out)
                if draw is None:
                    figures["scenes"][scene] = {"half": half, **entry}
                for version, values in rock_errors.items():
                    halves[half][version].update({(scene, k): e for k, e in values.items()})
            for half, values in halves.items():
                errors[half][key] = values
                figures[f"{half}_pooled_draws"][key] = pooled({v: list(e.values()) for v, e in values.items()})
            figures["checking_shipped_draws"][key] = pooled({v: [x for (s, _), x in e.items() if s in SHIPPED_CHECKING]
                                                             for v, e in halves["checking"].items()})
    for half in ("pooled", "shipped"):
        figures[f"checking_{half}_mean"] = mean_of_draws(figures[f"checking_{half}_draws"])
    figures["tuning_pooled_mean"] = mean_of_draws(figures["tuning_pooled_draws"])
    figures["checking_pooled"] = figures["checking_pooled_draws"]["own"]
    figures["checking_paired"] = paired_figures(errors["checking"])
    figures["checking_shipped_paired"] = paired_figures(errors["checking"], SHIPPED_CHECKING)
    figures["tuning_paired"] = paired_figures(errors["tuning"])
    return figures
