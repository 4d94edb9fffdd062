"""OMPL state validity checker and motion validator for Gaussian beliefs.

States are 5 reals ``(x, y, P11, P12, P22)`` (e.g. an ``ob.RealVectorStateSpace(5)`` or a
subclass). OMPL keeps raw pointers to these objects: keep a Python reference to every checker
and validator for as long as the ``SpaceInformation`` is used (e.g. store them on the object
that owns the ``si``).
"""

from __future__ import annotations

import math

from ._ompl import ob
from .space import read_state
from .world import World, _check_w3

__all__ = ["BeliefValidityChecker", "BeliefMotionValidator"]


def _spd_finite(x0, x1, a, b, c) -> bool:
    return math.isfinite(x0 + x1 + a + b + c) and a > 0.0 and a * c - b * b > 0.0


def _belief_valid(world: World, chi2: float, x0, x1, a, b, c) -> bool:
    """Finite SPD covariance and a clear chi2 ellipse: FCL broad phase (obstacles whose
    geometry touches the ellipse's bounding box), then the exact narrow phase on those.

    FCL's own ellipsoid answer is not used as the verdict: its GJK tolerance accepts ellipses
    overlapping an obstacle within about 1e-5 relative scale (measured in tests/test_world.py).
    """
    if not _spd_finite(x0, x1, a, b, c):
        return False
    hx = math.sqrt(chi2 * a)
    hy = math.sqrt(chi2 * c)
    cand = world.candidate_obstacles((x0 - hx, x1 - hy), (x0 + hx, x1 + hy))
    return world.ellipse_valid((x0, x1), (a, b, c), chi2, obstacles=cand)


class BeliefValidityChecker(ob.StateValidityChecker):
    """Valid iff the covariance is finite SPD and the chi2 ellipse is clear of every obstacle
    and inside the workspace (FCL broad phase, exact narrow phase).

    Attributes
    ----------
    calls : int, number of :meth:`isValid` calls.
    """

    def __init__(self, si, world: World, chi2: float):
        super().__init__(si)
        self.world = world
        self.chi2 = float(chi2)
        self.calls = 0

    def isValid(self, state) -> bool:
        self.calls += 1
        return _belief_valid(self.world, self.chi2, *read_state(state))

    def clearance(self, state) -> float:
        """:meth:`World.clearance` (workspace units, lower bound on the ellipse's gap to the
        nearest obstacle or boundary; <= 0 when colliding); ``-inf`` for a bad covariance."""
        x0, x1, a, b, c = read_state(state)
        if not _spd_finite(x0, x1, a, b, c):
            return -math.inf
        return self.world.clearance((x0, x1), (a, b, c), self.chi2)


class BeliefMotionValidator(ob.MotionValidator):
    """Direction-aware validator of the swept, growing ellipse ``s1 -> s2``.

    ``checkMotion(s1, s2)`` is True iff ``s2`` is a valid state (finite SPD covariance and the
    FCL state test, as :class:`BeliefValidityChecker`) and the ellipses ``P(lam) = P1 +
    lam d W`` along ``x(lam) = (1 - lam) x1 + lam x2`` are clear
    (:meth:`World.motion_valid`, restricted to the obstacles the FCL broad phase reports for
    the swept bounding box). With ``symmetric=True`` the reverse motion ``s2 -> s1`` must pass
    too (for undirected roadmaps such as PRM).

    Attributes
    ----------
    calls, rejections : int counters of :meth:`checkMotion` calls and False answers.
    """

    def __init__(self, si, world: World, chi2: float, W3, symmetric: bool = False):
        super().__init__(si)
        self.si_ = si
        self.world = world
        self.chi2 = float(chi2)
        W = _check_w3(W3)
        self.W3 = (float(W[0]), float(W[1]), float(W[2]))
        self.symmetric = bool(symmetric)
        self.calls = 0
        self.rejections = 0

    # one direction, plain floats; ``b1`` start, ``b2`` end
    def _directed(self, b1, b2) -> bool:
        w = self.world
        if not _spd_finite(*b1) or not _belief_valid(w, self.chi2, *b2):
            return False
        x0, x1, p0 = b1[:2], b2[:2], b1[2:]
        cand = w.candidate_obstacles(*w.swept_aabb(x0, p0, x1, self.W3, self.chi2))
        return w.motion_valid(x0, p0, x1, self.W3, self.chi2, obstacles=cand)

    def checkMotion(self, s1, s2, *last_valid) -> bool:
        self.calls += 1
        b1 = read_state(s1)
        b2 = read_state(s2)
        ok = self._directed(b1, b2)
        if ok and self.symmetric:
            ok = self._directed(b2, b1)
        if not ok:
            self.rejections += 1
            if last_valid:
                _fill_last_valid(self.si_, last_valid[0], s1)
        return ok


def _fill_last_valid(si, lv, s1) -> None:
    """Best effort: report the start state as the last valid one (fraction 0)."""
    try:
        lv.second = 0.0
        first = lv.first
        if first is not None:
            si.copyState(first, s1)
    except Exception:  # pragma: no cover - binding details vary
        pass
