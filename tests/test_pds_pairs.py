"""kind = "pds": pairs rectified from their camera models (pipeline/reconstruction/rectify_models.py), the loader's
checks (datasets/pds_dataset.py), rendered PDS pairs with truth (datasets/render_pds.py) end to end."""
from __future__ import annotations

import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

import datasets
from datasets.camera_models import CameraModel, model_from_label, pinhole
from datasets.errors import DatasetError
from datasets.pds import read_product
from pipeline.reconstruction.rectify_models import rectified_models, rectify_from_models
from reports.cli import main

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "datasets" / "mars_pds_camera_models"
NAVCAM = SHIPPED / "NRB_701383954RAS_F0933408NCAM00200M1.IMG"
HAZCAM = SHIPPED / "1F483288473EFFCMUFP1214L0M1.IMG"
RENDERED = ROOT / "datasets" / "rendered"


def partner(model: CameraModel, baseline_m: float, turn_deg: tuple[float, float, float]) -> CameraModel:
    """`model` moved baseline_m along its own right axis and turned (yaw, roll, pitch) about its centre."""
    camera = pinhole(model)
    x, y, z = camera.R
    rotation = np.eye(3)
    for axis, angle in zip((y, z, x), turn_deg):
        r, _ = cv2.Rodrigues(axis * np.radians(angle))
        rotation = r @ rotation
    turn = {name: rotation @ getattr(model, name) for name in ("A", "H", "V", "O") if getattr(model, name) is not None}
    return replace(model, C=model.C + baseline_m * x, **turn)


@pytest.mark.parametrize("product", [NAVCAM, HAZCAM], ids=["cahvor", "cahvore"])
def test_rectified_rows_agree_and_disparity_is_f_b_over_z_less_doffs(product):
    left = model_from_label(read_product(product).label["GEOMETRIC_CAMERA_MODEL"])
    right = partner(left, 0.42, (1.0, 0.4, -0.3))
    rect_left, rect_right, R_rect = rectified_models(left, right, (1024, 1024))
    rng = np.random.default_rng(8)
    origins, rays = rect_left.unproject(rng.uniform(100, 924, (40, 2)))
    points = origins + rng.uniform(2.0, 4.0, (40, 1)) * rays

    def inside(pixels):
        return ((pixels > 40) & (pixels < 984)).all(axis=1)

    points = points[inside(rect_left.project(points)) & inside(rect_right.project(points))
                    & inside(left.project(points)) & inside(right.project(points))][:10]
    assert len(points) >= 6
    u, v = np.meshgrid(np.arange(1024), np.arange(1024))
    images = []
    for model in (left, right):   # a Gaussian dot where each raw camera sees each point
        image = np.zeros((1024, 1024), np.float32)
        for x, y in model.project(points):
            image += np.exp(-((u - x) ** 2 + (v - y) ** 2) / (2 * 1.5 ** 2)).astype(np.float32)
        images.append(image)
    rect = rectify_from_models(images[0], images[1], left, right)
    assert rect.baseline_m == pytest.approx(0.42, abs=1e-9) and rect.intrinsics.fx == pytest.approx(
        pinhole(rect_left).fx)
    np.testing.assert_allclose(rect.R_rect_from_left @ pinhole(left).R, R_rect, atol=1e-12)
    depth = (points - left.C) @ R_rect[2]
    for point, z, near_left, near_right in zip(points, depth, rect_left.project(points), rect_right.project(points)):
        (xl, yl), (xr, yr) = _centroid(rect.left, near_left), _centroid(rect.right, near_right)
        assert abs(yl - yr) < 0.1                                          # epipolar rows from the models
        assert abs((xl - xr) + rect.doffs - rect.intrinsics.fx * 0.42 / z) < 0.15    # z = f b / (d + doffs)


@pytest.mark.parametrize("product", [NAVCAM, HAZCAM], ids=["cahvor", "cahvore"])
def test_both_rectified_images_see_only_what_their_raw_images_saw(product):
    """No blank border in either rectified image: every pixel of both maps lies inside its raw image, and the
    focal length is the smallest that does so (1 % wider and a map leaves its image). The linearised focal
    lengths alone left the partner's map up to 19 px outside (docs/notes/stereo.md, decision 13)."""
    from datasets.camera_models import remap_maps
    from pipeline.reconstruction.rectify_models import covering_focal

    left = model_from_label(read_product(product).label["GEOMETRIC_CAMERA_MODEL"])
    right = partner(left, 0.42, (1.0, 0.4, -0.3))
    size = (1024, 1024)
    rect_left, rect_right, R_rect = rectified_models(left, right, size)
    focal, centres = pinhole(rect_left).fx, [(pinhole(r).cx, pinhole(r).cy) for r in (rect_left, rect_right)]
    assert covering_focal((left, right), R_rect, size, principal_points=centres) <= focal * (1 + 1e-9)

    def outside(model, rect):
        map_x, map_y = remap_maps(model, rect, size)
        return max(-map_x.min(), -map_y.min(), map_x.max() - (size[0] - 1), map_y.max() - (size[1] - 1))

    assert max(outside(left, rect_left), outside(right, rect_right)) < 0.02   # px
    wider = [replace(rect, H=rect.H - 0.01 * focal * R_rect[0], V=rect.V - 0.01 * focal * R_rect[1])
             for rect in (rect_left, rect_right)]
    assert max(outside(left, wider[0]), outside(right, wider[1])) > 1.0


@pytest.mark.parametrize("product", [NAVCAM, HAZCAM], ids=["cahvor", "cahvore"])
def test_a_point_through_the_rectified_pair_has_depth_f_b_over_d_plus_doffs(product):
    """Per-camera principal point columns (cx_L != cx_R, rows and cy shared): 3-D points projected through both
    rectified models land on one row at d = u_L - u_R with z = f b / (d + doffs); the turned partner's
    offset is a shift of its cx, so the pair is magnified less than with one centre for both (1300.9 ->
    1229.4 px Navcam, 297.5 -> 265.5 px Hazcam)."""
    from pipeline.reconstruction.rectify_models import covering_focal, disparity_offset

    left = model_from_label(read_product(product).label["GEOMETRIC_CAMERA_MODEL"])
    right = partner(left, 0.42, (1.0, 0.4, -0.3))
    rect_left, rect_right, R_rect = rectified_models(left, right, (1024, 1024))
    p_left, p_right = pinhole(rect_left), pinhole(rect_right)
    doffs = disparity_offset(rect_left, rect_right)
    assert p_left.fx == pytest.approx(p_right.fx) and p_left.cy == pytest.approx(p_right.cy) and abs(doffs) > 5.0
    rng = np.random.default_rng(3)
    origins, rays = rect_left.unproject(rng.uniform(0, 1023, (200, 2)))
    points = origins + rng.uniform(0.5, 20.0, (200, 1)) * rays
    (ul, vl), (ur, vr) = rect_left.project(points).T, rect_right.project(points).T
    np.testing.assert_allclose(vl, vr, atol=1e-6)
    z = (points - left.C) @ R_rect[2]
    np.testing.assert_allclose(p_left.fx * 0.42 / ((ul - ur) + doffs), z, rtol=1e-9)
    assert p_left.fx < covering_focal((left, right), R_rect, (1024, 1024)) - 10.0   # one centre for both


def _centroid(image, near):
    x0, y0 = np.round(near).astype(int)
    patch = image[y0 - 8:y0 + 9, x0 - 8:x0 + 9].astype(np.float64)
    yy, xx = np.mgrid[y0 - 8:y0 + 9, x0 - 8:x0 + 9]
    return np.array([(patch * xx).sum(), (patch * yy).sum()]) / patch.sum()


def _pds_folder(tmp_path, toml: str, *products: Path) -> Path:
    for product in products:
        shutil.copyfile(product, tmp_path / product.name)
    (tmp_path / "dataset.toml").write_text(toml)
    return tmp_path


def test_a_single_view_is_refused_in_one_line(tmp_path, capsys):
    folder = _pds_folder(tmp_path, f'kind = "pds"\n[camera]\nleft = "{NAVCAM.name}"\n', NAVCAM)
    with pytest.raises(DatasetError, match="camera.right: the partner of .* is not here: a single view cannot"):
        datasets.load(folder)
    assert main(["run", str(folder), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "partner" in err and NAVCAM.name in err


def test_two_frames_or_a_swapped_pair_are_refused(tmp_path):
    left = tmp_path / "left.IMG"
    shutil.copyfile(NAVCAM, left)
    folder = _pds_folder(tmp_path, f'kind = "pds"\n[camera]\nleft = "left.IMG"\nright = "{HAZCAM.name}"\n', HAZCAM)
    with pytest.raises(DatasetError, match="not one frame"):
        datasets.load(folder)
    (tmp_path / "dataset.toml").write_text('kind = "pds"\n[camera]\nleft = "left.IMG"\nright = "left.IMG"\n')
    with pytest.raises(DatasetError, match="not to the right of"):
        datasets.load(folder)


class _Pairs(dict):
    """kind -> rendered PDS pair of rover-stereo-a, rendered on first use (each takes a few seconds)."""

    def __init__(self, out: Path, pixel_samples: int | None = None):
        super().__init__()
        self.out, self.options = out, {} if pixel_samples is None else {"pixel_samples": pixel_samples}

    def __missing__(self, kind: str) -> Path:
        from datasets.render_pds import pds_pair_from_rendered

        self[kind] = pds_pair_from_rendered(RENDERED / "rover-stereo-a", self.out / f"rover-stereo-a-{kind.lower()}",
                                            kind, **self.options)
        return self[kind]


@pytest.fixture(scope="module")
def rendered_pairs(tmp_path_factory):
    if not (RENDERED / "rover-stereo-a" / "dataset.toml").is_file():
        pytest.skip("datasets/rendered/rover-stereo-a is absent (make datasets)")
    return _Pairs(tmp_path_factory.mktemp("pds"))


@pytest.fixture(scope="module")
def quick_pairs(tmp_path_factory):
    """As `rendered_pairs`, one ray per raw pixel (4 x faster): for the checks of the products' form."""
    if not (RENDERED / "rover-stereo-a" / "dataset.toml").is_file():
        pytest.skip("datasets/rendered/rover-stereo-a is absent (make datasets)")
    return _Pairs(tmp_path_factory.mktemp("pds-quick"), pixel_samples=1)


def test_rendered_pds_pair_is_a_pds_dataset(quick_pairs):
    for kind in ("CAHVORE",):   # CAHVOR too in the slow end-to-end test
        folder = quick_pairs[kind]
        dataset = datasets.load(folder)
        assert dataset.kind == "pds" and dataset.pds.left_model.kind == kind and dataset.pds.frame == "ROVER_NAV_FRAME"
        assert not dataset.pds.arm_approximate and dataset.arm.reach_m == 2.3 and len(dataset.truth) == 10
        raw = read_product(dataset.left).image
        assert raw.dtype == np.int16 and 0 <= raw.min() and raw.max() <= 4095 and raw.std() > 100
        assert (raw == 0).mean() < 0.02   # the lens model sees (almost) nothing the pinhole render did not


def test_without_arm_the_mission_default_is_used_and_marked(quick_pairs, tmp_path):
    folder = tmp_path / "no-arm"
    shutil.copytree(quick_pairs["CAHVORE"], folder)
    text = (folder / "dataset.toml").read_text()
    (folder / "dataset.toml").write_text(text.split("[arm]")[0])
    dataset = datasets.load(folder)
    assert dataset.pds.arm_approximate and "MSL default" in dataset.pds.arm_source and dataset.arm.reach_m == 2.0


@pytest.mark.slow
def test_rendered_pds_pairs_end_to_end_match_the_pinhole_pair(rendered_pairs, tmp_path):
    """The same scene as a pinhole pair and through CAHVOR / CAHVORE models: the same rocks, ranks and TIndex
    (within 3; within 6 for a rock sized nearer its truth than the pinhole pair sized it: through CAHVOR rock 1
    was 348.8 cm^2, truth 376.4, the pinhole pair's 321.8, and its TIndex 88.2 against 84.7, before the
    rectification resampled with Lanczos; since, 316.3 cm^2 and 83.9)."""
    out = tmp_path / "out"
    pinhole_folder = RENDERED / "rover-stereo-a"
    folders = [rendered_pairs[kind] for kind in ("CAHVOR", "CAHVORE")]
    assert main(["run", str(pinhole_folder), *map(str, folders), "--out", str(out), "--no-progress"]) == 0
    base = json.loads((out / "rover-stereo-a" / "results.json").read_text())
    by_truth = {t["truth"]["id"]: t for t in base["targets"] if t["truth"]}
    for folder in folders:
        results = json.loads((out / folder.name / "results.json").read_text())
        assert results["rover_frame"]["name"] == "ROVER_NAV_FRAME" and not results["approximate"]
        targets = {t["truth"]["id"]: t for t in results["targets"] if t["truth"]}
        assert set(targets) == set(by_truth)
        for a in targets:   # the truth rocks' ranking, where the pinhole pair orders them (not its ties)
            for b in targets:
                if by_truth[a]["tindex"] > by_truth[b]["tindex"]:
                    assert targets[a]["rank"] < targets[b]["rank"], (a, b)
        for rock, target in targets.items():
            reference = by_truth[rock]
            truth_area = target["truth"]["area_cm2"]
            nearer_truth = abs(target["size_cm2"] - truth_area) < abs(reference["size_cm2"] - truth_area)
            assert abs(target["tindex"] - reference["tindex"]) < (6.0 if nearer_truth else 3.0)
            assert abs(target["distance_cm"] - reference["distance_cm"]) < 2.0
            rover = np.array(target["centroid_rover_m"])
            assert abs(rover[2]) < 0.3   # rocks lie on the ground near z = 0 of the rover frame
        errors = [abs(t["size_cm2"] - t["truth"]["area_cm2"]) / t["truth"]["area_cm2"] for t in targets.values()]
        base_errors = [abs(t["size_cm2"] - t["truth"]["area_cm2"]) / t["truth"]["area_cm2"] for t in by_truth.values()]
        assert np.median(errors) < np.median(base_errors) + 0.10


@pytest.mark.slow
def test_render_scenes_writes_pds_pairs(tmp_path):
    assert main(["render-scenes", "-o", str(tmp_path), "--seed", "5", "--width", "320", "--height", "240",
                 "--pds", "CAHVORE"]) == 0
    dataset = datasets.load(tmp_path / "scene-0005-cahvore")
    assert dataset.kind == "pds" and dataset.pds.left_model.kind == "CAHVORE" and dataset.image_size == (320, 240)
    assert dataset.truth and all(0 <= r.pixel[0] < 320 and 0 <= r.pixel[1] < 240 for r in dataset.truth)


def test_the_pds_bench_pools_the_checking_rocks_and_compares_each_lens_with_the_grey_pair():
    from reports.benchmarks.pds import pooled

    figures = pooled({"grey": [1.0, 2.0, 3.0, 4.0, 10.0], "cahvor": [2.0, 4.0, 6.0, 8.0, 20.0], "cahvore": []})
    assert figures["grey"]["n"] == 5 and figures["grey"]["area_error_median_pct"] == 3.0
    assert figures["cahvor"]["area_error_median_x_grey"] == 2.0 and figures["cahvor"]["area_error_p90_x_grey"] == 2.0
    assert figures["cahvore"] == {"n": 0}


def test_the_pds_bench_compares_each_lens_with_the_grey_pair_over_the_same_draws():
    from reports.benchmarks.pds import mean_of_draws, pooled

    draws = {"own": pooled({"grey": [2.0, 4.0, 6.0], "cahvore": [1.0, 3.0, 5.0]}),
             "draw1": pooled({"grey": [6.0, 8.0, 10.0], "cahvore": [3.0, 5.0, 7.0]})}
    figures = mean_of_draws(draws)
    assert figures["grey"]["area_error_median_pct"] == 6.0 and figures["cahvore"]["area_error_median_pct"] == 4.0
    assert figures["cahvore"]["area_error_median_x_grey"] == pytest.approx(4.0 / 6.0, abs=1e-3)


def test_the_pds_benchs_rendered_halves_share_no_seed_with_each_other_or_the_other_scenes():
    """The tuning and checking scenes rendered at bench time are drawn from seeds no other scene uses: not each
    other's, not the rocks bench's held-out scenes', not the multiview bench's, not a shipped scene's."""
    import tomllib

    from reports.benchmarks import multiview, pds, rocks

    tuning, checking = ({seed for _, seed, _, _ in half} for half in (pds.RENDERED_TUNING, pds.RENDERED_CHECKING))
    assert len(tuning) == len(pds.RENDERED_TUNING) == 4 and len(checking) == len(pds.RENDERED_CHECKING) == 8
    shipped = {tomllib.loads(path.read_text())["render"]["seed"] for path in RENDERED.glob("*/dataset.toml")}
    others = {seed for _, seed, _, _ in rocks.HELD_OUT_SCENES} | set(multiview.TUNING_SEEDS) \
        | set(multiview.CHECKING_SEEDS) | shipped
    assert not tuning & checking and not (tuning | checking) & others
    assert {name for name, *_ in pds.RENDERED_TUNING}.isdisjoint(pds.SCENES)
    for name, seed, reach_m, count in pds.RENDERED_TUNING:   # the rig rule: 5xx the rover's, 6xx the bench's
        assert (reach_m, count) == ((2.3, 9) if seed // 100 == 5 else (1.0, 8)) and name.endswith(str(seed))


def test_the_paired_ratio_to_the_grey_pair_has_a_bootstrap_interval_over_rocks():
    """Synthetic errors whose answer is known: identical errors give x 1 with an interval of width 0, errors
    scaled by 1.5 give x 1.5; a (rock, draw) that one version misses is dropped from both; eight rocks whose
    ratio scatters around 1.1 cannot tell whether the target is met, nor can one rock."""
    from reports.benchmarks.pds import paired_figures, paired_ratio

    rng = np.random.default_rng(3)
    grey = rng.uniform(1.0, 30.0, (60, 3))                 # 60 rocks, 3 draws
    same = paired_ratio(grey, grey.copy())
    assert same["n_rocks"] == 60 and same["n_pairs"] == 180
    for figure in ("median", "p90"):
        assert same[figure]["ratio"] == 1.0 and same[figure]["ci_low"] == same[figure]["ci_high"] == 1.0
        assert same[figure]["verdict"] == "met"
    worse = grey * 1.5
    worse[0, 0], grey_with_outlier = np.nan, grey.copy()
    grey_with_outlier[0, 0] = 1e6                          # dropped with its pair: it moves nothing
    scaled = paired_ratio(grey_with_outlier, worse)
    assert scaled["n_pairs"] == 179
    for figure in ("median", "p90"):
        assert scaled[figure]["ratio"] == pytest.approx(1.5, abs=1e-3)
        assert 1.499 <= scaled[figure]["ci_low"] <= scaled[figure]["ci_high"] <= 1.501
        assert scaled[figure]["verdict"] == "not met"
    few = rng.uniform(1.0, 30.0, (8, 3))
    scatter = paired_ratio(few, few * 1.1 * rng.lognormal(0.0, 0.4, few.shape))
    assert scatter["median"]["ci_low"] < 1.1 < scatter["median"]["ci_high"]
    assert scatter["median"]["verdict"] == "unresolved"
    errors = {"own": {"grey": {("a", 1): 2.0, ("a", 2): 4.0}, "cahvor": {("a", 1): 3.0, ("a", 2): 6.0}},
              "draw1": {"grey": {("a", 1): 2.0, ("b", 1): 8.0}, "cahvor": {("a", 1): 3.0, ("b", 1): 12.0}}}
    figures = paired_figures(errors)
    assert set(figures) == {"cahvor"} and figures["cahvor"]["n_rocks"] == 3 and figures["cahvor"]["n_pairs"] == 4
    assert figures["cahvor"]["median"]["ratio"] == 1.5
    alone = paired_figures(errors, {"b"})["cahvor"]                # one rock: no interval
    assert alone["n_rocks"] == 1 and alone["median"] == {"ratio": 1.5, "ci_low": None, "ci_high": None,
                                                          "verdict": "unresolved"}


def test_the_rectifications_resampling_keeps_fine_texture_wherever_a_sample_falls():
    """A texture of 3-6 px periods resampled a fraction p of a pixel off (p = 0.25, 0.5, along rows and along
    columns) keeps its contrast within 5 % (rectify_models.resample, Lanczos): the blur does not depend on where
    a map falls between raw pixels. Bilinear kept 0.51 of a 3 px period at p = 0.5 and all of it at p = 0."""
    from pipeline.reconstruction.rectify_models import resample

    u, v = np.meshgrid(np.arange(64, dtype=np.float32), np.arange(64, dtype=np.float32))
    for period in (3.0, 4.0, 6.0):
        for along_rows in (True, False):
            image = (128 + 100 * np.cos(2 * np.pi * (u if along_rows else v) / period)).astype(np.float32)
            for p in (0.25, 0.5):
                maps = (u + p, v) if along_rows else (u, v + p)
                kept = resample(image, maps)[16:48, 16:48].std() / image[16:48, 16:48].std()
                assert 0.95 < kept < 1.05, (period, along_rows, p, kept)
    edge = resample(np.full((16, 16), 200, np.uint8), (u[:16, :16], v[:16, :16]))
    assert (edge == 200).all()   # taps past the image's edge repeat it: no dark rim


def test_the_stretch_for_matching_keeps_the_dark_tail_textured():
    """Shadowed rock faces are the darkest few percent of a scene: the 8-bit copy the matcher sees must keep
    their texture (the former 0.5 / 99.5 stretch set 10 % of rover-stereo-a's rock pixels to 0), one stretch for
    both products, and a few hot pixels must not squeeze the rest of the range."""
    from pipeline.reconstruction.reconstruct import products_to_uint8

    rng = np.random.default_rng(5)
    left, right = (rng.integers(1200, 2400, (200, 300)).astype(np.int16) for _ in range(2))
    left[:40, :60] = rng.integers(300, 700, (40, 60))   # 2 % of the pair: a dark, textured patch
    left[100, 100:105] = 4095                           # hot pixels
    left8, right8 = products_to_uint8(left, right)
    patch = left8[:40, :60]
    assert (patch == 0).mean() < 0.05 and len(np.unique(patch)) > 40   # 0.5 / 99.5: 26 % at 0, 39 levels
    assert len(set(left8[left == 2000]) | set(right8[right == 2000])) == 1
    background = right8.astype(int)
    assert background.max() - background.min() > 120   # min-max (0 / 100): 81 levels


@pytest.mark.slow
def test_rectified_rendered_pair_matches_the_ground_like_a_pinhole_pair(tmp_path):
    """Raw pixels rendered over their area (render_pds.PIXEL_SAMPLES), then resampled once by the rectification:
    the matcher's gross errors on the ground (> 0.5 px from the true disparity of the rectified cameras) stay
    near the shipped pinhole pair's 0.31 %. One ray per raw pixel (pixel_samples=1) gives 1.9 %: the resampling
    turned the aliased texture into false matches (docs/notes/stereo.md, decision 13). Tuning scene."""
    from datasets.render_pds import pds_pair_from_rendered, seen_by
    from pipeline.reconstruction import reconstruct

    source = RENDERED / "rover-stereo-a"
    if not (source / "dataset.toml").is_file():
        pytest.skip("datasets/rendered/rover-stereo-a is absent (make datasets)")
    dataset = datasets.load(pds_pair_from_rendered(source, tmp_path / "cahvor", "CAHVOR"))
    rec = reconstruct(dataset)
    height, width = rec.disparity.shape
    rect_left, _, _ = rectified_models(dataset.pds.left_model, dataset.pds.right_model, (width, height))
    depth, labels = seen_by(source, rect_left, width, height)
    true = rec.intrinsics.fx * rec.baseline_m / depth - rec.doffs
    error = rec.disparity - true
    ground = rec.measured & np.isfinite(error) & (labels == 0)
    assert ground.mean() > 0.6
    assert np.mean(np.abs(error[ground]) > 0.5) < 0.01


def test_the_pds_bench_counts_gross_disparity_errors_on_the_truths_ground_and_rocks():
    from reports.benchmarks.pds import gross_errors

    labels = np.zeros((4, 5), np.uint16)
    labels[:, 3:] = 2                                      # 8 rock pixels, 12 ground pixels
    true = np.full((4, 5), 10.0)
    disparity = true + 0.2
    disparity[0, :3] = 11.0                                # 3 of the ground's 12 estimates off by 1 px
    disparity[:, 4] = np.nan                               # 4 rock pixels without an estimate
    disparity[1, 3] = 9.0                                  # 1 of the 4 rock estimates off
    figures = gross_errors(disparity.astype(np.float32), true, labels)
    assert figures == {"ground_gross_pct": 25.0, "ground_estimated_pct": 100.0,
                       "rocks_gross_pct": 25.0, "rocks_estimated_pct": 50.0}


def test_the_rendered_right_camera_toes_in():
    """`right_turned`: the right camera's axis turns toward the left camera (its change has a negative part along
    the baseline, +x), so the two axes, 0.42 m apart, meet in front of the pair at about b / tan(yaw)."""
    from datasets.render_pds import RIGHT_TURN_DEG, right_turned

    R_left = np.eye(3)
    axis = right_turned(R_left)[:, 2]
    assert axis[0] < 0
    # the left axis (0, 0, t) and the right one from (0.42, 0, 0) come nearest at t = 0.42 / tan(yaw)
    meet = 0.42 * axis[2] / -axis[0]
    assert meet == pytest.approx(0.42 / math.tan(math.radians(RIGHT_TURN_DEG[0])), rel=0.01)
