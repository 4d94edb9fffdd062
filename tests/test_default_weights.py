"""The packaged default model: present, tied to the packaged dataset, and as good as its card says.

These tests re-evaluate ``UNet_Weights.DEFAULT`` on the packaged test sets (200 scenes, ~2 s)
and compare with the metrics recorded in ``UNet_Weights.DEFAULT.meta["_metrics"]`` (the numbers
of the README model card), so retraining, a changed encoding or a changed label renderer that
moves a metric fails here until the card is updated.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from ompl_belief.dataset import PACKAGED_DATASET_DIR, load_examples
from ompl_belief.learning import UNetConfig, dataset_identity, evaluate, predict_density
from ompl_belief.learning.weights import UNet_Weights, load_default_model, unet

DEFAULT = UNet_Weights.DEFAULT


@pytest.fixture(scope="module")
def model():
    assert DEFAULT.value.exists(), f"packaged weights {DEFAULT.value.path} are missing"
    return load_default_model()


def test_default_weights_match_their_entry_and_the_packaged_dataset(model):
    meta = model.meta
    assert model.config == UNetConfig() == DEFAULT.value.config
    assert model.grid == (64, 64) and meta["grid"] == [64, 64]
    recipe = meta["recipe"]
    ident = dataset_identity(PACKAGED_DATASET_DIR,
                             (recipe["train_split"], recipe["val_split"]), recipe["family"])
    assert meta["dataset"]["digest"] == ident["digest"], \
        "the default weights were trained on other shards than the packaged dataset's"
    assert ident["counts"]["train"] >= 5000 and recipe["train_examples"] == ident["counts"]["train"]
    assert recipe["best_epoch"] <= recipe["epochs_run"]
    assert unet(weights="DEFAULT").meta["state_sha256"] == meta["state_sha256"]


def test_default_weights_schema_and_file_identity(model):
    """torchvision-style schema check: entry meta, file size/hash, parameter count, pickling."""
    import copy
    import hashlib
    import os
    import pickle

    from ompl_belief.learning.weights import REQUIRED_META

    entry = DEFAULT.value
    meta = model.meta
    assert set(REQUIRED_META) <= set(meta)
    assert meta["num_params"] == sum(p.numel() for p in model.parameters()) == model.num_params
    assert meta["channels"] == entry.meta["channels"] == "O/T/I"
    assert meta["encoding_version"] == entry.meta["encoding_version"]
    assert os.path.getsize(entry.path) == entry.meta["_file_size"]
    digest = hashlib.sha256(open(entry.path, "rb").read()).hexdigest()
    assert digest.startswith(entry.meta["_sha256_prefix"]), "packaged weights file was replaced"
    assert all(name.isupper() for name in UNet_Weights.__members__)
    assert copy.copy(DEFAULT) is DEFAULT and pickle.loads(pickle.dumps(DEFAULT)) is DEFAULT


EXPECT = os.path.join(os.path.dirname(__file__), "expected", "default_model_expect.npz")
EXPECT_SCENES = (0, 1, 2)  # test/literature indices


def test_default_model_output_matches_expect_file(model):
    """Regression of the raw output on 3 fixed test scenes. Regenerate (after a deliberate
    retraining) with OMPL_BELIEF_ACCEPT=1 python -m pytest tests/test_default_weights.py."""
    examples = load_examples(PACKAGED_DATASET_DIR, "test", "literature")
    density = predict_density(model, [examples[k].problem for k in EXPECT_SCENES])
    if os.environ.get("OMPL_BELIEF_ACCEPT") == "1":
        os.makedirs(os.path.dirname(EXPECT), exist_ok=True)
        np.savez_compressed(EXPECT, density=density.astype(np.float32),
                            state_sha256=model.meta["state_sha256"])
    if not os.path.exists(EXPECT):
        raise RuntimeError(f"expect file {EXPECT} is missing: create it with "
                           "OMPL_BELIEF_ACCEPT=1 python -m pytest tests/test_default_weights.py")
    with np.load(EXPECT) as ref:
        assert str(ref["state_sha256"]) == model.meta["state_sha256"], \
            "expect file belongs to other weights: regenerate it with OMPL_BELIEF_ACCEPT=1"
        np.testing.assert_allclose(density, ref["density"], rtol=0, atol=1e-5)


@pytest.mark.parametrize("family", ["literature", "circle"])
def test_default_model_reproduces_its_model_card(model, family):
    card = DEFAULT.meta["_metrics"][f"test/{family}"]
    res = evaluate(model, PACKAGED_DATASET_DIR, "test", family)
    assert res["n"] == card["n"]
    for key, value in card.items():
        assert res[key] == pytest.approx(value, abs=2e-3), key
    # Floors well below the card's numbers: a retrained model must stay useful to the sampler.
    assert res["waypoint_coverage"] >= 0.65 and res["path_coverage"] >= 0.7
    assert res["iou"] >= 0.6


def test_packaged_onnx_export_is_the_packaged_weights(model):
    pytest.importorskip("onnxruntime", reason="extra [onnx] not installed")
    runner = load_default_model(backend="onnx")
    assert runner.meta["state_sha256"] == model.meta["state_sha256"]
    problems = [ex.problem for ex in load_examples(PACKAGED_DATASET_DIR, "test", "circle")[:8]]
    np.testing.assert_allclose(predict_density(runner, problems), predict_density(model, problems),
                               rtol=0, atol=1e-5)
    card = DEFAULT.meta["_metrics"]["test/circle"]
    res = evaluate(runner, PACKAGED_DATASET_DIR, "test", "circle")
    for key in ("bce", "iou", "waypoint_coverage"):
        assert res[key] == pytest.approx(card[key], abs=2e-3), key


def test_predict_density_example_runs(tmp_path):
    import subprocess
    import sys

    script = os.path.join(os.path.dirname(__file__), "..", "examples", "predict_density.py")
    out = tmp_path / "density.png"
    proc = subprocess.run([sys.executable, script, "--nodes", "600", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "density 64x64" in proc.stdout and "RI-RRT*: cost" in proc.stdout
    assert out.stat().st_size > 10_000


def test_plan_cli_with_the_learned_sampler(tmp_path, capsys):
    from ompl_belief.cli import main
    from ompl_belief.problem import save_problem
    from ompl_belief.scenes import default_problem

    path = save_problem(default_problem(), tmp_path / "p.yaml")
    assert main(["plan", str(path), "--planner", "ri-rrtstar", "--nodes", "800", "--seed", "3",
                 "--learned-sampler", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "learned sampler: density" in out and "mixture of 10" in out
