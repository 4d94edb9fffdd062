"""Weights files of the U-Net (format ``ompl-belief/unet-weights@1``) and the packaged default.

File format
-----------
A weights file is ``torch.save`` of a plain ``dict`` (no pickled classes, so it loads with
``torch.load(path, weights_only=True)``)::

    {"format":     "ompl-belief/unet-weights@1",
     "state_dict": {parameter name: float32 tensor},       # UNet.state_dict()
     "meta":       {...}}                                  # see REQUIRED_META

``meta`` holds (all plain JSON-like values):

==================  ==============================================================================
``architecture``    ``"UNet"``
``config``          :meth:`UNetConfig.to_dict` (depth, base_channels, in_channels, ...)
``grid``            ``[N1, N2]`` the model was trained on (axis 0 = x, see ``encoding.py``)
``encoding_version`` :data:`~ompl_belief.learning.encoding.ENCODING_VERSION` of the inputs
``channels``        ``"O/T/I"``
``output``          ``"logits"`` (apply a sigmoid for the density)
``num_params``      ``sum(p.numel() for p in model.parameters())``
``state_sha256``    SHA-256 of the state (see :func:`state_sha256`)
``package``         ``"ompl-belief"``; ``package_version``, ``torch_version``
``dataset``         identity of the training data (manifest subsets, counts, shard digests)
``recipe``          training recipe (epochs, batch size, lr schedule, seed, best epoch, ...)
``metrics``         validation metrics of these weights (BCE, IoU, Dice, coverage, ...)
==================  ==============================================================================

Files are written atomically (temporary file, fsync, ``os.replace``). :func:`load_weights`
validates everything and raises :class:`WeightsError` (a ``ValueError``) with a message that
names the file and the fix.

Default weights (torchvision style)
-----------------------------------
``UNet_Weights.DEFAULT`` points to the packaged file ``ompl_belief/learning/weights/
unet_default.pt``; ``unet(weights="DEFAULT")`` and :func:`load_default_model` load it (a clear
``FileNotFoundError`` explains how to produce it with ``ompl-belief train`` while it is absent).
"""

from __future__ import annotations

import enum
import hashlib
import io
import os
import pickle
import zipfile
from dataclasses import dataclass, field
from typing import Optional, Tuple, Union

import torch

from .._io import atomic_write_bytes
from .encoding import CHANNELS, ENCODING_VERSION, GRID_DEFAULT, channels_for
from .model import UNet, UNetConfig, check_grid

__all__ = [
    "WEIGHTS_FORMAT",
    "REQUIRED_META",
    "WeightsError",
    "Weights",
    "UNet_Weights",
    "get_weight",
    "unet",
    "load_default_model",
    "as_model",
    "is_weights_path",
    "save_weights",
    "weights_meta",
    "load_weights",
    "state_sha256",
    "DEFAULT_WEIGHTS_PATH",
]

WEIGHTS_FORMAT = "ompl-belief/unet-weights@1"

#: Meta fields every weights file must carry.
REQUIRED_META = (
    "architecture", "config", "grid", "encoding_version", "channels", "output", "num_params",
    "state_sha256", "package", "package_version", "torch_version", "dataset", "recipe", "metrics",
)

_CHANNELS = "/".join(CHANNELS)
_WEIGHTS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "weights")
#: Where the packaged default model lives (present once it has been trained and shipped).
DEFAULT_WEIGHTS_PATH = os.path.join(_WEIGHTS_DIR, "unet_default.pt")

_RETRAIN = ("re-create it with `ompl-belief train DATA --out RUN` (the weights are RUN/best.pt) "
            "or copy an intact file")


class WeightsError(ValueError):
    """A weights file is corrupt, truncated, of another format or does not match the model."""


def state_sha256(state_dict) -> str:
    """Hex SHA-256 of a state_dict: over the sorted keys, each key's dtype, shape and bytes.

    Independent of the file container (so equal weights give equal digests whatever wrote them).
    """
    h = hashlib.sha256()
    for key in sorted(state_dict):
        t = state_dict[key].detach().to("cpu")
        h.update(key.encode())
        h.update(str(t.dtype).encode())
        h.update(repr(tuple(t.shape)).encode())
        # Row-major bytes whatever the strides (channels-last weights, see model.py).
        flat = t.contiguous().reshape(-1)
        h.update(flat.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def _package_version() -> str:
    try:
        from .. import __version__
    except ImportError:  # pragma: no cover
        return "unknown"
    return __version__


def atomic_torch_save(obj, path: str) -> None:
    """``torch.save(obj)`` to ``path`` atomically (a kill leaves the old file or the new one)."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write_bytes(path, buf.getvalue())


def save_weights(path: str, model: UNet, *, grid=GRID_DEFAULT, dataset: Optional[dict] = None,
                 recipe: Optional[dict] = None, metrics: Optional[dict] = None,
                 state_dict=None) -> dict:
    """Write a weights file for ``model`` (or for ``state_dict``, with ``model``'s config).

    Parameters
    ----------
    path : str
        Output file (written atomically; parent directories are created).
    model : UNet
        Provides the architecture config (and the weights unless ``state_dict`` is given).
    grid : (N1, N2)
        Grid the model was trained on; must be divisible by ``2**depth``.
    dataset, recipe, metrics : dict, optional
        Plain JSON-like metadata (see the module docstring).
    state_dict : mapping, optional
        Weights to store instead of ``model.state_dict()`` (e.g. the best epoch's).

    Returns
    -------
    meta : dict
        The metadata written.
    """
    state = model.state_dict() if state_dict is None else state_dict
    state = {k: v.detach().to("cpu").clone().contiguous() for k, v in state.items()}
    meta = weights_meta(model, grid=grid, state_dict=state, dataset=dataset, recipe=recipe,
                        metrics=metrics)
    atomic_torch_save({"format": WEIGHTS_FORMAT, "state_dict": state, "meta": meta}, path)
    return meta


def weights_meta(model: UNet, *, grid=GRID_DEFAULT, state_dict=None,
                 dataset: Optional[dict] = None, recipe: Optional[dict] = None,
                 metrics: Optional[dict] = None) -> dict:
    """The metadata of a weights file (all of :data:`REQUIRED_META`) for ``model`` at ``grid``.

    ``state_dict`` (default ``model.state_dict()``) is what ``state_sha256`` digests.
    """
    grid = check_grid(grid, model.config.depth)
    state = model.state_dict() if state_dict is None else state_dict
    return {
        "architecture": "UNet",
        "config": model.config.to_dict(),
        "grid": [int(grid[0]), int(grid[1])],
        "encoding_version": int(ENCODING_VERSION),
        "channels": "/".join(channels_for(model.config.in_channels)),
        "output": "logits",
        "num_params": int(sum(p.numel() for p in model.parameters())),
        "state_sha256": state_sha256(state),
        "package": "ompl-belief",
        "package_version": _package_version(),
        "torch_version": str(torch.__version__),
        "dataset": dict(dataset or {}),
        "recipe": dict(recipe or {}),
        "metrics": dict(metrics or {}),
    }


def _read(path: str) -> dict:
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"weights file {path} does not exist")
    size = os.path.getsize(path)
    if size == 0:
        raise WeightsError(f"weights file {path} is empty (truncated write?); {_RETRAIN}")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise WeightsError(
            f"weights file {path} cannot be loaded safely ({first}): it is corrupt or holds "
            f"pickled objects that are not plain tensors/containers, so it is not an "
            f"{WEIGHTS_FORMAT} file; {_RETRAIN}"
        ) from None
    except (RuntimeError, EOFError, OSError, zipfile.BadZipFile, ValueError, KeyError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise WeightsError(
            f"weights file {path} ({size} bytes) is truncated or corrupt ({first}); {_RETRAIN}"
        ) from None
    if not isinstance(obj, dict) or "format" not in obj:
        raise WeightsError(f"{path} is a torch file but not an {WEIGHTS_FORMAT} weights file "
                           f"(no 'format' entry); {_RETRAIN}")
    if obj["format"] != WEIGHTS_FORMAT:
        raise WeightsError(
            f"weights file {path} has format {obj['format']!r}, this version of ompl-belief "
            f"reads {WEIGHTS_FORMAT!r}; install the version that wrote it or retrain "
            "(`ompl-belief train DATA --out RUN`)"
        )
    for key in ("state_dict", "meta"):
        if not isinstance(obj.get(key), dict):
            raise WeightsError(f"weights file {path} has no {key!r} dict; {_RETRAIN}")
    return obj


def check_channels(channels, config: UNetConfig, source: str) -> tuple:
    """The channel tuple of recorded ``channels`` (e.g. ``"O/T/I"``), which must be a known
    encoding with ``config.in_channels`` channels; else :class:`WeightsError` naming ``source``."""
    try:
        chans = channels_for(channels)
    except ValueError:
        raise WeightsError(f"{source} expects input channels {channels!r}, this encoding "
                           f"produces {'/'.join(CHANNELS)!r} or with the alpha channel "
                           f"{'/'.join(CHANNELS)}/A") from None
    if len(chans) != config.in_channels:
        raise WeightsError(f"{source} records channels {channels!r} but its architecture takes "
                           f"{config.in_channels} input channels")
    return chans


def _mismatch(name: str, expected, got) -> WeightsError:
    return WeightsError(f"The parameter {name!r} expected value {expected!r} but got {got!r} instead.")


def load_weights(path: str, *, grid=None, config: Optional[UNetConfig] = None
                 ) -> Tuple[UNet, dict]:
    """Load and validate a weights file.

    Parameters
    ----------
    path : str
        Weights file written by :func:`save_weights` (e.g. ``RUN/best.pt``).
    grid : (N1, N2), optional
        If given, must equal the grid the weights were trained on.
    config : UNetConfig, optional
        If given, must equal the stored architecture.

    Returns
    -------
    model : UNet
        In ``eval()`` mode, float32, on the CPU, with ``model.grid`` (the training grid, a
        tuple) and ``model.meta`` set.
    meta : dict
        The file's metadata.

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    WeightsError
        Truncated or corrupt file, another format, encoding version or channel mismatch, a grid
        or architecture that does not match the state_dict (or the requested ``grid`` /
        ``config``), a ``num_params`` or ``state_sha256`` mismatch. Every message names the file.
    """
    path = os.fspath(path)
    obj = _read(path)
    meta, state = obj["meta"], obj["state_dict"]
    missing = [k for k in REQUIRED_META if k not in meta]
    if missing:
        raise WeightsError(f"weights file {path} lacks meta fields {missing}; {_RETRAIN}")
    if meta["architecture"] != "UNet":
        raise WeightsError(f"weights file {path} holds a {meta['architecture']!r}, not a UNet")
    if meta["encoding_version"] != ENCODING_VERSION:
        raise WeightsError(
            f"weights file {path} was trained on encoding version {meta['encoding_version']}, "
            f"this version of ompl-belief encodes problems with version {ENCODING_VERSION}: the "
            "inputs would not mean what the model learned; retrain on a dataset rendered by "
            "this version (`ompl-belief train DATA --out RUN`) or install the matching version"
        )
    try:
        stored_cfg = UNetConfig.from_dict(dict(meta["config"]))
    except (TypeError, ValueError) as exc:
        raise WeightsError(f"weights file {path} has an invalid architecture config: {exc}") from None
    check_channels(meta["channels"], stored_cfg, path)
    if config is not None and config != stored_cfg:
        diff = {k: (v, getattr(config, k)) for k, v in stored_cfg.to_dict().items()
                if getattr(config, k) != v}
        name, (exp, got) = next(iter(diff.items()))
        raise WeightsError(f"weights file {path}: " + str(_mismatch(name, exp, got)))
    try:
        stored_grid = check_grid(meta["grid"], stored_cfg.depth)
    except ValueError as exc:
        raise WeightsError(f"weights file {path} records an invalid grid: {exc}") from None
    if grid is not None and tuple(int(g) for g in grid) != stored_grid:
        raise WeightsError(
            f"weights file {path} was trained on grid {stored_grid[0]}x{stored_grid[1]}, "
            f"requested grid {int(grid[0])}x{int(grid[1])}; encode problems at the training grid "
            "(pass grid=None) or train at the grid you need"
        )
    model = UNet(stored_cfg)
    expected = model.state_dict()
    unexpected = sorted(set(state) - set(expected))
    absent = sorted(set(expected) - set(state))
    shapes = [f"{k}: file {tuple(state[k].shape)} vs config {tuple(expected[k].shape)}"
              for k in sorted(set(state) & set(expected))
              if tuple(state[k].shape) != tuple(expected[k].shape)]
    if unexpected or absent or shapes:
        parts = []
        if absent:
            parts.append(f"missing {absent[:3]}")
        if unexpected:
            parts.append(f"unexpected {unexpected[:3]}")
        if shapes:
            parts.append(f"shape mismatch {shapes[:3]}")
        raise WeightsError(
            f"weights file {path}: the state_dict does not match its recorded architecture "
            f"{stored_cfg} ({'; '.join(parts)}); the file is inconsistent, {_RETRAIN}"
        )
    num_params = model.num_params
    if meta["num_params"] != num_params:
        raise WeightsError(f"weights file {path} records num_params={meta['num_params']} but its "
                           f"architecture has {num_params}; {_RETRAIN}")
    digest = state_sha256(state)
    if digest != meta["state_sha256"]:
        raise WeightsError(f"weights file {path}: the weights' SHA-256 {digest[:12]}... does not "
                           f"match the recorded {str(meta['state_sha256'])[:12]}... (modified or "
                           f"corrupt); {_RETRAIN}")
    bad_dtype = [k for k, v in state.items() if v.is_floating_point() and v.dtype != torch.float32]
    if bad_dtype:
        raise WeightsError(f"weights file {path}: tensors {bad_dtype[:3]} are not float32")
    model.load_state_dict(state)
    model.eval()
    model.grid = stored_grid
    model.meta = meta
    return model, meta


# ---------------------------------------------------------------------------- torchvision style


@dataclass(eq=False)
class Weights:
    """One set of packaged weights.

    Attributes
    ----------
    filename : str
        File name inside ``ompl_belief/learning/weights/``.
    config : UNetConfig
        Architecture the file must hold.
    grid : (N1, N2)
        Training grid.
    meta : dict
        Static description (``channels``, ``encoding_version``, ``_docs``, ``_file_size``,
        ``_sha256_prefix`` of the file, checked by :meth:`load`, and ``_metrics``: the test
        metrics of the README model card); the full metadata (recipe, dataset, validation
        metrics) is in the file.
    """

    filename: str
    config: UNetConfig
    grid: Tuple[int, int]
    meta: dict = field(default_factory=dict)
    onnx_filename: Optional[str] = None

    @property
    def path(self) -> str:
        return os.path.join(_WEIGHTS_DIR, self.filename)

    @property
    def onnx_path(self) -> Optional[str]:
        """The packaged ONNX export of these weights (:mod:`~ompl_belief.learning.export`)."""
        return os.path.join(_WEIGHTS_DIR, self.onnx_filename) if self.onnx_filename else None

    def exists(self) -> bool:
        return os.path.isfile(self.path)

    def load(self) -> Tuple[UNet, dict]:
        """``(model, meta)`` from the packaged file, checked against this entry's config/grid."""
        if not self.exists():
            raise FileNotFoundError(
                f"the packaged U-Net weights {self.path} do not exist yet: they are produced by "
                f"training, e.g. `ompl-belief train ompl_belief/data/belief-paths-v1 --out RUN "
                f"--grid {self.grid[0]}x{self.grid[1]} --depth {self.config.depth} "
                f"--base-channels {self.config.base_channels}` and then copying RUN/best.pt to "
                f"{self.path}; until then load your own run with "
                "ompl_belief.learning.load_weights('RUN/best.pt')"
            )
        prefix = self.meta.get("_sha256_prefix")
        if prefix:
            with open(self.path, "rb") as fh:
                digest = hashlib.sha256(fh.read()).hexdigest()
            if not digest.startswith(prefix):
                raise WeightsError(
                    f"packaged weights {self.path} have SHA-256 {digest[:12]}..., the package "
                    f"expects {prefix}...: the file was replaced or is corrupt; reinstall "
                    "ompl-belief, or load your own file with load_weights(path)")
        return load_weights(self.path, grid=self.grid, config=self.config)

    def load_onnx(self, threads: int = 1):
        """:class:`~ompl_belief.learning.export.OnnxUNet` of the packaged ONNX export."""
        from .export import OnnxUNet

        if self.onnx_path is None or not os.path.isfile(self.onnx_path):
            raise FileNotFoundError(
                f"no packaged ONNX export of {self.filename}: write one with `ompl-belief "
                f"export {self.path} --out FILE.onnx` and load it with load_onnx(FILE.onnx)")
        runner = OnnxUNet(self.onnx_path, threads=threads, grid=self.grid)
        if runner.config != self.config:
            raise WeightsError(f"{self.onnx_path} holds {runner.config}, expected {self.config}")
        return runner


class UNet_Weights(enum.Enum):  # noqa: N801 - torchvision naming (ResNet18_Weights)
    """Packaged weights of the path-density U-Net (``UNet_Weights.DEFAULT`` is the recommended).

    ``LITERATURE64_V1``: trained with ``ompl-belief train`` on the literature scenes of the
    packaged dataset ``belief-paths-v1`` at 64x64, default :class:`UNetConfig`.
    """

    LITERATURE64_V1 = Weights(
        filename="unet_default.pt",
        config=UNetConfig(),
        grid=tuple(GRID_DEFAULT),
        meta={"channels": _CHANNELS, "encoding_version": ENCODING_VERSION,
              "dataset": "belief-paths-v1 train/literature",
              "_docs": "U-Net path density trained on RI-RRT* tubes of literature scenes.",
              "_file_size": 1173601, "_sha256_prefix": "fafd95d8",
              # test metrics at threshold 0.5 (README model card; tests/test_default_weights.py)
              "_metrics": {
                  "test/literature": {"bce": 0.0688, "iou": 0.7027, "dice": 0.801, "iou_pooled": 0.6489, "dice_pooled": 0.7871, "waypoint_coverage": 0.7367, "path_coverage": 0.7917, "n": 100},
                  "test/circle": {"bce": 0.0707, "iou": 0.7003, "dice": 0.8056, "iou_pooled": 0.6483, "dice_pooled": 0.7866, "waypoint_coverage": 0.7298, "path_coverage": 0.7805, "n": 100}}},
        onnx_filename="unet_default.onnx",
    )
    DEFAULT = LITERATURE64_V1

    @classmethod
    def verify(cls, obj) -> "UNet_Weights":
        """Accept a member or its name (``"DEFAULT"``, ``"UNet_Weights.DEFAULT"``); else raise."""
        if obj is None or isinstance(obj, cls):
            return obj
        if isinstance(obj, str):
            return get_weight(obj)
        raise TypeError(f"Invalid Weight class provided; expected {cls.__name__} but received "
                        f"{type(obj).__name__}.")

    @property
    def meta(self) -> dict:
        return self.value.meta

    def __reduce_ex__(self, protocol):
        # pickle by name (the value holds unhashable metadata), e.g. to send to workers
        return get_weight, (f"{type(self).__name__}.{self.name}",)

    def load(self) -> Tuple[UNet, dict]:
        return self.value.load()


def get_weight(name: str) -> UNet_Weights:
    """The :class:`UNet_Weights` member named ``name`` (``"DEFAULT"`` or ``"UNet_Weights.X"``).

    Raises
    ------
    ValueError
        ``"Invalid weight name provided: '...'"`` for an unknown name.
    """
    text = str(name)
    enum_name, _, member = text.rpartition(".")
    if enum_name not in ("", UNet_Weights.__name__) or member not in UNet_Weights.__members__:
        raise ValueError(f"Invalid weight name provided: '{name}'; known: "
                         f"{[f'UNet_Weights.{m}' for m in UNet_Weights.__members__]}")
    return UNet_Weights[member]


def unet(*, weights: Union[UNet_Weights, str, None] = None, **kwargs) -> UNet:
    """Build a :class:`UNet`, optionally with packaged weights (torchvision builder style).

    Args:
        weights: ``None`` (random initialisation), a :class:`UNet_Weights` member or its name
            (``"DEFAULT"``), or the path of a weights file (``"RUN/best.pt"``).
        **kwargs: :class:`UNetConfig` fields. With ``weights`` they must agree with the stored
            architecture (``ValueError`` ``"The parameter 'depth' expected value 3 but got 4
            instead."`` otherwise).

    Returns:
        The model (``eval()`` mode when weights are loaded, with ``model.grid`` and
        ``model.meta`` set).

    Raises:
        FileNotFoundError: the packaged weights file does not exist yet (the message says how
            to produce it with ``ompl-belief train``).
    """
    if weights is None:
        return UNet(UNetConfig(**kwargs))
    if is_weights_path(weights):
        model, meta = load_weights(os.fspath(weights))
        stored = UNetConfig.from_dict(dict(meta["config"]))
    else:
        w = UNet_Weights.verify(weights)
        stored = w.value.config
        for k, v in kwargs.items():
            if not hasattr(stored, k):
                raise ValueError(f"unknown UNetConfig field {k!r}")
            if getattr(stored, k) != v:
                raise _mismatch(k, getattr(stored, k), v)
        model, meta = w.load()
    for k, v in kwargs.items():
        if getattr(stored, k, object()) != v:
            raise _mismatch(k, getattr(stored, k, None), v)
    return model


def is_weights_path(obj) -> bool:
    """Whether ``obj`` names a weights file (an existing path, a path with a directory part or
    a ``.pt`` name) rather than a packaged entry (``"DEFAULT"``)."""
    if not isinstance(obj, (str, os.PathLike)):
        return False
    text = os.fspath(obj)
    return os.path.exists(text) or os.sep in text or text.endswith(".pt")


def as_model(obj):
    """A model from what the commands and helpers accept as ``WEIGHTS``: a ``UNet`` or
    ``OnnxUNet`` (returned as is), a :class:`UNet_Weights` member or name (``"DEFAULT"``), or a
    weights file path."""
    if isinstance(obj, (str, os.PathLike, UNet_Weights)):
        return unet(weights=obj)
    return obj


def load_default_model(backend: str = "torch", threads: int = 1):
    """One-line loading of the packaged default model.

    ``backend="torch"``: ``unet(weights=UNet_Weights.DEFAULT)`` (a :class:`UNet`);
    ``backend="onnx"``: its packaged ONNX export run by ONNX Runtime with ``threads`` intra-op
    threads (an :class:`~ompl_belief.learning.export.OnnxUNet`, ~1.8x faster for one problem;
    needs ``pip install 'ompl-belief[onnx]'``). Both work with ``predict_problem`` /
    ``predict_density``.
    """
    if backend == "torch":
        return unet(weights=UNet_Weights.DEFAULT)
    if backend == "onnx":
        return UNet_Weights.DEFAULT.value.load_onnx(threads=threads)
    raise ValueError(f"backend must be 'torch' or 'onnx', got {backend!r}")
