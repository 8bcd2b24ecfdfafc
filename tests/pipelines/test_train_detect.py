import json
import os

import cv2
import pytest

from pipelines import detect as detect_cli
from pipelines import train as train_cli
from pipelines._cli import run_cli

TINY = ["--size", "64", "--base-width", "8", "--batch-size", "4", "--no-progress", "--no-augment"]


def test_train_function_writes_run(tiny_jacquard, tmp_path):
    cfg = train_cli.TrainConfig(dataset=tiny_jacquard, out=str(tmp_path / "run"), epochs=1, batch_size=4,
                                base_width=8, size=64, progress=False)
    metrics = train_cli.train(cfg)
    for name in ("model.safetensors", "config.json", "metrics.json", "training_curve.png"):
        assert os.path.isfile(tmp_path / "run" / name)
    assert len(metrics["epochs"]) == 1 and 0 <= metrics["epochs"][0]["val_accuracy"] <= 1


def test_init_starts_from_a_checkpoint_and_refuses_another_architecture(tiny_jacquard, tmp_path):
    from ranet.checkpoint import load_state

    base = dict(dataset=tiny_jacquard, epochs=1, batch_size=4, base_width=8, size=64, progress=False,
                augment=False)
    train_cli.train(train_cli.TrainConfig(out=str(tmp_path / "a"), **base))
    # lr ~ 0: a run started from a's weights ends where it started, one from scratch does not
    train_cli.train(train_cli.TrainConfig(out=str(tmp_path / "b"), init=str(tmp_path / "a"), lr=1e-12, seed=5,
                                          **base))
    train_cli.train(train_cli.TrainConfig(out=str(tmp_path / "c"), lr=1e-12, seed=5, **base))
    a, b, c = (load_state(str(tmp_path / n / "model.safetensors")) for n in "abc")
    key = next(k for k in a if k.endswith("weight") and a[k].ndim == 4)
    assert (a[key] - b[key]).abs().max() < 1e-6 < (a[key] - c[key]).abs().max()
    with pytest.raises(Exception, match="cannot start from"):
        train_cli.train(train_cli.TrainConfig(out=str(tmp_path / "d"), init=str(tmp_path / "a"),
                                              **{**base, "base_width": 16}))


def test_train_main_resume_and_detect(tiny_jacquard, tmp_path, capsys):
    run = str(tmp_path / "run")
    args = ["--dataset", tiny_jacquard, "--out", run, "--epochs", "1", "--no-ca", *TINY]
    assert run_cli(train_cli.main, args) == 0
    args[args.index("--epochs") + 1] = "2"
    assert run_cli(train_cli.main, [*args, "--resume"]) == 0
    metrics = json.loads(open(os.path.join(run, "metrics.json")).read())
    assert [e["epoch"] for e in metrics["epochs"]] == [1, 2]
    out = str(tmp_path / "scores.json")
    assert run_cli(detect_cli.main, ["--dataset", tiny_jacquard, "--split", "all", "--checkpoint", run,
                                     "--json", out, "--precision", "fp32"]) == 0
    scores = json.loads(open(out).read())
    assert scores["images"] == 12 and scores["split"] == "all" and scores["format"] == "jacquard"
    assert 0 <= scores["accuracy"] <= 1
    fig = str(tmp_path / "fig.png")
    stem = os.path.join(tiny_jacquard, "syn00000_0")
    assert run_cli(detect_cli.main, ["--rgb", stem + "_RGB.png", "--depth", stem + "_perfect_depth.tiff",
                                     "--checkpoint", os.path.join(run, "model.safetensors"), "--out", fig]) == 0
    assert cv2.imread(fig) is not None


@pytest.mark.parametrize("module,argv,needle", [
    (train_cli, ["--dataset", "/no/such/dir", "--out", "OUT"], "does not exist"),
    (train_cli, ["--dataset", "DATA", "--format", "coco", "--out", "OUT"], "coco"),
    (train_cli, ["--dataset", "DATA", "--out", "OUT", "--epochs", "zero"], "invalid int"),
    (train_cli, ["--dataset", "DATA"], "required"),
    (detect_cli, ["--dataset", "DATA", "--format", "coco"], "coco"),
    (detect_cli, ["--dataset", "DATA", "--checkpoint", "/no/ckpt", "--json", "X"], "does not exist"),
    (detect_cli, ["--rgb", "/no/x.png", "--depth", "/no/y.tiff", "--checkpoint", "CKPT", "--out", "Z"],
     "does not exist"),
])
def test_bad_cli_input_exit_2_one_line(module, argv, needle, tiny_jacquard, tmp_path, capsys):
    argv = [tiny_jacquard if a == "DATA" else str(tmp_path / "o") if a == "OUT" else a for a in argv]
    if "CKPT" in argv:
        pytest.importorskip("safetensors")
        run = tmp_path / "ck"
        from ranet.checkpoint import save_checkpoint
        from ranet.data import Normalization
        from ranet.model import RanetConfig, build_model

        save_checkpoint(run, build_model(RanetConfig(base_width=8)), Normalization())
        argv = [str(run) if a == "CKPT" else a for a in argv]
    assert run_cli(module.main, argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
    assert not os.path.exists(tmp_path / "o")  # nothing half-written


def test_the_epoch_can_be_chosen_on_the_training_side_and_the_test_side_only_scored(tiny_jacquard, tmp_path):
    m = train_cli.train(train_cli.TrainConfig(dataset=tiny_jacquard, out=str(tmp_path / "run"), epochs=2,
                                              batch_size=4, base_width=8, size=64, progress=False, augment=False,
                                              split="object", val_from="train"))
    assert m["test_images"] > 0 and m["val_images"] > 0
    assert m["train_images"] + m["val_images"] + m["test_images"] == 12
    assert all("test_accuracy" in e for e in m["epochs"])
    assert m["best_val_accuracy"] == max(e["val_accuracy"] for e in m["epochs"])
    with pytest.raises(Exception, match="unknown validation 'held-out'"):
        train_cli.TrainConfig(dataset=tiny_jacquard, out="o", val_from="held-out")
