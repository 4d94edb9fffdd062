"""Workspace and collision checks for Gaussian belief ellipses (obstacle shapes are in
:mod:`ompl_belief.obstacles`, the closed-form kernels in :mod:`ompl_belief._kernels`).

Conventions
-----------
* A belief is ``b = (x, P)`` with ``x`` in R^2 (workspace units) and ``P`` a 2x2 SPD covariance
  (units squared). Batches of covariances are *packed* ``(..., 3)`` arrays ``(P11, P12, P22)``;
  the scalar paths take plain float triples.
* The belief's confidence ellipse is the **open** set ``E = {y : (y - x)^T P^{-1} (y - x) < chi2}``.
  A belief is valid when ``E`` does not meet any (closed) obstacle and lies inside the closed
  workspace box ``[lo, hi]`` (the workspace boundary counts as an obstacle). Tangency is valid.
* Along an edge ``x0 -> x1`` of length ``d`` the covariance grows as
  ``P(lam) = P0 + lam * d * W`` for ``lam`` in ``[0, 1]`` (``W`` positive semi-definite).

Two independent collision back ends are provided:

* **FCL** (:meth:`World.ellipse_valid_fcl`, :meth:`World.candidate_obstacles`): obstacles are
  extruded prisms (``fcl.Convex``) and cylinders (``fcl.Cylinder``) in a dynamic AABB tree; a
  belief ellipse is an ``fcl.Ellipsoid``. All obstacles are infinite-ish prisms in z (half
  height ``H`` much larger than any ellipse), and every z-slice of the ellipsoid is contained in
  its z = 0 slice, so the 3-D answer equals the 2-D answer.
* **numpy** (:meth:`World.ellipses_valid`, :meth:`World.ellipse_valid`,
  :meth:`World.motions_valid`, ...): whitening with ``T = L^{-1} / sqrt(chi2)`` (``P = L L^T``
  the Cholesky factor, ``T^T T = P^{-1} / chi2``) maps the ellipse onto the open unit disk and a
  convex polygon onto a convex polygon (``det T > 0`` keeps its orientation). The ellipse meets
  the polygon iff the whitened centre is inside it or an edge is at whitened distance < 1.
  Circles are handled exactly (Euclidean distance from the circle centre to the ellipse by a
  monotone Newton iteration with rigorous dual / primal bounds).

Swept edges (:meth:`World.motions_valid`): on a piece ``[la, lb]`` of the edge,
``P(la) <= P(lam) <= P(lb)`` (W is PSD). The union of the ``P(lb)``-ellipses along the piece
(in ``P(lb)``-whitened coordinates a capsule of radius 1 around the whitened segment) contains
every true ellipse on the piece, so if it is clear the piece is clear; the union of the
``P(la)``-ellipses is contained in the true swept set, so if it hits, the edge collides.
Undecided pieces are split (4 ways, up to 6 times; finest piece 1/4096 of the edge); still
undecided -> rejected. Circles in swept tests are replaced by the circumscribed regular
32-gon for the "clear" test and the inscribed one for the "hits" test; an edge that grazes a
circle within that band (``r (1/cos(pi/32) - 1) = 0.48 % r`` outside, ``r (1 - cos(pi/32)) =
0.48 % r`` inside) is rejected. Nothing here ever accepts an edge whose true swept ellipse
meets an obstacle (up to floating-point rounding at exact tangency).
"""

from __future__ import annotations

import math
from typing import Dict, List, Optional, Sequence

import numpy as np

import fcl

from ._kernels import (disk_hits_ellipse_scalar, next_index, np_disks_hit_ellipses,
                       np_poly_hits_capsule, np_poly_hits_disk, point_ellipse_distance,
                       poly_dist_origin, poly_hits_capsule, poly_hits_disk, whitening)
from .belief import check_vector2
from .obstacles import Circle, ConvexPolygon, Obstacle, box

__all__ = ["World"]

_CIRCLE_MOTION_SIDES = 32
_SCALAR_BATCH_MAX = 8  # batches up to this size run edge by edge in plain floats
_SCALAR_REFINE_MAX = 6
_NEWTON_STEPS_PER_ROUND = 6


# --------------------------------------------------------------------------------------------
# World
# --------------------------------------------------------------------------------------------


class World:
    """A box workspace ``[lo, hi]`` with convex-polygon and circle obstacles.

    Parameters
    ----------
    obstacles : sequence of :class:`ConvexPolygon` or :class:`Circle`
    lo, hi : (2,) workspace corners, ``hi > lo``. The boundary counts as an obstacle: a belief
        ellipse must lie inside the box.

    Attributes
    ----------
    obstacles : list
    lo, hi : (2,) float arrays
    """

    def __init__(self, obstacles: Sequence[Obstacle] = (), lo=(0.0, 0.0), hi=(1.0, 1.0)):
        self.lo = check_vector2(lo, "World lo")
        self.hi = check_vector2(hi, "World hi")
        if not np.all(self.hi > self.lo):
            raise ValueError(
                f"World bounds need hi > lo in both coordinates, got lo={self.lo.tolist()}, "
                f"hi={self.hi.tolist()}"
            )
        self.lo.setflags(write=False)
        self.hi.setflags(write=False)
        obs = list(obstacles)
        for i, o in enumerate(obs):
            if not isinstance(o, (ConvexPolygon, Circle)):
                raise ValueError(
                    f"obstacle {i} must be a ConvexPolygon or Circle, got {type(o).__name__}"
                )
        self.obstacles: List[Obstacle] = obs
        self._lo0, self._lo1 = float(self.lo[0]), float(self.lo[1])
        self._hi0, self._hi1 = float(self.hi[0]), float(self.hi[1])
        self._build_numpy()
        self._build_fcl()

    # ---------------------------------------------------------------- construction helpers
    def _build_numpy(self) -> None:
        K = len(self.obstacles)
        self._aabb_lo = np.zeros((K, 2))
        self._aabb_hi = np.zeros((K, 2))
        self._maabb_lo = np.zeros((K, 2))  # AABBs of the motion geometry (circumscribed gons)
        self._maabb_hi = np.zeros((K, 2))
        # scalar data (plain floats)
        self._s_aabb = []  # (lo0, lo1, hi0, hi1)
        self._s_poly = []  # vertices; circles -> circumscribed regular polygon (superset)
        self._s_poly_in = []  # vertices; circles -> inscribed regular polygon (subset)
        self._s_circle = []  # (cx, cy, r) or None
        state_groups: Dict[int, list] = {}
        motion_groups: Dict[int, list] = {}
        circ_idx, circ_c, circ_r = [], [], []
        m = _CIRCLE_MOTION_SIDES
        ang = 2.0 * np.pi * (np.arange(m) + 0.5) / m
        ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        for i, o in enumerate(self.obstacles):
            lo, hi = o.aabb
            self._aabb_lo[i] = lo
            self._aabb_hi[i] = hi
            self._s_aabb.append((float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])))
            if isinstance(o, ConvexPolygon):
                V = Vin = o.vertices
                self._s_circle.append(None)
                state_groups.setdefault(len(V), []).append((i, V))
            else:
                V = o.center + (o.radius / math.cos(math.pi / m)) * ring
                Vin = o.center + o.radius * ring
                self._s_circle.append((float(o.center[0]), float(o.center[1]), o.radius))
                circ_idx.append(i)
                circ_c.append(o.center)
                circ_r.append(o.radius)
            self._s_poly.append([(float(p[0]), float(p[1])) for p in V])
            self._s_poly_in.append([(float(p[0]), float(p[1])) for p in Vin])
            motion_groups.setdefault(len(V), []).append((i, V, Vin))
            self._maabb_lo[i] = V.min(axis=0)
            self._maabb_hi[i] = V.max(axis=0)
        # vertex-major (k, G) coordinate tables per vertex count
        self._state_groups = []
        for k, grp in state_groups.items():
            V = np.stack([g[1] for g in grp])
            self._state_groups.append(
                (np.array([g[0] for g in grp]), V[:, :, 0].T.copy(), V[:, :, 1].T.copy(), next_index(k))
            )
        self._motion_groups = []
        for k, grp in motion_groups.items():
            V = np.stack([g[1] for g in grp])
            Vi = np.stack([g[2] for g in grp])
            Vo0, Vo1 = V[:, :, 0].T.copy(), V[:, :, 1].T.copy()
            if np.array_equal(V, Vi):
                Vi0, Vi1 = Vo0, Vo1  # polygons only: the same table (identity is tested)
            else:
                Vi0, Vi1 = Vi[:, :, 0].T.copy(), Vi[:, :, 1].T.copy()
            self._motion_groups.append((np.array([g[0] for g in grp]), Vo0, Vo1, Vi0, Vi1, next_index(k)))
        self._circ_idx = np.array(circ_idx, dtype=int)
        self._circ_c = np.array(circ_c, dtype=float).reshape(-1, 2)
        self._circ_r = np.array(circ_r, dtype=float)
        self._s_maabb = [
            (float(a[0]), float(a[1]), float(b[0]), float(b[1]))
            for a, b in zip(self._maabb_lo, self._maabb_hi)
        ]

    def _build_fcl(self) -> None:
        span = float(np.max(self.hi - self.lo))
        ext = np.concatenate([np.abs(self.lo), np.abs(self.hi)]).max()
        self._fcl_half_height = 10.0 * (span + ext) + 1.0
        H = self._fcl_half_height
        self._fcl_objects = []
        self._fcl_key: Dict[tuple, List[int]] = {}
        for i, o in enumerate(self.obstacles):
            if isinstance(o, ConvexPolygon):
                cen = o.vertices.mean(axis=0)
                V = o.vertices - cen
                k = len(V)
                verts = np.vstack([np.c_[V, -H * np.ones(k)], np.c_[V, H * np.ones(k)]])
                faces = [k] + list(range(k - 1, -1, -1)) + [k] + list(range(k, 2 * k))
                for a in range(k):
                    b = (a + 1) % k
                    faces += [4, a, b, k + b, k + a]
                geom = fcl.Convex(verts, k + 2, np.array(faces, dtype=np.int64))
            else:
                cen = o.center
                geom = fcl.Cylinder(o.radius, 2.0 * H)
            obj = fcl.CollisionObject(geom, fcl.Transform(np.array([cen[0], cen[1], 0.0])))
            self._fcl_objects.append((geom, obj))
            key = (float(cen[0]), float(cen[1]))
            self._fcl_key.setdefault(key, []).append(i)
        self._fcl_manager = fcl.DynamicAABBTreeCollisionManager()
        if self._fcl_objects:
            self._fcl_manager.registerObjects([obj for _, obj in self._fcl_objects])
        self._fcl_manager.setup()
        self._fcl_request = fcl.CollisionRequest()

    # ---------------------------------------------------------------- serialisation
    def to_dict(self) -> dict:
        """Plain JSON-able dict ``{"bounds": {"lo", "hi"}, "obstacles": [...]}``."""
        obs = []
        for o in self.obstacles:
            if isinstance(o, ConvexPolygon):
                obs.append({"type": "polygon", "vertices": o.vertices.tolist()})
            else:
                obs.append({"type": "circle", "center": o.center.tolist(), "radius": o.radius})
        return {"bounds": {"lo": self.lo.tolist(), "hi": self.hi.tolist()}, "obstacles": obs}

    @classmethod
    def from_dict(cls, d: dict) -> "World":
        """Inverse of :meth:`to_dict`; also accepts ``"triangle"`` (vertices) and ``"box"``
        (``lo``, ``hi``) obstacle types. Errors name the offending obstacle index."""
        if not isinstance(d, dict):
            raise ValueError(f"world dict must be a mapping, got {type(d).__name__}")
        bounds = d.get("bounds", {"lo": (0.0, 0.0), "hi": (1.0, 1.0)})
        if not isinstance(bounds, dict) or "lo" not in bounds or "hi" not in bounds:
            raise ValueError('world "bounds" must be {"lo": [x, y], "hi": [x, y]}')
        obstacles = []
        for i, od in enumerate(d.get("obstacles", [])):
            if not isinstance(od, dict) or "type" not in od:
                raise ValueError(f'obstacle {i} must be a dict with a "type" key, got {od!r}')
            kind = od["type"]
            try:
                if kind in ("polygon", "triangle"):
                    if "vertices" not in od:
                        raise ValueError('needs "vertices": [[x, y], ...]')
                    if kind == "triangle" and len(od["vertices"]) != 3:
                        raise ValueError(f'a triangle needs exactly 3 vertices, got {len(od["vertices"])}')
                    obstacles.append(ConvexPolygon(od["vertices"]))
                elif kind == "box":
                    if "lo" not in od or "hi" not in od:
                        raise ValueError('needs "lo": [x, y] and "hi": [x, y]')
                    obstacles.append(box(od["lo"], od["hi"]))
                elif kind == "circle":
                    if "center" not in od or "radius" not in od:
                        raise ValueError('needs "center": [x, y] and "radius": r')
                    obstacles.append(Circle(od["center"], od["radius"]))
                else:
                    raise ValueError(
                        f'unknown type {kind!r}; use "polygon", "triangle", "box" or "circle"'
                    )
            except ValueError as exc:
                raise ValueError(f"obstacle {i} ({kind}): {exc}") from None
        return cls(obstacles, lo=bounds["lo"], hi=bounds["hi"])

    def __repr__(self) -> str:
        return f"World({len(self.obstacles)} obstacles, lo={self.lo.tolist()}, hi={self.hi.tolist()})"

    # ---------------------------------------------------------------- FCL back end
    def _fcl_ellipse_object(self, x0: float, x1: float, a: float, b: float, c: float, chi2: float):
        half_tr = 0.5 * (a + c)
        hd = 0.5 * (a - c)
        rr = math.sqrt(hd * hd + b * b)
        l1 = half_tr + rr
        l2 = (a * c - b * b) / l1
        th = 0.5 * math.atan2(2.0 * b, a - c)
        A = math.sqrt(chi2 * l1)
        B = math.sqrt(chi2 * l2)
        cs, sn = math.cos(th), math.sin(th)
        R = np.array([[cs, -sn, 0.0], [sn, cs, 0.0], [0.0, 0.0, 1.0]])
        geom = fcl.Ellipsoid(A, B, B)
        return geom, fcl.CollisionObject(geom, fcl.Transform(R, np.array([x0, x1, 0.0])))

    def ellipse_valid_fcl(self, x, p3, chi2: float) -> bool:
        """FCL answer for one belief: ellipse clear of every obstacle and inside the workspace.

        Parameters
        ----------
        x : (2,) centre; p3 : packed covariance triple; chi2 : chi-square level.
        Returns False for a non-finite or non-SPD covariance.
        """
        x0 = float(x[0])
        x1 = float(x[1])
        a = float(p3[0])
        b = float(p3[1])
        c = float(p3[2])
        if not (a > 0.0 and a * c - b * b > 0.0 and math.isfinite(a + b + c + x0 + x1)):
            return False
        hx = math.sqrt(chi2 * a)
        hy = math.sqrt(chi2 * c)
        if x0 - hx < self._lo0 or x0 + hx > self._hi0 or x1 - hy < self._lo1 or x1 + hy > self._hi1:
            return False
        if not self._fcl_objects:
            return True
        geom, obj = self._fcl_ellipse_object(x0, x1, a, b, c, chi2)
        cdata = fcl.CollisionData(request=self._fcl_request)
        self._fcl_manager.collide(obj, cdata, fcl.defaultCollisionCallback)
        return not cdata.result.is_collision

    def candidate_obstacles(self, aabb_lo, aabb_hi) -> List[int]:
        """FCL broad phase: sorted indices of obstacles whose FCL bounding box overlaps the
        axis-aligned box ``[aabb_lo, aabb_hi]`` (a superset of the obstacles the box touches)."""
        if not self._fcl_objects:
            return []
        lo0, lo1 = float(aabb_lo[0]), float(aabb_lo[1])
        hi0, hi1 = float(aabb_hi[0]), float(aabb_hi[1])
        # inflate a hair so that touching boxes are reported
        eps = 1e-9 * (abs(lo0) + abs(lo1) + abs(hi0) + abs(hi1) + 1.0)
        sx = max(hi0 - lo0, 0.0) + 2.0 * eps
        sy = max(hi1 - lo1, 0.0) + 2.0 * eps
        q = fcl.CollisionObject(
            fcl.Box(sx, sy, 1.0), fcl.Transform(np.array([0.5 * (lo0 + hi0), 0.5 * (lo1 + hi1), 0.0]))
        )
        found: list = []
        self._fcl_manager.collide(q, found, _record_pair)
        out = set()
        key = self._fcl_key
        for t1, t2 in found:
            for t in (t1, t2):
                idx = key.get(t)
                if idx is not None:
                    out.update(idx)
        return sorted(out)

    # ---------------------------------------------------------------- numpy narrow phase: states
    def ellipses_valid(self, X, P3, chi2: float) -> np.ndarray:
        """Exact batched validity of belief ellipses.

        Parameters
        ----------
        X : (n, 2) centres; P3 : (n, 3) packed covariances; chi2 : chi-square level.

        Returns
        -------
        (n,) bool: True where the open chi2 ellipse is clear of every obstacle and inside the
        workspace. Non-finite or non-SPD covariances give False.
        """
        X = np.asarray(X, dtype=float).reshape(-1, 2)
        P3 = np.asarray(P3, dtype=float).reshape(-1, 3)
        a, b, c = P3[:, 0], P3[:, 1], P3[:, 2]
        det = a * c - b * b
        with np.errstate(invalid="ignore"):
            ok = (a > 0.0) & (det > 0.0) & np.isfinite(X).all(axis=1) & np.isfinite(P3).all(axis=1)
            a_s = np.where(ok, a, 1.0)
            c_s = np.where(ok, c, 1.0)
            det_s = np.where(ok, det, 1.0)
            b_s = np.where(ok, b, 0.0)
            hx = np.sqrt(chi2 * a_s)
            hy = np.sqrt(chi2 * c_s)
            ok &= (X[:, 0] - hx >= self._lo0) & (X[:, 0] + hx <= self._hi0)
            ok &= (X[:, 1] - hy >= self._lo1) & (X[:, 1] + hy <= self._hi1)
        if not self.obstacles or not ok.any():
            return ok
        elo = X - np.stack([hx, hy], axis=1)
        ehi = X + np.stack([hx, hy], axis=1)
        overlap = (
            (elo[:, None, 0] <= self._aabb_hi[None, :, 0])
            & (ehi[:, None, 0] >= self._aabb_lo[None, :, 0])
            & (elo[:, None, 1] <= self._aabb_hi[None, :, 1])
            & (ehi[:, None, 1] >= self._aabb_lo[None, :, 1])
            & ok[:, None]
        )
        if not overlap.any():
            return ok
        s = 1.0 / math.sqrt(chi2)
        l00 = np.sqrt(a_s)
        t00 = s / l00
        t11 = s / np.sqrt(det_s / a_s)
        t10 = -(b_s / a_s) * t11
        for gidx, V0, V1, nxt in self._state_groups:
            rows, cols = np.nonzero(overlap[:, gidx])
            if rows.size == 0:
                continue
            xr0 = X[rows, 0]
            D0 = V0[:, cols] - xr0
            D1 = V1[:, cols] - X[rows, 1]
            w0 = D0 * t00[rows]
            w1 = D0 * t10[rows] + D1 * t11[rows]
            hit = np_poly_hits_disk(w0, w1, nxt)
            ok[rows[hit]] = False
        if self._circ_idx.size:
            rows, cols = np.nonzero(overlap[:, self._circ_idx])
            keep = ok[rows]
            rows, cols = rows[keep], cols[keep]
            if rows.size:
                hit = np_disks_hit_ellipses(
                    self._circ_c[cols] - X[rows], self._circ_r[cols], a_s[rows], b_s[rows], c_s[rows], chi2
                )
                ok[rows[hit]] = False
        return ok

    def ellipse_valid(self, x, p3, chi2: float, obstacles: Optional[Sequence[int]] = None) -> bool:
        """Scalar fast path of :meth:`ellipses_valid` on plain floats (exact).

        ``obstacles`` optionally restricts the test to those obstacle indices (the workspace
        boundary is always checked).
        """
        x0 = float(x[0])
        x1 = float(x[1])
        a = float(p3[0])
        b = float(p3[1])
        c = float(p3[2])
        T = whitening(a, b, c, chi2)
        if T is None or not math.isfinite(x0 + x1 + a + b + c):
            return False
        hx = math.sqrt(chi2 * a)
        hy = math.sqrt(chi2 * c)
        if x0 - hx < self._lo0 or x0 + hx > self._hi0 or x1 - hy < self._lo1 or x1 + hy > self._hi1:
            return False
        t00, t10, t11 = T
        elo0, elo1, ehi0, ehi1 = x0 - hx, x1 - hy, x0 + hx, x1 + hy
        idxs = range(len(self.obstacles)) if obstacles is None else obstacles
        aabbs = self._s_aabb
        for i in idxs:
            lo0, lo1, hi0, hi1 = aabbs[i]
            if elo0 > hi0 or ehi0 < lo0 or elo1 > hi1 or ehi1 < lo1:
                continue
            circ = self._s_circle[i]
            if circ is None:
                ws = []
                for vx, vy in self._s_poly[i]:
                    dx = vx - x0
                    dy = vy - x1
                    ws.append((dx * t00, dx * t10 + dy * t11))
                if poly_hits_disk(ws):
                    return False
            else:
                if disk_hits_ellipse_scalar(circ[0] - x0, circ[1] - x1, circ[2], a, b, c, chi2):
                    return False
        return True

    def clearance(self, x, p3, chi2: float) -> float:
        """Cheap clearance of one belief ellipse, in workspace units.

        A lower bound on the Euclidean gap between the chi2 ellipse and the nearest obstacle or
        the workspace boundary: exact for the boundary; ``(m - 1) sqrt(chi2 lambda_min(P))`` for
        a polygon at normalised Mahalanobis distance ``m`` (``m = 1`` at tangency); for circles
        ``dist(centre, ellipse) - r`` to ~1e-12. Positive = clear, <= 0 = touching / colliding
        (the negative magnitude is only a rough measure of penetration). ``-inf`` for an
        invalid covariance; ``+inf`` is never returned (the boundary is always finite).
        """
        x0 = float(x[0])
        x1 = float(x[1])
        a = float(p3[0])
        b = float(p3[1])
        c = float(p3[2])
        T = whitening(a, b, c, chi2)
        if T is None or not math.isfinite(x0 + x1 + a + b + c):
            return -math.inf
        hx = math.sqrt(chi2 * a)
        hy = math.sqrt(chi2 * c)
        best = min(x0 - hx - self._lo0, self._hi0 - x0 - hx, x1 - hy - self._lo1, self._hi1 - x1 - hy)
        t00, t10, t11 = T
        half_tr = 0.5 * (a + c)
        rr = math.sqrt((0.5 * (a - c)) ** 2 + b * b)
        l1 = half_tr + rr
        l2 = (a * c - b * b) / l1
        smin = math.sqrt(chi2 * l2)
        for i, o in enumerate(self.obstacles):
            circ = self._s_circle[i]
            if circ is None:
                ws = []
                for vx, vy in self._s_poly[i]:
                    dx = vx - x0
                    dy = vy - x1
                    ws.append((dx * t00, dx * t10 + dy * t11))
                m = poly_dist_origin(ws)
                g = (m - 1.0) * smin if m > 0.0 else -1.0 * smin
            else:
                g = point_ellipse_distance(circ[0] - x0, circ[1] - x1, a, b, c, chi2) - circ[2]
            if g < best:
                best = g
        return best

    def contains_points(self, pts) -> np.ndarray:
        """``(n, 2)`` points -> ``(n,)`` bool, True inside a (closed) obstacle or outside the
        (closed) workspace box. Points exactly on the workspace boundary count as free."""
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        px, py = pts[:, 0], pts[:, 1]
        out = (px < self._lo0) | (px > self._hi0) | (py < self._lo1) | (py > self._hi1)
        out |= ~np.isfinite(pts).all(axis=1)
        for o in self.obstacles:
            if isinstance(o, ConvexPolygon):
                V = o.vertices
                E = np.roll(V, -1, axis=0) - V
                cr = E[None, :, 0] * (py[:, None] - V[None, :, 1]) - E[None, :, 1] * (px[:, None] - V[None, :, 0])
                out |= (cr >= 0.0).all(axis=1)
            else:
                out |= (px - o.center[0]) ** 2 + (py - o.center[1]) ** 2 <= o.radius**2
        return out

    # ---------------------------------------------------------------- swept edges
    def _capsules_clear(self, Xa, Xb, Pc, chi2: float, lower, restrict=None) -> np.ndarray:
        """(m,) True where the union of the Pc-ellipses along [Xa, Xb] is clear.

        Exact for polygons and the workspace box. Circles use the circumscribed 32-gon where
        ``lower`` ((m,) bool) is False (a superset, so "clear" is certain) and the inscribed
        one where it is True (a subset, so "not clear" is certain).
        """
        a, b, c = Pc[:, 0], Pc[:, 1], Pc[:, 2]
        det = a * c - b * b
        ok = (a > 0.0) & (det > 0.0)
        if not ok.all():
            a = np.where(ok, a, 1.0)
            c = np.where(ok, c, 1.0)
            det = np.where(ok, det, 1.0)
            b = np.where(ok, b, 0.0)
        hx = np.sqrt(chi2 * a)
        hy = np.sqrt(chi2 * c)
        xa0, xa1, xb0, xb1 = Xa[:, 0], Xa[:, 1], Xb[:, 0], Xb[:, 1]
        elo0 = np.minimum(xa0, xb0) - hx
        elo1 = np.minimum(xa1, xb1) - hy
        ehi0 = np.maximum(xa0, xb0) + hx
        ehi1 = np.maximum(xa1, xb1) + hy
        ok &= (elo0 >= self._lo0) & (ehi0 <= self._hi0) & (elo1 >= self._lo1) & (ehi1 <= self._hi1)
        if not self._motion_groups:
            return ok
        mlo, mhi = self._maabb_lo, self._maabb_hi
        overlap = (
            (elo0[:, None] <= mhi[:, 0])
            & (ehi0[:, None] >= mlo[:, 0])
            & (elo1[:, None] <= mhi[:, 1])
            & (ehi1[:, None] >= mlo[:, 1])
        )
        overlap &= ok[:, None]
        if restrict is not None:
            overlap &= restrict
        if not overlap.any():
            return ok
        s = 1.0 / math.sqrt(chi2)
        t00 = s / np.sqrt(a)
        t11 = s / np.sqrt(det / a)
        t10 = -(b / a) * t11
        S0 = xb0 - xa0
        s0 = S0 * t00
        s1 = S0 * t10 + (xb1 - xa1) * t11
        for gidx, Vo0, Vo1, Vi0, Vi1, nxt in self._motion_groups:
            rows, cols = np.nonzero(overlap[:, gidx])
            if rows.size == 0:
                continue
            if Vi0 is Vo0:
                D0 = Vo0[:, cols] - xa0[rows]
                D1 = Vo1[:, cols] - xa1[rows]
            else:
                low = lower[rows]
                D0 = np.where(low, Vi0[:, cols], Vo0[:, cols]) - xa0[rows]
                D1 = np.where(low, Vi1[:, cols], Vo1[:, cols]) - xa1[rows]
            w0 = D0 * t00[rows]
            w1 = D0 * t10[rows] + D1 * t11[rows]
            hit = np_poly_hits_capsule(w0, w1, s0[rows], s1[rows], nxt)
            ok[rows[hit]] = False
        return ok

    def motions_valid(self, X0, P0, X1, W3, chi2: float, max_depth: int = 6, split: int = 4,
                      obstacles=None) -> np.ndarray:
        """Batched test of swept, growing belief ellipses (never accepts a colliding edge).

        Parameters
        ----------
        X0 : (n, 2) start centres; P0 : (n, 3) packed start covariances (SPD);
        X1 : (n, 2) end centres; W3 : (3,) packed process noise per unit length (PSD);
        chi2 : chi-square level.
        max_depth, split : adaptive refinement: an undecided piece is split into ``split``
            pieces, at most ``max_depth`` times (finest piece ``split**-max_depth`` of the edge).
        obstacles : optional (n, K) bool mask, or a sequence of obstacle indices, restricting
            the obstacles tested (e.g. from an FCL broad phase); None tests all.

        Returns
        -------
        (n,) bool: True where every ellipse ``P(lam) = P0 + lam d W`` at
        ``x(lam) = (1 - lam) X0 + lam X1``, ``lam`` in [0, 1], is clear of the obstacles and
        inside the workspace. The end belief's own covariance is not checked.

        Notes
        -----
        On a piece ``[la, lb]``, ``P(la) <= P(lam) <= P(lb)``: if the union of the
        ``P(lb)``-ellipses along the piece (a capsule in whitened coordinates) is clear the
        piece is clear; if the union of the ``P(la)``-ellipses hits, the edge collides.
        Otherwise the piece is split. Still undecided at ``max_depth`` -> rejected
        (conservative; only edges within a hair of tangency, and edges grazing a circle
        within the 0.48 % r band between its inscribed and circumscribed 32-gons).
        """
        X0 = np.asarray(X0, dtype=float).reshape(-1, 2)
        X1 = np.asarray(X1, dtype=float).reshape(-1, 2)
        P0 = np.asarray(P0, dtype=float).reshape(-1, 3)
        W = _check_w3(W3)
        n = X0.shape[0]
        restrict = None
        if obstacles is not None:
            ob_arr = np.asarray(obstacles)
            if ob_arr.dtype == bool and ob_arr.ndim == 2:
                restrict = ob_arr
            else:
                restrict = np.zeros((n, len(self.obstacles)), dtype=bool)
                restrict[:, ob_arr.astype(int)] = True
        if n <= _SCALAR_BATCH_MAX and restrict is None:
            # small batches: the plain-float path beats numpy's per-call overhead
            return np.array(
                [self.motion_valid(X0[k], P0[k], X1[k], W, chi2, max_depth=max_depth, split=split)
                 for k in range(n)],
                dtype=bool,
            )
        good = np.isfinite(X0).all(1) & np.isfinite(X1).all(1) & np.isfinite(P0).all(1)
        if not good.all():
            X0 = np.where(good[:, None], X0, 0.0)
            X1 = np.where(good[:, None], X1, 0.0)
            P0 = np.where(good[:, None], P0, 0.0)
        good &= (P0[:, 0] > 0.0) & (P0[:, 0] * P0[:, 2] - P0[:, 1] ** 2 > 0.0)
        DX = X1 - X0
        d = np.hypot(DX[:, 0], DX[:, 1])
        # round 0: upper (Phat) and lower (P0) capsules of every edge in one batch
        both = np.concatenate
        flags = np.repeat(np.array([False, True]), n)
        rr = None if restrict is None else both([restrict, restrict])
        res = self._capsules_clear(
            both([X0, X0]), both([X1, X1]), both([P0 + d[:, None] * W, P0]), chi2, flags, rr
        )
        ok = res[:n] & good
        und = np.nonzero(~ok & good & res[n:])[0]  # not proven clear, not proven colliding
        if und.size == 0:
            return ok
        if und.size <= _SCALAR_REFINE_MAX:
            # a few undecided edges: the plain-float refinement is cheaper than numpy rounds
            for e in und:
                idx = None if restrict is None else np.nonzero(restrict[e])[0].tolist()
                ok[e] = self.motion_valid(X0[e], P0[e], X1[e], W, chi2, max_depth, split, idx)
            return ok
        pe = und  # pieces: edge index, interval [pla, plb]
        pla = np.zeros(und.size)
        plb = np.ones(und.size)
        dead = np.zeros(n, dtype=bool)
        frac = np.arange(split + 1, dtype=float) / split
        for _ in range(max_depth):
            if pe.size == 0:
                break
            cuts = pla[:, None] + (plb - pla)[:, None] * frac[None, :]
            pe = np.repeat(pe, split)
            pla = cuts[:, :-1].reshape(-1)
            plb = cuts[:, 1:].reshape(-1)
            m = pe.size
            Xa = X0[pe] + pla[:, None] * DX[pe]
            Xb = X0[pe] + plb[:, None] * DX[pe]
            lam = both([plb, pla]) * both([d[pe], d[pe]])
            rr = None if restrict is None else both([restrict[pe], restrict[pe]])
            res = self._capsules_clear(
                both([Xa, Xa]), both([Xb, Xb]), both([P0[pe], P0[pe]]) + lam[:, None] * W, chi2,
                np.repeat(np.array([False, True]), m), rr,
            )
            up, lo_ok = res[:m], res[m:]
            dead[pe[~up & ~lo_ok]] = True
            keep = ~up & lo_ok
            keep &= ~dead[pe]
            pe, pla, plb = pe[keep], pla[keep], plb[keep]
        dead[pe] = True  # still undecided at max_depth: conservative reject
        ok[und] = ~dead[und]
        return ok

    def motion_valid(self, x0, p0, x1, W3, chi2: float, max_depth: int = 6, split: int = 4,
                     obstacles=None) -> bool:
        """Scalar path of :meth:`motions_valid` for one edge (plain floats).

        ``obstacles`` optionally restricts the obstacles tested to those indices.
        """
        X00 = float(x0[0])
        X01 = float(x0[1])
        X10 = float(x1[0])
        X11 = float(x1[1])
        a = float(p0[0])
        b = float(p0[1])
        c = float(p0[2])
        w0, w1, w2 = float(W3[0]), float(W3[1]), float(W3[2])
        if not (a > 0.0 and a * c - b * b > 0.0 and math.isfinite(X00 + X01 + X10 + X11 + a + b + c)):
            return False
        if not (w0 >= 0.0 and w2 >= 0.0 and w0 * w2 - w1 * w1 >= -1e-15 * max(w0 * w2, 1e-300)):
            _check_w3(W3)
        dx = X10 - X00
        dy = X11 - X01
        d = math.hypot(dx, dy)
        idxs = range(len(self.obstacles)) if obstacles is None else list(obstacles)
        test = self._capsule_clear_scalar
        if test(X00, X01, X10, X11, a + d * w0, b + d * w1, c + d * w2, chi2, idxs, False):
            return True
        if not test(X00, X01, X10, X11, a, b, c, chi2, idxs, True):
            return False
        pieces = [(0.0, 1.0)]
        for _ in range(max_depth):
            nxt = []
            for la, lb in pieces:
                step = (lb - la) / split
                for m in range(split):
                    pa = la + m * step
                    pb = lb if m == split - 1 else pa + step
                    xa0, xa1 = X00 + pa * dx, X01 + pa * dy
                    xb0, xb1 = X00 + pb * dx, X01 + pb * dy
                    db = pb * d
                    if test(xa0, xa1, xb0, xb1, a + db * w0, b + db * w1, c + db * w2, chi2, idxs, False):
                        continue
                    da = pa * d
                    if not test(xa0, xa1, xb0, xb1, a + da * w0, b + da * w1, c + da * w2, chi2, idxs, True):
                        return False
                    nxt.append((pa, pb))
            if not nxt:
                return True
            pieces = nxt
        return False

    def _capsule_clear_scalar(self, xa0, xa1, xb0, xb1, a, b, c, chi2, idxs, lower) -> bool:
        T = whitening(a, b, c, chi2)
        if T is None:
            return False
        hx = math.sqrt(chi2 * a)
        hy = math.sqrt(chi2 * c)
        if xa0 < xb0:
            elo0, ehi0 = xa0 - hx, xb0 + hx
        else:
            elo0, ehi0 = xb0 - hx, xa0 + hx
        if xa1 < xb1:
            elo1, ehi1 = xa1 - hy, xb1 + hy
        else:
            elo1, ehi1 = xb1 - hy, xa1 + hy
        if elo0 < self._lo0 or ehi0 > self._hi0 or elo1 < self._lo1 or ehi1 > self._hi1:
            return False
        t00, t10, t11 = T
        ex = xb0 - xa0
        ey = xb1 - xa1
        sx = ex * t00
        sy = ex * t10 + ey * t11
        maabb = self._s_maabb
        polys = self._s_poly_in if lower else self._s_poly
        for i in idxs:
            lo0, lo1, hi0, hi1 = maabb[i]
            if elo0 > hi0 or ehi0 < lo0 or elo1 > hi1 or ehi1 < lo1:
                continue
            ws = []
            for vx, vy in polys[i]:
                ddx = vx - xa0
                ddy = vy - xa1
                ws.append((ddx * t00, ddx * t10 + ddy * t11))
            if poly_hits_capsule(ws, sx, sy):
                return False
        return True

    def swept_aabb(self, x0, p0, x1, W3, chi2: float):
        """Axis-aligned box ``(lo, hi)`` (2-tuples) containing the swept growing ellipse of the
        edge ``x0 -> x1`` (uses ``Phat = P0 + d W``; exact for the Phat capsule)."""
        x00, x01, x10, x11 = float(x0[0]), float(x0[1]), float(x1[0]), float(x1[1])
        d = math.hypot(x10 - x00, x11 - x01)
        hx = math.sqrt(chi2 * max(float(p0[0]) + d * float(W3[0]), 0.0))
        hy = math.sqrt(chi2 * max(float(p0[2]) + d * float(W3[2]), 0.0))
        return (
            (min(x00, x10) - hx, min(x01, x11) - hy),
            (max(x00, x10) + hx, max(x01, x11) + hy),
        )


def _record_pair(o1, o2, found) -> bool:
    found.append(
        (tuple(float(v) for v in o1.getTranslation()[:2]), tuple(float(v) for v in o2.getTranslation()[:2]))
    )
    return False


def _check_w3(W3) -> np.ndarray:
    W = np.asarray(W3, dtype=float).reshape(-1)
    if W.shape != (3,) or not np.all(np.isfinite(W)):
        raise ValueError(f"W3 must be a finite packed (W11, W12, W22) triple, got {W3!r}")
    if W[0] < 0.0 or W[2] < 0.0 or W[0] * W[2] - W[1] * W[1] < -1e-15 * max(W[0] * W[2], 1e-300):
        raise ValueError(
            f"W3 = {W.tolist()} is not positive semi-definite; process noise must satisfy "
            "W11 >= 0, W22 >= 0, W11*W22 >= W12^2"
        )
    return W
