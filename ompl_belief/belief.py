"""Gaussian belief math for 2-D minimum-sensing navigation.

Conventions
-----------
* A belief is ``b = (x, P)``: ``x`` the nominal position (workspace units, e.g. metres),
  ``P`` its 2x2 covariance (units squared).
* Covariances in batches are *packed* as ``(..., 3)`` arrays ``(P11, P12, P22)``; the scalar
  fast paths take and return plain float triples ``(a, b, c)`` for the same entries.
* Process noise grows with distance travelled: along a straight edge of length ``d`` the
  covariance grows from ``P_i`` to the arrival prior ``Phat_j = P_i + d W``.
* Information is measured in **nats** (natural log). A weight given in bits per unit cost
  converts with :func:`alpha_from_bits` (``alpha_nats = alpha_bits / ln 2``).
* Edge cost ``D(b_i -> b_j) = ||x_j - x_i|| + alpha * D_info(Phat_j, P_j)`` with the closed
  form ``D_info = 1/2 sum_k log max(1, sigma_k)``, ``sigma_k`` the generalised eigenvalues of
  ``(Phat_j, P_j)`` (eigenvalues of ``P_j^{-1/2} Phat_j P_j^{-1/2}``).
"""

from __future__ import annotations

import math
from typing import Tuple

import numpy as np

Cov3 = Tuple[float, float, float]

__all__ = [
    "alpha_from_bits",
    "alpha_to_bits",
    "chi2_quantile",
    "pack",
    "unpack",
    "check_vector2",
    "check_covariance",
    "propagate",
    "generalized_eigenvalues",
    "info_gain",
    "info_gain_scalar",
    "edge_cost",
    "edge_cost_scalar",
    "lossless_refinement",
    "lossless_refinement_scalar",
    "cov_from_axes",
    "ellipse_axes",
    "steering_distance",
]


def alpha_from_bits(alpha_bits: float) -> float:
    """Convert an information weight from cost-per-bit to the package's cost-per-nat."""
    return float(alpha_bits) / math.log(2.0)


def alpha_to_bits(alpha_nats: float) -> float:
    """Convert an information weight from cost-per-nat to cost-per-bit."""
    return float(alpha_nats) * math.log(2.0)


def _chi2_cdf(x: float, dim: int) -> float:
    if dim == 1:
        return math.erf(math.sqrt(x / 2.0))
    if dim == 2:
        return 1.0 - math.exp(-x / 2.0)
    if dim == 3:
        return math.erf(math.sqrt(x / 2.0)) - math.sqrt(2.0 * x / math.pi) * math.exp(-x / 2.0)
    raise ValueError(f"dim must be 1, 2 or 3, got {dim}")


def chi2_quantile(confidence: float, dim: int = 2) -> float:
    """Chi-square quantile: the squared Mahalanobis radius holding ``confidence`` of the mass.

    ``chi2_quantile(0.9) == 4.605...`` for ``dim = 2`` (closed form ``-2 ln(1 - p)``); ``dim``
    1 and 3 are solved by bisection on the closed-form CDF.
    """
    p = float(confidence)
    if not (0.0 < p < 1.0) or math.isnan(p):
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    if dim == 2:
        return -2.0 * math.log1p(-p)
    lo, hi = 0.0, 1.0
    while _chi2_cdf(hi, dim) < p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _chi2_cdf(mid, dim) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def pack(P: np.ndarray) -> np.ndarray:
    """``(..., 2, 2)`` symmetric matrices -> packed ``(..., 3)`` ``(P11, P12, P22)``."""
    P = np.asarray(P, dtype=float)
    return np.stack([P[..., 0, 0], 0.5 * (P[..., 0, 1] + P[..., 1, 0]), P[..., 1, 1]], axis=-1)


def unpack(p3: np.ndarray) -> np.ndarray:
    """Packed ``(..., 3)`` -> ``(..., 2, 2)`` symmetric matrices."""
    p3 = np.asarray(p3, dtype=float)
    return np.stack(
        [np.stack([p3[..., 0], p3[..., 1]], -1), np.stack([p3[..., 1], p3[..., 2]], -1)], -2
    )


def check_vector2(value, name: str) -> np.ndarray:
    """Validate a 2-vector (a position) and return it as a float ``(2,)`` array.

    Raises ``ValueError`` naming ``name`` when ``value`` is not two finite numbers.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair of numbers [x, y], got {value!r}") from None
    if arr.shape != (2,):
        raise ValueError(f"{name} must be a pair of numbers [x, y], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinity (must be finite): {arr.tolist()}")
    return arr


def check_covariance(P, name: str = "covariance", rtol: float = 1e-9) -> np.ndarray:
    """Validate one 2x2 covariance and return it as a float ``(2, 2)`` array.

    Raises ``ValueError`` naming ``name`` when the value is not a finite, symmetric, positive
    definite 2x2 matrix (a packed triple ``(P11, P12, P22)`` is accepted too).
    """
    arr = np.asarray(P, dtype=float)
    if arr.shape == (3,):
        arr = unpack(arr)
    if arr.shape != (2, 2):
        raise ValueError(
            f"{name} must be a 2x2 matrix or a packed (P11, P12, P22) triple, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinity: {arr.tolist()}")
    scale = max(float(np.max(np.abs(arr))), 1e-300)
    if abs(arr[0, 1] - arr[1, 0]) > rtol * scale:
        raise ValueError(
            f"{name} is not symmetric: P12={float(arr[0, 1])!r} but P21={float(arr[1, 0])!r}; "
            "pass (P + P.T) / 2 if the asymmetry is round-off"
        )
    a, b, c = arr[0, 0], arr[0, 1], arr[1, 1]
    if not (a > 0.0 and a * c - b * b > 0.0):
        eig = np.linalg.eigvalsh(arr)
        raise ValueError(
            f"{name} is not positive definite (eigenvalues {eig.tolist()}); every covariance "
            "needs strictly positive eigenvalues, e.g. use 1e-9 * I for a nearly exact position"
        )
    return np.array([[a, b], [b, c]])


def propagate(p3: np.ndarray, dist, W3) -> np.ndarray:
    """Arrival prior ``P + dist * W`` (packed, broadcasting over batches)."""
    return np.asarray(p3, dtype=float) + np.asarray(dist, dtype=float)[..., None] * np.asarray(
        W3, dtype=float
    )


def generalized_eigenvalues(prior3: np.ndarray, post3: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Eigenvalues ``(s_max, s_min)`` of ``post^{-1/2} prior post^{-1/2}``, batched.

    Solves ``det(prior - s post) = 0`` in closed form; the smaller root is taken as
    ``det(prior) / (det(post) s_max)`` to avoid cancellation.
    """
    A = np.asarray(prior3, dtype=float)
    B = np.asarray(post3, dtype=float)
    det_a = A[..., 0] * A[..., 2] - A[..., 1] ** 2
    det_b = B[..., 0] * B[..., 2] - B[..., 1] ** 2
    t = A[..., 0] * B[..., 2] + A[..., 2] * B[..., 0] - 2.0 * A[..., 1] * B[..., 1]
    disc = np.sqrt(np.maximum(t * t - 4.0 * det_a * det_b, 0.0))
    s_max = (t + disc) / (2.0 * det_b)
    s_min = det_a / (det_b * s_max)
    return s_max, s_min


def info_gain(prior3: np.ndarray, post3: np.ndarray) -> np.ndarray:
    """``D_info(prior -> post)`` in nats, batched over packed covariances.

    The information a measurement must deliver to bring the arrival prior ``prior`` down to
    (at most) ``post``: ``1/2 sum log max(1, sigma_k)``. Zero when ``post >= prior``.
    """
    s_max, s_min = generalized_eigenvalues(prior3, post3)
    return 0.5 * (np.log(np.maximum(s_max, 1.0)) + np.log(np.maximum(s_min, 1.0)))


def info_gain_scalar(prior: Cov3, post: Cov3) -> float:
    """Scalar fast path of :func:`info_gain` on float triples (no numpy)."""
    a0, a1, a2 = prior
    b0, b1, b2 = post
    det_a = a0 * a2 - a1 * a1
    det_b = b0 * b2 - b1 * b1
    t = a0 * b2 + a2 * b0 - 2.0 * a1 * b1
    disc = t * t - 4.0 * det_a * det_b
    s_max = (t + math.sqrt(disc if disc > 0.0 else 0.0)) / (2.0 * det_b)
    s_min = det_a / (det_b * s_max)
    g = 0.0
    if s_max > 1.0:
        g += math.log(s_max)
    if s_min > 1.0:
        g += math.log(s_min)
    return 0.5 * g


def edge_cost(x_from, p_from, x_to, p_to, alpha: float, W3) -> np.ndarray:
    """Batched edge cost ``D(b_from -> b_to) = ||dx|| + alpha * D_info`` (asymmetric)."""
    x_from = np.asarray(x_from, dtype=float)
    x_to = np.asarray(x_to, dtype=float)
    dist = np.hypot(x_to[..., 0] - x_from[..., 0], x_to[..., 1] - x_from[..., 1])
    if alpha == 0.0:
        return dist
    prior = propagate(p_from, dist, W3)
    return dist + alpha * info_gain(prior, np.asarray(p_to, dtype=float))


def edge_cost_scalar(x_from, p_from: Cov3, x_to, p_to: Cov3, alpha: float, W3: Cov3) -> float:
    """Scalar fast path of :func:`edge_cost` on plain floats."""
    d = math.hypot(x_to[0] - x_from[0], x_to[1] - x_from[1])
    if alpha == 0.0:
        return d
    prior = (p_from[0] + d * W3[0], p_from[1] + d * W3[1], p_from[2] + d * W3[2])
    return d + alpha * info_gain_scalar(prior, p_to)


def lossless_refinement_scalar(prior: Cov3, post: Cov3) -> Cov3:
    """``Q*``: the smallest covariance below both ``prior`` and ``post`` with the same
    ``D_info(prior -> Q*) = D_info(prior -> post)``.

    With ``post = L L^T`` and ``M = L^{-1} prior L^{-T}``: ``Q* = L min(M, I) L^T`` (the
    matrix function ``min(., 1)`` applied to ``M``; independent of the choice of ``L``).
    """
    a0, a1, a2 = prior
    b0, b1, b2 = post
    # Cholesky of post: L = [[l00, 0], [l10, l11]].
    l00 = math.sqrt(b0)
    l10 = b1 / l00
    l11 = math.sqrt(max(b2 - l10 * l10, 0.0))
    # M = L^{-1} prior L^{-T}; L^{-1} = [[1/l00, 0], [-l10/(l00 l11), 1/l11]].
    i00 = 1.0 / l00
    i10 = -l10 / (l00 * l11)
    i11 = 1.0 / l11
    m00 = i00 * i00 * a0
    m01 = i00 * (i10 * a0 + i11 * a1)
    m11 = i10 * i10 * a0 + 2.0 * i10 * i11 * a1 + i11 * i11 * a2
    tr = m00 + m11
    disc = math.sqrt(max((m00 - m11) ** 2 + 4.0 * m01 * m01, 0.0))
    s1 = 0.5 * (tr + disc)
    s2 = 0.5 * (tr - disc)
    if s1 <= 1.0:  # post >= prior: Q* = prior
        return (a0, a1, a2)
    if s2 >= 1.0:  # prior >= post: Q* = post
        return (b0, b1, b2)
    # Sylvester: f(M) = f(s2) I + (f(s1) - f(s2)) / (s1 - s2) (M - s2 I), f = min(., 1).
    k = (1.0 - s2) / (s1 - s2)
    f00 = s2 + k * (m00 - s2)
    f01 = k * m01
    f11 = s2 + k * (m11 - s2)
    # Q = L F L^T
    q00 = l00 * l00 * f00
    q01 = l00 * (l10 * f00 + l11 * f01)
    q11 = l10 * l10 * f00 + 2.0 * l10 * l11 * f01 + l11 * l11 * f11
    return (q00, q01, q11)


def lossless_refinement(prior3: np.ndarray, post3: np.ndarray) -> np.ndarray:
    """Batched :func:`lossless_refinement_scalar` on packed arrays."""
    A = np.asarray(prior3, dtype=float)
    B = np.asarray(post3, dtype=float)
    A, B = np.broadcast_arrays(A, B)
    out = np.empty(A.shape, dtype=float)
    flat_a = A.reshape(-1, 3)
    flat_b = B.reshape(-1, 3)
    flat_o = out.reshape(-1, 3)
    for i in range(flat_a.shape[0]):
        flat_o[i] = lossless_refinement_scalar(tuple(flat_a[i]), tuple(flat_b[i]))
    return out


def cov_from_axes(l1, l2, c, s):
    """Packed covariance ``R diag(l1, l2) R^T`` for a rotation with ``cos = c``, ``sin = s``;
    plain arithmetic, so floats and numpy arrays both work."""
    return (l1 * c * c + l2 * s * s, (l1 - l2) * c * s, l1 * s * s + l2 * c * c)


def ellipse_axes(p3, chi2: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Semi-axes ``(major, minor)`` and orientation (radians, of the major axis) of the chi^2
    ellipse ``{y : (y - x)^T P^{-1} (y - x) <= chi2}``, batched over packed covariances."""
    p3 = np.asarray(p3, dtype=float)
    a, b, c = p3[..., 0], p3[..., 1], p3[..., 2]
    half_tr = 0.5 * (a + c)
    r = np.sqrt((0.5 * (a - c)) ** 2 + b * b)
    lam1 = half_tr + r
    lam2 = np.maximum(half_tr - r, 0.0)
    angle = 0.5 * np.arctan2(2.0 * b, a - c)
    return np.sqrt(chi2 * lam1), np.sqrt(chi2 * lam2), angle


def steering_distance(x, p3, X, P3) -> np.ndarray:
    """Symmetric steering metric ``||x - x'|| + ||P - P'||_F`` (a true metric), batched.

    Used for nearest neighbours and steering only; never as the planning cost.
    """
    x = np.asarray(x, dtype=float)
    X = np.asarray(X, dtype=float)
    p3 = np.asarray(p3, dtype=float)
    P3 = np.asarray(P3, dtype=float)
    dx = np.hypot(X[..., 0] - x[..., 0], X[..., 1] - x[..., 1])
    d0 = P3[..., 0] - p3[..., 0]
    d1 = P3[..., 1] - p3[..., 1]
    d2 = P3[..., 2] - p3[..., 2]
    return dx + np.sqrt(d0 * d0 + 2.0 * d1 * d1 + d2 * d2)
