"""Closed-form collision kernels of :mod:`ompl_belief.world` (private): whitened ellipse vs
convex polygon / disk / capsule tests, point-to-ellipse distance, in plain floats (one belief or
edge at a time, the OMPL callback path) and vectorised over batches (numpy).

Conventions are those of :mod:`ompl_belief.world`: packed covariances ``(a, b, c) = (P11, P12,
P22)``, the open chi^2 ellipse, whitening ``T = L^{-1} / sqrt(chi2)`` mapping it onto the open
unit disk, polygons counter-clockwise.
"""

from __future__ import annotations

import math

import numpy as np

_NEWTON_MAX_ROUNDS = 8
_NEWTON_STEPS_PER_ROUND = 6


# --------------------------------------------------------------------------------------------
# Scalar kernels (plain floats)
# --------------------------------------------------------------------------------------------


def whitening(a: float, b: float, c: float, chi2: float):
    """``T = L^{-1} / sqrt(chi2)`` (lower triangular, entries t00, t10, t11) or None if not SPD."""
    if not (a > 0.0):
        return None
    det = a * c - b * b
    if not (det > 0.0):
        return None
    l00 = math.sqrt(a)
    l11 = math.sqrt(det / a)
    s = 1.0 / math.sqrt(chi2)
    t00 = s / l00
    t11 = s / l11
    t10 = -(b / a) * t11
    return t00, t10, t11


def poly_hits_disk(ws) -> bool:
    """Whitened polygon (list of (x, y), CCW) meets the open unit disk at the origin."""
    k = len(ws)
    inside = True
    for i in range(k):
        wx, wy = ws[i]
        nx, ny = ws[i + 1 - k]
        if wx * ny - wy * nx <= 0.0:
            inside = False
        ex = nx - wx
        ey = ny - wy
        ee = ex * ex + ey * ey
        u = -(wx * ex + wy * ey) / ee
        if u < 0.0:
            u = 0.0
        elif u > 1.0:
            u = 1.0
        px = wx + u * ex
        py = wy + u * ey
        if px * px + py * py < 1.0:
            return True
    return inside


def poly_hits_capsule(ws, sx: float, sy: float) -> bool:
    """Whitened polygon (CCW) meets the open radius-1 capsule around segment [0, s]."""
    k = len(ws)
    ss = sx * sx + sy * sy
    inside = True
    for i in range(k):
        wx, wy = ws[i]
        nx, ny = ws[i + 1 - k]
        cr = wx * ny - wy * nx  # cross(w_i, w_{i+1}); > 0 for all i <=> origin inside
        if cr <= 0.0:
            inside = False
        # vertex w_i to the path segment
        if ss > 0.0:
            t = (wx * sx + wy * sy) / ss
            if t < 0.0:
                t = 0.0
            elif t > 1.0:
                t = 1.0
            dx = wx - t * sx
            dy = wy - t * sy
        else:
            dx = wx
            dy = wy
        if dx * dx + dy * dy < 1.0:
            return True
        ex = nx - wx
        ey = ny - wy
        ee = ex * ex + ey * ey
        # path start (origin) to edge
        u = -(wx * ex + wy * ey) / ee
        u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
        px = wx + u * ex
        py = wy + u * ey
        if px * px + py * py < 1.0:
            return True
        # path end s to edge
        u = ((sx - wx) * ex + (sy - wy) * ey) / ee
        u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
        px = wx + u * ex - sx
        py = wy + u * ey - sy
        if px * px + py * py < 1.0:
            return True
        # proper crossing of path and edge
        c0 = sx * wy - sy * wx
        c1 = sx * ny - sy * nx
        if c0 * c1 <= 0.0:
            f = ex * wy - ey * wx  # cross(e, w_i)
            g = ex * sy - ey * sx  # cross(e, s)
            if (-f) * (g - f) <= 0.0:
                return True
    return inside


def ellipse_frame(zx: float, zy: float, a: float, b: float, c: float, chi2: float):
    """The offset ``z`` in the chi2 ellipse's principal frame, scaled by its major semi-axis
    ``A``: returns ``(u, v, A, B2)`` with ``u, v >= 0`` (by symmetry) and ``B2`` the squared
    minor/major axis ratio, so the ellipse is ``u^2 + v^2 / B2 < 1``."""
    half_tr = 0.5 * (a + c)
    hd = 0.5 * (a - c)
    rr = math.sqrt(hd * hd + b * b)
    l1 = half_tr + rr
    l2 = (a * c - b * b) / l1
    A = math.sqrt(chi2 * l1)
    # major-axis direction (unit eigenvector of l1)
    if hd >= 0.0:
        vx, vy = l1 - c, b
    else:
        vx, vy = b, l1 - a
    nv = math.hypot(vx, vy)
    if nv == 0.0:
        vx, vy = 1.0, 0.0
    else:
        vx /= nv
        vy /= nv
    return abs(vx * zx + vy * zy) / A, abs(-vy * zx + vx * zy) / A, A, l2 / l1


def disk_hits_ellipse_scalar(zx: float, zy: float, r: float, a: float, b: float, c: float, chi2: float) -> bool:
    """Closed disk (centre x + z, radius r) meets the open chi2 ellipse of P=(a,b,c) at x."""
    u, v, A, B2 = ellipse_frame(zx, zy, a, b, c, chi2)
    return disk_hits_unit_ellipse(u, v, r / A, math.sqrt(B2))


def disk_hits_unit_ellipse(u: float, v: float, rho: float, B: float) -> bool:
    """Disk centre (u, v) >= 0, radius rho vs open ellipse with semi-axes (1, B), B <= 1."""
    B2 = B * B
    if u * u + v * v / B2 < 1.0:
        return True
    # cheap bounds: distance to the ellipse is between dist to the major circle and minor disk
    duter = math.hypot(u, v) - 1.0
    if duter >= rho:
        return False
    t = max(0.0, u - 1.0, B * v - B2)
    u2 = u * u
    v2 = v * v
    r2 = rho * rho
    for _ in range(_NEWTON_MAX_ROUNDS * _NEWTON_STEPS_PER_ROUND):
        p = 1.0 + t
        q = B2 + t
        h = u2 / (p * p) + B2 * v2 / (q * q)
        # dual lower bound on the squared distance
        low = t * (u2 / p + v2 / q - 1.0)
        if low >= r2 * (1.0 + 1e-12):
            return False
        # feasible (boundary) point -> upper bound
        s = 1.0 / math.sqrt(h) if h > 1.0 else 1.0
        yx = u / p * s
        yy = B2 * v / q * s
        up = (u - yx) ** 2 + (v - yy) ** 2
        if up < r2:
            return True
        dh = -2.0 * (u2 / (p * p * p) + B2 * v2 / (q * q * q))
        tn = t - (h - 1.0) / dh
        if not (tn > t):
            break
        t = tn
    return True  # undecided within rounding of tangency: conservative


def next_index(k: int) -> np.ndarray:
    return np.roll(np.arange(k), -1)


def poly_dist_origin(ws) -> float:
    """Euclidean distance from the origin to a CCW polygon (0 if inside)."""
    k = len(ws)
    inside = True
    best = math.inf
    for i in range(k):
        wx, wy = ws[i]
        nx, ny = ws[i + 1 - k]
        if wx * ny - wy * nx <= 0.0:
            inside = False
        ex = nx - wx
        ey = ny - wy
        u = -(wx * ex + wy * ey) / (ex * ex + ey * ey)
        u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
        px = wx + u * ex
        py = wy + u * ey
        dd = px * px + py * py
        if dd < best:
            best = dd
    return 0.0 if inside else math.sqrt(best)


def point_ellipse_distance(zx, zy, a, b, c, chi2) -> float:
    """Euclidean distance from the point x + z to the closed chi2 ellipse (0 inside)."""
    u, v, A, B2 = ellipse_frame(zx, zy, a, b, c, chi2)
    if u * u + v * v / B2 <= 1.0:
        return 0.0
    t = max(0.0, u - 1.0, math.sqrt(B2) * v - B2)
    for _ in range(100):
        p = 1.0 + t
        q = B2 + t
        h = u * u / (p * p) + B2 * v * v / (q * q)
        dh = -2.0 * (u * u / (p * p * p) + B2 * v * v / (q * q * q))
        tn = t - (h - 1.0) / dh
        if not (tn > t) or tn - t <= 1e-15 * (1.0 + t):
            break
        t = tn
    p = 1.0 + t
    q = B2 + t
    h = u * u / (p * p) + B2 * v * v / (q * q)
    s = 1.0 / math.sqrt(h) if h > 1.0 else 1.0
    return A * math.hypot(u - u / p * s, v - B2 * v / q * s)


# --------------------------------------------------------------------------------------------
# Vectorised kernels
# --------------------------------------------------------------------------------------------


def np_poly_hits_disk(w0: np.ndarray, w1: np.ndarray, nxt: np.ndarray) -> np.ndarray:
    """Whitened CCW polygons, vertex-major ``(k, m)`` -> ``(m,)`` bool: meets the open unit
    disk at the origin. ``nxt`` (k,) is the index of the next vertex (``[1, ..., k-1, 0]``)."""
    n0 = w0[nxt]
    n1 = w1[nxt]
    inside = ((w0 * n1 - w1 * n0) > 0.0).all(axis=0)
    e0 = n0 - w0
    e1 = n1 - w1
    u = np.minimum(np.maximum(-(w0 * e0 + w1 * e1) / (e0 * e0 + e1 * e1), 0.0), 1.0)
    p0 = w0 + u * e0
    p1 = w1 + u * e1
    near = ((p0 * p0 + p1 * p1) < 1.0).any(axis=0)
    return inside | near


def np_poly_hits_capsule(w0, w1, s0, s1, nxt) -> np.ndarray:
    """Whitened CCW polygons ``(k, m)`` vs open radius-1 capsules around ``[0, s]``
    (``s0, s1``: ``(m,)``) -> ``(m,)`` bool (exact up to rounding).

    Hit iff the path start is inside the polygon, the path properly crosses an edge, or a
    vertex-to-path / path-endpoint-to-edge distance is < 1.
    """
    n0 = w0[nxt]
    n1 = w1[nxt]
    f = w1 * n0 - w0 * n1  # cross(e_i, w_i) = -cross(w_i, w_{i+1}); all < 0 <=> start inside
    c0 = s0 * w1 - s1 * w0  # cross(s, w_i)
    c1 = c0[nxt]
    fg = f - c0 + c1  # f - cross(e_i, s): offset of the path end across edge i
    near = (c0 * c1 <= 0.0) & (f * fg <= 0.0)  # proper crossing of path and edge
    e0 = n0 - w0
    e1 = n1 - w1
    ee = e0 * e0 + e1 * e1
    # vertices to the path segment
    ss = s0 * s0 + s1 * s1 + 1e-300
    t = np.minimum(np.maximum((w0 * s0 + w1 * s1) / ss, 0.0), 1.0)
    q0 = w0 - t * s0
    q1 = w1 - t * s1
    dmin = q0 * q0 + q1 * q1
    # path start (origin) to the edges
    u = np.minimum(np.maximum((w0 * e0 + w1 * e1) / -ee, 0.0), 1.0)
    q0 = w0 + u * e0
    q1 = w1 + u * e1
    np.minimum(dmin, q0 * q0 + q1 * q1, out=dmin)
    # path end s to the edges
    r0 = w0 - s0
    r1 = w1 - s1
    u = np.minimum(np.maximum((r0 * e0 + r1 * e1) / -ee, 0.0), 1.0)
    q0 = r0 + u * e0
    q1 = r1 + u * e1
    np.minimum(dmin, q0 * q0 + q1 * q1, out=dmin)
    near |= dmin < 1.0
    return (f < 0.0).all(axis=0) | near.any(axis=0)


def np_disks_hit_ellipses(Z, R, a, b, c, chi2) -> np.ndarray:
    """Closed disks (centre x + Z (m, 2), radius R (m,)) vs open chi2 ellipses P = (a, b, c)."""
    half_tr = 0.5 * (a + c)
    hd = 0.5 * (a - c)
    rr = np.sqrt(hd * hd + b * b)
    l1 = half_tr + rr
    l2 = (a * c - b * b) / l1
    A = np.sqrt(chi2 * l1)
    vx = np.where(hd >= 0.0, l1 - c, b)
    vy = np.where(hd >= 0.0, b, l1 - a)
    nv = np.hypot(vx, vy)
    zero = nv == 0.0
    nv = np.where(zero, 1.0, nv)
    vx = np.where(zero, 1.0, vx / nv)
    vy = np.where(zero, 0.0, vy / nv)
    u = np.abs(vx * Z[:, 0] + vy * Z[:, 1]) / A
    v = np.abs(-vy * Z[:, 0] + vx * Z[:, 1]) / A
    rho = R / A
    B2 = l2 / l1
    hit = (u * u + v * v / B2) < 1.0
    far = (np.hypot(u, v) - 1.0) >= rho
    und = ~hit & ~far
    if not und.any():
        return hit
    idx = np.nonzero(und)[0]
    u, v, rho, B2 = u[idx], v[idx], rho[idx], B2[idx]
    u2, v2, r2 = u * u, v * v, rho * rho
    t = np.maximum(np.maximum(0.0, u - 1.0), np.sqrt(B2) * v - B2)
    decided = np.zeros(idx.size, dtype=bool)
    res = np.ones(idx.size, dtype=bool)  # undecided -> conservative hit
    for _ in range(_NEWTON_MAX_ROUNDS):
        for _ in range(_NEWTON_STEPS_PER_ROUND):
            p = 1.0 + t
            q = B2 + t
            h = u2 / (p * p) + B2 * v2 / (q * q)
            dh = -2.0 * (u2 / (p * p * p) + B2 * v2 / (q * q * q))
            tn = t - (h - 1.0) / dh
            t = np.where(tn > t, tn, t)
        p = 1.0 + t
        q = B2 + t
        h = u2 / (p * p) + B2 * v2 / (q * q)
        low = t * (u2 / p + v2 / q - 1.0)
        s = np.where(h > 1.0, 1.0 / np.sqrt(np.maximum(h, 1.0)), 1.0)
        up = (u - u / p * s) ** 2 + (v - B2 * v / q * s) ** 2
        new_valid = ~decided & (low >= r2 * (1.0 + 1e-12))
        new_hit = ~decided & (up < r2)
        res[new_valid] = False
        decided |= new_valid | new_hit
        if decided.all():
            break
    hit[idx] = res
    return hit
