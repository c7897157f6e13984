"""Offline calibration of the breakpoints in fuzzy/rules.toml against the paper's Tables 3 and 4.

    python -m fuzzy.calibrate [--rules fuzzy/rules.toml] [--write] [--maxiter N] [--seed S]

What is calibrated (everything else in the rule file is fixed by the paper's text or by design):
- size: SMALL's foot, MEDIUM's left foot and peak, BIG's peak (MEDIUM's right foot);
- SV: LOW's plateau end and foot, MEDIUM's left foot and peak, HIGH's peak;
- distance (fractions of the reach): NEAR's plateau end, MEDIUM's peak, FAR's peak;
- output: the peaks of LOW..HIGH (interior terms a Ruspini partition), VERYLOW's foot, VERYHIGH's foot.

Objective (scipy least squares, trust region, inside a box that keeps the breakpoints ordered; --restarts adds
random starts in the box): the errors of the 13 published TIndex values (Table 3's 9 rocks at reach 230 cm,
Table 4's 4 at 100 cm) computed with the shipped vectorised evaluator, hinge terms that keep Table 3's order (its
TRank) and Table 4's verdicts (rock 1 > 80 %, the others not), and, with --mono-weight > 0, the worst decrease of
the index along SV, size and |orientation| sweeps over a grid of the other inputs. During the search the output
vertices may fall between grid points (the evaluator then integrates the triangles themselves, within ~1e-3 %);
the result is rounded to each universe's grid, evaluated exactly, printed and, with --write, written into the
rule file's `triangle = [...]` lines (the rest of the file, its reasoning included, is left as it is). The rule
tables are not fitted: they are designed by hand (see their `why`).
"""
from __future__ import annotations

import argparse
import copy
import csv
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from fuzzy.model import spec_from_toml_dict
from fuzzy.vectorised import VectorisedSystem

HERE = Path(__file__).resolve().parent
TABLES = ((HERE.parent / "datasets" / "paper" / "table1.csv", 230.0), (HERE.parent / "datasets" / "paper" / "table4.csv", 100.0))

# (path into the TOML dict, index in the triangle) for each parameter; a parameter may set several vertices.
PARAMETERS = {
    "size.small_foot": [("size", "SMALL", 2)],
    "size.medium_left": [("size", "MEDIUM", 0)],
    "size.medium_peak": [("size", "MEDIUM", 1), ("size", "BIG", 0)],
    "size.big_peak": [("size", "MEDIUM", 2), ("size", "BIG", 1), ("size", "BIG", 2)],
    "sv.low_plateau": [("sv", "LOW", 0), ("sv", "LOW", 1)],
    "sv.low_foot": [("sv", "LOW", 2)],
    "sv.medium_left": [("sv", "MEDIUM", 0)],
    "sv.medium_peak": [("sv", "MEDIUM", 1), ("sv", "HIGH", 0)],
    "sv.high_peak": [("sv", "MEDIUM", 2), ("sv", "HIGH", 1), ("sv", "HIGH", 2)],
    "distance.near_plateau": [("distance", "NEAR", 0), ("distance", "NEAR", 1), ("distance", "MEDIUM", 0)],
    "distance.medium_peak": [("distance", "NEAR", 2), ("distance", "MEDIUM", 1), ("distance", "FAR", 0)],
    "distance.far_peak": [("distance", "MEDIUM", 2), ("distance", "FAR", 1), ("distance", "FAR", 2)],
    "tindex.verylow_foot": [("tindex", "VERYLOW", 2)],
    "tindex.low_peak": [("tindex", "LOW", 1), ("tindex", "MEDIUMLOW", 0)],
    "tindex.mediumlow_peak": [("tindex", "LOW", 2), ("tindex", "MEDIUMLOW", 1), ("tindex", "MEDIUM", 0)],
    "tindex.medium_peak": [("tindex", "MEDIUMLOW", 2), ("tindex", "MEDIUM", 1), ("tindex", "MEDIUMHIGH", 0)],
    "tindex.mediumhigh_peak": [("tindex", "MEDIUM", 2), ("tindex", "MEDIUMHIGH", 1), ("tindex", "HIGH", 0)],
    "tindex.high_peak": [("tindex", "MEDIUMHIGH", 2), ("tindex", "HIGH", 1)],
    "tindex.high_foot": [("tindex", "HIGH", 2)],
    "tindex.veryhigh_foot": [("tindex", "VERYHIGH", 0)],
}
# Search box of each parameter: disjoint where two breakpoints must stay ordered.
BOUNDS = {
    "size.small_foot": (120, 400), "size.medium_left": (30, 119), "size.medium_peak": (121, 320),
    "size.big_peak": (321, 700),
    "sv.low_plateau": (0, 35), "sv.low_foot": (36, 75), "sv.medium_left": (0, 35), "sv.medium_peak": (36, 90),
    "sv.high_peak": (91, 130),
    "distance.near_plateau": (0.0, 0.44), "distance.medium_peak": (0.45, 0.8), "distance.far_peak": (0.81, 1.0),
    "tindex.verylow_foot": (15, 29.9), "tindex.low_peak": (30, 38), "tindex.mediumlow_peak": (39, 48),
    "tindex.medium_peak": (49, 60), "tindex.mediumhigh_peak": (61, 75), "tindex.high_peak": (76, 89),
    "tindex.high_foot": (90, 100), "tindex.veryhigh_foot": (89.5, 99),
}
# Grid resolution of each variable's breakpoints (the universe grids of rules.toml).
RESOLUTION = {"size": 1.0, "sv": 0.1, "distance": 0.001, "tindex": 0.1}


def _terms(data: dict, var: str) -> list[dict]:
    if var == "tindex":
        return data["output"]["tindex"]["terms"]
    return data["inputs"][var]["terms"]


def get_vector(data: dict) -> np.ndarray:
    out = []
    for name, targets in PARAMETERS.items():
        var, term, i = targets[0]
        entry = next(t for t in _terms(data, var) if t["name"] == term)
        out.append(float(entry["triangle"][i]))
    return np.array(out)


def set_vector(data: dict, x: np.ndarray, rounded: bool = False) -> dict:
    data = copy.deepcopy(data)
    for value, (name, targets) in zip(x, PARAMETERS.items()):
        for var, term, i in targets:
            if rounded:
                step = RESOLUTION[var]
                value = round(round(value / step) * step, 6)
            entry = next(t for t in _terms(data, var) if t["name"] == term)
            tri = list(entry["triangle"])
            tri[i] = float(value)
            entry["triangle"] = tri
    return data


def write_triangles(text: str, data: dict) -> str:
    """The rule file's text with every calibrated triangle replaced in place (comments and layout kept)."""
    import re

    for name, targets in PARAMETERS.items():
        for var, term, _ in targets:
            entry = next(t for t in _terms(data, var) if t["name"] == term)
            section = "output.tindex" if var == "tindex" else f"inputs.{var}"
            pattern = re.compile(r"(\[\[" + re.escape(section) + r"\.terms\]\]\s*\nname = \"" + re.escape(term) +
                                 r"\"\s*\ntriangle = )\[[^\]]*\]")
            new = "[" + ", ".join(f"{float(v):g}" if float(v) != int(v) else f"{float(v):.1f}"
                                  for v in entry["triangle"]) + "]"
            text, count = pattern.subn(lambda m: m.group(1) + new, text)
            if count != 1:
                raise SystemExit(f"cannot find the triangle of {section}.{term} in the rule file")
    return text


def read_targets():
    rows = []
    for path, reach in TABLES:
        with open(path, newline="") as handle:
            for r in csv.DictReader(handle):
                rows.append((path.name, int(r["id"]), float(r["size_cm2"]), float(r["distance_cm"]),
                             float(r["orientation_deg"]), float(r["sv"]), float(r["paper_tindex"]), reach))
    return rows


def evaluate_targets(data: dict, rows, exact: bool = False) -> np.ndarray:
    spec = spec_from_toml_dict(data)
    out = np.empty(len(rows))
    for reach in sorted({r[7] for r in rows}):
        idx = [i for i, r in enumerate(rows) if r[7] == reach]
        system = VectorisedSystem(spec.scaled(reach), threads=1, vertices_on_grid=exact)
        if system.triangles is None:
            raise ValueError("output partition outside the closed form (vertices off the grid or overlapping)")
        cols = [np.array([rows[i][k] for i in idx]) for k in (2, 3, 4, 5)]
        t, _ = system.evaluate(*cols)
        out[idx] = t
    return out


def monotonicity_grid(n_sweep: int = 41):
    """Sweeps for the monotonicity check: (other inputs grid, sweep values) per swept input."""
    sizes = np.array([20, 80, 150, 220, 300, 400, 500, 650, 900, 1500.0])
    dists = np.linspace(0.0, 1.0, 9)             # fractions of the reach
    orients = np.array([0, 10, 20, 30, 40, 50, 60, 70, 80, 90.0])
    svs = np.array([10, 30, 45, 60, 75, 90, 105, 120, 200.0])
    return {
        "sv": (np.linspace(0, 150, n_sweep), np.array(np.meshgrid(sizes, dists, orients, indexing="ij")).reshape(3, -1)),
        "size": (np.linspace(0, 1000, n_sweep), np.array(np.meshgrid(dists, orients, svs, indexing="ij")).reshape(3, -1)),
        "orientation": (np.linspace(0, 90, n_sweep), np.array(np.meshgrid(sizes, dists, svs, indexing="ij")).reshape(3, -1)),
    }


def monotonicity_violation(data: dict, grid=None, reach: float = 230.0, exact: bool = False) -> dict:
    """Largest and summed decrease of TIndex along each sweep (orientation: increase with |angle|)."""
    grid = grid or monotonicity_grid()
    system = VectorisedSystem(spec_from_toml_dict(data).scaled(reach), threads=1, vertices_on_grid=exact)
    result = {}
    for name, (sweep, others) in grid.items():
        m = others.shape[1]
        s = np.repeat(sweep[None, :], m, axis=0)
        if name == "sv":
            args = (others[0][:, None] + 0 * s, others[1][:, None] * reach + 0 * s, others[2][:, None] + 0 * s, s)
        elif name == "size":
            args = (s, others[0][:, None] * reach + 0 * s, others[1][:, None] + 0 * s, others[2][:, None] + 0 * s)
        else:
            args = (others[0][:, None] + 0 * s, others[1][:, None] * reach + 0 * s, s, others[2][:, None] + 0 * s)
        t, _ = system.evaluate(*(a.ravel() for a in args))
        t = t.reshape(m, len(sweep))
        d = np.diff(t, axis=1)
        if name == "orientation":
            d = -d
        bad = np.clip(-d, 0, None)
        result[name] = (float(bad.max()), float(bad.sum()))
    return result


def residual_factory(base: dict, rows, order_pairs, grid, mono_weight: float):
    paper = np.array([r[6] for r in rows])
    t4 = [(i, r[1]) for i, r in enumerate(rows) if r[0] == "table4.csv"]

    def residuals(x):
        data = set_vector(base, x)
        try:
            t = evaluate_targets(data, rows)
            mono = monotonicity_violation(data, grid) if mono_weight > 0 else {}
        except Exception:
            return np.full(2 * len(rows) + len(order_pairs) + len(t4) + 3, 100.0)
        res = list(t - paper)
        res += [5.0 * max(0.0, abs(e) - 1.5) for e in t - paper]   # the bound the tests check is 2 points
        res += [20.0 * max(0.0, t[lo] - t[hi] + 0.3) for hi, lo in order_pairs]   # Table 3 order, 0.3 margin
        res += [7.0 * (max(0.0, 82.0 - t[i]) if rock == 1 else max(0.0, t[i] - 78.0)) for i, rock in t4]
        # the worst decrease along each input (and a little of their sum, so that the search sees every one)
        for name in ("sv", "size", "orientation"):
            worst, total = mono.get(name, (0.0, 0.0))
            res.append(np.sqrt(mono_weight) * (worst + 0.01 * total))
        return np.array(res)

    return residuals


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fuzzy.calibrate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rules", type=Path, default=HERE / "rules.toml")
    parser.add_argument("--write", action="store_true", help="write the calibrated breakpoints into the rule file")
    parser.add_argument("--maxiter", type=int, default=3000)
    parser.add_argument("--restarts", type=int, default=0, help="extra starts drawn uniformly in the box")
    parser.add_argument("--seed", type=int, default=0, help="seed of the restarts")
    parser.add_argument("--mono-weight", type=float, default=0.0,
                        help="weight of the squared worst monotonicity violation (per input) against the squared table errors")
    args = parser.parse_args(argv)
    from scipy.optimize import least_squares

    base = tomllib.loads(args.rules.read_text())
    rows = read_targets()
    t3 = [i for i, r in enumerate(rows) if r[0] == "table1.csv"]
    by_paper = sorted(t3, key=lambda i: -rows[i][6])
    order_pairs = list(zip(by_paper[:-1], by_paper[1:]))
    grid = monotonicity_grid(21)
    residuals = residual_factory(base, rows, order_pairs, grid, args.mono_weight)
    x0 = get_vector(base)
    lo = np.array([BOUNDS[k][0] for k in PARAMETERS], dtype=float)
    hi = np.array([BOUNDS[k][1] for k in PARAMETERS], dtype=float)
    x0 = np.clip(x0, lo, hi)
    started = time.perf_counter()
    print(f"start: cost {0.5 * np.sum(residuals(x0) ** 2):.3f}", flush=True)
    rng = np.random.default_rng(args.seed)
    starts = [x0] + [lo + rng.random(len(lo)) * (hi - lo) for _ in range(args.restarts)]
    res = None
    for n, start in enumerate(starts):
        trial = least_squares(residuals, start, bounds=(lo, hi), x_scale=(hi - lo) / 10, diff_step=1e-3,
                              max_nfev=args.maxiter, verbose=0)
        print(f"  start {n}: cost {trial.cost:.3f}", flush=True)
        if res is None or trial.cost < res.cost:
            res = trial
    fitted = set_vector(base, res.x, rounded=True)
    t = evaluate_targets(fitted, rows, exact=True)
    print(f"done in {time.perf_counter() - started:.0f} s ({res.nfev} evaluations): cost "
          f"{0.5 * np.sum(residuals(get_vector(fitted)) ** 2):.3f}")
    for r, value in zip(rows, t):
        print(f"  {r[0]} rock {r[1]}: {value:6.2f}  paper {r[6]:6.2f}  error {value - r[6]:+.2f}")
    print("  max |error|:", round(float(np.max(np.abs(t - np.array([r[6] for r in rows])))), 3))
    print("  monotonicity (max decrease, summed) on the fine grid:", monotonicity_violation(fitted, exact=True))
    for name, value in zip(PARAMETERS, get_vector(fitted)):
        print(f"  {name} = {value:g}")
    if args.write:
        args.rules.write_text(write_triangles(args.rules.read_text(), fitted))
        print(f"wrote {args.rules}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
