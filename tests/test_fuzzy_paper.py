"""The shipped system against the paper's published tables (datasets/paper/*.csv), through TouchabilitySystem."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from fuzzy import TouchabilitySystem

PAPER = Path(__file__).resolve().parents[1] / "datasets" / "paper"
TOLERANCE = 2.0   # points of TIndex (%), the bound


def read(name):
    with open(PAPER / name, newline="") as handle:
        rows = list(csv.DictReader(handle))
    cols = {k: np.array([float(r[k]) for r in rows]) for k in
            ("size_cm2", "distance_cm", "orientation_deg", "sv", "paper_tindex")}
    return [r["id"] for r in rows], cols


@pytest.fixture(scope="module")
def fis():
    return TouchabilitySystem.default()


def score(fis, name, reach):
    ids, c = read(name)
    res = fis.score(c["size_cm2"], c["distance_cm"], c["orientation_deg"], c["sv"], reach_cm=reach, ids=ids)
    return res, c["paper_tindex"]


def test_table3_tindex_within_two_points(fis):
    res, paper = score(fis, "table1.csv", 230.0)
    err = res.tindex - paper
    assert np.all(np.abs(err) <= TOLERANCE), dict(zip(res.ids, np.round(err, 2)))


def test_table3_ranks_equal_the_papers_trank(fis):
    res, paper = score(fis, "table1.csv", 230.0)
    paper_rank = np.argsort(np.argsort(-paper)) + 1
    assert list(res.rank) == list(paper_rank)
    # the paper's TRank column, typed from Table 3
    assert list(paper_rank) == [5, 7, 8, 2, 4, 9, 1, 3, 6]


def test_table4_verdicts_and_values(fis):
    res, paper = score(fis, "table4.csv", 100.0)
    assert list(res.touchable) == [True, False, False, False]
    err = res.tindex - paper
    assert np.all(np.abs(err) <= TOLERANCE), dict(zip(res.ids, np.round(err, 2)))


def test_high_sv_widens_the_reachable_distance(fis):
    """The paper's central idea: near the edge of the reach a high-SV rock outscores an otherwise equal
    medium-SV one, and the distance out to which a rock counts as touchable grows with its SV."""
    for reach in (230.0, 100.0):
        for size in (300.0, 600.0, 900.0):
            for orientation in (0.0, 20.0, -20.0, 35.0):
                medium, high = fis.evaluate(size, 0.97 * reach, orientation, [65.0, 120.0], reach_cm=reach)
                assert high > medium + 5.0, (reach, size, orientation, medium, high)
    d = np.linspace(0.0, 230.0, 461)
    for size, orientation in ((600.0, 5.0), (300.0, 0.0), (900.0, 20.0)):
        for threshold in (65.0, 70.0):
            out_to = [d[fis.evaluate(size, d, orientation, sv) > threshold].max(initial=0.0) for sv in (65.0, 120.0)]
            assert out_to[1] >= out_to[0] + 30.0, (size, orientation, threshold, out_to)
    # at the edge the valuable rock is touchable, the medium one is not
    medium, high = fis.evaluate(600.0, 0.97 * 230.0, 5.0, [65.0, 120.0])
    assert high > 80.0 > medium


def test_same_system_for_both_arms(fis):
    """Distances scale with the reach: the same relative position scores the same on a 2.3 m and a 1 m arm."""
    a = fis.evaluate(600.0, 0.55 * 230.0, 10.0, 105.0, reach_cm=230.0)
    b = fis.evaluate(600.0, 0.55 * 100.0, 10.0, 105.0, reach_cm=100.0)
    assert a == pytest.approx(b, abs=1e-9)
