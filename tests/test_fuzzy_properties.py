"""Property tests of the shipped system (hypothesis; 13,500 examples in all, vectorised evaluator).

Each monotonicity example evaluates a whole sorted sweep of one input with the others drawn, so one example
checks many ordered pairs.
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fuzzy import FuzzyInputWarning, TouchabilitySystem

FIS = TouchabilitySystem.default()
REACHES = st.sampled_from([230.0, 100.0])
SIZE = st.floats(0.0, 2500.0)
ORIENT = st.floats(-90.0, 90.0)
SV = st.floats(0.0, 9999.0)
SV_INFORMATIVE = st.floats(0.0, 160.0)
SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow])
# The shipped system is additive (product AND, sum accumulation, tiny equal rule weights; see rules.toml's
# why_monotonicity for the proof): the index is monotone up to floating-point round-off.
MONOTONE_TOLERANCE = 1e-6   # points of TIndex

def tindex(size, distance_frac, orientation, sv, reach):
    return FIS.evaluate(size, np.asarray(distance_frac) * reach, orientation, sv, reach_cm=reach)


@settings(max_examples=3000, **SETTINGS)
@given(size=SIZE, d=st.floats(0.0, 1.0), o=ORIENT, sv=SV, reach=REACHES)
def test_tindex_within_0_100_and_no_exception(size, d, o, sv, reach):
    with warnings.catch_warnings():
        warnings.simplefilter("error")           # inside the universes: no warning either
        t = float(tindex(size, d, o, sv, reach))
    assert 0.0 <= t <= 100.0


@settings(max_examples=1500, **SETTINGS)
@given(size=st.sampled_from([0.0, 2500.0]) | SIZE, d=st.sampled_from([0.0, 1.0]) | st.floats(0, 1),
       o=st.sampled_from([-90.0, 0.0, 90.0]) | ORIENT, sv=st.sampled_from([0.0, 9999.0]) | SV, reach=REACHES)
def test_universe_edges(size, d, o, sv, reach):
    t = float(tindex(size, d, o, sv, reach))
    assert 0.0 <= t <= 100.0


@settings(max_examples=1000, **SETTINGS)
@given(size=st.floats(-1e6, 1e6), d=st.floats(0, 3.0), o=st.floats(-360, 360), sv=st.floats(0, 1e6),
       reach=REACHES)
def test_anywhere_outside_no_exception_but_warnings(size, d, o, sv, reach):
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always", FuzzyInputWarning)
        if size < 0:
            with pytest.raises(ValueError):
                tindex(size, d, o, sv, reach)
            return
        t = float(tindex(size, d, o, sv, reach))
    assert 0.0 <= t <= 100.0
    if d > 1.0:
        assert t == 0.0


@settings(max_examples=2000, **SETTINGS)
@given(size=SIZE, d=st.floats(0.0, 1.0), o=st.floats(0.0, 90.0), sv=SV_INFORMATIVE, reach=REACHES)
def test_symmetric_in_orientation(size, d, o, sv, reach):
    a, b = tindex(size, d, [o, -o], sv, reach)
    assert abs(a - b) <= 1e-9


def largest_drop(name, size, d, o, sv, reach, n=81):
    """The largest fall of the index along a sorted sweep of one input (orientation and distance: a rise as they
    grow): max over i < j of t_i - t_j, 0 for a monotone sweep. Each sweep also holds the sets' breakpoints."""
    values = {"sv": np.linspace(0, 160, n), "size": np.linspace(0, 1600, n), "orientation": np.linspace(0, 90, n),
              "distance": np.linspace(0, 1, n)}
    args = {"size": size, "d": d, "o": o, "sv": sv}
    key = {"sv": "sv", "size": "size", "orientation": "o", "distance": "d"}[name]
    args[key] = values[name]
    t = tindex(args["size"], args["d"], args["o"], args["sv"], reach)
    if name in ("orientation", "distance"):
        t = -t
    return float(np.max(np.maximum.accumulate(t) - t))


@settings(max_examples=1500, **SETTINGS)
@given(size=SIZE, d=st.floats(0.0, 1.0), o=ORIENT, reach=REACHES)
def test_non_decreasing_in_sv(size, d, o, reach):
    assert largest_drop("sv", size, d, o, None, reach) <= MONOTONE_TOLERANCE


@settings(max_examples=1500, **SETTINGS)
@given(d=st.floats(0.0, 1.0), o=ORIENT, sv=SV_INFORMATIVE, reach=REACHES)
def test_non_decreasing_in_size(d, o, sv, reach):
    assert largest_drop("size", None, d, o, sv, reach) <= MONOTONE_TOLERANCE


@settings(max_examples=1500, **SETTINGS)
@given(size=SIZE, d=st.floats(0.0, 1.0), sv=SV_INFORMATIVE, reach=REACHES)
def test_non_increasing_in_abs_orientation(size, d, sv, reach):
    assert largest_drop("orientation", size, d, None, sv, reach) <= MONOTONE_TOLERANCE


@settings(max_examples=1000, **SETTINGS)
@given(size=SIZE, o=ORIENT, sv=SV_INFORMATIVE, reach=REACHES)
def test_non_increasing_in_distance(size, o, sv, reach):
    assert largest_drop("distance", size, None, o, sv, reach) <= MONOTONE_TOLERANCE


@settings(max_examples=500, **SETTINGS)
@given(size=SIZE, d=st.floats(0.0, 1.0), o=ORIENT, sv=SV_INFORMATIVE, reach=REACHES,
       which=st.sampled_from(["sv", "size", "orientation", "distance"]), step=st.floats(1e-6, 1.0))
def test_monotone_on_tiny_steps(size, d, o, sv, reach, which, step):
    """Pairs a hair apart, where a grid sweep would step over a local dip."""
    a = {"size": size, "d": d, "o": abs(o), "sv": sv}
    b = dict(a)
    key = {"sv": "sv", "size": "size", "orientation": "o", "distance": "d"}[which]
    scale = {"sv": 160.0, "size": 1600.0, "orientation": 90.0, "distance": 1.0}[which]
    b[key] = min(a[key] + step * scale * 1e-3, {"sv": 9999.0, "size": 2500.0, "orientation": 90.0, "distance": 1.0}[which])
    ta = float(tindex(a["size"], a["d"], a["o"], a["sv"], reach))
    tb = float(tindex(b["size"], b["d"], b["o"], b["sv"], reach))
    if which in ("sv", "size"):
        assert tb >= ta - MONOTONE_TOLERANCE
    else:
        assert tb <= ta + MONOTONE_TOLERANCE


def test_rule_tables_are_ordered():
    """What monotonicity needs of the rule base (and what it can have): no general rule concludes less than its
    neighbour with a smaller size, a lower SV, a worse orientation or a farther distance."""
    spec = FIS.spec
    out = spec.output.term_names
    cons = {}
    for r in spec.rules:
        if len(r.antecedents) == 4:
            a = dict(r.antecedents)
            cons[(a["size"], a["sv"], a["orientation"], a["distance"])] = out.index(r.consequent)
    assert len(cons) == 72
    order = [["MEDIUM", "BIG"], ["MEDIUM", "HIGH"], list(spec.input("orientation").term_names)[::-1],
             ["FAR", "MEDIUM", "NEAR"]]
    for key, k in cons.items():
        for i, seq in enumerate(order):
            j = seq.index(key[i])
            if j + 1 < len(seq):
                better = list(key)
                better[i] = seq[j + 1]
                assert cons[tuple(better)] >= k, (key, tuple(better))
