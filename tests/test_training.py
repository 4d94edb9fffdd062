"""Tests for U-Net training (loss decrease, best checkpoint, early stopping, exact resume),
``evaluate`` and the ``train`` / ``evaluate`` CLI, on a tiny synthetic dataset (fake labeller)."""

from __future__ import annotations

import argparse
import json
import os
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from ompl_belief.belief import propagate
from ompl_belief.dataset import generate
import ompl_belief.learning.train as train_mod
from ompl_belief.learning.cli import add_learning_commands
from ompl_belief.learning.metrics import evaluate
from ompl_belief.learning.model import UNetConfig
from ompl_belief.learning.train import dataset_identity, render_split, train
from ompl_belief.learning.weights import load_weights, state_sha256

GRID = (16, 16)
CFG = UNetConfig(depth=2, base_channels=8)
FAST = dict(grid=GRID, config=CFG, batch_size=4, lr=1e-2, threads=1, progress=False)


def fake_plan(problem, planner="ri-rrtstar", time_limit=10.0, seed=None, max_nodes=None,
              progress=False):
    """Deterministic stand-in labeller: a straight path start -> target centre."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 8))
    t = np.linspace(0.0, 1.0, n)[:, None]
    goal = 0.5 * (problem.target.lo + problem.target.hi)
    means = (1 - t) * problem.start_mean + t * goal
    W3 = np.array([problem.W[0, 0], problem.W[0, 1], problem.W[1, 1]])
    covs = [np.array([problem.start_cov[0, 0], problem.start_cov[0, 1], problem.start_cov[1, 1]])]
    for k in range(1, n):
        covs.append(propagate(covs[-1], np.linalg.norm(means[k] - means[k - 1]), W3))
    length = float(np.sum(np.linalg.norm(np.diff(means, axis=0), axis=1)))
    return SimpleNamespace(solved=True, means=means, covs=np.array(covs), cost=length,
                           length=length, info_gain=0.0, time=1e-3, num_nodes=0,
                           first_solution_time=None)


@pytest.fixture(scope="module")
def tiny_ds(tmp_path_factory):
    root = str(tmp_path_factory.mktemp("tiny_ds"))
    for split, n in (("train", 10), ("val", 4)):
        s = generate(root, n, 11, split=split, labeller="test_training:fake_plan",
                     executor="serial", progress=False, shard_size=8, node_budget=10,
                     time_limit=5.0)
        assert s["examples"] == n, s
    return root


def _losses(summary):
    return [(h["epoch"], h["train_loss"], h["val_loss"], h["lr"]) for h in summary["history"]]


def test_render_split_and_identity(tiny_ds):
    X, Y, recs = render_split(tiny_ds, "train", GRID)
    assert X.shape == (10, 3) + GRID and X.dtype == torch.float32
    assert Y.shape == (10, 1) + GRID and Y.dtype == torch.uint8
    assert len(recs) == 10 and int(Y.sum()) > 0
    ident = dataset_identity(tiny_ds, ("train", "val"))
    assert ident["counts"] == {"train": 10, "val": 4}
    assert set(ident["subsets"]) == {"train/literature", "val/literature"}
    assert ident["digest"] == dataset_identity(tiny_ds, ("train", "val"))["digest"]


def test_training_reduces_loss_and_keeps_best(tiny_ds, tmp_path):
    out = str(tmp_path / "run")
    s = train(tiny_ds, out, epochs=6, seed=1, **FAST)
    hist = s["history"]
    assert len(hist) == 6 and s["epochs_run"] == 6
    assert hist[-1]["train_loss"] < 0.7 * hist[0]["train_loss"]
    vals = [h["val_loss"] for h in hist]
    assert s["best_epoch"] == int(np.argmin(vals)) + 1
    assert s["best_val_loss"] == min(vals)
    for name in ("checkpoint.pt", "best.pt", "metrics.json", "loss_curve.png"):
        assert os.path.getsize(os.path.join(out, name)) > 0
    # the saved weights are exactly the best epoch's
    model, meta = load_weights(os.path.join(out, "best.pt"))
    ckpt = torch.load(os.path.join(out, "checkpoint.pt"), weights_only=True)
    assert ckpt["best"]["epoch"] == s["best_epoch"]
    for k, v in ckpt["best"]["state"].items():
        assert torch.equal(v, model.state_dict()[k])
    Xv, Yv, _ = render_split(tiny_ds, "val", GRID)
    with train_mod.num_threads(1):
        assert train_mod._val_loss(model, Xv, Yv) == s["best_val_loss"]
    assert meta["recipe"]["best_epoch"] == s["best_epoch"]
    assert meta["metrics"]["val_bce_training"] == s["best_val_loss"]
    assert meta["dataset"]["digest"] == dataset_identity(tiny_ds, ("train", "val"))["digest"]
    assert meta["grid"] == list(GRID) and meta["config"] == CFG.to_dict()
    on_disk = json.load(open(os.path.join(out, "metrics.json")))
    assert on_disk["best_epoch"] == s["best_epoch"]
    for key in ("val_bce", "val_iou", "val_dice", "val_waypoint_coverage", "val_path_coverage"):
        assert key in on_disk["val_metrics"]
    # evaluate() over the val split reproduces the recorded validation BCE
    res = evaluate(os.path.join(out, "best.pt"), tiny_ds, "val")
    assert res["n"] == 4 and res["grid"] == list(GRID)
    assert res["bce"] == pytest.approx(s["best_val_loss"], rel=1e-5)
    assert res["iou"] == pytest.approx(meta["metrics"]["val_iou"])


def test_resume_reproduces_unbroken_run_exactly(tiny_ds, tmp_path):
    straight = train(tiny_ds, str(tmp_path / "a"), epochs=4, seed=5, lr_drop_epoch=2, **FAST)
    part = train(tiny_ds, str(tmp_path / "b"), epochs=2, seed=5, lr_drop_epoch=2, **FAST)
    assert _losses(part) == _losses(straight)[:2]
    resumed = train(tiny_ds, str(tmp_path / "b"), epochs=4, seed=5, lr_drop_epoch=2, **FAST)
    assert _losses(resumed) == _losses(straight)  # bit for bit, including the lr drop
    assert [h["lr"] for h in straight["history"]] == [1e-2, 1e-2, 1e-5, 1e-5]
    ca = torch.load(str(tmp_path / "a" / "checkpoint.pt"), weights_only=True)
    cb = torch.load(str(tmp_path / "b" / "checkpoint.pt"), weights_only=True)
    assert state_sha256(ca["model"]) == state_sha256(cb["model"])
    wa = torch.load(str(tmp_path / "a" / "best.pt"), weights_only=True)["meta"]["state_sha256"]
    wb = torch.load(str(tmp_path / "b" / "best.pt"), weights_only=True)["meta"]["state_sha256"]
    assert wa == wb
    # a different seed gives a different curve (the seed is really used)
    other = train(tiny_ds, str(tmp_path / "c"), epochs=1, seed=6, lr_drop_epoch=2, **FAST)
    assert _losses(other)[0] != _losses(straight)[0]


def test_kill_during_epoch_then_resume(tiny_ds, tmp_path, monkeypatch):
    straight = train(tiny_ds, str(tmp_path / "a"), epochs=3, seed=4, **FAST)
    real_save = train_mod.atomic_torch_save
    calls = []

    def dying_save(obj, path):
        calls.append(path)
        if len(calls) == 2:  # killed while writing the checkpoint of epoch 2
            raise KeyboardInterrupt
        real_save(obj, path)

    monkeypatch.setattr(train_mod, "atomic_torch_save", dying_save)
    with pytest.raises(KeyboardInterrupt):
        train(tiny_ds, str(tmp_path / "b"), epochs=3, seed=4, **FAST)
    monkeypatch.setattr(train_mod, "atomic_torch_save", real_save)
    ckpt = torch.load(str(tmp_path / "b" / "checkpoint.pt"), weights_only=True)
    assert ckpt["epoch"] == 1
    resumed = train(tiny_ds, str(tmp_path / "b"), epochs=3, seed=4, **FAST)
    assert _losses(resumed) == _losses(straight)


def test_resume_with_other_arguments_is_refused(tiny_ds, tmp_path):
    out = str(tmp_path / "run")
    train(tiny_ds, out, epochs=1, seed=1, **FAST)
    with pytest.raises(ValueError, match="arguments differ.*seed"):
        train(tiny_ds, out, epochs=2, seed=2, **FAST)
    # --no-resume starts over
    s = train(tiny_ds, out, epochs=1, seed=2, resume=False, **FAST)
    assert s["epochs_run"] == 1


def test_early_stopping(tiny_ds, tmp_path, monkeypatch):
    scripted = iter([0.5, 0.4, 0.45, 0.46, 0.47, 0.1])
    monkeypatch.setattr(train_mod, "_val_loss", lambda *a, **k: next(scripted))
    s = train(tiny_ds, str(tmp_path / "run"), epochs=6, patience=2, seed=1, **FAST)
    assert s["epochs_run"] == 4 and s["stopped_early"] and s["best_epoch"] == 2
    assert s["best_val_loss"] == 0.4


def test_bad_grid_rejected_before_training(tiny_ds, tmp_path):
    with pytest.raises(ValueError, match="depth 2"):
        train(tiny_ds, str(tmp_path / "r"), epochs=1, grid=(18, 16), config=CFG, progress=False)


def test_cli_train_and_evaluate(tiny_ds, tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="ompl-belief")
    add_learning_commands(parser.add_subparsers(dest="command", required=True))
    out = str(tmp_path / "run")
    args = parser.parse_args(["train", tiny_ds, "--out", out, "--epochs", "2", "--grid", "16x16",
                              "--depth", "2", "--base-channels", "8", "--batch-size", "4",
                              "--threads", "1", "--limit-train", "6", "--quiet"])
    assert args.func(args) == 0
    assert "best epoch" in capsys.readouterr().out
    meta = load_weights(os.path.join(out, "best.pt"))[1]
    assert meta["recipe"]["train_examples"] == 6
    args = parser.parse_args(["evaluate", os.path.join(out, "best.pt"), tiny_ds, "--split", "val",
                              "--family", "literature", "--json", "--quiet"])
    assert args.func(args) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["n"] == 4 and "waypoint_coverage" in res and res["family"] == "literature"
    args = parser.parse_args(["evaluate", os.path.join(out, "best.pt"), tiny_ds, "--split", "val"])
    assert args.func(args) == 0
    assert "iou" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        parser.parse_args(["train", tiny_ds, "--out", out, "--grid", "abc"])


# ---------------------------------------------------------------------------- alpha channel


def fake_plan_by_alpha(problem, planner="ri-rrtstar", time_limit=10.0, seed=None,
                       max_nodes=None, progress=False):
    """Stand-in labeller whose path depends on alpha only: an L through the corner
    (goal_x, start_y) when alpha > 0.5 per nat, through (start_x, goal_y) otherwise."""
    goal = 0.5 * (problem.target.lo + problem.target.hi)
    x0 = np.asarray(problem.start_mean, float)
    corner = np.array([goal[0], x0[1]]) if problem.alpha > 0.5 else np.array([x0[0], goal[1]])
    means = np.array([x0, corner, goal])
    W3 = np.array([problem.W[0, 0], problem.W[0, 1], problem.W[1, 1]])
    covs = [np.array([problem.start_cov[0, 0], problem.start_cov[0, 1], problem.start_cov[1, 1]])]
    for k in (1, 2):
        covs.append(propagate(covs[-1], np.linalg.norm(means[k] - means[k - 1]), W3))
    length = float(np.sum(np.linalg.norm(np.diff(means, axis=0), axis=1)))
    return SimpleNamespace(solved=True, means=means, covs=np.array(covs), cost=length,
                           length=length, info_gain=0.0, time=1e-3, num_nodes=0,
                           first_solution_time=None)


def test_alpha_channel_model_learns_the_information_weight(tmp_path):
    """A multi-alpha subset (alpha per scene from the seed) trains a 4-channel (O/T/I/A) model
    whose prediction for the same scene changes with alpha the way the labels do."""
    from ompl_belief.dataset import load_records
    from ompl_belief.dataset.generate import scene_alpha
    from ompl_belief.learning import CHANNELS_ALPHA, label_tube, predict_problem
    from ompl_belief.scenes import literature_scene

    root = str(tmp_path / "ds")
    alphas = [0.0, 1.0]  # per nat
    for split, n in (("train", 64), ("val", 6)):
        generate(root, n, 5, split=split, labeller="test_training:fake_plan_by_alpha",
                 executor="serial", progress=False, shard_size=64, node_budget=10,
                 time_limit=5.0, alpha=alphas)
    recs = load_records(root, "train")
    assert {r["scene"]["alpha"] for r in recs} == set(alphas)
    assert all(r["scene"]["alpha"] == scene_alpha(alphas, r["scene_seed"]) for r in recs)

    cfg = UNetConfig(depth=2, base_channels=8, in_channels=4)
    s = train(root, str(tmp_path / "run"), epochs=40, seed=3, grid=GRID, config=cfg,
              batch_size=8, lr=1e-2, threads=1, progress=False, patience=40)
    model, meta = load_weights(s["weights"])
    assert meta["channels"] == "/".join(CHANNELS_ALPHA) and model.config.in_channels == 4

    hits = distinct = 0
    for k in range(8):  # unseen scenes: the prediction at alpha a is closer to a's label
        p = literature_scene(100 + k)
        d = {a: predict_problem(model, p.replace(alpha=a)) for a in alphas}
        lab = {}
        for a in alphas:
            path = fake_plan_by_alpha(p.replace(alpha=a))
            lab[a] = label_tube(path.means, path.covs, p.chi2, W3=[1e-3, 0.0, 1e-3], shape=GRID)
        if np.sum(lab[alphas[0]] != lab[alphas[1]]) < 12:
            continue  # start nearly aligned with the goal: both Ls coincide
        distinct += 1
        err = {(a, b): float(np.mean(np.abs(d[a] - lab[b]))) for a in alphas for b in alphas}
        hits += all(err[(a, a)] < err[(a, b)] for a in alphas for b in alphas if a != b)
    assert distinct >= 5 and hits >= distinct - 1, (hits, distinct)
