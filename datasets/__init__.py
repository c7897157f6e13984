"""The dataset format (dataset.toml, truth.json), its loader, the rendered-scene generator and the shipped data.

Imports nothing of the project's other packages.
"""
from datasets.errors import DatasetError
from datasets.model import ArmConfig, Dataset, Intrinsics, ScienceEntry, TruthRock

__all__ = ["ArmConfig", "Dataset", "DatasetError", "Intrinsics", "ScienceEntry", "TruthRock"]
