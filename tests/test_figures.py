"""Tests for the model figures (prediction vs label, circle study) and ``ompl-belief figures``:
tiny untrained U-Net, small grids, the fake straight-line labeller of ``test_training``."""

from __future__ import annotations

import argparse
import os
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from ompl_belief.dataset import generate
from ompl_belief.learning.cli import add_learning_commands
from ompl_belief.learning.figures import example_label, plot_circle_study, plot_predictions
from ompl_belief.learning.model import UNet, UNetConfig
from ompl_belief.learning.weights import save_weights
from ompl_belief.scenes import literature_scene

from test_training import fake_plan

CFG = UNetConfig(depth=2, base_channels=4)
GRID = (16, 16)


def _check_png(path, min_bytes=10_000):
    import matplotlib.image as mpimg

    path = os.fspath(path)
    assert os.path.isfile(path) and os.path.getsize(path) > min_bytes
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert float(np.std(img[..., :3])) > 0.0


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    m = UNet(CFG)
    m.grid = GRID
    return m


@pytest.fixture(scope="module")
def examples():
    out = []
    for seed in (1, 2):
        problem = literature_scene(seed)
        plan = fake_plan(problem, seed=seed)
        out.append(SimpleNamespace(problem=problem, means=plan.means, covs=plan.covs))
    return out


def test_plot_predictions_writes_png(model, examples, tmp_path):
    out = plot_predictions(model, examples, tmp_path / "sub" / "pred.png")
    assert out == tmp_path / "sub" / "pred.png"
    _check_png(out)
    # tuples work too, and a non-default grid / threshold
    p, m, c = examples[0].problem, examples[0].means, examples[0].covs
    _check_png(plot_predictions(model, [(p, m, c)], tmp_path / "one.png", threshold=0.3,
                                grid=(32, 32)))
    with pytest.raises(ValueError, match="at least one"):
        plot_predictions(model, [], tmp_path / "none.png")


def test_example_label_axis_convention(examples):
    ex = examples[0]
    lab = example_label(ex.problem, ex.means, ex.covs, (32, 16), min_radius=0.1)
    assert lab.shape == (32, 16) and lab.max() == 1.0
    for x, y in (ex.means[0], ex.means[-1]):  # the tube covers both ends (axis 0 = x)
        assert lab[int(round(x * 31)), int(round(y * 15))] == 1.0
    assert lab.sum() < example_label(ex.problem, ex.means, ex.covs, (32, 16), 0.2).sum()


def test_plot_circle_study_writes_png(model, examples, tmp_path):
    out = plot_circle_study(model, examples[0].problem, 3, tmp_path / "circle.png")
    assert out == tmp_path / "circle.png"
    _check_png(out)


@pytest.fixture(scope="module")
def tiny_ds(tmp_path_factory):
    root = str(tmp_path_factory.mktemp("fig_ds"))
    s = generate(root, 3, 7, split="test", labeller="test_training:fake_plan", executor="serial",
                 progress=False, shard_size=8, node_budget=10, time_limit=5.0)
    assert s["examples"] == 3, s
    return root


def test_cli_figures(model, tiny_ds, tmp_path, capsys):
    weights = str(tmp_path / "w.pt")
    save_weights(weights, model, grid=GRID)
    parser = argparse.ArgumentParser(prog="ompl-belief")
    add_learning_commands(parser.add_subparsers(dest="command", required=True))
    out = tmp_path / "figs"
    args = parser.parse_args(["figures", weights, tiny_ds, "--out", str(out), "--count", "5",
                              "--seed", "2"])
    assert args.func(args) == 0
    printed = capsys.readouterr().out.split()
    assert printed == [str(out / "predictions.png"), str(out / "circle_study.png")]
    for name in ("predictions.png", "circle_study.png"):
        _check_png(out / name)
    # errors are reported, not raised
    args = parser.parse_args(["figures", weights, tiny_ds, "--out", str(out), "--split", "val"])
    assert args.func(args) == 2
    assert "ompl-belief figures: error" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parser.parse_args(["figures", weights, tiny_ds, "--out", str(out), "--count", "0"])
