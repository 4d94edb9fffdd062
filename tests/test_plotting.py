"""Tests for ompl_belief.plotting: PNG output with real content."""

import numpy as np
from matplotlib.figure import Figure

from ompl_belief.plotting import plot_belief_path, plot_plans, plot_problem
from ompl_belief.scenes import default_problem, narrow_passage_problem


def _read_png(path):
    import matplotlib.image as mpimg

    return mpimg.imread(str(path))


def test_plot_plans_writes_png(tmp_path):
    p = narrow_passage_problem()
    s = np.linspace(0.0, 1.0, 9)
    means = np.stack([0.1 + 0.8 * s, 0.5 + 0.3 * np.sin(np.pi * s)], 1)
    covs = np.stack([1e-9 + 1e-3 * s, 0 * s, 1e-9 + 1e-3 * s], 1)
    straight = np.array([[0.1, 0.5], [0.5, 0.5], [0.9, 0.5]])
    small = np.array([[1e-9, 0, 1e-9], [2e-5, 0, 2e-5], [4e-4, 0, 4e-4]])
    plans = [("alpha = 0.3 bits", means, covs), ("alpha = 0", straight, small)]
    out = plot_plans(p, plans, tmp_path / "plans.png")
    assert out.exists() and out.stat().st_size > 5000
    one = plot_plans(p, plans, tmp_path / "one.png", single_panel=True, ellipse_every=2)
    assert one.stat().st_size > 5000

    blank = Figure(figsize=(8.0, 4.4), dpi=120)
    blank.savefig(tmp_path / "blank.png")
    img = _read_png(out)
    ref = _read_png(tmp_path / "blank.png")
    assert img.shape[:2] == ref.shape[:2]
    assert np.abs(img[..., :3] - ref[..., :3]).mean() > 0.01
    # Obstacles are drawn dark: a good share of clearly dark pixels.
    assert (img[..., :3].mean(-1) < 0.5).mean() > 0.01


def test_plot_on_axes_and_empty_plans(tmp_path):
    p = default_problem()
    fig = Figure()
    ax = fig.add_subplot()
    plot_problem(ax, p)
    plot_belief_path(ax, [[0.1, 0.1], [0.3, 0.2]], [[1e-6, 0, 1e-6], [1e-4, 0, 2e-4]], p.chi2,
                     color="red", label="x", ellipse_every=1)
    assert ax.get_xlim() == (0.0, 1.0) and ax.get_aspect() == 1.0
    assert len(ax.patches) >= len(p.world.obstacles) + 2
    out = plot_plans(p, [], tmp_path / "empty.png")
    assert out.stat().st_size > 2000
