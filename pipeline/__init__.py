"""From images to rocks: reconstruction, segmentation, sizing (five-point and point cloud) and arm geometry.

Uses `datasets` and `fuzzy`; never `reports`.
"""
from pipeline.errors import PipelineError

__all__ = ["PipelineError"]
