"""`touchability fis learn`: rule tables learned from labelled targets (fuzzy/learn.py), checked against the
shipped system that labelled them. The issue's targets with noise and the 10-draw figures: `make bench`
(reports/benchmarks/fuzzy_study.py); docs/notes/fuzzy-design.md has the measured numbers."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from fuzzy import TouchabilitySystem
from fuzzy.calibrate import order_ok as calibrate_order_ok
from fuzzy.learn import (Loss, build_problem, ceiling, identifiability, learn, monotone, order_ok,
                         posterior_marginals, scene_ranks, table_levels, wang_mendel)
from reports.cli import main

ROOT = Path(__file__).resolve().parents[1]


def targets(n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 1200, n), rng.uniform(0, 230, n), rng.uniform(-90, 90, n), rng.uniform(0, 160, n)


@pytest.fixture(scope="module")
def shipped():
    fis = TouchabilitySystem.default()
    x = targets(2000, 1)
    problem = build_problem(fis.spec, *x, 230.0)
    return fis, x, fis.evaluate(*x), problem, table_levels(problem, fis.spec)


def test_the_closed_form_is_the_engine_and_the_order_is_calibrates(shipped):
    fis, x, y, problem, truth = shipped
    assert np.max(np.abs(problem.predict(truth) - y)) < 1e-4
    rng = np.random.default_rng(0)
    for _ in range(200):
        table = rng.integers(0, 7, 72)
        if rng.random() < 0.5:
            table = monotone(problem, table)
        assert order_ok(problem, table) == calibrate_order_ok(table)     # the same constraint, built generically
    assert order_ok(problem, truth) and order_ok(problem, wang_mendel(problem, Loss("tindex", y)))


def test_2000_shipped_targets_give_back_the_shipped_consequents(shipped):
    fis, x, y, problem, truth = shipped
    table = learn(problem, Loss("tindex", y))
    assert np.mean(table == truth) >= 0.95
    fresh = build_problem(fis.spec, *targets(10_000, 99), 230.0)
    assert np.max(np.abs(fresh.predict(table) - fresh.predict(truth))) <= 2.0


def test_noisy_labels_and_ranks_only_recover_most_consequents(shipped):
    fis, x, y, problem, truth = shipped
    noisy = y + np.random.default_rng(101).normal(0, 5, len(y))
    # Measured over the bench's 10 noise draws: 83-92 %, mean 87 % (least squares alone: 76-90 %, mean 83 %; the
    # issue asks 85 %; see fuzzy-design.md 10)
    assert np.mean(learn(problem, Loss("tindex", noisy)) == truth) >= 0.80
    scene = np.arange(len(y)) // 8
    rank = scene_ranks(y, scene)
    table = learn(problem, Loss("rank", rank, scene=scene))
    assert np.mean(table == truth) >= 0.80
    ident = identifiability(problem, truth)
    assert ident.min() > 0.1 and np.median(ident) > 3    # every cell moves some of these samples


def test_the_issues_noisy_label_target_on_the_benchs_ten_draws(shipped):
    # issue 26: with 5-point (sd) label noise, >= 85 % of the 72 consequents right, read as the mean over the
    # bench's 10 noise draws (seeds 100-109; the estimator was chosen on seeds 200-219: fuzzy-design.md 10)
    fis, x, y, problem, truth = shipped
    right = [np.mean(learn(problem, Loss("tindex", y + np.random.default_rng(100 + k).normal(0, 5, len(y))))
                     == truth) for k in range(10)]
    assert np.mean(right) >= 0.85


def test_the_posterior_mode_gets_more_cells_right_than_least_squares_and_keeps_the_order(shipped):
    fis, x, y, problem, truth = shipped
    clean = posterior_marginals(problem, Loss("tindex", y), truth, draws=20)
    assert np.allclose(clean.sum(axis=1), 1) and np.all(clean[np.arange(72), truth] > 0.99)
    # noise seed 210, one of the draws the estimator was chosen on (fuzzy-design.md 10): least squares gets 56 of
    # the 72 cells, the posterior mode 60
    loss = Loss("tindex", y + np.random.default_rng(210).normal(0, 5, len(y)))
    least_squares, mode = learn(problem, loss, draws=0), learn(problem, loss)
    assert loss(problem.predict(least_squares)) < loss(problem.predict(truth))    # below the truth's error already
    assert np.sum(mode == truth) >= np.sum(least_squares == truth) + 3
    assert order_ok(problem, mode)


def test_the_ceiling_is_whole_on_exact_labels_and_falls_with_noise(shipped):
    fis, x, y, problem, truth = shipped
    assert ceiling(problem, Loss("tindex", y), truth) == 1.0       # exact labels pin every fired cell
    rng = np.random.default_rng(7)
    noise = rng.normal(0, 1, len(y))
    mild, strong = (ceiling(problem, Loss("tindex", y + sd * noise), truth) for sd in (5, 20))
    assert strong < mild < 1.0
    # the measured ceiling at 5 points over 10 draws is 85-90 % (fuzzy-design.md): near the issue's 85 % target
    assert 0.75 <= mild <= 0.97


def test_learn_cli_writes_a_rule_file_run_and_score_accept(tmp_path, capsys):
    fis = TouchabilitySystem.default()
    x = targets(400, 5)
    y = fis.evaluate(*x)
    samples = tmp_path / "samples.csv"
    with samples.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["id", "size_cm2", "orientation_deg", "distance_cm", "sv", "tindex"])
        for i, row in enumerate(zip(x[0], x[2], x[1], x[3], y), start=1):
            writer.writerow([i, *(f"{v:.4f}" for v in row)])
    out = tmp_path / "learned.toml"
    assert main(["fis", "learn", str(samples), "-o", str(out), "--folds", "3", "--posterior-draws", "100"]) == 0
    said = capsys.readouterr().out
    text = out.read_text()
    assert text.startswith("# Learned by `touchability fis learn` from samples.csv (400 samples, label tindex)")
    assert "3-fold cross-validated error (seed 0): RMSE" in text and "3-fold" in said
    learned = TouchabilitySystem.load(out)
    assert np.max(np.abs(learned.evaluate(*x) - y)) < 3.0
    assert main(["score", str(ROOT / "datasets" / "paper" / "table1.csv"), "--rules", str(out)]) == 0
    bad = tmp_path / "bad.csv"
    bad.write_text("id,size_cm2,orientation_deg,distance_cm,sv,tindex\n1,300,0,50,80,120\n2,300,0,50,80,50\n")
    assert main(["fis", "learn", str(bad), "-o", str(tmp_path / "x.toml")]) == 2
    assert "row 2, column tindex" in capsys.readouterr().err and not (tmp_path / "x.toml").exists()


def test_the_papers_13_rows_pin_down_few_consequents(capsys, tmp_path):
    paper = ROOT / "datasets" / "paper"
    out = tmp_path / "paper.toml"
    assert main(["fis", "learn", str(paper / "table1.csv"), str(paper / "table4.csv"), "--reach-cm", "230", "100",
                 "-o", str(out)]) == 0
    said = capsys.readouterr().out
    loose = int(said.split("Cells the samples do not pin down")[1].split(":")[1].split(" of ")[0])
    assert 30 <= loose < 72          # most of the 72 cells are not determined by 13 rows
    assert said.count("undetermined: ") == 1


def test_scene_ranks_rank_each_scene_from_its_highest_value():
    ranks = scene_ranks(np.array([10.0, 30.0, 20.0, 5.0, 7.0]), np.array([0, 0, 0, 1, 1]))
    assert ranks.tolist() == [3.0, 1.0, 2.0, 2.0, 1.0]
