"""`touchability score`: the shipped paper tables, and bad CSVs (exit 2, the row and column named)."""
from __future__ import annotations

import csv
import io
from pathlib import Path

import pytest

from reports.cli import main

PAPER = Path(__file__).resolve().parents[1] / "datasets" / "paper"


def run(capsys, *args):
    code = main(["score", *map(str, args)])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_score_table1_to_stdout(capsys):
    code, out, _ = run(capsys, PAPER / "table1.csv", "--reach-cm", 230)
    assert code == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    assert list(rows[0]) == ["id", "size_cm2", "orientation_deg", "distance_cm", "sv", "paper_tindex", "tindex",
                             "rank", "touchable", "reason"]
    assert [int(r["rank"]) for r in rows] == [5, 7, 8, 2, 4, 9, 1, 3, 6]
    for r in rows:
        assert abs(float(r["tindex"]) - float(r["paper_tindex"])) <= 2.0
        assert r["touchable"] == ("yes" if float(r["tindex"]) > 80 else "no")


def test_score_table4_to_file(capsys, tmp_path):
    out = tmp_path / "scored.csv"
    code, stdout, err = run(capsys, PAPER / "table4.csv", "--reach-cm", 100, "-o", out)
    assert code == 0 and stdout == "" and "1 touchable" in err
    rows = list(csv.DictReader(out.open()))
    assert [r["touchable"] for r in rows] == ["yes", "no", "no", "no"]
    assert [r for r in tmp_path.iterdir()] == [out]          # no temporary file left behind


def test_threshold_changes_touchable(capsys):
    code, out, _ = run(capsys, PAPER / "table1.csv", "--threshold", 50)
    rows = list(csv.DictReader(io.StringIO(out)))
    assert sum(r["touchable"] == "yes" for r in rows) == 4


@pytest.mark.parametrize("content, expected", [
    ("id,size_cm2,orientation_deg,distance_cm,sv\n1,100,0,50,80\n2,abc,0,50,80\n", "row 3, column size_cm2"),
    ("id,size_cm2,orientation_deg,distance_cm,sv\n1,100,0,nan,80\n", "row 2, column distance_cm"),
    ("id,size_cm2,orientation_deg,distance_cm,sv\n1,100,0,50,-3\n", "row 2, column sv"),
    ("id,size_cm2,orientation_deg,distance_cm\n1,100,0,50\n", "missing column(s) sv"),
    ("id,size_cm2,orientation_deg,distance_cm,sv\n1,100,0,50\n", "row 2"),
    ("id,size_cm2,orientation_deg,distance_cm,sv\n", "no targets"),
    ("id,size_cm2,orientation_deg,distance_cm,sv\n1,1,0,5,8\n1,2,0,5,8\n", "id '1' appears more than once"),
])
def test_bad_csv_exits_2_naming_row_and_column(capsys, tmp_path, content, expected):
    path = tmp_path / "targets.csv"
    path.write_text(content)
    out_path = tmp_path / "out.csv"
    code, out, err = run(capsys, path, "-o", out_path)
    assert code == 2
    assert err.startswith("touchability: error: ") and expected in err and str(path) in err
    assert not out_path.exists()


def test_bad_options_exit_2(capsys, tmp_path):
    assert run(capsys, PAPER / "table1.csv", "--reach-cm", 0)[0] == 2
    assert run(capsys, PAPER / "table1.csv", "--threshold", 120)[0] == 2
    assert run(capsys, tmp_path / "missing.csv")[0] == 2


def test_beyond_reach_and_clipping_reported(capsys, tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("id,size_cm2,orientation_deg,distance_cm,sv\nfar,600,0,300,120\nwide,600,-140,100,120\n")
    code, out, err = run(capsys, path)
    assert code == 0
    rows = {r["id"]: r for r in csv.DictReader(io.StringIO(out))}
    assert rows["far"]["tindex"] == "0.00" and rows["far"]["reason"] == "beyond reach"
    assert "orientation_deg clipped" in rows["wide"]["reason"]
    assert "warning" in err and "'wide'" in err


def test_a_reader_that_stops_early_gets_no_traceback(tmp_path):
    """`touchability fis import F | head -1`: the reader is gone while the rules are printed. Here the pipe has
    no reader at all from the start, so the first write already fails (no race with the reader)."""
    import os
    import subprocess
    import sys

    fis = tmp_path / "system.fis"
    assert main(["fis", "export", "-o", str(fis)]) == 0
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        done = subprocess.run([sys.executable, "-m", "reports.cli", "fis", "import", str(fis)], stdout=write_end,
                              stderr=subprocess.PIPE, cwd=Path(__file__).resolve().parents[1], timeout=120)
    finally:
        os.close(write_end)
    stderr = done.stderr.decode()
    assert "Traceback" not in stderr and "BrokenPipeError" not in stderr, stderr
    assert done.returncode == 1
