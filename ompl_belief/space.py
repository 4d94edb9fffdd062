"""The OMPL state space of 2-D Gaussian beliefs and its uniform belief sampler.

A state holds 5 reals ``(x, y, P11, P12, P22)``: the nominal position and the packed
covariance. ``distance`` is the symmetric steering metric ``||dx|| + ||dP||_F`` (a true metric,
safe for OMPL's nearest-neighbour structures); it is *not* the planning cost, which is the
asymmetric :class:`~ompl_belief.objective.MinimumSensingObjective`. ``interpolate`` is linear in
``x`` and ``P``, so every intermediate covariance stays positive definite.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

import numpy as np

from ._ompl import ob, ou
from .belief import check_covariance, cov_from_axes

__all__ = [
    "BeliefStateSpace",
    "BeliefStateSampler",
    "belief_to_state",
    "state_to_belief",
    "read_state",
    "write_state",
]


def read_state(state) -> Tuple[float, float, float, float, float]:
    """The 5 reals of an OMPL belief state as plain floats."""
    return (state[0], state[1], state[2], state[3], state[4])


def write_state(state, x: float, y: float, p0: float, p1: float, p2: float) -> None:
    """Write a belief into an OMPL state in place."""
    state[0] = x
    state[1] = y
    state[2] = p0
    state[3] = p1
    state[4] = p2


class BeliefStateSpace(ob.RealVectorStateSpace):
    """Beliefs ``(x, P)`` with ``x`` in the workspace box and ``P`` SPD, eigenvalues in
    ``[p_min, p_max]`` for sampling.

    Parameters
    ----------
    lo, hi : (2,) array-like
        Workspace corners (position units).
    p_min, p_max : float
        Range of covariance eigenvalues the sampler draws from (position units squared).
        States with smaller eigenvalues (e.g. a start of ``1e-9 I``) remain valid states.
    """

    def __init__(self, lo: Sequence[float] = (0.0, 0.0), hi: Sequence[float] = (1.0, 1.0),
                 p_min: float = 1e-6, p_max: float = 1e-2):
        super().__init__(5)
        lo = np.asarray(lo, dtype=float)
        hi = np.asarray(hi, dtype=float)
        if lo.shape != (2,) or hi.shape != (2,) or not np.all(hi > lo):
            raise ValueError(f"workspace must satisfy lo < hi with 2 entries each, got {lo}, {hi}")
        if not (0.0 < p_min < p_max) or not math.isfinite(p_max):
            raise ValueError(f"need 0 < p_min < p_max, got p_min={p_min}, p_max={p_max}")
        self.lo, self.hi = lo, hi
        self.p_min, self.p_max = float(p_min), float(p_max)
        self.setName("Belief2D")
        bounds = ob.RealVectorBounds(5)
        for i in range(2):
            bounds.setLow(i, float(lo[i]))
            bounds.setHigh(i, float(hi[i]))
        bounds.setLow(2, 0.0)
        bounds.setHigh(2, self.p_max)
        bounds.setLow(3, -self.p_max)
        bounds.setHigh(3, self.p_max)
        bounds.setLow(4, 0.0)
        bounds.setHigh(4, self.p_max)
        self.setBounds(bounds)
        self._samplers = []  # keep Python samplers alive while OMPL holds them
        self.seed: Optional[int] = None
        self.set_sampler(BeliefStateSampler)

    def set_seed(self, seed: Optional[int]) -> None:
        """Give every sampler allocated from now on its own local seed (``seed + k`` for the
        k-th allocation), making sampling reproducible without OMPL's process-wide seed.
        ``None`` returns to OMPL's global seeding."""
        self.seed = None if seed is None else int(seed)
        self._samplers = []

    def next_local_seed(self) -> Optional[int]:
        """The local seed for the next sampler allocation (``None`` when unseeded)."""
        if self.seed is None:
            return None
        return (self.seed + len(self._samplers)) % (2**32 - 1) + 1

    def adopt_sampler(self, sampler) -> None:
        """Keep a sampler created outside the allocator (e.g. inside a ValidStateSampler)
        alive and give the next one a fresh local seed."""
        self._samplers.append(sampler)

    def set_sampler(self, factory) -> None:
        """Register ``factory(space) -> ob.StateSampler`` as this space's sampler allocator
        (the hook OMPL's RRT*, LazyPRM* and :class:`~ompl_belief.planner.RIRRTstar` use)."""

        def alloc(_space):
            sampler = factory(self)
            self._samplers.append(sampler)
            return sampler

        self._allocator = ob.StateSamplerAllocator(alloc)
        self.setStateSamplerAllocator(self._allocator)

    def distance(self, a, b) -> float:
        dx = a[0] - b[0]
        dy = a[1] - b[1]
        d0 = a[2] - b[2]
        d1 = a[3] - b[3]
        d2 = a[4] - b[4]
        return math.sqrt(dx * dx + dy * dy) + math.sqrt(d0 * d0 + 2.0 * d1 * d1 + d2 * d2)

    def interpolate(self, a, b, t, out) -> None:
        s = 1.0 - t
        for i in range(5):
            out[i] = s * a[i] + t * b[i]

    def hasSymmetricDistance(self) -> bool:
        return True

    def hasSymmetricInterpolate(self) -> bool:
        return True

    def getMaximumExtent(self) -> float:
        span = self.hi - self.lo
        return float(math.hypot(span[0], span[1]) + 2.0 * self.p_max)


class BeliefStateSampler(ob.StateSampler):
    """Uniform position, log-uniform covariance eigenvalues in ``[p_min, p_max]`` and a
    uniformly random principal-axis angle. Draws from OMPL's RNG (a local seed from
    :meth:`BeliefStateSpace.set_seed`, else OMPL's global seed), so runs are reproducible.

    :meth:`sample_batch` draws many beliefs at once from the same distribution (a numpy
    generator seeded from the OMPL RNG); planners that own their loop, such as
    :class:`~ompl_belief.planner.RIRRTstar`, use it when the sampler provides it.
    """

    def __init__(self, space: BeliefStateSpace):
        super().__init__(space)
        self.space = space
        self.rng = ou.RNG()
        local_seed = space.next_local_seed()
        if local_seed is not None:
            self.rng.setLocalSeed(local_seed)
        self._log_lo = math.log(space.p_min)
        self._log_hi = math.log(space.p_max)
        self._np_rng = np.random.default_rng(self.rng.uniformInt(0, 2**31 - 2))
        self.calls = 0

    def sample_batch(self, n: int) -> Tuple[np.ndarray, np.ndarray]:
        """``n`` beliefs from the :meth:`sampleUniform` distribution: ``(X (n, 2), P3 (n, 3))``."""
        self.calls += n
        g = self._np_rng
        sp = self.space
        X = g.uniform(sp.lo, sp.hi, size=(n, 2))
        lam = np.exp(g.uniform(self._log_lo, self._log_hi, size=(n, 2)))
        th = g.uniform(0.0, math.pi, size=n)
        c, s = np.cos(th), np.sin(th)
        l1, l2 = lam[:, 0], lam[:, 1]
        P3 = np.stack(cov_from_axes(l1, l2, c, s), -1)
        return X, P3

    def _random_cov(self) -> Tuple[float, float, float]:
        l1 = math.exp(self.rng.uniformReal(self._log_lo, self._log_hi))
        l2 = math.exp(self.rng.uniformReal(self._log_lo, self._log_hi))
        th = self.rng.uniformReal(0.0, math.pi)
        c, s = math.cos(th), math.sin(th)
        return cov_from_axes(l1, l2, c, s)

    def sampleUniform(self, state) -> None:
        self.calls += 1
        sp = self.space
        x = self.rng.uniformReal(sp.lo[0], sp.hi[0])
        y = self.rng.uniformReal(sp.lo[1], sp.hi[1])
        write_state(state, x, y, *self._random_cov())

    def sampleUniformNear(self, state, near, distance) -> None:
        self.calls += 1
        sp = self.space
        x = min(max(near[0] + self.rng.uniformReal(-distance, distance), sp.lo[0]), sp.hi[0])
        y = min(max(near[1] + self.rng.uniformReal(-distance, distance), sp.lo[1]), sp.hi[1])
        write_state(state, x, y, *self._random_cov())

    def sampleGaussian(self, state, mean, std_dev) -> None:
        self.calls += 1
        sp = self.space
        x = min(max(self.rng.gaussian(mean[0], std_dev), sp.lo[0]), sp.hi[0])
        y = min(max(self.rng.gaussian(mean[1], std_dev), sp.lo[1]), sp.hi[1])
        write_state(state, x, y, *self._random_cov())


def belief_to_state(space: ob.StateSpace, mean, cov, name: str = "belief") -> "ob.State":
    """A new scoped OMPL state holding belief ``(mean, cov)`` (validated; ``cov`` 2x2 or packed)."""
    m = np.asarray(mean, dtype=float)
    if m.shape != (2,) or not np.all(np.isfinite(m)):
        raise ValueError(f"{name} mean must be 2 finite numbers, got {mean!r}")
    P = check_covariance(cov, f"{name} covariance")
    state = ob.State(space)
    write_state(state, float(m[0]), float(m[1]), float(P[0, 0]), float(P[0, 1]), float(P[1, 1]))
    return state


def state_to_belief(state) -> Tuple[np.ndarray, np.ndarray]:
    """``(mean (2,), cov (2, 2))`` of an OMPL belief state (scoped or raw)."""
    x, y, a, b, c = read_state(state)
    return np.array([x, y]), np.array([[a, b], [b, c]])
