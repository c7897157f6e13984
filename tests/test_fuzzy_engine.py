"""The vectorised evaluator equals scikit-fuzzy's ControlSystemSimulation; edges and errors are defined."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from fuzzy import FuzzyInputError, FuzzyInputWarning, TouchabilitySystem
from fuzzy.model import Rule
from fuzzy.vectorised import VectorisedSystem, _centroid_closed_form, _centroid_on_grid


@pytest.fixture(scope="session")
def fis():
    return TouchabilitySystem.default()


@pytest.fixture(scope="session")
def control_230(fis):
    return fis.control_system(230.0)     # built once per session (seconds)


def random_inputs(n, reach, seed):
    rng = np.random.default_rng(seed)
    return (rng.uniform(0, 1200, n), rng.uniform(0, reach, n), rng.uniform(-90, 90, n), rng.uniform(0, 160, n))


def test_control_system_is_the_papers_structure(fis, control_230):
    labels = sorted(a.label for a in control_230.antecedents)
    assert labels == ["distance", "orientation", "size", "sv"]
    assert [c.label for c in control_230.consequents] == ["tindex"]
    assert next(control_230.consequents).defuzzify_method == "centroid"
    assert len(list(control_230.rules)) == 74
    assert len(fis.spec.rules) == 74
    specific = [r for r in fis.spec.rules if len(r.antecedents) == 1]
    assert sorted(r.antecedents for r in specific) == [(("size", "SMALL"),), (("sv", "LOW"),)]
    assert all(r.consequent == "VERYLOW" for r in specific)
    general = {tuple(t for _, t in sorted(r.antecedents)) for r in fis.spec.rules if len(r.antecedents) == 4}
    assert len(general) == 72


def test_vectorised_equals_skfuzzy_array_mode(fis, control_230):
    x = random_inputs(300, 230.0, seed=11)
    # edges of the universes too
    edges = (np.array([0, 2500, 150, 301]), np.array([0, 230, 115, 229.9]), np.array([-90, 90, 0, -15]),
             np.array([0, 9999, 20, 130]))
    x = tuple(np.concatenate([a, b]) for a, b in zip(x, edges))
    ref = fis.evaluate_skfuzzy(*x, reach_cm=230.0)
    ours = fis.evaluate(*x, reach_cm=230.0)
    assert np.max(np.abs(ref - ours)) < 1e-6


def test_vectorised_equals_skfuzzy_one_at_a_time_other_reach(fis):
    from skfuzzy import control as ctrl

    sim = ctrl.ControlSystemSimulation(fis.control_system(100.0))
    x = random_inputs(12, 100.0, seed=5)
    ours = fis.evaluate(*x, reach_cm=100.0)
    for i in range(12):
        for name, values in zip(("size", "distance", "orientation", "sv"), x):
            sim.input[name] = float(values[i])
        sim.compute()
        assert abs(sim.output["tindex"] - ours[i]) < 1e-6


def test_control_system_uses_the_rule_files_operators(fis, control_230):
    """Product AND, sum accumulation and the shared small weight reach scikit-fuzzy (rules.toml [system])."""
    assert (fis.spec.and_method, fis.spec.accumulation) == ("product", "sum")
    assert 0 < fis.spec.rule_weight <= 1e-6
    rules = list(control_230.rules)
    assert all(r.and_func is np.multiply for r in rules)
    assert all(c.weight == fis.spec.rule_weight for r in rules for c in r.consequent)
    out = next(control_230.consequents)
    assert out.accumulation_method(np.array([0.25]), np.array([0.5]))[0] == 0.75


def test_index_is_the_additive_model(fis):
    """TIndex = sum_k s_k c_k / sum_k s_k (s_k: summed product strengths of the rules concluding set k, c_k its
    centre), computed here from the sampled memberships alone; the clip's h(2-h) leaves ~1e-4 points."""
    spec = fis.scaled_spec(230.0)
    x = random_inputs(500, 230.0, seed=5)
    centres = np.array([t.triangle[1] for t in spec.output.terms])
    mu = {v.name: [np.interp(xi, v.grid(), v.sampled()[:, k]) for k in range(len(v.terms))]
          for v, xi in zip(spec.inputs, x)}
    s = np.zeros((len(centres), len(x[0])))
    for rule in spec.rules:
        w = np.ones(len(x[0]))
        for v, t in rule.antecedents:
            w = w * mu[v][spec.input(v).term_index(t)]
        s[spec.output.term_index(rule.consequent)] += w
    additive = (s * centres[:, None]).sum(0) / s.sum(0)
    assert np.max(np.abs(fis.evaluate(*x, reach_cm=230.0) - additive)) < 1e-3


def test_closed_form_equals_the_grid_port_on_random_cuts(fis):
    system = fis.compiled(230.0)
    rng = np.random.default_rng(3)
    cuts = rng.uniform(0, 1, (7, 400)) * (rng.uniform(size=(7, 400)) < 0.6)
    cuts[:, :5] = [[1e-9], [0.5], [0.5], [1.0], [0.0], [1e-3], [1.0]]
    cuts[:, 5:10] *= 1e-6     # the shipped cuts: strengths times the 1e-6 rule weight
    cuts = cuts[:, cuts.max(axis=0) > 0]
    a, _ = _centroid_closed_form(cuts, system.triangles, system.out_grid)
    b, _ = _centroid_on_grid(cuts, system.out_grid, system.out_sampled)
    tiny = np.zeros(cuts.shape[1], dtype=bool)
    tiny[5:10] = True
    assert np.max(np.abs(a - b)[~tiny]) < 1e-9
    # tiny cuts: the grid port places each cut crossing to ulp(x) ~ 1e-14, as skfuzzy does (see why_rule_weight)
    assert np.max(np.abs(a - b)[tiny]) < 1e-7


def test_scalar_and_array_shapes(fis):
    t = fis.evaluate(600, 100, 5, 105)
    assert t.shape == ()
    t = fis.evaluate(np.full((2, 3), 600.0), 100, 5, 105)
    assert t.shape == (2, 3) and np.all(t == t.flat[0])


def test_beyond_reach_is_zero_with_a_reason(fis):
    res = fis.score([600, 600], [229.0, 460.0], [0, 0], [120, 120], reach_cm=230.0, ids=["a", "b"])
    assert res.tindex[1] == 0.0 and res.reason[1] == "beyond reach"
    assert res.tindex[0] > 80 and res.reason[0] == ""
    assert list(res.rank) == [1, 2] and list(res.touchable) == [True, False]


def test_outside_universe_is_clipped_with_a_warning(fis):
    with pytest.warns(FuzzyInputWarning, match="size_cm2 outside its universe"):
        big = fis.evaluate(10000.0, 100, 5, 105)
    assert big == pytest.approx(fis.evaluate(2500.0, 100, 5, 105), abs=1e-12)
    with pytest.warns(FuzzyInputWarning, match="orientation_deg"):
        side = fis.evaluate(600.0, 100, -120.0, 105)
    assert side == pytest.approx(fis.evaluate(600.0, 100, -90.0, 105), abs=1e-12)


@pytest.mark.parametrize("field, values, message", [
    ("size", (np.nan, 100, 0, 100), "size_cm2 is nan"),
    ("distance", (100, np.inf, 0, 100), "distance_cm is inf"),
    ("size", (-1, 100, 0, 100), "size_cm2 is -1.0"),
    ("sv", (100, 100, 0, -5), "sv is -5.0"),
])
def test_bad_values_name_the_target_and_field(fis, field, values, message):
    with pytest.raises(FuzzyInputError, match=message) as info:
        fis.score(*[[1.0, v] for v in values], ids=["r1", "r2"])
    assert "target 'r2'" in str(info.value)
    with pytest.raises(FuzzyInputError, match="target index 0"):
        fis.evaluate(*values)


def test_no_rule_fired_gives_the_documented_default(fis):
    """A rule base with holes (here: only one rule) fires nothing for most inputs: skfuzzy drops the output,
    this system returns the rule file's default with a warning and a reason."""
    from dataclasses import replace

    spec = replace(fis.spec, rules=(Rule(antecedents=(("size", "BIG"), ("sv", "HIGH")), consequent="VERYHIGH"),))
    holes = TouchabilitySystem(spec)
    with pytest.warns(FuzzyInputWarning, match="no rule fired"):
        res = holes.score([50.0, 900.0], [50.0, 50.0], [0.0, 0.0], [10.0, 130.0])
    assert res.tindex[0] == spec.no_rule_fired_tindex and res.reason[0] == "no rule fired"
    assert res.tindex[1] > 90
    # what scikit-fuzzy does with the same batch
    with pytest.raises(FuzzyInputError, match="no output"):
        holes.evaluate_skfuzzy([50.0, 900.0], [50.0, 50.0], [0.0, 0.0], [10.0, 130.0])


def test_bad_reach(fis):
    with pytest.raises(FuzzyInputError, match="reach_cm"):
        fis.evaluate(100, 10, 0, 50, reach_cm=0.0)


def test_rule_file_errors_are_clear(tmp_path):
    bad = tmp_path / "rules.toml"
    bad.write_text("[system]\nname = 'x'\n")
    with pytest.raises(FuzzyInputError, match="rule file lacks"):
        TouchabilitySystem.load(bad)
    with pytest.raises(FuzzyInputError, match="unknown rule file type"):
        TouchabilitySystem.load(tmp_path / "rules.json")


def test_grid_fallback_for_other_output_partitions(fis):
    """An output partition outside the closed form (vertices off the grid) uses the direct port: still exact."""
    from dataclasses import replace

    from fuzzy.model import Term

    out = fis.spec.output
    terms = list(out.terms)
    terms[3] = Term(name=terms[3].name, points=((41.03, 0.0), (55.01, 1.0), (69.97, 0.0)))
    spec = replace(fis.spec, output=replace(out, terms=tuple(terms)))
    odd = TouchabilitySystem(spec)
    assert odd.compiled(230.0).triangles is None
    x = random_inputs(40, 230.0, seed=8)
    assert np.max(np.abs(odd.evaluate(*x) - odd.evaluate_skfuzzy(*x))) < 1e-6
