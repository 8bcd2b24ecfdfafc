"""ONNX export (:mod:`ranet.export`): round trip through onnxruntime, static and dynamic sizes, metadata."""

import json

import numpy as np
import pytest
import torch

from ranet.data import Normalization
from ranet.detector import GraspDetector
from ranet.errors import RanetError
from ranet.export import MAP_NAMES, export_onnx, exportable, read_metadata
from ranet.model import RanetConfig, build_model

ort = pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

TOL = 1e-4


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    m = build_model(RanetConfig(base_width=8))
    with torch.no_grad():
        m.train()
        m(torch.randn(2, 4, 64, 64))
    return m.eval()


def _session(path):
    return ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])


def test_exportable_graph_is_the_same_function(model):
    x = torch.randn(1, 4, 64, 48)
    with torch.no_grad():
        ref = torch.cat(list(model(x)), dim=1)
        torch.testing.assert_close(exportable(model)(x), ref, atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("overrides", [{}, {"hc": False}, {"hc": False, "mac": False}, {"ca": False},
                                       {"arch": "ggcnn2"}, {"arch": "grconvnet"}])
def test_runtime_graph_is_the_same_function_for_every_variant(overrides):
    # fixed size: whole-row / whole-column average pools in coordinate attention, one activation for the heads
    from ranet.runtimes import runtime_onnx

    torch.manual_seed(3)
    m = build_model(RanetConfig(base_width=8, **overrides))
    with torch.no_grad():
        m.train()
        m(torch.randn(2, 4, 64, 64))
    m.eval()
    x = torch.randn(3, 4, 64, 64, generator=torch.Generator().manual_seed(4))
    with torch.no_grad():
        ref = torch.cat(list(m(x)), dim=1)
        torch.testing.assert_close(exportable(m, static=True)(x), ref, atol=1e-5, rtol=1e-4)
    sess = ort.InferenceSession(runtime_onnx(m, 64), providers=["CPUExecutionProvider"])
    shape = sess.get_inputs()[0].shape
    assert shape[1:] == [4, 64, 64] and not isinstance(shape[0], int)  # the batch stays symbolic
    assert np.abs(sess.run(None, {"input": x.numpy()})[0] - ref.numpy()).max() <= TOL


def test_export_round_trips_through_onnxruntime(model, tmp_path):
    path = export_onnx(model, tmp_path / "m.onnx", normalization=Normalization(size=64))
    sess = _session(path)
    det = GraspDetector(model, precision="fp32")
    for shape in ((1, 4, 64, 64), (2, 4, 96, 96), (1, 4, 64, 128)):  # dynamic: batch, height, width
        x = torch.randn(*shape, generator=torch.Generator().manual_seed(sum(shape)))
        out = sess.run(["maps"], {"input": x.numpy()})[0]
        assert out.shape == (shape[0], 4, *shape[2:])
        assert np.abs(out - det.forward(x).numpy()).max() <= TOL


def test_static_export_fixes_the_input(model, tmp_path):
    path = export_onnx(model, tmp_path / "s.onnx", opset=18, dynamic_size=False, normalization=Normalization(size=64))
    sess = _session(path)
    assert sess.get_inputs()[0].shape == [1, 4, 64, 64]
    x = torch.randn(1, 4, 64, 64)
    out = sess.run(None, {"input": x.numpy()})[0]
    assert np.abs(out - GraspDetector(model, precision="fp32").forward(x).numpy()).max() <= TOL


def test_metadata_holds_the_normalization(model, tmp_path):
    norm = Normalization(size=64)
    meta = read_metadata(export_onnx(model, tmp_path / "m.onnx", normalization=norm))
    assert Normalization.from_dict(json.loads(meta["ranet.normalization"])) == norm
    assert RanetConfig.from_dict(json.loads(meta["ranet.model"])) == model.config
    assert meta["ranet.outputs"].split(",") == list(MAP_NAMES)


def test_export_errors(model, tmp_path):
    with pytest.raises(RanetError, match="opset must be an integer from"):
        export_onnx(model, tmp_path / "m.onnx", opset=5)
    with pytest.raises(RanetError, match="does not exist"):
        export_onnx(model, tmp_path / "missing" / "m.onnx")
    with pytest.raises(RanetError, match="does not exist"):
        export_onnx(tmp_path / "no_checkpoint", tmp_path / "m.onnx")
    (tmp_path / "bad.onnx").write_bytes(b"not a model")
    with pytest.raises(RanetError, match="not a readable ONNX model"):
        read_metadata(tmp_path / "bad.onnx")


@pytest.mark.parametrize("n_in, n_out", [(112, 224), (56, 224), (7, 28), (5, 12), (8, 8)])
def test_bilinear_matrix_is_torch_bilinear_resizing(n_in, n_out):
    import torch.nn.functional as F

    from ranet.export import bilinear_matrix

    x = torch.randn(2, 3, n_in, n_in + 3, generator=torch.Generator().manual_seed(n_in))
    ref = F.interpolate(x, size=(n_out, n_out + 5), mode="bilinear", align_corners=False)
    rows = torch.from_numpy(bilinear_matrix(n_in, n_out))
    cols = torch.from_numpy(bilinear_matrix(n_in + 3, n_out + 5))
    assert rows.shape == (n_out, n_in) and torch.allclose(rows.sum(1), torch.ones(n_out))
    torch.testing.assert_close(rows @ x @ cols.T, ref, atol=1e-4, rtol=1e-4)  # torch rounds its source index in fp32
