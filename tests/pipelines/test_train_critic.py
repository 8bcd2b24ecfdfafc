"""python -m pipelines.train_critic: a critic trained on a small simulated dataset's trial outcomes, scored, and
used by a closed-loop round."""

import json

import pytest

from pipelines.make_dataset import DatasetConfig, make_dataset
from pipelines.train_critic import main


@pytest.fixture(scope="module")
def trials(tmp_path_factory):
    out = tmp_path_factory.mktemp("trials")
    make_dataset(DatasetConfig(out=str(out), scenes=4, seed=11, objects_per_scene=2, centres=3, angles=4,
                               retests=0, scene_types="pile"))
    return str(out)


def test_training_keeps_the_best_validation_epoch_and_scores_a_test_set(trials, tmp_path, capsys):
    out = tmp_path / "critic"
    assert main(["--dataset", trials, "--out", str(out), "--epochs", "2", "--batch-size", "16", "--patience", "5",
                 "--val-fraction", "0.3", "--test", trials, "--threads", "1"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert [h["epoch"] for h in m["history"]] == [1, 2]
    best = max(m["history"], key=lambda h: h["val_auc"])
    assert m["best_epoch"] == best["epoch"] and m["best_val_auc"] == best["val_auc"]
    assert json.loads((out / "critic.json").read_text())["epoch"] == best["epoch"]
    assert m["train_grasps"] + m["val_grasps"] == m["test"]["grasps"] > 0  # every trial is an example
    assert 0 <= m["test"]["auc"] <= 1 and (out / "training_curve.png").stat().st_size > 0
    assert "test AUC" in capsys.readouterr().out
    assert main(["--score", str(out), "--dataset", trials]) == 0
    assert json.loads(capsys.readouterr().out)["auc"] == pytest.approx(m["test"]["auc"])
    # fine-tuning starts from the given critic: with a zero learning rate its weights stay
    from safetensors.torch import load_file

    tuned = tmp_path / "tuned"
    assert main(["--dataset", trials, "--out", str(tuned), "--epochs", "1", "--batch-size", "16", "--lr", "0",
                 "--val-fraction", "0.3", "--init", str(out)]) == 0
    assert json.loads((tuned / "critic.json").read_text())["init"] == str(out)
    tm = json.loads((tuned / "metrics.json").read_text())
    assert m["init_val_auc"] is None  # trained from scratch: no bar
    # fine-tuning reports what its init scored on the same validation split: the bar its epochs must beat
    from ranet.critic import Critic
    from ranet.critic_train import CriticConfig, _Examples, predict, rank_auc, split_trials

    _, val = split_trials([trials], 0.3, 0)
    ex = _Examples(val, CriticConfig())
    assert tm["init_val_auc"] == pytest.approx(rank_auc(predict(Critic(str(out)), ex), ex.held.numpy() > 0.5))
    a, b = load_file(str(out / "critic.safetensors")), load_file(str(tuned / "critic.safetensors"))
    assert all(a[k].equal(b[k]) for k in a if k.endswith("weight"))


def test_a_round_with_the_critic_tries_its_best_grasp_first(trials, tmp_path):
    from pipelines.picking import RoundConfig, run_round

    out = tmp_path / "critic"
    main(["--dataset", trials, "--out", str(out), "--epochs", "1", "--batch-size", "16", "--val-fraction", "0.3"])
    res = run_round(RoundConfig(scene="single", planner="ranet", seed=777, critic=str(out)))
    a = res.attempts[0]
    assert a.grasp is not None and "network_quality" in a.grasp.image and 0 < a.grasp.quality < 1


@pytest.mark.parametrize("argv, needle", [
    (["--dataset", "nowhere", "--out", "x"], "does not exist"),
    (["--dataset", "{trials}"], "--out is needed"),
    (["--dataset", "{trials}", "--score", "nowhere"], "critic 'nowhere'"),
    (["--dataset", "{trials}", "--out", "{tmp}", "--epochs", "0"], "epochs >= 1"),
    (["--dataset", "{trials}", "--out", "{tmp}", "--depth", "lidar"], "unknown --depth"),
])
def test_bad_input_is_one_line_and_exit_2(trials, tmp_path, argv, needle, capsys):
    from pipelines._cli import run_cli

    argv = [a.format(trials=trials, tmp=tmp_path / "o") for a in argv]
    assert run_cli(main, argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_mining_with_a_critic_trials_the_critics_top_candidates(trials, tmp_path):
    from pipelines.dataset.errors import DatasetError
    from pipelines.dataset.generate import _mining_planner
    from ranet.checkpoint import DEFAULT_CHECKPOINT
    from ranet.errors import RanetError

    critic = tmp_path / "critic"
    main(["--dataset", trials, "--out", str(critic), "--epochs", "1", "--batch-size", "16", "--val-fraction", "0.3"])
    cfg = DatasetConfig(out=str(tmp_path / "mined"), scenes=1, seed=3, objects_per_scene=2, centres=1, angles=1,
                        retests=0, scene_types="pile", checkpoint=DEFAULT_CHECKPOINT, mine_top=3,
                        critic=str(critic))
    make_dataset(cfg)
    info = json.loads((tmp_path / "mined" / "index.json").read_text())
    assert info["config"]["critic"] == str(critic)
    assert info["scenes"]["s000000"]["network_candidates"] == 3
    planner = _mining_planner(DEFAULT_CHECKPOINT, str(critic))
    assert planner.critic is not None  # the mined candidates are the critic's order of the network's
    with pytest.raises(DatasetError, match="needs --checkpoint"):
        DatasetConfig(out=str(tmp_path / "x"), critic=str(critic))
    with pytest.raises(RanetError, match="does not exist"):
        DatasetConfig(out=str(tmp_path / "x"), checkpoint=DEFAULT_CHECKPOINT, critic=str(tmp_path / "nowhere"))


def test_a_colour_critic_trains_scores_and_orders_a_round_and_an_ensemble_orders_one_too(trials, tmp_path, capsys):
    from pipelines import pick
    from pipelines._cli import run_cli
    from pipelines.picking import RoundConfig, run_round
    from ranet.critic import Critic

    out = tmp_path / "rgb"
    assert main(["--dataset", trials, "--out", str(out), "--epochs", "1", "--batch-size", "16",
                 "--val-fraction", "0.3", "--rgb", "--threads", "1"]) == 0
    c = Critic(str(out))
    assert c.cfg.rgb and c.model.features[0].in_channels == 5
    assert json.loads((out / "critic.json").read_text())["critic"]["rgb"] is True
    capsys.readouterr()
    assert main(["--score", str(out), "--dataset", trials]) == 0
    assert 0 <= json.loads(capsys.readouterr().out)["auc"] <= 1
    a = run_round(RoundConfig(scene="single", planner="ranet", seed=777, critic=str(out))).attempts[0]
    assert a.grasp is not None and 0 < a.grasp.quality < 1  # the round gave it the frame's colour image
    depth = tmp_path / "depth"
    main(["--dataset", trials, "--out", str(depth), "--epochs", "1", "--batch-size", "16", "--val-fraction", "0.3"])
    one = run_round(RoundConfig(scene="single", planner="ranet", seed=777, critic=str(depth))).attempts[0]
    two = run_round(RoundConfig(scene="single", planner="ranet", seed=777, critic=f"{depth},{depth}")).attempts[0]
    assert two.grasp.quality == pytest.approx(one.grasp.quality)  # an ensemble of one critic twice is that critic
    capsys.readouterr()
    assert run_cli(pick.main, ["--scene", "single", "--critic", f"{depth},{tmp_path / 'nowhere'}"]) == 2
    err = capsys.readouterr().err
    assert "nowhere" in err and "does not exist" in err and err.count("\n") == 1
    assert run_cli(pick.main, ["--scene", "single", "--critic", f"{depth},{out}"]) == 2
    assert "crop geometry" in capsys.readouterr().err


def test_a_depth_critic_gains_colour_inputs_and_starts_by_scoring_as_it_did(trials, tmp_path):
    import numpy as np
    from safetensors.torch import load_file

    from ranet.critic import Critic, CriticConfig, GraspCritic, load_critic
    from ranet.critic_train import load_trials, with_new_inputs

    depth, colour = tmp_path / "depth", tmp_path / "colour"
    main(["--dataset", trials, "--out", str(depth), "--epochs", "1", "--batch-size", "16", "--val-fraction", "0.3"])
    a = load_critic(str(depth))
    wide = GraspCritic(CriticConfig(rgb=True)).eval()
    wide.load_state_dict(with_new_inputs(a.state_dict(), a.cfg, wide))
    t = load_trials([trials], rgb=True)
    k = t.image[0]
    g = [gr for gr, i in zip(t.grasps, t.image, strict=True) if i == k]
    np.testing.assert_allclose(Critic(wide).score(t.depths[k], g, t.rgbs[k]), Critic(a).score(t.depths[k], g),
                               rtol=1e-5)
    # the command does the same: with a zero learning rate the depth weights stay and the colour ones stay zero
    assert main(["--dataset", trials, "--out", str(colour), "--epochs", "1", "--batch-size", "16", "--lr", "0",
                 "--val-fraction", "0.3", "--init", str(depth), "--rgb"]) == 0
    assert Critic(str(colour)).cfg.rgb
    w0, w1 = load_file(str(depth / "critic.safetensors")), load_file(str(colour / "critic.safetensors"))
    first = w1["features.0.weight"]
    assert first.shape[1] == 5 and first[:, :2].equal(w0["features.0.weight"]) and not first[:, 2:].any()


def test_a_critic_gains_the_context_channel_starting_as_it_scored_and_bad_contexts_are_refused(trials, tmp_path,
                                                                                                capsys):
    import numpy as np
    from safetensors.torch import load_file

    from pipelines._cli import run_cli
    from ranet.critic import Critic, CriticConfig, GraspCritic, load_critic
    from ranet.critic_train import load_trials, with_new_inputs

    depth, ctx = tmp_path / "depth", tmp_path / "ctx"
    main(["--dataset", trials, "--out", str(depth), "--epochs", "1", "--batch-size", "16", "--val-fraction", "0.3"])
    assert main(["--dataset", trials, "--out", str(ctx), "--epochs", "1", "--batch-size", "16", "--lr", "0",
                 "--val-fraction", "0.3", "--init", str(depth), "--context-px", "160"]) == 0
    c = Critic(str(ctx))
    assert c.cfg.context_px == 160 and c.model.features[0].in_channels == 3
    w0, w1 = load_file(str(depth / "critic.safetensors")), load_file(str(ctx / "critic.safetensors"))
    first = w1["features.0.weight"]  # with a zero learning rate the weights stay, the new channel's zero
    assert first[:, :2].equal(w0["features.0.weight"]) and not first[:, 2].any()
    a = load_critic(str(depth))
    wide = GraspCritic(CriticConfig(context_px=160.0)).eval()
    wide.load_state_dict(with_new_inputs(a.state_dict(), a.cfg, wide))
    t = load_trials([trials])
    k = t.image[0]
    g = [gr for gr, i in zip(t.grasps, t.image, strict=True) if i == k]
    np.testing.assert_allclose(Critic(wide).score(t.depths[k], g), Critic(a).score(t.depths[k], g), rtol=1e-5)
    # trained, the new channel's weights move; a colour critic with context maps the channels by name
    moved = tmp_path / "moved"
    main(["--dataset", trials, "--out", str(moved), "--epochs", "1", "--batch-size", "16", "--val-fraction", "0.3",
          "--init", str(depth), "--context-px", "160"])
    assert load_file(str(moved / "critic.safetensors"))["features.0.weight"][:, 2].any()
    both = GraspCritic(CriticConfig(context_px=160.0, rgb=True))
    st = with_new_inputs(load_critic(str(ctx)).state_dict(), c.cfg, both)["features.0.weight"]
    assert st[:, :3].equal(first) and not st[:, 3:].any()
    capsys.readouterr()
    for argv, needle in ((["--context-px", "-5"], "context px must be >= 0"),
                         (["--init", str(ctx), "--context-px", "100"], "context window of 160 px")):
        assert run_cli(main, ["--dataset", trials, "--out", str(tmp_path / "bad"), "--epochs", "1", *argv]) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1


def test_repeats_count_moved_re_tries_of_the_mined_candidates_and_leave_the_labels_as_they_were(tmp_path):
    """make_dataset --repeats: each network candidate (here ranet-dense's) is re-tried moved, one held/tried line
    per label; the labels themselves are those of the same run without re-tries (the re-tries draw from their own
    generator)."""
    from pipelines.dataset.errors import DatasetError
    from ranet.checkpoint import DEFAULT_CHECKPOINT
    from ranet.critic import DEFAULT_CRITIC
    from ranet.data import open_dataset

    def mine(name, repeats):
        cfg = DatasetConfig(out=str(tmp_path / name), scenes=2, seed=5, objects_per_scene=2, centres=1, angles=1,
                            retests=0, scene_types="pile", checkpoint=DEFAULT_CHECKPOINT, mine_top=3,
                            critic=DEFAULT_CRITIC, mine_planner="ranet-dense", repeats=repeats)
        return make_dataset(cfg), open_dataset(tmp_path / name, "jacquard")

    report, ds = mine("retried", 2)
    _, plain = mine("plain", 0)
    assert [e.name for e in ds.entries] == [e.name for e in plain.entries]
    n_retried = 0
    for e, p in zip(ds.entries, plain.entries, strict=True):
        s, q = ds.load(e), plain.load(p)
        assert s.grasps == q.grasps and s.negatives == q.negatives and q.held_fraction is None
        assert len(s.held_fraction) == len(s.grasps) + len(s.negatives)
        counts = [r for r in s.held_fraction if r is not None]
        assert len(counts) == 3 and all(n == 2 and 0 <= h <= 2 for h, n in counts)  # the network's 3, twice each
        n_retried += len(counts)
    assert report["repeats"] == 2 * n_retried and 0 <= report["repeats_held_rate"] <= 1
    with pytest.raises(DatasetError, match="needs --checkpoint"):
        DatasetConfig(out=str(tmp_path / "x"), repeats=2)
    with pytest.raises(DatasetError, match="unknown --mine-planner 'grid'; valid: ranet, ranet-dense"):
        DatasetConfig(out=str(tmp_path / "x"), checkpoint=DEFAULT_CHECKPOINT, mine_planner="grid")


def test_the_critic_learns_the_share_of_trials_that_held_and_can_keep_the_epoch_ranking_re_tried_grasps_best(
        trials, tmp_path, capsys):
    import shutil

    from pipelines._cli import run_cli
    from ranet.critic_train import load_trials
    from ranet.data import HELD_FRACTION_SUFFIX, format_held_fraction, open_dataset

    copy = tmp_path / "retried"
    shutil.copytree(trials, copy)
    ds = open_dataset(copy, "jacquard")
    counts = []
    for e in ds.entries:  # re-try counts for the trial images: some held every time, some not, some not re-tried
        s = ds.load(e)
        rows = [(2, 2) if i % 3 else (1, 2) for i in range(len(s.grasps))] + [
            (0, 2) if i % 2 else None for i in range(len(s.negatives))]
        with open(e.grasp_path[: -len("_grasps.txt")] + HELD_FRACTION_SUFFIX, "w") as f:
            f.write("".join(format_held_fraction(r) + "\n" for r in rows))
        counts += rows
    t = load_trials([str(copy)])
    assert t.target == pytest.approx([float(h) if r is None else (float(h) + r[0]) / (1 + r[1])
                                      for h, r in zip(t.held, counts, strict=True)])
    out = tmp_path / "robust"
    assert main(["--dataset", str(copy), "--out", str(out), "--epochs", "2", "--batch-size", "16",
                 "--val-fraction", "0.3", "--threads", "1", "--select", "val_auc_retried"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["train_retried"] + m["val_retried"] == sum(r is not None for r in counts) and m["val_retried"] > 0
    best = max(m["history"], key=lambda h: h["val_auc_retried"])
    assert m["best_epoch"] == best["epoch"] and m["best_val_auc"] == best["val_auc_retried"]
    assert json.loads((out / "critic.json").read_text())["select"] == "val_auc_retried"
    capsys.readouterr()
    assert run_cli(main, ["--dataset", trials, "--out", str(tmp_path / "x"), "--select", "val_auc_retried"]) == 2
    err = capsys.readouterr().err
    assert "needs re-tried grasps" in err and err.count("\n") == 1
