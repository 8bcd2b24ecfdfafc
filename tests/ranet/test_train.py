"""ranet.train: a run folder, starting from a checkpoint, choosing the epoch on the training side."""

import os

import pytest

from ranet.train import TrainConfig, train


def test_train_function_writes_run(tiny_jacquard, tmp_path):
    cfg = TrainConfig(dataset=tiny_jacquard, out=str(tmp_path / "run"), epochs=1, batch_size=4,
                      base_width=8, size=64, progress=False)
    metrics = train(cfg)
    for name in ("model.safetensors", "config.json", "metrics.json", "training_curve.png"):
        assert os.path.isfile(tmp_path / "run" / name)
    assert len(metrics["epochs"]) == 1 and 0 <= metrics["epochs"][0]["val_accuracy"] <= 1


def test_init_starts_from_a_checkpoint_and_refuses_another_architecture(tiny_jacquard, tmp_path):
    from ranet.checkpoint import load_state

    base = dict(dataset=tiny_jacquard, epochs=1, batch_size=4, base_width=8, size=64, progress=False,
                augment=False)
    train(TrainConfig(out=str(tmp_path / "a"), **base))
    # lr ~ 0: a run started from a's weights ends where it started, one from scratch does not
    train(TrainConfig(out=str(tmp_path / "b"), init=str(tmp_path / "a"), lr=1e-12, seed=5, **base))
    train(TrainConfig(out=str(tmp_path / "c"), lr=1e-12, seed=5, **base))
    a, b, c = (load_state(str(tmp_path / n / "model.safetensors")) for n in "abc")
    key = next(k for k in a if k.endswith("weight") and a[k].ndim == 4)
    assert (a[key] - b[key]).abs().max() < 1e-6 < (a[key] - c[key]).abs().max()
    with pytest.raises(Exception, match="cannot start from"):
        train(TrainConfig(out=str(tmp_path / "d"), init=str(tmp_path / "a"), **{**base, "base_width": 16}))


def test_the_epoch_can_be_chosen_on_the_training_side_and_the_test_side_only_scored(tiny_jacquard, tmp_path):
    m = train(TrainConfig(dataset=tiny_jacquard, out=str(tmp_path / "run"), epochs=2, batch_size=4, base_width=8,
                          size=64, progress=False, augment=False, split="object", val_from="train"))
    assert m["test_images"] > 0 and m["val_images"] > 0
    assert m["train_images"] + m["val_images"] + m["test_images"] == 12
    assert all("test_accuracy" in e for e in m["epochs"])
    assert m["best_val_accuracy"] == max(e["val_accuracy"] for e in m["epochs"])
    with pytest.raises(Exception, match="unknown validation 'held-out'"):
        TrainConfig(dataset=tiny_jacquard, out="o", val_from="held-out")
