"""ONNX export and the ONNX Runtime predictor (extra ``[onnx]``, installed by the test extra)."""

from __future__ import annotations

import json

import numpy as np
import onnx
import pytest
import torch

from ompl_belief.cli import main
from ompl_belief.learning import ENCODING_VERSION, encode_problem
from ompl_belief.learning.export import ONNX_FORMAT, OnnxUNet, load_onnx
from ompl_belief.learning.inference import predict_density, predict_images, predict_problem
from ompl_belief.learning.model import UNet, UNetConfig
from ompl_belief.learning.weights import (WeightsError, load_default_model, load_weights,
                                          save_weights, state_sha256)
from ompl_belief.scenes import literature_scene

GRID = (16, 32)  # not square: a swapped grid would be caught


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """A tiny trained-looking model saved as weights and exported through the CLI (one export,
    ~8 s: the torch.export-based exporter dominates)."""
    d = tmp_path_factory.mktemp("onnx")
    torch.manual_seed(5)
    model = UNet(UNetConfig(depth=2, base_channels=4))
    with torch.no_grad():  # non-trivial biases so the outputs are not near-constant
        for p in model.parameters():
            p.add_(0.05 * torch.randn_like(p))
    weights = str(d / "w.pt")
    save_weights(weights, model, grid=GRID, metrics={"val_iou": 0.5}, recipe={"epochs": 1})
    onnx_path = str(d / "w.onnx")
    assert main(["export", weights, "--out", onnx_path]) == 0
    model, _ = load_weights(weights)
    return model, onnx_path


def test_onnx_matches_pytorch(exported):
    model, path = exported
    runner = load_onnx(path)
    assert runner.grid == GRID and runner.config == model.config
    problems = [literature_scene(k) for k in range(4)]
    a = predict_density(model, problems)
    b = predict_density(runner, problems)
    assert b.shape == (4,) + GRID and b.dtype == np.float32
    np.testing.assert_allclose(b, a, rtol=0, atol=2e-6)
    assert np.ptp(a) > 1e-3  # the comparison is not between constants
    np.testing.assert_allclose(predict_problem(runner, problems[2]), a[2], rtol=0, atol=2e-6)
    x = encode_problem(problems[1], GRID)[None]
    np.testing.assert_allclose(predict_images(runner, x, logits=True),
                               predict_images(model, x, logits=True), rtol=0, atol=1e-5)
    # deterministic
    np.testing.assert_array_equal(predict_density(runner, problems), b)


def test_onnx_metadata_carries_the_weights_identity(exported):
    model, path = exported
    meta = OnnxUNet(path).meta
    assert meta["format"] == ONNX_FORMAT
    assert meta["state_sha256"] == state_sha256(model.state_dict())
    assert meta["grid"] == list(GRID) and meta["encoding_version"] == ENCODING_VERSION
    assert meta["metrics"] == {"val_iou": 0.5} and meta["recipe"] == {"epochs": 1}


def _rewrite(src, dst, edit):
    proto = onnx.load(src)
    props = {p.key: p.value for p in proto.metadata_props}
    edit(props)
    del proto.metadata_props[:]
    for k, v in props.items():
        proto.metadata_props.add(key=k, value=v)
    onnx.save(proto, dst)


def test_onnx_load_rejects_bad_files(exported, tmp_path):
    _, path = exported
    data = open(path, "rb").read()
    trunc = tmp_path / "trunc.onnx"
    trunc.write_bytes(data[: len(data) // 3])
    with pytest.raises(WeightsError, match="trunc.onnx.*truncated"):
        OnnxUNet(str(trunc))
    with pytest.raises(FileNotFoundError, match="ompl-belief export"):
        OnnxUNet(str(tmp_path / "absent.onnx"))

    bare = str(tmp_path / "bare.onnx")
    _rewrite(path, bare, lambda p: p.clear())
    with pytest.raises(WeightsError, match="no 'ompl_belief' metadata"):
        OnnxUNet(bare)

    def old_encoding(p):
        meta = json.loads(p["ompl_belief"])
        meta["encoding_version"] = ENCODING_VERSION + 1
        p["ompl_belief"] = json.dumps(meta)

    other = str(tmp_path / "enc.onnx")
    _rewrite(path, other, old_encoding)
    with pytest.raises(WeightsError, match="encoding version"):
        OnnxUNet(other)
    with pytest.raises(WeightsError, match="grid 16x32, requested 32x16"):
        OnnxUNet(path, grid=(32, 16))
    with pytest.raises(ValueError, match=r"shape \(B, 3, 16, 32\)"):
        OnnxUNet(path).logits(np.zeros((1, 3, 32, 16), np.float32))


def test_load_default_model_backend_is_validated():
    with pytest.raises(ValueError, match="backend must be 'torch' or 'onnx'"):
        load_default_model(backend="tensorrt")
