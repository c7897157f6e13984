"""Atomic writes (reports/atomic.py), the results.json checker (reports/results.py) and skip-unchanged keys."""
from __future__ import annotations

import copy
import json

import pytest

from reports.atomic import atomic_path, write_json, write_text
from reports.results import ResultsSchemaError, clean_number, validate


def test_atomic_write_replaces_whole_or_not_at_all(tmp_path):
    target = tmp_path / "results.json"
    write_text(target, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as temporary:
            temporary.write_text("half writ")
            raise RuntimeError("killed mid-write")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]  # the temporary file is gone
    write_json(target, {"b": 1, "a": [1.5]})
    assert target.read_text() == '{\n  "a": [\n    1.5\n  ],\n  "b": 1\n}\n'


def test_atomic_temporary_keeps_the_suffix_and_folder(tmp_path):
    with atomic_path(tmp_path / "sub" / "cloud.ply") as temporary:
        assert temporary.parent == tmp_path / "sub" and temporary.name.endswith(".ply")
        temporary.write_bytes(b"ply")
    assert (tmp_path / "sub" / "cloud.ply").read_bytes() == b"ply"


def test_json_refuses_nan(tmp_path):
    with pytest.raises(ValueError):
        write_json(tmp_path / "x.json", {"v": float("nan")})
    assert not list(tmp_path.iterdir())


def test_clean_number():
    assert clean_number(float("nan")) is None and clean_number(None) is None and clean_number(float("inf")) is None
    assert clean_number(-1e-9) == 0.0 and str(clean_number(-1e-9)) == "0.0"
    assert clean_number(1.234567, 3) == 1.235


def good_results() -> dict:
    target = {"id": 1, "pixel": [10.0, 20.0], "centroid_arm_m": [0.1, 1.2, -0.5], "distance_cm": 130.0,
              "orientation_deg": 4.8, "size_cm2": 300.0, "size_method": "cloud", "size_five_point_cm2": 280.0,
              "size_cloud_cm2": 300.0, "length_cm": 20.0, "width_cm": 15.0, "height_cm": 8.0, "sv": 105.0,
              "tindex": 90.0, "rank": 1, "touchable": True, "in_rigid_workspace": True, "reason": None,
              "touches_border": False, "notes": [], "truth": None}
    second = dict(target, id=2, tindex=30.0, rank=2, touchable=False, size_five_point_cm2=None)
    return {"schema": "touchability.results/1", "dataset": "scene", "arm_reach_m": 2.3, "scored": True,
            "reason": None, "approximate": False, "notes": [], "settings": {"threshold": 80.0, "default_sv": 0.0,
                                                                              "sizing": "cloud"},
            "versions": {}, "segments": [], "targets": [target, second]}


def test_good_results_pass_and_survive_json():
    results = good_results()
    validate(results)
    validate(json.loads(json.dumps(results)))
    results["left_only"] = [{"id": "L1", "pixel": [3.0, 4.0], "area_px": 500, "touches_border": False,
                             "foot_arm_m": [-0.9, 1.2, -0.5], "distance_cm": 157.0, "width_cm": 9.7}]
    validate(results)  # optional, and never ranked: the ranks of the targets are still 1..2


@pytest.mark.parametrize(("break_it", "message"), [
    (lambda r: r["targets"][0].pop("tindex"), "missing"),
    (lambda r: r["targets"][1].update(rank=1), "ranks must be 1..2"),
    (lambda r: r["targets"][1].update(touchable=True), "touchable disagrees"),
    (lambda r: r["targets"][0].update(tindex=130.0), "outside 0..100"),
    (lambda r: r["targets"][0].update(size_cm2=280.0), "not the cloud size"),
    (lambda r: r["targets"][0].update(centroid_arm_m=[0, None, 1]), "centroid_arm_m"),
    (lambda r: r["targets"][0].update(rank=2) or r["targets"][1].update(rank=1), "rank order"),
    (lambda r: r.update(scored=False), "scored is false"),
    (lambda r: r.pop("settings"), "missing top-level"),
    (lambda r: r.update(left_only={"id": "L1"}), "left_only must be a list"),
    (lambda r: r.update(left_only=[{"id": "L1", "pixel": [3.0, 4.0], "area_px": 500}]), r"left_only\[0\]: missing"),
])
def test_broken_results_are_named(break_it, message):
    results = copy.deepcopy(good_results())
    break_it(results)
    with pytest.raises(ResultsSchemaError, match=message):
        validate(results)


def test_unscored_dataset_needs_a_reason():
    results = dict(good_results(), scored=False, targets=[], arm_reach_m=None, reason="no [arm] section")
    validate(results)
