"""The fuzzy Touchability Index (Gui & Shang): a Mamdani system over size, distance, orientation and SV.

Imports nothing of the project's other packages.
"""
from fuzzy.errors import FuzzyInputError

__all__ = ["FuzzyInputError"]
