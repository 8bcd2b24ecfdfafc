"""Explicit negatives (issue 25): failed trials are labels that lower quality in their footprint."""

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
