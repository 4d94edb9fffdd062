"""The learned belief sampler: the U-Net's path density as a Gaussian mixture, drawn by OMPL.

Pipeline (the learned method's sampling stage): encode the problem, run the U-Net once
(:func:`~ompl_belief.learning.inference.predict_problem`), draw ``n_points`` workspace positions
from the density, fit a Gaussian mixture (scikit-learn, ``n_components`` full covariances) to
them (:class:`PathDensityMixture`), and let the planner draw beliefs whose **position** comes
from the mixture with probability ``1 - uniform_fraction`` and from the uniform distribution
otherwise (so the planner stays probabilistically complete when the network is wrong). The
covariance of a sample is drawn as by :class:`~ompl_belief.space.BeliefStateSampler`
(log-uniform eigenvalues, random axes): the density says where the optimal tube is, not how
large its ellipses are, and the planners refine covariances themselves.

OMPL asks for samples in two ways; both are plugged in by one call, :func:`use_learned_sampler`:

* the space's ``StateSampler`` allocator (RRT*, LazyPRM*, RI-RRT*): :class:`LearnedBeliefSampler`;
* the ``ValidStateSampler`` allocator (PRM, PRM*): :class:`LearnedValidStateSampler`, which
  draws from the same distribution until the validity checker accepts.

Axis convention as everywhere in :mod:`ompl_belief.learning`: ``density[i, j]`` belongs to the
workspace point ``(lo_x + (hi_x - lo_x) i / (N1 - 1), lo_y + (hi_y - lo_y) j / (N2 - 1))``.
"""

from __future__ import annotations

import bisect
import math
import time
from dataclasses import dataclass, field
from typing import Any, List, Optional, Sequence

import numpy as np

from .._ompl import ob
from ..space import BeliefStateSampler, write_state
from .encoding import _check_box, grid_points

__all__ = ["PathDensityMixture", "LearnedBeliefSampler", "LearnedValidStateSampler",
           "LearnedSampling", "use_learned_sampler"]


class PathDensityMixture:
    """Gaussian mixture over workspace positions fitted to a path-density image.

    Parameters are stored unchanged and validated by :meth:`fit` (scikit-learn convention).

    Parameters
    ----------
    n_components : int, default 10
        Mixture components (fewer if the density has fewer distinct pixels).
    n_points : int, default 1000
        Positions drawn from the density to fit the mixture.
    threshold : float, default 0.0
        Pixels with a density below it are ignored (0: the density as it is).
    reg_covar : float, default 1e-6
        Added to the covariance diagonals (units squared); keeps one-pixel components proper.
    random_state : int, optional
        Seed of the position draw and of the mixture initialisation.

    Attributes (after :meth:`fit`)
    ------------------------------
    weights_ : (K,) ; means_ : (K, 2) ; covariances_ : (K, 2, 2) ; cholesky_ : (K, 2, 2)
        The fitted mixture (positions in workspace units).
    n_components_ : int
    lo_, hi_ : (2,)
        Workspace box; samples are clipped into it.
    points_ : (n_points, 2)
        The positions drawn from the density.
    """

    def __init__(self, n_components: int = 10, n_points: int = 1000, threshold: float = 0.0,
                 reg_covar: float = 1e-6, random_state: Optional[int] = None):
        self.n_components = n_components
        self.n_points = n_points
        self.threshold = threshold
        self.reg_covar = reg_covar
        self.random_state = random_state

    def _check_params(self) -> None:
        for name in ("n_components", "n_points"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if not (math.isfinite(self.threshold) and 0.0 <= self.threshold < 1.0):
            raise ValueError(f"threshold must be in [0, 1), got {self.threshold!r}")
        if not (math.isfinite(self.reg_covar) and self.reg_covar > 0.0):
            raise ValueError(f"reg_covar must be > 0, got {self.reg_covar!r}")

    def fit(self, density, lo: Sequence[float] = (0.0, 0.0),
            hi: Sequence[float] = (1.0, 1.0)) -> "PathDensityMixture":
        """Fit the mixture to ``density`` (shape ``(N1, N2)``, values >= 0) on the box [lo, hi].

        Raises
        ------
        ValueError
            ``density`` is not a finite, non-negative 2-D image of at least 2 x 2 pixels, has no
            pixel at or above ``threshold`` with a positive value, or ``lo < hi`` fails.
        """
        from sklearn.mixture import GaussianMixture

        self._check_params()
        d = np.asarray(density, dtype=float)
        if d.ndim != 2 or d.shape[0] < 2 or d.shape[1] < 2:
            raise ValueError(f"density must be a 2-D image (N1, N2) with N1, N2 >= 2, got shape "
                             f"{d.shape}")
        if not np.all(np.isfinite(d)):
            raise ValueError("density contains NaN or infinite values")
        if np.any(d < 0.0):
            raise ValueError(f"density must be >= 0, min is {float(d.min())!r}")
        lo, hi = _check_box(lo, hi)
        w = np.where(d >= self.threshold, d, 0.0).ravel()
        total = float(w.sum())
        if not total > 0.0:
            raise ValueError(f"density has no positive pixel at or above threshold "
                             f"{self.threshold:g} (max {float(d.max()):.3g}): the model predicts "
                             "no tube here; lower the threshold or sample uniformly")
        rng = np.random.default_rng(self.random_state)
        n1, n2 = d.shape
        idx = rng.choice(w.size, size=int(self.n_points), p=w / total)
        step = (hi - lo) / (np.array([n1, n2]) - 1.0)  # pixel pitch; jitter within the pixel
        jitter = rng.uniform(-0.5, 0.5, size=(idx.size, 2))
        pts = grid_points((n1, n2), lo, hi).reshape(-1, 2)[idx] + step * jitter
        pts = np.clip(pts, lo, hi)
        k = int(min(self.n_components, np.unique(idx).size))
        gmm = GaussianMixture(n_components=k, covariance_type="full", reg_covar=self.reg_covar,
                              random_state=int(rng.integers(2**31 - 1)))
        gmm.fit(pts)
        self.weights_ = gmm.weights_ / gmm.weights_.sum()
        self.means_ = gmm.means_
        self.covariances_ = gmm.covariances_
        self.cholesky_ = np.linalg.cholesky(gmm.covariances_)
        self.n_components_ = k
        self.lo_, self.hi_ = lo, hi
        self.points_ = pts
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "means_"):
            raise ValueError("this PathDensityMixture is not fitted yet: call fit(density) first")

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` positions ``(n, 2)`` from the mixture, clipped into the box."""
        self._check_fitted()
        comp = rng.choice(self.n_components_, size=int(n), p=self.weights_)
        z = rng.standard_normal((int(n), 2))
        x = self.means_[comp] + np.einsum("nij,nj->ni", self.cholesky_[comp], z)
        return np.clip(x, self.lo_, self.hi_)

    def score_samples(self, X) -> np.ndarray:
        """Log density of the mixture at positions ``X`` (n, 2) (unclipped mixture)."""
        self._check_fitted()
        X = np.asarray(X, dtype=float).reshape(-1, 2)
        out = np.empty((X.shape[0], self.n_components_))
        for k in range(self.n_components_):
            L = self.cholesky_[k]
            r = np.linalg.solve(L, (X - self.means_[k]).T).T
            out[:, k] = (math.log(self.weights_[k]) - math.log(2 * math.pi)
                         - math.log(L[0, 0] * L[1, 1]) - 0.5 * np.sum(r * r, axis=1))
        m = out.max(axis=1, keepdims=True)
        return (m + np.log(np.exp(out - m).sum(axis=1, keepdims=True)))[:, 0]


class LearnedBeliefSampler(BeliefStateSampler):
    """``ob.StateSampler`` drawing positions from a fitted :class:`PathDensityMixture`.

    With probability ``uniform_fraction`` a sample is :class:`BeliefStateSampler`'s uniform one;
    otherwise its position comes from the mixture (clipped into the workspace). Covariances,
    ``sampleUniformNear`` and ``sampleGaussian`` are those of :class:`BeliefStateSampler`, as is
    the seeding (local seeds from :meth:`BeliefStateSpace.set_seed`). ``learned_calls`` counts
    the mixture draws.
    """

    def __init__(self, space, mixture: PathDensityMixture, uniform_fraction: float = 0.2):
        super().__init__(space)
        mixture._check_fitted()
        if not (math.isfinite(uniform_fraction) and 0.0 <= uniform_fraction <= 1.0):
            raise ValueError(f"uniform_fraction must be in [0, 1], got {uniform_fraction!r}")
        self.mixture = mixture
        self.uniform_fraction = float(uniform_fraction)
        self.learned_calls = 0
        self._cum = np.cumsum(mixture.weights_).tolist()
        self._comps = [(float(m[0]), float(m[1]), float(L[0, 0]), float(L[1, 0]), float(L[1, 1]))
                       for m, L in zip(mixture.means_, mixture.cholesky_)]
        self._box = (float(mixture.lo_[0]), float(mixture.hi_[0]),
                     float(mixture.lo_[1]), float(mixture.hi_[1]))

    def sample_batch(self, n: int):
        X, P3 = super().sample_batch(n)
        learned = self._np_rng.random(n) >= self.uniform_fraction
        k = int(learned.sum())
        if k:
            X[learned] = self.mixture.sample(k, self._np_rng)
            self.learned_calls += k
        return X, P3

    def _mixture_point(self):
        rng = self.rng
        k = min(bisect.bisect_right(self._cum, rng.uniform01() * self._cum[-1]),
                len(self._comps) - 1)
        mx, my, l11, l21, l22 = self._comps[k]
        z0, z1 = rng.gaussian01(), rng.gaussian01()
        x0, x1, y0, y1 = self._box
        x = min(max(mx + l11 * z0, x0), x1)
        y = min(max(my + l21 * z0 + l22 * z1, y0), y1)
        return x, y

    def sampleUniform(self, state) -> None:
        if self.rng.uniform01() < self.uniform_fraction:
            super().sampleUniform(state)
            return
        self.calls += 1
        self.learned_calls += 1
        x, y = self._mixture_point()
        write_state(state, x, y, *self._random_cov())


class LearnedValidStateSampler(ob.ValidStateSampler):
    """``ob.ValidStateSampler`` for PRM / PRM*: draws :class:`LearnedBeliefSampler` samples
    until ``si.isValid`` accepts one (at most ``getNrAttempts()`` tries, OMPL's default 100)."""

    def __init__(self, si, space, mixture: PathDensityMixture, uniform_fraction: float = 0.2):
        super().__init__(si)
        self.setName("learned belief")
        self._si = si
        self.inner = LearnedBeliefSampler(space, mixture, uniform_fraction)
        space.adopt_sampler(self.inner)

    def sample(self, state) -> bool:
        for _ in range(self.getNrAttempts()):
            self.inner.sampleUniform(state)
            if self._si.isValid(state):
                return True
        return False

    def sampleNear(self, state, near, distance) -> bool:
        for _ in range(self.getNrAttempts()):
            self.inner.sampleUniformNear(state, near, distance)
            if self._si.isValid(state):
                return True
        return False


@dataclass
class LearnedSampling:
    """What :func:`use_learned_sampler` plugged in (keep it, or the setup, alive while solving).

    Attributes: ``density`` (N1, N2) the predicted path density, ``mixture`` the fitted
    :class:`PathDensityMixture`, ``uniform_fraction``, ``predict_s`` / ``fit_s`` the seconds
    spent in the network and in the mixture fit, and the OMPL allocator and samplers.
    """

    density: np.ndarray
    mixture: PathDensityMixture
    uniform_fraction: float
    predict_s: float
    fit_s: float
    valid_allocator: Any = None
    valid_samplers: List[Any] = field(default_factory=list)


def use_learned_sampler(setup, model: Any = "DEFAULT", *, density=None,
                        uniform_fraction: float = 0.2, n_components: int = 10,
                        n_points: int = 1000, threshold: float = 0.0,
                        seed: Optional[int] = None, problem=None, space=None) -> LearnedSampling:
    """Plug the learned sampler into a setup, for every OMPL planner at once.

    Parameters
    ----------
    setup : BeliefSetup or og.SimpleSetup
        A :class:`~ompl_belief.planning.BeliefSetup` (problem and space are taken from it), or
        a hand-built ``og.SimpleSetup`` together with ``problem`` and ``space``. Call before the
        planner's first solve (planners allocate their samplers then).
    model : "DEFAULT", a weights path, UNet or OnnxUNet
        The density model (default: the packaged one); ignored when ``density`` is given.
    density : array (N1, N2), optional
        A path density to use instead of running a model.
    uniform_fraction : float
        Share of uniform samples (0.2: one in five), for completeness.
    n_components, n_points, threshold
        See :class:`PathDensityMixture`.
    seed : int, optional
        Seeds the mixture fit (default: the setup's seed). Sample streams use the space's
        local seeds as usual.

    Returns
    -------
    LearnedSampling
        Also stored as ``setup.learned_sampling`` for a BeliefSetup.
    """
    from ..planning import BeliefSetup

    if isinstance(setup, BeliefSetup):
        problem, space, si = setup.problem, setup.space, setup.si
        if seed is None:
            seed = setup.seed
    else:
        if problem is None or space is None:
            raise ValueError("with a plain og.SimpleSetup pass problem= and space= (the "
                             "BeliefStateSpace the setup was built on)")
        si = setup.getSpaceInformation()
    t0 = time.perf_counter()
    if density is None:
        from .inference import predict_problem
        from .weights import as_model

        density = predict_problem(as_model(model), problem)
    t1 = time.perf_counter()
    mixture = PathDensityMixture(n_components=n_components, n_points=n_points,
                                 threshold=threshold, random_state=seed)
    mixture.fit(density, problem.world.lo, problem.world.hi)
    t2 = time.perf_counter()
    space.set_sampler(lambda sp: LearnedBeliefSampler(sp, mixture, uniform_fraction))
    result = LearnedSampling(np.asarray(density), mixture, float(uniform_fraction),
                             t1 - t0, t2 - t1)

    def alloc(si_):
        sampler = LearnedValidStateSampler(si_, space, mixture, uniform_fraction)
        result.valid_samplers.append(sampler)
        return sampler

    result.valid_allocator = ob.ValidStateSamplerAllocator(alloc)
    si.setValidStateSamplerAllocator(result.valid_allocator)
    if isinstance(setup, BeliefSetup):
        setup.learned_sampling = result
    return result
