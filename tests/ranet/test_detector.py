import numpy as np
import pytest
import torch

from ranet.detector import GraspDetector, fold_batchnorm
from ranet.errors import RanetError
from ranet.model import RanetConfig, build_model
from ranet.runtimes import available_runtimes


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    m = build_model(RanetConfig(base_width=8))
    with torch.no_grad():
        m.train()
        m(torch.randn(2, 4, 32, 32))
    return m.eval()


def test_fold_batchnorm_same_function(model):
    x = torch.randn(1, 4, 32, 32)
    with torch.no_grad():
        for a, b in zip(model(x), fold_batchnorm(model)(x), strict=False):
            torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_detect_in_original_coordinates(model, precision):
    from ranet.data import Normalization

    det = GraspDetector(model, precision=precision, normalization=Normalization(size=64))
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (60, 100, 3), dtype=np.uint8)
    depth = rng.uniform(0.6, 0.7, (60, 100)).astype(np.float32)
    depth[:5] = np.nan
    depth[10:20, 10:20] = 0
    maps = det.predict_maps(rgb, depth)
    assert maps.filtered.quality.shape == (64, 64)
    det.postprocess = type(det.postprocess)(threshold=0.0)
    grasps = det.detect(rgb, depth, max_grasps=3)
    assert 1 <= len(grasps) <= 3
    assert all(20 <= g.center[0] <= 80 and 0 <= g.center[1] <= 60 for g in grasps)  # centred square crop
    assert [g.quality for g in grasps] == sorted((g.quality for g in grasps), reverse=True)


def test_bf16_close_to_fp32(model):
    x = torch.randn(1, 4, 64, 64)
    a = GraspDetector(model, precision="fp32").forward(x)
    b = GraspDetector(model, precision="bf16").forward(x)
    assert (a - b).abs().max() < 0.1


def test_bad_inputs(model):
    det = GraspDetector(model, precision="fp32")
    with pytest.raises(RanetError, match=r"\(10, 10, 2\)"):
        det.detect(np.zeros((10, 10, 2), np.uint8), np.zeros((10, 10), np.float32))
    with pytest.raises(RanetError, match=r"\(10, 10, 1\)"):
        det.detect(np.zeros((10, 10, 3), np.uint8), np.zeros((10, 10, 1), np.float32))
    with pytest.raises(RanetError, match="does not match"):
        det.detect(np.zeros((10, 12, 3), np.uint8), np.zeros((10, 10), np.float32))
    with pytest.raises(RanetError, match="precision"):
        GraspDetector(model, precision="int4")


@pytest.mark.parametrize("runtime", available_runtimes())
def test_detector_runs_every_installed_runtime(model, runtime):
    from ranet.data import Normalization

    x = torch.randn(1, 4, 64, 64, generator=torch.Generator().manual_seed(5))
    ref = GraspDetector(model, precision="fp32").forward(x)
    det = GraspDetector(model, runtime=runtime, normalization=Normalization(size=64))
    assert det.runtime.name == runtime and det.precision == det.runtime.precision
    assert (det.forward(x) - ref).abs().max() <= (1e-4 if det.precision == "fp32" else 0.05)
    maps = det.predict_maps(np.zeros((64, 64, 3), np.uint8), np.full((64, 64), 0.65, np.float32))
    assert maps.raw["quality"].shape == (64, 64)


def test_detector_unknown_runtime_lists_the_choices(model):
    with pytest.raises(RanetError, match="unknown runtime 'tensorrt'; choose one of torch_fp32"):
        GraspDetector(model, runtime="tensorrt")
