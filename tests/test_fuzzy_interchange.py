"""MATLAB .fis and IEC 61131-7 FCL: export, import, and a round trip that gives identical outputs."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from fuzzy import FuzzyInputError, TouchabilitySystem
from fuzzy.interchange import read_fcl, read_fis, write_fcl, write_fis
from reports.cli import main


@pytest.fixture(scope="module")
def fis():
    return TouchabilitySystem.default()


def inputs(reach, n=5000, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.uniform(0, 2600, n), rng.uniform(0, reach, n), rng.uniform(-90, 90, n), rng.uniform(0, 300, n))


@pytest.mark.parametrize("fmt", ["fis", "fcl"])
def test_round_trip_gives_identical_outputs(fis, tmp_path, fmt):
    path = tmp_path / f"touchability.{fmt}"
    path.write_text(write_fis(fis.spec) if fmt == "fis" else write_fcl(fis.spec))
    back = TouchabilitySystem.load(path)
    assert len(back.spec.rules) == 74
    assert [v.name for v in back.spec.inputs] == ["size", "distance", "orientation", "sv"]
    assert back.spec.input("distance").scale == "reach"
    for reach in (230.0, 100.0):
        x = inputs(reach)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")     # sizes and SVs beyond the universes are clipped in both
            a = fis.evaluate(*x, reach_cm=reach)
            b = back.evaluate(*x, reach_cm=reach)
        assert np.max(np.abs(a - b)) < 1e-9
    # and the sampled membership functions are the same arrays
    for va, vb in zip(fis.scaled_spec(230.0).inputs, back.scaled_spec(230.0).inputs):
        assert np.allclose(va.sampled(), vb.sampled(), atol=1e-12, rtol=0)


def test_fis_is_matlab_shaped(fis):
    text = write_fis(fis.spec, reach_cm=100.0)
    assert text.startswith("[System]\nName='touchability'\nType='mamdani'")
    # the shipped operators: product AND, sum accumulation, one small weight on every rule
    for token in ("DefuzzMethod='centroid'", "ImpMethod='min'", "AndMethod='prod'", "AggMethod='sum'",
                  "% touchability-accumulation: strength-sum"):
        assert token in text
    assert "Range=[0 100]" in text          # distance in cm for a 1 m arm
    good = next(t for t in fis.spec.input("orientation").terms if t.name == "GOOD").triangle
    assert f"MF2='GOOD_neg':'trimf',[{-good[2]:g} {-good[1]:g} 0]" in text
    rules = text.split("[Rules]\n")[1].strip().splitlines()
    # each rule on a two-sided orientation set is written for both signs
    assert len(rules) == 2 + 4 * 3 * (1 + 2 * 5)
    assert all(r.endswith(f"({fis.spec.rule_weight:g}) : 1") for r in rules)


def test_fcl_is_an_iec_function_block(fis):
    text = write_fcl(fis.spec)
    for token in ("FUNCTION_BLOCK touchability", "VAR_INPUT", "FUZZIFY orientation", "DEFUZZIFY tindex",
                  "METHOD : COG;", "AND : PROD;", "ACCU : BSUM;", "END_FUNCTION_BLOCK",
                  f"RULE 73 : IF size IS SMALL THEN tindex IS VERYLOW WITH {fis.spec.rule_weight:g};"):
        assert token in text
    assert text.count("RULE ") == 74


def test_bad_files_are_clear_errors(tmp_path):
    bad = tmp_path / "x.fis"
    bad.write_text("[System]\nName='x'\nAndMethod='bounded'\n")
    with pytest.raises(FuzzyInputError, match="AndMethod"):
        read_fis(bad)
    bad = tmp_path / "x.fcl"
    bad.write_text("FUNCTION_BLOCK x\nEND_FUNCTION_BLOCK\n")
    with pytest.raises(FuzzyInputError):
        read_fcl(bad)


def test_old_kind_files_keep_their_operators(fis):
    """A min / max / weight-1 system (what files without operator lines mean) reads back as such, and the
    shipped operators survive both formats."""
    from dataclasses import replace

    classic = replace(fis.spec, and_method="min", accumulation="max", rule_weight=1.0)
    for back in (read_fis(write_fis(classic)), read_fcl(write_fcl(classic))):
        assert (back.and_method, back.accumulation, back.rule_weight) == ("min", "max", 1.0)
    for back in (read_fis(write_fis(fis.spec)), read_fcl(write_fcl(fis.spec))):
        assert (back.and_method, back.accumulation, back.rule_weight) == ("product", "sum", fis.spec.rule_weight)
    old_fcl = write_fcl(classic).replace("    AND : MIN;\n", "").replace("    ACCU : MAX;\n", "")
    assert read_fcl(old_fcl).accumulation == "max"
    mixed = write_fis(fis.spec).replace(f"({fis.spec.rule_weight:g}) : 1", "(0.5) : 1", 1)
    with pytest.raises(FuzzyInputError, match="weights"):
        read_fis(mixed)


def test_cli_export_import_convert_evaluate(tmp_path, capsys, fis):
    fis_path = tmp_path / "t.fis"
    assert main(["fis", "export", "--format", "fis", "-o", str(fis_path)]) == 0
    assert fis_path.read_text() == write_fis(fis.spec)
    fcl_path = tmp_path / "t.fcl"
    assert main(["fis", "import", str(fis_path), "--convert-to", "fcl", "-o", str(fcl_path)]) == 0
    assert read_fcl(fcl_path).rules == read_fcl(write_fcl(fis.spec)).rules
    capsys.readouterr()
    assert main(["fis", "import", str(fcl_path), "--evaluate", "600", "148", "5", "105"]) == 0
    value = float(capsys.readouterr().out)
    assert value == pytest.approx(float(fis.evaluate(600, 148, 5, 105)), abs=1e-4)
    assert main(["fis", "import", str(fcl_path)]) == 0
    listing = capsys.readouterr().out
    assert "74 rules" in listing and "IF size IS SMALL THEN tindex IS VERYLOW" in listing
    assert main(["fis", "import", str(tmp_path / "missing.fis")]) == 2
    assert "no such file" in capsys.readouterr().err
