"""Benchmarks behind `make bench`: one module per topic, each with `run() -> dict` of measured figures.

`python -m reports.benchmarks --out DIR [--only NAME ...]` writes DIR/<topic>.json for each and DIR/summary.csv
(and DIR/<topic>.md where the topic's module has `markdown(figures) -> str`, a short table).
Speed goals are compared side by side in one run (ratios), because shared machines are noisy.

Each topic measures part of the flow (images -> reconstruction -> segmentation -> measurement -> TIndex -> reports)
or the rendered scenes it is scored on. What `make bench` measures and the current figures: docs/results.md.
"""

# topic -> module under reports.benchmarks. Add a line when a benchmark lands.
TOPICS: dict[str, str] = {
    "end_to_end": "end_to_end",
    "stereo": "stereo",
    "render": "render",
    "fuzzy": "fuzzy_eval",
    "fuzzy_study": "fuzzy_study",
    "rocks": "rocks",
    "rocks_world": "rocks_world",
    "pds": "pds",
    "uncertainty": "uncertainty",
    "placement": "placement",
    "multiview": "multiview",
}
