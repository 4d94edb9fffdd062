"""Tests for ompl_belief.learning.encoding: grid/axis convention, O/T/I channels, tube label."""

from __future__ import annotations

import math
import time
from types import SimpleNamespace

import numpy as np
import pytest

from ompl_belief.belief import chi2_quantile
from ompl_belief.learning import GRID_DEFAULT, encode_problem, grid_points, label_tube
from ompl_belief.learning.encoding import box_distance, ellipse_samples

CHI2 = chi2_quantile(0.9)
W3 = np.array([1e-3, 0.0, 1e-3])


class _BoxWorld:
    """Fake world: one axis-aligned obstacle box; outside [0, 1]^2 also counts as occupied."""

    lo = np.zeros(2)
    hi = np.ones(2)

    def __init__(self, olo, ohi):
        self.olo = np.asarray(olo, float)
        self.ohi = np.asarray(ohi, float)

    def contains_points(self, pts):
        pts = np.asarray(pts, float)
        inside = np.all((pts >= self.olo) & (pts <= self.ohi), axis=1)
        outside = np.any((pts < 0.0) | (pts > 1.0), axis=1)
        return inside | outside


def _fake_problem(olo, ohi, start, tlo, thi):
    return SimpleNamespace(
        world=_BoxWorld(olo, ohi),
        start_mean=np.asarray(start, float),
        target=SimpleNamespace(lo=np.asarray(tlo, float), hi=np.asarray(thi, float)),
    )


# ---------------------------------------------------------------------------- grid convention


def test_grid_points_3x3_hand_computed():
    pts = grid_points((3, 3))
    assert pts.shape == (3, 3, 2)
    expected_x = np.array([[0, 0, 0], [0.5, 0.5, 0.5], [1, 1, 1]])
    expected_y = expected_x.T
    np.testing.assert_array_equal(pts[..., 0], expected_x)
    np.testing.assert_array_equal(pts[..., 1], expected_y)


def test_grid_points_axis0_is_x_on_rectangular_grid():
    pts = grid_points((3, 5))
    assert pts.shape == (3, 5, 2)
    for i in range(3):
        for j in range(5):
            assert tuple(pts[i, j]) == (i / 2, j / 4)


def test_grid_points_custom_box():
    pts = grid_points((2, 3), lo=(-1, 2), hi=(1, 4))
    np.testing.assert_allclose(pts[1, 2], (1, 4))
    np.testing.assert_allclose(pts[0, 1], (-1, 3))


@pytest.mark.parametrize("bad", [(1, 5), (5,), "ab", (0, 0)])
def test_grid_points_rejects_bad_shape(bad):
    with pytest.raises(ValueError, match="shape"):
        grid_points(bad)


# ---------------------------------------------------------------------------- O/T/I channels


def test_encode_problem_5x5_asymmetric_hand_computed():
    # obstacle: x in [0.6, 1], y in [0, 0.1] -> grid points i in {3, 4}, j = 0 only
    # start (0, 0.25) -> pixel (0, 1); target box [0.75, 1] x [0.75, 1]
    prob = _fake_problem((0.6, 0.0), (1.0, 0.1), (0.0, 0.25), (0.75, 0.75), (1.0, 1.0))
    img = encode_problem(prob, (5, 5))
    assert img.shape == (3, 5, 5) and img.dtype == np.float32
    O_expected = np.zeros((5, 5), np.float32)
    O_expected[3, 0] = O_expected[4, 0] = 1.0
    np.testing.assert_array_equal(img[0], O_expected)
    T, I = img[1], img[2]
    assert T[4, 4] == 0 and T[3, 3] == 0 and T[3, 4] == 0
    assert T[0, 0] == pytest.approx(math.hypot(0.75, 0.75), rel=1e-6)
    assert T[2, 4] == pytest.approx(0.25, rel=1e-6)  # (0.5, 1.0): 0.25 left of the box
    assert T[4, 2] == pytest.approx(0.25, rel=1e-6)  # (1.0, 0.5): 0.25 below the box
    assert T[0, 4] == pytest.approx(0.75, rel=1e-6)  # (0.0, 1.0)
    assert I[0, 1] == 0
    assert I[4, 1] == pytest.approx(1.0, rel=1e-6)  # (1, 0.25)
    assert I[0, 4] == pytest.approx(0.75, rel=1e-6)  # (0, 1)
    assert I[2, 3] == pytest.approx(math.hypot(0.5, 0.5), rel=1e-6)


def test_alpha_channel_is_alpha_in_bits_and_channel_sets_are_validated():
    from ompl_belief.learning import CHANNELS, CHANNELS_ALPHA, channels_for

    prob = _fake_problem((0.6, 0.0), (1.0, 0.1), (0.0, 0.25), (0.75, 0.75), (1.0, 1.0))
    prob.alpha = 0.3 / math.log(2.0)  # 0.3 bits, per nat
    img4 = encode_problem(prob, (5, 4), channels=CHANNELS_ALPHA)
    assert img4.shape == (4, 5, 4) and img4.dtype == np.float32
    np.testing.assert_array_equal(img4[:3], encode_problem(prob, (5, 4)))
    np.testing.assert_allclose(img4[3], np.full((5, 4), 0.3, np.float32), rtol=1e-6)
    assert channels_for("O/T/I/A") == CHANNELS_ALPHA and channels_for(3) == CHANNELS
    assert channels_for(["O", "T", "I"]) == CHANNELS
    with pytest.raises(ValueError, match="unknown channel set 'O/I'"):
        encode_problem(prob, (5, 5), channels=("O", "I"))
    with pytest.raises(ValueError, match="no encoding has 5 input channels"):
        channels_for(5)
    with pytest.raises(ValueError, match="unknown channel set 'None'"):
        channels_for(None)
    prob.alpha = -1.0
    with pytest.raises(ValueError, match="channel A needs problem.alpha >= 0"):
        encode_problem(prob, (5, 5), channels=CHANNELS_ALPHA)


def test_encode_problem_transposed_scene_gives_transposed_images():
    a = _fake_problem((0.6, 0.0), (1.0, 0.1), (0.0, 0.25), (0.75, 0.0), (1.0, 0.5))
    b = _fake_problem((0.0, 0.6), (0.1, 1.0), (0.25, 0.0), (0.0, 0.75), (0.5, 1.0))
    ia = encode_problem(a, (7, 7))
    ib = encode_problem(b, (7, 7))
    assert not np.array_equal(ia, ib)  # the scene really is asymmetric
    np.testing.assert_allclose(ia, np.transpose(ib, (0, 2, 1)), atol=1e-7)


def test_box_distance():
    d = box_distance(np.array([[0.5, 0.5], [0.0, 0.0], [2.0, 0.5], [0.2, 0.3]]), (0.2, 0.3), (1, 1))
    np.testing.assert_allclose(d, [0.0, math.hypot(0.2, 0.3), 1.0, 0.0])


def test_encode_problem_real_world_asymmetric():
    from ompl_belief.scenes import literature_scene

    prob = literature_scene(3)
    img = encode_problem(prob, (33, 17))
    pts = grid_points((33, 17)).reshape(-1, 2)
    np.testing.assert_array_equal(
        img[0].reshape(-1) > 0.5, prob.world.contains_points(pts).astype(bool)
    )
    # the start pixel is the argmin of I; the target box is where T == 0
    i, j = np.unravel_index(np.argmin(img[2]), img[2].shape)
    assert abs(i / 32 - prob.start_mean[0]) <= 0.5 / 32 + 1e-12
    assert abs(j / 16 - prob.start_mean[1]) <= 0.5 / 16 + 1e-12
    inside = (img[1] == 0).reshape(-1)
    tlo, thi = np.asarray(prob.target.lo), np.asarray(prob.target.hi)
    np.testing.assert_array_equal(inside, np.all((pts >= tlo) & (pts <= thi), axis=1))


# ---------------------------------------------------------------------------- label tube


def _iso(r):
    """Packed covariance whose chi^2 ellipse is the disc of radius r."""
    v = r * r / CHI2
    return np.array([[v, 0.0, v]])


def test_label_single_disc_5x5_hand_computed():
    L = label_tube(np.array([[0.5, 0.5]]), _iso(0.3), CHI2, W3, (5, 5))
    expected = np.zeros((5, 5), np.float32)
    expected[2, 2] = expected[1, 2] = expected[3, 2] = expected[2, 1] = expected[2, 3] = 1
    np.testing.assert_array_equal(L, expected)


def test_label_elongated_along_x_fills_axis0():
    # semi-axes 0.6 along x, 0.1 along y, centred at (0.5, 0.5)
    P = np.array([[0.36 / CHI2, 0.0, 0.01 / CHI2]])
    L = label_tube(np.array([[0.5, 0.5]]), P, CHI2, W3, (5, 5))
    expected = np.zeros((5, 5), np.float32)
    expected[:, 2] = 1  # every x index at y = 0.5
    np.testing.assert_array_equal(L, expected)


def test_label_off_centre_asymmetric():
    L = label_tube(np.array([[0.25, 0.75]]), _iso(0.05), CHI2, W3, (5, 5))
    assert L.sum() == 1 and L[1, 3] == 1  # x = 0.25 -> i = 1, y = 0.75 -> j = 3


def test_label_straight_edge_hand_computed():
    # edge from (0, 0.5) to (1, 0.5) with a disc of radius 0.1 -> exactly the row j = 2
    L = label_tube(np.array([[0.0, 0.5], [1.0, 0.5]]), np.repeat(_iso(0.1), 2, 0), CHI2,
                   np.zeros(3), (5, 5))
    expected = np.zeros((5, 5), np.float32)
    expected[:, 2] = 1
    np.testing.assert_array_equal(L, expected)


def _q(points, x, p3):
    a, b, c = p3
    det = a * c - b * b
    dx = points[..., 0] - x[0]
    dy = points[..., 1] - x[1]
    return (c * dx * dx - 2 * b * dx * dy + a * dy * dy) / det


def _random_path(rng, n):
    means = [rng.uniform(0.1, 0.3, 2)]
    for _ in range(n - 1):
        step = rng.uniform(-0.05, 0.12, 2)
        means.append(np.clip(means[-1] + step, 0.02, 0.98))
    means = np.array(means)
    covs = [np.array([1e-9, 0.0, 1e-9])]
    for k in range(1, n):
        d = np.linalg.norm(means[k] - means[k - 1])
        prior = covs[-1] + d * W3
        if rng.random() < 0.3:  # a measurement: shrink to something anisotropic and rotated
            th = rng.uniform(0, np.pi)
            R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
            M = R @ np.diag(rng.uniform(1e-6, 3e-4, 2)) @ R.T
            covs.append(np.array([M[0, 0], M[0, 1], M[1, 1]]))
        else:
            covs.append(prior)
    return means, np.array(covs)


def _edge_min_q(points, x0, x1, p0, d, W, iters=80):
    """Exact min over lam in [0, 1] of the Mahalanobis form (convex in lam): golden section."""
    lo = np.zeros(points.shape[0])
    hi = np.ones(points.shape[0])
    gr = (math.sqrt(5) - 1) / 2

    def g(lam):
        x = x0[None] + lam[:, None] * (x1 - x0)[None]
        P = p0[None] + (lam * d)[:, None] * W[None]
        a, b, c = P[:, 0], P[:, 1], P[:, 2]
        dx = points[:, 0] - x[:, 0]
        dy = points[:, 1] - x[:, 1]
        return (c * dx * dx - 2 * b * dx * dy + a * dy * dy) / (a * c - b * b)

    for _ in range(iters):
        m1 = hi - gr * (hi - lo)
        m2 = lo + gr * (hi - lo)
        left = g(m1) < g(m2)
        hi = np.where(left, m2, hi)
        lo = np.where(left, lo, m1)
    return np.minimum(np.minimum(g(0.5 * (lo + hi)), g(np.zeros_like(lo))), g(np.ones_like(lo)))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("shape", [(64, 64), (48, 80)])
def test_label_contains_waypoint_and_mid_ellipses(seed, shape):
    rng = np.random.default_rng(seed)
    means, covs = _random_path(rng, int(rng.integers(2, 25)))
    L = label_tube(means, covs, CHI2, W3, shape) > 0.5
    pts = grid_points(shape)
    for k in range(len(means)):
        inside = _q(pts, means[k], covs[k]) <= CHI2
        assert np.all(L[inside]), f"waypoint {k} ellipse not contained"
    for k in range(len(means) - 1):
        d = np.linalg.norm(means[k + 1] - means[k])
        for lam in (0.5, 1.0):  # mid-belief and arrival prior
            x = (1 - lam) * means[k] + lam * means[k + 1]
            inside = _q(pts, x, covs[k] + lam * d * W3) <= CHI2
            assert np.all(L[inside]), f"edge {k} belief at lam={lam} not contained"


@pytest.mark.parametrize("seed", range(6))
def test_label_matches_exact_continuous_sweep(seed):
    """Against an independent exact oracle (convex minimisation over lam per pixel):
    the label never marks a pixel outside the true tube, and marks every pixel that lies
    inside some swept ellipse with a 5 % margin."""
    rng = np.random.default_rng(100 + seed)
    means, covs = _random_path(rng, int(rng.integers(2, 20)))
    shape = (64, 64)
    L = (label_tube(means, covs, CHI2, W3, shape) > 0.5).reshape(-1)
    pts = grid_points(shape).reshape(-1, 2)
    qmin = np.full(pts.shape[0], np.inf)
    for k in range(len(means)):
        qmin = np.minimum(qmin, _q(pts, means[k], covs[k]))
    for k in range(len(means) - 1):
        d = np.linalg.norm(means[k + 1] - means[k])
        qmin = np.minimum(qmin, _edge_min_q(pts, means[k], means[k + 1], covs[k], d, W3))
    assert np.all(qmin[L] <= CHI2 * (1 + 1e-9)), "label marks pixels outside the swept tube"
    assert np.all(L[qmin <= 0.95 * CHI2]), "label misses pixels well inside the swept tube"


def test_ellipse_samples_spacing_at_most_half_minor_axis():
    rng = np.random.default_rng(7)
    means, covs = _random_path(rng, 12)
    centers, P = ellipse_samples(means, covs, CHI2, W3)
    # walk each edge's samples (they come first, edge by edge, the midpoint last)
    n_wp = len(means)
    edge_part = centers[: len(centers) - (n_wp - 1)]
    edge_cov = P[: len(centers) - (n_wp - 1)]
    assert len(edge_part) >= 3 * (n_wp - 1)
    pos = 0
    for k in range(n_wp - 1):
        d = np.linalg.norm(means[k + 1] - means[k])
        # samples of edge k: until the one equal to x_{k+1}, then one midpoint
        end = pos + np.nonzero(np.all(np.isclose(edge_part[pos:], means[k + 1]), axis=1))[0][0]
        seg = edge_part[pos : end + 1]
        segP = edge_cov[pos : end + 1]
        gaps = np.linalg.norm(np.diff(seg, axis=0), axis=1)
        a, b, c = segP[:-1, 0], segP[:-1, 1], segP[:-1, 2]
        minor = np.sqrt(CHI2 * (0.5 * (a + c) - np.sqrt((0.5 * (a - c)) ** 2 + b * b)))
        assert np.all(gaps <= 0.5 * minor * (1 + 1e-9) + 1e-15)
        assert np.isclose(gaps.sum(), d)
        np.testing.assert_allclose(edge_part[end + 1], 0.5 * (means[k] + means[k + 1]))
        pos = end + 2
    assert pos == len(edge_part)


def test_label_min_radius_floor_connects_tiny_tube():
    means = np.array([[0.1, 32 / 63], [0.9, 32 / 63]])  # along the grid row j = 32
    covs = np.array([[1e-9, 0, 1e-9], [1e-9, 0, 1e-9]])
    L0 = label_tube(means, covs, CHI2, np.zeros(3), (64, 64))
    L1 = label_tube(means, covs, CHI2, np.zeros(3), (64, 64), min_radius=0.5 / 63)
    assert L1.sum() > L0.sum()
    i0, i1 = int(np.ceil(0.1 * 63)), int(np.floor(0.9 * 63))
    assert L1[i0 : i1 + 1].any(axis=1).all()  # every column along the edge is covered


def test_label_rejects_bad_input():
    with pytest.raises(ValueError, match="means"):
        label_tube(np.zeros((0, 2)), np.zeros((0, 3)), CHI2, W3)
    with pytest.raises(ValueError, match="covs3"):
        label_tube(np.zeros((2, 2)), np.zeros((3, 3)), CHI2, W3)
    with pytest.raises(ValueError, match="W3"):
        label_tube(np.zeros((1, 2)), _iso(0.1), CHI2, np.zeros(4))


def test_encode_and_label_speed():
    rng = np.random.default_rng(1)
    means, covs = _random_path(rng, 25)
    prob = _fake_problem((0.6, 0.0), (1.0, 0.1), (0.0, 0.25), (0.75, 0.75), (1.0, 1.0))
    times = []
    for _ in range(30):
        t = time.perf_counter()
        encode_problem(prob, GRID_DEFAULT)
        label_tube(means, covs, CHI2, W3, GRID_DEFAULT)
        times.append(time.perf_counter() - t)
    assert float(np.median(times)) < 0.010
