"""`touchability score FILE.csv`: the fuzzy Touchability Index of targets listed in a CSV."""
from __future__ import annotations

import csv
import io
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import tyro

REQUIRED = ("id", "size_cm2", "orientation_deg", "distance_cm", "sv")
ADDED = ("tindex", "rank", "touchable", "reason")


@dataclass
class Score:
    """Score targets with the fuzzy Touchability Index (Gui & Shang). The CSV has the columns
    id,size_cm2,orientation_deg,distance_cm,sv (others are passed through); the output adds tindex (%), rank
    (1 = most touchable), touchable (tindex > threshold) and reason (why a target was not scored by the rules
    alone, e.g. 'beyond reach'). Example: touchability score datasets/paper/table1.csv --reach-cm 230
    """

    csv_file: tyro.conf.Positional[Path]
    """Input CSV (e.g. datasets/paper/table1.csv)."""
    reach_cm: float = 230.0
    """Arm reach in cm; the distance sets scale with it and a target beyond it scores 0."""
    threshold: float = 80.0
    """A target is touchable when its TIndex exceeds this (%)."""
    output: Annotated[Path | None, tyro.conf.arg(aliases=["-o"])] = None
    """Write the scored CSV here (atomically) instead of to standard output."""
    rules: Path | None = None
    """Another rule file (.toml, .fis or .fcl) instead of the shipped fuzzy/rules.toml."""

    def run(self) -> int:
        import warnings

        import numpy as np

        from datasets.errors import DatasetError
        from fuzzy import FuzzyInputWarning, TouchabilitySystem

        if not (math.isfinite(self.reach_cm) and self.reach_cm > 0):
            raise DatasetError(self.csv_file, "--reach-cm", f"must be a positive number, got {self.reach_cm}")
        if not (math.isfinite(self.threshold) and 0 <= self.threshold <= 100):
            raise DatasetError(self.csv_file, "--threshold", f"must lie in 0..100, got {self.threshold}")
        header, rows, values = read_targets(self.csv_file)
        fis = TouchabilitySystem.load(self.rules) if self.rules else TouchabilitySystem.default()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", FuzzyInputWarning)
            result = fis.score(values["size_cm2"], values["distance_cm"], values["orientation_deg"], values["sv"],
                               reach_cm=self.reach_cm, threshold=self.threshold, ids=[r["id"] for r in rows])
        for w in caught:
            print(f"touchability: warning: {w.message}", file=sys.stderr)
        out_header = list(header) + [c for c in ADDED if c not in header]
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=out_header, lineterminator="\n")
        writer.writeheader()
        for row, t, rank, touchable, reason in zip(rows, result.tindex, result.rank, result.touchable,
                                                   result.reason):
            writer.writerow({**row, "tindex": f"{float(np.round(t, 2)):.2f}", "rank": int(rank),
                             "touchable": "yes" if touchable else "no", "reason": reason})
        if self.output is None:
            sys.stdout.write(buffer.getvalue())
        else:
            from reports.atomic import write_text

            write_text(self.output, buffer.getvalue())
            print(f"touchability: wrote {self.output} ({len(rows)} targets, "
                  f"{int(result.touchable.sum())} touchable)", file=sys.stderr)
        return 0


def read_targets(path: Path):
    """Rows of a targets CSV, checked: every problem names the row (file line) and the column."""
    import numpy as np

    from datasets.errors import DatasetError

    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:
            text = handle.read()
    except (OSError, UnicodeDecodeError) as error:
        raise DatasetError(path, None, f"cannot read: {getattr(error, 'strerror', None) or error}")
    reader = csv.DictReader(io.StringIO(text))
    header = reader.fieldnames or []
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise DatasetError(path, "header", f"missing column(s) {', '.join(missing)} (need {','.join(REQUIRED)})")
    rows = []
    values = {c: [] for c in REQUIRED[1:]}
    for row in reader:
        line = reader.line_num
        if None in row or any(v is None for v in row.values()):
            raise DatasetError(path, f"row {line}", f"has {len(header)} columns expected, not the same count")
        if not row["id"].strip():
            raise DatasetError(path, f"row {line}, column id", "is empty")
        for column in REQUIRED[1:]:
            raw = row[column].strip()
            try:
                value = float(raw)
            except ValueError:
                raise DatasetError(path, f"row {line}, column {column}", f"{raw!r} is not a number")
            if not math.isfinite(value):
                raise DatasetError(path, f"row {line}, column {column}", f"{raw!r} is not finite")
            if column != "orientation_deg" and value < 0:
                raise DatasetError(path, f"row {line}, column {column}", f"{raw!r} must not be negative")
            values[column].append(value)
        rows.append(row)
    if not rows:
        raise DatasetError(path, None, "no targets (only a header)")
    ids = [r["id"] for r in rows]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise DatasetError(path, "column id", f"id {dup!r} appears more than once")
    return header, rows, {k: np.array(v) for k, v in values.items()}
