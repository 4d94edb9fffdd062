"""Tests for the U-Net model, weights files, inference and metrics (fast, CPU, tiny grids)."""

from __future__ import annotations

import io
import os

import numpy as np
import pytest
import torch

from ompl_belief.learning import ENCODING_VERSION, encode_problem
from ompl_belief.learning.inference import predict_density, predict_images, predict_problem
from ompl_belief.learning.metrics import (
    bce_with_logits,
    binary_cross_entropy,
    coverage,
    dice,
    evaluate_arrays,
    iou,
    path_points,
    point_pixels,
    waypoint_coverage,
)
from ompl_belief.learning.model import UNet, UNetConfig, check_grid
from ompl_belief.learning.weights import (
    REQUIRED_META,
    WEIGHTS_FORMAT,
    UNet_Weights,
    WeightsError,
    get_weight,
    load_weights,
    save_weights,
    state_sha256,
    unet,
)
from ompl_belief.scenes import literature_scene

SMALL = UNetConfig(depth=2, base_channels=4)


def _model(cfg=SMALL, seed=0):
    torch.manual_seed(seed)
    return UNet(cfg)


# ---------------------------------------------------------------------------- model


@pytest.mark.parametrize("depth,grid", [(1, (2, 2)), (2, (16, 16)), (2, (16, 32)), (3, (24, 40)),
                                        (3, (64, 64))])
def test_output_shape_and_dtype(depth, grid):
    m = _model(UNetConfig(depth=depth, base_channels=4))
    x = torch.rand(2, 3, *grid)
    y = m(x)
    assert y.shape == (2, 1) + grid
    assert y.dtype == torch.float32
    assert all(p.dtype == torch.float32 for p in m.parameters())
    p = m.predict(x)
    assert torch.all((p >= 0) & (p <= 1))


def test_bad_grid_error_names_grid_depth_and_nearest_sizes():
    m = _model(UNetConfig(depth=3, base_channels=4))
    with pytest.raises(ValueError) as exc:
        m(torch.zeros(1, 3, 60, 64))
    msg = str(exc.value)
    assert "60x64" in msg and "depth 3" in msg and "56" in msg and "64" in msg
    with pytest.raises(ValueError, match="N2=20 -> 16 or 24"):
        check_grid((16, 20), 3)
    with pytest.raises(ValueError, match="multiples of 2\\*\\*3 = 8"):
        check_grid((4, 4), 3)


def test_bad_channels_and_rank():
    m = _model()
    with pytest.raises(ValueError, match="4 channels, the model expects 3"):
        m(torch.zeros(1, 4, 16, 16))
    with pytest.raises(ValueError, match="shape"):
        m(torch.zeros(3, 16, 16))


def test_config_roundtrip_and_validation():
    cfg = UNetConfig(depth=4, base_channels=8, convs_per_block=2, upsample="bilinear")
    assert UNetConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown UNetConfig fields"):
        UNetConfig.from_dict({"depth": 2, "width": 3})
    for bad in ({"depth": 0}, {"base_channels": 2.5}, {"upsample": "cubic"}, {"depth": True}):
        with pytest.raises(ValueError):
            UNetConfig(**bad)
    assert UNet(depth=2, base_channels=4).config == SMALL
    m = _model(UNetConfig(depth=2, base_channels=4, upsample="bilinear", convs_per_block=2))
    assert m(torch.zeros(1, 3, 8, 8)).shape == (1, 1, 8, 8)


def test_default_config_is_small():
    m = UNet()
    assert m.config == UNetConfig(depth=3, base_channels=16)
    assert m.num_params == sum(p.numel() for p in m.parameters())
    assert 50_000 < m.num_params < 500_000  # a few 100k at most (about 1.2 MB as float32)


def test_channels_last_layout_is_transparent():
    """Weights/feature maps are NHWC internally; inputs of either layout give the same logits,
    the output is standard-contiguous and the state digest ignores strides."""
    m = _model().eval()
    assert all(p.is_contiguous(memory_format=torch.channels_last)
               for p in m.parameters() if p.dim() == 4)
    x = torch.rand(2, 3, 16, 16, generator=torch.Generator().manual_seed(3))
    with torch.inference_mode():
        a = m(x)
        b = m(x.contiguous(memory_format=torch.channels_last))
    assert a.is_contiguous() and a.shape == (2, 1, 16, 16)
    assert torch.equal(a, b)
    ref = UNet(m.config)  # same weights copied into a plain NCHW (row-major) state
    plain = {k: v.contiguous() for k, v in m.state_dict().items()}
    ref.load_state_dict(plain)
    ref = ref.to(memory_format=torch.contiguous_format)
    assert all(p.is_contiguous() for p in ref.parameters())
    assert state_sha256(plain) == state_sha256(m.state_dict()) == state_sha256(ref.state_dict())
    with torch.inference_mode():
        torch.testing.assert_close(ref(x), a, rtol=0, atol=1e-5)


# ---------------------------------------------------------------------------- inference


def test_predictions_deterministic_and_batch_consistent():
    m = _model()
    m.train()  # predict_* must switch to eval mode and restore the flag
    problems = [literature_scene(k) for k in range(3)]
    a = predict_density(m, problems, (16, 16))
    b = predict_density(m, problems, (16, 16))
    assert a.shape == (3, 16, 16) and a.dtype == np.float32
    assert np.array_equal(a, b)
    assert m.training
    single = predict_problem(m, problems[1], (16, 16))
    assert single.shape == (16, 16)
    assert np.array_equal(single, predict_problem(m, problems[1], (16, 16)))
    np.testing.assert_allclose(single, a[1], rtol=0, atol=1e-6)
    x = encode_problem(problems[2], (16, 16))[None]
    np.testing.assert_array_equal(predict_images(m, x, threads=1)[0],
                                  predict_images(m, x, threads=1)[0])
    assert torch.get_num_threads() >= 1
    logits = predict_images(m, x, logits=True)
    np.testing.assert_allclose(1 / (1 + np.exp(-logits)), predict_images(m, x), atol=1e-6)


def test_inference_restores_threads():
    m = _model()
    before = torch.get_num_threads()
    predict_problem(m, literature_scene(0), (16, 16))
    assert torch.get_num_threads() == before


def test_model_grid_used_by_default(tmp_path):
    m = _model()
    path = str(tmp_path / "w.pt")
    save_weights(path, m, grid=(32, 16))
    loaded, _ = load_weights(path)
    assert loaded.grid == (32, 16)
    assert predict_problem(loaded, literature_scene(0)).shape == (32, 16)


# ---------------------------------------------------------------------------- weights files


@pytest.fixture
def weights_file(tmp_path):
    m = _model()
    path = str(tmp_path / "w.pt")
    meta = save_weights(path, m, grid=(16, 16), dataset={"digest": "abc", "counts": {"train": 3}},
                        recipe={"epochs": 1}, metrics={"val_bce": 0.1})
    return path, m, meta


def test_weights_schema(weights_file):
    path, m, meta = weights_file
    raw = torch.load(path, weights_only=True)  # plain dict: no pickled classes
    assert raw["format"] == WEIGHTS_FORMAT
    assert set(REQUIRED_META) <= set(raw["meta"])
    loaded, meta2 = load_weights(path)
    assert meta2 == meta
    assert meta["num_params"] == sum(p.numel() for p in loaded.parameters()) == m.num_params
    assert meta["state_sha256"] == state_sha256(loaded.state_dict()) == state_sha256(m.state_dict())
    assert meta["grid"] == [16, 16] and meta["channels"] == "O/T/I" and meta["output"] == "logits"
    assert meta["encoding_version"] == ENCODING_VERSION
    assert meta["config"] == SMALL.to_dict()
    assert meta["package"] == "ompl-belief" and meta["package_version"]
    assert meta["dataset"]["digest"] == "abc" and meta["metrics"]["val_bce"] == 0.1
    for k, v in m.state_dict().items():
        assert torch.equal(v, loaded.state_dict()[k])
    assert not loaded.training
    assert os.path.getsize(path) < 5_000_000


def _rewrite(path, mutate):
    obj = torch.load(path, weights_only=True)
    mutate(obj)
    torch.save(obj, path)


def test_load_rejects_truncated_and_empty(weights_file, tmp_path):
    path, _, _ = weights_file
    data = open(path, "rb").read()
    bad = str(tmp_path / "truncated.pt")
    open(bad, "wb").write(data[: len(data) // 2])
    with pytest.raises(WeightsError, match="truncated or corrupt") as exc:
        load_weights(bad)
    assert bad in str(exc.value) and "ompl-belief train" in str(exc.value)
    empty = str(tmp_path / "empty.pt")
    open(empty, "wb").close()
    with pytest.raises(WeightsError, match="empty"):
        load_weights(empty)
    with pytest.raises(FileNotFoundError):
        load_weights(str(tmp_path / "missing.pt"))


def test_load_rejects_pickled_objects(tmp_path):
    path = str(tmp_path / "module.pt")
    torch.save(_model(), path)  # a whole pickled nn.Module, not a plain dict
    with pytest.raises(WeightsError, match="cannot be loaded safely"):
        load_weights(path)


def test_load_rejects_wrong_format_and_encoding(weights_file):
    path, _, _ = weights_file
    _rewrite(path, lambda o: o["meta"].__setitem__("encoding_version", ENCODING_VERSION + 1))
    with pytest.raises(WeightsError, match="encoding version"):
        load_weights(path)
    _rewrite(path, lambda o: (o["meta"].__setitem__("encoding_version", ENCODING_VERSION),
                              o.__setitem__("format", "ompl-belief/unet-weights@0")))
    with pytest.raises(WeightsError, match="has format"):
        load_weights(path)


def test_alpha_channel_weights_roundtrip_and_channel_mismatch(tmp_path):
    m = _model(UNetConfig(depth=2, base_channels=4, in_channels=4))
    path = str(tmp_path / "a.pt")
    meta = save_weights(path, m, grid=(16, 16))
    assert meta["channels"] == "O/T/I/A"
    loaded, _ = load_weights(path)
    p = literature_scene(3)
    d = predict_problem(loaded, p)
    assert d.shape == (16, 16)
    assert not np.array_equal(d, predict_problem(loaded, p.replace(alpha=2.0)))  # A is read
    obj = torch.load(path, weights_only=True)
    obj["meta"]["channels"] = "O/T/I"
    bad = str(tmp_path / "bad.pt")
    torch.save(obj, bad)
    with pytest.raises(WeightsError, match="records channels 'O/T/I' but its architecture takes 4"):
        load_weights(bad)
    obj["meta"]["channels"] = "O/T/I/X"
    torch.save(obj, bad)
    with pytest.raises(WeightsError, match="expects input channels 'O/T/I/X'"):
        load_weights(bad)


def test_load_rejects_grid_and_architecture_mismatch(weights_file):
    path, _, _ = weights_file
    with pytest.raises(WeightsError, match="trained on grid 16x16, requested grid 32x32"):
        load_weights(path, grid=(32, 32))
    with pytest.raises(WeightsError, match="'base_channels' expected value 4 but got 8"):
        load_weights(path, config=UNetConfig(depth=2, base_channels=8))
    obj = torch.load(path, weights_only=True)

    def wrong_arch(o):
        o["meta"]["config"] = UNetConfig(depth=2, base_channels=8).to_dict()

    _rewrite(path, wrong_arch)
    with pytest.raises(WeightsError, match="state_dict does not match its recorded architecture"):
        load_weights(path)
    torch.save(obj, path)

    def bad_grid(o):
        o["meta"]["grid"] = [18, 16]

    _rewrite(path, bad_grid)
    with pytest.raises(WeightsError, match="invalid grid"):
        load_weights(path)
    torch.save(obj, path)
    _rewrite(path, lambda o: o["meta"].__setitem__("num_params", 7))
    with pytest.raises(WeightsError, match="num_params=7"):
        load_weights(path)
    torch.save(obj, path)

    def tamper(o):
        k = next(iter(o["state_dict"]))
        o["state_dict"][k] = o["state_dict"][k] + 1.0

    _rewrite(path, tamper)
    with pytest.raises(WeightsError, match="SHA-256"):
        load_weights(path)
    torch.save(obj, path)
    _rewrite(path, lambda o: o["meta"].pop("recipe"))
    with pytest.raises(WeightsError, match="lacks meta fields"):
        load_weights(path)


def test_default_weights_entry():
    assert UNet_Weights.DEFAULT is UNet_Weights.LITERATURE64_V1
    assert get_weight("DEFAULT") is UNet_Weights.DEFAULT
    assert get_weight("UNet_Weights.DEFAULT") is UNet_Weights.DEFAULT
    assert UNet_Weights.verify("DEFAULT") is UNet_Weights.DEFAULT
    with pytest.raises(ValueError, match="Invalid weight name provided"):
        get_weight("UNet_Weights.NOPE")
    with pytest.raises(TypeError, match="Invalid Weight class"):
        UNet_Weights.verify(3)
    w = UNet_Weights.DEFAULT.value
    assert w.path.endswith(os.path.join("learning", "weights", "unet_default.pt"))
    assert w.meta["channels"] == "O/T/I" and w.meta["encoding_version"] == ENCODING_VERSION
    # (the shipped file itself is checked in tests/test_default_weights.py)


def test_packaged_entry_errors(weights_file, tmp_path):
    from ompl_belief.learning.weights import Weights

    missing = Weights(filename=str(tmp_path / "absent.pt"), config=SMALL, grid=(16, 16))
    with pytest.raises(FileNotFoundError, match="ompl-belief train"):
        missing.load()
    with pytest.raises(FileNotFoundError, match="ompl-belief export"):
        missing.load_onnx()
    path, m, _ = weights_file
    ok = Weights(filename=path, config=m.config, grid=(16, 16))
    assert ok.load()[1]["state_sha256"] == state_sha256(m.state_dict())
    swapped = Weights(filename=path, config=m.config, grid=(16, 16),
                      meta={"_sha256_prefix": "00000000"})
    with pytest.raises(WeightsError, match="expects 00000000.*replaced or is corrupt"):
        swapped.load()


def test_builder_kwargs_must_match_weights(weights_file):
    path, m, _ = weights_file
    assert isinstance(unet(), UNet) and unet(depth=2, base_channels=4).config == SMALL
    loaded = unet(weights=path, depth=2)
    assert loaded.config == SMALL
    with pytest.raises(ValueError, match="'depth' expected value 2 but got 3"):
        unet(weights=path, depth=3)
    with pytest.raises(ValueError, match="'depth' expected value 3 but got 4"):
        unet(weights="DEFAULT", depth=4)


def test_weights_bytes_roundtrip_through_buffer(weights_file):
    path, _, meta = weights_file
    buf = io.BytesIO(open(path, "rb").read())
    obj = torch.load(buf, weights_only=True)
    assert state_sha256(obj["state_dict"]) == meta["state_sha256"]


# ---------------------------------------------------------------------------- metrics


def test_iou_dice_known_masks():
    label = np.zeros((4, 4), np.float32)
    label[0, :] = 1  # 4 pixels
    dens = np.zeros((4, 4), np.float32)
    dens[0, :2] = 0.9  # 2 hits
    dens[1, 0] = 0.7  # 1 false positive
    dens[2, 2] = 0.5  # exactly the threshold: not above it
    assert iou(dens, label) == pytest.approx(2 / 5)
    assert dice(dens, label) == pytest.approx(2 * 2 / (3 + 4))
    assert iou(np.zeros((3, 3)), np.zeros((3, 3))) == 1.0
    assert dice(np.zeros((3, 3)), np.zeros((3, 3))) == 1.0
    assert iou(np.ones((3, 3)), np.zeros((3, 3))) == 0.0
    batch = iou(np.stack([dens, label]), np.stack([label, label]))
    np.testing.assert_allclose(batch, [0.4, 1.0])
    assert iou(dens, label, threshold=0.8) == pytest.approx(2 / 4)
    with pytest.raises(ValueError, match="same shape"):
        iou(dens, label[:3])


def test_bce_values():
    y = np.array([[1.0, 0.0], [1.0, 0.0]])
    p = np.array([[0.9, 0.1], [0.5, 0.5]])
    expected = np.mean([-np.log(0.9), -np.log(0.9), -np.log(0.5), -np.log(0.5)])
    assert binary_cross_entropy(p, y) == pytest.approx(expected)
    z = np.log(p / (1 - p))
    assert bce_with_logits(z, y) == pytest.approx(expected)
    ref = torch.nn.functional.binary_cross_entropy_with_logits(torch.tensor(z), torch.tensor(y))
    assert bce_with_logits(z, y) == pytest.approx(float(ref))


def test_point_pixels_axis_convention():
    # Non-square grid: a transposed convention would index out of the intended pixel.
    shape = (5, 3)  # x in {0, .25, .5, .75, 1}, y in {0, .5, 1}
    ij = point_pixels([[0.0, 0.0], [1.0, 0.0], [0.25, 1.0], [0.6, 0.3], [2.0, -1.0]], shape)
    np.testing.assert_array_equal(ij, [[0, 0], [4, 0], [1, 2], [2, 1], [4, 0]])
    ij = point_pixels([[2.0, 3.0]], shape, lo=(1.0, 2.0), hi=(3.0, 4.0))
    np.testing.assert_array_equal(ij, [[2, 1]])


def test_waypoint_coverage_known_points():
    dens = np.zeros((5, 3), np.float32)
    dens[4, 0] = 1.0  # the point (x=1, y=0)
    dens[0, 0] = 0.8  # (0, 0)
    means = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    assert waypoint_coverage(dens, means) == pytest.approx(0.5)
    assert list(coverage(dens, means)) == [True, True, False, False]
    # (0, 1) would be covered under a transposed (row = y) convention: it is not here
    dens_t = np.zeros((5, 3), np.float32)
    dens_t[0, 2] = 1.0
    assert list(coverage(dens_t, means)) == [False, False, True, False]
    assert waypoint_coverage(dens, means, threshold=0.9) == pytest.approx(0.25)
    # edge points: the segment (0,0)->(1,0) runs along row y = 0; only its ends are covered
    seg = np.array([[0.0, 0.0], [1.0, 0.0]])
    pts = path_points(seg, dens.shape)
    assert pts.shape[0] > 2 and np.allclose(pts[:, 1], 0.0)
    assert waypoint_coverage(dens, seg) == 1.0
    assert waypoint_coverage(dens, seg, edges=True) < 1.0
    dens[:, 0] = 1.0
    assert waypoint_coverage(dens, seg, edges=True) == 1.0


def test_evaluate_arrays_aggregates():
    label = np.zeros((2, 4, 4), np.float32)
    label[:, 0, :] = 1
    dens = label.copy()
    dens[1] = 0
    out = evaluate_arrays(dens, label, paths=[[[0.0, 0.0], [0.0, 1.0]], [[0.0, 0.0]]])
    assert out["n"] == 2
    assert out["iou"] == pytest.approx(0.5) and out["dice"] == pytest.approx(0.5)
    assert out["iou_pooled"] == pytest.approx(0.5)
    assert out["waypoint_coverage"] == pytest.approx(2 / 3)
    assert out["full_path_coverage"] == pytest.approx(0.5)
