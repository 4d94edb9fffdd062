"""Image encoding of a belief-planning problem and the tube label of its solution path.

Axis convention (read this first)
---------------------------------
Every image in this module is an array ``image[i, j]`` of shape ``(N1, N2)`` on the grid of the
workspace box ``[lo, hi]`` (the unit square ``[0, 1]^2`` by default):

* **array axis 0 is the x index** ``i`` and **array axis 1 is the y index** ``j``;
* ``image[i, j]`` is the value at the workspace point
  ``(x, y) = (lo_x + (hi_x - lo_x) * i / (N1 - 1), lo_y + (hi_y - lo_y) * j / (N2 - 1))``,
  i.e. ``(i / (N1 - 1), j / (N2 - 1))`` on the unit square;
* grid points lie *on* the box corners and edges (``image[0, 0]`` is ``(0, 0)``,
  ``image[N1 - 1, 0]`` is ``(1, 0)``).

This is the ``indexing="ij"`` (matrix) convention of :func:`numpy.meshgrid`, **not** the image
convention of matplotlib's ``imshow`` (row = y). To display an image with x to the right and y up,
use ``plt.imshow(image.T, origin="lower", extent=(lo_x, hi_x, lo_y, hi_y))``.

Channels (:data:`CHANNELS`)
---------------------------
``O``
    obstacle indicator: 1 inside an obstacle or outside the workspace, else 0.
``T``
    Euclidean distance (workspace units) to the axis-aligned target box, 0 inside it.
``I``
    Euclidean distance (workspace units) to the start mean ``x_0``.

Optional channel (:data:`CHANNELS_ALPHA` = O, T, I, A)
``A``
    the information weight ``alpha`` in **bits** (cost per bit of information), constant over
    the image: ``problem.alpha * ln 2`` (``problem.alpha`` is per nat). With it one model can
    serve several information weights; the default models use O, T, I only.

Label
-----
``L = 1`` where the pixel lies inside the chi^2 confidence ellipse of the solution belief at some
point of the path, including the swept, growing ellipses along every edge
(``x(lam) = (1 - lam) x_i + lam x_j``, ``P(lam) = P_i + lam ||x_j - x_i|| W``, ``lam`` in
``[0, 1]``) and the post-measurement ellipse ``P_j`` at every waypoint; else 0. See
:func:`label_tube` for how the sweep is sampled.
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

import numpy as np

from ..belief import alpha_to_bits

__all__ = [
    "GRID_DEFAULT",
    "ENCODING_VERSION",
    "CHANNELS",
    "CHANNELS_ALPHA",
    "channels_for",
    "grid_points",
    "encode_problem",
    "label_tube",
    "ellipse_samples",
    "box_distance",
]

#: Default image resolution ``(N1, N2)`` (x samples, y samples).
GRID_DEFAULT: Tuple[int, int] = (64, 64)

#: Version of the encoding (channels, grid convention, label definition). Bump it whenever an
#: image rendered from the same stored example would change.
ENCODING_VERSION = 1

#: Channel order of :func:`encode_problem` (the default input of the learned method).
CHANNELS = ("O", "T", "I")
#: Channel order with the information-weight channel ``A`` appended.
CHANNELS_ALPHA = ("O", "T", "I", "A")
_KNOWN_CHANNELS = {"/".join(CHANNELS): CHANNELS, "/".join(CHANNELS_ALPHA): CHANNELS_ALPHA}


def channels_for(channels) -> Tuple[str, ...]:
    """Validate a channel set: :data:`CHANNELS`, :data:`CHANNELS_ALPHA`, their ``"O/T/I"``
    spelling, or an input channel count (3 or 4). Returns the tuple."""
    if isinstance(channels, (int, np.integer)) and not isinstance(channels, bool):
        key = {3: CHANNELS, 4: CHANNELS_ALPHA}.get(int(channels))
        if key is None:
            raise ValueError(f"no encoding has {int(channels)} input channels; known: 3 (O/T/I) "
                             "and 4 (O/T/I/A)")
        return key
    try:
        key = channels if isinstance(channels, str) else "/".join(str(c) for c in channels)
    except TypeError:
        key = repr(channels)
    if key not in _KNOWN_CHANNELS:
        raise ValueError(f"unknown channel set {key!r}; known: {sorted(_KNOWN_CHANNELS)}")
    return _KNOWN_CHANNELS[key]

_UNIT_LO = (0.0, 0.0)
_UNIT_HI = (1.0, 1.0)
_MAX_SAMPLES_PER_EDGE = 20000


def _check_shape(shape) -> Tuple[int, int]:
    try:
        n1, n2 = (int(s) for s in shape)
    except (TypeError, ValueError):
        raise ValueError(f"shape must be a pair (N1, N2) of integers, got {shape!r}") from None
    if n1 < 2 or n2 < 2:
        raise ValueError(f"shape must have N1 >= 2 and N2 >= 2, got {(n1, n2)}")
    return n1, n2


def _check_box(lo, hi) -> Tuple[np.ndarray, np.ndarray]:
    lo = np.asarray(lo, dtype=float).reshape(-1)
    hi = np.asarray(hi, dtype=float).reshape(-1)
    if lo.shape != (2,) or hi.shape != (2,) or not np.all(hi > lo):
        raise ValueError(f"need lo < hi componentwise in 2-D, got lo={lo.tolist()}, hi={hi.tolist()}")
    return lo, hi


def _axes(shape, lo, hi) -> Tuple[np.ndarray, np.ndarray]:
    n1, n2 = _check_shape(shape)
    lo, hi = _check_box(lo, hi)
    xs = lo[0] + (hi[0] - lo[0]) * (np.arange(n1) / (n1 - 1))
    ys = lo[1] + (hi[1] - lo[1]) * (np.arange(n2) / (n2 - 1))
    return xs, ys


def grid_points(shape: Sequence[int] = GRID_DEFAULT, lo=_UNIT_LO, hi=_UNIT_HI) -> np.ndarray:
    """Workspace coordinates of the image grid.

    Parameters
    ----------
    shape : (N1, N2)
        Number of grid points along x (array axis 0) and along y (array axis 1).
    lo, hi : array-like of shape (2,), default ``(0, 0)`` and ``(1, 1)``
        Corners of the workspace box the grid spans (workspace units).

    Returns
    -------
    points : ndarray of shape (N1, N2, 2), float64
        ``points[i, j] = (x_i, y_j)`` with ``x_i = lo_x + (hi_x - lo_x) i / (N1 - 1)`` and
        ``y_j = lo_y + (hi_y - lo_y) j / (N2 - 1)``: axis 0 is x, axis 1 is y (see the module
        docstring). ``points.reshape(-1, 2)`` lists them in C order (``j`` fastest).
    """
    xs, ys = _axes(shape, lo, hi)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    return np.stack([X, Y], axis=-1)


def _world_box(world) -> Tuple[np.ndarray, np.ndarray]:
    lo = getattr(world, "lo", None)
    hi = getattr(world, "hi", None)
    if lo is None or hi is None:
        return np.array(_UNIT_LO), np.array(_UNIT_HI)
    return _check_box(lo, hi)


def box_distance(points: np.ndarray, lo, hi) -> np.ndarray:
    """Euclidean distance from each point to the closed axis-aligned box ``[lo, hi]``.

    Parameters
    ----------
    points : ndarray of shape (..., 2)
    lo, hi : array-like of shape (2,)

    Returns
    -------
    ndarray of shape (...,), float64; 0 inside the box.
    """
    p = np.asarray(points, dtype=float)
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return np.hypot(gap[..., 0], gap[..., 1])


def encode_problem(problem, shape: Sequence[int] = GRID_DEFAULT, lo=None, hi=None,
                   channels=CHANNELS) -> np.ndarray:
    """Render the O/T/I (or O/T/I/A) input image of a problem.

    Parameters
    ----------
    problem : Problem
        Uses ``problem.world.contains_points`` (obstacle or outside-workspace test),
        ``problem.target.lo`` / ``problem.target.hi`` (target box corners) and
        ``problem.start_mean``.
    shape : (N1, N2), default :data:`GRID_DEFAULT`
        Grid size; axis 0 is x, axis 1 is y.
    lo, hi : array-like of shape (2,), optional
        Box the grid spans; defaults to the world's ``lo``/``hi`` (the unit square for the
        literature scenes).
    channels : default :data:`CHANNELS`
        :data:`CHANNELS_ALPHA` appends ``A`` (``problem.alpha`` in bits; needs
        ``problem.alpha``), see :func:`channels_for` for the accepted spellings.

    Returns
    -------
    image : ndarray of shape (C, N1, N2), float32
        Channels ``O`` (0/1 obstacle indicator), ``T`` (distance to the target box, workspace
        units, 0 inside), ``I`` (distance to the start mean, workspace units) and, with
        :data:`CHANNELS_ALPHA`, ``A``; ``image[:, i, j]`` belongs to the grid point
        ``(x_i, y_j)``.
    """
    channels = channels_for(channels)
    n1, n2 = _check_shape(shape)
    if lo is None or hi is None:
        wlo, whi = _world_box(problem.world)
        lo = wlo if lo is None else lo
        hi = whi if hi is None else hi
    pts = grid_points((n1, n2), lo, hi).reshape(-1, 2)
    out = np.empty((len(channels), n1, n2), dtype=np.float32)
    occ = np.asarray(problem.world.contains_points(pts), dtype=bool).reshape(n1, n2)
    out[0] = occ
    target = problem.target
    out[1] = box_distance(pts, target.lo, target.hi).reshape(n1, n2)
    x0 = np.asarray(problem.start_mean, dtype=float).reshape(2)
    out[2] = np.hypot(pts[:, 0] - x0[0], pts[:, 1] - x0[1]).reshape(n1, n2)
    if len(channels) == 4:
        alpha = float(getattr(problem, "alpha", float("nan")))
        if not (math.isfinite(alpha) and alpha >= 0.0):
            raise ValueError(f"channel A needs problem.alpha >= 0 (per nat), got {alpha!r}")
        out[3] = alpha_to_bits(alpha)
    return out


def _min_eig(p3: np.ndarray) -> np.ndarray:
    a, b, c = p3[..., 0], p3[..., 1], p3[..., 2]
    return 0.5 * (a + c) - np.sqrt((0.5 * (a - c)) ** 2 + b * b)


def ellipse_samples(means, covs3, chi2: float, W3, min_radius: float = 0.0):
    """Beliefs whose chi^2 ellipses cover the path tube: waypoints plus samples along edges.

    Along edge ``k`` (``x_k -> x_{k+1}``, length ``d``) the covariance grows as
    ``P(s) = P_k + s W`` with the distance ``s = lam d``. The samples are placed so that the
    distance between consecutive centres never exceeds **half the minor semi-axis** of the
    earlier ellipse, so consecutive ellipses overlap deeply and their union follows the
    continuous sweep to within a few percent of the local ellipse size. The minor semi-axis at
    distance ``s`` is at least ``c' u(s)`` with ``u(s) = sqrt(mu_0 + s omega)``,
    ``mu_0 = lambda_min(P_k)``, ``omega = lambda_min(W)`` (Weyl) and ``c' = sqrt(chi2)``. The
    samples are spaced uniformly in ``u`` with step ``du = sqrt(u_0^2 + omega c u_0) - u_0``
    (``c = c' / 2``); then ``s_{k+1} - s_k = du (2 u_k + du) / omega <= c u_k`` holds at every
    sample because the admissible step grows with ``u``. This needs about a hundred samples per
    edge even when ``P_k`` is tiny (``1e-9 I``), far fewer where the ellipses are large. The
    mid-belief ``lam = 1/2``, the arrival prior ``lam = 1`` and the post-measurement waypoint
    beliefs ``(x_k, P_k)`` are always included.

    Parameters
    ----------
    means : array-like of shape (n, 2)
        Waypoint means (workspace units), ``n >= 1``.
    covs3 : array-like of shape (n, 3)
        Packed waypoint covariances ``(P11, P12, P22)`` (units squared).
    chi2 : float
        Squared Mahalanobis radius of the confidence ellipse.
    W3 : array-like of shape (3,) or (2, 2)
        Process-noise rate per unit distance (units squared per unit).
    min_radius : float, default 0
        If positive, every covariance is inflated by ``min_radius**2 / chi2 * I`` so that no
        ellipse is thinner than ``min_radius`` (workspace units); e.g. half a pixel keeps the
        tube connected where the covariance is far below the pixel size.

    Returns
    -------
    centers : ndarray of shape (K, 2)
    covs : ndarray of shape (K, 3)
        Packed covariances (inflated by ``min_radius`` when given).
    """
    X = np.asarray(means, dtype=float)
    P = np.asarray(covs3, dtype=float)
    if X.ndim != 2 or X.shape[1] != 2 or X.shape[0] < 1:
        raise ValueError(f"means must have shape (n, 2) with n >= 1, got {X.shape}")
    if P.shape != (X.shape[0], 3):
        raise ValueError(f"covs3 must have shape ({X.shape[0]}, 3) to match means, got {P.shape}")
    W = np.asarray(W3, dtype=float)
    if W.shape == (2, 2):
        W = np.array([W[0, 0], 0.5 * (W[0, 1] + W[1, 0]), W[1, 1]])
    if W.shape != (3,):
        raise ValueError(f"W3 must be packed (3,) or a (2, 2) matrix, got shape {W.shape}")
    chi2 = float(chi2)
    if not chi2 > 0.0:
        raise ValueError(f"chi2 must be positive, got {chi2!r}")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(P))):
        raise ValueError("means and covs3 must be finite")
    infl = (float(min_radius) ** 2 / chi2) if min_radius > 0.0 else 0.0
    if infl:
        P = P + np.array([infl, 0.0, infl])
    n = X.shape[0]
    if n == 1:
        return X.copy(), P.copy()
    dxy = X[1:] - X[:-1]
    d = np.hypot(dxy[:, 0], dxy[:, 1])
    mu0 = np.maximum(_min_eig(P[:-1]), 0.0)
    omega = max(float(_min_eig(W)), 0.0)
    u0 = np.sqrt(mu0)
    u1 = np.sqrt(mu0 + d * omega)
    half = 0.5 * np.sqrt(chi2)
    # number of steps (u1 - u0) / du, written stably for omega -> 0:
    #   d (sqrt(u0^2 + omega c u0) + u0) / ((u1 + u0) c u0)
    with np.errstate(divide="ignore", invalid="ignore"):
        n_steps = d * (np.sqrt(u0 * u0 + omega * half * u0) + u0) / ((u1 + u0) * half * u0)
    n_steps = np.where(np.isfinite(n_steps), np.ceil(n_steps * (1.0 + 1e-12)), _MAX_SAMPLES_PER_EDGE)
    n_steps = np.clip(n_steps, 1, _MAX_SAMPLES_PER_EDGE).astype(np.int64)
    # Per-edge parameter t_k = k / n_k, k = 0..n_k, plus t = 1/2 (mid-belief) on every edge.
    counts = n_steps + 2
    edge = np.repeat(np.arange(n - 1), counts)
    starts = np.cumsum(counts) - counts
    k = np.arange(edge.size) - starts[edge]
    t = k / n_steps[edge]
    t = np.where(k == counts[edge] - 1, 0.5, t)  # the extra sample of each edge is the midpoint
    # sqrt(mu0 + s omega) linear in t  =>  s = t d (2 u0 + t (u1 - u0)) / (u0 + u1)
    ue0, ue1, de = u0[edge], u1[edge], d[edge]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(ue0 + ue1 > 0.0, t * de * (2.0 * ue0 + t * (ue1 - ue0)) / (ue0 + ue1), t * de)
    s_mid = 0.5 * de
    s = np.where(k == counts[edge] - 1, s_mid, s)
    lam = np.where(de > 0.0, s / np.where(de > 0.0, de, 1.0), 0.0)
    centers = X[:-1][edge] + lam[:, None] * dxy[edge]
    covs = P[:-1][edge] + s[:, None] * W[None, :]
    # Post-measurement waypoint beliefs (x_k, P_k) for k >= 1 (k = 0 is the t = 0 sample).
    centers = np.concatenate([centers, X[1:]], axis=0)
    covs = np.concatenate([covs, P[1:]], axis=0)
    return centers, covs


def _rasterize_ellipses(centers, covs, chi2, shape, lo, hi) -> np.ndarray:
    """Boolean ``(N1, N2)`` union of chi^2 ellipses, each evaluated on its bounding box only."""
    n1, n2 = _check_shape(shape)
    lo, hi = _check_box(lo, hi)
    out = np.zeros((n1, n2), dtype=bool)
    if centers.shape[0] == 0:
        return out
    sx = (n1 - 1) / (hi[0] - lo[0])  # pixels per workspace unit along x
    sy = (n2 - 1) / (hi[1] - lo[1])
    a, b, c = covs[:, 0], covs[:, 1], covs[:, 2]
    det = a * c - b * b
    ok = (a > 0.0) & (det > 0.0)
    hx = np.sqrt(chi2 * np.maximum(a, 0.0))  # exact half-extent of the ellipse along x
    hy = np.sqrt(chi2 * np.maximum(c, 0.0))
    # Pixel index ranges of the bounding boxes (centres in pixel units).
    ci = (centers[:, 0] - lo[0]) * sx
    cj = (centers[:, 1] - lo[1]) * sy
    i0 = np.maximum(np.ceil(ci - hx * sx), 0).astype(np.int64)
    i1 = np.minimum(np.floor(ci + hx * sx), n1 - 1).astype(np.int64)
    j0 = np.maximum(np.ceil(cj - hy * sy), 0).astype(np.int64)
    j1 = np.minimum(np.floor(cj + hy * sy), n2 - 1).astype(np.int64)
    ni = i1 - i0 + 1
    nj = j1 - j0 + 1
    keep = ok & (ni > 0) & (nj > 0)
    if not np.any(keep):
        return out
    idx = np.nonzero(keep)[0]
    # Bucket by power-of-two box size so padding wastes at most 4x, one vector pass per bucket.
    bi = 1 << np.ceil(np.log2(ni[idx])).astype(np.int64)
    bj = 1 << np.ceil(np.log2(nj[idx])).astype(np.int64)
    key = bi * (1 << 20) + bj
    inv_a = c / np.where(ok, det, 1.0)  # P^{-1} = [[c, -b], [-b, a]] / det
    inv_b = -b / np.where(ok, det, 1.0)
    inv_c = a / np.where(ok, det, 1.0)
    for kv in np.unique(key):
        sel = idx[key == kv]
        wi = int(kv >> 20)
        wj = int(kv & ((1 << 20) - 1))
        I = i0[sel, None] + np.arange(wi)[None, :]  # (G, wi)
        J = j0[sel, None] + np.arange(wj)[None, :]  # (G, wj)
        mI = I <= i1[sel, None]
        mJ = J <= j1[sel, None]
        dx = (lo[0] + I / sx) - centers[sel, 0, None]  # workspace units
        dy = (lo[1] + J / sy) - centers[sel, 1, None]
        q = (
            inv_a[sel, None, None] * (dx * dx)[:, :, None]
            + 2.0 * inv_b[sel, None, None] * dx[:, :, None] * dy[:, None, :]
            + inv_c[sel, None, None] * (dy * dy)[:, None, :]
        )
        inside = (q <= chi2) & mI[:, :, None] & mJ[:, None, :]
        g, ii, jj = np.nonzero(inside)
        out[I[g, ii], J[g, jj]] = True
    return out


def label_tube(
    means,
    covs3,
    chi2: float,
    W3,
    shape: Sequence[int] = GRID_DEFAULT,
    lo=_UNIT_LO,
    hi=_UNIT_HI,
    min_radius: float = 0.0,
) -> np.ndarray:
    """Rasterise the tube swept by the path's chi^2 confidence ellipses.

    A pixel ``(i, j)`` (the point ``(x_i, y_j)``, axis 0 = x, see the module docstring) is 1
    when ``(p - x)^T P^{-1} (p - x) <= chi2`` for some belief ``(x, P)`` of the path: the
    waypoint beliefs and the growing beliefs ``(x(lam), P_k + lam d_k W)`` along every edge,
    sampled by :func:`ellipse_samples` (consecutive centres at most half a minor semi-axis
    apart, plus every edge's mid-belief and arrival prior). Each ellipse is evaluated only on
    the pixels of its bounding box, in a few vectorised passes.

    Parameters
    ----------
    means : array-like of shape (n, 2)
        Waypoint means of the solution path (workspace units).
    covs3 : array-like of shape (n, 3)
        Packed waypoint covariances ``(P11, P12, P22)`` after each measurement (units^2).
    chi2 : float
        Squared Mahalanobis radius (``Problem.chi2``; 4.605 for 90 % in 2-D).
    W3 : array-like of shape (3,) or (2, 2)
        Process noise per unit distance.
    shape : (N1, N2), default :data:`GRID_DEFAULT`
    lo, hi : array-like of shape (2,), default the unit square
        Box the grid spans (must match the one used for :func:`encode_problem`).
    min_radius : float, default 0
        Optional floor on the ellipse size (workspace units), see :func:`ellipse_samples`.
        The default 0 is the exact label definition.

    Returns
    -------
    label : ndarray of shape (N1, N2), float32 with values in {0, 1}
    """
    centers, covs = ellipse_samples(means, covs3, chi2, W3, min_radius=min_radius)
    return _rasterize_ellipses(centers, covs, float(chi2), shape, lo, hi).astype(np.float32)
