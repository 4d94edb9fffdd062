"""The minimum-sensing cost ``D(b_i -> b_j) = ||dx|| + alpha * D_info`` as an OMPL objective.

``alpha`` is in cost units per **nat** (see :func:`~ompl_belief.belief.alpha_from_bits`).
The cost is asymmetric, so :meth:`MinimumSensingObjective.isSymmetric` returns ``False`` and
OMPL's RRT* evaluates rewiring costs in the right direction.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from ._ompl import ob
from .belief import check_covariance, edge_cost_scalar, pack
from .space import read_state

__all__ = ["MinimumSensingObjective", "cost_to_go_lower_bound", "cost_to_go_lower_bound_scalar"]


def cost_to_go_lower_bound(X, P3, target, chi2: float, alpha: float, W3) -> np.ndarray:
    """Admissible lower bound on the cost from beliefs ``(X, P3)`` to any belief in ``target``.

    Distance to the box plus ``alpha`` times the information any final measurement needs:
    the arrival variance along x (y) is at least ``P11 + d W11`` and must end at or below
    ``(half box width)^2 / chi2``; a 1-D projection never carries more information than the
    whole belief, so ``D_info >= 1/2 log(ratio)``. With ``target.max_cov_eig`` the largest
    eigenvalue gives a third such bound.

    Parameters
    ----------
    X : (n, 2) array; P3 : (n, 3) packed covariances; target : TargetBox.

    Returns
    -------
    (n,) array of costs.
    """
    X = np.atleast_2d(np.asarray(X, dtype=float))
    P3 = np.atleast_2d(np.asarray(P3, dtype=float))
    lo = np.asarray(target.lo, dtype=float)
    hi = np.asarray(target.hi, dtype=float)
    gap = np.maximum(np.maximum(lo - X, X - hi), 0.0)
    d = np.hypot(gap[:, 0], gap[:, 1])
    if alpha == 0.0:
        return d
    half = 0.5 * (hi - lo)
    v11 = P3[:, 0] + d * W3[0]
    v22 = P3[:, 2] + d * W3[2]
    bound = np.maximum(np.log(np.maximum(v11 * chi2 / half[0] ** 2, 1.0)),
                       np.log(np.maximum(v22 * chi2 / half[1] ** 2, 1.0)))
    max_eig = getattr(target, "max_cov_eig", None)
    if max_eig is not None:
        a = v11
        c = v22
        b = P3[:, 1] + d * W3[1]
        lam = 0.5 * (a + c) + np.sqrt((0.5 * (a - c)) ** 2 + b * b)
        bound = np.maximum(bound, np.log(np.maximum(lam / max_eig, 1.0)))
    return d + alpha * 0.5 * bound


def cost_to_go_lower_bound_scalar(x, p, lo, hi, max_eig, chi2: float, alpha: float, W3) -> float:
    """Plain-float fast path of :func:`cost_to_go_lower_bound` for one belief; ``lo``/``hi``
    the target box corners, ``max_eig`` its eigenvalue bound or ``None``."""
    gx = max(lo[0] - x[0], x[0] - hi[0], 0.0)
    gy = max(lo[1] - x[1], x[1] - hi[1], 0.0)
    d = math.hypot(gx, gy)
    if alpha == 0.0:
        return d
    v11 = p[0] + d * W3[0]
    v22 = p[2] + d * W3[2]
    hx = 0.5 * (hi[0] - lo[0])
    hy = 0.5 * (hi[1] - lo[1])
    ratio = max(v11 * chi2 / (hx * hx), v22 * chi2 / (hy * hy), 1.0)
    if max_eig is not None:
        v12 = p[1] + d * W3[1]
        lam = 0.5 * (v11 + v22) + math.sqrt((0.5 * (v11 - v22)) ** 2 + v12 * v12)
        ratio = max(ratio, lam / max_eig)
    return d + alpha * 0.5 * math.log(ratio)


class MinimumSensingObjective(ob.OptimizationObjective):
    """Path length plus ``alpha`` times the information gathered (nats).

    Parameters
    ----------
    si : ob.SpaceInformation over a :class:`~ompl_belief.space.BeliefStateSpace`.
    alpha : float
        Information weight, cost units per nat, ``>= 0``.
    W : (2, 2) array-like
        Process-noise covariance added per unit distance travelled.
    target : TargetBox, optional
        Enables the admissible :meth:`costToGo` heuristic towards the target.
    chi2 : float, optional
        Chi-square level of the target containment (needed with ``target``).
    """

    def __init__(self, si, alpha: float, W, target=None, chi2: Optional[float] = None):
        super().__init__(si)
        alpha = float(alpha)
        if not math.isfinite(alpha) or alpha < 0.0:
            raise ValueError(f"alpha must be a finite number >= 0 (cost per nat), got {alpha!r}")
        self.alpha = alpha
        self.W3 = tuple(float(v) for v in pack(check_covariance(W, "W")))
        if target is not None and chi2 is None:
            raise ValueError("chi2 is required together with target (the containment level)")
        self.target = target
        self.chi2 = chi2

    def edge_cost(self, s1, s2) -> float:
        """``D(b1 -> b2)`` as a float."""
        a = read_state(s1)
        b = read_state(s2)
        return edge_cost_scalar(a, a[2:], b, b[2:], self.alpha, self.W3)

    def stateCost(self, state):
        return ob.Cost(0.0)

    def motionCost(self, s1, s2):
        return ob.Cost(self.edge_cost(s1, s2))

    def motionCostHeuristic(self, s1, s2):
        # In free space D itself is the optimal cost between two beliefs (triangle inequality),
        # so it is an admissible heuristic.
        return ob.Cost(self.edge_cost(s1, s2))

    def costToGo(self, state, goal):
        if self.target is None:
            return ob.Cost(0.0)
        s = read_state(state)
        t = self.target
        return ob.Cost(cost_to_go_lower_bound_scalar(s[:2], s[2:], t.lo, t.hi, t.max_cov_eig,
                                                     self.chi2, self.alpha, self.W3))

    def isSymmetric(self) -> bool:
        return False
