"""Obstacle shapes of a :class:`~ompl_belief.world.World`: convex polygons (counter-clockwise
vertices, validated) and circles, in workspace units.
"""

from __future__ import annotations

import math
from typing import Union

import numpy as np

from .belief import check_vector2

__all__ = ["ConvexPolygon", "Circle", "box", "Obstacle"]


class ConvexPolygon:
    """A strictly convex polygon obstacle (closed set).

    Parameters
    ----------
    vertices : array_like, shape (k, 2)
        ``k >= 3`` finite vertices in order (either orientation); stored counter-clockwise in
        :attr:`vertices` (float ``(k, 2)`` array). Collinear or repeated vertices, self
        intersections, non-convex or zero-area polygons raise ``ValueError``.
    """

    def __init__(self, vertices, _name: str = "vertices"):
        try:
            v = np.array(vertices, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{_name} must be a (k, 2) array of numbers: {exc}") from None
        if v.ndim != 2 or v.shape[1] != 2:
            raise ValueError(
                f"{_name} must have shape (k, 2) (one [x, y] row per vertex), got shape {v.shape}"
            )
        if v.shape[0] < 3:
            raise ValueError(f"{_name} needs at least 3 vertices, got {v.shape[0]}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{_name} contains NaN or infinity: {v.tolist()}; give finite coordinates")
        k = v.shape[0]
        scale = max(float(np.max(np.abs(v - v.mean(axis=0)))), 1e-300)
        e = np.roll(v, -1, axis=0) - v
        if np.any(np.hypot(e[:, 0], e[:, 1]) <= 1e-12 * scale):
            raise ValueError(f"{_name} has repeated consecutive vertices: {v.tolist()}; remove duplicates")
        area2 = float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
        if abs(area2) <= 1e-12 * scale * scale:
            raise ValueError(f"{_name} spans zero signed area (collinear or self-intersecting): {v.tolist()}; "
                "list the vertices of a convex polygon in boundary order")
        if area2 < 0.0:
            v = v[::-1].copy()
            e = np.roll(v, -1, axis=0) - v
        # strict convexity: every turn is a strict left turn and the boundary winds once
        cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
        if np.any(cross <= 1e-12 * scale * scale):
            raise ValueError(
                f"{_name} is not strictly convex (a reflex or collinear vertex): {v.tolist()}; "
                "split a non-convex obstacle into convex pieces and drop collinear vertices"
            )
        ang = np.arctan2(e[:, 1], e[:, 0])
        turn = np.mod(np.roll(ang, -1) - ang, 2.0 * np.pi)
        if abs(float(np.sum(turn)) - 2.0 * np.pi) > 1e-6:
            raise ValueError(
                f"{_name} is self-intersecting (boundary winds more than once): {v.tolist()}; "
                "list the vertices in boundary order"
            )
        self.vertices = v
        self.vertices.setflags(write=False)
        self._k = k

    def __repr__(self) -> str:
        return f"ConvexPolygon({self.vertices.tolist()!r})"

    def __eq__(self, other) -> bool:
        return isinstance(other, ConvexPolygon) and np.array_equal(self.vertices, other.vertices)

    @property
    def aabb(self):
        """``(lo, hi)`` of the axis-aligned bounding box, each a ``(2,)`` array."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)


def box(lo, hi) -> ConvexPolygon:
    """Axis-aligned rectangle ``[lo[0], hi[0]] x [lo[1], hi[1]]`` as a :class:`ConvexPolygon`."""
    lo = check_vector2(lo, "box lo")
    hi = check_vector2(hi, "box hi")
    if not np.all(hi > lo):
        raise ValueError(f"box needs hi > lo in both coordinates, got lo={lo.tolist()}, hi={hi.tolist()}")
    return ConvexPolygon([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


class Circle:
    """A closed disk obstacle of ``radius > 0`` (workspace units) centred at ``center`` (2,)."""

    def __init__(self, center, radius, _name: str = "circle"):
        self.center = check_vector2(center, f"{_name} center")
        self.center.setflags(write=False)
        try:
            r = float(radius)
        except (TypeError, ValueError):
            raise ValueError(f"{_name} radius must be a number, got {radius!r}") from None
        if not (math.isfinite(r) and r > 0.0):
            raise ValueError(f"{_name} radius must be finite and > 0, got {radius!r}")
        self.radius = r

    def __repr__(self) -> str:
        return f"Circle({self.center.tolist()!r}, {self.radius!r})"

    def __eq__(self, other) -> bool:
        return (
            isinstance(other, Circle)
            and np.array_equal(self.center, other.center)
            and self.radius == other.radius
        )

    @property
    def aabb(self):
        return self.center - self.radius, self.center + self.radius


Obstacle = Union[ConvexPolygon, Circle]
