"""Properties of the belief math: closed forms against brute force and the metric axioms."""

import math

import numpy as np
import pytest

from ompl_belief import belief as B


def random_cov3(rng, n, lo=1e-6, hi=1e-2):
    l1 = np.exp(rng.uniform(np.log(lo), np.log(hi), n))
    l2 = np.exp(rng.uniform(np.log(lo), np.log(hi), n))
    th = rng.uniform(0, np.pi, n)
    c, s = np.cos(th), np.sin(th)
    return np.stack([l1 * c * c + l2 * s * s, (l1 - l2) * c * s, l1 * s * s + l2 * c * c], -1)


def info_gain_reference(prior, post):
    """Symmetric whitening with numpy's Cholesky and eigvalsh (independent of the closed form)."""
    A, Bm = B.unpack(prior), B.unpack(post)
    L = np.linalg.cholesky(Bm)
    Li = np.linalg.inv(L)
    M = Li @ A @ Li.T
    sig = np.linalg.eigvalsh(0.5 * (M + M.T))
    return 0.5 * np.sum(np.log(np.maximum(sig, 1.0)))


def test_chi2_quantile_known_values():
    assert B.chi2_quantile(0.9) == pytest.approx(4.605170186, rel=1e-9)
    assert B.chi2_quantile(0.95, dim=1) == pytest.approx(3.841458821, rel=1e-8)
    assert B.chi2_quantile(0.9, dim=3) == pytest.approx(6.251388631, rel=1e-8)
    with pytest.raises(ValueError, match="confidence"):
        B.chi2_quantile(1.0)
    with pytest.raises(ValueError, match="confidence"):
        B.chi2_quantile(float("nan"))


def test_alpha_bits_nats_round_trip():
    assert B.alpha_from_bits(0.3) == pytest.approx(0.3 / math.log(2))
    assert B.alpha_to_bits(B.alpha_from_bits(0.7)) == pytest.approx(0.7)


def test_info_gain_matches_symmetric_reference():
    rng = np.random.default_rng(0)
    prior = random_cov3(rng, 2000)
    post = random_cov3(rng, 2000)
    got = B.info_gain(prior, post)
    ref = np.array([info_gain_reference(a, b) for a, b in zip(prior, post)])
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)
    scalar = np.array([B.info_gain_scalar(tuple(a), tuple(b)) for a, b in zip(prior, post)])
    np.testing.assert_allclose(scalar, got, rtol=1e-12, atol=1e-14)


def test_info_gain_lossless_is_log_det_ratio():
    rng = np.random.default_rng(1)
    post = random_cov3(rng, 500)
    extra = random_cov3(rng, 500)
    prior = post + extra  # prior >= post: lossless
    detp = prior[:, 0] * prior[:, 2] - prior[:, 1] ** 2
    detq = post[:, 0] * post[:, 2] - post[:, 1] ** 2
    np.testing.assert_allclose(B.info_gain(prior, post), 0.5 * np.log(detp / detq), rtol=1e-9)


def test_info_gain_zero_when_inflating():
    rng = np.random.default_rng(2)
    prior = random_cov3(rng, 500)
    post = prior + random_cov3(rng, 500)
    assert np.all(B.info_gain(prior, post) == 0.0)


def brute_force_info_gain(prior, post, n_theta=90, n_q=4000):
    """Grid search of max log det Q' over Q' = R diag(q1, q2) R^T with Q' <= I, Q' <= M, in
    the whitened frame of ``post`` (M = L^-1 prior L^-T); returns 1/2 log det M - 1/2 log det Q'.
    For fixed (theta, q1) the largest feasible q2 is closed form (Schur complement)."""
    L = np.linalg.cholesky(B.unpack(post))
    Li = np.linalg.inv(L)
    M = Li @ B.unpack(prior) @ Li.T
    def best_at(th):
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        rotated = [R.T @ C @ R for C in (np.eye(2), M)]
        q1 = min(C[0, 0] for C in rotated) * (1 - np.geomspace(1e-9, 1, n_q)[:-1])
        q2 = np.min([C[1, 1] - C[0, 1] ** 2 / (C[0, 0] - q1) for C in rotated], axis=0)
        ok = q2 > 0
        return np.max(np.log(q1[ok] * q2[ok])) if ok.any() else -np.inf

    # coarse grid over the angle, then three zooms around the best angle
    lo, hi, best, best_th = 0.0, np.pi, -np.inf, 0.0
    for _ in range(4):
        thetas = np.linspace(lo, hi, n_theta)
        vals = [best_at(t) for t in thetas]
        k = int(np.argmax(vals))
        if vals[k] > best:
            best, best_th = vals[k], thetas[k]
        step = thetas[1] - thetas[0]
        lo, hi = best_th - step, best_th + step
    return 0.5 * (np.log(np.linalg.det(M)) - best)


def test_closed_form_equals_brute_force_minimisation():
    """D_info = min over Q <= post, Q <= prior of 1/2 log det prior - 1/2 log det Q."""
    rng = np.random.default_rng(3)
    for _ in range(30):
        prior = random_cov3(rng, 1)[0]
        post = random_cov3(rng, 1)[0]
        closed = B.info_gain_scalar(tuple(prior), tuple(post))
        detp = prior[0] * prior[2] - prior[1] ** 2
        # Q* attains the closed form and is feasible.
        q = np.array(B.lossless_refinement_scalar(tuple(prior), tuple(post)))
        assert np.linalg.eigvalsh(B.unpack(prior - q)).min() >= -1e-12 * prior.max()
        assert np.linalg.eigvalsh(B.unpack(post - q)).min() >= -1e-12 * post.max()
        detq = q[0] * q[2] - q[1] ** 2
        assert 0.5 * np.log(detp / detq) == pytest.approx(closed, abs=1e-9)
        # A brute-force grid search over feasible Q agrees (grid points are feasible, so
        # they can only do worse than the optimum).
        brute = brute_force_info_gain(prior, post)
        assert brute >= closed - 1e-9
        assert brute <= closed + 1e-3


def test_edge_cost_properties_nonnegative_identity_asymmetric():
    rng = np.random.default_rng(4)
    n = 5000
    x1 = rng.uniform(0, 1, (n, 2))
    x2 = rng.uniform(0, 1, (n, 2))
    p1 = random_cov3(rng, n)
    p2 = random_cov3(rng, n)
    W = (1e-3, 0.0, 1e-3)
    alpha = 0.5
    d12 = B.edge_cost(x1, p1, x2, p2, alpha, W)
    d21 = B.edge_cost(x2, p2, x1, p1, alpha, W)
    assert np.all(d12 >= 0)
    np.testing.assert_allclose(B.edge_cost(x1, p1, x1, p1, alpha, W), 0.0, atol=0)
    assert np.mean(np.abs(d12 - d21) > 1e-6) > 0.5  # asymmetric
    # free inflation: arriving at a larger covariance costs only the distance
    big = B.propagate(p1, np.hypot(*(x2 - x1).T), W) + 1e-4 * np.array([1, 0, 1])
    np.testing.assert_allclose(B.edge_cost(x1, p1, x2, big, alpha, W), np.hypot(*(x2 - x1).T))
    scal = [B.edge_cost_scalar(a, tuple(pa), b, tuple(pb), alpha, W)
            for a, pa, b, pb in zip(x1[:200], p1[:200], x2[:200], p2[:200])]
    np.testing.assert_allclose(scal, d12[:200], rtol=1e-12)


@pytest.mark.parametrize("alpha", [0.0, 0.1, 2.0])
def test_triangle_inequality_on_random_triples(alpha):
    rng = np.random.default_rng(5)
    n = 30000
    xs = [rng.uniform(0, 1, (n, 2)) for _ in range(3)]
    ps = [random_cov3(rng, n) for _ in range(3)]
    W = (2e-3, 5e-4, 1e-3)
    d13 = B.edge_cost(xs[0], ps[0], xs[2], ps[2], alpha, W)
    d12 = B.edge_cost(xs[0], ps[0], xs[1], ps[1], alpha, W)
    d23 = B.edge_cost(xs[1], ps[1], xs[2], ps[2], alpha, W)
    slack = d12 + d23 - d13
    assert slack.min() >= -1e-9 * (1 + d13.max())


def test_lossless_refinement_properties():
    rng = np.random.default_rng(6)
    prior = random_cov3(rng, 2000)
    post = random_cov3(rng, 2000)
    q = B.lossless_refinement(prior, post)
    np.testing.assert_allclose(B.info_gain(prior, q), B.info_gain(prior, post), rtol=1e-7,
                               atol=1e-10)
    for Q, A, P in zip(q[:300], prior[:300], post[:300]):
        assert np.linalg.eigvalsh(B.unpack(A - Q)).min() >= -1e-12 * A.max()
        assert np.linalg.eigvalsh(B.unpack(P - Q)).min() >= -1e-12 * P.max()
    # choice of square root does not matter: compare with the symmetric square root formula
    for A, P, Q in zip(prior[:200], post[:200], q[:200]):
        Pm = B.unpack(P)
        w, V = np.linalg.eigh(Pm)
        R = V @ np.diag(np.sqrt(w)) @ V.T
        Ri = np.linalg.inv(R)
        M = Ri @ B.unpack(A) @ Ri
        s, U = np.linalg.eigh(0.5 * (M + M.T))
        ref = R @ U @ np.diag(np.minimum(s, 1.0)) @ U.T @ R
        np.testing.assert_allclose(B.unpack(Q), ref, rtol=1e-7, atol=1e-12 * Pm.max())


def test_ellipse_axes_and_steering_metric():
    major, minor, ang = B.ellipse_axes(np.array([4.0, 0.0, 1.0]), 1.0)
    assert (major, minor, ang) == pytest.approx((2.0, 1.0, 0.0))
    major, minor, ang = B.ellipse_axes(np.array([1.0, 0.0, 9.0]), 4.0)
    assert (major, minor, abs(ang)) == pytest.approx((6.0, 2.0, math.pi / 2))
    rng = np.random.default_rng(7)
    n = 10000
    xs = [rng.uniform(0, 1, (n, 2)) for _ in range(3)]
    ps = [random_cov3(rng, n) for _ in range(3)]
    d = lambda i, j: B.steering_distance(xs[i], ps[i], xs[j], ps[j])  # noqa: E731
    np.testing.assert_allclose(d(0, 1), d(1, 0))
    assert np.all(d(0, 2) <= d(0, 1) + d(1, 2) + 1e-15)


@pytest.mark.parametrize("bad, match", [
    ([[1.0, 0.2], [0.1, 1.0]], "not symmetric"),
    ([[1.0, 0.0], [0.0, -1.0]], "not positive definite"),
    ([[1.0, 2.0], [2.0, 1.0]], "not positive definite"),
    ([[np.nan, 0.0], [0.0, 1.0]], "NaN"),
    ([1.0, 2.0], "2x2"),
])
def test_check_covariance_errors_name_the_field(bad, match):
    with pytest.raises(ValueError, match=match) as err:
        B.check_covariance(bad, "start_cov")
    assert "start_cov" in str(err.value)
