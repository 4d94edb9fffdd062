"""ONNX export of the U-Net and an ONNX Runtime predictor (optional extra ``ompl-belief[onnx]``).

Why
---
ONNX Runtime runs the default 64x64 model measurably faster than eager (channels-last) PyTorch
on this CPU (``python benchmarks/bench_inference.py``, idle 2-core machine): one forward pass
2.8 ms versus 4.7 ms with 1 thread (1.7x), 1.8 versus 3.2 ms with 2 (1.8x); a batch of 32
92 versus 121 ms (1.3x). TorchScript (``torch.jit.trace`` + ``freeze``) measured 3.1-3.3 ms
against 3.5-3.9 ms eager (NCHW then) in one run, slower than ONNX Runtime, and it is
deprecated in PyTorch 2.13, so it is not offered.

File format ``ompl-belief/unet-onnx@1``
---------------------------------------
A standard ONNX model written by PyTorch's ``torch.export``-based exporter: input ``"x"`` of
shape ``(B, C, N1, N2)`` float32 with a dynamic batch ``B``, output ``"logits"`` of shape
``(B, 1, N1, N2)``. Its custom metadata entry ``"ompl_belief"`` is the JSON of the weights-file
metadata (:func:`~ompl_belief.learning.weights.weights_meta`: config, grid, encoding version,
channels, ``state_sha256`` of the exported weights, dataset, recipe, metrics) plus ``"format"``.
:class:`OnnxUNet` checks format, encoding version, channels and grid on load and raises
:class:`~ompl_belief.learning.weights.WeightsError` naming the file and the fix.

Exporting needs ``torch``, ``onnx`` and ``onnxscript``; running needs only ``onnxruntime``.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
import warnings
from typing import Optional, Sequence

import numpy as np

from .._io import atomic_write_bytes
from .encoding import ENCODING_VERSION
from .inference import _eval_mode, model_grid
from .model import UNetConfig, check_grid
from .weights import WeightsError, check_channels

__all__ = ["ONNX_FORMAT", "export_onnx", "OnnxUNet", "load_onnx"]

ONNX_FORMAT = "ompl-belief/unet-onnx@1"
_META_KEY = "ompl_belief"
_INSTALL = "install the optional extra: pip install 'ompl-belief[onnx]'"
#: Largest |logit| difference between ONNX Runtime and eager PyTorch accepted by the export check.
EXPORT_ATOL = 1e-4


def export_onnx(model, path: str, *, grid: Optional[Sequence[int]] = None,
                check: bool = True) -> dict:
    """Write ``model`` (a :class:`~ompl_belief.learning.model.UNet`) as an ONNX file.

    Parameters
    ----------
    model : UNet
        E.g. from :func:`~ompl_belief.learning.weights.load_weights` (its ``meta`` - dataset,
        recipe, metrics - is carried over; a bare model gets fresh metadata).
    path : str
        Output ``.onnx`` file, written atomically.
    grid : (N1, N2), optional
        Grid recorded in the file; default ``model.grid`` or 64x64. The exported graph accepts
        only this grid (and any batch size).
    check : bool
        Run the exported file with ONNX Runtime on two random inputs and raise ``RuntimeError``
        if a logit differs from eager PyTorch by more than :data:`EXPORT_ATOL`.

    Returns
    -------
    dict
        The metadata written (``meta["format"] == ONNX_FORMAT``).
    """
    import torch

    from .weights import weights_meta

    try:
        import onnx  # noqa: F401  (the exporter needs it; fail early with the fix)
        import onnxscript  # noqa: F401
    except ImportError as exc:
        raise ImportError(f"exporting to ONNX needs onnx and onnxscript ({exc}); {_INSTALL}") from None
    g = check_grid(model_grid(model, grid), model.config.depth)
    known = getattr(model, "meta", None) or {}
    meta = weights_meta(model, grid=g, dataset=known.get("dataset"), recipe=known.get("recipe"),
                        metrics=known.get("metrics"))
    meta["format"] = ONNX_FORMAT
    example = torch.zeros((2, model.config.in_channels) + g, dtype=torch.float32)
    batch = torch.export.Dim("batch", min=1, max=1 << 16)
    quiet = [logging.getLogger(n) for n in ("torch.onnx", "torch.export", "torch._dynamo")]
    levels = [lg.level for lg in quiet]
    with _eval_mode(model):
        try:
            for lg in quiet:
                lg.setLevel(logging.ERROR)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                program = torch.onnx.export(model, (example,), dynamo=True, verbose=False,
                                            input_names=["x"], output_names=["logits"],
                                            dynamic_shapes=({0: batch},))
        finally:
            for lg, lvl in zip(quiet, levels):
                lg.setLevel(lvl)
        program.model.metadata_props[_META_KEY] = json.dumps(meta, sort_keys=True)
        with tempfile.TemporaryDirectory() as tmp:
            tmp_file = os.path.join(tmp, "model.onnx")
            program.save(tmp_file)
            with open(tmp_file, "rb") as fh:
                data = fh.read()
        if check:
            runner = OnnxUNet(data, source=os.fspath(path))
            gen = torch.Generator().manual_seed(0)
            for b in (1, 3):
                x = torch.rand((b, model.config.in_channels) + g, generator=gen)
                with torch.inference_mode():
                    ref = model(x).numpy()
                err = float(np.max(np.abs(runner.logits(x.numpy()) - ref)))
                if not err <= EXPORT_ATOL:
                    raise RuntimeError(f"ONNX export of {path} disagrees with PyTorch: max "
                                       f"|logit difference| {err:.3g} > {EXPORT_ATOL:g} "
                                       f"(batch {b})")
    atomic_write_bytes(os.fspath(path), data)
    return meta


class OnnxUNet:
    """The U-Net run by ONNX Runtime on the CPU; accepted wherever a ``UNet`` is predicted with
    (:func:`~ompl_belief.learning.inference.predict_images`, ``predict_density``,
    ``predict_problem``).

    Parameters
    ----------
    path : str or bytes
        An ``ompl-belief/unet-onnx@1`` file written by :func:`export_onnx` (or its bytes).
    threads : int
        ONNX Runtime intra-op threads, fixed for the session (default 1: a 64x64 problem is too
        small to gain from more, see ``inference.py``).
    grid : (N1, N2), optional
        If given, must equal the file's grid.
    source : str, optional
        Name used in error messages when ``path`` is bytes.

    Attributes
    ----------
    grid : (N1, N2)
    config : UNetConfig
    channels : tuple of str
        Input channels (``("O", "T", "I")`` or with ``"A"``).
    meta : dict
        The file's metadata (see the module docstring).
    """

    def __init__(self, path, *, threads: int = 1, grid: Optional[Sequence[int]] = None,
                 source: Optional[str] = None):
        try:
            import onnxruntime as ort
        except ImportError:
            raise ImportError(f"running an ONNX model needs onnxruntime; {_INSTALL}") from None
        data = path if isinstance(path, (bytes, bytearray)) else None
        name = source or ("<bytes>" if data is not None else os.fspath(path))
        if data is None and not os.path.isfile(name):
            raise FileNotFoundError(f"ONNX model {name} does not exist; write it with "
                                    "`ompl-belief export WEIGHTS --out FILE.onnx`")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = max(1, int(threads))
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        try:
            self._session = ort.InferenceSession(bytes(data) if data is not None else name, opts,
                                                 providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception classes
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise WeightsError(f"ONNX model {name} cannot be loaded ({first}): truncated or not "
                               "an ONNX file; re-export it with `ompl-belief export WEIGHTS "
                               "--out FILE.onnx`") from None
        raw = self._session.get_modelmeta().custom_metadata_map.get(_META_KEY)
        if raw is None:
            raise WeightsError(f"ONNX model {name} has no {_META_KEY!r} metadata: it was not "
                               f"written by ompl-belief's export_onnx ({ONNX_FORMAT})")
        meta = json.loads(raw)
        if meta.get("format") != ONNX_FORMAT:
            raise WeightsError(f"ONNX model {name} has format {meta.get('format')!r}, this "
                               f"version reads {ONNX_FORMAT!r}; re-export it")
        if meta.get("encoding_version") != ENCODING_VERSION:
            raise WeightsError(
                f"ONNX model {name} was trained on encoding version "
                f"{meta.get('encoding_version')}, this version encodes with {ENCODING_VERSION}; "
                "retrain and re-export, or install the matching version")
        self.config = UNetConfig.from_dict(dict(meta["config"]))
        self.channels = check_channels(meta.get("channels"), self.config, f"ONNX model {name}")
        self.grid = check_grid(meta["grid"], self.config.depth)
        if grid is not None and tuple(int(v) for v in grid) != self.grid:
            raise WeightsError(f"ONNX model {name} was exported for grid "
                               f"{self.grid[0]}x{self.grid[1]}, requested "
                               f"{int(grid[0])}x{int(grid[1])}")
        self.meta = meta
        self.threads = opts.intra_op_num_threads
        self.source = name

    def logits(self, images) -> np.ndarray:
        """Logits ``(B, 1, N1, N2)`` float32 of encoded images ``(B, C, N1, N2)``."""
        x = np.ascontiguousarray(images, dtype=np.float32)
        want = (self.config.in_channels,) + self.grid
        if x.ndim != 4 or x.shape[1:] != want:
            raise ValueError(f"ONNX model {self.source} takes images of shape (B, {want[0]}, "
                             f"{want[1]}, {want[2]}), got {x.shape}")
        return self._session.run(["logits"], {"x": x})[0]

    def __repr__(self) -> str:
        return (f"OnnxUNet({self.source!r}, grid={self.grid[0]}x{self.grid[1]}, "
                f"threads={self.threads})")


def load_onnx(path: str, *, threads: int = 1, grid: Optional[Sequence[int]] = None) -> OnnxUNet:
    """:class:`OnnxUNet` of an exported file (see :func:`export_onnx`)."""
    return OnnxUNet(path, threads=threads, grid=grid)
