import json
import os
import pathlib

import pytest
import torch

from ranet import checkpoint as ck
from ranet.data import Normalization
from ranet.errors import RanetError
from ranet.model import RanetConfig, build_model


def _model(**kw):
    torch.manual_seed(0)
    m = build_model(RanetConfig(base_width=8, **kw))
    with torch.no_grad():  # non-trivial BN statistics
        m.train()
        m(torch.randn(2, 4, 32, 32))
    return m.eval()


def test_save_load_identical_outputs(tmp_path):
    model = _model()
    ck.save_checkpoint(tmp_path, model, Normalization(size=32), {"epoch": 3})
    loaded = ck.load_checkpoint(tmp_path)
    assert loaded.config == model.config and loaded.normalization.size == 32
    assert loaded.training["epoch"] == 3
    x = torch.randn(1, 4, 32, 32)
    with torch.no_grad():
        for a, b in zip(model(x), loaded.model(x), strict=False):
            assert torch.equal(a, b)
    # the weights file path works too
    assert ck.load_checkpoint(tmp_path / "model.safetensors").config == model.config


def test_missing_corrupt_and_mismatched(tmp_path):
    with pytest.raises(RanetError, match="does not exist"):
        ck.load_checkpoint(tmp_path / "nope")
    ck.save_checkpoint(tmp_path, _model(), Normalization())
    weights = tmp_path / "model.safetensors"
    data = weights.read_bytes()
    weights.write_bytes(data[: len(data) // 2])
    with pytest.raises(RanetError, match="corrupt"):
        ck.load_checkpoint(tmp_path)
    weights.write_bytes(b"not a safetensors file at all")
    with pytest.raises(RanetError, match="corrupt"):
        ck.load_checkpoint(tmp_path)
    ck.save_checkpoint(tmp_path, _model(), Normalization())
    cfg = json.loads((tmp_path / "config.json").read_text())
    cfg["model"]["base_width"] = 16
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(RanetError, match="wrong shape"):
        ck.load_checkpoint(tmp_path)
    cfg["model"]["base_width"] = 8
    cfg["model"]["mac"] = False
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(RanetError, match="unexpected"):
        ck.load_checkpoint(tmp_path)
    (tmp_path / "config.json").write_text("{broken")
    with pytest.raises(RanetError, match="not valid JSON"):
        ck.load_checkpoint(tmp_path)
    os.remove(tmp_path / "config.json")
    with pytest.raises(RanetError, match="no config.json"):
        ck.load_checkpoint(tmp_path)


def test_default_checkpoint_missing_is_clear(monkeypatch, tmp_path):
    monkeypatch.setattr(ck, "DEFAULT_CHECKPOINT", str(tmp_path / "weights" / "ranet_rgbd.safetensors"))
    with pytest.raises(RanetError, match="pipelines.train"):
        ck.load_checkpoint(None)
    assert ck.DEFAULT_CHECKPOINT.endswith("ranet_rgbd.safetensors")


def test_optimizer_roundtrip(tmp_path):
    model = _model()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    model.train()
    sum(t.sum() for t in model(torch.randn(1, 4, 32, 32))).backward()
    opt.step()
    ck.save_optimizer(str(tmp_path / "opt.safetensors"), opt)
    opt2 = torch.optim.Adam(model.parameters(), lr=1e-3)
    ck.load_optimizer(str(tmp_path / "opt.safetensors"), opt2)
    s1, s2 = opt.state_dict(), opt2.state_dict()
    assert json.dumps(s1["param_groups"]) == json.dumps(s2["param_groups"])
    assert torch.equal(s1["state"][0]["exp_avg"], s2["state"][0]["exp_avg"])


SHIPPED = sorted(str(p) for p in pathlib.Path(ck.DEFAULT_CHECKPOINT).parent.rglob("*.safetensors")
                 if not p.name.startswith("critic"))  # grasp critics are no networks: tests/ranet/test_critic.py


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: os.path.relpath(p, os.path.dirname(ck.DEFAULT_CHECKPOINT)))
def test_every_shipped_checkpoint_loads_and_finds_grasps_on_a_rendered_scene(path):
    # the default weights, the candidates and the study's baselines (usable with --checkpoint PATH)
    import numpy as np

    from pipelines.study.runtimes import render_frames
    from ranet.detector import GraspDetector

    c = ck.load_checkpoint(path)
    if "baselines" in path:
        assert c.config.arch == os.path.basename(path).split("_")[0]
    frame = next(iter(render_frames(1, seed=910001)))
    grasps = GraspDetector(path, runtime="torch_fp32").detect(frame.rgb, frame.depth, max_grasps=3)
    assert grasps and all(np.isfinite(g.quality) and g.quality >= 0.3 for g in grasps)
