"""Learning components: the O/T/I image encoding of a problem, the tube label of a path, and the
U-Net path-density model (training, metrics, weights files, inference).

See :mod:`ompl_belief.learning.encoding` for the grid and axis convention
(``image[i, j]`` is the workspace point ``(x = i / (N1 - 1), y = j / (N2 - 1))``). The
torch-based parts (:mod:`.model`, :mod:`.train`, :mod:`.metrics`, :mod:`.weights`,
:mod:`.inference`, :mod:`.export`) are imported lazily on first attribute access, so the encoding stays
importable without loading PyTorch.
"""

from .encoding import (
    ENCODING_VERSION,
    GRID_DEFAULT,
    CHANNELS,
    CHANNELS_ALPHA,
    channels_for,
    encode_problem,
    grid_points,
    label_tube,
)

_LAZY = {
    "UNet": "model",
    "UNetConfig": "model",
    "check_grid": "model",
    "train_unet": "train",
    "dataset_identity": "train",
    "evaluate": "metrics",
    "evaluate_arrays": "metrics",
    "iou": "metrics",
    "dice": "metrics",
    "binary_cross_entropy": "metrics",
    "bce_with_logits": "metrics",
    "waypoint_coverage": "metrics",
    "point_pixels": "metrics",
    "WEIGHTS_FORMAT": "weights",
    "WeightsError": "weights",
    "Weights": "weights",
    "UNet_Weights": "weights",
    "get_weight": "weights",
    "unet": "weights",
    "load_default_model": "weights",
    "save_weights": "weights",
    "load_weights": "weights",
    "state_sha256": "weights",
    "export_onnx": "export",
    "OnnxUNet": "export",
    "load_onnx": "export",
    "predict_density": "inference",
    "predict_problem": "inference",
    "predict_images": "inference",
    "PathDensityMixture": "sampler",
    "LearnedBeliefSampler": "sampler",
    "LearnedValidStateSampler": "sampler",
    "LearnedSampling": "sampler",
    "use_learned_sampler": "sampler",
    "add_learning_commands": "cli",
    "plot_predictions": "figures",
    "plot_circle_study": "figures",
}

#: Exported names that differ from the attribute in their module: the training function is
#: ``train_unet`` here because ``ompl_belief.learning.train`` is (and must stay) the submodule.
_ALIASES = {"train_unet": "train"}

__all__ = [
    "ENCODING_VERSION",
    "GRID_DEFAULT",
    "CHANNELS",
    "CHANNELS_ALPHA",
    "channels_for",
    "encode_problem",
    "grid_points",
    "label_tube",
] + list(_LAZY)


def __getattr__(name):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"{__name__}.{mod}"), _ALIASES.get(name, name))
    globals()[name] = value
    return value
