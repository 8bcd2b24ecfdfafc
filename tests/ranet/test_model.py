import itertools

import pytest
import torch

from ranet.errors import RanetError
from ranet.model import GraspMaps, RanetConfig, build_model, count_flops, count_parameters

COMBOS = list(itertools.product([True, False], repeat=3))


@pytest.mark.parametrize("hc,mac,ca", COMBOS)
def test_ablation_shapes_and_ranges(hc, mac, ca):
    model = build_model(RanetConfig(in_channels=4, base_width=8, hc=hc, mac=mac, ca=ca)).eval()
    with torch.no_grad():
        out = model(torch.randn(2, 4, 64, 48))
    assert isinstance(out, GraspMaps)
    for t in out:
        assert t.shape == (2, 1, 64, 48)
    assert 0 <= out.quality.min() and out.quality.max() <= 1
    assert 0 <= out.width.min() and out.width.max() <= 1
    assert -1 <= out.cos.min() and out.sin.max() <= 1


def test_parameter_counts_all_differ_and_parts_removed():
    counts = {c: count_parameters(build_model(RanetConfig(base_width=8, hc=c[0], mac=c[1], ca=c[2])))
              for c in COMBOS}
    assert len(set(counts.values())) == 8
    full = build_model(RanetConfig(base_width=8))
    no_mac = build_model(RanetConfig(base_width=8, mac=False))
    no_ca = build_model(RanetConfig(base_width=8, ca=False))
    assert full.mac is not None and no_mac.mac is None
    assert no_ca.dec1.ca is None and full.dec1.ca is not None
    mac_params = sum(p.numel() for p in full.mac.parameters())
    assert counts[(True, True, True)] - counts[(True, False, True)] == mac_params


@pytest.mark.parametrize("in_channels", [1, 3, 4])
@pytest.mark.parametrize("arch", ["ranet", "ggcnn2", "grconvnet"])
def test_archs_and_inputs(arch, in_channels):
    model = build_model(RanetConfig(in_channels=in_channels, base_width=8, arch=arch)).eval()
    with torch.no_grad():
        out = model(torch.randn(1, in_channels, 64, 64))
    assert [tuple(t.shape) for t in out] == [(1, 1, 64, 64)] * 4


def test_flops_and_config_roundtrip():
    cfg = RanetConfig(base_width=8, hc=False)
    assert RanetConfig.from_dict(cfg.to_dict()) == cfg
    small = count_flops(build_model(RanetConfig(base_width=8)), 64)
    big = count_flops(build_model(RanetConfig(base_width=16)), 64)
    assert 0 < small < big


def test_xavier_init_biases_zero():
    model = build_model(RanetConfig(base_width=8))
    assert torch.all(model.heads.proj[0].bias == 0)


@pytest.mark.parametrize("kwargs", [{"in_channels": 2}, {"arch": "unet"}, {"base_width": 0}])
def test_bad_config(kwargs):
    with pytest.raises(RanetError):
        RanetConfig(**kwargs)
    with pytest.raises(RanetError, match="unknown model config keys"):
        RanetConfig.from_dict({"widht": 3})
