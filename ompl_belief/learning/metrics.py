"""Metrics of a predicted path density against the tube label and the solution path.

All images follow the axis convention of :mod:`ompl_belief.learning.encoding`: ``image[i, j]``
is the workspace point ``(x_i, y_j) = (lo_x + (hi_x - lo_x) i / (N1 - 1), lo_y + (hi_y - lo_y)
j / (N2 - 1))`` (axis 0 = x). A point of the workspace maps to its **nearest pixel**
``i = round((x - lo_x) / (hi_x - lo_x) * (N1 - 1))`` (clipped to the grid), likewise ``j``.

* ``bce``: mean binary cross-entropy (nats per pixel) of the density against the 0/1 label;
* ``iou`` / ``dice``: of the thresholded density ``density > threshold`` against the label
  (1 when both masks are empty);
* ``waypoint_coverage``: fraction of the solution path's waypoints whose nearest pixel has
  ``density > threshold``; ``path_coverage`` adds points along every edge (spacing at most half
  a pixel), and ``full_path_coverage`` is the fraction of examples whose whole path is covered
  (what the sampler needs to connect start and goal).
"""

from __future__ import annotations

import os
from typing import Optional, Sequence

import numpy as np

__all__ = [
    "binary_cross_entropy",
    "bce_with_logits",
    "iou",
    "dice",
    "point_pixels",
    "path_points",
    "coverage",
    "waypoint_coverage",
    "evaluate_arrays",
    "evaluate",
]

_UNIT_LO = (0.0, 0.0)
_UNIT_HI = (1.0, 1.0)


def binary_cross_entropy(density, label, eps: float = 1e-7) -> float:
    """Mean BCE (nats per pixel) of ``density`` in ``[0, 1]`` against the 0/1 ``label``.

    ``density`` is clipped to ``[eps, 1 - eps]``; for training-loss-exact values use
    :func:`bce_with_logits`.
    """
    p = np.clip(np.asarray(density, dtype=np.float64), eps, 1.0 - eps)
    y = np.asarray(label, dtype=np.float64)
    return float(np.mean(-(y * np.log(p) + (1.0 - y) * np.log1p(-p))))


def bce_with_logits(logits, label) -> float:
    """Mean BCE (nats per pixel) from logits, stable form ``max(z, 0) - z y + log(1 + e^-|z|)``."""
    z = np.asarray(logits, dtype=np.float64)
    y = np.asarray(label, dtype=np.float64)
    return float(np.mean(np.maximum(z, 0.0) - z * y + np.log1p(np.exp(-np.abs(z)))))


def _masks(density, label, threshold):
    pred = np.asarray(density) > threshold
    lab = np.asarray(label) > 0.5
    if pred.shape != lab.shape:
        raise ValueError(f"density {pred.shape} and label {lab.shape} must have the same shape")
    if pred.ndim < 2:
        raise ValueError(f"need images (..., N1, N2), got shape {pred.shape}")
    return pred, lab


def iou(density, label, threshold: float = 0.5) -> np.ndarray:
    """Intersection over union of ``density > threshold`` and the label, per image.

    Parameters
    ----------
    density : array-like of shape (..., N1, N2)
    label : array-like of the same shape, values 0/1
    threshold : float

    Returns
    -------
    ndarray of shape (...) (a 0-d array for one image); 1.0 where both masks are empty.
    """
    pred, lab = _masks(density, label, threshold)
    inter = np.sum(pred & lab, axis=(-2, -1))
    union = np.sum(pred | lab, axis=(-2, -1))
    return np.where(union > 0, inter / np.maximum(union, 1), 1.0)


def dice(density, label, threshold: float = 0.5) -> np.ndarray:
    """Dice coefficient ``2 |P & L| / (|P| + |L|)`` per image (1.0 where both are empty)."""
    pred, lab = _masks(density, label, threshold)
    inter = np.sum(pred & lab, axis=(-2, -1))
    total = np.sum(pred, axis=(-2, -1)) + np.sum(lab, axis=(-2, -1))
    return np.where(total > 0, 2.0 * inter / np.maximum(total, 1), 1.0)


def point_pixels(points, shape: Sequence[int], lo=_UNIT_LO, hi=_UNIT_HI) -> np.ndarray:
    """Nearest pixel ``(i, j)`` of workspace points (axis 0 = x, clipped to the grid).

    Parameters
    ----------
    points : array-like of shape (K, 2)
        Workspace coordinates ``(x, y)``.
    shape : (N1, N2)
    lo, hi : array-like of shape (2,)
        Box the grid spans.

    Returns
    -------
    ndarray of shape (K, 2), int64
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    n = np.array([int(shape[0]), int(shape[1])])
    idx = np.rint((p - lo) / (hi - lo) * (n - 1)).astype(np.int64)
    return np.clip(idx, 0, n - 1)


def path_points(means, shape: Sequence[int], lo=_UNIT_LO, hi=_UNIT_HI,
                step: Optional[float] = None) -> np.ndarray:
    """Waypoints plus points along every edge, at most ``step`` apart (default half a pixel).

    Returns
    -------
    ndarray of shape (K, 2): the waypoints first, then the interior edge points.
    """
    X = np.asarray(means, dtype=np.float64).reshape(-1, 2)
    if step is None:
        lo_, hi_ = np.asarray(lo, float), np.asarray(hi, float)
        pixel = (hi_ - lo_) / (np.array([int(shape[0]), int(shape[1])]) - 1)
        step = 0.5 * float(np.min(pixel))
    extra = []
    for a, b in zip(X[:-1], X[1:]):
        n = int(np.ceil(np.linalg.norm(b - a) / step))
        if n > 1:
            t = (np.arange(1, n) / n)[:, None]
            extra.append((1.0 - t) * a + t * b)
    return np.concatenate([X] + extra, axis=0) if extra else X.copy()


def coverage(density, points, lo=_UNIT_LO, hi=_UNIT_HI, threshold: float = 0.5) -> np.ndarray:
    """Boolean ``(K,)``: whether each point's nearest pixel has ``density > threshold``.

    ``density`` is one image ``(N1, N2)``; ``points`` are ``(K, 2)`` workspace coordinates.
    """
    d = np.asarray(density)
    if d.ndim != 2:
        raise ValueError(f"density must be one (N1, N2) image, got shape {d.shape}")
    ij = point_pixels(points, d.shape, lo, hi)
    return d[ij[:, 0], ij[:, 1]] > threshold


def waypoint_coverage(density, means, lo=_UNIT_LO, hi=_UNIT_HI, threshold: float = 0.5,
                      edges: bool = False) -> float:
    """Fraction of the path's waypoints (``edges=True``: and edge points) that are covered.

    Parameters
    ----------
    density : array-like of shape (N1, N2)
    means : array-like of shape (k, 2)
        Solution waypoint means (workspace units).
    lo, hi : array-like of shape (2,)
        Workspace box of the grid.
    threshold : float
    edges : bool
        Include the points along the edges (:func:`path_points`).
    """
    d = np.asarray(density)
    pts = path_points(means, d.shape, lo, hi) if edges else np.asarray(means, float).reshape(-1, 2)
    if pts.shape[0] == 0:
        return 1.0
    return float(np.mean(coverage(d, pts, lo, hi, threshold)))


def evaluate_arrays(density, label, paths=None, boxes=None, threshold: float = 0.5,
                    logits=None) -> dict:
    """Aggregate metrics over a batch.

    Parameters
    ----------
    density : ndarray of shape (B, N1, N2)
        Predicted density in ``[0, 1]``.
    label : ndarray of shape (B, N1, N2)
        0/1 tube labels.
    paths : list of (k_b, 2) arrays, optional
        Solution waypoint means per example (for the coverage metrics).
    boxes : list of (lo, hi), optional
        Workspace box per example (default the unit square).
    threshold : float
    logits : ndarray of shape (B, N1, N2), optional
        If given, ``bce`` is computed from them (exactly the training loss).

    Returns
    -------
    dict with ``n``, ``threshold``, ``bce``, ``iou`` / ``dice`` (mean over images),
    ``iou_pooled`` / ``dice_pooled`` (over all pixels) and, with ``paths``,
    ``waypoint_coverage``, ``path_coverage`` (pooled over all points) and ``full_path_coverage``.
    """
    density = np.asarray(density)
    label = np.asarray(label)
    if density.ndim == 2:
        density, label = density[None], label[None]
    n = density.shape[0]
    out = {"n": int(n), "threshold": float(threshold)}
    if n == 0:
        return out
    out["bce"] = bce_with_logits(logits, label) if logits is not None else \
        binary_cross_entropy(density, label)
    out["iou"] = float(np.mean(iou(density, label, threshold)))
    out["dice"] = float(np.mean(dice(density, label, threshold)))
    flat_d = density.reshape(1, n * density.shape[1], density.shape[2])
    flat_l = label.reshape(flat_d.shape)
    out["iou_pooled"] = float(iou(flat_d, flat_l, threshold)[0])
    out["dice_pooled"] = float(dice(flat_d, flat_l, threshold)[0])
    if paths is not None:
        if len(paths) != n:
            raise ValueError(f"got {len(paths)} paths for {n} images")
        wp_hit = wp_all = pt_hit = pt_all = full = 0
        for b in range(n):
            lo, hi = boxes[b] if boxes is not None else (_UNIT_LO, _UNIT_HI)
            means = np.asarray(paths[b], float).reshape(-1, 2)
            wp = coverage(density[b], means, lo, hi, threshold)
            pts = coverage(density[b], path_points(means, density.shape[1:], lo, hi), lo, hi,
                           threshold)
            wp_hit += int(wp.sum())
            wp_all += wp.size
            pt_hit += int(pts.sum())
            pt_all += pts.size
            full += int(pts.all())
        out["waypoint_coverage"] = wp_hit / max(wp_all, 1)
        out["path_coverage"] = pt_hit / max(pt_all, 1)
        out["full_path_coverage"] = full / n
    return out


def evaluate(weights, data_root: str, split: str = "test", family: Optional[str] = None, *,
             threshold: float = 0.5, batch_size: int = 64, limit: Optional[int] = None,
             threads: Optional[int] = None, progress: bool = False) -> dict:
    """Metrics of a model over one split of a dataset.

    Parameters
    ----------
    weights : str, UNet_Weights, UNet or OnnxUNet
        A weights file, a packaged weights entry/name (``"DEFAULT"``) or a model (which is used
        at ``model.grid`` if set, else 64x64).
    data_root : str
        Dataset directory.
    split : str, default "test"
    family : {"literature", "circle"}, optional
        Only this scene family (``None``: all families of the split).
    threshold : float, default 0.5
    batch_size : int
    limit : int, optional
        Only the first ``limit`` examples.
    threads : int, optional
        Intra-op threads (see :mod:`ompl_belief.learning.inference`).
    progress : bool
        tqdm bar over the rendering.

    Returns
    -------
    dict
        :func:`evaluate_arrays` keys plus ``split``, ``family``, ``grid``, ``weights``
        (the file, if any) and ``label_min_radius``.
    """
    import torch

    from ..dataset.loader import load_records, render_record
    from .inference import model_channels, model_grid, model_label_min_radius, predict_images
    from .weights import as_model, is_weights_path

    model = as_model(weights)
    source = os.fspath(weights) if is_weights_path(weights) else None
    grid = model_grid(model)
    chans = model_channels(model)
    min_radius = model_label_min_radius(model)
    records = load_records(data_root, split, family)
    if limit is not None:
        records = records[: int(limit)]
    it = records
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(records, desc=f"render {split}" + (f"/{family}" if family else ""), leave=False)
    xs, ys, paths, boxes = [], [], [], []
    for rec in it:
        x, y = render_record(rec, grid, min_radius, chans)
        xs.append(x)
        ys.append(y)
        paths.append(rec["means"])
        boxes.append((rec["scene"]["world_lo"], rec["scene"]["world_hi"]))
    if not xs:
        raise ValueError(f"no examples in split {split!r} family {family!r} of {data_root}")
    X = np.stack(xs)
    Y = np.stack(ys)
    logits = predict_images(model, X, batch_size=batch_size, threads=threads, logits=True)
    density = torch.sigmoid(torch.from_numpy(logits)).numpy()
    out = evaluate_arrays(density, Y, paths, boxes, threshold, logits=logits)
    out.update({"split": split, "family": family, "grid": list(grid), "weights": source,
                "label_min_radius": min_radius})
    return out
