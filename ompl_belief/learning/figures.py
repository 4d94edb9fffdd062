"""Figures of the path-density model: prediction vs label (Fig. 5 of Taus et al.) and the
circle study (Fig. 9): the prediction for a scene before and after adding one circle.

Built like :mod:`ompl_belief.plotting`: ``matplotlib.figure.Figure`` rendered through the Agg
canvas, no ``pyplot`` global state, so the functions are safe in scripts, tests and workers.

Images follow the axis convention of :mod:`ompl_belief.learning.encoding` (``image[i, j]`` is
the workspace point ``(x_i, y_j)``, axis 0 = x). They are shown with ``imshow(image.T,
origin="lower")`` and an extent widened by half a pixel on each side, so that pixel ``(i, j)``
is *centred* on its grid point ``(x_i, y_j)`` and lines up exactly with the threshold contours
(drawn at the grid points) and with the obstacles, which :func:`~ompl_belief.plotting.plot_problem`
draws on top of the images.

Prediction runs with one intra-op thread (a handful of problems; leaves the other cores alone).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence, Tuple

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle as CirclePatch

from ..plotting import plot_belief_path, plot_problem
from .encoding import GRID_DEFAULT, grid_points, label_tube
from .inference import model_grid, model_label_min_radius, predict_density
from .metrics import dice, iou

__all__ = ["plot_predictions", "plot_circle_study", "example_label"]

_DENSITY_CMAP = "viridis"
_LABEL_CMAP = "Greys"
_DIFF_CMAP = "RdBu_r"
_CONTOUR_COLOR = "tab:red"
_IMAGE_ZORDER = 0.5  # above plot_problem's white workspace (0), below target (1) and obstacles (2)


def _unpack_example(ex):
    """``(problem, means, covs)`` of an :class:`~ompl_belief.dataset.loader.Example`-like
    object (attributes ``problem``, ``means``, ``covs``) or of a 3-tuple."""
    if isinstance(ex, (tuple, list)) and len(ex) == 3:
        problem, means, covs = ex
    else:
        problem, means, covs = ex.problem, ex.means, ex.covs
    return problem, np.asarray(means, dtype=float), np.asarray(covs, dtype=float)


def example_label(problem, means, covs, grid: Sequence[int] = GRID_DEFAULT,
                  min_radius: float = 0.0) -> np.ndarray:
    """Tube label ``(N1, N2)`` of a solution path on ``problem``'s workspace grid."""
    return label_tube(means, covs, problem.chi2, problem.W3, grid, lo=problem.world.lo,
                      hi=problem.world.hi, min_radius=min_radius)


def _box(problem) -> Tuple[np.ndarray, np.ndarray]:
    return (np.asarray(problem.world.lo, dtype=float), np.asarray(problem.world.hi, dtype=float))


def _show(ax, problem, image, cmap, vmin, vmax, obstacles: bool = True):
    """Draw ``image`` (axis 0 = x) pixel-centred on the grid of ``problem``'s workspace, the
    problem (obstacles, target, start) on top, and restore the workspace limits."""
    lo, hi = _box(problem)
    n1, n2 = image.shape
    half = 0.5 * (hi - lo) / (np.array([n1, n2]) - 1)
    extent = (lo[0] - half[0], hi[0] + half[0], lo[1] - half[1], hi[1] + half[1])
    if obstacles:
        plot_problem(ax, problem, show_start_ellipse=False)
    im = ax.imshow(np.asarray(image).T, origin="lower", extent=extent, cmap=cmap, vmin=vmin,
                   vmax=vmax, interpolation="nearest", zorder=_IMAGE_ZORDER)
    _finish_axes(ax, problem)
    return im


def _finish_axes(ax, problem) -> None:
    lo, hi = _box(problem)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x", fontsize=8)
    ax.set_ylabel("y", fontsize=8)
    ax.tick_params(labelsize=7)


def _contour(ax, problem, density, threshold, color=_CONTOUR_COLOR, linestyle="-") -> bool:
    """Threshold contour of ``density`` at the grid points; ``False`` if the level is absent
    (a constant or never-crossing density would only make matplotlib warn)."""
    d = np.asarray(density, dtype=float)
    if not (d.min() < threshold < d.max()):
        return False
    pts = grid_points(d.shape, *_box(problem))
    ax.contour(pts[:, 0, 0], pts[0, :, 1], d.T, levels=[threshold], colors=[color],
               linewidths=1.2, linestyles=linestyle, zorder=4)
    return True


def _colorbar(fig, im, ax, label: Optional[str] = None):
    cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03)
    cb.ax.tick_params(labelsize=7)
    if label:
        cb.set_label(label, fontsize=8)
    return cb


def _save(fig: Figure, path, dpi: int) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=dpi, format="png")
    return path


def plot_predictions(model, examples, path, threshold: float = 0.5, *,
                     grid: Optional[Sequence[int]] = None, label_min_radius: Optional[float] = None,
                     ellipse_every: int = 2, panel_size: float = 3.0, dpi: int = 110) -> Path:
    """Write the prediction-vs-label figure (Fig. 5 of the learned method): one row per example.

    Columns: (1) obstacles, target, start and the planner's belief path
    (:func:`~ompl_belief.plotting.plot_problem` + :func:`~ompl_belief.plotting.plot_belief_path`);
    (2) the tube label; (3) the predicted density with its ``threshold`` contour; (4) the
    overlay: the prediction's contour over the label, titled with the example's IoU and Dice
    (:func:`~ompl_belief.learning.metrics.iou` / :func:`~ompl_belief.learning.metrics.dice` of
    ``density > threshold`` against the label).

    Parameters
    ----------
    model : UNet
        E.g. from :func:`~ompl_belief.learning.weights.load_weights`; used at ``model.grid``
        (else 64x64) unless ``grid`` is given.
    examples : sequence
        :class:`~ompl_belief.dataset.loader.Example` records (or anything with ``problem``,
        ``means`` (k, 2), ``covs`` (k, 3) attributes, or ``(problem, means, covs)`` tuples).
    path : str or Path
        Output PNG.
    threshold : float
        Density threshold of the contour and of IoU/Dice.
    grid : (N1, N2), optional
        Encoding and label grid.
    label_min_radius : float, optional
        Ellipse-size floor of the label (default: the one the model was trained with, from its
        weights metadata, else 0), so IoU/Dice match ``ompl-belief evaluate``.
    ellipse_every : int
        Passed to :func:`~ompl_belief.plotting.plot_belief_path`.
    panel_size : float
        Panel size in inches.
    dpi : int

    Returns
    -------
    Path
        The written file.
    """
    items = [_unpack_example(ex) for ex in examples]
    if not items:
        raise ValueError("plot_predictions needs at least one example")
    g = model_grid(model, grid)
    min_radius = (model_label_min_radius(model) if label_min_radius is None
                  else float(label_min_radius))
    problems = [p for p, _, _ in items]
    density = predict_density(model, problems, g, threads=1)
    labels = np.stack([example_label(p, m, c, g, min_radius) for p, m, c in items])
    ious = np.atleast_1d(iou(density, labels, threshold))
    dices = np.atleast_1d(dice(density, labels, threshold))

    rows = len(items)
    fig = Figure(figsize=(4 * panel_size + 1.6, rows * panel_size + 0.6), dpi=dpi,
                 layout="constrained")
    axes = np.asarray(fig.subplots(rows, 4, squeeze=False))
    for r, ((problem, means, covs), dens, lab) in enumerate(zip(items, density, labels)):
        name = problem.name or f"example {r + 1}"
        ax = axes[r, 0]
        plot_problem(ax, problem)
        plot_belief_path(ax, means, covs, problem.chi2, ellipse_every=ellipse_every)
        _finish_axes(ax, problem)
        ax.set_title(f"{name}: path", fontsize=9)

        ax = axes[r, 1]
        im = _show(ax, problem, lab, _LABEL_CMAP, 0.0, 1.0)
        _colorbar(fig, im, ax, "label")
        ax.set_title(f"label tube ({int(lab.sum())} px)", fontsize=9)

        ax = axes[r, 2]
        im = _show(ax, problem, dens, _DENSITY_CMAP, 0.0, 1.0)
        drawn = _contour(ax, problem, dens, threshold, color="white")
        _colorbar(fig, im, ax, "density")
        ax.set_title(f"prediction (contour {threshold:g}{'' if drawn else ': none'})", fontsize=9)

        ax = axes[r, 3]
        im = _show(ax, problem, lab, _LABEL_CMAP, 0.0, 1.0)
        _contour(ax, problem, dens, threshold)
        ax.plot(means[:, 0], means[:, 1], "-", color="tab:blue", linewidth=0.9, zorder=5)
        _colorbar(fig, im, ax, "label")
        ax.set_title(f"IoU {float(ious[r]):.3f}  Dice {float(dices[r]):.3f}", fontsize=9)
    fig.suptitle(f"predicted density vs label ({g[0]}x{g[1]}, threshold {threshold:g}; "
                 f"mean IoU {float(np.mean(ious)):.3f}, Dice {float(np.mean(dices)):.3f})",
                 fontsize=10)
    return _save(fig, path, dpi)


def plot_circle_study(model, problem, seed, path, radius: float = 0.1, *,
                      threshold: float = 0.5, grid: Optional[Sequence[int]] = None,
                      panel_size: float = 3.4, dpi: int = 110) -> Path:
    """Write the circle study (Fig. 9 of the learned method): the predicted density of
    ``problem`` and of ``circle_variant(problem, seed, radius)`` side by side, obstacles drawn,
    plus the difference map ``after - before`` with the new circle outlined.

    Parameters
    ----------
    model : UNet
    problem : Problem
    seed : int or numpy.random.Generator
        Seed of :func:`~ompl_belief.scenes.circle_variant`.
    path : str or Path
        Output PNG.
    radius : float
        Radius of the added circle (workspace units).
    threshold : float
        Level of the contours (and of the masks whose IoU the difference panel reports).
    grid : (N1, N2), optional
        Encoding grid (default ``model.grid`` or 64x64).
    panel_size : float
    dpi : int

    Returns
    -------
    Path
        The written file.
    """
    from ..scenes import circle_variant

    variant = circle_variant(problem, seed, radius)
    circle = variant.world.obstacles[-1]
    g = model_grid(model, grid)
    before, after = predict_density(model, [problem, variant], g, threads=1)
    diff = after - before
    overlap = float(iou(after, (before > threshold).astype(np.float32), threshold))

    fig = Figure(figsize=(3 * panel_size + 1.2, panel_size + 0.5), dpi=dpi, layout="constrained")
    axes = fig.subplots(1, 3, squeeze=True)
    for ax, prob, dens, title in ((axes[0], problem, before, "before"),
                                  (axes[1], variant, after, "after adding a circle")):
        im = _show(ax, prob, dens, _DENSITY_CMAP, 0.0, 1.0)
        _contour(ax, prob, dens, threshold, color="white")
        _colorbar(fig, im, ax, "density")
        ax.set_title(f"{title} (mean {float(dens.mean()):.3f})", fontsize=9)

    ax = axes[2]
    span = max(float(np.max(np.abs(diff))), 1e-6)
    im = _show(ax, problem, diff, _DIFF_CMAP, -span, span)
    ax.add_patch(CirclePatch(np.asarray(circle.center, dtype=float), float(circle.radius),
                             facecolor="none", edgecolor="black", linestyle="--", linewidth=1.2,
                             zorder=5))
    _colorbar(fig, im, ax, "after - before")
    ax.set_title(f"difference (IoU of masks {overlap:.3f})", fontsize=9)
    c = np.asarray(circle.center, dtype=float)
    fig.suptitle(f"{problem.name or 'scene'}: circle r={float(circle.radius):g} at "
                 f"({c[0]:.2f}, {c[1]:.2f}), seed {seed}", fontsize=10)
    return _save(fig, path, dpi)
