"""Simulated grasp datasets in the Jacquard layout, labelled by grasp trials with the closed loop's protocol."""

from pipelines.dataset.errors import DatasetError
from pipelines.dataset.generate import (
           INDEX,
           REPORT,
           DatasetConfig,
           label_scene,
           make_dataset,
           randomize_scene,
           stereo_like_depth,
)

__all__ = ["INDEX", "REPORT", "DatasetConfig", "DatasetError", "label_scene", "make_dataset", "randomize_scene",
           "stereo_like_depth"]
