"""Independent verification of belief paths against the chance constraint.

Shares no collision code with the planners' validity checks: it reads only the obstacle
geometry and decides each test by the convexity argument of the math doc (section 3). Along
an edge ``x(l) = x_i + l (x_j - x_i)``, ``P(l) = P_i + l d W``; for a polygon edge ``e(s)``,
``g(l, s) = (x(l) - e(s))^T P(l)^{-1} (x(l) - e(s))`` is jointly convex, so
``h(l) = min_s g(l, s)`` (closed form in ``s``) is convex in ``l`` and golden-section search
finds its minimum. A disk obstacle works the same way with the inner minimum over the disk
solved by bisection on its Lagrange multiplier; the workspace walls are concave maxima of
``x_k(l) +- sqrt(chi2 P_kk(l))``. Golden section runs to ``1e-10`` in ``l``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List

import numpy as np

from .belief import edge_cost

__all__ = ["VerificationReport", "verify_path"]

_GOLD = (np.sqrt(5.0) - 1.0) / 2.0


@dataclass
class VerificationReport:
    """Outcome of :func:`verify_path`: ``ok`` and a list of human-readable ``violations``.
    ``min_margin`` is the smallest ``min g / chi2 - 1`` over all checks (>= 0 when clear)."""

    ok: bool
    violations: List[str] = field(default_factory=list)
    min_margin: float = np.inf
    cost: float = np.nan


def _inv(P):
    a, b, c = P[..., 0], P[..., 1], P[..., 2]
    det = a * c - b * b
    return np.stack([c / det, -b / det, a / det], axis=-1)


def _quad(M, r):
    return M[..., 0] * r[..., 0] ** 2 + 2 * M[..., 1] * r[..., 0] * r[..., 1] + M[..., 2] * r[..., 1] ** 2


def _golden_min(f, shape, iters: int = 60):
    """Vectorised golden-section minimum of convex ``f(l)`` on [0, 1] for every element
    (one evaluation per iteration; the bracket shrinks to ``0.618**iters``)."""
    lo = np.zeros(shape)
    hi = np.ones(shape)
    x1 = hi - _GOLD * (hi - lo)
    x2 = lo + _GOLD * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(iters):
        left = f1 < f2  # the minimum lies in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x_new = np.where(left, hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo))
        f_new = f(x_new)
        x1, x2, f1, f2 = (np.where(left, x_new, x2), np.where(left, x1, x_new),
                          np.where(left, f_new, f2), np.where(left, f1, f_new))
    return np.minimum(np.minimum(f(np.zeros(shape)), f(np.ones(shape))), np.minimum(f1, f2))


def _polygon_edge_min(x0, dx, P0, dP, a, v):
    """min over l, s of g for path edges (E,) x polygon edges (K,) -> (E, K)."""
    x0 = x0[:, None, :]
    dx = dx[:, None, :]
    P0 = P0[:, None, :]
    dP = dP[:, None, :]
    a = a[None, :, :]
    v = v[None, :, :]

    def h(l):
        M = _inv(P0 + l[..., None] * dP)
        u = x0 + l[..., None] * dx - a
        mv = np.stack([M[..., 0] * v[..., 0] + M[..., 1] * v[..., 1],
                       M[..., 1] * v[..., 0] + M[..., 2] * v[..., 1]], -1)
        s = np.clip(np.sum(u * mv, -1) / np.sum(v * mv, -1), 0.0, 1.0)
        return _quad(M, u - s[..., None] * v)

    return _golden_min(h, np.broadcast_shapes(x0.shape[:-1], a.shape[:-1]))


def _disk_min(x0, dx, P0, dP, c, rho):
    """min over l and y in the disk of g for path edges (E,) and one disk -> (E,)."""

    def h(l):
        M = _inv(P0 + l[..., None] * dP)
        w = x0 + l[..., None] * dx - c
        # eigen-decomposition of M (2x2, closed form)
        a, b, cc = M[..., 0], M[..., 1], M[..., 2]
        half = 0.5 * (a + cc)
        r = np.sqrt((0.5 * (a - cc)) ** 2 + b * b)
        m1, m2 = half + r, half - r
        th = 0.5 * np.arctan2(2 * b, a - cc)
        co, si = np.cos(th), np.sin(th)
        w1 = co * w[..., 0] + si * w[..., 1]
        w2 = -si * w[..., 0] + co * w[..., 1]
        inside = w1 ** 2 + w2 ** 2 <= rho ** 2
        mu_lo = np.zeros_like(m1)
        mu_hi = m1 * np.sqrt(w1 ** 2 + w2 ** 2) / rho + 1.0
        for _ in range(100):
            mu = 0.5 * (mu_lo + mu_hi)
            z2 = (m1 * w1 / (m1 + mu)) ** 2 + (m2 * w2 / (m2 + mu)) ** 2
            big = z2 > rho ** 2
            mu_lo = np.where(big, mu, mu_lo)
            mu_hi = np.where(big, mu_hi, mu)
        mu = mu_hi
        g = m1 * (mu * w1 / (m1 + mu)) ** 2 + m2 * (mu * w2 / (m2 + mu)) ** 2
        return np.where(inside, 0.0, g)

    return _golden_min(h, x0.shape[:-1])


def _wall_excess(x0, dx, P0, dP, lo, hi, chi2):
    """max over l of how far the ellipse's extent leaves [lo, hi] (E,), <= 0 when inside."""
    worst = np.full(x0.shape[0], -np.inf)
    for k, pk in ((0, 0), (1, 2)):
        for sign, bound in ((1.0, hi[k]), (-1.0, -lo[k])):
            def f(l, k=k, pk=pk, sign=sign, bound=bound):
                ext = np.sqrt(chi2 * np.maximum(P0[:, pk] + l * dP[:, pk], 0.0))
                return -(sign * (x0[:, k] + l * dx[:, k]) + ext - bound)
            worst = np.maximum(worst, -_golden_min(f, x0.shape[:-1]))
    return worst


def _segment_crosses_into(x0, x1, poly):
    """Mean at an endpoint strictly inside the convex polygon (CCW vertices)."""
    out = np.zeros(x0.shape[0], dtype=bool)
    for pts in (x0, x1):
        inside = np.ones(pts.shape[0], dtype=bool)
        k = len(poly)
        for i in range(k):
            a, b = poly[i], poly[(i + 1) % k]
            cross = (b[0] - a[0]) * (pts[:, 1] - a[1]) - (b[1] - a[1]) * (pts[:, 0] - a[0])
            inside &= cross > 0
        out |= inside
    return out


def verify_path(problem, means, covs, rtol: float = 1e-9) -> VerificationReport:
    """Check every belief and every edge of a path against ``problem``'s chance constraint.

    Checks: the path starts at the start belief, ends in the target, every covariance is
    SPD and finite, every waypoint ellipse and every swept, growing edge ellipse
    ``P(l) = P_i + l d W`` (in the path's direction) misses all obstacles and stays in the
    workspace, at the problem's chi^2 level.

    Parameters
    ----------
    means : (n, 2) array; covs : (n, 3) packed covariances.
    """
    means = np.asarray(means, dtype=float)
    covs = np.asarray(covs, dtype=float)
    report = VerificationReport(ok=True)
    bad = report.violations
    if means.ndim != 2 or means.shape[1] != 2 or covs.shape != (len(means), 3) or len(means) < 1:
        return VerificationReport(False, [f"malformed path: means {means.shape}, covs {covs.shape}"])
    if not (np.all(np.isfinite(means)) and np.all(np.isfinite(covs))):
        return VerificationReport(False, ["path contains NaN or infinity"])
    spd = (covs[:, 0] > 0) & (covs[:, 0] * covs[:, 2] - covs[:, 1] ** 2 > 0)
    for i in np.flatnonzero(~spd):
        bad.append(f"belief {i}: covariance {covs[i].tolist()} is not positive definite")
    if bad:
        return VerificationReport(False, bad)
    chi2 = problem.chi2
    W3 = np.array([problem.W[0, 0], problem.W[0, 1], problem.W[1, 1]])
    start_cov = np.array([problem.start_cov[0, 0], problem.start_cov[0, 1], problem.start_cov[1, 1]])
    if not (np.allclose(means[0], problem.start_mean, atol=1e-9)
            and np.allclose(covs[0], start_cov, rtol=1e-6, atol=1e-15)):
        bad.append(f"path starts at {means[0].tolist()} / {covs[0].tolist()}, not at the start belief")
    if not problem.target.contains_belief(means[-1], covs[-1], chi2):
        bad.append("last belief's confidence ellipse is not inside the target box")

    # Segments to test: waypoints (zero-length, P fixed) and edges (growing P).
    seg = np.hypot(*(means[1:] - means[:-1]).T) if len(means) > 1 else np.zeros(0)
    x0 = np.concatenate([means, means[:-1]])
    dx = np.concatenate([np.zeros_like(means), means[1:] - means[:-1]])
    P0 = np.concatenate([covs, covs[:-1]])
    dP = np.concatenate([np.zeros_like(covs), seg[:, None] * W3[None, :]])
    names = [f"belief {i}" for i in range(len(means))] + \
            [f"edge {i} (belief {i} -> {i + 1})" for i in range(len(means) - 1)]
    margins = []
    world = problem.world
    for k, obs in enumerate(world.obstacles):
        if hasattr(obs, "vertices"):
            poly = np.asarray(obs.vertices, dtype=float)
            a = poly
            v = np.roll(poly, -1, axis=0) - poly
            g = _polygon_edge_min(x0, dx, P0, dP, a, v).min(axis=1)
            g = np.where(_segment_crosses_into(x0, x0 + dx, poly), 0.0, g)
        else:
            g = _disk_min(x0, dx, P0, dP, np.asarray(obs.center, dtype=float), float(obs.radius))
        margin = g / chi2 - 1.0
        margins.append(margin)
        for i in np.flatnonzero(margin < -rtol):
            bad.append(f"{names[i]} collides with obstacle {k} (min Mahalanobis^2 {g[i]:.6g} < chi2 {chi2:.6g})")
    excess = _wall_excess(x0, dx, P0, dP, np.asarray(world.lo, float), np.asarray(world.hi, float), chi2)
    for i in np.flatnonzero(excess > rtol):
        bad.append(f"{names[i]} leaves the workspace by {excess[i]:.3g}")
    report.min_margin = float(np.min(margins)) if margins else np.inf
    report.ok = not bad
    report.cost = float(np.sum(edge_cost(means[:-1], covs[:-1], means[1:], covs[1:],
                                          problem.alpha, W3)))
    return report
