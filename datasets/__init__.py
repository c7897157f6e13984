"""The dataset format (dataset.toml, truth.json), its loader, the rendered-scene generator and the shipped data.

Imports nothing of the project's other packages. Format, frames and units: datasets/README.md.
"""
from datasets.errors import DatasetError
from datasets.load import discover, load, read_image, rigid_transform_problem
from datasets.model import ArmConfig, Dataset, Intrinsics, ScienceEntry, TruthRock
from datasets.pfm import read_pfm, write_pfm

__all__ = [
    "ArmConfig", "Dataset", "DatasetError", "Intrinsics", "ScienceEntry", "TruthRock",
    "discover", "load", "read_image", "read_pfm", "rigid_transform_problem", "write_pfm",
]
