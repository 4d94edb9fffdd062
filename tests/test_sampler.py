"""The learned belief sampler: mixture fit (sklearn-style checks), both OMPL hooks, one-call
plug-in, and verified planning with it (synthetic densities; no trained model needed)."""

from __future__ import annotations

import numpy as np
import pytest

from ompl_belief.learning.encoding import grid_points
from ompl_belief.learning.sampler import (LearnedBeliefSampler, PathDensityMixture,
                                          use_learned_sampler)
from ompl_belief.planning import make_simple_setup
from ompl_belief.scenes import default_problem
from ompl_belief.space import BeliefStateSpace, state_to_belief
from ompl_belief.verify import verify_path

GRID = (64, 64)
BLOBS = ((0.2, 0.7, 0.03, 2.0), (0.75, 0.25, 0.05, 1.0))  # x, y, std, mass


def blob_density(blobs=BLOBS, grid=GRID):
    pts = grid_points(grid)
    d = np.zeros(grid)
    for x, y, s, m in blobs:
        g = np.exp(-0.5 * ((pts[..., 0] - x) ** 2 + (pts[..., 1] - y) ** 2) / s ** 2)
        d += m * g / g.sum()
    return d / d.max()


def test_mixture_recovers_blobs_with_axis_convention():
    mix = PathDensityMixture(n_components=2, n_points=4000, random_state=0).fit(blob_density())
    order = np.argsort(mix.means_[:, 0])
    np.testing.assert_allclose(mix.means_[order], [[0.2, 0.7], [0.75, 0.25]], atol=0.01)
    np.testing.assert_allclose(mix.weights_[order], [2 / 3, 1 / 3], atol=0.03)
    np.testing.assert_allclose(np.sqrt(mix.covariances_[order][:, 0, 0]), [0.03, 0.05], rtol=0.15)
    X = mix.sample(5000, np.random.default_rng(1))
    near_first = np.hypot(X[:, 0] - 0.2, X[:, 1] - 0.7) < 0.1
    assert abs(near_first.mean() - 2 / 3) < 0.03
    # the log density is highest at the heavier blob
    s = mix.score_samples([[0.2, 0.7], [0.75, 0.25], [0.5, 0.5]])
    assert s[0] > s[1] > s[2]


def test_mixture_is_seeded_and_fit_is_idempotent():
    d = blob_density()
    a = PathDensityMixture(random_state=3).fit(d)
    b = PathDensityMixture(random_state=3).fit(d)
    np.testing.assert_array_equal(a.means_, b.means_)
    before = a.means_.copy()
    np.testing.assert_array_equal(a.fit(d).means_, before)
    assert a.n_components_ == 10
    # a density with 3 distinct pixels cannot hold 10 components
    tiny = np.zeros((8, 8))
    tiny[1, 1] = tiny[5, 2] = tiny[6, 6] = 1.0
    assert PathDensityMixture(random_state=0).fit(tiny).n_components_ == 3


@pytest.mark.parametrize("bad, match", [
    (np.zeros(5), "2-D image"),
    (np.full((4, 4), np.nan), "NaN"),
    (-np.ones((4, 4)), ">= 0"),
    (np.zeros((4, 4)), "no positive pixel"),
])
def test_mixture_rejects_bad_density(bad, match):
    with pytest.raises(ValueError, match=match):
        PathDensityMixture().fit(bad)


def test_mixture_rejects_bad_parameters_and_unfitted_use():
    d = blob_density()
    with pytest.raises(ValueError, match="n_components must be a positive integer"):
        PathDensityMixture(n_components=0).fit(d)
    with pytest.raises(ValueError, match=r"threshold must be in \[0, 1\)"):
        PathDensityMixture(threshold=1.5).fit(d)
    with pytest.raises(ValueError, match="no positive pixel at or above threshold 0.99"):
        PathDensityMixture(threshold=0.99).fit(d * 0.5)
    with pytest.raises(ValueError, match="lo < hi"):
        PathDensityMixture().fit(d, lo=(0, 0), hi=(1, 0))
    with pytest.raises(ValueError, match="not fitted"):
        PathDensityMixture().sample(3, np.random.default_rng(0))


def _space(seed=5):
    space = BeliefStateSpace()
    space.set_seed(seed)
    return space


def test_learned_state_sampler_mixes_learned_and_uniform():
    from ompl_belief._ompl import ob

    mix = PathDensityMixture(n_components=2, random_state=0).fit(blob_density())
    space = _space()
    sampler = LearnedBeliefSampler(space, mix, uniform_fraction=0.25)
    X, P3 = sampler.sample_batch(4000)
    near = lambda X: (np.hypot(X[:, 0] - 0.2, X[:, 1] - 0.7) < 0.12) | (  # noqa: E731
        np.hypot(X[:, 0] - 0.75, X[:, 1] - 0.25) < 0.2)
    # 75 % from the mixture (almost all near a blob) + a few uniform ones that land there
    assert 0.74 < near(X).mean() < 0.86
    assert abs(sampler.learned_calls / 4000 - 0.75) < 0.03
    assert np.all(P3[:, 0] > 0) and np.all(P3[:, 0] * P3[:, 2] - P3[:, 1] ** 2 > 0)
    # the scalar path (OMPL callbacks) draws the same distribution
    state = ob.State(space)
    pts = []
    for _ in range(2000):
        sampler.sampleUniform(state())
        pts.append(state_to_belief(state())[0])
    assert 0.72 < near(np.array(pts)).mean() < 0.88
    # all uniform: nothing from the mixture
    uniform = LearnedBeliefSampler(_space(), mix, uniform_fraction=1.0)
    X, _ = uniform.sample_batch(2000)
    assert uniform.learned_calls == 0 and near(X).mean() < 0.2
    with pytest.raises(ValueError, match="uniform_fraction"):
        LearnedBeliefSampler(_space(), mix, uniform_fraction=1.5)
    # reproducible from the space's seed
    a = LearnedBeliefSampler(_space(9), mix).sample_batch(50)[0]
    b = LearnedBeliefSampler(_space(9), mix).sample_batch(50)[0]
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("planner", ["rrtstar", "ri-rrtstar", "prm"])
def test_use_learned_sampler_plugs_into_every_planner_and_paths_verify(planner):
    problem = default_problem()
    setup = make_simple_setup(problem, planner=None, seed=11)
    # a density along the straight start -> target line (a plausible tube)
    pts = grid_points(GRID)
    a = np.asarray(problem.start_mean)
    b = 0.5 * (problem.target.lo + problem.target.hi)
    t = np.clip(((pts - a) @ (b - a)) / ((b - a) @ (b - a)), 0, 1)
    dist = np.linalg.norm(pts - (a + t[..., None] * (b - a)), axis=-1)
    density = np.exp(-0.5 * (dist / 0.05) ** 2)
    used = use_learned_sampler(setup, density=density, uniform_fraction=0.3)
    assert setup.learned_sampling is used and used.mixture.n_components_ == 10
    setup.set_planner(planner)
    if planner == "ri-rrtstar":
        setup.planner.max_nodes = 1500
    solved = setup.solve(3.0)
    learned = [s for s in setup.space._samplers if isinstance(s, LearnedBeliefSampler)]
    assert learned and sum(s.learned_calls for s in learned) > 0
    if planner == "prm":
        assert used.valid_samplers, "PRM must draw through the ValidStateSampler hook"
    assert solved
    means, covs = setup.solution_beliefs()
    assert verify_path(problem, means, covs).ok


def test_use_learned_sampler_on_a_plain_simple_setup_needs_problem_and_space():
    from ompl_belief._ompl import og

    space = BeliefStateSpace()
    ss = og.SimpleSetup(space)
    with pytest.raises(ValueError, match="pass problem= and space="):
        use_learned_sampler(ss, density=blob_density())
    used = use_learned_sampler(ss, density=blob_density(), problem=default_problem(),
                               space=space, seed=1)
    assert used.mixture.n_components_ == 10 and used.fit_s >= 0.0
