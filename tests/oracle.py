"""Independent dense collision oracle for belief ellipses (test helper only).

Written separately from ``ompl_belief.world``'s narrow phase: it reads only the obstacle
definitions (``world.obstacles``, ``world.lo``, ``world.hi``) and works with the inverse
covariance directly (no whitening):

* polygon: the ellipse ``{y : (y - x)^T P^{-1} (y - x) < chi2}`` meets a convex polygon iff
  the centre is inside (even-odd ray casting) or the quadratic ``q(y)`` restricted to some
  boundary edge has its (closed-form, clamped) minimum below ``chi2``;
* circle: the centre is in the disk, or the minimum of ``q`` over the boundary circle is below
  ``chi2`` (dense angle grid, then golden-section refinement of the two best local minima);
* workspace side ``x = c``: ``min`` of ``q`` over the line is ``(x_k - c)^2 / P_kk`` (Schur
  complement), so the ellipse crosses it iff that is ``< chi2`` or the centre is outside.

The edge oracle evaluates the ellipse ``P(lam) = P0 + lam d W`` at ``x(lam)`` for ``lam`` on
a uniform grid (step 1e-4 in the slow tier), culling (edge, obstacle) and (lam, obstacle) pairs
that are provably apart via bounding circles (ellipse radius <= sqrt(chi2 trace P)).
"""

from __future__ import annotations

import math

import numpy as np

from ompl_belief.obstacles import Circle, ConvexPolygon

_THETA_GRID = 256
_GOLDEN_ITERS = 45


def _inv(P3):
    a, b, c = P3[:, 0], P3[:, 1], P3[:, 2]
    det = a * c - b * b
    return c / det, -b / det, a / det


def _eig(P3):
    a, b, c = P3[:, 0], P3[:, 1], P3[:, 2]
    m = 0.5 * (a + c)
    r = np.hypot(0.5 * (a - c), b)
    return m + r, (a * c - b * b) / (m + r)


def _q(i00, i01, i11, dx, dy):
    return i00 * dx * dx + 2.0 * i01 * dx * dy + i11 * dy * dy


def _point_in_polygon(px, py, V):
    """Even-odd ray casting (closed polygon approximately; boundary points are measure zero)."""
    inside = np.zeros(px.shape, dtype=bool)
    k = len(V)
    for i in range(k):
        x1, y1 = V[i]
        x2, y2 = V[(i + 1) % k]
        cond = (y1 > py) != (y2 > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xcross = x1 + (py - y1) * (x2 - x1) / (y2 - y1)
        inside ^= cond & (px < xcross)
    return inside


def _polygon_hits(X, P3, chi2, V):
    i00, i01, i11 = _inv(P3)
    hit = _point_in_polygon(X[:, 0], X[:, 1], V)
    k = len(V)
    for i in range(k):
        ax, ay = V[i]
        bx, by = V[(i + 1) % k]
        ex, ey = bx - ax, by - ay
        rx, ry = ax - X[:, 0], ay - X[:, 1]
        # q(s) = (r + s e)^T Pi (r + s e): minimiser s* = -(r^T Pi e) / (e^T Pi e)
        rPe = i00 * rx * ex + i01 * (rx * ey + ry * ex) + i11 * ry * ey
        ePe = i00 * ex * ex + 2.0 * i01 * ex * ey + i11 * ey * ey
        s = np.clip(-rPe / ePe, 0.0, 1.0)
        qmin = _q(i00, i01, i11, rx + s * ex, ry + s * ey)
        hit |= qmin < chi2
    return hit


def _circle_hits(X, P3, chi2, center, radius):
    cx, cy = center
    lmax, lmin = _eig(P3)
    dc = np.hypot(X[:, 0] - cx, X[:, 1] - cy)
    # sure hit: the disk of radius sqrt(chi2 lmin) about x lies inside the ellipse
    hit = dc - radius < np.sqrt(chi2 * lmin)
    # sure miss: the ellipse lies inside the disk of radius sqrt(chi2 lmax) about x
    far = dc - radius > np.sqrt(chi2 * lmax) * (1.0 + 1e-9)
    todo = np.nonzero(~hit & ~far)[0]
    if todo.size == 0:
        return hit
    i00, i01, i11 = _inv(P3[todo])
    x0 = X[todo, 0][:, None]
    y0 = X[todo, 1][:, None]
    i00, i01, i11 = i00[:, None], i01[:, None], i11[:, None]

    def qf(th):
        dx = cx + radius * np.cos(th) - x0
        dy = cy + radius * np.sin(th) - y0
        return _q(i00, i01, i11, dx, dy)

    h = 2.0 * math.pi / _THETA_GRID
    grid = np.arange(_THETA_GRID) * h
    qg = qf(grid[None, :])
    best = qg.min(axis=1)
    locmin = (qg <= np.roll(qg, 1, axis=1)) & (qg <= np.roll(qg, -1, axis=1))
    score = np.where(locmin, qg, np.inf)
    order = np.argsort(score, axis=1)[:, :2]
    gr = (math.sqrt(5.0) - 1.0) / 2.0
    for col in range(2):
        j = order[:, col]
        valid = np.isfinite(score[np.arange(len(j)), j])
        lo = (j - 1) * h
        hi = (j + 1) * h
        lo = lo[:, None]
        hi = hi[:, None]
        m1 = hi - gr * (hi - lo)
        m2 = lo + gr * (hi - lo)
        f1 = qf(m1)
        f2 = qf(m2)
        for _ in range(_GOLDEN_ITERS):
            left = f1 < f2
            hi = np.where(left, m2, hi)
            lo = np.where(left, lo, m1)
            m1 = hi - gr * (hi - lo)
            m2 = lo + gr * (hi - lo)
            f1 = qf(m1)
            f2 = qf(m2)
        val = np.minimum(f1, f2)[:, 0]
        best = np.where(valid, np.minimum(best, val), best)
    hit[todo] = best < chi2
    return hit


def ellipses_collide(world, X, P3, chi2):
    """Oracle for a batch of belief ellipses: (m,) bool, True = collides (or leaves the box)."""
    X = np.asarray(X, dtype=float).reshape(-1, 2)
    P3 = np.asarray(P3, dtype=float).reshape(-1, 3)
    lo, hi = world.lo, world.hi
    hit = np.zeros(len(X), dtype=bool)
    for k, Pkk in ((0, P3[:, 0]), (1, P3[:, 2])):
        hit |= (X[:, k] < lo[k]) | (X[:, k] > hi[k])
        hit |= (X[:, k] - lo[k]) ** 2 / Pkk < chi2
        hit |= (hi[k] - X[:, k]) ** 2 / Pkk < chi2
    rad = np.sqrt(chi2 * _eig(P3)[0]) * (1.0 + 1e-9)
    for o in world.obstacles:
        if isinstance(o, ConvexPolygon):
            V = [tuple(map(float, v)) for v in o.vertices]
            cen = o.vertices.mean(axis=0)
            R = float(np.max(np.hypot(*(o.vertices - cen).T)))
        else:
            assert isinstance(o, Circle)
            cen = o.center
            R = o.radius
        near = np.nonzero(~hit & (np.hypot(X[:, 0] - cen[0], X[:, 1] - cen[1]) <= R + rad + 1e-12))[0]
        if near.size == 0:
            continue
        if isinstance(o, ConvexPolygon):
            h = _polygon_hits(X[near], P3[near], chi2, V)
        else:
            h = _circle_hits(X[near], P3[near], chi2, (float(cen[0]), float(cen[1])), o.radius)
        hit[near] |= h
    return hit


def state_valid(world, x, p3, chi2) -> bool:
    """Oracle validity of one belief."""
    return not bool(ellipses_collide(world, np.asarray(x)[None], np.asarray(p3)[None], chi2)[0])


def edges_collide(world, X0, P0, X1, W3, chi2, step=1e-4, chunk=200000):
    """Dense oracle for swept edges: (n,) bool, True where some grid ``lam`` collides.

    ``lam`` runs over ``0, step, 2 step, ..., 1`` (1 always included).
    """
    X0 = np.asarray(X0, dtype=float).reshape(-1, 2)
    X1 = np.asarray(X1, dtype=float).reshape(-1, 2)
    P0 = np.asarray(P0, dtype=float).reshape(-1, 3)
    W = np.asarray(W3, dtype=float)
    n = len(X0)
    N = int(round(1.0 / step))
    lam = np.linspace(0.0, 1.0, N + 1)
    d = np.hypot(*(X1 - X0).T)
    Ph = P0 + d[:, None] * W
    Rmax = np.sqrt(chi2 * (Ph[:, 0] + Ph[:, 2]))
    # edges whose swept disk stays away from every obstacle and the boundary need only the
    # boundary check along the grid; cheap edge-level cull first
    hit = np.zeros(n, dtype=bool)
    lo, hi = world.lo, world.hi
    relevant = np.zeros(n, dtype=bool)
    for o in world.obstacles:
        if isinstance(o, ConvexPolygon):
            cen = o.vertices.mean(axis=0)
            R = float(np.max(np.hypot(*(o.vertices - cen).T)))
        else:
            cen, R = o.center, o.radius
        e = X1 - X0
        ee = np.maximum((e * e).sum(1), 1e-300)
        t = np.clip(((cen - X0) * e).sum(1) / ee, 0.0, 1.0)
        dist = np.hypot(*(X0 + t[:, None] * e - cen).T)
        relevant |= dist <= R + Rmax + 1e-12
    near_wall = (
        (np.minimum(X0, X1) - Rmax[:, None] <= lo).any(1) | (np.maximum(X0, X1) + Rmax[:, None] >= hi).any(1)
    )
    relevant |= near_wall
    idx = np.nonzero(relevant)[0]
    per = max(1, chunk // (N + 1))
    for s in range(0, idx.size, per):
        e_idx = idx[s : s + per]
        Xl = X0[e_idx, None, :] + lam[None, :, None] * (X1 - X0)[e_idx, None, :]
        Pl = P0[e_idx, None, :] + (lam[None, :] * d[e_idx, None])[..., None] * W
        h = ellipses_collide(world, Xl.reshape(-1, 2), Pl.reshape(-1, 3), chi2).reshape(len(e_idx), N + 1)
        hit[e_idx] = h.any(axis=1)
    return hit


def random_cov(rng, n, lo=1e-6, hi=1e-2):
    """(n, 3) packed covariances with eigenvalues log-uniform in [lo, hi], random rotation."""
    l1 = np.exp(rng.uniform(math.log(lo), math.log(hi), n))
    l2 = np.exp(rng.uniform(math.log(lo), math.log(hi), n))
    th = rng.uniform(0.0, math.pi, n)
    c, s = np.cos(th), np.sin(th)
    return np.stack([l1 * c * c + l2 * s * s, (l1 - l2) * c * s, l1 * s * s + l2 * c * c], axis=1)


def random_triangle(rng, size=(0.05, 0.3)):
    """A random non-degenerate triangle in [0, 1]^2."""
    while True:
        cen = rng.uniform(0.1, 0.9, 2)
        r = rng.uniform(*size)
        ang = np.sort(rng.uniform(0, 2 * math.pi, 3))
        V = cen + r * np.stack([np.cos(ang), np.sin(ang)], 1)
        V = np.clip(V, 0.0, 1.0)
        e1, e2 = V[1] - V[0], V[2] - V[0]
        area = 0.5 * abs(e1[0] * e2[1] - e1[1] * e2[0])
        if area > 1e-3:
            return V


def random_scene(rng, n_triangles=5, n_circles=2):
    from ompl_belief.world import World

    obs = [ConvexPolygon(random_triangle(rng)) for _ in range(n_triangles)]
    for _ in range(n_circles):
        obs.append(Circle(rng.uniform(0.15, 0.85, 2), rng.uniform(0.03, 0.12)))
    return World(obs)
