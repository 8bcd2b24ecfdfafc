"""The train and detect entry points: a run, its resume and scoring it; user mistakes exit 2 with one line."""

import json
import os

import cv2
import pytest

from pipelines import detect as detect_cli
from pipelines import train as train_cli
from pipelines._cli import run_cli

TINY = ["--size", "64", "--base-width", "8", "--batch-size", "4", "--no-progress", "--no-augment"]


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
    assert scores["quality_auc"] is None and scores["negatives"] == 0  # no failed trials: nothing to rank against
    from ranet.data import NEGATIVES_SUFFIX, open_dataset

    ds = open_dataset(tiny_jacquard, "jacquard")
    assert scores["positives"] == sum(len(ds.load(e).grasps) for e in ds.entries)
    neg = tmp_path / "neg"
    import shutil

    shutil.copytree(tiny_jacquard, neg)
    for e in open_dataset(str(neg), "jacquard").entries:  # a failed trial in a corner of every image
        with open(e.grasp_path[: -len("_grasps.txt")] + NEGATIVES_SUFFIX, "w") as f:
            f.write("5.00;5.00;0.00;8.00;4.00\n")
    assert run_cli(detect_cli.main, ["--dataset", str(neg), "--split", "all", "--checkpoint", run,
                                     "--json", out, "--precision", "fp32"]) == 0
    with_neg = json.loads(open(out).read())
    assert with_neg["negatives"] == 12 and with_neg["positives"] == scores["positives"]
    assert 0.0 <= with_neg["quality_auc"] <= 1.0 and with_neg["accuracy"] == scores["accuracy"]
    assert "quality AUC" in capsys.readouterr().out
    _wrong_top_grasps_say_why(run, scores, tiny_jacquard, tmp_path, capsys)
    fig = str(tmp_path / "fig.png")
    stem = os.path.join(tiny_jacquard, "syn00000_0")
    assert run_cli(detect_cli.main, ["--rgb", stem + "_RGB.png", "--depth", stem + "_perfect_depth.tiff",
                                     "--checkpoint", os.path.join(run, "model.safetensors"), "--out", fig]) == 0
    assert cv2.imread(fig) is not None


def _wrong_top_grasps_say_why(run, scores, data, tmp_path, capsys):
    """Each image's best grasp is in the scores; where it is wrong they say whether a trial failed there or none was
    made: with the labels moved to a corner, a failed trial written at the best grasp, and then none."""
    import shutil

    from ranet.data import NEGATIVES_SUFFIX, image_angle_to_jacquard, open_dataset

    tops = {p["name"]: p["top"] for p in scores["per_image"]}
    assert all(p["top_label"] == ("held" if p["correct"] else "no trial") for p in scores["per_image"])
    moved = tmp_path / "moved"
    shutil.copytree(data, moved)
    for e in open_dataset(str(moved), "jacquard").entries:
        u, v, angle, width_px, _ = tops[e.name]
        with open(e.grasp_path, "w") as f:  # the only grasp that held: far from the best one
            f.write(f"{3 if u > 32 else 60}.00;{3 if v > 32 else 60}.00;0.00;4.00;2.00\n")
        with open(e.grasp_path[: -len("_grasps.txt")] + NEGATIVES_SUFFIX, "w") as f:
            f.write(f"{u};{v};{image_angle_to_jacquard(angle)};{width_px};{width_px / 2}\n")
    out = str(tmp_path / "moved.json")
    argv = ["--dataset", str(moved), "--split", "all", "--checkpoint", run, "--json", out, "--precision", "fp32"]
    assert run_cli(detect_cli.main, argv) == 0
    moved_scores = json.loads(open(out).read())
    assert moved_scores["correct"] == 0 and moved_scores["wrong_on_failed_trial"] == 12
    assert {p["top_label"] for p in moved_scores["per_image"]} == {"failed trial"}
    assert "12 on a failed trial and 0 where no grasp was trialled" in capsys.readouterr().out
    for e in open_dataset(str(moved), "jacquard").entries:
        os.remove(e.grasp_path[: -len("_grasps.txt")] + NEGATIVES_SUFFIX)
    assert run_cli(detect_cli.main, argv) == 0
    none_tried = json.loads(open(out).read())
    assert none_tried["wrong_unlabelled"] == 12 and none_tried["wrong_on_failed_trial"] == 0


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
