"""Benchmark "fuzzy_study": the full sensitivity study and the rule-learning targets of issue 26, in one run.

1. `touchability fis study` with its defaults (20 variants; 10,000 random targets, seed 26; the rendered scenes
   run into reports/out/bench/study/scenes; 200 sweeps, 20 for the scikit-fuzzy variants): the files go to
   reports/out/bench/study/, the headline figures (tau, flips, monotonicity per variant) into the result.
2. `fuzzy.learn` on the shipped system's own outputs (the study's random distribution, reach 230 cm): 2,000
   targets -> share of the 72 consequents recovered (target >= 95 %) and the largest TIndex difference on 10,000
   fresh targets (target <= 2 points); with 5-point label noise over 10 draws (target >= 85 %), beside the ceiling
   (`fuzzy.learn.ceiling`: each cell learned with the other 71 told); from ranks only
   (scenes of 8 targets); and the cells the paper's 13 rows leave undetermined.

Measures the TIndex stage's tooling (images -> reconstruction -> segmentation -> measurement -> TIndex -> reports);
the figures: docs/notes/fuzzy-design.md.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parents[2] / "reports" / "out" / "bench" / "study"


def _targets(n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 1200, n), rng.uniform(0, 230, n), rng.uniform(-90, 90, n), rng.uniform(0, 160, n)


def learning(noise_seed: int = 100, draws: int = 10) -> dict:
    """The learning figures; the noisy labels use noise seeds noise_seed .. noise_seed + draws - 1 (the bench's
    100-109 check the learner; 200-219 are the draws its estimator was chosen on: fuzzy-design.md 10)."""
    from fuzzy import TouchabilitySystem
    from fuzzy.learn import Loss, build_problem, ceiling, identifiability, learn, scene_ranks, table_levels
    from reports.fis_study import paper_targets

    fis = TouchabilitySystem.default()
    x = _targets(2000, 1)
    y = fis.evaluate(*x)
    problem = build_problem(fis.spec, *x, 230.0)
    truth = table_levels(problem, fis.spec)
    fresh = build_problem(fis.spec, *_targets(10_000, 99), 230.0)
    table = learn(problem, Loss("tindex", y))
    noisy, ceilings = [], []
    for k in range(draws):
        loss = Loss("tindex", y + np.random.default_rng(noise_seed + k).normal(0, 5, len(y)))
        noisy.append(float(np.mean(learn(problem, loss) == truth)))
        ceilings.append(ceiling(problem, loss, truth))   # the same draw, every other cell told
    scene = np.arange(len(y)) // 8
    rank = scene_ranks(y, scene)
    ranked = learn(problem, Loss("rank", rank, scene=scene))
    from scipy.stats import kendalltau

    papers = paper_targets()
    pp = build_problem(fis.spec, np.concatenate([p.size for p in papers]),
                       np.concatenate([p.distance for p in papers]), np.concatenate([p.orientation for p in papers]),
                       np.concatenate([p.sv for p in papers]), np.concatenate([p.reach for p in papers]))
    published = np.concatenate([p.published for p in papers])
    paper_table = learn(pp, Loss("tindex", published))
    return {
        "clean_recovered": float(np.mean(table == truth)),
        "clean_fresh_max_diff": float(np.max(np.abs(fresh.predict(table) - fresh.predict(truth)))),
        "noise5_recovered_mean": float(np.mean(noisy)), "noise5_recovered_min": float(np.min(noisy)),
        "noise5_recovered_max": float(np.max(noisy)),
        "noise5_ceiling_mean": float(np.mean(ceilings)), "noise5_ceiling_min": float(np.min(ceilings)),
        "noise5_ceiling_max": float(np.max(ceilings)),
        "ranks_recovered": float(np.mean(ranked == truth)),
        "ranks_fresh_tau": float(kendalltau(fresh.predict(ranked), fresh.predict(truth)).statistic),
        "paper_cells_determined": int(np.sum(identifiability(pp, paper_table) >= 0.5)),
        "paper_cells_equal_shipped": int(np.sum(paper_table == table_levels(pp, fis.spec))),
        "targets_met": {"clean >= 95 %": bool(np.mean(table == truth) >= 0.95),
                        "fresh <= 2 points": bool(np.max(np.abs(fresh.predict(table) - fresh.predict(truth))) <= 2),
                        f"noise5 >= 85 % (mean of {draws} draws)": bool(np.mean(noisy) >= 0.85)},
    }


def run() -> dict:
    from reports.cli import main

    code = main(["fis", "study", "--out", str(OUT), "--no-progress"])
    if code != 0:
        raise RuntimeError(f"fis study exited {code}")
    study = json.loads((OUT / "study.json").read_text())
    rows = {r["variant"]: {k: r.get(k) for k in ("engine", "random_tau", "random_flips", "scenes_tau",
                                                 "scenes_flips", "table3_max_error", "table4_max_error",
                                                 "monotonicity_max")} for r in study["rows"]}
    return {"study": rows, "answer": study["answer"], "learning": learning()}
