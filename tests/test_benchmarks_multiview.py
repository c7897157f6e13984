"""The multi-view bench's bookkeeping (reports/benchmarks/multiview.py): seeds, bootstrap intervals, verdicts."""
from __future__ import annotations

import numpy as np
import pytest

from reports.benchmarks import multiview


def test_checking_seeds_keep_the_first_three_and_never_meet_the_tuning_seeds():
    assert multiview.CHECKING_SEEDS[:3] == multiview.FIRST_CHECKING_SEEDS == (402, 404, 406)
    assert not set(multiview.CHECKING_SEEDS) & set(multiview.TUNING_SEEDS)
    assert len(set(multiview.CHECKING_SEEDS)) == len(multiview.CHECKING_SEEDS)
    assert multiview.CHECKING_SEEDS[:6] == multiview.FIRST_SIX_CHECKING_SEEDS == (402, 404, 406, 408, 410, 412)
    assert len(multiview.CHECKING_SEEDS) == 12


def test_the_checking_seeds_added_on_2026_12_25_meet_no_other_bench_s_scene():
    """430-440 even: no seed of the rocks, uncertainty, placement or pds benches' rendered scenes, nor of a shipped
    scene. 412, of the six before them, is also a held-out stereo scene's (rocks, uncertainty tuning): kept."""
    import tomllib
    from pathlib import Path

    from reports.benchmarks import pds, placement, rocks, uncertainty

    rendered = Path(__file__).resolve().parents[1] / "datasets" / "rendered"
    shipped = {tomllib.loads(path.read_text())["render"]["seed"] for path in rendered.glob("*/dataset.toml")}
    others = ({seed for _, seed, _, _ in (*rocks.HELD_OUT_SCENES, *placement.TUNING_RENDERED, *placement.CHECKING,
                                          *pds.RENDERED_TUNING, *pds.RENDERED_CHECKING)}
              | set(uncertainty.TUNING_SEEDS) | set(uncertainty.CHECKING_SEEDS) | shipped)
    assert shipped and 414 in others and 416 in others
    added = set(multiview.CHECKING_SEEDS) - set(multiview.FIRST_SIX_CHECKING_SEEDS)
    assert added == {430, 432, 434, 436, 438, 440}
    assert not added & others and not added & set(multiview.TUNING_SEEDS)
    assert set(multiview.CHECKING_SEEDS) & others == {412}


def test_identical_values_give_a_zero_width_interval():
    for statistic in ("median", "p90"):
        assert multiview.bootstrap_interval(np.full(12, 4.5), statistic) == {"low": 4.5, "high": 4.5}


def test_a_known_sample_s_median_and_p90_lie_inside_their_intervals():
    values = np.random.default_rng(3).lognormal(1.5, 0.8, 40)
    for statistic, figure in (("median", np.median(values)), ("p90", np.percentile(values, 90))):
        interval = multiview.bootstrap_interval(values, statistic)
        assert interval["low"] < figure < interval["high"]
        assert values.min() <= interval["low"] and interval["high"] <= values.max()
        assert multiview.bootstrap_interval(values, statistic) == interval  # a fixed seed: the same interval
    assert multiview.bootstrap_interval(values[:2], "median") is None  # too few for an interval
    with_nan = np.append(values, [np.nan, np.inf])
    assert multiview.bootstrap_interval(with_nan, "median") == multiview.bootstrap_interval(values, "median")


def test_a_wider_sample_gives_a_wider_p90_interval_than_a_tight_one():
    rng = np.random.default_rng(5)
    tight, wide = rng.normal(10.0, 0.5, 30), rng.normal(10.0, 5.0, 30)
    width = [(i["high"] - i["low"]) for i in (multiview.bootstrap_interval(v, "p90") for v in (tight, wide))]
    assert width[0] < width[1]


@pytest.mark.parametrize("low, high, verdict", [(3.0, 14.0, "met"), (3.0, 15.0, "met"), (15.5, 30.0, "not met"),
                                                (10.0, 20.0, "unresolved"), (15.0, 20.0, "unresolved")])
def test_the_verdict_reads_the_whole_interval(low, high, verdict):
    assert multiview.verdict({"low": low, "high": high}, 15.0) == verdict
    assert multiview.verdict(None, 15.0) == "unresolved"


def _result(errors_pct, found, truth_rocks):
    rows = [{"cloud_area_cm2": 100.0 * (1 + e / 100.0), "truth_area_cm2": 100.0, "cloud_centroid_error_cm": 0.5}
            for e in errors_pct]
    return {"rows": rows, "found": found, "truth_rocks": truth_rocks, "true_detections": found, "targets": found,
            "left_only": 0}


def test_the_pool_gives_intervals_and_verdicts_for_the_route_s_targets():
    results = [_result([1.0, -2.0, 3.0, 4.0], 4, 4), _result([5.0, -2.5, 30.0, 2.0], 4, 5)]
    known = multiview._pool(results, "known_poses")
    assert known["recall"] == pytest.approx(8 / 9) and known["footprint_rocks"] == 8
    assert known["footprint_median_pct"] == pytest.approx(2.75)
    interval = known["footprint_median_ci95"]
    assert interval["low"] <= known["footprint_median_pct"] <= interval["high"]
    assert known["footprint_median_target"] == {"limit_pct": 6.0, "verdict": "met"}
    assert known["footprint_p90_target"]["limit_pct"] == 15.0
    sfm = multiview._pool(results, "sfm")
    assert "footprint_p90_target" not in sfm and sfm["footprint_median_target"]["limit_pct"] == 8.0
    assert "footprint_median_target" not in multiview._pool(results, "reference_pair_stereo")
