"""Two writers pointed at one output folder: the second is refused with a clear message."""

import pytest

from pipelines.batch import BatchError, EvaluateConfig, evaluate
from pipelines.common import folder_lock
from pipelines.dataset import DatasetConfig, DatasetError, make_dataset
from pipelines.picking import RoundConfig


def test_a_second_evaluate_on_the_same_folder_is_refused_and_the_lock_is_released(tmp_path):
    cfg = EvaluateConfig(out=str(tmp_path), round=RoundConfig(scene="single", planner="oracle", seed=3), rounds=1)
    with folder_lock(tmp_path, "evaluate"), pytest.raises(BatchError, match="being written by another evaluate"):
        evaluate(cfg)
    assert not (tmp_path / "episodes.jsonl").exists()  # nothing written by the refused run
    assert evaluate(cfg)["rounds"] == 1  # released: the next run goes ahead


def test_a_second_make_dataset_on_the_same_folder_is_refused(tmp_path):
    with folder_lock(tmp_path, "make_dataset"), pytest.raises(DatasetError, match="another make_dataset"):
        make_dataset(DatasetConfig(out=str(tmp_path), scenes=1))
