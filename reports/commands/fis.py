"""`touchability fis export|import|plot|study`: the fuzzy system in MATLAB .fis / IEC 61131-7 FCL, its pictures,
and the sensitivity study of its machinery (reports/fis_study.py)."""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import tyro


def _system(rules: Path | None, science: bool = False):
    """The Touchability system (or, science=True, the SV system of fuzzy/kstis.py) of `rules` or the shipped file."""
    if science:
        from fuzzy.kstis import ScienceSystem

        return ScienceSystem.load(rules) if rules else ScienceSystem.default()
    from fuzzy import TouchabilitySystem

    return TouchabilitySystem.load(rules) if rules else TouchabilitySystem.default()


def _check_reach(reach_cm: float, where: str) -> None:
    import math

    from fuzzy import FuzzyInputError

    if not (math.isfinite(reach_cm) and reach_cm > 0):
        raise FuzzyInputError(f"{where}: --reach-cm must be a positive number, got {reach_cm}")


@dataclass
class Export:
    """Write the system as a MATLAB Fuzzy Logic Toolbox .fis file or an IEC 61131-7 FCL function block.
    Distances are written in cm for --reach-cm (a comment keeps the scaling, so importing restores it)."""

    format: Literal["fis", "fcl"] = "fis"
    """Output format."""
    output: Annotated[Path | None, tyro.conf.arg(aliases=["-o"])] = None
    """File to write (atomically); standard output when omitted."""
    reach_cm: float = 230.0
    """Arm reach the distance universe is written for."""
    rules: Path | None = None
    """Rule file to export instead of the shipped fuzzy/rules.toml (.toml, .fis or .fcl)."""
    science: bool = False
    """Export the SV system (descriptors -> SV; --rules then names an SV rule file, default fuzzy/kstis.toml)."""

    def run(self) -> int:
        _check_reach(self.reach_cm, "fis export")
        _write_spec(_system(self.rules, self.science).spec, self.format, self.reach_cm, self.output)
        return 0


@dataclass
class Import:
    """Read a .fis or .fcl file (or a rules .toml), check it, and print its variables and rules; with --evaluate,
    score one target with it; with --convert-to, write it in the other format."""

    file: tyro.conf.Positional[Path]
    """The .fis / .fcl / .toml file."""
    evaluate: tuple[float, float, float, float] | None = None
    """SIZE_CM2 DISTANCE_CM ORIENTATION_DEG SV: print the TIndex of this target."""
    reach_cm: float = 230.0
    """Arm reach for --evaluate and --convert-to."""
    convert_to: Literal["fis", "fcl"] | None = None
    """Write the imported system in this format (to --output or standard output)."""
    output: Annotated[Path | None, tyro.conf.arg(aliases=["-o"])] = None
    """Where --convert-to writes."""

    def run(self) -> int:
        from fuzzy import FuzzyInputError, TouchabilitySystem

        _check_reach(self.reach_cm, "fis import")
        if not self.file.is_file():
            raise FuzzyInputError(f"{self.file}: no such file")
        fis = TouchabilitySystem.load(self.file)
        spec = fis.spec
        if self.convert_to:
            _write_spec(spec, self.convert_to, self.reach_cm, self.output)
            return 0
        if self.evaluate is not None:
            t = float(fis.evaluate(*self.evaluate, reach_cm=self.reach_cm))
            print(f"{t:.4f}")
            return 0
        print(f"{self.file}: {len(spec.inputs)} inputs, 1 output, {len(spec.rules)} rules "
              f"(AND {spec.and_method}, accumulation {spec.accumulation}, rule weight {spec.rule_weight:g})")
        for var in (*spec.inputs, spec.output):
            scale = " (x reach)" if var.scale == "reach" else ""
            print(f"  {var.name}: [{var.universe[0]:g}, {var.universe[1]:g}]{scale}, {var.samples} samples, "
                  f"terms {', '.join(var.term_names)}")
        for n, rule in enumerate(spec.rules, start=1):
            print(f"  {n:3d}. {rule.text()}")
        return 0


@dataclass
class Plot:
    """Draw the system: one membership-function plot per variable (the paper's Figures 3, 5, 8, 9, 11), control
    surfaces over two inputs with the others held, and the rules fired for one example target (PNG files)."""

    out: Annotated[Path, tyro.conf.arg(aliases=["-o"])]
    """Folder for the PNG files."""
    reach_cm: float = 230.0
    """Arm reach (the distance axis)."""
    rules: Path | None = None
    """Rule file to draw instead of the shipped fuzzy/rules.toml."""
    science: bool = False
    """Draw the SV system's membership functions (--rules then names an SV rule file, default fuzzy/kstis.toml)."""

    def run(self) -> int:
        from reports.figures_fuzzy import plot_all

        _check_reach(self.reach_cm, "fis plot")
        if self.out.exists() and not self.out.is_dir():
            from fuzzy import FuzzyInputError

            raise FuzzyInputError(f"{self.out}: exists and is not a folder")
        if self.science:
            from reports.figures_fuzzy import plot_memberships

            written = plot_memberships(_system(self.rules, True), self.out)
        else:
            written = plot_all(_system(self.rules), self.out, reach_cm=self.reach_cm)
        for path in written:
            print(path)
        return 0


DESCRIPTION = ("The fuzzy system as a file: export it (MATLAB .fis, IEC 61131-7 FCL), import one back, "
               "plot its membership functions and control surfaces; study its sensitivity, learn rules from examples.")


RENDERED = Path(__file__).resolve().parents[2] / "datasets" / "rendered"


@dataclass
class Study:
    """The sensitivity study (the paper's first open question): score the paper's Tables 3 and 4, --targets random
    targets and every target of the rendered scenes with the shipped system and with each variant of the fuzzy
    machinery (AND, implication, aggregation, defuzzifier, membership shapes, output resolution, rule weight;
    fuzzy/variants.py), and write OUT/study.csv, study.json, study.md (the answer) and study.pdf (a heat map of
    Kendall's tau, the flipped decisions, the worst sweeps). Each row says which engine computed it."""

    out: Annotated[Path, tyro.conf.arg(aliases=["-o"])] = Path("reports/out/study")
    """Folder for the study's files (and OUT/scenes/ when scenes are run here)."""
    scenes: tuple[Path, ...] = (RENDERED,)
    """Scenes whose targets are scored: dataset folders (run here with the default settings into OUT/scenes;
    unchanged ones are reused) or `touchability run` output folders (their */results.json read as they are)."""
    no_scenes: bool = False
    """Leave the scenes out."""
    targets: int = 10_000
    """Random targets (fixed --seed) scored by every variant."""
    sweeps: int = 200
    """Random sweeps of each input for the monotonicity check (101 points each)."""
    skfuzzy_targets: int = 10_000
    """Random targets for the variants scikit-fuzzy computes (about 300/s on a shared 2-core machine)."""
    skfuzzy_sweeps: int = 20
    """Sweeps of each input for the variants scikit-fuzzy computes."""
    seed: int = 26
    """Seed of the random targets (the sweeps use seed + 1)."""
    threshold: float = 80.0
    """Decisions (touchable = TIndex above it, %) compared at this threshold."""
    variants: tuple[str, ...] = ()
    """Only these variants (names as in study.csv; the shipped reference is always first). Default: all."""
    rules: Path | None = None
    """The reference rule file (.toml) the variants change; default the shipped fuzzy/rules.toml."""
    science: bool = False
    """Study the SV system instead (--rules then names an SV rule file, default fuzzy/kstis.toml): random
    descriptors and sweeps only, written to OUT/sv_study.csv and sv_study.json."""
    progress: bool = True
    """Show a progress bar over the variants."""

    def run(self) -> int:
        import tomllib

        from fuzzy import DEFAULT_RULES, FuzzyInputError, load_spec
        from fuzzy.variants import VARIANTS, variant
        from reports.fis_study import run_study, scene_targets, write_study

        for name in ("targets", "sweeps", "skfuzzy_targets", "skfuzzy_sweeps"):
            if getattr(self, name) < 2:
                raise FuzzyInputError(f"fis study: --{name.replace('_', '-')} must be at least 2")
        if not 0 <= self.threshold <= 100:
            raise FuzzyInputError(f"fis study: --threshold must lie in 0..100, got {self.threshold}")
        if self.out.exists() and not self.out.is_dir():
            raise FuzzyInputError(f"{self.out}: exists and is not a folder")
        from fuzzy.kstis import KSTIS_RULES, ScienceSystem

        rules = self.rules or (KSTIS_RULES if self.science else DEFAULT_RULES)
        if rules.suffix != ".toml":
            raise FuzzyInputError(f"--rules {rules}: the study overrides a .toml rule file")
        ScienceSystem.load(rules) if self.science else load_spec(rules)      # errors name the line
        data = tomllib.loads(rules.read_text(encoding="utf-8"))
        try:
            chosen = [VARIANTS[0]] + [variant(n) for n in self.variants if n != VARIANTS[0].name] \
                if self.variants else list(VARIANTS)
        except KeyError as error:
            raise FuzzyInputError(f"--variants: {error.args[0]}") from None
        progress = None
        if self.progress:
            from tqdm import tqdm

            progress = lambda items: tqdm(items, desc="variants", unit="variant")
        if self.science:
            from reports.fis_study import run_science_study, write_science_study

            study = run_science_study(data, chosen, targets=self.targets, sweeps=self.sweeps, seed=self.seed,
                                      skfuzzy_targets=self.skfuzzy_targets, skfuzzy_sweeps=self.skfuzzy_sweeps,
                                      progress=progress)
            for path in write_science_study(self.out, study):
                print(path)
            return 0
        scenes = None if self.no_scenes else scene_targets(self._scene_results())
        study = run_study(data, chosen, targets=self.targets, sweeps=self.sweeps, seed=self.seed, scenes=scenes,
                          threshold=self.threshold, skfuzzy_targets=self.skfuzzy_targets,
                          skfuzzy_sweeps=self.skfuzzy_sweeps, progress=progress)
        for path in write_study(self.out, study):
            print(path)
        print((self.out / "study.md").read_text().strip())
        return 0

    def _scene_results(self) -> list[Path]:
        """results.json of every scene: read from run outputs, or made by running the dataset folders given."""
        from datasets import DatasetError, discover
        from pipeline.errors import PipelineError

        files, to_run = [], []
        for path in self.scenes:
            if path.is_file() and path.name == "results.json":
                files.append(path)
            elif path.is_dir() and discover(path):
                to_run.append(path)
            elif path.is_dir() and any(path.glob("*/results.json")):
                files.extend(sorted(path.glob("*/results.json")))
            else:
                raise DatasetError(path, None, "neither dataset folders nor a `touchability run` output "
                                               "(*/results.json); --no-scenes leaves the scenes out")
        if to_run:
            from reports.batch import run_batch
            from reports.commands.run import expand_dataset_paths
            from reports.run import run_dataset

            out = self.out / "scenes"
            outcomes = run_batch(expand_dataset_paths(to_run), out, run_dataset, {}, progress=self.progress)
            failed = [f"{o.name}: {o.error}" for o in outcomes if o.status == "failed"]
            if failed:
                raise PipelineError("fis study: scenes failed: " + "; ".join(failed))
            files.extend(out / o.name / "results.json" for o in outcomes)
        return files


LABELS = {"tindex": "tindex", "paper_tindex": "tindex", "touchable": "touchable", "rank": "rank"}


@dataclass
class Learn:
    """Learn a rule base from labelled targets (fuzzy/learn.py): the consequents of the base rule file's rule
    tables, by Wang-Mendel and then fuzzy.calibrate's consequent search over monotone tables (tindex labels: then
    each cell's most probable consequent under the posterior), with k-fold cross-validation. SAMPLES are CSVs
    with the columns `score` reads (id,size_cm2,orientation_deg,distance_cm,sv) and a label: tindex (or
    paper_tindex), touchable (yes/no), or rank (1 = best, per `scene` column). Writes a rule file `run --rules`
    accepts, the cross-validated error in its header, and prints which cells the samples leave
    undetermined. Example: touchability fis learn datasets/paper/table1.csv datasets/paper/table4.csv
    --reach-cm 230 100 -o learned.toml"""

    samples: Annotated[tuple[Path, ...], tyro.conf.Positional, tyro.conf.arg(metavar="SAMPLES.csv [...]")]
    """Labelled targets (one or more CSV files)."""
    output: Annotated[Path, tyro.conf.arg(aliases=["-o"])]
    """The rule file to write (.toml, atomically)."""
    label: Literal["auto", "tindex", "paper_tindex", "touchable", "rank"] = "auto"
    """Label column; auto: the first present of tindex, paper_tindex, touchable, rank."""
    reach_cm: tuple[float, ...] = (230.0,)
    """Arm reach of the samples: one value for all files or one per file (a reach_cm column overrides it)."""
    rules: Path | None = None
    """Base rule file (.toml) whose structure and membership functions are kept; default the shipped one."""
    folds: int = 5
    """k of the k-fold cross-validation (rank labels: whole scenes per fold)."""
    seed: int = 0
    """Seed of the folds."""
    sweeps: int = 8
    """Most passes of the consequent search."""
    posterior_draws: int = 500
    """tindex labels: Gibbs passes for each cell's most probable consequent (0: keep the least-squares table)."""
    threshold: float = 80.0
    """Touchable means TIndex above this (for touchable labels)."""

    def run(self) -> int:
        import numpy as np

        from datasets.errors import DatasetError
        from fuzzy import DEFAULT_RULES, FuzzyInputError, load_spec
        from fuzzy.learn import Loss, build_problem, cross_validate, identifiability, learn, table_levels, write_rules
        from fuzzy.model import spec_from_toml_dict
        from reports.atomic import write_text
        from reports.commands.score import read_targets

        if len(self.reach_cm) not in (1, len(self.samples)):
            raise FuzzyInputError(f"--reach-cm: give one value or one per file ({len(self.samples)}), "
                                  f"got {len(self.reach_cm)}")
        if not all(r > 0 for r in self.reach_cm):
            raise FuzzyInputError(f"--reach-cm must be positive, got {self.reach_cm}")
        if self.output.suffix != ".toml":
            raise FuzzyInputError(f"-o {self.output}: the learned rule file is written as .toml")
        base_path = self.rules or DEFAULT_RULES
        spec = load_spec(base_path)
        cols = {k: [] for k in ("size_cm2", "distance_cm", "orientation_deg", "sv", "reach", "y", "scene")}
        kind = None
        for n, path in enumerate(self.samples):
            header, rows, values = read_targets(path)
            column = self.label if self.label != "auto" else next((c for c in LABELS if c in header), None)
            if column is None or column not in header:
                raise DatasetError(path, "header", f"no label column (need one of {', '.join(LABELS)})")
            if kind not in (None, LABELS[column]):
                raise DatasetError(path, column, f"the files mix label kinds ({kind} and {LABELS[column]})")
            kind = LABELS[column]
            for k in ("size_cm2", "distance_cm", "orientation_deg", "sv"):
                cols[k].extend(values[k])
            default_reach = self.reach_cm[n if len(self.reach_cm) > 1 else 0]
            for line, row in enumerate(rows, start=2):
                cols["y"].append(_label(path, line, column, row[column], kind))
                cols["reach"].append(_number(path, line, "reach_cm", row["reach_cm"]) if "reach_cm" in row
                                     else default_reach)
                cols["scene"].append(f"{path}:{row.get('scene', '')}")
        x = {k: np.array(v, dtype=float) for k, v in cols.items() if k != "scene"}
        loss = Loss(kind, x["y"], threshold=self.threshold, scene=np.array(cols["scene"]))
        if self.posterior_draws < 0:
            raise FuzzyInputError(f"--posterior-draws must be >= 0, got {self.posterior_draws}")
        if not 2 <= self.folds <= len(x["y"]):
            raise FuzzyInputError(f"--folds must lie in 2..{len(x['y'])} (the samples), got {self.folds}")
        problem = build_problem(spec, x["size_cm2"], x["distance_cm"], x["orientation_deg"], x["sv"], x["reach"])
        cv = cross_validate(problem, loss, self.folds, self.seed, self.sweeps, draws=self.posterior_draws)
        table = learn(problem, loss, sweeps=self.sweeps, draws=self.posterior_draws)
        influence = identifiability(problem, table)
        fixed = [", ".join(f"{k} {v}" for k, v in t["fixed"].items()) for t in spec.meta["rule_tables"]]
        loose = [f"{fixed[problem.cells[i][0]]}: {problem.cells[i][1]}/{problem.cells[i][2]}"
                 for i in np.flatnonzero(influence < 0.5)]
        base_table = table_levels(problem, spec)
        fitted = problem.predict(table)
        header = [f"Learned by `touchability fis learn` from {', '.join(p.name for p in self.samples)} "
                  f"({len(x['y'])} samples, label {kind}), base rule file {base_path.name}:",
                  "Wang-Mendel, then fuzzy.calibrate's consequent search over monotone rule tables. Only the rule",
                  "tables are learned; every other line (membership functions, specific rules, why texts) is the base's.",
                  *([f"Then each cell takes its most probable set under the posterior (Gibbs, {self.posterior_draws} "
                     "passes; fuzzy/learn.py)."] if kind == "tindex" and self.posterior_draws else []),
                  f"{self.folds}-fold cross-validated error (seed {self.seed}): {_cv_text(cv)}.",
                  f"Training error: {_train_text(kind, fitted, loss)}; {int(np.sum(table != base_table))} of "
                  f"{len(table)} consequents differ from the base file's.",
                  f"Cells the samples do not pin down (one set up or down moves no sample by 0.5 points): "
                  f"{len(loose)} of {len(table)}."]
        text = write_rules(base_path.read_text(encoding="utf-8"), problem, table, header)
        import tomllib

        spec_from_toml_dict(tomllib.loads(text))      # what `run --rules` will load
        write_text(self.output, text)
        for line in header:
            print(line)
        if loose:
            print("undetermined: " + "; ".join(loose))
        print(f"touchability: wrote {self.output}")
        return 0


def _number(path, line, column, raw) -> float:
    import math

    from datasets.errors import DatasetError

    try:
        value = float(raw)
    except (TypeError, ValueError):
        raise DatasetError(path, f"row {line}, column {column}", f"{raw!r} is not a number") from None
    if not math.isfinite(value):
        raise DatasetError(path, f"row {line}, column {column}", f"{raw!r} is not finite")
    return value


def _label(path, line, column, raw, kind) -> float:
    from datasets.errors import DatasetError

    if kind == "touchable":
        text = str(raw).strip().lower()
        if text not in ("yes", "no", "true", "false", "1", "0"):
            raise DatasetError(path, f"row {line}, column {column}", f"{raw!r} is not yes/no")
        return 1.0 if text in ("yes", "true", "1") else 0.0
    value = _number(path, line, column, raw)
    if kind == "tindex" and not 0 <= value <= 100:
        raise DatasetError(path, f"row {line}, column {column}", f"{raw!r} is not a TIndex in 0..100")
    if kind == "rank" and (value < 1 or value != int(value)):
        raise DatasetError(path, f"row {line}, column {column}", f"{raw!r} is not a rank (1, 2, ...)")
    return value


def _cv_text(cv: dict) -> str:
    if cv["kind"] == "tindex":
        return f"RMSE {cv['rmse']:.2f} points, max |error| {cv['max_abs']:.2f} points"
    if cv["kind"] == "touchable":
        return f"{100 * cv['accuracy']:.1f} % of held-out decisions right"
    return f"{100 * cv['pairs_in_order']:.1f} % of held-out pairs in order"


def _train_text(kind, fitted, loss) -> str:
    import numpy as np

    if kind == "tindex":
        return f"max |error| {float(np.max(np.abs(fitted - loss.y))):.2f} points"
    if kind == "touchable":
        return f"{100 * float(np.mean((fitted > loss.threshold) == (loss.y > 0.5))):.1f} % of decisions right"
    a, b = loss.pairs()
    return f"{100 * float(np.mean(fitted[a] > fitted[b])) if len(a) else float('nan'):.1f} % of pairs in order"


Fis = (Annotated[Export, tyro.conf.subcommand("export", description=Export.__doc__)]
       | Annotated[Import, tyro.conf.subcommand("import", description=Import.__doc__)]
       | Annotated[Plot, tyro.conf.subcommand("plot", description=Plot.__doc__)]
       | Annotated[Study, tyro.conf.subcommand("study", description=Study.__doc__)]
       | Annotated[Learn, tyro.conf.subcommand("learn", description=Learn.__doc__)])


def _write_spec(spec, format: str, reach_cm: float, output: Path | None) -> None:
    """The system as MATLAB .fis or IEC 61131-7 FCL text, to `output` (atomically) or standard output."""
    from fuzzy.interchange import write_fcl, write_fis

    name = str((spec.meta or {}).get("system", {}).get("name", "touchability"))
    text = write_fis(spec, reach_cm, name) if format == "fis" else write_fcl(spec, reach_cm, name)
    if output is None:
        sys.stdout.write(text)
        return
    from reports.atomic import write_text

    write_text(output, text)
    print(f"touchability: wrote {output}", file=sys.stderr)
