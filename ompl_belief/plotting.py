"""Figures of problems and belief paths (matplotlib, Agg; no ``pyplot``).

Figures are built as ``matplotlib.figure.Figure`` objects, which render through the Agg canvas
without touching the global pyplot state or the user's backend, so this module is safe in
scripts, tests and worker processes. ``plot_problem`` and ``plot_belief_path`` draw on any
``Axes`` (also a pyplot one) and never call ``show``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional, Sequence, Tuple

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patches import Ellipse, Polygon, Rectangle

from .belief import ellipse_axes, pack

__all__ = ["plot_problem", "plot_belief_path", "plot_plans", "PLAN_COLORS"]

#: Colours cycled over the plans of :func:`plot_plans`.
PLAN_COLORS = ("tab:blue", "tab:orange", "tab:purple", "tab:red", "tab:cyan", "tab:brown")

_OBSTACLE_STYLE = dict(facecolor="0.35", edgecolor="0.1", linewidth=0.8, zorder=2)


def plot_problem(ax, problem, show_start_ellipse: bool = True) -> None:
    """Draw the workspace, the filled obstacles, the target box and the start on ``ax``.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    problem : ompl_belief.problem.Problem
    show_start_ellipse : bool
        Also draw the start's chi^2 confidence ellipse (invisible for tiny covariances).

    Sets equal aspect and the workspace ``[lo, hi]`` limits.
    """
    world = problem.world
    lo = np.asarray(world.lo, dtype=float)
    hi = np.asarray(world.hi, dtype=float)
    ax.add_patch(
        Rectangle(lo, *(hi - lo), facecolor="white", edgecolor="black", linewidth=1.2, zorder=0)
    )
    for ob in world.obstacles:
        if hasattr(ob, "vertices"):
            ax.add_patch(Polygon(np.asarray(ob.vertices, dtype=float), closed=True,
                                 **_OBSTACLE_STYLE))
        else:
            ax.add_patch(CirclePatch(np.asarray(ob.center, dtype=float), float(ob.radius),
                                     **_OBSTACLE_STYLE))
    t = problem.target
    ax.add_patch(
        Rectangle(t.lo, *(t.hi - t.lo), facecolor="tab:green", alpha=0.25, edgecolor="tab:green",
                  linewidth=1.5, zorder=1, label="target")
    )
    x = problem.start_mean
    ax.plot([x[0]], [x[1]], marker="o", color="black", markersize=5, zorder=5, linestyle="none",
            label="start")
    if show_start_ellipse:
        _add_ellipses(ax, x[None, :], pack(problem.start_cov)[None, :], problem.chi2, "black",
                      alpha=0.6)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")


def _add_ellipses(ax, means, covs3, chi2, color, alpha=0.5, linewidth=0.8) -> None:
    major, minor, angle = ellipse_axes(covs3, chi2)
    for m, a, b, th in zip(means, major, minor, angle):
        if not (np.isfinite(a) and np.isfinite(b)):
            continue
        ax.add_patch(
            Ellipse(tuple(m), width=2.0 * a, height=2.0 * b, angle=math.degrees(th),
                    facecolor="none", edgecolor=color, alpha=alpha, linewidth=linewidth, zorder=3)
        )


def plot_belief_path(ax, means, covs3, chi2: float, color="tab:blue", label: Optional[str] = None,
                     ellipse_every: int = 1) -> None:
    """Draw a belief path: the mean polyline and the chi^2 confidence ellipses.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    means : (n, 2) array_like
        Waypoint means.
    covs3 : (n, 3) array_like
        Packed waypoint covariances ``(P11, P12, P22)``.
    chi2 : float
        Chi-square level (semi-axes ``sqrt(chi2 * eig(P))`` via ``belief.ellipse_axes``).
    color : matplotlib colour
    label : str, optional
        Legend label of the polyline.
    ellipse_every : int
        Draw the ellipse of every k-th waypoint (the last one is always drawn); 0 draws none.
    """
    means = np.atleast_2d(np.asarray(means, dtype=float))
    covs3 = np.atleast_2d(np.asarray(covs3, dtype=float))
    if means.shape[1] != 2 or covs3.shape != (means.shape[0], 3):
        raise ValueError(
            f"means must be (n, 2) and covs3 (n, 3), got {means.shape} and {covs3.shape}"
        )
    ax.plot(means[:, 0], means[:, 1], "-", color=color, linewidth=1.6, marker=".",
            markersize=3, zorder=4, label=label)
    if ellipse_every and means.shape[0]:
        idx = sorted(set(range(0, means.shape[0], int(ellipse_every))) | {means.shape[0] - 1})
        _add_ellipses(ax, means[idx], covs3[idx], chi2, color)


def plot_plans(problem, plans: Sequence[Tuple[str, np.ndarray, np.ndarray]], path,
               title: Optional[str] = None, single_panel: bool = False,
               ellipse_every: int = 1, panel_size: float = 4.0, dpi: int = 120) -> Path:
    """Write a PNG comparing belief paths on one problem (like Fig. 1 of the RI-RRT* paper).

    Parameters
    ----------
    problem : ompl_belief.problem.Problem
    plans : sequence of (label, means (n, 2), covs3 (n, 3))
        One entry per path, e.g. ``("alpha = 0", means, covs)``.
    path : str or Path
        Output PNG file.
    title : str, optional
        Figure title (default: the problem name).
    single_panel : bool
        ``False`` (default): one panel per plan, side by side, each titled by its label (the
        ellipses of different plans do not hide each other). ``True``: all plans in one panel
        with a legend.
    ellipse_every : int
        Passed to :func:`plot_belief_path`.
    panel_size : float
        Panel width and height in inches.
    dpi : int
        Resolution of the PNG.

    Returns
    -------
    Path
        The written file.
    """
    plans = list(plans)
    n_panels = 1 if (single_panel or not plans) else len(plans)
    fig = Figure(figsize=(panel_size * n_panels, panel_size + 0.4), dpi=dpi)
    axes = [fig.add_subplot(1, n_panels, i + 1) for i in range(n_panels)]
    chi2 = problem.chi2
    for ax in axes:
        plot_problem(ax, problem)
    for i, (label, means, covs3) in enumerate(plans):
        ax = axes[0] if n_panels == 1 else axes[i]
        color = PLAN_COLORS[i % len(PLAN_COLORS)]
        plot_belief_path(ax, means, covs3, chi2, color=color, label=label,
                         ellipse_every=ellipse_every)
        if n_panels > 1:
            ax.set_title(label, fontsize=10)
    if n_panels == 1 and plans:
        axes[0].legend(loc="lower right", fontsize=8, framealpha=0.9)
    for ax in axes:
        ax.tick_params(labelsize=8)
    fig.suptitle(title if title is not None else (problem.name or "belief paths"), fontsize=11)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=dpi, format="png")
    return path
