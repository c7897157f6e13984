"""fuzzy/calibrate.py fits the model the engine runs, and what it writes reads back as the shipped file."""
from __future__ import annotations

import tomllib

import numpy as np

from fuzzy import TouchabilitySystem
from fuzzy.calibrate import additive, order_ok, read_params, read_table, read_targets, render
from fuzzy.model import spec_from_toml_dict
from fuzzy.system import DEFAULT_RULES


def _z(params):
    return np.concatenate(params)


def test_calibration_model_equals_the_engine_on_the_papers_tables():
    table, params = read_table(DEFAULT_RULES), read_params(DEFAULT_RULES)
    assert order_ok(table)
    rows = read_targets()
    x = [np.array([r[k] for r in rows]) for k in (2, 3, 4, 5)]
    fitted = additive(_z(params), table, *x)
    fis = TouchabilitySystem.default()
    engine = np.array([float(fis.evaluate(r[2], r[3] * r[7], r[4], r[5], reach_cm=r[7])) for r in rows])
    assert np.max(np.abs(fitted - engine)) < 1e-3


def test_calibration_model_equals_the_engine_anywhere():
    table, params = read_table(DEFAULT_RULES), read_params(DEFAULT_RULES)
    rng = np.random.default_rng(2)
    x = [rng.uniform(0, 2500, 400), rng.uniform(0, 1, 400), rng.uniform(-90, 90, 400), rng.uniform(0, 200, 400)]
    fis = TouchabilitySystem.default()
    engine = fis.evaluate(x[0], x[1] * 230.0, x[2], x[3], reach_cm=230.0)
    assert np.max(np.abs(additive(_z(params), table, *x) - engine)) < 1e-3


def test_rendering_the_shipped_numbers_gives_the_shipped_system():
    table, params = read_table(DEFAULT_RULES), read_params(DEFAULT_RULES)
    again = spec_from_toml_dict(tomllib.loads(render(table, params, "re-rendered")))
    shipped = TouchabilitySystem.default().spec
    assert again.rules == shipped.rules
    for a, b in zip((*again.inputs, again.output), (*shipped.inputs, shipped.output)):
        assert [t.points for t in a.terms] == [t.points for t in b.terms]
    assert (again.and_method, again.accumulation, again.rule_weight) == \
        (shipped.and_method, shipped.accumulation, shipped.rule_weight)
