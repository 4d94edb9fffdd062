"""Scene generators: the literature's random triangle scenes, the circle variant, the embedded
default problem and the narrow-passage problem (all return validated
:class:`~ompl_belief.problem.Problem` objects; units as in :mod:`ompl_belief.problem`).

Every generator is reproducible: an ``int`` seed (or a ``numpy.random.Generator``) fixes the
scene completely.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, Optional, Sequence, Tuple, Union

import numpy as np

from .belief import alpha_from_bits, chi2_quantile
from .problem import Problem, TargetBox, _number
from .obstacles import Circle, ConvexPolygon, box
from .world import World

__all__ = [
    "literature_scene",
    "circle_variant",
    "default_problem",
    "narrow_passage_problem",
    "narrow_passage_bounds",
]

SeedLike = Union[int, np.random.Generator, None]


def _rng(seed: SeedLike) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, bool):
        raise ValueError(f"seed must be an int or a numpy Generator, got {seed!r}")
    return np.random.default_rng(seed)


# ----------------------------------------------------------------------------- geometry helpers


def _polygon_box_overlap(vertices: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Separating-axis test: does the convex polygon (k, 2) overlap the box [lo, hi]?"""
    v = np.asarray(vertices, dtype=float)
    if v[:, 0].max() < lo[0] or v[:, 0].min() > hi[0]:
        return False
    if v[:, 1].max() < lo[1] or v[:, 1].min() > hi[1]:
        return False
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    edges = np.roll(v, -1, axis=0) - v
    for e in edges:
        n = np.array([-e[1], e[0]])
        pv = v @ n
        pc = corners @ n
        if pv.max() < pc.min() or pc.max() < pv.min():
            return False
    return True


def _random_triangle(rng: np.random.Generator, radius_range, lo, hi, keep_out) -> ConvexPolygon:
    """One non-degenerate CCW triangle: centroid ~ U([lo+0.1, hi-0.1]), vertices at random
    angles and radii ~ U(radius_range) around it, not overlapping ``keep_out`` boxes."""
    span = hi - lo
    for _ in range(10_000):
        c = lo + span * rng.uniform(0.1, 0.9, size=2)
        ang = np.sort(rng.uniform(0.0, 2.0 * math.pi, size=3))
        rad = rng.uniform(radius_range[0], radius_range[1], size=3)
        v = c + rad[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        e = np.roll(v, -1, axis=0) - v
        area2 = e[0, 0] * e[1, 1] - e[0, 1] * e[1, 0]
        if area2 < 0.0:
            v = v[::-1]
            area2 = -area2
        area = 0.5 * area2
        # Shape quality 4 sqrt(3) A / sum |e|^2: 1 for equilateral, 0 for degenerate.
        quality = 4.0 * math.sqrt(3.0) * area / float(np.sum(e * e))
        if quality < 0.4 or area < 1e-3 * float(span[0] * span[1]):
            continue
        if any(_polygon_box_overlap(v, klo, khi) for klo, khi in keep_out):
            continue
        return ConvexPolygon(v)
    raise RuntimeError("could not draw a valid triangle; relax radius_range or the keep-out boxes")


def _grid_connected(world, start, target: TargetBox, clearance: float, n: int = 65) -> bool:
    """Whether ``start`` reaches ``target`` on an n x n grid of points whose clearance disk
    (radius ``clearance``) is free, moving between 4-neighbours."""
    lo = np.asarray(world.lo, dtype=float)
    hi = np.asarray(world.hi, dtype=float)
    gx = np.linspace(lo[0], hi[0], n)
    gy = np.linspace(lo[1], hi[1], n)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel()], axis=1)
    chi2 = chi2_quantile(0.9)
    p = clearance * clearance / chi2
    P3 = np.broadcast_to(np.array([p, 0.0, p]), (pts.shape[0], 3))
    free = np.asarray(world.ellipses_valid(pts, np.ascontiguousarray(P3), chi2), bool).reshape(n, n)
    goal = free & target.contains_beliefs(pts, P3, chi2).reshape(n, n)
    if not goal.any():
        return False
    d2 = np.sum((pts - np.asarray(start, dtype=float)) ** 2, axis=1).reshape(n, n)
    d2 = np.where(free, d2, np.inf)
    i = int(np.argmin(d2))
    if not np.isfinite(d2.flat[i]) or d2.flat[i] > (2.0 * (hi - lo).max() / (n - 1)) ** 2:
        return False
    reach = np.zeros((n, n), dtype=bool)
    reach.flat[i] = True
    while True:
        grown = reach.copy()
        grown[1:, :] |= reach[:-1, :]
        grown[:-1, :] |= reach[1:, :]
        grown[:, 1:] |= reach[:, :-1]
        grown[:, :-1] |= reach[:, 1:]
        grown &= free
        if (grown & goal).any():
            return True
        if np.array_equal(grown, reach):
            return False
        reach = grown


# ----------------------------------------------------------------------------- generators

_LIT_TARGET = ((0.85, 0.85), (0.95, 0.95))


def literature_scene(
    seed: SeedLike,
    n_triangles: int = 5,
    alpha: float = alpha_from_bits(0.3),
    *,
    target_lo: Sequence[float] = _LIT_TARGET[0],
    target_hi: Sequence[float] = _LIT_TARGET[1],
    radius_range: Tuple[float, float] = (0.05, 0.2),
    W: float = 1e-3,
    start_cov: float = 1e-9,
    confidence: float = 0.9,
    min_start_distance: float = 0.3,
    start_clearance: float = 0.02,
    target_margin: float = 0.02,
    ensure_connected: bool = True,
    max_attempts: int = 1000,
    name: Optional[str] = None,
) -> Problem:
    """A random scene as in Taus et al.: ``[0, 1]^2``, random triangles, fixed target, random start.

    Bit-for-bit reproducible: the same ``seed`` gives the same problem.

    Parameters
    ----------
    seed : int or numpy.random.Generator
        Seed (or generator, which is advanced).
    n_triangles : int
        Number of triangles. Each has its centroid ~ U([0.1, 0.9]^2) and three vertices at
        uniformly random angles and radii ~ U(``radius_range``) around it; degenerate or very
        thin triangles (shape quality ``4 sqrt(3) A / sum |e|^2 < 0.4``) and triangles
        overlapping the target box grown by ``target_margin`` are redrawn.
    alpha : float
        Information weight in cost per nat (default 0.3 bits = 0.4328 nats).
    target_lo, target_hi : (2,) sequence
        Fixed target box (default 0.1 x 0.1 at ``[0.85, 0.95]^2``).
    radius_range : (float, float)
        Vertex radius range (workspace units).
    W : float
        Isotropic process noise per unit distance, ``W = w I`` (default 1e-3).
    start_cov : float
        Isotropic start covariance (default 1e-9, a nearly exact start).
    confidence : float
        Confidence level (0.9 -> chi^2 = 4.605).
    min_start_distance : float
        Minimum Euclidean distance from the start to the target box.
    start_clearance : float
        Radius of a disk around the start that must be free of obstacles and inside the
        workspace.
    ensure_connected : bool
        Redraw the scene unless the start reaches the target on a 65 x 65 grid of points
        with 0.01 clearance (a cheap solvability filter).
    max_attempts : int
        Scene redraws before giving up with ``RuntimeError``.
    name : str, optional
        Problem name (default ``"literature-<seed>"``).

    Returns
    -------
    Problem
    """
    rng = _rng(seed)
    if name is None:
        name = f"literature-{seed}" if isinstance(seed, (int, np.integer)) else "literature"
    lo = np.zeros(2)
    hi = np.ones(2)
    target = TargetBox(target_lo, target_hi)
    keep_out = [(target.lo - target_margin, target.hi + target_margin)]
    chi2 = chi2_quantile(confidence)
    p_clear = start_clearance * start_clearance / chi2
    p_clear3 = np.array([p_clear, 0.0, p_clear])
    for _ in range(max_attempts):
        tris = [_random_triangle(rng, radius_range, lo, hi, keep_out) for _ in range(n_triangles)]
        world = World(tris, lo=tuple(lo), hi=tuple(hi))
        start = None
        for _ in range(200):
            x = lo + (hi - lo) * rng.uniform(0.0, 1.0, size=2)
            if target.distance(x) < min_start_distance:
                continue
            if world.ellipse_valid(x, p_clear3, chi2):
                start = x
                break
        if start is None:
            continue
        if ensure_connected and not _grid_connected(world, start, target, 0.01):
            continue
        return Problem(
            world=world,
            start_mean=start,
            start_cov=start_cov * np.eye(2),
            target=target,
            alpha=alpha,
            W=W * np.eye(2),
            confidence=confidence,
            name=name,
        )
    raise RuntimeError(f"literature_scene: no valid scene in {max_attempts} attempts")


def circle_variant(
    problem: Problem,
    seed: SeedLike,
    radius: float = 0.1,
    *,
    margin: float = 0.02,
    ensure_connected: bool = True,
    max_attempts: int = 10_000,
) -> Problem:
    """``problem`` plus one circle (the generalisation test of Taus et al.).

    The centre is uniform in the workspace shrunk by ``radius``; it is redrawn while the
    circle comes within ``margin`` of the start confidence ellipse (its semi-major axis) or
    of the target box, or (``ensure_connected``) cuts the start off from the target.

    Parameters
    ----------
    problem : Problem
    seed : int or numpy.random.Generator
    radius : float
        Circle radius (workspace units, default 0.1).
    margin : float
        Minimum gap to the start ellipse and the target box.
    ensure_connected : bool
        Apply the same grid solvability filter as :func:`literature_scene`.
    max_attempts : int
        Redraws before ``RuntimeError``.

    Returns
    -------
    Problem
        Same fields, world with the extra circle, name ``"<name>+circle"``.
    """
    radius = _number(radius, "radius")
    if not radius > 0.0:
        raise ValueError(f"radius must be > 0, got {radius!r}")
    rng = _rng(seed)
    world = problem.world
    lo = np.asarray(world.lo, dtype=float)
    hi = np.asarray(world.hi, dtype=float)
    if np.any(hi - lo <= 2.0 * radius):
        raise ValueError(f"radius {radius!r} does not fit in the workspace")
    major = math.sqrt(problem.chi2 * float(np.linalg.eigvalsh(problem.start_cov)[-1]))
    for _ in range(max_attempts):
        c = lo + radius + (hi - lo - 2.0 * radius) * rng.uniform(0.0, 1.0, size=2)
        if np.hypot(*(c - problem.start_mean)) <= radius + major + margin:
            continue
        if problem.target.distance(c) <= radius + margin:
            continue
        new_world = World(list(world.obstacles) + [Circle(c, radius)], lo=world.lo, hi=world.hi)
        if ensure_connected and not _grid_connected(
            new_world, problem.start_mean, problem.target, 0.01
        ):
            continue
        return dataclasses.replace(problem, world=new_world, name=f"{problem.name}+circle")
    raise RuntimeError(f"circle_variant: no valid circle position in {max_attempts} attempts")


def default_problem() -> Problem:
    """The fixed, hand-made demo problem (used by the ``demo`` command).

    ``[0, 1]^2`` with four triangles and a central box; start ``(0.1, 0.1)`` with covariance
    ``1e-9 I``; target ``[0.85, 0.95]^2``; ``alpha = 0.3`` bits (0.4328 nats), ``W = 1e-3 I``,
    90 % confidence. The diagonal is blocked by the box, so the path has to choose a side, and
    the triangles leave corridors of different widths.
    """
    obstacles = [
        box((0.40, 0.40), (0.60, 0.60)),
        ConvexPolygon([(0.15, 0.32), (0.33, 0.26), (0.26, 0.50)]),
        ConvexPolygon([(0.55, 0.08), (0.80, 0.18), (0.63, 0.30)]),
        ConvexPolygon([(0.72, 0.42), (0.92, 0.52), (0.74, 0.70)]),
        ConvexPolygon([(0.28, 0.74), (0.50, 0.68), (0.44, 0.90)]),
    ]
    return Problem(
        world=World(obstacles, lo=(0.0, 0.0), hi=(1.0, 1.0)),
        start_mean=np.array([0.1, 0.1]),
        start_cov=1e-9 * np.eye(2),
        target=TargetBox((0.85, 0.85), (0.95, 0.95)),
        alpha=alpha_from_bits(0.3),
        W=1e-3 * np.eye(2),
        confidence=0.9,
        name="default",
    )


# ----------------------------------------------------------------------------- narrow passage

_NP_START = (0.1, 0.5)
_NP_TARGET = ((0.85, 0.45), (0.95, 0.55))
_NP_WALL_X = 0.5  # wall centre line


def _narrow_geometry(gap: float, wall_thickness: float, wall_top: float):
    x0 = _NP_WALL_X - 0.5 * wall_thickness
    x1 = _NP_WALL_X + 0.5 * wall_thickness
    lower = ((x0, 0.0), (x1, 0.5 - 0.5 * gap))
    upper = ((x0, 0.5 + 0.5 * gap), (x1, wall_top))
    return x0, x1, lower, upper


def narrow_passage_problem(
    alpha: float = alpha_from_bits(0.3),
    gap: float = 0.035,
    wall_thickness: float = 0.02,
    wall_top: float = 0.63,
) -> Problem:
    """A wall with a narrow gap on the straight route and a wide detour around its top.

    Geometry on ``[0, 1]^2``: start ``x0 = (0.1, 0.5)`` with ``P0 = 1e-9 I``; target box
    ``[0.85, 0.95] x [0.45, 0.55]``; a vertical wall ``x in [0.49, 0.51]`` made of two boxes,
    ``y in [0, 0.4825]`` (touching the bottom boundary) and ``y in [0.5175, 0.63]``, leaving a
    gap of width ``g = 0.035`` at ``y = 0.5``; above the wall a free band ``y in [0.63, 1]``.
    ``W = 1e-3 I``, 90 % confidence, ``chi2 = 4.605``.

    Why ``alpha = 0`` and ``alpha = 0.3`` bits disagree (numbers from
    :func:`narrow_passage_bounds` for the defaults):

    * Without sensing the chi^2 ellipse radius after a distance ``s`` is
      ``sqrt(chi2 * 1e-3 * s) = 0.0679 sqrt(s)``: 0.0424 at the gap entrance (``s = 0.39``),
      more than twice the half gap ``g / 2 = 0.0175``.
    * **Gap route, lower bound.** When the mean is inside the gap, the vertical line through
      it meets both walls at distances ``a + b = g``, so the conditional variance of y given x,
      ``c = 1 / (P^{-1})_22``, must satisfy ``c <= (g/2)^2 / chi2 = 6.65e-5``. Motion adds at
      least ``d w`` to ``c``, and a measurement that takes ``c`` from ``c_prior`` to ``c_post``
      costs at least ``1/2 log(c_prior / c_post)`` nats (chain rule
      ``det P = P11 * c``), so by telescoping any path needs
      ``I_y >= 1/2 log((1e-9 + 0.39e-3) / 6.65e-5) = 0.884`` nats before entering the gap.
      Ending in the target needs ``P11 <= 0.05^2 / chi2 = 5.43e-4`` after at least 0.75 of
      travel: the x-marginal term adds ``I_x >= 1/2 log(0.75e-3 / 5.43e-4) = 0.162`` nats.
      Length ``>= 0.75``, so cost ``>= 0.75 + 0.4328 * 1.046 = 1.203``.
    * **Detour, upper bound.** Fly over the wall with no sensing along
      ``(0.1, 0.5) -> (0.49, 0.68) -> (0.51, 0.685) -> (0.9, 0.5)`` (length 0.882; the
      growing ellipse, radius ``0.0679 sqrt(s)``, clears every wall corner and the boundary)
      and measure once at the target centre down to ``(0.049^2 / chi2) I`` (both axes):
      ``log(0.882e-3 / 5.21e-4) = 0.526`` nats, cost ``0.882 + 0.4328 * 0.526 = 1.109``,
      below the gap route's 1.203 (an 8 % margin). So the optimum with ``alpha = 0.3`` bits
      takes the detour.
    * **alpha = 0.** Information is free, the gap is geometrically open, and the straight
      route (0.75 to the target box) beats the shortest detour around the wall corners
      (0.780, 4 % longer): the optimum goes through the gap. Crossing the 0.02 wall needs
      nodes within about 0.023 of it with a tiny covariance, so RI-RRT* needs on the order
      of 10,000 nodes to find the gap.

    Parameters
    ----------
    alpha : float
        Information weight in cost per nat (default 0.3 bits).
    gap : float
        Gap width (workspace units).
    wall_thickness : float
        Wall thickness along x.
    wall_top : float
        Upper end of the wall; the detour passes above it.

    Returns
    -------
    Problem
        Named ``"narrow-passage"``. Check other parameter choices with
        :func:`narrow_passage_bounds`.
    """
    _, _, lower, upper = _narrow_geometry(gap, wall_thickness, wall_top)
    return Problem(
        world=World([box(*lower), box(*upper)], lo=(0.0, 0.0), hi=(1.0, 1.0)),
        start_mean=np.array(_NP_START),
        start_cov=1e-9 * np.eye(2),
        target=TargetBox(*_NP_TARGET),
        alpha=alpha,
        W=1e-3 * np.eye(2),
        confidence=0.9,
        name="narrow-passage",
    )


def _dist_to_box(pts: np.ndarray, lo, hi) -> np.ndarray:
    gap = np.maximum(np.maximum(np.asarray(lo) - pts, pts - np.asarray(hi)), 0.0)
    return np.hypot(gap[:, 0], gap[:, 1])


def narrow_passage_bounds(
    alpha: float = alpha_from_bits(0.3),
    gap: float = 0.035,
    wall_thickness: float = 0.02,
    wall_top: float = 0.63,
    final_radius: float = 0.049,
    n_samples: int = 400,
) -> Dict[str, Any]:
    """The cost arithmetic behind :func:`narrow_passage_problem` (see its docstring).

    Returns
    -------
    dict
        ``chi2``, ``p_gap`` (largest conditional variance fitting the gap), ``p_target``
        (largest variance fitting the target), ``gap_length_lb`` (0.75), ``gap_info_lb``
        (nats), ``gap_cost_lb``, ``detour_waypoints`` ((4, 2) list), ``detour_length``,
        ``detour_info`` (nats), ``detour_cost_ub`` (a verified feasible no-sensing detour plus
        one final measurement; its growing ellipse is checked against the walls and the
        boundary at ``n_samples`` points), ``shortest_detour_length``
        (geometric, around the wall corners, to the target box) and ``alpha0_gap_wins``
        (``gap_length_lb`` < the geometric detour), ``detour_wins``
        (``detour_cost_ub < gap_cost_lb``: the detour is optimal at this ``alpha``).
    """
    chi2 = chi2_quantile(0.9)
    w = 1e-3
    p0 = 1e-9
    x0, x1, lower, upper = _narrow_geometry(gap, wall_thickness, wall_top)
    start = np.array(_NP_START)
    tlo, thi = (np.array(v) for v in _NP_TARGET)
    tcen = 0.5 * (tlo + thi)
    half_t = 0.5 * float(np.min(thi - tlo))
    p_gap = (0.5 * gap) ** 2 / chi2
    p_target = half_t**2 / chi2
    s_in = x0 - start[0]
    length_lb = tlo[0] - start[0]
    info_y = 0.5 * math.log((p0 + s_in * w) / p_gap)
    info_x = max(0.5 * math.log((p0 + length_lb * w) / p_target), 0.0)
    gap_info = info_y + info_x
    gap_cost = length_lb + alpha * gap_info

    def detour(c1, c2):
        pts = np.array([start, [x0, wall_top + c1], [x1, wall_top + c2], tcen])
        seg = np.hypot(*np.diff(pts, axis=0).T)
        S = np.concatenate([[0.0], np.cumsum(seg)])
        s = np.linspace(0.0, S[-1], n_samples)
        xs = np.stack([np.interp(s, S, pts[:, 0]), np.interp(s, S, pts[:, 1])], axis=1)
        r = np.sqrt(chi2 * (p0 + s * w))
        ok = bool(
            np.all(_dist_to_box(xs, *lower) > r)
            and np.all(_dist_to_box(xs, *upper) > r)
            and np.all(xs - r[:, None] > 0.0)
            and np.all(xs + r[:, None] < 1.0)
        )
        return ok, pts, float(S[-1])

    best = None
    for c1 in np.arange(0.03, 0.15, 0.005):
        for c2 in np.arange(c1, 0.16, 0.005):
            ok, pts, L = detour(c1, c2)
            if ok and (best is None or L < best[1]):
                best = (pts, L)
    if best is None:
        raise RuntimeError("narrow_passage_bounds: no feasible detour found")
    pts, L = best
    p_final = final_radius**2 / chi2
    detour_info = max(math.log((p0 + L * w) / p_final), 0.0)
    detour_cost = L + alpha * detour_info
    corner_a = np.array([x0, wall_top])
    corner_b = np.array([x1, wall_top])
    near_t = np.array([tlo[0], min(max(wall_top, tlo[1]), thi[1])])
    shortest_detour = float(
        np.hypot(*(corner_a - start)) + (x1 - x0) + np.hypot(*(near_t - corner_b))
    )
    return {
        "chi2": chi2,
        "gap": gap,
        "p_gap": p_gap,
        "p_target": p_target,
        "radius_at_gap_no_sensing": math.sqrt(chi2 * (p0 + s_in * w)),
        "gap_length_lb": float(length_lb),
        "gap_info_y_lb": info_y,
        "gap_info_x_lb": info_x,
        "gap_info_lb": gap_info,
        "gap_cost_lb": gap_cost,
        "detour_waypoints": pts.tolist(),
        "detour_length": L,
        "detour_info": detour_info,
        "detour_cost_ub": detour_cost,
        "shortest_detour_length": shortest_detour,
        "alpha0_gap_wins": bool(length_lb < shortest_detour),
        "detour_wins": bool(detour_cost < gap_cost),
    }
