"""The target region as an OMPL goal: a belief is in the target when its chi^2 confidence
ellipse lies inside the target box (and, optionally, its largest covariance eigenvalue is
bounded)."""

from __future__ import annotations

import math
from typing import Optional

from ._ompl import ob, ou
from .belief import cov_from_axes
from .space import read_state, write_state

__all__ = ["BeliefGoal"]

_THRESHOLD = 1e-12  # OMPL accepts distanceGoal < threshold
_MIN_OUTSIDE = 1e-9  # smallest distance reported for a belief outside the target


class BeliefGoal(ob.GoalSampleableRegion):
    """Goal region of beliefs whose chi^2 ellipse fits in ``target`` (a ``TargetBox``).

    ``distanceGoal`` is how far (position units) the ellipse's bounding box sticks out of
    the target box, plus any excess of the largest eigenvalue over ``target.max_cov_eig``.
    It is 0 exactly on goal beliefs and at least ``1e-9`` elsewhere; OMPL's ``GoalRegion``
    tests ``distance < threshold`` with threshold ``1e-12``, so ``isSatisfied`` means
    exactly "in the target".
    ``sampleGoal`` draws goal beliefs (used by goal-biased planners such as RI-RRT*);
    ``seed`` gives its RNG a local seed (else OMPL's global seed applies).
    """

    def __init__(self, si, target, chi2: float, seed: Optional[int] = None):
        super().__init__(si)
        self.target = target
        self.chi2 = float(chi2)
        self.rng = ou.RNG()
        if seed is not None:
            self.rng.setLocalSeed(int(seed))
        self.setThreshold(_THRESHOLD)
        self._lo = [float(v) for v in target.lo]
        self._hi = [float(v) for v in target.hi]
        half = min(self._hi[0] - self._lo[0], self._hi[1] - self._lo[1]) / 2.0
        # Largest isotropic variance whose ellipse fits in the box.
        p_fit = 0.999 * half * half / self.chi2
        if target.max_cov_eig is not None:
            p_fit = min(p_fit, float(target.max_cov_eig))
        space = si.getStateSpace()
        p_min = min(getattr(space, "p_min", p_fit * 1e-4), p_fit * 0.5)
        self._log_lo = math.log(p_min)
        self._log_hi = math.log(p_fit)

    def distanceGoal(self, state) -> float:
        x, y, a, b, c = read_state(state)
        if not (a > 0.0 and c > 0.0):
            return math.inf
        hx = math.sqrt(self.chi2 * a)
        hy = math.sqrt(self.chi2 * c)
        ex = max(self._lo[0] - (x - hx), (x + hx) - self._hi[0], 0.0)
        ey = max(self._lo[1] - (y - hy), (y + hy) - self._hi[1], 0.0)
        out = math.hypot(ex, ey)
        if self.target.max_cov_eig is not None:
            lam = 0.5 * (a + c) + math.sqrt((0.5 * (a - c)) ** 2 + b * b)
            out += max(lam - self.target.max_cov_eig, 0.0)
        return 0.0 if out == 0.0 else max(out, _MIN_OUTSIDE)

    def sampleGoal(self, state) -> None:
        l1 = math.exp(self.rng.uniformReal(self._log_lo, self._log_hi))
        l2 = math.exp(self.rng.uniformReal(self._log_lo, self._log_hi))
        th = self.rng.uniformReal(0.0, math.pi)
        co, si_ = math.cos(th), math.sin(th)
        a, b, c = cov_from_axes(l1, l2, co, si_)
        hx = math.sqrt(self.chi2 * a)
        hy = math.sqrt(self.chi2 * c)
        x = self.rng.uniformReal(self._lo[0] + hx, self._hi[0] - hx)
        y = self.rng.uniformReal(self._lo[1] + hy, self._hi[1] - hy)
        write_state(state, x, y, a, b, c)

    def maxSampleCount(self) -> int:
        return 2**31 - 1

    def couldSample(self) -> bool:
        return True

    def canSample(self) -> bool:
        return True
