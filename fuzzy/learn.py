"""Rule bases learned from labelled targets (the paper's second open question): `touchability fis learn`.

The structure is a base rule file's (default the shipped one): its variables, membership functions, its fixed
rules (the two specific ones) and the cells of its rule tables. What is learned is the consequent of every cell
(the 72 general rules). The base must be additive (AND product, accumulation sum, a tiny rule weight; the
shipped file is), so the index is the closed form fuzzy/calibrate.py fits:
TIndex = (sum_fixed w a c + sum_cells W a_cell c_cell) / (sum_fixed w a + sum_cells W a_cell), W a cell's
product firing, a and c its output set's area and centroid. Changing one cell changes that sum by one column.

1. Wang-Mendel (1992): each sample votes for the cell it fires most, with the output set whose centroid is nearest
   its label (a touchable / rank label is first turned into a rough index), weighted by that firing; the
   heaviest vote wins; cells nobody voted for start at the middle set; the table is then made monotone (the floor
   of the mean of its monotone majorant and minorant).
2. fuzzy.calibrate's consequent search: coordinate moves, one cell to each other set in turn, kept if the loss
   falls, over tables that keep the order (never lower for a bigger size or a higher SV, never higher for a worse
   orientation or a farther rock: a move that would break it carries the cells above or below it along).
3. `tindex` labels only: that least-squares table (the most probable whole table under Gaussian noise) starts a
   Gibbs sampler of the posterior over ordered tables, and each cell takes its most probable set (the estimator
   of the most cells right: it differs from least squares on the cells the labels pin down weakly).

Losses: `tindex` labels: mean squared error; `touchable`: squared hinge 2 points either side of the threshold;
`rank` (per scene, 1 = best): the mean over ordered pairs within a scene of a sigmoid (2 points wide) of how far
the pair is out of order (bounded, so an index that ranks nothing, a constant, scores 0.5 and is not a minimum). `cross_validate`
gives the k-fold error; `identifiability` how far each cell moves the samples' index (under 0.5 points: the
samples do not pin it down); `ceiling` the share of cells a learner told all the others would get right. Beside the flow's TIndex stage; the figures: docs/notes/fuzzy-design.md.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fuzzy.errors import FuzzyInputError
from fuzzy.model import SystemSpec
from fuzzy.vectorised import VectorisedSystem

DIRECTION = {"size": +1, "sv": +1, "orientation": -1, "distance": -1}   # +1: a later term is never lower
HINGE = 2.0
RANK_SCALE = 2.0       # points: the rank loss's sigmoid width
POSTERIOR_DRAWS = 500  # Gibbs passes of `posterior_marginals` (the marginals settle by then: fuzzy-design.md 10)


@dataclass
class Problem:
    """The samples' cell firings and what is fixed, for one base system."""
    firing: np.ndarray        # (N, C) product firing of each cell
    fixed_num: np.ndarray     # (N,) sum over the fixed rules of w a c
    fixed_den: np.ndarray     # (N,) sum over the fixed rules of w a
    ac: np.ndarray            # (K,) area x centroid of each output level (levels sorted by centroid)
    a: np.ndarray             # (K,) area
    levels: tuple[str, ...]   # output term of each level
    cells: list[tuple[int, str, str]]     # (rule table index, row term, column term)
    above: list[np.ndarray]   # per cell, the cells that must never be lower (transitively)
    below: list[np.ndarray]
    adjacent: np.ndarray      # (P, 2) cells one term apart in one variable (the smoothness penalty's pairs)

    def predict(self, table: np.ndarray, rows=slice(None)) -> np.ndarray:
        f = self.firing[rows]
        return (self.fixed_num[rows] + f @ self.ac[table]) / (self.fixed_den[rows] + f @ self.a[table])


def _check_additive(spec: SystemSpec) -> None:
    if spec.and_method != "product" or spec.accumulation != "sum" or spec.rule_weight > 1e-3 \
            or spec.defuzzify != "centroid":
        raise FuzzyInputError("fis learn needs an additive base rule file (and_method product, accumulation sum, "
                              "rule_weight <= 1e-3, centroid), as the shipped one is")


def table_cells(spec: SystemSpec) -> list[tuple[int, str, str, tuple]]:
    """(table index, row term, column term, antecedents) of every rule-table cell of a TOML-made spec."""
    cells = []
    for k, table in enumerate(spec.meta.get("rule_tables", [])):
        fixed = tuple(table["fixed"].items())
        for row_term in table["table"]:
            for col_term in table["column_terms"]:
                cells.append((k, row_term, col_term, fixed + ((table["rows"], row_term), (table["columns"], col_term))))
    if not cells:
        raise FuzzyInputError("fis learn: the base rule file has no [[rule_tables]] to learn")
    return cells


def build_problem(spec: SystemSpec, size, distance, orientation, sv, reach_cm) -> Problem:
    """Firings of `spec`'s cells and fixed rules at the samples (arrays; reach_cm a scalar or one per sample)."""
    _check_additive(spec)
    x = [np.asarray(v, dtype=np.float64).ravel() for v in (size, distance, orientation, sv)]
    reach = np.broadcast_to(np.asarray(reach_cm, dtype=np.float64), x[0].shape)
    cells = table_cells(spec)
    keys = {c[3] for c in cells}
    fixed_rules = [r for r in spec.rules if tuple(r.antecedents) not in keys]
    grid = spec.output.grid()
    sampled = spec.output.sampled()
    area = np.trapezoid(sampled, grid, axis=0)
    centroid = np.trapezoid(sampled * grid[:, None], grid, axis=0) / area
    order = np.argsort(centroid, kind="stable")
    n, c = len(x[0]), len(cells)
    firing, fixed_num, fixed_den = np.zeros((n, c)), np.zeros(n), np.zeros(n)
    names = [v.name for v in spec.inputs]
    for r in np.unique(reach):
        sel = reach == r
        engine = VectorisedSystem(spec.scaled(float(r)))
        mu = {name: table.fuzzify(np.clip(v[sel], *var.universe))
              for name, table, v, var in zip(names, engine.inputs, x, engine.spec.inputs)}
        strength = lambda ants: np.prod([mu[v][spec.input(v).term_index(t)] for v, t in ants], axis=0)
        for j, cell in enumerate(cells):
            firing[sel, j] = strength(cell[3])
        for rule in fixed_rules:
            k = spec.output.term_index(rule.consequent)
            w = strength(rule.antecedents)
            fixed_num[sel] += w * area[k] * centroid[k]
            fixed_den[sel] += w * area[k]
    above, below, adjacent = _order(spec, cells)
    return Problem(firing, fixed_num, fixed_den, (area * centroid)[order], area[order],
                   tuple(spec.output.terms[k].name for k in order), [c[:3] for c in cells], above, below, adjacent)


def _order(spec, cells):
    """Transitive order between cells: cells one term apart in one variable, by DIRECTION."""
    n = len(cells)
    le = np.eye(n, dtype=bool)          # le[i, j]: table[i] <= table[j] required
    pairs = []
    ants = [dict(c[3]) for c in cells]
    for i in range(n):
        for j in range(n):
            diff = [v for v in ants[i] if ants[i][v] != ants[j].get(v)]
            if len(diff) != 1 or set(ants[i]) != set(ants[j]) or diff[0] not in DIRECTION:
                continue
            v = diff[0]
            step = spec.input(v).term_index(ants[j][v]) - spec.input(v).term_index(ants[i][v])
            if step == 1:
                pairs.append((i, j))
                if DIRECTION[v] > 0:
                    le[i, j] = True
                else:
                    le[j, i] = True
    for k in range(n):                  # transitive closure
        le |= le[:, [k]] & le[[k], :]
    return ([np.flatnonzero(le[i]) for i in range(n)], [np.flatnonzero(le[:, i]) for i in range(n)],
            np.array(pairs, dtype=np.intp).reshape(-1, 2))


def order_ok(problem: Problem, table: np.ndarray) -> bool:
    return all(np.all(table[problem.above[i]] >= table[i]) for i in range(len(table)))


def monotone(problem: Problem, table: np.ndarray) -> np.ndarray:
    """The floor of the mean of the table's monotone majorant and minorant (a table that keeps the order)."""
    major = np.array([table[problem.below[i]].max() for i in range(len(table))])
    minor = np.array([table[problem.above[i]].min() for i in range(len(table))])
    return (major + minor) // 2


def _move(problem: Problem, table: np.ndarray, i: int, value: int) -> np.ndarray:
    out = table.copy()
    if value > table[i]:
        out[problem.above[i]] = np.maximum(out[problem.above[i]], value)
    else:
        out[problem.below[i]] = np.minimum(out[problem.below[i]], value)
    return out


class Loss:
    """The loss of predictions t for one kind of label (see the module docstring); rows: the samples used."""

    def __init__(self, kind: str, y: np.ndarray, threshold: float = 80.0, scene=None):
        if kind not in ("tindex", "touchable", "rank"):
            raise FuzzyInputError(f"unknown label kind {kind!r} (tindex, touchable, rank)")
        self.kind, self.y, self.threshold = kind, np.asarray(y, dtype=np.float64), threshold
        self.scene = None if scene is None else np.asarray(scene)

    def subset(self, rows: np.ndarray) -> "Loss":
        return Loss(self.kind, self.y[rows], self.threshold, None if self.scene is None else self.scene[rows])

    def pairs(self):
        if not hasattr(self, "_pairs"):
            better, worse = [], []
            for s in np.unique(self.scene):
                idx = np.flatnonzero(self.scene == s)
                a, b = np.meshgrid(idx, idx, indexing="ij")
                keep = self.y[a] < self.y[b]            # a ranked before b
                better.append(a[keep])
                worse.append(b[keep])
            self._pairs = (np.concatenate(better), np.concatenate(worse))
        return self._pairs

    def __call__(self, t: np.ndarray) -> float:
        if self.kind == "tindex":
            return float(np.mean((t - self.y) ** 2))
        if self.kind == "touchable":
            yes = self.y > 0.5
            miss = np.where(yes, np.maximum(0, self.threshold + HINGE - t), np.maximum(0, t - self.threshold + HINGE))
            return float(np.mean(miss ** 2))
        a, b = self.pairs()     # a smooth count of the pairs out of order (a constant index scores 0.5)
        return float(np.mean(0.5 * (1 + np.tanh(0.5 * (t[b] - t[a]) / RANK_SCALE)))) if len(a) else 0.0

    def proxy(self) -> np.ndarray:
        """A rough index for Wang-Mendel's votes."""
        if self.kind == "tindex":
            return self.y
        if self.kind == "touchable":
            return np.where(self.y > 0.5, self.threshold + 10.0, self.threshold - 30.0)
        out = np.empty(len(self.y))
        for s in np.unique(self.scene):
            idx = np.flatnonzero(self.scene == s)
            r = np.argsort(np.argsort(self.y[idx]))
            out[idx] = 95.0 - 85.0 * r / max(len(idx) - 1, 1)
        return out


def scene_ranks(values: np.ndarray, scene: np.ndarray) -> np.ndarray:
    """(N,) rank of each value within its scene, 1 = the highest: the `rank` labels an expert gives per scene."""
    values, scene = np.asarray(values), np.asarray(scene)
    rank = np.empty(len(values))
    for s in np.unique(scene):
        idx = np.flatnonzero(scene == s)
        rank[idx] = np.argsort(np.argsort(-values[idx])) + 1
    return rank


def wang_mendel(problem: Problem, loss: Loss) -> np.ndarray:
    """The Wang-Mendel table (levels), made monotone."""
    centres = problem.ac / problem.a
    y = loss.proxy()
    c = problem.firing.shape[1]
    best = np.argmax(problem.firing, axis=1)
    degree = problem.firing[np.arange(len(y)), best]
    vote = np.argmin(np.abs(y[:, None] - centres[None, :]), axis=1)
    table = np.full(c, len(centres) // 2)
    strongest = np.zeros(c)
    for n in np.argsort(degree, kind="stable"):        # the heaviest vote last, so it wins
        if degree[n] > 0:
            table[best[n]], strongest[best[n]] = vote[n], degree[n]
    return monotone(problem, table)


def roughness(problem: Problem, table: np.ndarray) -> float:
    """Mean squared difference (points^2) of the output centroids of neighbouring cells."""
    centres = problem.ac / problem.a
    i, j = problem.adjacent.T
    return float(np.mean((centres[table[i]] - centres[table[j]]) ** 2)) if len(i) else 0.0


def search(problem: Problem, loss: Loss, table: np.ndarray, rows=slice(None), sweeps: int = 8, smooth: float = 0.0,
           log=None) -> np.ndarray:
    """fuzzy.calibrate's coordinate search over ordered tables, on the samples `rows`; the loss plus `smooth`
    times the table's roughness (a prior that neighbouring cells conclude near sets; k-fold CV chooses it)."""
    table = np.asarray(table).copy()
    f = problem.firing[rows]
    fn, fd = problem.fixed_num[rows], problem.fixed_den[rows]
    num, den = fn + f @ problem.ac[table], fd + f @ problem.a[table]
    objective = lambda t, tab: loss(t) + (smooth * roughness(problem, tab) if smooth else 0.0)
    current = objective(num / den, table)
    for sweep in range(sweeps):
        improved = False
        for i in range(len(table)):
            for value in range(len(problem.a)):
                if value == table[i]:
                    continue
                cand = _move(problem, table, i, value)
                changed = np.flatnonzero(cand != table)
                dn = f[:, changed] @ (problem.ac[cand[changed]] - problem.ac[table[changed]])
                dd = f[:, changed] @ (problem.a[cand[changed]] - problem.a[table[changed]])
                value_loss = objective((num + dn) / (den + dd), cand)
                if value_loss < current - 1e-12:
                    table, num, den, current, improved = cand, num + dn, den + dd, value_loss, True
        if log is not None:
            log(f"sweep {sweep + 1}: loss {current:.4g}")
        if not improved:
            break
    return table


def posterior_marginals(problem: Problem, loss: Loss, table: np.ndarray, draws: int = POSTERIOR_DRAWS,
                        seed: int = 0) -> np.ndarray:
    """(C, K) posterior probability of each level for each cell, `tindex` labels: Gibbs sampling started from
    `table` (an ordered one, e.g. the search's).

    The model: labels = the table's index + Gaussian noise, every table that keeps the order equally likely a
    priori; the noise variance is the residual one, SSE / (N - fired cells) at `table` (the least-squares one).
    Each pass draws every cell in turn from its conditional (the levels its neighbours in the order allow, weighted
    by the likelihood); the first fifth of the passes is discarded, the rest averaged (Rao-Blackwellised). The
    seed is fixed, so a learn is reproducible."""
    rng = np.random.default_rng(seed)
    f_all, y = problem.firing, loss.y
    n, c = f_all.shape
    k = len(problem.a)
    ac, a = problem.ac, problem.a
    table = [int(v) for v in table]
    num, den = problem.fixed_num + f_all @ ac[table], problem.fixed_den + f_all @ a[table]
    rows = [np.flatnonzero(f_all[:, i] > 0) for i in range(c)]
    fire, y_rows = [f_all[r, i][:, None] for i, r in enumerate(rows)], [y[r, None] for r in rows]
    le = [set(problem.above[i]) - {i} for i in range(c)]        # direct neighbours suffice: every table is ordered
    up = [[j for j in le[i] if not any(j in le[m] for m in le[i] - {j})] for i in range(c)]
    down = [[j for j in range(c) if i in up[j]] for i in range(c)]
    sigma2 = max(float(np.sum((num / den - y) ** 2)) / max(n - sum(len(r) > 0 for r in rows), 1), 1e-12)
    marginals = np.zeros((c, k))
    for sweep in range(draws):
        u = rng.random(c)
        for i in rng.permutation(c).tolist():
            lo = max((table[j] for j in down[i]), default=0)
            hi = min((table[j] for j in up[i]), default=k - 1)
            if len(rows[i]) == 0 or lo == hi:          # nothing to weigh: the levels allowed are equally likely
                p = np.full(hi - lo + 1, 1.0 / (hi - lo + 1))
                j = min(int(u[i] * len(p)), len(p) - 1)
                table[i] = lo + j
            else:
                r, cur = rows[i], table[i]
                n2 = num[r, None] + fire[i] * (ac[lo:hi + 1] - ac[cur])
                d2 = den[r, None] + fire[i] * (a[lo:hi + 1] - a[cur])
                sse = ((n2 / d2 - y_rows[i]) ** 2).sum(axis=0)
                p = np.exp((sse.min() - sse) / (2 * sigma2))
                p /= p.sum()
                j = min(int(np.searchsorted(np.cumsum(p), u[i])), len(p) - 1)
                if lo + j != cur:
                    num[r], den[r], table[i] = n2[:, j], d2[:, j], lo + j
            if sweep >= draws // 5:
                marginals[i, lo:hi + 1] += p
    return marginals / marginals.sum(axis=1, keepdims=True)


def learn(problem: Problem, loss: Loss, rows=None, sweeps: int = 8, smooth: float = 0.0,
          draws: int = POSTERIOR_DRAWS) -> np.ndarray:
    """The learned table (levels) from the samples `rows` (default all): Wang-Mendel, then the search (the
    least-squares / lowest-loss table). For `tindex` labels, `draws` > 0 and no `smooth` penalty, each cell then
    takes its most probable level under the posterior (`posterior_marginals`, started from that table): the
    estimator that maximises the expected share of cells right, where least squares maximises the chance that all
    72 are; it differs on the cells the labels pin down weakly. Where those modes break the order (not seen on the
    30 noise draws of fuzzy-design.md 10), the table is made monotone."""
    rows = np.arange(len(loss.y)) if rows is None else np.asarray(rows)
    sub = Problem(problem.firing[rows], problem.fixed_num[rows], problem.fixed_den[rows], problem.ac, problem.a,
                  problem.levels, problem.cells, problem.above, problem.below, problem.adjacent)
    part = loss.subset(rows)
    table = search(sub, part, wang_mendel(sub, part), sweeps=sweeps, smooth=smooth)
    if part.kind != "tindex" or draws <= 0 or smooth:
        return table
    mode = np.argmax(posterior_marginals(sub, part, table, draws), axis=1)
    return mode if order_ok(sub, mode) else monotone(sub, mode)


def cross_validate(problem: Problem, loss: Loss, folds: int = 5, seed: int = 0, sweeps: int = 8,
                   smooth: float = 0.0, draws: int = POSTERIOR_DRAWS) -> dict:
    """k-fold error of `learn`: tindex RMSE and max |error| (points), touchable accuracy or rank pair agreement."""
    n = len(loss.y)
    if folds < 2 or folds > n:
        raise FuzzyInputError(f"--folds must lie in 2..{n} (the samples), got {folds}")
    order = np.random.default_rng(seed).permutation(n)
    if loss.kind == "rank":     # a scene stays in one fold, so its pairs are held out together
        scenes = np.unique(loss.scene)
        fold_of_scene = dict(zip(scenes[np.random.default_rng(seed).permutation(len(scenes))],
                                 np.arange(len(scenes)) % folds))
        fold = np.array([fold_of_scene[s] for s in loss.scene])
    else:
        fold = np.empty(n, dtype=int)
        fold[order] = np.arange(n) % folds
    t = np.full(n, np.nan)
    for k in range(folds):
        test, train = np.flatnonzero(fold == k), np.flatnonzero(fold != k)
        if len(test) == 0 or len(train) == 0:
            continue
        table = learn(problem, loss, train, sweeps, smooth, draws)
        t[test] = problem.predict(table, test)
    ok = np.isfinite(t)
    out = {"folds": folds, "kind": loss.kind, "smooth": smooth, "loss": loss(t[ok]) if loss.kind != "rank" else
           Loss("rank", loss.y[ok], scene=loss.scene[ok])(t[ok])}
    if loss.kind == "tindex":
        e = t[ok] - loss.y[ok]
        out.update(rmse=float(np.sqrt(np.mean(e ** 2))), max_abs=float(np.max(np.abs(e))))
    elif loss.kind == "touchable":
        out["accuracy"] = float(np.mean((t[ok] > loss.threshold) == (loss.y[ok] > 0.5)))
    else:
        a, b = loss.pairs()
        keep = ok[a] & ok[b]
        out["pairs_in_order"] = float(np.mean(t[a[keep]] > t[b[keep]])) if keep.any() else float("nan")
    return out


def identifiability(problem: Problem, table: np.ndarray) -> np.ndarray:
    """Per cell, the largest change (points) of any sample's index when the cell moves one level up or down."""
    base = problem.predict(table)
    out = np.zeros(len(table))
    for i in range(len(table)):
        for step in (-1, 1):
            value = table[i] + step
            if 0 <= value < len(problem.a):
                cand = table.copy()
                cand[i] = value
                out[i] = max(out[i], float(np.max(np.abs(problem.predict(cand) - base))))
    return out


def ceiling(problem: Problem, loss: Loss, truth: np.ndarray) -> float:
    """Share of cells whose true level is the loss's unique best with every other cell at `truth` and the order kept.

    A learner that knew the other 71 consequents exactly would recover no more than this from the same labels
    (by least squares on `tindex` labels): where it is below a target, the labels, not the search, set the limit."""
    n, levels = len(truth), len(problem.a)
    hits = 0
    for i in range(n):
        lo = max((truth[j] for j in problem.below[i] if j != i), default=0)
        hi = min((truth[j] for j in problem.above[i] if j != i), default=levels - 1)
        scores = {}
        for value in range(lo, hi + 1):
            cand = truth.copy()
            cand[i] = value
            scores[value] = loss(problem.predict(cand))
        hits += all(scores[truth[i]] < s - 1e-12 for v, s in scores.items() if v != truth[i])
    return hits / n


def table_names(problem: Problem, table: np.ndarray) -> dict[tuple[int, str, str], str]:
    return {cell: problem.levels[v] for cell, v in zip(problem.cells, table)}


def table_levels(problem: Problem, spec: SystemSpec) -> np.ndarray:
    """The base spec's own consequents, as levels (e.g. the shipped table, to compare with)."""
    cons = {tuple(r.antecedents): r.consequent for r in spec.rules}
    return np.array([problem.levels.index(cons[c[3]]) for c in table_cells(spec)])


def write_rules(base_text: str, problem: Problem, table: np.ndarray, header: list[str]) -> str:
    """The base rule file's text with each rule table's `table = {...}` line replaced by the learned one and
    `header` (comment lines) in place of the base file's leading comments."""
    import re

    names = table_names(problem, table)
    lines = base_text.splitlines()
    while lines and lines[0].startswith("#"):
        lines.pop(0)
    section, k = None, -1
    for n, line in enumerate(lines):
        if re.match(r"\s*\[\[\s*rule_tables\s*\]\]", line):
            section, k = "rule_tables", k + 1
        elif re.match(r"\s*\[", line):
            section = None
        elif section == "rule_tables" and re.match(r"\s*table\s*=", line):
            rows = [row for (t, row, _) in problem.cells if t == k]
            rows = list(dict.fromkeys(rows))
            cols = [col for (t, r, col) in problem.cells if t == k and r == rows[0]]
            body = ", ".join(f"{row} = [" + ", ".join(f'"{names[(k, row, col)]}"' for col in cols) + "]"
                             for row in rows)
            lines[n] = f"table = {{ {body} }}"
    return "\n".join([f"# {h}" for h in header] + lines) + "\n"
