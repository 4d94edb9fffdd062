"""Path-density prediction from problem objects (batched and single), CPU, deterministic.

Threads
-------
PyTorch's intra-op thread pool is set **per call** and restored afterwards
(:func:`num_threads`), so prediction never changes the caller's global setting:

* one problem (:func:`predict_problem`, or batches of one): **1 thread**. A 64x64 forward pass
  is a few million multiply-adds per layer, too small to amortise the fork/join of a thread
  pool; one thread is as fast or faster and leaves the other cores to the planner (which runs
  next to the sampler) instead of spinning OpenMP workers.
* batches (:func:`predict_density` with ``B > 1``): ``threads=None`` keeps the caller's
  ``torch.get_num_threads()`` (all physical cores by default); pass ``threads=1`` when other
  CPU-heavy work runs (over-subscribed OpenMP threads are much slower than one thread).

Results are deterministic: same model, same inputs, same thread count -> bit-identical output
(``torch.inference_mode``, ``eval()`` mode, no stochastic layers). Batched and single results
agree to float32 rounding (different batch sizes may select different conv kernels).
"""

from __future__ import annotations

import contextlib
from typing import Iterable, Optional, Sequence

import numpy as np
import torch

from .encoding import CHANNELS, GRID_DEFAULT, channels_for, encode_problem

__all__ = ["num_threads", "model_grid", "model_channels", "model_label_min_radius", "encode_batch",
           "predict_images", "predict_density", "predict_problem"]


@contextlib.contextmanager
def num_threads(n: Optional[int]):
    """Temporarily ``torch.set_num_threads(n)`` (``None``: leave unchanged)."""
    if n is None:
        yield
        return
    old = torch.get_num_threads()
    n = max(1, int(n))
    if n != old:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if n != old:
            torch.set_num_threads(old)


def model_grid(model, grid: Optional[Sequence[int]] = None) -> tuple:
    """The encoding grid for ``model``: ``grid`` if given, else the model's training grid
    (``model.grid``, set by the weights loaders), else 64x64."""
    if grid is None:
        grid = getattr(model, "grid", None) or GRID_DEFAULT
    return (int(grid[0]), int(grid[1]))


def model_label_min_radius(model) -> float:
    """The tube-label floor the model was trained with (its recipe; 0 for a bare model), so
    metrics and figures compare with the labels it learned."""
    meta = getattr(model, "meta", None) or {}
    return float((meta.get("recipe") or {}).get("label_min_radius", 0.0))


def model_channels(model) -> tuple:
    """Input channels of a model: ``("O", "T", "I")`` or, for 4-channel models, with ``"A"``."""
    chans = getattr(model, "channels", None)
    return tuple(chans) if chans is not None else channels_for(model.config.in_channels)


def encode_batch(problems: Iterable, grid: Sequence[int] = GRID_DEFAULT,
                 channels=CHANNELS) -> np.ndarray:
    """Stack :func:`~ompl_belief.learning.encoding.encode_problem` images: ``(B, C, N1, N2)``
    float32."""
    channels = channels_for(channels)
    images = [encode_problem(p, grid, channels=channels) for p in problems]
    if not images:
        return np.zeros((0, len(channels)) + tuple(int(g) for g in grid), np.float32)
    return np.stack(images).astype(np.float32, copy=False)


@contextlib.contextmanager
def _eval_mode(model):
    was_training = model.training
    model.eval()
    try:
        yield
    finally:
        if was_training:
            model.train()


def predict_images(model, images, *, batch_size: int = 64, threads: Optional[int] = None,
                   logits: bool = False) -> np.ndarray:
    """Density (or logits) of encoded images.

    Parameters
    ----------
    model : UNet or OnnxUNet
        A PyTorch model or an ONNX Runtime one (:mod:`~ompl_belief.learning.export`; its
        session's thread count applies and ``threads`` is ignored).
    images : array-like of shape (B, C, N1, N2)
        Encoded O/T/I (or O/T/I/A) images (float32).
    batch_size : int
        Forward-pass chunk size (memory bound only; results do not depend on it beyond float32
        rounding).
    threads : int, optional
        Intra-op threads for the call (see the module docstring); ``None``: 1 for ``B == 1``,
        else unchanged.
    logits : bool
        Return the raw logits instead of ``sigmoid(logits)``.

    Returns
    -------
    ndarray of shape (B, N1, N2), float32
        Density in ``[0, 1]`` (axis 1 = x, axis 2 = y, see ``encoding.py``).
    """
    x = torch.as_tensor(np.asarray(images, dtype=np.float32))
    if x.dim() != 4:
        raise ValueError(f"images must have shape (B, C, N1, N2), got {tuple(x.shape)}")
    if threads is None and x.shape[0] == 1:
        threads = 1
    out = np.empty((x.shape[0],) + tuple(x.shape[2:]), np.float32)
    step = max(1, int(batch_size))
    if not isinstance(model, torch.nn.Module):  # OnnxUNet: threads fixed by its session
        for s in range(0, x.shape[0], step):
            y = model.logits(x[s:s + step].numpy())[:, 0]
            out[s:s + y.shape[0]] = y if logits else 0.5 + 0.5 * np.tanh(0.5 * y)  # sigmoid
        return out
    with num_threads(threads), _eval_mode(model), torch.inference_mode():
        for s in range(0, x.shape[0], step):
            y = model(x[s:s + step])
            if not logits:
                y = torch.sigmoid(y)
            out[s:s + y.shape[0]] = y[:, 0].numpy()
    return out


def predict_density(model, problems: Sequence, grid: Optional[Sequence[int]] = None, *,
                    batch_size: int = 64, threads: Optional[int] = None) -> np.ndarray:
    """Batched path density of several problems.

    Parameters
    ----------
    model : UNet or OnnxUNet
        E.g. from :func:`~ompl_belief.learning.weights.load_weights`.
    problems : sequence of Problem
        Anything :func:`~ompl_belief.learning.encoding.encode_problem` accepts.
    grid : (N1, N2), optional
        Encoding grid; default the model's training grid (``model.grid``) or 64x64.
    batch_size, threads
        See :func:`predict_images`.

    Returns
    -------
    ndarray of shape (B, N1, N2), float32
        ``density[b, i, j]`` in ``[0, 1]`` at the workspace point ``(x_i, y_j)`` of problem ``b``.
    """
    g = model_grid(model, grid)
    return predict_images(model, encode_batch(problems, g, model_channels(model)),
                          batch_size=batch_size, threads=threads)


def predict_problem(model, problem, grid: Optional[Sequence[int]] = None, *,
                    threads: Optional[int] = 1) -> np.ndarray:
    """Path density of one problem: ``(N1, N2)`` float32 in ``[0, 1]`` (1 thread by default)."""
    g = model_grid(model, grid)
    x = encode_problem(problem, g, channels=model_channels(model))
    return predict_images(model, x[None], threads=threads)[0]
