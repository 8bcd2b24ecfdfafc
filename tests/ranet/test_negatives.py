"""Explicit negatives (issue 25): failed trials are labels that lower quality in their footprint."""

import json

import numpy as np
import pytest
import torch

from ranet.data import NEGATIVES_SUFFIX, Normalization, open_dataset, prepare
from ranet.grasp import Grasp2D
from ranet.targets import make_targets, quality_weights
from ranet.train import _batch, grasp_loss

S = (64, 64)


def test_negative_footprints_weigh_more_unless_a_positive_labels_the_pixel():
    pos = [Grasp2D((20.0, 32.0), 0.0, 24.0, 8.0)]
    neg = [Grasp2D((44.0, 32.0), 0.0, 24.0, 8.0), Grasp2D((20.0, 32.0), 0.5, 24.0, 8.0)]  # the 2nd on the positive
    w = quality_weights(pos, neg, S, 4.0)
    q = make_targets(pos, S)[0]
    assert w[32, 44] == 4.0 and q[32, 44] == 0.0  # a failed trial: quality 0, weighed 4x
    assert w[32, 20] == 1.0 and q[32, 20] == 1.0  # the grasp that held wins its pixels
    assert w[5, 5] == 1.0 and q[5, 5] == 0.0  # unlabelled: as before
    assert np.array_equal(quality_weights(pos, [], S, 4.0), np.ones(S, np.float32))


def test_unit_weights_are_the_unweighted_loss_and_negatives_raise_it_where_quality_is_high():
    torch.manual_seed(0)
    pred = [torch.rand(2, 1, *S) for _ in range(4)]
    target = torch.from_numpy(np.stack([make_targets([], S)] * 2))
    base = grasp_loss(pred, target)
    assert torch.allclose(base, grasp_loss(pred, target, torch.ones(2, 1, *S)))
    w = torch.ones(2, 1, *S)
    w[:, :, 10:20, 10:20] = 4.0
    assert grasp_loss(pred, target, w) > base


def test_a_dataset_with_negatives_reads_them_and_one_without_reads_as_before(tiny_jacquard, tmp_path):
    import shutil

    ds = open_dataset(tiny_jacquard, "jacquard")
    assert all(ds.load(e).negatives == [] for e in ds.entries[:3])  # no _negatives.txt: no negatives
    copy = tmp_path / "with_neg"
    shutil.copytree(tiny_jacquard, copy)
    entry = open_dataset(copy, "jacquard").entries[0]
    stem = entry.grasp_path[: -len("_grasps.txt")]
    with open(stem.replace(str(tiny_jacquard), str(copy)) + NEGATIVES_SUFFIX, "w") as f:
        f.write("30.00;30.00;45.00;20.00;6.00\n")
    ds2 = open_dataset(copy, "jacquard")
    s = ds2.load(ds2.entries[0])
    assert len(s.negatives) == 1 and s.negatives[0].width_px == pytest.approx(20.0)
    assert s.grasps == ds.load(ds.entries[0]).grasps  # positives untouched
    p = prepare(s, Normalization(size=64))
    assert len(p.negatives) == 1  # warped with the image like the positives
    _, _, _, qw = _batch([s], Normalization(size=64), None, None, negative_weight=4.0)
    assert qw is not None and float(qw.max()) == 4.0
    assert _batch([s], Normalization(size=64), None, None, negative_weight=1.0)[3] is None


def test_rank_auc_is_the_probability_a_success_outranks_a_failure():
    from pipelines.batch.calibration import auc
    from ranet.ranking import rank_auc

    assert rank_auc([0.9, 0.8, 0.1, 0.2], [True, True, False, False]) == 1.0
    assert rank_auc([0.1, 0.2, 0.9, 0.8], [True, True, False, False]) == 0.0
    assert rank_auc([0.5, 0.5, 0.5], [True, False, True]) == 0.5  # ties count one half
    assert rank_auc([0.9, 0.7, 0.7, 0.2], [True, False, True, False]) == 0.875  # 3.5 of 4 pairs, one tied
    assert rank_auc([0.4, 0.6], [True, True]) is None  # one outcome only
    rng = np.random.default_rng(0)
    q, ok = rng.random(200), rng.random(200) < 0.5
    assert auc(q, ok) == rank_auc(q, ok)  # the closed loop's calibration asks the same function


def _with_negatives(src, dst):
    """A copy of the tiny dataset with a failed trial written next to each image's first positive."""
    import shutil

    from ranet.data import open_dataset

    shutil.copytree(src, dst)
    ds = open_dataset(dst, "jacquard")
    for e in ds.entries:
        s = ds.load(e)
        g = s.grasps[0]
        with open(e.grasp_path[: -len("_grasps.txt")] + NEGATIVES_SUFFIX, "w") as f:
            f.write(f"{(g.center[0] + 17) % 64:.2f};{(g.center[1] + 23) % 64:.2f};{np.degrees(g.angle):.2f};"
                    f"{g.width_px:.2f};{g.jaw_px:.2f}\n")
    return str(dst)


def test_validation_scores_the_quality_ranking_of_trials_and_can_choose_the_epoch_on_it(tiny_jacquard, tmp_path):
    from ranet.data import open_dataset
    from ranet.train import TrainConfig, train

    data = _with_negatives(tiny_jacquard, tmp_path / "neg")
    m = train(TrainConfig(dataset=data, out=str(tmp_path / "run"), epochs=2, batch_size=4, base_width=8, size=64,
                          progress=False, augment=False, select_on="quality_auc", split="image", seed=1))
    n_val = m["val_images"]
    rows = m["epochs"]
    assert all(0.0 <= r["val_quality_auc"] <= 1.0 for r in rows)
    best = max(rows, key=lambda r: r["val_quality_auc"])  # first of equals
    assert m["best_epoch"] == best["epoch"] and m["selected_on"] == "quality_auc"
    assert m["best_val_quality_auc"] == best["val_quality_auc"]
    with open(tmp_path / "run" / "config.json") as f:  # the kept checkpoint is that epoch's
        assert json.load(f)["training"]["epoch"] == best["epoch"]
    assert n_val >= 1 and len(open_dataset(data, "jacquard").entries) == 12


def test_patience_stops_a_flat_curve_and_a_resumed_stopped_run_stays_stopped(tiny_jacquard, tmp_path):
    from ranet.train import TrainConfig, train

    base = dict(dataset=tiny_jacquard, out=str(tmp_path / "run"), epochs=6, batch_size=4, base_width=8, size=64,
                progress=False, augment=False, lr=1e-12, patience=2)  # lr ~0: the curve is flat from epoch 1
    m = train(TrainConfig(**base))
    assert m["stopped_early"] and m["best_epoch"] == 1 and [r["epoch"] for r in m["epochs"]] == [1, 2, 3]
    again = train(TrainConfig(**base, resume=True))
    assert [r["epoch"] for r in again["epochs"]] == [1, 2, 3]
    full = train(TrainConfig(**{**base, "out": str(tmp_path / "full"), "patience": None}))
    assert not full["stopped_early"] and len(full["epochs"]) == 6


def test_val_fraction_sets_the_validation_share_and_bad_ones_are_refused(tiny_jacquard, tmp_path):
    from ranet.errors import RanetError
    from ranet.train import TrainConfig, train

    base = dict(dataset=tiny_jacquard, epochs=1, batch_size=4, base_width=8, size=64, progress=False,
                augment=False, split="image")
    small = train(TrainConfig(out=str(tmp_path / "a"), test_fraction=0.1, **base))
    large = train(TrainConfig(out=str(tmp_path / "b"), test_fraction=0.5, **base))
    assert small["val_images"] < large["val_images"]
    assert small["train_images"] + small["val_images"] == large["train_images"] + large["val_images"]
    for bad in (0.0, 1.0, -0.2):
        with pytest.raises(RanetError, match="--val-fraction"):
            TrainConfig(out=str(tmp_path / "c"), test_fraction=bad, **base)


def test_held_fractions_read_per_label_and_become_the_critics_targets(tiny_jacquard, tmp_path):
    """_held_fraction.txt: one held/tried (or -) per row of _grasps.txt then _negatives.txt; a re-tried grasp's
    target is the share of its trials that held, the label counting as one."""
    import shutil

    from ranet.critic import TrialSet
    from ranet.data import HELD_FRACTION_SUFFIX
    from ranet.errors import RanetError

    copy = tmp_path / "retried"
    shutil.copytree(tiny_jacquard, copy)
    ds = open_dataset(copy, "jacquard")
    entry = ds.entries[0]
    assert ds.load(entry).held_fraction is None  # no file: nothing re-tried
    stem = entry.grasp_path[: -len("_grasps.txt")]
    n_pos = len(ds.load(entry).grasps)
    with open(stem + NEGATIVES_SUFFIX, "w") as f:
        f.write("30.00;30.00;45.00;20.00;6.00\n")
    lines = ["3/5"] + ["-"] * (n_pos - 1) + ["1/5"]
    with open(stem + HELD_FRACTION_SUFFIX, "w") as f:
        f.write("\n".join(lines) + "\n")
    s = ds.load(entry)
    assert s.held_fraction == [(3, 5)] + [None] * (n_pos - 1) + [(1, 5)]
    t = TrialSet()
    t.add(s.name, s.depth, s.grasps, s.negatives, held_fraction=s.held_fraction)
    assert t.target == pytest.approx([4 / 6] + [1.0] * (n_pos - 1) + [1 / 6])
    assert t.held == [True] * n_pos + [False] and t.retried == [True] + [False] * (n_pos - 1) + [True]
    for bad, needle in ((lines[:-1], "lines for"), (["6/5"] + lines[1:], "expected 'held/tried'"),
                        (["x"] + lines[1:], "expected 'held/tried'")):
        with open(stem + HELD_FRACTION_SUFFIX, "w") as f:
            f.write("\n".join(bad) + "\n")
        with pytest.raises(RanetError, match=needle):
            ds.load(entry)
    with open(stem + HELD_FRACTION_SUFFIX, "wb") as f:  # not text: one RanetError naming the file, no traceback
        f.write(b"\xff\xfe3/5\n")
    with pytest.raises(RanetError, match="not a text file"):
        ds.load(entry)
