"""The dataset format (dataset.toml, truth.json), its loader, the rendered-scene generator and the shipped data.

Imports nothing of the project's other packages.
"""
from datasets.errors import DatasetError

__all__ = ["DatasetError"]
