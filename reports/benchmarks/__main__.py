"""Run the benchmarks and write their figures (see reports/benchmarks/__init__.py and docs/results.md)."""
from __future__ import annotations

import argparse
import csv
import importlib
import json
import platform
import sys
import time
from pathlib import Path

from reports.benchmarks import TOPICS


def _flatten(prefix: str, value, rows: list[tuple[str, str, object]], topic: str) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            _flatten(f"{prefix}.{key}" if prefix else str(key), item, rows, topic)
    elif isinstance(value, (int, float, str, bool)) or value is None:
        rows.append((topic, prefix, value))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m reports.benchmarks", description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("reports/out/bench"), help="folder for the JSON and CSV")
    parser.add_argument("--only", nargs="*", choices=sorted(TOPICS), help="run only these topics")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows: list[tuple[str, str, object]] = []
    failed = []
    for topic in args.only or TOPICS:
        print(f"bench: {topic} ...", flush=True)
        started = time.perf_counter()
        try:
            module = importlib.import_module(f"reports.benchmarks.{TOPICS[topic]}")
            figures = module.run()
        except Exception as error:  # one broken benchmark must not hide the others' figures
            print(f"bench: {topic} failed: {error!r}", file=sys.stderr)
            failed.append(topic)
            continue
        figures = {"topic": topic, "machine": platform.machine(), "python": platform.python_version(),
                   "wall_s": round(time.perf_counter() - started, 2), **figures}
        (args.out / f"{topic}.json").write_text(json.dumps(figures, indent=2) + "\n")
        if hasattr(module, "markdown"):
            (args.out / f"{topic}.md").write_text(module.markdown(figures))
        _flatten("", figures, rows, topic)
        print(json.dumps(figures, indent=2), flush=True)
    with open(args.out / "summary.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["topic", "figure", "value"])
        writer.writerows(rows)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
