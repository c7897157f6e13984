"""The world bench's own bookkeeping (reports/benchmarks/rocks_world.py): seeds, halves, groups, scene kinds."""
from __future__ import annotations

import pytest

from reports.benchmarks import rocks_world


def test_seeds_and_halves(monkeypatch):
    monkeypatch.delenv("TOUCHABILITY_WORLD_SCENES", raising=False)
    assert rocks_world.world_seeds() == list(range(120))
    monkeypatch.setenv("TOUCHABILITY_WORLD_SCENES", "12")
    seeds = rocks_world.world_seeds()
    assert seeds == list(range(12))
    assert [rocks_world.half_of(s) for s in seeds].count("checking") == 6
    assert rocks_world.half_of(0) == "tuning" and rocks_world.half_of(7) == "checking"
    for bad in ("x", "1", "-3"):
        monkeypatch.setenv("TOUCHABILITY_WORLD_SCENES", bad)
        with pytest.raises(ValueError):
            rocks_world.world_seeds()


def _row(truth_area, cloud_area, cut=False):
    return {"truth_area_cm2": truth_area, "truth_distance_cm": 100.0, "truth_orientation_deg": 0.0,
            "cloud_area_cm2": cloud_area, "cloud_distance_cm": 100.5, "cloud_orientation_deg": 0.1,
            "five_point_area_cm2": cloud_area * 1.2, "five_point_distance_cm": 101.0,
            "five_point_orientation_deg": 0.2, "cut": cut,
            "cloud_centroid_error_cm": 1.0, "five_point_centroid_error_cm": 3.0}


def test_groups_split_recall_and_sizing_by_family_range_and_visibility():
    rocks = [
        {"family": "tabular", "in_reach": True, "both": True, "found": True, "found_ranged": True,
         "row": _row(100.0, 110.0)},
        {"family": "tabular", "in_reach": True, "both": True, "found": True, "found_ranged": True,
         "row": _row(100.0, 50.0, cut=True)},
        {"family": "angular", "in_reach": False, "both": False, "found": True, "found_ranged": False, "row": None},
        {"family": "angular", "in_reach": False, "both": True, "found": False, "found_ranged": False, "row": None},
    ]
    for rock in rocks:
        rock["past_range"] = False
    past = {"family": "rounded", "in_reach": False, "both": True, "found": False, "found_ranged": False, "row": None,
            "past_range": True}
    groups = rocks_world._groups(rocks + [past])
    assert groups["range:past_analysed_range"]["truth_rocks"] == 1  # counted apart, in no other group
    pooled = groups["pooled"]
    assert pooled["truth_rocks"] == 4 and pooled["recall"] == 0.75 and pooled["recall_ranged"] == 0.5
    tabular = groups["family:tabular"]
    assert tabular["cloud"]["n_area"] == 2 and tabular["cloud_uncut"]["n_area"] == 1
    assert tabular["cloud_uncut"]["area_abs_rel_error_median"] == pytest.approx(0.1)
    assert tabular["cloud"]["centroid_error_cm_median"] == 1.0
    assert tabular["five_point"]["centroid_error_cm_median"] == 3.0
    assert groups["family:rounded"]["truth_rocks"] == 0 and groups["family:rounded"]["recall"] is None
    assert groups["visibility:left_only"]["recall"] == 1.0 and groups["visibility:left_only"]["recall_ranged"] == 0.0
    assert groups["target:beyond_both"]["truth_rocks"] == 1 and groups["target:beyond_both"]["recall"] == 0.0
    assert groups["target:in_reach_both"]["recall"] == 1.0
    assert groups["target:in_reach_both:tabular"]["truth_rocks"] == 2
    assert groups["target:in_reach_both:angular"]["truth_rocks"] == 0


def test_scene_kind():
    base = {"support": "terrain", "clutter": [], "horizon": False}
    assert rocks_world.scene_kind(base) == "plain"
    assert rocks_world.scene_kind({**base, "horizon": True}) == "horizon"
    assert rocks_world.scene_kind({**base, "clutter": ["arm", "wheel"]}) == "wheel+arm"
    assert rocks_world.scene_kind({**base, "support": "tray", "clutter": ["tray", "floor"]}) == "tray"
