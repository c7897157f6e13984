"""Issue 22: per-pixel sigma_d, each rock's seeded draws, TIndex intervals, p_touchable, p_rank1 and the outputs."""
from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from pipeline.measurement.uncertainty import (RockInputs, UncertaintyModel, decision_summary, interval,  # noqa: E402
                                              rock_draws, rock_rng, tindex_draws)
from pipeline.reconstruction.disparity_sigma import (SIGMA_TABLE, calibrate_sigma_table,  # noqa: E402
                                                     calibration_curve, disparity_sigma, sigma_features)

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "datasets" / "rendered" / "bench-stereo-a"


def _inputs(distance_m: float = 1.0, angle_deg: float = 10.0, five: bool = True) -> RockInputs:
    """A rock `distance_m` from the shoulder (3-D), 0.5 m below it, `angle_deg` right of the heading."""
    theta, ground = math.radians(angle_deg), math.sqrt(distance_m**2 - 0.25)
    centroid = np.array([ground * math.sin(theta), ground * math.cos(theta), -0.5])
    return RockInputs(disparity_px=120.0, sigma_px=0.4, pixel_cm=0.12, length_cm=20.0, width_cm=15.0,
                      centroid_arm_m=centroid, camera_arm_m=np.array([0.0, -0.3, 0.6]),
                      five_disparities=np.full(4, 120.0) if five else None,
                      five_sigma_px=np.full(4, 0.3) if five else None,
                      five_points_px=np.array([[500.0, 300.0], [500.0, 420.0], [420.0, 360.0], [580.0, 360.0]])
                      if five else None, five_camera=(1000.0, 1000.0, 511.5, 383.5, 0.15) if five else None)


def test_sigma_table_is_larger_where_the_matcher_has_less_to_go_on():
    table = np.asarray(SIGMA_TABLE)
    assert (table[1] > table[0]).all()                          # filled by WLS > measured
    assert (np.diff(table, axis=2) > 0).all()                   # rougher disparity, larger sigma


def test_sigma_features_find_a_depth_edge_and_a_blank_patch():
    rng = np.random.default_rng(0)
    left = rng.integers(0, 255, (60, 80), dtype=np.uint8)
    left[:, :20] = 128                                          # blank
    disparity = np.full((60, 80), 30.0, dtype=np.float32)
    disparity[:, 50:] = 40.0                                    # a depth edge at column 50
    disparity[0, 0] = np.nan
    filled, texture, roughness = sigma_features(left, disparity, np.ones((60, 80), dtype=bool))
    assert texture[30, 5] == 0 and texture[30, 35] == 2
    assert roughness[30, 50] == 2 and roughness[30, 35] == 0 and (filled == 0).all()
    sigma = disparity_sigma(left, disparity)
    assert np.isnan(sigma[0, 0]) and sigma[30, 50] > sigma[30, 35]


def test_calibrated_table_makes_a_gaussian_error_half_normal():
    rng = np.random.default_rng(1)
    features = [(np.zeros(20000, dtype=int), np.full(20000, 2), np.full(20000, 1))]
    errors = [rng.normal(0.0, 0.5, 20000)]
    table = calibrate_sigma_table(features, errors)
    assert table[0, 2, 1] == pytest.approx(0.5, rel=0.03)
    curve = calibration_curve(errors[0], np.full(20000, table[0, 2, 1]))
    assert curve[0.9] == pytest.approx(1.645, rel=0.05) and curve[0.5] == pytest.approx(0.674, rel=0.05)


def test_draws_are_seeded_and_the_intervals_hold_the_point_estimate():
    a = rock_draws(_inputs(), rock_rng("scene", 3))
    b = rock_draws(_inputs(), rock_rng("scene", 3))
    c = rock_draws(_inputs(), rock_rng("scene", 4))
    assert np.array_equal(a.size_cloud_cm2, b.size_cloud_cm2) and np.array_equal(a.distance_cm, b.distance_cm)
    assert not np.array_equal(a.size_cloud_cm2, c.size_cloud_cm2)
    low, high = interval(a.size_cloud_cm2)
    assert low < 300.0 < high
    low, high = interval(a.distance_cm)
    assert low < 100.0 < high
    low, high = interval(a.orientation_deg)
    assert low < 10.0 < high
    assert a.size_five_point_cm2 is not None and np.isfinite(a.size_five_point_cm2).all()
    assert rock_draws(_inputs(five=False), rock_rng("scene", 3)).size_five_point_cm2 is None


def test_wider_model_gives_wider_intervals():
    narrow = rock_draws(_inputs(), rock_rng("s", 1), model=UncertaintyModel(size_log_sd=4.0))
    wide = rock_draws(_inputs(), rock_rng("s", 1), model=UncertaintyModel(size_log_sd=24.0))
    assert np.ptp(interval(wide.size_cloud_cm2)) > 2 * np.ptp(interval(narrow.size_cloud_cm2))


def test_the_five_point_interval_widens_by_its_disagreement_with_the_point_cloud_size():
    """The two methods measure one footprint: where they disagree (here the cloud says twice the five-point's
    300 cm^2) the five-point size's log interval grows by about that log ratio; with the weight at 0 it does not."""
    from dataclasses import replace

    agree, disagree = _inputs(), replace(_inputs(), length_cm=40.0)     # five-point 20 x 15 cm in both
    log_width = lambda inputs, model=UncertaintyModel(): np.ptp(np.log(interval(
        rock_draws(inputs, rock_rng("s", 1), model=model).size_five_point_cm2)))
    spread = 2 * 1.6449 * np.log(2.0)                                   # the 90 % width of N(0, log 2)
    assert log_width(disagree) > log_width(agree) + 0.8 * spread
    off = UncertaintyModel(disagreement=0.0)    # without the term the larger cloud footprint (F) narrows it
    assert log_width(disagree, off) <= log_width(agree, off)


def test_residuals_scale_with_the_rigs_resolution():
    """The residuals are in the rig's own units: a coarser depth resolution (sigma_z) widens the centroid's
    interval (where the ground's spread is unknown, sigma_z stands for it), and a rock covering fewer pixels
    gets a wider relative size interval."""
    from dataclasses import replace

    fine = replace(_inputs(), depth_cm=100.0)          # sigma_z = 100 cm x 0.4 px / 120 px = 0.33 cm
    coarse = replace(fine, sigma_px=1.2)                # 1.0 cm
    assert coarse.sigma_z_cm() == pytest.approx(3 * fine.sigma_z_cm())
    width = lambda inputs: np.ptp(interval(rock_draws(inputs, rock_rng("s", 1)).distance_cm))
    assert width(coarse) > 2 * width(fine)
    assert replace(fine, depth_cm=float("nan")).sigma_z_cm() == pytest.approx(fine.pixel_cm)   # depth unknown
    model = UncertaintyModel(rock_disparity_factor=0.0, boundary_px=0.0)   # the size residual alone
    relative = lambda inputs: np.ptp(np.log(interval(rock_draws(inputs, rock_rng("s", 1), model=model).size_cloud_cm2)))
    far = replace(fine, pixel_cm=4 * fine.pixel_cm)     # the same rock in 16 x fewer pixels
    assert far.footprint_px() == pytest.approx(fine.footprint_px() / 16)
    assert relative(far) == pytest.approx(4 * relative(fine), rel=1e-6)


def test_ground_spread_is_the_ground_models_residual_around_the_rock_and_widens_the_height():
    from dataclasses import replace

    from pipeline.measurement.uncertainty import ground_spread_cm

    rng = np.random.default_rng(0)
    heights = (rng.standard_normal((120, 160)) * 0.005).astype(np.float32)   # ground 5 mm off the model (sd)
    mask = np.zeros((120, 160), dtype=bool)
    mask[50:70, 60:90] = True
    heights[mask] = 0.08                                                     # the rock itself: 8 cm
    other = np.zeros_like(mask)
    other[50:70, 92:110] = True                                              # a neighbour in the ring
    heights[other] = 0.30
    occupied = mask | other
    assert ground_spread_cm(mask, heights, occupied) == pytest.approx(0.5, rel=0.1)
    assert ground_spread_cm(mask, heights, mask) > 1.1 * ground_spread_cm(mask, heights, occupied)   # counted as ground
    assert math.isnan(ground_spread_cm(mask, np.full_like(heights, np.nan), occupied))
    width = lambda g: np.ptp(interval(rock_draws(replace(_inputs(), height_cm=8.0, ground_cm=g),
                                                 rock_rng("s", 1)).height_cm))
    assert width(1.0) > 3 * width(0.2)
    spread = lambda g: np.ptp(interval(rock_draws(replace(_inputs(), ground_cm=g), rock_rng("s", 1)).distance_cm))
    assert spread(2.0) > 2 * spread(0.2)                                     # the centroid's too


def test_tindex_draws_give_probabilities_and_a_beyond_reach_rock_is_not_a_hard_zero():
    from fuzzy import TouchabilitySystem

    system = TouchabilitySystem.default()
    model = UncertaintyModel(along_ground=30.0)
    rocks = [rock_draws(_inputs(1.2, 2.0), rock_rng("s", 1), model=model),
             rock_draws(_inputs(2.31, 5.0), rock_rng("s", 2), model=model)]   # 1 cm beyond a 230 cm reach
    t = tindex_draws(system, np.stack([r.size_cloud_cm2 for r in rocks]), np.stack([r.distance_cm for r in rocks]),
                     np.stack([r.orientation_deg for r in rocks]), np.array([100.0, 100.0]), 230.0)
    assert t.shape == (2, rocks[0].size_cloud_cm2.size)
    assert 0.0 < np.mean(t[1] > 0) < 1.0                       # inside the reach in some draws
    summary = decision_summary(t, 80.0)
    assert summary["p_rank1"].sum() == pytest.approx(1.0)
    assert summary["p_touchable"][0] == pytest.approx(np.mean(t[0] > 80.0))
    assert summary["tindex_interval"][1][1] > 0.0             # the interval reaches inside the reach


@pytest.fixture(scope="module")
def scene_run(tmp_path_factory):
    """One real run of the shipped bench-stereo-a scene (SGBM, segmentation, measurement, scoring)."""
    import datasets
    from pipeline.measurement import measure_targets
    from pipeline.reconstruction import reconstruct
    from pipeline.segmentation import refine_rock_tops, segment_rocks
    from reports.run import DEFAULT_SETTINGS, build_results

    dataset = datasets.load(SCENE)
    rec = reconstruct(dataset)
    rec, segmentation = refine_rock_tops(rec, segment_rocks(rec))
    targets = measure_targets(rec, segmentation)
    settings = {**DEFAULT_SETTINGS}
    return dataset, rec, targets, settings, build_results(dataset, rec, segmentation, targets, settings)


def test_run_adds_the_fields_deterministically_and_keeps_every_other_value(scene_run):
    from reports.atomic import dumps_json
    from reports.results import validate
    from reports.uncertainty import UNCERTAINTY_FIELDS, add_uncertainty

    dataset, rec, targets, settings, plain = scene_run
    first, second = json.loads(dumps_json(plain)), json.loads(dumps_json(plain))
    from fuzzy import TouchabilitySystem

    add_uncertainty(first, dataset, rec, targets, settings, TouchabilitySystem.default())
    add_uncertainty(second, dataset, rec, targets, settings, TouchabilitySystem.default())
    assert dumps_json(first) == dumps_json(second)
    validate(first)
    assert first["targets"], "the scene has scored rocks"
    for before, after in zip(plain["targets"], first["targets"]):
        assert {k: after[k] for k in before} == before          # the old fields keep their values
        assert set(UNCERTAINTY_FIELDS) <= set(after)
        low, high = after["tindex_interval"]
        assert 0.0 <= low <= high <= 100.0
        assert after["size_cm2_interval"][0] < after["size_cm2"] < after["size_cm2_interval"][1]
        assert after["height_cm_interval"][0] <= after["height_cm"] <= after["height_cm_interval"][1]
        assert after["touchable"] == (after["tindex"] > settings["threshold"])   # the paper's rule
    assert sum(t["p_rank1"] for t in first["targets"]) == pytest.approx(1.0, abs=1e-3)


def test_outputs_show_the_intervals(scene_run, tmp_path):
    from reports.ranked_map import draw_ranked_map
    from reports.report_pdf import TABLE_COLUMNS, table_rows
    from reports.summary import CSV_COLUMNS, target_rows, write_csv
    from reports.uncertainty import add_uncertainty

    dataset, rec, targets, settings, plain = scene_run
    from fuzzy import TouchabilitySystem

    results = json.loads(json.dumps(plain))
    add_uncertainty(results, dataset, rec, targets, settings, TouchabilitySystem.default())
    results["targets"][0]["p_touchable"] = 0.5                 # a knife-edge decision
    fig = draw_ranked_map(results)
    rings = [a.get_gid() for a in fig.findobj() if str(a.get_gid()).startswith("uncertain-")]
    assert f"uncertain-{results['targets'][0]['id']}" in rings
    labels = {a.get_gid(): a.get_text() for a in fig.findobj() if str(a.get_gid()).startswith("label-")}
    top = results["targets"][0]
    low, high = top["tindex_interval"]
    assert labels[f"label-{top['id']}"] == f"#1  {top['tindex']:.1f}% [{low:.0f}-{high:.0f}]"
    columns = [key for key, _, _ in TABLE_COLUMNS]
    assert table_rows(results)[0][columns.index("tindex_interval")] == f"{low:.0f}-{high:.0f}"

    class Outcome:
        name, status, error = dataset.name, "done", None

    write_csv(tmp_path / "summary.csv", target_rows([(Outcome, results)]))
    header, first = (tmp_path / "summary.csv").read_text().splitlines()[:2]
    row = dict(zip(header.split(","), first.split(",")))
    assert {"tindex_low", "tindex_high", "p_touchable", "p_rank1", "size_cm2_low"} <= set(CSV_COLUMNS)
    assert float(row["tindex_low"]) == low and float(row["p_touchable"]) == 0.5


def test_results_checker_rejects_a_reversed_interval_and_a_probability_above_one(scene_run):
    from reports.results import ResultsSchemaError, validate

    results = json.loads(json.dumps(scene_run[4]))
    target = results["targets"][0]
    target.update(tindex_interval=[60.0, 40.0], p_touchable=1.5)
    with pytest.raises(ResultsSchemaError, match=r"tindex_interval must be \[low, high\].*p_touchable must be a"):
        validate(results)
    target.update(tindex_interval=[40.0, 60.0], p_touchable=0.5, p_rank1=None)
    validate(results)
