"""Errors of reconstruction and rock measurement that come from the user's data."""
from __future__ import annotations


class PipelineError(ValueError):
    """The data cannot be reconstructed or measured (say, fewer than two views registered).

    The message names the dataset, file or field at fault.
    """
